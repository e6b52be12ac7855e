"""The Obstacles folder and the gizmo on the selected obstacle: select one (from the
list, or by clicking it with "selects an obstacle"), move or turn it with the gizmo or
type its position (mm), orientation (roll, pitch, yaw in deg) and size (mm; a mesh: its
scale; a scan has none: it is moved and turned as a whole, its gizmo on its centre),
make it a work surface or not, add a box, cylinder or sphere (it appears in free space
in front of the robot), delete one."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import viser

from app.viewer import clouds
from app.viewer.actions import Actions
from app.viewer.controls.path import NONE
from app.viewer.wiring import set_options, set_value
from ff3d.errors import SceneError
from ff3d.geometry import transforms as tf
from ff3d.scene import ObstacleSpec, Scene

SHAPES = ("box", "cylinder", "sphere")


def pose_display(o: ObstacleSpec) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """An obstacle's position (mm) and roll, pitch, yaw (deg), rounded as shown."""
    T = np.asarray(o.T_world_obstacle)
    xyz = tuple(round(1e3 * float(x), 1) for x in T[:3, 3])
    rpy = tuple(round(math.degrees(float(a)), 2) for a in tf.rpy_from_matrix(T[:3, :3]))
    return xyz, rpy


def kind_markdown(o: ObstacleSpec, scene: Scene | None = None) -> str:
    kind = f"{o.shape}, work surface" if o.work_surface else o.shape
    if o.cloud is None or scene is None:
        return f"**{o.name}** ({kind}): drag its gizmo or type its numbers."
    r = clouds.scene_cloud(scene, [x.name for x in scene.obstacles].index(o.name)).cloud.report
    what = "scan, work surface" if o.work_surface else "scan"
    return (
        f"**{o.name}** ({what}: {r.points_kept:,} points of {r.file}, margin "
        f"{r.margin_m * 1e3:.1f} mm): a scan is moved and turned as a whole with its gizmo "
        "or its frame's position and orientation, never resized."
    )


@dataclass
class ObstacleControls:
    actions: Actions
    obstacle: viser.GuiDropdownHandle[str]
    add_shape: viser.GuiButtonGroupHandle
    delete: viser.GuiButtonHandle
    pose: viser.GuiMarkdownHandle
    position: viser.GuiVector3Handle
    rotation: viser.GuiVector3Handle
    box: viser.GuiVector3Handle
    cylinder: viser.GuiVector2Handle
    sphere: viser.GuiNumberHandle[float]
    scale: viser.GuiNumberHandle[float]
    work_surface: viser.GuiCheckboxHandle

    def sync(self, scene: Scene) -> None:
        set_options(self.obstacle, (NONE, *[o.name for o in scene.obstacles]))
        selected = self.actions.selection(scene)[0]
        set_value(self.obstacle, selected or NONE)
        o = scene.obstacle(selected) if selected is not None else None
        for h in (self.position, self.rotation, self.work_surface):
            h.visible = o is not None
        for shape, h in self.sizes().items():
            h.visible = o is not None and o.shape == shape
        if o is None:
            self.pose.content = (
                "Select an obstacle (the list, or click in the view with 'selects an "
                "obstacle') to move, turn or resize it."
            )
            return
        self.pose.content = kind_markdown(o, scene)
        set_value(self.work_surface, o.work_surface)
        xyz, rpy = pose_display(o)
        set_value(self.position, xyz)
        set_value(self.rotation, rpy)
        if o.shape == "cloud":
            pass  # no size: moved and turned as a whole
        elif o.shape == "mesh":
            set_value(self.scale, o.mesh_scale)
        elif o.shape == "sphere":
            set_value(self.sphere, round(1e3 * o.size[0], 1))
        else:
            set_value(self.sizes()[o.shape], tuple(round(1e3 * v, 1) for v in o.size))

    def sizes(self) -> dict[str, viser.GuiInputHandle]:  # type: ignore[type-arg]
        return {
            "box": self.box,
            "cylinder": self.cylinder,
            "sphere": self.sphere,
            "mesh": self.scale,
        }


def build(server: viser.ViserServer, actions: Actions) -> ObstacleControls:
    gui, wire = server.gui, actions.wire
    with gui.add_folder("Obstacles"):
        obstacle = gui.add_dropdown("Obstacle", (NONE,), initial_value=NONE)
        add_shape = gui.add_button_group("Add", SHAPES)
        pose = gui.add_markdown("")
        position = gui.add_vector3("Position (mm)", (0.0, 0.0, 0.0), step=5.0, visible=False)
        rotation = gui.add_vector3(
            "Roll pitch yaw (deg)", (0.0, 0.0, 0.0), step=1.0, visible=False,
            hint="fixed-axis x, y, z rotations, as in scene files' rpy",
        )  # fmt: skip
        box = gui.add_vector3("Size x y z (mm)", (200.0, 200.0, 200.0), step=5.0, visible=False)
        cylinder = gui.add_vector2(
            "Radius, length (mm)", (80.0, 600.0), step=5.0, visible=False,
            hint="along the cylinder's own z axis",
        )  # fmt: skip
        sphere = gui.add_number("Radius (mm)", 100.0, step=5.0, visible=False)
        scale = gui.add_number(
            "Mesh scale", 1.0, step=0.001, visible=False,
            hint="metres per unit of the mesh file (0.001 for a file in mm)",
        )  # fmt: skip
        work_surface = gui.add_checkbox(
            "Work surface", False, visible=False,
            hint="paths may be painted on it (a scan gets a surface fitted to its points)",
        )  # fmt: skip
        delete = gui.add_button("Delete obstacle", icon=viser.Icon.TRASH)
    c = ObstacleControls(
        actions, obstacle, add_shape, delete, pose, position, rotation, box, cylinder, sphere,
        scale, work_surface,
    )  # fmt: skip

    def selected() -> str:
        name = actions.selection(actions.session.scene)[0]
        if name is None:
            raise SceneError("obstacles", "select an obstacle first")
        return name

    wire.on_drag(actions.view.obstacle_gizmo, "obstacle", "Move obstacle", actions.drag_obstacle)
    wire.on_change(
        obstacle, "Obstacle", lambda v: actions.select_obstacle(None if v == NONE else v)
    )
    wire.on_click(add_shape, "Add obstacle", lambda _: actions.add_primitive(add_shape.value))
    wire.on_click(delete, "Delete obstacle", lambda _: actions.delete_obstacle())
    wire.on_change(
        position, "Position",
        lambda v: actions.set_obstacle_pose(selected(), xyz_mm=v),
    )  # fmt: skip
    wire.on_change(
        rotation, "Orientation",
        lambda v: actions.set_obstacle_pose(selected(), rpy_deg=v),
    )  # fmt: skip
    wire.on_change(
        work_surface, "Work surface", lambda v: actions.set_work_surface(selected(), bool(v))
    )
    for what, h in (("Size", box), ("Size", cylinder), ("Radius", sphere), ("Mesh scale", scale)):
        wire.on_change(h, what, lambda v: actions.set_obstacle_size(selected(), v))
    return c
