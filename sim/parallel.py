"""Local worker processes of the batch commands end with them (:mod:`sim.study` runs them).

Every worker ends with the process that started it (:func:`exit_with_parent`): a batch
command killed with SIGKILL leaves no worker computing on.
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["PARENT_POLL", "exit_with_parent"]

#: Seconds between a worker's checks that its parent is alive.
PARENT_POLL = 0.2
_WATCHED: list[int] = []  # the parent this process watches, once set


def exit_with_parent(parent: int) -> bool:
    """In a worker started by the process ``parent``: exit as soon as that parent is gone
    (a daemon thread polls ``os.getppid()``; a killed parent cannot stop its workers itself).
    Nothing happens in ``parent`` itself or on a second call; True if the watch started."""
    if os.getpid() == parent or _WATCHED:
        return False
    _WATCHED.append(parent)

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL)
        os._exit(1)  # orphaned: the parent died without stopping us

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
    return True
