"""Closed-loop simulation of a generated controller on its plant, with friction at its contacts.

    from sim.simulate import simulate
    result = simulate("noc3", "lugre", x0=(0, 0.3488, 0, 0), t_final=30.0)     # the SIPC
    result = simulate("furuta_noc3", {"arm": "lugre", "pendulum": "classic"},
                      friction_params={"arm": {"Fc": 0.003}}, generated="furuta_out")
    result.status, result.t, result.x, result.u, result.friction, result.metrics, result.config
    result.state_names, result.input_names, result.contact_names

(``import sim.simulate`` gives a module that can itself be called like the function.)

Any plant ``synth`` wrote (``synth generate``, ``synth design``): the plant's facts come from
the folder's manifest (:mod:`sim.facts`), its dynamics with the contact forces and its failure
margin from the generated ``NAME_contacts`` (:mod:`sim.artifacts`). Loop (contract A of
issue 13): plant :class:`sim.plant.Plant` (true parameters by name, disturbance on a named
input, saturation), controller :mod:`sim.controllers` (continuous or zero-order hold), one
friction model per contact (:mod:`sim.friction`, parameters by name, defaults from the
contact's manifest parameters), integrated by :func:`sim.stick_slip.simulate_contacts` (true
stick-slip per contact for the static models, LSODA for LuGre). The run stops with status
``"fell"`` when the plant's failure predicate fires (``|theta| = pi/2`` for the SIPC) and
``"diverged"`` when a state is non-finite or reaches ``bound``: no exception, no NaN.

Output grid: the integrator's steps (with left and right limits at events and breakpoints) are
resampled to a uniform grid of ``output_step`` by piecewise cubic Hermite interpolation, the
slopes being the plant's own ``xdot`` at each step: fourth-order accurate, so resampling adds
far less error than the solver tolerance. ``u`` is the actuator output ``sat(u(x))`` and
``friction`` is re-evaluated from the resampled state and mode; the raw steps are kept in
``result.solution``.

Compensator hook (issue 5): ``compensator=`` an object with ``n_states``, ``initial_state()``,
``measurement(t, x, w)`` (the state the controller sees), ``force(t, x, w)`` (added to the
controller's command on the input ``input``, an index, default the first) and ``derivative(t, x, w, u)`` (``w``: its own
states, ``u``: the controller's command). Its states are appended to the plant state and
integrated with it (the bristle states ``z`` after them); it never sees ``z``. The compiled
engine runs the compensators of :mod:`sim.compensators` (its C table,
:func:`sim.compiled.run_compiled`); others take the reference path; ``result.compensator``
holds its states, force and the measured state on the grid.

Design model (NOTES.md): ``design="frictionless"`` (the default) means the controller was
designed on the simulated plant itself (the SIPC: eq. (1) without friction, as in section
2C); ``design="viscous"`` means it was designed on the plant spec ``<plant>_viscous``
(:data:`DESIGNS`; the folder's default plant, :func:`sim.artifacts.default_plant`), which
``synth`` has for the SIPC: ``synth.plants.sipc_viscous`` (cart force ``u - Fv Xdot``, Fv = 3
N s/m; synthesised on demand). The simulated plant is ``<plant>`` either way: the real
friction, viscous term included, comes from the friction model. For a plant whose folder
holds no such design, ``design="viscous"`` is one error naming what the folder holds.
"""

from __future__ import annotations

import math
import sys
import types
from dataclasses import dataclass, field

import numpy as np

from sim import engine as engines
from sim import stick_slip
from sim.artifacts import (
    ArtifactError,
    default_plant,
    generated_dir,
    load_controller,
    load_dynamics,
)
from sim.compiled import check_output_rows, check_tolerances
from sim.controllers import ContinuousController, FeedbackLaw, SampledController
from sim.friction import resolve as resolve_friction
from sim.plant import Disturbance, Plant, true_parameters
from sim.provenance import versions

__all__ = ["DESIGNS", "Setup", "SimulationResult", "prepare", "run", "simulate"]

#: Design models the harness knows: the suffix of the design plant's spec on the simulated
#: plant's (``viscous``: the SIPC's ``sipc_viscous``; ``frictionless``: the plant itself).
DESIGNS = {"frictionless": "", "viscous": "_viscous"}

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
    x : (N, n) states on the grid, in the order of ``state_names``.
    u : (N, m) actuator output ``sat(u(x))`` per input (``input_names``).
    disturbance : (N,) the additive signal ``d(t)`` on the disturbed input
        (``config["plant"]["disturbance_input"]``).
    friction : (N, k) contact forces ``F`` (``contact_names``), each opposing its velocity.
    mode : (N, k) stick-slip mode per contact (:mod:`sim.stick_slip`: -1, 0, 1, or 2 for
        a model that does not switch).
    z : (N, n_z) internal states of the dynamic friction models (LuGre/Dahl bristles), in
        contact order, or None.
    status : ``"ok"``, ``"fell"`` (the failure predicate fired), ``"diverged"``,
        ``"chattering"`` or ``"failed"``.
    message : one line. fall_time : time the failure predicate fired, or None.
    t_end : last time reached. event_times : mode switches (s).
    config : the resolved configuration, with versions and artefact digests.
    metrics : :func:`sim.metrics.summary` of the output grid, plus ``status``.
    solution : the integrator's raw :class:`sim.stick_slip.StickSlipResult`.
    compensator : with a compensator, ``{"states", "force", "measured", "command"}`` on the
        grid, else None.
    state_names, input_names, contact_names : the plant's names (:mod:`sim.facts`).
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
    state_names: tuple = ()
    input_names: tuple = ()
    contact_names: tuple = ()

    @property
    def fell(self) -> bool:
        """True if the plant's failure predicate fired."""
        return self.status == "fell"

    def state(self, name: str) -> np.ndarray:
        """The column of state ``name`` (N,)."""
        return self.x[:, _index(self.state_names, name, "state")]

    def input(self, name: str) -> np.ndarray:
        """The column of input ``name`` (N,)."""
        return self.u[:, _index(self.input_names, name, "input")]

    def contact_force(self, name: str) -> np.ndarray:
        """The friction force at contact ``name`` (N,)."""
        return self.friction[:, _index(self.contact_names, name, "contact")]


def _index(names, name, what) -> int:
    if name not in names:
        raise ValueError(f"no {what} {name!r} (known: {', '.join(names) or 'none'})")
    return list(names).index(name)


@dataclass(frozen=True)
class Setup:
    """Everything :func:`run` needs, validated and loaded by :func:`prepare`."""

    plant: Plant
    controller: ContinuousController | SampledController
    #: one friction model per contact, in the order of ``plant.facts.contacts``
    frictions: tuple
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

    @property
    def facts(self):
        """The plant's :class:`sim.facts.PlantFacts`."""
        return self.plant.facts

    @property
    def friction(self):
        """The friction model of a plant with one contact (the SIPC's cart)."""
        if len(self.frictions) != 1:
            raise ValueError(f"plant {self.facts.name} has {len(self.frictions)} contacts")
        return self.frictions[0]

    def contacts(self) -> list[stick_slip.Contact]:
        """The contacts as :func:`sim.stick_slip.simulate_contacts` takes them."""
        return [
            stick_slip.Contact(c.velocity_index, model, c.name)
            for c, model in zip(self.facts.contacts, self.frictions, strict=True)
        ]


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


def per_contact(facts, friction, friction_params) -> list[tuple[str, object, dict]]:
    """``[(contact, name or model, overrides)]`` in contact order from ``friction`` (a model or
    name for a plant with one contact, or ``{contact: model or name}``; contacts not named
    have no friction) and ``friction_params`` (``{param: value}`` for one contact, or
    ``{contact: {param: value}}``): the rule of ``sim run --friction``, and of ``sim roa``.
    ``facts``: anything with the plant's ``name`` and ``contact_names``.

    Raises
    ------
    ValueError
        An unknown contact, one model for a plant with several contacts, parameters for a
        contact that is not there.
    """
    names = facts.contact_names
    listed = ", ".join(names) or "none"
    if isinstance(friction, dict):
        unknown = sorted(set(friction) - set(names))
        if unknown:
            raise ValueError(
                f"friction: plant {facts.name} has no contact {unknown[0]!r} (contacts: {listed})"
            )
        chosen = {c: friction.get(c, "none") for c in names}
    elif len(names) == 1:
        chosen = {names[0]: friction}
    elif not names:
        if not (isinstance(friction, str) and friction.strip().lower() == "none"):
            raise ValueError(f"plant {facts.name} has no contacts: friction must be 'none'")
        chosen = {}
    else:
        raise ValueError(
            f"plant {facts.name} has {len(names)} contacts ({listed}): give friction as "
            "{contact: model}"
        )
    params = dict(friction_params or {})
    nested = params and all(isinstance(v, dict) for v in params.values())
    if nested:
        unknown = sorted(set(params) - set(names))
        if unknown:
            raise ValueError(
                f"friction_params: plant {facts.name} has no contact {unknown[0]!r} "
                f"(contacts: {listed})"
            )
        by_contact = {c: dict(params.get(c, {})) for c in names}
    elif params:
        if len(names) != 1:
            raise ValueError(
                f"friction_params: plant {facts.name} has {len(names)} contacts ({listed}): "
                "give {contact: {name: value}}"
            )
        by_contact = {names[0]: params}
    else:
        by_contact = {c: {} for c in names}
    return [(c, chosen[c], by_contact[c]) for c in names]


def _friction_model(contact, friction, overrides, smoothing_width):
    """The model at ``contact`` (:class:`sim.facts.ContactFacts`): by name with the contact's
    manifest parameters as defaults (those the model has) and ``overrides``, or as given."""
    from sim.friction import parameter_names, physical_parameter_names

    if isinstance(friction, str):
        known = parameter_names(friction)
        given = {**{k: v for k, v in contact.parameters.items() if k in known}, **overrides}
        missing = [p for p in physical_parameter_names(friction) if p not in given]
        if missing:
            raise ValueError(
                f"friction at contact {contact.name}: model {friction.strip().lower()!r} needs "
                f"{', '.join(missing)}, which the contact does not declare: give them "
                f"(e.g. --friction-param {contact.name}.{missing[0]}=VALUE)"
            )
        model = resolve_friction(friction, given)
    else:
        model = resolve_friction(friction, overrides)
    if smoothing_width is not None:
        model = model.smoothed(smoothing_width)
    return model


def _x0(facts, x0) -> tuple[float, ...]:
    if x0 is None:
        if facts.initial_state is None:
            raise ValueError(
                f"plant {facts.name} declares no initial_state: give x0 "
                f"({', '.join(facts.state_names)})"
            )
        return tuple(facts.initial_state)
    try:
        values = tuple(float(v) for v in x0)
    except (TypeError, ValueError):
        raise ValueError(f"x0 must be {facts.n} numbers, got {x0!r}") from None
    if len(values) != facts.n:
        raise ValueError(
            f"x0 must have {facts.n} entries ({', '.join(facts.state_names)}), got {len(values)}"
        )
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"x0 must be finite, got {values}")
    return values


def kinematic_rows(plant: Plant) -> dict[int, int]:
    """``{i: j}`` for the states ``q_i`` whose rate is another state ``x_j`` (the kinematic
    rows ``q' = qdot`` of a mechanical plant: ``x_j`` is the velocity of the position
    ``q_i``), found at two probe states. Found once per plant: its generated dynamics (by
    their sha256), backend and parameters; every time for a stand-in with only ``facts`` and
    ``rhs``."""
    dynamics = getattr(plant, "artifact", None)
    if dynamics is None:
        return _kinematic_rows(plant)
    key = (
        str(dynamics.folder),
        dynamics.name,
        tuple(sorted(dynamics.sha256.items())),
        plant.engine,
        tuple(plant.parameters.items()),
    )
    rows = _KINEMATIC_ROWS.get(key)
    if rows is None:
        if len(_KINEMATIC_ROWS) >= 256:
            _KINEMATIC_ROWS.clear()
        rows = _KINEMATIC_ROWS[key] = _kinematic_rows(plant)
    return dict(rows)


#: :func:`kinematic_rows` of the plants asked about (two evaluations of the dynamics each).
_KINEMATIC_ROWS: dict[tuple, dict[int, int]] = {}


def _kinematic_rows(plant: Plant) -> dict[int, int]:
    n, m, k = plant.facts.n, plant.facts.m, plant.facts.k
    rng = np.random.default_rng(0)
    probes = np.array([rng.uniform(0.1, 0.2, n) * rng.choice([-1.0, 1.0], n) for _ in range(2)])
    rates = np.array([plant.rhs(0.0, p, np.zeros(m), np.zeros(k)) for p in probes])
    # same[i, j]: the rate of state i equals state j at both probes
    same = np.all(rates[:, :, None] == probes[:, None, :], axis=0)
    return {i: int(np.argmax(same[i])) for i in range(n) if same[i].any()}


def _coordinates(plant: Plant) -> list[int]:
    """Indices of the configuration coordinates (:func:`kinematic_rows`); all states if there
    are none. The error signal of the metrics."""
    return sorted(kinematic_rows(plant)) or list(range(plant.facts.n))


def plant_coordinates(generated=None, plant: str | None = None) -> tuple[int, ...]:
    """Indices of the configuration coordinates of ``plant`` (its spec; default the folder's
    plant) in ``generated``: :func:`_coordinates` of its dynamics at the default parameters,
    the error signal of :func:`sim.metrics.summary`, for callers without a run's setup (the
    sweep's rows)."""
    folder = generated_dir(generated)
    dynamics = load_dynamics(folder, plant or default_plant(folder))
    return tuple(_coordinates(Plant(dynamics, true_parameters(dynamics.facts))))


def prepare(
    controller: str = "noc3",
    friction="lugre",
    x0=None,
    t_final: float = 30.0,
    *,
    q=None,
    r=None,
    sample_time: float | None = None,
    delay: bool = False,
    parameters: dict | None = None,
    parameter_scales: dict | None = None,
    disturbance: str | Disturbance | None = None,
    disturbance_input: str | None = None,
    saturation=None,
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
        Bad input (unknown controller, contact or friction model, malformed x0, ...).
    sim.artifacts.ArtifactError
        Missing or inconsistent generated files, or a failed synthesis.
    """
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
    if smoothing_width is not None:
        smoothing_width = _positive("smoothing_width", smoothing_width)
    if not isinstance(disturbance, Disturbance):
        disturbance = Disturbance.parse(disturbance)
    if sample_time is not None:
        sample_time = _positive("sample_time", sample_time)
    elif delay:
        raise ValueError("delay needs a sample_time (it is a one-sample delay)")

    simulated = design_plant = None
    if DESIGNS[design]:  # designed on another spec than the simulated plant's
        simulated = default_plant(generated_dir(generated))
        design_plant = simulated + DESIGNS[design]
    artifact = load_controller(controller, q, r, generated=generated, plant=design_plant)
    simulated = simulated or artifact.plant
    dynamics = load_dynamics(generated, simulated)
    facts = dynamics.facts
    if artifact.state_names and tuple(artifact.state_names) != facts.state_names:
        raise ArtifactError(
            f"{artifact.name} takes the states {list(artifact.state_names)}, the plant "
            f"{facts.name} has {list(facts.state_names)}"
        )
    x0 = _x0(facts, x0)
    chosen = per_contact(facts, friction, friction_params)
    models = [_friction_model(facts.contact(c), f, o, smoothing_width) for c, f, o in chosen]
    true = true_parameters(facts, artifact.design_parameters, parameters, parameter_scales)
    plant = Plant(
        dynamics,
        true,
        disturbance=disturbance,
        disturbance_input=disturbance_input,
        saturation=saturation,
        engine=engines.reference_backend(engine),
    )
    unsupported = None  # why the compiled engine cannot run this, if it was asked for
    if engine in ("auto", "compiled"):
        unsupported = engines.compiled_unsupported(
            artifact, models, disturbance, sample_time, method, compensator, plant
        )
    resolved = engines.resolve(engine, unsupported)
    law = FeedbackLaw(artifact, engine=plant.engine)
    loop = (
        ContinuousController(law)
        if sample_time is None
        else SampledController(law, sample_time, delay)
    )
    friction_config = {}
    for contact, model, (_, given, _) in zip(facts.contacts, models, chosen, strict=True):
        fields = {k: v for k, v in getattr(model, "__dict__", {}).items() if not k.startswith("_")}
        name = given.strip().lower() if isinstance(given, str) else type(model).__name__
        friction_config[contact.name] = {"model": name, "class": type(model).__name__, **fields}
    single = friction_config[facts.contact_names[0]] if facts.k == 1 else None
    config = {
        "controller": {
            "requested": str(controller),
            "name": artifact.name,
            "plant": artifact.plant,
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
        # one contact: its model at the top (as before), every contact under "contacts"
        "friction": {**(single or {}), "contacts": friction_config},
        "plant": {
            "name": facts.name,
            "spec": facts.spec,
            "states": list(facts.state_names),
            "inputs": list(facts.input_names),
            "contacts": list(facts.contact_names),
            "failure": facts.failure,
            "units": {q.name: q.unit for q in (*facts.states, *facts.inputs) if q.unit},
            "design_parameters": dict(artifact.design_parameters),
            "parameters": dict(plant.parameters),
            "parameter_scales": {k: float(v) for k, v in dict(parameter_scales or {}).items()},
            "disturbance": str(disturbance) or None,
            "disturbance_input": plant.disturbance_input,
            "saturation": saturation,
            "coordinates": [facts.state_names[i] for i in _coordinates(plant)],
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
        # copies: the loaded artefacts are shared by later calls (sim.artifacts caches them)
        "artifacts": {
            "controller": {"folder": str(artifact.folder), "sha256": dict(artifact.sha256)},
            "dynamics": {"folder": str(dynamics.folder), "sha256": dict(dynamics.sha256)},
            "generator_versions": dict(artifact.versions),
        },
        "versions": versions(),
    }
    return Setup(
        plant=plant,
        controller=loop,
        frictions=tuple(models),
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
    the internal friction states ``sol.z`` (or None) with their models' ``dz/dt``, the modes
    held."""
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
            dz = np.column_stack(
                [
                    np.asarray(model.state_derivative(x[:, c.velocity_index], sol.z[:, j]))
                    for j, (c, model) in enumerate(_dynamic_contacts(setup))
                ]
            )
            zg = _hermite(t, sol.z, dz, intervals, grid)[0]
    return grid, xg, zg, sol.mode[rows]


def _dynamic_contacts(setup: Setup):
    """``[(contact facts, model)]`` of the contacts with internal states, in order."""
    return [
        (c, model)
        for c, model in zip(setup.facts.contacts, setup.frictions, strict=True)
        if model.n_states
    ]


def _forces_on_rows(setup: Setup, t, x, z, mode, inputs) -> np.ndarray:
    """Contact forces (N, k) at rows of ``x`` in ``mode`` with the plant inputs ``inputs``
    (N, m): the integrator's own rule (:class:`sim.stick_slip.ContactForces`)."""
    plant = setup.plant
    forces = stick_slip.ContactForces(setup.contacts(), x.shape[1])

    def rhs_at(i):
        return lambda _t, xr, F: plant.rhs(_t, xr, inputs[i], F)

    return forces.rows(rhs_at, t, x, z, mode)


def _actuated(plant: Plant, commands) -> np.ndarray:
    """``sat(command)`` per row, (N, m)."""
    commands = np.asarray(commands, dtype=float).reshape(len(commands), -1)
    return np.array([plant.actuator(row) for row in commands]).reshape(commands.shape)


def _disturbances(plant: Plant, times) -> np.ndarray:
    """``d(t)`` on the disturbed input at each time, as (N, m)."""
    d = np.zeros((len(times), plant.facts.m))
    if plant.facts.m:
        d[:, plant._d_index] = plant.disturbance.values(times)
    return d


def _resample(setup: Setup, sol: stick_slip.StickSlipResult, command):
    plant = setup.plant
    t, x = sol.t, sol.x
    sided = _sided_times(t)
    inputs = _actuated(plant, command.at(sided, x)) + _disturbances(plant, sided)
    dx = np.array([plant.rhs(0.0, x[i], inputs[i], sol.friction[i]) for i in range(t.size)])
    grid, xg, zg, mode = _states_on_output_grid(setup, sol, dx)
    ug = _actuated(plant, command.at(grid, xg))
    dg = plant.disturbance.values(grid)
    fg = _forces_on_rows(setup, grid, xg, zg, mode, ug + _disturbances(plant, grid))
    return grid, xg, ug, dg, fg, mode, zg


def _metrics(result_fields: dict, setup: Setup) -> dict:
    """Figures of :func:`sim.metrics.summary` (error and control energy, settling, limit
    cycle) by the plant's names."""
    from sim import metrics

    t, fell = result_fields["t"], result_fields["status"] == "fell"
    base = {
        "fell": fell,
        "time_of_fall": result_fields["fall_time"],
        "status": result_fields["status"],
    }
    if t.size < 2:  # nothing to integrate over (e.g. fell at t0)
        return base
    facts = setup.facts
    coordinates = [facts.state_index(s) for s in setup.config["plant"]["coordinates"]]
    summary = metrics.summary(
        t,
        result_fields["x"],
        result_fields["u"],
        fell=fell,
        time_of_fall=result_fields["fall_time"],
        state_names=facts.state_names,
        input_names=facts.input_names,
        coordinates=coordinates,
        units=setup.config["plant"]["units"],
    )
    return {**summary, "status": result_fields["status"]}


def _stop(setup: Setup):
    """The failure event ``g(x)`` (generated code) on the plant's states, or None."""
    if setup.facts.failure is None:
        return None
    n, plant = setup.facts.n, setup.plant
    return lambda t, x: plant.failure_margin(x[:n])


def _integrate(setup, rhs, x0, command):
    """One reference-engine integration (:func:`sim.stick_slip.simulate_contacts`) with the
    setup's solver options, the pulse and sampling instants as breakpoints and the plant's
    failure margin as the stop condition."""
    plant = setup.plant
    breakpoints = sorted(set(plant.disturbance.breakpoints) | set(command.breakpoints))
    return stick_slip.simulate_contacts(
        rhs,
        x0,
        (0.0, setup.t_final),
        setup.contacts(),
        breakpoints=breakpoints,
        stop=_stop(setup),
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


def _names(setup: Setup) -> dict:
    facts = setup.facts
    return dict(
        state_names=facts.state_names,
        input_names=facts.input_names,
        contact_names=facts.contact_names,
    )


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
        **fields,
        config=config,
        metrics=_metrics(fields, setup),
        solution=sol,
        compensator=compensator,
        **_names(setup),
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
    comp = setup.compensator
    compiled = setup.engine == "compiled"
    if comp is not None and (not compiled or engines.compensator_unsupported(comp)):
        return _run_compensated(setup)
    if compiled:
        fields = engines.compiled_fields(setup)
        method = fields.pop("method")
        extra = fields.pop("compensator")
        solver = {
            "method": method,
            "counts": fields.pop("counts"),
            "resampling": DENSE_OUTPUT[method],
        }
        describe = getattr(comp, "describe", None)
        described = {} if comp is None else {
            "compensator": describe() if callable(describe) else type(comp).__name__
        }  # fmt: skip
        config = _config(setup, solver, **described)
        return SimulationResult(
            **fields, config=config, metrics=_metrics(fields, setup), solution=None,
            compensator=extra, **_names(setup),
        )  # fmt: skip
    plant = setup.plant
    command = setup.controller.start(0.0, setup.t_final)

    def rhs(t, x, F):
        return plant.rhs(t, x, plant.input_force(t, command(t, x)), F)

    sol = _integrate(setup, rhs, setup.x0, command)
    config = _config(setup, {"method": sol.method})
    return _reference_result(setup, sol, _resample(setup, sol, command), config)


def _with_force(comp, command, force):
    """The controller's ``command`` (m,) or rows (N, m) with the compensator's ``force`` (a
    number or (N,)) added on its input ``comp.input`` (default the first)."""
    u = np.array(command, dtype=float)
    rows = np.ndim(force) > 0
    u = u.reshape(len(force), -1) if rows else np.atleast_1d(u)
    u[..., getattr(comp, "input", 0)] += force
    return u


def _compensated_loop(setup: Setup, command, comp):
    """Right-hand side of the plant state augmented by the compensator's states."""
    plant, n = setup.plant, len(setup.x0)

    def rhs(t, xa, F):
        x, w = xa[:n], xa[n:]
        uc = command(t, comp.measurement(t, x, w))
        applied = plant.input_force(t, _with_force(comp, uc, comp.force(t, x, w)))
        return np.concatenate([plant.rhs(t, x, applied, F), comp.derivative(t, x, w, uc)])

    return rhs


def _resample_compensated(setup: Setup, sol, command, comp):
    """:func:`_resample` for the augmented state: slopes from the plant and the compensator."""
    plant, n = setup.plant, len(setup.x0)
    t, xa = sol.t, sol.x
    sided = _sided_times(t)

    def loop_values(times, rows):
        k = range(len(times))
        meas = np.array([comp.measurement(times[i], rows[i, :n], rows[i, n:]) for i in k])
        uc = np.asarray(command.at(times, meas), dtype=float)
        fc = np.array([comp.force(times[i], rows[i, :n], rows[i, n:]) for i in k])
        ua = _actuated(plant, _with_force(comp, uc, fc))
        return meas, uc, fc, ua

    _, uc_rows, _, ua_rows = loop_values(sided, xa)
    inputs = ua_rows + _disturbances(plant, sided)
    dxa = np.array(
        [
            np.concatenate(
                [
                    plant.rhs(0.0, xa[i, :n], inputs[i], sol.friction[i]),
                    comp.derivative(t[i], xa[i, :n], xa[i, n:], uc_rows[i]),
                ]
            )
            for i in range(t.size)
        ]
    )
    grid, xg, zg, mode = _states_on_output_grid(setup, sol, dxa)
    meas, uc, fc, ug = loop_values(grid, xg)
    dg = plant.disturbance.values(grid)
    # the contact forces of the plant's own state (the compensator's states are not its)
    fg = _forces_on_rows(setup, grid, xg[:, :n], zg, mode, ug + _disturbances(plant, grid))
    extra = {"states": xg[:, n:], "force": fc, "measured": meas, "command": uc}
    return grid, xg[:, :n], ug, dg, fg, mode, zg, extra


def _run_compensated(setup: Setup) -> SimulationResult:
    """:func:`run` with ``setup.compensator`` in the loop on the reference path."""
    comp = setup.compensator
    command = setup.controller.start(0.0, setup.t_final)
    rhs = _compensated_loop(setup, command, comp)
    w0 = np.asarray(comp.initial_state(), dtype=float).reshape(-1)
    if w0.size != comp.n_states:
        raise ValueError(f"compensator: {w0.size} initial states, n_states = {comp.n_states}")
    x0 = np.concatenate([np.asarray(setup.x0, dtype=float), w0])
    sol = _integrate(setup, rhs, x0, command)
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
    x0=None,
    t_final: float = 30.0,
    **options,
) -> SimulationResult:
    """Simulate the closed loop: a generated controller on its plant with friction.

    Parameters
    ----------
    controller : a name the folder holds (``furuta_noc3``), or ``lqr``, ``nocD``, ``eq19``
        (degree and method) with the weights ``q``, ``r``, for the folder's plant.
    friction : for a plant with one contact a model name (``none``, ``classic``,
        ``exponential``, ``lugre``, ``dahl``, ``karnopp``) or a :mod:`sim.friction` model;
        for any plant ``{contact: name or model}`` (contacts not named: no friction).
    x0 : initial state, n entries in the order of the plant's states (default the plant's
        ``initial_state``; the SIPC's is the paper's ``[0, 0.3488, 0, 0]``).
    t_final : end time (s), > 0.
    q, r : weights (diagonals of Q and R); default the folder's identity weights. For the
        SIPC other weights are synthesised on demand into the cache (a separate ``synth``
        process); for other plants the folder must hold them.
    sample_time : zero-order hold period (s); None for continuous-time feedback.
    delay : one-sample computation delay (needs ``sample_time``).
    parameters : true plant parameters by name (default the controller's design values).
    parameter_scales : true parameter / design parameter by name (``{"M1": 1.2, "M2": 1.1}``).
    disturbance : ``"pulse:START:END:AMPLITUDE"`` (``+`` joins several) or a Disturbance,
        added to the input ``disturbance_input`` (a name; default the first input).
    saturation : actuator limit, one for every input or one per input, or None.
    friction_params : overrides of the friction parameters by name: ``{name: value}`` for a
        plant with one contact, ``{contact: {name: value}}`` for any; the defaults are the
        contact's manifest parameters (those the model has), then the model's own (Table 2).
    smoothing_width : replace ``sign(v)`` by ``tanh(v / width)`` at every static contact (no
        true sticking).
    design : the design model (:data:`DESIGNS`), ``"frictionless"`` (the plant itself) or
        ``"viscous"`` (``<plant>_viscous``: the SIPC's ``sipc_viscous``, ``Fv Xdot`` in the
        design, synthesised on demand).
    z0 : initial bristle state of every dynamic contact. rtol, atol, method, max_step : solver
        settings (method None: DOP853 for the switching and frictionless paths, LSODA when a
        contact is LuGre, Dahl or smoothed; ``max_step`` bounds the resampling error).
    output_step : uniform output grid step (s). bound : divergence threshold on ``max |x_i|``.
    engine : ``"auto"`` (compiled kernel when it can run the configuration, else reference;
        the choice and the reason are in ``result.config["solver"]``), ``"compiled"``,
        ``"reference"``, or ``"c"`` / ``"casadi"`` (reference, evaluating the generated
        functions via ctypes or CasADi); see :mod:`sim.engine`.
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
