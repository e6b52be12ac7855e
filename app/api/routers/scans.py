"""``POST /scans``: a scan file uploaded (its bytes as the body), checked by the engine's
loader and kept in the state folder's scan store; a scene then names it by the
reference answered (``cloud: {file: "@scans/<sha256>.<suffix>"}``).

The body is streamed into a temporary file in the store (never held in memory, never
written elsewhere), counted against ``FF3D_API_MAX_SCAN_BYTES``, and read in a thread;
a refused upload leaves nothing on disk (:mod:`app.service.scans`).
"""

from __future__ import annotations

import asyncio
import threading
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request

from app.api.body_limit import drain_limit
from app.api.deps import SettingsDep
from app.api.json_body import StrictJsonRoute
from app.api.links import link, with_links
from app.service.errors import (
    ApiError,
    BodyTooLarge,
    InvalidInput,
    LimitExceeded,
    Loc,
    NoScanStore,
    TooManyUploads,
    error_responses,
)
from app.service.kernels import WARM_UP_SCENE
from app.service.scans import (
    ScanHasTooManyPoints,
    ScanStore,
    ScanTooLarge,
    ScanUploadError,
    Upload,
)
from app.service.schemas import ScanResponse

#: What a scan's reference is for: a scene that names it (a cloud obstacle beside the
#: warm-up scene's ceiling, duct and ball).
SCAN_LINKS = {
    "PlanWithScan": link(
        "/plan",
        "post",
        "plan a scene whose obstacles include the scan",
        request_body={
            "scene": {
                **WARM_UP_SCENE,
                "obstacles": [
                    *WARM_UP_SCENE["obstacles"],
                    {"name": "scan", "cloud": {"file": "$response.body#/file"}},
                ],
            },
            "summary_only": True,
            "verify": False,
        },
    ),
}

router = APIRouter(
    route_class=StrictJsonRoute,
    tags=["scans"],
    responses=error_responses(ApiError, BodyTooLarge, InvalidInput, TooManyUploads, NoScanStore),
)


class UploadGate:
    """At most ``limit`` scan uploads at once (each check reads a whole scan)."""

    def __init__(self, limit: int):
        self.limit = limit
        self._running = 0
        self._lock = threading.Lock()

    def enter(self) -> None:
        with self._lock:
            if self._running >= self.limit:
                raise TooManyUploads(
                    [], f"{self.limit} scans are being uploaded (FF3D_API_MAX_SCAN_UPLOADS)", 5
                )
            self._running += 1

    def leave(self) -> None:
        with self._lock:
            self._running -= 1


def _loc(e: ScanUploadError) -> Loc:
    """Where a refusal points: the query's ``filename`` or ``scale``, or the body (the file)."""
    return ["query", e.field] if e.field in ("filename", "scale") else ["body"]


def _as_api_error(e: ScanUploadError, settings: Any) -> ApiError:
    if isinstance(e, ScanTooLarge):
        return BodyTooLarge(
            ["body"], f"{e.message} (FF3D_API_MAX_SCAN_BYTES = {settings.max_scan_bytes})"
        )
    if isinstance(e, ScanHasTooManyPoints):
        return LimitExceeded(["body"], f"{e.message} (FF3D_API_MAX_SCAN_POINTS)")
    return InvalidInput(_loc(e), e.message, "invalid_scan")


async def _drain(request: Request, read: int, most: int) -> None:
    async for chunk in request.stream():
        read += len(chunk)
        if read > most:
            return


async def _receive(request: Request, up: Upload, settings: Any) -> None:
    """The body into the upload, chunk by chunk; once it is too large, a little more is
    read and dropped (so that the client reads the answer rather than a reset) and no
    more (:func:`app.api.body_limit.drain_limit`)."""
    async for chunk in request.stream():
        try:
            up.write(chunk)
        except ScanTooLarge:
            most = drain_limit(settings.max_scan_bytes, settings.max_body_bytes)
            await _drain(request, up.size, most)
            raise


@router.post(
    "/scans",
    status_code=201,
    response_model=ScanResponse,
    responses=with_links({}, 201, SCAN_LINKS, "The scan was checked and kept"),
    summary="Upload a scan (PLY, PCD, LAS/LAZ, E57, XYZ): checked, kept, named by its reference",
    openapi_extra={
        "requestBody": {
            "required": True,
            "description": "the scan file's bytes, as they are",
            "content": {
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}}
            },
        }
    },
)
async def post_scan(
    request: Request,
    settings: SettingsDep,
    filename: Annotated[
        str,
        Query(
            min_length=1,
            max_length=255,
            description="the file's name; its suffix picks the reader (`.ply`, `.pcd`, `.las`, "
            "`.laz`, `.e57`, `.xyz`, `.txt`, a scanned mesh's `.obj`, `.stl`, `.off`)",
        ),
    ],
    scale: Annotated[
        float,
        Query(
            description="the file's unit in metres (0.001 for millimetres), as the scene's `cloud.scale`"
        ),
    ] = 1.0,
) -> dict[str, Any]:
    store: ScanStore | None = request.app.state.scans
    if store is None:
        raise NoScanStore(
            ["body"], "this server keeps no state folder, so it keeps no uploaded scans"
        )
    gate: UploadGate = request.app.state.scan_uploads
    gate.enter()  # or 429 with Retry-After
    try:
        up = store.begin(filename)
        with up:
            await _receive(request, up, settings)
            stored = await asyncio.to_thread(up.finish, scale)
    except ScanUploadError as e:
        raise _as_api_error(e, settings) from None
    finally:
        gate.leave()
    return stored.to_dict()
