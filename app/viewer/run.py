"""Serving the app: :func:`start_app` (non-blocking, for the combined server, the tests
and the measurements) and :func:`run_app` (``ff3d app``, until Ctrl-C)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import viser

from app.service.defaults import DEFAULT_APP_PORT, DEFAULT_HOST, DEFAULT_SCENE
from app.service.kernels import Kernels
from app.service.scans import ScanLimits, ScanStore
from app.viewer.app import ViewerApp
from app.viewer.session import Session
from app.viewer.session_store import SessionSaver, SessionStore, restore_session
from ff3d.data import scene_file
from ff3d.errors import SceneError
from ff3d.scene import Scene, load_scene


def resolve_scene(scene: str | Path | None) -> Scene:
    """A scene name in ``scenes/`` or a scene file path (the operator's command line)."""
    if scene is None:
        return load_scene(scene_file(DEFAULT_SCENE))
    p = Path(scene)
    if p.is_file():
        return load_scene(p)
    if any(sep in str(scene) for sep in ("/", "\\")):
        raise SceneError("", "no such scene file", str(scene))
    return load_scene(scene_file(str(scene)))


@dataclass
class AppHandle:
    """A running app: its viser server, its session (and what saves it), how to stop it."""

    server: viser.ViserServer
    session: Session
    app: ViewerApp
    saver: SessionSaver | None = None

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.app.close()
        if self.saver is not None:
            self.saver.close()  # what the last edits left is saved
        self.server.stop()


def _session_origin(scene: str | None) -> str | None:
    """What a session began with, as saved: a scene file's absolute path or a name."""
    if scene is None:
        return None
    p = Path(scene)
    return str(p.resolve()) if p.is_file() else str(scene)


def _restored(scene: str | None, session_dir: Path | None, new: bool) -> tuple[Scene, Any]:
    """The scene to open and the saved session it comes from (None: a new session)."""
    if session_dir is None:
        return resolve_scene(scene), None
    store = SessionStore(session_dir, origin=_session_origin(scene) or DEFAULT_SCENE)
    saved = restore_session(store, new, _session_origin(scene))
    return (saved.scene if saved is not None else resolve_scene(scene)), (store, saved)


def start_app(
    scene: str | None = None,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_APP_PORT,
    *,
    verbose: bool = False,
    plan: bool = True,
    session_dir: Path | None = None,
    new: bool = False,
    scans_dir: Path | None = None,
    scan_limits: ScanLimits | None = None,
) -> AppHandle:
    """Serve the app (non-blocking) with ``scene`` (a name in ``scenes/`` or a file;
    default :data:`~app.service.defaults.DEFAULT_SCENE`) loaded; ``port=0`` picks a free port.

    The planner's kernels are loaded in this process at its first plan when they were
    compiled ahead (``ff3d compile``, a step of the install); else they compile in a
    child beside the app (:class:`~app.service.kernels.Kernels`; the work line says so)
    and the first plan waits for it. ``plan=False`` leaves the planners stopped until
    ``handle.session.start()`` (a page then shows "Planning…").

    With ``session_dir`` the editing session (scene and undo history) is saved there as
    it changes (:mod:`app.viewer.session_store`) and read back at the next start: the
    session saved there opens (its scene and undo steps) if it began with the same
    ``scene`` (any, for ``scene=None``), unless ``new``; otherwise it is set aside and
    ``scene`` opens. With ``scans_dir`` scans can be uploaded: they are kept there
    (:class:`~app.service.scans.ScanStore`, the state folder's ``scans/``), each at most
    ``scan_limits`` (default: :class:`~app.service.scans.ScanLimits`'s, the API's too).
    """
    # the store before a saved session is read: its scenes may name uploaded scans
    scans = None if scans_dir is None else ScanStore(scans_dir, scan_limits)
    loaded, restore = _restored(scene, session_dir, new)
    kernels = Kernels()
    kernels.start()  # before the server: a compile starts while viser starts up
    server = viser.ViserServer(host=host, port=port, verbose=verbose)
    saver = None
    try:
        session = Session(loaded, start=False, before_first_plan=kernels.wait)
        if restore is not None:
            store, saved = restore
            if saved is not None:
                session.restore_history(saved.undo, saved.redo)
            saver = SessionSaver(session, store)
        app = ViewerApp(server, session, kernels, start=plan, scans=scans)
        if session_dir is not None:
            server.gui.add_markdown(
                f"<sub>This session is saved as it changes in `{session_dir}`; "
                "`ff3d app --new` starts a new one.</sub>"
            )
    except BaseException:
        if saver is not None:
            saver.close()
        kernels.close()
        server.stop()
        raise
    return AppHandle(server=server, session=session, app=app, saver=saver)


def run_app(
    scene: str | None = None, host: str = DEFAULT_HOST, port: int = DEFAULT_APP_PORT
) -> int:
    """Serve the app until Ctrl-C; prints the URL."""
    handle = start_app(scene, host=host, port=port)
    print(
        f"ff3d app: {handle.url}  (scene {handle.session.scene.name!r}; Ctrl-C stops)", flush=True
    )
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("ff3d app: stopped", flush=True)
    finally:
        handle.stop()
    return 0
