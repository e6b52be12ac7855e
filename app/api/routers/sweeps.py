"""``/sweeps``: a parameter sweep as a background job (``POST``), its progress
(``GET``), its table (``GET .../table``: JSON, CSV or Parquet), figure and best plans,
a kept plan, and cancel (``DELETE``).

The body is a sweep file as JSON (docs/sweeps.md): ``scenes`` are names in ``scenes/``
or inline scene documents (this server reads no other file), ``grid`` and
``random.ranges`` are dotted paths into the scene. Plans run on the API's own planning
pool, in its batch lane (so single plans are never starved), or on Ray when the server
was started with ``--ray ADDR`` (``FF3D_API_RAY``; ``local`` for Ray on this machine).
Each plan is checked against this server's limits like ``POST /plan``; a plan that fails
is a row of the table, never a failed sweep.

The sweep machinery (:mod:`app.service.sweeps`) is imported when a sweep is first asked for, not
with this module: it plans through :mod:`app.service.planning`, and importing it while the
API package is still being imported would go round in a circle.
"""

from __future__ import annotations

import asyncio
import os
import threading
from collections.abc import Mapping
from typing import TYPE_CHECKING, Annotated, Any, Literal

from fastapi import APIRouter, Body, Depends, Query, Request, Response
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import PoolDep, SettingsDep
from app.api.json_body import StrictJsonRoute
from app.api.links import id_links, with_links
from app.service.errors import (
    ApiError,
    InvalidInput,
    LimitExceeded,
    NotFoundError,
    TooManyJobs,
    error_responses,
)

if TYPE_CHECKING:
    from app.service.sweeps.backends import Backend, RayBackend
    from app.service.sweeps.jobs import SweepJob, SweepStore

#: The Ray cluster ``POST /sweeps`` runs on (``local``: Ray on this machine); unset: the
#: API's planning pool. ``ff3d api --ray ADDR`` sets it.
RAY_ENV = "FF3D_API_RAY"
#: Plans per sweep at most, and plans kept per sweep at most (``keep_plans``).
MAX_PLANS_ENV = "FF3D_API_MAX_SWEEP_PLANS"
DEFAULT_MAX_PLANS = 4096
MAX_KEPT_PLANS = 256

#: What the id of a new sweep is for.
SWEEP_LINKS = id_links(
    "sweep_id",
    {
        "GetSweep": ("/sweeps/{sweep_id}", "get"),
        "GetSweepTable": ("/sweeps/{sweep_id}/table", "get"),
        "GetSweepFigure": ("/sweeps/{sweep_id}/figure", "get"),
        "GetSweepBest": ("/sweeps/{sweep_id}/best", "get"),
        "GetSweepPlan": ("/sweeps/{sweep_id}/plans/{index}", "get"),
        "CancelSweep": ("/sweeps/{sweep_id}", "delete"),
    },
)

router = APIRouter(
    route_class=StrictJsonRoute,
    prefix="/sweeps",
    tags=["sweeps"],
    responses=error_responses(ApiError),
)


class RandomBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    samples: int = Field(0, ge=0, description="random draws (crossed with the grid)")
    seed: int = Field(0, ge=0, description="numpy's default_rng seed")
    ranges: dict[str, list[float]] = Field(
        default_factory=dict, description="dotted key -> [lo, hi], drawn uniformly"
    )


class SweepBody(BaseModel):
    """A sweep file as JSON (docs/sweeps.md)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "example": {
                "scenes": ["case2_wall"],
                "grid": {"planner.speed_mps": [0.02, 0.03, 0.04], "stream.length_m": [0.35, 0.4]},
            }
        },
    )
    name: str | None = None
    description: str | None = None
    scenes: list[str | dict[str, Any]] = Field(
        description="names in scenes/ or inline scene documents"
    )
    grid: dict[str, list[Any]] | None = Field(
        None, description="dotted key (`planner.speed_mps`, `fields[1].kf`) -> its values"
    )
    random: RandomBody | None = None
    keep_plans: bool = Field(False, description="keep every plan (GET /sweeps/{id}/plans/{i})")
    verify: bool = Field(True, description="the exact check (clearance, collisions)")
    figures: list[str] | None = Field(None, description="summary names to draw")


class SweepStatus(BaseModel):
    id: str
    name: str
    backend: str
    state: Literal["queued", "running", "done", "cancelled"]
    total: int
    done: int
    failed: int
    cancelled: int
    elapsed_s: float
    rate_per_s: float
    eta_s: float | None
    keys: list[str]
    scenes: list[str]
    keep_plans: bool
    error: str | None


class SweepTable(BaseModel):
    columns: list[str]
    keys: list[str]
    rows: list[list[Any]]


# ---------------------------------------------------------------------------------------
# what the endpoints need


_ray_lock = threading.Lock()


def _store(request: Request) -> SweepStore:
    from app.service.sweeps.jobs import SweepStore

    state = request.app.state
    with _ray_lock:
        if getattr(state, "sweeps", None) is None:
            state.sweeps = SweepStore()
    store: SweepStore = state.sweeps
    return store


def _ray_backend(request: Request, address: str) -> RayBackend:
    """The server's one Ray connection, made at its first sweep."""
    from app.service.sweeps.backends import RayBackend

    state = request.app.state
    settings = state.settings
    with _ray_lock:
        if getattr(state, "sweep_ray", None) is None:
            state.sweep_ray = RayBackend(address, limits=settings.plan_limits())
        backend: RayBackend = state.sweep_ray
    return backend


StoreDep = Annotated[Any, Depends(_store)]


def _job(sweep_id: str, store: StoreDep) -> SweepJob:
    job = store.get(sweep_id)
    if job is None:
        raise NotFoundError(
            ["path", "sweep_id"], f"no sweep {sweep_id!r}: never started here, or pruned"
        )
    return job


JobDep = Annotated[Any, Depends(_job)]


def _read_scene(entry: Any, i: int) -> tuple[Mapping[str, Any], str, Any]:
    from app.service.planning import read_named_scene
    from ff3d.data import scenes_dir

    if isinstance(entry, str):
        try:
            doc, _, folder = read_named_scene(entry)
        except ApiError as e:
            e.loc = ["body", "scenes", i]
            raise
        return doc, entry, folder
    if not isinstance(entry, Mapping):
        from app.service.sweeps.spec import SweepError

        raise SweepError(f"scenes[{i}]", "expected a scene name or a scene document")
    name = entry.get("name")
    return entry, name if isinstance(name, str) and name else f"scenes[{i}]", scenes_dir()


def _loc(field: str) -> list[str | int]:
    """``grid.planner.speed`` -> ``["body", "grid", "planner.speed"]``: a swept key is
    one name of the body."""
    head, _, rest = field.partition(".")
    if head in ("grid",) and rest:
        return ["body", head, rest]
    if head == "random" and rest.startswith("ranges.") and len(rest) > 7:
        return ["body", "random", "ranges", rest[7:]]
    from app.service.overrides import field_loc

    return ["body", *field_loc(field)] if field else ["body"]


def _max_plans() -> int:
    raw = os.environ.get(MAX_PLANS_ENV, "").strip()
    return int(raw) if raw.isdigit() and int(raw) > 0 else DEFAULT_MAX_PLANS


def _start(body: SweepBody, request: Request, store: SweepStore, pool: Any) -> SweepJob:
    from app.service.sweeps.backends import ApiPoolBackend
    from app.service.sweeps.jobs import SweepJob
    from app.service.sweeps.spec import SweepError, sweep_from_dict

    if store.running() >= store.max_running:
        raise TooManyJobs([], f"{store.max_running} sweeps are running; wait for one to finish", 30)
    try:
        sweep = sweep_from_dict(
            body.model_dump(exclude_none=True),
            _read_scene,
            source="request",
            max_plans=_max_plans(),
        )
    except SweepError as e:
        kind = LimitExceeded if "a sweep runs at most" in e.message else InvalidInput
        raise kind(_loc(e.field), e.message) from None
    if sweep.keep_plans and sweep.n_plans > MAX_KEPT_PLANS:
        raise LimitExceeded(
            ["body", "keep_plans"],
            f"{sweep.n_plans} plans to keep; this server keeps at most {MAX_KEPT_PLANS} "
            "per sweep (run it with `ff3d sweep` to keep more)",
        )
    address = os.environ.get(RAY_ENV, "").strip()

    def backend(cancel: threading.Event) -> Backend:
        return _ray_backend(request, address) if address else ApiPoolBackend(pool, cancel)

    return store.add(SweepJob(sweep, backend))


# ---------------------------------------------------------------------------------------
# endpoints


@router.post(
    "",
    status_code=202,
    summary="Start a sweep in the background; poll GET /sweeps/{id}",
    response_model=SweepStatus,
    responses={
        **with_links({}, 202, SWEEP_LINKS, "The sweep was started"),
        **error_responses(InvalidInput, NotFoundError, TooManyJobs),
    },
)
async def post_sweep(
    body: Annotated[SweepBody, Body()],
    request: Request,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
) -> dict[str, Any]:
    job = await asyncio.to_thread(_start, body, request, store, pool)
    return job.status()


@router.get("/{sweep_id}", summary="A sweep's progress", response_model=SweepStatus)
async def get_sweep(job: JobDep) -> dict[str, Any]:
    return job.status()


@router.get(
    "/{sweep_id}/table",
    summary="The sweep's table so far: one row per plan (JSON, CSV or Parquet)",
    response_model=SweepTable,
)
async def get_table(
    job: JobDep, format: Annotated[Literal["json", "csv", "parquet"], Query()] = "json"
) -> Any:
    from app.service.sweeps.results import csv_bytes, have_pyarrow, parquet_bytes

    table = job.table()
    if format == "csv":
        return Response(csv_bytes(table), media_type="text/csv")
    if format == "parquet":
        if not have_pyarrow():
            raise InvalidInput(
                ["query", "format"], "this server has no pyarrow: ask for csv or json"
            )
        body = await asyncio.to_thread(parquet_bytes, table)
        return Response(body, media_type="application/vnd.apache.parquet")
    return table.as_json()


@router.get("/{sweep_id}/figure", summary="Each summary figure against each swept key (PNG)")
async def get_figure(job: JobDep) -> Response:
    png = await asyncio.to_thread(job.figure)
    if png is None:
        raise NotFoundError(["path", "sweep_id"], "no figure: no plan has a value to draw yet")
    return Response(png, media_type="image/png")


@router.get("/{sweep_id}/best", summary="The best plans by clearance, cycle time... (Markdown)")
async def get_best(job: JobDep) -> Response:
    return Response(job.best(), media_type="text/markdown")


@router.get("/{sweep_id}/plans/{index}", summary="A kept plan (keep_plans), as POST /plan")
async def get_plan(job: JobDep, index: int) -> Response:
    plan = job.plans.get(index)
    if plan is None:
        why = "the sweep keeps no plans" if not job.sweep.keep_plans else "not planned (yet)"
        raise NotFoundError(["path", "index"], f"no plan {index} of sweep {job.id}: {why}")
    return Response(plan, media_type="application/json")


@router.delete(
    "/{sweep_id}", summary="Cancel a sweep: finished rows stay", response_model=SweepStatus
)
async def delete_sweep(job: JobDep) -> dict[str, Any]:
    job.cancel()
    await asyncio.to_thread(job.wait, 10.0)
    return job.status()
