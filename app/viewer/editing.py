"""Scene edits the app makes: pure functions from a :class:`~ff3d.scene.Scene` to a new
one (the session applies them atomically), and the geometric queries behind them (ray
picking, projection onto a work surface). Parameter edits are the parameter table's
:func:`ff3d.scene.params.with_value`.

Every function raises :class:`~ff3d.errors.SceneError` with a message for the user when
an edit does not make sense (a waypoint on a surface the path is not on, deleting the
surface the path is painted on...). Units: m, rad.
"""

from __future__ import annotations

import dataclasses
import math
import re
import threading
from dataclasses import dataclass

import numpy as np
import trimesh

from app.viewer import clouds, palette
from app.viewer.coverage_edits import carry_with_surface, to_waypoints
from ff3d.errors import SceneError
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import (
    MESH_FORMATS,
    ObstacleSpec,
    PathSpec,
    Scene,
    SceneGeometry,
    Waypoint,
    obstacle_mesh,
)
from ff3d.scene.scans.spec import CloudSpec

#: A click within this distance (m) of a waypoint marker's centre selects the waypoint.
WAYPOINT_PICK_RADIUS_M = 0.02
#: Default primitive sizes for "add box / cylinder / sphere" (m).
DEFAULT_BOX_M = (0.2, 0.2, 0.2)
DEFAULT_CYLINDER_M = (0.08, 0.6)  # radius, length
DEFAULT_SPHERE_M = (0.1,)
#: Mesh uploads larger than this are refused (bytes).
MAX_MESH_BYTES = 50 * 1024 * 1024


# ---------------------------------------------------------------------------------------
# geometry queries


class GeometryCache:
    """The :class:`SceneGeometry` of the newest scene asked for (thread-safe): building
    one is cheap (meshes are cached by geometry) but not free, and a drag asks often."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._scene: Scene | None = None
        self._geometry: SceneGeometry | None = None

    def get(self, scene: Scene) -> SceneGeometry:
        with self._lock:
            if self._scene is not scene or self._geometry is None:
                self._geometry = SceneGeometry(scene)
                self._scene = scene
            return self._geometry


@dataclass(frozen=True)
class Hit:
    """Where a ray met the scene: the obstacle, the world point and the ray distance."""

    obstacle: str
    point: FloatArray
    distance: float
    work_surface: bool


def pick(scene: Scene, origin: FloatArray, direction: FloatArray) -> Hit | None:
    """The first obstacle surface a ray meets (embree through trimesh), or None: a
    scanned work surface is met on its fitted surface (where paths are laid), any other
    scan on the stand-in of its points (:func:`app.viewer.clouds.ray_mesh`).

    The ray is moved into each obstacle's own frame, so the cached local mesh (and its
    ray accelerator) is reused however the obstacle was moved.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(d))
    if not math.isfinite(n) or n < 1e-12 or not np.all(np.isfinite(o)):
        return None
    d = d / n
    best: Hit | None = None
    for i, spec in enumerate(scene.obstacles):
        mesh = clouds.ray_mesh(scene, i)
        T_obs_world = tf.invert(spec.T_world_obstacle)
        o_l = T_obs_world[:3, :3] @ o + T_obs_world[:3, 3]
        d_l = T_obs_world[:3, :3] @ d
        locs, _, _ = mesh.ray.intersects_location([o_l], [d_l], multiple_hits=True)
        if len(locs) == 0:
            continue
        dist = (locs - o_l) @ d_l
        ahead = dist > 1e-9
        if not np.any(ahead):
            continue
        j = int(np.argmin(np.where(ahead, dist, np.inf)))
        if best is None or dist[j] < best.distance:
            p = spec.T_world_obstacle[:3, :3] @ locs[j] + spec.T_world_obstacle[:3, 3]
            best = Hit(spec.name, p, float(dist[j]), spec.work_surface)
    return best


def pick_waypoint(
    scene: Scene, origin: FloatArray, direction: FloatArray, radius: float = WAYPOINT_PICK_RADIUS_M
) -> int | None:
    """The waypoint whose marker (a sphere of ``radius``) the ray passes through first."""
    if scene.path is None or not scene.path.waypoints:
        return None
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    P = np.array([w.point for w in scene.path.waypoints])
    t = (P - o) @ d
    miss = np.linalg.norm(P - (o + t[:, None] * d), axis=1)
    ok = (t > 0) & (miss <= radius)
    if not np.any(ok):
        return None
    return int(np.argmin(np.where(ok, t, np.inf)))


def project_to_surface(
    geometry: SceneGeometry, surface: str, point: FloatArray
) -> tuple[FloatArray, float]:
    """The closest point of the work surface to ``point`` and the distance moved (m)."""
    q, d = geometry.closest_on(surface, np.asarray(point, dtype=np.float64))
    return np.asarray(q, dtype=np.float64), float(d)


# ---------------------------------------------------------------------------------------
# path edits


def _path(scene: Scene, surface: str | None = None) -> PathSpec:
    if scene.path is not None:
        return scene.path
    if surface is None:
        raise SceneError("path", "the scene has no path; click a work surface to start one")
    return PathSpec(surface=surface, waypoints=())


def _with_points(scene: Scene, path: PathSpec, waypoints: list[Waypoint]) -> Scene:
    return scene.replace(path=dataclasses.replace(path, waypoints=tuple(waypoints)))


def _check_distinct(waypoints: list[Waypoint], index: int) -> None:
    p = np.array(waypoints[index].point)
    for j in (index - 1, index + 1):
        if 0 <= j < len(waypoints) and np.linalg.norm(p - np.array(waypoints[j].point)) < 1e-4:
            raise SceneError(
                f"path.waypoints[{index}]",
                f"is within 0.1 mm of waypoint {j + 1}; place it farther away",
            )


def add_waypoint(scene: Scene, surface: str, point: FloatArray, after: int | None = None) -> Scene:
    """A waypoint on ``surface`` at ``point``, appended (or inserted after ``after``).

    A path that has no waypoints yet moves to the clicked surface; one that has some
    stays on its surface and refuses points on another.
    """
    if not obstacle_spec(scene, surface).work_surface:
        raise SceneError("path.surface", f"{surface!r} is not a work surface")
    path = _path(scene, surface)
    if path.coverage is not None:
        raise SceneError(
            "path.coverage",
            "this path coats a region (the Coat tab edits it); press Back to waypoints to "
            "place waypoints instead",
        )
    wps = list(path.waypoints)
    if path.surface != surface:
        if wps:
            raise SceneError(
                "path.surface",
                f"the path is on {path.surface!r}; clear it to start a path on {surface!r}",
            )
        path = dataclasses.replace(path, surface=surface)
    i = len(wps) if after is None else max(0, min(after + 1, len(wps)))
    wps.insert(i, Waypoint(point=tuple(float(x) for x in point)))
    _check_distinct(wps, i)
    return _with_points(scene, path, wps)


def insert_waypoint(scene: Scene, geometry: SceneGeometry, after: int) -> Scene:
    """A waypoint halfway between ``after`` and the next one (projected onto the
    surface); after the last one, the last segment is extended by half its length."""
    path = _path(scene)
    wps = list(path.waypoints)
    if not 0 <= after < len(wps):
        raise SceneError("path.waypoints", f"no waypoint {after + 1} (the path has {len(wps)})")
    if len(wps) < 2:
        raise SceneError("path.waypoints", "add a second waypoint by clicking the work surface")
    a = np.array(wps[after].point)
    if after + 1 < len(wps):
        p = 0.5 * (a + np.array(wps[after + 1].point))
    else:
        p = a + 0.5 * (a - np.array(wps[after - 1].point))
    q, _ = project_to_surface(geometry, path.surface, p)
    wps.insert(after + 1, Waypoint(point=tuple(map(float, q))))
    _check_distinct(wps, after + 1)
    return _with_points(scene, path, wps)


def move_waypoint(scene: Scene, geometry: SceneGeometry, index: int, point: FloatArray) -> Scene:
    """Waypoint ``index`` moved to the surface point nearest ``point`` (it stays on the
    surface whatever the gizmo did)."""
    path = _path(scene)
    wps = list(path.waypoints)
    if not 0 <= index < len(wps):
        raise SceneError("path.waypoints", f"no waypoint {index + 1} (the path has {len(wps)})")
    q, _ = project_to_surface(geometry, path.surface, point)
    if np.allclose(q, wps[index].point, rtol=0.0, atol=1e-12):
        return scene
    wps[index] = dataclasses.replace(wps[index], point=tuple(map(float, q)))
    _check_distinct(wps, index)
    return _with_points(scene, path, wps)


def delete_waypoint(scene: Scene, index: int) -> Scene:
    path = _path(scene)
    wps = list(path.waypoints)
    if not 0 <= index < len(wps):
        raise SceneError("path.waypoints", f"no waypoint {index + 1} (the path has {len(wps)})")
    del wps[index]
    for j in range(max(index - 1, 0), min(index + 1, len(wps))):
        if j + 1 < len(wps) and np.allclose(wps[j].point, wps[j + 1].point, atol=1e-4):
            raise SceneError(
                "path.waypoints",
                f"deleting waypoint {index + 1} would leave two waypoints at the same place",
            )
    return _with_points(scene, path, wps)


def clear_path(scene: Scene) -> Scene:
    if scene.path is not None and scene.path.coverage is not None:
        return to_waypoints(scene)
    if scene.path is None or not scene.path.waypoints:
        return scene
    return _with_points(scene, scene.path, [])


# ---------------------------------------------------------------------------------------
# obstacle edits


def obstacle_spec(scene: Scene, name: str) -> ObstacleSpec:
    """The obstacle called ``name``; a :class:`SceneError` naming the others if none."""
    for o in scene.obstacles:
        if o.name == name:
            return o
    names = ", ".join(o.name for o in scene.obstacles) or "none"
    raise SceneError("obstacles", f"no obstacle {name!r}; obstacles: {names}")


def move_obstacle(scene: Scene, name: str, T_world_obstacle: FloatArray) -> Scene:
    """The obstacle at a new pose; the path's waypoints ride along with their work
    surface (so dragging the ceiling keeps the path painted on it)."""
    T_new = np.asarray(T_world_obstacle, dtype=np.float64)
    if T_new.shape != (4, 4) or not np.all(np.isfinite(T_new)) or not tf.is_rotation(T_new[:3, :3]):
        raise SceneError(f"obstacle {name!r}", "the pose is not a rigid transform")
    old = obstacle_spec(scene, name)
    if np.allclose(T_new, old.T_world_obstacle, rtol=0.0, atol=1e-12):
        return scene  # the gizmo reports the same pose at a drag's start and end
    out = scene.with_obstacle_pose(name, T_new)
    if scene.path is not None and scene.path.surface == name and scene.path.waypoints:
        T_rel = T_new @ tf.invert(old.T_world_obstacle)
        wps = []
        for w in scene.path.waypoints:
            p = T_rel[:3, :3] @ np.array(w.point) + T_rel[:3, 3]
            d = None if w.direction is None else tuple(map(float, T_rel[:3, :3] @ w.direction))
            wps.append(Waypoint(point=tuple(map(float, p)), direction=d))
        out = _with_points(out, scene.path, wps)
    if scene.path is not None and scene.path.surface == name and scene.path.coverage is not None:
        out = out.replace(path=carry_with_surface(scene.path, old.T_world_obstacle, T_new))
    return out


def unique_name(scene: Scene, base: str) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "_", base).strip("_") or "obstacle"
    taken = {o.name for o in scene.obstacles} | {"stream"}
    if base not in taken:
        return base
    i = 2
    while f"{base}{i}" in taken:
        i += 1
    return f"{base}{i}"


#: A new obstacle keeps this much free space (m) to every obstacle and to the robot.
DROP_CLEARANCE_M = 0.08


def _bounding_radius(shape: str, size: tuple[float, ...]) -> float:
    if shape == "box":
        return 0.5 * float(np.linalg.norm(size))
    if shape == "cylinder":
        return float(math.hypot(size[0], 0.5 * size[1]))
    return float(size[0]) if size else 0.3


def _in_front(scene: Scene) -> tuple[FloatArray, FloatArray]:
    """The robot's base position and a horizontal unit direction "in front" of it:
    towards the path's centre (or the base's x axis without a path)."""
    T = np.asarray(scene.robot.T_world_base)
    base = T[:3, 3]
    h = T[:3, 0].copy()
    if scene.path is not None and scene.path.waypoints:
        c = np.mean([w.point for w in scene.path.waypoints], axis=0) - base
        if math.hypot(c[0], c[1]) > 0.1:
            h = c
    h[2] = 0.0
    n = float(np.linalg.norm(h))
    return base, (h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0]))


def free_drop_pose(
    scene: Scene,
    geometry: SceneGeometry,
    shape: str,
    size: tuple[float, ...],
    keep_clear: FloatArray | None = None,
) -> FloatArray:
    """Where a new obstacle appears: in front of the robot (towards its path, at about
    the arm's reach), in free space: its bounding sphere at least
    :data:`DROP_CLEARANCE_M` from every obstacle's surface and from the points of
    ``keep_clear`` (n, 3) (the robot's links and nozzle). The first free place of a few
    around that spot; that spot itself if none is free."""
    base, h = _in_front(scene)
    side = np.array([-h[1], h[0], 0.0])
    r = _bounding_radius(shape, size)
    pts = np.zeros((0, 3)) if keep_clear is None else np.asarray(keep_clear).reshape(-1, 3)
    spots = [
        base + a * h + b * side + np.array([0.0, 0.0, z])
        for a in (0.7, 0.9, 0.5, 1.1)
        for b in (0.0, 0.35, -0.35, 0.7, -0.7)
        for z in (0.1, -0.2, 0.4, -0.5)
    ]
    obstacles = geometry.obstacles
    for p in spots:
        if len(pts) and np.linalg.norm(pts - p, axis=1).min() < r + DROP_CLEARANCE_M:
            continue
        if len(obstacles):
            d, _, _ = obstacles.min_focal_sum(p, p)  # 2 x the distance to the nearest surface
            if 0.5 * d < r + DROP_CLEARANCE_M or _inside_any(geometry, p):
                continue
        return tf.make_pose(np.eye(3), p)
    return tf.make_pose(np.eye(3), spots[0])


def _inside_any(geometry: SceneGeometry, p: FloatArray) -> bool:
    """``p`` is inside one of the obstacles (their meshes are closed)."""
    for i, spec in enumerate(geometry.scene.obstacles):
        local = tf.transform_points(tf.invert(spec.T_world_obstacle), p[None])
        mesh = geometry.meshes[i]
        if mesh.is_watertight and bool(mesh.contains(local)[0]):
            return True
    return False


def pose_from_display(xyz_mm: FloatArray, rpy_deg: FloatArray) -> FloatArray:
    """A pose from a position in mm and roll, pitch, yaw in degrees (as typed)."""
    xyz = np.asarray(xyz_mm, dtype=np.float64) * 1e-3
    rpy = np.radians(np.asarray(rpy_deg, dtype=np.float64))
    if (
        xyz.shape != (3,)
        or rpy.shape != (3,)
        or not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(rpy)))
    ):
        raise SceneError(
            "pose",
            f"a position and an orientation of 3 finite numbers each, got {xyz_mm}, {rpy_deg}",
        )
    return tf.make_pose(tf.matrix_from_rpy(rpy), xyz)


#: What each primitive's size numbers are (their order in ``ObstacleSpec.size``).
SIZE_NAMES = {"box": ("x", "y", "z"), "cylinder": ("radius", "length"), "sphere": ("radius",)}
#: The largest size typed in (m): a work cell, not a city.
MAX_SIZE_M = 50.0


def resize_obstacle(scene: Scene, name: str, size: tuple[float, ...] | FloatArray) -> Scene:
    """A primitive obstacle with new dimensions (m); a mesh with a new ``mesh_scale``
    (one number). A value that is not a positive size names its field
    (``obstacles[2].box.size[1]: must be > 0 mm, got -5 mm``)."""
    i = [o.name for o in scene.obstacles].index(obstacle_spec(scene, name).name)
    o = scene.obstacles[i]
    if o.cloud is not None:
        raise SceneError(
            f"obstacles[{i}].cloud",
            f"{name!r} is a scan: it is moved and turned as a whole, never resized (its "
            "size is its points'; a file in another unit takes cloud.scale in the scene file)",
        )
    values = tuple(float(v) for v in np.asarray(size, dtype=np.float64).reshape(-1))
    if o.shape == "mesh":
        if len(values) != 1 or not (math.isfinite(values[0]) and 0 < values[0] <= 1e3):
            raise SceneError(
                f"obstacles[{i}].mesh.scale", f"must be a number in (0, 1000], got {values}"
            )
        new = dataclasses.replace(o, mesh_scale=values[0])
    else:
        names = SIZE_NAMES[o.shape]
        if len(values) != len(names):
            raise SceneError(
                f"obstacles[{i}].{o.shape}",
                f"needs {len(names)} sizes ({', '.join(names)}), got {len(values)}",
            )
        for j, v in enumerate(values):
            where = (
                f"obstacles[{i}].{o.shape}.size[{j}]"
                if o.shape == "box"
                else f"obstacles[{i}].{o.shape}.{names[j]}"
            )
            if not (math.isfinite(v) and 0 < v <= MAX_SIZE_M):
                raise SceneError(
                    where,
                    f"must be > 0 mm and at most {MAX_SIZE_M * 1e3:.0f} mm, got {v * 1e3:g} mm",
                )
        if tuple(o.size) == values:
            return scene
        new = dataclasses.replace(o, size=values)
    return scene.replace(
        obstacles=tuple(new if k == i else x for k, x in enumerate(scene.obstacles))
    )


def add_primitive(
    scene: Scene,
    shape: str,
    T_world_obstacle: FloatArray | None = None,
    keep_clear: FloatArray | None = None,
) -> Scene:
    """A new box, cylinder or sphere with a default size (m), at ``T_world_obstacle`` or
    in free space in front of the robot (:func:`free_drop_pose`)."""
    sizes = {"box": DEFAULT_BOX_M, "cylinder": DEFAULT_CYLINDER_M, "sphere": DEFAULT_SPHERE_M}
    if shape not in sizes:
        raise SceneError("obstacles", f"unknown shape {shape!r}; use box, cylinder or sphere")
    size = tuple(sizes[shape])
    if T_world_obstacle is None:
        T_world_obstacle = free_drop_pose(scene, SceneGeometry(scene), shape, size, keep_clear)
    spec = ObstacleSpec(
        name=unique_name(scene, shape),
        shape=shape,
        size=size,
        T_world_obstacle=T_world_obstacle,
        color=palette.NEW_OBSTACLE,
        sections=48,
    )
    return scene.replace(obstacles=(*scene.obstacles, spec))


def add_mesh(
    scene: Scene,
    filename: str,
    data: bytes,
    scale: float = 1.0,
    T_world_obstacle: FloatArray | None = None,
) -> Scene:
    """A new obstacle from uploaded mesh bytes (STL, OBJ, PLY, GLB, OFF).

    Raises:
        SceneError: for an unknown format, an empty or oversized file, or one trimesh
            cannot read (the message says which).
    """
    stem, _, ext = filename.rpartition(".")
    ext = ext.lower()
    if not stem or ext not in MESH_FORMATS:
        raise SceneError(
            "mesh",
            f"{filename!r}: unsupported mesh format; use one of "
            f"{', '.join('.' + f for f in MESH_FORMATS)} (or a scan: a PLY point cloud, "
            ".pcd, .las, .laz, .e57, .xyz)",
        )
    if not data:
        raise SceneError("mesh", f"{filename!r} is empty")
    if len(data) > MAX_MESH_BYTES:
        raise SceneError(
            "mesh",
            f"{filename!r} is {len(data) / 1e6:.1f} MB; the limit is {MAX_MESH_BYTES / 1e6:.0f} MB",
        )
    if not (math.isfinite(scale) and scale > 0):
        raise SceneError("mesh", f"scale must be > 0, got {scale}")
    spec = ObstacleSpec(
        name=unique_name(scene, stem.rsplit("/", 1)[-1]),
        shape="mesh",
        mesh_data=bytes(data),
        mesh_format=ext,
        mesh_scale=float(scale),
        T_world_obstacle=np.eye(4) if T_world_obstacle is None else T_world_obstacle,
        color=palette.NEW_OBSTACLE,
    )
    mesh, _ = obstacle_mesh(spec, None, f"{filename!r}")  # reads it now: errors here
    if not np.all(np.isfinite(mesh.vertices)):
        raise SceneError("mesh", f"{filename!r} has non-finite vertex coordinates")
    if T_world_obstacle is None:  # in free space in front of the robot, by its extent
        r = 0.5 * float(np.linalg.norm(mesh.extents))
        T = free_drop_pose(scene, SceneGeometry(scene), "sphere", (r,))
        T[:3, 3] -= mesh.bounds.mean(axis=0)  # its box's centre there
        spec = dataclasses.replace(spec, T_world_obstacle=T)
    return scene.replace(obstacles=(*scene.obstacles, spec))


def set_work_surface(scene: Scene, name: str, on: bool) -> Scene:
    """Obstacle ``name`` made a work surface (paths may be painted on it; a scan gets a
    surface fitted to its points) or no longer one (refused while the path is on it)."""
    o = obstacle_spec(scene, name)
    if o.work_surface == on:
        return scene
    path = scene.path
    if not on and path is not None and path.surface == name:
        if path.waypoints or path.coverage is not None:
            raise SceneError(
                f"obstacle {name!r}", "the path is painted on it: clear the path first"
            )
        scene = scene.replace(path=None)
    new = dataclasses.replace(o, work_surface=on)
    return scene.replace(obstacles=tuple(new if x.name == name else x for x in scene.obstacles))


#: An uploaded scan whose box centre lies within this distance (m) of the world's origin
#: is taken to be in the site's frame and kept where it was scanned; one farther off
#: (georeferenced coordinates) is placed in front of the robot.
SITE_RADIUS_M = 50.0


def add_scan(
    scene: Scene, filename: str, file: str, scale: float, box: tuple[FloatArray, FloatArray]
) -> tuple[Scene, bool]:
    """A new obstacle from an uploaded scan kept as ``file`` (its reference, ``@scans/...``)
    whose points span ``box`` (min, max; in its own frame, m); whether it was kept where
    it was scanned (:data:`SITE_RADIUS_M`) rather than placed in front of the robot.

    Raises:
        SceneError: a scan that cannot be used (the engine's message).
    """
    lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
    centre = 0.5 * (lo + hi)
    T = np.eye(4)
    in_site = float(np.linalg.norm(centre)) <= SITE_RADIUS_M
    if not in_site:
        r = 0.5 * float(np.linalg.norm(hi - lo))
        T = free_drop_pose(scene, SceneGeometry(scene), "sphere", (r,))
        T[:3, 3] -= centre
    spec = ObstacleSpec(
        name=unique_name(scene, filename.rsplit("/", 1)[-1].rpartition(".")[0]),
        shape="cloud",
        cloud=CloudSpec(file=file, scale=float(scale)),
        T_world_obstacle=T,
        color=palette.NEW_OBSTACLE,
    )
    return scene.replace(obstacles=(*scene.obstacles, spec)), in_site


def delete_obstacle(scene: Scene, name: str) -> Scene:
    obstacle_spec(scene, name)
    if scene.path is not None and scene.path.surface == name:
        if scene.path.waypoints:
            raise SceneError(
                f"obstacle {name!r}",
                "the path is painted on it: clear the path first, then delete it",
            )
        return scene.replace(
            obstacles=tuple(o for o in scene.obstacles if o.name != name), path=None
        )
    return scene.replace(obstacles=tuple(o for o in scene.obstacles if o.name != name))


def local_mesh(scene: Scene, name: str) -> trimesh.Trimesh:
    """The obstacle's mesh in its own frame (cached by geometry)."""
    i = [o.name for o in scene.obstacles].index(name)
    mesh, _ = obstacle_mesh(scene.obstacles[i], scene.base_dir, f"obstacles[{i}]")
    return mesh
