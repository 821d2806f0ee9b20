"""Files and folders written atomically, and the rule that an output folder is the tool's or
nobody's. Standard library only (``sim.atomic`` builds on it).

A file is written beside its destination and renamed over it (``os.replace`` is atomic on
POSIX), with the mode a plain ``open`` would give; nothing half-written is left.

A folder is built as a whole in a sibling temporary folder and swapped in
(:func:`replace_folder`). Every folder written so carries :data:`MARKER`, a small JSON file
naming the tool, the command and the files it wrote. An existing folder is replaced only when
its marker says hjb-synth wrote it and it holds nothing else; any other non-empty folder (a
user's notes, a git clone) is refused with one line (:class:`FolderError`) and left untouched.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "MARKER",
    "TOOL",
    "FolderError",
    "check_file",
    "contact_dynamics_name",
    "check_folder",
    "marker_bytes",
    "replace_folder",
    "umask",
    "write_bytes",
    "write_text",
]


def contact_dynamics_name(name: str) -> str:
    """File stem and C name of the dynamics ``name`` with its contact forces and failure margin
    (:func:`synth.emit.c.contact_dynamics_c`): ``NAME_contacts``. Written here, where the
    simulator reads it too without importing sympy."""
    return f"{name}_contacts"


#: The marker file of every folder the tool writes.
MARKER = ".hjb-synth-output.json"
#: What a marker's ``tool`` says.
TOOL = "hjb-synth"


class FolderError(ValueError):
    """An output path the tool may not (re)place: a file, or a folder it did not write."""


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    return write_bytes(path, text.encode("utf-8"))


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes 0600: give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def umask() -> int:
    """The process's file-mode creation mask (read without changing it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def marker_bytes(command: str, files: Iterable[str]) -> bytes:
    """The marker of a folder written by ``command`` (``"sim run"``) holding ``files``
    (names relative to the folder; the marker itself is added). No time, no path: the same
    output gives the same bytes."""
    names = sorted({*files, MARKER})
    doc = {"tool": TOOL, "command": command, "files": names}
    return (json.dumps(doc, indent=2, sort_keys=True) + "\n").encode()


def _marker(folder: Path) -> dict | None:
    """The folder's marker if it is one of ours, else None."""
    try:
        doc = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("tool") != TOOL:
        return None
    files = doc.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return doc


def check_folder(out, *, extra: Iterable[str] = ()) -> Path:
    """The absolute path of ``out`` if the tool may write it, else :class:`FolderError`.

    ``out`` may be absent, an empty folder, or a folder whose :data:`MARKER` says hjb-synth
    wrote it and which holds only the files the marker lists (and ``extra``). Call it before
    computing anything, so a refused folder costs nothing.
    """
    path = Path(os.path.abspath(out))  # "." has a name, "a/.." none left
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        raise FolderError(f"{out} exists and is not a folder")
    if not path.is_dir():
        return path
    try:
        entries = sorted(p.name for p in path.iterdir())
    except OSError as exc:
        raise FolderError(f"{out}: cannot list it ({exc.strerror})") from None
    if not entries:
        return path
    marker = _marker(path)
    if marker is None:
        raise FolderError(
            f"{out} is not empty and hjb-synth did not write it (no {MARKER}): not touching it"
        )
    listed = {name.split("/")[0] for name in marker["files"]}  # a subfolder by its top name
    foreign = sorted(set(entries) - listed - {*extra, MARKER})
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise FolderError(f"{out} holds files hjb-synth did not write ({shown}): not touching it")
    return path


def check_file(out) -> Path:
    """``out`` as a path if a file may be written there, else :class:`FolderError`: it is a
    folder, or its parent is a file. Call it before computing anything."""
    path = Path(out)
    if path.is_dir():
        raise FolderError(f"{out} is a folder, not a file")
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise FolderError(f"{out}: {parent} is not a folder")
            break
    return path


@contextmanager
def replace_folder(out, command: str) -> Iterator[Path]:
    """``with replace_folder(out, "sim run") as tmp:`` fill ``tmp``; on success it becomes
    ``out``, with a :data:`MARKER` of ``command`` listing its files.

    ``out`` must pass :func:`check_folder` (checked again before the swap). On an exception
    nothing changes: ``tmp`` is removed and an existing ``out`` is kept. The swap is one atomic
    exchange where Linux has ``renameat2``, else two renames (``out`` briefly absent, never
    partial); an existing folder keeps its mode. The working folder (``--out .``) or one
    holding it is not swapped, which would leave the shell in a deleted folder: its files are
    replaced one by one instead (each atomically; the marker lists old and new meanwhile).
    """
    out = check_folder(out)
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.new-", dir=parent))
    try:
        yield tmp
        if not (tmp / MARKER).exists():
            names = [p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if not p.is_dir()]
            (tmp / MARKER).write_bytes(marker_bytes(command, names))
        out = check_folder(out)  # nothing else took the place meanwhile
        if out.is_dir() and _holds_working_folder(out):
            _replace_entries(tmp, out)
            return
        os.chmod(tmp, out.stat().st_mode & 0o7777 if out.is_dir() else 0o777 & ~umask())
        if not out.is_dir():
            os.replace(tmp, out)
        elif _exchange(tmp, out):
            shutil.rmtree(tmp)  # now the old folder
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.replace(out, old / out.name)
            try:
                os.replace(tmp, out)
            except BaseException:
                os.replace(old / out.name, out)
                old.rmdir()
                raise
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _holds_working_folder(folder: Path) -> bool:
    try:
        cwd = os.getcwd()
    except OSError:
        return False
    return os.path.commonpath([cwd, folder]) == str(folder)


def _replace_entries(new: Path, out: Path) -> None:
    """Make the checked folder ``out`` hold exactly the entries of ``new``, entry by entry."""
    old_doc = _marker(out)
    old = {p.name for p in out.iterdir()} - {MARKER}
    fresh = {p.name for p in new.iterdir()} - {MARKER}
    files = {*(old_doc["files"] if old_doc else ()), *(_marker(new) or {"files": ()})["files"]}
    write_bytes(out / MARKER, marker_bytes("(being replaced)", files))  # ours throughout
    for name in sorted(fresh):
        target = out / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(new / name, target)
    for name in sorted(old - fresh):
        target = out / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)
    os.replace(new / MARKER, out / MARKER)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically with Linux ``renameat2(RENAME_EXCHANGE)``; False if absent."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0
