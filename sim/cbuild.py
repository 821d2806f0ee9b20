"""Build C sources into a cached shared library: the one C builder of :mod:`sim`.

Both the generated controller and dynamics C (:func:`sim.artifacts.load_c_library`) and the
closed-loop kernels (:func:`sim.compiled.load_kernel`) are built here. A library is kept in
``CACHE/<hash>/libNAME.so``, the hash covering the sources, the headers beside them, the
compiler and the flags, so a change to any of them builds a new library and an unchanged
request reuses the old one. The library is compiled into a temporary file in that folder and
renamed into place, so a concurrent build never sees a half-written file; its sha256 is written
beside it (``libNAME.so.sha256``), and a cached library is loaded only when it still has that
digest: a truncated or altered one (which ``dlopen`` would map and crash on, a bus error) is
built again.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import stat
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "FP_FLAGS",
    "SETTLE_NS",
    "BuildError",
    "build_library",
    "file_stamp",
    "find_compiler",
    "memo",
    "settled",
]

#: Floating-point flags of every C build of the project (kernels, controller and dynamics
#: libraries, the tests' and benchmarks' programs), so that the same C gives the same bits on
#: any x86-64 or arm64 machine: no contraction of ``a * b + c`` into a fused multiply-add (GCC
#: contracts by default in GNU C mode, clang in every mode, and arm64 and x86-64 CPUs with FMA
#: then round once where others round twice). Never ``-march=native``: code for the build
#: machine's vector units and instruction set would be another program on each CPU.
FP_FLAGS = ("-ffp-contract=off",)


class BuildError(Exception):
    """No C compiler, the compiler cannot be run, or compilation failed (a one-line message)."""


def find_compiler() -> str | None:
    """The C compiler every build uses: ``$CC`` (a command line, e.g. ``"ccache gcc"``), else
    ``cc``, else ``gcc`` on the PATH.

    The PATH search is done once per ``$PATH`` value and its answer kept while that file is
    still executable (one access call instead of a stat per folder of the PATH; a routed run
    asks three times); a compiler not found is looked for again on the next call."""
    given = os.environ.get("CC", "").strip()
    if given:
        return given
    path = os.environ.get("PATH")
    found = _FOUND.get(path)
    if found is not None and os.access(found, os.X_OK):
        return found
    found = shutil.which("cc") or shutil.which("gcc")
    if found:
        _FOUND[path] = found
    return found


#: ``{$PATH: compiler}`` of :func:`find_compiler`'s searches.
_FOUND: dict[str | None, str] = {}


def _key(compiler: str, flags: Sequence[str], sources: Sequence[Path]) -> str:
    """Hex sha256 of the compiler, the flags, and each source with the header beside it."""
    digest = hashlib.sha256()
    parts = [compiler.encode(), *(flag.encode() for flag in flags)]
    for src in sources:
        header = src.with_suffix(".h")
        parts += [src.read_bytes(), header.read_bytes() if header.is_file() else b"(no header)"]
    for part in parts:
        digest.update(part)
        digest.update(b"\0")
    return digest.hexdigest()


#: Libraries already built or found, by what identifies a build without reading the files:
#: $CC and PATH (what :func:`find_compiler` reads), the cache, name and flags, and the path,
#: inode, size and mtime_ns of each source and header. Loaders call it once per load (hashing
#: 60 kB of C each time cost 0.1 ms, a tenth of a 20 s run).
#: build_library's libraries: key -> (source stamps, (library, its file_stamp)) (:func:`memo`)
_BUILT: dict[tuple, tuple] = {}


def file_stamp(path, *, regular: bool = False) -> tuple | None:
    """``(device, inode, size, mtime_ns, ctime_ns)`` of ``path``, None if it cannot be stat'ed
    (missing) or, with ``regular``, is not a regular file. A write changes the size or the
    times, a file renamed into place the inode; the change time also moves when the
    modification time is set back (``cp -p``, ``touch -d``)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    if regular and not stat.S_ISREG(st.st_mode):
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


#: How long after its last change a file's stamp is trusted to show the next change (ns). A
#: file system stamps writes with a coarse clock (a kernel tick; 2 s on FAT), so a file
#: written again within the tick it was read in can keep its stamp: git's "racily clean"
#: entries. A cache keyed by stamps keeps what it read of a file only if the file had
#: :func:`settled` by then, and reads a younger one again on every call.
SETTLE_NS = 2_000_000_000


def settled(stamp: tuple | None, now_ns: int) -> bool:
    """Whether a file of ``stamp`` (:func:`file_stamp`), stat'ed at ``now_ns``
    (:func:`time.time_ns` just before the stat), had last changed more than :data:`SETTLE_NS`
    before: any later write then gives it another stamp."""
    return stamp is not None and max(stamp[3], stamp[4]) < now_ns - SETTLE_NS


def memo(cache: dict, key, paths, compute, *, limit: int = 256):
    """``compute()``, kept in ``cache[key]`` with the stamps of ``paths``
    (:func:`file_stamp`) and returned again while they are unchanged; kept only if every file
    had :func:`settled` when stat'ed (a missing one, stamp None, counts as settled: its
    appearing changes the stamp), so a younger file's result is computed again on every
    call. At most ``limit`` entries (then the cache starts again)."""
    now = time.time_ns()
    stamps = tuple(map(file_stamp, paths))
    known = cache.get(key)
    if known is not None and known[0] == stamps:
        return known[1]
    value = compute()
    if all(s is None or settled(s, now) for s in stamps):
        if len(cache) >= limit:
            cache.clear()
        cache[key] = (stamps, value)
    return value


def _digest_path(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _file_digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _intact(library: Path) -> bool:
    """Is the cached ``library`` the file its build recorded (digest beside it)?"""
    try:
        recorded = _digest_path(library).read_text().strip()
    except OSError:
        return False
    return recorded != "" and _file_digest(library) == recorded


def _compile(cmd: list[str], name: str) -> None:
    """Run the compiler command ``cmd``; a failure is a one-line :class:`BuildError`."""
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(f"cannot run the C compiler {cmd[0]}: {exc}") from None
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or [f"{cmd[0]} exited with {proc.returncode}"]
        raise BuildError(f"compiling {name} failed: {lines[0]}")


def build_library(
    sources: Sequence[str | os.PathLike], name: str, cache: Path, flags: Sequence[str]
) -> Path:
    """Compile ``sources`` into ``cache/<hash>/lib<name>.so`` unless it is there already.

    Parameters
    ----------
    sources : sequence of path-like
        C files; each one's folder is on the include path, and the ``.h`` beside each is part
        of the cache key.
    name : str
        Library stem (``lib<name>.so``), also named in error messages.
    cache : Path
        Folder of the cached libraries (created if missing).
    flags : sequence of str
        Compiler flags, e.g. ``("-std=c99", "-O2", "-shared", "-fPIC")``; part of the key.

    Returns
    -------
    Path
        The shared library (load it with :class:`ctypes.CDLL`).

    Raises
    ------
    BuildError
        No C compiler (:func:`find_compiler`), the compiler cannot be run, or it failed: a
        one-line message (the first line of the compiler's stderr). No temporary file is left.
    """
    paths = [Path(src) for src in sources]
    key = (os.environ.get("CC"), os.environ.get("PATH"), str(cache), name, tuple(flags))
    key += tuple(map(str, paths))
    files = [f for src in paths for f in (src, src.with_suffix(".h"))]

    def built() -> tuple[Path, tuple | None]:
        compiler = find_compiler()
        if not compiler:
            raise BuildError("no C compiler found (set $CC, or install cc or gcc)")
        library = Path(cache) / _key(compiler, flags, paths)[:16] / f"lib{name}.so"
        if not (library.is_file() and _intact(library)):
            _build(compiler, flags, paths, name, library)
        return library, file_stamp(library)

    library, seen = memo(_BUILT, key, files, built)
    if file_stamp(library) != seen:  # the library itself replaced or gone since
        _BUILT.pop(key, None)
        library, seen = memo(_BUILT, key, files, built)
    return library


def _build(compiler: str, flags, paths: list[Path], name: str, library: Path) -> None:
    """Compile into a temporary file, rename it to ``library``, record its digest beside it."""
    folder = library.parent
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".lib{name}.", suffix=".so", dir=folder)
    os.close(fd)
    includes = sorted({f"-I{src.parent}" for src in paths})
    try:
        command = shlex.split(compiler)
        _compile([*command, *flags, *includes, "-o", tmp, *map(str, paths), "-lm"], name)
        digest = _file_digest(Path(tmp))
        os.replace(tmp, library)
    finally:  # the temporary file goes whatever happens (after the rename it is not there)
        Path(tmp).unlink(missing_ok=True)
    from synth.files import write_text

    write_text(_digest_path(library), f"{digest}\n")
