"""Scanned point clouds in the app (docs/scans.md): what the engine loaded for each cloud
obstacle, how it is drawn, and what a ray meets of it.

- :func:`scene_cloud`: a cloud obstacle as the engine loads it (cached there by file and
  settings, not by pose), without the scene-wide checks of a whole
  :class:`~ff3d.scene.SceneGeometry`, so that a scene the planner refuses (a painted cloud
  with too short a spot margin, say) is still drawn;
- :func:`cloud_views`: each cloud's points in its own frame, thinned to at most
  :data:`MAX_SHOWN_POINTS` a tab over all of a scene's clouds (a seeded sample), coloured
  by height, by the distance to the robot or by the scan's own colours
  (:func:`ff3d.scene.scans.view.view_of_cloud`);
- :func:`ray_mesh`: the surface an obstacle offers a ray (a click, the camera's occlusion
  test, the reach sample), in its own frame: a mesh's mesh, a scanned work surface's
  fitted surface (clicks land on it, as paths do), and for a scan that is no work surface
  a stand-in of boxes over the cells its points occupy (it hides what the points hide);
- :func:`pivot` the point a cloud's gizmo sits on (its box's centre: a scan's frame is
  often the site's origin, metres away).
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from ff3d.data import scenes_dir
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import Scene, obstacle_mesh
from ff3d.scene.scans.obstacle import CloudObstacle, cloud_obstacle
from ff3d.scene.scans.view import CloudView, view_of_cloud

#: Points sent to a tab at most, over every cloud of a scene (float32 xyz and RGB: about
#: 4.5 MB once per tab; a software renderer still turns it smoothly).
MAX_SHOWN_POINTS = 300_000
#: How the points may be coloured: key -> what the View folder says.
COLOURINGS = {
    "height": "by height",
    "distance": "by distance to the robot",
    "rgb": "the scan's own colours",
}
#: The stand-in's cells: at least this big (m), or three spacings, and at most this many.
STAND_IN_CELL_M = 0.02
MAX_STAND_IN_CELLS = 60_000


def scene_cloud(scene: Scene, i: int) -> CloudObstacle:
    """Cloud obstacle ``i`` of ``scene`` as the engine loads it (its fitted surface too,
    for a work surface; cached by the engine).

    Raises:
        SceneError: at ``obstacles[i].cloud`` for a scan that cannot be used.
    """
    o = scene.obstacles[i]
    assert o.cloud is not None, f"obstacle {o.name!r} is no cloud"
    return cloud_obstacle(
        o.cloud, scene.base_dir or scenes_dir(), work_surface=o.work_surface,
        T_world_cloud=o.T_world_obstacle, robot_at=np.asarray(scene.robot.T_world_base)[:3, 3],
        where=f"obstacles[{i}].cloud",
    )  # fmt: skip


def shown_budget(totals: Sequence[int], budget: int = MAX_SHOWN_POINTS) -> list[int]:
    """How many points of each cloud to show: every one when they all fit in ``budget``,
    else each cloud's share of it by its size (at least one)."""
    n = sum(totals)
    if n <= budget:
        return list(totals)
    return [max(1, min(t, math.floor(budget * t / n))) for t in totals]


@dataclass(frozen=True, eq=False)
class LocalView:
    """A cloud to draw in its own frame: ``points`` (n, 3) float32 m, ``colors`` (n, 3)
    uint8, ``point_size_m`` (its sample's spacing), ``shown`` of ``total`` points."""

    points: np.ndarray
    colors: np.ndarray
    point_size_m: float
    shown: int
    total: int


def local_view(
    scene: Scene, i: int, colour_by: str, max_points: int, span: tuple[float, float] | None = None
) -> LocalView:
    """Cloud obstacle ``i`` to draw under a node posed at its ``T_world_obstacle`` (so a
    move sends one pose, not its points), coloured as in the world over ``span``
    (:func:`colour_span`)."""
    o = scene.obstacles[i]
    T = np.asarray(o.T_world_obstacle, dtype=np.float64)
    view: CloudView = view_of_cloud(
        scene_cloud(scene, i), T, np.asarray(scene.robot.T_world_base)[:3, 3],
        colour_by=colour_by, max_points=max_points, span=span,
    )  # fmt: skip
    local = (view.points.astype(np.float64) - T[:3, 3]) @ T[:3, :3]
    # a sample of a cloud is sparser than the cloud: the points grow to cover it
    size = view.point_size_m * math.sqrt(view.total / max(view.shown, 1))
    return LocalView(local.astype(np.float32), view.colors, size, view.shown, view.total)


def colour_span(
    scene: Scene, colour_by: str, budgets: dict[int, int]
) -> tuple[float, float] | None:
    """The heights (or distances to the robot's base, m) the colours of every cloud of
    ``scene`` run over together: the range over the points shown (``budgets``: cloud
    obstacle index -> points shown). One span for all, so that a level soffit beside a
    wall is one colour, not its noise stretched over the whole ramp."""
    base = np.asarray(scene.robot.T_world_base)[:3, 3]
    lo, hi = math.inf, -math.inf
    for i, n in budgets.items():
        c = scene_cloud(scene, i)
        if colour_by == "rgb" and c.cloud.rgb is not None:
            continue
        T = np.asarray(scene.obstacles[i].T_world_obstacle)
        v = view_of_cloud(c, T, base, colour_by="height", max_points=n).points
        vals = v[:, 2] if colour_by != "distance" else np.linalg.norm(v - base, axis=1)
        lo, hi = min(lo, float(vals.min())), max(hi, float(vals.max()))
    return (lo, hi) if lo <= hi else None


def cloud_indices(scene: Scene) -> list[int]:
    return [i for i, o in enumerate(scene.obstacles) if o.cloud is not None]


def cloud_counts(scene: Scene) -> list[tuple[str, int, int]]:
    """Each cloud obstacle's name, the points a tab is sent and the points it has."""
    idx = cloud_indices(scene)
    totals = [len(scene_cloud(scene, i).cloud.points) for i in idx]
    return [(scene.obstacles[i].name, s, t) for i, s, t in zip(idx, shown_budget(totals), totals)]


def counts_markdown(counts: Sequence[tuple[str, int, int]]) -> str:
    """What the View folder says of the clouds drawn (empty without clouds)."""
    if not counts:
        return ""
    parts = [f"{name} {s:,} of {t:,}" for name, s, t in counts]
    note = (
        ""
        if all(s == t for _, s, t in counts)
        else f" (a sample: at most {MAX_SHOWN_POINTS:,} points a tab)"
    )
    return f"Scan points shown: {', '.join(parts)}{note}."


def pivot(scene: Scene, i: int) -> FloatArray:
    """Where obstacle ``i``'s gizmo sits in its own frame: a cloud's box centre, else its
    frame's origin."""
    if scene.obstacles[i].cloud is None:
        return np.zeros(3)
    r = scene_cloud(scene, i).cloud.report
    return 0.5 * (np.asarray(r.bbox_min) + np.asarray(r.bbox_max))


def _box_template() -> tuple[np.ndarray, np.ndarray]:
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    return np.asarray(box.vertices), np.asarray(box.faces)


_STAND_INS: OrderedDict[str, trimesh.Trimesh] = OrderedDict()
_STAND_INS_LOCK = threading.Lock()


def _boxes(points: np.ndarray, spacing: float) -> trimesh.Trimesh:
    cell = max(STAND_IN_CELL_M, 3.0 * spacing)
    while True:
        cells = np.unique(np.floor(points / cell).astype(np.int64), axis=0)
        if len(cells) <= MAX_STAND_IN_CELLS:
            break
        cell *= 2.0
    v, f = _box_template()
    centres = (cells + 0.5) * cell
    verts = (centres[:, None, :] + v[None, :, :] * cell).reshape(-1, 3)
    faces = (f[None, :, :] + 8 * np.arange(len(cells))[:, None, None]).reshape(-1, 3)
    return trimesh.Trimesh(verts, faces, process=False)


def stand_in(c: CloudObstacle, key: str) -> trimesh.Trimesh:
    """A cloud's stand-in for rays: a box over each cell (three spacings, at least
    :data:`STAND_IN_CELL_M`) its points occupy, in its own frame (cached by ``key``, the
    obstacle's geometry key: the same mesh, and its ray accelerator, every time)."""
    with _STAND_INS_LOCK:
        mesh = _STAND_INS.get(key)
        if mesh is not None:
            _STAND_INS.move_to_end(key)
            return mesh
    mesh = _boxes(c.cloud.points, c.cloud.report.spacing_m)
    with _STAND_INS_LOCK:
        mesh = _STAND_INS.setdefault(key, mesh)
        while len(_STAND_INS) > 16:
            _STAND_INS.popitem(last=False)
    return mesh


def ray_mesh(scene: Scene, i: int) -> trimesh.Trimesh:
    """The surface obstacle ``i`` offers a ray, in its own frame: its mesh; a scanned work
    surface's fitted surface; a scan's stand-in (:func:`stand_in`)."""
    o = scene.obstacles[i]
    if o.cloud is None:
        return obstacle_mesh(o, scene.base_dir, f"obstacles[{i}]")[0]
    c = scene_cloud(scene, i)
    if c.surface is not None:
        return c.surface.mesh
    return stand_in(c, o.geometry_key())


__all__ = [
    "COLOURINGS",
    "MAX_SHOWN_POINTS",
    "LocalView",
    "cloud_counts",
    "cloud_indices",
    "colour_span",
    "counts_markdown",
    "local_view",
    "pivot",
    "ray_mesh",
    "scene_cloud",
    "shown_budget",
    "stand_in",
]
