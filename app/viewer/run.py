"""Serving the app: :func:`start_app` (non-blocking, for the combined server, the tests
and the measurements) and :func:`run_app` (``ff3d app``, until Ctrl-C)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import viser

from app.defaults import DEFAULT_APP_PORT, DEFAULT_HOST, DEFAULT_SCENE
from app.viewer.app import ViewerApp
from app.viewer.session import Session
from app.viewer.warmup import Warmup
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
    """A running app: its viser server, its session, and how to stop it."""

    server: viser.ViserServer
    session: Session
    app: ViewerApp

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        self.app.close()
        self.server.stop()


def start_app(
    scene: str | None = None,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_APP_PORT,
    *,
    verbose: bool = False,
    plan: bool = True,
) -> AppHandle:
    """Serve the app (non-blocking) with ``scene`` (a name in ``scenes/`` or a file;
    default :data:`~app.defaults.DEFAULT_SCENE`) loaded; ``port=0`` picks a free port.

    The planner's kernels are made ready beside it from the start (compile-ahead,
    :mod:`app.viewer.warmup`); its first plan waits for them. ``plan=False`` leaves the
    planners stopped until ``handle.session.start()`` (a page then shows "Planning…").
    """
    loaded = resolve_scene(scene)
    warmup = Warmup()
    warmup.start()  # before the server: compiling starts while viser starts up
    server = viser.ViserServer(host=host, port=port, verbose=verbose)
    try:
        session = Session(loaded, start=False, before_first_plan=warmup.wait)
        app = ViewerApp(server, session, warmup, start=plan)
    except BaseException:
        warmup.close()
        server.stop()
        raise
    return AppHandle(server=server, session=session, app=app)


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
