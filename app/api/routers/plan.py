"""``POST /plan`` (one plan) and ``POST /plans`` (a batch, on every core, answered in
request order). Planning runs in the worker pool, never on the event loop; the answers
are the workers' JSON bytes, sent as they are."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Body, Response

from app.api.deps import BatchesDep, PoolDep, SettingsDep
from app.api.json_body import StrictJsonRoute
from app.service.errors import (
    ApiError,
    BodyTooLarge,
    Cancelled,
    InvalidInput,
    NotFoundError,
    Overloaded,
    PathRefused,
    error_responses,
)
from app.service.examples import (
    BATCH_EXAMPLES,
    EXAMPLE_BATCH_RESPONSE,
    EXAMPLE_PLAN,
    EXAMPLE_SUMMARY_RESPONSE,
    PLAN_EXAMPLES,
    response_example,
)
from app.service.jobs import batch_items
from app.service.planning import ItemResult, plan_item
from app.service.pool import PlanPool, R, Work, result_of
from app.service.schemas import (
    BatchRequest,
    BatchResponse,
    PlanRequest,
    PlanResponse,
    PlanSummaryResponse,
    batch_json,
)

router = APIRouter(
    route_class=StrictJsonRoute,
    tags=["plan"],
    responses=error_responses(ApiError, BodyTooLarge, InvalidInput),
)


def json_response(status_code: int, body: bytes) -> Response:
    """Already-encoded JSON (a worker's answer) as the response."""
    return Response(body, status_code=status_code, media_type="application/json")


_PLAN_200 = {
    "description": "The plan (also when it stopped at an IK failure or collides: see "
    "`summary.completed`, `summary.ik_failures`, `summary.collisions`)",
    "content": {
        "application/json": {
            "examples": {
                "full": {"value": EXAMPLE_PLAN},
                "summary_only": {"value": EXAMPLE_SUMMARY_RESPONSE},
            }
        }
    },
}


@router.post(
    "/plan",
    summary="Plan one path: the plan JSON (ff3d-plan/1) or its summary",
    response_model=PlanResponse | PlanSummaryResponse,
    responses={
        200: _PLAN_200,
        **error_responses(PathRefused, NotFoundError, Overloaded, Cancelled),
    },
)
async def post_plan(
    body: Annotated[PlanRequest, Body(openapi_examples=PLAN_EXAMPLES)], pool: PoolDep
) -> Response:
    res = await in_pool(pool, body.as_item(), plan_item)
    return json_response(res.status_code, res.body)


async def in_pool(pool: PlanPool, item: dict[str, Any], work: Work[R]) -> R | ItemResult:
    """``work`` (:func:`plan_item`, an export) on ``item`` in a worker, awaited off the
    event loop; a dead worker's result is a 500 :class:`ItemResult`.

    Raises:
        PoolFull: the pool is full (429, with Retry-After). Cancelled: the server stops.
    """
    fut = pool.run_now(work, item)  # or 429 with Retry-After: the pool is full
    try:
        await asyncio.wrap_future(fut)
    except asyncio.CancelledError:  # the client went away
        fut.cancel()
        raise
    except Exception:
        pass  # result_of turns it into a result
    res = result_of(fut)
    if res is None:
        raise Cancelled([], "the plan was cancelled")
    return res


@router.post(
    "/plans",
    summary="Plan a batch in parallel; results in request order, each item on its own",
    response_model=BatchResponse,
    responses={**response_example(EXAMPLE_BATCH_RESPONSE), **error_responses(Overloaded)},
)
async def post_plans(
    body: Annotated[BatchRequest, Body(openapi_examples=BATCH_EXAMPLES)],
    batches: BatchesDep,
    settings: SettingsDep,
) -> Response:
    run = batches.start(batch_items(body.items, settings.max_batch))  # or 429, Retry-After
    try:
        await asyncio.wrap_future(run.finished)
    except asyncio.CancelledError:  # the client went away
        run.cancel()
        raise
    return json_response(200, batch_json(run.results))
