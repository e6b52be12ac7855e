"""The planner's compiled kernels, made ready once, and how every face waits for them.

numba compiles ff3d's kernels into its cache (about a minute of CPU on 2 cores) and
every process after loads them (a second). The compile is a step of the install:
``ff3d compile`` (:func:`compile_all` in this process) plans and checks the default scene
and a numeric-IK arm's, reports on their robots and lays a coat, which compiles every
kernel, then marks them ready (:func:`ff3d._compile.mark_kernels_ready`).

A face that finds them ready loads them in its own process at its first plan. One that
does not (the install's compile was skipped, or the kernel sources changed) knows a
compile is ahead, and one state machine (:class:`Kernels`) says what happens::

    idle ──start()──▶ ready        compiled for these sources on this machine: loaded
      │                            here at the first plan
      └───start()──▶ compiling ──▶ ready    a child process (``python -m
                          │                 app.service.kernels``) compiles them; the app
                          │                 says so on its work line, the REST API answers
                          │                 503 with Retry-After, the faces then load them
                          └──────▶ failed   the faces plan anyway (numba compiles what each
                                            needs in its own process)

The command line needs no state: ``ff3d plan`` without a compile says so on stderr and
lets numba compile what it runs (the same minute, once). One compile runs at a time per
cache folder (a lock in it); a second one waits and then only loads. The child exits with
its parent (:func:`exit_with_parent`): a killed server leaves no compile running, and no
planning worker either.

Whether a kernel is compiled rather than loaded is what numba says: its
``numba:compile`` event fires for a compile and never for a cache hit
(:func:`watch_compiles`).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

from ff3d.processes import PARENT_ENV, exit_with_parent

log = logging.getLogger(__name__)

#: How long compiling every kernel takes on a 2-core machine, s (measured: 57 to 61 s of
#: CPU for what :func:`compile_all` compiles).
COMPILE_ESTIMATE_S = 60.0
#: The longest a face waits for the compile, s (then it plans anyway).
MAX_WAIT_S = 600.0
#: The scene whose plan compiles the numeric IK's kernels (an arm that is not OPW).
NUMERIC_IK_SCENE = "ur10e_wall"
#: The lock that keeps a second compile from running beside a first.
LOCK_NAME = "ff3d-compile.lock"

State = Literal["idle", "ready", "compiling", "failed"]

#: A small scene that runs every part of a plan (imports, kernels, the exact check,
#: JSON): the arm under a ceiling, a duct beside the path, 0.2 m of path (67 steps). A
#: REST worker plans it when it starts (:func:`warm_worker`); tests plan it too.
WARM_UP_SCENE: dict[str, Any] = {
    "format": "ff3d-scene/2",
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


# ---------------------------------------------------------------------------------------
# numba's compiles, watched


class _CompileWatch:
    """Counts the numba compiles running now in this process (``numba:compile``)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.running = 0
        self.since: float | None = None  # monotonic time the current compiles began
        self.total = 0
        self.listeners: list[Callable[[bool], None]] = []

    def started(self) -> None:
        with self._lock:
            self.running += 1
            self.total += 1
            first = self.running == 1
            if first:
                self.since = time.monotonic()
        if first:
            self._tell(True)

    def ended(self) -> None:
        with self._lock:
            self.running = max(0, self.running - 1)
            last = self.running == 0
            if last:
                self.since = None
        if last:
            self._tell(False)

    def _tell(self, compiling: bool) -> None:
        for cb in list(self.listeners):
            try:
                cb(compiling)
            except Exception:  # a listener's bug must not break a compile
                log.exception("compile listener failed")


_WATCH: _CompileWatch | None = None
_WATCH_LOCK = threading.Lock()


def watch_compiles() -> _CompileWatch:
    """This process's numba compiles, watched from the first call on (idempotent)."""
    global _WATCH
    with _WATCH_LOCK:
        if _WATCH is None:
            from numba.core import event

            watch = _CompileWatch()

            class _Listener(event.Listener):  # type: ignore[misc]
                def on_start(self, ev: Any) -> None:
                    watch.started()

                def on_end(self, ev: Any) -> None:
                    watch.ended()

            event.register("numba:compile", _Listener())
            _WATCH = watch
        return _WATCH


def kernels_loaded() -> bool:
    """The step kernel is already compiled or loaded in this process (a second app in
    the same process, the tests)."""
    if "ff3d.planning.step" not in sys.modules:
        return False
    from ff3d.planning.step import run_steps_nb

    return bool(run_steps_nb.signatures)


def kernels_ready() -> bool:
    """Loaded here, or compiled into numba's cache for these sources on this machine."""
    from ff3d._compile import kernels_ready as cached

    return kernels_loaded() or cached()


# ---------------------------------------------------------------------------------------
# the compile


def compile_all() -> bool:
    """Compile (or load) every kernel in this process and mark them ready; True if
    anything was compiled rather than loaded."""
    from app.service.defaults import DEFAULT_SCENE
    from ff3d._compile import mark_kernels_ready
    from ff3d.coverage.coat import warm_up as warm_up_coat
    from ff3d.data import scene_file
    from ff3d.kinematics.arm import robot_report
    from ff3d.pipeline.plan import plan
    from ff3d.planning.planner import prepare
    from ff3d.planning.reach import check_reach
    from ff3d.scene import load_scene
    from ff3d.verification.check import verify

    watch = watch_compiles()
    before = watch.total
    for name in (DEFAULT_SCENE, NUMERIC_IK_SCENE):  # what ff3d plan, check and robot run
        scene = load_scene(scene_file(name))
        prep = prepare(scene)
        check_reach(prep)
        verify(plan(scene, prepared=prep), prep)
        robot_report(prep.robot)
    warm_up_coat()  # a coverage path's coat
    mark_kernels_ready()
    return watch.total > before


def _lock(wait: bool) -> Any:
    """The compile's lock in the kernels' cache folder, held, with this process's id in
    it; ``wait``: until another compile has let it go (None: another compile holds it
    and ``not wait``, or there is no cache folder to compile into)."""
    import fcntl

    from ff3d._compile import cache_folder

    folder = cache_folder()
    if folder is None:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    f = (folder / LOCK_NAME).open("a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except OSError:
        f.close()
        return None
    f.truncate(0)
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


def compile_locked(say: Callable[..., None] = lambda **_: None) -> tuple[bool, float]:
    """:func:`compile_all` under the cache folder's lock (after any other compile: then
    it only loads); ``say`` hears ``compiling=True`` when numba starts to compile.
    Returns (compiled anything, seconds)."""
    t0 = time.perf_counter()
    lock = _lock(wait=True)
    said: list[bool] = []

    def compiling(on: bool) -> None:
        if on and not said:
            said.append(True)
            say(compiling=True)

    watch_compiles().listeners.append(compiling)
    try:
        compiled = compile_all()
    finally:
        watch_compiles().listeners.remove(compiling)
        if lock is not None:
            lock.close()
    return compiled, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """The child a face starts (:meth:`Kernels.start`): compile at a low priority (the
    user's page and plans first), saying on stdout, as JSON lines, when numba starts to
    compile and when it is done."""

    def say(**msg: Any) -> None:
        print(json.dumps(msg), flush=True)

    exit_with_parent()
    os.nice(10)
    compiled, seconds = compile_locked(say)
    say(done=True, seconds=seconds, compiled=compiled)
    return 0


# ---------------------------------------------------------------------------------------
# the state machine


class Kernels:
    """The kernels of one server process and the compile it may have started.

    ``state``: see the module's diagram. ``listeners`` hear every change of state (on
    the compile's thread); :meth:`wait` blocks until the state is final.
    """

    #: The compile's command line (a child process).
    COMMAND = (sys.executable, "-m", "app.service.kernels")

    def __init__(
        self,
        *,
        command: tuple[str, ...] = COMMAND,
        is_ready: Callable[[], bool] = kernels_ready,
    ) -> None:
        """``command`` and ``is_ready``: the compile's command line and the test of
        whether the kernels are ready (the defaults but in tests of the states)."""
        self._command, self._is_ready = command, is_ready
        self._cond = threading.Condition()
        self.state: State = "idle"
        self.started_at = 0.0  # time.monotonic() of start()
        self.compile_started_at: float | None = None
        self.seconds: float | None = None  # start() to ready/failed
        self.message = ""
        self._proc: subprocess.Popen[str] | None = None
        self.listeners: list[Callable[[State], None]] = []

    def start(self) -> State:
        """``ready`` if the kernels are, else start the compile (non-blocking)."""
        with self._cond:
            if self.state != "idle":
                return self.state
            self.started_at = time.monotonic()
            if self._is_ready():
                self.seconds = 0.0
                self._set("ready")
                return self.state
            try:
                self._proc = subprocess.Popen(
                    list(self._command),
                    stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                    text=True, env={**os.environ, PARENT_ENV: str(os.getpid())},
                )  # fmt: skip
            except OSError as e:
                self.message = f"could not start the compile: {e}"
                self._set("failed")
                return self.state
            self.compile_started_at = self.started_at
            self._set("compiling")
        threading.Thread(target=self._follow, name="ff3d-compile", daemon=True).start()
        return "compiling"

    @property
    def busy(self) -> bool:
        """The compile runs."""
        return self.state == "compiling"

    def compiling_for_s(self) -> float | None:
        """How long the compile has run, s (None: none runs)."""
        at = self.compile_started_at
        return None if self.state != "compiling" or at is None else time.monotonic() - at

    def retry_after_s(self) -> int:
        """Whole seconds until the compile is probably done (for a Retry-After)."""
        ran = self.compiling_for_s() or 0.0
        return int(min(600, max(5, COMPILE_ESTIMATE_S - ran + 5)))

    def _set(self, state: State) -> None:
        self.state = state
        self._cond.notify_all()
        for cb in list(self.listeners):
            try:
                cb(state)
            except Exception:
                log.exception("kernels listener failed")

    def _follow(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        for _ in self._proc.stdout:  # the child's progress; only its end decides
            pass
        code = self._proc.wait()
        with self._cond:
            self.seconds = time.monotonic() - self.started_at
            if code == 0:
                self._set("ready")
            else:
                self.message = f"compiling the kernels failed (exit code {code})"
                self._set("failed")

    def wait(self, timeout: float = MAX_WAIT_S) -> State:
        """Block until the state is ``ready`` or ``failed`` (or ``timeout`` s passed)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.state in ("idle", "compiling"):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            return self.state

    def close(self) -> None:
        """Stop the compile if it still runs (the server is stopping)."""
        with self._cond:
            proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()


# ---------------------------------------------------------------------------------------
# a REST worker


def warm_worker() -> None:
    """A REST planning worker's start (the process pool's initializer): plan
    :data:`WARM_UP_SCENE`, so that imports and kernels are loaded before its first
    request."""
    from app.service.planning import plan_item
    from app.service.settings import PlanLimits

    exit_with_parent()
    t0 = time.perf_counter()
    r = plan_item({"scene": WARM_UP_SCENE}, PlanLimits())
    if r.status_code != 200:
        log.warning("worker warm-up plan failed: %s", r.body[:500])
    log.debug("worker %d warm in %.2f s", os.getpid(), time.perf_counter() - t0)


if __name__ == "__main__":
    sys.exit(main())
