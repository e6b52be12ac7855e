"""The "Fields off" folder: the same path planned without the force fields, what it
would hit (its exact check, in words) and a button that jumps to its first collision
with the fields-off robot shown."""

from __future__ import annotations

from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.compare_view import first_collision
from app.viewer.session import PlanResult
from app.viewer.status import MAX_WARNINGS, collision_text
from app.viewer.wiring import set_value


def compare_markdown(result: PlanResult | None) -> str:
    """What the fields-off plan does, for the panel."""
    if result is None or result.traj is None:
        return "No plan to compare yet."
    if not result.scene.planner.fields:
        return "The plan itself has the fields off (Parameters: planner fields)."
    cmp = result.compare
    if result.compare_state == "pending" or (cmp is None and result.compare_state != "failed"):
        return "Checking the plan with the fields off…"
    if cmp is None or result.compare_state == "failed":
        return "The fields-off plan could not be made or checked (see the log)."
    v = cmp.verification
    stop = ""
    if cmp.ik_failure is not None:
        stop = f"  \nIt stops at {cmp.ik_failure.time_s:.1f} s: IK {cmp.ik_failure.reason}."
    if v is None:
        return "Checking the plan with the fields off…"
    if not v.collisions:
        clear = v.min_clearance_m
        c = "" if clear is None else f" (min clearance {1e3 * clear:.1f} mm)"
        return f"With the fields off it hits nothing{c}: here the fields add margin only.{stop}"
    n = len(v.collisions)
    lines = [f"**With the fields off it collides** ({n} time{'s' if n != 1 else ''}):"]
    for c in v.collisions[:MAX_WARNINGS]:
        lines.append(f"- {collision_text(c, result)}")
    if n > MAX_WARNINGS:
        lines.append(f"- and {n - MAX_WARNINGS} more")
    return "\n".join(lines) + stop


@dataclass
class CompareControls:
    actions: Actions
    show: viser.GuiCheckboxHandle
    text: viser.GuiMarkdownHandle
    jump: viser.GuiButtonHandle

    def show_result(self, result: PlanResult | None) -> None:
        self.text.content = compare_markdown(result)
        first = None if result is None else first_collision(result.compare)
        self.jump.disabled = first is None
        self.jump.label = (
            "Jump to the first collision (fields off)" if first is None else
            f"Jump to the first collision: {first['first_time_s']:.1f} s"
        )  # fmt: skip

    def sync_shown(self, shown: bool) -> None:
        with self.actions.wire.quiet():
            set_value(self.show, shown)


def build(gui: viser.GuiApi, actions: Actions) -> CompareControls:
    wire = actions.wire
    with gui.add_folder("Fields off: what the fields avoid", expand_by_default=True):
        show = gui.add_checkbox(
            "Show robot", False,
            hint="the same path planned with the force fields off, in teal; its links turn "
            "red where they collide",
        )  # fmt: skip
        text = gui.add_markdown("No plan to compare yet.")
        jump = gui.add_button(
            "Jump to the first collision (fields off)", icon=viser.Icon.PLAYER_SKIP_FORWARD,
            color="red", disabled=True,
        )  # fmt: skip
    wire.on_change(
        show, "Show the fields-off robot", lambda on: actions.show_layer("ghost", bool(on))
    )
    wire.on_click(jump, "Jump", lambda _: actions.jump_to_compare_collision())
    return CompareControls(actions, show, text, jump)
