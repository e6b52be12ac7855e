"""The API app: :func:`create_api` puts the parts together, :func:`run_api` serves it.

The app is FastAPI's "bigger application": the endpoints are in :mod:`app.api.routers`,
what they need in :mod:`app.api.deps`, the errors in :mod:`app.service.errors`. Its lifespan
starts the worker pool (warm: startup blocks until every worker has planned once) and
the job store; on shutdown it cancels the jobs and stops the workers.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from app.api.body_limit import BodySizeLimit
from app.api.errors import install_handlers
from app.api.routers import data, export, jobs, plan, scans, stations, sweeps
from app.service.auth import UNAUTHORIZED, TokenAuth, check_bind
from app.service.defaults import DEFAULT_API_PORT, DEFAULT_HOST
from app.service.errors import error_body
from app.service.job_db import JobDB
from app.service.jobs import BatchGate, JobStore
from app.service.kernels import Kernels
from app.service.pool import PlanPool
from app.service.scans import ScanStore
from app.service.settings import ENV_VARS, ApiSettings
from app.service.signals import stopped_by_signals
from app.service.state import SCANS_FOLDER, lock_server_folder, scans_folder

#: The jobs database's file in the API's state folder.
JOBS_DB = "jobs.sqlite3"
#: Origins allowed to call the API from a browser page (comma-separated); unset: none.
CORS_ENV = "FF3D_API_CORS_ORIGINS"


def cors_from_env() -> list[str]:
    """The origins of ``FF3D_API_CORS_ORIGINS`` (empty: CORS off, the default)."""
    return [o.strip() for o in os.environ.get(CORS_ENV, "").split(",") if o.strip()]


log = logging.getLogger("ff3d.api")


def _description(settings: ApiSettings) -> str:
    rows = "\n".join(
        f"| `{name}` | `{ENV_VARS[name]}` | {value} |" for name, value in settings.as_dict().items()
    )
    return f"""Plan spray-painting paths with the 3D force field method (3D-F²) from your own
tools: one plan, a batch (parameter sweeps, run on every core), or a background job.

SI units throughout (m, rad, s). The plan JSON is the same as `ff3d plan --out` writes
(`ff3d-plan/1`, docs/plan-format.md). Scenes are named in `scenes/` (`GET /scenes`) or
sent inline (`GET /scenes/{{name}}` gives a document to edit); an inline scene may use
mesh files only inside `scenes/`, or carry meshes inline as base64 (STL, GLB, PLY, OBJ).
Parameter overrides use the scene files' names (`planner.speed_mps`, `stream.length_m`,
`fields.<link>.kf`; see the `Parameters` schema).

**Errors** all have the shape `{{"detail": [{{"loc": [...], "msg": "...", "type": "..."}}]}}`:
422 invalid input (the `loc` names the field, e.g. `["body", "parameters", "planner",
"dt_s"]`) or an exceeded limit (`type: limit_exceeded`), 404 an unknown scene or job,
400 a name that leaves the data folder, 413 a body over the size limit, 409 a job result
asked for before the job finished, 429 the server is busy (a full planning queue, too
many batches or jobs: answered at once, with `Retry-After` in seconds), 401 a missing or
wrong token (a server started with one: `Authorization: Bearer <token>` on every route
but `/health`), 500 a bug. A plan stopped by an IK failure, or one that collides, is a
200 result: `summary.completed` false with `summary.ik_failures`, or
`summary.collisions`.

**Jobs** are kept in the server's state folder (SQLite): a restart keeps every finished
result; a job the server stopped in the middle of is `interrupted` (its finished items
keep their results). Finished jobs expire by the `job_ttl_s`, `keep_jobs` and
`keep_bytes` limits below.

**Limits** (this server's values; set each by its environment variable):

| setting | environment variable | value |
|---|---|---|
{rows}
"""


#: What a job that was running when the server stopped says (``interrupted``).
STOPPED_MESSAGE = (
    "the server was stopped while this job ran: the items that had finished keep their "
    "results; the others did not run: send them again"
)


def _job_store(pool: PlanPool, settings: ApiSettings, state_dir: Path | None) -> JobStore:
    db = JobDB(None if state_dir is None else state_dir / JOBS_DB)
    store = JobStore(
        pool,
        db,
        max_jobs=settings.max_jobs,
        ttl_s=settings.job_ttl_s,
        keep_jobs=settings.keep_jobs,
        keep_bytes=settings.keep_bytes,
    )
    store.recover()
    return store


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings: ApiSettings = app.state.settings
    shared: PlanPool | None = app.state.shared_pool
    pool = shared or PlanPool(
        settings.workers, settings.plan_limits(), settings.queue_per_worker,
        kernels=app.state.kernels,
    )  # fmt: skip
    app.state.pool = pool
    app.state.batches = BatchGate(pool, settings.max_batches)
    app.state.jobs = store = await asyncio.to_thread(
        _job_store, pool, settings, app.state.state_dir
    )
    await asyncio.to_thread(pool.start)
    log.info("ff3d API: %d planning workers ready", pool.workers)
    try:
        yield
    finally:
        store.cancel_all(STOPPED_MESSAGE)
        if shared is None:
            await asyncio.to_thread(pool.shutdown)
        await asyncio.to_thread(store.wait_all, 30.0)
        store.db.close()


def _add_middleware(
    app: FastAPI, settings: ApiSettings, token: str | None, cors_origins: Sequence[str] | None
) -> None:
    """The body size limit, the token and CORS (:func:`create_api`'s arguments). The last
    added is the outermost: CORS (its preflights carry no token), then the token, then
    the body size."""
    app.add_middleware(
        BodySizeLimit,
        max_bytes=settings.max_body_bytes,
        streamed={"/scans": (settings.max_scan_bytes, "FF3D_API_MAX_SCAN_BYTES")},
    )
    if token is not None:
        refusal = error_body(["header", "authorization"], UNAUTHORIZED, "unauthorized")
        app.add_middleware(
            TokenAuth, token=token, open_paths=("/health",), refusal=json.dumps(refusal).encode()
        )
    origins = cors_origins if cors_origins is not None else cors_from_env()
    if origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(origins),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type"],
        )


def _set_state(
    app: FastAPI,
    settings: ApiSettings,
    state_dir: Path | None,
    scans_dir: Path | None,
    kernels: Kernels | None,
    pool: PlanPool | None,
) -> None:
    """:func:`create_api`'s ``app.state``: the settings, the folders, the kernels, the
    shared pool and the scan store (checked against each other)."""
    app.state.settings = settings
    app.state.state_dir = state_dir
    app.state.kernels = kernels
    if pool is not None and (pool.limits != settings.plan_limits() or pool.workers != settings.workers):  # fmt: skip
        raise ValueError("the pool's limits and workers must be the settings'")
    app.state.shared_pool = pool
    if scans_dir is None and state_dir is not None:
        scans_dir = state_dir.parent / SCANS_FOLDER
    if pool is not None and scans_dir is not None:  # its workers would not see the store
        raise ValueError("a shared pool's workers started before this app's scan store")
    # registered now, before the pool starts: its workers find the uploaded scans
    app.state.scans = None if scans_dir is None else ScanStore(scans_dir, settings.scan_limits())
    app.state.scan_uploads = scans.UploadGate(settings.max_scan_uploads)


def create_api(
    settings: ApiSettings | None = None,
    *,
    state_dir: Path | None = None,
    scans_dir: Path | None = None,
    token: str | None = None,
    cors_origins: Sequence[str] | None = None,
    kernels: Kernels | None = None,
    pool: PlanPool | None = None,
) -> FastAPI:
    """The REST API app; ``settings`` default to :meth:`ApiSettings.from_env`.

    The worker pool and the job store exist while the app runs (its lifespan), on
    ``app.state.pool`` and ``app.state.jobs``; the settings are on ``app.state.settings``.

    Args:
        settings: limits and workers.
        state_dir: the folder of the jobs database (``jobs.sqlite3``; the servers give
            their folder in the state folder, :func:`app.service.state.lock_server_folder`).
            None: the jobs live in memory only, gone with the process.
        scans_dir: where uploaded scans are kept (``POST /scans``); default the state
            folder's ``scans/`` beside ``state_dir``; neither: scans cannot be uploaded.
        token: every route but ``/health`` then requires ``Authorization: Bearer
            <token>`` (:mod:`app.service.auth`); None: no authentication (loopback only).
        cors_origins: origins allowed to call the API from a browser page; default
            ``FF3D_API_CORS_ORIGINS`` (comma-separated), empty: CORS off.
        kernels: the planner's kernels the pool waits for (default: this process's,
            :class:`~app.service.kernels.Kernels`; tests give one with a stand-in compile).
        pool: a pool to plan on that outlives the app (started if it is not; never
            stopped by the app): several apps in one process share its warm workers
            (the tests do). Its limits must be the settings' limits, and the app keeps no
            scans (the workers find a scan store that was registered before they started).

    Raises:
        ValueError: a ``pool`` whose limits or workers are not the settings', or a
            ``pool`` with a scan store.
    """
    settings = settings if settings is not None else ApiSettings.from_env()
    app = FastAPI(
        title="ff3d REST API",
        version=data.version(),
        description=_description(settings),
        lifespan=_lifespan,
    )
    _set_state(app, settings, state_dir, scans_dir, kernels, pool)
    _add_middleware(app, settings, token, cors_origins)
    install_handlers(app)
    routers = (data, plan, export, jobs, sweeps, scans, stations)
    for r in (m.router for m in routers):
        app.include_router(r)
    return app


def run_api(
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_API_PORT,
    settings: ApiSettings | None = None,
    *,
    state: str | os.PathLike[str] | None = None,
    token: str | None = None,
) -> None:
    """Serve the API with uvicorn until SIGINT or SIGTERM (``ff3d api``); blocking.

    Args:
        host: the interface to bind (loopback by default; any other needs ``token``).
        port: the port; OpenAPI at ``/docs``.
        settings: limits and workers (default: from the environment, ``FF3D_API_*``).
        state: the state folder (default :func:`app.service.state.default_state_dir`); the jobs
            are in its ``api-<port>/jobs.sqlite3``.
        token: required on every route but ``/health`` (:mod:`app.service.auth`).

    Raises:
        AuthError: a non-loopback ``host`` without a token.
        StateError: the state folder cannot be used (or another server holds it).
    """
    import uvicorn

    check_bind(host, token, "ff3d api")
    folder = lock_server_folder(state, "api", port)
    try:
        print(f"ff3d API: jobs kept in {folder.path / JOBS_DB}", flush=True)
        app = create_api(
            settings, state_dir=folder.path, scans_dir=scans_folder(folder), token=token
        )
        server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="info"))
        with stopped_by_signals():
            server.run()
    finally:
        folder.release()
