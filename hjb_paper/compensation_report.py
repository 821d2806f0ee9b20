"""The section-4/5 comparison: method x controller -> physical and signal amplitude.

    from hjb_paper.compensation_report import comparison, comparison_markdown, write_report
    rows = comparison(controllers=("lqr", "noc3"), q=(100, 1, 1, 1), r=1.0, t_final=120)
    text = comparison_markdown(rows)          # markdown section, for docs/report.md
    write_report("docs/compensation.md")      # runs and writes it (sim compensate-report)

Against the paper's claims: the limit cycle amplitude falls from 0.02 m to 0.00005 m with NOC
and to 0.0001 m with LQR (reference [1]), "50 percent improvement". The verdict
(:func:`assess`, :func:`verdict_text`) is computed from the rows: it compares the *physical*
amplitude (true cart position) with the *signal* amplitude (the modified position ``X + SNS``),
the two readings of the missing Fig. 10 (NOTES.md), against the thresholds
:data:`SIGNAL_FACTOR`, :data:`UNCHANGED_FACTOR`, :data:`REMOVAL_FRACTION` and
:data:`IMPROVEMENT_RATIO`.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

from hjb_paper.defaults import COMPENSATION_Q, COMPENSATION_R, PAPER_X0
from sim.atomic import SIMULATION, json_text, write_text

__all__ = [
    "PAPER",
    "VARIANTS",
    "Assessment",
    "Row",
    "assess",
    "comparison",
    "comparison_markdown",
    "verdict_text",
    "write_report",
]

#: The paper's figures (m): uncompensated, compensated with NOC, compensated with LQR ([1]).
PAPER = {"uncompensated": 0.02, "noc3": 5e-5, "lqr": 1e-4}

#: (label, method, options, needs a friction model?, note).
VARIANTS = (
    ("none", "none", {}, "-", "no compensation"),
    (
        "anc-signal (SNS fed to controller)",
        "anc-signal",
        {},
        "no (nominal plant run)",
        "the paper's modified position X + SNS replaces X in the feedback",
    ),
    (
        "anc-signal (signal only)",
        "anc-signal",
        {"feed_controller": False},
        "no (nominal plant run)",
        "X + SNS formed and reported; the loop is untouched",
    ),
    (
        "anc-force (filtered-x, re-identified)",
        "anc-force",
        {},
        "no (nominal loop response)",
        "cancelling force at the identified frequencies",
    ),
    ("coulomb-ff", "coulomb-ff", {"error": 0.0}, "yes (Fc, Fv)", "true parameters"),
    ("coulomb-ff +20 %", "coulomb-ff", {"error": 0.2}, "yes (Fc, Fv)", "parameters 1.2x"),
    ("coulomb-ff -20 %", "coulomb-ff", {"error": -0.2}, "yes (Fc, Fv)", "parameters 0.8x"),
    ("lugre-observer", "lugre-observer", {"error": 0.0}, "yes (LuGre)", "true parameters"),
    (
        "lugre-observer +20 %",
        "lugre-observer",
        {"error": 0.2},
        "yes (LuGre)",
        "Fc, Fs, sigma0, sigma1, Fv 1.2x",
    ),
    (
        "lugre-observer -20 %",
        "lugre-observer",
        {"error": -0.2},
        "yes (LuGre)",
        "Fc, Fs, sigma0, sigma1, Fv 0.8x",
    ),
    ("dob", "dob", {}, "no (nominal plant)", "disturbance observer, 100 rad/s"),
)


@dataclass(frozen=True)
class Row:
    """One cell group of the table."""

    label: str
    method: str
    controller: str
    status: str
    physical_amplitude: float
    signal_amplitude: float | None
    needs_model: str
    notes: str


def _compensate(task):
    """The factory: the compensated run of one task, or the ValueError that refused it."""
    label, method, opts, needs, note, controller, common = task
    from sim.compensators.experiment import compensate

    try:
        return compensate(method, controller, **opts, **common)
    except ValueError as exc:
        return exc


def _row(index: int, task, run) -> Row:
    """The metric: one row; a variant that cannot run on these inputs is a row saying why
    (status ``not run``, amplitudes NaN), not an exception: the table states what it lacks."""
    label, method, opts, needs, note, controller, common = task
    if isinstance(run, ValueError):
        return Row(label, method, controller, "not run", math.nan, None, needs, f"{note}; {run}")
    extra = ""
    if method == "anc-signal":
        extra = f"; N + SNS {run.metrics()['cancellation_residual']:.2g} m"
    if run.history:
        extra += "; frequencies " + " -> ".join(
            f"{h['residual_peak']:.3g} Hz" for h in run.history if h["residual_peak"]
        )
    return Row(
        label,
        method,
        controller,
        run.result.status,
        run.physical_amplitude,
        run.signal_amplitude,
        needs,
        note + extra,
    )


def comparison(
    controllers=("lqr", "noc3"),
    *,
    q=COMPENSATION_Q,
    r=COMPENSATION_R,
    t_final=120.0,
    x0=PAPER_X0,
    friction="lugre",
    jobs=0,
    variants=VARIANTS,
    output_step=0.005,
) -> list[Row]:
    """Run every variant on every controller (a :class:`sim.study.Study` of the listed
    tasks, in parallel processes when ``jobs != 1``)."""
    from sim.study import Listed, Study, run_study

    common = dict(
        friction=friction,
        x0=tuple(x0),
        t_final=float(t_final),
        q=tuple(q),
        r=float(r),
        output_step=output_step,
    )
    from sim.simulate import prepare

    for c in controllers:  # bad inputs fail here, once, before any run (ValueError)
        prepare(c, **common)
    tasks = tuple((*v, c, common) for c in controllers for v in variants)
    jobs = min(8, len(tasks), os.cpu_count() or 1) if jobs == 0 else int(jobs)
    return run_study(Study(Listed(tasks), _compensate, _row), workers=jobs, chunk=1)


def _m(v) -> str:
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "n/a"
    return f"{v:.2g}"


def _ratio(a, b) -> float | None:
    """``a / b``, or None when either is missing or non-finite or ``b`` is not > 0."""
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return None
    return a / b


def _factor(v) -> str:
    """A factor for the text: "160", "1.9", "0.94"; "n/a" when not measured."""
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v:.0f}" if v >= 100 else f"{v:.2g}"


def _x(v) -> str:
    """A factor for the text ("x 12", "x 0.5") or "n/a"."""
    return "n/a" if v is None else f"x {_factor(v)}"


#: A reduction "by an order of magnitude": the uncompensated amplitude over the compensated one.
SIGNAL_FACTOR = 10.0
#: Physical amplitude changed by less than this factor either way counts as unchanged.
UNCHANGED_FACTOR = 1.5
#: A method removes the physical limit cycle when its amplitude is at most this share of the
#: uncompensated one (a run that did not end with status ``ok`` never counts).
REMOVAL_FRACTION = 0.1
#: "50 percent improvement" of NOC over LQR: amplitude ratio NOC / LQR at most 0.5, accepted
#: within a third (<= 2/3).
IMPROVEMENT_RATIO = 2.0 / 3.0

_SIGNAL_ONLY = "anc-signal (signal only)"
_FED = "anc-signal (SNS fed to controller)"
_FORCE = "anc-force (filtered-x, re-identified)"


@dataclass(frozen=True)
class Assessment:
    """The verdict's numbers (:func:`assess`), per controller and NOC against LQR.

    ``signal_factor`` / ``physical_factor``: uncompensated physical amplitude over the
    signal-only ANC row's signal / physical amplitude. ``fed_ratio`` / ``force_ratio``:
    physical amplitude of the fed ANC / cancelling-force row over the uncompensated one.
    ``removed``: ``(controller, label, amplitude, share of uncompensated)`` of every row that
    brings the physical amplitude to at most :data:`REMOVAL_FRACTION` of the uncompensated one.
    ``acting_factor``: uncompensated physical amplitude over the smallest physical amplitude
    of the rows whose SNS acts on the loop (fed ANC, cancelling force) and that ended ``ok``:
    the physical reading of the paper's claim. ``noc_lqr_signal`` / ``noc_lqr_physical``:
    NOC / LQR amplitude ratios of the signal-only ANC row (the paper's 0.00005 vs 0.0001 m).
    ``verdict``: ``physical`` (every controller's acting factor at least
    :data:`SIGNAL_FACTOR`), else ``signal only`` (the signal-only row's signal factor at least
    that, its cart unchanged), else ``not reproduced``; ``no data`` without rows to compare.
    """

    signal_factor: dict
    physical_factor: dict
    fed_ratio: dict
    force_ratio: dict
    acting_factor: dict
    removed: list
    noc: str | None
    noc_lqr_signal: float | None
    noc_lqr_physical: float | None
    verdict: str


def _get(rows, ctrl, label):
    return next((x for x in rows if x.controller == ctrl and x.label == label), None)


def _amp(row, attr="physical_amplitude"):
    return None if row is None else getattr(row, attr)


def assess(rows) -> Assessment:
    """The verdict's figures computed from ``rows`` (missing rows give None entries)."""
    controllers = list(dict.fromkeys(row.controller for row in rows))
    signal, physical, fed, force, acting = {}, {}, {}, {}, {}
    removed = []
    for c in controllers:
        base = _amp(_get(rows, c, "none"))
        sig = _get(rows, c, _SIGNAL_ONLY)
        signal[c] = _ratio(base, _amp(sig, "signal_amplitude"))
        physical[c] = _ratio(base, _amp(sig))
        fed[c] = _ratio(_amp(_get(rows, c, _FED)), base)
        force[c] = _ratio(_amp(_get(rows, c, _FORCE)), base)
        acts = [_get(rows, c, label) for label in (_FED, _FORCE)]
        factors = [_ratio(base, row.physical_amplitude) for row in acts if _ok(row)]
        acting[c] = max((f for f in factors if f is not None), default=None)
        for row in rows:
            if row.controller != c or row.method == "none" or row.status != "ok":
                continue
            share = _ratio(row.physical_amplitude, base)
            if share is not None and share <= REMOVAL_FRACTION:
                removed.append((c, row.label, row.physical_amplitude, share))
    noc = next((c for c in ("noc3", "noc5") if c in controllers), None)
    noc = noc or next((c for c in controllers if c.startswith("noc")), None)
    lqr_sig = _get(rows, "lqr", _SIGNAL_ONLY)
    noc_sig = None if noc is None else _get(rows, noc, _SIGNAL_ONLY)
    ratio_signal = _ratio(_amp(noc_sig, "signal_amplitude"), _amp(lqr_sig, "signal_amplitude"))
    ratio_physical = _ratio(_amp(noc_sig), _amp(lqr_sig))
    tested = [c for c in controllers if signal[c] is not None and physical[c] is not None]
    if not tested:
        verdict = "no data"
    elif all(acting[c] is not None and acting[c] >= SIGNAL_FACTOR for c in tested):
        verdict = "physical"
    elif all(
        signal[c] >= SIGNAL_FACTOR and 1 / UNCHANGED_FACTOR < physical[c] < UNCHANGED_FACTOR
        for c in tested
    ):
        verdict = "signal only"
    else:
        verdict = "not reproduced"
    return Assessment(signal, physical, fed, force, acting, removed, noc, ratio_signal,
                      ratio_physical, verdict)  # fmt: skip


def _ok(row) -> bool:
    return row is not None and row.status == "ok"


def _change(ratio) -> str:
    if ratio is None:
        return "not measured"
    if ratio >= UNCHANGED_FACTOR:
        return f"larger ({_x(ratio)})"
    if ratio <= 1 / UNCHANGED_FACTOR:
        return f"smaller ({_x(ratio)})"
    return f"about unchanged ({_x(ratio)})"


def verdict_text(rows) -> str:
    """The verdict paragraph, every statement computed by :func:`assess` from ``rows``."""
    a = assess(rows)
    tested = [c for c in a.signal_factor if a.signal_factor[c] is not None]

    def span(d):
        vals = [d[c] for c in tested if d[c] is not None]
        if not vals:
            return "n/a"
        lo, hi = min(vals), max(vals)
        if math.isclose(lo, hi, rel_tol=0.05):
            return _factor(lo)
        return f"{_factor(lo)}-{_factor(hi)}"

    head = {
        "signal only": "**Verdict: the paper's 0.02 m -> 0.00005 m is reproduced only as a "
        f"signal-level reduction.** The modified position X + SNS is smaller than the "
        f"uncompensated amplitude by a factor {span(a.signal_factor)} (at least "
        f"{SIGNAL_FACTOR:g} needed), while the cart's own amplitude, uncompensated over "
        f"compensated, is {span(a.physical_factor)} (within a factor {UNCHANGED_FACTOR:g} of 1: "
        "unchanged): the "
        "estimator of eq. (26) fits N, but that reading does not act on the cart.",
        "physical": "**Verdict: ANC reduces the physical limit cycle.** With the SNS acting "
        "on the loop (fed to the controller or as a cancelling force) the cart's amplitude "
        f"falls by a factor {span(a.acting_factor)} (at least {SIGNAL_FACTOR:g}); the signal "
        f"X + SNS of the signal-only ANC by {span(a.signal_factor)}.",
        "not reproduced": "**Verdict: the paper's reduction is not reproduced.** Signal-only "
        f"ANC: signal factor {span(a.signal_factor)}, physical factor "
        f"{span(a.physical_factor)}; with the SNS acting on the loop: physical factor "
        f"{span(a.acting_factor)} (needed: a factor {SIGNAL_FACTOR:g} on the cart with the SNS "
        f"acting, or on the signal with the cart within {UNCHANGED_FACTOR:g} of unchanged).",
        "no data": "**Verdict: not tested.** No uncompensated and signal-only ANC rows with "
        "finite amplitudes to compare.",
    }[a.verdict]
    parts = [head]

    def changes(label, ratios):
        out = []
        for c, v in ratios.items():
            row = _get(rows, c, label)
            if row is not None and row.status != "ok" and row.status != "not run":
                out.append(f"{row.status} with {c}")  # e.g. the loop fell: no amplitude ratio
            elif v is not None:
                out.append(f"{_change(v)} with {c}")
        return out

    fed = changes(_FED, a.fed_ratio)
    if fed:
        parts.append("Feeding the modified position to the controller: physical motion "
                     + "; ".join(fed) + ".")  # fmt: skip
    force = changes(_FORCE, a.force_ratio)
    if force:
        parts.append("Cancelling force: physical motion " + "; ".join(force) + ".")
    if a.noc is None or (a.noc_lqr_signal is None and a.noc_lqr_physical is None):
        parts.append('The "50 percent improvement" of NOC over LQR is not tested (needs the '
                     "signal-only ANC rows of LQR and a NOC).")  # fmt: skip
    else:

        def holds(ratio):
            if ratio is None:
                return "n/a"
            ok = ratio <= IMPROVEMENT_RATIO
            return f"{ratio:.2g}, {'holds' if ok else 'does not hold'}"

        parts.append(
            f'The "50 percent improvement" of {a.noc.upper()} over LQR (amplitude ratio at most '
            f"{IMPROVEMENT_RATIO:.2g}): on the signal X + SNS ratio {holds(a.noc_lqr_signal)}; "
            f"on the cart ratio {holds(a.noc_lqr_physical)}."
        )
    if a.removed:
        listed = "; ".join(
            f"{label} with {c} ({_m(amp)} m, {100 * share:.2g} % of uncompensated)"
            for c, label, amp, share in a.removed
        )
        parts.append(
            f"Methods that bring the physical amplitude to at most {REMOVAL_FRACTION:.0%} of "
            f"the uncompensated one: {listed}."
        )
    else:
        parts.append(
            f"No method brings the physical amplitude to {REMOVAL_FRACTION:.0%} of the "
            "uncompensated one or below."
        )
    return " ".join(parts)


def _vector(values) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in values) + "]"


def comparison_markdown(
    rows,
    *,
    q=COMPENSATION_Q,
    r=COMPENSATION_R,
    t_final=120.0,
    x0=PAPER_X0,
    friction="lugre",
) -> str:
    """The section as markdown: table, paper's claims, verdict with the reason.

    ``q``, ``r``, ``t_final``, ``x0``, ``friction``: the options the rows were run with
    (as :func:`comparison`), stated in the header.
    """
    controllers = list(dict.fromkeys(row.controller for row in rows))
    lines = [
        "## Friction compensation (sections 4 and 5)",
        "",
        f"Friction `{friction}` (Table 2 parameters), x0 = {_vector(x0)}, "
        f"Q = diag({', '.join(f'{v:g}' for v in q)}), R = {r:g}, {t_final:g} s; amplitudes are "
        "half peak-to-peak over the second half of the run. *Physical*: the true cart position "
        "X. *Signal*: the modified position X + SNS (anc-signal only).",
        "",
        "| method | controller | status | physical amplitude (m) | signal amplitude (m) | "
        "needs a friction model? | notes |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row.label} | {row.controller} | {row.status} | {_m(row.physical_amplitude)} | "
            f"{_m(row.signal_amplitude)} | {row.needs_model} | {row.notes} |"
        )
    lines += [
        "",
        "Paper: 0.02 m without compensation; 0.00005 m with ANC and NOC, 0.0001 m with "
        'ANC and LQR ([1]); "50 percent improvement" of NOC over LQR.',
        "",
    ]
    verdicts = []
    for c in controllers:
        base = _get(rows, c, "none")
        sig = _get(rows, c, _SIGNAL_ONLY)
        fed = _get(rows, c, _FED)
        force = _get(rows, c, _FORCE)
        obs = _get(rows, c, "lugre-observer")
        dob = _get(rows, c, "dob")
        parts = [f"**{c}**: uncompensated {_m(_amp(base))} m"]
        if sig:
            factor = _ratio(_amp(base), sig.signal_amplitude)
            parts.append(
                f"signal-only ANC: X + SNS {_m(sig.signal_amplitude)} m "
                f"(factor {_factor(factor)} on the signal) while "
                f"the cart still moves {_m(sig.physical_amplitude)} m"
            )
        if fed:
            parts.append(f"SNS fed to the controller: physical {_m(fed.physical_amplitude)} m")
        if force:
            parts.append(f"cancelling force: physical {_m(force.physical_amplitude)} m")
        if obs:
            parts.append(f"LuGre observer: {_m(obs.physical_amplitude)} m")
        if dob:
            parts.append(f"DOB (no friction model): {_m(dob.physical_amplitude)} m")
        verdicts.append("; ".join(parts) + ".")
    lines += ["Measured:", ""] + [f"- {v}" for v in verdicts]
    lines += ["", verdict_text(rows)]
    return "\n".join(lines) + "\n"


def _as_written(row: Row) -> Row:
    """``row`` with its amplitudes as the documents carry them (:data:`sim.atomic.BY_KEY`:
    6 digits, 0 below the absolute tolerance), so that the table, the verdict and the JSON
    beside them say the same on any machine."""
    from dataclasses import replace

    from sim.atomic import BY_KEY

    def written(key, v):
        return v if v is None or not math.isfinite(v) else BY_KEY[key](v)

    return replace(
        row,
        physical_amplitude=written("physical_amplitude", row.physical_amplitude),
        signal_amplitude=written("signal_amplitude", row.signal_amplitude),
    )


def write_report(path, **options) -> list[Row]:
    """Run :func:`comparison` and write :func:`comparison_markdown` (and a JSON beside it)."""
    from pathlib import Path

    rows = [_as_written(row) for row in comparison(**options)]
    text = comparison_markdown(
        rows,
        q=options.get("q", COMPENSATION_Q),
        r=options.get("r", COMPENSATION_R),
        t_final=options.get("t_final", 120.0),
        x0=options.get("x0", PAPER_X0),
        friction=options.get("friction", "lugre"),
    )
    doc = json_text([asdict(r) for r in rows], SIMULATION, indent=2) + "\n"
    path = Path(path)
    write_text(path.with_suffix(".json"), doc)
    write_text(path, text)
    return rows
