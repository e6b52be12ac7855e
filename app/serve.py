"""``ff3d serve``: the browser app and the REST API in one process.

The viser app runs in its own threads (:func:`app.viewer.start_app`); uvicorn serves the
API on the main thread, so Ctrl-C (SIGINT) or SIGTERM shuts uvicorn down gracefully
(workers stopped, jobs cancelled) and the app is stopped after it. Planning for the API
runs in worker processes, so neither server waits on the other.
"""

from __future__ import annotations

from app.api import ApiSettings, create_api
from app.defaults import DEFAULT_API_PORT, DEFAULT_APP_PORT, DEFAULT_HOST
from app.signals import stopped_by_signals


def run_serve(
    host: str = DEFAULT_HOST,
    api_port: int = DEFAULT_API_PORT,
    app_port: int = DEFAULT_APP_PORT,
    scene: str | None = None,
    settings: ApiSettings | None = None,
) -> None:
    """Serve the browser app on ``app_port`` and the API on ``api_port`` until SIGINT or
    SIGTERM; both bind to ``host`` (loopback by default). Blocking.

    Args:
        host: the interface both servers bind to.
        api_port: the REST API (OpenAPI at ``/docs``).
        app_port: the browser app (viser moves to the next free port if it is taken; the
            URL printed is the one it got).
        scene: the scene the app opens (a name in ``scenes/`` or a file).
        settings: the API's limits (default: from the environment, ``FF3D_API_*``).
    """
    import uvicorn

    from app.viewer import start_app

    api = create_api(settings)
    handle = start_app(scene=scene, host=host, port=app_port)
    try:
        print(f"ff3d app: {handle.url}", flush=True)
        print(f"ff3d API: http://{host}:{api_port} (OpenAPI: /docs)", flush=True)
        server = uvicorn.Server(uvicorn.Config(api, host=host, port=api_port, log_level="info"))
        with stopped_by_signals():
            server.run()
    finally:
        handle.stop()
        print("ff3d serve: stopped", flush=True)
