"""The Obstacles folder and the gizmo on the selected obstacle: select one (from the
list, or by clicking it with "selects an obstacle"), move or turn it with the gizmo, add
a box, cylinder or sphere, delete one."""

from __future__ import annotations

import math
from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.controls.path import NONE
from app.viewer.wiring import set_options, set_value
from ff3d import transforms as tf
from ff3d.scene import ObstacleSpec, Scene

SHAPES = ("box", "cylinder", "sphere")


def pose_markdown(o: ObstacleSpec) -> str:
    """An obstacle's name, kind and pose (m, deg) for the panel."""
    T = o.T_world_obstacle
    xyz = ", ".join(f"{x:.3f}" for x in T[:3, 3])
    rpy = ", ".join(f"{math.degrees(a):.1f}" for a in tf.rpy_from_matrix(T[:3, :3]))
    kind = "work surface" if o.work_surface else o.shape
    return f"**{o.name}** ({kind})  \nxyz ({xyz}) m  \nrpy ({rpy}) deg"


@dataclass
class ObstacleControls:
    actions: Actions
    obstacle: viser.GuiDropdownHandle[str]
    add_shape: viser.GuiButtonGroupHandle
    delete: viser.GuiButtonHandle
    pose: viser.GuiMarkdownHandle

    def sync(self, scene: Scene) -> None:
        set_options(self.obstacle, (NONE, *[o.name for o in scene.obstacles]))
        selected = self.actions.selection(scene)[0]
        set_value(self.obstacle, selected or NONE)
        self.pose.content = (
            pose_markdown(scene.obstacle(selected)) if selected is not None else
            "Select an obstacle (list or click in view with 'selects an obstacle') to move it."
        )  # fmt: skip


def build(server: viser.ViserServer, actions: Actions) -> ObstacleControls:
    gui, wire = server.gui, actions.wire
    with gui.add_folder("Obstacles"):
        obstacle = gui.add_dropdown("Obstacle", (NONE,), initial_value=NONE)
        add_shape = gui.add_button_group("Add", SHAPES)
        delete = gui.add_button("Delete obstacle", icon=viser.Icon.TRASH)
        pose = gui.add_markdown("")
    wire.on_drag(actions.view.obstacle_gizmo, "obstacle", "Move obstacle", actions.drag_obstacle)
    wire.on_change(
        obstacle, "Obstacle", lambda v: actions.select_obstacle(None if v == NONE else v)
    )
    wire.on_click(add_shape, "Add obstacle", lambda _: actions.add_primitive(add_shape.value))
    wire.on_click(delete, "Delete obstacle", lambda _: actions.delete_obstacle())
    return ObstacleControls(actions, obstacle, add_shape, delete, pose)
