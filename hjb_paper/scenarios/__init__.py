"""The paper's figures as scenario files (TOML, data only), and their loader.

Each file in this folder reads like a do-mpc example, in four parts:

- ``[model]``: the simulated plant (``plant = "sipc"``: the generated ``sipc_dynamics``,
  eq. (1) with Table 1), its true parameters as scales of the design values by the plant's
  parameter names (``scale.M1 = 1.2``: the cart mass, ``scale.M2``: the pendulum mass), a
  disturbance (``"pulse:START:END:AMPLITUDE"``), the initial state ``x0`` and ``t_final``;
- ``[controller]``: ``names`` (``lqr``, ``noc3``, ``eq19``...), the ``design`` model
  (``frictionless`` as in section 2C, or ``viscous``) and the weights ``q`` (diagonal of Q)
  and ``r``;
- ``[friction]``: ``models`` (``none``, ``classic``, ``exponential``, ``lugre``...), optional
  ``params`` overriding Table 2;
- ``[measure]``: ``metrics`` (keys of :func:`sim.metrics.summary`), and ``[[figure]]`` tables
  (``file``, ``paper``, ``panels``; a panel is a signal of :data:`PANELS`).

A scenario runs every controller under every friction model (:meth:`Scenario.runs`). Top-level
keys: ``title``, ``paper_figures``, optional ``solver`` (``rtol``, ``atol``, ``engine``).

    from hjb_paper.scenarios import load_scenario, scenario_paths
    sc = load_scenario("fig3_4_lqr_friction")
    [run.label for run in sc.runs()]

Bad files raise :class:`ScenarioError` with one line naming the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from synth.datafile import NestingError, toml_load

__all__ = [
    "FOLDER",
    "METRICS",
    "PANELS",
    "Figure",
    "Run",
    "Scenario",
    "ScenarioError",
    "check_figure_names",
    "load_scenario",
    "load_scenarios",
    "scenario_paths",
]

#: Folder of the shipped scenario files (package data).
FOLDER = Path(__file__).resolve().parent
#: Signals a figure panel may show: states, actuator force, friction force, and the running
#: error energies of figs. 5b/6b (``int X^2 dt``, ``int theta^2 dt``, their sum), by the
#: paper's names (:data:`hjb_paper.names.ENERGY_PANELS`).
PANELS = (
    "X",
    "theta",
    "Xdot",
    "thetadot",
    "u",
    "friction",
    "cart_error_energy",
    "pendulum_error_energy",
    "error_energy",
)
#: Metric names a scenario may ask for: keys of :func:`sim.metrics.summary`, the per-body ones
#: by the paper's names (:func:`hjb_paper.names.paper_metrics`).
METRICS = (
    "error_energy",
    "cart_error_energy",
    "pendulum_error_energy",
    "settling_time",
    "control_energy",
    "max_abs_u",
    "fell",
    "limit_cycle",
)
_TOP = {"title", "paper_figures", "model", "controller", "friction", "measure", "figure", "solver"}
_MODEL = {"plant", "x0", "t_final", "scale", "disturbance"}
#: Parameters of the SIPC that are masses (how :meth:`Scenario.describe` calls their scales).
_MASSES = ("M1", "M2")
_CONTROLLER = {"names", "design", "q", "r"}
_FRICTION = {"models", "params"}
_MEASURE = {"metrics"}
_FIGURE = {"file", "paper", "panels"}
_SOLVER = {"rtol", "atol", "engine"}
_PLANTS = ("sipc",)


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message is one line naming file and key."""


@dataclass(frozen=True)
class Figure:
    """One PNG of a scenario: ``file`` name, the ``paper`` figure it stands for, ``panels``."""

    file: str
    paper: str
    panels: tuple[str, ...]


@dataclass(frozen=True)
class Run:
    """One simulation of a scenario: a controller under a friction model."""

    controller: str
    friction: str
    label: str
    kwargs: dict  # keyword arguments of sim.simulate.simulate


@dataclass(frozen=True)
class Scenario:
    """A validated scenario file (see the module docstring for the keys)."""

    name: str
    path: Path
    title: str
    paper_figures: tuple[str, ...]
    plant: str
    x0: tuple[float, ...]
    t_final: float
    parameter_scales: dict  # {parameter name: true / design value}
    disturbance: str | None
    controllers: tuple[str, ...]
    design: str
    q: tuple[float, ...]
    r: float
    frictions: tuple[str, ...]
    friction_params: dict
    metrics: tuple[str, ...]
    figures: tuple[Figure, ...]
    solver: dict

    def runs(self) -> list[Run]:
        """Every controller under every friction model, as :func:`sim.simulate` arguments."""
        out = []
        for controller in self.controllers:
            for friction in self.frictions:
                kwargs = dict(
                    controller=controller,
                    friction=friction,
                    x0=self.x0,
                    t_final=self.t_final,
                    q=self.q,
                    r=self.r,
                    design=self.design,
                    parameter_scales=dict(self.parameter_scales),
                    disturbance=self.disturbance,
                    **self.solver,
                )
                if self.friction_params and friction != "none":
                    kwargs["friction_params"] = dict(self.friction_params)
                out.append(Run(controller, friction, f"{controller}/{friction}", kwargs))
        return out

    @property
    def scaled(self) -> bool:
        """Whether a true parameter differs from its design value."""
        return any(v != 1.0 for v in self.parameter_scales.values())

    def scales_text(self) -> str:
        """The parameter scales as ``M1 x 1.2, M2 x 1.1`` (in the file's order)."""
        return ", ".join(f"{k} x {v:g}" for k, v in self.parameter_scales.items())

    def describe(self) -> str:
        """One paragraph: model / controller / friction / what is measured."""
        model = f"plant {self.plant}, x0 = {list(self.x0)}, t_final = {self.t_final:g} s"
        if self.scaled:
            what = "masses" if set(self.parameter_scales) <= set(_MASSES) else "parameters"
            model += f", true {what} {self.scales_text()}"
        if self.disturbance:
            model += f", disturbance {self.disturbance}"
        q = ", ".join(f"{v:g}" for v in self.q)
        return (
            f"Model: {model}. Controller: {', '.join(self.controllers)}, design "
            f"{self.design}, Q = diag({q}), R = {self.r:g}. Friction: "
            f"{', '.join(self.frictions)}. Measured: {', '.join(self.metrics)}."
        )


def _fail(where: str, message: str):
    raise ScenarioError(f"scenario {where}: {message}")


def _table(data, key, where, allowed, required=True) -> dict:
    value = data.get(key)
    if value is None:
        if required:
            _fail(where, f"missing table [{key}]")
        return {}
    if not isinstance(value, dict):
        _fail(where, f"[{key}] must be a table")
    unknown = sorted(set(value) - allowed)
    if unknown:
        _fail(
            where,
            f"unknown key(s) in [{key}]: {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})",
        )
    return value


def _number(value, where, key, *, positive=False, nonnegative=False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        _fail(where, f"{key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        _fail(where, f"{key} must be finite, got {value!r}")
    if positive and not value > 0:
        _fail(where, f"{key} must be > 0, got {value!r}")
    if nonnegative and value < 0:
        _fail(where, f"{key} must be >= 0, got {value!r}")
    return value


def _strings(value, where, key, allowed=None, *, nonempty=True) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        _fail(where, f"{key} must be a list of strings, got {value!r}")
    if nonempty and not value:
        _fail(where, f"{key} must not be empty")
    if allowed is not None:
        bad = [v for v in value if v not in allowed]
        if bad:
            _fail(where, f"{key}: unknown {', '.join(bad)} (known: {', '.join(allowed)})")
    return tuple(value)


def _scales(table, plant: str, where: str) -> dict:
    """``{parameter: scale}`` of ``[model] scale``, checked against the plant's parameter
    names (its manifest, :func:`sim.sweep.plant_names`)."""
    from sim.sweep import SweepError, plant_names

    if not isinstance(table, dict):
        _fail(where, f"model.scale must be a table of PARAMETER = number, got {table!r}")
    if not table:
        return {}
    try:
        known = plant_names(None, plant).parameters
    except SweepError as exc:
        _fail(where, f"model.scale: {exc}")
    bad = sorted(set(table) - set(known))
    if bad:
        _fail(where, f"model.scale: unknown parameter {bad[0]} (the plant's: {', '.join(known)})")
    return {k: _number(v, where, f"model.scale.{k}", positive=True) for k, v in table.items()}


def _parse(data: dict, name: str, path: Path) -> Scenario:
    from sim.artifacts import controller_request
    from sim.friction import MODEL_NAMES
    from sim.plant import Disturbance
    from sim.simulate import DESIGNS

    where = path.name
    unknown = sorted(set(data) - _TOP)
    if unknown:
        _fail(where, f"unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(_TOP))})")
    title = data.get("title")
    if not isinstance(title, str) or not title.strip():
        _fail(where, "title (a non-empty string) is required")
    papers = _strings(data.get("paper_figures", []), where, "paper_figures", nonempty=False)

    from sim.sweep import RENAMED  # the keys of [model] renamed as a sweep's parameters were

    renamed = (
        sorted(set(data["model"]) & set(RENAMED)) if isinstance(data.get("model"), dict) else []
    )
    if renamed:
        old = renamed[0]
        _fail(where, f"model.{old} was renamed: write model.{RENAMED[old]} (the plant's names)")
    model = _table(data, "model", where, _MODEL)
    plant = model.get("plant", "sipc")
    if plant not in _PLANTS:
        _fail(where, f"model.plant: unknown plant {plant!r} (known: {', '.join(_PLANTS)})")
    x0 = model.get("x0")
    if not isinstance(x0, list) or len(x0) != 4:
        _fail(where, f"model.x0 must be a list of 4 numbers [X, theta, Xdot, thetadot], got {x0!r}")
    x0 = tuple(_number(v, where, "model.x0") for v in x0)
    if "t_final" not in model:
        _fail(where, "model.t_final is required")
    t_final = _number(model["t_final"], where, "model.t_final", positive=True)
    scales = _scales(model.get("scale", {}), plant, where)
    disturbance = model.get("disturbance") or None
    if disturbance is not None:
        if not isinstance(disturbance, str):
            _fail(where, f"model.disturbance must be a string, got {disturbance!r}")
        try:
            Disturbance.parse(disturbance)
        except ValueError as exc:
            _fail(where, f"model.disturbance: {exc}")

    ctrl = _table(data, "controller", where, _CONTROLLER)
    names = _strings(ctrl.get("names"), where, "controller.names")
    design = ctrl.get("design", "frictionless")
    if design not in DESIGNS:
        _fail(where, f"controller.design: unknown {design!r} (known: {', '.join(DESIGNS)})")
    if "q" not in ctrl or "r" not in ctrl:
        _fail(
            where, "controller.q and controller.r are required: every scenario states its weights"
        )
    q = ctrl["q"]
    if not isinstance(q, list) or len(q) != 4:
        _fail(where, f"controller.q must be the 4 diagonal entries of Q, got {q!r}")
    q = tuple(_number(v, where, "controller.q", nonnegative=True) for v in q)
    r = _number(ctrl["r"], where, "controller.r", positive=True)
    for controller in names:
        try:
            controller_request(controller, q, r)
        except ValueError as exc:
            _fail(where, f"controller.names: {exc}")

    fric = _table(data, "friction", where, _FRICTION)
    frictions = _strings(fric.get("models"), where, "friction.models", MODEL_NAMES)
    params = fric.get("params", {})
    if not isinstance(params, dict):
        _fail(where, "friction.params must be a table of NAME = number")
    params = {k: _number(v, where, f"friction.params.{k}") for k, v in params.items()}
    if params:
        from sim.friction import from_name

        for model_name in frictions:
            if model_name == "none":
                continue
            try:
                from_name(model_name, **params)
            except (TypeError, ValueError) as exc:
                _fail(where, f"friction.params for {model_name}: {exc}")

    measure = _table(data, "measure", where, _MEASURE)
    metrics = _strings(measure.get("metrics", ["error_energy"]), where, "measure.metrics", METRICS)

    figures_data = data.get("figure", [])
    if not isinstance(figures_data, list) or not figures_data:
        _fail(where, "at least one [[figure]] table is required")
    figures = []
    for i, fig in enumerate(figures_data):
        key = f"figure[{i}]"
        if not isinstance(fig, dict):
            _fail(where, f"{key} must be a table")
        bad = sorted(set(fig) - _FIGURE)
        if bad:
            _fail(where, f"unknown key(s) in {key}: {', '.join(bad)}")
        file = fig.get("file")
        if not isinstance(file, str) or not file.endswith(".png") or "/" in file or "\\" in file:
            _fail(where, f"{key}.file must be a plain NAME.png, got {file!r}")
        paper = fig.get("paper", "")
        if not isinstance(paper, str):
            _fail(where, f"{key}.paper must be a string")
        panels = _strings(fig.get("panels"), where, f"{key}.panels", PANELS)
        figures.append(Figure(file, paper, panels))
    files = [f.file for f in figures]
    if len(set(files)) != len(files):
        _fail(where, "figure file names must be distinct")

    solver = _table(data, "solver", where, _SOLVER, required=False)
    solver_kwargs = {}
    for k in ("rtol", "atol"):
        if k in solver:
            solver_kwargs[k] = _number(solver[k], where, f"solver.{k}", positive=True)
    if "engine" in solver:
        if not isinstance(solver["engine"], str):
            _fail(where, "solver.engine must be a string")
        solver_kwargs["engine"] = solver["engine"]

    return Scenario(
        name=name,
        path=path,
        title=title.strip(),
        paper_figures=papers,
        plant=plant,
        x0=x0,
        t_final=t_final,
        parameter_scales=scales,
        disturbance=disturbance,
        controllers=names,
        design=design,
        q=q,
        r=r,
        frictions=frictions,
        friction_params=params,
        metrics=metrics,
        figures=tuple(figures),
        solver=solver_kwargs,
    )


def scenario_paths(folder=None) -> list[Path]:
    """The ``*.toml`` files of ``folder`` (default the shipped :data:`FOLDER`), sorted."""
    return sorted(Path(FOLDER if folder is None else folder).glob("*.toml"))


def load_scenario(source) -> Scenario:
    """A scenario by file path or by the name of a shipped file (``"fig7_noc_friction"``).

    Raises
    ------
    ScenarioError
        Unreadable, not TOML, or not a valid scenario (one line).
    """
    path = Path(source)
    if path.suffix != ".toml" and not path.exists():
        path = FOLDER / f"{source}.toml"
    try:
        with open(path, "rb") as fh:
            data = toml_load(fh, f"scenario {path.name}")
    except OSError as exc:
        raise ScenarioError(f"scenario {path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario {path.name}: not valid TOML ({exc})") from None
    except NestingError as exc:
        raise ScenarioError(str(exc)) from None
    return _parse(data, path.stem, path)


def load_scenarios(folder=None) -> list[Scenario]:
    """Every scenario of ``folder`` (default the shipped ones); the first bad file raises."""
    paths = scenario_paths(folder)
    if not paths:
        raise ScenarioError(f"scenario folder {folder or FOLDER}: no *.toml files")
    scenarios = [load_scenario(p) for p in paths]
    check_figure_names(scenarios, f"scenario folder {folder or FOLDER}")
    return scenarios


def check_figure_names(scenarios, where: str) -> None:
    """Raise :class:`ScenarioError` if two figures of ``scenarios`` would be the same file, or
    two scenarios have one name (their results are keyed by it)."""
    files = [f.file for s in scenarios for f in s.figures]
    if len(set(files)) != len(files):
        raise ScenarioError(f"{where}: figure file names clash")
    names = [s.name for s in scenarios]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ScenarioError(f"{where}: two scenarios named {', '.join(twice)} (file stems clash)")
