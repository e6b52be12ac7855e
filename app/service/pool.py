"""The planning workers: a process pool over all cores, warm before the first request.

Workers are started with ``spawn`` (safe beside the viser and uvicorn threads). Each
warms up in its initializer by planning :data:`~app.service.kernels.WARM_UP_SCENE`, so
the numba kernels (cached on disk) and every import are loaded before the server takes
plans. A worker that dies is replaced; the plans it took down come back as clear 500
results (:func:`result_of`).

The workers start once the kernels are ready (:class:`~app.service.kernels.Kernels`):
at once if they were compiled ahead (``ff3d compile``, a step of the install), else
after the compile beside the pool. Until then a plan asked for now is refused with
``Retry-After`` (:class:`~app.service.errors.Compiling`), and a batch's items wait.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from app.service.errors import Compiling, PoolFull
from app.service.kernels import Kernels, warm_worker
from app.service.planning import ItemResult, plan_item
from app.service.settings import PlanLimits
from ff3d.errors import report

log = logging.getLogger("ff3d.api")

R = TypeVar("R")
#: A job of the workers' for one request: ``work(request, limits)``.
Work = Callable[[Mapping[str, Any], PlanLimits], R]


def _ping() -> int:
    time.sleep(0.02)
    return os.getpid()


class PlanPool:
    """A process pool of planning workers; a worker that dies is replaced.

    Back-pressure: :meth:`submit_now` (``POST /plan``) admits a plan only while fewer
    than ``workers * queue_per_worker`` plans are in the pool (running or waiting), and
    refuses it at once otherwise (:class:`~app.service.errors.PoolFull`, with the seconds
    after which to retry). Batches (``POST /plans``, ``POST /jobs``) take turns in one
    lane of ``workers`` plans at a time (:meth:`batch_slot`), so that a single plan waits
    behind at most ``workers`` batch items, however many batches run.
    """

    def __init__(
        self,
        workers: int,
        limits: PlanLimits,
        queue_per_worker: int = 8,
        *,
        kernels: Kernels | None = None,
        plan_fn: Callable[[Mapping[str, Any], PlanLimits], ItemResult] = plan_item,
    ):
        """``plan_fn``: what a worker runs per request (tests give a stand-in)."""
        self.workers = max(1, int(workers))
        self._plan_fn = plan_fn
        self.kernels = kernels or Kernels()
        self.limits = limits
        self.max_queue = self.workers * max(1, int(queue_per_worker))
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None
        self._stopped = False
        self._lane = threading.Semaphore(self.workers)
        self._pending = 0  # plans submitted and not finished (both lanes)
        self._plan_s = 0.5  # estimated time per plan in a worker, s (measured: _count)
        self.ready = False

    def _make(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=warm_worker,
        )

    def _get(self) -> ProcessPoolExecutor:
        """The executor (made once the kernels are ready: a batch item waits for them)."""
        if self.kernels.state in ("idle", "compiling"):
            self.kernels.wait()
        with self._lock:
            if self._stopped:
                raise RuntimeError("the planning pool is stopped")
            if self._executor is None:
                self._executor = self._make()
            return self._executor

    def start(self, timeout_s: float = 120.0) -> None:
        """Start every worker and wait until each has warmed up, if the kernels are ready
        (blocking); else start the compile and the workers once it is done (in a
        thread: the server takes requests meanwhile)."""
        if self.kernels.start() == "compiling":
            log.warning(
                "ff3d API: the planner's kernels are not compiled (run `ff3d compile` after "
                "installing); compiling them now, plans are refused until then"
            )
            threading.Thread(
                target=self._start_workers, args=(timeout_s,), name="ff3d-api-start", daemon=True
            ).start()
            return
        self._start_workers(timeout_s)

    def _start_workers(self, timeout_s: float) -> None:
        try:
            ex = self._get()
        except RuntimeError:  # stopped while compiling
            return
        self.ready = self._warm(ex, timeout_s)
        log.info("ff3d API: %d planning workers ready", self.workers)

    def _warm(self, ex: ProcessPoolExecutor, timeout_s: float) -> bool:
        seen: set[int] = set()
        deadline = time.monotonic() + timeout_s
        while len(seen) < self.workers and time.monotonic() < deadline:
            seen.update(f.result() for f in [ex.submit(_ping) for _ in range(self.workers)])
        return len(seen) >= self.workers

    def submit(self, request: Mapping[str, Any]) -> Future[ItemResult]:
        """Plan one request in a worker; the future's result is an :class:`ItemResult`
        (use :func:`result_of` to also turn a dead worker into one). Never refused: the
        callers bound what they submit (:meth:`submit_now`, :meth:`batch_slot`).

        A worker that dies takes down every plan in flight in the pool (Python's process
        pool breaks whole); each of those is planned once more on the restarted pool, and
        a second death is its answer (:func:`result_of`: a 500 saying so)."""
        return self.run(self._plan_fn, request)

    def run(self, work: Work[R], request: Mapping[str, Any]) -> Future[R]:
        """:meth:`submit` of another job of the workers' (``work(request, limits)``, a
        plain function: it is sent to another process), e.g.
        :func:`app.service.programs.export_item`; retried once like a plan."""
        out: _Retried[R] = _Retried()
        self._attempt(work, request, out, retries=1)
        return self._count(out)

    def _attempt(
        self, work: Work[R], request: Mapping[str, Any], out: _Retried[R], retries: int
    ) -> None:
        ex = self._get()
        try:
            fut = ex.submit(work, request, self.limits)
        except BrokenProcessPool:
            self._restart(ex)
            try:
                fut = self._get().submit(work, request, self.limits)
            except (BrokenProcessPool, RuntimeError) as e:
                out.set_exception(e)
                return
        except RuntimeError as e:  # the pool is stopped
            out.set_exception(e)
            return
        out.attempt = fut

        def done(f: Future[R]) -> None:
            if out.done():
                return
            if f.cancelled():
                out.cancel()
            elif isinstance(err := f.exception(), BrokenProcessPool) and retries > 0:
                self._restart(ex)
                log.warning("a planning worker died; planning its request again")
                self._attempt(work, request, out, retries - 1)
            elif err is not None:
                out.set_exception(err)
            else:
                out.set_result(f.result())

        fut.add_done_callback(done)

    def _restart(self, broken: ProcessPoolExecutor) -> None:
        """Replace the pool if ``broken`` is still the one in use (once per death)."""
        with self._lock:
            if self._executor is broken and not self._stopped:
                log.error("a planning worker died; restarting the pool")
                broken.shutdown(wait=False, cancel_futures=True)
                self._executor = self._make()

    def submit_now(self, request: Mapping[str, Any]) -> Future[ItemResult]:
        """:meth:`submit`, if the pool has room for one more plan now.

        Raises:
            PoolFull: ``max_queue`` plans are in the pool; its ``Retry-After`` is the
                estimated time until one has finished.
        """
        return self.run_now(self._plan_fn, request)

    def run_now(self, work: Work[R], request: Mapping[str, Any]) -> Future[R]:
        """:meth:`run`, if the pool has room for one more job now (as :meth:`submit_now`)."""
        if self.kernels.busy:
            raise Compiling(
                [],
                "the planner's kernels are compiling (the install's `ff3d compile` was not "
                "run, or ff3d changed); plans are made once they are",
                self.kernels.retry_after_s(),
            )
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
        return self.run(work, request)

    def _count(self, fut: Future[R]) -> Future[R]:
        """Count ``fut`` as pending until it is done, and learn the time per plan from
        it: its latency over the number of plans that were ahead of it, per worker."""
        t0 = time.monotonic()
        with self._lock:
            ahead = self._pending
            self._pending += 1

        def done(f: Future[R]) -> None:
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
            self._stopped, self.ready = True, False
        self.kernels.close()
        if ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)


class _Retried(Future[R]):
    """The answer to one request, whichever attempt gives it (:meth:`PlanPool.run`);
    cancelling it cancels the attempt under way if that has not started."""

    def __init__(self) -> None:
        super().__init__()
        self.attempt: Future[R] | None = None

    def cancel(self) -> bool:
        attempt = self.attempt
        if attempt is not None and not attempt.cancel():
            return False
        return super().cancel()


def result_of(fut: Future[R]) -> R | ItemResult | None:
    """A finished future's result; ``None`` if it was cancelled; a 500 result if its
    worker died."""
    try:
        return fut.result()
    except CancelledError:
        return None
    except BrokenProcessPool as e:
        return ItemResult.bug(
            f"the planning worker died twice while planning this request ({e}): it was "
            "planned again once after the first death; the pool is restarted"
        )
    except Exception as e:  # e.g. a request that cannot be sent to a worker
        return ItemResult.bug(f"while sending the plan to a worker: {report(e, log)}")
