"""Every answer that is not a plan: one error type per kind, one body shape.

Each kind of error is a subclass of :class:`ApiError` carrying its status code and its
machine-readable ``type``; a worker raises them while preparing a plan, the service while
answering, and the REST API's handlers (:func:`app.api.errors.install_handlers`) answer
each as ``{"detail": [{"loc": [...], "msg": "...", "type": "..."}]}``. Nothing decides a status
by reading a message: an engine error becomes an API error by its type
(``NotFound`` -> 404, ``Escapes`` -> 400, any other ``InputError`` -> 422), and every
other exception is a bug: logged with its traceback, answered as a short 500.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict

from app.service.examples import EXAMPLE_ERROR
from ff3d.errors import Escapes, NotFound

log = logging.getLogger("ff3d.api")

Loc = list[str | int]


class ErrorItem(BaseModel):
    """One problem: where (``loc``, e.g. ``["body", "scene", "planner", "dt_s"]``), what
    (``msg``) and a machine-readable ``type``."""

    loc: list[str | int]
    msg: str
    type: str


class ErrorResponse(BaseModel):
    """Every error the API returns (4xx and 5xx) has this shape."""

    detail: list[ErrorItem]

    model_config = ConfigDict(json_schema_extra={"example": EXAMPLE_ERROR})


def error_body(loc: Sequence[str | int], msg: str, type: str) -> dict[str, Any]:
    """The ``{"detail": [...]}`` body of one error."""
    return {"detail": [{"loc": list(loc), "msg": msg, "type": type}]}


class ApiError(Exception):
    """An error answer: ``loc`` says where (``["body", "parameters", "planner",
    "dt_s"]``), the message what. Subclasses fix the status code and the ``type``."""

    status_code = 500
    error_type = "internal_error"
    #: what the status means, for the OpenAPI page
    what = "a bug: the message names the exception; the traceback is in the server log"

    def __init__(self, loc: Sequence[str | int], msg: str, error_type: str | None = None):
        super().__init__(msg)
        self.loc: Loc = list(loc)
        self.msg = msg
        if error_type is not None:
            self.error_type = error_type
        #: extra response headers (``Retry-After`` for back-pressure answers)
        self.headers: dict[str, str] = {}

    @property
    def body(self) -> dict[str, Any]:
        return error_body(self.loc, self.msg, self.error_type)

    def json_bytes(self) -> bytes:
        return json.dumps(self.body).encode()


class InvalidInput(ApiError):
    """A value the engine refuses (out of range, unknown name, a waypoint off its
    surface...), or a request that cannot be applied to its scene."""

    status_code = 422
    error_type = "invalid_parameter"
    what = "invalid input or an exceeded limit; `loc` names the field"


class InvalidScene(InvalidInput):
    """The scene (with the request's overrides applied) fails the engine's validation."""

    error_type = "invalid_scene"


class LimitExceeded(InvalidInput):
    """The request asks for more than this server's limits (``FF3D_API_*``)."""

    error_type = "limit_exceeded"


class NotFoundError(ApiError):
    """An unknown scene or job."""

    status_code = 404
    error_type = "not_found"
    what = "unknown scene or job"


class PathRefused(ApiError):
    """A name that leaves its data folder (``../../etc/passwd``, an absolute path)."""

    status_code = 400
    error_type = "path_refused"
    what = "a name that leaves the data folder"


class BodyTooLarge(ApiError):
    """A request body over ``FF3D_API_MAX_BODY_BYTES``."""

    status_code = 413
    error_type = "body_too_large"
    what = "request body too large"


class NotFinished(ApiError):
    """A job's result asked for before the job finished."""

    status_code = 409
    error_type = "not_finished"
    what = "the job has not finished"


class Overloaded(ApiError):
    """Back-pressure: the server has no room for this request now. Answered at once, with
    ``Retry-After`` (whole seconds, an estimate from the plans ahead and the measured
    time per plan), instead of letting the request wait until the client gives up."""

    status_code = 429
    error_type = "overloaded"
    what = "the server is busy: retry after the `Retry-After` header's seconds"

    def __init__(self, loc: Sequence[str | int], msg: str, retry_after_s: int):
        super().__init__(loc, f"{msg}; retry in {retry_after_s} s")
        self.retry_after_s = retry_after_s
        self.headers["Retry-After"] = str(retry_after_s)


class TooManyJobs(Overloaded):
    """``FF3D_API_MAX_JOBS`` jobs are queued or running."""

    error_type = "too_many_jobs"


class PoolFull(Overloaded):
    """Every planning worker is busy and ``FF3D_API_QUEUE_PER_WORKER`` plans per worker
    wait already."""

    error_type = "pool_full"


class TooManyBatches(Overloaded):
    """``FF3D_API_MAX_BATCHES`` batches (``POST /plans``) are being answered."""

    error_type = "too_many_batches"


class TooManyUploads(Overloaded):
    """``FF3D_API_MAX_SCAN_UPLOADS`` scans are being uploaded and checked."""

    error_type = "too_many_uploads"


class NoScanStore(ApiError):
    """The server keeps no state folder, so it has nowhere to keep an uploaded scan."""

    status_code = 503
    error_type = "no_scan_store"
    what = "this server keeps no state folder for uploaded scans"


class Compiling(ApiError):
    """The planner's kernels are compiling (the install's ``ff3d compile`` was skipped):
    no plan is made until they are; answered at once with ``Retry-After``."""

    status_code = 503
    error_type = "compiling"
    what = "the planner's kernels are compiling (once after an install): retry later"

    def __init__(self, loc: Sequence[str | int], msg: str, retry_after_s: int):
        super().__init__(loc, f"{msg}; retry in {retry_after_s} s")
        self.retry_after_s = retry_after_s
        self.headers["Retry-After"] = str(retry_after_s)


class Cancelled(ApiError):
    """The plan was cancelled before it ran (the server is shutting down)."""

    status_code = 503
    error_type = "cancelled"
    what = "the plan was cancelled (the server is stopping)"


def named_scene_file(name: str, loc: Sequence[str | int]) -> Path:
    """The file of a scene name in ``scenes/``; an unknown name is a 404 and a name that
    leaves the folder a 400, both at ``loc`` (decided by the engine error's kind)."""
    from ff3d.data import scene_file

    try:
        return scene_file(name)
    except NotFound as e:
        raise NotFoundError(loc, str(e)) from None
    except Escapes as e:
        raise PathRefused(loc, str(e)) from None


def error_responses(*kinds: type[ApiError]) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for these kinds of error (kinds sharing a code share an
    entry)."""
    out: dict[int | str, dict[str, Any]] = {}
    for k in kinds:
        out[k.status_code] = {"model": ErrorResponse, "description": k.what}
    return out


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
