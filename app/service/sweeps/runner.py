"""Running a sweep: its plans fed to a backend a window at a time, one row per plan.

:class:`SweepRun` submits the tasks (at most ``2 x slots`` in flight on Ray, ``slots``
on a local pool, so that cancel is quick and the time left is honest), makes a row of every answer as it comes, retries
once a plan whose worker died (Ray does that itself) and reports it as an ``error`` row
the second time, and on :meth:`SweepRun.cancel` cancels what is queued or running: the
rows that had finished are kept, the others are ``cancelled``. Nothing a plan does can
stop the sweep: every failure is a row.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, CancelledError, Future, wait
from dataclasses import dataclass
from typing import Any

from app.service.planning import ItemResult
from app.service.sweeps.backends import Backend
from app.service.sweeps.sampler import Point, point_doc, points
from app.service.sweeps.spec import Sweep
from app.service.sweeps.task import PlanTask, outcome, robot_files, with_fields
from ff3d.errors import InputError, report

log = logging.getLogger("ff3d.sweep")


@dataclass(frozen=True)
class Progress:
    """Where a sweep is: plans ``done`` (``failed`` of them not ``ok``; ``resumed`` of
    them made by an earlier run, a checkpoint's) of ``total``, ``cancelled`` not run,
    the rate of this run (plans/s) and the time left (s, None before the first plan)."""

    total: int
    done: int
    failed: int
    cancelled: int
    elapsed_s: float
    state: str
    resumed: int = 0

    @property
    def rate(self) -> float:
        ran = self.done - self.resumed
        return ran / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def eta_s(self) -> float | None:
        if self.done <= self.resumed or self.state != "running":
            return None
        return (self.total - self.done - self.cancelled) / self.rate

    def as_dict(self) -> dict[str, Any]:
        return {
            "state": self.state,
            "total": self.total,
            "done": self.done,
            "failed": self.failed,
            "cancelled": self.cancelled,
            "elapsed_s": round(self.elapsed_s, 3),
            "rate_per_s": round(self.rate, 3),
            "eta_s": None if self.eta_s is None else round(self.eta_s, 1),
        }


def base_row(sweep: Sweep, p: Point) -> dict[str, Any]:
    """A row's first columns: ``plan`` (the index), ``scene`` and every swept key."""
    return {"plan": p.index, "scene": sweep.scenes[p.scene].label} | dict(zip(sweep.keys, p.values))


class SweepRun:
    """One run of a sweep on a backend. :meth:`run` blocks until every plan has a row
    (or the run is cancelled); :meth:`progress` and :attr:`rows` may be read from
    another thread meanwhile.

    Args:
        sweep: what to plan.
        backend: where (:mod:`app.service.sweeps.backends`).
        on_progress: called (in the running thread) after every row and at least every
            quarter second.
        on_plan: called with a kept plan's index and JSON (``keep_plans``).
        cancel: the event that cancels the run (default: its own; :meth:`cancel`).
        done: rows of plans already made (a checkpoint's, by plan index): not planned
            again.
        on_row: called with every new row of a finished plan (a checkpoint's record).
    """

    def __init__(
        self,
        sweep: Sweep,
        backend: Backend,
        *,
        on_progress: Callable[[Progress], None] | None = None,
        on_plan: Callable[[int, bytes], None] | None = None,
        cancel: threading.Event | None = None,
        done: Mapping[int, dict[str, Any]] | None = None,
        on_row: Callable[[dict[str, Any]], None] | None = None,
    ):
        self.sweep = sweep
        self.backend = backend
        self.points = points(sweep)
        self.rows: list[dict[str, Any] | None] = [None] * len(self.points)
        for i, row in (done or {}).items():
            if 0 <= i < len(self.rows):
                self.rows[i] = dict(row)
        self.resumed = sum(r is not None for r in self.rows)
        self.on_row = on_row
        self.on_progress = on_progress
        self.on_plan = on_plan
        self.state = "queued"
        self._cancel = cancel if cancel is not None else threading.Event()
        self._lock = threading.Lock()
        # a swept robot has its own default links: they are not written out for it
        self._robot_swept = any(a.paths[0][:2] == ("robot", "urdf") for a in sweep.axes)
        self._pending: dict[Future[ItemResult], tuple[int, int]] = {}
        self._retry: list[int] = []  # plans whose worker died once, to run again alone
        self._t0: float | None = None
        self._t1: float | None = None

    # -- state -----------------------------------------------------------------------
    def cancel(self) -> None:
        """Cancel the plans not finished (queued and running); finished rows stay."""
        self._cancel.set()

    def progress(self) -> Progress:
        with self._lock:
            rows = [r for r in self.rows if r is not None]
        cancelled = sum(r["status"] == "cancelled" for r in rows)
        failed = sum(r["status"] not in ("ok", "cancelled") for r in rows)
        now = self._t1 or time.monotonic()
        elapsed = now - self._t0 if self._t0 is not None else 0.0
        return Progress(
            len(self.rows), len(rows) - cancelled, failed, cancelled, elapsed, self.state,
            self.resumed,
        )  # fmt: skip

    def table(self) -> list[dict[str, Any]]:
        """The rows so far, in plan order (plans without a row yet are left out)."""
        with self._lock:
            return [r for r in self.rows if r is not None]

    # -- running ---------------------------------------------------------------------
    def _task(self, p: Point) -> PlanTask:
        doc = point_doc(self.sweep, p)
        request = {"scene": doc, "summary_only": not self.sweep.keep_plans}
        request["verify"] = self.sweep.verify
        request["remedies"] = False  # a sweep explores the parameters a remedy would change
        entry = self.sweep.scenes[p.scene]
        files = robot_files(doc, entry.base)
        here = files is None or (not self.backend.ships_robot and files.here())
        if not here and not self._robot_swept:
            request["scene"] = with_fields(doc, entry.complete)
        return PlanTask(p.index, request, None if here else files)

    def _set(self, i: int, status: str, error: str, summary: dict[str, Any]) -> None:
        row = base_row(self.sweep, self.points[i]) | {"status": status, "error": error}
        with self._lock:
            self.rows[i] = row | summary
        if self.on_row is not None and status != "cancelled":
            self.on_row(row | summary)

    def _answer(self, i: int, result: ItemResult) -> None:
        status, error, summary, plan = outcome(result)
        if plan is not None and self.on_plan is not None:
            try:
                self.on_plan(i, plan)
            except OSError as e:
                error = f"{error}; the plan could not be written: {e}".lstrip("; ")
        self._set(i, status, error, summary)

    def _submit(self, i: int, attempt: int) -> None:
        try:
            task = self._task(self.points[i])
        except InputError as e:  # e.g. a swept robot.urdf that names no robot
            self._set(i, "invalid", str(e), {})
            return
        self._pending[self.backend.submit(task)] = (i, attempt)

    def _collect(self, fut: Future[ItemResult], i: int, attempt: int) -> None:
        try:
            self._answer(i, fut.result())
        except CancelledError:
            self._set(i, "cancelled", "", {})
        except Exception as e:
            died = self.backend.death(e)
            if self._cancel.is_set():  # cancelled while it ran (its worker was stopped)
                self._set(i, "cancelled", "", {})
            elif died is None:
                self._set(i, "error", f"while running the plan: {report(e, log)}", {})
            elif attempt == 1 and not self.backend.retries_deaths:
                log.warning("plan %d: %s; retrying it once", i, died)
                self._retry.append(i)
            else:
                self._set(i, "error", f"its worker died twice (retried once): {died}", {})

    def _feed(self, nxt: int) -> int:
        """Submit what may run now; the next first attempt's index. A plan to retry runs
        alone (a local pool's dead worker fails every plan in flight with it, so only a
        plan that dies alone is known to kill its worker)."""
        if self._retry:
            if not self._pending:
                self._submit(self._retry.pop(0), 2)
            return nxt
        # Ray keeps a queue ahead of its workers; a local pool gets only what runs now,
        # so that a plan its dead worker fails had really started (it counts as tried)
        window = self.backend.slots * (2 if self.backend.retries_deaths else 1)
        while nxt < len(self.points) and len(self._pending) < window:
            if self._cancel.is_set():
                break
            if self.rows[nxt] is None:  # (a checkpoint's row: made already)
                self._submit(nxt, 1)
            nxt += 1
        return nxt

    def run(self) -> list[dict[str, Any]]:
        """Plan every point; the rows, in plan order (cancelled ones included)."""
        self._t0, self.state = time.monotonic(), "running"
        nxt = 0
        try:
            while (nxt < len(self.points) or self._pending or self._retry) and not (
                self._cancel.is_set()
            ):
                nxt = self._feed(nxt)
                done, _ = wait(list(self._pending), timeout=0.25, return_when=FIRST_COMPLETED)
                for fut in done:
                    self._collect(fut, *self._pending.pop(fut))
                self._tell()
        except BaseException:  # Ctrl-C in the command line: cancel, keep what finished
            self._cancel.set()
            raise
        finally:
            self._finish()
        return self.table()

    def _finish(self) -> None:
        pending, self._pending = self._pending, {}
        if pending:
            self._cancel.set()
            self.backend.cancel(list(pending))
            for fut, (i, attempt) in pending.items():
                if fut.done() and not fut.cancelled():
                    self._collect(fut, i, attempt)
        for i, row in enumerate(self.rows):
            if row is None:
                self._set(i, "cancelled", "", {})
        self.state = "cancelled" if self._cancel.is_set() else "done"
        self._t1 = time.monotonic()
        self._tell()

    def _tell(self) -> None:
        if self.on_progress is not None:
            self.on_progress(self.progress())
