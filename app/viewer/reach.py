"""Where the arm can paint: a cheap IK sample over the work surfaces, and the reach of
a waypoint.

A spot on a work surface can be painted when the arm can put the nozzle the stream's
length back from it along the surface normal, pointing into the surface (the planned
orientation of a path there, its roll from the path's roll reference), within its joint
limits: one analytic IK call (:func:`ff3d.kinematics.ik.ik_all_nb`, about 15 µs). The app samples
each work surface within the arm's reach every few centimetres and shades the spots that
pass (:class:`ReachView`), and checks a waypoint before it is added
(:func:`waypoint_reach`): one out of reach is refused, or marked with the reason when a
drag or a parameter puts it there. This is the plan's start-of-path test, not the plan:
the fields may still turn the stream so far that a reachable spot is not.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Hashable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import trimesh
import viser

from app.viewer import palette
from app.viewer.clouds import ray_mesh
from ff3d.data import robot_urdf
from ff3d.errors import IKError, report
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.ik import IKSolver, ik_all_nb, ik_nearest_nb
from ff3d.kinematics.ik_common import IK_OK, IK_SINGULAR
from ff3d.kinematics.robot import load_robot
from ff3d.planning.path import frame_from_direction
from ff3d.scene import Scene, SceneGeometry

log = logging.getLogger(__name__)

#: Spacing of the reach sample on a surface (m), and the most points it takes.
SPACING_M = 0.03
MAX_POINTS = 6000
#: The shading sits this far off the surface, towards the robot (m): more than its dots' radius,
#: which always face the camera and would otherwise dip into the surface.
LIFT_M = 0.008


def _solver(scene: Scene, cache: OrderedDict[Hashable, IKSolver] | None = None) -> IKSolver:
    key = (scene.robot.urdf, np.asarray(scene.robot.T_world_base).tobytes())
    if cache is not None and key in cache:
        cache.move_to_end(key)
        return cache[key]
    robot = load_robot(robot_urdf(scene.robot.urdf), T_world_base=scene.robot.T_world_base)
    solver = IKSolver(robot)
    if cache is not None:
        cache[key] = solver
        while len(cache) > 4:
            cache.popitem(last=False)
    return solver


def frames_from_directions(directions: FloatArray, roll_reference: FloatArray) -> FloatArray:
    """``(n, 3, 3)`` rotations whose z axis is each direction ``(n, 3)`` and whose x axis
    is as close as possible to ``roll_reference`` (:func:`ff3d.planning.path.frame_from_direction`,
    for many directions at once)."""
    z = np.asarray(directions, dtype=np.float64)
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    x = np.zeros_like(z)
    todo = np.ones(len(z), dtype=bool)
    for ref in (np.asarray(roll_reference, dtype=np.float64), np.array([0.0, 1.0, 0.0])):
        cand = ref - (z @ ref)[:, None] * z
        n = np.linalg.norm(cand, axis=1)
        use = todo & (n > 0.1)
        x[use] = cand[use] / n[use, None]
        todo &= ~use
    if todo.any():  # parallel to both references: the single-direction rule decides
        x[todo] = [frame_from_direction(d, roll_reference)[:, 0] for d in z[todo]]
    return np.stack([x, np.cross(z, x), z], axis=2)


def flange_poses(scene: Scene, spots: FloatArray, directions: FloatArray) -> FloatArray:
    """``(n, 4, 4)`` flange poses that aim the stream along ``directions`` (into the
    surface) at ``spots`` (n, 3): the nozzle the stream's length back, its x axis the
    path's roll reference."""
    roll = (1.0, 0.0, 0.0) if scene.path is None else scene.path.roll_reference
    R = frames_from_directions(directions, np.asarray(roll))
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.asarray(spots) - scene.stream.length_m * R[:, :, 2]
    T[:, 3, 3] = 1.0
    return T @ tf.invert(np.asarray(scene.robot.T_flange_nozzle))


def reachable(
    solver: IKSolver, T_world_flange: FloatArray, seed: FloatArray | None = None
) -> np.ndarray:
    """``(n,)`` whether each flange pose ``(n, 4, 4)`` has an IK solution in limits: any
    of the closed form's for an OPW arm; the numeric IK's, warm-started from ``seed``
    (then from the last solution found), for another arm."""
    args = solver.kernel_args()
    info = np.zeros(3)
    out = np.zeros(len(T_world_flange), dtype=bool)
    Ts = np.ascontiguousarray(T_world_flange)
    if solver.params is not None:
        sols = np.empty((8, 6))
        valid = np.empty(8, dtype=np.bool_)
        near = np.zeros(6)
        for i, T in enumerate(Ts):
            status = ik_all_nb(args, T, near, False, sols, valid, info)
            out[i] = status == IK_OK or (status == IK_SINGULAR and bool(valid.any()))
        return out
    q_prev = np.zeros(6) if seed is None else np.array(seed, dtype=np.float64)
    q = np.empty(6)
    for i, T in enumerate(Ts):
        out[i] = ik_nearest_nb(args, T, q_prev, True, q, info) == IK_OK
        if out[i]:
            q_prev = q.copy()
    return out


def reach_radius(solver: IKSolver, scene: Scene) -> float:
    """How far from joint 1 a spot can be at most (m): the arm's reach, the gun, the
    stream and a margin."""
    tool = float(np.linalg.norm(np.asarray(scene.robot.T_flange_nozzle)[:3, 3]))
    return float(solver.reach_bound_m) + tool + scene.stream.length_m + 0.1


@dataclass(frozen=True)
class ReachSample:
    """Spots on the work surfaces (``points`` (n, 3), outward ``normals`` (n, 3)) and
    whether the arm reaches each (``ok`` (n,))."""

    points: FloatArray
    normals: FloatArray
    ok: np.ndarray

    @property
    def fraction(self) -> float:
        return float(self.ok.mean()) if len(self.ok) else 0.0


def _surface_spots(scene: Scene, name: str, centre: FloatArray, radius: float) -> tuple:
    """Spots every :data:`SPACING_M` on work surface ``name`` within ``radius`` of
    ``centre``, with their outward normals (world); a scan's on its fitted surface."""
    i = [o.name for o in scene.obstacles].index(name)
    spec = scene.obstacles[i]
    mesh = ray_mesh(scene, i)
    T = np.asarray(spec.T_world_obstacle)
    area = float(mesh.area)
    n = int(min(20 * MAX_POINTS, max(200, 4 * area / SPACING_M**2)))
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=0)
    pts = tf.transform_points(T, np.asarray(pts))
    nrm = np.asarray(mesh.face_normals)[face] @ T[:3, :3].T
    near = np.linalg.norm(pts - centre, axis=1) <= radius
    pts, nrm = pts[near], nrm[near]
    cell = np.floor((pts - centre) / SPACING_M).astype(np.int64) + (1 << 20)
    key = (cell[:, 0] << 42) | (cell[:, 1] << 21) | cell[:, 2]  # one cell per spot
    _, keep = np.unique(key, return_index=True)
    keep = np.sort(keep)[:MAX_POINTS]
    return pts[keep], nrm[keep]


def reach_sample(scene: Scene, solver: IKSolver | None = None) -> ReachSample:
    """The reach over every work surface of ``scene`` (near the arm)."""
    solver = solver or _solver(scene)
    T_base = np.asarray(scene.robot.T_world_base)
    centre = T_base[:3, :3] @ np.asarray(solver.joint1_point) + T_base[:3, 3]
    radius = reach_radius(solver, scene)
    parts = [
        _surface_spots(scene, o.name, centre, radius) for o in scene.obstacles if o.work_surface
    ]
    if not parts:
        return ReachSample(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool))
    P = np.vstack([p for p, _ in parts])
    N = np.vstack([n for _, n in parts])
    home = np.asarray(scene.robot.home, dtype=np.float64)
    ok = reachable(solver, flange_poses(scene, P, -N), home) if len(P) else np.zeros(0, dtype=bool)
    return ReachSample(P, N, ok)


def reach_key(scene: Scene) -> Hashable:
    """What the reach sample depends on: the arm, where it stands, the gun, the stream's
    length, the path's roll reference and the work surfaces (shape and pose)."""
    roll = None if scene.path is None else tuple(scene.path.roll_reference)
    surfaces = tuple(
        (o.name, o.geometry_key(), np.asarray(o.T_world_obstacle).tobytes())
        for o in scene.obstacles
        if o.work_surface
    )
    return (
        scene.robot.urdf,
        np.asarray(scene.robot.T_world_base).tobytes(),
        np.asarray(scene.robot.T_flange_nozzle).tobytes(),
        scene.stream.length_m,
        roll,
        surfaces,
    )


def waypoint_reach(
    scene: Scene,
    geometry: SceneGeometry,
    point: FloatArray,
    direction: FloatArray | tuple[float, ...] | None = None,
    solver: IKSolver | None = None,
) -> str | None:
    """Why the arm cannot paint a waypoint at ``point`` on the path's surface (the
    stream along ``direction``, default into the surface along its normal), or None
    when it can."""
    if scene.path is None:
        return None
    solver = solver or _solver(scene)
    p = np.asarray(point, dtype=np.float64)
    d = -geometry.normal_at(scene.path.surface, p) if direction is None else np.asarray(direction)
    T = flange_poses(scene, p[None], (d / np.linalg.norm(d))[None])[0]
    try:
        solver.solve_all(T)
    except IKError as e:
        return str(e)
    return None


class ReachCheck:
    """The reach of a scene's waypoints (thread-safe, the IK solver cached per base)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._solvers: OrderedDict[Hashable, IKSolver] = OrderedDict()
        self._memo: tuple[Hashable, dict[int, str]] | None = None

    def solver(self, scene: Scene) -> IKSolver:
        with self._lock:
            return _solver(scene, self._solvers)

    def point(self, scene: Scene, geometry: SceneGeometry, point: FloatArray) -> str | None:
        """Why a new waypoint at ``point`` is out of reach, or None."""
        return waypoint_reach(scene, geometry, point, solver=self.solver(scene))

    def unreachable(self, scene: Scene, geometry: SceneGeometry) -> dict[int, str]:
        """The scene's waypoints out of reach: index -> why (memoised per scene)."""
        if scene.path is None or not scene.path.waypoints:
            return {}
        key = (reach_key(scene), tuple((w.point, w.direction) for w in scene.path.waypoints))
        with self._lock:
            if self._memo is not None and self._memo[0] == key:
                return dict(self._memo[1])
        solver = self.solver(scene)
        out: dict[int, str] = {}
        for i, w in enumerate(scene.path.waypoints):
            try:
                q, _ = geometry.closest_on(scene.path.surface, np.asarray(w.point))
                why = waypoint_reach(scene, geometry, q, w.direction, solver)
            except Exception as e:  # a waypoint the planner will name; not for here
                log.debug("reach of waypoint %d: %s", i, e)
                continue
            if why is not None:
                out[i] = why
        with self._lock:
            self._memo = (key, out)
        return dict(out)


class ReachView:
    """The shading of the reachable spots of the work surfaces, under ``/reach``: made
    on a worker thread whenever what it depends on changes (the newest scene wins)."""

    def __init__(self, server: viser.ViserServer, check: ReachCheck):
        self.server = server
        self.check = check
        self.layer = server.scene.add_frame("/reach", show_axes=False)
        self.cloud: viser.PointCloudHandle | None = None
        self.sample: ReachSample | None = None
        self._key: Hashable = None
        self._drawn_key: Hashable = None
        self._wanted: Scene | None = None
        self._lock = threading.Lock()
        self._done = threading.Condition(self._lock)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ff3d-reach")
        self._closed = False

    def update(self, scene: Scene) -> None:
        """Shade ``scene``'s reach (soon, on the worker) if it differs from what is drawn."""
        key = reach_key(scene)
        with self._lock:
            if self._closed or key == self._key:
                return
            self._key = key
            self._wanted = scene
        self._pool.submit(self._run)

    def _run(self) -> None:
        with self._lock:
            scene, self._wanted = self._wanted, None
        if scene is None:
            return
        try:
            sample = reach_sample(scene, self.check.solver(scene))
        except Exception as e:  # no shading (a bug is logged); editing goes on
            report(e, log)
            return
        with self._lock:
            if self._closed or reach_key(scene) != self._key:
                return  # a newer scene was asked for meanwhile
            self.sample = sample
            self._drawn_key = self._key
            self._draw(sample)
            self._done.notify_all()

    def _draw(self, sample: ReachSample) -> None:
        if self.cloud is not None:
            self.cloud.remove()
            self.cloud = None
        pts = sample.points[sample.ok] + LIFT_M * sample.normals[sample.ok]
        if len(pts):
            self.cloud = self.server.scene.add_point_cloud(
                "/reach/ok", pts.astype(np.float32), palette.REACH_OK,
                point_size=0.35 * SPACING_M, point_shape="circle", precision="float32",
            )  # fmt: skip

    def wait(self, timeout: float = 10.0) -> ReachSample | None:
        """Block until the newest scene asked for is shaded (tests)."""
        with self._done:
            self._done.wait_for(lambda: self._drawn_key == self._key, timeout)
            return self.sample

    def close(self) -> None:
        with self._lock:
            self._closed = True
        self._pool.shutdown(wait=False, cancel_futures=True)
