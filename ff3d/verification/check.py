"""Exact verification of a plan, independent of the force fields and of the IK.

What the fields steer by (the smallest Cx, a level-set ratio) is not a distance and is
computed by the planner's own geometry code. This module checks the result with other
tools. At every step it measures the exact distance between every obstacle mesh and

- the robot's collision geometry (the URDF primitives and meshes, one body per link,
  posed by forward kinematics of the planned joints),
- the spray gun (body ``"tool"``): a capsule of radius :data:`TOOL_RADIUS_M` from the
  flange to the nozzle, when the scene's tool offset is longer than :data:`TOOL_MIN_LENGTH_M`,
- the stream (body ``"stream"``): a capsule of radius :data:`STREAM_RADIUS_M` around the
  segment from the nozzle towards the spot, stopping ``stream_stop_m`` short of the spot
  (default: the scene's ``stream.spot_margin``), because the stream ends on the surface
  it paints,

and keeps the smallest distance of each body class (:data:`CLASS_NAMES`: the links, the
gun, the stream against every obstacle but the surface it paints, the stream against
that surface) exactly, at every step; it lists every colliding step interval of every
(body, obstacle) pair, and checks the joints against the URDF's limits and speeds.

Two implementations give the same answers (the tests hold them to each other on every
shipped scene and on random configurations near contact):

- :func:`verify`, the fast one: compiled exact distances (:mod:`ff3d.geometry.distance`:
  closed forms for the stream and the gun, GJK for boxes and cylinders, BVH against BVH
  for meshes) in a compiled per-step branch and bound over the (shape, obstacle) pairs
  that carries each pair's nearest triangle from step to step (temporal coherence: it
  starts the next step's search, so that a step usually costs one triangle per pair
  that matters). Pairs nearer than :data:`CONTACT_TOL_M`, and bodies whose point lies
  inside an obstacle, are handed to FCL (:mod:`ff3d.verification.fcl`), which decides the
  collision and its depth exactly as the twin does;
- :func:`verify_reference`, the plain one: FCL for every pair the bounds cannot rule
  out, step by step (round one's check).

Obstacles are their meshes (the same meshes the fields use). A mesh is a surface, so a
body buried inside an obstacle without touching its surface is found by a generalised
winding-number test of a point of the body (carried from step to step for a closed mesh
while the body's distance bounds rule out a crossing); penetration depths come from
FCL's signed distance (EPA) where the obstacle is convex, held within a bound that EPA's
occasional nonsense at touching contacts cannot pass.

Accuracy: the compiled distances are exact to :data:`ff3d.geometry.distance.GJK_TOL_M` (1e-10 m)
for boxes and cylinders, to rounding for the rest. FCL's come from GJK (libccd), whose
termination tolerance python-fcl does not expose; it errs long, by 1e-9 m or less
typically and up to about 1e-4 m for a capsule nearly parallel to a face, which its end
spheres (exact in FCL) remove wherever the nearest point is an end.
"""

from __future__ import annotations

import math
import time
import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.geometry import distance as dist
from ff3d.geometry.bvh import MeshBVH, ObstacleSet
from ff3d.geometry.cloud import CloudIndex
from ff3d.geometry.transforms import FloatArray
from ff3d.planning.trajectory import PreparedPlan, Trajectory, Verification
from ff3d.scene import SceneGeometry
from ff3d.verification.bodies import (
    CLASS_NAMES,
    CONTACT_TOL_M,
    ROBOT,
    STREAM,
    STREAM_RADIUS_M,
    STREAM_SURFACE,
    TOOL,
    TOOL_MIN_LENGTH_M,
    TOOL_RADIUS_M,
    Bodies,
    Found,
    Inputs,
    bodies,
    checked_inputs,
    collision_intervals,
    intervals,
    minima,
)
from ff3d.verification.clearance import clearance_steps_nb

#: A joint beyond its limit by more than this is a violation (rad).
JOINT_LIMIT_TOL_RAD = 1e-9
#: A joint speed above ``limit * (1 + this)`` is a violation (relative).
JOINT_SPEED_REL_TOL = 1e-9
#: Steps per call of the compiled loop (bounds the memory of the poses it is given).
CHUNK_STEPS = 4096
_KIND = {"box": dist.BOX, "sphere": dist.SPHERE, "cylinder": dist.CYLINDER,
         "capsule": dist.CAPSULE, "mesh": dist.MESH}  # fmt: skip


# ---------------------------------------------------------------------------------------
# the check


def verify(
    traj: Trajectory, prep: PreparedPlan, *, stream_stop_m: float | None = None
) -> Verification:
    """Exact clearance per body class, collisions, joint limits and joint speeds of a
    planned trajectory (the fast check; :func:`verify_reference` is its FCL twin).

    Args:
        traj: the plan: ``joints`` (T, n_joints) rad, ``nozzle`` and ``spot`` (T, 3) m
            world, ``time`` (T,) s.
        prep: the prepared scene it was planned in (robot with its base pose, obstacle
            meshes and poses).
        stream_stop_m: the stream body stops this far short of the spot, m (default:
            the scene's ``stream.spot_margin_m``). At or beyond the stream's length there
            is no stream body.

    Returns:
        The :class:`~ff3d.planning.trajectory.Verification`.
    """
    t0 = time.perf_counter()
    inp = checked_inputs(traj, prep, stream_stop_m)
    b = bodies(prep, inp)
    found = _fast_distances(prep, inp, b)
    return _verification(prep, inp, b, found, t0)


def verify_inputs(prep: PreparedPlan, inp: Inputs) -> Verification:
    """:func:`verify` of arrays already checked (:class:`~ff3d.verification.bodies.Inputs`):
    the densified path's check (:mod:`ff3d.verification.densified`) builds its own."""
    t0 = time.perf_counter()
    b = bodies(prep, inp)
    found = _fast_distances(prep, inp, b)
    return _verification(prep, inp, b, found, t0)


def verify_reference(
    traj: Trajectory,
    prep: PreparedPlan,
    *,
    stream_stop_m: float | None = None,
    exhaustive: bool = False,
) -> Verification:
    """:func:`verify` done with FCL alone, pair by pair and step by step (the plain twin
    the tests hold the fast check to, and round one's check). ``exhaustive``: every
    (shape, obstacle) pair at every step, no branch and bound."""
    from ff3d.verification.fcl import reference_distances

    t0 = time.perf_counter()
    inp = checked_inputs(traj, prep, stream_stop_m)
    b = bodies(prep, inp)
    return _verification(prep, inp, b, reference_distances(prep, inp, b, exhaustive=exhaustive), t0)


def _verification(
    prep: PreparedPlan, inp: Inputs, b: Bodies, found: Found, t0: float
) -> Verification:
    """The :class:`Verification` from what a check found."""
    robot = prep.robot
    names = tuple(o.name for o in prep.scene.obstacles)
    m = minima(b, len(names), found.by_class, found.arg)
    return Verification(
        body_names=tuple(b.body_names),
        obstacle_names=names,
        time=inp.times,
        clearance=m.clearance,
        robot_clearance=m.by_class[ROBOT],
        tool_clearance=m.by_class[TOOL],
        stream_clearance=m.by_class[STREAM],
        stream_surface_clearance=m.by_class[STREAM_SURFACE],
        painted_obstacle=inp.painted,
        nearest_body=m.nearest_body,
        nearest_obstacle=m.nearest_obstacle,
        collisions=collision_intervals(b, names, found.hits, inp.times),
        joint_limit_violations=joint_limit_violations(
            inp.q, robot.lower, robot.upper, robot.joint_names
        ),
        joint_speed_violations=joint_speed_violations(
            inp.q, inp.times, robot.velocity_limits, robot.joint_names
        ),
        compute_time_s=time.perf_counter() - t0,
        stream_stop_m=inp.stop,
        exact_queries=found.queries,
        n_pairs=(b.n_robot + 1) * len(names),
    )


# ---------------------------------------------------------------------------------------
# the fast path


def _fast_distances(prep: PreparedPlan, inp: Inputs, b: Bodies) -> Found:
    """Each class's smallest distance per step through the compiled loop
    (:func:`ff3d.verification.clearance.clearance_steps_nb`), chunk by chunk, and FCL's verdict on
    the contacts and buried bodies it reports (merged into the minima)."""
    T, S, O = inp.n_steps, b.n_robot + 1, len(prep.scene.obstacles)
    C = len(CLASS_NAMES)
    by_class = np.full((C, T), np.inf)
    arg = np.full((C, T), -1, dtype=np.int64)
    if not (T and O):
        return Found(by_class, arg, [], 0)
    bargs = body_args(b)
    oargs = obstacle_args(prep.geometry)
    state = (
        np.full((S, O), -np.inf),  # each pair's lower bound of its distance
        np.full((S, O), -1, dtype=np.int64),  # its inside state (unknown)
        np.full((S, O), -1, dtype=np.int64),  # its last nearest triangle
        np.zeros((S, O, 3)),  # its last GJK direction
        np.full(C, -1, dtype=np.int64),  # each class's last nearest pair
        np.zeros((S, 4, 4)),  # last step's poses
        np.zeros(2),  # whether there was a last step, the stream's half length then
        np.zeros(3, dtype=np.int64),  # distance queries, inside tests, box gaps
    )
    kin = prep.robot.kernel_args()
    chunks = []
    for k0 in range(0, T, CHUNK_STEPS):
        k1 = min(T, k0 + CHUNK_STEPS)
        n = k1 - k0
        out = (
            np.empty((C, n)),
            np.empty((C, n), dtype=np.int64),
            np.empty((n * S * O, 4), dtype=np.int64),
        )
        n_ev = clearance_steps_nb(
            kin,
            bargs,
            inp.q[k0:k1],
            inp.nozzle[k0:k1],
            inp.spot[k0:k1],
            inp.stop,
            inp.painted[k0:k1],
            oargs,
            k0,
            CONTACT_TOL_M,
            state,
            out,
        )
        by_class[:, k0:k1], arg[:, k0:k1] = out[0], out[1]
        chunks.append(out[2][:n_ev])
    events = np.concatenate(chunks)
    hits = _merge_events(prep, inp, b, events, by_class, arg) if len(events) else []
    return Found(by_class, arg, hits, int(state[7][0]))


def _merge_events(
    prep: PreparedPlan, inp: Inputs, b: Bodies, events: NDArray[np.int64],
    by_class: FloatArray, arg: NDArray[np.int64],
) -> list[tuple[int, int, int, float]]:  # fmt: skip
    """FCL's verdict on the reported pairs, merged into each class's minimum (in place);
    the colliding ``(step, shape, obstacle, distance)``."""
    from ff3d.verification.fcl import FclScene, resolve_events  # FCL only where contacts are

    fs = FclScene(prep, b)
    O = len(fs)
    shapes = b.all_shapes
    hits = []
    for k, j, o, d, hit in resolve_events(prep, inp, b, fs, events):
        c = shapes[j].cls
        if c == STREAM and o == inp.painted[k]:
            c = STREAM_SURFACE
        if d < by_class[c, k]:
            by_class[c, k] = d
            arg[c, k] = j * O + o
        if hit:
            hits.append((k, j, o, d))
    return hits


def body_args(b: Bodies) -> tuple:
    """The bodies for :func:`ff3d.verification.clearance.clearance_steps_nb`: ``(kind (S,), h (S,
    3), cls (S,), center (S, 3), ref (S, 3), mesh_index (S,), meshes, link (S-1,), T_ls
    (S-1, 4, 4), bound_r (S,))``."""
    shapes = b.all_shapes
    h = np.zeros((len(shapes), 3))
    for i, s in enumerate(shapes):
        if s.kind in ("box", "mesh"):
            h[i] = s.half
        else:  # sphere, cylinder, capsule: the radius, and the half length along z
            h[i] = (s.radius, 0.0, s.half[2])
    meshes = [s for s in shapes if s.kind == "mesh"]
    mesh_index = np.array(
        [meshes.index(s) if s.kind == "mesh" else -1 for s in shapes], dtype=np.int64
    )
    bvhs = [_mesh_bvh(s) for s in meshes]
    ms = ObstacleSet.from_bvhs(
        [str(i) for i in range(len(bvhs))], bvhs, np.tile(np.eye(4), (len(bvhs), 1, 1))
    )
    return (
        np.array([_KIND[s.kind] for s in shapes], dtype=np.int64),
        h,
        np.array([s.cls for s in shapes], dtype=np.int64),
        np.array([s.center for s in shapes], dtype=np.float64).reshape(-1, 3),
        np.array([s.ref for s in shapes], dtype=np.float64).reshape(-1, 3),
        mesh_index,
        (ms.root, ms.tri_offset, ms.tris, ms.node_box, ms.node_first, ms.node_count),
        np.array(b.link, dtype=np.int64),
        np.array(b.T_link_shape, dtype=np.float64).reshape(-1, 4, 4),
        np.array([s.bound_r for s in shapes], dtype=np.float64),
    )


_BVH_CACHE: dict[int, tuple[weakref.ref, MeshBVH]] = {}


def _mesh_bvh(s: Any) -> MeshBVH:
    """A robot mesh shape's BVH, cached per vertex array (the meshes are cached too)."""
    key = id(s.vertices)
    hit = _BVH_CACHE.get(key)
    if hit is not None and hit[0]() is s.vertices:
        return hit[1]
    bvh = MeshBVH.build(s.vertices, s.faces)
    _BVH_CACHE[key] = (weakref.ref(s.vertices, lambda _r: _BVH_CACHE.pop(key, None)), bvh)
    return bvh


def obstacle_args(geometry: SceneGeometry) -> tuple:
    """The obstacles for :func:`ff3d.verification.clearance.clearance_steps_nb` (the planner's
    BVHs, at the scene's poses): ``(Ts_obs_world, root, tri_offset, tri_end, tris,
    node_box, node_first, node_count, closed, convex, verts, vert_offset)``, then the
    clouds' eight arrays."""
    obs = geometry.obstacles
    cloud = obs.clouds[0] >= 0  # a cloud's slot: no triangles, its inflated box as root
    solids = [None if c else m for m, c in zip(geometry.solids, cloud)]
    tri_end = np.append(obs.tri_offset[1:], obs.n_triangles).astype(np.int64)
    closed = np.array([m is not None and m.closed for m in solids], dtype=np.bool_)
    convex = np.array([m is not None and m.convex for m in solids], dtype=np.bool_)
    verts = [
        m.vertices if c and m is not None else np.zeros((0, 3)) for m, c in zip(solids, convex)
    ]
    vert_offset = np.concatenate([[0], np.cumsum([len(v) for v in verts])]).astype(np.int64)
    node_box = obs.node_box
    if cloud.any():
        node_box = node_box.copy()
        for o in np.flatnonzero(cloud):
            index = obs.bvhs[o]
            assert isinstance(index, CloudIndex)
            node_box[obs.root[o]] = np.concatenate(
                [index.box[:3] - index.margin, index.box[3:] + index.margin]
            )
    return (
        obs.Ts_obs_world, obs.root, obs.tri_offset, tri_end, obs.tris, node_box,
        obs.node_first, obs.node_count, closed, convex,
        np.ascontiguousarray(np.concatenate(verts)), vert_offset, *obs.clouds,
    )  # fmt: skip


# ---------------------------------------------------------------------------------------
# joints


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
        for a, z in intervals(excess[:, i] > JOINT_LIMIT_TOL_RAD):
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
        for a, z in intervals(speed[:, i] > lim * (1 + JOINT_SPEED_REL_TOL)):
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
    "CLASS_NAMES",
    "STREAM_RADIUS_M",
    "TOOL_MIN_LENGTH_M",
    "TOOL_RADIUS_M",
    "body_args",
    "joint_limit_violations",
    "joint_speed_violations",
    "obstacle_args",
    "verify",
    "verify_inputs",
    "verify_reference",
]
