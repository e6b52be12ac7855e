"""The editable scene in the 3D view: obstacle meshes (work surfaces marked), the
waypoints (the selected one numbered) and the straight path between them, the two gizmos
(one on the selected obstacle, one on the selected waypoint), and where the camera
starts.

:meth:`SceneView.update` draws a scene by difference with what is drawn: a moved
obstacle changes one pose, an edited one resends only its own mesh.
"""

from __future__ import annotations

import contextlib
import math
import re
import threading
from dataclasses import dataclass

import numpy as np
import viser

from app.viewer import palette
from app.viewer.editing import local_mesh, pick
from ff3d import transforms as tf
from ff3d.scene import Scene

WAYPOINT_RADIUS_M = 0.015


def node_name(name: str) -> str:
    """A scene-tree-safe node name for an obstacle name (no slashes)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


def mix(
    rgb: tuple[float, float, float], tint: tuple[float, float, float], amount: float
) -> tuple[int, int, int]:
    c = np.clip((1 - amount) * np.asarray(rgb, dtype=np.float64) + amount * np.asarray(tint), 0, 1)
    r, g, b = (round(255 * float(x)) for x in c)
    return (r, g, b)


def camera_view(scene: Scene, distance: float = 2.1) -> tuple[np.ndarray, np.ndarray]:
    """A look-at target (between the robot and its path) and a camera position from
    which no obstacle hides it (the first clear one of a few directions around it)."""
    base = np.asarray(scene.robot.T_world_base)[:3, 3]
    target = base + np.array([0.0, 0.0, 0.5])
    if scene.path is not None and scene.path.waypoints:
        c = np.mean([w.point for w in scene.path.waypoints], axis=0)
        target = 0.5 * (target + c)
    candidates = []
    for elev in (-0.15, 0.1, -0.4):
        for az in (-60.0, -120.0, -30.0, -150.0, 60.0, 120.0, 30.0, 150.0, 0.0, 180.0, -90.0, 90.0):
            a = math.radians(az)
            d = np.array([math.cos(a), math.sin(a), elev])
            candidates.append(d / np.linalg.norm(d))
    for d in candidates:
        hit = pick(scene, target, d)
        if hit is None or hit.distance > distance:
            return target, target + distance * d
    return target, target + distance * candidates[0]


@dataclass
class _Drawn:
    key: str
    color: tuple[int, int, int]
    handle: viser.MeshHandle
    label: viser.LabelHandle | None


class SceneView:
    """Obstacles, waypoints and gizmos of the scene being edited."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self._lock = threading.RLock()
        self._drawn: dict[str, _Drawn] = {}
        self.selected_label: viser.LabelHandle | None = None
        self.markers: viser.BatchedMeshHandle | None = None
        self.preview: viser.LineSegmentsHandle | None = None
        self.obstacle_gizmo = server.scene.add_transform_controls(
            "/edit/obstacle_gizmo", scale=0.35, visible=False, depth_test=False
        )
        self.waypoint_gizmo = server.scene.add_transform_controls(
            "/edit/waypoint_gizmo",
            scale=0.18,
            disable_rotations=True,
            visible=False,
            depth_test=False,
        )
        self.gizmo_target: str | None = None  # the obstacle the gizmo is on
        self.gizmo_waypoint: int | None = None

    def aim_camera(self, scene: Scene) -> None:
        """Aim the initial camera (and every open tab's) at the robot and the path, from
        a side no obstacle hides."""
        target, position = camera_view(scene)
        cam = self.server.initial_camera
        cam.look_at = tuple(target)
        cam.position = tuple(position)
        cam.up = (0.0, 0.0, 1.0)
        for client in self.server.get_clients().values():
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                client.camera.look_at = tuple(target)
                client.camera.position = tuple(position)

    def update(
        self,
        scene: Scene,
        selected_obstacle: str | None,
        selected_waypoint: int | None,
        dragging: frozenset[str] = frozenset(),
    ) -> None:
        """Draw ``scene``; ``dragging`` names the gizmos a user is dragging now
        (``"obstacle"``, ``"waypoint"``): those are not moved under the user's hand."""
        with self._lock, self.server.atomic():
            self._update_obstacles(scene, selected_obstacle)
            self._update_waypoints(scene, selected_waypoint)
            self._update_gizmos(scene, selected_obstacle, selected_waypoint, dragging)

    def _update_obstacles(self, scene: Scene, selected: str | None) -> None:
        names = {o.name for o in scene.obstacles}
        for name in [n for n in self._drawn if n not in names]:
            self._remove(self._drawn.pop(name))
        for o in scene.obstacles:
            key = o.geometry_key()
            if o.name == selected:
                color = mix(o.color, palette.SELECTED_TINT, 0.55)
            elif o.work_surface:
                color = mix(o.color, palette.WORK_SURFACE_TINT, 0.5)
            else:
                color = mix(o.color, (0.0, 0.0, 0.0), 0.0)
            d = self._drawn.get(o.name)
            if d is None or d.key != key or d.color != color:
                if d is not None:
                    self._remove(d)
                mesh = local_mesh(scene, o.name)
                handle = self.server.scene.add_mesh_simple(
                    f"/obstacles/{node_name(o.name)}",
                    mesh.vertices,
                    mesh.faces,
                    color=color,
                    # large surfaces with shadows cost a software renderer (and a weak
                    # GPU) most of its frame time; the scene reads well without them
                    cast_shadow=False,
                    receive_shadow=False,
                )
                label = None
                if o.work_surface:
                    label = self.server.scene.add_label(
                        f"/obstacles/{node_name(o.name)}/label",
                        f"{o.name} (work surface)",
                    )
                d = _Drawn(key, color, handle, label)
                self._drawn[o.name] = d
            T = np.asarray(o.T_world_obstacle)
            d.handle.position = T[:3, 3]
            d.handle.wxyz = tf.quat_from_matrix(T[:3, :3])

    @staticmethod
    def _remove(d: _Drawn) -> None:
        if d.label is not None:
            d.label.remove()  # before its parent, which would take it along
        d.handle.remove()

    def _update_waypoints(self, scene: Scene, selected: int | None) -> None:
        wps = [] if scene.path is None else [w.point for w in scene.path.waypoints]
        P = np.array(wps, dtype=np.float64).reshape(-1, 3)
        n = len(P)
        if self.markers is not None and len(self.markers.batched_positions) != n:
            self.markers.remove()
            self.markers = None
        if n == 0:
            if self.markers is not None:
                self.markers.remove()
                self.markers = None
        else:
            colors = np.tile(np.array(palette.WAYPOINT, dtype=np.uint8), (n, 1))
            if selected is not None and 0 <= selected < n:
                colors[selected] = palette.SELECTED_WAYPOINT
            if self.markers is None:
                import trimesh

                s = trimesh.creation.icosphere(subdivisions=2, radius=WAYPOINT_RADIUS_M)
                self.markers = self.server.scene.add_batched_meshes_simple(
                    "/path/waypoints", s.vertices, s.faces,
                    np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), P,
                    batched_colors=colors, lod="off",
                )  # fmt: skip
            else:
                self.markers.batched_positions = P.astype(np.float32)
                self.markers.batched_colors = colors
        # one label, on the selected waypoint: text labels are costly to render (a
        # dozen of them halve a software renderer's frame rate)
        if selected is not None and 0 <= selected < n:
            if self.selected_label is None:
                self.selected_label = self.server.scene.add_label(
                    "/path/selected_label", str(selected + 1), position=P[selected]
                )
            self.selected_label.text = str(selected + 1)
            self.selected_label.position = P[selected].copy()
            self.selected_label.visible = True
        elif self.selected_label is not None:
            self.selected_label.visible = False
        if n >= 2:
            segs = np.stack([P[:-1], P[1:]], axis=1)
            if self.preview is None:
                self.preview = self.server.scene.add_line_segments(
                    "/path/preview", segs, palette.PATH_PREVIEW, thickness=0.002
                )
            else:
                self.preview.points = segs.astype(np.float32)
        elif self.preview is not None:
            self.preview.remove()
            self.preview = None

    def _update_gizmos(
        self,
        scene: Scene,
        selected_obstacle: str | None,
        selected_waypoint: int | None,
        dragging: frozenset[str],
    ) -> None:
        names = [o.name for o in scene.obstacles]
        og = self.obstacle_gizmo
        if selected_obstacle in names:
            if "obstacle" not in dragging:
                T = np.asarray(scene.obstacle(selected_obstacle).T_world_obstacle)
                og.position = T[:3, 3]
                og.wxyz = tf.quat_from_matrix(T[:3, :3])
            og.visible = True
            self.gizmo_target = selected_obstacle
        else:
            og.visible = False
            self.gizmo_target = None
        wg = self.waypoint_gizmo
        n = 0 if scene.path is None else len(scene.path.waypoints)
        if selected_waypoint is not None and 0 <= selected_waypoint < n:
            assert scene.path is not None
            if "waypoint" not in dragging:
                wg.position = np.asarray(scene.path.waypoints[selected_waypoint].point)
            wg.visible = True
            self.gizmo_waypoint = selected_waypoint
        else:
            wg.visible = False
            self.gizmo_waypoint = None
