"""The Status folder: what the newest plan is (steps, times, clearance, min Cx) and what
to look at in it (waypoints out of reach, IK failures, collisions, joint-limit and
joint-speed hits). Each warning is its whole message (wrapped, with the bodies named as
the app names them: ``wrist (link5)``) and a button that jumps to its time and paints
the colliding body and obstacle.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import viser

from app.viewer.actions import Actions
from app.viewer.bodies import body_label
from app.viewer.session import PlanResult

if TYPE_CHECKING:
    from ff3d.planning.trajectory import Trajectory

#: Each shown plan's summary, made once: the status shows it after the plan, after its
#: check and after every edit (a millisecond each time, on the threads a drag waits
#: for). A published plan is never changed (its check makes a new trajectory).
_SUMMARIES: weakref.WeakKeyDictionary[Trajectory, dict[str, Any]] = weakref.WeakKeyDictionary()
_SUMMARIES_LOCK = threading.Lock()


def plan_summary(traj: Trajectory) -> dict[str, Any]:
    """``traj.summary()`` of a published plan, made once (do not change the dict)."""
    with _SUMMARIES_LOCK:
        s = _SUMMARIES.get(traj)
    if s is None:
        s = traj.summary()
        with _SUMMARIES_LOCK:
            _SUMMARIES[traj] = s
    return s


#: Most warnings listed (the rest are counted).
MAX_WARNINGS = 8


@dataclass(frozen=True)
class PlanWarning:
    """One thing the user should look at: when (s, or None) and what; ``kind`` is
    ``error``, ``reach``, ``ik``, ``collision``, ``limit`` or ``robot`` (missing visual
    meshes, the remedy a plan needed); a collision's ``body``
    (as the exact check names it) and ``obstacle``."""

    time_s: float | None
    text: str
    kind: str
    body: str | None = None
    obstacle: str | None = None


def collision_text(c: Mapping[str, Any], result: PlanResult | None) -> str:
    """One collision of the exact check in words: ``wrist (link5) hits flank from 23.4
    to 25.1 s, 12.3 mm deep``."""
    robot = None if result is None or result.prepared is None else result.prepared.robot
    scene = None if result is None else result.scene
    body = body_label(str(c.get("body", "?")), robot, scene)
    t0, t1 = c.get("first_time_s"), c.get("last_time_s")
    when = ""
    if isinstance(t0, (int, float)):
        when = (
            f" at {t0:.1f} s"
            if t1 is None or abs(t1 - t0) < 1e-9
            else f" from {t0:.1f} to {t1:.1f} s"
        )
    d = c.get("min_distance_m")
    depth = f", {-1e3 * d:.1f} mm deep" if isinstance(d, (int, float)) and d < 0 else ""
    return f"{body} hits {c.get('obstacle', '?')}{when}{depth}"


def plan_warnings(
    result: PlanResult, unreachable: Mapping[int, str] | None = None
) -> list[PlanWarning]:
    """Waypoints out of reach, IK failures, collisions and joint-limit hits of a result,
    in time order (those without a time first)."""
    out: list[PlanWarning] = []
    if result.error is not None:
        out.append(PlanWarning(None, f"Cannot plan: {result.error}", "error"))
    for i, why in sorted((unreachable or {}).items()):
        out.append(PlanWarning(None, f"Waypoint {i + 1} is out of the arm's reach: {why}", "reach"))
    traj = result.traj
    if traj is None:
        return out
    if traj.ik_failure is not None:
        f = traj.ik_failure
        out.append(
            PlanWarning(
                f.time_s, f"The plan stops here, IK failure ({f.reason}): {f.message}", "ik"
            )
        )
    if result.verify_state == "done" and traj.verification is not None:
        s = plan_summary(traj)
        dt = traj.scene.planner.dt_s
        for c in s.get("collisions") or []:
            t = float(c.get("first_time_s", (c.get("first_step") or 0) * dt))
            out.append(PlanWarning(
                t, "Collision: " + collision_text(c, result), "collision",
                str(c.get("body")), str(c.get("obstacle")),
            ))  # fmt: skip
        for key, what in (
            ("joint_limit_violations", "joint limit"),
            ("joint_speed_violations", "joint speed limit"),
        ):
            for v in s.get(key) or []:
                t = float((v.get("first_step") or 0) * dt)
                text = f"{what.capitalize()}: {v.get('joint', '?')} at t = {t:.1f} s"
                out.append(PlanWarning(t, text, "limit"))
    # the robot's loader (visual meshes missing) and the remedies (the engine's words)
    from ff3d.planning.trajectory import ROBOT_WARNINGS_KEY
    from ff3d.planning.trajectory import plan_warnings as engine_warnings

    robot = [*traj.extra.get(ROBOT_WARNINGS_KEY, ()), *engine_warnings(None, traj.extra.get("remedies"))]  # fmt: skip
    out += [PlanWarning(None, text, "robot") for text in robot]
    out.sort(key=lambda w: (w.time_s is not None, w.time_s or 0.0))
    return out


#: The exact check's body classes as the summary names them.
CLASS_NAMES = {
    "robot": "arm", "tool": "gun", "stream": "stream", "stream_surface": "stream at its surface"
}  # fmt: skip


def summary_markdown(result: PlanResult | None, planning: bool) -> str:
    """The plan in a few lines (markdown, the app's display units); ``planning``: a
    newer edit is being planned."""
    if result is None:
        return "No plan yet."
    head = " *(re-planning…)*" if planning else ""
    if result.traj is None:
        return f"**No plan**{head}: {result.error}"
    traj = result.traj
    s = plan_summary(traj)
    lines = [
        f"**{s['steps']} steps**, sim **{s['sim_time_s']:.1f} s**, compute "
        f"**{1e3 * s['compute_time_s']:.0f} ms**{head}",
        f"path {1e3 * s['path_length_m']:.0f} mm at {1e3 * traj.scene.planner.speed_mps:.0f} mm/s; "
        f"{'completed' if s['completed'] else 'stopped early'}"
        f"{'' if traj.scene.planner.fields else '; **fields off**'}",
    ]
    if result.verify_state == "done" and s.get("min_clearance_m") is not None:
        lines.append(f"min clearance **{1e3 * s['min_clearance_m']:.1f} mm** (exact)")
        by = s.get("min_clearance_by_class_m") or {}
        parts = [f"{CLASS_NAMES.get(k, k)} {1e3 * v:.1f}" for k, v in by.items() if v is not None]
        if parts:
            lines.append("by body (mm): " + ", ".join(parts))
    elif result.verify_state == "pending":
        lines.append("min clearance: checking exactly…")
    elif result.verify_state == "failed":
        lines.append(f"min clearance: the exact check failed: {result.verify_message}")
    cx = ", ".join(f"{k} {v:.3f}" for k, v in s["min_cx"].items() if v is not None)
    lines.append(f"min Cx: {cx}")
    lines.append(
        f"oscillation ({traj.scene.planner.moment_mode} mode): stream angular acceleration "
        f"RMS {s['stream_ang_acc_rms_rad_s2']:.3f}, max {s['stream_ang_acc_max_rad_s2']:.2f} "
        f"rad/s², {s['stream_reversals']} reversals under a field, nozzle speed jitter "
        f"{1e3 * s['nozzle_speed_jitter_mps']:.1f} mm/s"
    )
    if traj.scene.stream.variable:
        lines.append(
            f"stream length {1e3 * s['stream_length_min_m']:.0f} to "
            f"{1e3 * s['stream_length_max_m']:.0f} mm"
        )
    if s.get("joint_limit_steps"):
        lines.append(f"joint-limit field acted at {s['joint_limit_steps']} steps")
    return "  \n".join(lines)


@dataclass
class StatusControls:
    """The summary and the warnings (text and jump buttons)."""

    actions: Actions
    gui: viser.GuiApi
    summary: viser.GuiMarkdownHandle
    warnings_folder: viser.GuiFolderHandle
    warnings_note: viser.GuiMarkdownHandle
    warning_texts: list[viser.GuiMarkdownHandle] = field(default_factory=list)
    warning_buttons: list[viser.GuiButtonHandle] = field(default_factory=list)
    _shown: tuple[Any, ...] = ()

    def show(
        self, result: PlanResult, planning: bool, unreachable: Mapping[int, str] | None = None
    ) -> None:
        """Show ``result`` (the warning list is rebuilt only when it changed)."""
        self.summary.content = summary_markdown(result, planning)
        warnings = plan_warnings(result, unreachable)
        key = tuple((w.time_s, w.text) for w in warnings)
        if key == self._shown:
            return
        self._shown = key
        for text in self.warning_texts:
            text.remove()
        for button in self.warning_buttons:
            button.remove()
        self.warning_texts, self.warning_buttons = [], []
        with self.warnings_folder:
            for w in warnings[:MAX_WARNINGS]:
                self._add(w)
        extra = len(warnings) - MAX_WARNINGS
        self.warnings_note.content = (
            "None." if not warnings else
            ("" if not any(w.time_s is not None for w in warnings) else
             "A button jumps to the time and paints the bodies involved.")
            + (f" And {extra} more." if extra > 0 else "")
        )  # fmt: skip

    def _add(self, w: PlanWarning) -> None:
        colour = "#c92a2a" if w.kind in ("error", "collision", "ik", "reach") else "#d9480f"
        when = f"**{w.time_s:.1f} s** · " if w.time_s is not None else ""
        self.warning_texts.append(
            self.gui.add_markdown(f"<span style='color:{colour}'>⚠</span> {when}{w.text}")
        )
        t = w.time_s
        if t is None:
            return
        b = self.gui.add_button(
            f"Jump to {t:.1f} s", color="red" if w.kind != "limit" else "orange",
            icon=viser.Icon.PLAYER_SKIP_FORWARD, hint=w.text,
        )  # fmt: skip
        body, obstacle = w.body, w.obstacle
        self.actions.wire.on_click(
            b, "Jump", lambda _: self.actions.jump_to(t, body=body, obstacle=obstacle)
        )
        self.warning_buttons.append(b)


def build(gui: viser.GuiApi, actions: Actions) -> StatusControls:
    with gui.add_folder("Status"):
        summary = gui.add_markdown("")
        warnings_folder = gui.add_folder("Warnings")
        with warnings_folder:
            warnings_note = gui.add_markdown("None.")
    return StatusControls(actions, gui, summary, warnings_folder, warnings_note)
