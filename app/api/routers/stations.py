"""``POST /place`` (a reach study) and ``POST /cover`` (a job of several stations) as jobs:
the scene is checked at once (422 naming the field), the run goes on in the background
(:class:`app.service.stations.StationsJob`); poll ``GET /jobs/{id}`` (``progress``, and
``message`` says what it is doing), cancel with ``DELETE /jobs/{id}``, and download the
file (``ff3d-place/1``, ``ff3d-cover/1``) from ``GET /place/{id}/result`` or ``GET
/cover/{id}/result``."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Body, Response

from app.api.deps import JobDep, JobsDep, PoolDep
from app.api.json_body import StrictJsonRoute
from app.api.links import id_links, with_links
from app.service.errors import (
    ApiError,
    BodyTooLarge,
    Compiling,
    InvalidInput,
    NotFinished,
    NotFoundError,
    TooManyJobs,
    error_responses,
)
from app.service.examples import EXAMPLE_JOB_CREATED, response_example
from app.service.jobs import JobStore
from app.service.pool import PlanPool
from app.service.schemas import JobStatus, StationsRequest
from app.service.stations import FORMATS, Kind, StationsJob, file_of, stations_job, stations_scene

router = APIRouter(
    route_class=StrictJsonRoute, tags=["stations"], responses=error_responses(ApiError)
)

#: Request bodies, by name.
STATIONS_EXAMPLES: dict[str, Any] = {
    "shipped scene": {
        "summary": "The girder bay on two processes",
        "value": {"scene": "girder_bay", "workers": 2},
    },
}
#: The first keys of the two files (docs/plan-format.md gives them all).
EXAMPLE_PLACE_FILE: dict[str, Any] = {
    "format": "ff3d-place/1", "scene": "girder_bay", "robot": "abb_irb4600_60_205",
    "targets": {"count": 1820}, "candidates": [{"rank": 0, "index": 20, "reach_frac": 0.386, "score": 0.14}],
    "reach_frac_union": 1.0, "unreached": [], "checks_per_s": 14295.0,
}  # fmt: skip
EXAMPLE_COVER_FILE: dict[str, Any] = {
    "format": "ff3d-cover/1", "scene": "girder_bay", "station_count": 6,
    "lower_bound_stations": 5, "lp_bound": 4.8, "gap": 0.25, "order": [5, 4, 3, 2, 1, 0],
    "coat": {"within_tolerance_frac": 0.89}, "collisions": 0, "total_time_s": 6662.0,
}  # fmt: skip


def _post_responses(kind: str) -> dict[int | str, Any]:
    """A new study's or job's answers; its ``id`` feeds the job's routes and its file."""
    links = id_links(
        "job_id",
        {
            "GetJob": ("/jobs/{job_id}", "get"),
            "CancelJob": ("/jobs/{job_id}", "delete"),
            "GetFile": (f"/{kind}/{{job_id}}/result", "get"),
        },
    )
    return {
        **with_links(response_example(EXAMPLE_JOB_CREATED, 202, "The job was created"), 202, links),
        **error_responses(BodyTooLarge, InvalidInput, TooManyJobs, Compiling),
    }


_Body = Annotated[StationsRequest, Body(openapi_examples=STATIONS_EXAMPLES)]


async def _start(kind: Kind, body: StationsRequest, jobs: JobStore, pool: PlanPool) -> dict[str, Any]:  # fmt: skip
    if pool.kernels.busy:
        raise Compiling(
            [],
            "the planner's kernels are compiling (the install's `ff3d compile` was not run, "
            "or ff3d changed); stations jobs start once they are",
            pool.kernels.retry_after_s(),
        )
    if kind == "place" and (body.timed or body.speed_scale is not None):
        which = "timed" if body.timed else "speed_scale"
        raise InvalidInput(["body", which], "a reach study plans nothing to time: `timed` is for POST /cover")  # fmt: skip
    if body.speed_scale is not None and not body.timed:
        raise InvalidInput(["body", "speed_scale"], "`speed_scale` scales the time law: give `timed: true` too")  # fmt: skip
    await asyncio.to_thread(stations_scene, body.scene)  # its mistakes: 422 now, not later
    items = stations_job(kind, body.scene, body.workers, timed=body.timed, speed_scale=body.speed_scale)  # fmt: skip
    job = await asyncio.to_thread(jobs.create, items, make=StationsJob)
    return job.status()


@router.post(
    "/place",
    summary="Start a reach study (ff3d-place/1); poll GET /jobs/{id}",
    status_code=202,
    response_model=JobStatus,
    responses=_post_responses("place"),
)
async def post_place(body: _Body, jobs: JobsDep, pool: PoolDep) -> dict[str, Any]:
    return await _start("place", body, jobs, pool)


@router.post(
    "/cover",
    summary="Start a job of several stations (ff3d-cover/1); poll GET /jobs/{id}",
    status_code=202,
    response_model=JobStatus,
    responses=_post_responses("cover"),
)
async def post_cover(body: _Body, jobs: JobsDep, pool: PoolDep) -> dict[str, Any]:
    return await _start("cover", body, jobs, pool)


async def _result(kind: Kind, job: Any, jobs: JobStore) -> Response:
    if isinstance(job, StationsJob) and job.kind != kind:
        raise NotFoundError(["path", "job_id"], f"job {job.id} is not a {kind} job ({FORMATS[kind]})")  # fmt: skip
    if not job.is_finished:
        raise NotFinished(
            ["path", "job_id"],
            f"job {job.id} is {job.state}; poll GET /jobs/{job.id} until its status is done, "
            "cancelled or interrupted",
        )
    items = await asyncio.to_thread(jobs.db.results, job.id)
    if items is None:
        raise NotFoundError(["path", "job_id"], f"job {job.id} just expired ({jobs.expiry})")
    if len(items) != 1:
        raise NotFoundError(["path", "job_id"], f"job {job.id} is a batch of plans, not a {kind} job")  # fmt: skip
    if items[0] is None:
        raise NotFoundError(["path", "job_id"], f"job {job.id} ended {job.state} before its file was made")  # fmt: skip
    code, body = items[0]
    try:
        return Response(file_of(kind, code, body), status_code=code, media_type="application/json")
    except ValueError:
        raise NotFoundError(["path", "job_id"], f"job {job.id} is not a {kind} job ({FORMATS[kind]})") from None  # fmt: skip


@router.get(
    "/place/{job_id}/result",
    summary="A finished reach study's file (ff3d-place/1)",
    responses={
        **response_example(EXAMPLE_PLACE_FILE),
        **error_responses(NotFoundError, NotFinished),
    },
)
async def get_place_result(job: JobDep, jobs: JobsDep) -> Response:
    return await _result("place", job, jobs)


@router.get(
    "/cover/{job_id}/result",
    summary="A finished job's file (ff3d-cover/1)",
    responses={
        **response_example(EXAMPLE_COVER_FILE),
        **error_responses(NotFoundError, NotFinished),
    },
)
async def get_cover_result(job: JobDep, jobs: JobsDep) -> Response:
    return await _result("cover", job, jobs)
