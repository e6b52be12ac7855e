"""The state folder: what the servers keep so that a crash or a restart loses nothing.

One folder for every server (``--state DIR`` on ``ff3d app``, ``ff3d api`` and
``ff3d serve``; else ``$FF3D_STATE``; else ``ff3d`` under the user's data directory,
``$XDG_DATA_HOME`` or ``~/.local/share``). Inside it each server has a folder of its own,
named by its kind and port, so that two servers on two ports never share one:

- ``api-<port>/jobs.sqlite3``: the REST API's jobs and their results
  (:mod:`app.service.jobs`);
- ``app-<port>/``: the browser app's editing session (the scene and its undo history);
- ``scans/``: the scans users uploaded (:mod:`app.service.scans`), shared by the servers
  (each file is named by the SHA-256 of its bytes, so two servers never disagree on one).

A server holds an exclusive lock on its folder (``lock``, an ``flock``) while it runs: a
second server started on the same folder refuses to start and names the process that
holds it, instead of both writing one database or one session. The lock goes with the
process, however it ends (SIGKILL too). Folders are created private to the user (0700).
"""

from __future__ import annotations

import fcntl
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ff3d.errors import InputError

#: The environment variable that names the state folder when ``--state`` is not given.
STATE_ENV = "FF3D_STATE"

ServerKind = Literal["api", "app"]


class StateError(InputError):
    """A state folder that cannot be used (not writable, or held by another server)."""

    def __init__(self, message: str):
        super().__init__(message, field="--state")


def default_state_dir(environ: dict[str, str] | None = None) -> Path:
    """``$FF3D_STATE``, else ``$XDG_DATA_HOME/ff3d``, else ``~/.local/share/ff3d``."""
    env = os.environ if environ is None else environ
    if env.get(STATE_ENV, "").strip():
        return Path(env[STATE_ENV].strip()).expanduser()
    data = env.get("XDG_DATA_HOME", "").strip()
    base = Path(data).expanduser() if data else Path.home() / ".local" / "share"
    return base / "ff3d"


def _make_private(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as e:
        raise StateError(f"cannot create the state folder {path}: {e.strerror or e}") from None
    if not path.is_dir():
        raise StateError(f"the state folder {path} is not a folder")
    if not os.access(path, os.W_OK | os.X_OK):
        raise StateError(f"the state folder {path} is not writable")
    return path


@dataclass(frozen=True)
class ServerFolder:
    """One server's folder in the state folder, locked while the server runs.

    Attributes:
        path: the folder (``<state>/<kind>-<port>``).
        kind: ``api`` or ``app``.
    """

    path: Path
    kind: ServerKind
    _fd: int

    def release(self) -> None:
        """Give the lock back (a process that ends gives it back anyway)."""
        try:
            os.close(self._fd)
        except OSError:
            pass


def lock_server_folder(
    state: str | os.PathLike[str] | None, kind: ServerKind, port: int
) -> ServerFolder:
    """The folder of a ``kind`` server on ``port`` in the state folder ``state`` (default
    :func:`default_state_dir`), created if need be and locked for this process.

    Raises:
        StateError: the folder cannot be created or written, or another running server
            holds it (its pid is named).
    """
    root = _make_private(Path(state).expanduser() if state is not None else default_state_dir())
    folder = _make_private(root / f"{kind}-{port}")
    lock = folder / "lock"
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError as e:
        raise StateError(f"cannot open {lock}: {e.strerror or e}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise StateError(
            f"{folder} is in use by another ff3d {kind} server (pid {holder}); stop it, or "
            "give this one another --state folder or another port"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return ServerFolder(path=folder, kind=kind, _fd=fd)


#: The uploaded scans' folder in the state folder.
SCANS_FOLDER = "scans"


def scans_folder(server: ServerFolder) -> Path:
    """The state folder's ``scans/`` beside ``server``'s own folder, created private.

    Raises:
        StateError: it cannot be created or written.
    """
    return _make_private(server.path.parent / SCANS_FOLDER)


__all__ = [
    "SCANS_FOLDER",
    "STATE_ENV",
    "ServerFolder",
    "StateError",
    "default_state_dir",
    "lock_server_folder",
    "scans_folder",
]
