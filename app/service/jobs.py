"""Batches and jobs: many plans fed into the pool a few at a time, in request order.

:class:`BatchRun` feeds a batch into the pool's batch lane (at most ``workers`` batch
items at a time over every batch, so a single ``POST /plan`` never waits behind a whole
batch), keeps the results in request order and isolates every item's failure.
``POST /plans`` waits for one (at most ``FF3D_API_MAX_BATCHES`` at once:
:class:`BatchGate`); ``POST /jobs`` leaves it running in the :class:`JobStore`, with
progress and cancel.

Jobs live in SQLite (:class:`JobDB`, WAL), not only in memory: each item's result is
written as it finishes, so a restart (a crash, SIGKILL, a power cut after the last
checkpoint aside) keeps every finished result retrievable by the job's id. A job that
was queued or running when its server stopped is ``interrupted`` when the server starts
again: its finished items keep their results, the others are reported as not run
(``cancelled`` items), and its ``message`` says so; it is not re-run (a plan asked for
hours ago may no longer be wanted; send the rest again). Finished jobs expire
``FF3D_API_JOB_TTL_S`` after they finished, and the oldest go first beyond
``FF3D_API_KEEP_JOBS`` jobs or ``FF3D_API_KEEP_BYTES`` bytes of results.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any, Protocol

from pydantic import ValidationError

from app.service.errors import LimitExceeded, TooManyBatches, TooManyJobs, validation_detail
from app.service.job_db import JobDB, status_dict
from app.service.planning import ItemResult
from app.service.pool import PlanPool, result_of
from app.service.schemas import JobState, PlanRequest, batch_json
from ff3d.errors import log_bug

log = logging.getLogger("ff3d.api")

Item = Mapping[str, Any] | ItemResult


def batch_items(raw: Sequence[Any], max_batch: int) -> list[Item]:
    """A batch's items, each validated on its own: a worker request, or the 422 result
    of an item that is not a valid ``POST /plan`` body.

    Raises:
        LimitExceeded: more than ``max_batch`` items.
    """
    if len(raw) > max_batch:
        raise LimitExceeded(
            ["body", "items"],
            f"{len(raw)} plans; this server takes at most {max_batch} per batch "
            "(FF3D_API_MAX_BATCH)",
        )
    out: list[Item] = []
    for item in raw:
        try:
            out.append(PlanRequest.model_validate(item, from_attributes=True).as_item())
        except ValidationError as e:
            detail = validation_detail(e.errors(), ("body",))
            out.append(ItemResult(422, json.dumps({"detail": detail}).encode()))
    return out


class BatchSink(Protocol):
    """Where a batch's progress goes as it happens (the job store's database)."""

    def started(self, run: BatchRun) -> None: ...
    def item_done(self, run: BatchRun, index: int, result: ItemResult) -> None: ...
    def finished(self, run: BatchRun) -> None: ...


class BatchRun:
    """A batch of plans fed into the pool, at most ``in_flight`` at a time (and at most
    the pool's batch lane over every batch), results in request order. ``items`` are
    worker requests, or an :class:`ItemResult` already (an item that failed
    validation). With a ``sink``, each result goes there as it finishes and only its
    status code stays in memory."""

    def __init__(
        self,
        pool: PlanPool,
        items: Sequence[Item],
        *,
        in_flight: int | None = None,
        sink: BatchSink | None = None,
    ):
        self.id = uuid.uuid4().hex
        self.total = len(items)
        self.results: list[ItemResult | None] = [
            it if isinstance(it, ItemResult) else None for it in items
        ]
        self.state: JobState = "queued"
        self.message: str | None = None
        self.created_at = time.time()
        self.started_at: float | None = None
        self.finished_at: float | None = None
        self.finished: Future[BatchRun] = Future()
        self._pool = pool
        self._sink = sink
        self._items: list[Item] | None = list(items)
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

    def status(self) -> dict[str, Any]:
        """The job's :class:`~app.service.schemas.JobStatus`. It says ``done`` and gives
        ``finished_at`` only once :attr:`is_finished` (its result can then be read),
        never while the end is still being recorded."""
        final = self.is_finished
        return status_dict(
            id=self.id,
            state=self.state if final or self.state != "done" else "running",
            total=self.total,
            done=self.done,
            succeeded=self.succeeded,
            cancelled=self.cancelled,
            created_at=self.created_at,
            started_at=self.started_at,
            finished_at=self.finished_at if final else None,
            message=self.message,
        )

    def result_json(self) -> bytes:
        """The :class:`~app.service.schemas.BatchResponse` (a run without a sink only: with
        one, the results are in the sink)."""
        return batch_json(self.results)

    # -- running -------------------------------------------------------------------------
    def start(self) -> BatchRun:
        threading.Thread(target=self._feed, name=f"ff3d-batch-{self.id[:8]}", daemon=True).start()
        return self

    def _slot(self) -> bool:
        """Wait for room: fewer than ``in_flight`` of ours running, and a turn in the
        pool's batch lane. False once cancelled."""
        with self._cond:
            while len(self._running) >= self._in_flight and not self._cancel.is_set():
                self._cond.wait()
        return self._pool.batch_slot(self._cancel)

    def _feed(self) -> None:
        with self._cond:
            if self.state == "queued":
                self.state = "running"
            self.started_at = time.time()
        self._tell("started")
        for i, item in enumerate(self._items or []):
            if isinstance(item, ItemResult):
                continue
            if not self._slot():
                break
            with self._cond:
                if self._cancel.is_set():
                    self._pool.end_batch_slot()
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
        self._tell("finished")
        self.finished.set_result(self)

    def _item_done(self, i: int, fut: Future[ItemResult]) -> None:
        self._pool.end_batch_slot()
        res = result_of(fut)
        if res is not None and self._sink is not None:
            self._tell("item_done", i, res)
            res = ItemResult(res.status_code, b"")  # the body is in the sink
        with self._cond:
            self.results[i] = res
            self._running.pop(i, None)
            self._cond.notify_all()

    def _tell(self, what: str, *args: Any) -> None:
        """Call the sink's ``what``; a failing sink is logged and never stops the run."""
        if self._sink is None:
            return
        try:
            getattr(self._sink, what)(self, *args)
        except Exception as e:
            log.error("job %s: could not record %s", self.id, what)
            log_bug(e, log)

    def cancel(self, state: JobState = "cancelled", message: str | None = None) -> None:
        """Cancel what has not started; what runs finishes (its result is kept). The job
        ends ``state`` (``interrupted`` when the server stops), with ``message``."""
        with self._cond:
            if self.finished.done():
                return
            self._cancel.set()
            self.state = state
            self.message = message
            running = list(self._running.values())
            self._cond.notify_all()
        for f in running:
            f.cancel()  # succeeds for items still queued in the pool

    def wait(self, timeout: float | None = None) -> BatchRun:
        return self.finished.result(timeout)


class BatchGate:
    """At most ``max_batches`` batches (``POST /plans``) at once; the next is refused
    with a ``Retry-After`` instead of waiting behind them."""

    def __init__(self, pool: PlanPool, max_batches: int):
        self.pool = pool
        self.max_batches = max(1, int(max_batches))
        self._runs: set[BatchRun] = set()
        self._lock = threading.Lock()

    def start(self, items: Sequence[Item]) -> BatchRun:
        """Start a batch.

        Raises:
            TooManyBatches: ``max_batches`` are being answered.
        """
        with self._lock:
            if len(self._runs) >= self.max_batches:
                left = sum(r.total - r.done for r in self._runs)
                raise TooManyBatches(
                    ["body", "items"],
                    f"{len(self._runs)} batches are being planned; this server answers at "
                    f"most {self.max_batches} at once (FF3D_API_MAX_BATCHES)",
                    self.pool.retry_after_s(left // len(self._runs) + 1),
                )
            run = BatchRun(self.pool, items)
            self._runs.add(run)
        run.finished.add_done_callback(lambda _: self._end(run))
        return run.start()

    def _end(self, run: BatchRun) -> None:
        with self._lock:
            self._runs.discard(run)


class StoredJob:
    """A finished job, as its database row says (the routes' view of any job)."""

    def __init__(self, status: dict[str, Any]):
        self._status = status
        self.id: str = status["id"]
        self.state: JobState = status["status"]
        self.total: int = status["total"]
        self.done: int = status["done"]
        self.is_finished = status["finished_at"] is not None

    def status(self) -> dict[str, Any]:
        return self._status

    def cancel(self, state: JobState = "cancelled", message: str | None = None) -> None:
        """A finished job stays as it finished."""


class JobStore:
    """Jobs: at most ``max_jobs`` queued or running (in memory, their results written to
    the database as they finish), every finished one in the database until it expires.

    Args:
        pool: the planning workers.
        db: the jobs database (:class:`JobDB`).
        max_jobs: jobs queued or running at once.
        ttl_s, keep_jobs, keep_bytes: the expiry rule of finished jobs.
    """

    def __init__(
        self,
        pool: PlanPool,
        db: JobDB,
        *,
        max_jobs: int = 64,
        ttl_s: float = 7 * 24 * 3600,
        keep_jobs: int = 1000,
        keep_bytes: int = 1024**3,
    ):
        self.pool = pool
        self.db = db
        self.max_jobs = max(1, int(max_jobs))
        self.ttl_s, self.keep_jobs, self.keep_bytes = float(ttl_s), keep_jobs, keep_bytes
        self._active: dict[str, BatchRun] = {}
        self._lock = threading.Lock()

    def recover(self) -> int:
        """At start: mark the jobs a previous server left unfinished ``interrupted``, and
        drop the expired ones. Returns how many were interrupted."""
        n = self.db.interrupt_unfinished(time.time())
        if n:
            log.warning("ff3d API: %d job(s) left unfinished by the last run: interrupted", n)
        self.prune()
        return n

    def prune(self) -> int:
        return self.db.prune(time.time(), self.ttl_s, self.keep_jobs, self.keep_bytes)

    @property
    def expiry(self) -> str:
        """The expiry rule in words (for a 404)."""
        return (
            f"finished jobs are kept {self.ttl_s / 3600:g} h (FF3D_API_JOB_TTL_S), at most "
            f"{self.keep_jobs} of them (FF3D_API_KEEP_JOBS) and {self.keep_bytes} bytes of "
            "results (FF3D_API_KEEP_BYTES)"
        )

    def create(
        self, items: Sequence[Item], *, make: Callable[..., BatchRun] = BatchRun
    ) -> BatchRun:
        """Start a job (recorded in the database before this returns); ``make`` builds
        it (``make(pool, items, sink=store)``: a batch of plans, or a stations job).

        Raises:
            TooManyJobs: ``max_jobs`` jobs are queued or running.
        """
        with self._lock:
            if len(self._active) >= self.max_jobs:
                fewest = min(j.total - j.done for j in self._active.values())
                raise TooManyJobs(
                    [],
                    f"{len(self._active)} jobs are queued or running; this server runs at "
                    f"most {self.max_jobs} (FF3D_API_MAX_JOBS): wait for one to finish or "
                    "cancel one (DELETE /jobs/{id})",
                    self.pool.retry_after_s(fewest * len(self._active)),
                )
            job = make(self.pool, items, sink=self)
            self.db.insert_job(job.id, job.total, job.created_at, job.results)
            job.results = [
                None if r is None else ItemResult(r.status_code, b"") for r in job.results
            ]
            self._active[job.id] = job
        return job.start()

    def get(self, job_id: str) -> BatchRun | StoredJob | None:
        with self._lock:
            job = self._active.get(job_id)
        if job is not None:
            return job
        status = self.db.status(job_id)
        return None if status is None else StoredJob(status)

    def result_json(self, job_id: str) -> bytes | None:
        """A finished job's :class:`~app.service.schemas.BatchResponse`, from the database."""
        items = self.db.results(job_id)
        return None if items is None else batch_json(items)

    def cancel_all(self, message: str) -> None:
        """The server stops: every job queued or running ends ``interrupted`` (its items
        not started are not run; :meth:`wait_all` once the pool has stopped)."""
        for j in self._running_jobs():
            j.cancel("interrupted", message)

    def wait_all(self, timeout_s: float) -> None:
        """Wait until every job has recorded its end (at most ``timeout_s`` in all)."""
        deadline = time.monotonic() + timeout_s
        for j in self._running_jobs():
            try:
                j.finished.result(timeout=max(0.0, deadline - time.monotonic()))
            except FutureTimeout:
                log.warning("job %s did not record its end in time", j.id)

    def _running_jobs(self) -> list[BatchRun]:
        with self._lock:
            return list(self._active.values())

    # -- BatchSink: the database follows every job -----------------------------------------
    def started(self, run: BatchRun) -> None:
        self.db.set_started(run.id, run.started_at or time.time())

    def item_done(self, run: BatchRun, index: int, result: ItemResult) -> None:
        self.db.put_item(run.id, index, result)

    def finished(self, run: BatchRun) -> None:
        try:
            self.db.finish(run.id, run.state, run.finished_at or time.time(), run.message)
        finally:
            with self._lock:
                self._active.pop(run.id, None)
        self.prune()
