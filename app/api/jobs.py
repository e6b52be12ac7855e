"""Batches and jobs: many plans fed into the pool a few at a time, in request order.

:class:`BatchRun` feeds a batch into the pool at most ``in_flight`` items at a time (so a
single ``POST /plan`` never waits behind a whole batch), keeps the results in request
order and isolates every item's failure. ``POST /plans`` waits for one; ``POST /jobs``
leaves it running in a bounded :class:`JobStore`, with progress and cancel.
"""

from __future__ import annotations

import functools
import json
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from typing import Any

from pydantic import ValidationError

from app.api.errors import LimitExceeded, TooManyJobs, validation_detail
from app.api.planning import ItemResult
from app.api.pool import PlanPool, result_of
from app.api.schemas import JobState, PlanRequest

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


class BatchRun:
    """A batch of plans fed into the pool, at most ``in_flight`` at a time, results in
    request order. ``items`` are worker requests, or an :class:`ItemResult` already (an
    item that failed validation)."""

    def __init__(self, pool: PlanPool, items: Sequence[Item], *, in_flight: int | None = None):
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
        """The job's :class:`~app.api.schemas.JobStatus`."""
        done, end, start = self.done, self.finished_at, self.started_at
        return {
            "id": self.id,
            "status": self.state,
            "total": self.total,
            "done": done,
            "succeeded": self.succeeded,
            "failed": done - self.succeeded,
            "cancelled": self.cancelled,
            "progress": done / self.total if self.total else 1.0,
            "created_at": self.created_at,
            "started_at": start,
            "finished_at": end,
            "elapsed_s": None
            if start is None
            else (end if end is not None else time.time()) - start,
        }

    # -- running -------------------------------------------------------------------------
    def start(self) -> BatchRun:
        threading.Thread(target=self._feed, name=f"ff3d-batch-{self.id[:8]}", daemon=True).start()
        return self

    def _feed(self) -> None:
        with self._cond:
            if self.state == "queued":
                self.state = "running"
            self.started_at = time.time()
        for i, item in enumerate(self._items or []):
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


class JobStore:
    """At most ``max_jobs`` jobs; the oldest finished ones make room for new ones."""

    def __init__(self, pool: PlanPool, max_jobs: int):
        self.pool = pool
        self.max_jobs = max(1, int(max_jobs))
        self._jobs: OrderedDict[str, BatchRun] = OrderedDict()
        self._lock = threading.Lock()

    def create(self, items: Sequence[Item]) -> BatchRun:
        """Start a job.

        Raises:
            TooManyJobs: ``max_jobs`` jobs are queued or running.
        """
        with self._lock:
            while len(self._jobs) >= self.max_jobs:
                old = next((k for k, j in self._jobs.items() if j.is_finished), None)
                if old is None:
                    raise TooManyJobs(
                        [],
                        f"{len(self._jobs)} jobs are queued or running; this server keeps at "
                        f"most {self.max_jobs} (FF3D_API_MAX_JOBS): wait for one to finish "
                        "or cancel one (DELETE /jobs/{id})",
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
