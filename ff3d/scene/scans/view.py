"""What a face needs to show a cloud and pick a coverage region on it: the cloud's points
in the world with colours (by height, by distance to the robot, or the scan's own), thinned
to a number a browser draws smoothly, and points picked by a ray projected onto the cloud's
fitted work surface (the region syntax of ``path.coverage.region`` wants points on it).

Plain engine functions on a :class:`~ff3d.scene.geometry.SceneGeometry`; the app draws
the points with its point-cloud primitive and writes the picked polygon into the scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray

if TYPE_CHECKING:
    from ff3d.scene.geometry import SceneGeometry
    from ff3d.scene.scans.obstacle import CloudObstacle

#: Points a view holds at most (a seeded random sample of the cloud beyond that).
MAX_VIEW_POINTS = 500_000
#: ``cloud_view``'s colourings.
COLOUR_BY = ("height", "distance", "rgb")


@dataclass(frozen=True, eq=False)
class CloudView:
    """A cloud to draw: ``points`` (n, 3) float32 world m, ``colors`` (n, 3) uint8,
    ``point_size_m`` (about the scan's spacing), ``shown``/``total`` points."""

    points: NDArray[np.float32]
    colors: NDArray[np.uint8]
    point_size_m: float
    shown: int
    total: int


def _ramp(t: FloatArray) -> NDArray[np.uint8]:
    """Colours of ``t`` in [0, 1] along matplotlib's viridis."""
    from matplotlib import colormaps

    rgba = colormaps["viridis"](np.clip(t, 0.0, 1.0))
    return np.asarray(np.rint(rgba[:, :3] * 255), dtype=np.uint8)


def _cloud(geometry: SceneGeometry, name: str):
    i = geometry.obstacles.index(name)
    c = geometry.clouds[i]
    if c is None:
        raise SceneError("obstacles", f"obstacle {name!r} is no point cloud")
    return i, c


def cloud_view(
    geometry: SceneGeometry, name: str, *, colour_by: str = "height",
    max_points: int = MAX_VIEW_POINTS, span: tuple[float, float] | None = None,
) -> CloudView:  # fmt: skip
    """Cloud obstacle ``name`` as points to draw, coloured by world height (``height``),
    by distance to the robot's base (``distance``), or by the scan's colours (``rgb``;
    by height where the scan has none); ``span`` (m): the heights or distances the
    colour ramp runs over (default: this cloud's own; several clouds drawn together
    share one, so that a level soffit is one colour and not its noise stretched)."""
    i, c = _cloud(geometry, name)
    scene = geometry.scene
    return view_of_cloud(c, scene.obstacles[i].T_world_obstacle, scene.robot.T_world_base[:3, 3],
                         colour_by=colour_by, max_points=max_points, span=span)  # fmt: skip


def view_of_cloud(
    c: CloudObstacle, T_world_cloud: FloatArray, robot_at: FloatArray, *,
    colour_by: str = "height", max_points: int = MAX_VIEW_POINTS,
    span: tuple[float, float] | None = None,
) -> CloudView:  # fmt: skip
    """:func:`cloud_view` of one cloud obstacle ``c`` posed at ``T_world_cloud`` (4, 4),
    the robot's base at ``robot_at`` (3,) world m: what a face draws without a whole
    :class:`~ff3d.scene.geometry.SceneGeometry` (a scene whose other checks fail)."""
    if colour_by not in COLOUR_BY:
        raise ValueError(f"colour_by: one of {', '.join(COLOUR_BY)}, got {colour_by!r}")
    pts = c.cloud.points
    n = len(pts)
    pick = np.arange(n)
    if n > max_points:
        pick = np.sort(np.random.default_rng(0).choice(n, size=max_points, replace=False))
    T = np.asarray(T_world_cloud, dtype=np.float64)
    world = pts[pick] @ T[:3, :3].T + T[:3, 3]
    if colour_by == "rgb" and c.cloud.rgb is not None:
        colors = c.cloud.rgb[pick]
    else:
        if colour_by == "distance":
            v = np.linalg.norm(world - np.asarray(robot_at, dtype=np.float64), axis=1)
        else:
            v = world[:, 2]
        lo, hi = (float(v.min()), float(v.max())) if span is None else span
        colors = _ramp((v - lo) / (hi - lo) if hi > lo else np.zeros_like(v))
    return CloudView(world.astype(np.float32), np.ascontiguousarray(colors),
                     c.cloud.report.spacing_m, len(pick), n)  # fmt: skip


def pick_on_surface(
    geometry: SceneGeometry, name: str, origin: ArrayLike, direction: ArrayLike
) -> FloatArray | None:
    """Where a ray (world ``origin``, ``direction``; a click) meets the fitted work
    surface of cloud ``name``: a point (3,) on it, or None where it misses."""
    i, c = _cloud(geometry, name)
    if c.surface is None:
        raise SceneError(f"obstacles[{i}].work_surface", f"cloud {name!r} is no work surface")
    mesh = geometry.world_mesh(i)
    o = np.asarray(origin, dtype=np.float64).reshape(1, 3)
    d = np.asarray(direction, dtype=np.float64).reshape(1, 3)
    loc, _, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        o, d / np.linalg.norm(d), multiple_hits=False
    )
    return None if len(loc) == 0 else np.asarray(loc[0], dtype=np.float64)


def region_on_surface(geometry: SceneGeometry, name: str, points: ArrayLike) -> list[list[float]]:
    """A polygon of world points near cloud ``name`` (picked on its points, say) moved
    onto its fitted work surface: ``path.coverage.region`` as a scene file writes it."""
    i, c = _cloud(geometry, name)
    if c.surface is None:
        raise SceneError(f"obstacles[{i}].work_surface", f"cloud {name!r} is no work surface")
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return [[float(x) for x in geometry.closest_on(name, p)[0]] for p in P]


__all__ = [
    "COLOUR_BY",
    "MAX_VIEW_POINTS",
    "CloudView",
    "cloud_view",
    "pick_on_surface",
    "region_on_surface",
    "view_of_cloud",
]
