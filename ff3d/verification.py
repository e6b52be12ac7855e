"""Exact verification of a plan, independent of the force fields and of the IK.

What the fields steer by (the smallest Cx, a level-set ratio) is not a distance and is
computed by the planner's own geometry code. This module checks the result with other
tools: FCL computes the exact minimum distance, step by step, between every obstacle and

- the robot's collision geometry (the URDF primitives and meshes, one body per link,
  posed by forward kinematics of the planned joints),
- the spray gun (body ``"tool"``): a capsule of radius :data:`TOOL_RADIUS_M` from the
  flange to the nozzle, when the scene's tool offset is longer than :data:`TOOL_MIN_LENGTH_M`,
- the stream (body ``"stream"``): a capsule of radius :data:`STREAM_RADIUS_M` around the
  segment from the nozzle towards the spot, stopping ``stream_stop_m`` short of the spot
  (default: the scene's ``stream.spot_margin``), because the stream ends on the surface
  it paints.

Obstacles are their meshes (FCL BVH models, the same meshes the fields use). A BVH is a
surface, so a body buried inside an obstacle without touching its surface is found by a
generalised winding-number test; penetration depths come from FCL's signed distance
(EPA) where the obstacle is convex, held within a bound that EPA's occasional nonsense
at touching contacts cannot pass. Joint positions are checked against the URDF limits
and joint speeds ``|Δq| / Δt`` against the URDF velocity limits.

Accuracy: FCL's distances between primitives and triangles come from GJK (libccd), whose
termination tolerance python-fcl does not expose; it errs long, by 1e-9 m or less
typically and up to about 1e-4 m for a capsule nearly parallel to a face. Sphere-triangle
distances are exact, so capsules (gun, stream) are also measured by their end spheres,
which removes the error wherever the nearest point is an end.

Speed: per step a branch and bound over (shape, obstacle) pairs. The distance between
the posed shape's bounds (world AABB, and bounding sphere against the obstacle's own
box) and the obstacle is a lower bound of the exact distance; pairs are computed in
increasing lower-bound order until the bound exceeds the best distance found (robot and
stream separately, so both minima are exact), but every pair whose bounds overlap is
computed, so that every collision is found.

:func:`verify` is its steps, in order: the input checks (:func:`_checked_inputs`), the
robot's bodies (:func:`_body_shapes`: links and tool capsule), the stream's capsules
(:func:`_stream_capsules`), the world pose of every shape per step
(:func:`_world_poses`), the obstacles (:func:`_obstacles`), the bounds (:func:`_bounds`:
lower bounds of the distance, upper bounds of the depth), the branch and bound
(:func:`_branch_and_bound`), the buried bodies (:func:`_buried_bodies`, winding
numbers), the per-step minima (:func:`_per_step_minima`) and the collision intervals
(:func:`_collision_intervals`). What the steps share is small dataclasses: the shapes
and their poses (:class:`_Posed`), the obstacles, the bounds and the distances found.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import fcl
import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d.trajectory import PreparedPlan, Trajectory, Verification
from ff3d.transforms import FloatArray

MM = 1e-3

# -- tolerances (one place) --------------------------------------------------------------
#: Radius of the spray gun's capsule from the flange to the nozzle (m).
TOOL_RADIUS_M = 15 * MM
#: A tool offset shorter than this is folded into the flange: no ``"tool"`` body (m).
TOOL_MIN_LENGTH_M = 1 * MM
#: Radius of the stream's capsule (m): its clearance is the segment's distance minus this.
STREAM_RADIUS_M = 1 * MM
#: A stream body shorter than this is none (m): ``stream_stop_m`` at the stream's length.
STREAM_MIN_LENGTH_M = 1e-6
#: Below this FCL distance (m) a pair is also asked to :func:`fcl.collide`, so that a
#: touching contact GJK reports as a tiny positive distance still counts as a collision.
CONTACT_TOL_M = 1e-6
#: A joint beyond its limit by more than this is a violation (rad).
JOINT_LIMIT_TOL_RAD = 1e-9
#: A joint speed above ``limit * (1 + this)`` is a violation (relative).
JOINT_SPEED_REL_TOL = 1e-9
#: A point whose generalised winding number about an obstacle's mesh exceeds this is
#: inside it (1 inside a closed mesh, 0 outside; meshes with holes give fractions).
WINDING_INSIDE = 0.5
#: Points times triangles per winding-number block (bounds the temporary memory).
_WINDING_BLOCK = 1 << 20

#: The body classes whose minimum distances are kept exactly, per step: the robot's links,
#: the tool (gun), the stream against every obstacle but the surface it paints at that
#: step, and the stream against that surface (its end stops ``stream_stop_m`` short of
#: the spot, so this one is the intended near-contact, not a clearance of the arm).
ROBOT, TOOL, STREAM, STREAM_SURFACE = 0, 1, 2, 3
CLASS_NAMES = ("robot", "tool", "stream", "stream_surface")


# ---------------------------------------------------------------------------------------
# geometry


@dataclass(eq=False)
class _Shape:
    """One collision shape: what FCL needs and what its bounds need.

    ``kind`` is box (``half`` = half extents), sphere (``radius``), cylinder and capsule
    (``radius``, ``half`` = (0, 0, half length) along local z) or mesh (``center``,
    ``half``: its local AABB). ``ref`` is a point of the body in the shape frame (for
    the inside test), ``bound_r`` the radius of a sphere about ``center`` holding it.
    """

    body: int
    group: int
    kind: str
    geometry: Any
    obj: Any
    half: FloatArray
    radius: float = 0.0
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    ref: FloatArray = field(default_factory=lambda: np.zeros(3))
    bound_r: float = 0.0


@dataclass(eq=False)
class _ObstacleGeometry:
    bvh: Any
    convex: Any  # fcl.Convex of the mesh if it is convex, else None
    triangles: FloatArray  # (F, 3, 3) local frame, for the winding number
    lo: FloatArray  # (3,) local AABB
    hi: FloatArray


_OBSTACLE_CACHE: dict[int, tuple[weakref.ref, _ObstacleGeometry]] = {}


def _bvh(vertices: FloatArray, faces: NDArray[np.int64]) -> Any:
    m = fcl.BVHModel()
    m.beginModel(len(vertices), len(faces))
    m.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    m.endModel()
    return m


def _obstacle_geometry(mesh: trimesh.Trimesh) -> _ObstacleGeometry:
    """FCL models of an obstacle mesh (local frame), cached per mesh object (the scene
    geometry caches the meshes themselves, so moving an obstacle rebuilds nothing)."""
    key = id(mesh)
    hit = _OBSTACLE_CACHE.get(key)
    if hit is not None and hit[0]() is mesh:
        return hit[1]
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    convex = None
    if mesh.is_convex:
        # fcl.Convex's face list: count, then vertex indices, per face
        flat = np.hstack([np.full((len(f), 1), 3, dtype=np.int64), f]).ravel()
        convex = fcl.Convex(v, len(f), flat)
    geo = _ObstacleGeometry(
        bvh=_bvh(v, f), convex=convex, triangles=v[f], lo=v.min(axis=0), hi=v.max(axis=0)
    )

    def forget(_ref: weakref.ref) -> None:
        _OBSTACLE_CACHE.pop(key, None)

    _OBSTACLE_CACHE[key] = (weakref.ref(mesh, forget), geo)
    return geo


@lru_cache(maxsize=64)
def _robot_mesh(path: Path, scale: tuple[float, ...]) -> tuple[FloatArray, NDArray[np.int64]]:
    m = trimesh.load(str(path), force="mesh")
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise ValueError(f"{path}: robot collision mesh holds no triangles")
    return np.asarray(m.vertices, dtype=np.float64) * np.asarray(scale), np.asarray(
        m.faces, dtype=np.int64
    )


def _frames_along(u: FloatArray) -> FloatArray:
    """(N, 3, 3) rotations whose z axes are the unit vectors ``u`` (N, 3)."""
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    a = np.zeros_like(u)
    a[np.abs(u[:, 0]) < 0.9, 0] = 1.0
    a[np.abs(u[:, 0]) >= 0.9, 1] = 1.0
    x = np.cross(a, u)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(u, x), u], axis=2)


def _robot_shape(body: int, kind: str, size: tuple[float, ...], mesh_path: Path | None) -> _Shape:
    if kind == "box":
        half = 0.5 * np.asarray(size, dtype=np.float64)
        g = fcl.Box(*map(float, size))
        return _Shape(body, ROBOT, "box", g, None, half, bound_r=float(np.linalg.norm(half)))
    if kind == "sphere":
        r = float(size[0])
        return _Shape(body, ROBOT, "sphere", fcl.Sphere(r), None, np.full(3, r), r, bound_r=r)
    if kind == "cylinder":
        r, length = float(size[0]), float(size[1])
        return _Shape(
            body,
            ROBOT,
            "cylinder",
            fcl.Cylinder(r, length),
            None,
            np.array([0.0, 0.0, 0.5 * length]),
            r,
            bound_r=math.hypot(r, 0.5 * length),
        )
    if kind == "mesh":
        if mesh_path is None:
            raise ValueError("mesh collision shape without a mesh file")
        v, f = _robot_mesh(mesh_path, tuple(size))
        lo, hi = v.min(axis=0), v.max(axis=0)
        c = 0.5 * (lo + hi)
        return _Shape(
            body,
            ROBOT,
            "mesh",
            _bvh(v, f),
            None,
            0.5 * (hi - lo),
            center=c,
            ref=v[0].copy(),
            bound_r=float(np.linalg.norm(v - c, axis=1).max()),
        )
    raise ValueError(f"unknown collision shape kind {kind!r}")


def _capsule(body: int, group: int, radius: float, length: float) -> _Shape:
    return _Shape(
        body,
        group,
        "capsule",
        fcl.Capsule(radius, length),
        None,
        np.array([0.0, 0.0, 0.5 * length]),
        radius,
        bound_r=0.5 * length + radius,
    )


def _world_bounds(
    s: _Shape, Ts: FloatArray, half_len: FloatArray | None = None
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """World AABB ``lo, hi`` (T, 3), bounding-sphere centre (T, 3) and radius (T,) of
    one shape at poses ``Ts`` (T, 4, 4); ``half_len`` (T,) overrides a capsule's."""
    R, t = Ts[:, :3, :3], Ts[:, :3, 3]
    c = np.einsum("tij,j->ti", R, s.center) + t
    n = len(Ts)
    if s.kind in ("box", "mesh"):
        ext = np.abs(R) @ s.half
        rb = np.full(n, s.bound_r)
    elif s.kind == "sphere":
        ext = np.full((n, 3), s.radius)
        rb = np.full(n, s.bound_r)
    else:
        h = np.full(n, s.half[2]) if half_len is None else half_len
        a = R[:, :, 2]
        if s.kind == "cylinder":
            ext = h[:, None] * np.abs(a) + s.radius * np.sqrt(np.clip(1.0 - a * a, 0.0, None))
            rb = np.hypot(h, s.radius)
        else:  # capsule
            ext = h[:, None] * np.abs(a) + s.radius
            rb = h + s.radius
    return c - ext, c + ext, c, rb


def _winding_numbers(points: FloatArray, triangles: FloatArray) -> FloatArray:
    """Generalised winding numbers (N,) of points (N, 3) about triangles (F, 3, 3), one
    frame: the solid angles of the triangles (Van Oosterom & Strackee) over 4 pi."""
    out = np.empty(len(points))
    block = max(1, _WINDING_BLOCK // max(1, len(triangles)))
    for i in range(0, len(points), block):
        p = points[i : i + block, None, :]
        a, b, c = (triangles[None, :, j, :] - p for j in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("...i,...i->...", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("...i,...i->...", a, b) * lc
            + np.einsum("...i,...i->...", b, c) * la
            + np.einsum("...i,...i->...", c, a) * lb
        )
        out[i : i + block] = np.arctan2(det, den).sum(axis=1) / (2 * math.pi)
    return out


def _transform(T: FloatArray) -> Any:
    return fcl.Transform(T[:3, :3], T[:3, 3])


def _intervals(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs of True in a (T,) mask, as inclusive (first, last) step pairs."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b) - 1) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


# ---------------------------------------------------------------------------------------
# the check, step by step: what the steps share


@dataclass(eq=False)
class _Inputs:
    """The plan's arrays, checked: ``q`` (T, n) rad, ``nozzle`` and ``spot`` (T, 3) m,
    ``times`` (T,) s, ``stop`` m (the stream body stops this far short of the spot) and
    ``painted`` (T,) the obstacle whose surface the spot is on at each step (-1: none)."""

    q: FloatArray
    nozzle: FloatArray
    spot: FloatArray
    times: FloatArray
    stop: float
    painted: NDArray[np.int64]

    @property
    def n_steps(self) -> int:
        return len(self.q)


@dataclass(eq=False)
class _RobotShapes:
    """The robot's bodies (the links with collision geometry, then the tool) and their
    shapes; shape i is fixed to link ``link[i]`` at ``T_link_shape[i]``."""

    body_names: list[str]
    shapes: list[_Shape]
    link: list[int]
    T_link_shape: list[FloatArray]


@dataclass(eq=False)
class _Stream:
    """The stream body per step: a capsule along ``length`` (T,) m of the segment from the
    nozzle towards the spot (none where ``present`` is False), posed at ``poses``
    (T, 4, 4); ``objects[k]`` is the FCL capsule of step k's length (None without one)
    and ``shape`` the template its bounds are computed from (radius, body, group)."""

    length: FloatArray
    half_length: FloatArray
    present: NDArray[np.bool_]
    poses: FloatArray
    objects: list[Any]
    shape: _Shape


@dataclass(eq=False)
class _Posed:
    """Every shape (robot shapes first, the stream's last) and its world pose per step:
    what the bounds, the branch and bound and the buried-body test share.

    ``poses`` (T, S, 4, 4); ``refs`` (T, S, 3) a point of each body in the world (for the
    inside test); ``capsule_ends[j]`` (T, 2, 3) the end points of capsule shape j, measured
    by the sphere ``end_spheres[j]``.
    """

    shapes: list[_Shape]
    n_robot: int
    stream: _Stream
    poses: FloatArray
    refs: FloatArray
    capsule_ends: dict[int, FloatArray]
    end_spheres: dict[int, Any]
    _posed_at: list[int]

    def fcl_object(self, k: int, j: int) -> Any:
        """Shape j's FCL object, posed for step k (its transform set once per step)."""
        obj = self.stream.objects[k] if j == len(self.shapes) - 1 else self.shapes[j].obj
        if self._posed_at[j] != k:
            obj.setTransform(_transform(self.poses[k, j]))
            self._posed_at[j] = k
        return obj


@dataclass(eq=False)
class _Obstacles:
    """The scene's obstacles: FCL objects at their poses ``T`` (O, 4, 4) (the BVH, and the
    convex hull where the mesh is convex), their world AABBs ``lo``/``hi`` and local ones
    ``loc_lo``/``loc_hi`` (O, 3)."""

    names: tuple[str, ...]
    geometry: list[_ObstacleGeometry]
    T: FloatArray
    objects: list[Any]
    convex_objects: list[Any]
    lo: FloatArray
    hi: FloatArray
    loc_lo: FloatArray
    loc_hi: FloatArray


@dataclass(eq=False)
class _Bounds:
    """Per (step, shape, obstacle) (T, S, O): ``distance`` lower bounds of the distance
    (inf: no body), ``depth`` upper bounds of the penetration depth."""

    distance: FloatArray
    depth: FloatArray


@dataclass(eq=False)
class _Distances:
    """What the search found, per (step, shape, obstacle) (T, S, O): ``dist`` the exact
    distance (<= 0 colliding, inf not computed), ``colliding``, the FCL ``queries`` made,
    and the ``candidates`` (k, j, o) whose bounds overlap but whose distance is positive
    (maybe buried)."""

    dist: FloatArray
    colliding: NDArray[np.bool_]
    queries: int
    candidates: list[tuple[int, int, int]]


@dataclass(eq=False)
class _Minima:
    """Per step: ``by_class`` (C, T) the smallest distance of each body class
    (:data:`CLASS_NAMES`; inf where it has nothing to measure), ``clearance`` (T,) the
    smallest of the robot, tool and stream classes and of a stream-surface collision,
    and the body and obstacle at it (-1 where nothing was measured)."""

    by_class: FloatArray
    clearance: FloatArray
    nearest_body: NDArray[np.int64]
    nearest_obstacle: NDArray[np.int64]


#: FCL requests, never modified (python-fcl copies them into each query).
_DISTANCE = fcl.DistanceRequest()
_SIGNED_DISTANCE = fcl.DistanceRequest(enable_signed_distance=True)
_COLLIDE = fcl.CollisionRequest()


# ---------------------------------------------------------------------------------------
# the check


def verify(
    traj: Trajectory,
    prep: PreparedPlan,
    *,
    stream_stop_m: float | None = None,
    exhaustive: bool = False,
) -> Verification:
    """Exact clearance, joint limits and joint speeds of a planned trajectory.

    Args:
        traj: the plan: ``joints`` (T, n_joints) rad, ``nozzle`` and ``spot`` (T, 3) m
            world, ``time`` (T,) s.
        prep: the prepared scene it was planned in (robot with its base pose, obstacle
            meshes and poses).
        stream_stop_m: the stream body stops this far short of the spot, m (default:
            the scene's ``stream.spot_margin_m``). At or beyond the stream's length there
            is no stream body.
        exhaustive: compute every (shape, obstacle) pair at every step (no branch and
            bound; for tests and benchmarks).

    Returns:
        The :class:`~ff3d.trajectory.Verification`.
    """
    t0 = time.perf_counter()
    robot = prep.robot
    inp = _checked_inputs(traj, prep, stream_stop_m)
    rs = _body_shapes(prep)
    body_names = [*rs.body_names, "stream"]
    stream = _stream_capsules(inp, body=len(body_names) - 1)
    posed = _world_poses(prep, inp, rs, stream)
    obs = _obstacles(prep)
    bounds = _bounds(posed, obs)
    found = _branch_and_bound(posed, obs, bounds, inp.painted, exhaustive=exhaustive)
    _buried_bodies(posed, obs, bounds, found)
    minima = _per_step_minima(posed, found.dist, inp.painted)
    collisions = _collision_intervals(posed, obs, found, body_names, inp.times)
    return Verification(
        body_names=tuple(body_names),
        obstacle_names=obs.names,
        time=inp.times,
        clearance=minima.clearance,
        robot_clearance=minima.by_class[ROBOT],
        tool_clearance=minima.by_class[TOOL],
        stream_clearance=minima.by_class[STREAM],
        stream_surface_clearance=minima.by_class[STREAM_SURFACE],
        painted_obstacle=inp.painted,
        nearest_body=minima.nearest_body,
        nearest_obstacle=minima.nearest_obstacle,
        collisions=collisions,
        joint_limit_violations=joint_limit_violations(
            inp.q, robot.lower, robot.upper, robot.joint_names
        ),
        joint_speed_violations=joint_speed_violations(
            inp.q, inp.times, robot.velocity_limits, robot.joint_names
        ),
        compute_time_s=time.perf_counter() - t0,
        stream_stop_m=inp.stop,
        exact_queries=found.queries,
        n_pairs=len(posed.shapes) * len(obs.names),
    )


def _checked_inputs(traj: Trajectory, prep: PreparedPlan, stream_stop_m: float | None) -> _Inputs:
    """The plan's arrays as float64, their shapes, finiteness and increasing time checked,
    and the stream's stop (ValueError naming the field)."""
    robot = prep.robot
    q = np.asarray(traj.joints, dtype=np.float64)
    T = len(q)
    if q.ndim != 2 or q.shape[1] != robot.n_joints:
        raise ValueError(f"traj.joints: expected shape (T, {robot.n_joints}), got {q.shape}")
    nozzle = np.asarray(traj.nozzle, dtype=np.float64)
    spot = np.asarray(traj.spot, dtype=np.float64)
    times = np.asarray(traj.time, dtype=np.float64)
    for name, a, shape in (
        ("nozzle", nozzle, (T, 3)),
        ("spot", spot, (T, 3)),
        ("time", times, (T,)),
    ):
        if a.shape != shape:
            raise ValueError(f"traj.{name}: expected shape {shape}, got {a.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(nozzle)) and np.all(np.isfinite(spot))):
        raise ValueError("traj: joints, nozzle and spot must be finite")
    if T > 1 and not np.all(np.diff(times) > 0):
        k = int(np.flatnonzero(np.diff(times) <= 0)[0]) + 1
        raise ValueError(
            f"traj.time: must increase; step {k} at {times[k]} s after {times[k - 1]} s"
        )
    stop = prep.scene.stream.spot_margin_m if stream_stop_m is None else float(stream_stop_m)
    if not (math.isfinite(stop) and stop >= 0):
        raise ValueError(f"stream_stop_m: expected a finite distance >= 0 m, got {stream_stop_m}")
    return _Inputs(q, nozzle, spot, times, stop, _painted(prep, T))


def _painted(prep: PreparedPlan, n_steps: int) -> NDArray[np.int64]:
    """(T,) the obstacle whose surface the spot is on at each step: the path's work
    surface (every step of a plan is on it), -1 without a path or that obstacle."""
    names = [o.name for o in prep.scene.obstacles]
    path = prep.scene.path
    o = names.index(path.surface) if path is not None and path.surface in names else -1
    return np.full(n_steps, o, dtype=np.int64)


def _body_shapes(prep: PreparedPlan) -> _RobotShapes:
    """The links' collision shapes (one body per link, chain order) and the tool capsule
    from the flange to the nozzle (when the tool offset is long enough to be one)."""
    robot = prep.robot
    out = _RobotShapes([], [], [], [])
    for cs in robot.collision:
        name = robot.link_names[cs.link]
        if name not in out.body_names:
            out.body_names.append(name)
        body = out.body_names.index(name)
        out.shapes.append(_robot_shape(body, cs.kind, cs.size, cs.mesh_path))
        out.link.append(cs.link)
        out.T_link_shape.append(np.asarray(cs.T_link_shape, dtype=np.float64))
    t_tool = np.asarray(prep.scene.robot.T_flange_nozzle, dtype=np.float64)[:3, 3]
    tool_len = float(np.linalg.norm(t_tool))
    if tool_len > TOOL_MIN_LENGTH_M:
        out.body_names.append("tool")
        out.shapes.append(_capsule(len(out.body_names) - 1, TOOL, TOOL_RADIUS_M, tool_len))
        out.link.append(robot.n_links - 1)  # the flange (tip link)
        T_tool = np.eye(4)
        T_tool[:3, :3] = _frames_along(t_tool / tool_len)[0]
        T_tool[:3, 3] = 0.5 * t_tool
        out.T_link_shape.append(T_tool)
    return out


def _stream_capsules(inp: _Inputs, *, body: int) -> _Stream:
    """The stream body per step: a capsule about the segment nozzle -> (spot - stop along
    the stream), one FCL capsule per distinct length (a plan's stream has one length;
    lengths rounded to 1 nm)."""
    T, nozzle = inp.n_steps, inp.nozzle
    axis = inp.spot - nozzle
    reach = np.linalg.norm(axis, axis=1) if T else np.zeros(0)
    length = reach - inp.stop
    present = length > STREAM_MIN_LENGTH_M
    half = 0.5 * np.clip(length, 0.0, None)
    u = np.zeros((T, 3))
    nz = reach > 0
    u[nz] = axis[nz] / reach[nz, None]
    poses = np.tile(np.eye(4), (T, 1, 1))
    poses[present, :3, :3] = _frames_along(u[present])
    poses[:, :3, 3] = nozzle + half[:, None] * u
    by_length: dict[float, Any] = {}
    objects: list[Any] = [None] * T
    for k in np.flatnonzero(present):
        key = round(float(length[k]), 9)
        if key not in by_length:
            cap = _capsule(body, STREAM, STREAM_RADIUS_M, key)
            by_length[key] = fcl.CollisionObject(cap.geometry, fcl.Transform())
        objects[k] = by_length[key]
    template = _capsule(body, STREAM, STREAM_RADIUS_M, 1.0)  # for the bounds
    return _Stream(length, half, present, poses, objects, template)


def _world_poses(prep: PreparedPlan, inp: _Inputs, rs: _RobotShapes, stream: _Stream) -> _Posed:
    """Every shape's world pose per step (forward kinematics of the joints for the robot's,
    the stream's own), a reference point of each, and the capsules' end points.

    FCL's sphere-triangle distance is exact, its GJK for capsules overestimates
    near-parallel contacts (up to ~1e-4 m); an end sphere fixes that wherever the nearest
    point is an end (a stream or gun nearly parallel to a face).
    """
    T = inp.n_steps
    shapes = [*rs.shapes, stream.shape]
    n_robot, S = len(rs.shapes), len(shapes)
    for s in rs.shapes:
        s.obj = fcl.CollisionObject(s.geometry, fcl.Transform())
    poses = np.empty((T, S, 4, 4))
    refs = np.empty((T, S, 3))
    capsule_ends: dict[int, FloatArray] = {}
    end_spheres: dict[int, Any] = {}
    if T:
        Ts_link = prep.robot.fk(inp.q)
        if n_robot:
            poses[:, :n_robot] = Ts_link[:, rs.link] @ np.asarray(rs.T_link_shape)[None]
        poses[:, -1] = stream.poses
        for j, s in enumerate(shapes):
            R, t = poses[:, j, :3, :3], poses[:, j, :3, 3]
            refs[:, j] = np.einsum("tij,j->ti", R, s.ref) + t
            if s.kind == "capsule":
                h = stream.half_length if j == S - 1 else np.full(T, s.half[2])
                a = poses[:, j, :3, 2] * h[:, None]
                capsule_ends[j] = np.stack([t - a, t + a], 1)
                end_spheres[j] = fcl.CollisionObject(fcl.Sphere(s.radius), fcl.Transform())
    return _Posed(shapes, n_robot, stream, poses, refs, capsule_ends, end_spheres, [-1] * S)


def _obstacles(prep: PreparedPlan) -> _Obstacles:
    """The obstacles' FCL objects at their poses and their world and local AABBs."""
    scene = prep.scene
    names = tuple(o.name for o in scene.obstacles)
    O = len(names)
    geos = [_obstacle_geometry(m) for m in prep.geometry.meshes]
    Ts = np.array([o.T_world_obstacle for o in scene.obstacles], dtype=np.float64).reshape(O, 4, 4)
    objs = [fcl.CollisionObject(g.bvh, _transform(Ts[i])) for i, g in enumerate(geos)]
    convex = [
        None if g.convex is None else fcl.CollisionObject(g.convex, _transform(Ts[i]))
        for i, g in enumerate(geos)
    ]
    lo = np.empty((O, 3))
    hi = np.empty((O, 3))
    for i, g in enumerate(geos):
        corners = np.array(
            [
                [x, y, z]
                for x in (g.lo[0], g.hi[0])
                for y in (g.lo[1], g.hi[1])
                for z in (g.lo[2], g.hi[2])
            ]
        )
        w = corners @ Ts[i, :3, :3].T + Ts[i, :3, 3]
        lo[i], hi[i] = w.min(axis=0), w.max(axis=0)
    loc_lo = np.array([g.lo for g in geos]).reshape(O, 3)
    loc_hi = np.array([g.hi for g in geos]).reshape(O, 3)
    return _Obstacles(names, geos, Ts, objs, convex, lo, hi, loc_lo, loc_hi)


def _bounds(posed: _Posed, obs: _Obstacles) -> _Bounds:
    """Lower bounds of the distance and upper bounds of the penetration depth of every
    (step, shape, obstacle), from the posed shape's world AABB and bounding sphere against
    the obstacle's world AABB and its own (tighter when it is rotated) box.

    Translating a convex body by min(b2 - a1, b1 - a2) along a direction, where its
    projection is within [a1, b1] and the convex obstacle's within [a2, b2], separates
    them: over the world and the obstacle's axes, a bound on the penetration depth that
    catches EPA's occasional nonsense at degenerate (touching) contacts.
    """
    T, S, O = len(posed.poses), len(posed.shapes), len(obs.names)
    lb = np.zeros((T, S, O))
    depth_ub = np.zeros((T, S, O))
    if T and O:
        Ts_obs, loc_lo, loc_hi = obs.T, obs.loc_lo, obs.loc_hi
        for j, s in enumerate(posed.shapes):
            hl = posed.stream.half_length if j == S - 1 else None
            lo, hi, c, rb = _world_bounds(s, posed.poses[:, j], hl)
            gap = np.maximum(obs.lo[None] - hi[:, None], lo[:, None] - obs.hi[None])
            lb_box = np.linalg.norm(np.clip(gap, 0.0, None), axis=-1)
            c_loc = np.einsum(
                "oji,toj->toi", Ts_obs[:, :3, :3], c[:, None] - Ts_obs[None, :, :3, 3]
            )
            out = np.clip(np.maximum(loc_lo[None] - c_loc, c_loc - loc_hi[None]), 0.0, None)
            lb_sph = np.clip(np.linalg.norm(out, axis=-1) - rb[:, None], 0.0, None)
            lb[:, j] = np.maximum(lb_box, lb_sph)
            r3 = rb[:, None, None]
            ub_world = np.minimum(obs.hi[None] - lo[:, None], hi[:, None] - obs.lo[None])
            ub_loc = np.minimum(loc_hi[None] - (c_loc - r3), (c_loc + r3) - loc_lo[None])
            depth_ub[:, j] = np.minimum(ub_world.min(axis=-1), ub_loc.min(axis=-1))
        lb[~posed.stream.present, S - 1] = np.inf
        depth_ub = np.clip(depth_ub, 0.0, None)
    return _Bounds(lb, depth_ub)


def _class_search_start(posed: _Posed, n_obstacles: int, painted: int, k: int) -> list[float]:
    """The best distance per class (:data:`CLASS_NAMES`) a search at step k starts
    from: inf for a class with something to measure, -inf for one without (it must not
    hold the search open)."""
    has = [False] * len(CLASS_NAMES)
    for s in posed.shapes[: posed.n_robot]:
        has[s.group] = True
    if posed.stream.present[k]:
        has[STREAM_SURFACE] = painted >= 0
        has[STREAM] = n_obstacles > (1 if painted >= 0 else 0)
    return [math.inf if h else -math.inf for h in has]


def _branch_and_bound(
    posed: _Posed, obs: _Obstacles, bounds: _Bounds, painted: NDArray[np.int64], *, exhaustive: bool
) -> _Distances:
    """Per step, the exact distances of the (shape, obstacle) pairs in increasing
    lower-bound order until the bound exceeds the best distance found, for each body
    class separately (so every class minimum is exact); every pair whose bounds overlap
    is computed, so that every collision is found. ``exhaustive``: every pair."""
    T, S, O = len(posed.poses), len(posed.shapes), len(obs.names)
    P = S * O
    found = _Distances(np.full((T, S, O), np.inf), np.zeros((T, S, O), dtype=bool), 0, [])
    if not (T and O):
        return found
    dist, colliding, candidates = found.dist, found.colliding, found.candidates
    pair_class = [posed.shapes[p // O].group for p in range(P)]
    fcl_object, obs_objs = posed.fcl_object, obs.objects
    capsule_ends, end_spheres = posed.capsule_ends, posed.end_spheres
    flat_lb = bounds.distance.reshape(T, P)
    order = np.argsort(flat_lb, axis=1, kind="stable").tolist()
    lb_list = flat_lb.tolist()
    painted_list = painted.tolist()
    n_queries = 0
    for k in range(T):
        best = _class_search_start(posed, O, painted_list[k], k)
        lbk = lb_list[k]
        for p in order[k]:
            lo_b = lbk[p]
            g = pair_class[p]
            if g == STREAM and p % O == painted_list[k]:
                g = STREAM_SURFACE
            if lo_b > 0.0 and not exhaustive:
                if lo_b >= max(best):
                    break
                if lo_b >= best[g]:
                    continue
            if lo_b == math.inf:
                continue  # no stream body at this step
            j, o = divmod(p, O)
            obj = fcl_object(k, j)
            d = float(fcl.distance(obs_objs[o], obj, _DISTANCE, fcl.DistanceResult()))
            n_queries += 1
            if d > 0.0 and j in capsule_ends:
                sph = end_spheres[j]
                for e in capsule_ends[j][k]:
                    sph.setTransform(fcl.Transform(e))
                    d = min(
                        d, float(fcl.distance(obs_objs[o], sph, _DISTANCE, fcl.DistanceResult()))
                    )
            hit = d <= 0.0 or (
                d < CONTACT_TOL_M
                and fcl.collide(obs_objs[o], obj, _COLLIDE, fcl.CollisionResult()) > 0
            )
            if hit:
                d = _penetration(posed, obs, bounds, (k, j, o), 0.0)
                colliding[k, j, o] = True
            elif lo_b <= 0.0:
                candidates.append((k, j, o))
            dist[k, j, o] = d
            if d < best[g]:
                best[g] = d
    found.queries = n_queries
    return found


def _penetration(
    posed: _Posed, obs: _Obstacles, bounds: _Bounds, kjo: tuple[int, int, int], at_least: float
) -> float:
    """Minus the penetration depth of shape j in obstacle o at step k: FCL's signed
    distance (EPA) against the convex obstacle, both ways round, the deeper, kept within
    [at_least, the depth bound]; ``-at_least`` where the obstacle or the shape is not
    convex."""
    k, j, o = kjo
    cobj = obs.convex_objects[o]
    if cobj is None or posed.shapes[j].kind == "mesh":
        return -at_least
    obj = posed.fcl_object(k, j)
    sd = min(
        fcl.distance(cobj, obj, _SIGNED_DISTANCE, fcl.DistanceResult()),
        fcl.distance(obj, cobj, _SIGNED_DISTANCE, fcl.DistanceResult()),
    )
    depth = -float(sd) if math.isfinite(sd) else 0.0
    return -max(at_least, min(depth, float(bounds.depth[k, j, o])))


def _buried_bodies(posed: _Posed, obs: _Obstacles, bounds: _Bounds, found: _Distances) -> None:
    """Bodies buried in an obstacle, not touching its surface: the BVH (a surface) reports
    a positive distance; their bounds overlap, so they are all among the candidates. A
    body whose reference point has a winding number about the mesh above
    :data:`WINDING_INSIDE` collides (``found`` updated in place)."""
    by_obs: dict[int, list[tuple[int, int]]] = {}
    for k, j, o in found.candidates:
        by_obs.setdefault(o, []).append((k, j))
    for o, kj in by_obs.items():
        ks, js = np.array(kj).T
        pts = posed.refs[ks, js]
        loc = (pts - obs.T[o, :3, 3]) @ obs.T[o, :3, :3]
        inbox = np.all((loc >= obs.loc_lo[o]) & (loc <= obs.loc_hi[o]), axis=1)
        wn = np.zeros(len(loc))
        if inbox.any():
            wn[inbox] = _winding_numbers(loc[inbox], obs.geometry[o].triangles)
        for i in np.flatnonzero(np.abs(wn) > WINDING_INSIDE):
            k, j = int(ks[i]), int(js[i])
            found.colliding[k, j, o] = True
            at_least = float(found.dist[k, j, o])
            found.dist[k, j, o] = _penetration(posed, obs, bounds, (k, j, o), at_least)


def _per_step_minima(posed: _Posed, dist: FloatArray, painted: NDArray[np.int64]) -> _Minima:
    """The smallest distance of each body class per step, the clearance (the robot, tool
    and stream classes, and the stream against its painted surface where that collides),
    and which body and obstacle are at it."""
    T, S, O = dist.shape
    C = len(CLASS_NAMES)
    by_class = np.full((C, T), np.inf)
    if not (T and S and O):
        none = np.full(T, -1, dtype=np.int64)
        return _Minima(by_class, np.full(T, np.inf), none, none.copy())
    rows = np.arange(T)
    on_surface = np.zeros((T, S, O), dtype=bool)  # the stream against its painted surface
    has_surface = painted >= 0
    on_surface[rows[has_surface], S - 1, painted[has_surface]] = True
    shape_class = np.array([s.group for s in posed.shapes])
    for c in (ROBOT, TOOL, STREAM):
        mask = (shape_class == c)[None, :, None] & ~on_surface
        if mask.any():
            by_class[c] = np.where(mask, dist, np.inf).reshape(T, -1).min(axis=1)
    by_class[STREAM_SURFACE] = np.where(on_surface, dist, np.inf).reshape(T, -1).min(axis=1)
    real = np.where(on_surface & (dist > 0.0), np.inf, dist)  # the surface: a collision only
    flat = real.reshape(T, S * O)
    best_p = flat.argmin(axis=1)
    clearance = flat[rows, best_p]
    found = np.isfinite(clearance)
    bodies = np.array([posed.shapes[p // O].body for p in best_p], dtype=np.int64)
    return _Minima(
        by_class=by_class,
        clearance=clearance,
        nearest_body=np.where(found, bodies, -1).astype(np.int64),
        nearest_obstacle=np.where(found, best_p % O, -1).astype(np.int64),
    )


def _collision_intervals(
    posed: _Posed, obs: _Obstacles, found: _Distances, body_names: list[str], times: FloatArray
) -> list[dict[str, Any]]:
    """Intervals of consecutive colliding steps per (body, obstacle), with their times and
    smallest distance, sorted by first step, body and obstacle."""
    collisions: list[dict[str, Any]] = []
    for b, bname in enumerate(body_names):
        js = [j for j, s in enumerate(posed.shapes) if s.body == b]
        if not js:
            continue
        for o, oname in enumerate(obs.names):
            mask: NDArray[np.bool_] = np.asarray(found.colliding[:, js, o].any(axis=1))
            dmin = found.dist[:, js, o].min(axis=1)
            for a, z in _intervals(mask):
                collisions.append(
                    {
                        "body": bname,
                        "obstacle": oname,
                        "first_step": a,
                        "last_step": z,
                        "first_time_s": float(times[a]),
                        "last_time_s": float(times[z]),
                        "min_distance_m": float(dmin[a : z + 1].min()),
                    }
                )
    collisions.sort(key=lambda c: (c["first_step"], body_names.index(c["body"]), c["obstacle"]))
    return collisions


def joint_limit_violations(
    q: FloatArray, lower: FloatArray, upper: FloatArray, names: tuple[str, ...]
) -> list[dict[str, Any]]:
    """Intervals of steps where a joint is beyond its limits.

    Args:
        q: (T, n) joint angles, rad. lower, upper: (n,) limits, rad. names: (n,) joints.

    Returns:
        ``{joint, first_step, last_step, worst_rad}`` sorted by first step; ``worst_rad``
        is the angle farthest beyond the limits within the interval.
    """
    out: list[dict[str, Any]] = []
    excess = np.maximum(lower - q, q - upper)  # > 0 beyond a limit
    for i, name in enumerate(names):
        for a, z in _intervals(excess[:, i] > JOINT_LIMIT_TOL_RAD):
            w = a + int(np.argmax(excess[a : z + 1, i]))
            out.append(
                {"joint": name, "first_step": a, "last_step": z, "worst_rad": float(q[w, i])}
            )
    out.sort(key=lambda v: (v["first_step"], names.index(v["joint"])))
    return out


def joint_speed_violations(
    q: FloatArray, times: FloatArray, limits: FloatArray, names: tuple[str, ...]
) -> list[dict[str, Any]]:
    """Intervals of steps where ``|q_k - q_{k-1}| / (t_k - t_{k-1})`` exceeds a joint's
    velocity limit.

    Args:
        q: (T, n) joint angles, rad. times: (T,) s. limits: (n,) rad/s (inf: none).
        names: (n,) joints.

    Returns:
        ``{joint, first_step, last_step, max_speed_rad_s, limit_rad_s}`` sorted by first
        step; step k is the move from step k-1 to step k.
    """
    out: list[dict[str, Any]] = []
    if len(q) < 2:
        return out
    speed = np.vstack(
        [np.zeros((1, q.shape[1])), np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]]
    )
    for i, name in enumerate(names):
        lim = float(limits[i])
        if not math.isfinite(lim):
            continue
        for a, z in _intervals(speed[:, i] > lim * (1 + JOINT_SPEED_REL_TOL)):
            out.append(
                {
                    "joint": name,
                    "first_step": a,
                    "last_step": z,
                    "max_speed_rad_s": float(speed[a : z + 1, i].max()),
                    "limit_rad_s": lim,
                }
            )
    out.sort(key=lambda v: (v["first_step"], names.index(v["joint"])))
    return out


__all__ = [
    "STREAM_RADIUS_M",
    "TOOL_RADIUS_M",
    "joint_limit_violations",
    "joint_speed_violations",
    "verify",
]
