"""One writer per results folder: a lock file holding its owner's pid and host.

    with folder_lock(folder):      # LockedError (one line) if another process holds it
        ...append to folder...

The lock is an exclusive ``flock`` on ``folder/sweep.lock``, which the kernel drops when its
owner dies however it dies (SIGKILL included): a lock file left by a dead process is stale and
taken over. Where ``flock`` is missing (no ``fcntl``, a file system without locks), the pid and
host in the file decide: a dead pid on this host is stale; a live one, or another host's, holds
the folder. The file is removed when its owner is done.
"""

from __future__ import annotations

import errno
import json
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LOCK", "LockedError", "folder_lock"]

#: The lock file of a results folder.
LOCK = "sweep.lock"


class LockedError(ValueError):
    """Another process writes the folder (one line, naming it by pid and host)."""


def _owner(fd: int) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        doc = json.loads(os.read(fd, 4096) or b"{}")
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _describe(owner: dict) -> str:
    return f"pid {owner.get('pid', '?')} on {owner.get('host', '?')}"


def _alive(pid) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _flock(fd: int) -> bool | None:
    """Lock ``fd`` exclusively without waiting: True, False (held elsewhere), None (no flock)."""
    try:
        import fcntl
    except ImportError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as exc:
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
            return None
        raise
    return True


def _acquire(path: Path) -> int:
    host = socket.gethostname()
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            locked = _flock(fd)
            owner = _owner(fd)
            if locked is False or (
                locked is None
                and owner
                and owner.get("pid") != os.getpid()
                and (owner.get("host") != host or _alive(owner.get("pid")))
            ):
                raise LockedError(
                    f"{path.parent} is being written by another sweep ({_describe(owner)}; "
                    f"lock file {path.name}): wait for it, or remove {path} if it is gone"
                )
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(path))
            except FileNotFoundError:
                same = False
            if same:  # not a file its last owner removed while we opened it
                os.ftruncate(fd, 0)
                os.lseek(fd, 0, os.SEEK_SET)
                os.write(fd, json.dumps({"pid": os.getpid(), "host": host}).encode() + b"\n")
                os.fsync(fd)
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


@contextmanager
def folder_lock(folder, name: str = LOCK) -> Iterator[Path]:
    """Hold ``folder/name`` (the folder must exist) for the body; :class:`LockedError` if
    another live process holds it."""
    path = Path(folder) / name
    fd = _acquire(path)
    try:
        yield path
    finally:
        try:
            path.unlink(missing_ok=True)
        finally:
            os.close(fd)
