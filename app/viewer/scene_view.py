"""The editable scene in the 3D view: obstacle meshes (work surfaces marked, the
selected one and the one a collision warning points at tinted), scanned clouds as points
(:mod:`app.viewer.clouds`; a scanned work surface's fitted surface translucent over them),
the waypoints (the selected one numbered, those out of the arm's reach red and labelled)
and the straight path between them, and the gizmo on the one selected item (an obstacle
or a waypoint).

:meth:`SceneView.update` draws a scene by difference with what is drawn: a moved
obstacle changes one pose, an edited one resends only its own mesh (a cloud: its points,
or only its colours when what they are coloured by moved).
"""

from __future__ import annotations

import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh
import viser

from app.viewer import clouds, palette
from app.viewer.editing import local_mesh
from ff3d.geometry import transforms as tf
from ff3d.scene import ObstacleSpec, Scene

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


@dataclass
class _Drawn:
    key: str
    color: tuple[int, int, int]
    handle: viser.MeshHandle
    label: viser.LabelHandle | None


@dataclass
class _DrawnCloud:
    key: tuple[object, ...]  # what its points depend on
    colors_key: tuple[object, ...]  # what its colours depend on
    handle: viser.PointCloudHandle
    label: viser.LabelHandle | None
    surface: viser.MeshHandle | None  # a work surface's fitted surface
    shown: int
    total: int


Tint = tuple[tuple[float, float, float], float] | None


def tinted(colors: np.ndarray, tint: Tint) -> np.ndarray:
    """Point colours (n, 3) uint8 mixed ``amount`` of the way to a tint (0-1 RGB)."""
    if tint is None:
        return colors
    rgb, amount = tint
    out = (1 - amount) * colors.astype(np.float64) + amount * 255.0 * np.asarray(rgb)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


class SceneView:
    """Obstacles, waypoints and gizmos of the scene being edited."""

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self._lock = threading.RLock()
        self._drawn: dict[str, _Drawn] = {}
        self.selected_label: viser.LabelHandle | None = None
        self.markers: viser.BatchedMeshHandle | None = None
        self.preview: viser.LineSegmentsHandle | None = None
        self.out_of_reach: dict[int, viser.LabelHandle] = {}
        #: the frame the waypoints hang from (the legend's "waypoint")
        self.waypoint_layer = server.scene.add_frame("/path/waypoints", show_axes=False)
        self.highlighted: str | None = None
        self._selected: str | None = None
        #: the scans' points and their fitted surfaces (the legend's "scan" and "fitted")
        self.scan_layer = server.scene.add_frame("/scans/points", show_axes=False)
        self.fitted_layer = server.scene.add_frame("/scans/surfaces", show_axes=False)
        self.colour_by = "height"  # :data:`app.viewer.clouds.COLOURINGS`
        self._clouds: dict[str, _DrawnCloud] = {}
        self._dragging: frozenset[str] = frozenset()
        #: the heights (or distances) every cloud's colours run over, and what it is of
        self._span: tuple[float, float] | None = None
        self._span_key: tuple[object, ...] | None = None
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
        #: where on it, in its own frame (a cloud's box centre; else its origin)
        self.gizmo_pivot = np.zeros(3)
        self.gizmo_waypoint: int | None = None

    def update(
        self,
        scene: Scene,
        selected_obstacle: str | None,
        selected_waypoint: int | None,
        dragging: frozenset[str] = frozenset(),
        unreachable: Mapping[int, str] | None = None,
    ) -> None:
        """Draw ``scene``; ``dragging`` names the gizmos a user is dragging now
        (``"obstacle"``, ``"waypoint"``): those are not moved under the user's hand;
        ``unreachable`` the waypoints out of the arm's reach (index: why)."""
        with self._lock, self.server.atomic():
            self._dragging = dragging
            self._update_obstacles(scene, selected_obstacle)
            self._update_waypoints(scene, selected_waypoint, unreachable or {})
            self._update_gizmos(scene, selected_obstacle, selected_waypoint, dragging)

    def highlight(self, scene: Scene, obstacle: str | None) -> None:
        """Tint ``obstacle`` as the one a body collides with (None: no tint)."""
        with self._lock:
            self.highlighted = obstacle
        self.update_colors(scene)

    def update_colors(self, scene: Scene) -> None:
        with self._lock, self.server.atomic():
            selected = self._selected
            self._update_obstacles(scene, selected)

    def obstacle_color(self, o: ObstacleSpec, selected: str | None) -> tuple[int, int, int]:
        """An obstacle's colour: its own, tinted when it is a work surface, selected or
        the one a collision warning points at."""
        if o.name == self.highlighted:
            return mix(o.color, palette.COLLIDING_OBSTACLE_TINT, 0.6)
        if o.name == selected:
            return mix(o.color, palette.SELECTED_TINT, 0.55)
        if o.work_surface:
            return mix(o.color, palette.WORK_SURFACE_TINT, 0.5)
        return mix(o.color, (0.0, 0.0, 0.0), 0.0)

    def set_colour_by(self, scene: Scene, colour_by: str) -> None:
        """Colour the scans' points by ``colour_by`` (:data:`app.viewer.clouds.COLOURINGS`)."""
        if colour_by not in clouds.COLOURINGS:
            raise ValueError(f"colour_by: one of {', '.join(clouds.COLOURINGS)}, got {colour_by!r}")
        with self._lock:
            self.colour_by = colour_by
        self.update_colors(scene)

    def _tint(self, o: ObstacleSpec, selected: str | None) -> Tint:
        if o.name == self.highlighted:
            return palette.COLLIDING_OBSTACLE_TINT, 0.6
        if o.name == selected:
            return palette.SELECTED_TINT, 0.55
        return None

    def _update_obstacles(self, scene: Scene, selected: str | None) -> None:
        self._selected = selected
        names = {o.name for o in scene.obstacles if o.cloud is None}
        for name in [n for n in self._drawn if n not in names]:
            self._remove(self._drawn.pop(name))
        self._update_clouds(scene, selected)
        for o in scene.obstacles:
            if o.cloud is not None:
                continue
            key = o.geometry_key()
            color = self.obstacle_color(o, selected)
            d = self._drawn.get(o.name)
            if d is not None and d.key == key and d.color != color:
                d.handle.color = color  # a tint: the mesh stays
                d.color = color
            if d is None or d.key != key:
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
    def _remove(d: _Drawn | _DrawnCloud) -> None:
        if d.label is not None:
            d.label.remove()  # before its parent, which would take it along
        if isinstance(d, _DrawnCloud) and d.surface is not None:
            d.surface.remove()
        d.handle.remove()

    def cloud_counts(self) -> dict[str, tuple[int, int]]:
        """Each cloud drawn: the points sent to a tab and the points it has."""
        with self._lock:
            return {name: (d.shown, d.total) for name, d in self._clouds.items()}

    def _colors_key(self, o: ObstacleSpec, tint: Tint) -> tuple[object, ...]:
        """What a cloud's colours depend on: the colouring, tint and span, and its pose."""
        T = np.round(np.asarray(o.T_world_obstacle), 4)
        return (self.colour_by, tint, self._span, T.tobytes())

    def _update_span(self, scene: Scene, budgets: dict[int, int]) -> None:
        """The span the clouds' colours run over (kept while an obstacle is dragged: the
        colours follow at the drag's end)."""
        if "obstacle" in self._dragging and self._span_key is not None:
            return
        key = (
            self.colour_by,
            np.asarray(scene.robot.T_world_base)[:3, 3].round(4).tobytes(),
            tuple(
                (scene.obstacles[i].geometry_key(), n,
                 np.asarray(scene.obstacles[i].T_world_obstacle).round(4).tobytes())
                for i, n in budgets.items()
            ),
        )  # fmt: skip
        if key != self._span_key:
            span = clouds.colour_span(scene, self.colour_by, budgets)
            self._span = None if span is None else (round(span[0], 4), round(span[1], 4))
            self._span_key = key

    def _update_clouds(self, scene: Scene, selected: str | None) -> None:
        idx = clouds.cloud_indices(scene)
        names = {scene.obstacles[i].name for i in idx}
        for name in [n for n in self._clouds if n not in names]:
            self._remove(self._clouds.pop(name))
        totals = [len(clouds.scene_cloud(scene, i).cloud.points) for i in idx]
        budgets = dict(zip(idx, clouds.shown_budget(totals)))
        self._update_span(scene, budgets)
        for i, budget in budgets.items():
            o = scene.obstacles[i]
            tint = self._tint(o, selected)
            key = (o.geometry_key(), o.work_surface, budget, tuple(o.color))
            colors_key = self._colors_key(o, tint)
            d = self._clouds.get(o.name)
            if d is None or d.key != key:
                if d is not None:
                    self._remove(d)
                d = self._add_cloud(scene, i, budget, key, colors_key, tint)
                self._clouds[o.name] = d
            elif d.colors_key != colors_key and "obstacle" not in self._dragging:
                view = clouds.local_view(scene, i, self.colour_by, budget, self._span)
                d.handle.colors = tinted(view.colors, tint)
                d.colors_key = colors_key
            T = np.asarray(o.T_world_obstacle)
            q = tf.quat_from_matrix(T[:3, :3])
            for h in (d.handle, d.surface):
                if h is not None:
                    h.position = T[:3, 3]
                    h.wxyz = q

    def _add_cloud(
        self, scene: Scene, i: int, budget: int, key: tuple[object, ...],
        colors_key: tuple[object, ...], tint: Tint,
    ) -> _DrawnCloud:  # fmt: skip
        o = scene.obstacles[i]
        node = node_name(o.name)
        view = clouds.local_view(scene, i, self.colour_by, budget, self._span)
        handle = self.server.scene.add_point_cloud(
            f"/scans/points/{node}", view.points, tinted(view.colors, tint),
            point_size=view.point_size_m, point_shape="circle", precision="float32",
        )  # fmt: skip
        label = surface = None
        c = clouds.scene_cloud(scene, i)
        if c.surface is not None:
            label = self.server.scene.add_label(
                f"/scans/points/{node}/label", f"{o.name} (scanned work surface)",
                position=clouds.pivot(scene, i),
            )  # fmt: skip
            m = c.surface.mesh
            surface = self.server.scene.add_mesh_simple(
                f"/scans/surfaces/{node}", m.vertices, m.faces,
                color=mix(o.color, palette.WORK_SURFACE_TINT, 0.5),
                opacity=palette.FITTED_OPACITY, cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
        return _DrawnCloud(key, colors_key, handle, label, surface, view.shown, view.total)

    def _update_waypoints(
        self, scene: Scene, selected: int | None, unreachable: Mapping[int, str]
    ) -> None:
        wps = [] if scene.path is None else [w.point for w in scene.path.waypoints]
        P = np.array(wps, dtype=np.float64).reshape(-1, 3)
        n = len(P)
        if self.markers is not None and (n == 0 or len(self.markers.batched_positions) != n):
            self.markers.remove()
            self.markers = None
        if n:
            colors = np.tile(np.array(palette.WAYPOINT, dtype=np.uint8), (n, 1))
            for i in unreachable:
                if 0 <= i < n:
                    colors[i] = palette.COLLIDING
            if selected is not None and 0 <= selected < n:
                colors[selected] = palette.SELECTED_WAYPOINT
            if self.markers is None:
                s = trimesh.creation.icosphere(subdivisions=2, radius=WAYPOINT_RADIUS_M)
                self.markers = self.server.scene.add_batched_meshes_simple(
                    "/path/waypoints/markers", s.vertices, s.faces,
                    np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), P,
                    batched_colors=colors, lod="off",
                )  # fmt: skip
            else:
                self.markers.batched_positions = P.astype(np.float32)
                self.markers.batched_colors = colors
        self._update_labels(P, selected, unreachable)
        if n >= 2:
            segs = np.stack([P[:-1], P[1:]], axis=1)
            if self.preview is None:
                self.preview = self.server.scene.add_line_segments(
                    "/path/waypoints/preview", segs, palette.PATH_PREVIEW, thickness=0.002
                )
            else:
                self.preview.points = segs.astype(np.float32)
        elif self.preview is not None:
            self.preview.remove()
            self.preview = None

    def _update_labels(
        self, P: np.ndarray, selected: int | None, unreachable: Mapping[int, str]
    ) -> None:
        """One label on the selected waypoint, and one on each out of reach: text labels
        are costly to render (a dozen of them halve a software renderer's frame rate)."""
        n = len(P)
        if selected is not None and 0 <= selected < n:
            if self.selected_label is None:
                self.selected_label = self.server.scene.add_label(
                    "/path/waypoints/selected_label", str(selected + 1), position=P[selected]
                )
            self.selected_label.text = str(selected + 1)
            self.selected_label.position = P[selected].copy()
            self.selected_label.visible = True
        elif self.selected_label is not None:
            self.selected_label.visible = False
        for i in [i for i in self.out_of_reach if i not in unreachable or i >= n]:
            self.out_of_reach.pop(i).remove()
        for i in unreachable:
            if 0 <= i < n and i not in self.out_of_reach:
                self.out_of_reach[i] = self.server.scene.add_label(
                    f"/path/waypoints/out_of_reach_{i}", f"{i + 1}: out of reach",
                    position=P[i],
                )  # fmt: skip
            elif i in self.out_of_reach:
                self.out_of_reach[i].position = P[i].copy()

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
                self.gizmo_pivot = clouds.pivot(scene, names.index(selected_obstacle))
                og.position = T[:3, :3] @ self.gizmo_pivot + T[:3, 3]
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
