"""Simulation of a plant whose slider rubs on the ground: true stick-slip, not chattering.

Method
------
Static models (:class:`~sim.friction.Classic`, :class:`~sim.friction.Exponential`, not
smoothed) are integrated as a hybrid system with three modes, after the friction element of
the Modelica Standard Library (``Modelica.Mechanics.Translational.Components.MassWithStopAndFriction``;
Otter, Elmqvist & Mattsson, "Hybrid modeling in Modelica based on the synchronous data flow
principle", CACSD 1999):

- ``FORWARD`` / ``BACKWARD`` (slipping): ``F = ±h(v) + Fv v`` with the sign fixed by the mode,
  ``h`` the sliding magnitude (``Fc``, or the Stribeck curve). Event: the slider velocity
  crosses zero in the direction that ends the mode (for a slip that starts from rest, after
  it got under way: not at its start, where v = 0 too).
- ``STUCK``: slider velocity is held at exactly 0 and its acceleration at exactly 0; the
  friction force is the one that keeps it there, ``F_req = u + a/b``, where the slider's
  acceleration is ``a(x) + b(x) (u - F)`` (affine in the applied force; ``a``, ``b`` from two
  evaluations of ``rhs``). Events: ``F_req`` crosses ``+limit`` (to ``FORWARD``) or
  ``-limit`` (to ``BACKWARD``), ``limit = friction.breakaway_force``.

Unlike Modelica there are no separate "start forward/backward" modes: a slip mode entered from
rest uses ``h(0)``, which equals ``limit`` for both models, so the acceleration grows from zero
continuously at breakaway. The exit event that fired fixes the direction of the new slip mode.

At a zero crossing, and whenever the slider is at rest, the next mode is ``STUCK`` if
``|F_req| < limit`` (strict, so that both exit events start strictly negative and fire when
crossed), otherwise slipping in the direction of ``F_req``. Piecewise inputs are integrated
segment by segment between the given ``breakpoints``, and the mode is re-decided at each
breakpoint, so no event has to locate an input jump. A run in which ``chatter_events`` mode
switches fall within ``chatter_window`` seconds stops with status ``"chattering"``.

Continuous models (dynamic LuGre and Dahl with the bristle state ``z`` appended to the plant
state, smoothed static models, Karnopp, no friction) are integrated directly; their ``mode``
is reported as ``CONTINUOUS``.

Defaults: ``rtol = 1e-9``, ``atol = 1e-12``; ``method = "DOP853"`` (explicit Runge-Kutta 8(5,3))
for the hybrid path, Karnopp and no friction; ``"LSODA"`` (automatic stiff/non-stiff switching)
for dynamic and smoothed models. Why LSODA: with Table 2 the LuGre pre-sliding mode of the
0.815 kg cart has eigenvalues -87.9 and -1.7 1/s, and the sliding bristle rate
``sigma0 |v| / h(v)`` is 140 1/s at 0.5 m/s (:func:`sim.friction.lugre_figures`), against the
pendulum's ~5 rad/s. Measured on the cart-pendulum under LQR from theta0 = 0.2325 (falls at
8.84 s): RK45 needs 2879 / 2412 / 2326 steps at rtol 1e-9 / 1e-6 / 1e-4 (stability-limited:
loosening the tolerance barely helps), LSODA 1949 / 886 / 496 and is the fastest at every
tolerance (0.19 s vs 0.66 s RK45, 1.2 s Radau at 1e-9). Smoothed models are stiff by
construction (``dF/dv = Fc / width``).

Statuses: ``"ok"`` (reached the end), ``"fell"`` (``stop(t, x)`` crossed zero upwards),
``"diverged"`` (non-finite state, or ``max |x_i|`` reached ``bound``), ``"chattering"``,
``"failed"`` (solver failure, or more than ``max_events`` mode switches).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.friction import Karnopp, NoFriction

__all__ = [
    "BACKWARD",
    "CONTINUOUS",
    "FORWARD",
    "STUCK",
    "StickSlipResult",
    "simulate",
]

BACKWARD = -1
STUCK = 0
FORWARD = 1
#: Mode reported by the continuous (non-switching) integration path.
CONTINUOUS = 2


@dataclass(frozen=True)
class StickSlipResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    t : (N,) times. Instants of mode switches and breakpoints appear twice: the left and the
        right limit (the state is continuous, mode and friction force may jump).
    x : (N, n) plant states, one row per time.
    z : (N,) bristle state of a dynamic model, else None.
    mode : (N,) int, ``FORWARD``, ``STUCK``, ``BACKWARD`` or ``CONTINUOUS``.
    friction : (N,) friction force ``F`` (the slider feels ``u - F``).
    status : ``"ok"``, ``"fell"``, ``"diverged"``, ``"chattering"`` or ``"failed"``.
    message : one line explaining the status.
    event_times : (K,) times of mode switches.
    method : integration method used.
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray | None
    mode: np.ndarray
    friction: np.ndarray
    status: str
    message: str
    event_times: np.ndarray
    method: str

    @property
    def n_events(self) -> int:
        """Number of mode switches."""
        return int(self.event_times.size)


class _Plant:
    """The plant with its slider, input and the affine split of the slider acceleration."""

    def __init__(self, rhs, u, position_index, velocity_index):
        self.rhs = rhs
        self._u = u if callable(u) else (lambda t, x, _u=float(u): _u)
        self.pi = position_index
        self.vi = velocity_index
        self.window = (-np.inf, np.inf)

    def segment(self, start, end):
        """Evaluate the input strictly inside ``(start, end)`` from now on.

        The integrator evaluates the right-hand side at the segment's ends; an input with a jump
        at a breakpoint must give its value from inside the segment there, whichever side of
        the jump the user's ``u`` assigns the breakpoint itself to.
        """
        self.window = (np.nextafter(start, np.inf), np.nextafter(end, -np.inf))

    def input(self, t, x):
        lo, hi = self.window
        return float(self._u(min(max(t, lo), hi), x))

    def xdot(self, t, x, applied):
        return np.asarray(self.rhs(t, x, applied), dtype=float)

    def affine(self, t, x):
        """``(a, b)``: slider acceleration ``a + b * applied``."""
        a = self.xdot(t, x, 0.0)[self.vi]
        b = self.xdot(t, x, 1.0)[self.vi] - a
        if not b > 0.0:
            raise ValueError(
                f"slider acceleration must increase with the applied force (b = {b!r} at t = {t})"
            )
        return a, b

    def sticking_force(self, t, x):
        """Friction that holds the slider at rest: ``F_req = u + a/b``."""
        a, b = self.affine(t, x)
        return self.input(t, x) + a / b


def _decide(f_req: float, limit: float) -> int:
    """Mode of a slider at rest: STUCK iff ``|F_req| < limit`` (strict)."""
    if abs(f_req) < limit:
        return STUCK
    return FORWARD if f_req >= 0.0 else BACKWARD


def _event(fun, direction):
    fun.terminal = True
    fun.direction = direction
    return fun


class _Hybrid:
    """Mode-wise right-hand sides, events and friction of a static model.

    The integrated state is ``[x, J]`` with ``J' = F`` (the friction impulse). ``J`` is not
    reported: it is there so that the step-size control resolves the variation of ``F``.
    While stuck, the plant state may not move at all (a block under a varying force), and
    without ``J`` the error estimate would vanish, the steps grow without bound, and an
    excursion of ``F_req`` past the limit could fall between two steps unseen.
    """

    def __init__(self, plant: _Plant, friction):
        self.plant = plant
        self.friction = friction
        self.limit = float(friction.breakaway_force)

    def slip_force(self, mode, x):
        v = x[self.plant.vi]
        return mode * float(self.friction.sliding_magnitude(v)) + self.friction.Fv * v

    def force(self, mode, t, x):
        if mode == STUCK:
            return self.plant.sticking_force(t, x)
        return self.slip_force(mode, x)

    def fun(self, mode):
        p = self.plant
        if mode == STUCK:

            def stuck(t, xj):
                x = xj[:-1]
                a, b = p.affine(t, x)
                d = p.xdot(t, x, -a / b)
                d[p.pi] = 0.0
                d[p.vi] = 0.0
                return np.append(d, p.input(t, x) + a / b)

            return stuck

        def slipping(t, xj):
            x = xj[:-1]
            f = self.slip_force(mode, x)
            return np.append(p.xdot(t, x, p.input(t, x) - f), f)

        return slipping

    def events(self, mode, from_rest_at=None):
        """Exit events of ``mode``. ``from_rest_at``: the time a slip starts from rest (v = 0
        there); its end is where v returns to 0 after the slip got under way, not that start
        (the event reads ``mode`` at it, and v after it)."""
        p, limit = self.plant, self.limit
        if mode == STUCK:
            return [
                _event(lambda t, xj: p.sticking_force(t, xj[:-1]) - limit, 1.0),
                _event(lambda t, xj: -p.sticking_force(t, xj[:-1]) - limit, 1.0),
            ]
        if from_rest_at is None:
            return [_event(lambda t, xj: xj[p.vi], -float(mode))]
        start = from_rest_at
        return [_event(lambda t, xj: xj[p.vi] if t > start else float(mode), -float(mode))]


class _Trace:
    """Accumulates the output of successive integration segments."""

    def __init__(self, method):
        self.method = method
        self.t, self.x, self.z, self.mode, self.force, self.events = [], [], [], [], [], []

    def add(self, t, x, mode, force, z=None):
        self.t.append(float(t))
        self.x.append(np.array(x, dtype=float))
        self.mode.append(mode)
        self.force.append(float(force))
        if z is not None:
            self.z.append(float(z))

    def finish(self, status, message) -> StickSlipResult:
        n = self.x[0].size if self.x else 0
        return StickSlipResult(
            t=np.asarray(self.t, dtype=float),
            x=np.asarray(self.x, dtype=float).reshape(len(self.t), n),
            z=np.asarray(self.z, dtype=float) if self.z else None,
            mode=np.asarray(self.mode, dtype=int),
            friction=np.asarray(self.force, dtype=float),
            status=status,
            message=message,
            event_times=np.asarray(self.events, dtype=float),
            method=self.method,
        )


#: Default budget of right-hand-side evaluations of one reference run, about 100 s of Python
#: (~100 us each): 20 times what a 120 s LuGre run under LQR takes (52 856, 36 246 for 30 s
#: of classic friction).
MAX_EVALUATIONS = 1_000_000


class _BudgetSpentError(Exception):
    """Raised out of the solver when the run's evaluation budget is spent."""


class _Budget:
    """Counts the solver's right-hand-side evaluations across the segments of a run."""

    def __init__(self, limit: int):
        if limit < 1:
            raise ValueError(f"max_evaluations must be >= 1, got {limit}")
        self.limit, self.used = limit, 0

    def counted(self, fun):
        def wrapped(t, y):
            self.used += 1
            if self.used > self.limit:
                raise _BudgetSpentError
            return fun(t, y)

        return wrapped

    def solve(self, fun, t_span, y0, **options):
        """``solve_ivp`` on ``fun`` counted against the budget; None once it is spent."""
        from scipy.integrate import solve_ivp  # here: compiled-engine runs never load it

        try:
            return solve_ivp(self.counted(fun), t_span, y0, **options)
        except _BudgetSpentError:
            return None

    def exhausted(self, trace: _Trace, t, x, z=None) -> StickSlipResult:
        """The run's result: status ``"failed"``, its rows up to the segment that ran out (the
        state at ``t`` if none was recorded)."""
        if not trace.t:
            trace.add(t, x, CONTINUOUS, np.nan, z)
        return trace.finish(
            "failed",
            f"step budget of {self.limit} right-hand-side evaluations (max_evaluations) spent "
            f"by t = {t:.6g}",
        )


def _solver_trouble(sol, n_mode_events=0):
    """Status and message if a segment failed, diverged or fell, else None."""
    if sol.status == 1:
        guards = sol.t_events[n_mode_events:]
        if guards[0].size:
            return "diverged", f"state magnitude reached the bound at t = {sol.t[-1]:.6g}"
        if len(guards) > 1 and guards[1].size:
            return "fell", f"stop condition crossed at t = {sol.t[-1]:.6g}"
    if not np.all(np.isfinite(sol.y)):
        return "diverged", f"non-finite state near t = {sol.t[-1]:.6g}"
    if sol.status == -1:
        return "failed", f"solver failure near t = {sol.t[-1]:.6g}: {sol.message}"
    return None


class _Continuous:
    """Right-hand side and friction of a model needing no mode switching."""

    def __init__(self, plant: _Plant, friction):
        self.plant = plant
        self.friction = friction
        self.n_z = friction.n_states

    def force(self, t, xz):
        p, fr = self.plant, self.friction
        x = xz[: xz.size - self.n_z]
        v = x[p.vi]
        if fr.is_dynamic:
            return float(fr.force(v, xz[-1]))
        if isinstance(fr, NoFriction):
            return 0.0
        if isinstance(fr, Karnopp):
            return float(fr.band_force(v, p.sticking_force(t, x)))
        return float(fr.slip_force(v))

    def fun(self, t, xz):
        p, fr = self.plant, self.friction
        x = xz[: xz.size - self.n_z]
        d = p.xdot(t, x, p.input(t, x) - self.force(t, xz))
        if self.n_z:
            d = np.append(d, fr.state_derivative(x[p.vi], xz[-1]))
        return d


def simulate(
    rhs: Callable,
    x0: Sequence[float],
    t_span: tuple[float, float],
    friction,
    *,
    u: Callable | float,
    position_index: int,
    velocity_index: int,
    breakpoints: Sequence[float] = (),
    stop: Callable | None = None,
    z0: float = 0.0,
    rtol: float = 1e-9,
    atol: float = 1e-12,
    method: str | None = None,
    max_step: float = np.inf,
    chatter_events: int = 20,
    chatter_window: float = 1e-6,
    max_events: int = 100_000,
    bound: float = 1e8,
    max_evaluations: int | None = None,
) -> StickSlipResult:
    """Simulate ``xdot = rhs(t, x, u(t, x) - F)`` with friction ``F`` on the slider.

    Parameters
    ----------
    rhs : ``rhs(t, x, applied) -> xdot``; ``applied`` is the net horizontal force on the
        slider, ``u - F``. The slider acceleration must be affine in it with positive slope.
    x0 : initial plant state. t_span : ``(t0, tf)``.
    friction : a model of :mod:`sim.friction`.
    u : input force ``u(t, x)`` (N), or a constant.
    position_index, velocity_index : slider position and velocity in ``x``.
    breakpoints : times where ``u`` is discontinuous; integration restarts there.
    stop : ``stop(t, x) -> float``; the run ends with status ``"fell"`` when it crosses zero
        upwards (e.g. ``abs(theta) - pi/2``).
    z0 : initial bristle state of a dynamic model.
    rtol, atol, method, max_step : passed to :func:`scipy.integrate.solve_ivp`.
    chatter_events, chatter_window : ``chatter_events`` switches within ``chatter_window``
        seconds mean chattering.
    max_events : upper bound on the number of mode switches.
    bound : the run ends with status ``"diverged"`` when ``max |x_i|`` reaches it (or
        already exceeds it at ``t0``; a non-finite ``x0`` too).
    max_evaluations : budget of right-hand-side evaluations by the solver over the run; a run
        that needs more ends with status ``"failed"`` (e.g. a stiff loop on an explicit
        method, whose steps shrink without end); None: :data:`MAX_EVALUATIONS`.

    Returns
    -------
    StickSlipResult
    """
    plant = _Plant(rhs, u, int(position_index), int(velocity_index))
    x = np.array(x0, dtype=float)
    n = x.size
    t0, tf = float(t_span[0]), float(t_span[1])
    if not tf > t0:
        raise ValueError(f"t_span must be increasing, got {t_span!r}")
    ends = sorted({float(b) for b in breakpoints if t0 < b < tf}) + [tf]
    # Guards end the run: index 0 is divergence, index 1 (if any) the user's stop condition.
    guards = [_event(lambda t, xa: float(np.max(np.abs(xa[:n]))) - bound, 1.0)]
    if stop is not None:
        guards.append(_event(lambda t, xa: float(stop(t, xa[:n])), 1.0))
    switching = not (
        friction.is_dynamic or friction.is_smoothed or isinstance(friction, Karnopp | NoFriction)
    )
    if method is None:
        method = "LSODA" if friction.is_dynamic or friction.is_smoothed else "DOP853"
    options = dict(method=method, rtol=rtol, atol=atol, max_step=max_step)
    trace = _Trace(method)
    z_start = float(z0) if friction.is_dynamic else None  # the row of a run that ends at t0
    if not (np.all(np.isfinite(x)) and np.max(np.abs(x), initial=0.0) <= bound):
        trace.add(t0, x, CONTINUOUS, np.nan, z_start)
        return trace.finish("diverged", f"the state at t0 = {t0:.6g} is beyond the bound {bound:g}")
    options["budget"] = _Budget(
        int(MAX_EVALUATIONS if max_evaluations is None else max_evaluations)
    )
    if stop is not None and stop(t0, x) >= 0.0:
        trace.add(t0, x, CONTINUOUS, np.nan, z_start)
        return trace.finish("fell", f"stop condition already holds at t0 = {t0:.6g}")
    if switching:
        limits = (chatter_events, chatter_window, max_events)
        return _run_hybrid(_Hybrid(plant, friction), x, t0, ends, guards, options, trace, limits)
    return _run_continuous(_Continuous(plant, friction), x, z0, t0, ends, guards, options, trace)


def _run_hybrid(h: _Hybrid, x, t, ends, guards, options, trace: _Trace, limits):
    budget = options.pop("budget")
    chatter_events, chatter_window, max_events = limits
    vi = h.plant.vi
    events = trace.events

    def at_rest_mode(t_, x_):
        x_[vi] = 0.0
        return _decide(h.plant.sticking_force(t_, x_), h.limit)

    def switch(t_, x_, new=None):
        """Record a switch of the slider, now at rest; return the new mode and any trouble.

        ``new`` is given when leaving STUCK: the exit event that fired fixes the direction,
        whatever the sign of ``|F_req| - limit`` at the located root (it may sit a rounding
        error before the crossing; re-deciding there would re-enter STUCK at the same instant).
        """
        if new is None:
            new = at_rest_mode(t_, x_)
        else:
            x_[vi] = 0.0
        trace.add(t_, x_, new, h.force(new, t_, x_))
        events.append(t_)
        if len(events) > max_events:
            return new, ("failed", f"more than {max_events} mode switches by t = {t_:.6g}")
        if len(events) >= chatter_events:
            span = events[-1] - events[-chatter_events]
            if span <= chatter_window:
                return new, (
                    "chattering",
                    f"{chatter_events} mode switches within {span:.3g} s at t = {t_:.6g}",
                )
        return new, None

    v0 = x[vi]
    mode = FORWARD if v0 > 0.0 else BACKWARD if v0 < 0.0 else at_rest_mode(t, x)
    for end in ends:
        h.plant.segment(t, end)
        if mode == STUCK and at_rest_mode(t, x) != STUCK:  # input jumped at a breakpoint
            mode, trouble = switch(t, x)
            if trouble:
                return trace.finish(*trouble)
        while t < end:
            mode_events = h.events(mode, t if mode != STUCK and x[vi] == 0.0 else None)
            sol = budget.solve(
                h.fun(mode), (t, end), np.append(x, 0.0), events=mode_events + guards, **options
            )
            if sol is None:
                return budget.exhausted(trace, t, x)
            for k in range(sol.t.size):
                xk = sol.y[:-1, k]
                trace.add(sol.t[k], xk, mode, h.force(mode, sol.t[k], xk))
            trouble = _solver_trouble(sol, len(mode_events))
            if trouble:
                return trace.finish(*trouble)
            t, x = float(sol.t[-1]), sol.y[:-1, -1].copy()
            if sol.status != 1:
                break
            # A switch back to the same slipping mode (force exactly at the limit) is still
            # counted, so that a degenerate restart loop ends as "chattering", not forever.
            exit_to = None
            if mode == STUCK:
                exit_to = FORWARD if sol.t_events[0].size else BACKWARD
            mode, trouble = switch(t, x, exit_to)
            if trouble:
                return trace.finish(*trouble)
    return trace.finish("ok", f"reached t = {t:.6g} with {len(events)} mode switches")


def _run_continuous(c: _Continuous, x, z0, t, ends, guards, options, trace: _Trace):
    budget = options.pop("budget")
    n = x.size
    xz = np.append(x, float(z0)) if c.n_z else x
    for end in ends:
        c.plant.segment(t, end)
        sol = budget.solve(c.fun, (t, end), xz, events=guards, **options)
        if sol is None:
            return budget.exhausted(trace, t, xz[:n], xz[n] if c.n_z else None)
        for k in range(sol.t.size):
            z = sol.y[n, k] if c.n_z else None
            trace.add(sol.t[k], sol.y[:n, k], CONTINUOUS, c.force(sol.t[k], sol.y[:, k]), z)
        trouble = _solver_trouble(sol)
        if trouble:
            return trace.finish(*trouble)
        t, xz = float(sol.t[-1]), sol.y[:, -1].copy()
    return trace.finish("ok", f"reached t = {t:.6g}")
