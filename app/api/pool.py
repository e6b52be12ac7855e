"""The planning workers: a process pool over all cores, warm before the first request.

Workers are started with ``spawn`` (safe beside the viser and uvicorn threads). Each
warms up in its initializer by planning :data:`WARM_UP_SCENE`, so the numba kernels
(cached on disk) and every import are loaded before the server accepts requests. A
worker that dies is replaced; the plans it took down come back as clear 500 results
(:func:`result_of`).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Mapping
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from app.api.errors import PoolFull
from app.api.planning import ItemResult, plan_item
from app.api.settings import PlanLimits
from ff3d.errors import report
from ff3d.scene import FORMAT

log = logging.getLogger("ff3d.api")

#: A small scene that runs every part of a plan (imports, kernels, the exact check,
#: JSON): the arm under a ceiling, a duct beside the path, 0.2 m of path (67 steps).
#: Tests plan it too (one definition).
WARM_UP_SCENE: dict[str, Any] = {
    "format": FORMAT,
    "name": "warm-up",
    "robot": {"base": {"xyz": [0.0, 0.0, 2.0]}, "home": [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]},
    "stream": {"length_m": 0.3},
    "planner": {"speed_mps": 0.03, "dt_s": 0.1},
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
    "path": {"surface": "ceiling", "waypoints": [[0.25, -0.1, 2.97], [0.25, 0.1, 2.97]]},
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
    """A process pool of planning workers; a worker that dies is replaced.

    Back-pressure: :meth:`submit_now` (``POST /plan``) admits a plan only while fewer
    than ``workers * queue_per_worker`` plans are in the pool (running or waiting), and
    refuses it at once otherwise (:class:`~app.api.errors.PoolFull`, with the seconds
    after which to retry). Batches (``POST /plans``, ``POST /jobs``) take turns in one
    lane of ``workers`` plans at a time (:meth:`batch_slot`), so that a single plan waits
    behind at most ``workers`` batch items, however many batches run.
    """

    def __init__(self, workers: int, limits: PlanLimits, queue_per_worker: int = 8):
        self.workers = max(1, int(workers))
        self.limits = limits
        self.max_queue = self.workers * max(1, int(queue_per_worker))
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self._lane = threading.Semaphore(self.workers)
        self._pending = 0  # plans submitted and not finished (both lanes)
        self._plan_s = 0.5  # estimated time per plan in a worker, s (measured: _count)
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
        (use :func:`result_of` to also turn a dead worker into one). Never refused: the
        callers bound what they submit (:meth:`submit_now`, :meth:`batch_slot`)."""
        ex = self._get()
        try:
            fut = ex.submit(plan_item, request, self.limits)
        except BrokenProcessPool:
            with self._lock:
                if self._executor is ex:
                    log.error("a planning worker died; restarting the pool")
                    ex.shutdown(wait=False, cancel_futures=True)
                    self._executor = self._make()
            fut = self._get().submit(plan_item, request, self.limits)
        return self._count(fut)

    def submit_now(self, request: Mapping[str, Any]) -> Future[ItemResult]:
        """:meth:`submit`, if the pool has room for one more plan now.

        Raises:
            PoolFull: ``max_queue`` plans are in the pool; its ``Retry-After`` is the
                estimated time until one has finished.
        """
        with self._lock:
            pending = self._pending
        if pending >= self.max_queue:
            raise PoolFull(
                [],
                f"{pending} plans are running or waiting on {self.workers} workers; this "
                f"server queues at most {self.max_queue} ({self.workers} workers x "
                "FF3D_API_QUEUE_PER_WORKER)",
                self.retry_after_s(pending - self.max_queue + 1),
            )
        return self.submit(request)

    def _count(self, fut: Future[ItemResult]) -> Future[ItemResult]:
        """Count ``fut`` as pending until it is done, and learn the time per plan from
        it: its latency over the number of plans that were ahead of it, per worker."""
        t0 = time.monotonic()
        with self._lock:
            ahead = self._pending
            self._pending += 1

        def done(f: Future[ItemResult]) -> None:
            latency = time.monotonic() - t0
            with self._lock:
                self._pending -= 1
                if not f.cancelled():
                    one = latency / (ahead / self.workers + 1.0)
                    self._plan_s += 0.2 * (one - self._plan_s)

        fut.add_done_callback(done)
        return fut

    @property
    def pending(self) -> int:
        """Plans submitted and not finished yet."""
        with self._lock:
            return self._pending

    def retry_after_s(self, plans: int) -> int:
        """Whole seconds (1..600) in which the workers plan ``plans`` more plans, at the
        measured time per plan (the ``Retry-After`` of a refusal)."""
        with self._lock:
            per_plan = self._plan_s
        return int(min(600, max(1, math.ceil(per_plan * max(1, plans) / self.workers))))

    def batch_slot(self, cancelled: threading.Event) -> bool:
        """Wait for a turn in the batch lane (at most ``workers`` batch items run at
        once); False, without a turn, once ``cancelled`` is set. Give it back with
        :meth:`end_batch_slot` when the item is done."""
        while not cancelled.is_set():
            if self._lane.acquire(timeout=0.25):
                return True
        return False

    def end_batch_slot(self) -> None:
        self._lane.release()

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
        return ItemResult.bug(f"the planning worker died ({e}); the pool is restarted")
    except Exception as e:  # e.g. a request that cannot be sent to a worker
        return ItemResult.bug(f"while sending the plan to a worker: {report(e, log)}")
