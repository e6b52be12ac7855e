"""The Status folder: what the newest plan is (steps, times, clearance, min Cx) and what
to look at in it (IK failures, collisions, joint-limit and joint-speed hits), each
warning a button that jumps to its time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import viser

from app.viewer.actions import Actions
from app.viewer.session import PlanResult

#: Most warnings listed as buttons (the rest are counted).
MAX_WARNING_BUTTONS = 8


@dataclass(frozen=True)
class PlanWarning:
    """One thing the user should look at: when (s, or None) and what; ``kind`` is
    ``error``, ``ik``, ``collision`` or ``limit``."""

    time_s: float | None
    text: str
    kind: str


def plan_warnings(result: PlanResult) -> list[PlanWarning]:
    """IK failures, collisions and joint-limit hits of a result, in time order."""
    out: list[PlanWarning] = []
    if result.error is not None:
        out.append(PlanWarning(None, f"Cannot plan: {result.error}", "error"))
    traj = result.traj
    if traj is None:
        return out
    if traj.ik_failure is not None:
        f = traj.ik_failure
        out.append(PlanWarning(f.time_s, f"IK failure ({f.reason}): {f.message}", "ik"))
    if result.verify_state == "done" and traj.verification is not None:
        s = traj.summary()
        dt = traj.scene.planner.dt_s
        out += [_collision(c, dt) for c in s.get("collisions") or []]
        for key, what in (
            ("joint_limit_violations", "joint limit"),
            ("joint_speed_violations", "joint speed limit"),
        ):
            for v in s.get(key) or []:
                t = float((v.get("first_step") or 0) * dt)
                text = f"{what.capitalize()}: {v.get('joint', '?')} at t = {t:.1f} s"
                out.append(PlanWarning(t, text, "limit"))
    out.sort(key=lambda w: (w.time_s is not None, w.time_s or 0.0))
    return out


def _collision(c: dict[str, Any], dt: float) -> PlanWarning:
    t = float(c.get("first_time_s", (c.get("first_step") or 0) * dt))
    d = c.get("min_distance_m")
    depth = f", {-1e3 * d:.1f} mm deep" if isinstance(d, (int, float)) and d < 0 else ""
    until = c.get("last_time_s")
    span = f"–{until:.1f} s" if isinstance(until, (int, float)) else ""
    text = (
        f"Collision: {c.get('body', '?')} with {c.get('obstacle', '?')}, t = {t:.1f}{span}{depth}"
    )
    return PlanWarning(t, text, "collision")


def summary_markdown(result: PlanResult | None, planning: bool) -> str:
    """The plan in a few lines (markdown); ``planning``: a newer edit is being planned."""
    if result is None:
        return (
            "Planning… (the first plan after an install also compiles the planner: about "
            "half a minute, once)"
        )
    head = " *(re-planning…)*" if planning else ""
    if result.traj is None:
        return f"**No plan**{head}: {result.error}"
    traj = result.traj
    s = traj.summary()
    lines = [
        f"**{s['steps']} steps**, sim **{s['sim_time_s']:.1f} s**, compute "
        f"**{1e3 * s['compute_time_s']:.0f} ms**{head}",
        f"path {s['path_length_m']:.3f} m at {1e3 * traj.scene.planner.speed_mps:.0f} mm/s; "
        f"{'completed' if s['completed'] else 'stopped early'}"
        f"{'' if traj.scene.planner.fields else '; **fields off**'}",
    ]
    if result.verify_state == "done" and s.get("min_clearance_m") is not None:
        lines.append(f"min clearance **{1e3 * s['min_clearance_m']:.1f} mm** (exact)")
    elif result.verify_state == "pending":
        lines.append("min clearance: verifying…")
    elif result.verify_state == "failed":
        lines.append(f"min clearance: verification failed: {result.verify_message}")
    cx = ", ".join(f"{k} {v:.3f}" for k, v in s["min_cx"].items())
    lines.append(f"min Cx: {cx}")
    return "  \n".join(lines)


@dataclass
class StatusControls:
    """The summary and the warning buttons."""

    actions: Actions
    gui: viser.GuiApi
    summary: viser.GuiMarkdownHandle
    warnings_folder: viser.GuiFolderHandle
    warnings_note: viser.GuiMarkdownHandle
    warning_buttons: list[viser.GuiButtonHandle] = field(default_factory=list)
    _shown: tuple[Any, ...] = ()

    def show(self, result: PlanResult, planning: bool) -> None:
        """Show ``result`` (a new button list only when its warnings changed)."""
        self.summary.content = summary_markdown(result, planning)
        warnings = plan_warnings(result)
        key = tuple((w.time_s, w.text) for w in warnings)
        if key == self._shown:
            return
        self._shown = key
        for b in self.warning_buttons:
            b.remove()
        with self.warnings_folder:
            self.warning_buttons = [self._button(w) for w in warnings[:MAX_WARNING_BUTTONS]]
        extra = len(warnings) - MAX_WARNING_BUTTONS
        self.warnings_note.content = (
            "None." if not warnings else
            ("Click one to jump there." + (f" And {extra} more." if extra > 0 else ""))
        )  # fmt: skip

    def _button(self, w: PlanWarning) -> viser.GuiButtonHandle:
        label = (f"{w.time_s:.1f} s · " if w.time_s is not None else "") + w.text
        b = self.gui.add_button(
            label[:90], color="red" if w.kind != "limit" else "orange", hint=w.text,
            icon=viser.Icon.ALERT_TRIANGLE,
        )  # fmt: skip
        t = w.time_s
        if t is not None:
            self.actions.wire.on_click(b, "Jump", lambda _: self.actions.jump_to(t))
        return b


def build(gui: viser.GuiApi, actions: Actions) -> StatusControls:
    with gui.add_folder("Status"):
        summary = gui.add_markdown("")
        warnings_folder = gui.add_folder("Warnings")
        with warnings_folder:
            warnings_note = gui.add_markdown("None.")
    return StatusControls(actions, gui, summary, warnings_folder, warnings_note)
