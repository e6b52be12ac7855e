"""Where a sweep's plans run: Ray (local by default, a cluster by address), a local
process pool (the command line without Ray), or the REST API's own planning pool.

Each backend takes :class:`~app.service.sweeps.task.PlanTask` s and gives back futures of the
worker's :class:`~app.service.planning.ItemResult`; it can cancel what it was given (queued
and running), and says when a failure means that the worker died (:meth:`death`), which
the runner retries once. Ray retries such a task itself (``max_retries=1``), so a death
it reports has already been retried.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any, Protocol

from app.service.planning import ItemResult
from app.service.settings import PlanLimits
from app.service.sweeps.task import PlanTask, run_task

if TYPE_CHECKING:
    from app.service.pool import PlanPool

log = logging.getLogger("ff3d.sweep")

#: What a worker runs for one task (:func:`app.service.sweeps.task.run_task`; tests give others).
TaskFn = Callable[[PlanTask, PlanLimits], ItemResult]

#: Ray: cancels sent to the tasks that have not ended, and the wait between them (s).
CANCEL_ROUNDS = 4
CANCEL_WAIT_S = 1.0

#: How to install what a sweep on Ray needs.
RAY_HINT = "pip install -e '.[ray]'"


class Backend(Protocol):
    #: what the progress line and the logs call it: ``Ray (local, 2 CPUs)``
    label: str
    #: how many plans run at once
    slots: int
    #: the backend itself retries once a task whose worker died
    retries_deaths: bool
    #: tasks carry the robot's files (the workers may be on other machines)
    ships_robot: bool

    def submit(self, task: PlanTask) -> Future[ItemResult]: ...
    def cancel(self, futures: Iterable[Future[ItemResult]]) -> None: ...
    def death(self, error: BaseException) -> str | None: ...
    def close(self) -> None: ...


def ray_available() -> bool:
    """Whether Ray can be imported here."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------------------
# Ray


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a ``HOST:PORT`` where nothing listens (Ray itself would retry for
    minutes); ``auto`` and ``ray://`` addresses are left to Ray.

    Raises:
        ConnectionError: naming the address and why.
    """
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ConnectionError(f"nothing answers at {address} ({e.strerror or e})") from None


class RayBackend:
    """Plans as Ray tasks, one CPU each; ``ray.init(num_cpus=cores)`` on this machine,
    or ``ray.init(address=...)`` to join a running cluster, whose nodes have ff3d
    installed (its wheel carries ``robots/`` and ``scenes/``; each task carries its
    scene and robot). A Ray session that is already running in this process is used as
    it is (and left running)."""

    retries_deaths = True
    ships_robot = True

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        limits: PlanLimits | None = None,
        task_fn: TaskFn = run_task,
    ):
        import ray

        address = None if address == "local" else address
        self.limits = limits or PlanLimits()
        self._owns = not ray.is_initialized()
        if self._owns:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                check_reachable(address)
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=num_cpus or os.cpu_count() or 1, **kw)
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
        where = f"cluster {address}, {nodes} node(s)" if address else "local"
        self.label = f"Ray ({where}, {self.slots} CPUs)"
        self._remote = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(task_fn)
        self._refs: dict[Future[ItemResult], Any] = {}
        self._lock = threading.Lock()

    def submit(self, task: PlanTask) -> Future[ItemResult]:
        ref = self._remote.remote(task, self.limits)
        fut: Future[ItemResult] = ref.future()
        with self._lock:
            self._refs[fut] = ref
        fut.add_done_callback(self._forget)
        return fut

    def _forget(self, fut: Future[ItemResult]) -> None:
        with self._lock:
            self._refs.pop(fut, None)

    def cancel(self, futures: Iterable[Future[ItemResult]]) -> None:
        import ray

        with self._lock:
            refs = [self._refs[f] for f in futures if f in self._refs]
        # a cancel that meets a task on its way to a worker can be lost (it then runs to
        # its end): cancel again what has not ended a moment later, a few times
        for _ in range(CANCEL_ROUNDS):
            for ref in refs:
                try:
                    ray.cancel(ref, force=True)
                except Exception as e:  # already finished, or its worker is gone
                    log.debug("ray.cancel: %s", e)
            if not refs:
                break
            _, refs = ray.wait(refs, num_returns=len(refs), timeout=CANCEL_WAIT_S)

    def death(self, error: BaseException) -> str | None:
        from ray import exceptions as rx

        lost = (rx.WorkerCrashedError, rx.NodeDiedError, rx.ObjectLostError, rx.OwnerDiedError)
        if isinstance(error, lost) or (
            isinstance(error, rx.RayError)
            and not isinstance(error, (rx.RayTaskError, rx.TaskCancelledError))
        ):
            first = str(error).strip().splitlines()[0] if str(error).strip() else ""
            return f"{type(error).__name__}: {first}"
        return None

    def close(self) -> None:
        import ray

        if self._owns and ray.is_initialized():
            ray.shutdown()


# ---------------------------------------------------------------------------------------
# a local process pool


def warm_up() -> None:
    """A worker's first plan (imports, compiled kernels from numba's cache), before it
    takes a sweep's plans."""
    from app.service.kernels import WARM_UP_SCENE
    from app.service.planning import plan_item
    from ff3d.processes import exit_with_parent

    exit_with_parent()
    plan_item({"scene": WARM_UP_SCENE, "summary_only": True}, PlanLimits())


class PoolBackend:
    """Plans in a pool of ``workers`` spawned processes on this machine, each warmed up
    once. A worker that dies breaks the pool (every plan in flight fails with it): it is
    rebuilt for the next submission."""

    retries_deaths = False
    ships_robot = False

    def __init__(
        self,
        workers: int | None = None,
        *,
        limits: PlanLimits | None = None,
        task_fn: TaskFn = run_task,
    ):
        self.task_fn = task_fn
        self.slots = max(1, int(workers or os.cpu_count() or 1))
        self.limits = limits or PlanLimits()
        self.label = f"local process pool ({self.slots} workers)"
        self._lock = threading.Lock()
        self._executor: ProcessPoolExecutor | None = None

    def _get(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._executor is None:
                self._executor = ProcessPoolExecutor(
                    max_workers=self.slots,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=warm_up,
                )
            return self._executor

    def submit(self, task: PlanTask) -> Future[ItemResult]:
        ex = self._get()
        try:
            return ex.submit(self.task_fn, task, self.limits)
        except BrokenProcessPool:
            with self._lock:
                if self._executor is ex:
                    self._executor = None
            ex.shutdown(wait=False, cancel_futures=True)
            return self._get().submit(self.task_fn, task, self.limits)

    def cancel(self, futures: Iterable[Future[ItemResult]]) -> None:
        running = [f for f in futures if not f.cancel()]
        if running:  # a running plan cannot be cancelled: stop its workers
            self._terminate()

    def _terminate(self) -> None:
        with self._lock:
            ex, self._executor = self._executor, None
        if ex is None:
            return
        procs = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5)

    def death(self, error: BaseException) -> str | None:
        if isinstance(error, BrokenProcessPool):
            return f"the planning worker died ({error})"
        return None

    def close(self) -> None:
        with self._lock:
            ex, self._executor = self._executor, None
        if ex is not None:
            ex.shutdown(wait=True, cancel_futures=True)


class ApiPoolBackend:
    """Plans in the REST API's own planning pool, in its batch lane (so that a sweep
    never makes a single ``POST /plan`` wait behind more than ``workers`` of its plans).
    Running plans finish when the sweep is cancelled; queued ones do not start, and none
    starts once the pool is stopping (the server's shutdown cancels the sweep)."""

    retries_deaths = False
    ships_robot = False

    def __init__(self, pool: PlanPool, cancelled: threading.Event):
        self.pool = pool
        self.slots = pool.workers
        self.label = f"the API's planning pool ({pool.workers} workers)"
        self._cancelled = cancelled

    def submit(self, task: PlanTask) -> Future[ItemResult]:
        if not self.pool.ready:  # the server is stopping: the sweep ends here
            self._cancelled.set()
        if self._cancelled.is_set() or not self.pool.batch_slot(self._cancelled):
            fut: Future[ItemResult] = Future()
            fut.cancel()
            fut.set_running_or_notify_cancel()
            return fut
        try:
            fut = self.pool.submit(task.request)
        except BaseException:
            self.pool.end_batch_slot()
            raise
        fut.add_done_callback(lambda _: self.pool.end_batch_slot())
        return fut

    def cancel(self, futures: Iterable[Future[ItemResult]]) -> None:
        for f in futures:
            f.cancel()

    def death(self, error: BaseException) -> str | None:
        if isinstance(error, BrokenProcessPool):
            return f"the planning worker died ({error})"
        return None

    def close(self) -> None:
        pass


def make_backend(
    address: str | None = None,
    *,
    cores: int | None = None,
    local_pool: bool = False,
    limits: PlanLimits | None = None,
) -> tuple[Backend, str | None]:
    """The backend of ``ff3d sweep``: Ray (``address``: a cluster), else the local pool
    when ``local_pool`` or when Ray is not installed. Also returns a note for the user
    when the backend is not the one asked for.

    Raises:
        RuntimeError: ``address`` is given and Ray is not installed, or Ray did not
            start (the message says why).
    """
    if local_pool:
        return PoolBackend(cores, limits=limits), None
    if not ray_available():
        if address:
            raise RuntimeError(f"--address needs Ray, which is not installed ({RAY_HINT})")
        note = f"Ray is not installed ({RAY_HINT}): running on the local process pool"
        return PoolBackend(cores, limits=limits), note
    t0 = time.perf_counter()
    try:
        backend = RayBackend(address, num_cpus=cores, limits=limits)
    except Exception as e:  # no cluster at that address, no room for Ray's files...
        where = f"cannot join the Ray cluster at {address}" if address else "Ray did not start"
        hint = "" if address else " (--local-pool plans without it)"
        raise RuntimeError(f"{where}: {type(e).__name__}: {e}{hint}") from None
    log.info("%s started in %.1f s", backend.label, time.perf_counter() - t0)
    return backend, None
