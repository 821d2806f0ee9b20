"""Monte Carlo sweeps of the closed loop: sampled parameters, recorded seeds, resumable tables.

A use of the study runner (:mod:`sim.study`): the sampler is Monte Carlo (the TOML config:
what is sampled and how), the factory a compiled closed-loop run, the metric a flat row of
:func:`columns`; the result records the seed of every run so any one of them can be replayed
alone by its index.

    from sim.sweep import load_config, run_sweep, replay
    sweep = load_config("sweep.toml")
    table = run_sweep(sweep, "results/")           # local processes
    table = run_sweep(sweep, "results/", scheduler="tcp://10.0.0.5:8786")  # dask.distributed
    again = replay(sweep, 17)                        # the row of run 17, bit for bit

Config (data only)::

    [sweep]
    runs = 1000            # 1 .. 1 000 000 (MAX_RUNS)
    seed = 20261212        # root of numpy.random.SeedSequence
    t_final = 20.0
    chunk = 100            # runs per task and per append (optional)
    [solver]               # optional: the compiled kernel's integrator
    method = "auto"        # auto (per run: rodas4 for stiff LuGre sigma0, else dopri5),
                           # dopri5, dop853 or rodas4
    rtol = 1e-8            # 1e-14 .. 1e-2
    atol = 1e-10           # 1e-16 .. 1e-2
    out_step = 0.01        # metrics grid (s)
    max_steps = 50000      # step budget per run (at most 1e8): a run needing more is "max_steps"
    [parameters]           # each a number, a string, or one distribution table
    controller = {choice = ["lqr", "noc3", "noc5"]}
    friction = "lugre"
    q = [1, 1, 1, 1]       # diagonal of Q; {choice = [[1,1,1,1], [100,1,1,1]]}
    r = 1.0
    scale.M1 = {uniform = [0.8, 1.2]}   # the SIPC's cart mass, 0.8 .. 1.2 x its design value
    x0.theta = {uniform = [-0.5, 0.5]}
    Fc = {normal = [0.431, 0.03]}
    sigma0 = {loguniform = [60, 240]}

Parameters, by the plant's own names (the manifest of the generated folder, ``plants.<plant>``;
``[sweep] plant`` names it when the folder holds several): ``controller``, ``friction`` (none,
classic, exponential, lugre), ``q``, ``r`` (discrete: a constant or a ``choice``; each
combination is synthesised and compiled once, before the runs), ``x0.<state>`` (the initial
state, by state name; default the plant's ``initial_state``), ``scale.<parameter>`` (true plant
parameter over its design value, by parameter name; default 1), the friction model's parameters
``Fc``, ``Fs``, ``vs``, ``Fv``, ``sigma0``, ``sigma1`` (a model reads those it has), and
``saturation``. Per contact (the form of ``sim run --friction CONTACT=MODEL``):
``friction = {arm = "lugre", pendulum = {choice = ["none", "classic"]}}`` gives each contact
its model (contacts not named: none) and ``arm.Fc = {uniform = [0.002, 0.004]}`` a parameter
of one contact (over ``Fc``, which applies at every contact); for a plant with one contact
these read as ``friction`` and ``Fc``, and the results keep their columns. In TOML,
``x0.theta = {uniform = [-0.5, 0.5]}`` under ``[parameters]`` is the dotted key it reads as.
The older SIPC names ``<state>0`` (``theta0``) and those of :data:`RENAMED` are refused with one
line naming the new one (``x0.theta``, ``scale.M1``). Distributions:
``uniform = [lo, hi]`` and ``loguniform = [lo, hi]`` (``lo < hi``), ``normal = [mean, std]``
(``std > 0``), ``choice = [v, ...]`` (non-empty).

Seeds: run ``i`` draws its parameters, in the order of :func:`parameter_names` (the plant's
parameters and states in manifest order), from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))`` (the ``i``-th child of
``SeedSequence(seed)``), so a run depends on the config and its index only, never on the
order, chunking or machine the sweep ran with (:class:`sim.study.MonteCarlo`).

Outputs in the results folder (:func:`sim.study.run_into`): ``results.csv`` (one row per run,
:func:`columns`, appended per
completed chunk), ``runs.jsonl`` (per run: index, seed, spawn key, sampled parameters, status
message), ``sweep.json`` (the config, its digest, the kernels used, versions) and the marker
:data:`synth.files.MARKER` (hjb-synth wrote this folder). A sweep started again on the same
folder with the same config skips the indices already written; a different config, or a
non-empty folder hjb-synth did not write, is an error (nothing is overwritten). One sweep at a
time writes a folder: it holds ``sweep.lock`` (:mod:`sim.lock`, owner pid and host) while it
runs, and a second one is refused. Its local worker processes end with it, even when it is
killed (:func:`run_chunk` watches the parent).

Failures are results: a run that falls (the plant's failure predicate), diverges, chatters or
is rejected by the kernel (for example a sampled mass <= 0) is a row with that ``status``.
Metrics per row: the error energy and the settling time of the configuration states (the first
half of the state, positions and angles: :func:`sim.metrics.configuration`), the control
energy, the largest ``|u|``, the final state, and a limit cycle of the first state
(:mod:`sim.metrics`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from sim.compiled import METHODS, check_output_rows, check_tolerances
from sim.study import MonteCarlo, Study, StudyError, Table, read_meta, read_rows, run_into
from synth.datafile import NestingError, toml_loads

__all__ = [
    "MAX_RUNS",
    "MAX_STEPS",
    "METRICS",
    "RENAMED",
    "PlantNames",
    "Sweep",
    "SweepError",
    "columns",
    "load_config",
    "load_results",
    "parameter_names",
    "parse_config",
    "plant_names",
    "reference_simulation",
    "replay",
    "run_one",
    "run_sweep",
    "sample",
    "study",
]


class SweepError(StudyError):
    """Bad sweep input (config, results folder, scheduler address): one line for the user."""


#: Discrete parameters (one kernel per combination), drawn first, in this order.
_DISCRETE = ("controller", "friction", "q", "r")
#: Friction model parameters (a model reads those it has), drawn after the states.
_FRICTION_PARAMS = ("Fc", "Fs", "vs", "Fv", "sigma0", "sigma1")
_DEFAULTS = {"controller": "lqr", "friction": "lugre", "r": 1.0}
#: Removed parameter names (the SIPC's bodies), and what to write instead; like ``<state>0``
#: (now ``x0.<state>``), a config using one is refused with one line naming the new name.
RENAMED = {"cart_mass_scale": "scale.M1", "pendulum_mass_scale": "scale.M2"}
_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")
#: Most runs of one sweep: a million rows of results.csv (about 200 MB) and, at the default
#: 50 000-step budget, hours of work on a laptop; a larger study is several sweeps.
MAX_RUNS = 1_000_000
#: Largest per-run step budget (the kernel's default, 1e8).
MAX_STEPS = 100_000_000
_SOLVER = {"method": "auto", "rtol": 1e-8, "atol": 1e-10, "out_step": 0.01, "max_steps": 50_000}
#: Adaptive methods of the compiled kernel a sweep may use (auto: sim.compiled.auto_method).
_SOLVER_METHODS = ("auto", *(m for m in METHODS if m != "rk4"))  # the adaptive ones
#: Outcome and metric columns of ``results.csv`` (after the index and the sampled values; the
#: final state's columns ``final.<state>`` come before the limit cycle's).
METRICS = (
    "status",
    "fell",
    "time_of_fall",
    "t_end",
    "error_energy",
    "control_energy",
    "max_abs_u",
    "settling_time",
)
_CYCLE = ("limit_cycle", "limit_cycle_amplitude", "limit_cycle_period", "n_steps", "n_rhs",
          "method")  # fmt: skip


@dataclass(frozen=True)
class PlantNames:
    """A plant's names from a generated folder's manifest (:mod:`sim.facts`), as plain data
    for the workers: its spec, states, parameters, default initial state, state units,
    contacts and failure predicate (text, or None)."""

    name: str
    states: tuple
    parameters: tuple
    initial_state: tuple
    units: tuple = ()
    contacts: tuple = ()
    failure: str | None = None
    #: the configuration coordinates (:func:`sim.simulate.plant_coordinates`): the states of
    #: the rows' error energy, settling time and limit cycle, as in :func:`sim.metrics.summary`
    coordinates: tuple = ()

    @property
    def contact_names(self) -> tuple:
        """The contacts, as :class:`sim.facts.PlantFacts` names them."""
        return self.contacts


def plant_names(generated=None, plant: str | None = None) -> PlantNames:
    """The names of ``plant`` (default: the folder's only plant) in ``generated``'s manifest.

    Raises
    ------
    SweepError
        No manifest, no such plant, or several plants and none named.
    """
    from sim.artifacts import ArtifactError, generated_dir
    from sim.facts import folder_plants

    folder = generated_dir(generated)
    try:
        plants = folder_plants(folder)
    except ArtifactError as exc:
        raise SweepError(str(exc)) from None
    if plant is None:
        if len(plants) != 1:
            raise SweepError(
                f"{folder} holds the plants {', '.join(sorted(plants)) or 'none'}: "
                "name one ([sweep] plant)"
            )
        plant = next(iter(plants))
    if plant not in plants:
        raise SweepError(
            f"{folder} has no plant {plant!r} (it holds {', '.join(sorted(plants)) or 'none'})"
        )
    facts = plants[plant]
    return PlantNames(
        name=plant,
        states=facts.state_names,
        parameters=facts.parameter_names,
        initial_state=tuple(facts.initial_state or (0.0,) * facts.n),
        units=tuple(q.unit or "" for q in facts.states),
        contacts=facts.contact_names,
        failure=facts.failure,
    )


def _per_contact(names: PlantNames) -> tuple:
    """The contacts that get parameters of their own: every one of a plant with several (a
    plant with one reads ``friction.<contact>`` and ``<contact>.<name>`` as ``friction`` and
    ``<name>``, :func:`_flat_parameters`)."""
    return names.contacts if len(names.contacts) > 1 else ()


def parameter_names(names: PlantNames) -> tuple:
    """Every sweep parameter of a plant, in the order they are drawn: for a plant with
    several contacts, ``friction.<contact>`` (its model, default ``friction``) and
    ``<contact>.<name>`` (its friction parameters, default ``<name>``) too."""
    contacts = _per_contact(names)
    return (
        *_DISCRETE,
        *(f"friction.{c}" for c in contacts),
        *(f"scale.{p}" for p in names.parameters),
        *(f"x0.{s}" for s in names.states),
        *_FRICTION_PARAMS,
        *(f"{c}.{k}" for c in contacts for k in _FRICTION_PARAMS),
        "saturation",
    )


def columns(names: PlantNames) -> tuple:
    """The columns of ``results.csv`` for a plant."""
    return (
        "index",
        *parameter_names(names),
        *METRICS,
        *(f"final.{s}" for s in names.states),
        *_CYCLE,
    )


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep config (plain data: it travels to workers as is).

    Attributes
    ----------
    runs, seed, t_final, chunk : as in the config. solver : ``{method, rtol, atol, out_step,
    max_steps}``. plant : the plant's names (:class:`PlantNames`).
    parameters : ``{name: spec}``, spec a constant or ``{distribution: arguments}``, by the
    names of :func:`parameter_names`.
    config : the config as read (for the record). digest : sha256 of its canonical JSON.
    """

    runs: int
    seed: int
    t_final: float
    chunk: int
    solver: dict
    parameters: dict
    config: dict
    digest: str
    plant: PlantNames


# ----------------------------------------------------------------------------- config


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SweepError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SweepError(f"{where}: must be finite, got {value!r}")
    return value


def _is_model(name: str) -> bool:
    """``friction`` or ``friction.<contact>``: a friction model's name."""
    return name == "friction" or name.startswith("friction.")


def _check_value(name: str, value, where: str, n_states: int):
    if name == "controller" or _is_model(name):
        if not isinstance(value, str) or not value.strip():
            raise SweepError(f"{where}: expected a name, got {value!r}")
        if _is_model(name):
            from sim.compiled import FRICTION_MODELS

            if value.strip().lower() not in FRICTION_MODELS:
                raise SweepError(
                    f"{where}: friction {value!r} is not one the compiled engine runs "
                    f"({', '.join(FRICTION_MODELS)})"
                )
        return value.strip().lower()
    if name == "q":
        if not isinstance(value, list) or len(value) != n_states:
            raise SweepError(
                f"{where}: expected the {n_states} diagonal entries of Q, got {value!r}"
            )
        return [_number(where, v) for v in value]
    return _number(where, value)


def _parameter_spec(name: str, spec, n_states: int):
    where = f"parameters.{name}"
    if not isinstance(spec, dict):
        return _check_value(name, spec, where, n_states)
    if len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
        raise SweepError(
            f"{where}: expected a value or one of {{{', '.join(_DISTRIBUTIONS)} = ...}}, "
            f"got {spec!r}"
        )
    kind, args = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise SweepError(f"{where}: choice needs a non-empty list, got {args!r}")
        return {"choice": [_check_value(name, v, f"{where}.choice", n_states) for v in args]}
    if name in _DISCRETE or _is_model(name):
        raise SweepError(f"{where}: {name} is discrete; give a value or a choice, not {kind}")
    if not isinstance(args, list) or len(args) != 2:
        raise SweepError(f"{where}: {kind} needs [a, b], got {args!r}")
    a, b = (_number(f"{where}.{kind}", v) for v in args)
    if kind == "normal":
        if not b > 0:
            raise SweepError(f"{where}: normal needs std > 0, got [{a:g}, {b:g}]")
    elif a > b:
        raise SweepError(f"{where}: inverted range [{a:g}, {b:g}] (need low < high)")
    elif a == b:
        raise SweepError(f"{where}: empty range [{a:g}, {b:g}] (give the constant {a:g})")
    elif kind == "loguniform" and not a > 0:
        raise SweepError(f"{where}: loguniform needs 0 < low, got [{a:g}, {b:g}]")
    return {kind: [a, b]}


def _flat_parameters(given: dict, names: PlantNames) -> dict:
    """``[parameters]`` with its ``x0``, ``scale``, ``friction`` and ``<contact>`` tables
    flattened to dotted names, and for a plant with one contact ``friction.<contact>`` and
    ``<contact>.<name>`` as ``friction`` and ``<name>``; a removed name (:data:`RENAMED`,
    ``<state>0``) is an error naming its replacement."""
    tables = ("x0", "scale", "friction", *names.contacts)
    single = {}
    if len(names.contacts) == 1:
        (contact,) = names.contacts
        single = {f"friction.{contact}": "friction"}
        single.update({f"{contact}.{k}": k for k in _FRICTION_PARAMS})
    out: dict = {}
    for key, value in given.items():
        if (
            key in tables
            and isinstance(value, dict)
            and not (len(value) == 1 and next(iter(value)) in _DISTRIBUTIONS)
        ):
            items = [(single.get(f"{key}.{k}", f"{key}.{k}"), v) for k, v in value.items()]
        elif key in RENAMED:
            raise SweepError(f"parameters: {key} was removed: write {RENAMED[key]}")
        elif key.endswith("0") and key[:-1] in names.states:
            raise SweepError(f"parameters: {key} was removed: write x0.{key[:-1]}")
        else:
            items = [(key, value)]
        for name, spec in items:
            if name in out:
                raise SweepError(f"parameters: {name} is given twice ({key} is another name)")
            out[name] = spec
    return out


def parse_config(config: dict, generated=None) -> Sweep:
    """Validate a sweep config (the TOML as a dict) against the plant of ``generated``'s
    manifest; see the module docstring.

    Raises
    ------
    SweepError
        Unknown keys or names, bad values, empty or inverted ranges, ``runs < 1``.
    """
    unknown = sorted(set(config) - {"sweep", "solver", "parameters"})
    if unknown:
        raise SweepError(f"unknown config section(s): {', '.join(unknown)}")
    for section in ("sweep", "solver", "parameters"):
        if not isinstance(config.get(section, {}), dict):
            raise SweepError(f"[{section}] must be a table, got {config[section]!r}")
    head = dict(config.get("sweep", {}))
    bad = sorted(set(head) - {"runs", "seed", "t_final", "chunk", "plant"})
    if bad:
        raise SweepError(f"sweep: unknown key(s) {', '.join(bad)}")
    runs = head.get("runs")
    if isinstance(runs, bool) or not isinstance(runs, int):
        raise SweepError(f"sweep.runs: expected an integer >= 1, got {runs!r}")
    if runs < 1:
        raise SweepError(f"sweep.runs: sample count must be >= 1, got {runs}")
    if runs > MAX_RUNS:
        raise SweepError(f"sweep.runs: at most {MAX_RUNS} (MAX_RUNS), got {runs}")
    seed = head.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"sweep.seed: expected an integer >= 0, got {seed!r}")
    t_final = _number("sweep.t_final", head.get("t_final", 20.0))
    if not t_final > 0:
        raise SweepError(f"sweep.t_final: must be > 0, got {t_final:g}")
    chunk = head.get("chunk", max(1, min(250, math.ceil(runs / 16))))
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise SweepError(f"sweep.chunk: expected an integer >= 1, got {chunk!r}")
    plant = head.get("plant")
    if plant is not None and not isinstance(plant, str):
        raise SweepError(f"sweep.plant: expected a plant name, got {plant!r}")
    solver = dict(_SOLVER)
    for key, value in config.get("solver", {}).items():
        if key not in _SOLVER:
            raise SweepError(f"solver: unknown key {key!r} (known: {', '.join(_SOLVER)})")
        if key == "method":
            if value not in _SOLVER_METHODS:
                known = ", ".join(_SOLVER_METHODS)
                raise SweepError(f"solver.method: expected one of {known}, got {value!r}")
            solver[key] = value
            continue
        solver[key] = _number(f"solver.{key}", value)
        if not solver[key] > 0:
            raise SweepError(f"solver.{key}: must be > 0, got {value!r}")
        if key == "max_steps":
            if solver[key] > MAX_STEPS:
                raise SweepError(f"solver.max_steps: at most {MAX_STEPS:.0e}, got {value!r}")
            solver[key] = int(solver[key])
    try:
        check_tolerances(solver["rtol"], solver["atol"], "solver.")
    except ValueError as exc:
        raise SweepError(str(exc)) from None
    try:
        check_output_rows(t_final, solver["out_step"], "solver.out_step:")
    except ValueError as exc:
        raise SweepError(str(exc)) from None
    names = plant_names(generated, plant)
    known = parameter_names(names)
    given = _flat_parameters(dict(config.get("parameters", {})), names)
    bad = sorted(set(given) - set(known))
    if bad:
        raise SweepError(f"parameters: unknown {', '.join(bad)} (known: {', '.join(known)})")
    n = len(names.states)
    parameters = {name: _parameter_spec(name, given[name], n) for name in known if name in given}
    defaults = {
        **_DEFAULTS,
        "q": [1.0] * n,
        **{f"scale.{p}": 1.0 for p in names.parameters},
        **{f"x0.{s}": v for s, v in zip(names.states, names.initial_state, strict=True)},
    }
    if any(name.startswith("friction.") for name in given) and "friction" not in given:
        defaults["friction"] = "none"  # {contact: model}: the contacts not named have none
    for name, value in defaults.items():
        parameters.setdefault(name, value)
    canonical = json.dumps(
        {"sweep": {"runs": runs, "seed": seed, "t_final": t_final, "chunk": chunk,
                   "plant": names.name},
         "solver": solver, "parameters": parameters},
        sort_keys=True,
    )  # fmt: skip
    return Sweep(
        runs=runs,
        seed=seed,
        t_final=t_final,
        chunk=chunk,
        solver=solver,
        parameters=parameters,
        config=config,
        digest=hashlib.sha256(canonical.encode()).hexdigest(),
        plant=replace(names, coordinates=_coordinates(generated, names.name)),
    )


def _coordinates(generated, plant: str) -> tuple[int, ...]:
    """:func:`sim.simulate.plant_coordinates`; a folder whose dynamics cannot be loaded is one
    line (:class:`SweepError`)."""
    from sim.artifacts import ArtifactError
    from sim.simulate import plant_coordinates

    try:
        return plant_coordinates(generated, plant)
    except ArtifactError as exc:
        raise SweepError(str(exc)) from None


def load_config(path, generated=None) -> Sweep:
    """Read and validate a TOML sweep config (:func:`parse_config`).

    Raises
    ------
    SweepError
        Unreadable file, TOML syntax error, or invalid content (:func:`parse_config`).
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SweepError(f"cannot read sweep config {path}: {exc.strerror or exc}") from None
    try:
        config = toml_loads(text, str(path))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not valid TOML ({exc})") from None
    except NestingError as exc:
        raise SweepError(str(exc)) from None
    return parse_config(config, generated)


# ----------------------------------------------------------------------------- sampling


def _draw(rng, spec):
    if not isinstance(spec, dict):
        return spec
    kind, args = next(iter(spec.items()))
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    a, b = args
    if kind == "uniform":
        return float(rng.uniform(a, b))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(a), math.log(b))))
    return float(rng.normal(a, b))


def _draw_all(sweep: Sweep, rng) -> dict:
    """The parameters of one run, drawn from ``rng`` in :func:`parameter_names` order."""
    return {
        name: _draw(rng, sweep.parameters[name])
        for name in parameter_names(sweep.plant)
        if name in sweep.parameters
    }


def _sampler(sweep: Sweep) -> MonteCarlo:
    return MonteCarlo(sweep.runs, sweep.seed, functools.partial(_draw_all, sweep))


def sample(sweep: Sweep, index: int) -> dict:
    """Parameters of run ``index``: drawn from its own child seed (module docstring)."""
    if not 0 <= int(index) < sweep.runs:
        raise SweepError(f"run index {index} is outside 0..{sweep.runs - 1}")
    return _sampler(sweep).point(int(index))


def _kernel_key(controller: str, q, r) -> str:
    return json.dumps([controller, [float(v) for v in q], float(r)])


def _combinations(sweep: Sweep):
    def options(name):
        spec = sweep.parameters[name]
        return spec["choice"] if isinstance(spec, dict) else [spec]

    for c in options("controller"):
        for q in options("q"):
            for r in options("r"):
                yield c, q, r


def prepare_kernels(sweep: Sweep, generated=None) -> dict:
    """``{key: {"name", "folder", "sha256", "design", "engine"}}`` of every controller the
    sweep can draw, synthesised if needed and compiled once (into the shared cache) before any
    run: ``engine`` ``"compiled"``, any number of contacts and inputs. A controller whose
    folder holds no closed-loop kernel (``synth`` writes none for a plant whose contact forces
    do not enter affinely) runs in :func:`sim.simulate`'s reference engine (``engine``
    ``"reference"``; its ``sha256`` covers the controller's files).

    Raises
    ------
    SweepError
        Unknown controller, failed synthesis, or no C compiler.
    """
    from sim.artifacts import ArtifactError, load_controller
    from sim.compiled import CompiledError, load_kernel

    kernels = {}
    for controller, q, r in _combinations(sweep):
        try:
            artifact = load_controller(controller, q, r, generated=generated)
            if not (Path(artifact.folder) / f"{artifact.name}_closed_loop.c").is_file():
                files = json.dumps(artifact.sha256, sort_keys=True).encode()
                kernels[_kernel_key(controller, q, r)] = {
                    "name": artifact.name,
                    "folder": str(artifact.folder),
                    "sha256": hashlib.sha256(files).hexdigest(),
                    "engine": "reference",
                }
                continue
            kernel = load_kernel(artifact.name, artifact.folder, sweep.solver["max_steps"])
        except (ValueError, ArtifactError, CompiledError) as exc:
            raise SweepError(f"controller {controller} (q={q}, r={r}): {exc}") from None
        kernels[_kernel_key(controller, q, r)] = {
            "name": artifact.name,
            "folder": str(artifact.folder),
            "sha256": hashlib.sha256(kernel.source.read_bytes()).hexdigest(),
            "design": list(kernel.design_parameters),  # the plant parameters of the design
            "engine": "compiled",
        }
    return kernels


# ----------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class _Run:
    """What the factory made of a point: the compiled run, or None and why it was rejected."""

    run: object
    message: str


def _row(sweep: Sweep, index: int, params: dict, run=None, status=None) -> dict:
    names = sweep.plant
    row = dict.fromkeys(columns(names))
    row["index"] = index
    for name in parameter_names(names):
        value = params.get(name)
        row[name] = " ".join(f"{v:g}" for v in value) if name == "q" else value
    if run is None:
        row.update(status=status, fell=False)
        return row
    from sim import metrics

    row.update(
        status=run.status,
        fell=run.status == "fell",
        time_of_fall=run.time_of_fall,
        t_end=run.t_end,
        n_steps=run.n_steps,
        n_rhs=run.n_rhs,
        method=run.method,
    )
    for k, state in enumerate(names.states):
        row[f"final.{state}"] = float(run.x_end[k])
    coordinates = list(names.coordinates) or metrics.configuration(len(names.states))
    if run.t.size >= 2:
        row["error_energy"] = metrics.error_energy(run.t, run.x, coordinates)
        row["control_energy"] = metrics.control_energy(run.t, run.u)
        row["max_abs_u"] = metrics.max_abs_u(run.u)
    if run.status == "ok":
        row["settling_time"] = metrics.settling_time(run.t, run.x[:, coordinates])
        cycle = metrics.limit_cycle(run.t, run.x[:, coordinates[0]])
        row["limit_cycle"] = bool(cycle.present)
        row["limit_cycle_amplitude"] = cycle.amplitude if cycle.present else None
        row["limit_cycle_period"] = cycle.period if cycle.present else None
    return row


def _factory(sweep: Sweep, kernels: dict, once, params: dict) -> _Run:
    """The compiled run of ``params`` (a :class:`_Run`; a rejected one says why); ``once``: a
    :class:`sim.compiled.KernelsOnce` (each kernel resolved once per batch)."""
    from sim.compiled import run_compiled

    names = sweep.plant
    kernel = kernels[_kernel_key(params["controller"], params["q"], params["r"])]
    friction = _contact_friction(names, params)
    if kernel.get("engine") == "reference":
        return _reference_run(sweep, kernel, params, friction)
    design = kernel["design"]
    plant = tuple(
        value * params[f"scale.{p}"] for p, value in zip(names.parameters, design, strict=True)
    )
    x0 = [params[f"x0.{s}"] for s in names.states]
    try:
        run = run_compiled(
            once(kernel["name"], kernel["folder"], sweep.solver["max_steps"]),
            x0,
            t_final=sweep.t_final,
            parameters=plant,
            friction=friction,
            saturation=params.get("saturation"),
            method=sweep.solver["method"],
            rtol=sweep.solver["rtol"],
            atol=sweep.solver["atol"],
            output_step=sweep.solver["out_step"],
        )
    except ValueError as exc:
        return _Run(None, " ".join(str(exc).split()))
    return _Run(run, run.status)


def _contact_friction(names: PlantNames, params: dict) -> dict:
    """``{contact: (model, {parameter: value})}`` of one run: the model drawn for the contact
    (or for every contact) and the parameters it has, ``CONTACT.NAME`` over ``NAME``."""
    from sim.friction import parameter_names as model_parameters

    out = {}
    for contact in names.contacts:
        model = params.get(f"friction.{contact}", params["friction"])
        known = model_parameters(model)
        fp = {k: params[k] for k in _FRICTION_PARAMS if k in params and k in known}
        fp.update(
            {k: params[f"{contact}.{k}"] for k in _FRICTION_PARAMS
             if f"{contact}.{k}" in params and k in known}
        )  # fmt: skip
        out[contact] = (model, fp)
    return out


@dataclass(frozen=True)
class _ReferenceRun:
    """A :class:`sim.simulate.SimulationResult` read as the row reads a compiled run."""

    t: object
    x: object
    u: object
    status: str
    time_of_fall: float | None
    t_end: float
    x_end: object
    n_steps: int | None
    n_rhs: int | None
    method: str | None


def reference_simulation(controller, folder, friction: dict, x0, t_final, **options):
    """:func:`sim.simulate.simulate` of ``controller`` in ``folder`` on the reference engine,
    with ``friction`` as the compiled kernel takes it (:func:`sim.compiled.run_compiled`):
    ``{contact: (model, {parameter: value})}``. The reference run of a study's compiled one
    (a sweep's, an ROA's); ``options`` as :func:`sim.simulate.simulate`'s."""
    from sim.simulate import simulate

    return simulate(
        controller, {c: model for c, (model, _) in friction.items()}, x0, t_final,
        friction_params={c: params for c, (_, params) in friction.items()},
        generated=folder, engine="reference", **options,
    )  # fmt: skip


def _reference_run(sweep: Sweep, kernel: dict, params: dict, friction: dict) -> _Run:
    """The run of ``params`` in the reference engine (``friction``: :func:`_contact_friction`)."""
    names = sweep.plant
    try:
        result = reference_simulation(
            kernel["name"],
            kernel["folder"],
            friction,
            [params[f"x0.{s}"] for s in names.states],
            sweep.t_final,
            parameter_scales={p: params[f"scale.{p}"] for p in names.parameters},
            saturation=params.get("saturation"),
            rtol=sweep.solver["rtol"],
            atol=sweep.solver["atol"],
            output_step=sweep.solver["out_step"],
        )
    except ValueError as exc:
        return _Run(None, " ".join(str(exc).split()))
    run = _ReferenceRun(
        t=result.t,
        x=result.x,
        u=result.u,
        status=result.status,
        time_of_fall=result.fall_time,
        t_end=result.t_end,
        x_end=result.x[-1],
        n_steps=None,
        n_rhs=None,
        method=result.config["solver"].get("method"),
    )
    return _Run(run, result.message or result.status)


def _metric(sweep: Sweep, keep_run: bool, index: int, params: dict, made: _Run) -> tuple:
    """``(row, note, run)`` of one run: the table row, its ``runs.jsonl`` line and the run
    (None unless ``keep_run``: a worker sends back the row and the note only)."""
    row = _row(sweep, index, params, made.run, status="rejected")
    note = {
        "index": int(index),
        **_sampler(sweep).seed_of(index),
        "parameters": params,
        "status": row["status"],
        "message": made.message,
    }
    return row, note, made.run if keep_run else None


def study(sweep: Sweep, kernels: dict, keep_run: bool = False) -> Study:
    """The sweep as a :class:`sim.study.Study`: Monte Carlo points, compiled runs, table rows
    (records ``(row, note, run)``, the run kept only if ``keep_run``)."""
    from sim.compiled import KernelsOnce

    return Study(
        _sampler(sweep),
        functools.partial(_factory, sweep, kernels, KernelsOnce()),
        functools.partial(_metric, sweep, keep_run),
    )


def run_one(sweep: Sweep, kernels: dict, index: int, params: dict | None = None):
    """``(row, compiled_run or None, message)`` of run ``index`` (parameters from
    :func:`sample` unless given). Never raises for a failing run: its status says why."""
    row, note, run = study(sweep, kernels, keep_run=True).record(index, params)
    return row, run, note["message"]


def replay(sweep, index: int, generated=None):
    """Run ``index`` of ``sweep`` (a :class:`Sweep`, a config path or a results folder) again.

    Returns
    -------
    (row, run) : the table row (equal to the recorded one) and the
        :class:`sim.compiled.CompiledRun` with the whole trajectory (None if rejected).
    """
    if not isinstance(sweep, Sweep):
        path = Path(sweep)
        if path.is_dir():
            try:
                meta = read_meta(path, "sweep")
            except StudyError as exc:
                raise SweepError(str(exc)) from None
            if meta is None:
                raise SweepError(f"{path} holds no sweep (sweep.json is missing)")
            sweep = parse_config(meta["config"], generated)
        else:
            sweep = load_config(path, generated)
    kernels = prepare_kernels(sweep, generated)
    row, run, _ = run_one(sweep, kernels, int(index), sample(sweep, int(index)))
    return row, run


# ----------------------------------------------------------------------------- storage

_TEXT = ("controller", "friction", "status", "q", "method")
_INTEGERS = ("index", "n_steps", "n_rhs")


def _text_columns(header) -> tuple:
    """The text columns among ``header``: :data:`_TEXT` and each ``friction.<contact>``."""
    return (*_TEXT, *(c for c in header if c.startswith("friction.")))


def load_results(folder) -> list[dict]:
    """Rows of ``folder/results.csv`` sorted by index, typed (numbers, bools, None)."""
    with open(Path(folder) / "results.csv", newline="") as fh:
        header = fh.readline().strip().split(",")
    return read_rows(folder, _text_columns(header), _INTEGERS)


def _table(sweep: Sweep) -> Table:
    return Table(
        name="sweep",
        columns=columns(sweep.plant),
        digest=sweep.digest,
        meta={
            "config": sweep.config,
            "resolved": {
                "runs": sweep.runs,
                "seed": sweep.seed,
                "t_final": sweep.t_final,
                "chunk": sweep.chunk,
                "plant": sweep.plant.name,
                "solver": sweep.solver,
                "parameters": sweep.parameters,
            },
            "seeding": "numpy.random.SeedSequence(seed, spawn_key=(index,)); draws in the "
            "order " + ", ".join(parameter_names(sweep.plant)),
            "engine": "compiled kernel (sim.compiled.run_compiled; integrator: solver.method)",
        },
        row=lambda record: record[0],
        note=lambda record: record[1],
        text_columns=_text_columns(columns(sweep.plant)),
        integer_columns=_INTEGERS,
    )


def run_sweep(
    sweep: Sweep,
    out,
    *,
    workers: int | None = None,
    scheduler=None,
    connect_timeout: float = 5.0,
    progress: bool | None = None,
    generated=None,
    max_chunks: int | None = None,
) -> list[dict]:
    """Run (or resume) ``sweep`` into the folder ``out``; the rows of the whole table.

    Parameters
    ----------
    workers : local processes (default ``os.cpu_count()``); 1 runs in this process.
    scheduler : None (local), a ``tcp://HOST:PORT`` address, a ``distributed.LocalCluster``
        (or any object with ``scheduler_address``) or a ``distributed.Client``.
    connect_timeout : seconds to reach the scheduler before giving up.
    progress : progress bar on stderr; default only when stderr is a terminal.
    max_chunks : stop after this many chunks (to test resumption).

    Raises
    ------
    SweepError
        The folder holds another sweep or is not a sweep folder, an unreachable scheduler, a
        controller that cannot be made.
    sim.atomic.FolderError
        A non-empty folder hjb-synth did not write.
    sim.lock.LockedError
        Another sweep writes the folder now.
    """
    from sim.progress import Progress

    def make():
        kernels = prepare_kernels(sweep, generated)
        return study(sweep, kernels), kernels

    def bar(done):
        return Progress(sweep.runs, "sweep", done=done, enabled=progress)

    try:
        return run_into(
            out,
            _table(sweep),
            make,
            workers=workers,
            scheduler=scheduler,
            connect_timeout=connect_timeout,
            chunk=sweep.chunk,
            progress=bar,
            max_chunks=max_chunks,
        )
    except SweepError:
        raise
    except StudyError as exc:  # the results folder's or the scheduler's: the sweep's error
        raise SweepError(str(exc)) from None
