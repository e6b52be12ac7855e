"""Worker processes that end with the process that started them.

:func:`exit_with_parent` is what every spawned worker of ff3d's (a reach study's pool, a
server's planning pool, its compile, a stations job) runs first: a parent killed with
SIGKILL, or ended while a worker still starts up, must not leave that worker running,
orphaned, with nobody to read its results.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time

#: How often a child process looks whether its parent still lives, s.
PARENT_WATCH_S = 0.5
#: The variable a parent sets for a child it starts as a command (not by multiprocessing):
#: its own pid, the parent the child watches.
PARENT_ENV = "FF3D_PARENT_PID"


def parent_pid() -> int:
    """The pid of the process that started this one: multiprocessing's record of it, or
    :data:`PARENT_ENV`, else the parent now. (The parent now is not enough: a worker that
    starts up after its parent died has been handed to init already.)"""
    parent = multiprocessing.parent_process()
    if parent is not None and parent.pid is not None:
        return int(parent.pid)
    given = os.environ.get(PARENT_ENV, "")
    return int(given) if given.isdigit() else os.getppid()


def exit_with_parent(interval_s: float = PARENT_WATCH_S) -> None:
    """End this process within ``interval_s`` of its parent's death (at once if it died
    already): a daemon thread watches the parent's pid. (Linux's parent-death signal
    fires when the parent's *thread* that started the child ends, which a server's worker
    threads do.)"""
    parent = parent_pid()
    # this process's own children watch it, not the pid it was given
    os.environ.pop(PARENT_ENV, None)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval_s)
        os._exit(1)

    threading.Thread(target=watch, name="ff3d-parent-watch", daemon=True).start()


__all__ = ["PARENT_ENV", "PARENT_WATCH_S", "exit_with_parent", "parent_pid"]
