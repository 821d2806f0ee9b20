"""Region of attraction: the initial states (theta0, thetadot0) each controller stabilises.

    from sim.roa import estimate
    result = estimate(["lqr", "noc3", "noc5"], "lugre", n_theta=41, n_thetadot=41)
    result.controllers["noc3"].theta_max, result.controllers["noc3"].fraction

Initial states ``x0 = [0, theta0, 0, thetadot0]`` (the cart at rest at the origin), run in the
compiled kernel (:mod:`sim.compiled`, ``method="auto"``: DOPRI5 unless the bristles are stiff) for
``t_final`` seconds, with a step budget
``max_steps`` (a polynomial law that escapes in finite time under LuGre friction drives the
explicit integrator into ever smaller steps; such a run ends as ``max_steps``, not stabilised).

**Stabilised** (:func:`stabilised`): the run reached ``t_final`` with status ``ok`` (it did not
fall, diverge or chatter), over its last quarter ``|theta| <= THETA_BOUND`` and ``|X| <=
X_BOUND``, and it passes the growth test, so an oscillation still growing visibly (or a slow
divergence) is not counted while a run converging to the origin and one settled on a bounded
friction limit cycle both are, whatever the cycle's phase at ``t_final``:

* If ``|theta| <= GROWTH_SLACK`` over the last quarter, the run has settled (it passes).
* Otherwise the period ``P`` of theta is estimated on the run after ``GROWTH_START * t_final``
  (:func:`oscillation_period`: :func:`sim.metrics.limit_cycle`'s period, also for a decaying
  or growing oscillation; NaN if theta is not periodic there), and the growth window is
  ``W = max(t_final / 8, PERIOD_MARGIN * P)`` (``t_final / 8`` if ``P`` is NaN;
  :func:`growth_window`): each window spans at least one whole period (plus a 10 % margin
  for the estimate), so a periodic theta has the same ``max |theta|`` in both.
* The test passes if ``max |theta|`` over the last ``W`` is at most ``GROWTH_RTOL`` times that
  over the ``W`` before plus ``GROWTH_SLACK``.
* Too short to judge: if the two windows do not fit after the transient (``2 W > (1 -
  GROWTH_START) t_final``, i.e. ``P > 0.34 t_final``), the run is **not** counted as
  stabilised (conservative): lengthen ``t_final`` to at least ``2.93 P``. Under LuGre at
  Q = I, R = 0.1 the stick-slip cycle's period is about 6.4 s (6.2-6.5 s measured on 20 s
  runs), which needs ``t_final >= 19 s``; the default of :func:`estimate` is 40 s.

A growth by more than ``GROWTH_RTOL`` (beyond the slack) from one window to the next fails,
so a cycle growing by 30 % a period does, while one decaying passes. Limits: a period longer
than ``(1 - GROWTH_START) t_final / 2`` cannot be measured on the run (``limit_cycle`` looks
at lags up to half the analysed part), so such a slow oscillation is judged on ``t_final / 8``
windows like a non-periodic run, and its verdict can depend on its phase; growth hidden under
a larger initial transient inside the earlier window is not seen.

Outputs of :func:`estimate`: the grid of outcomes, the fraction of the grid stabilised, and,
along the theta axis (``thetadot0 = 0``), ``theta_max``: the edge of the contiguous stabilised
interval ``[0, theta_max]`` containing 0 (:func:`theta_axis`). The stabilised set need not be
an interval along that axis (under LuGre friction NOC5 falls from ``theta0`` in about
1.415-1.46 rad but not from 1.465 at Q = I, R = 0.1, and from 1.27-1.34 at Q = diag(100, 1,
1, 1), R = 1), so a bisection on ``[0, theta_hi]`` alone could land beyond a hole. Instead
the axis is first scanned on a uniform grid from 0 with spacing at most ``scan_step``
(0.005 rad by default); the first unstabilised sample and the one before it bracket the edge,
and bisection refines it to ``bisection_tol`` inside that bracket only. A hole narrower than
the scan spacing can be missed; the resolution is recorded in the result and in ``roa.md``.
``theta_max_sampled`` is the largest stabilised ``theta0`` sampled anywhere on the axis
(above ``theta_max`` exactly when the set is not an interval there), and ``theta_max_grid``
the edge of the 2-D grid's run of stabilised cells from 0 along the axis, a coarser check.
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
from sim.study import Grid, Listed, Study, run_study

__all__ = [
    "MAX_GRID_POINTS",
    "GROWTH_RTOL",
    "GROWTH_SLACK",
    "GROWTH_START",
    "PERIOD_MARGIN",
    "THETA_BOUND",
    "TIMINGS",
    "X_BOUND",
    "AxisEstimate",
    "ControllerROA",
    "ROAResult",
    "axis_edge",
    "axis_samples",
    "bisect_edge",
    "check_axes",
    "estimate",
    "grid_hole_below_edge",
    "growth_window",
    "not_an_interval",
    "oscillation_period",
    "stabilised",
    "theta_axis",
    "write_outputs",
]

#: Largest |theta| (rad) over the last quarter of a stabilised run (a LuGre limit cycle of
#: the Q = diag(100, 1, 1, 1) LQR swings by about 0.08 rad).
THETA_BOUND = 0.15
#: Most cells of the (theta0, thetadot0) grid: 100 000 runs of 40 s, about 10 minutes of
#: compiled runs on 2 cores (the default 41 x 41 is 1 681).
MAX_GRID_POINTS = 100_000
#: Largest |X| (m) over the last quarter of a stabilised run.
X_BOUND = 2.0
#: Largest ratio of max |theta| in the last growth window to the window before (beyond the
#: slack).
GROWTH_RTOL = 1.1
#: Absolute slack (rad) of that test: the phase of a slowly decaying swing moves the maxima.
GROWTH_SLACK = 0.005
#: The growth windows lie after this fraction of ``t_final`` (the initial transient), and the
#: period of theta is estimated there.
GROWTH_START = 0.25
#: Each growth window spans at least this many times the estimated period of theta.
PERIOD_MARGIN = 1.1
#: The wall times of a run, in a file of their own beside roa.json (git-ignored in docs/:
#: they change on every run, the estimate does not).
TIMINGS = "timings.json"
TIMINGS_NOTE = "wall-clock seconds of this run: they change on every run (kept out of roa.json)"


def oscillation_period(t, theta, t_final: float) -> float:
    """Period (s) of ``theta`` after ``GROWTH_START * t_final``, or NaN if none is measured.

    :func:`sim.metrics.limit_cycle`'s ``period`` (mean-crossing intervals grouped by the
    autocorrelation's period), also for a decaying or growing oscillation; periods up to half
    the analysed part, ``(1 - GROWTH_START) t_final / 2``, can be found. The analysed part
    loses a few samples at its start so that its autocorrelation's FFT (2 N points) has a
    fast length (a 3001-sample part, 2 x 3001 points with 3001 prime, costs 4 times as much).
    """
    from scipy.fft import next_fast_len

    from sim.metrics import limit_cycle

    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    keep = np.flatnonzero(t >= GROWTH_START * t_final)
    n = keep.size
    while n > 8 and next_fast_len(2 * n) != 2 * n:
        n -= 1
    if n < 8:
        return math.nan
    ts, ys = t[keep[-n:]], theta[keep[-n:]]
    if not ts[-1] > ts[0]:
        return math.nan
    return float(limit_cycle(ts, ys, transient=0.0).period)


def growth_window(t, theta, t_final: float) -> float:
    """Length (s) of each window of the growth test: ``max(t_final / 8, PERIOD_MARGIN * P)``
    with ``P`` the :func:`oscillation_period` of theta (``t_final / 8`` if it is NaN)."""
    period = oscillation_period(t, theta, t_final)
    window = t_final / 8
    return max(window, PERIOD_MARGIN * period) if math.isfinite(period) else window


def stabilised(run, t_final: float, watch: int = 1, bounds=None) -> bool:
    """Whether a :class:`sim.compiled.CompiledRun` counts as stabilised (module docstring).

    ``run`` needs ``t``, ``x`` (one column per state), ``status`` and ``t_end``. ``watch``:
    the column of the growth test (the SIPC's theta, column 1); ``bounds``: ``((column,
    bound), ...)`` on ``max |x|`` over the last quarter (default the SIPC's ``|theta| <=
    THETA_BOUND``, ``|X| <= X_BOUND``). A run too short for two growth windows of a whole
    period each after ``GROWTH_START * t_final`` is not stabilised.
    """
    if run.status != "ok" or run.t_end < t_final * (1 - 1e-12):
        return False
    bounds = ((1, THETA_BOUND), (0, X_BOUND)) if bounds is None else bounds
    t, theta = run.t, run.x[:, watch]
    last = t >= 0.75 * t_final
    peak = np.abs(theta[last]).max()
    if not all(np.abs(run.x[last, k]).max() <= bound for k, bound in bounds):
        return False
    if peak <= GROWTH_SLACK:
        return True
    window = growth_window(t, theta, t_final)
    if 2 * window > (1 - GROWTH_START) * t_final * (1 + 1e-12):
        return False  # too short to judge growth over two whole periods
    late = t >= t_final - window
    before = (t >= t_final - 2 * window) & ~late
    if not (late.any() and before.any()):
        return False
    growth = np.abs(theta[late]).max() - GROWTH_RTOL * np.abs(theta[before]).max()
    return bool(growth <= GROWTH_SLACK)


#: The SIPC's axes, the default: the pendulum's angle and rate.
DEFAULT_AXES = ("theta", "thetadot")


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
    states: tuple = ("X", "theta", "Xdot", "thetadot")
    axes: tuple = DEFAULT_AXES
    watch: int = 1
    bounds: tuple = ((1, THETA_BOUND), (0, X_BOUND))
    #: "compiled" (the controller's closed-loop kernel) or "reference" (sim.simulate's
    #: engine, for a controller whose folder holds no kernel), and the plant's contacts.
    engine: str = "compiled"
    contacts: tuple = ("cart",)
    #: the kernel, resolved once per batch of runs (:class:`sim.compiled.KernelsOnce`)
    once: object = field(default_factory=_kernels_once, compare=False, repr=False)


def _run(job: _Job, point: dict):
    """The run from the state with the axes at ``point`` (``{axis: value}``), the other
    states at 0: in the compiled kernel, or in the reference engine, with the job's friction
    at each contact."""
    x0 = [float(point.get(name, 0.0)) for name in job.states]
    friction = _contact_friction(job)
    if job.engine == "reference":
        from sim.simulate import simulate

        return simulate(
            job.name, {c: model for c, (model, _) in friction.items()}, x0, job.t_final,
            friction_params={c: params for c, (_, params) in friction.items()},
            rtol=job.rtol, atol=job.atol, output_step=job.out_step, generated=job.folder,
            engine="reference",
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
    """Uniform samples ``0, h, 2h, ..., hi`` of the theta axis with spacing ``h <= step``."""
    if not (hi > 0 and step > 0):
        raise ValueError(f"need hi > 0 and step > 0, got hi = {hi}, step = {step}")
    return np.linspace(0.0, hi, math.ceil(hi / step * (1 - 1e-12)) + 1)


def bisect_edge(ok, lo: float, hi: float, tol: float) -> tuple[float, int]:
    """``(edge, runs)``: bisect ``[lo, hi]`` with ``ok(lo)`` true and ``ok(hi)`` false.

    Returns the last ``theta`` found with ``ok`` true (within ``tol`` of a change of ``ok``)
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
    """The stabilised set along the theta axis (``thetadot0 = 0``), from :func:`axis_edge`.

    Attributes
    ----------
    theta_max : float
        Edge of the contiguous stabilised interval ``[0, theta_max]`` (rad); NaN if
        ``theta0 = 0`` is not stabilised; the scan's end if every sample is stabilised.
    theta_max_sampled : float
        Largest stabilised ``theta0`` among the scan samples and the bisection points (rad);
        NaN if none is.
    runs : int
        Simulations used (scan and bisection).
    """

    theta_max: float
    theta_max_sampled: float
    runs: int


def axis_edge(samples, flags, ok, tol: float) -> AxisEstimate:
    """Edge of the stabilised run from ``samples[0] = 0``, given the scan ``flags``.

    Parameters
    ----------
    samples : array_like
        Increasing theta0 samples from 0 (:func:`axis_samples`).
    flags : array_like of bool
        Whether each sample is stabilised.
    ok : callable
        ``ok(theta0) -> bool``, the same predicate, for the bisection.
    tol : float
        Bisection tolerance (rad).

    Returns
    -------
    AxisEstimate
        The first unstabilised sample and the one before it bracket the edge; bisection
        refines it inside that bracket only, so stabilised theta0 beyond a hole do not count.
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


def theta_axis(job: _Job, hi: float, step: float, tol: float) -> AxisEstimate:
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
    the grid. area : that share times the grid's area (rad^2/s). theta_max : edge of the
    contiguous stabilised interval from 0 along thetadot0 = 0 (rad, :class:`AxisEstimate`).
    theta_max_sampled : largest stabilised theta0 sampled on that axis (rad).
    theta_max_grid : last stabilised grid theta0 >= 0 contiguous from 0 along thetadot0 = 0
    (rad), or None if the grid has no thetadot0 = 0 row or its first such cell is not
    stabilised. status_counts : ``{status: cells}``. stable : (n_thetadot, n_theta) booleans.
    seconds : wall time. axis_runs : simulations of the axis scan and bisection.
    engine : ``"compiled"`` (the controller's closed-loop kernel) or ``"reference"`` (its
    folder holds none); ``roa.json`` states it only for the latter (so its files read as
    before).
    """

    controller: str
    name: str
    fraction: float
    area: float
    theta_max: float
    theta_max_sampled: float
    theta_max_grid: float | None
    status_counts: dict
    stable: list
    seconds: float
    axis_runs: int
    engine: str = "compiled"


@dataclass(frozen=True)
class ROAResult:
    """:func:`estimate`'s result: the grid and one :class:`ControllerROA` per controller.

    ``theta0`` and ``thetadot0`` are the grid values of the first and second axis (``axes``,
    with their ``units``; ``thetadot0`` is empty for one axis), ``theta_max`` and its kin the
    edge along the first axis; in ``roa.json`` they are named after the axes (``theta0``,
    ``theta_max`` for the SIPC's ``theta``). ``theta_hi``, ``scan_step`` (the axis scan's
    spacing) and ``bisection_tol`` give the resolution of each controller's ``theta_max``.
    """

    friction: str
    q: list | None
    r: float | None
    t_final: float
    theta0: list
    thetadot0: list
    controllers: dict = field(default_factory=dict)
    definition: str = ""
    seconds: float = 0.0
    theta_hi: float = math.nan
    scan_step: float = math.nan
    bisection_tol: float = math.nan
    axes: tuple = DEFAULT_AXES
    units: tuple = ("rad", "rad/s")
    states: tuple = ("X", "theta", "Xdot", "thetadot")


def _axis_row(theta, thetadot, stable) -> tuple[np.ndarray, np.ndarray] | None:
    """Grid theta0 >= 0 (increasing) on the thetadot0 = 0 row and their flags, or None."""
    theta, thetadot = np.asarray(theta, dtype=float), np.asarray(thetadot, dtype=float)
    if thetadot.size == 0:  # one axis: its grid is the row
        thetadot = np.zeros(1)
    rows = np.flatnonzero(np.isclose(thetadot, 0.0))
    if rows.size == 0:
        return None
    row = np.asarray(stable, dtype=bool)[rows[0]]
    order = [j for j in np.argsort(theta) if theta[j] >= 0]
    return theta[order], row[order]


def _grid_edge(theta, thetadot, stable) -> float | None:
    axis = _axis_row(theta, thetadot, stable)
    if axis is None:
        return None
    samples, flags = axis
    holes = np.flatnonzero(~flags)
    end = holes[0] if holes.size else samples.size
    return float(samples[end - 1]) if end > 0 else None


def not_an_interval(c) -> bool:
    """True if the axis scan found stabilised theta0 beyond the contiguous edge ``theta_max``."""
    return math.isfinite(c.theta_max_sampled) and not (c.theta_max_sampled <= c.theta_max)


def grid_hole_below_edge(result: ROAResult, c) -> float | None:
    """An unstabilised grid theta0 in ``[0, theta_max)`` along thetadot0 = 0, or None.

    The axis scan saw no hole there, so the hole is narrower than the scan's spacing (or the
    runs are not reproducible): ``theta_max`` overstates the contiguous interval.
    """
    axis = _axis_row(result.theta0, result.thetadot0, c.stable)
    if axis is None or not math.isfinite(c.theta_max):
        return None
    samples, flags = axis
    inside = np.flatnonzero(~flags & (samples < c.theta_max))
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


def _bounds(states: tuple, axes: tuple) -> tuple:
    """``((column, bound), ...)`` of the stabilised test: the SIPC's ``|theta| <= THETA_BOUND``
    and ``|X| <= X_BOUND``; for another plant ``|first axis| <= THETA_BOUND``."""
    if set(DEFAULT_AXES) <= set(states) and "X" in states and axes[0] == "theta":
        return ((states.index("theta"), THETA_BOUND), (states.index("X"), X_BOUND))
    return ((states.index(axes[0]), THETA_BOUND),)


def estimate(
    controllers=("lqr", "noc3", "noc5"),
    friction="lugre",
    *,
    friction_params=None,
    q=None,
    r=None,
    axes=DEFAULT_AXES,
    ranges=None,
    counts=None,
    theta_range=(-1.2, 1.2),
    thetadot_range=(-3.0, 3.0),
    n_theta: int = 41,
    n_thetadot: int = 41,
    t_final: float = 40.0,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    out_step: float = 0.01,
    theta_hi: float = 1.5,
    scan_step: float = 0.005,
    bisection_tol: float = 1e-6,
    max_steps: int = 50_000,
    workers: int | None = None,
    generated=None,
) -> ROAResult:
    """Grid and first-axis estimates for each controller (module docstring).

    ``friction``: a model at every contact, or ``{contact: model}`` (the others none);
    ``friction_params``: ``{name: value}`` (every contact whose model has it) or ``{contact:
    {name: value}}`` (:func:`contact_friction`, as ``sim run`` takes them).
    ``axes``: one or two state names of the plant (default the SIPC's ``theta, thetadot``);
    the other states start at 0. ``ranges``: ``[(low, high), ...]`` per axis and ``counts``
    the grid points per axis; by default ``theta_range``, ``thetadot_range`` and
    ``n_theta``, ``n_thetadot`` (the first and second axis). The first axis ``[0, theta_hi]``
    (the second at 0) is scanned with spacing at most ``scan_step`` and the first edge
    bisected to ``bisection_tol`` (:func:`theta_axis`): ``theta_max`` is the edge of the
    contiguous stabilised interval from 0, to within the scan's spacing for holes narrower
    than it. ``t_final`` defaults to 40 s: the growth test needs ``t_final >= 2.93 P`` for a
    limit cycle of period ``P`` (module docstring), about 19 s for the ~6.4 s stick-slip cycle
    under LuGre at Q = I, R = 0.1.

    Raises
    ------
    ValueError
        Bad axes, ranges or counts, unknown controller or friction model.
    sim.artifacts.ArtifactError, sim.compiled.CompiledError
        A controller or its kernel cannot be made.
    """
    from sim.artifacts import load_controller
    from sim.compiled import load_kernel
    from sim.sweep import plant_names

    if not isinstance(friction, dict):  # a bad name fails before anything is synthesised
        friction = _check_model(str(friction).strip().lower())
    axes = tuple(axes)
    if not 1 <= len(axes) <= 2 or len(set(axes)) != len(axes):
        raise ValueError(f"axes: one or two different states, got {', '.join(axes) or 'none'}")
    ranges = [theta_range, thetadot_range][: len(axes)] if ranges is None else list(ranges)
    counts = [n_theta, n_thetadot][: len(axes)] if counts is None else list(counts)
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
    if not (t_final > 0 and 0 < theta_hi):
        raise ValueError("t_final and the axis scan's end must be > 0")
    if not (0 < scan_step <= theta_hi and 0 < bisection_tol < scan_step):
        raise ValueError("need 0 < bisection_tol < scan_step <= the axis scan's end")
    values = [np.linspace(a, b, n) for (a, b), n in zip(ranges, counts, strict=True)]
    theta = values[0]
    thetadot = values[1] if len(axes) == 2 else np.zeros(1)
    samples = axis_samples(theta_hi, scan_step)
    workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    estimates: dict[str, ControllerROA] = {}
    units: tuple = ()
    for controller in controllers:
        t0 = time.perf_counter()
        artifact = load_controller(controller, q, r, generated=generated)
        names = plant_names(artifact.folder)
        check_axes(names, axes)
        contacts = contact_friction(names, friction, friction_params)
        unit_of = dict(zip(names.states, names.units, strict=True))
        units = tuple(unit_of[a] for a in axes)
        engine = "reference"
        if (Path(artifact.folder) / f"{artifact.name}_closed_loop.c").is_file():
            load_kernel(artifact.name, artifact.folder, max_steps)
            engine = "compiled"
        job = _Job(
            artifact.name, str(artifact.folder), contacts, t_final, rtol, atol, out_step,
            max_steps, names.states, axes, names.states.index(axes[0]),
            _bounds(names.states, axes), engine, names.contacts,
        )  # fmt: skip
        flags = _scan(job, samples, workers)
        axis = axis_edge(samples, flags, functools.partial(_stabilised_at, job), bisection_tol)
        grid = _grid_study(job, values)
        cells = run_study(grid, workers=workers)
        stable = np.array([s for _, s in cells]).reshape(thetadot.size, theta.size)
        status_counts: dict = {}
        for status, _ in cells:
            status_counts[status] = status_counts.get(status, 0) + 1
        area = math.prod(b - a for a, b in ranges)
        estimates[controller] = ControllerROA(
            controller=controller,
            name=artifact.name,
            fraction=float(stable.mean()),
            area=float(stable.mean() * area),
            theta_max=axis.theta_max,
            theta_max_sampled=axis.theta_max_sampled,
            theta_max_grid=_grid_edge(theta, thetadot, stable),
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
    return ROAResult(
        friction=friction_label(contacts),
        q=None if q is None else [float(v) for v in q],
        r=None if r is None else float(r),
        t_final=float(t_final),
        theta0=theta.tolist(),
        thetadot0=thetadot.tolist() if len(axes) == 2 else [],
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
        theta_hi=float(theta_hi),
        scan_step=float(samples[1] - samples[0]),
        bisection_tol=float(bisection_tol),
        axes=axes,
        units=units,
        states=names.states,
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
    grids = [(first, result.theta0)]
    if len(result.axes) == 2:
        grids.append((result.axes[1], result.thetadot0))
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
            f"Along the {first} axis ({other}), {first}0 in [0, {result.theta_hi:g}] {unit} is "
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
        edge = "–" if c.theta_max_grid is None else f"{c.theta_max_grid:.4f}"
        largest = (
            _degrees(c.theta_max, unit)
            if math.isfinite(c.theta_max)
            else f"– ({first}0 = 0 not stabilised)"
        )
        sampled = _degrees(c.theta_max_sampled, unit) if math.isfinite(c.theta_max_sampled) else "–"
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


def _named(key: str, axes: tuple) -> str:
    """A key of :class:`ROAResult` as ``roa.json`` names it, after the axes."""
    if key == "theta0":
        return f"{axes[0]}0"
    if key == "thetadot0" and len(axes) == 2:
        return f"{axes[1]}0"
    if key.startswith("theta_"):
        return f"{axes[0]}_{key[len('theta_') :]}"
    return key


def _document(result: ROAResult) -> dict:
    """``roa.json``'s content: :class:`ROAResult` with keys named after the axes, ``axes``
    stated only when they are not the SIPC's default (so its files read as before)."""
    doc = asdict(result)
    axes = tuple(doc.pop("axes"))
    doc.pop("units"), doc.pop("states")
    if len(axes) == 1:
        doc.pop("thetadot0")
    doc = {_named(k, axes): v for k, v in doc.items()}
    for name, c in doc["controllers"].items():
        if c["engine"] == "compiled":
            c.pop("engine")
        doc["controllers"][name] = {_named(k, axes): v for k, v in c.items()}
    if axes != DEFAULT_AXES:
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
        th = np.array(result.theta0)
        thd = np.array(result.thetadot0) if len(result.axes) == 2 else np.array([-0.5, 0.5])
        for ax, c in zip(axes[0], result.controllers.values(), strict=True):
            cells = np.array(c.stable, dtype=float)
            if len(result.axes) == 1:
                cells = np.repeat(cells, 2, axis=0)  # one row, drawn as a band
            ax.pcolormesh(th, thd, cells, cmap="Greens", vmin=0, vmax=1.4, shading="nearest")
            if math.isfinite(c.theta_max):
                ax.plot([-c.theta_max, c.theta_max], [0, 0], "k|-", lw=1.2,
                        label=f"contiguous {first}_max ±{c.theta_max:.3f} {result.units[0]}")  # fmt: skip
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
            for i, b in enumerate(result.thetadot0 or [None]):
                for j, a in enumerate(result.theta0):
                    cell = repr(float(a)) if b is None else f"{float(a)!r},{float(b)!r}"
                    fh.write(f"{c.controller},{cell},{str(c.stable[i][j]).lower()}\n")
    return paths
