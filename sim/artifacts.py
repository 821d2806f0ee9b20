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
from sim.cbuild import FP_FLAGS, BuildError, build_library, find_compiler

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
    return (_REPO / "pyproject.toml").is_file() and (_REPO / "synth").is_dir()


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
    folder.mkdir(parents=True, exist_ok=True)
    ignore = folder / ".gitignore"
    if not ignore.exists():
        ignore.write_text("*\n")
    return folder


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _manifest(folder: Path) -> dict:
    path = folder / "manifest.json"
    if not path.is_file():
        raise ArtifactError(
            f"no generated artefacts in {folder}: {path.name} is missing "
            "(run 'make synth' or 'synth generate --out DIR', or set HJB_GENERATED)"
        )
    from synth.datafile import json_loads  # a manifest nested 5000 deep: one line, no traceback

    try:
        return json_loads(path.read_text(), str(path))
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable manifest ({exc})") from None


def _checked_files(folder: Path, manifest: dict, names: list[str]) -> dict[str, str]:
    """``{name: sha256}`` of ``names``, each present, listed in the manifest and matching it:
    nothing the manifest does not vouch for is compiled or loaded."""
    recorded = manifest.get("files", {})
    if not isinstance(recorded, dict):
        raise ArtifactError(f"{folder / 'manifest.json'}: no 'files' table of sha256 digests")
    digests = {}
    for name in names:
        path = folder / name
        if not path.is_file():
            raise ArtifactError(f"generated file missing: {path}")
        if name not in recorded:
            raise ArtifactError(
                f"{path} is not listed in {folder / 'manifest.json'}: not using it "
                "(regenerate the folder)"
            )
        digest = sha256_file(path)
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
    return _checked_files(folder, _manifest(folder), list(names))


@dataclass(frozen=True)
class ControllerRequest:
    """What controller is wanted: degree, weights (diagonal of Q, scalar R) and method."""

    degree: int
    q: tuple[float, ...] = DEFAULT_Q
    r: float = DEFAULT_R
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


@functools.cache
def synth_source_digest() -> str:
    """sha256 of every ``synth/**/*.py`` (relative path and bytes, sorted): what generated a
    cached artefact. Read once per process."""
    digest = hashlib.sha256()
    root = _REPO / "synth"
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def controller_request(
    controller: str, q=None, r=None, degree: int | None = None, plant: str = PLANT
) -> ControllerRequest:
    """Parse a controller name (``lqr``, ``noc3``, ``eq19``, ``sipc_noc5``...) and weights.

    ``plant`` is the design plant (:data:`DESIGN_PLANTS`); a full name such as
    ``sipc_viscous_noc3`` sets it too.

    Raises
    ------
    ValueError
        Unknown name or design plant, or weights of the wrong size or sign.
    """
    if plant not in DESIGN_PLANTS:
        raise ValueError(f"unknown design plant {plant!r}; expected {', '.join(DESIGN_PLANTS)}")
    key = str(controller).strip().lower()
    short = key
    for prefix in sorted(DESIGN_PLANTS, key=len, reverse=True):
        if key.startswith(prefix + "_"):  # sipc_viscous_noc3 names its design plant
            plant = prefix if prefix != PLANT else plant
            short = key[len(prefix) + 1 :]
            break
    method = "albrekht"
    if short == "lqr":
        found = 1
    elif short == "eq19":
        found, method = 3, "paper-eq19"
    elif re.fullmatch(r"noc([1-9][0-9]?)", short):
        found = int(short[3:])
    else:
        raise ValueError(
            f"unknown controller {controller!r}; expected lqr, nocD (e.g. noc3, noc5), eq19, "
            "or a full name such as sipc_noc3"
        )
    if degree is not None and int(degree) != found:
        raise ValueError(f"controller {controller!r} has degree {found}, not {degree}")
    q = DEFAULT_Q if q is None else tuple(float(v) for v in q)
    r = DEFAULT_R if r is None else float(r)
    if len(q) != 4:
        raise ValueError(f"q: expected the 4 diagonal entries of Q, got {len(q)}")
    if not all(v >= 0.0 and v < float("inf") for v in q):
        raise ValueError(f"q: entries must be finite and >= 0, got {q}")
    if not (r > 0.0 and r < float("inf")):
        raise ValueError(f"r: must be finite and > 0, got {r}")
    return ControllerRequest(found, q, r, method, f"{plant}_{short}", plant)


class _GeneratedFiles:
    """The files of a generated artefact ``NAME`` in ``folder``."""

    @property
    def casadi_path(self) -> Path:
        """``NAME.casadi``: the CasADi Function (controller ``(x) -> u``, dynamics
        ``(x, u, p) -> xdot``)."""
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
    design_parameters : plant parameters the law was designed for (``M1, M2, l, g``).
    K : linear gain, ``u = K x + ...``. sha256 : ``{file name: digest}`` of the files used.
    versions : versions recorded in the folder's manifest. synthesized : True if made on demand.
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


@dataclass(frozen=True)
class DynamicsArtifact(_GeneratedFiles):
    """The plant dynamics ``xdot = f(x, u, p)`` and its parameter order and defaults."""

    name: str
    folder: Path
    parameter_names: tuple[str, ...]
    parameter_defaults: tuple[float, ...]
    sha256: dict
    versions: dict


_PARAMETER_LINE = re.compile(r"p\[(\d+)\]\s*=\s*(\w+)\s*\(default\s*([-+0-9.eE]+)\)")


def load_dynamics(generated=None) -> DynamicsArtifact:
    """The SIPC dynamics of the generated folder; parameters read from the C file's header."""
    folder = generated_dir(generated)
    manifest = _manifest(folder)
    stem = DYNAMICS_NAME
    files = [f"{stem}.casadi", f"{stem}.c", f"{stem}.h"]
    digests = _checked_files(folder, manifest, files)
    found = sorted(
        (int(i), name, float(value))
        for i, name, value in _PARAMETER_LINE.findall((folder / f"{stem}.c").read_text())
    )
    if not found or [i for i, _, _ in found] != list(range(len(found))):
        raise ArtifactError(f"{folder / (stem + '.c')}: no 'p[i] = NAME (default V)' header")
    return DynamicsArtifact(
        name=stem,
        folder=folder,
        parameter_names=tuple(n for _, n, _ in found),
        parameter_defaults=tuple(v for _, _, v in found),
        sha256=digests,
        versions=dict(manifest.get("versions", {})),
    )


def _spec_matches(spec: dict, request: ControllerRequest) -> bool:
    if spec.get("kind") != "controller" or spec.get("plant") != request.plant:
        return False
    if spec.get("parameters"):
        return False
    q = [[request.q[i] if i == j else 0.0 for j in range(4)] for i in range(4)]
    return (
        spec.get("degree") == request.degree
        and spec.get("method", "albrekht") == request.method
        and spec.get("Q") == q
        and spec.get("R") == [[request.r]]
    )


def _read_controller(folder: Path, name: str, synthesized: bool) -> ControllerArtifact:
    manifest = _manifest(folder)
    files = [f"{name}.casadi", f"{name}.c", f"{name}.h", f"{name}.coefficients.json"]
    digests = _checked_files(folder, manifest, files)
    doc = json.loads((folder / f"{name}.coefficients.json").read_text())
    return ControllerArtifact(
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
    )


def load_controller(
    controller: str = "noc3",
    q=None,
    r=None,
    *,
    generated=None,
    synthesize: bool = True,
    plant: str = PLANT,
) -> ControllerArtifact:
    """The controller ``controller`` with weights ``q`` (diagonal of Q) and ``r``.

    ``plant`` is the design plant, ``"sipc"`` (frictionless) or ``"sipc_viscous"``.

    Taken from the generated folder when a controller of that degree, method and weights is
    there; otherwise synthesised by ``python -m synth sipc`` into the cache (if ``synthesize``).

    Raises
    ------
    ValueError
        Bad name or weights.
    ArtifactError
        Generated files missing or inconsistent, or the synthesis process failed.
    """
    request = controller_request(controller, q, r, plant=plant)
    folder = generated_dir(generated)
    manifest = _manifest(folder)
    for spec in manifest.get("specs", []):
        if _spec_matches(spec, request):
            return _read_controller(folder, spec["name"], synthesized=False)
    if not synthesize:
        raise ArtifactError(f"no controller matching {request} in {folder}")
    return _synthesize(request)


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
    try:
        library = build_library(sources, tag, cache_dir() / "clib", CLIB_FLAGS)
    except BuildError as exc:
        raise ArtifactError(str(exc)) from None
    return ctypes.CDLL(str(library))
