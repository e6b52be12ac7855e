"""The planning workers: a process pool over all cores, warm before the first request.

Workers are started with ``spawn`` (safe beside the viser and uvicorn threads). Each
warms up in its initializer by planning :data:`WARM_UP_SCENE`, so the numba kernels
(cached on disk) and every import are loaded before the server accepts requests. A
worker that dies is replaced; the plans it took down come back as clear 500 results
(:func:`result_of`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Mapping
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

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
        return ItemResult.bug(f"the planning worker died ({e}); the pool is restarted")
    except Exception as e:  # e.g. a request that cannot be sent to a worker
        return ItemResult.bug(f"while sending the plan to a worker: {report(e, log)}")
