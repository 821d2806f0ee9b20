"""Locate and load what ``synth`` generated: controllers and plant dynamics.

Data flows one way (synth -> artefacts -> sim): this module reads files from a folder of
generated artefacts and never imports sympy or ``synth``'s symbolic modules. A controller whose
weights are not in that folder is obtained by running the synthesis stage as a separate
process, ``python -m synth sipc ...``, into a cache folder keyed by a hash of the request.

Folders
-------
- generated artefacts: the ``generated`` argument, else ``$HJB_GENERATED``, else the
  repository's ``generated/``;
- cache: ``$HJB_CACHE``, else the repository's ``.cache/`` (it holds a ``.gitignore`` of
  ``*``); synthesised controllers go to ``controllers/<hash>/``, compiled C to ``clib/<hash>/``.

Controller names: ``lqr`` (degree 1), ``nocD`` (degree D), ``eq19`` (degree 3 by the paper's
eq. (19), ``--method paper-eq19``), or a full name such as ``sipc_noc3``.

Design models (NOTES.md): ``plant="sipc"`` (default) is a controller designed on the
frictionless eq. (1), as in section 2C; ``plant="sipc_viscous"`` one designed with the viscous
term ``Fv Xdot`` of the friction in the model (``synth sipc --plant sipc_viscous``; files named
``sipc_viscous_noc3`` etc.). Either way the simulated plant is ``sipc_dynamics`` plus the
friction model, which carries the viscous term.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

# find_compiler: re-exported
from sim.cbuild import FP_FLAGS, BuildError, build_library, file_stamp, find_compiler, memo

__all__ = [
    "CLIB_FLAGS",
    "ArtifactError",
    "ControllerArtifact",
    "ControllerRequest",
    "DynamicsArtifact",
    "cache_dir",
    "controller_request",
    "find_compiler",
    "generated_dir",
    "load_c_library",
    "load_controller",
    "load_dynamics",
    "read_manifest",
    "sha256_file",
    "verify_files",
]

PLANT = "sipc"
#: Design plants a controller may be synthesised on (``synth.plants.BUILTIN`` names).
DESIGN_PLANTS = ("sipc", "sipc_viscous")
DYNAMICS_NAME = "sipc_dynamics"
#: Default weights of the generated set (``generated/README.md``).
DEFAULT_Q = (1.0, 1.0, 1.0, 1.0)
DEFAULT_R = 1.0

_REPO = Path(__file__).resolve().parent.parent


class ArtifactError(Exception):
    """A generated file is missing, inconsistent with its manifest, or cannot be produced."""


def source_checkout() -> bool:
    """Whether ``synth`` and ``sim`` run from a source checkout (the project's
    ``pyproject.toml`` beside them), not from an installed package."""
    return _is_checkout(_REPO)


@functools.cache
def _is_checkout(repo: Path) -> bool:
    """Asked once per process: how the package is laid out does not change while it runs."""
    return (repo / "pyproject.toml").is_file() and (repo / "synth").is_dir()


def installed_generated() -> Path:
    """The default set installed with the package (``generated/`` ships as the package data
    ``hjb_synth_generated``), for an installed, not editable, hjb-synth."""
    import importlib.util

    spec = importlib.util.find_spec("hjb_synth_generated")
    if spec is None or not spec.submodule_search_locations:
        raise ArtifactError("no generated artefacts: the package hjb_synth_generated is missing")
    return Path(list(spec.submodule_search_locations)[0])


def generated_dir(generated: str | os.PathLike | None = None) -> Path:
    """Folder of generated artefacts: ``generated``, ``$HJB_GENERATED``, the checkout's
    ``generated/`` (in a source checkout), or the default set installed with the package."""
    if generated is not None:
        return Path(generated)
    env = os.environ.get("HJB_GENERATED")
    if env:
        return Path(env)
    if source_checkout():
        return _REPO / "generated"
    return installed_generated()


def user_cache() -> Path:
    """``$XDG_CACHE_HOME/hjb-synth/VERSION`` (default ``~/.cache``): the cache of an
    installed hjb-synth, one per package version (never keyed by a repository path)."""
    from synth._version import __version__  # a constant: no sympy is imported

    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hjb-synth" / __version__


def cache_dir() -> Path:
    """Cache folder: ``$HJB_CACHE``, ``<repo>/.cache`` in a source checkout, else
    :func:`user_cache` (created; git-ignored)."""
    env = os.environ.get("HJB_CACHE")
    if env:
        folder = Path(env)
    else:
        folder = _REPO / ".cache" if source_checkout() else user_cache()
    ignore = folder / ".gitignore"
    if not ignore.exists():  # one stat when the folder is there (the common case)
        folder.mkdir(parents=True, exist_ok=True)
        ignore.write_text("*\n")
    return folder


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: ``{path: (file stamp, sha256)}`` of the files :func:`_file_sha256` hashed once they had
#: settled (:func:`sim.cbuild.settled`).
_DIGESTS: dict[str, tuple[tuple, str]] = {}


def _file_sha256(path: str) -> str | None:
    """:func:`sha256_file` of a regular file (None if ``path`` is none), hashed again only
    when its stamp (:func:`sim.cbuild.file_stamp`: device, inode, size, modification and
    change times) differs from the one it had when last hashed, or it had not settled then
    (:func:`sim.cbuild.settled`): an edit in place, a file renamed into place, a copy with its
    times preserved each give another stamp. Hashing a run's artefacts on every call (the
    SIPC LQR's seven files, 14 kB) cost about 0.1 ms."""
    if file_stamp(path, regular=True) is None:
        return None
    return memo(_DIGESTS, path, (path,), lambda: sha256_file(path), limit=4096)


def _manifest(folder: Path) -> dict:
    path = folder / "manifest.json"
    if not path.is_file():
        raise ArtifactError(
            f"no generated artefacts in {folder}: {path.name} is missing "
            "(run 'make synth' or 'synth generate --out DIR', or set HJB_GENERATED)"
        )
    from synth.datafile import json_loads  # a manifest nested 5000 deep: one line, no traceback

    try:
        text = path.read_text()
        if text in _CHECKED_MANIFESTS:  # parsed and checked before: a fresh copy, at C speed
            return json.loads(text)
        manifest = json_loads(text, str(path))
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable manifest ({exc})") from None
    if len(_CHECKED_MANIFESTS) >= 64:
        _CHECKED_MANIFESTS.clear()
    _CHECKED_MANIFESTS.add(text)
    return manifest


#: Manifest texts whose nesting :func:`_manifest` has checked (a run reads its folder's
#: manifest three times; the check, in Python, cost 0.65 ms of each read).
_CHECKED_MANIFESTS: set[str] = set()


class _Folder:
    """What the loaders read of a generated folder's manifest (shared: read them, never change
    them): the manifest; once asked for, its plants' facts; the controller names that
    requests resolved to (they depend on the manifest only); and the controllers read, with
    their files accepted (by the manifest's digests, which fix the files' contents)."""

    __slots__ = ("manifest", "_plants", "resolved", "controllers")

    def __init__(self, manifest: dict):
        self.manifest, self._plants = manifest, None
        self.resolved: dict[tuple, str] = {}
        self.controllers: dict[tuple, ControllerArtifact] = {}

    def plants(self, folder: Path) -> dict:
        """``{plant spec: PlantFacts}`` (:func:`sim.facts.folder_plants`); a malformed record
        raises on every call."""
        if self._plants is None:
            from sim.facts import folder_plants

            self._plants = folder_plants(folder, self.manifest)
        return self._plants


#: ``{manifest path: (file stamp, _Folder)}`` of the manifests that had settled when read.
_FOLDERS: dict[str, tuple[tuple, _Folder]] = {}


def _folder(folder: Path) -> _Folder:
    """The manifest of ``folder`` and its facts, read (and checked by :func:`_manifest`) again
    only when the manifest's stamp changed (:func:`sim.cbuild.file_stamp`) or it had not
    settled: one stat per call. :func:`read_manifest` gives callers a fresh copy."""
    path = os.path.join(folder, "manifest.json")
    return memo(_FOLDERS, path, (path,), lambda: _Folder(_manifest(folder)), limit=64)


def _checked_files(folder: Path, manifest: dict, names: list[str]) -> dict[str, str]:
    """``{name: sha256}`` of ``names``, each present, listed in the manifest and matching it:
    nothing the manifest does not vouch for is compiled or loaded."""
    recorded = manifest.get("files", {})
    if not isinstance(recorded, dict):
        raise ArtifactError(f"{folder / 'manifest.json'}: no 'files' table of sha256 digests")
    digests = {}
    for name in names:
        path = os.path.join(folder, name)
        digest = _file_sha256(path)
        if digest is None:
            raise ArtifactError(f"generated file missing: {path}")
        if name not in recorded:
            raise ArtifactError(
                f"{path} is not listed in {folder / 'manifest.json'}: not using it "
                "(regenerate the folder)"
            )
        if recorded[name] != digest:
            raise ArtifactError(
                f"{path} does not match the sha256 in {folder / 'manifest.json'} "
                "(edited or stale: regenerate the folder)"
            )
        digests[name] = digest
    return digests


def verify_files(folder, names) -> dict[str, str]:
    """``{name: sha256}`` of the files ``names`` of the generated ``folder``, each listed in its
    manifest with that digest (call it before compiling or loading them).

    Raises
    ------
    ArtifactError
        No manifest, or a file missing, not listed, or not matching (one line naming it).
    """
    folder = Path(folder)
    return _checked_files(folder, _folder(folder).manifest, list(names))


@dataclass(frozen=True)
class ControllerRequest:
    """What controller is wanted: degree, weights (diagonal of Q, diagonal of R) and method.

    ``plant`` is the plant spec the manifest keys the design plant by (``"sipc"``,
    ``"furuta"``); ``q`` has one entry per state and ``r`` one per input.
    """

    degree: int
    q: tuple[float, ...] = DEFAULT_Q
    r: float | tuple[float, ...] = DEFAULT_R
    method: str = "albrekht"
    name: str = ""
    plant: str = PLANT

    def digest(self) -> str:
        """Short hash of the request and of the synthesis code (the cache key): a change to
        any module of ``synth/`` (an emitter, say) invalidates the cached controllers, as a
        version number alone would not."""
        from synth._version import __version__  # a constant: no sympy is imported

        text = json.dumps(
            {
                "plant": self.plant,
                "degree": self.degree,
                "q": list(self.q),
                "r": self.r,
                "method": self.method,
                "name": self.name,
                "hjb-synth": __version__,
                "synth-source": synth_source_digest(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def r_diagonal(self) -> tuple[float, ...]:
        """The diagonal of R (a scalar ``r`` is a 1 x 1 R)."""
        return tuple(self.r) if isinstance(self.r, tuple) else (self.r,)


@functools.cache
def synth_source_digest() -> str:
    """sha256 of every ``synth/**/*.py`` and of the kernel's fixed C (``synth/kernel/*.c``,
    ``*.h``; relative path and bytes, sorted): what generated a cached artefact. Read once per
    process."""
    digest = hashlib.sha256()
    root = _REPO / "synth"
    for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".c", ".h")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


_SHORT_NAMES = "lqr, nocD (e.g. noc3, noc5), eq19"


def _short_name(short: str):
    """``(degree, method)`` of a short controller name, or None."""
    if short == "lqr":
        return 1, "albrekht"
    if short == "eq19":
        return 3, "paper-eq19"
    if re.fullmatch(r"noc([1-9][0-9]?)", short):
        return int(short[3:]), "albrekht"
    return None


def controller_request(
    controller: str,
    q=None,
    r=None,
    degree: int | None = None,
    plant: str = PLANT,
    n: int = 4,
    m: int = 1,
    plant_name: str | None = None,
) -> ControllerRequest:
    """Parse a controller name (``lqr``, ``noc3``, ``eq19``, ``sipc_noc5``...) and weights.

    ``plant`` is the design plant's spec; for the SIPC (:data:`DESIGN_PLANTS`) a full name such
    as ``sipc_viscous_noc3`` sets it too. ``n``, ``m``: the plant's numbers of states and inputs
    (the sizes of ``q`` and ``r``); ``plant_name`` its own name (the prefix of full names,
    default ``plant``).

    Raises
    ------
    ValueError
        Unknown name, or weights of the wrong size or sign.
    """
    key = str(controller).strip().lower()
    short = key
    prefixes = set(DESIGN_PLANTS) if plant in DESIGN_PLANTS else {plant_name or plant}
    for prefix in sorted(prefixes, key=len, reverse=True):
        if key.startswith(prefix.lower() + "_"):  # sipc_viscous_noc3 names its design plant
            if plant in DESIGN_PLANTS and prefix != PLANT:
                plant = prefix
            short = key[len(prefix) + 1 :]
            break
    found = _short_name(short)
    if found is None:
        full = f"{plant_name or plant}_noc3"
        raise ValueError(
            f"unknown controller {controller!r}; expected {_SHORT_NAMES}, or a full name such as "
            f"{full}"
        )
    found, method = found
    if degree is not None and int(degree) != found:
        raise ValueError(f"controller {controller!r} has degree {found}, not {degree}")
    q = (1.0,) * n if q is None else tuple(float(v) for v in q)
    if r is None:
        r = DEFAULT_R if m == 1 else (1.0,) * m
    elif isinstance(r, list | tuple):
        r = tuple(float(v) for v in r)
        r = r[0] if len(r) == 1 else r
    else:
        r = float(r)
    if len(q) != n:
        raise ValueError(f"q: expected the {n} diagonal entries of Q, got {len(q)}")
    r_diagonal = r if isinstance(r, tuple) else (r,)
    if len(r_diagonal) != m:
        raise ValueError(f"r: expected the {m} diagonal entries of R, got {len(r_diagonal)}")
    if not all(v >= 0.0 and v < float("inf") for v in q):
        raise ValueError(f"q: entries must be finite and >= 0, got {q}")
    if not all(v > 0.0 and v < float("inf") for v in r_diagonal):
        raise ValueError(f"r: must be finite and > 0, got {r}")
    stem = plant if plant in DESIGN_PLANTS else (plant_name or plant)
    return ControllerRequest(found, q, r, method, f"{stem}_{short}", plant)


class _GeneratedFiles:
    """The files of a generated artefact ``NAME`` in ``folder``."""

    @property
    def casadi_path(self) -> Path:
        """``NAME.casadi``: the CasADi Function (controller ``(x) -> u``, dynamics
        ``(x, u, p, F) -> (xdot, g)``)."""
        return self.folder / f"{self.name}.casadi"

    @property
    def c_path(self) -> Path:
        """``NAME.c``: the same function in C99 (``NAME.h`` beside it)."""
        return self.folder / f"{self.name}.c"


@dataclass(frozen=True)
class ControllerArtifact(_GeneratedFiles):
    """A controller's files and what its coefficients file says about it.

    Attributes
    ----------
    name : C function and file stem (``sipc_noc3``). folder : where the files are.
    degree, method : of the feedback law. Q, R : weight matrices (lists of rows).
    design_parameters : plant parameters the law was designed for, by name.
    K : linear gain, ``u = K x + ...`` (rows: inputs; ``K`` is its first row).
    sha256 : ``{file name: digest}`` of the files used.
    versions : versions recorded in the folder's manifest. synthesized : True if made on demand.
    plant : the design plant's spec (the manifest's key). state_names, input_names : of the law.
    """

    name: str
    folder: Path
    degree: int
    method: str
    Q: tuple
    R: tuple
    design_parameters: dict
    K: tuple
    sha256: dict
    versions: dict
    synthesized: bool = False
    plant: str = PLANT
    state_names: tuple = ()
    input_names: tuple = ()
    gains: tuple = ()


@dataclass(frozen=True)
class DynamicsArtifact(_GeneratedFiles):
    """The plant as the simulator integrates it: ``NAME_contacts`` (``xdot = f(x, u, p, F)``
    with the contact forces ``F``, and the failure margin ``g(x)``), with the plant's facts.

    Attributes
    ----------
    name : file stem and C name (``sipc_dynamics_contacts``). folder : where the files are.
    facts : :class:`sim.facts.PlantFacts` of the plant. sha256 : digests of the files used.
    versions : versions recorded in the folder's manifest.
    """

    name: str
    folder: Path
    facts: object
    sha256: dict
    versions: dict

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names in the order of ``p[]``."""
        return self.facts.parameter_names

    @property
    def parameter_defaults(self) -> tuple[float, ...]:
        """Parameter defaults in the order of ``p[]``."""
        return tuple(p.default for p in self.facts.parameters)

    @property
    def failure_symbol(self) -> str:
        """C name of the failure margin ``double NAME_failure(const double *x)``."""
        return f"{self.name}_failure"


def read_manifest(folder) -> dict:
    """The ``manifest.json`` of the generated ``folder``.

    Raises
    ------
    ArtifactError
        No manifest (the message says how to make one), or an unreadable one.
    """
    return _manifest(Path(folder))


def _dynamics_spec(folder: Path, manifest: dict, plant: str) -> str:
    """Name of the dynamics spec of ``plant`` in the manifest (ArtifactError if none)."""
    for spec in manifest.get("specs", []):
        if isinstance(spec, dict) and spec.get("kind") == "dynamics" and spec.get("plant") == plant:
            return str(spec["name"])
    raise ArtifactError(
        f"{folder}: no dynamics of plant {plant!r} in its manifest (a folder written by "
        "'synth design' or 'synth generate' holds them; regenerate it)"
    )


def load_dynamics(generated=None, plant: str = PLANT) -> DynamicsArtifact:
    """The dynamics with contact forces of ``plant`` (its spec, as the manifest keys it) in the
    generated folder, with its facts (:mod:`sim.facts`).

    Raises
    ------
    ArtifactError
        No manifest, no such plant or dynamics in it, or files missing or not matching.
    """
    from synth.files import contact_dynamics_name  # no sympy imported

    folder = generated_dir(generated)
    record = _folder(folder)
    manifest, plants = record.manifest, record.plants(folder)
    if plant not in plants:
        known = ", ".join(sorted(plants)) or "none"
        raise ArtifactError(f"{folder}: no plant {plant!r} in its manifest (plants: {known})")
    stem = contact_dynamics_name(_dynamics_spec(folder, manifest, plant))
    digests = _checked_files(folder, manifest, [f"{stem}.casadi", f"{stem}.c", f"{stem}.h"])
    return DynamicsArtifact(
        name=stem,
        folder=folder,
        facts=plants[plant],
        sha256=digests,
        versions=dict(manifest.get("versions", {})),
    )


def _diagonal(values, n: int) -> list:
    return [[values[i] if i == j else 0.0 for j in range(n)] for i in range(n)]


def _spec_matches(spec: dict, request: ControllerRequest) -> bool:
    if spec.get("kind") != "controller" or spec.get("plant") != request.plant:
        return False
    if spec.get("parameters"):
        return False
    return (
        spec.get("degree") == request.degree
        and spec.get("method", "albrekht") == request.method
        and spec.get("Q") == _diagonal(request.q, len(request.q))
        and spec.get("R") == _diagonal(request.r_diagonal, len(request.r_diagonal))
    )


def _read_controller(
    folder: Path, name: str, synthesized: bool, record: _Folder | None = None
) -> ControllerArtifact:
    """The controller ``name`` of ``folder``, its files checked against the manifest
    (``record``, default :func:`_folder`'s); the artefact read before under the same manifest
    (whose digests its files match)."""
    record = record or _folder(folder)
    manifest = record.manifest
    coefficients = f"{name}.coefficients.json"
    files = [f"{name}.casadi", f"{name}.c", f"{name}.h", coefficients]
    digests = _checked_files(folder, manifest, files)
    known = record.controllers.get((name, synthesized))
    if known is not None:
        return known
    doc = json.loads((folder / coefficients).read_bytes())
    plant = next(
        (
            str(s.get("plant"))
            for s in manifest.get("specs", [])
            if isinstance(s, dict) and s.get("name") == name
        ),
        str(doc.get("plant", PLANT)),
    )
    artifact = ControllerArtifact(
        name=name,
        folder=folder,
        degree=int(doc["degree"]),
        method=str(doc.get("method", "albrekht")),
        Q=tuple(tuple(row) for row in doc["Q"]),
        R=tuple(tuple(row) for row in doc["R"]),
        design_parameters=dict(doc.get("parameters", {})),
        K=tuple(doc["K"][0]),
        sha256=digests,
        versions=dict(manifest.get("versions", {})),
        synthesized=synthesized,
        plant=plant,
        state_names=tuple(doc.get("state_names", ())),
        input_names=tuple(doc.get("input_names", ())),
        gains=tuple(tuple(row) for row in doc["K"]),
    )
    record.controllers[(name, synthesized)] = artifact
    return artifact


def controller_plants(folder, manifest: dict | None = None) -> list[str]:
    """Plant specs of the controllers in the generated ``folder``, in manifest order."""
    manifest = _manifest(Path(folder)) if manifest is None else manifest
    out = []
    for spec in manifest.get("specs", []):
        if isinstance(spec, dict) and spec.get("kind") == "controller":
            if spec.get("plant") not in out:
                out.append(str(spec.get("plant")))
    return out


def default_plant(folder, manifest: dict | None = None) -> str:
    """The plant a controller name refers to in ``folder``: the SIPC if it has controllers
    there (the default set), else the one plant whose controllers the folder holds.

    Raises
    ------
    ArtifactError
        No controllers in the folder, or controllers of several plants and no SIPC among them.
    """
    plants = controller_plants(folder, manifest)
    if PLANT in plants or not plants and folder == generated_dir(None):
        return PLANT
    if len(plants) == 1:
        return plants[0]
    if not plants:
        raise ArtifactError(f"{folder} holds no controllers")
    raise ArtifactError(
        f"{folder} holds controllers of several plants ({', '.join(plants)}): "
        "name one in full (e.g. PLANT_noc3)"
    )


def load_controller(
    controller: str = "noc3",
    q=None,
    r=None,
    *,
    generated=None,
    synthesize: bool = True,
    plant: str | None = None,
) -> ControllerArtifact:
    """The controller ``controller`` with weights ``q`` (diagonal of Q) and ``r``.

    ``plant`` is the design plant's spec (default :func:`default_plant` of the folder; for the
    SIPC ``"sipc"`` (frictionless) or ``"sipc_viscous"``). A controller the folder holds under
    that exact name (``furuta_noc3``) is taken as it is; a short name (``noc3``) with weights
    is looked up among the folder's controllers of the plant. Weights the folder does not hold
    are synthesised by ``python -m synth sipc`` into the cache for the SIPC designs
    (if ``synthesize``); for any other plant that is an error naming what the folder holds
    (never a controller of another plant, never another folder).

    Raises
    ------
    ValueError
        Bad name or weights.
    ArtifactError
        Generated files missing or inconsistent, the controller not in the folder, or the
        synthesis process failed.
    """
    folder = generated_dir(generated)
    record = _folder(folder)
    asked = _request_key(controller, q, r, plant)
    found = record.resolved.get(asked) if asked is not None else None
    if found is None:
        found = _held_controller(folder, record, controller, q, r, plant)
        if isinstance(found, str) and asked is not None:
            record.resolved[asked] = found
    if isinstance(found, str):
        return _read_controller(folder, found, synthesized=False, record=record)
    request = found
    held = [
        str(s.get("name"))
        for s in record.manifest.get("specs", [])
        if isinstance(s, dict) and s.get("kind") == "controller"
    ]
    if not synthesize or request.plant not in DESIGN_PLANTS:
        raise ArtifactError(
            f"no controller {controller!r} (plant {request.plant}, degree {request.degree}, "
            f"these weights) in {folder}; it holds: {', '.join(held) or 'none'}"
        )
    return _synthesize(request)


def _request_key(controller, q, r, plant) -> tuple | None:
    """What :func:`_held_controller`'s answer depends on besides the manifest, as numbers;
    None for weights that are not numbers (they take the uncached path to their error)."""

    def numbers(v):
        if v is None:
            return None
        return tuple(float(x) for x in v) if hasattr(v, "__iter__") else float(v)

    try:
        return str(controller), numbers(q), numbers(r), plant
    except (TypeError, ValueError):
        return None


def _held_controller(folder: Path, record: _Folder, controller, q, r, plant):
    """The name of the controller of ``folder`` that answers the request (a name the folder
    holds, or a short name and weights matching one of its specs), else the
    :class:`ControllerRequest` it does not hold."""
    specs = [s for s in record.manifest.get("specs", []) if isinstance(s, dict)]
    key = str(controller).strip()
    exact = [s for s in specs if s.get("kind") == "controller" and s.get("name") == key]
    if exact and q is None and r is None and (plant is None or exact[0].get("plant") == plant):
        return key
    plant = default_plant(folder, record.manifest) if plant is None else plant
    facts = record.plants(folder).get(plant if plant != "sipc_viscous" else PLANT)
    n, m = (4, 1) if facts is None else (facts.n, facts.m)
    name = None if facts is None else facts.name
    request = controller_request(controller, q, r, plant=plant, n=n, m=m, plant_name=name)
    for spec in specs:
        if _spec_matches(spec, request):
            return str(spec["name"])
    return request


def _synthesize(request: ControllerRequest) -> ControllerArtifact:
    out = cache_dir() / "controllers" / request.digest()
    if not (out / "manifest.json").is_file():
        cmd = [
            sys.executable,
            "-m",
            "synth",
            "sipc",
            "--plant",
            request.plant,
            "--degree",
            str(request.degree),
            "--q",
            ",".join(repr(v) for v in request.q),
            "--r",
            repr(request.r),
            "--method",
            request.method,
            "--name",
            request.name,
            "--out",
            str(out),
        ]
        env = dict(os.environ)
        if source_checkout():  # the checkout's synth, also when it is not installed
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(_REPO), env.get("PYTHONPATH")]))
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            lines = (proc.stderr or proc.stdout).strip().splitlines() or ["(no output)"]
            raise ArtifactError(f"synthesis of {request.name} failed: {lines[-1]}")
    return _read_controller(out, request.name, synthesized=True)


#: Flags of the controller and dynamics libraries (the closed-loop kernels: sim.compiled.CFLAGS).
CLIB_FLAGS = ("-std=c99", "-O2", *FP_FLAGS, "-shared", "-fPIC")


def load_c_library(sources: list[Path], tag: str) -> ctypes.CDLL:
    """Compile C ``sources`` (with their headers beside them) into a cached shared library.

    Built by :func:`sim.cbuild.build_library` with :data:`CLIB_FLAGS` into
    ``cache_dir()/clib/<hash>/lib<tag>.so``, the hash covering sources, headers, compiler and
    flags.

    Raises
    ------
    ArtifactError
        No C compiler (:func:`find_compiler`), or compilation failed (one line).
    """
    get = os.environ.get
    paths = [os.fspath(src) for src in sources]
    key = (tag, *paths, *map(get, _LIBRARY_ENVIRONMENT))
    files = [f for src in paths for f in (src, os.path.splitext(src)[0] + ".h")]

    def opened() -> ctypes.CDLL:
        try:
            library = build_library(sources, tag, cache_dir() / "clib", CLIB_FLAGS)
        except BuildError as exc:
            raise ArtifactError(str(exc)) from None
        loaded = _OPENED.get(str(library))
        if loaded is None:
            loaded = _OPENED[str(library)] = ctypes.CDLL(str(library))
        return loaded

    return memo(_LIBRARIES, key, files, opened)


#: ``{library path: CDLL}``: a library is opened once per process (``dlopen`` of a path already
#: open returns the same handle anyway; the path names its sources' hash).
_OPENED: dict[str, ctypes.CDLL] = {}
#: ``{(tag, sources, environment): (stamps of the sources and headers, CDLL)}``: loaded again
#: (built if need be) only when a source or header changed (:func:`sim.cbuild.file_stamp`;
#: kept once they had settled, :func:`sim.cbuild.settled`) or the environment the build reads
#: did (:data:`_LIBRARY_ENVIRONMENT`); the build's own lookup cost 40 us a call, and a routed
#: run makes two.
_LIBRARIES: dict[tuple, tuple[list, ctypes.CDLL]] = {}
#: What :func:`cache_dir` and :func:`sim.cbuild.find_compiler` read.
_LIBRARY_ENVIRONMENT = ("CC", "PATH", "HJB_CACHE", "XDG_CACHE_HOME", "HOME")
