"""The API app: :func:`create_api` puts the parts together, :func:`run_api` serves it.

The app is FastAPI's "bigger application": the endpoints are in :mod:`app.api.routers`,
what they need in :mod:`app.api.deps`, the errors in :mod:`app.api.errors`. Its lifespan
starts the worker pool (warm: startup blocks until every worker has planned once) and
the job store; on shutdown it cancels the jobs and stops the workers.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from app.api.body_limit import BodySizeLimit
from app.api.errors import install_handlers
from app.api.jobs import JobStore
from app.api.pool import PlanPool
from app.api.routers import data, jobs, plan
from app.api.settings import ENV_VARS, ApiSettings
from app.defaults import DEFAULT_API_PORT, DEFAULT_HOST
from app.signals import stopped_by_signals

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
asked for before the job finished, 429 too many jobs, 500 a bug. A plan stopped by an IK
failure, or one that collides, is a 200 result: `summary.completed` false with
`summary.ik_failures`, or `summary.collisions`.

**Limits** (this server's values; set each by its environment variable):

| setting | environment variable | value |
|---|---|---|
{rows}
"""


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings: ApiSettings = app.state.settings
    pool = PlanPool(settings.workers, settings.plan_limits())
    app.state.pool = pool
    app.state.jobs = JobStore(pool, settings.max_jobs)
    await asyncio.to_thread(pool.start)
    log.info("ff3d API: %d planning workers ready", pool.workers)
    try:
        yield
    finally:
        app.state.jobs.cancel_all()
        await asyncio.to_thread(pool.shutdown)


def create_api(settings: ApiSettings | None = None) -> FastAPI:
    """The REST API app; ``settings`` default to :meth:`ApiSettings.from_env`.

    The worker pool and the job store exist while the app runs (its lifespan), on
    ``app.state.pool`` and ``app.state.jobs``; the settings are on ``app.state.settings``.
    """
    settings = settings if settings is not None else ApiSettings.from_env()
    app = FastAPI(
        title="ff3d REST API",
        version=data.version(),
        description=_description(settings),
        lifespan=_lifespan,
    )
    app.state.settings = settings
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    install_handlers(app)
    for r in (data.router, plan.router, jobs.router):
        app.include_router(r)
    return app


def run_api(
    host: str = DEFAULT_HOST, port: int = DEFAULT_API_PORT, settings: ApiSettings | None = None
) -> None:
    """Serve the API with uvicorn until SIGINT or SIGTERM (``ff3d api``); blocking.

    Args:
        host: the interface to bind (loopback by default).
        port: the port; OpenAPI at ``/docs``.
        settings: limits and workers (default: from the environment, ``FF3D_API_*``).
    """
    import uvicorn

    server = uvicorn.Server(
        uvicorn.Config(create_api(settings), host=host, port=port, log_level="info")
    )
    with stopped_by_signals():
        server.run()
