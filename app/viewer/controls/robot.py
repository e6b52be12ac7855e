"""The Robot folder: the robot on its lift (the scene's base pose), shown or hidden.

The lift under a raised base is a picture of the platform, not an obstacle. This is
where the robot picker and the base gizmo will go.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
import viser

from app.viewer import palette
from app.viewer.actions import Actions
from ff3d.scene import Scene

#: A base higher than this (m) stands on a lift.
LIFT_MIN_M = 0.1
LIFT_SIDE_M = 0.45


@dataclass
class RobotControls:
    server: viser.ViserServer
    show: viser.GuiCheckboxHandle
    base: viser.GuiMarkdownHandle
    _drawn_base: bytes = b""

    def sync(self, scene: Scene) -> None:
        """The lift and the base's description follow the scene's base pose."""
        T = np.asarray(scene.robot.T_world_base)
        if T.tobytes() == self._drawn_base:
            return
        self._drawn_base = T.tobytes()
        x, y, z = (float(v) for v in T[:3, 3])
        self.base.content = f"`{scene.robot.urdf}`  \nbase at ({x:.3f}, {y:.3f}, {z:.3f}) m"
        if z > LIFT_MIN_M:
            self.server.scene.add_box(
                "/lift", color=palette.LIFT, dimensions=(LIFT_SIDE_M, LIFT_SIDE_M, z),
                position=(x, y, z / 2),
            )  # fmt: skip
        else:
            with contextlib.suppress(Exception):  # there was no lift
                self.server.scene.remove_by_name("/lift")


def build(server: viser.ViserServer, actions: Actions) -> RobotControls:
    gui = server.gui
    with gui.add_folder("Robot"):
        show = gui.add_checkbox("Show robot", True)
        base = gui.add_markdown("")
    actions.wire.on_change(show, "Show robot", lambda on: actions.show_robot(bool(on)))
    return RobotControls(server, show, base)
