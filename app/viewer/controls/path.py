"""The Path folder and the path's part of the 3D view: what a click in the view does,
the waypoint list, insert, delete and clear, following a curved surface, undo and redo,
and the gizmo on the selected waypoint."""

from __future__ import annotations

from dataclasses import dataclass

import viser

from app.viewer.actions import CLICK_ADDS, CLICK_MODES, Actions
from app.viewer.wiring import set_options, set_value
from ff3d.scene import Scene

#: The waypoint list's entry for no selection.
NONE = "(none)"


@dataclass
class PathControls:
    actions: Actions
    click_mode: viser.GuiDropdownHandle[str]
    waypoint: viser.GuiDropdownHandle[str]
    insert: viser.GuiButtonHandle
    delete: viser.GuiButtonHandle
    clear: viser.GuiButtonHandle
    follow_surface: viser.GuiCheckboxHandle
    undo: viser.GuiButtonHandle
    redo: viser.GuiButtonHandle

    def sync(self, scene: Scene) -> None:
        n = 0 if scene.path is None else len(scene.path.waypoints)
        set_options(self.waypoint, (NONE, *[str(i + 1) for i in range(n)]))
        i = self.actions.selection(scene)[1]
        set_value(self.waypoint, NONE if i is None else str(i + 1))
        set_value(self.follow_surface, bool(scene.path is not None and scene.path.follow_surface))
        self.undo.disabled = not self.actions.session.can_undo
        self.redo.disabled = not self.actions.session.can_redo


def build(server: viser.ViserServer, actions: Actions) -> PathControls:
    gui, wire = server.gui, actions.wire
    with gui.add_folder("Path"):
        click_mode = gui.add_dropdown("Click in view", CLICK_MODES, initial_value=CLICK_ADDS)
        waypoint = gui.add_dropdown("Waypoint", (NONE,), initial_value=NONE)
        insert = gui.add_button("Insert after", icon=viser.Icon.PLUS)
        delete = gui.add_button("Delete waypoint", icon=viser.Icon.TRASH)
        clear = gui.add_button("Clear path", icon=viser.Icon.ERASER)
        follow = gui.add_checkbox(
            "Follow surface", False, hint="join waypoints along a curved surface"
        )
        undo = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
        redo = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP, disabled=True)
    wire.on_scene_click(
        server.scene,
        lambda o, d, client: actions.handle_click(o, d, click_mode.value, client),
    )
    wire.on_drag(actions.view.waypoint_gizmo, "waypoint", "Move waypoint", actions.drag_waypoint)
    wire.on_change(
        waypoint, "Waypoint", lambda v: actions.select_waypoint(None if v == NONE else int(v) - 1)
    )
    wire.on_click(insert, "Insert waypoint", lambda _: actions.insert_waypoint())
    wire.on_click(delete, "Delete waypoint", lambda _: actions.delete_waypoint())
    wire.on_click(clear, "Clear path", lambda _: actions.clear_path())
    wire.on_change(follow, "Follow surface", lambda v: actions.set_follow_surface(bool(v)))
    wire.on_click(undo, "Undo", actions.undo)
    wire.on_click(redo, "Redo", actions.redo)
    return PathControls(actions, click_mode, waypoint, insert, delete, clear, follow, undo, redo)
