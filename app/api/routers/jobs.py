"""``/jobs``: a batch in the background (``POST``), its status and progress (``GET``),
its results once finished (``GET .../result``) and cancel (``DELETE``). Jobs and their
results are in the jobs database (:mod:`app.service.jobs`): they outlive the server."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Body, Response

from app.api.deps import JobDep, JobsDep, SettingsDep
from app.api.json_body import StrictJsonRoute
from app.api.links import id_links, with_links
from app.service.errors import (
    ApiError,
    BodyTooLarge,
    InvalidInput,
    NotFinished,
    NotFoundError,
    TooManyJobs,
    error_responses,
)
from app.service.examples import (
    BATCH_EXAMPLES,
    EXAMPLE_BATCH_RESPONSE,
    EXAMPLE_JOB,
    EXAMPLE_JOB_CANCELLED,
    EXAMPLE_JOB_CREATED,
    response_example,
)
from app.service.jobs import batch_items
from app.service.schemas import BatchRequest, BatchResponse, JobStatus

#: What the id of a new job is for.
JOB_LINKS = id_links(
    "job_id",
    {
        "GetJob": ("/jobs/{job_id}", "get"),
        "GetJobResult": ("/jobs/{job_id}/result", "get"),
        "CancelJob": ("/jobs/{job_id}", "delete"),
    },
)

router = APIRouter(
    route_class=StrictJsonRoute, prefix="/jobs", tags=["jobs"], responses=error_responses(ApiError)
)


@router.post(
    "",
    status_code=202,
    summary="Start a batch in the background; poll GET /jobs/{id}",
    response_model=JobStatus,
    responses={
        **with_links(
            response_example(EXAMPLE_JOB_CREATED, 202, "The job was created"), 202, JOB_LINKS
        ),
        **error_responses(BodyTooLarge, InvalidInput, TooManyJobs),
    },
)
async def post_job(
    body: Annotated[BatchRequest, Body(openapi_examples=BATCH_EXAMPLES)],
    jobs: JobsDep,
    settings: SettingsDep,
) -> dict[str, Any]:
    items = batch_items(body.items, settings.max_batch)
    return (await asyncio.to_thread(jobs.create, items)).status()


@router.get(
    "/{job_id}",
    summary="A job's status and progress (items done of total)",
    response_model=JobStatus,
    responses={**response_example(EXAMPLE_JOB), **error_responses(NotFoundError)},
)
async def get_job_status(job: JobDep) -> dict[str, Any]:
    return job.status()


@router.get(
    "/{job_id}/result",
    summary="A finished (or cancelled) job's results, as POST /plans gives them",
    response_model=BatchResponse,
    responses={
        **response_example(EXAMPLE_BATCH_RESPONSE),
        **error_responses(NotFoundError, NotFinished),
    },
)
async def get_job_result(job: JobDep, jobs: JobsDep) -> Response:
    if not job.is_finished:
        raise NotFinished(
            ["path", "job_id"],
            f"job {job.id} is {job.state} ({job.done} of {job.total} done); poll "
            f"GET /jobs/{job.id} until its status is done, cancelled or interrupted",
        )
    body = await asyncio.to_thread(jobs.result_json, job.id)
    if body is None:
        raise NotFoundError(["path", "job_id"], f"job {job.id} just expired ({jobs.expiry})")
    return Response(body, media_type="application/json")


@router.delete(
    "/{job_id}",
    summary="Cancel a job: items not started are cancelled, running ones finish",
    response_model=JobStatus,
    responses={**response_example(EXAMPLE_JOB_CANCELLED), **error_responses(NotFoundError)},
)
async def delete_job(job: JobDep) -> dict[str, Any]:
    job.cancel()
    return job.status()
