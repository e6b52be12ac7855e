"""Planning off the event loop: one plan per worker process, batches in request order,
long batches as jobs with progress and cancel.

:func:`plan_item` is what a worker runs for one ``POST /plan`` body: it resolves the
scene (a name in ``scenes/`` or an inline document, whose mesh files may only come from
``scenes/``), applies the overrides onto the document, validates it with the engine's
own checks, applies the API's limits, plans and returns the response as JSON bytes with
its status code. Every input problem comes back as an :class:`ItemResult` with a 4xx
code and a detail naming the field; nothing raises out of a worker.

:class:`PlanPool` is a process pool over all cores (``spawn``: safe beside the viser
and uvicorn threads). Each worker warms up in its initializer by planning a tiny scene,
so the numba kernels (cached on disk) and every import are loaded before the first
request. :class:`BatchRun` feeds a batch into the pool a few items at a time (so a
single ``POST /plan`` never waits behind a whole batch), keeps results in request order
and isolates every item's failure. :class:`JobStore` keeps a bounded number of them.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.util
import io
import json
import logging
import multiprocessing
import os
import re
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

from app.schemas import error_body

log = logging.getLogger("ff3d.api")

Loc = list[str | int]


@dataclass(frozen=True, kw_only=True)
class PlanLimits:
    """What one plan may ask for (the API's configurable limits; see ``docs/api.md``).

    Attributes:
        max_steps: planner steps per plan (path length / (speed * dt) + 1).
        max_waypoints: path waypoints per plan.
        max_mesh_faces: triangles over all of a scene's obstacle meshes.
    """

    max_steps: int = 20_000
    max_waypoints: int = 1_000
    max_mesh_faces: int = 200_000


class ItemResult(NamedTuple):
    """One plan's answer: the HTTP status and the JSON body (the plan, or
    ``{"detail": [...]}`` for an error)."""

    status_code: int
    body: bytes

    @staticmethod
    def error(status_code: int, loc: Loc, msg: str, type: str) -> ItemResult:
        return ItemResult(status_code, json.dumps(error_body(loc, msg, type)).encode())


class ItemError(Exception):
    """An input problem found while preparing a plan (becomes an :class:`ItemResult`)."""

    def __init__(self, status_code: int, loc: Loc, msg: str, type: str):
        super().__init__(msg)
        self.result = ItemResult.error(status_code, loc, msg, type)


def verify_available() -> bool:
    """Whether the exact clearance check (``ff3d.verify``) is installed."""
    return importlib.util.find_spec("ff3d.verify") is not None


# ---------------------------------------------------------------------------------------
# one plan (runs in a worker)

_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def field_loc(field: str) -> Loc:
    """A scene field's dotted path as a ``loc`` list: ``obstacles[2].box.size[1]`` ->
    ``["obstacles", 2, "box", "size", 1]``."""
    return [int(i) if i else name for name, i in _TOKEN.findall(field)]


@dataclass
class _Overrides:
    """What the request changed, to point an engine error at the request's own field."""

    planner: frozenset[str] = frozenset()
    stream: frozenset[str] = frozenset()
    fields: Mapping[str, frozenset[str]] = dataclasses.field(default_factory=dict)
    field_names: Sequence[Any] = ()
    waypoints: bool = False

    def loc(self, field: str) -> Loc:
        t = field_loc(field)
        if len(t) >= 2 and t[0] in ("planner", "stream"):
            if t[1] in (self.planner if t[0] == "planner" else self.stream):
                return ["body", "parameters", *t]
        if len(t) >= 3 and t[0] == "fields" and isinstance(t[1], int):
            name = self.field_names[t[1]] if t[1] < len(self.field_names) else None
            if isinstance(name, str) and t[2] in self.fields.get(name, ()):
                return ["body", "parameters", "fields", name, *t[2:]]
        if self.waypoints and t[:2] == ["path", "waypoints"]:
            return ["body", "waypoints", *t[2:]]
        return ["body", "scene", *t]


def _default_field_docs() -> list[dict[str, Any]]:
    from ff3d.scene import Scene, scene_to_dict

    fields: list[dict[str, Any]] = scene_to_dict(Scene(name="defaults"))["fields"]
    return fields


def apply_overrides(
    doc: Mapping[str, Any],
    waypoints: list[Any] | None,
    parameters: Mapping[str, Any] | None,
) -> tuple[dict[str, Any], _Overrides]:
    """The scene document with the request's waypoints and parameters applied (a new
    dict; ``doc`` is not changed). Ranges are left to the engine's validation."""
    out = dict(doc)
    ov = _Overrides()
    params = dict(parameters or {})
    for group in ("planner", "stream"):
        values = {k: v for k, v in (params.get(group) or {}).items() if v is not None}
        base = out.get(group)
        if values and (base is None or isinstance(base, Mapping)):
            out[group] = {**(base or {}), **values}
            setattr(ov, group, frozenset(values))
    by_name = {
        n: {k: v for k, v in f.items() if v is not None}
        for n, f in (params.get("fields") or {}).items()
    }
    raw = out.get("fields") if "fields" in out else _default_field_docs()
    if isinstance(raw, list):
        ov.field_names = [f.get("name") if isinstance(f, Mapping) else None for f in raw]
    if by_name and isinstance(raw, list):
        for name in by_name:
            if name not in ov.field_names:
                known = ", ".join(str(n) for n in ov.field_names)
                raise ItemError(
                    422,
                    ["body", "parameters", "fields", name],
                    f"the scene has no protected link named {name!r}; fields: {known}",
                    "invalid_parameter",
                )
        out["fields"] = [
            {**f, **by_name[f["name"]]}
            if isinstance(f, Mapping) and f.get("name") in by_name
            else f
            for f in raw
        ]
        ov.fields = {n: frozenset(v) for n, v in by_name.items()}
    if waypoints is not None:
        path = out.get("path")
        if path is None:
            raise ItemError(
                422,
                ["body", "waypoints"],
                "the scene has no path to put these waypoints on (give the scene a "
                "path with a work surface: path.surface)",
                "invalid_parameter",
            )
        if isinstance(path, Mapping):
            out["path"] = {**path, "waypoints": waypoints}
            ov.waypoints = True
    return out, ov


@functools.lru_cache(maxsize=32)
def _scene_doc_cached(path: str, mtime_ns: int) -> Any:
    import yaml

    # never mutated: apply_overrides copies what it changes
    return yaml.safe_load(Path(path).read_text())


def _read_named_scene(name: str) -> tuple[dict[str, Any], str, Path]:
    """The document of a scene in ``scenes/``, its source label and folder."""
    import yaml

    from ff3d.data import data_root, scene_file
    from ff3d.errors import DataPathError, NotFound

    try:
        path = scene_file(name)
    except DataPathError as e:
        missing = isinstance(e, NotFound)
        raise ItemError(
            404 if missing else 400,
            ["body", "scene"],
            str(e),
            "not_found" if missing else "path_refused",
        ) from None
    label = path.relative_to(data_root()).as_posix()
    try:
        doc = _scene_doc_cached(str(path), path.stat().st_mtime_ns)
    except (OSError, yaml.YAMLError) as e:
        raise ItemError(
            422, ["body", "scene"], f"{label}: cannot read: {e}", "invalid_scene"
        ) from None
    if not isinstance(doc, dict):
        raise ItemError(422, ["body", "scene"], f"{label}: not a scene document", "invalid_scene")
    return doc, label, path.parent


def _check_waypoint_count(doc: Mapping[str, Any], ov: _Overrides, limits: PlanLimits) -> None:
    path = doc.get("path")
    wps = path.get("waypoints") if isinstance(path, Mapping) else None
    if isinstance(wps, list) and len(wps) > limits.max_waypoints:
        raise ItemError(
            422,
            ["body", "waypoints"] if ov.waypoints else ["body", "scene", "path", "waypoints"],
            f"{len(wps)} waypoints; this server plans at most {limits.max_waypoints} "
            "(FF3D_API_MAX_WAYPOINTS)",
            "limit_exceeded",
        )


def _check_mesh_faces(scene: Any, limits: PlanLimits) -> None:
    """Count the obstacles' triangles before any BVH of an inline mesh is built."""
    import trimesh

    from ff3d.scene import obstacle_mesh

    total = 0
    for i, o in enumerate(scene.obstacles):
        if o.mesh_data is not None:
            try:
                m = trimesh.load(io.BytesIO(o.mesh_data), file_type=o.mesh_format, force="mesh")
                n = len(getattr(m, "faces", ()))
            except Exception:  # unreadable: the engine says why when it builds the geometry
                continue
        else:
            n = len(obstacle_mesh(o, scene.base_dir, f"obstacles[{i}].mesh")[0].faces)
        total += n
        if total > limits.max_mesh_faces:
            where: Loc = ["body", "scene", "obstacles", i]
            if o.shape == "mesh":
                where += ["mesh", "data" if o.mesh_data is not None else "file"]
            raise ItemError(
                422,
                where,
                f"obstacle {o.name!r} has {n} triangles, {total} so far in the scene; this "
                f"server plans scenes of at most {limits.max_mesh_faces} "
                "(FF3D_API_MAX_MESH_FACES)",
                "limit_exceeded",
            )


def _plan_body(request: Mapping[str, Any], limits: PlanLimits) -> bytes:
    from app.schemas import plan_json
    from ff3d.data import scenes_dir
    from ff3d.errors import PlanError, SceneError
    from ff3d.planner import plan, prepare
    from ff3d.scene import scene_from_dict

    scene_arg = request["scene"]
    if isinstance(scene_arg, str):
        doc, source, base = _read_named_scene(scene_arg)
    else:
        doc, source, base = scene_arg, "request", scenes_dir()
    doc, ov = apply_overrides(doc, request.get("waypoints"), request.get("parameters"))
    _check_waypoint_count(doc, ov, limits)

    def scene_error(e: SceneError) -> ItemError:
        loc = ov.loc(e.field)
        named = isinstance(scene_arg, str) and loc[1] == "scene"
        return ItemError(
            422, loc, f"{source}: {e.message}" if named else e.message, "invalid_scene"
        )

    try:
        scene = scene_from_dict(doc, source=source, base_dir=base)
        _check_mesh_faces(scene, limits)
        prep = prepare(scene)
    except SceneError as e:
        raise scene_error(e) from None
    except PlanError as e:
        raise ItemError(422, ["body", "scene", "path"], str(e), "invalid_scene") from None
    n = prep.path.n_steps(scene.planner.speed_mps, scene.planner.dt_s)
    if n > limits.max_steps:
        raise ItemError(
            422,
            ["body", "waypoints"] if ov.waypoints else ["body", "scene", "path"],
            f"the path needs {n} steps ({prep.path.length_m:.3f} m at "
            f"{scene.planner.speed_mps:g} m/s, dt {scene.planner.dt_s:g} s); this server "
            f"plans at most {limits.max_steps} steps per plan (FF3D_API_MAX_STEPS): "
            "raise the speed or dt, or shorten the path",
            "limit_exceeded",
        )
    traj = plan(
        scene, prepared=prep, verify=bool(request.get("verify", True)) and verify_available()
    )
    return plan_json(traj, summary_only=bool(request.get("summary_only", False)))


def plan_item(request: Mapping[str, Any], limits: PlanLimits) -> ItemResult:
    """Plan one request (the validated ``POST /plan`` body as a dict). Never raises: input
    problems are 4xx results naming the field; an unexpected error is a 500 result whose
    message names the exception (the traceback goes to the server log)."""
    try:
        return ItemResult(200, _plan_body(request, limits))
    except ItemError as e:
        return e.result
    except Exception as e:
        log.exception("plan failed")
        return ItemResult.error(
            500, [], f"internal error while planning: {type(e).__name__}: {e}", "internal_error"
        )


# ---------------------------------------------------------------------------------------
# the pool

#: A small scene that runs every part of a plan (imports, kernels, verification, JSON).
WARM_UP_SCENE: dict[str, Any] = {
    "format": "ff3d-scene/1",
    "name": "warm-up",
    "robot": {"base": {"xyz": [0.0, 0.0, 2.0]}, "home": [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]},
    "stream": {"length": 0.3},
    "obstacles": [
        {
            "name": "ceiling",
            "box": {"size": [3.0, 3.0, 0.2]},
            "pose": {"xyz": [0.3, 0.0, 3.07]},
            "work_surface": True,
        },
        {
            "name": "duct",
            "cylinder": {"radius": 0.12, "length": 3.0},
            "pose": {"xyz": [0.3, -0.45, 2.8], "rpy": [0.0, 1.5708, 0.0]},
        },
    ],
    "path": {"surface": "ceiling", "waypoints": [[0.25, -0.05, 2.97], [0.25, 0.05, 2.97]]},
}


def _warm_worker() -> None:
    t0 = time.perf_counter()
    r = plan_item({"scene": WARM_UP_SCENE}, PlanLimits())
    if r.status_code != 200:
        log.warning("worker warm-up plan failed: %s", r.body[:500])
    log.debug("worker %d warm in %.2f s", os.getpid(), time.perf_counter() - t0)


def _ping() -> int:
    time.sleep(0.02)
    return os.getpid()


class PlanPool:
    """A process pool of planning workers; a worker that dies is replaced."""

    def __init__(self, workers: int, limits: PlanLimits):
        self.workers = max(1, int(workers))
        self.limits = limits
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self.ready = False

    def _make(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_warm_worker,
        )

    def _get(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._executor is None:
                self._executor = self._make()
            return self._executor

    def start(self, timeout_s: float = 120.0) -> None:
        """Start every worker and wait until each has warmed up (blocking)."""
        ex = self._get()
        seen: set[int] = set()
        deadline = time.monotonic() + timeout_s
        while len(seen) < self.workers and time.monotonic() < deadline:
            seen.update(f.result() for f in [ex.submit(_ping) for _ in range(self.workers)])
        self.ready = len(seen) >= self.workers

    def submit(self, request: Mapping[str, Any]) -> Future[ItemResult]:
        """Plan one request in a worker; the future's result is an :class:`ItemResult`
        (use :func:`result_of` to also turn a dead worker into one)."""
        ex = self._get()
        try:
            return ex.submit(plan_item, request, self.limits)
        except BrokenProcessPool:
            with self._lock:
                if self._executor is ex:
                    log.error("a planning worker died; restarting the pool")
                    ex.shutdown(wait=False, cancel_futures=True)
                    self._executor = self._make()
            return self._get().submit(plan_item, request, self.limits)

    def shutdown(self) -> None:
        with self._lock:
            ex, self._executor = self._executor, None
            self.ready = False
        if ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)


def result_of(fut: Future[ItemResult]) -> ItemResult | None:
    """A finished future's result; ``None`` if it was cancelled; a 500 result if its
    worker died."""
    try:
        return fut.result()
    except CancelledError:
        return None
    except BrokenProcessPool as e:
        return ItemResult.error(
            500, [], f"the planning worker died ({e}); the pool is restarted", "internal_error"
        )
    except Exception as e:  # e.g. a request that cannot be sent to a worker
        log.exception("plan submission failed")
        return ItemResult.error(
            500, [], f"internal error: {type(e).__name__}: {e}", "internal_error"
        )


# ---------------------------------------------------------------------------------------
# batches and jobs

JobState = Literal["queued", "running", "done", "cancelled"]


class BatchRun:
    """A batch of plans fed into the pool, at most ``in_flight`` at a time, results in
    request order. ``items`` are request dicts for :func:`plan_item`, or an
    :class:`ItemResult` already (an item that failed validation)."""

    def __init__(
        self,
        pool: PlanPool,
        items: Sequence[Mapping[str, Any] | ItemResult],
        *,
        in_flight: int | None = None,
    ):
        self.id = uuid.uuid4().hex
        self.total = len(items)
        self.results: list[ItemResult | None] = [
            it if isinstance(it, ItemResult) else None for it in items
        ]
        self.state: JobState = "queued"
        self.created_at = time.time()
        self.started_at: float | None = None
        self.finished_at: float | None = None
        self.finished: Future[BatchRun] = Future()
        self._pool = pool
        self._items: list[Mapping[str, Any] | ItemResult] | None = list(items)
        self._in_flight = max(1, in_flight if in_flight is not None else pool.workers)
        self._cond = threading.Condition()
        self._running: dict[int, Future[ItemResult]] = {}
        self._cancel = threading.Event()

    # -- progress ------------------------------------------------------------------------
    @property
    def done(self) -> int:
        return sum(r is not None for r in self.results)

    @property
    def succeeded(self) -> int:
        return sum(r is not None and r.status_code == 200 for r in self.results)

    @property
    def cancelled(self) -> int:
        with self._cond:
            if not self._cancel.is_set():
                return 0
            return self.total - self.done - len(self._running)

    @property
    def is_finished(self) -> bool:
        return self.finished.done()

    # -- running -------------------------------------------------------------------------
    def start(self) -> BatchRun:
        threading.Thread(target=self._feed, name=f"ff3d-batch-{self.id[:8]}", daemon=True).start()
        return self

    def _feed(self) -> None:
        with self._cond:
            if self.state == "queued":
                self.state = "running"
            self.started_at = time.time()
        items = self._items or []
        for i, item in enumerate(items):
            if isinstance(item, ItemResult):
                continue
            with self._cond:
                while len(self._running) >= self._in_flight and not self._cancel.is_set():
                    self._cond.wait()
                if self._cancel.is_set():
                    break
                fut = self._pool.submit(item)
                self._running[i] = fut
            fut.add_done_callback(functools.partial(self._item_done, i))
        with self._cond:
            while self._running:
                self._cond.wait()
            self._items = None
            self.finished_at = time.time()
            if self.state == "running":
                self.state = "done"
        self.finished.set_result(self)

    def _item_done(self, i: int, fut: Future[ItemResult]) -> None:
        res = result_of(fut)
        with self._cond:
            self.results[i] = res
            self._running.pop(i, None)
            self._cond.notify_all()

    def cancel(self) -> None:
        """Cancel what has not started; what runs finishes (its result is kept)."""
        with self._cond:
            if self.finished.done():
                return
            self._cancel.set()
            self.state = "cancelled"
            running = list(self._running.values())
            self._cond.notify_all()
        for f in running:
            f.cancel()  # succeeds for items still queued in the pool

    def wait(self, timeout: float | None = None) -> BatchRun:
        return self.finished.result(timeout)


class TooManyJobs(Exception):
    """The job store is full of unfinished jobs."""


class JobStore:
    """At most ``max_jobs`` jobs; the oldest finished ones make room for new ones."""

    def __init__(self, pool: PlanPool, max_jobs: int):
        self.pool = pool
        self.max_jobs = max(1, int(max_jobs))
        self._jobs: OrderedDict[str, BatchRun] = OrderedDict()
        self._lock = threading.Lock()

    def create(self, items: Sequence[Mapping[str, Any] | ItemResult]) -> BatchRun:
        with self._lock:
            while len(self._jobs) >= self.max_jobs:
                old = next((k for k, j in self._jobs.items() if j.is_finished), None)
                if old is None:
                    raise TooManyJobs(
                        f"{len(self._jobs)} jobs are queued or running; this server keeps at "
                        f"most {self.max_jobs} (FF3D_API_MAX_JOBS): wait for one to finish "
                        "or cancel one (DELETE /jobs/{id})"
                    )
                del self._jobs[old]
            job = BatchRun(self.pool, items)
            self._jobs[job.id] = job
        return job.start()

    def get(self, job_id: str) -> BatchRun | None:
        with self._lock:
            return self._jobs.get(job_id)

    def cancel_all(self) -> None:
        with self._lock:
            jobs = list(self._jobs.values())
        for j in jobs:
            j.cancel()
