"""What the exact check measures, shared by its fast path and its FCL twin: the plan's
arrays checked, the bodies (the robot's collision shapes, the gun, the stream) and their
classes, their world poses per step, the surface painted at each step, and what the
distances found become (each class's minimum, the clearance, the collision intervals).

Nothing here computes a distance (:mod:`ff3d.geometry.distance` does, and FCL in
:mod:`ff3d.verification.fcl`); :mod:`ff3d.verification.check` puts the parts together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.robot import Robot
from ff3d.planning.trajectory import PreparedPlan, Trajectory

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
#: Below this distance (m) a pair is a possible contact: FCL decides it, asked also
#: :func:`fcl.collide`, so that a touching contact GJK reports as a tiny positive
#: distance still counts as a collision.
CONTACT_TOL_M = 1e-6
#: A point whose generalised winding number about an obstacle's mesh exceeds this is
#: inside it (1 inside a closed mesh, 0 outside; meshes with holes give fractions).
WINDING_INSIDE = 0.5

#: The body classes whose minimum distances are kept exactly, per step: the robot's links,
#: the tool (gun), the stream against every obstacle but the surface it paints at that
#: step, and the stream against that surface (its end stops ``stream_stop_m`` short of
#: the spot, so this one is the intended near-contact, not a clearance of the arm).
ROBOT, TOOL, STREAM, STREAM_SURFACE = 0, 1, 2, 3
CLASS_NAMES = ("robot", "tool", "stream", "stream_surface")


# ---------------------------------------------------------------------------------------
# the plan's arrays


@dataclass(eq=False)
class Inputs:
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


def checked_inputs(traj: Trajectory, prep: PreparedPlan, stream_stop_m: float | None) -> Inputs:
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
    return Inputs(q, nozzle, spot, times, stop, painted_obstacle(prep, T))


def painted_obstacle(prep: PreparedPlan, n_steps: int) -> NDArray[np.int64]:
    """(T,) the obstacle whose surface the spot is on at each step: the path's work
    surface (every step of a plan is on it), -1 without a path or that obstacle."""
    names = [o.name for o in prep.scene.obstacles]
    path = prep.scene.path
    o = names.index(path.surface) if path is not None and path.surface in names else -1
    return np.full(n_steps, o, dtype=np.int64)


# ---------------------------------------------------------------------------------------
# the bodies


@dataclass(eq=False)
class Shape:
    """One collision shape of a body, in its own frame.

    ``kind`` is box (``half`` = half extents), sphere (``radius``), cylinder and capsule
    (``radius``, ``half`` = (0, 0, half length) along local z) or mesh (``vertices``,
    ``faces``; ``center``, ``half``: its local AABB). ``ref`` is a point of the body in
    the shape frame (for the inside test), ``bound_r`` the radius of a sphere about
    ``center`` holding it. ``cls`` is its class (:data:`CLASS_NAMES`).
    """

    body: int
    cls: int
    kind: str
    half: FloatArray
    radius: float = 0.0
    center: FloatArray = field(default_factory=lambda: np.zeros(3))
    ref: FloatArray = field(default_factory=lambda: np.zeros(3))
    bound_r: float = 0.0
    vertices: FloatArray | None = None
    faces: NDArray[np.int64] | None = None


@lru_cache(maxsize=64)
def _robot_mesh(path: Path, scale: tuple[float, ...]) -> tuple[FloatArray, NDArray[np.int64]]:
    import trimesh  # only a robot with mesh collision geometry needs it

    m = trimesh.load(str(path), force="mesh")
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise ValueError(f"{path}: robot collision mesh holds no triangles")
    return np.asarray(m.vertices, dtype=np.float64) * np.asarray(scale), np.asarray(
        m.faces, dtype=np.int64
    )


def frames_along(u: FloatArray) -> FloatArray:
    """(N, 3, 3) rotations whose z axes are the unit vectors ``u`` (N, 3)."""
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    a = np.zeros_like(u)
    a[np.abs(u[:, 0]) < 0.9, 0] = 1.0
    a[np.abs(u[:, 0]) >= 0.9, 1] = 1.0
    x = np.cross(a, u)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(u, x), u], axis=2)


def robot_shape(body: int, kind: str, size: tuple[float, ...], mesh_path: Path | None) -> Shape:
    """A link's collision primitive (URDF sizes: box x, y, z; sphere r; cylinder r,
    length; mesh scale x, y, z)."""
    if kind == "box":
        half = 0.5 * np.asarray(size, dtype=np.float64)
        return Shape(body, ROBOT, "box", half, bound_r=float(np.linalg.norm(half)))
    if kind == "sphere":
        r = float(size[0])
        return Shape(body, ROBOT, "sphere", np.full(3, r), r, bound_r=r)
    if kind == "cylinder":
        r, length = float(size[0]), float(size[1])
        half = np.array([0.0, 0.0, 0.5 * length])
        return Shape(body, ROBOT, "cylinder", half, r, bound_r=math.hypot(r, 0.5 * length))
    if kind == "mesh":
        if mesh_path is None:
            raise ValueError("mesh collision shape without a mesh file")
        v, f = _robot_mesh(mesh_path, tuple(size))
        lo, hi = v.min(axis=0), v.max(axis=0)
        c = 0.5 * (lo + hi)
        return Shape(
            body,
            ROBOT,
            "mesh",
            0.5 * (hi - lo),
            center=c,
            ref=v[0].copy(),
            bound_r=float(np.linalg.norm(v - c, axis=1).max()),
            vertices=v,
            faces=f,
        )
    raise ValueError(f"unknown collision shape kind {kind!r}")


def capsule(body: int, cls: int, radius: float, length: float) -> Shape:
    """A capsule of ``radius`` about a segment of ``length`` along z, centred."""
    return Shape(
        body, cls, "capsule", np.array([0.0, 0.0, 0.5 * length]), radius,
        bound_r=0.5 * length + radius,
    )  # fmt: skip


@dataclass(eq=False)
class Stream:
    """The stream body per step: a capsule along ``length`` (T,) m of the segment from the
    nozzle towards the spot (none where ``present`` is False), posed at ``poses``
    (T, 4, 4); ``shape`` is its template (radius, body, class; its half length is
    ``half_length`` (T,) per step)."""

    length: FloatArray
    half_length: FloatArray
    present: NDArray[np.bool_]
    poses: FloatArray
    shape: Shape


@dataclass(eq=False)
class Bodies:
    """The bodies (the links with collision geometry, then the tool, then the stream)
    and their shapes: ``shapes`` the robot's (the links', then the gun's), shape i fixed
    to link ``link[i]`` at ``T_link_shape[i]``, and the stream's (last, posed per step)."""

    body_names: list[str]
    shapes: list[Shape]
    link: list[int]
    T_link_shape: list[FloatArray]
    stream: Stream

    @property
    def all_shapes(self) -> list[Shape]:
        """The robot's shapes, then the stream's (the order of every per-shape array)."""
        return [*self.shapes, self.stream.shape]

    @property
    def n_robot(self) -> int:
        return len(self.shapes)


def bodies(prep: PreparedPlan, inp: Inputs) -> Bodies:
    """The links' collision shapes (one body per link, chain order), the tool capsule
    from the flange to the nozzle (when the tool offset is long enough to be one), and the
    stream: a capsule about the segment nozzle -> (spot - stop along the stream)."""
    names, shapes, link, T_ls = robot_bodies(prep.robot, prep.scene.robot.T_flange_nozzle)
    names.append("stream")
    return Bodies(names, shapes, link, T_ls, _stream(inp, body=len(names) - 1))


def robot_bodies(
    robot: Robot, T_flange_nozzle: FloatArray
) -> tuple[list[str], list[Shape], list[int], list[FloatArray]]:
    """The robot's bodies (:func:`bodies` without the stream): their names, shapes, the
    link each shape is fixed to and its pose there."""
    names: list[str] = []
    shapes, link, T_ls = [], [], []
    for cs in robot.collision:
        name = robot.link_names[cs.link]
        if name not in names:
            names.append(name)
        shapes.append(robot_shape(names.index(name), cs.kind, cs.size, cs.mesh_path))
        link.append(cs.link)
        T_ls.append(np.asarray(cs.T_link_shape, dtype=np.float64))
    t_tool = np.asarray(T_flange_nozzle, dtype=np.float64)[:3, 3]
    tool_len = float(np.linalg.norm(t_tool))
    if tool_len > TOOL_MIN_LENGTH_M:
        names.append("tool")
        shapes.append(capsule(len(names) - 1, TOOL, TOOL_RADIUS_M, tool_len))
        link.append(robot.n_links - 1)  # the flange (tip link)
        T_tool = np.eye(4)
        T_tool[:3, :3] = frames_along(t_tool / tool_len)[0]
        T_tool[:3, 3] = 0.5 * t_tool
        T_ls.append(T_tool)
    return names, shapes, link, T_ls


def _stream(inp: Inputs, *, body: int) -> Stream:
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
    poses[present, :3, :3] = frames_along(u[present])
    poses[:, :3, 3] = nozzle + half[:, None] * u
    return Stream(length, half, present, poses, capsule(body, STREAM, STREAM_RADIUS_M, 1.0))


def shape_poses(prep: PreparedPlan, inp: Inputs, b: Bodies, k0: int, k1: int) -> FloatArray:
    """World poses (k1 - k0, S, 4, 4) of every shape (the robot's by forward kinematics
    of the planned joints, the stream's last) at steps k0..k1-1."""
    n, S = k1 - k0, b.n_robot + 1
    poses = np.empty((n, S, 4, 4))
    if n and b.n_robot:
        Ts_link = prep.robot.fk(inp.q[k0:k1])
        poses[:, : b.n_robot] = Ts_link[:, b.link] @ np.asarray(b.T_link_shape)[None]
    poses[:, -1] = b.stream.poses[k0:k1]
    return poses


def class_search_start(b: Bodies, n_obstacles: int, painted: int, k: int) -> list[float]:
    """The best distance per class a search at step k starts from: inf for a class with
    something to measure, -inf for one without (it must not hold the search open)."""
    has = [False] * len(CLASS_NAMES)
    for s in b.shapes:
        has[s.cls] = True
    if b.stream.present[k]:
        has[STREAM_SURFACE] = painted >= 0
        has[STREAM] = n_obstacles > (1 if painted >= 0 else 0)
    return [math.inf if h else -math.inf for h in has]


# ---------------------------------------------------------------------------------------
# what the distances become


@dataclass(eq=False)
class Minima:
    """Per step: ``by_class`` (C, T) the smallest distance of each body class
    (:data:`CLASS_NAMES`; inf where it has nothing to measure), ``clearance`` (T,) the
    smallest of the robot, tool and stream classes and of a stream-surface collision,
    and the body and obstacle at it (-1 where nothing was measured)."""

    by_class: FloatArray
    clearance: FloatArray
    nearest_body: NDArray[np.int64]
    nearest_obstacle: NDArray[np.int64]


def minima(b: Bodies, n_obstacles: int, by_class: FloatArray, arg: NDArray[np.int64]) -> Minima:
    """The clearance per step from each class's minimum ``by_class`` (C, T) and its pair
    ``arg`` (C, T) (``shape * n_obstacles + obstacle``, -1 none): the robot, tool and
    stream classes, and the stream against its painted surface where that collides."""
    T = by_class.shape[1]
    real = by_class.copy()
    real[STREAM_SURFACE] = np.where(real[STREAM_SURFACE] <= 0.0, real[STREAM_SURFACE], np.inf)
    if T == 0:
        none = np.zeros(0, dtype=np.int64)
        return Minima(by_class, np.zeros(0), none, none.copy())
    c_best = real.argmin(axis=0)
    rows = np.arange(T)
    clearance = real[c_best, rows]
    pair = arg[c_best, rows]
    found = np.isfinite(clearance) & (pair >= 0)
    shape_body = np.array([s.body for s in b.all_shapes], dtype=np.int64)
    safe = np.where(found, pair, 0)
    return Minima(
        by_class=by_class,
        clearance=clearance,
        nearest_body=np.where(found, shape_body[safe // max(n_obstacles, 1)], -1),
        nearest_obstacle=np.where(found, safe % max(n_obstacles, 1), -1).astype(np.int64),
    )


@dataclass(eq=False)
class Found:
    """What a check found: ``by_class`` (C, T) each class's smallest distance and ``arg``
    (C, T) its pair (``shape * O + obstacle``, -1 none); ``hits`` the colliding
    ``(step, shape, obstacle, distance)``; ``queries`` the FCL distance queries made."""

    by_class: FloatArray
    arg: NDArray[np.int64]
    hits: list[tuple[int, int, int, float]]
    queries: int


def intervals(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Runs of True in a (T,) mask, as inclusive (first, last) step pairs."""
    if not mask.any():
        return []
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b) - 1) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def collision_intervals(
    b: Bodies,
    obstacle_names: tuple[str, ...],
    hits: list[tuple[int, int, int, float]],
    times: FloatArray,
) -> list[dict[str, Any]]:
    """Intervals of consecutive colliding steps per (body, obstacle), with their times and
    smallest distance, from the colliding ``(step, shape, obstacle, distance)``; sorted by
    first step, body and obstacle."""
    shapes = b.all_shapes
    by_pair: dict[tuple[int, int], list[tuple[int, float]]] = {}
    for k, j, o, d in hits:
        by_pair.setdefault((shapes[j].body, o), []).append((k, d))
    T = len(times)
    collisions: list[dict[str, Any]] = []
    for (body, o), kd in by_pair.items():
        ks = np.array([k for k, _ in kd], dtype=np.int64)
        mask = np.zeros(T, dtype=bool)
        mask[ks] = True
        dmin = np.full(T, np.inf)
        np.minimum.at(dmin, ks, np.array([d for _, d in kd]))
        for a, z in intervals(mask):
            collisions.append(
                {
                    "body": b.body_names[body],
                    "obstacle": obstacle_names[o],
                    "first_step": a,
                    "last_step": z,
                    "first_time_s": float(times[a]),
                    "last_time_s": float(times[z]),
                    "min_distance_m": float(dmin[a : z + 1].min()),
                }
            )
    names = b.body_names
    collisions.sort(key=lambda c: (c["first_step"], names.index(c["body"]), c["obstacle"]))
    return collisions
