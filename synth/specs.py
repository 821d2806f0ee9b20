"""What to generate, as plain data: controller and dynamics specifications, the default set.

A specification names a plant and the synthesis inputs; it is validated before anything is
synthesised or written, and recorded verbatim in ``generated/manifest.json`` so that the output
can be regenerated and compared. A plant is named by a *plant spec* (:func:`load_plant`): a
built-in name (:data:`synth.plants.BUILTIN`), ``path/to/file.py:function`` or
``package.module:function``, the function taking no arguments and returning a
:class:`synth.Plant`. A relative file path is resolved against the current directory (a
configuration file's own folder for ``synth --config``) and kept relative, so that the recorded
spec carries no machine's path; beside it the manifest records the sha256 of the file that
defines the function (:func:`plant_source`), which shows when the folder is stale.

The default set (``make synth``) uses ``Q = I4``, ``R = 1``: the paper states no weights.
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "SpecError",
    "ControllerSpec",
    "DynamicsSpec",
    "DEFAULT_SPECS",
    "MAX_DEGREE",
    "METHODS",
    "load_plant",
    "plant_source",
    "rebase_plant_spec",
    "PlantSource",
    "weight_matrix",
    "parameter_assignments",
    "spec_from_dict",
    "check",
    "check_name",
]

MAX_DEGREE = 12
METHODS = ("albrekht", "paper-eq19")


class SpecError(ValueError):
    """A specification that cannot be generated (unknown plant, bad shapes, bad name, ...)."""


def _identity(n: int) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(1.0 if i == j else 0.0 for j in range(n)) for i in range(n))


@dataclass(frozen=True)
class ControllerSpec:
    """A controller to synthesise: ``synthesize(plant, Q, R, degree, parameters, method)``.

    ``plant`` is a plant spec (:func:`load_plant`: a built-in name, ``PATH.py:FUNCTION`` or
    ``MODULE:FUNCTION``); ``Q``, ``R`` are full matrices as nested tuples; ``parameters``
    overrides plant defaults as sorted ``(name, value)`` pairs.
    """

    name: str
    plant: str
    degree: int
    Q: tuple
    R: tuple
    parameters: tuple = ()
    method: str = "albrekht"

    def to_dict(self) -> dict:
        return {
            "kind": "controller",
            "name": self.name,
            "plant": self.plant,
            "degree": self.degree,
            "Q": [list(row) for row in self.Q],
            "R": [list(row) for row in self.R],
            "parameters": dict(self.parameters),
            "method": self.method,
        }


@dataclass(frozen=True)
class DynamicsSpec:
    """The plant dynamics ``xdot = f(x, u, p)`` of a plant spec, parameters as inputs."""

    name: str
    plant: str

    def to_dict(self) -> dict:
        return {"kind": "dynamics", "name": self.name, "plant": self.plant}


DEFAULT_SPECS = (
    ControllerSpec("sipc_lqr", "sipc", 1, _identity(4), _identity(1)),
    ControllerSpec("sipc_noc3", "sipc", 3, _identity(4), _identity(1)),
    ControllerSpec("sipc_noc5", "sipc", 5, _identity(4), _identity(1)),
    DynamicsSpec("sipc_dynamics", "sipc"),
)


def load_plant(spec: str):
    """The plant named by ``spec``: a built-in name, ``PATH.py:FUNCTION`` or ``MODULE:FUNCTION``.

    ``FUNCTION()`` must return a :class:`synth.Plant`. Built once per process and spec (``sipc()``
    runs sympy's simplify, about a second; a Plant is frozen and its expressions are never
    changed in place, so the one instance serves every caller); a plant file is loaded again
    when its bytes change. Every failure (no such file or function, an import error, a
    function that raises or returns something else) is a :class:`SpecError` of one line.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise SpecError(f"plant must be a name or PATH.py:FUNCTION, got {spec!r}")
    source = plant_source(spec)
    if source is None:
        return _builtin(spec)
    if source.module is not None:
        return _from_module(spec, source.module, source.function)
    return _from_file(spec, str(source.path.resolve()), source.sha256, source.function)


@dataclass(frozen=True)
class PlantSource:
    """Where a plant spec's function is defined: ``path`` (its file, as given or as found for
    a module), ``sha256`` of that file's bytes (None if it has no source file), ``module``
    (None for a plant file) and ``function``."""

    path: Path | None
    sha256: str | None
    module: str | None
    function: str


def plant_source(spec: str) -> PlantSource | None:
    """The source of a plant file or module spec (None for a built-in name), without running
    it; :class:`SpecError` if the spec is malformed or its file or module does not exist."""
    from synth.plants import BUILTIN

    if spec in BUILTIN:
        return None
    target, sep, function = spec.rpartition(":")
    if not sep:
        raise SpecError(
            f"unknown plant {spec!r} (built-in: {', '.join(sorted(BUILTIN))}; "
            "or PATH.py:FUNCTION, MODULE:FUNCTION)"
        )
    if not function.isidentifier() or not target:
        raise SpecError(f"plant {spec!r}: expected PATH.py:FUNCTION or MODULE:FUNCTION")
    if _is_path(target):
        path = Path(target)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise SpecError(f"plant file {target} does not exist") from None
        except OSError as exc:
            raise SpecError(f"cannot read plant file {target}: {exc.strerror}") from None
        return PlantSource(path, hashlib.sha256(data).hexdigest(), None, function)
    if not all(part.isidentifier() for part in target.split(".")):
        raise SpecError(f"plant {spec!r}: {target!r} is neither a PATH.py nor a module name")
    import importlib.util

    try:
        found = importlib.util.find_spec(target)
    except (ImportError, ValueError) as exc:  # a parent package that is missing or fails
        raise SpecError(f"plant {spec!r}: cannot import {target}: {_one_line(exc)}") from None
    if found is None:
        raise SpecError(f"plant {spec!r}: no module named {target!r}")
    origin = Path(found.origin) if found.origin and Path(found.origin).is_file() else None
    digest = hashlib.sha256(origin.read_bytes()).hexdigest() if origin else None
    return PlantSource(origin, digest, target, function)


def rebase_plant_spec(spec: str, folder) -> str:
    """``spec`` with a relative plant-file path taken relative to ``folder`` (a configuration
    file's folder); built-in names, module specs and absolute paths are returned unchanged."""
    target, sep, function = spec.rpartition(":")
    if not sep or not _is_path(target) or Path(target).is_absolute():
        return spec
    return f"{Path(folder) / target}:{function}"


def _is_path(target: str) -> bool:
    """A plant file (``x.py``, ``dir/x``), not a dotted module name."""
    return target.endswith(".py") or "/" in target or "\\" in target


@functools.cache
def _builtin(name: str):
    from synth.plants import BUILTIN

    return BUILTIN[name]()


@functools.cache
def _from_file(spec: str, path: str, sha256: str, function: str):
    """Plant of a plant file, cached on its resolved path and bytes. The file is run as a
    module of its own (registered in ``sys.modules`` while it runs, as dataclasses need);
    ``sys.path`` is left alone, so it imports what any module of the environment imports."""
    import importlib.util
    import sys

    name = f"_synth_plant_{sha256[:16]}"
    loader_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module
    try:
        loader_spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:
        raise SpecError(
            f"plant file {spec.rpartition(':')[0]} fails to import: {_describe(exc)}"
        ) from None
    finally:
        sys.modules.pop(name, None)
    return _call(spec, module, function, f"plant file {spec.rpartition(':')[0]}")


@functools.cache
def _from_module(spec: str, module_name: str, function: str):
    import importlib

    try:
        module = importlib.import_module(module_name)
    except (Exception, SystemExit) as exc:
        raise SpecError(
            f"plant {spec!r}: module {module_name} fails to import: {_describe(exc)}"
        ) from None
    return _call(spec, module, function, f"module {module_name}")


def _call(spec: str, module, function: str, where: str):
    from synth.plant import Plant

    make = getattr(module, function, None)
    if make is None:
        raise SpecError(f"{where} has no function {function!r}")
    if not callable(make):
        raise SpecError(f"{where}: {function} is not a function")
    try:
        plant = make()
    except (Exception, SystemExit) as exc:
        raise SpecError(f"plant {spec!r}: {function}() raised {_describe(exc)}") from None
    if not isinstance(plant, Plant):
        raise SpecError(
            f"plant {spec!r}: {function}() returned {type(plant).__name__}, not a synth.Plant"
        )
    return plant


def _describe(exc: BaseException) -> str:
    """``Type: message`` of an exception, on one line (a SyntaxError with its line number)."""
    if isinstance(exc, SyntaxError) and exc.lineno:
        return f"{type(exc).__name__}: {exc.msg} (line {exc.lineno})"
    text = _one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def weight_matrix(value, size: int, what: str) -> tuple:
    """``value`` (a number, a diagonal of ``size`` numbers, or a ``size x size`` nested list)
    as a nested tuple of floats."""
    if any(isinstance(v, bool | str) for v in np.ravel(np.asarray(value, dtype=object))):
        raise SpecError(f"{what} must be numbers, got {value!r}")  # true = 1.0, "1" = 1.0
    try:
        M = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{what} must be numbers, got {value!r}") from None
    if M.ndim == 0:
        M = M.reshape(1)
    if M.ndim == 1:
        if M.size != size:
            raise SpecError(
                f"{what} needs {size} diagonal entr{'y' if size == 1 else 'ies'}, got {M.size}"
            )
        M = np.diag(M)
    if M.shape != (size, size):
        raise SpecError(f"{what} must be {size}x{size}, got shape {'x'.join(map(str, M.shape))}")
    if not np.all(np.isfinite(M)):
        raise SpecError(f"{what} must be finite")
    return tuple(tuple(float(v) for v in row) for row in M)


def parameter_assignments(items) -> dict[str, float]:
    """``--param NAME=VALUE`` options as ``{NAME: float}`` (names are checked against the plant
    later, by :func:`check` or :meth:`synth.Plant.resolve_parameters`)."""
    parameters = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--param: expected NAME=VALUE, got {item!r}")
        try:
            parameters[key.strip()] = float(value)
        except ValueError:
            raise SpecError(
                f"--param: {key.strip()} takes one number, got {value.strip()!r}"
            ) from None
    return parameters


def check_name(name) -> str:
    """``name`` if it can name the generated C functions: an identifier that is not a C99
    keyword, a <math.h> function the generated code calls, or reserved (``_X...``, ``__``)."""
    from synth.emit.base import C_RESERVED

    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise SpecError(f"name must be a C identifier (letters, digits, _), got {name!r}")
    if name in C_RESERVED or name == "main" or re.match(r"_[A-Z_]", name):
        raise SpecError(f"name {name!r} is reserved in C (a keyword, main, or a <math.h> function)")
    return name


def check(spec) -> None:
    """Raise :class:`SpecError` (or :class:`synth.errors.WeightError`) if ``spec`` is unusable."""
    from synth.riccati import check_weights

    if isinstance(spec, ControllerSpec):  # first: a bad degree also gives a bad default name
        degree = spec.degree
        if isinstance(degree, bool) or not isinstance(degree, int) or not 1 <= degree <= MAX_DEGREE:
            raise SpecError(f"degree must be an integer from 1 to {MAX_DEGREE}, got {degree!r}")
    check_name(spec.name)
    plant = load_plant(spec.plant)
    if isinstance(spec, DynamicsSpec):
        return
    if spec.method not in METHODS:
        raise SpecError(f"unknown method {spec.method!r} (choose from {', '.join(METHODS)})")
    Q = np.array(weight_matrix(spec.Q, plant.n, "Q"))
    R = np.array(weight_matrix(spec.R, plant.m, "R"))
    check_weights(Q, R, plant.n, plant.m)
    known = set(plant.parameter_names)
    for key, value in spec.parameters:
        if key not in known:
            listed = ", ".join(plant.parameter_names) or "none"
            raise SpecError(f"unknown parameter {key!r} for plant {spec.plant} ({listed})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"parameter {key} must be a number, got {value!r}")
        if not np.isfinite(value):
            raise SpecError(f"parameter {key} must be finite")


def spec_from_dict(data: dict) -> ControllerSpec | DynamicsSpec:
    """Inverse of ``to_dict`` (as recorded in the manifest)."""
    if data.get("kind") == "dynamics":
        return DynamicsSpec(data["name"], data["plant"])
    return ControllerSpec(
        name=data["name"],
        plant=data["plant"],
        degree=data["degree"],
        Q=tuple(tuple(float(v) for v in row) for row in data["Q"]),
        R=tuple(tuple(float(v) for v in row) for row in data["R"]),
        parameters=tuple(sorted((str(k), float(v)) for k, v in data["parameters"].items())),
        method=data["method"],
    )
