"""``POST /export`` (a timed plan, or a plan request planned timed first, as a controller
program: one file as itself, several as a zip) and ``GET /export/formats``. The export
runs in the worker pool (:func:`app.service.programs.export_item`), never on the event
loop; its refusals are 422s at the field they are about."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Response

from app.api.deps import PoolDep
from app.api.json_body import StrictJsonRoute
from app.api.links import link, with_links
from app.api.routers.plan import in_pool
from app.service.errors import (
    ApiError,
    BodyTooLarge,
    Cancelled,
    InvalidInput,
    Overloaded,
    error_responses,
)
from app.service.programs import (
    EXPORT_EXAMPLES,
    ExportRequest,
    FormatList,
    ProgramResult,
    export_item,
    format_table,
)

router = APIRouter(
    route_class=StrictJsonRoute,
    prefix="/export",
    tags=["export"],
    responses=error_responses(ApiError, BodyTooLarge, InvalidInput),
)

_PROGRAM_200 = {
    "description": "The program: one file as itself (`text/plain`, `text/csv`), several "
    "(KRL's .src and .dat, a ROS 2 goal and its spray events, a bag's folder) as a zip; "
    "`Content-Disposition` names it, `X-FF3D-Export` holds the numbers (JSON: files, "
    "targets kept of samples, cycle time, what a forced export failed)",
    "content": {"text/plain": {}, "application/zip": {}, "text/csv": {}},
}


#: What a format's name in GET /export/formats is for.
FORMAT_LINKS = {
    "ExportInFormat": link(
        "/export", "post", "plan case 1 timed and export it in the first format",
        request_body={
            "request": {"scene": "case1_ceiling"}, "format": "$response.body#/formats/0/name"
        },
    ),
}  # fmt: skip


@router.get(
    "/formats",
    summary="The formats a plan exports to",
    response_model=FormatList,
    responses=with_links({}, 200, FORMAT_LINKS),
)
async def get_formats() -> FormatList:
    return FormatList(formats=format_table())


@router.post(
    "",
    summary="A timed plan as a controller program (RAPID, KRL, URScript, Fanuc TP, "
    "PacScript, a ROS 2 goal or bag, CSV)",
    response_class=Response,
    responses={200: _PROGRAM_200, **error_responses(Overloaded, Cancelled)},
)
async def post_export(
    body: Annotated[ExportRequest, Body(openapi_examples=EXPORT_EXAMPLES)], pool: PoolDep
) -> Response:
    res = await in_pool(pool, body.as_item(), export_item)
    if isinstance(res, ProgramResult):
        return Response(res.body, media_type=res.media_type, headers=dict(res.headers))
    return Response(res.body, status_code=res.status_code, media_type="application/json")
