"""The servers as the command line starts them: ``ff3d app`` (:func:`run_app_server`)
and ``ff3d serve``, the browser app and the REST API in one process (:func:`run_serve`).

Both go through the same rules: the bind rule and the token (:mod:`app.service.auth`: a
non-loopback address needs a token; with a token, the app sits behind the
authenticating proxy of :mod:`app.serve.proxy` and the API requires the bearer header), and
the state folder (:mod:`app.service.state`, locked per server and printed at start).

In ``ff3d serve`` the viser app runs in its own threads; uvicorn serves the API on the
main thread, so Ctrl-C (SIGINT) or SIGTERM shuts uvicorn down gracefully (workers
stopped, jobs interrupted) and the app is stopped after it. Planning for the API runs in
worker processes, so neither server waits on the other.
"""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from app.api import ApiSettings, create_api
from app.serve.proxy import AuthProxy
from app.service.auth import check_bind
from app.service.defaults import DEFAULT_API_PORT, DEFAULT_APP_PORT, DEFAULT_HOST
from app.service.signals import stopped_by_signals
from app.service.state import ServerFolder, lock_server_folder, scans_folder
from app.viewer import AppHandle, start_app

StatePath = str | os.PathLike[str] | None
#: The editing session's folder in the app's folder of the state folder.
SESSION_FOLDER = "session"


def browsable_host(host: str) -> str:
    """The name to put in a link: this machine's name for "every address" (``0.0.0.0``,
    ``::``, empty), else ``host`` as given."""
    return socket.gethostname() if host.strip() in ("", "0.0.0.0", "::", "[::]") else host


@dataclass
class GuardedApp:
    """The browser app as a server runs it: the app, the proxy in front of it when it
    has a token, and its locked folder in the state folder.

    Attributes:
        handle: the running app (viser, session).
        proxy: the authenticating proxy on the public address, or None (no token: viser
            itself listens there).
        folder: the app's folder in the state folder.
    """

    handle: AppHandle
    proxy: AuthProxy | None
    folder: ServerFolder
    host: str
    token: str | None

    @property
    def port(self) -> int:
        return self.proxy.port if self.proxy is not None else self.handle.server.get_port()

    @property
    def url(self) -> str:
        """What to open in a browser (with the token link, when there is one); on every
        address (``0.0.0.0``), by this machine's name, which other machines can open."""
        base = f"http://{browsable_host(self.host)}:{self.port}/"
        return base if self.token is None else f"{base}?token={self.token}"

    def stop(self) -> None:
        if self.proxy is not None:
            self.proxy.stop()
        self.handle.stop()
        self.folder.release()


def start_guarded_app(
    scene: str | None = None,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_APP_PORT,
    *,
    token: str | None = None,
    state: StatePath = None,
    new: bool = False,
) -> GuardedApp:
    """Start the app (non-blocking) the way ``ff3d app`` serves it: its editing session
    saved in ``<state>/app-<port>/session`` and read back from there at the next start
    (:func:`app.viewer.run.start_app`), unless ``new``.

    Raises:
        AuthError: a non-loopback ``host`` without a token.
        StateError: the state folder cannot be used, or another app holds its folder.
        OSError: the proxy cannot listen on ``host:port``.
    """
    check_bind(host, token, "ff3d app")
    folder = lock_server_folder(state, "app", port)
    handle: AppHandle | None = None
    proxy: AuthProxy | None = None
    try:
        session_dir, scans = folder.path / SESSION_FOLDER, scans_folder(folder)
        if token is None:
            handle = start_app(
                scene, host=host, port=port, session_dir=session_dir, new=new, scans_dir=scans
            )
        else:
            handle = start_app(
                scene, DEFAULT_HOST, 0, session_dir=session_dir, new=new, scans_dir=scans
            )
            proxy = AuthProxy(host, port, handle.server.get_port(), token).start()
    except BaseException:
        if handle is not None:
            handle.stop()
        folder.release()
        raise
    return GuardedApp(handle=handle, proxy=proxy, folder=folder, host=host, token=token)


def _announce(app: GuardedApp) -> None:
    print(
        f"ff3d app: {app.url}  (scene {app.handle.session.scene.name!r}; session saved in "
        f"{app.folder.path / SESSION_FOLDER}; Ctrl-C stops)",
        flush=True,
    )


def run_app_server(
    scene: str | None = None,
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_APP_PORT,
    *,
    token: str | None = None,
    state: StatePath = None,
    new: bool = False,
) -> int:
    """``ff3d app``: serve the app until SIGINT or SIGTERM; prints the URL to open."""
    app = start_guarded_app(scene, host, port, token=token, state=state, new=new)
    try:
        _announce(app)
        with stopped_by_signals():
            while True:
                time.sleep(3600)
    finally:
        app.stop()
        print("ff3d app: stopped", flush=True)
    return 0


def run_serve(
    host: str = DEFAULT_HOST,
    api_port: int = DEFAULT_API_PORT,
    app_port: int = DEFAULT_APP_PORT,
    scene: str | None = None,
    settings: ApiSettings | None = None,
    *,
    token: str | None = None,
    state: StatePath = None,
    new: bool = False,
) -> None:
    """Serve the browser app on ``app_port`` and the API on ``api_port`` until SIGINT or
    SIGTERM; both bind to ``host`` (loopback by default; any other needs ``token``).
    Blocking.

    Args:
        host: the interface both servers bind to.
        api_port: the REST API (OpenAPI at ``/docs``).
        app_port: the browser app (without a token viser moves to the next free port if
            it is taken; the URL printed is the one it got).
        scene: the scene the app opens (a name in ``scenes/`` or a file).
        settings: the API's limits (default: from the environment, ``FF3D_API_*``).
        token: required by both (:mod:`app.service.auth`).
        state: the state folder (default :func:`app.service.state.default_state_dir`).
        new: start the app with a new session (the saved one is set aside).
    """
    import uvicorn

    check_bind(host, token, "ff3d serve")
    api_folder = lock_server_folder(state, "api", api_port)
    try:
        api = create_api(settings, state_dir=api_folder.path, token=token)
        app = start_guarded_app(scene, host, app_port, token=token, state=state, new=new)
    except BaseException:
        api_folder.release()
        raise
    try:
        _announce(app)
        print(
            f"ff3d API: http://{browsable_host(host)}:{api_port} (OpenAPI: /docs; jobs kept in "
            f"{Path(api_folder.path)})",
            flush=True,
        )
        server = uvicorn.Server(uvicorn.Config(api, host=host, port=api_port, log_level="info"))
        with stopped_by_signals():
            server.run()
    finally:
        app.stop()
        api_folder.release()
        print("ff3d serve: stopped", flush=True)
