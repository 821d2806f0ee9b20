"""Region of attraction: the initial states, over one or two of the plant's states (the axes),
each controller stabilises.

    from sim.roa import estimate
    result = estimate(["lqr", "noc3", "noc5"], "lugre", counts=[41, 41])
    result.axes                       # ("theta", "thetadot"): the SIPC's default axes
    result.controllers["noc3"].edge, result.controllers["noc3"].fraction

The axes are states of the plant named by the manifest (default :func:`default_axes`: the
state the failure predicate names and its rate, the SIPC's ``theta, thetadot``, the Furuta's
``alpha, alphadot``); the other states start at 0 (the SIPC: ``x0 = [0, theta0, 0,
thetadot0]``, the cart at rest at the origin). Each run is in the compiled kernel
(:mod:`sim.compiled`, ``method="auto"``: DOPRI5 unless the bristles are stiff) for
``t_final`` seconds, with a step budget ``max_steps`` (a polynomial law that escapes in finite
time under LuGre friction drives the explicit integrator into ever smaller steps; such a run
ends as ``max_steps``, not stabilised), or in the reference engine for a controller whose
folder holds no kernel.

**Stabilised** (:func:`stabilised`): the run reached ``t_final`` with status ``ok`` (it did not
fall by the plant's failure predicate, diverge or chatter), over its last quarter the watched
state ``w`` (the first axis) stays within :data:`SETTLED_BOUND` and every state whose unit
has a :data:`DRIFT_BOUNDS` entry within it (:func:`stability_bounds`; the SIPC: ``|theta| <=
0.15 rad`` and ``|X| <= 2.0 m``), and it passes the growth test on ``w``, so an oscillation
still growing visibly (or a slow divergence) is not counted while a run converging to the
origin and one settled on a bounded friction limit cycle both are, whatever the cycle's phase
at ``t_final``:

* If ``|w| <= GROWTH_SLACK`` over the last quarter, the run has settled (it passes).
* Otherwise the period ``P`` of ``w`` is estimated on the run after ``GROWTH_START * t_final``
  (:func:`oscillation_period`: :func:`sim.metrics.limit_cycle`'s period, also for a decaying
  or growing oscillation; NaN if ``w`` is not periodic there), and the growth window is
  ``W = max(t_final / 8, PERIOD_MARGIN * P)`` (``t_final / 8`` if ``P`` is NaN;
  :func:`growth_window`): each window spans at least one whole period (plus a 10 % margin
  for the estimate), so a periodic ``w`` has the same ``max |w|`` in both.
* The test passes if ``max |w|`` over the last ``W`` is at most ``GROWTH_RTOL`` times that
  over the ``W`` before plus ``GROWTH_SLACK``.
* Too short to judge: if the two windows do not fit after the transient (``2 W > (1 -
  GROWTH_START) t_final``, i.e. ``P > 0.34 t_final``), the run is **not** counted as
  stabilised (conservative): lengthen ``t_final`` to at least ``2.93 P``. Under LuGre at
  Q = I, R = 0.1 the SIPC's stick-slip cycle's period is about 6.4 s (6.2-6.5 s measured on
  20 s runs), which needs ``t_final >= 19 s``; the default of :func:`estimate` is 40 s.

A growth by more than ``GROWTH_RTOL`` (beyond the slack) from one window to the next fails,
so a cycle growing by 30 % a period does, while one decaying passes. Limits: a period longer
than ``(1 - GROWTH_START) t_final / 2`` cannot be measured on the run (``limit_cycle`` looks
at lags up to half the analysed part), so such a slow oscillation is judged on ``t_final / 8``
windows like a non-periodic run, and its verdict can depend on its phase; growth hidden under
a larger initial transient inside the earlier window is not seen.

Outputs of :func:`estimate`: the grid of outcomes, the fraction of the grid stabilised, and,
along the first axis (the second at 0), ``edge``: the edge of the contiguous stabilised
interval ``[0, edge]`` containing 0 (:func:`scan_first_axis`). The stabilised set need not
be an interval along that axis (the SIPC under LuGre friction: NOC5 falls from ``theta0`` in
about 1.415-1.46 rad but not from 1.465 at Q = I, R = 0.1, and from 1.27-1.34 at Q =
diag(100, 1, 1, 1), R = 1), so a bisection on ``[0, scan_end]`` alone could land beyond a
hole. Instead the axis is first scanned on a uniform grid from 0 with spacing at most
``scan_step`` (0.005 by default); the first unstabilised sample and the one before it
bracket the edge, and bisection refines it to ``bisection_tol`` inside that bracket only. A
hole narrower than the scan spacing can be missed; the resolution is recorded in the result
and in ``roa.md``. ``edge_sampled`` is the largest stabilised value sampled anywhere on the
axis (above ``edge`` exactly when the set is not an interval there), and ``edge_grid`` the
edge of the 2-D grid's run of stabilised cells from 0 along the axis, a coarser check. The
files name these after the first axis (:data:`AXIS_KEYS`: the SIPC's ``theta0``,
``theta_max``, ``theta_max_sampled``...).
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim.atomic import SIMULATION, json_text, replace_folder
from sim.defaults import ROA_RANGES
from sim.study import Grid, Listed, Study, run_study

__all__ = [
    "MAX_GRID_POINTS",
    "GROWTH_RTOL",
    "GROWTH_SLACK",
    "GROWTH_START",
    "PERIOD_MARGIN",
    "AXIS_KEYS",
    "DRIFT_BOUNDS",
    "RENAMED",
    "SETTLED_BOUND",
    "TIMINGS",
    "AxisEstimate",
    "ControllerROA",
    "ROAResult",
    "axis_edge",
    "axis_samples",
    "bisect_edge",
    "check_axes",
    "default_axes",
    "default_ranges",
    "estimate",
    "grid_hole_below_edge",
    "growth_window",
    "not_an_interval",
    "oscillation_period",
    "stabilised",
    "scan_first_axis",
    "stability_bounds",
    "write_outputs",
]

#: Largest ``|x|`` of the watched state (the first axis), in its own unit, over the last
#: quarter of a stabilised run (a LuGre limit cycle of the SIPC's Q = diag(100, 1, 1, 1) LQR
#: swings its pendulum by about 0.08 rad).
SETTLED_BOUND = 0.15
#: Most cells of the axes' grid: 100 000 runs of 40 s, about 10 minutes of
#: compiled runs on 2 cores (the default 41 x 41 is 1 681).
MAX_GRID_POINTS = 100_000
#: Largest ``|x|`` over the last quarter of a stabilised run of the plant's other
#: configuration states (:func:`sim.metrics.configuration`), by the manifest's unit: a
#: position in metres within 2 m (the SIPC's cart, the DIPC's). An angle has none: a
#: pendulum that falls fails the plant's failure predicate (status ``fell``), and an arm or
#: joint angle is free to settle anywhere; nor has a state of another unit.
DRIFT_BOUNDS = {"m": 2.0}
#: Largest ratio of max |w| in the last growth window to the window before (beyond the
#: slack).
GROWTH_RTOL = 1.1
#: Absolute slack (rad) of that test: the phase of a slowly decaying swing moves the maxima.
GROWTH_SLACK = 0.005
#: The growth windows lie after this fraction of ``t_final`` (the initial transient), and the
#: period of the watched state w is estimated there.
GROWTH_START = 0.25
#: Each growth window spans at least this many times the estimated period of the watched state w.
PERIOD_MARGIN = 1.1
#: The wall times of a run, in a file of their own beside roa.json (git-ignored in docs/:
#: they change on every run, the estimate does not).
TIMINGS = "timings.json"
TIMINGS_NOTE = "wall-clock seconds of this run: they change on every run (kept out of roa.json)"


def oscillation_period(t, signal, t_final: float) -> float:
    """Period (s) of ``signal`` after ``GROWTH_START * t_final``, or NaN if none is measured.

    :func:`sim.metrics.limit_cycle`'s ``period`` (mean-crossing intervals grouped by the
    autocorrelation's period), also for a decaying or growing oscillation; periods up to half
    the analysed part, ``(1 - GROWTH_START) t_final / 2``, can be found. The analysed part
    loses a few samples at its start so that its autocorrelation's FFT (2 N points) has a
    fast length (a 3001-sample part, 2 x 3001 points with 3001 prime, costs 4 times as much).
    """
    from scipy.fft import next_fast_len

    from sim.metrics import limit_cycle

    t = np.asarray(t, dtype=float)
    signal = np.asarray(signal, dtype=float)
    keep = np.flatnonzero(t >= GROWTH_START * t_final)
    n = keep.size
    while n > 8 and next_fast_len(2 * n) != 2 * n:
        n -= 1
    if n < 8:
        return math.nan
    ts, ys = t[keep[-n:]], signal[keep[-n:]]
    if not ts[-1] > ts[0]:
        return math.nan
    return float(limit_cycle(ts, ys, transient=0.0).period)


def growth_window(t, signal, t_final: float) -> float:
    """Length (s) of each window of the growth test: ``max(t_final / 8, PERIOD_MARGIN * P)``
    with ``P`` the :func:`oscillation_period` of signal (``t_final / 8`` if it is NaN)."""
    period = oscillation_period(t, signal, t_final)
    window = t_final / 8
    return max(window, PERIOD_MARGIN * period) if math.isfinite(period) else window


def stabilised(run, t_final: float, watch: int, bounds) -> bool:
    """Whether a :class:`sim.compiled.CompiledRun` counts as stabilised (module docstring).

    ``run`` needs ``t``, ``x`` (one column per state), ``status`` and ``t_end``. ``watch``:
    the column of the growth test (the first axis; the SIPC's theta is column 1);
    ``bounds``: ``((column, bound), ...)`` on ``max |x|`` over the last quarter
    (:func:`stability_bounds`). A run too short for two growth windows of a whole period each
    after ``GROWTH_START * t_final`` is not stabilised.
    """
    if run.status != "ok" or run.t_end < t_final * (1 - 1e-12):
        return False
    t, signal = run.t, run.x[:, watch]
    last = t >= 0.75 * t_final
    peak = np.abs(signal[last]).max()
    if not all(np.abs(run.x[last, k]).max() <= bound for k, bound in bounds):
        return False
    if peak <= GROWTH_SLACK:
        return True
    window = growth_window(t, signal, t_final)
    if 2 * window > (1 - GROWTH_START) * t_final * (1 + 1e-12):
        return False  # too short to judge growth over two whole periods
    late = t >= t_final - window
    before = (t >= t_final - 2 * window) & ~late
    if not (late.any() and before.any()):
        return False
    growth = np.abs(signal[late]).max() - GROWTH_RTOL * np.abs(signal[before]).max()
    return bool(growth <= GROWTH_SLACK)


def _kernels_once():
    from sim.compiled import KernelsOnce

    return KernelsOnce()


@dataclass(frozen=True)
class _Job:
    """One controller's runs: the kernel, the loop's settings and the plant's names.

    ``states``: the plant's state names; ``axes``: the states varied (the others start at
    0); ``watch``: index of the state of the growth test (the first axis); ``bounds``:
    ``((index, bound), ...)`` on ``max |x_i|`` over the last quarter."""

    name: str
    folder: str
    #: :func:`contact_friction`: ``((contact, model, ((parameter, value), ...)), ...)``
    friction: tuple
    t_final: float
    rtol: float
    atol: float
    out_step: float
    max_steps: int
    states: tuple
    axes: tuple
    watch: int
    bounds: tuple
    #: "compiled" (the controller's closed-loop kernel) or "reference" (sim.simulate's
    #: engine, for a controller whose folder holds no kernel), and the plant's contacts.
    engine: str
    contacts: tuple
    #: the kernel, resolved once per batch of runs (:class:`sim.compiled.KernelsOnce`)
    once: object = field(default_factory=_kernels_once, compare=False, repr=False)


def _run(job: _Job, point: dict):
    """The run from the state with the axes at ``point`` (``{axis: value}``), the other
    states at 0: in the compiled kernel, or in the reference engine, with the job's friction
    at each contact."""
    x0 = [float(point.get(name, 0.0)) for name in job.states]
    friction = _contact_friction(job)
    if job.engine == "reference":
        from sim.sweep import reference_simulation

        return reference_simulation(
            job.name, job.folder, friction, x0, job.t_final, rtol=job.rtol, atol=job.atol,
            output_step=job.out_step,
        )  # fmt: skip
    from sim.compiled import run_compiled

    return run_compiled(
        job.once(job.name, job.folder, job.max_steps),
        x0,
        t_final=job.t_final,
        friction=friction,
        rtol=job.rtol,
        atol=job.atol,
        output_step=job.out_step,
    )


def _contact_friction(job: _Job) -> dict:
    """``{contact: (model, {parameter: value})}`` of the job (:func:`contact_friction`)."""
    return {c: (model, dict(params)) for c, model, params in job.friction}


def _check_model(model: str) -> str:
    from sim.compiled import FRICTION_MODELS

    if model not in FRICTION_MODELS:
        raise ValueError(f"friction: expected one of {', '.join(FRICTION_MODELS)}, got {model!r}")
    return model


def contact_friction(names, friction, friction_params=None) -> tuple:
    """``((contact, model, ((parameter, value), ...)), ...)`` in the plant's contact order,
    checked, from ``friction`` (a model name at every contact, or ``{contact: model}``, the
    contacts not named with none) and ``friction_params`` as ``sim run`` takes them
    (:func:`sim.simulate.per_contact`). ``names``: :class:`sim.sweep.PlantNames`.

    Raises
    ------
    ValueError
        An unknown contact, model or parameter (one line).
    """
    from sim.friction import resolve
    from sim.simulate import per_contact

    if not isinstance(friction, dict):
        friction = dict.fromkeys(names.contacts, _check_model(str(friction).strip().lower()))
    out = []
    for contact, model, overrides in per_contact(names, friction, friction_params):
        model = _check_model(str(model).strip().lower())
        try:
            resolve(model, overrides)
        except ValueError as exc:
            raise ValueError(f"friction at contact {contact}: {exc}") from None
        out.append((contact, model, tuple((k, float(v)) for k, v in sorted(overrides.items()))))
    return tuple(out)


def friction_label(friction: tuple) -> str:
    """How the ROA's files name a :func:`contact_friction` setting: the model (``lugre``)
    when every contact has it without overrides, else ``arm=lugre(Fc=0.002), ...``."""
    models = {model for _, model, _ in friction}
    if len(models) == 1 and not any(params for _, _, params in friction):
        return models.pop()
    parts = []
    for contact, model, params in friction:
        extra = ", ".join(f"{k}={v:g}" for k, v in params)
        parts.append(f"{contact}={model}" + (f"({extra})" if extra else ""))
    return ", ".join(parts)


def _judged(job: _Job, run) -> bool:
    return stabilised(run, job.t_final, job.watch, job.bounds)


def _cell(job: _Job, index: int, point: dict, run) -> tuple[str, bool]:
    """The metric of a grid cell: ``(status, stabilised)``."""
    return run.status, _judged(job, run)


def _flag(job: _Job, index: int, point: dict, run) -> bool:
    """The metric of an axis sample: stabilised."""
    return _judged(job, run)


def _stabilised_at(job: _Job, value: float) -> bool:
    return _judged(job, _run(job, {job.axes[0]: float(value)}))


def _scan_study(job: _Job, values) -> Study:
    points = tuple({job.axes[0]: float(v)} for v in values)
    return Study(Listed(points), functools.partial(_run, job), functools.partial(_flag, job))


def _grid_study(job: _Job, values) -> Study:
    """Cells of the axes' grid, the first axis fastest (``values[k]``: axis ``k``'s)."""
    axes = tuple((name, tuple(v)) for name, v in zip(job.axes, values, strict=True))
    return Study(Grid(axes[::-1]), functools.partial(_run, job), functools.partial(_cell, job))


def _scan(job: _Job, values, workers: int = 1) -> list[bool]:
    study = _scan_study(job, values)
    return run_study(study, workers=workers, chunk=math.ceil(study.size / max(1, workers)))


def axis_samples(hi: float, step: float) -> np.ndarray:
    """Uniform samples ``0, h, 2h, ..., hi`` of the first axis with spacing ``h <= step``."""
    if not (hi > 0 and step > 0):
        raise ValueError(f"need hi > 0 and step > 0, got hi = {hi}, step = {step}")
    return np.linspace(0.0, hi, math.ceil(hi / step * (1 - 1e-12)) + 1)


def bisect_edge(ok, lo: float, hi: float, tol: float) -> tuple[float, int]:
    """``(edge, runs)``: bisect ``[lo, hi]`` with ``ok(lo)`` true and ``ok(hi)`` false.

    Returns the last point found with ``ok`` true (within ``tol`` of a change of ``ok``)
    and the number of calls of ``ok``. Only sound as the edge of a contiguous set when no
    change of ``ok`` other than the one sought lies in ``[lo, hi]``.
    """
    runs = 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        runs += 1
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo, runs


@dataclass(frozen=True)
class AxisEstimate:
    """The stabilised set along the first axis (the other states at 0), from
    :func:`axis_edge`.

    Attributes
    ----------
    edge : float
        Edge of the contiguous stabilised interval ``[0, edge]`` (the axis' unit); NaN if
        the axis at 0 is not stabilised; the scan's end if every sample is stabilised.
    edge_sampled : float
        Largest stabilised value among the scan samples and the bisection points; NaN if
        none is.
    runs : int
        Simulations used (scan and bisection).
    """

    edge: float
    edge_sampled: float
    runs: int

    def __getattr__(self, name: str):
        _renamed_attribute(type(self), name)


def axis_edge(samples, flags, ok, tol: float) -> AxisEstimate:
    """Edge of the stabilised run from ``samples[0] = 0``, given the scan ``flags``.

    Parameters
    ----------
    samples : array_like
        Increasing samples of the first axis from 0 (:func:`axis_samples`).
    flags : array_like of bool
        Whether each sample is stabilised.
    ok : callable
        ``ok(value) -> bool``, the same predicate, for the bisection.
    tol : float
        Bisection tolerance (the axis' unit).

    Returns
    -------
    AxisEstimate
        The first unstabilised sample and the one before it bracket the edge; bisection
        refines it inside that bracket only, so stabilised values beyond a hole do not count.
    """
    samples = np.asarray(samples, dtype=float)
    flags = np.asarray(flags, dtype=bool)
    sampled = float(samples[flags].max()) if flags.any() else math.nan
    runs = int(samples.size)
    if not flags[0]:
        return AxisEstimate(math.nan, sampled, runs)
    holes = np.flatnonzero(~flags)
    if holes.size == 0:
        return AxisEstimate(float(samples[-1]), sampled, runs)
    k = int(holes[0])
    edge, more = bisect_edge(ok, float(samples[k - 1]), float(samples[k]), tol)
    return AxisEstimate(float(edge), max(sampled, float(edge)), runs + more)


def scan_first_axis(job: _Job, hi: float, step: float, tol: float) -> AxisEstimate:
    """Scan ``[0, hi]`` of the first axis every ``step`` (at most) and bisect the first edge
    (:func:`axis_edge`)."""
    samples = axis_samples(hi, step)
    return axis_edge(samples, _scan(job, samples), functools.partial(_stabilised_at, job), tol)


@dataclass(frozen=True)
class ControllerROA:
    """One controller's estimate.

    Attributes
    ----------
    controller : requested name. name : kernel (``sipc_noc3``). fraction : stabilised share of
    the grid. area : that share times the grid's area (the axes' units multiplied). edge :
    edge of the contiguous stabilised interval from 0 along the first axis, the second at 0
    (:class:`AxisEstimate`). edge_sampled : largest stabilised value sampled on that axis.
    edge_grid : last stabilised grid value >= 0 of the first axis contiguous from 0 on the
    second axis' 0 row, or None if the grid has no such row or its first such cell is not
    stabilised. status_counts : ``{status: cells}``. stable : (second axis' points, first
    axis' points) booleans. seconds : wall time. axis_runs : simulations of the axis scan and
    bisection. engine : ``"compiled"`` (the controller's closed-loop kernel) or
    ``"reference"`` (its folder holds none); ``roa.json`` states it only for the latter.
    ``roa.json`` names ``edge`` and its kin after the first axis (the SIPC's ``theta_max``).
    """

    controller: str
    name: str
    fraction: float
    area: float
    edge: float
    edge_sampled: float
    edge_grid: float | None
    status_counts: dict
    stable: list
    seconds: float
    axis_runs: int
    engine: str = "compiled"

    def __getattr__(self, name: str):
        _renamed_attribute(type(self), name)


@dataclass(frozen=True)
class ROAResult:
    """:func:`estimate`'s result: the grid and one :class:`ControllerROA` per controller.

    ``first_values`` and ``second_values`` are the grid values of the first and second axis
    (``axes``, states of the plant ``states``, with their ``units``; ``second_values`` is
    empty for one axis), each controller's ``edge`` and its kin the edge along the first
    axis; ``roa.json`` names them after the axes (``theta0``, ``thetadot0``, ``theta_max``
    for the SIPC's ``theta, thetadot``). ``scan_end``, ``scan_step`` (the axis scan's
    spacing) and ``bisection_tol`` give the resolution of each controller's ``edge``.
    ``default_axes``: whether ``axes`` are the plant's default (:func:`default_axes`);
    ``roa.json`` states the axes only when they are not.
    """

    friction: str
    q: list | None
    r: float | None
    t_final: float
    first_values: list
    second_values: list
    controllers: dict = field(default_factory=dict)
    definition: str = ""
    seconds: float = 0.0
    scan_end: float = math.nan
    scan_step: float = math.nan
    bisection_tol: float = math.nan
    axes: tuple = ()
    units: tuple = ()
    states: tuple = ()
    default_axes: bool = False

    def __getattr__(self, name: str):
        _renamed_attribute(type(self), name)


def _axis_row(first, second, stable) -> tuple[np.ndarray, np.ndarray] | None:
    """Grid values >= 0 (increasing) of the first axis (``first``) on the row of the second
    (``second``) at 0 and their flags, or None."""
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    if second.size == 0:  # one axis: its grid is the row
        second = np.zeros(1)
    rows = np.flatnonzero(np.isclose(second, 0.0))
    if rows.size == 0:
        return None
    row = np.asarray(stable, dtype=bool)[rows[0]]
    order = [j for j in np.argsort(first) if first[j] >= 0]
    return first[order], row[order]


def _grid_edge(first, second, stable) -> float | None:
    axis = _axis_row(first, second, stable)
    if axis is None:
        return None
    samples, flags = axis
    holes = np.flatnonzero(~flags)
    end = holes[0] if holes.size else samples.size
    return float(samples[end - 1]) if end > 0 else None


def not_an_interval(c) -> bool:
    """True if the axis scan found stabilised values beyond the contiguous edge ``edge``."""
    return math.isfinite(c.edge_sampled) and not (c.edge_sampled <= c.edge)


def grid_hole_below_edge(result: ROAResult, c) -> float | None:
    """An unstabilised grid value in ``[0, edge)`` of the first axis (the second at 0), or
    None.

    The axis scan saw no hole there, so the hole is narrower than the scan's spacing (or the
    runs are not reproducible): ``edge`` overstates the contiguous interval.
    """
    axis = _axis_row(result.first_values, result.second_values, c.stable)
    if axis is None or not math.isfinite(c.edge):
        return None
    samples, flags = axis
    inside = np.flatnonzero(~flags & (samples < c.edge))
    return float(samples[inside[0]]) if inside.size else None


def check_axes(names, axes) -> None:
    """Raise ValueError unless ``axes`` are one or two different states of the plant
    ``names`` (:class:`sim.sweep.PlantNames`)."""
    axes = tuple(axes)
    if not 1 <= len(axes) <= 2 or len(set(axes)) != len(axes):
        raise ValueError(f"axes: one or two different states, got {', '.join(axes) or 'none'}")
    unknown = [a for a in axes if a not in names.states]
    if unknown:
        raise ValueError(
            f"axes: {names.name} has no state {', '.join(unknown)} "
            f"(states: {', '.join(names.states)})"
        )


def stability_bounds(names, axes) -> tuple:
    """``((column, bound), ...)`` of the stabilised test of the plant ``names``
    (:class:`sim.sweep.PlantNames`) over ``axes``, by the manifest's units: the first axis
    within :data:`SETTLED_BOUND`, then each other state whose unit has a
    :data:`DRIFT_BOUNDS` entry within it, in state order (the SIPC over ``theta``:
    ``|theta| <= 0.15``, ``|X| <= 2.0``; the Furuta: ``|alpha| <= 0.15`` only)."""
    watch = names.states.index(axes[0])
    units = names.units or ("",) * len(names.states)
    bounds = [(watch, SETTLED_BOUND)]
    for k, unit in enumerate(units):
        if k != watch and unit in DRIFT_BOUNDS:
            bounds.append((k, DRIFT_BOUNDS[unit]))
    return tuple(bounds)


#: Default grid range of an axis by its unit (:data:`sim.defaults.ROA_RANGES`).
RANGES = ROA_RANGES


def default_axes(names) -> tuple:
    """The axes when none are given, from the plant's manifest (``names``:
    :class:`sim.sweep.PlantNames`): the first state its failure predicate names
    (``Abs(theta) > pi/2``: ``theta``) and, in a state ``[q, qdot]`` of even length, that
    coordinate's rate half the state further on (``thetadot``).

    Raises
    ------
    ValueError
        No failure predicate naming a state (then ``axes`` must be given).
    """
    import re

    tokens = re.findall(r"[A-Za-z_][A-Za-z_0-9]*", names.failure or "")
    named = [t for t in dict.fromkeys(tokens) if t in names.states]
    if not named:
        raise ValueError(
            f"axes: give one or two states of {names.name} ({', '.join(names.states)}); "
            "its failure predicate names none to default to"
        )
    n, i = len(names.states), names.states.index(named[0])
    if n % 2 == 0 and i < n // 2:
        return (named[0], names.states[i + n // 2])
    return (named[0],)


def default_ranges(names, axes) -> list:
    """The grid range of each axis by its unit (:data:`RANGES`).

    Raises
    ------
    ValueError
        An axis of a unit without a default range (then ``ranges`` must be given).
    """
    unit_of = dict(zip(names.states, names.units or ("",) * len(names.states), strict=True))
    missing = [a for a in axes if unit_of[a] not in RANGES]
    if missing:
        raise ValueError(f"ranges: give one for {missing[0]} (no default range for its unit)")
    return [RANGES[unit_of[a]] for a in axes]


#: The keywords of :func:`estimate` and the attributes of its results before they were named
#: by axis (an old name raises one TypeError or AttributeError naming the new one).
RENAMED = {
    "theta_range": "ranges=[(low, high), ...] (one per axis)",
    "thetadot_range": "ranges=[(low, high), ...] (one per axis)",
    "n_theta": "counts=[n, ...] (one per axis)",
    "n_thetadot": "counts=[n, ...] (one per axis)",
    "theta_hi": "scan_end",
    "theta_max": "edge",
    "theta_max_sampled": "edge_sampled",
    "theta_max_grid": "edge_grid",
    "theta0": "first_values",
    "thetadot0": "second_values",
}


def _folder_key(folder) -> str:
    return str(Path(folder).resolve())


def _checked(names, axes, friction, friction_params) -> tuple:
    """``(names, contacts)`` of a folder's plant ``names`` (:class:`sim.sweep.PlantNames`):
    ``axes`` checked (:func:`check_axes`) and the friction resolved at its contacts
    (:func:`contact_friction`)."""
    check_axes(names, axes)
    return names, contact_friction(names, friction, friction_params)


def _renamed_attribute(cls, name: str):
    if name in RENAMED:
        raise AttributeError(f"{cls.__name__}.{name} was renamed: use {RENAMED[name]}")
    raise AttributeError(f"{cls.__name__!r} object has no attribute {name!r}")


def _refuse_renamed(kwargs: dict) -> None:
    for key in kwargs:
        if key in RENAMED:
            raise TypeError(f"estimate(): {key}= was renamed: write {RENAMED[key]}")
    if kwargs:
        raise TypeError(f"estimate() got an unexpected keyword argument {next(iter(kwargs))!r}")


def estimate(
    controllers=("lqr", "noc3", "noc5"),
    friction="lugre",
    *,
    friction_params=None,
    q=None,
    r=None,
    axes=None,
    ranges=None,
    counts=None,
    t_final: float = 40.0,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    out_step: float = 0.01,
    scan_end: float = 1.5,
    scan_step: float = 0.005,
    bisection_tol: float = 1e-6,
    max_steps: int = 50_000,
    workers: int | None = None,
    generated=None,
    **renamed,
) -> ROAResult:
    """Grid and first-axis estimates for each controller (module docstring).

    ``friction``: a model at every contact, or ``{contact: model}`` (the others none);
    ``friction_params``: ``{name: value}`` (every contact whose model has it) or ``{contact:
    {name: value}}`` (:func:`contact_friction`, as ``sim run`` takes them).
    ``axes``: one or two state names of the plant (default :func:`default_axes`, from the
    manifest's failure predicate: the SIPC's ``theta, thetadot``); the other states start at
    0. ``ranges``: ``[(low, high), ...]`` per axis (default by the axis' unit,
    :func:`default_ranges`) and ``counts`` the grid points per axis (41 each). The first
    axis ``[0, scan_end]`` (the second at 0) is scanned with spacing at most ``scan_step``
    and the first edge bisected to ``bisection_tol`` (:func:`scan_first_axis`): ``edge`` is
    the edge of the contiguous stabilised interval from 0, to within the scan's spacing for
    holes narrower than it. ``t_final`` defaults to 40 s: the growth test needs ``t_final >=
    2.93 P`` for a limit cycle of period ``P`` (module docstring), about 19 s for the ~6.4 s
    stick-slip cycle of the SIPC under LuGre at Q = I, R = 0.1. The keywords before they were
    named by axis (``theta_range``, ``n_theta``, ``theta_hi``, ...; :data:`RENAMED`) raise
    one TypeError naming the new ones.

    Raises
    ------
    ValueError
        Bad axes, ranges or counts, unknown controller or friction model.
    sim.artifacts.ArtifactError, sim.compiled.CompiledError
        A controller or its kernel cannot be made.
    """
    from sim.artifacts import generated_dir, load_controller
    from sim.compiled import load_kernel
    from sim.sweep import plant_names

    _refuse_renamed(renamed)
    if not isinstance(friction, dict):  # a bad name fails before the folder is read
        friction = _check_model(str(friction).strip().lower())
    plant = plant_names(generated)
    axes = default_axes(plant) if axes is None else tuple(axes)
    # the checks of a folder's plant, once per folder; the folder's own first, before
    # anything is synthesised (a controller synthesised on demand lives in another folder)
    home = _folder_key(generated_dir(generated))
    checked = {home: _checked(plant, axes, friction, friction_params)}
    ranges = default_ranges(plant, axes) if ranges is None else list(ranges)
    counts = [41] * len(axes) if counts is None else list(counts)
    if len(ranges) != len(axes) or len(counts) != len(axes):
        raise ValueError(f"need a range and a count per axis ({', '.join(axes)})")
    for name, (a, b) in zip(axes, ranges, strict=True):
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ValueError(f"{name} range: need low < high, got [{a}, {b}]")
    if min(counts) < 2:
        raise ValueError(f"grid needs >= 2 points per axis, got {' x '.join(map(str, counts))}")
    if math.prod(counts) > MAX_GRID_POINTS:
        raise ValueError(
            f"grid {' x '.join(map(str, counts))} has more than {MAX_GRID_POINTS} points "
            "(MAX_GRID_POINTS)"
        )
    if not (t_final > 0 and 0 < scan_end):
        raise ValueError("t_final and the axis scan's end must be > 0")
    if not (0 < scan_step <= scan_end and 0 < bisection_tol < scan_step):
        raise ValueError("need 0 < bisection_tol < scan_step <= the axis scan's end")
    values = [np.linspace(a, b, n) for (a, b), n in zip(ranges, counts, strict=True)]
    first = values[0]
    second = values[1] if len(axes) == 2 else np.zeros(1)
    samples = axis_samples(scan_end, scan_step)
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    estimates: dict[str, ControllerROA] = {}
    units: tuple = ()
    for controller in controllers:
        t0 = time.perf_counter()
        artifact = load_controller(controller, q, r, generated=generated)
        key = _folder_key(artifact.folder)
        if key not in checked:
            checked[key] = _checked(plant_names(artifact.folder), axes, friction, friction_params)
        names, contacts = checked[key]
        unit_of = dict(zip(names.states, names.units, strict=True))
        units = tuple(unit_of[a] for a in axes)
        engine = "reference"
        if (Path(artifact.folder) / f"{artifact.name}_closed_loop.c").is_file():
            load_kernel(artifact.name, artifact.folder, max_steps)
            engine = "compiled"
        job = _Job(
            artifact.name, str(artifact.folder), contacts, t_final, rtol, atol, out_step,
            max_steps, names.states, axes, names.states.index(axes[0]),
            stability_bounds(names, axes), engine, names.contacts,
        )  # fmt: skip
        flags = _scan(job, samples, workers)
        axis = axis_edge(samples, flags, functools.partial(_stabilised_at, job), bisection_tol)
        grid = _grid_study(job, values)
        cells = run_study(grid, workers=workers)
        stable = np.array([s for _, s in cells]).reshape(second.size, first.size)
        status_counts: dict = {}
        for status, _ in cells:
            status_counts[status] = status_counts.get(status, 0) + 1
        area = math.prod(b - a for a, b in ranges)
        estimates[controller] = ControllerROA(
            controller=controller,
            name=artifact.name,
            fraction=float(stable.mean()),
            area=float(stable.mean() * area),
            edge=axis.edge,
            edge_sampled=axis.edge_sampled,
            edge_grid=_grid_edge(first, second, stable),
            status_counts=status_counts,
            stable=stable.tolist(),
            seconds=time.perf_counter() - t0,
            axis_runs=axis.runs,
            engine=engine,
        )
    if not estimates:
        raise ValueError("controllers: none given")
    bounds = " and ".join(
        f"|{names.states[k]}| <= {bound} {unit_of[names.states[k]]}" for k, bound in job.bounds
    )
    watch = axes[0]
    unit = units[0] if units else ""
    try:
        plant_default = axes == default_axes(names)
    except ValueError:  # no failure predicate: no default axes
        plant_default = False
    return ROAResult(
        friction=friction_label(contacts),
        q=None if q is None else [float(v) for v in q],
        r=None if r is None else float(r),
        t_final=float(t_final),
        first_values=first.tolist(),
        second_values=second.tolist() if len(axes) == 2 else [],
        controllers=estimates,
        definition=(
            f"stabilised: status ok at t_final = {t_final:g} s, {bounds} over the last "
            f"quarter, and either |{watch}| <= {GROWTH_SLACK:g} {unit} there or max |{watch}| "
            f"over the last window W <= {GROWTH_RTOL} x that over the W before + "
            f"{GROWTH_SLACK:g} {unit}, with W = max(t_final/8, {PERIOD_MARGIN:g} x the period "
            f"of {watch} after {GROWTH_START:g} t_final) and both windows after "
            f"{GROWTH_START:g} t_final (else too short: not stabilised)"
        ),
        seconds=time.perf_counter() - start,
        scan_end=float(scan_end),
        scan_step=float(samples[1] - samples[0]),
        bisection_tol=float(bisection_tol),
        axes=axes,
        units=units,
        states=names.states,
        default_axes=plant_default,
    )


def _degrees(theta: float, unit: str = "rad") -> str:
    if unit != "rad":
        return f"{theta:.6f} {unit}"
    return f"{theta:.6f} rad ({math.degrees(theta):.2f}°)"


def _area_unit(units: tuple) -> str:
    """The unit of the grid's area: ``rad²/s`` for ``rad`` x ``rad/s``."""
    if len(units) == 1:
        return units[0]
    a, b = units
    if b == f"{a}/s":
        return f"{a}²/s"
    return f"{a}·{b}"


def _x0_text(result: ROAResult) -> str:
    return ", ".join(f"{s}0" if s in result.axes else "0" for s in result.states)


def _markdown(result: ROAResult) -> str:
    first = result.axes[0]
    unit = result.units[0]
    other = f"{result.axes[1]}0 = 0" if len(result.axes) == 2 else "the other states at 0"
    weights = "Q = I, R = 1 (generated set)"
    if result.q is not None or result.r is not None:
        q = result.q or [1] * len(result.states)
        weights = f"Q = diag({q}), R = {result.r if result.r else 1}"
    grids = [(first, result.first_values)]
    if len(result.axes) == 2:
        grids.append((result.axes[1], result.second_values))
    ranges = " x ".join(
        f"{name}0 in [{v[0]:g}, {v[-1]:g}] {u}"
        for (name, v), u in zip(grids, result.units, strict=True)
    )
    shape = " x ".join(str(len(v)) for _, v in grids)
    lines = [
        f"Region of attraction, friction `{result.friction}`, {weights}; initial states "
        f"x0 = ({_x0_text(result)}), {ranges}, {shape} grid, {result.t_final:g} s runs. "
        f"{result.definition[0].upper()}{result.definition[1:]}.",
        "",
    ]
    if math.isfinite(result.scan_step):
        lines += [
            f"Along the {first} axis ({other}), {first}0 in [0, {result.scan_end:g}] {unit} is "
            f"scanned every {result.scan_step:g} {unit} and the first edge bisected to "
            f"{result.bisection_tol:g} {unit}: {first}_max is the edge of the contiguous "
            f"stabilised interval [0, {first}_max] (a hole narrower than {result.scan_step:g} "
            f"{unit} can be missed); the largest stabilised {first}0 sampled anywhere on the "
            "axis is beside it.",
            "",
        ]
    lines += [
        f"| controller | stabilised share of the grid | area ({_area_unit(result.units)}) | "
        f"{first}_max (contiguous from 0, {other}) | largest stabilised {first}0 sampled | "
        f"grid edge along {first} | outcomes |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in result.controllers.values():
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(c.status_counts.items()))
        edge = "–" if c.edge_grid is None else f"{c.edge_grid:.4f}"
        largest = (
            _degrees(c.edge, unit) if math.isfinite(c.edge) else f"– ({first}0 = 0 not stabilised)"
        )
        sampled = _degrees(c.edge_sampled, unit) if math.isfinite(c.edge_sampled) else "–"
        lines.append(
            f"| {c.controller} | {c.fraction:.3f} | {c.area:.3f} | {largest} | {sampled} | "
            f"{edge} | {outcomes} |"
        )
    gaps = [c.controller for c in result.controllers.values() if not_an_interval(c)]
    if gaps:
        lines += [
            "",
            f"Not an interval ({', '.join(gaps)}): along the {first} axis some {first}0 past "
            f"an unstabilised one are stabilised again, up to the largest sampled; {first}_max "
            "is the edge of the contiguous interval containing 0.",
        ]
    holes = {
        c.controller: hole
        for c in result.controllers.values()
        if (hole := grid_hole_below_edge(result, c)) is not None
    }
    if holes:
        where = ", ".join(f"{k} at {first}0 = {v:g}" for k, v in holes.items())
        lines += [
            "",
            f"Caution ({where}): the grid has an unstabilised cell on the {first} axis below "
            f"{first}_max, a hole narrower than the scan's spacing that the scan missed, so "
            f"{first}_max overstates the contiguous interval there; the grid edge is the "
            "contiguous one at the grid's resolution.",
        ]
    lines += ["", f"Wall times: `{TIMINGS}` beside this file (they change on every run)."]
    return "\n".join(lines) + "\n"


def write_outputs(result: ROAResult, out) -> list[Path]:
    """``roa.json``, ``roa.md``, ``roa.png``, ``roa_grid.csv`` and :data:`TIMINGS` in ``out``
    (replaced as a whole, atomically); their paths. The floats of ``roa.json`` are written to
    :data:`sim.atomic.SIMULATION` digits, its wall times go to :data:`TIMINGS`."""
    out = Path(out)
    with replace_folder(out, "sim roa") as tmp:
        _write_files(result, tmp)
    return [out / name for name in ("roa.json", "roa.md", "roa.png", "roa_grid.csv", TIMINGS)]


#: How ``roa.json`` names the keys of :class:`ROAResult` and :class:`ControllerROA` that
#: belong to an axis: ``{key: (axis, suffix)}``, the file's key ``axes[axis] + suffix`` (the
#: SIPC's ``theta0``, ``theta_max``).
AXIS_KEYS = {
    "first_values": (0, "0"),
    "second_values": (1, "0"),
    "scan_end": (0, "_hi"),
    "edge": (0, "_max"),
    "edge_sampled": (0, "_max_sampled"),
    "edge_grid": (0, "_max_grid"),
}


def _named(key: str, axes: tuple) -> str:
    """A key of :class:`ROAResult` as ``roa.json`` names it, after the axes."""
    if key not in AXIS_KEYS:
        return key
    axis, suffix = AXIS_KEYS[key]
    return f"{axes[axis]}{suffix}"


def _document(result: ROAResult) -> dict:
    """``roa.json``'s content: :class:`ROAResult` with keys named after the axes, ``axes``
    stated only when they are not the plant's default (:func:`default_axes`)."""
    doc = asdict(result)
    axes = tuple(doc.pop("axes"))
    doc.pop("units"), doc.pop("states")
    default = doc.pop("default_axes")
    if len(axes) == 1:
        doc.pop("second_values")
    doc = {_named(k, axes): v for k, v in doc.items()}
    for name, c in doc["controllers"].items():
        if c["engine"] == "compiled":
            c.pop("engine")
        doc["controllers"][name] = {_named(k, axes): v for k, v in c.items()}
    if not default:
        doc = {"axes": list(axes), **doc}
    return doc


def _write_files(result: ROAResult, out: Path) -> list[Path]:
    from sim.plotting import figure
    from sim.provenance import versions

    first = result.axes[0]
    doc = _document(result)
    doc["versions"] = versions()
    # Wall times change on every run: timings.json, apart from what a run computes.
    timings = {"note": TIMINGS_NOTE, "seconds": doc.pop("seconds"), "controllers": {}}
    for name, c in doc["controllers"].items():
        timings["controllers"][name] = c.pop("seconds")
    paths = [out / "roa.json", out / "roa.md", out / "roa.png", out / "roa_grid.csv"]
    paths[0].write_text(json_text(doc, SIMULATION, indent=1) + "\n")
    paths[1].write_text(_markdown(result))
    (out / TIMINGS).write_text(json_text(timings, indent=1) + "\n")
    n = len(result.controllers)
    with figure(paths[2], dpi=110, figsize=(4.2 * n, 3.8)) as fig:
        axes = fig.subplots(1, n, squeeze=False, sharey=True)
        th = np.array(result.first_values)
        thd = np.array(result.second_values) if len(result.axes) == 2 else np.array([-0.5, 0.5])
        for ax, c in zip(axes[0], result.controllers.values(), strict=True):
            cells = np.array(c.stable, dtype=float)
            if len(result.axes) == 1:
                cells = np.repeat(cells, 2, axis=0)  # one row, drawn as a band
            ax.pcolormesh(th, thd, cells, cmap="Greens", vmin=0, vmax=1.4, shading="nearest")
            if math.isfinite(c.edge):
                ax.plot([-c.edge, c.edge], [0, 0], "k|-", lw=1.2,
                        label=f"contiguous {first}_max ±{c.edge:.3f} {result.units[0]}")  # fmt: skip
                ax.legend(loc="upper right", fontsize=8)
            ax.set_title(f"{c.controller}: {c.fraction:.0%} of grid")
            ax.set_xlabel(f"{first}0 ({result.units[0]})")
        if len(result.axes) == 2:
            axes[0][0].set_ylabel(f"{result.axes[1]}0 ({result.units[1]})")
        else:
            axes[0][0].set_yticks([])
        fig.suptitle(f"Stabilised initial states (green), friction {result.friction}")
        fig.tight_layout()
    names = [f"{a}0" for a in result.axes]
    with open(paths[3], "w") as fh:
        fh.write(f"controller,{','.join(names)},stabilised\n")
        for c in result.controllers.values():
            # plain decimals, the shortest repr that reads back as the same double
            for i, b in enumerate(result.second_values or [None]):
                for j, a in enumerate(result.first_values):
                    cell = repr(float(a)) if b is None else f"{float(a)!r},{float(b)!r}"
                    fh.write(f"{c.controller},{cell},{str(c.stable[i][j]).lower()}\n")
    return paths
