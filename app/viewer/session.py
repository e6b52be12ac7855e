"""The shared state of the browser app and the planning workers behind it.

One :class:`Session` holds the scene every browser tab edits (:mod:`app.viewer.app`
says why it is shared). Edits are short and thread-safe: each replaces the frozen
:class:`~ff3d.scene.Scene` under a lock, pushes the previous one on the undo stack and
bumps a generation counter. Nothing is planned in the caller's thread.

Two worker threads do the work, each on the newest input only:

- the **planner** takes the newest generation, plans it (:func:`ff3d.pipeline.plan.plan`,
  reusing cached obstacle BVHs, so a dragged obstacle rebuilds nothing), and publishes
  the result unless a newer edit arrived meanwhile (a stale result is dropped, never
  drawn);
- the **checker** then plans the same scene with the fields off (what the fields avoid),
  runs the exact verification (:func:`ff3d.verification.check.verify`) of the plan and then of
  the fields-off plan (what it would hit), and publishes each as it finishes, again only
  while its generation is the newest.

Listeners get ``(result, what)`` with ``what`` one of ``"plan"``, ``"compare"``,
``"verify"``, ``"compare_verify"``; they run on the worker threads and must draw
quickly. Stage listeners (:meth:`Session.on_stage`) hear what the workers start, so a
page can say "planning…" or "checking exactly…" while it happens.

A third worker runs the longer jobs a user asks for on a plan (a controller program:
the time law and the exact check between the samples, :meth:`Session.run_task`), one at a
time, so that a viser callback returns at once; task listeners hear each start and end.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Hashable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from ff3d.errors import report
from ff3d.pipeline.plan import plan
from ff3d.planning.planner import prepare
from ff3d.planning.trajectory import PreparedPlan, Trajectory
from ff3d.scene import Scene, SceneGeometry, scene_from_dict, scene_to_dict
from ff3d.verification.check import verify

log = logging.getLogger(__name__)
T = TypeVar("T")

#: Undo history kept per session (edits; a drag counts once).
MAX_UNDO = 200

VerifyState = Literal["off", "pending", "done", "failed"]
#: What a worker starts on a generation: its plan, the fields-off plan, the exact check
#: of the plan, the exact check of the fields-off plan.
Stage = Literal["planning", "comparing", "checking", "checking_compare"]
Listener = Callable[["PlanResult", str], None]
SceneListener = Callable[[Scene, int], None]
StageListener = Callable[[int, Stage], None]


def describe_error(e: BaseException) -> str:
    """The message a user sees for an exception (:func:`ff3d.errors.report`: input
    errors as they are; a bug as a short note, its traceback in the server log)."""
    return report(e, log)


def call_each(listeners: Sequence[Callable[..., object]], *args: Any) -> None:
    """Call every listener with ``args``; a listener's bug is logged and the others still
    run (a drawing bug must not stop a worker, nor undo an edit)."""
    for cb in list(listeners):
        try:
            cb(*args)
        except Exception as e:
            describe_error(e)


def validate_scene(scene: Scene) -> None:
    """Check a scene as strictly as a scene file is checked (ranges, names, the robot's
    links) by writing it as a document and reading it back; with a scanned cloud, its
    geometry too (a work surface's fit, the spot margin a painted cloud needs).

    Raises:
        SceneError: naming the bad field, e.g. ``planner.dt_s: must be > 0 s, got -1 s``.
    """
    scene_from_dict(scene_to_dict(scene), source=scene.source, base_dir=scene.base_dir)
    if any(o.cloud is not None for o in scene.obstacles):
        SceneGeometry(scene)  # the clouds are cached: a few ms


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What the planner made of one generation of the scene.

    Attributes:
        generation: the edit counter this result belongs to.
        scene: the scene that was planned.
        traj: the plan (it may stop early at an IK failure), or None with ``error``.
        prepared: robot, geometry and path the plan used.
        error: why there is no plan (the scene cannot be planned), for the user.
        compare: the same scene planned with the force fields off (None until the
            checker gets to it, or if that plan failed); its ``verification`` is set once
            ``compare_state`` is ``done``.
        verify_state: ``pending`` until the exact check ran, then ``done``, or
            ``failed`` with ``verify_message``; ``off`` if the session does not verify.
        verify_message: why the verification failed.
        compare_state: the same for the fields-off plan's exact check.
        plan_time_s: wall time of prepare + plan, s.
        edited_at: ``time.perf_counter()`` of the edit that made this generation.
    """

    generation: int
    scene: Scene
    traj: Trajectory | None
    prepared: PreparedPlan | None
    error: str | None = None
    compare: Trajectory | None = None
    verify_state: VerifyState = "off"
    verify_message: str = ""
    compare_state: VerifyState = "off"
    plan_time_s: float = 0.0
    edited_at: float = 0.0


def min_waypoints_message(scene: Scene) -> str | None:
    """Why a scene's path cannot be planned yet (fewer than two waypoints), or None."""
    n = 0 if scene.path is None else len(scene.path.waypoints)
    if n >= 2 or (scene.path is not None and scene.path.coverage is not None):
        return None
    return (
        f"the path has {n} waypoint{'s' if n != 1 else ''}: click a work surface to add "
        "waypoints (at least 2)"
    )


class Session:
    """The scene being edited, its undo history and its newest plan.

    Args:
        scene: the starting scene.
        compare: also plan every generation with the fields off.
        verify: run the exact verification after every plan.
        start: start the worker threads now (tests may start them later).
        before_first_plan: called once on the planner thread before its first plan (the
            app waits there for a compile of the kernels beside it,
            :class:`app.service.kernels.Kernels`).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        compare: bool = True,
        verify: bool = True,
        start: bool = True,
        before_first_plan: Callable[[], object] | None = None,
    ):
        self._cond = threading.Condition(threading.RLock())
        self._scene = scene
        self._generation = 1
        self._edited_at: dict[int, float] = {1: time.perf_counter()}
        self._undo: list[tuple[Scene, str]] = []
        self._redo: list[tuple[Scene, str]] = []
        self._coalesce: Hashable | None = None
        self._taken = 0  # the generation the planner last took
        self._latest: PlanResult | None = None
        self._check_box: PlanResult | None = None  # the checker's mailbox
        # Held from a result's update to the end of its listeners' calls: the planner
        # and the checker publish on two threads, and a plan heard after its own check
        # would be drawn over it (the check lost, its chart blank, "checking" for good).
        self._emit_lock = threading.RLock()
        self._closed = False
        self._listeners: list[Listener] = []
        self._scene_listeners: list[SceneListener] = []
        self._stage_listeners: list[StageListener] = []
        self._before_first_plan = before_first_plan
        self._tasks = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ff3d-task")
        self._task: str | None = None
        self._task_listeners: list[Callable[[str | None], None]] = []
        self.compare_enabled = compare
        self.verify_enabled = verify
        self._threads = [
            threading.Thread(target=self._plan_loop, name="ff3d-planner", daemon=True),
            threading.Thread(target=self._check_loop, name="ff3d-checker", daemon=True),
        ]
        if start:
            self.start()

    # -- reading -----------------------------------------------------------------------
    @property
    def scene(self) -> Scene:
        with self._cond:
            return self._scene

    @property
    def generation(self) -> int:
        with self._cond:
            return self._generation

    def snapshot(self) -> tuple[Scene, int]:
        """The scene and its generation, read together."""
        with self._cond:
            return self._scene, self._generation

    @property
    def latest(self) -> PlanResult | None:
        """The newest published result (it may be older than :attr:`generation`)."""
        with self._cond:
            return self._latest

    @property
    def can_undo(self) -> bool:
        with self._cond:
            return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        with self._cond:
            return bool(self._redo)

    def edited_at(self, generation: int) -> float:
        with self._cond:
            return self._edited_at.get(generation, 0.0)

    def history(self) -> tuple[Scene, int, list[tuple[Scene, str]], list[tuple[Scene, str]]]:
        """The scene, its generation and the undo and redo steps (oldest first, each a
        scene and its edit's label), read together: what :mod:`app.viewer.session_store` saves."""
        with self._cond:
            return self._scene, self._generation, list(self._undo), list(self._redo)

    # -- listening ---------------------------------------------------------------------
    def subscribe(self, listener: Listener) -> None:
        """Call ``listener(result, what)`` for every published result."""
        self._listeners.append(listener)

    def on_scene_change(self, listener: SceneListener) -> None:
        """Call ``listener(scene, generation)`` after every edit, in the editing thread."""
        self._scene_listeners.append(listener)

    def on_stage(self, listener: StageListener) -> None:
        """Call ``listener(generation, stage)`` when a worker starts a stage, on its thread."""
        self._stage_listeners.append(listener)

    def _enter(self, gen: int, stage: Stage) -> None:
        call_each(self._stage_listeners, gen, stage)

    # -- tasks -------------------------------------------------------------------------
    @property
    def task(self) -> str | None:
        """What the task worker is doing now (its label), or None."""
        with self._cond:
            return self._task

    def on_task(self, listener: Callable[[str | None], None]) -> None:
        """Call ``listener(label)`` when a task starts and ``listener(None)`` when it ends,
        on the task worker."""
        self._task_listeners.append(listener)

    def run_task(self, label: str, fn: Callable[[], T]) -> Future[T]:
        """Run ``fn`` on the session's task worker, after any task before it; never in
        the caller's thread (a viser callback returns at once). ``label`` says what it
        does while it runs (:attr:`task`, the task listeners)."""

        def run() -> T:
            with self._cond:
                self._task = label
            call_each(self._task_listeners, label)
            try:
                return fn()
            finally:
                with self._cond:
                    self._task = None
                call_each(self._task_listeners, None)

        return self._tasks.submit(run)

    # -- editing -----------------------------------------------------------------------
    def edit(
        self,
        change: Callable[[Scene], Scene],
        label: str,
        *,
        coalesce: Hashable | None = None,
        validate: bool = False,
    ) -> int:
        """Apply ``change`` to the current scene atomically and schedule a plan.

        Args:
            change: the current scene to the new one; it may raise
                :class:`~ff3d.errors.InputError` (then nothing changes).
            label: what the edit was (kept with its undo step, logged at debug level).
            coalesce: consecutive edits with the same key (one drag, one slider being
                moved) make a single undo step.
            validate: check the new scene as strictly as a scene file.

        Returns:
            The new generation (the current one if ``change`` returned the same scene).
        """
        with self._cond:
            if self._closed:
                raise RuntimeError("the session is closed")
            old = self._scene
            new = change(old)
            if new is old:
                return self._generation
            if validate:
                validate_scene(new)
            if coalesce is None or coalesce != self._coalesce or not self._undo:
                self._undo.append((old, label))
                del self._undo[:-MAX_UNDO]
            self._coalesce = coalesce
            self._redo.clear()
            gen = self._commit(new, label)
        self._notify_scene(new, gen)
        return gen

    def restore_history(self, undo: list[tuple[Scene, str]], redo: list[tuple[Scene, str]]) -> None:
        """Put back the undo and redo steps of a saved session (:mod:`app.viewer.session_store`),
        so that the first undo after a restart goes where it would have gone before."""
        with self._cond:
            self._undo = list(undo)[-MAX_UNDO:]
            self._redo = list(redo)
            self._coalesce = None

    def load(self, scene: Scene, label: str = "open scene") -> int:
        """Replace the whole scene (undoable)."""
        return self.edit(lambda _: scene, label)

    def undo(self) -> bool:
        """Go back one edit; False if there is nothing to undo."""
        with self._cond:
            if not self._undo:
                return False
            scene, label = self._undo.pop()
            self._redo.append((self._scene, label))
            self._coalesce = None
            gen = self._commit(scene, f"undo {label}")
        self._notify_scene(scene, gen)
        return True

    def redo(self) -> bool:
        """Re-apply the last undone edit; False if there is none."""
        with self._cond:
            if not self._redo:
                return False
            scene, label = self._redo.pop()
            self._undo.append((self._scene, label))
            self._coalesce = None
            gen = self._commit(scene, f"redo {label}")
        self._notify_scene(scene, gen)
        return True

    def _commit(self, scene: Scene, label: str) -> int:
        self._scene = scene
        self._generation += 1
        self._edited_at[self._generation] = time.perf_counter()
        for g in [g for g in self._edited_at if g < self._generation - 64]:
            del self._edited_at[g]
        log.debug("generation %d: %s", self._generation, label)
        self._cond.notify_all()
        return self._generation

    def _notify_scene(self, scene: Scene, gen: int) -> None:
        call_each(self._scene_listeners, scene, gen)

    # -- waiting (tests, measurements) --------------------------------------------------
    def wait(
        self,
        generation: int | None = None,
        *,
        what: Literal["plan", "compare", "verify", "compare_verify"] = "plan",
        timeout: float = 30.0,
    ) -> PlanResult:
        """Block until the result of ``generation`` (default: the current one) or a
        newer one is published, with its comparison or verification if asked.

        Raises:
            TimeoutError: if it does not come within ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            g = self._generation if generation is None else generation
            while True:
                r = self._latest
                if r is not None and r.generation >= g and self._has(r, what):
                    return r
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no {what} result for generation {g} in {timeout} s")
                self._cond.wait(left)

    @staticmethod
    def _has(r: PlanResult, what: str) -> bool:
        if what == "plan" or r.traj is None:
            return True
        if what == "compare":
            return r.compare is not None
        if what == "compare_verify":
            return r.compare_state != "pending"
        return r.verify_state not in ("pending",)

    # -- workers -----------------------------------------------------------------------
    def start(self) -> None:
        for t in self._threads:
            if not t.is_alive():
                t.start()

    def close(self) -> None:
        """Stop the workers (a plan in progress finishes and is dropped)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._tasks.shutdown(wait=False, cancel_futures=True)
        for t in self._threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(timeout=5.0)

    def _plan_loop(self) -> None:
        if self._before_first_plan is not None:
            try:
                self._before_first_plan()
            except Exception as e:  # plan anyway (compiling here if need be)
                describe_error(e)
        while True:
            with self._cond:
                while not self._closed and self._generation == self._taken:
                    self._cond.wait()
                if self._closed:
                    return
                gen, scene = self._generation, self._scene
                edited_at = self._edited_at.get(gen, 0.0)
                self._taken = gen
            self._enter(gen, "planning")
            result = self._plan_one(gen, scene, edited_at)
            with self._emit_lock:  # heard before the checker can publish its check
                with self._cond:
                    if self._closed:
                        return
                    if gen != self._generation:
                        continue  # superseded while planning: never drawn
                    self._latest = result
                    if result.traj is not None:
                        self._check_box = result
                    self._cond.notify_all()
                self._emit(result, "plan")

    def _plan_one(self, gen: int, scene: Scene, edited_at: float) -> PlanResult:
        t0 = time.perf_counter()
        missing = min_waypoints_message(scene)
        if missing is not None:
            return PlanResult(gen, scene, None, None, error=missing, edited_at=edited_at)
        try:
            prep = prepare(scene)
            traj = plan(scene, prepared=prep)
        except Exception as e:
            return PlanResult(gen, scene, None, None, error=describe_error(e), edited_at=edited_at)
        state: VerifyState = "pending" if self.verify_enabled else "off"
        both = self.verify_enabled and self.compare_enabled
        return PlanResult(
            gen,
            scene,
            traj,
            prep,
            verify_state=state,
            compare_state="pending" if both else "off",
            plan_time_s=time.perf_counter() - t0,
            edited_at=edited_at,
        )

    def _check_loop(self) -> None:
        while (job := self._next_check()) is not None:
            if job.verify_state == "pending":
                self._verify(job)  # first: the plan on screen, exactly checked, then the rest
            if self.compare_enabled and job.compare is None and not self._compare(job):
                continue  # superseded meanwhile
            if job.compare_state == "pending" and not self._superseded(job.generation):
                self._verify_compare(job.generation)

    def _superseded(self, gen: int) -> bool:
        """A newer plan waits for the checker, or a newer edit was made."""
        with self._cond:
            return self._check_box is not None or gen != self._generation

    def _next_check(self) -> PlanResult | None:
        """The newest plan waiting for its comparison and check (None: closed)."""
        with self._cond:
            while not self._closed and self._check_box is None:
                self._cond.wait()
            if self._closed:
                return None
            job, self._check_box = self._check_box, None
        assert job is not None and job.traj is not None and job.prepared is not None
        return job

    def _compare(self, job: PlanResult) -> bool:
        """Plan ``job``'s scene with the fields off and publish it; False if stale."""
        assert job.prepared is not None
        self._enter(job.generation, "comparing")
        try:
            off = job.scene.replace(planner=dataclasses.replace(job.scene.planner, fields=False))
            prep_off = dataclasses.replace(job.prepared, scene=off)
            cmp = plan(off, prepared=prep_off)
        except Exception as e:  # no comparison (a bug is logged); the check goes on
            describe_error(e)
            return self._publish(job.generation, compare_state="failed")
        return self._publish(job.generation, compare=cmp)

    def _verify(self, job: PlanResult) -> None:
        assert job.traj is not None and job.prepared is not None
        self._enter(job.generation, "checking")
        try:
            v = verify(job.traj, job.prepared)
        except Exception as e:
            self._publish(job.generation, verify_state="failed", verify_message=describe_error(e))
            return
        self._publish(job.generation, verification=v, verify_state="done")

    def _verify_compare(self, gen: int) -> None:
        """The exact check of the fields-off plan of generation ``gen`` (what it hits)."""
        with self._cond:
            r = self._latest
        if r is None or r.generation != gen or r.compare is None or r.prepared is None:
            return
        self._enter(gen, "checking_compare")
        cmp = r.compare
        try:
            v = verify(cmp, dataclasses.replace(r.prepared, scene=cmp.scene))
        except Exception as e:  # the plan's own check stands; this one says why not
            describe_error(e)
            self._publish(gen, compare_state="failed")
            return
        self._publish(gen, compare=dataclasses.replace(cmp, verification=v), compare_state="done")

    def _publish(self, gen: int, *, verification: Any = None, **changes: Any) -> bool:
        """Update the newest result if it still is ``gen``; False if it is stale. The
        listeners hear the updates in the order they were made (:attr:`_emit_lock`)."""
        with self._emit_lock:
            with self._cond:
                r = self._latest
                if self._closed or r is None or r.generation != gen or gen != self._generation:
                    return False
                if verification is not None and r.traj is not None:
                    changes["traj"] = dataclasses.replace(r.traj, verification=verification)
                r = dataclasses.replace(r, **changes)
                self._latest = r
                self._cond.notify_all()
            if "compare_state" in changes and changes["compare_state"] != "pending":
                what = "compare_verify"
            else:
                what = "compare" if "compare" in changes else "verify"
            self._emit(r, what)
        return True

    def _emit(self, result: PlanResult, what: str) -> None:
        call_each(self._listeners, result, what)
