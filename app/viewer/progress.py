"""The work the app is doing, shown from the first frame at the top of the panel: one
line and a thin progress bar.

States, in the order a plan goes through them (:func:`work_state`):

- ``compiling``: the planner's kernels are being compiled (when the install's ``ff3d
  compile`` was skipped: about :data:`~app.service.kernels.COMPILE_ESTIMATE_S` s; the bar
  follows the time it has taken so far against that);
- ``working``: a job the user asked for on the plan runs on the session's task worker
  (a controller program being timed, checked and written), and what it is;
- ``planning``: the newest edit is being planned (the plan drawn, if any, is the
  previous one, dimmed after :data:`DIM_AFTER_S`);
- ``checking``: the plan is drawn; the fields-off plan and the exact FCL check run;
- ``ready``: the plan is exactly checked (with how many warnings);
- ``failed``: there is no usable plan, and why (no path yet, an IK failure that stops
  the plan, a failed check).
"""

from __future__ import annotations

import html
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import viser

from app.service.kernels import COMPILE_ESTIMATE_S
from app.viewer.session import PlanResult
from app.viewer.wiring import set_value

#: The previous plan is dimmed once a new one has taken this long (s): quick re-plans
#: (a drag) do not flicker.
DIM_AFTER_S = 0.3
#: While compiling, the line is refreshed this often (s).
TICK_S = 1.0

WorkKind = Literal["compiling", "working", "planning", "checking", "ready", "failed"]
_COLOURS: dict[str, tuple[str, Literal["blue", "cyan", "green", "red"]]] = {
    "compiling": ("#1971c2", "blue"),
    "working": ("#0c8599", "cyan"),
    "planning": ("#1971c2", "blue"),
    "checking": ("#0c8599", "cyan"),
    "ready": ("#2b8a3e", "green"),
    "failed": ("#c92a2a", "red"),
}


@dataclass(frozen=True)
class Work:
    """What is shown: the state, its line of text, the bar's percent and animation."""

    kind: WorkKind
    text: str
    percent: float
    animated: bool


def work_state(
    compiling_for_s: float | None,
    generation: int,
    result: PlanResult | None,
    n_warnings: int = 0,
    task: str | None = None,
) -> Work:
    """The state to show.

    Args:
        compiling_for_s: how long kernels have been compiling (in the compile beside the
            app, :class:`~app.service.kernels.Kernels`, or in its own process), or None
            if none is.
        generation: the session's newest edit.
        result: the newest plan published (possibly of an older edit).
        n_warnings: the warnings listed for ``result``.
        task: what the session's task worker is doing (:attr:`Session.task`), or None.
    """
    if compiling_for_s is not None:
        est = COMPILE_ESTIMATE_S
        return Work(
            "compiling",
            f"Compiling the planner (once: the install's `ff3d compile` was not run; about"
            f" {est:.0f} s, {compiling_for_s:.0f} s so far)…",
            min(60.0, 60.0 * compiling_for_s / est),
            True,
        )
    if task is not None:
        return Work("working", f"{task}…", 50.0, True)
    if result is None or result.generation < generation:
        again = result is not None and result.traj is not None
        text = "Re-planning… (the previous plan is drawn, dimmed)" if again else "Planning…"
        return Work("planning", text, 65.0, True)
    if result.traj is None:
        return Work("failed", f"Failed: {result.error}", 100.0, False)
    traj = result.traj
    if result.verify_state == "pending":
        return Work(
            "checking", "Checking exactly (FCL) and planning with the fields off…", 85.0, True
        )
    if traj.ik_failure is not None:
        f = traj.ik_failure
        return Work(
            "failed", f"Failed: the plan stops at {f.time_s:.1f} s, IK {f.reason} ({f.message})",
            100.0, False,
        )  # fmt: skip
    if result.verify_state == "failed":
        return Work("failed", f"Failed: the exact check: {result.verify_message}", 100.0, False)
    note = f", {n_warnings} warning{'s' if n_warnings != 1 else ''} below" if n_warnings else ""
    ready = f"Ready: {traj.n_steps} steps planned and checked{note}."
    return Work("ready", ready, 100.0, False)


class WorkStatus:
    """The line and the bar at the top of the panel, refreshed from ``read`` (the app's
    sources) on every event and, while compiling, once a second."""

    def __init__(self, gui: viser.GuiApi, read: Callable[[], Work]):
        self._read = read
        self._lock = threading.Lock()
        self.line = gui.add_html(_html(Work("planning", "Starting…", 2.0, True)))
        self.bar = gui.add_progress_bar(2.0, animated=True, color="blue")
        self.work: Work | None = None
        self._closed = False
        self._ticker: threading.Thread | None = None
        self._soon = threading.Condition(self._lock)  # update_soon's requests
        self._wanted = False
        self._updater: threading.Thread | None = None

    def refresh(self) -> Work:
        """Show the current state (only what changed is sent) and return it."""
        return self._refresh()

    def update(self, *_: object) -> None:
        """:meth:`refresh`, as a listener (any arguments)."""
        self._refresh()

    def update_soon(self, *_: object) -> None:
        """:meth:`refresh` on the work line's own thread, as a listener that returns at
        once: the planner calls its stage listeners before it plans, and the line's
        sources may wait for the app's lock while a redraw holds it. Requests made
        while one refresh runs are served by one more."""
        with self._lock:
            if self._closed:
                return
            self._wanted = True
            if self._updater is None:
                self._updater = threading.Thread(
                    target=self._serve_soon, name="ff3d-work-line", daemon=True
                )
                self._updater.start()
            self._soon.notify()

    def _serve_soon(self) -> None:
        while True:
            with self._lock:
                while not self._wanted and not self._closed:
                    self._soon.wait()
                if self._closed:
                    return
                self._wanted = False
            self._refresh()

    def _refresh(self) -> Work:
        w = self._read()
        with self._lock:
            if self._closed:
                return w
            if w != self.work:
                self.line.content = _html(w)
                set_value(self.bar, w.percent)
                self.bar.animated = w.animated
                self.bar.color = _COLOURS[w.kind][1]
                self.work = w  # last: what is shown is all of it
            if w.kind == "compiling" and self._ticker is None:
                self._ticker = threading.Thread(target=self._tick, name="ff3d-work", daemon=True)
                self._ticker.start()
        return w

    def _tick(self) -> None:
        while True:
            time.sleep(TICK_S)
            with self._lock:
                if self._closed:
                    return
            w = self.refresh()
            if w.kind != "compiling":
                with self._lock:
                    self._ticker = None
                return

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._soon.notify_all()


def _html(w: Work) -> str:
    colour = _COLOURS[w.kind][0]
    return (
        f"<div style='padding:0.4em 0.75em 0.1em;font-size:0.9em;line-height:1.35;"
        f"color:{colour};overflow-wrap:anywhere' data-ff3d-work='{w.kind}'>"
        f"<b>{html.escape(w.text)}</b></div>"
    )
