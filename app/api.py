"""The REST API: plan spray paths and parameter sweeps from scripts (FastAPI).

``create_api()`` builds the app; ``run_api()`` serves it with uvicorn (``ff3d api``);
``app.serve.run_serve`` serves it beside the browser app (``ff3d serve``). OpenAPI at
``/docs``; the endpoints, limits and errors are described in ``docs/api.md``.

Planning runs in worker processes (:mod:`app.jobs`), never on the event loop. Scenes
are named inside ``scenes/`` or sent inline; a request can never make the server read a
file outside the data folders. Every bad input is a 4xx whose ``detail[].loc`` names the
field; a plan that stops at an IK failure or collides is a 200 result that says so.
"""

from __future__ import annotations

import asyncio
import dataclasses
import importlib.metadata
import json
import logging
import math
import os
import time
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Body, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.jobs import (
    BatchRun,
    ItemResult,
    JobStore,
    PlanLimits,
    PlanPool,
    TooManyJobs,
    result_of,
)
from app.jobs import verify_available as _verify_available
from app.schemas import (
    EXAMPLE_BATCH_RESPONSE,
    EXAMPLE_JOB,
    EXAMPLE_PLAN,
    EXAMPLE_SUMMARY_RESPONSE,
    BatchRequest,
    BatchResponse,
    ErrorResponse,
    Health,
    JobStatus,
    PlanRequest,
    PlanResponse,
    PlanSummaryResponse,
    RobotInfo,
    RobotList,
    SceneInfo,
    SceneList,
    batch_json,
    error_body,
)

log = logging.getLogger("ff3d.api")

DEFAULT_HOST = "127.0.0.1"

# ---------------------------------------------------------------------------------------
# settings


#: The environment variable of each :class:`ApiSettings` field.
ENV_VARS = {
    "max_steps": "FF3D_API_MAX_STEPS",
    "max_waypoints": "FF3D_API_MAX_WAYPOINTS",
    "max_mesh_faces": "FF3D_API_MAX_MESH_FACES",
    "max_batch": "FF3D_API_MAX_BATCH",
    "max_body_bytes": "FF3D_API_MAX_BODY_BYTES",
    "workers": "FF3D_API_WORKERS",
    "max_jobs": "FF3D_API_MAX_JOBS",
}


@dataclass(frozen=True, kw_only=True)
class ApiSettings:
    """The API's limits and pool size. Each field is overridden by its environment
    variable (:data:`ENV_VARS`) in :meth:`from_env`.

    Attributes:
        max_steps: planner steps per plan (a 1.6 m path at 30 mm/s, dt 0.1 s is 534).
        max_waypoints: path waypoints per plan.
        max_mesh_faces: triangles over all obstacle meshes of one scene.
        max_batch: plans per ``POST /plans`` or ``POST /jobs``.
        max_body_bytes: request body size, bytes (inline meshes count, as base64).
        workers: planning processes (default: every core).
        max_jobs: jobs kept (queued, running or finished); the oldest finished go first.
    """

    max_steps: int = 20_000
    max_waypoints: int = 1_000
    max_mesh_faces: int = 200_000
    max_batch: int = 256
    max_body_bytes: int = 16 * 1024 * 1024
    workers: int = dataclasses.field(default_factory=lambda: os.cpu_count() or 1)
    max_jobs: int = 64

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ApiSettings.{f.name} must be a positive integer, got {v!r}")

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: int) -> ApiSettings:
        """Defaults, then the environment variables, then ``overrides``.

        Raises:
            ValueError: naming the variable, for a value that is not a positive integer.
        """
        env = os.environ if environ is None else environ
        kw: dict[str, int] = {}
        for name, var in ENV_VARS.items():
            raw = env.get(var)
            if raw is None or raw.strip() == "":
                continue
            try:
                kw[name] = int(raw.strip().replace("_", ""))
            except ValueError:
                raise ValueError(f"{var}={raw!r}: expected a positive integer") from None
            if kw[name] < 1:
                raise ValueError(f"{var}={raw!r}: expected a positive integer")
        kw.update(overrides)
        return cls(**kw)

    def plan_limits(self) -> PlanLimits:
        return PlanLimits(
            max_steps=self.max_steps,
            max_waypoints=self.max_waypoints,
            max_mesh_faces=self.max_mesh_faces,
        )

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------------------
# errors


class ApiError(Exception):
    """A 4xx/5xx with a ``detail`` naming where."""

    def __init__(self, status_code: int, loc: list[str | int], msg: str, type: str):
        super().__init__(msg)
        self.status_code = status_code
        self.body = error_body(loc, msg, type)


def validation_detail(errors: Any, prefix: tuple[str | int, ...] = ()) -> list[dict[str, Any]]:
    """pydantic errors as ``detail`` items: ``loc``, ``msg``, ``type`` (never the input,
    which may be a large inline mesh)."""
    out = []
    for e in errors:
        msg = str(e.get("msg", "invalid"))
        ctx = e.get("ctx") or {}
        if e.get("type") == "json_invalid" and ctx.get("error"):
            msg = f"{msg}: {ctx['error']}"
        out.append({"loc": [*prefix, *e.get("loc", ())], "msg": msg, "type": str(e.get("type"))})
    return out


def _json(status_code: int, body: Any, headers: Mapping[str, str] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status_code, content=body, headers=dict(headers or {}))


class BodySizeLimit:
    """Refuse request bodies over ``max_bytes`` with 413: by ``Content-Length`` before
    reading, and by counting while reading (chunked bodies, lying headers)."""

    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Send, size: str) -> None:
        body = json.dumps(
            error_body(
                ["body"],
                f"the request body is {size} bytes; this server accepts at most "
                f"{self.max_bytes} (FF3D_API_MAX_BODY_BYTES)",
                "body_too_large",
            )
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for k, v in scope.get("headers", ()):
            if k == b"content-length":
                try:
                    n = int(v)
                except ValueError:
                    n = -1
                if n > self.max_bytes:
                    await self._refuse(send, str(n))
                    return
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(send, f"more than {self.max_bytes}")
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


# ---------------------------------------------------------------------------------------
# the app


def _version() -> str:
    try:
        return importlib.metadata.version("ff3d")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - run from a checkout
        return "0.0.0"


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

**Errors** all have the shape `{{"detail": [{{"loc": [...], "msg": "...", "type": "..."}}]}}`:
422 invalid input (the `loc` names the field, e.g. `["body", "parameters", "planner",
"dt"]`) or an exceeded limit (`type: limit_exceeded`), 404 an unknown scene or job,
400 a name that leaves the data folder, 413 a body over the size limit, 409 a job result
asked for before the job finished, 429 too many jobs. A plan stopped by an IK failure,
or one that collides, is a 200 result: `summary.completed` false with
`summary.ik_failures`, or `summary.collisions`.

**Limits** (this server's values; set each by its environment variable):

| setting | environment variable | value |
|---|---|---|
{rows}
"""


def _error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    what = {
        400: "a name that leaves the data folder",
        404: "unknown scene or job",
        409: "the job has not finished",
        413: "request body too large",
        422: "invalid input or an exceeded limit; `loc` names the field",
        429: "too many jobs",
    }
    return {c: {"model": ErrorResponse, "description": what[c]} for c in codes}


def _example(value: Any, status: int = 200, description: str = "") -> dict[int | str, Any]:
    return {
        status: {
            "description": description or "OK",
            "content": {"application/json": {"example": value}},
        }
    }


_PLAN_EXAMPLES = {
    "by name, summary only": {
        "summary": "A scene from scenes/, summary only",
        "value": {"scene": "case1_ceiling", "summary_only": True},
    },
    "waypoints and parameters": {
        "summary": "New waypoints and a faster, finer plan",
        "value": {
            "scene": "case1_ceiling",
            "waypoints": [[0.25, -0.35, 2.97], [0.25, 0.35, 2.97], [0.45, 0.35, 2.97]],
            "parameters": {
                "planner": {"speed": 0.05, "dt": 0.05},
                "stream": {"length": 0.32},
                "fields": {"stream": {"kf": 60.0}, "forearm": {"er": 0.2}},
            },
        },
    },
    "inline scene": {
        "summary": "A whole scene document in the request",
        "value": {
            "scene": {
                "format": "ff3d-scene/1",
                "name": "my-ceiling",
                "robot": {"base": {"xyz": [0.0, 0.0, 2.0]}},
                "stream": {"length": 0.3},
                "obstacles": [
                    {
                        "name": "ceiling",
                        "box": {"size": [3.0, 3.0, 0.2]},
                        "pose": {"xyz": [0.3, 0.0, 3.07]},
                        "work_surface": True,
                    }
                ],
                "path": {
                    "surface": "ceiling",
                    "waypoints": [[0.25, -0.2, 2.97], [0.25, 0.2, 2.97]],
                },
            },
            "summary_only": True,
        },
    },
}

_BATCH_EXAMPLES = {
    "speed sweep": {
        "summary": "A parameter sweep: one scene at three spot speeds",
        "value": {
            "items": [
                {
                    "scene": "case1_ceiling",
                    "parameters": {"planner": {"speed": v}},
                    "summary_only": True,
                }
                for v in (0.02, 0.03, 0.05)
            ]
        },
    }
}


def create_api(settings: ApiSettings | None = None) -> FastAPI:
    """The REST API app; ``settings`` default to :meth:`ApiSettings.from_env`.

    Its lifespan starts the worker pool (warm: it blocks startup until every worker has
    planned once) and on shutdown cancels jobs and stops the workers.
    """
    settings = settings if settings is not None else ApiSettings.from_env()
    pool = PlanPool(settings.workers, settings.plan_limits())
    jobs = JobStore(pool, settings.max_jobs)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await asyncio.to_thread(pool.start)
        log.info("ff3d API: %d planning workers ready", pool.workers)
        try:
            yield
        finally:
            jobs.cancel_all()
            await asyncio.to_thread(pool.shutdown)

    app = FastAPI(
        title="ff3d REST API",
        version=_version(),
        description=_description(settings),
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.pool = pool
    app.state.jobs = jobs
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)

    # -- errors --------------------------------------------------------------------------
    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        detail = validation_detail(exc.errors())
        ctype = request.headers.get("content-type", "")
        if request.method in ("POST", "PUT") and "json" not in ctype:
            for d in detail:
                if d["loc"] == ["body"]:
                    d["msg"] += (
                        f" (send the body as JSON, Content-Type: application/json; got {ctype or 'none'!r})"
                    )
        return _json(422, {"detail": detail})

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return _json(exc.status_code, exc.body)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _json(exc.status_code, error_body([], str(exc.detail), "http_error"), exc.headers)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unexpected error in %s %s", request.method, request.url.path)
        return _json(
            500,
            error_body([], f"internal server error ({type(exc).__name__})", "internal_error"),
        )

    # -- helpers -------------------------------------------------------------------------
    def request_dict(req: PlanRequest) -> dict[str, Any]:
        return {
            "scene": req.scene,
            "waypoints": req.waypoints,
            "parameters": req.parameters.model_dump(exclude_none=True) if req.parameters else None,
            "summary_only": req.summary_only,
            "verify": req.verify,
        }

    def batch_items(raw: list[Any]) -> list[dict[str, Any] | ItemResult]:
        if len(raw) > settings.max_batch:
            raise ApiError(
                422,
                ["body", "items"],
                f"{len(raw)} plans; this server takes at most {settings.max_batch} per "
                "batch (FF3D_API_MAX_BATCH)",
                "limit_exceeded",
            )
        out: list[dict[str, Any] | ItemResult] = []
        for item in raw:
            try:
                out.append(request_dict(PlanRequest.model_validate(item, from_attributes=True)))
            except ValidationError as e:
                detail = validation_detail(e.errors(), ("body",))
                out.append(ItemResult(422, json.dumps({"detail": detail}).encode()))
        return out

    def job_status(job: BatchRun) -> dict[str, Any]:
        done = job.done
        end = job.finished_at
        return {
            "id": job.id,
            "status": job.state,
            "total": job.total,
            "done": done,
            "succeeded": job.succeeded,
            "failed": done - job.succeeded,
            "cancelled": job.cancelled,
            "progress": done / job.total if job.total else 1.0,
            "created_at": job.created_at,
            "started_at": job.started_at,
            "finished_at": end,
            "elapsed_s": None
            if job.started_at is None
            else (end if end is not None else time.time()) - job.started_at,
        }

    def get_job(job_id: str) -> BatchRun:
        job = jobs.get(job_id)
        if job is None:
            raise ApiError(
                404,
                ["path", "job_id"],
                f"no job {job_id!r} (finished jobs are kept "
                f"until {settings.max_jobs} newer ones need the room)",
                "not_found",
            )
        return job

    def json_bytes(status_code: int, body: bytes) -> Response:
        return Response(body, status_code=status_code, media_type="application/json")

    # -- data ----------------------------------------------------------------------------
    @app.get(
        "/health",
        response_model=Health,
        tags=["data"],
        summary="Is the server up, how many workers, which limits",
        responses=_example(
            {
                "status": "ok",
                "version": "0.1.0",
                "workers": 2,
                "pool_ready": True,
                "verify_available": True,
                "limits": ApiSettings(workers=2).as_dict(),
            }
        ),
    )
    async def health() -> dict[str, Any]:
        return {
            "status": "ok",
            "version": _version(),
            "workers": pool.workers,
            "pool_ready": pool.ready,
            "verify_available": _verify_available(),
            "limits": settings.as_dict(),
        }

    @app.get(
        "/robots",
        response_model=RobotList,
        tags=["data"],
        summary="The robots in robots/",
        responses=_example(
            {
                "robots": [
                    {
                        "name": "denso_vs6556",
                        "urdf": "robots/denso_vs6556/denso_vs6556.urdf",
                        "joint_names": [f"joint_{i}" for i in range(1, 7)],
                        "link_names": [
                            "base_link",
                            "link1",
                            "link2",
                            "link3",
                            "link4",
                            "link5",
                            "link6",
                            "tool0",
                        ],
                        "joint_limits_rad": [
                            [-2.967, 2.967],
                            [-1.745, 2.356],
                            [-2.077, 2.897],
                            [-3.316, 3.316],
                            [-2.094, 2.094],
                            [-6.283, 6.283],
                        ],
                        "velocity_limits_rad_s": [4.58, 4.19, 5.24, 5.24, 5.24, 8.38],
                    }
                ]
            }
        ),
    )
    async def robots() -> RobotList:
        return await asyncio.to_thread(_robots)

    @app.get(
        "/scenes",
        response_model=SceneList,
        tags=["data"],
        summary="The scenes in scenes/",
        responses=_example(
            {
                "scenes": [
                    {
                        "name": "case1_ceiling",
                        "description": "Paper case 1 (section 4.1): ...",
                        "obstacles": ["ceiling", "wall", "flank", "ventilator"],
                        "work_surfaces": ["ceiling"],
                        "waypoints": 4,
                        "error": None,
                    }
                ]
            }
        ),
    )
    async def scenes() -> SceneList:
        return await asyncio.to_thread(_scenes)

    @app.get(
        "/scenes/{name:path}",
        tags=["data"],
        summary="A scene document (the JSON form of its file, every default filled in)",
        response_model=dict[str, Any],
        responses={
            **_example(
                {
                    "format": "ff3d-scene/1",
                    "name": "case1_ceiling",
                    "description": "...",
                    "robot": {
                        "urdf": "denso_vs6556",
                        "base": {"xyz": [0, 0, 2], "wxyz": [1, 0, 0, 0]},
                    },
                    "planner": {"speed": 0.03, "dt": 0.1},
                    "obstacles": [
                        {"name": "ceiling", "box": {"size": [3.0, 3.0, 0.2]}, "work_surface": True}
                    ],
                    "path": {
                        "surface": "ceiling",
                        "waypoints": [[0.25, -0.35, 2.97], [0.25, 0.35, 2.97]],
                    },
                }
            ),
            **_error_responses(400, 404, 422),
        },
    )
    async def scene(name: str) -> dict[str, Any]:
        return await asyncio.to_thread(_scene_doc, name)

    # -- planning ------------------------------------------------------------------------
    @app.post(
        "/plan",
        tags=["plan"],
        summary="Plan one path: the plan JSON (ff3d-plan/1) or its summary",
        response_model=PlanResponse | PlanSummaryResponse,
        responses={
            200: {
                "description": "The plan (also when it stopped at an IK failure or collides: "
                "see `summary.completed`, `summary.ik_failures`, `summary.collisions`)",
                "content": {
                    "application/json": {
                        "examples": {
                            "full": {"value": EXAMPLE_PLAN},
                            "summary_only": {"value": EXAMPLE_SUMMARY_RESPONSE},
                        }
                    }
                },
            },
            **_error_responses(400, 404, 413, 422),
        },
    )
    async def post_plan(
        body: Annotated[PlanRequest, Body(openapi_examples=_PLAN_EXAMPLES)],
    ) -> Response:
        fut = pool.submit(request_dict(body))
        try:
            await asyncio.wrap_future(fut)
        except asyncio.CancelledError:
            fut.cancel()
            raise
        except Exception:
            pass  # result_of turns it into a result
        res = result_of(fut) or ItemResult.error(503, [], "the plan was cancelled", "cancelled")
        return json_bytes(res.status_code, res.body)

    @app.post(
        "/plans",
        tags=["plan"],
        summary="Plan a batch in parallel; results in request order, each item on its own",
        response_model=BatchResponse,
        responses={**_example(EXAMPLE_BATCH_RESPONSE), **_error_responses(413, 422)},
    )
    async def post_plans(
        body: Annotated[BatchRequest, Body(openapi_examples=_BATCH_EXAMPLES)],
    ) -> Response:
        run = BatchRun(pool, batch_items(body.items)).start()
        try:
            await asyncio.wrap_future(run.finished)
        except asyncio.CancelledError:  # the client went away
            run.cancel()
            raise
        return json_bytes(200, batch_json(run.results))

    # -- jobs ----------------------------------------------------------------------------
    @app.post(
        "/jobs",
        tags=["jobs"],
        status_code=202,
        summary="Start a batch in the background; poll GET /jobs/{id}",
        response_model=JobStatus,
        responses={
            **_example(
                {
                    **EXAMPLE_JOB,
                    "status": "queued",
                    "done": 0,
                    "succeeded": 0,
                    "progress": 0.0,
                    "started_at": None,
                    "elapsed_s": None,
                },
                202,
                "The job was created",
            ),
            **_error_responses(413, 422, 429),
        },
    )
    async def post_job(
        body: Annotated[BatchRequest, Body(openapi_examples=_BATCH_EXAMPLES)],
    ) -> dict[str, Any]:
        items = batch_items(body.items)
        try:
            job = jobs.create(items)
        except TooManyJobs as e:
            raise ApiError(429, [], str(e), "too_many_jobs") from None
        return job_status(job)

    @app.get(
        "/jobs/{job_id}",
        tags=["jobs"],
        summary="A job's status and progress (items done of total)",
        response_model=JobStatus,
        responses={**_example(EXAMPLE_JOB), **_error_responses(404)},
    )
    async def get_job_status(job_id: str) -> dict[str, Any]:
        return job_status(get_job(job_id))

    @app.get(
        "/jobs/{job_id}/result",
        tags=["jobs"],
        summary="A finished (or cancelled) job's results, as POST /plans gives them",
        response_model=BatchResponse,
        responses={**_example(EXAMPLE_BATCH_RESPONSE), **_error_responses(404, 409)},
    )
    async def get_job_result(job_id: str) -> Response:
        job = get_job(job_id)
        if not job.is_finished:
            raise ApiError(
                409,
                ["path", "job_id"],
                f"job {job_id} is {job.state} ({job.done} of {job.total} done); poll "
                f"GET /jobs/{job_id} until its status is done or cancelled",
                "not_finished",
            )
        return json_bytes(200, batch_json(job.results))

    @app.delete(
        "/jobs/{job_id}",
        tags=["jobs"],
        summary="Cancel a job: items not started are cancelled, running ones finish",
        response_model=JobStatus,
        responses={
            **_example({**EXAMPLE_JOB, "status": "cancelled", "cancelled": 18}),
            **_error_responses(404),
        },
    )
    async def delete_job(job_id: str) -> dict[str, Any]:
        job = get_job(job_id)
        job.cancel()
        return job_status(job)

    return app


# ---------------------------------------------------------------------------------------
# data helpers (run in a thread)


def _robots() -> RobotList:
    from ff3d.data import data_root, list_robots, robot_urdf
    from ff3d.robot import load_robot

    out = []
    for name in list_robots():
        path = robot_urdf(name)
        r = load_robot(path)
        out.append(
            RobotInfo(
                name=name,
                urdf=path.relative_to(data_root()).as_posix(),
                joint_names=list(r.joint_names),
                link_names=list(r.link_names),
                joint_limits_rad=[(float(a), float(b)) for a, b in zip(r.lower, r.upper)],
                velocity_limits_rad_s=[
                    float(v) if math.isfinite(v) else None for v in r.velocity_limits
                ],
            )
        )
    return RobotList(robots=out)


def _scenes() -> SceneList:
    from ff3d.data import list_scenes, scene_file
    from ff3d.errors import InputError
    from ff3d.scene import load_scene

    out = []
    for name in list_scenes():
        try:
            s = load_scene(scene_file(name))
        except InputError as e:
            out.append(
                SceneInfo(
                    name=name,
                    description="",
                    obstacles=[],
                    work_surfaces=[],
                    waypoints=0,
                    error=str(e),
                )
            )
            continue
        out.append(
            SceneInfo(
                name=name,
                description=s.description.strip(),
                obstacles=[o.name for o in s.obstacles],
                work_surfaces=[o.name for o in s.obstacles if o.work_surface],
                waypoints=len(s.path.waypoints) if s.path else 0,
                error=None,
            )
        )
    return SceneList(scenes=out)


def _scene_doc(name: str) -> dict[str, Any]:
    from ff3d.data import scene_file
    from ff3d.errors import DataPathError, NotFound, SceneError
    from ff3d.scene import load_scene, scene_to_dict

    try:
        path = scene_file(name)
    except DataPathError as e:
        missing = isinstance(e, NotFound)
        raise ApiError(
            404 if missing else 400,
            ["path", "name"],
            str(e),
            "not_found" if missing else "path_refused",
        ) from None
    try:
        return scene_to_dict(load_scene(path))
    except SceneError as e:
        raise ApiError(422, ["path", "name"], str(e), "invalid_scene") from None


def run_api(
    host: str = DEFAULT_HOST, port: int = 8000, settings: ApiSettings | None = None
) -> None:
    """Serve the API with uvicorn until SIGINT or SIGTERM (``ff3d api``); blocking.

    Args:
        host: the interface to bind (loopback by default).
        port: the port; OpenAPI at ``/docs``.
        settings: limits and workers (default: from the environment, ``FF3D_API_*``).
    """
    import uvicorn

    from app.serve import stopped_by_signals

    server = uvicorn.Server(
        uvicorn.Config(create_api(settings), host=host, port=port, log_level="info")
    )
    with stopped_by_signals():
        server.run()
