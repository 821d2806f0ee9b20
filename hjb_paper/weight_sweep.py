"""Sweep of the LQR weights Q, R: does the loop settle, fall, or show a limit cycle?

The paper never gives Q and R (NOTES.md), yet its claims (section 2C: "LQR ... limit cycle
behavior is emerged" under every friction model; section 3C: NOC removes it for the static
models) depend on them. This module measures, over a grid of weights, what each loop does, so
the scenarios can state weights chosen from a documented rule rather than by habit.

Grid (:data:`Q_GRID` x :data:`R_GRID`, Q = I, R = 1 among them): R over six decades, because
R sets the loop gain, and with it whether the Coulomb dead band is crossed (limit cycle) or the
frictionless-designed loop is overpowered by the viscous term (falls); four shapes of Q: the
identity, position-heavy ``diag(100,1,1,1)`` (a stiffer cart loop against the dead band),
angle-heavy ``diag(1,100,1,1)`` and ``diag(10,10,1,1)``. Each weight is run for the LQR and
the degree-3 Al'brekht NOC, under no friction and the classic, exponential and LuGre models
(Table 2), for both design models (frictionless, viscous), from the initial states of
Figs. 3-4 (theta0 = 0.2325) and Figs. 7-8 (theta0 = 0.4534); without friction also from
theta0 = 0.5232 (Figs. 5-6: the error energies of NOC and LQR).

Classification (:func:`classify`, from the run's status and :func:`sim.metrics.summary`):

- ``falls``: ``|theta|`` reached ``pi/2`` (with the time); ``diverged``/``chattering``/
  ``failed``: the integrator's status;
- ``limit cycle``: :func:`sim.metrics.limit_cycle` found a sustained oscillation of X in the
  second half of the record (amplitude = half peak-to-peak, period);
- ``settles``: X and theta end inside the settling band (``1e-3``) and stay there;
- ``rests off origin``: the cart has stopped (half peak-to-peak of X in the second half below
  :data:`REST_AMPLITUDE`) outside the band: stuck in the Coulomb dead band;
- ``still moving``: none of these by ``t_final``: not classified within the run (lengthen
  it), not a finding (see :data:`T_FINAL`).

Weight choice (:func:`premise_weights`): the weights at which the paper's premise holds, i.e.
the frictionless-designed LQR from theta0 = 0.2325 settles without friction and shows a limit
cycle under *every* friction model; among those, the one closest to Q = I, R = 1 in
``|log10|`` distance (the least departure from the generated default). The rule is applied to
the measured sweep, never to a paper figure.
"""

from __future__ import annotations

import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

from sim.study import Listed, Study, run_study
from synth.datafile import json_loads

__all__ = [
    "CONTROLLERS",
    "DESIGNS",
    "FRICTIONS",
    "OUTCOMES",
    "Q_GRID",
    "R_GRID",
    "REST_AMPLITUDE",
    "THETA0",
    "Outcome",
    "SweepRun",
    "classify",
    "default_points",
    "grid",
    "load_sweep",
    "premise_weights",
    "run_sweep",
    "study",
    "sweep_table",
    "write_sweep",
]

#: Shapes of Q (diagonals), by label.
Q_GRID = {
    "I": (1.0, 1.0, 1.0, 1.0),
    "diag(100,1,1,1)": (100.0, 1.0, 1.0, 1.0),
    "diag(1,100,1,1)": (1.0, 100.0, 1.0, 1.0),
    "diag(10,10,1,1)": (10.0, 10.0, 1.0, 1.0),
}
R_GRID = (10.0, 1.0, 0.1, 0.01, 0.001, 0.0001)
CONTROLLERS = ("lqr", "noc3")
FRICTIONS = ("none", "classic", "exponential", "lugre")
DESIGNS = ("frictionless", "viscous")
#: Initial angles (rad): Figs. 3-4 and Figs. 7-8 (NOTES.md).
THETA0 = (0.2325, 0.4534)
#: Initial angle of Figs. 5-6 (no friction: the NOC-against-LQR error energies).
THETA0_ENERGY = 0.5232
#: Run length (s): the limit-cycle test uses the second half, so periods up to 60 s show twice.
#: 60 s (two 8.6 s periods plus margin) had left 140 of the 864 cells unclassified ("still
#: moving"); at 240 s 108 of them are classified (48 limit cycles of 15-48 s periods, all of
#: the viscous design; 40 stops off the origin; 12 settlings; 8 falls at 60-70 s), 32 stay
#: unclassified (28 of the viscous design), and no other cell changes class.
T_FINAL = 240.0
#: Half peak-to-peak of X (m) below which a cart that is off the origin counts as at rest.
REST_AMPLITUDE = 1e-6
OUTCOMES = (
    "settles",
    "limit cycle",
    "falls",
    "rests off origin",
    "still moving",
    "diverged",
    "chattering",
    "failed",
)


@dataclass(frozen=True)
class Outcome:
    """What one run did: ``kind`` (one of :data:`OUTCOMES`) and its figures."""

    kind: str
    amplitude: float | None = None  # limit cycle: half peak-to-peak of X (m)
    period: float | None = None  # limit cycle (s)
    fall_time: float | None = None  # falls (s)
    final_x: float | None = None  # final |X| (m)

    def label(self) -> str:
        """Short text for a table cell: ``LC 0.097/3.54``, ``F 9.2``, ``S``, ``R 0.012``..."""
        if self.kind == "limit cycle":
            return f"LC {self.amplitude:.3g}/{self.period:.3g}"
        if self.kind == "falls":
            return f"F {self.fall_time:.3g}"
        if self.kind == "settles":
            return "S"
        if self.kind == "rests off origin":
            return f"R {self.final_x:.2g}"
        if self.kind == "still moving":
            return f"M {self.final_x:.2g}"
        return self.kind


def _get(d: dict, key: str):
    value = d.get(key)
    return None if value is None or not math.isfinite(float(value)) else float(value)


def classify(status: str, metrics: dict, final_state, *, band: float | None = None) -> Outcome:
    """Classify a run from its ``status``, its :func:`sim.metrics.summary` and final state.

    ``final_state`` is ``[X, theta, ...]`` at the last sample; ``band`` defaults to the
    metrics' ``settling_tolerance``. Pure: no simulation.
    """
    final_x = abs(float(final_state[0]))
    if status == "fell":
        return Outcome("falls", fall_time=_get(metrics, "time_of_fall"), final_x=final_x)
    if status != "ok":
        return Outcome(status if status in OUTCOMES else "failed", final_x=final_x)
    cycle = metrics.get("limit_cycle") or {}
    if cycle.get("present"):
        return Outcome(
            "limit cycle",
            amplitude=_get(cycle, "amplitude"),
            period=_get(cycle, "period"),
            final_x=final_x,
        )
    band = float(metrics.get("settling_tolerance", 1e-3)) if band is None else float(band)
    settling = metrics.get("settling_time")
    final_theta = abs(float(final_state[1]))
    if settling is not None and math.isfinite(settling) and max(final_x, final_theta) <= band:
        return Outcome("settles", final_x=final_x)
    amplitude = cycle.get("amplitude")
    if amplitude is not None and math.isfinite(amplitude) and amplitude <= REST_AMPLITUDE:
        return Outcome("rests off origin", amplitude=float(amplitude), final_x=final_x)
    return Outcome("still moving", amplitude=_get(cycle, "amplitude"), final_x=final_x)


@dataclass(frozen=True)
class SweepRun:
    """One point of the sweep and its outcome."""

    q_label: str
    q: tuple
    r: float
    controller: str
    friction: str
    design: str
    theta0: float
    outcome: Outcome
    error_energy: float | None = None
    engine: str | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["q"] = list(self.q)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SweepRun:
        return cls(**{**d, "q": tuple(d["q"]), "outcome": Outcome(**d["outcome"])})


def grid(
    q_grid=None, r_grid=R_GRID, controllers=CONTROLLERS, frictions=FRICTIONS, designs=DESIGNS,
    theta0=THETA0,
) -> list[dict]:  # fmt: skip
    """Every point of the sweep as keyword dicts (``q_label, q, r, controller, ...``)."""
    q_grid = Q_GRID if q_grid is None else q_grid
    return [
        dict(q_label=ql, q=tuple(q), r=float(r), controller=c, friction=f, design=d, theta0=th)
        for d in designs
        for ql, q in q_grid.items()
        for r in r_grid
        for c in controllers
        for th in theta0
        for f in frictions
    ]


def default_points(q_grid=None, r_grid=None) -> list[dict]:
    """The documented sweep: :func:`grid` (default ``Q_GRID`` x ``R_GRID``), plus the
    frictionless runs from :data:`THETA0_ENERGY` that the error-energy claim of Figs. 5-6
    needs."""
    weights = {"q_grid": q_grid, "r_grid": R_GRID if r_grid is None else r_grid}
    return grid(**weights) + grid(**weights, frictions=("none",), theta0=(THETA0_ENERGY,))


def _synthesize_one(key):
    """Make sure one controller is in the cache (a ``synth`` subprocess when it is not)."""
    from sim.artifacts import load_controller
    from sim.simulate import DESIGNS

    controller, q, r, design = key
    load_controller(controller, q, r, plant="sipc" + DESIGNS[design])  # the paper's SIPC
    return key


def _simulate(t_final: float, engine: str, point: dict):
    """The factory: the closed-loop run of one point."""
    from sim.simulate import simulate

    x0 = (0.0, point["theta0"], 0.0, 0.0)
    return simulate(
        point["controller"], point["friction"], x0, t_final,
        q=point["q"], r=point["r"], design=point["design"], engine=engine,
    )  # fmt: skip


def _outcome(index: int, point: dict, result) -> SweepRun:
    """The metric: the point and what its run did (:func:`classify`)."""
    final = result.x[-1] if len(result.x) else (0.0, point["theta0"], 0.0, 0.0)
    return SweepRun(
        **point,
        outcome=classify(result.status, result.metrics, final),
        error_energy=result.metrics.get("error_energy"),
        engine=result.config.get("solver", {}).get("engine"),
    )


def study(points: list[dict], t_final: float = T_FINAL, engine: str = "auto") -> Study:
    """The weight sweep as a :class:`sim.study.Study`: the listed points, their runs, their
    :class:`SweepRun` records."""
    return Study(Listed(tuple(points)), functools.partial(_simulate, t_final, engine), _outcome)


def run_sweep(
    points: list[dict],
    *,
    t_final: float = T_FINAL,
    engine: str = "auto",
    workers: int | None = None,
    progress=None,
) -> list[SweepRun]:
    """Run ``points`` (from :func:`grid`) in ``workers`` processes; results in input order.

    Controllers missing from ``generated/`` and the cache are synthesised first, each once
    (``workers`` concurrent ``synth`` processes). ``progress(done, total, what)`` is called
    after each step if given.
    """
    workers = max(1, workers or os.cpu_count() or 1)
    keys = sorted({(p["controller"], tuple(p["q"]), p["r"], p["design"]) for p in points})
    total = len(keys) + len(points)
    done = 0
    with ThreadPoolExecutor(workers) as pool:  # each is a subprocess: threads suffice
        for _ in pool.map(_synthesize_one, keys):
            done += 1
            if progress:
                progress(done, total, "synthesis")

    def simulated(n: int) -> None:
        nonlocal done
        done += n
        if progress:
            progress(done, total, "simulation")

    chunk = max(1, min(16, len(points) // (4 * workers) or 1))
    return run_study(
        study(points, t_final, engine), workers=workers, chunk=chunk, progress=simulated
    )


def premise_weights(runs: list[SweepRun], theta0: float = THETA0[0]):
    """``(q_label, q, r)`` chosen by the rule of the module docstring, or None.

    The premise: the frictionless-designed LQR from ``theta0`` settles without friction and
    shows a limit cycle under every other friction model in the sweep.
    """
    by_weight: dict[tuple, dict[str, str]] = {}
    for run in runs:
        if run.controller != "lqr" or run.design != "frictionless" or run.theta0 != theta0:
            continue
        by_weight.setdefault((run.q_label, tuple(run.q), run.r), {})[run.friction] = (
            run.outcome.kind
        )
    candidates = []
    for (label, q, r), kinds in by_weight.items():
        frictions = [f for f in kinds if f != "none"]
        if not frictions or kinds.get("none") != "settles":
            continue
        if all(kinds[f] == "limit cycle" for f in frictions):
            distance = sum(abs(math.log10(v)) for v in q if v > 0) + abs(math.log10(r))
            candidates.append((distance, label, q, r))
    if not candidates:
        return None
    _, label, q, r = min(candidates)
    return label, q, r


def sweep_table(runs: list[SweepRun], controller: str, design: str, theta0: float) -> list[list]:
    """Rows ``[Q, R, outcome label per friction]`` for one controller, design and theta0."""
    cells: dict[tuple, dict[str, str]] = {}
    order: list[tuple] = []
    for run in runs:
        if (run.controller, run.design, run.theta0) != (controller, design, theta0):
            continue
        key = (run.q_label, run.r)
        if key not in cells:
            cells[key] = {}
            order.append(key)
        cells[key][run.friction] = run.outcome.label()
    frictions = [f for f in FRICTIONS if any(f in c for c in cells.values())]
    return [[ql, f"{r:g}", *(cells[(ql, r)].get(f, "") for f in frictions)] for ql, r in order]


def write_sweep(path, runs: list[SweepRun], meta: dict) -> None:
    """Write the sweep as JSON, atomically (temporary file + rename), its floats to
    :data:`sim.atomic.SIMULATION` digits (simulation results)."""
    from sim.atomic import SIMULATION, json_text, write_text

    doc = {"meta": meta, "runs": [r.to_dict() for r in runs]}
    write_text(path, json_text(doc, SIMULATION, indent=1, sort_keys=True) + "\n")


def load_sweep(path) -> tuple[list[SweepRun], dict]:
    """``(runs, meta)`` of a file written by :func:`write_sweep`.

    Raises
    ------
    ValueError
        Missing or malformed file.
    """
    from pathlib import Path

    path = Path(path)
    try:
        doc = json_loads(path.read_text(), str(path))
        return [SweepRun.from_dict(d) for d in doc["runs"]], dict(doc["meta"])
    except OSError as exc:
        raise ValueError(
            f"cannot read sweep {path}: {exc.strerror} (run 'sim weight-sweep')"
        ) from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is not a weight sweep file ({exc})") from None
