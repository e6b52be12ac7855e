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

ROBOT, STREAM = 0, 1  # the two groups whose minimum distances are kept exactly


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
        The :class:`Verification`.
    """
    t0 = time.perf_counter()
    scene, robot = prep.scene, prep.robot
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
    stop = scene.stream.spot_margin_m if stream_stop_m is None else float(stream_stop_m)
    if not (math.isfinite(stop) and stop >= 0):
        raise ValueError(f"stream_stop_m: expected a finite distance >= 0 m, got {stream_stop_m}")

    # -- bodies and their shapes ----------------------------------------------------------
    body_names: list[str] = []
    shapes: list[_Shape] = []
    shape_link: list[int] = []
    T_link_shape: list[FloatArray] = []
    for cs in robot.collision:
        name = robot.link_names[cs.link]
        if name not in body_names:
            body_names.append(name)
        shapes.append(_robot_shape(body_names.index(name), cs.kind, cs.size, cs.mesh_path))
        shape_link.append(cs.link)
        T_link_shape.append(np.asarray(cs.T_link_shape, dtype=np.float64))
    t_tool = np.asarray(scene.robot.T_flange_nozzle, dtype=np.float64)[:3, 3]
    tool_len = float(np.linalg.norm(t_tool))
    if tool_len > TOOL_MIN_LENGTH_M:
        body_names.append("tool")
        shapes.append(_capsule(len(body_names) - 1, ROBOT, TOOL_RADIUS_M, tool_len))
        shape_link.append(robot.n_links - 1)  # the flange (tip link)
        T_tool = np.eye(4)
        T_tool[:3, :3] = _frames_along(t_tool / tool_len)[0]
        T_tool[:3, 3] = 0.5 * t_tool
        T_link_shape.append(T_tool)
    n_robot_shapes = len(shapes)
    body_names.append("stream")
    stream_body = len(body_names) - 1

    # stream: a capsule about the segment nozzle -> (spot - stop along the stream)
    axis = spot - nozzle
    reach = np.linalg.norm(axis, axis=1) if T else np.zeros(0)
    stream_len = reach - stop
    has_stream = stream_len > STREAM_MIN_LENGTH_M
    u = np.zeros((T, 3))
    nz = reach > 0
    u[nz] = axis[nz] / reach[nz, None]
    Ts_stream = np.tile(np.eye(4), (T, 1, 1))
    Ts_stream[has_stream, :3, :3] = _frames_along(u[has_stream])
    Ts_stream[:, :3, 3] = nozzle + 0.5 * np.clip(stream_len, 0.0, None)[:, None] * u
    # one capsule per distinct length (a plan's stream has one length; rounding to 1 nm)
    stream_objs: dict[float, Any] = {}
    stream_obj_of_step: list[Any] = [None] * T
    for k in np.flatnonzero(has_stream):
        key = round(float(stream_len[k]), 9)
        if key not in stream_objs:
            cap = _capsule(stream_body, STREAM, STREAM_RADIUS_M, key)
            stream_objs[key] = fcl.CollisionObject(cap.geometry, fcl.Transform())
        stream_obj_of_step[k] = stream_objs[key]
    stream_shape = _capsule(stream_body, STREAM, STREAM_RADIUS_M, 1.0)  # bounds template
    shapes.append(stream_shape)

    for s in shapes[:n_robot_shapes]:
        s.obj = fcl.CollisionObject(s.geometry, fcl.Transform())
    S = len(shapes)

    # world poses of every shape, (T, S, 4, 4)
    Ts_world = np.empty((T, S, 4, 4))
    if T:
        Ts_link = robot.fk(q)
        if n_robot_shapes:
            Ts_world[:, :n_robot_shapes] = Ts_link[:, shape_link] @ np.asarray(T_link_shape)[None]
        Ts_world[:, -1] = Ts_stream
    # capsule end points (T, 2, 3) by shape: FCL's sphere-triangle distance is exact,
    # its GJK for capsules overestimates near-parallel contacts (up to ~1e-4 m), which
    # an end sphere fixes wherever the nearest point is an end (a stream or gun nearly
    # parallel to a face)
    capsule_ends: dict[int, FloatArray] = {}
    end_spheres: dict[int, Any] = {}
    for j, s in enumerate(shapes):
        if s.kind == "capsule" and T:
            h = 0.5 * np.clip(stream_len, 0.0, None) if j == S - 1 else np.full(T, s.half[2])
            a = Ts_world[:, j, :3, 2] * h[:, None]
            capsule_ends[j] = np.stack([Ts_world[:, j, :3, 3] - a, Ts_world[:, j, :3, 3] + a], 1)
            end_spheres[j] = fcl.CollisionObject(fcl.Sphere(s.radius), fcl.Transform())

    # -- obstacles ------------------------------------------------------------------------
    obstacle_names = tuple(o.name for o in scene.obstacles)
    O = len(obstacle_names)
    geos = [_obstacle_geometry(m) for m in prep.geometry.meshes]
    Ts_obs = np.array([o.T_world_obstacle for o in scene.obstacles], dtype=np.float64).reshape(
        O, 4, 4
    )
    obs_objs = [fcl.CollisionObject(g.bvh, _transform(Ts_obs[i])) for i, g in enumerate(geos)]
    convex_objs = [
        None if g.convex is None else fcl.CollisionObject(g.convex, _transform(Ts_obs[i]))
        for i, g in enumerate(geos)
    ]
    obs_lo = np.empty((O, 3))
    obs_hi = np.empty((O, 3))
    for i, g in enumerate(geos):
        corners = np.array(
            [
                [x, y, z]
                for x in (g.lo[0], g.hi[0])
                for y in (g.lo[1], g.hi[1])
                for z in (g.lo[2], g.hi[2])
            ]
        )
        w = corners @ Ts_obs[i, :3, :3].T + Ts_obs[i, :3, 3]
        obs_lo[i], obs_hi[i] = w.min(axis=0), w.max(axis=0)
    loc_lo = np.array([g.lo for g in geos]).reshape(O, 3)
    loc_hi = np.array([g.hi for g in geos]).reshape(O, 3)

    # -- bounds (T, S, O): lower bounds of the distance, upper bounds of the depth ----------
    lb = np.zeros((T, S, O))
    # Translating a convex body by min(b2 - a1, b1 - a2) along a direction, where its
    # projection is within [a1, b1] and the convex obstacle's within [a2, b2], separates
    # them: over the world and the obstacle's axes, a bound on the penetration depth
    # that catches EPA's occasional nonsense at degenerate (touching) contacts.
    depth_ub = np.zeros((T, S, O))
    refs_world = np.empty((T, S, 3))  # a point of each body, for the inside test
    if T and O:
        for j, s in enumerate(shapes):
            hl = 0.5 * np.clip(stream_len, 0.0, None) if j == S - 1 else None
            lo, hi, c, rb = _world_bounds(s, Ts_world[:, j], hl)
            gap = np.maximum(obs_lo[None] - hi[:, None], lo[:, None] - obs_hi[None])
            lb_box = np.linalg.norm(np.clip(gap, 0.0, None), axis=-1)
            # bounding sphere against the obstacle's own (tighter when it is rotated) box
            c_loc = np.einsum(
                "oji,toj->toi", Ts_obs[:, :3, :3], c[:, None] - Ts_obs[None, :, :3, 3]
            )
            out = np.clip(np.maximum(loc_lo[None] - c_loc, c_loc - loc_hi[None]), 0.0, None)
            lb_sph = np.clip(np.linalg.norm(out, axis=-1) - rb[:, None], 0.0, None)
            lb[:, j] = np.maximum(lb_box, lb_sph)
            r3 = rb[:, None, None]
            ub_world = np.minimum(obs_hi[None] - lo[:, None], hi[:, None] - obs_lo[None])
            ub_loc = np.minimum(loc_hi[None] - (c_loc - r3), (c_loc + r3) - loc_lo[None])
            depth_ub[:, j] = np.minimum(ub_world.min(axis=-1), ub_loc.min(axis=-1))
            refs_world[:, j] = (
                np.einsum("tij,j->ti", Ts_world[:, j, :3, :3], s.ref) + Ts_world[:, j, :3, 3]
            )
        lb[~has_stream, S - 1] = np.inf
        depth_ub = np.clip(depth_ub, 0.0, None)

    # -- branch and bound -------------------------------------------------------------------
    P = S * O
    dist = np.full((T, S, O), np.inf)
    colliding = np.zeros((T, S, O), dtype=bool)
    pair_group = [shapes[p // O].group for p in range(P)] if O else []
    req = fcl.DistanceRequest()
    sreq = fcl.DistanceRequest(enable_signed_distance=True)
    creq = fcl.CollisionRequest()
    n_queries = 0
    inside_candidates: list[tuple[int, int, int]] = []
    objs: list[Any] = [s.obj for s in shapes]  # the stream's slot: per step, see pose()
    posed = [-1] * S

    def pose(k: int, j: int) -> Any:
        """Shape j's FCL object, posed for step k (set once per step)."""
        obj = stream_obj_of_step[k] if j == S - 1 else objs[j]
        if posed[j] != k:
            obj.setTransform(_transform(Ts_world[k, j]))
            posed[j] = k
        return obj

    def penetration(k: int, j: int, o: int, at_least: float) -> float:
        """Minus the penetration depth of shape j in obstacle o at step k: FCL's signed
        distance (EPA) against the convex obstacle, both ways round, the deeper, kept
        within [at_least, the depth bound]; ``-at_least`` where the obstacle or the shape
        is not convex."""
        cobj = convex_objs[o]
        if cobj is None or shapes[j].kind == "mesh":
            return -at_least
        obj = pose(k, j)
        sd = min(
            fcl.distance(cobj, obj, sreq, fcl.DistanceResult()),
            fcl.distance(obj, cobj, sreq, fcl.DistanceResult()),
        )
        depth = -float(sd) if math.isfinite(sd) else 0.0
        return -max(at_least, min(depth, float(depth_ub[k, j, o])))

    if T and O:
        flat_lb = lb.reshape(T, P)
        order = np.argsort(flat_lb, axis=1, kind="stable").tolist()
        lb_list = flat_lb.tolist()
        for k in range(T):
            # a group with nothing to measure must not hold the search open
            best = [
                math.inf if n_robot_shapes else -math.inf,
                math.inf if has_stream[k] else -math.inf,
            ]
            lbk = lb_list[k]
            for p in order[k]:
                lo_b = lbk[p]
                g = pair_group[p]
                if lo_b > 0.0 and not exhaustive:
                    if lo_b >= best[ROBOT] and lo_b >= best[STREAM]:
                        break
                    if lo_b >= best[g]:
                        continue
                if lo_b == math.inf:
                    continue  # no stream body at this step
                j, o = divmod(p, O)
                obj = pose(k, j)
                d = float(fcl.distance(obs_objs[o], obj, req, fcl.DistanceResult()))
                n_queries += 1
                if d > 0.0 and j in capsule_ends:
                    sph = end_spheres[j]
                    for e in capsule_ends[j][k]:
                        sph.setTransform(fcl.Transform(e))
                        d = min(d, float(fcl.distance(obs_objs[o], sph, req, fcl.DistanceResult())))
                hit = d <= 0.0 or (
                    d < CONTACT_TOL_M
                    and fcl.collide(obs_objs[o], obj, creq, fcl.CollisionResult()) > 0
                )
                if hit:
                    d = penetration(k, j, o, 0.0)
                    colliding[k, j, o] = True
                elif lo_b <= 0.0:
                    inside_candidates.append((k, j, o))
                dist[k, j, o] = d
                if d < best[g]:
                    best[g] = d

        # bodies buried in an obstacle, not touching its surface: the BVH (a surface)
        # reports a positive distance; their bounds overlap, so they were all computed
        by_obs: dict[int, list[tuple[int, int]]] = {}
        for k, j, o in inside_candidates:
            by_obs.setdefault(o, []).append((k, j))
        for o, kj in by_obs.items():
            ks, js = np.array(kj).T
            pts = refs_world[ks, js]
            loc = (pts - Ts_obs[o, :3, 3]) @ Ts_obs[o, :3, :3]
            inbox = np.all((loc >= loc_lo[o]) & (loc <= loc_hi[o]), axis=1)
            wn = np.zeros(len(loc))
            if inbox.any():
                wn[inbox] = _winding_numbers(loc[inbox], geos[o].triangles)
            for i in np.flatnonzero(np.abs(wn) > WINDING_INSIDE):
                k, j = int(ks[i]), int(js[i])
                colliding[k, j, o] = True
                dist[k, j, o] = penetration(k, j, o, float(dist[k, j, o]))

    # -- per-step minima ------------------------------------------------------------------
    flat = dist.reshape(T, P)
    if T and P:
        best_p = flat.argmin(axis=1)
        clearance = flat[np.arange(T), best_p]
        found = np.isfinite(clearance)
        nearest_body = np.where(found, [shapes[p // O].body for p in best_p], -1).astype(np.int64)
        nearest_obs = np.where(found, best_p % O, -1).astype(np.int64)
        robot_cl = (
            dist[:, :n_robot_shapes].reshape(T, -1).min(axis=1)
            if n_robot_shapes
            else np.full(T, np.inf)
        )
        stream_cl = dist[:, -1].min(axis=1)
    else:
        clearance = np.full(T, np.inf)
        robot_cl = np.full(T, np.inf)
        stream_cl = np.full(T, np.inf)
        nearest_body = np.full(T, -1, dtype=np.int64)
        nearest_obs = np.full(T, -1, dtype=np.int64)

    # -- collision intervals per (body, obstacle) -------------------------------------------
    collisions: list[dict[str, Any]] = []
    for b, bname in enumerate(body_names):
        js = [j for j, s in enumerate(shapes) if s.body == b]
        if not js:
            continue
        for o in range(O):
            mask: NDArray[np.bool_] = np.asarray(colliding[:, js, o].any(axis=1))
            dmin = dist[:, js, o].min(axis=1)
            for a, z in _intervals(mask):
                collisions.append(
                    {
                        "body": bname,
                        "obstacle": obstacle_names[o],
                        "first_step": a,
                        "last_step": z,
                        "first_time_s": float(times[a]),
                        "last_time_s": float(times[z]),
                        "min_distance_m": float(dmin[a : z + 1].min()),
                    }
                )
    collisions.sort(key=lambda c: (c["first_step"], body_names.index(c["body"]), c["obstacle"]))

    return Verification(
        body_names=tuple(body_names),
        obstacle_names=obstacle_names,
        time=times,
        clearance=clearance,
        robot_clearance=robot_cl,
        stream_clearance=stream_cl,
        nearest_body=nearest_body,
        nearest_obstacle=nearest_obs,
        collisions=collisions,
        joint_limit_violations=joint_limit_violations(
            q, robot.lower, robot.upper, robot.joint_names
        ),
        joint_speed_violations=joint_speed_violations(
            q, times, robot.velocity_limits, robot.joint_names
        ),
        compute_time_s=time.perf_counter() - t0,
        stream_stop_m=stop,
        exact_queries=n_queries,
        n_pairs=P,
    )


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
