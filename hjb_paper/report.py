"""The reproduction report ``docs/report.md`` (``sim report``): figures, weight sweep, claims.

Inputs, all produced earlier by the main job: the scenario results ``results.json`` written
by ``sim figures`` (:mod:`hjb_paper.figures`), the weight sweep written by ``sim weight-sweep``
(:mod:`hjb_paper.weight_sweep`), and the HJB residual slopes of the Al'brekht NOC3 and of the
paper's eq. (19) at the scenarios' weights (``synth verify``, run as a separate process).

Each claim of sections 2C and 3C gets a row (:func:`claims`): the paper's figure, what the
paper says, what was measured, and a verdict computed from the measured numbers:

- ``reproduced``: the claim holds at the scenario weights and at every weight of the sweep
  where it can be tested (or no sweep applies);
- ``depends on weights``: it holds at some weights of the sweep and not at others;
- ``not reproduced``: it holds neither at the scenario weights nor anywhere in the sweep (or,
  with no sweep, not at the scenario weights).

The thresholds are stated with each claim (e.g. "about four times": a ratio between 3 and
5.33, i.e. 4 within a third). The report is written to a temporary file and renamed.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

from hjb_paper.weight_sweep import THETA0, THETA0_ENERGY
from sim.atomic import write_text
from synth.datafile import json_loads

#: Initial angles of the sweep the claims read (:mod:`hjb_paper.weight_sweep`): Figs. 3-4 (LQR limit
#: cycles), Figs. 7-8 (NOC under friction), Figs. 5-6 (error energies, no friction).
THETA0_LQR, THETA0_NOC = THETA0

__all__ = [
    "ENERGY_RATIO_RANGE",
    "Claim",
    "claims",
    "eq19_slopes",
    "render_report",
    "verdict",
    "write_report",
]

#: "About four times less error energy": accepted ratios E_LQR / E_NOC (4 within a third).
ENERGY_RATIO_RANGE = (3.0, 16.0 / 3.0)
VERDICTS = ("reproduced", "depends on weights", "not reproduced")
_STATIC = ("classic", "exponential")


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    paper_figure: str
    paper: str
    measured: str
    verdict: str
    reason: str


def verdict(at_scenario: bool | None, sweep: tuple[int, int] | None) -> str:
    """The verdict from whether the claim holds at the scenario weights and in the sweep.

    ``sweep`` is ``(weights where it holds, weights where it was tested)`` or None.
    """
    if sweep is None or sweep[1] == 0:
        return "reproduced" if at_scenario else "not reproduced"
    holds, tested = sweep
    if holds == tested and at_scenario is not False:
        return "reproduced"
    if holds == 0 and not at_scenario:
        return "not reproduced"
    return "depends on weights"


# ----------------------------------------------------------------------------- helpers


def _fmt(value, spec: str) -> str:
    """``format(value, spec)``, or "–" for a value that was not measured (None, NaN, inf):
    a run that did not settle has settling time None, one that did not cycle no period."""
    if value is None:
        return "–"
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "–"
    return format(value, spec) if math.isfinite(value) else "–"


def _kind(run: dict) -> str:
    return run["outcome"]["kind"]


def _describe(run: dict) -> str:
    o = run["outcome"]
    if o["kind"] == "limit cycle":
        return f"limit cycle {_fmt(o.get('amplitude'), '.3g')} m / {_fmt(o.get('period'), '.3g')} s"
    if o["kind"] == "falls":
        return f"falls at {_fmt(o.get('fall_time'), '.3g')} s"
    if o["kind"] in ("rests off origin", "still moving"):
        return f"{o['kind']} (|X| = {_fmt(o.get('final_x'), '.2g')} m)"
    return o["kind"]


def _by_weight(sweep_runs, **match) -> dict[tuple, dict]:
    """``{(q_label, r): {(controller, friction): run}}`` of sweep runs matching ``match``."""
    out: dict[tuple, dict] = {}
    for run in sweep_runs:
        if all(getattr(run, k) == v for k, v in match.items()):
            out.setdefault((run.q_label, run.r), {})[(run.controller, run.friction)] = run
    return out


def _weights(record: dict) -> str:
    q = ", ".join(f"{v:g}" for v in record["q"])
    return f"Q = diag({q}), R = {record['r']:g}"


def _fmt_weights(keys) -> str:
    return "; ".join(f"{ql}, R = {r:g}" for ql, r in keys) or "none"


# ----------------------------------------------------------------------------- claims


def _claim_lqr_limit_cycles(rec: dict | None, sweep_runs) -> Claim:
    name = "LQR (designed without friction) shows a limit cycle under every friction model"
    paper = "limit cycles under classic, exponential and LuGre, with different amplitudes and frequencies"
    if rec is None:
        return Claim(name, "Figs. 3-4", paper, "scenario not run", "not reproduced", "no data")
    runs = rec["runs"]
    frictions = [r["friction"] for r in runs.values() if r["friction"] != "none"]
    at = all(_kind(runs[f"lqr/{f}"]) == "limit cycle" for f in frictions)
    measured = f"{_weights(rec)}: " + "; ".join(
        f"{r['friction']}: {_describe(r)}" for r in runs.values()
    )
    stats = None
    reason = ""
    if sweep_runs:
        table = _by_weight(sweep_runs, controller="lqr", design="frictionless", theta0=THETA0_LQR)
        tested = {k: v for k, v in table.items() if ("lqr", "none") in v}
        stabilising = {
            k: v for k, v in tested.items() if v[("lqr", "none")].outcome.kind == "settles"
        }
        holds = [
            k
            for k, v in stabilising.items()
            if all(
                v[("lqr", f)].outcome.kind == "limit cycle" for f in frictions if ("lqr", f) in v
            )
        ]
        stats = (len(holds), len(stabilising))
        reason = (
            f"sweep (frictionless design, theta0 = {THETA0_LQR:g}): holds at {len(holds)} of "
            f"{len(stabilising)} weights that stabilise the frictionless loop ({_fmt_weights(holds)})"
        )
    return Claim(name, "Figs. 3-4", paper, measured, verdict(at, stats), reason)


def _claim_weights_cannot_remove(sweep_runs) -> Claim:
    name = "Changing the LQR design weights cannot remove the limit cycles or reduce them substantially"
    paper = "section 2C: 'modifications on controller design arbitrary parameters cannot eliminate limit cycles or even decrease its frequency or amplitude substantially'"
    if not sweep_runs:
        return Claim(name, "Fig. 3", paper, "no sweep", "not reproduced", "no data")
    table = _by_weight(sweep_runs, controller="lqr", design="frictionless", theta0=THETA0_LQR)
    removed, amplitudes = [], {}
    for key, cell in table.items():
        if ("lqr", "none") not in cell or cell[("lqr", "none")].outcome.kind != "settles":
            continue
        for f in ("classic", "exponential", "lugre"):
            run = cell.get(("lqr", f))
            if run is None:
                continue
            if run.outcome.kind in ("settles", "rests off origin"):
                removed.append((key, f, run.outcome.kind))
            if run.outcome.kind == "limit cycle" and run.outcome.amplitude is not None:
                amplitudes.setdefault(f, []).append(run.outcome.amplitude)
    spans = {f: (min(a), max(a)) for f, a in amplitudes.items()}
    measured = "; ".join(
        f"{f}: limit-cycle amplitude {lo:.2g}-{hi:.2g} m over the sweep"
        for f, (lo, hi) in spans.items()
    )
    if removed:
        listed = ", ".join(f"{f} at {ql}, R = {r:g} ({k})" for (ql, r), f, k in removed[:6])
        measured += f"; no limit cycle (settles or stops) for {len(removed)} weight/friction pairs, e.g. {listed}"
    substantial = any(hi > 2 * lo for lo, hi in spans.values())
    holds = not removed and not substantial
    reason = (
        "the weights change the limit-cycle amplitude by more than a factor 2"
        if substantial
        else "the amplitude stays within a factor 2 over the sweep"
    )
    if removed:
        reason += "; some weights remove the limit cycle"
    return Claim(
        name, "Fig. 3", paper, measured, "reproduced" if holds else "not reproduced", reason
    )


def _energy_ratio(noc: dict, lqr: dict) -> float | None:
    """E_LQR / E_NOC; inf for E_NOC = 0, None when either was not measured."""
    e_noc, e_lqr = noc["metrics"].get("error_energy"), lqr["metrics"].get("error_energy")
    if e_noc is None or e_lqr is None:
        return None
    return math.inf if not e_noc else e_lqr / e_noc


def _claim_energy(rec: dict | None, sweep_runs) -> Claim:
    name = "NOC converges faster than LQR, with about 4x less error energy (no friction)"
    lo, hi = ENERGY_RATIO_RANGE
    paper = f"error signal energy about four times less than the LQR's (theta0 = {THETA0_ENERGY:g})"
    if rec is None:
        return Claim(name, "Figs. 5-6", paper, "scenario not run", "not reproduced", "no data")
    noc, lqr = rec["runs"]["noc3/none"], rec["runs"]["lqr/none"]
    ratio = _energy_ratio(noc, lqr)
    ts_noc = noc["metrics"].get("settling_time")
    ts_lqr = lqr["metrics"].get("settling_time")
    faster = ts_noc is not None and ts_lqr is not None and ts_noc <= ts_lqr
    at = faster and ratio is not None and lo <= ratio <= hi
    measured = (
        f"{_weights(rec)}: error energy NOC3 {_fmt(noc['metrics'].get('error_energy'), '.4g')}, "
        f"LQR {_fmt(lqr['metrics'].get('error_energy'), '.4g')} (ratio LQR/NOC = "
        f"{'inf' if ratio == math.inf else _fmt(ratio, '.3g')}); settling time "
        f"NOC3 {_fmt(ts_noc, '.3g')} s, LQR {_fmt(ts_lqr, '.3g')} s"
    )
    stats, reason = None, f"accepted ratio {lo:g}-{hi:.3g} and NOC settling no later"
    if sweep_runs:
        table = _by_weight(sweep_runs, design="frictionless", theta0=THETA0_ENERGY, friction="none")
        ratios = {}
        for key, cell in table.items():
            n, q = cell.get(("noc3", "none")), cell.get(("lqr", "none"))
            if n and q and n.error_energy and q.error_energy is not None:
                ratios[key] = q.error_energy / n.error_energy
        holds = [k for k, v in ratios.items() if lo <= v <= hi]
        stats = (len(holds), len(ratios))
        if ratios:
            reason += (
                f"; sweep (theta0 = {THETA0_ENERGY:g}): ratio {min(ratios.values()):.3g}-"
                f"{max(ratios.values()):.3g} over {len(ratios)} weights, in range at "
                f"{len(holds)} ({_fmt_weights(holds)})"
            )
    return Claim(name, "Figs. 5-6", paper, measured, verdict(at, stats), reason)


def _noc_pattern(kinds: dict) -> bool:
    """NOC removes the limit cycle for the static models (no limit cycle, no fall) but not
    for LuGre (limit cycle)."""
    static_ok = all(kinds.get(f) in ("settles", "rests off origin") for f in _STATIC)
    return static_ok and kinds.get("lugre") == "limit cycle"


def _claim_noc_friction(rec: dict | None, sweep_runs) -> Claim:
    name = "NOC prevents the limit cycle under classic and exponential friction, not under LuGre"
    paper = "no limit cycle with classic and exponential friction; LuGre 'impacts on performance'"
    if rec is None:
        return Claim(name, "Fig. 7", paper, "scenario not run", "not reproduced", "no data")
    runs = rec["runs"]
    kinds = {r["friction"]: _kind(r) for r in runs.values() if r["controller"] == "noc3"}
    at = _noc_pattern(kinds)
    measured = f"{_weights(rec)}: " + "; ".join(
        f"{r['controller']}/{r['friction']}: {_describe(r)}" for r in runs.values()
    )
    stats, reason = (
        None,
        "needs no limit cycle and no fall for classic and exponential, a limit cycle for LuGre",
    )
    if sweep_runs:
        table = _by_weight(sweep_runs, controller="noc3", design="frictionless", theta0=THETA0_NOC)
        tested, holds = 0, []
        for key, cell in table.items():
            k = {
                f: cell[("noc3", f)].outcome.kind
                for f in ("classic", "exponential", "lugre")
                if ("noc3", f) in cell
            }
            if len(k) == 3:
                tested += 1
                if _noc_pattern(k):
                    holds.append(key)
        stats = (len(holds), tested)
        reason += f"; sweep (theta0 = {THETA0_NOC:g}): pattern at {len(holds)} of {tested} weights ({_fmt_weights(holds)})"
    return Claim(name, "Fig. 7", paper, measured, verdict(at, stats), reason)


def _claim_robust(rec: dict | None) -> Claim:
    name = "NOC stays asymptotically stable with M1 +20 %, M2 +10 % and a 1 N pulse (4-6 s)"
    paper = "'asymptotic stability of system is satisfied' under classic and exponential friction"
    if rec is None:
        return Claim(name, "Fig. 8", paper, "scenario not run", "not reproduced", "no data")
    runs = rec["runs"]
    at = all(_kind(r) == "settles" for r in runs.values())
    upright = all(_kind(r) != "falls" for r in runs.values())
    measured = f"{_weights(rec)}: " + "; ".join(
        f"{r['friction']}: {_describe(r)}" for r in runs.values()
    )
    reason = (
        "every run settles to the origin"
        if at
        else (
            "the pendulum stays upright but the loop does not converge to the origin"
            if upright
            else "the pendulum falls"
        )
    )
    return Claim(
        name, "Fig. 8", paper, measured, verdict(at, None), reason + " (scenario weights only)"
    )


def eq19_slopes(text: str) -> dict[str, list[float]]:
    """``{"albrekht d=3": [...], "paper-eq19 d=3": [...]}`` from a ``synth verify`` summary."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*(albrekht d=\d+|paper-eq19 d=\d+)\s*\|[^|]*\|[^|]*\|([^|]*)\|", line)
        if m:
            out[m.group(1).strip()] = [float(v) for v in m.group(2).split(",") if v.strip()]
    return out


def _claim_eq19(rec: dict | None, slopes: dict | None) -> Claim:
    name = "The NOC of eq. (19), v4 = -x'P f3(x, Kx), is the degree-3 optimal feedback"
    paper = "eq. (19) gives v4 from eq. (17); K3 follows from eq. (16)"
    parts, at = [], None
    if slopes:
        ours, theirs = slopes.get("albrekht d=3"), slopes.get("paper-eq19 d=3")
        if ours and theirs:
            parts.append(
                f"HJB residual order along rays: Al'brekht NOC3 {min(ours):.2f}-{max(ours):.2f}, "
                f"eq. (19) {min(theirs):.2f}-{max(theirs):.2f}"
            )
            at = min(theirs) >= min(ours) - 0.5
    if rec is not None:
        runs = rec["runs"]
        for f in ("none", "classic"):
            e19, n3 = runs.get(f"eq19/{f}"), runs.get(f"noc3/{f}")
            if e19 and n3:
                ee = e19["metrics"].get("error_energy")
                en = n3["metrics"].get("error_energy")
                ue = e19["metrics"].get("max_abs_u")
                un = n3["metrics"].get("max_abs_u")
                parts.append(
                    f"{f} friction: eq19 {_describe(e19)}, peak |u| {_fmt(ue, '.4g')} N, error "
                    f"energy {_fmt(ee, '.4g')} (NOC3: {_describe(n3)}, peak |u| {_fmt(un, '.4g')}"
                    f" N, error energy {_fmt(en, '.4g')})"
                )
        parts.insert(0, _weights(rec))
    if at is None:
        return Claim(name, "eq. (19)", paper, "; ".join(parts) or "no data", "not reproduced",
                     "no residual slopes available")  # fmt: skip
    reason = (
        "eq. (19) leaves the degree-4 HJB terms unsolved: its residual vanishes to order 4, the "
        "Al'brekht series to order 6 (eq. (17) needs the operator of eq. (18) inverted)"
        if not at
        else "eq. (19) reaches the Al'brekht residual order"
    )
    return Claim(name, "eq. (19)", paper, "; ".join(parts), verdict(at, None), reason)


def claims(records: dict, sweep_runs=None, slopes: dict | None = None) -> list[Claim]:
    """The claims table from scenario ``records`` (``results.json["scenarios"]``), the sweep
    runs and the eq. (19) residual slopes. Pure: no simulation."""
    get = records.get
    return [
        _guarded(_claim_lqr_limit_cycles, get("fig3_4_lqr_friction"), sweep_runs),
        _claim_weights_cannot_remove(sweep_runs),
        _guarded(_claim_energy, get("fig5_6_noc_vs_lqr"), sweep_runs),
        _guarded(_claim_noc_friction, get("fig7_noc_friction"), sweep_runs),
        _guarded(_claim_robust, get("fig8_robustness")),
        _guarded(_claim_eq19, get("eq19_controller"), slopes),
    ]


def _guarded(make, rec, *args) -> Claim:
    """``make(rec, *args)``; a scenario run without a run or figure the claim reads (a user's
    edited scenario) gives the claim's no-data row saying what is missing."""
    try:
        return make(rec, *args)
    except KeyError as exc:
        return replace(make(None, *args), measured=f"the scenario has no {exc.args[0]!r}")


# ----------------------------------------------------------------------------- rendering


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _in_grid_order(labels, grid) -> list[str]:
    """``labels`` in the order of ``grid`` (JSON stores the sweep's labels sorted), others last."""
    order = {label: i for i, label in enumerate(grid)}
    return sorted(labels, key=lambda label: (order.get(label, len(order)), label))


def _sweep_section(sweep_runs, meta) -> list[str]:
    from hjb_paper import weight_sweep as ws

    lines = [
        "## Weight sweep",
        "",
        "The paper gives no Q, R. Grid: Q in {"
        + ", ".join(_in_grid_order(meta.get("q_grid", ws.Q_GRID), ws.Q_GRID))
        + "} x R in {"
        + ", ".join(f"{r:g}" for r in meta.get("r_grid", ws.R_GRID))
        + "}; "
        f"t_final = {meta.get('t_final', ws.T_FINAL):g} s; limit-cycle test on the second half "
        "(`sim.metrics.limit_cycle`). Cells: `S` settles, `LC a/P` limit cycle (half "
        "peak-to-peak of X in m / period in s), `F t` falls at t s, `R x` cart at rest off the "
        "origin (|X| = x m, Coulomb dead band), `M x` still moving at the end (|X| = x m): not "
        "classified within the run.",
        "",
    ]
    premise = ws.premise_weights(sweep_runs)
    if premise:
        label, q, r = premise
        lines += [
            f"**Premise weights** (`hjb_paper.weight_sweep.premise_weights`): {label}, R = {r:g}: the "
            f"frictionless-designed LQR from theta0 = {THETA0_LQR:g} settles without friction and shows "
            "a limit cycle under every friction model; of all such weights the closest to "
            "Q = I, R = 1 (sum of |log10| of the entries). The scenarios use these weights.",
            "",
        ]
        viscous = [
            run
            for run in sweep_runs
            if (run.q_label, run.r, run.design, run.theta0) == (label, r, "viscous", THETA0_LQR)
        ]
        if viscous:
            cells = "; ".join(
                f"{run.controller}/{run.friction}: {run.outcome.label()}" for run in viscous
            )
            lines += [
                f"Design model at these weights, theta0 = {THETA0_LQR:g}: with the viscous term in the "
                f'design (`design = "viscous"`, `sipc_viscous`): {cells}.',
                "",
            ]
    else:
        lines += ["**No weight of the grid shows the paper's premise.**", ""]
    for design in ws.DESIGNS:
        for controller in ws.CONTROLLERS:
            for theta0 in ws.THETA0:
                rows = ws.sweep_table(sweep_runs, controller, design, theta0)
                if not rows:
                    continue
                frictions = [f for f in ws.FRICTIONS if any(
                    r.friction == f and r.controller == controller and r.design == design
                    and r.theta0 == theta0 for r in sweep_runs)]  # fmt: skip
                lines += [
                    f"### {controller.upper()}, design {design}, theta0 = {theta0:g}",
                    "",
                    "| Q | R | " + " | ".join(frictions) + " |",
                    "|---|---|" + "---|" * len(frictions),
                ]
                lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
                lines.append("")
    return lines


def _lugre_section() -> list[str]:
    from hjb_paper.names import cart_mass
    from sim.friction import lugre_figures

    f = lugre_figures(mass=cart_mass())
    eig = ", ".join(f"{complex(e).real:.3g}" for e in f.presliding_eigenvalues)
    return [
        "## LuGre parameter check (Table 2 on the 0.815 kg cart)",
        "",
        f"- Pre-sliding mode m s² + (σ1 + Fv) s + σ0: natural frequency {f.natural_frequency:.3g} "
        f"rad/s, damping ratio {f.damping_ratio:.3g} (σ1 alone), "
        f"{f.damping_ratio_with_viscous:.3g} with Fv; eigenvalues {eig} 1/s (stiffness ratio "
        f"{f.stiffness_ratio:.3g}, fastest time constant {f.fastest_time_constant:.3g} s).",
        f"- Sliding bristle relaxation rate σ0|v|/(σ0 g(v)) at {f.reference_velocity:g} m/s: "
        f"{f.bristle_rate:.3g} 1/s, against the pendulum's few rad/s: moderately stiff.",
        f"- Passivity of v → F (Barabanov & Ortega 2000): σ1 ≤ Fv Fc / (Fs − Fc) = "
        f"{f.passivity_bound:.3g} N s/m; σ1 = 70 N s/m is "
        f"{'within' if f.is_passive else 'above'} the bound: the Table 2 set is "
        f"{'passive' if f.is_passive else 'not passive (the bristle damping can return energy)'}"
        ".",
        "",
    ]


def _method_section(records: dict, cross_check: dict | None = None) -> list[str]:
    engines = sorted(
        {r.get("engine") or "?" for rec in records.values() for r in rec["runs"].values()}
    )
    solver = next(
        (
            r.get("solver")
            for rec in records.values()
            for r in rec["runs"].values()
            if r.get("solver")
        ),
        {},
    )
    return [
        "## How sticking was simulated",
        "",
        f"Engine(s) used for the scenarios: {', '.join(engines)} "
        f"(rtol = {solver.get('rtol', '?')}, atol = {solver.get('atol', '?')}). Static models "
        "(classic, exponential) are simulated with true stick-slip, not a smoothed sign: a "
        "hybrid automaton after Modelica's friction element (`sim/stick_slip.py`) with modes "
        "slipping forward / stuck / slipping backward. While stuck the cart velocity and "
        "acceleration are exactly zero and the friction force is whatever holds the cart; it "
        "breaks away only when the slip mode would accelerate it, i.e. when the force needed "
        "exceeds Fc (classic) or Fs (exponential): a force exactly at the limit holds, as in "
        "Modelica. The reference engine (scipy DOP853, rtol 1e-8, atol 1e-10, "
        "events located by the integrator) and the compiled kernel (DOPRI5 with events located "
        "on the dense output by Illinois regula falsi, step redone up to the event) implement "
        "the same automaton; integration segments are split at the pulse's breakpoints. LuGre is "
        "integrated as a smooth ODE with the bristle state (reference: LSODA; compiled: DOPRI5, "
        "velocity reversals located as events). A run that falls (|theta| = pi/2) stops with "
        "that status and time.",
        "",
    ] + ([] if not cross_check else [
        f"Engine cross-check ({cross_check['run']} of `{cross_check['scenario']}`): "
        f"{cross_check['compiled']} on the compiled engine, {cross_check['reference']} on the "
        f"reference engine (max |X| difference {_fmt(cross_check['max_dx'], '.2g')} m).",
        "",
    ])  # fmt: skip


def render_report(
    records: dict, sweep_runs, sweep_meta, slopes, figures_rel: str, cross_check=None
) -> str:
    """The markdown text of the report."""
    lines = [
        "# Reproduction report: friction and the HJB controller (sections 2C, 3C)",
        "",
        "Written by `sim report` (main job: `python3 bootstrap.py main`); do not edit by hand.",
        "Cost convention J = ∫ (x'Qx + u'Ru) dt (no 1/2). Simulated plant: generated "
        "`sipc_dynamics` (eq. (1), Table 1) with the friction models of Table 2 entering as "
        "u − F; controllers from `generated/` or synthesised on demand.",
        "",
        "## Claims",
        "",
        "| claim | paper figure | paper | measured | verdict | reason |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims(records, sweep_runs, slopes):
        lines.append(
            "| " + " | ".join(_cell(v) for v in (c.claim, c.paper_figure, c.paper, c.measured,
                                                 f"**{c.verdict}**", c.reason)) + " |"
        )  # fmt: skip
    lines += ["", "## Scenarios and figures", ""]
    for name, rec in records.items():
        lines += [
            f"### {rec['title']} (`hjb_paper/scenarios/{name}.toml`)",
            "",
            rec["description"],
            "",
        ]
        lines += ["| run | outcome | error energy | settling time (s) |", "|---|---|---|---|"]
        for label, run in rec["runs"].items():
            m = run["metrics"]
            ee, ts = _fmt(m.get("error_energy"), ".4g"), _fmt(m.get("settling_time"), ".3g")
            lines.append(f"| {label} | {_describe(run)} | {ee} | {ts} |")
        lines.append("")
        for fig in rec["figures"]:
            alt = fig.get("paper") or rec["title"]  # a figure of no paper figure: its title
            lines += [f"![{alt}]({figures_rel}/{fig['file']})", ""]
    if sweep_runs:
        from hjb_paper.weight_sweep import premise_weights

        premise = premise_weights(sweep_runs)
        used = sorted({(tuple(rec["q"]), rec["r"]) for rec in records.values()})
        agree = premise is not None and used == [(tuple(premise[1]), premise[2])]
        lines += [
            "Scenario weights "
            + ", ".join(f"Q = diag{q}, R = {r:g}" for q, r in used)
            + (
                ": the premise weights of the sweep."
                if agree
                else f": NOT the premise weights of the sweep ({premise[0]}, R = {premise[2]:g})."
                if premise
                else ": the sweep found no premise weights."
            ),
            "",
        ]
        lines += _sweep_section(sweep_runs, sweep_meta)
    lines += _lugre_section()
    lines += _method_section(records, cross_check)
    if slopes:
        lines += [
            "## HJB residual order at the scenario weights (`synth verify`)",
            "",
            "| controller | slopes of log\\|ρ\\| along the rays |",
            "|---|---|",
        ]
        lines += [f"| {k} | {', '.join(f'{v:.3f}' for v in s)} |" for k, s in slopes.items()]
        lines.append("")
    return "\n".join(lines) + "\n"


def verification_slopes(q, r) -> dict:
    """Residual slopes of the Al'brekht NOC3 and of eq. (19) at ``q``, ``r``, from a separate
    ``python -m synth verify`` process (sim never imports the symbolic stage).

    Raises
    ------
    RuntimeError
        The process failed.
    """
    from sim.provenance import REPOSITORY

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPOSITORY), env.get("PYTHONPATH")]))
    cmd = [sys.executable, "-m", "synth", "verify", "--q", ",".join(repr(float(v)) for v in q),
           "--r", repr(float(r)), "--degrees", "3", "--no-reference"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"synth verify failed: {last}")
    return eq19_slopes(proc.stdout)


def engine_cross_check(records: dict, scenario: str = "fig3_4_lqr_friction") -> dict | None:
    """Re-run the LQR/classic run of ``scenario`` on both engines and compare their outcomes
    (the scenarios and the sweep use ``engine="auto"``, i.e. the compiled kernel)."""
    from hjb_paper.scenarios import ScenarioError, load_scenario
    from hjb_paper.weight_sweep import classify
    from sim.simulate import simulate

    if scenario not in records:
        return None
    try:
        sc = load_scenario(records[scenario].get("path") or scenario)
    except ScenarioError:
        return None
    run = next((r for r in sc.runs() if r.friction == "classic"), None)
    if run is None:
        return None
    out = {"scenario": scenario, "run": run.label}
    traj = {}
    for engine in ("compiled", "reference"):
        kwargs = {**run.kwargs, "engine": engine}
        try:
            res = simulate(**kwargs)
        except ValueError:
            return None
        outcome = classify(res.status, res.metrics, res.x[-1])
        out[engine] = _describe({"outcome": outcome.__dict__})
        traj[engine] = res
    a, b = traj["compiled"], traj["reference"]
    n = min(len(a.t), len(b.t))
    out["max_dx"] = float(abs(a.x[:n, 0] - b.x[:n, 0]).max()) if n else float("nan")
    return out


def _link(path: Path, out: Path) -> str:
    """``path`` relative to the report ``out``'s folder, as a markdown link target."""
    return Path(os.path.relpath(path.resolve(), out.parent.resolve())).as_posix()


def appendix_sections(
    out: Path, roa_dirs=(), compensation=None, compensation_run=None
) -> list[str]:
    """Sections written by other commands: ``sim roa`` folders and ``sim compensate-report``.

    Missing inputs are reported in the text (the report says what it lacks) rather than
    silently left out.
    """
    lines: list[str] = []
    if roa_dirs:
        lines += ["## Region of attraction (`sim roa`)", ""]
        for folder in map(Path, roa_dirs):
            md, png = folder / "roa.md", folder / "roa.png"
            if not md.exists():
                lines += [
                    f"(missing: {md.as_posix()}; run `sim roa --out {folder.as_posix()}`)",
                    "",
                ]
                continue
            lines += [md.read_text(encoding="utf-8").rstrip(), ""]
            if png.exists():
                lines += [f"![region of attraction]({_link(png, out)})", ""]
    if compensation is not None:
        path = Path(compensation)
        if path.exists():
            lines += [path.read_text(encoding="utf-8").rstrip(), ""]
        else:
            lines += ["## Friction compensation (sections 4 and 5)", "",
                      f"(missing: {path.as_posix()}; run `sim compensate-report`)", ""]  # fmt: skip
    if compensation_run is not None:
        folder = Path(compensation_run)
        config = folder / "config.json"
        lines += ["### Figures 11-15 (`sim compensate`)", ""]
        if config.exists():
            lines += [
                f"Run folder `{folder.as_posix()}` (its `config.json` states the options).",
                "",
            ]
        from sim.compensators import FIGURES

        for name, caption in FIGURES:
            png = folder / name
            if png.exists():
                lines += [f"![{caption}]({_link(png, out)})", ""]
            else:
                lines += [f"({caption}: missing {png.as_posix()})", ""]
    return lines


def write_report(
    out,
    results_path,
    sweep_path=None,
    *,
    slopes=None,
    verify: bool = True,
    roa_dirs=(),
    compensation=None,
    compensation_run=None,
) -> Path:
    """Read the inputs, write the report to ``out`` atomically; return its path.

    ``slopes``: residual slopes to use; else, if ``verify``, from :func:`verification_slopes`
    at the weights of the eq. (19) scenario.

    Raises
    ------
    ValueError
        Missing or malformed inputs (nothing is written).
    """
    from hjb_paper.weight_sweep import load_sweep

    results_path = Path(results_path)
    try:
        records = json_loads(results_path.read_text(), str(results_path))["scenarios"]
    except OSError as exc:
        raise ValueError(
            f"cannot read {results_path}: {exc.strerror} (run 'sim figures')"
        ) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{results_path} is not a results file of 'sim figures' ({exc})") from None
    if not isinstance(records, dict) or not all(isinstance(r, dict) for r in records.values()):
        raise ValueError(f"{results_path}: 'scenarios' must map names to scenario records")
    sweep_runs, meta = ([], {}) if sweep_path is None else load_sweep(sweep_path)
    if slopes is None and verify:
        rec = records.get("eq19_controller") or next(iter(records.values()), None)
        if rec is not None:
            slopes = verification_slopes(rec["q"], rec["r"])
    out = Path(out)
    try:
        check = engine_cross_check(records)
        text = render_report(
            records, sweep_runs, meta, slopes, _link(results_path.parent, out), check
        )
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(
            f"{results_path}: a scenario record lacks what the report reads "
            f"({type(exc).__name__}: {exc}); rerun 'sim figures'"
        ) from None
    extra = appendix_sections(out, roa_dirs, compensation, compensation_run)
    if extra:
        text += "\n" + "\n".join(extra)
    return write_text(out, text)
