"""Closed-loop simulation of a generated controller on the SIPC with friction.

    from sim.simulate import simulate
    result = simulate("noc3", "lugre", x0=(0, 0.3488, 0, 0), t_final=30.0)
    result.status, result.t, result.x, result.u, result.metrics, result.config

(``import sim.simulate`` gives a module that can itself be called like the function.)

Loop: plant :class:`sim.plant.Plant` (generated dynamics, true parameters, disturbance,
saturation), controller :mod:`sim.controllers` (continuous or zero-order hold), friction
:mod:`sim.friction`, integrated by :func:`sim.stick_slip.simulate` (true stick-slip for the
static models, LSODA for LuGre). The run stops with status ``"fell"`` when ``|theta|`` reaches
``pi/2`` and ``"diverged"`` when a state is non-finite or reaches ``bound``: no exception, no NaN.

Output grid: the integrator's steps (with left and right limits at events and breakpoints) are
resampled to a uniform grid of ``output_step`` by piecewise cubic Hermite interpolation, the
slopes being the plant's own ``xdot`` at each step (for ``X`` and ``theta`` these are states):
fourth-order accurate, so resampling adds far less error than the solver tolerance. ``u`` is
the actuator force ``sat(u(x))`` and ``friction`` is re-evaluated from the resampled state and
mode; the raw steps are kept in ``result.solution``.

Compensator hook (issue 5): ``compensator=`` an object with ``n_states``, ``initial_state()``,
``measurement(t, x, w)`` (the state the controller sees), ``force(t, x, w)`` (added to the
controller's command at the actuator input) and ``derivative(t, x, w, u)`` (``w``: its own
states, ``u``: the controller's command). Its states are appended to the plant state and
integrated with it (the LuGre ``z`` after them); it never sees ``z``. Such runs take the
reference path; ``result.compensator`` holds its states, force and the measured state on the
grid (:mod:`sim.compensators`).

Design model (NOTES.md): ``design="frictionless"`` (the default) means the controller was
designed on eq. (1) without friction, as in section 2C; ``design="viscous"`` means it was
designed on ``synth.plants.sipc_viscous`` (cart force ``u - Fv Xdot``, Fv = 3 N s/m). The
simulated plant is the frictionless ``sipc_dynamics`` either way: the real friction, viscous
term included, comes from the friction model.
"""

from __future__ import annotations

import math
import sys
import types
from dataclasses import dataclass, field

import numpy as np

from sim import engine as engines
from sim import stick_slip
from sim.artifacts import ArtifactError, load_controller, load_dynamics
from sim.compiled import check_output_rows, check_tolerances
from sim.controllers import ContinuousController, FeedbackLaw, SampledController
from sim.defaults import PAPER_X0
from sim.friction import Karnopp, NoFriction
from sim.friction import resolve as resolve_friction
from sim.plant import (
    POSITION_INDEX,
    STATE_NAMES,
    THETA_INDEX,
    VELOCITY_INDEX,
    Disturbance,
    Plant,
    PlantParameters,
)
from sim.provenance import versions

__all__ = ["DESIGNS", "Setup", "SimulationResult", "prepare", "run", "simulate"]

#: Design models the harness knows, and the synthesis plant of each.
DESIGNS = ("frictionless", "viscous")
DESIGN_PLANTS = {"frictionless": "sipc", "viscous": "sipc_viscous"}

#: Default solver tolerances (relative, absolute): see ``tests/test_simulate.py`` for the
#: accuracy check against a tight-tolerance reference.
RTOL, ATOL = 1e-8, 1e-10
#: Largest solver step (s). DOP853 takes steps of 0.4 s on a smooth settling run; the cubic
#: Hermite resampling between such steps errs by ~1e-4 m, between 0.01 s steps by ~1e-10 m.
MAX_STEP = 0.01


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    t : (N,) uniform output grid (s), from 0 to the last time reached.
    x : (N, 4) state ``[X, theta, Xdot, thetadot]`` on the grid.
    u : (N,) actuator force ``sat(u(x))`` (N). disturbance : (N,) added force ``d(t)`` (N).
    friction : (N,) friction force ``F`` (the cart feels ``u + d - F``).
    mode : (N,) stick-slip mode (:mod:`sim.stick_slip`: -1, 0, 1, or 2 for continuous).
    z : (N,) LuGre/Dahl bristle state, or None.
    status : ``"ok"``, ``"fell"``, ``"diverged"``, ``"chattering"`` or ``"failed"``.
    message : one line. fall_time : time ``|theta|`` reached ``pi/2``, or None.
    t_end : last time reached. event_times : mode switches (s).
    config : the resolved configuration, with versions and artefact digests.
    metrics : :func:`sim.metrics.summary` of the output grid, plus ``status``.
    solution : the integrator's raw :class:`sim.stick_slip.StickSlipResult`.
    compensator : with a compensator, ``{"states", "force", "measured", "command"}`` on the
        grid (``(N, n_w)``, ``(N,)``, ``(N, 4)``, ``(N,)``), else None.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    disturbance: np.ndarray
    friction: np.ndarray
    mode: np.ndarray
    z: np.ndarray | None
    status: str
    message: str
    fall_time: float | None
    t_end: float
    event_times: np.ndarray
    config: dict
    metrics: dict = field(default_factory=dict)
    solution: stick_slip.StickSlipResult | None = None
    compensator: dict | None = None

    @property
    def fell(self) -> bool:
        """True if the pendulum fell."""
        return self.status == "fell"


@dataclass(frozen=True)
class Setup:
    """Everything :func:`run` needs, validated and loaded by :func:`prepare`."""

    plant: Plant
    controller: ContinuousController | SampledController
    friction: object
    x0: tuple[float, ...]
    z0: float
    t_final: float
    output_step: float
    rtol: float
    atol: float
    method: str | None
    max_step: float
    bound: float
    config: dict
    #: ``"compiled"`` or ``"reference"`` (:mod:`sim.engine`).
    engine: str = "reference"
    #: friction compensator (module docstring), or None.
    compensator: object = None


def _finite(name, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _positive(name, value) -> float:
    value = _finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return value


def prepare(
    controller: str = "noc3",
    friction="lugre",
    x0=PAPER_X0,
    t_final: float = 30.0,
    *,
    q=None,
    r=None,
    sample_time: float | None = None,
    delay: bool = False,
    cart_mass_scale: float = 1.0,
    pendulum_mass_scale: float = 1.0,
    disturbance: str | Disturbance | None = None,
    saturation: float | None = None,
    friction_params: dict | None = None,
    smoothing_width: float | None = None,
    design: str = "frictionless",
    z0: float = 0.0,
    rtol: float = RTOL,
    atol: float = ATOL,
    method: str | None = None,
    max_step: float = MAX_STEP,
    output_step: float = 1e-3,
    bound: float = 1e6,
    engine: str = "auto",
    generated=None,
    compensator=None,
) -> Setup:
    """Validate the inputs and load the artefacts; arguments as :func:`simulate`.

    Raises
    ------
    ValueError
        Bad input (unknown controller or friction model, malformed x0, t_final <= 0, ...).
    sim.artifacts.ArtifactError
        Missing or inconsistent generated files, or a failed synthesis.
    """
    try:
        x0 = tuple(float(v) for v in x0)
    except (TypeError, ValueError):
        raise ValueError(f"x0 must be 4 numbers, got {x0!r}") from None
    if len(x0) != 4:
        raise ValueError(f"x0 must have 4 entries ({', '.join(STATE_NAMES)}), got {len(x0)}")
    if not all(math.isfinite(v) for v in x0):
        raise ValueError(f"x0 must be finite, got {x0}")
    t_final = _positive("t_final", t_final)
    output_step = _positive("output_step", output_step)
    check_output_rows(t_final, output_step, "output_step")
    rtol, atol, bound = _finite("rtol", rtol), _finite("atol", atol), float(bound)
    check_tolerances(rtol, atol)
    if not bound > 0.0:  # inf allowed: only a non-finite state diverges
        raise ValueError(f"bound must be > 0, got {bound!r}")
    max_step = float(max_step)
    if not max_step > 0.0:  # inf allowed: no bound
        raise ValueError(f"max_step must be > 0, got {max_step!r}")
    z0 = _finite("z0", z0)
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r} (known: {', '.join(DESIGNS)})")
    model = resolve_friction(friction, friction_params)
    friction_name = friction.strip().lower() if isinstance(friction, str) else type(model).__name__
    if smoothing_width is not None:
        model = model.smoothed(_positive("smoothing_width", smoothing_width))
    if not isinstance(disturbance, Disturbance):
        disturbance = Disturbance.parse(disturbance)
    if saturation is not None:
        saturation = _positive("saturation", saturation)
    if sample_time is not None:
        sample_time = _positive("sample_time", sample_time)
    elif delay:
        raise ValueError("delay needs a sample_time (it is a one-sample delay)")

    artifact = load_controller(controller, q, r, generated=generated, plant=DESIGN_PLANTS[design])
    dynamics = load_dynamics(generated)
    # the viscous design's extra Fv is a friction term, not a parameter of the simulated plant
    design_parameters = PlantParameters.from_mapping(artifact.design_parameters)
    defaults = PlantParameters(*dynamics.parameter_defaults)
    if design_parameters != defaults:
        raise ArtifactError(
            f"{artifact.name} was designed for {design_parameters.as_dict()}, "
            f"the dynamics default to {defaults.as_dict()}"
        )
    true_parameters = design_parameters.scaled(cart_mass_scale, pendulum_mass_scale)
    plant = Plant(
        dynamics,
        true_parameters,
        disturbance=disturbance,
        saturation=saturation,
        engine=engines.reference_backend(engine),
    )
    unsupported = None  # why the compiled engine cannot run this, if it was asked for
    if engine in ("auto", "compiled"):
        unsupported = engines.compiled_unsupported(
            artifact, model, disturbance, sample_time, method, compensator
        )
    resolved = engines.resolve(engine, unsupported)
    law = FeedbackLaw(artifact, engine=plant.engine)
    loop = (
        ContinuousController(law)
        if sample_time is None
        else SampledController(law, sample_time, delay)
    )
    friction_fields = {
        k: v for k, v in getattr(model, "__dict__", {}).items() if not k.startswith("_")
    }
    config = {
        "controller": {
            "requested": str(controller),
            "name": artifact.name,
            "degree": artifact.degree,
            "method": artifact.method,
            "Q": [list(row) for row in artifact.Q],
            "R": [list(row) for row in artifact.R],
            "K": list(artifact.K),
            "folder": str(artifact.folder),
            "synthesized": artifact.synthesized,
            "sample_time": sample_time,
            "delay": bool(delay),
        },
        "design": design,
        "friction": {"model": friction_name, "class": type(model).__name__, **friction_fields},
        "plant": {
            "design_parameters": dict(artifact.design_parameters),
            "parameters": true_parameters.as_dict(),
            "cart_mass_scale": float(cart_mass_scale),
            "pendulum_mass_scale": float(pendulum_mass_scale),
            "disturbance": str(disturbance) or None,
            "saturation": saturation,
        },
        "x0": list(x0),
        "z0": z0,
        "t_final": t_final,
        "solver": {
            "rtol": rtol,
            "atol": atol,
            "method": method,
            "max_step": max_step,
            "bound": bound,
            "output_step": output_step,
            "engine": resolved,
            "engine_requested": engine,
            "engine_fallback": unsupported if resolved == "reference" else None,
            "reference_backend": plant.engine,
            "resampling": "cubic Hermite on the integrator's steps"
            if resolved == "reference"
            else "the compiled kernel's dense output (see solver.method)",
        },
        "artifacts": {
            "controller": {"folder": str(artifact.folder), "sha256": artifact.sha256},
            "dynamics": {"folder": str(dynamics.folder), "sha256": dynamics.sha256},
            "generator_versions": artifact.versions,
        },
        "versions": versions(),
    }
    return Setup(
        plant=plant,
        controller=loop,
        friction=model,
        x0=x0,
        z0=z0,
        t_final=t_final,
        output_step=output_step,
        rtol=rtol,
        atol=atol,
        method=method,
        max_step=max_step,
        bound=bound,
        config=config,
        compensator=compensator,
        engine=resolved,
    )


def _sided_times(t: np.ndarray) -> np.ndarray:
    """Times nudged to the side each row belongs to: repeated times are left, then right limits."""
    repeat_next = np.r_[t[1:] == t[:-1], False]
    repeat_prev = np.r_[False, t[1:] == t[:-1]]
    left = repeat_next & ~repeat_prev
    return np.where(
        left, np.nextafter(t, -np.inf), np.where(repeat_prev, np.nextafter(t, np.inf), t)
    )


def _sticking_force(plant: Plant, x: np.ndarray, force: np.ndarray) -> np.ndarray:
    """``F_req = (u + d) + a/b`` at each row: the friction that holds the cart at rest."""
    out = np.empty(len(x))
    for i, row in enumerate(x):
        a = plant.rhs(0.0, row, 0.0)[VELOCITY_INDEX]
        b = plant.rhs(0.0, row, 1.0)[VELOCITY_INDEX] - a
        out[i] = force[i] + a / b
    return out


def _friction_on_grid(model, plant, x, z, mode, force):
    v = x[:, VELOCITY_INDEX]
    if isinstance(model, NoFriction):
        return np.zeros_like(v)
    if model.is_dynamic:
        return np.asarray(model.force(v, z), dtype=float)
    if isinstance(model, Karnopp):
        return np.asarray(model.band_force(v, _sticking_force(plant, x, force)), dtype=float)
    if model.is_smoothed:
        return np.asarray(model.slip_force(v), dtype=float)
    out = mode * model.sliding_magnitude(v) + model.Fv * v
    stuck = mode == stick_slip.STUCK
    if np.any(stuck):
        out[stuck] = _sticking_force(plant, x[stuck], force[stuck])
    return out


def _hermite(t, y, dy, intervals, grid):
    """Cubic Hermite interpolation of rows ``y`` (slopes ``dy``) on ``intervals`` at ``grid``."""
    starts = t[intervals]
    j = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, intervals.size - 1)
    i0, i1 = intervals[j], intervals[j] + 1
    h = t[i1] - t[i0]
    s = ((grid - t[i0]) / h)[:, None]
    h = h[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * y[i0] + h10 * h * dy[i0] + h01 * y[i1] + h11 * h * dy[i1], i0


def _states_on_output_grid(setup: Setup, sol, dx):
    """``(grid, x, z, mode)`` on the output grid: every ``setup.output_step`` from ``sol.t[0]``
    to the last time reached; ``sol.x`` interpolated (cubic Hermite) with the slopes ``dx``,
    the bristle state ``sol.z`` (or None) with the friction model's ``dz/dt``, the mode held."""
    model = setup.friction
    t, x = sol.t, sol.x
    t_end = float(t[-1])
    n = int(math.floor((t_end - t[0]) / setup.output_step + 1e-9))
    grid = t[0] + setup.output_step * np.arange(n + 1)
    grid = grid[grid <= t_end]
    intervals = np.flatnonzero(t[1:] > t[:-1])
    if intervals.size == 0:  # nothing integrated (e.g. fell at t0)
        rows = np.zeros(grid.size, dtype=int)
        xg, zg = x[rows], (None if sol.z is None else sol.z[rows])
    else:
        xg, rows = _hermite(t, x, dx, intervals, grid)
        zg = None
        if sol.z is not None:
            dz = model.state_derivative(x[:, VELOCITY_INDEX], sol.z)
            zg = _hermite(t, sol.z[:, None], np.asarray(dz)[:, None], intervals, grid)[0][:, 0]
    return grid, xg, zg, sol.mode[rows]


def _resample(setup: Setup, sol: stick_slip.StickSlipResult, command):
    plant, model = setup.plant, setup.friction
    t, x = sol.t, sol.x
    sided = _sided_times(t)
    u_rows = np.array([plant.actuator(float(v)) for v in command.at(sided, x)])
    force_rows = u_rows + plant.disturbance.values(sided)
    applied = force_rows - sol.friction
    dx = np.array([plant.rhs(0.0, x[i], applied[i]) for i in range(t.size)])
    grid, xg, zg, mode = _states_on_output_grid(setup, sol, dx)
    ug = np.array([plant.actuator(float(v)) for v in command.at(grid, xg)])
    dg = plant.disturbance.values(grid)
    fg = _friction_on_grid(model, plant, xg, zg, mode, ug + dg)
    return grid, xg, ug, dg, fg, mode, zg


def _metrics(result_fields: dict) -> dict:
    """Figures of :func:`sim.metrics.summary` (error and control energy, settling, limit cycle)."""
    from sim import metrics

    t, fell = result_fields["t"], result_fields["status"] == "fell"
    base = {
        "fell": fell,
        "time_of_fall": result_fields["fall_time"],
        "status": result_fields["status"],
    }
    if t.size < 2:  # nothing to integrate over (e.g. fell at t0)
        return base
    summary = metrics.summary(
        t,
        result_fields["x"],
        result_fields["u"],
        fell=fell,
        time_of_fall=result_fields["fall_time"],
    )
    return {**summary, "status": result_fields["status"]}


def _integrate(setup, rhs, x0, u, command):
    """One reference-engine integration (:func:`sim.stick_slip.simulate`) with the setup's
    solver options, the pulse and sampling instants as breakpoints and the fall condition."""
    plant = setup.plant
    breakpoints = sorted(set(plant.disturbance.breakpoints) | set(command.breakpoints))
    return stick_slip.simulate(
        rhs,
        x0,
        (0.0, setup.t_final),
        setup.friction,
        u=u,
        position_index=POSITION_INDEX,
        velocity_index=VELOCITY_INDEX,
        breakpoints=breakpoints,
        stop=lambda t, x: abs(x[THETA_INDEX]) - math.pi / 2,
        z0=setup.z0,
        rtol=setup.rtol,
        atol=setup.atol,
        method=setup.method,
        max_step=setup.max_step,
        bound=setup.bound,
    )


def _config(setup: Setup, solver: dict, **extra) -> dict:
    """``setup.config`` with ``solver`` merged into its ``"solver"`` entry and ``extra`` added
    (a copy: ``setup`` is left as it was)."""
    config = dict(setup.config)
    config["solver"] = dict(config["solver"], **solver)
    config.update(extra)
    return config


def _reference_result(setup: Setup, sol, on_grid, config: dict, compensator=None):
    """:class:`SimulationResult` of a reference-engine run: ``sol`` from :func:`_integrate`,
    ``on_grid`` = ``(t, x, u, disturbance, friction, mode, z)`` from the resampling."""
    t, x, u_grid, d, f, mode, z = on_grid
    t_end = float(sol.t[-1])
    fields = dict(
        t=t,
        x=x,
        u=u_grid,
        disturbance=d,
        friction=f,
        mode=mode,
        z=z,
        status=sol.status,
        message=sol.message,
        fall_time=t_end if sol.status == "fell" else None,
        t_end=t_end,
        event_times=sol.event_times,
    )
    return SimulationResult(
        **fields, config=config, metrics=_metrics(fields), solution=sol, compensator=compensator
    )


#: How the compiled kernel's methods fill the output grid.
DENSE_OUTPUT = {
    "dopri5": "DOPRI5 dense output, 4th order (compiled kernel)",
    "dop853": "DOP853 dense output, 7th order (compiled kernel)",
    "rodas4": "cubic Hermite on RODAS4's steps (compiled kernel)",
    "rk4": "cubic Hermite on RK4's steps (compiled kernel)",
}


def run(setup: Setup) -> SimulationResult:
    """Integrate the loop described by ``setup`` (from :func:`prepare`)."""
    if setup.compensator is not None:
        return _run_compensated(setup)
    if setup.engine == "compiled":
        fields = engines.compiled_fields(setup)
        method = fields.pop("method")
        solver = {
            "method": method,
            "counts": fields.pop("counts"),
            "resampling": DENSE_OUTPUT[method],
        }
        config = _config(setup, solver)
        return SimulationResult(**fields, config=config, metrics=_metrics(fields), solution=None)
    plant = setup.plant
    command = setup.controller.start(0.0, setup.t_final)

    def u(t, x):
        return plant.input_force(t, command(t, x))

    sol = _integrate(setup, plant.rhs, setup.x0, u, command)
    config = _config(setup, {"method": sol.method})
    return _reference_result(setup, sol, _resample(setup, sol, command), config)


def _compensated_loop(setup: Setup, command, comp):
    """Right-hand side and input of the plant state augmented by the compensator's states."""
    plant, n = setup.plant, len(setup.x0)

    def seen(t, xa):
        x, w = xa[:n], xa[n:]
        return x, w, command(t, comp.measurement(t, x, w))

    def u(t, xa):
        x, w, uc = seen(t, xa)
        return plant.input_force(t, uc + comp.force(t, x, w))

    def rhs(t, xa, applied):
        x, w, uc = seen(t, xa)
        return np.concatenate([plant.rhs(t, x, applied), comp.derivative(t, x, w, uc)])

    return rhs, u


def _resample_compensated(setup: Setup, sol, command, comp):
    """:func:`_resample` for the augmented state: slopes from the plant and the compensator."""
    plant, model, n = setup.plant, setup.friction, len(setup.x0)
    t, xa = sol.t, sol.x
    sided = _sided_times(t)

    def loop_values(times, rows):
        k = range(len(times))
        meas = np.array([comp.measurement(times[i], rows[i, :n], rows[i, n:]) for i in k])
        uc = np.asarray(command.at(times, meas), dtype=float)
        fc = np.array([comp.force(times[i], rows[i, :n], rows[i, n:]) for i in k])
        ua = np.array([plant.actuator(float(v)) for v in uc + fc])
        return meas, uc, fc, ua

    _, uc_rows, _, ua_rows = loop_values(sided, xa)
    applied = ua_rows + plant.disturbance.values(sided) - sol.friction
    dxa = np.array(
        [
            np.concatenate(
                [
                    plant.rhs(0.0, xa[i, :n], applied[i]),
                    comp.derivative(t[i], xa[i, :n], xa[i, n:], uc_rows[i]),
                ]
            )
            for i in range(t.size)
        ]
    )
    grid, xg, zg, mode = _states_on_output_grid(setup, sol, dxa)
    meas, uc, fc, ug = loop_values(grid, xg)
    dg = plant.disturbance.values(grid)
    fg = _friction_on_grid(model, plant, xg[:, :n], zg, mode, ug + dg)
    extra = {"states": xg[:, n:], "force": fc, "measured": meas, "command": uc}
    return grid, xg[:, :n], ug, dg, fg, mode, zg, extra


def _run_compensated(setup: Setup) -> SimulationResult:
    """:func:`run` with ``setup.compensator`` in the loop (reference path only)."""
    comp = setup.compensator
    command = setup.controller.start(0.0, setup.t_final)
    rhs, u = _compensated_loop(setup, command, comp)
    w0 = np.asarray(comp.initial_state(), dtype=float).reshape(-1)
    if w0.size != comp.n_states:
        raise ValueError(f"compensator: {w0.size} initial states, n_states = {comp.n_states}")
    x0 = np.concatenate([np.asarray(setup.x0, dtype=float), w0])
    sol = _integrate(setup, rhs, x0, u, command)
    *on_grid, extra = _resample_compensated(setup, sol, command, comp)
    describe = getattr(comp, "describe", None)
    config = _config(
        setup,
        {"method": sol.method, "engine": "reference"},
        compensator=describe() if callable(describe) else type(comp).__name__,
    )
    return _reference_result(setup, sol, on_grid, config, compensator=extra)


def simulate(
    controller: str = "noc3",
    friction="lugre",
    x0=PAPER_X0,
    t_final: float = 30.0,
    **options,
) -> SimulationResult:
    """Simulate the closed loop: a generated controller on the SIPC with friction.

    Parameters
    ----------
    controller : ``lqr``, ``noc3``, ``noc5``, ``eq19`` or a full name (``sipc_noc3``).
    friction : model name (``none``, ``classic``, ``exponential``, ``lugre``, ``dahl``,
        ``karnopp``) or a :mod:`sim.friction` model.
    x0 : initial state ``[X, theta, Xdot, thetadot]``. t_final : end time (s), > 0.
    q, r : weights (diagonal of Q, scalar R); default the generated set's ``Q = I4, R = 1``.
        Other weights are synthesised on demand into the cache (a separate ``synth`` process).
    sample_time : zero-order hold period (s); None for continuous-time feedback.
    delay : one-sample computation delay (needs ``sample_time``).
    cart_mass_scale, pendulum_mass_scale : true masses relative to the design (e.g. 1.2, 1.1).
    disturbance : ``"pulse:START:END:AMPLITUDE"`` (``+`` joins several) or a Disturbance.
    saturation : actuator limit (N) or None. friction_params : overrides of Table 2.
    smoothing_width : replace ``sign(v)`` by ``tanh(v / width)`` (no true sticking).
    design : design model, ``"frictionless"`` (section 2C) or ``"viscous"`` (``Fv Xdot`` in the
        design; controllers synthesised on demand on ``sipc_viscous``).
    z0 : initial bristle state. rtol, atol, method, max_step : solver settings (method None:
        DOP853 for the switching and frictionless paths, LSODA for LuGre, Dahl and smoothed
        models; ``max_step`` bounds the resampling error, see ``MAX_STEP``).
    output_step : uniform output grid step (s). bound : divergence threshold on ``max |x_i|``.
    engine : ``"auto"`` (compiled kernel when it can run the configuration, else reference),
        ``"compiled"``, ``"reference"``, or ``"c"`` / ``"casadi"`` (reference, evaluating the
        generated functions via ctypes or CasADi); see :mod:`sim.engine`.
    generated : folder of generated artefacts (default ``$HJB_GENERATED`` or ``generated/``).
    compensator : a friction compensator (module docstring; :func:`sim.compensators.build`).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError, sim.artifacts.ArtifactError
        Bad input or missing artefacts (before anything is integrated).
    """
    return run(prepare(controller, friction, x0, t_final, **options))


class _CallableModule(types.ModuleType):
    """``import sim.simulate; sim.simulate(...)`` calls the function, not the module."""

    def __call__(self, *args, **kwargs):
        return simulate(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
