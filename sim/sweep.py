"""Monte Carlo sweeps of the closed loop: sampled parameters, recorded seeds, resumable tables.

After Drake's ``MonteCarloSimulation``: a sweep is a *factory* (the TOML config: what is
sampled and how), a *metric* per run (a flat row of :data:`COLUMNS`), and a result that
records the seed of every run so any one of them can be replayed alone by its index.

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
    cart_mass_scale = {uniform = [0.8, 1.2]}
    theta0 = {uniform = [-0.5, 0.5]}
    Fc = {normal = [0.431, 0.03]}
    sigma0 = {loguniform = [60, 240]}

Parameters: ``controller``, ``friction`` (none, classic, exponential, lugre), ``q``, ``r``
(discrete: a constant or a ``choice``; each combination is synthesised and compiled once,
before the runs), ``cart_mass_scale``, ``pendulum_mass_scale``, ``X0``, ``theta0``, ``Xdot0``,
``thetadot0``, the Table 2 friction parameters ``Fc``, ``Fs``, ``vs``, ``Fv``, ``sigma0``,
``sigma1`` (a model reads those it has), and ``saturation``. Distributions: ``uniform = [lo,
hi]`` and ``loguniform = [lo, hi]`` (``lo < hi``), ``normal = [mean, std]`` (``std > 0``),
``choice = [v, ...]`` (non-empty).

Seeds: run ``i`` draws its parameters, in the order of :data:`PARAMETERS`, from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))`` (the ``i``-th child of
``SeedSequence(seed)``), so a run depends on the config and its index only, never on the
order, chunking or machine the sweep ran with.

Outputs in the results folder: ``results.csv`` (one row per run, :data:`COLUMNS`, appended per
completed chunk), ``runs.jsonl`` (per run: index, seed, spawn key, sampled parameters, status
message), ``sweep.json`` (the config, its digest, the kernels used, versions) and the marker
:data:`synth.files.MARKER` (hjb-synth wrote this folder). A sweep started again on the same
folder with the same config skips the indices already written; a different config, or a
non-empty folder hjb-synth did not write, is an error (nothing is overwritten). One sweep at a
time writes a folder: it holds ``sweep.lock`` (:mod:`sim.lock`, owner pid and host) while it
runs, and a second one is refused. Its local worker processes end with it, even when it is
killed (:func:`run_chunk` watches the parent).

Failures are results: a run that falls, diverges, chatters or is rejected by the kernel (for
example a sampled mass <= 0) is a row with that ``status``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.atomic import check_folder, json_text, write_bytes, write_text
from sim.compiled import METHODS, check_output_rows, check_tolerances
from sim.lock import LOCK, folder_lock
from sim.progress import Progress
from sim.provenance import versions
from synth.datafile import NestingError, json_loads, toml_loads
from synth.files import MARKER, marker_bytes

__all__ = [
    "MAX_RUNS",
    "MAX_STEPS",
    "COLUMNS",
    "PARAMETERS",
    "Sweep",
    "SweepError",
    "load_config",
    "load_results",
    "parse_config",
    "replay",
    "run_chunk",
    "run_one",
    "run_sweep",
    "sample",
]

#: Sampled parameters, in the order they are drawn.
PARAMETERS = (
    "controller",
    "friction",
    "q",
    "r",
    "cart_mass_scale",
    "pendulum_mass_scale",
    "X0",
    "theta0",
    "Xdot0",
    "thetadot0",
    "Fc",
    "Fs",
    "vs",
    "Fv",
    "sigma0",
    "sigma1",
    "saturation",
)
_DISCRETE = ("controller", "friction", "q", "r")
_FRICTION_PARAMS = ("Fc", "Fs", "vs", "Fv", "sigma0", "sigma1")
_DEFAULTS = {
    "controller": "lqr",
    "friction": "lugre",
    "q": [1.0, 1.0, 1.0, 1.0],
    "r": 1.0,
    "cart_mass_scale": 1.0,
    "pendulum_mass_scale": 1.0,
    "X0": 0.0,
    "theta0": 0.2325,
    "Xdot0": 0.0,
    "thetadot0": 0.0,
}
_DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice")
#: Most runs of one sweep: a million rows of results.csv (about 200 MB) and, at the default
#: 50 000-step budget, hours of work on a laptop; a larger study is several sweeps.
MAX_RUNS = 1_000_000
#: Largest per-run step budget (the kernel's default, 1e8).
MAX_STEPS = 100_000_000
_SOLVER = {"method": "auto", "rtol": 1e-8, "atol": 1e-10, "out_step": 0.01, "max_steps": 50_000}
#: Adaptive methods of the compiled kernel a sweep may use (auto: sim.compiled.auto_method).
_SOLVER_METHODS = ("auto", *(m for m in METHODS if m != "rk4"))  # the adaptive ones
#: Columns of ``results.csv``: index, sampled scalars, outcome and metrics.
COLUMNS = (
    "index",
    *PARAMETERS,
    "status",
    "fell",
    "time_of_fall",
    "t_end",
    "error_energy",
    "control_energy",
    "max_abs_u",
    "settling_time",
    "final_X",
    "final_theta",
    "limit_cycle",
    "limit_cycle_amplitude",
    "limit_cycle_period",
    "n_steps",
    "n_rhs",
    "method",
)


class SweepError(ValueError):
    """Bad sweep input (config, results folder, scheduler address): one line for the user."""


@dataclass(frozen=True)
class Sweep:
    """A parsed, validated sweep config (plain data: it travels to workers as is).

    Attributes
    ----------
    runs, seed, t_final, chunk : as in the config. solver : ``{method, rtol, atol, out_step,
    max_steps}``.
    parameters : ``{name: spec}``, spec a constant or ``{distribution: arguments}``.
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


# ----------------------------------------------------------------------------- config


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SweepError(f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SweepError(f"{where}: must be finite, got {value!r}")
    return value


def _check_value(name: str, value, where: str):
    if name in ("controller", "friction"):
        if not isinstance(value, str) or not value.strip():
            raise SweepError(f"{where}: expected a name, got {value!r}")
        if name == "friction":
            from sim.compiled import FRICTION_MODELS

            if value.strip().lower() not in FRICTION_MODELS:
                raise SweepError(
                    f"{where}: friction {value!r} is not one the compiled engine runs "
                    f"({', '.join(FRICTION_MODELS)})"
                )
        return value.strip().lower()
    if name == "q":
        if not isinstance(value, list) or len(value) != 4:
            raise SweepError(f"{where}: expected the 4 diagonal entries of Q, got {value!r}")
        return [_number(where, v) for v in value]
    return _number(where, value)


def _parameter_spec(name: str, spec):
    where = f"parameters.{name}"
    if not isinstance(spec, dict):
        return _check_value(name, spec, where)
    if len(spec) != 1 or next(iter(spec)) not in _DISTRIBUTIONS:
        raise SweepError(
            f"{where}: expected a value or one of {{{', '.join(_DISTRIBUTIONS)} = ...}}, "
            f"got {spec!r}"
        )
    kind, args = next(iter(spec.items()))
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise SweepError(f"{where}: choice needs a non-empty list, got {args!r}")
        return {"choice": [_check_value(name, v, f"{where}.choice") for v in args]}
    if name in _DISCRETE:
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


def parse_config(config: dict) -> Sweep:
    """Validate a sweep config (the TOML as a dict); see the module docstring.

    Raises
    ------
    SweepError
        Unknown keys, bad values, empty or inverted ranges, ``runs < 1``.
    """
    unknown = sorted(set(config) - {"sweep", "solver", "parameters"})
    if unknown:
        raise SweepError(f"unknown config section(s): {', '.join(unknown)}")
    for section in ("sweep", "solver", "parameters"):
        if not isinstance(config.get(section, {}), dict):
            raise SweepError(f"[{section}] must be a table, got {config[section]!r}")
    head = dict(config.get("sweep", {}))
    bad = sorted(set(head) - {"runs", "seed", "t_final", "chunk"})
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
    given = dict(config.get("parameters", {}))
    bad = sorted(set(given) - set(PARAMETERS))
    if bad:
        raise SweepError(f"parameters: unknown {', '.join(bad)} (known: {', '.join(PARAMETERS)})")
    parameters = {name: _parameter_spec(name, given[name]) for name in PARAMETERS if name in given}
    for name, value in _DEFAULTS.items():
        parameters.setdefault(name, value)
    canonical = json.dumps(
        {"sweep": {"runs": runs, "seed": seed, "t_final": t_final, "chunk": chunk},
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
    )


def load_config(path) -> Sweep:
    """Read and validate a TOML sweep config.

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
    return parse_config(config)


# ----------------------------------------------------------------------------- sampling


def _draw(rng: np.random.Generator, spec):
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


def sample(sweep: Sweep, index: int) -> dict:
    """Parameters of run ``index``: drawn from its own child seed (module docstring)."""
    if not 0 <= int(index) < sweep.runs:
        raise SweepError(f"run index {index} is outside 0..{sweep.runs - 1}")
    rng = np.random.default_rng(np.random.SeedSequence(sweep.seed, spawn_key=(int(index),)))
    out = {}
    for name in PARAMETERS:
        if name in sweep.parameters:
            out[name] = _draw(rng, sweep.parameters[name])
    return out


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
    """``{key: {"name", "folder", "sha256"}}`` of every controller the sweep can draw,
    synthesised if needed and compiled once (into the shared cache) before any run.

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
            kernel = load_kernel(artifact.name, artifact.folder, sweep.solver["max_steps"])
        except (ValueError, ArtifactError, CompiledError) as exc:
            raise SweepError(f"controller {controller} (q={q}, r={r}): {exc}") from None
        kernels[_kernel_key(controller, q, r)] = {
            "name": artifact.name,
            "folder": str(artifact.folder),
            "sha256": hashlib.sha256(kernel.source.read_bytes()).hexdigest(),
            "design": list(kernel.design_parameters),  # M1, M2, l, g of the design
        }
    return kernels


# ----------------------------------------------------------------------------- one run


def _row(index: int, params: dict, run=None, status=None) -> dict:
    row = dict.fromkeys(COLUMNS)
    row["index"] = index
    for name in PARAMETERS:
        value = params.get(name)
        row[name] = " ".join(f"{v:g}" for v in value) if name == "q" else value
    if run is None:
        row.update(status=status, fell=False)
        return row
    from sim import metrics

    fell = run.status == "fell"
    row.update(
        status=run.status,
        fell=fell,
        time_of_fall=run.time_of_fall,
        t_end=run.t_end,
        final_X=float(run.x_end[0]),
        final_theta=float(run.x_end[1]),
        n_steps=run.n_steps,
        n_rhs=run.n_rhs,
        method=run.method,
    )
    if run.t.size >= 2:
        row["error_energy"] = metrics.error_energy(run.t, run.x)
        row["control_energy"] = metrics.control_energy(run.t, run.u)
        row["max_abs_u"] = metrics.max_abs_u(run.u)
    if run.status == "ok":
        row["settling_time"] = metrics.settling_time(run.t, run.x[:, :2])
        cycle = metrics.limit_cycle(run.t, run.x[:, 0])
        row["limit_cycle"] = bool(cycle.present)
        row["limit_cycle_amplitude"] = cycle.amplitude if cycle.present else None
        row["limit_cycle_period"] = cycle.period if cycle.present else None
    return row


def run_one(sweep: Sweep, kernels: dict, index: int, params: dict | None = None):
    """``(row, compiled_run or None, message)`` of run ``index`` (parameters from
    :func:`sample` unless given). Never raises for a failing run: its status says why."""
    from sim.compiled import run_compiled

    params = sample(sweep, index) if params is None else params
    kernel = kernels[_kernel_key(params["controller"], params["q"], params["r"])]
    friction = params["friction"]
    from sim.friction import from_name

    known = set(vars(from_name(friction)))
    fp = {k: params[k] for k in _FRICTION_PARAMS if k in params and k in known}
    try:
        design = kernel["design"]
        plant = (
            design[0] * params["cart_mass_scale"],
            design[1] * params["pendulum_mass_scale"],
            design[2],
            design[3],
        )
        x0 = [params["X0"], params["theta0"], params["Xdot0"], params["thetadot0"]]
        run = run_compiled(
            kernel["name"],
            friction,
            x0,
            sweep.t_final,
            plant_params=plant,
            friction_params=fp,
            saturation=params.get("saturation"),
            method=sweep.solver["method"],
            rtol=sweep.solver["rtol"],
            atol=sweep.solver["atol"],
            out_step=sweep.solver["out_step"],
            generated=kernel["folder"],
            max_steps=sweep.solver["max_steps"],
        )
    except ValueError as exc:
        return _row(index, params, status="rejected"), None, " ".join(str(exc).split())
    return _row(index, params, run), run, run.status


def _serve_parent(parent: int) -> None:
    """In a local worker process of the sweep ``parent``: exit as soon as the parent is gone,
    so a SIGKILLed sweep leaves no worker running (:func:`sim.parallel.exit_with_parent`), and
    leave Ctrl-C to the parent, which stops the workers and reports in one line. Nothing
    happens in the parent."""
    from sim.parallel import exit_with_parent

    if exit_with_parent(parent) and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_chunk(sweep: Sweep, kernels: dict, indices, parent: int | None = None):
    """``[(row, meta), ...]`` for ``indices``: the unit of work sent to a process or worker.

    ``parent``: pid of the sweep, when this runs in one of its local worker processes
    (:func:`_serve_parent`)."""
    if parent is not None:
        _serve_parent(parent)
    out = []
    for i in indices:
        params = sample(sweep, i)
        row, _, message = run_one(sweep, kernels, i, params)
        meta = {
            "index": int(i),
            "seed": sweep.seed,
            "spawn_key": [int(i)],
            "parameters": params,
            "status": row["status"],
            "message": message,
        }
        out.append((row, meta))
    return out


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
            meta = _read_meta(path)
            if meta is None:
                raise SweepError(f"{path} holds no sweep (sweep.json is missing)")
            sweep = parse_config(meta["config"])
        else:
            sweep = load_config(path)
    kernels = prepare_kernels(sweep, generated)
    row, run, _ = run_one(sweep, kernels, int(index), sample(sweep, int(index)))
    return row, run


# ----------------------------------------------------------------------------- storage


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "nan")
    return str(value)


def _trim_partial_line(path: Path) -> None:
    """Drop a last line left without its newline by an interrupted append."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _done_indices(path: Path) -> set[int]:
    if not path.is_file():
        return set()
    lines = path.read_text().splitlines()
    return {int(line.split(",", 1)[0]) for line in lines[1:] if line}


def load_results(folder) -> list[dict]:
    """Rows of ``folder/results.csv`` sorted by index, typed (numbers, bools, None)."""
    import csv

    def typed(key, text):
        if text == "":
            return None
        if key in ("controller", "friction", "status", "q", "method"):
            return text
        if text in ("true", "false"):
            return text == "true"
        if key in ("index", "n_steps", "n_rhs"):
            return int(text)
        return float(text)

    with open(Path(folder) / "results.csv", newline="") as fh:
        rows = [{k: typed(k, v) for k, v in row.items()} for row in csv.DictReader(fh)]
    return sorted(rows, key=lambda row: row["index"])


def _read_meta(folder: Path) -> dict | None:
    path = folder / "sweep.json"
    if not path.is_file():
        return None
    try:
        return json_loads(path.read_text(), str(path))
    except NestingError:
        raise SweepError(f"{path} is nested too deep: not overwriting it") from None
    except ValueError:
        raise SweepError(f"{path} is not valid JSON: not overwriting it") from None


def _open_results(folder: Path, sweep: Sweep, kernels: dict) -> set[int]:
    """Create or check ``folder``; the indices already done."""
    if folder.exists() and not folder.is_dir():
        raise SweepError(f"results path {folder} exists and is not a folder")
    meta = _read_meta(folder) if folder.is_dir() else None
    ours = {LOCK, MARKER}
    if meta is None and folder.is_dir() and any(p.name not in ours for p in folder.iterdir()):
        raise SweepError(f"results folder {folder} is not empty and holds no sweep.json")
    if meta is not None:
        if meta.get("digest") != sweep.digest:
            raise SweepError(
                f"results folder {folder} holds a different sweep config "
                f"(digest {str(meta.get('digest'))[:12]} != {sweep.digest[:12]}); "
                "use another --out"
            )
        changed = sorted(
            key
            for key in set(kernels) | set(meta.get("kernels", {}))
            if kernels.get(key, {}).get("sha256")
            != meta.get("kernels", {}).get(key, {}).get("sha256")
        )
        if changed:
            raise SweepError(
                f"results folder {folder} was run with other kernels ({', '.join(changed)} "
                "changed since: regenerated or resynthesised); resuming would mix them: "
                "use another --out"
            )
        for name in ("results.csv", "runs.jsonl"):
            _trim_partial_line(folder / name)
        done = _done_indices(folder / "results.csv")
        _keep_metadata_of(folder / "runs.jsonl", done)
        return done
    folder.mkdir(parents=True, exist_ok=True)
    meta = {
        "digest": sweep.digest,
        "config": sweep.config,
        "resolved": {
            "runs": sweep.runs,
            "seed": sweep.seed,
            "t_final": sweep.t_final,
            "chunk": sweep.chunk,
            "solver": sweep.solver,
            "parameters": sweep.parameters,
        },
        "seeding": "numpy.random.SeedSequence(seed, spawn_key=(index,)); draws in the order "
        + ", ".join(PARAMETERS),
        "engine": "compiled kernel (sim.compiled.run_compiled; integrator: solver.method)",
        "kernels": kernels,
        "columns": list(COLUMNS),
        "versions": versions(),
    }
    (folder / "results.csv").write_text(",".join(COLUMNS) + "\n")
    (folder / "runs.jsonl").write_text("")
    write_text(folder / "sweep.json", json_text(meta, indent=2, sort_keys=True) + "\n")  # last
    return set()


def _keep_metadata_of(path: Path, done: set[int]) -> None:
    """Rewrite ``runs.jsonl`` with one line per index of ``done`` (the first), dropping the
    metadata of runs whose table row an interruption lost (they run again on resume)."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines()
    kept, seen = [], set()
    for line in lines:
        try:
            index = json.loads(line)["index"]
        except (ValueError, KeyError, TypeError):
            continue
        if index in done and index not in seen:
            seen.add(index)
            kept.append(line + "\n")
    if len(kept) < len(lines):  # an interruption left lines to drop
        write_text(path, "".join(kept))


def _append(folder: Path, results: list[tuple[dict, dict]]) -> None:
    results = sorted(results, key=lambda rm: rm[0]["index"])
    with open(folder / "runs.jsonl", "a") as fh:
        fh.writelines(json.dumps(meta, sort_keys=True) + "\n" for _, meta in results)
    with open(folder / "results.csv", "a") as fh:  # last: a row in the table means done
        fh.writelines(",".join(_cell(row[c]) for c in COLUMNS) + "\n" for row, _ in results)
        fh.flush()
        os.fsync(fh.fileno())


# ----------------------------------------------------------------------------- execution


def _chunk_results(sweep: Sweep, kernels: dict, chunks: list, client, workers):
    """:func:`run_chunk` of every chunk, in the order they complete: on the Dask ``client``,
    else in local processes through joblib (loky workers), else in this process (one worker
    or one chunk)."""
    if client is not None:
        from distributed import as_completed

        futures = [client.submit(run_chunk, sweep, kernels, c, pure=False) for c in chunks]
        for future in as_completed(futures):
            yield future.result()
        return
    workers = workers or os.cpu_count() or 1
    if workers <= 1 or len(chunks) <= 1:
        for c in chunks:
            yield run_chunk(sweep, kernels, c)
        return
    import warnings

    from joblib import Parallel, delayed, parallel_config

    # an interrupted sweep says so in one line (sim.cli); joblib's note that it cancelled the
    # chunks in flight would be a second (they run again on resume)
    warnings.filterwarnings("ignore", r"\d+ tasks which were still being processed")
    parent = os.getpid()
    with parallel_config(backend="loky", initializer=_serve_parent, initargs=(parent,)):
        parallel = Parallel(n_jobs=workers, return_as="generator_unordered")
    # Ctrl-C in a terminal signals the workers too. This call starts them, with SIGINT ignored:
    # a disposition they keep across exec, so none prints a traceback while it imports (a
    # Ctrl-C during the call itself, a fraction of a second, is ignored: press it again).
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        results = parallel(delayed(run_chunk)(sweep, kernels, c, parent) for c in chunks)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    yield from results


def _dask_client(scheduler, timeout: float):
    try:
        import distributed
    except ImportError:
        raise SweepError(
            "--scheduler needs dask.distributed: pip install 'hjb-synth[dask]'"
        ) from None
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    address = scheduler.scheduler_address if hasattr(scheduler, "scheduler_address") else scheduler
    if isinstance(address, str) and "://" not in address:
        raise SweepError(f"scheduler address {address!r}: expected tcp://HOST:PORT")
    try:
        client = distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"cannot reach the dask scheduler at {address} within {timeout:g} s "
            f"({type(exc).__name__})"
        ) from None
    return client, True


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
    folder = Path(out)
    check_folder(folder)  # a folder hjb-synth did not write is refused, untouched
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    marked = not (folder / MARKER).exists()
    if marked:  # before the lock: a second sweep sees a folder of ours, held by the first
        write_bytes(folder / MARKER, marker_bytes("sim sweep", _FILES))
    try:
        with folder_lock(folder):
            return _run_locked(
                sweep, folder, workers, scheduler, connect_timeout, progress, generated, max_chunks
            )
    finally:  # a sweep refused before its first file leaves the folder as it found it
        if marked and {p.name for p in folder.iterdir()} == {MARKER}:
            (folder / MARKER).unlink()
            if created:
                folder.rmdir()


#: The files of a results folder (the marker aside).
_FILES = ("results.csv", "runs.jsonl", "sweep.json", LOCK)


def _run_locked(
    sweep, folder, workers, scheduler, connect_timeout, progress, generated, max_chunks
):
    if (meta := _read_meta(folder)) is not None:
        if meta.get("digest") != sweep.digest:  # before any synthesis or connection
            _open_results(folder, sweep, {})
    client, owned = (None, False)
    if scheduler is not None:
        client, owned = _dask_client(scheduler, connect_timeout)
    try:
        kernels = prepare_kernels(sweep, generated)
        done = _open_results(folder, sweep, kernels)
        todo = [i for i in range(sweep.runs) if i not in done]
        chunks = [todo[k : k + sweep.chunk] for k in range(0, len(todo), sweep.chunk)]
        if max_chunks is not None:
            chunks = chunks[:max_chunks]
        bar = Progress(sweep.runs, "sweep", done=len(done), enabled=progress)
        try:
            for results in _chunk_results(sweep, kernels, chunks, client, workers):
                _append(folder, results)  # each chunk as it completes: an interrupt keeps it
                bar.update(len(results))
        finally:
            bar.close()
    finally:
        if owned:
            client.close()
    return load_results(folder)
