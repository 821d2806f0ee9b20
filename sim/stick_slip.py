"""Simulation of a plant with friction at k contacts: true stick-slip per contact, not chattering.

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
  evaluations of ``rhs``). Events: the breakaways of the rule below, the slip acceleration
  ``d * vdot_slip(d)`` turning strictly positive for ``d = +1`` (to ``FORWARD``) or ``-1``
  (to ``BACKWARD``).

The rule at rest (the compiled kernel's, synth/kernel/kernel.c ``at_rest_mode``): a contact at
rest slips in direction ``d`` iff the slip mode's own right-hand side accelerates it that way,
``d * vdot_slip(d) > 0`` (strict; ``d = +1`` asked first), where ``vdot_slip(d)`` is its
acceleration at velocity 0 with the slip force ``d h(0) = d limit``
(``limit = friction.breakaway_force``) and the other contacts in their modes; otherwise it is
``STUCK``. Off the tie this is ``STUCK`` iff ``|F_req| < limit``, else slip the way ``F_req``
pushes (``vdot_slip(d) = |dvdot/dF| (F_req - d limit)``); a required force exactly at the
limit (``vdot_slip = 0`` both ways) holds, as in Modelica's friction element (breakaway only
above the limit). Deciding on the slip's own right-hand side means a contact is never sent into
a slip whose acceleration is 0 or of the wrong sign (it would end at once and be decided again
at the same instant, a zero-time loop). The breakaway event value is ``d * vdot_slip(d)``,
lowered by :data:`TINY` below 0 where it is 0 or less, so an exact tie does not fire. Where
the mode is decided: at the start (contacts at rest, in contact order, not counted as
switches), at each breakpoint (the stuck contacts in contact order), where a slip's velocity
returns to 0 (always counted, also if it slips on), and after a located breakaway, decided
again on the located state: where it still holds (its slip acceleration within rounding of 0
there) the contact stays ``STUCK`` and the event is located again from there.

Several contacts (contract A of issue 13): each contact ``i`` has its velocity state ``v_i`` and
its force ``F_i``, entering the dynamics ``xdot = rhs(t, x, F)`` wherever the plant has it. The
contact accelerations are affine in the forces, ``vdot = a(x) + B(x) F`` (exact: the forces
enter linearly), so with a set ``S`` of contacts held at rest the holding forces solve
``B_SS F_S = -(a_S + B_S,rest F_rest)``; ``B``'s columns come from ``|S| + 1`` evaluations of
``rhs``. Each static contact has its own mode and its own events (its velocity reaching 0, its
slip acceleration turning positive). ``vdot_slip`` of contact ``i`` re-solves the holding
forces of the other stuck contacts with ``i`` slipping. Several contacts are decided one at a
time, as the kernel does (it handles one located event per step, the others at the next
step's start): the contacts whose events fired at the same instant in contact order, each
under the modes the earlier ones left; then the release: while a stuck contact's slip would
accelerate it (another contact's switch changed its holding force), the lowest-numbered such
contact is decided at rest again. Each decision is a switch of its own (one output row per
instant). A Karnopp contact in its band is held with the stuck ones, its force clipped to
``±Fs`` (the clipped ones fixed, one at a time by the largest ratio, and the rest re-solved).

Unlike Modelica there are no separate "start forward/backward" modes: a slip mode entered from
rest uses ``h(0)``, which equals ``limit`` for both models, so the acceleration grows from zero
continuously at breakaway. The direction of the new slip mode is the rule's at the located
state, not the event's. A breakaway located on the near side of its root (where the contact
still holds, as the root finder may return either side) is carried to the fired side by
:meth:`_Loop.nudge`, as the kernel's own location returns the fired side of its bracket; one
that has none within ``2^24`` ulps of ``t`` and is located at the same instant again takes the
event's direction, so that the run goes on.

Piecewise inputs are integrated segment by segment between the given ``breakpoints``, and the
mode is re-decided at each breakpoint, so no event has to locate an input jump. A run in which
``chatter_events`` mode switches fall within ``chatter_window`` seconds stops with status
``"chattering"``.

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

:func:`simulate_contacts` is the k-contact integrator; :func:`simulate` the single-slider form
(``rhs(t, x, u - F)``) of the earlier interface, kept for its callers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BACKWARD",
    "CONTINUOUS",
    "FORWARD",
    "STUCK",
    "Contact",
    "ContactForces",
    "StickSlipResult",
    "simulate",
    "simulate_contacts",
]

BACKWARD = -1
STUCK = 0
FORWARD = 1
#: Mode reported for a contact whose model does not switch (dynamic, smoothed, Karnopp, none).
CONTINUOUS = 2
#: The smallest normal double: a breakaway event value of 0 lowered below 0 (the kernel's TINY).
TINY = 2.2250738585072014e-308


@dataclass(frozen=True)
class Contact:
    """A friction site for :func:`simulate_contacts`: the index of its velocity in ``x``, its
    friction model (:mod:`sim.friction`) and a name (for messages)."""

    velocity_index: int
    model: object
    name: str = "contact"


@dataclass(frozen=True)
class StickSlipResult:
    """Outcome of :func:`simulate_contacts` (or :func:`simulate`).

    Attributes
    ----------
    t : (N,) times. Instants of mode switches and breakpoints appear twice: the left and the
        right limit (the state is continuous, mode and friction force may jump).
    x : (N, n) states, one row per time.
    z : (N, n_z) internal states of the dynamic friction models (in contact order), else None
        (:func:`simulate`: (N,)).
    mode : (N, k) int per contact, ``FORWARD``, ``STUCK``, ``BACKWARD`` or ``CONTINUOUS``
        (:func:`simulate`: (N,)).
    friction : (N, k) contact forces ``F`` (:func:`simulate`: (N,); the slider feels ``u - F``).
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


def _event(fun, direction):
    fun.terminal = True
    fun.direction = direction
    return fun


class _Loop:
    """The plant ``xdot = rhs(t, x, F)`` with its contacts: forces, holding forces, modes.

    The integrated vector is ``y = [x, z, J]``: the ``n`` states, the dynamic models' states
    ``z`` and, per switching contact, ``J' = F`` (the friction impulse). ``J`` is not reported:
    it is there so that the step-size control resolves the variation of ``F``. While stuck,
    the plant state may not move at all (a block under a varying force), and without ``J`` the
    error estimate would vanish, the steps grow without bound, and an excursion of ``F_req``
    past the limit could fall between two steps unseen.
    """

    def __init__(self, rhs, contacts, n):
        self.rhs, self.contacts, self.n = rhs, tuple(contacts), n
        self.k = len(self.contacts)
        self.v = np.array([c.velocity_index for c in self.contacts], dtype=int)
        self.switching = [i for i, c in enumerate(self.contacts) if c.model.sticks]
        self.limit = np.array([float(c.model.breakaway_force) for c in self.contacts])
        self.z_slices, start = [], n
        for c in self.contacts:
            self.z_slices.append(slice(start, start + c.model.n_states))
            start += c.model.n_states
        self.n_z = start - n
        self.window = (-np.inf, np.inf)
        self._memo = None

    # --------------------------------------------------------------- evaluation
    def segment(self, start, end):
        """Evaluate the right-hand side strictly inside ``(start, end)`` from now on.

        The integrator evaluates the right-hand side at the segment's ends; an input with a jump
        at a breakpoint must give its value from inside the segment there, whichever side of
        the jump the input assigns the breakpoint itself to.
        """
        self.window = (np.nextafter(start, np.inf), np.nextafter(end, -np.inf))
        self._memo = None  # the forces at a breakpoint differ on its two sides

    def xdot(self, t, x, F):
        lo, hi = self.window
        return np.asarray(self.rhs(min(max(t, lo), hi), x, F), dtype=float)

    def _hold(self, t, x, F, held):
        """Forces at the contacts ``held`` that keep their velocities still, the others at
        ``F``: ``B_SS F_S = -(a_S + B_S,rest F_rest)``, ``B`` from ``|S| + 1`` evaluations,
        then one Newton step on the residual (one more evaluation)."""
        base_f = F.copy()
        base_f[held] = 0.0
        rows = self.v[held]
        base = self.xdot(t, x, base_f)[rows]
        B = np.empty((len(held), len(held)))
        for j, i in enumerate(held):
            f = base_f.copy()
            f[i] = 1.0
            B[:, j] = self.xdot(t, x, f)[rows] - base
        if not np.all(np.diag(B) < 0.0):
            bad = self.contacts[held[int(np.argmax(np.diag(B) >= 0.0))]].name
            raise ValueError(
                f"contact {bad}: its acceleration must decrease with its friction force "
                f"(dvdot/dF = {np.diag(B).max()!r} at t = {t})"
            )
        held_f = base_f.copy()
        held_f[held] = np.linalg.solve(B, -base)
        # one Newton refinement on the residual acceleration: a block pushed below breakaway
        # is held by exactly the push, not by the push plus a rounding error of B
        residual = self.xdot(t, x, held_f)[rows]
        return held_f[held] - np.linalg.solve(B, residual)

    def forces(self, t, y, modes):
        """Contact forces ``F`` (k,) at ``y`` in ``modes``: slip forces, continuous models'
        forces, and the holding forces of the stuck contacts (and of Karnopp contacts in their
        band, clipped to ``±Fs``)."""
        key = (t, y.tobytes(), tuple(modes))
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1].copy()
        x = y[: self.n]
        F = np.zeros(self.k)
        held, band = [], []
        for i, c in enumerate(self.contacts):
            v = x[self.v[i]]
            model = c.model
            if model.sticks:
                if modes[i] == STUCK:
                    held.append(i)
                else:
                    F[i] = modes[i] * float(model.sliding_magnitude(v)) + model.Fv * v
            elif model.holds_in_band(v):
                held.append(i)
                band.append(i)
            else:
                F[i] = float(
                    model.continuous_force(v, y[self.z_slices[i]][0] if model.n_states else None)
                )
        while held:
            F[held] = self._hold(t, x, F, held)
            over = [i for i in band if abs(F[i]) > self.limit[i]]
            if not over:
                break
            worst = max(over, key=lambda i: abs(F[i]) / self.limit[i])
            F[worst] = float(np.clip(F[worst], -self.limit[worst], self.limit[worst]))
            held.remove(worst)
            band.remove(worst)
        self._memo = (key, F.copy())
        return F

    def derivative(self, t, y, modes):
        """``y' = [xdot, z', J']`` in ``modes``; stuck contacts' velocities held at exactly 0."""
        F = self.forces(t, y, modes)
        x = y[: self.n]
        d = self.xdot(t, x, F)
        for i in self.switching:
            if modes[i] == STUCK:
                d[self.v[i]] = 0.0
        out = [d]
        for i, c in enumerate(self.contacts):
            if c.model.n_states:
                zi = y[self.z_slices[i]][0]
                out.append([float(c.model.state_derivative(x[self.v[i]], zi))])
        out.append(F[self.switching])
        return np.concatenate(out)

    def fun(self, modes):
        modes = tuple(modes)
        return lambda t, y: self.derivative(t, y, modes)

    def slip_acceleration(self, t, y, modes, i, direction):
        """Contact ``i``'s acceleration if it slipped in ``direction`` from rest at ``y``: its
        velocity taken as 0, its force the slip force there (``direction * h(0)``, the
        breakaway limit), the other contacts in ``modes`` (the stuck ones held)."""
        at_rest = np.array(y, dtype=float)
        at_rest[self.v[i]] = 0.0
        slip = list(modes)
        slip[i] = direction
        F = self.forces(t, at_rest, slip)
        return float(self.xdot(t, at_rest[: self.n], F)[self.v[i]])

    def at_rest_mode(self, t, y, modes, i):
        """Mode of contact ``i`` at rest: slipping in direction ``d`` iff that slip accelerates
        it that way (``d * slip_acceleration > 0``, strict; forward asked first), else
        ``STUCK``: a force exactly at the limit holds. Both slips are evaluated: their
        difference, ``2 limit dvdot/dF``, must be negative (the acceleration must decrease with
        the friction force)."""
        forward = self.slip_acceleration(t, y, modes, i, FORWARD)
        backward = self.slip_acceleration(t, y, modes, i, BACKWARD)
        if self.limit[i] > 0.0 and not forward < backward:
            slope = (forward - backward) / (2.0 * self.limit[i])
            raise ValueError(
                f"contact {self.contacts[i].name}: its acceleration must decrease with its "
                f"friction force (dvdot/dF = {slope!r} at t = {t})"
            )
        if forward > 0.0:
            return FORWARD
        if backward < 0.0:
            return BACKWARD
        return STUCK

    def events(self, modes, start, y):
        """Exit events of ``modes`` and what each means: ``(functions, [(contact, kind)])``,
        in the order the kernel scans them (by contact; slip end, then breakaway forward, then
        backward).

        Stuck contact ``i``: its slip acceleration in direction ``d`` turns strictly
        positive, ``d * slip_acceleration(d) > 0`` (kind ``d``: exactly 0, a force exactly at
        the limit, is lowered by ``TINY`` below 0 and does not fire). Slipping contact ``i``:
        its velocity returns to 0 (kind None); for a slip that starts from rest at ``start``
        (v = 0 there), not at that start.
        """
        modes = tuple(modes)
        funs, meaning = [], []
        for i in self.switching:
            vi = self.v[i]
            if modes[i] == STUCK:
                for d in (FORWARD, BACKWARD):

                    def breakaway(t, y, i=i, d=d):
                        a = d * self.slip_acceleration(t, y, modes, i, d)
                        return a if a > 0.0 else a - TINY

                    funs.append(_event(breakaway, 1.0))
                    meaning.append((i, d))
            elif y[vi] == 0.0:
                m = float(modes[i])
                funs.append(_event(lambda t, y, vi=vi, m=m: y[vi] if t > start else m, -m))
                meaning.append((i, None))
            else:
                funs.append(_event(lambda t, y, vi=vi: y[vi], -float(modes[i])))
                meaning.append((i, None))
        return funs, meaning

    def decide(self, t, y, modes, contacts, switches):
        """Each of ``contacts`` in turn decided at rest (:meth:`at_rest_mode`) under the modes
        decided so far; its velocity set to exactly 0. Appends ``(contact, new mode)`` to
        ``switches`` for each one whose mode changed, or that came to rest from a slip."""
        modes = list(modes)
        for i in contacts:
            y[self.v[i]] = 0.0
            new = self.at_rest_mode(t, y, modes, i)
            if new != modes[i] or modes[i] != STUCK:
                switches.append((i, new))
            modes[i] = new
        return tuple(modes)

    def release(self, t, y, modes, switches):
        """The stuck contacts whose slip would now accelerate them (another contact's switch
        changed their holding force) released one at a time, lowest contact first, each with
        the modes the earlier releases left, until every stuck contact holds."""
        modes = tuple(modes)
        while True:
            for i in self.switching:
                if modes[i] == STUCK and self.at_rest_mode(t, y, modes, i) != STUCK:
                    modes = self.decide(t, y, modes, [i], switches)
                    break
            else:
                return modes

    def nudge(self, t, y, modes, i, end):
        """Where a breakaway of contact ``i`` located at ``t`` still holds (the located root on
        the near side, within the root finder's tolerance): the earliest time
        ``t + ulp 2^k`` (``ulp = eps max(1, |t|)``, ``k < 24``, not past ``end``) at which,
        carried there by an Euler step of ``modes`` (error ``O(delta^2)``, below 1e-18 s^2
        times the state's second derivative), it no longer holds, as ``(time, state)``; None if
        there is none. The kernel's event location returns that fired side of its bracket."""
        rate = self.derivative(t, y, modes)
        delta = np.finfo(float).eps * max(1.0, abs(t))
        for _ in range(24):
            t_next = t + delta
            if t_next > end:
                return None
            y_next = y + delta * rate
            if self.at_rest_mode(t_next, y_next, modes, i) != STUCK:
                return t_next, y_next
            delta *= 2.0
        return None

    def initial_modes(self, t, y):
        """Modes at the start: a contact's slip direction from its velocity; the contacts at
        rest decided in turn (:meth:`decide`), not counted as switches."""
        modes = [CONTINUOUS] * self.k
        for i in self.switching:
            v = y[self.v[i]]
            modes[i] = FORWARD if v > 0.0 else BACKWARD if v < 0.0 else STUCK
        rest = [i for i in self.switching if modes[i] == STUCK]
        return self.decide(t, y, modes, rest, [])


class ContactForces:
    """The contact forces the integrator uses, at given rows (for an output grid).

    :meth:`rows`: ``F`` (N, k) at the states ``x`` (N, n), internal states ``z`` (N, n_z) or
    None, and ``modes`` (N, k); ``rhs_at(i)`` gives the plant ``rhs(t, x, F)`` at row ``i``'s
    inputs, needed only where a contact is held (its holding force). The other forces are
    evaluated for all rows at once.
    """

    def __init__(self, contacts, n: int):
        self._loop = _Loop(None, contacts, n)

    def rows(self, rhs_at, t, x, z, modes) -> np.ndarray:
        loop = self._loop
        x, modes = np.asarray(x, dtype=float), np.asarray(modes, dtype=int)
        out = np.zeros((x.shape[0], loop.k))
        held = np.zeros(x.shape[0], dtype=bool)
        for i, c in enumerate(loop.contacts):
            v, model = x[:, loop.v[i]], c.model
            if model.sticks:
                out[:, i] = modes[:, i] * model.sliding_magnitude(v) + model.Fv * v
                held |= modes[:, i] == STUCK
            else:
                zi = None
                if model.n_states:
                    zi = z[:, loop.z_slices[i].start - loop.n]
                out[:, i] = model.continuous_force(v, zi, np.zeros_like(v))
                held |= np.array([model.holds_in_band(vj) for vj in v], dtype=bool)
        for j in np.flatnonzero(held):
            loop.rhs, loop._memo = rhs_at(j), None
            y = np.concatenate([x[j], [] if z is None else np.asarray(z[j], dtype=float)])
            out[j] = loop.forces(float(t[j]), y, tuple(int(m) for m in modes[j]))
        return out


class _Trace:
    """Accumulates the output of successive integration segments."""

    def __init__(self, method, loop: _Loop):
        self.method, self.loop = method, loop
        self.t, self.x, self.z, self.mode, self.force, self.events = [], [], [], [], [], []

    def add(self, t, y, modes, force):
        n, nz = self.loop.n, self.loop.n_z
        self.t.append(float(t))
        self.x.append(np.array(y[:n], dtype=float))
        self.mode.append(tuple(modes))
        self.force.append(np.asarray(force, dtype=float).reshape(self.loop.k))
        if nz:
            self.z.append(np.array(y[n : n + nz], dtype=float))

    def finish(self, status, message) -> StickSlipResult:
        rows, loop = len(self.t), self.loop
        return StickSlipResult(
            t=np.asarray(self.t, dtype=float),
            x=np.asarray(self.x, dtype=float).reshape(rows, loop.n),
            z=np.asarray(self.z, dtype=float).reshape(rows, loop.n_z) if loop.n_z else None,
            mode=np.asarray(self.mode, dtype=int).reshape(rows, loop.k),
            friction=np.asarray(self.force, dtype=float).reshape(rows, loop.k),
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

    def exhausted(self, trace: _Trace, t, y, modes) -> StickSlipResult:
        """The run's result: status ``"failed"``, its rows up to the segment that ran out (the
        state at ``t`` if none was recorded)."""
        if not trace.t:
            trace.add(t, y, modes, np.full(trace.loop.k, np.nan))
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


def _initial_z(contacts, z0) -> np.ndarray:
    """Internal states at t0: ``z0`` one number for every dynamic contact, or one per
    internal state (in contact order)."""
    n_z = sum(c.model.n_states for c in contacts)
    values = np.atleast_1d(np.asarray(z0, dtype=float)).ravel()
    if values.size == 1:
        return np.full(n_z, float(values[0]))
    if values.size != n_z:
        raise ValueError(
            f"z0: expected 1 or {n_z} values (internal friction states), got {values.size}"
        )
    return values


def simulate_contacts(
    rhs: Callable,
    x0: Sequence[float],
    t_span: tuple[float, float],
    contacts: Sequence[Contact],
    *,
    breakpoints: Sequence[float] = (),
    stop: Callable | None = None,
    z0=0.0,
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
    """Simulate ``xdot = rhs(t, x, F)`` with friction forces ``F`` at the ``contacts``.

    Parameters
    ----------
    rhs : ``rhs(t, x, F) -> xdot``, ``F`` the (k,) contact forces (each opposing its contact's
        velocity); each contact's acceleration must be affine in ``F`` and decrease with its
        own force. Inputs (controller, disturbance) are inside ``rhs``.
    x0 : initial state. t_span : ``(t0, tf)``.
    contacts : :class:`Contact` per friction site (any number, also none).
    breakpoints : times where ``rhs`` is discontinuous in ``t``; integration restarts there.
    stop : ``stop(t, x) -> float``; the run ends with status ``"fell"`` when it crosses zero
        upwards (e.g. ``abs(theta) - pi/2``, the plant's failure margin).
    z0 : initial internal state of the dynamic models: one number for all, or one each.
    rtol, atol, method, max_step : passed to :func:`scipy.integrate.solve_ivp`; ``method``
        None: LSODA if a contact is dynamic or smoothed, else DOP853.
    chatter_events, chatter_window : ``chatter_events`` switches within ``chatter_window``
        seconds mean chattering.
    max_events : upper bound on the number of mode switches.
    bound : the run ends with status ``"diverged"`` when ``max |x_i|`` reaches it (or
        already exceeds it at ``t0``; a non-finite ``x0`` too).
    max_evaluations : budget of right-hand-side evaluations by the solver over the run; a run
        that needs more ends with status ``"failed"``; None: :data:`MAX_EVALUATIONS`.

    Returns
    -------
    StickSlipResult
    """
    x = np.array(x0, dtype=float)
    n = x.size
    contacts = tuple(contacts)
    loop = _Loop(rhs, contacts, n)
    t0, tf = float(t_span[0]), float(t_span[1])
    if not tf > t0:
        raise ValueError(f"t_span must be increasing, got {t_span!r}")
    ends = sorted({float(b) for b in breakpoints if t0 < b < tf}) + [tf]
    # Guards end the run: index 0 is divergence, index 1 (if any) the user's stop condition.
    guards = [_event(lambda t, y: float(np.max(np.abs(y[:n]))) - bound, 1.0)]
    if stop is not None:
        guards.append(_event(lambda t, y: float(stop(t, y[:n])), 1.0))
    if method is None:
        stiff = any(c.model.is_dynamic or c.model.is_smoothed for c in contacts)
        method = "LSODA" if stiff else "DOP853"
    options = dict(method=method, rtol=rtol, atol=atol, max_step=max_step)
    trace = _Trace(method, loop)
    y = np.concatenate([x, _initial_z(contacts, z0), np.zeros(len(loop.switching))])
    unknown = np.full(loop.k, np.nan)
    idle = tuple(CONTINUOUS for _ in contacts)
    if not (np.all(np.isfinite(x)) and np.max(np.abs(x), initial=0.0) <= bound):
        trace.add(t0, y, idle, unknown)
        return trace.finish("diverged", f"the state at t0 = {t0:.6g} is beyond the bound {bound:g}")
    budget = _Budget(int(MAX_EVALUATIONS if max_evaluations is None else max_evaluations))
    if stop is not None and stop(t0, x) >= 0.0:
        trace.add(t0, y, idle, unknown)
        return trace.finish("fell", f"stop condition already holds at t0 = {t0:.6g}")
    limits = (chatter_events, chatter_window, max_events)
    return _run(loop, y, t0, ends, guards, options, trace, budget, limits)


def _run(loop: _Loop, y, t, ends, guards, options, trace: _Trace, budget: _Budget, limits):
    chatter_events, chatter_window, max_events = limits
    events = trace.events

    def switch(t_, y_, modes, switches):
        """Record the mode switches ``switches`` at ``t_`` (one row: the right limit); return
        any trouble."""
        if not switches:
            return None
        trace.add(t_, y_, modes, loop.forces(t_, y_, modes))
        for _ in switches:
            events.append(t_)
            if len(events) > max_events:
                return "failed", f"more than {max_events} mode switches by t = {t_:.6g}"
            if len(events) >= chatter_events:
                span = events[-1] - events[-chatter_events]
                if span <= chatter_window:
                    return (
                        "chattering",
                        f"{chatter_events} mode switches within {span:.3g} s at t = {t_:.6g}",
                    )
        return None

    loop.segment(t, ends[0])
    modes = loop.initial_modes(t, y)
    first = True
    for end in ends:
        loop.segment(t, end)
        switches = []
        if not first:  # the input may have jumped at a breakpoint: the stuck ones decided again
            stuck = [i for i in loop.switching if modes[i] == STUCK]
            modes = loop.decide(t, y, modes, stuck, switches)
        first = False
        modes = loop.release(t, y, modes, switches)
        trouble = switch(t, y, modes, switches)
        if trouble:
            return trace.finish(*trouble)
        while t < end:
            mode_events, meaning = loop.events(modes, t, y)
            sol = budget.solve(loop.fun(modes), (t, end), y, events=mode_events + guards, **options)
            if sol is None:
                return budget.exhausted(trace, t, y, modes)
            for j in range(sol.t.size):
                yj = sol.y[:, j]
                trace.add(sol.t[j], yj, modes, loop.forces(sol.t[j], yj, modes))
            trouble = _solver_trouble(sol, len(mode_events))
            if trouble:
                return trace.finish(*trouble)
            t_start, t, y = t, float(sol.t[-1]), sol.y[:, -1].copy()
            if sol.status != 1:
                break
            # The contacts whose events fired at this instant decided at rest in the kernel's
            # order. A located breakaway that still holds at the located state (the root on
            # its near side) is taken to the fired side (nudge); if there is none close by,
            # the contact stays stuck and the event is located again from there. A switch
            # back to the same slipping mode is still counted, so that a degenerate restart
            # loop ends as "chattering", not forever.
            fired = [meaning[j] for j in range(len(mode_events)) if sol.t_events[j].size]
            switches = []
            modes = loop.decide(t, y, modes, list(dict.fromkeys(i for i, _ in fired)), switches)
            if not switches:  # only breakaways fired, and each still holds
                i, d = fired[0]
                nudged = loop.nudge(t, y, modes, i, end)
                if nudged is not None:
                    t, y = nudged
                    trace.add(t, y, modes, loop.forces(t, y, modes))  # the left limit
                    modes = loop.decide(t, y, modes, [i], switches)
                elif t == t_start:  # located again at the same instant: the event's way
                    switches.append((i, d))
                    modes = tuple(d if j == i else m for j, m in enumerate(modes))
            modes = loop.release(t, y, modes, switches)
            trouble = switch(t, y, modes, switches)
            if trouble:
                return trace.finish(*trouble)
    if loop.switching:
        return trace.finish("ok", f"reached t = {t:.6g} with {len(events)} mode switches")
    return trace.finish("ok", f"reached t = {t:.6g}")


def simulate(
    rhs: Callable,
    x0: Sequence[float],
    t_span: tuple[float, float],
    friction,
    *,
    u: Callable | float,
    position_index: int | None = None,
    velocity_index: int,
    **options,
) -> StickSlipResult:
    """Simulate ``xdot = rhs(t, x, u(t, x) - F)`` with friction ``F`` on one slider.

    The single-slider form of :func:`simulate_contacts`: ``rhs(t, x, applied)`` takes the net
    force ``applied = u - F`` on the slider, whose velocity is ``x[velocity_index]`` (its
    acceleration must increase with ``applied``); ``u`` is a function ``u(t, x)`` or a
    constant. ``position_index`` is accepted for the earlier interface and not needed (a
    stuck slider's position rate is its velocity, held at 0). Other options as
    :func:`simulate_contacts`. ``mode``, ``friction`` and ``z`` of the result are 1-D.
    """
    del position_index
    force = u if callable(u) else (lambda t, x, _u=float(u): _u)

    def full(t, x, F):
        return rhs(t, x, float(force(t, x)) - F[0])

    res = simulate_contacts(
        full, x0, t_span, [Contact(int(velocity_index), friction, "slider")], **options
    )
    return StickSlipResult(
        t=res.t,
        x=res.x,
        z=None if res.z is None else res.z[:, 0],
        mode=res.mode[:, 0],
        friction=res.friction[:, 0],
        status=res.status,
        message=res.message,
        event_times=res.event_times,
        method=res.method,
    )
