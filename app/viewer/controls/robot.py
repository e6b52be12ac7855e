"""The Robot folder: which arm (one from ``robots/``, or an uploaded URDF with its
meshes), which IK it gets, where its base stands (the lift: type it, or drag the base
gizmo, and the whole path re-plans), the robot shown or hidden.

An upload is a ``.zip`` of the package folder (``urdf/`` and ``meshes/``), or the
``.urdf`` and then its mesh files one by one: the files uploaded so far are kept here
until the URDF has every mesh it names (the message says which are missing); a bad
upload is refused with its reason and the scene stays as it was. The lift under a raised
base is a picture of the platform, not an obstacle.
"""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass, field

import numpy as np
import viser

from app.viewer import palette
from app.viewer.actions import Actions
from app.viewer.wiring import set_options, set_value
from ff3d.data import list_robots
from ff3d.geometry import transforms as tf
from ff3d.scene import Scene

#: A base higher than this (m) stands on a lift.
LIFT_MIN_M = 0.1
LIFT_SIDE_M = 0.45
#: What the upload button takes.
UPLOAD_TYPES = ".zip,.urdf,.stl,.dae,.obj,.ply"
#: The base gizmo's size (m).
GIZMO_SCALE = 0.4


def robot_options(scene: Scene) -> tuple[str, ...]:
    """The robots in ``robots/``, and the scene's own if it is not one of them."""
    names = list_robots()
    return tuple(names if scene.robot.urdf in names else [*names, scene.robot.label])


@dataclass
class RobotControls:
    server: viser.ViserServer
    actions: Actions
    robot: viser.GuiDropdownHandle[str]
    info: viser.GuiMarkdownHandle
    upload: viser.GuiUploadButtonHandle
    position: viser.GuiVector3Handle
    move: viser.GuiCheckboxHandle
    show: viser.GuiCheckboxHandle
    gizmo: viser.TransformControlsHandle
    base: viser.GuiMarkdownHandle
    uploaded: dict[str, bytes] = field(default_factory=dict)
    _drawn_base: bytes = b""
    _ik_for: str = ""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def sync(self, scene: Scene) -> None:
        """The picker, the IK line, the base's numbers, its gizmo and the lift follow the
        scene."""
        set_options(self.robot, robot_options(scene))
        set_value(
            self.robot, scene.robot.urdf if scene.robot.urdf in list_robots() else scene.robot.label
        )
        if self._ik_for != scene.robot.urdf:  # the arm changed: which IK it gets
            self._ik_for = scene.robot.urdf
            self.info.content = ik_line(scene)
        T = np.asarray(scene.robot.T_world_base)
        if T.tobytes() == self._drawn_base:
            return
        self._drawn_base = T.tobytes()
        x, y, z = (float(v) for v in T[:3, 3])
        set_value(self.position, (round(1e3 * x, 1), round(1e3 * y, 1), round(1e3 * z, 1)))
        if "base" not in self.actions.wire.dragging:
            self.gizmo.position = T[:3, 3]
            self.gizmo.wxyz = tf.quat_from_matrix(T[:3, :3])
        self.base.content = f"`{scene.robot.label}`  \nbase at ({x:.3f}, {y:.3f}, {z:.3f}) m"
        if z > LIFT_MIN_M:
            self.server.scene.add_box(
                "/lift", color=palette.LIFT, dimensions=(LIFT_SIDE_M, LIFT_SIDE_M, z),
                position=(x, y, z / 2),
            )  # fmt: skip
        else:
            with contextlib.suppress(Exception):  # there was no lift
                self.server.scene.remove_by_name("/lift")

    def add_upload(self, name: str, content: bytes) -> int | None:
        """A file uploaded: a ``.zip`` or ``.urdf`` starts a new robot (the mesh files
        uploaded before it are kept for it), a mesh file joins the robot being uploaded;
        the robot is loaded once every mesh it names is there."""
        with self._lock:
            if name.lower().endswith((".zip", ".urdf")):
                self.uploaded = {
                    k: v
                    for k, v in self.uploaded.items()
                    if not k.lower().endswith((".zip", ".urdf"))
                }
            self.uploaded[name] = content
            files = dict(self.uploaded)
        try:
            gen = self.actions.upload_robot(files)
        except Exception:
            if name.lower().endswith((".zip", ".urdf")):  # a refused robot is not kept:
                with self._lock:  # the next mesh would meet the same refusal
                    self.uploaded.pop(name, None)
            raise
        if gen is not None:
            with self._lock:
                self.uploaded = {}
        return gen


def ik_line(scene: Scene) -> str:
    """Which IK the scene's arm gets, and why the numeric one."""
    from ff3d.kinematics.ik import IKSolver
    from ff3d.scene.robot_setup import setup_robot

    ik = IKSolver(setup_robot(scene.robot))
    if ik.kind == "opw":
        return "IK: analytic (OPW closed form)"
    return f"IK: numeric, warm-started ({ik.not_opw})"


def build(server: viser.ViserServer, actions: Actions) -> RobotControls:
    gui, wire = server.gui, actions.wire
    scene = actions.session.scene
    with gui.add_folder("Robot"):
        options = robot_options(scene)
        robot = gui.add_dropdown("Robot", options, initial_value=options[0])
        info = gui.add_markdown("")
        upload = gui.add_upload_button(
            "Upload robot", icon=viser.Icon.UPLOAD, mime_type=UPLOAD_TYPES,
            hint="a .zip of the URDF package folder, or the .urdf and then its mesh files",
        )  # fmt: skip
        position = gui.add_vector3("Base position (mm)", (0.0, 0.0, 0.0), step=10.0)
        move = gui.add_checkbox("Move the base with a gizmo", False)
        show = gui.add_checkbox("Show robot", True)
        base = gui.add_markdown("")
    gizmo = server.scene.add_transform_controls(
        "/base_gizmo", scale=GIZMO_SCALE, visible=False, depth_test=False
    )
    c = RobotControls(server, actions, robot, info, upload, position, move, show, gizmo, base)

    def pick(name: str) -> None:
        if name in list_robots():
            actions.pick_robot(name)

    def typed(xyz_mm: tuple[float, float, float]) -> None:
        T = np.array(actions.session.scene.robot.T_world_base, dtype=np.float64)
        T[:3, 3] = np.asarray(xyz_mm, dtype=np.float64) * 1e-3
        actions.move_base(T)

    def show_gizmo(on: bool) -> None:
        gizmo.visible = bool(on)

    wire.on_change(robot, "Robot", pick)
    wire.on_upload(upload, "Upload robot", lambda f: c.add_upload(f.name, f.content))
    wire.on_change(position, "Base position", typed)
    wire.on_change(move, "Move the base", show_gizmo)
    wire.on_drag(gizmo, "base", "Move the base", actions.drag_base)
    wire.on_change(show, "Show robot", lambda on: actions.show_robot(bool(on)))
    return c
