"""The exact check through FCL: the plain per-step twin of the fast path, and the verdict
on the contacts the fast path hands over.

FCL computes the distance between every body shape (FCL's box, sphere, cylinder, capsule
or BVH model of a mesh) and every obstacle mesh (a BVH model, plus its convex hull where
the mesh is convex), pair by pair, step by step.

- :func:`reference_distances` is the whole check done that way: per step a branch and
  bound over (shape, obstacle) pairs in increasing order of a lower bound of their
  distance (the posed shape's world AABB and bounding sphere against the obstacle's
  world AABB and its own box), each class's search ending when the bound reaches its
  best distance, every pair whose bound is below the contact tolerance computed (a
  collision or a touching contact is possible there; ``exhaustive``: every pair at
  every step). The tests hold :func:`ff3d.verification.check.verify` to it.
- :class:`FclScene` answers one pair at one step: its distance (a capsule also measured
  by its end spheres, FCL's sphere-triangle distance being exact where its capsule GJK
  errs long by up to about 1e-4 m near parallel faces), whether it collides (below
  :data:`~ff3d.verification.bodies.CONTACT_TOL_M`, :func:`fcl.collide` decides), its penetration
  depth (FCL's signed distance, EPA, against the convex hull, both ways round, held
  within a bound that EPA's occasional nonsense at touching contacts cannot pass), and
  whether a body is buried in an obstacle (a BVH is a surface: the generalised winding
  number of a point of the body).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import fcl
import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d.geometry.cloud import CloudIndex
from ff3d.geometry.transforms import FloatArray
from ff3d.planning.trajectory import PreparedPlan
from ff3d.verification.bodies import (
    CONTACT_TOL_M,
    STREAM,
    STREAM_SURFACE,
    WINDING_INSIDE,
    Bodies,
    Found,
    Inputs,
    Shape,
    class_search_start,
    shape_poses,
)
from ff3d.verification.fcl_cloud import CloudTwin

#: Points times triangles per winding-number block (bounds the temporary memory).
_WINDING_BLOCK = 1 << 20
#: FCL requests, never modified (python-fcl copies them into each query).
_DISTANCE = fcl.DistanceRequest()
_SIGNED_DISTANCE = fcl.DistanceRequest(enable_signed_distance=True)
_COLLIDE = fcl.CollisionRequest()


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


def obstacle_geometry(mesh: trimesh.Trimesh) -> _ObstacleGeometry:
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


def winding_numbers(points: FloatArray, triangles: FloatArray) -> FloatArray:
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


def _geometry(s: Shape, length: float | None = None) -> Any:
    """FCL's geometry of a shape (a capsule of ``length`` when given)."""
    if s.kind == "box":
        return fcl.Box(*map(float, 2.0 * s.half))
    if s.kind == "sphere":
        return fcl.Sphere(s.radius)
    if s.kind == "cylinder":
        return fcl.Cylinder(s.radius, 2.0 * float(s.half[2]))
    if s.kind == "capsule":
        return fcl.Capsule(s.radius, 2.0 * float(s.half[2]) if length is None else length)
    assert s.vertices is not None and s.faces is not None
    return _bvh(s.vertices, s.faces)


class FclScene:
    """The obstacles and the bodies as FCL objects: one (shape, obstacle) pair at a time,
    the shape posed by the caller (``pose`` (4, 4) world; ``half`` the stream's half
    length at that step)."""

    def __init__(self, prep: PreparedPlan, b: Bodies) -> None:
        scene = prep.scene
        self.shapes = b.all_shapes
        self.n_robot = b.n_robot
        O = len(scene.obstacles)
        self.T = np.array([o.T_world_obstacle for o in scene.obstacles], dtype=np.float64).reshape(
            O, 4, 4
        )
        bvhs = prep.geometry.obstacles.bvhs
        # a cloud is measured point by point (its twin); a mesh through its FCL models
        self.clouds = [
            CloudTwin(b, self.T[i]) if isinstance(b, CloudIndex) else None
            for i, b in enumerate(bvhs)
        ]
        self.geometry = [
            None if c is not None else obstacle_geometry(m)
            for c, m in zip(self.clouds, prep.geometry.meshes)
        ]
        self.objects = [
            None if g is None else fcl.CollisionObject(g.bvh, _transform(self.T[i]))
            for i, g in enumerate(self.geometry)
        ]
        self.convex = [
            None if g is None or g.convex is None
            else fcl.CollisionObject(g.convex, _transform(self.T[i]))
            for i, g in enumerate(self.geometry)
        ]  # fmt: skip
        self.loc_lo = np.array(
            [c.lo if c is not None else g.lo for c, g in zip(self.clouds, self.geometry)]  # type: ignore[union-attr]
        ).reshape(O, 3)
        self.loc_hi = np.array(
            [c.hi if c is not None else g.hi for c, g in zip(self.clouds, self.geometry)]  # type: ignore[union-attr]
        ).reshape(O, 3)
        corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
        self.lo, self.hi = np.empty((O, 3)), np.empty((O, 3))
        for i in range(O):
            c = self.loc_lo[i] + corners * (self.loc_hi[i] - self.loc_lo[i])
            w = c @ self.T[i, :3, :3].T + self.T[i, :3, 3]
            self.lo[i], self.hi[i] = w.min(axis=0), w.max(axis=0)
        self._robot = [fcl.CollisionObject(_geometry(s), fcl.Transform()) for s in b.shapes]
        self._streams: dict[float, Any] = {}
        self._sphere: dict[int, Any] = {}
        self.queries = 0

    def __len__(self) -> int:
        return len(self.objects)

    def body(self, j: int, pose: FloatArray, half: float) -> Any:
        """Shape j's FCL object at ``pose`` (the stream's of length ``2 half``, 1 nm)."""
        if j < self.n_robot:
            obj = self._robot[j]
        else:
            key = round(2.0 * half, 9)
            obj = self._streams.get(key)
            if obj is None:
                obj = fcl.CollisionObject(_geometry(self.shapes[j], key), fcl.Transform())
                self._streams[key] = obj
        obj.setTransform(_transform(pose))
        return obj

    def distance(self, j: int, o: int, pose: FloatArray, half: float) -> float:
        """FCL's distance of shape j (posed) to obstacle o; a capsule's also by its end
        spheres (exact where the nearest point is an end)."""
        s = self.shapes[j]
        cloud = self.clouds[o]
        if cloud is not None:  # the nearest point less the margin
            self.queries += 1
            centre = pose[:3, :3] @ s.center + pose[:3, 3]
            r = half + s.radius if j == self.n_robot else s.bound_r
            return cloud.distance(self.body(j, pose, half), centre, r)[0]
        d = float(
            fcl.distance(self.objects[o], self.body(j, pose, half), _DISTANCE, fcl.DistanceResult())
        )
        self.queries += 1
        if d > 0.0 and s.kind == "capsule":
            sph = self._sphere.get(j)
            if sph is None:
                sph = self._sphere[j] = fcl.CollisionObject(fcl.Sphere(s.radius), fcl.Transform())
            h = half if j == self.n_robot else float(s.half[2])
            a = pose[:3, 2] * h
            for e in (pose[:3, 3] - a, pose[:3, 3] + a):
                sph.setTransform(fcl.Transform(e))
                d = min(
                    d, float(fcl.distance(self.objects[o], sph, _DISTANCE, fcl.DistanceResult()))
                )
        return d

    def contact(self, j: int, o: int, pose: FloatArray, half: float) -> tuple[float, bool]:
        """``(distance, collides)``: a distance at or below 0 collides, and one below
        :data:`CONTACT_TOL_M` when :func:`fcl.collide` says so."""
        d = self.distance(j, o, pose, half)
        if self.clouds[o] is not None:
            return d, d <= 0.0  # within the margin of a scanned point
        hit = d <= 0.0 or (
            d < CONTACT_TOL_M
            and fcl.collide(
                self.objects[o], self.body(j, pose, half), _COLLIDE, fcl.CollisionResult()
            )
            > 0
        )
        return d, hit

    def penetration(self, j: int, o: int, pose: FloatArray, half: float, at_least: float) -> float:
        """Minus the penetration depth of shape j in obstacle o: FCL's signed distance
        (EPA) against the convex obstacle, both ways round, the deeper, kept within
        [at_least, the depth bound]; ``-at_least`` where the obstacle or the shape is not
        convex."""
        if self.clouds[o] is not None:  # how far into the margin of the nearest point
            return min(self.distance(j, o, pose, half), -at_least)
        cobj = self.convex[o]
        if cobj is None or self.shapes[j].kind == "mesh":
            return -at_least
        obj = self.body(j, pose, half)
        sd = min(
            fcl.distance(cobj, obj, _SIGNED_DISTANCE, fcl.DistanceResult()),
            fcl.distance(obj, cobj, _SIGNED_DISTANCE, fcl.DistanceResult()),
        )
        depth = -float(sd) if math.isfinite(sd) else 0.0
        ub = self.bounds(pose[None, None], j, np.array([half]))[1][0, 0, o]
        return -max(at_least, min(depth, float(ub)))

    def inside(self, j: int, o: int, pose: FloatArray) -> bool:
        """Whether shape j's reference point (posed) is inside obstacle o's mesh."""
        if self.clouds[o] is not None:
            return False  # a cloud has no inside: its points' margins are what collides
        p = pose[:3, :3] @ self.shapes[j].ref + pose[:3, 3]
        loc = (p - self.T[o, :3, 3]) @ self.T[o, :3, :3]
        if np.any(loc < self.loc_lo[o]) or np.any(loc > self.loc_hi[o]):
            return False
        geo = self.geometry[o]
        assert geo is not None  # a mesh (a cloud returned above)
        return bool(abs(winding_numbers(loc[None], geo.triangles)[0]) > WINDING_INSIDE)

    def bounds(self, poses: FloatArray, j0: int, half: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Lower bounds of the distance and upper bounds of the penetration depth
        ``(n, s, O)`` of shapes ``j0..j0+s-1`` at poses (n, s, 4, 4) (``half`` (n,) the
        stream's half lengths), from the posed shape's world AABB and bounding sphere
        against the obstacle's world AABB and its own (tighter when rotated) box.

        Translating a convex body by min(b2 - a1, b1 - a2) along a direction, where its
        projection is within [a1, b1] and the convex obstacle's within [a2, b2], separates
        them: over the world and the obstacle's axes, a bound on the penetration depth
        that catches EPA's occasional nonsense at degenerate (touching) contacts.
        """
        n, S, O = poses.shape[0], poses.shape[1], len(self)
        lb = np.zeros((n, S, O))
        depth_ub = np.zeros((n, S, O))
        if not (n and O):
            return lb, depth_ub
        Ts_obs = self.T
        for jj in range(S):
            j = j0 + jj
            hl = half if j == self.n_robot else None
            lo, hi, c, rb = _world_bounds(self.shapes[j], poses[:, jj], hl)
            gap = np.maximum(self.lo[None] - hi[:, None], lo[:, None] - self.hi[None])
            lb_box = np.linalg.norm(np.clip(gap, 0.0, None), axis=-1)
            c_loc = np.einsum(
                "oji,toj->toi", Ts_obs[:, :3, :3], c[:, None] - Ts_obs[None, :, :3, 3]
            )
            out = np.clip(
                np.maximum(self.loc_lo[None] - c_loc, c_loc - self.loc_hi[None]), 0.0, None
            )
            lb_sph = np.clip(np.linalg.norm(out, axis=-1) - rb[:, None], 0.0, None)
            lb[:, jj] = np.maximum(lb_box, lb_sph)
            r3 = rb[:, None, None]
            ub_world = np.minimum(self.hi[None] - lo[:, None], hi[:, None] - self.lo[None])
            ub_loc = np.minimum(self.loc_hi[None] - (c_loc - r3), (c_loc + r3) - self.loc_lo[None])
            depth_ub[:, jj] = np.minimum(ub_world.min(axis=-1), ub_loc.min(axis=-1))
        return lb, np.clip(depth_ub, 0.0, None)


def _world_bounds(
    s: Shape, Ts: FloatArray, half_len: FloatArray | None = None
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


# ---------------------------------------------------------------------------------------
# the twin: every step through FCL


def reference_distances(
    prep: PreparedPlan, inp: Inputs, b: Bodies, *, exhaustive: bool = False
) -> Found:
    """The exact check through FCL alone, step by step (see the module's docstring)."""
    fs = FclScene(prep, b)
    T, S, O = inp.n_steps, b.n_robot + 1, len(fs)
    poses = shape_poses(prep, inp, b, 0, T)
    half, present = b.stream.half_length, b.stream.present
    dist = np.full((T, S, O), np.inf)
    colliding = np.zeros((T, S, O), dtype=bool)
    if T and O:
        lb = fs.bounds(poses, 0, half)[0]
        lb[~present, S - 1] = np.inf
        flat_lb = lb.reshape(T, S * O)
        order = np.argsort(flat_lb, axis=1, kind="stable").tolist()
        lb_list = flat_lb.tolist()
        for k in range(T):
            _reference_step(
                fs, b, inp, poses[k], k, order[k], lb_list[k], dist[k], colliding[k], exhaustive
            )
    by_class, arg = _class_minima(b, inp.painted, dist)
    hits = [(int(k), int(j), int(o), float(dist[k, j, o])) for k, j, o in np.argwhere(colliding)]
    return Found(by_class, arg, hits, fs.queries)


def _reference_step(
    fs: FclScene, b: Bodies, inp: Inputs, poses_k: FloatArray, k: int, order: list[int],
    lbk: list[float], dist: FloatArray, colliding: NDArray[np.bool_], exhaustive: bool,
) -> None:  # fmt: skip
    """One step of the twin: the branch and bound per class, then the buried bodies
    among the pairs whose bounds overlap (``dist``, ``colliding`` (S, O) in place)."""
    O = len(fs)
    painted = int(inp.painted[k])
    half = float(b.stream.half_length[k])
    best = class_search_start(b, O, painted, k)
    shapes = b.all_shapes
    candidates = []
    for p in order:
        lo_b = lbk[p]
        j, o = divmod(p, O)
        g = shapes[j].cls
        if g == STREAM and o == painted:
            g = STREAM_SURFACE
        if lo_b >= CONTACT_TOL_M and not exhaustive:  # (nearer could be a touching contact)
            if lo_b >= max(best):
                break
            if lo_b >= best[g]:
                continue
        if lo_b == math.inf:
            continue  # no stream body at this step
        d, hit = fs.contact(j, o, poses_k[j], half)
        if hit:
            d = fs.penetration(j, o, poses_k[j], half, 0.0)
            colliding[j, o] = True
        elif lo_b <= 0.0:
            candidates.append((j, o))
        dist[j, o] = d
        best[g] = min(best[g], d)
    for j, o in candidates:  # a BVH is a surface: a body inside it is clear of it
        if fs.inside(j, o, poses_k[j]):
            colliding[j, o] = True
            dist[j, o] = fs.penetration(j, o, poses_k[j], half, float(dist[j, o]))


def _class_minima(
    b: Bodies, painted: NDArray[np.int64], dist: FloatArray
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Each class's smallest distance per step (C, T) and its pair (C, T) from every
    distance found (T, S, O; inf where not computed)."""
    T, S, O = dist.shape
    by_class = np.full((4, T), np.inf)
    arg = np.full((4, T), -1, dtype=np.int64)
    if not (T and O):
        return by_class, arg
    rows = np.arange(T)
    cls = np.broadcast_to(np.array([s.cls for s in b.all_shapes])[None, :, None], (T, S, O)).copy()
    has = painted >= 0
    cls[rows[has], S - 1, painted[has]] = STREAM_SURFACE
    flat_cls = cls.reshape(T, S * O)
    flat = dist.reshape(T, S * O)
    for c in range(4):
        d = np.where(flat_cls == c, flat, np.inf)
        p = d.argmin(axis=1)
        by_class[c] = d[rows, p]
        arg[c] = np.where(np.isfinite(by_class[c]), p, -1)
    return by_class, arg


# ---------------------------------------------------------------------------------------
# the fast path's contacts


def resolve_events(
    prep: PreparedPlan, inp: Inputs, b: Bodies, fs: FclScene, events: NDArray[np.int64]
) -> list[tuple[int, int, int, float, bool]]:
    """FCL's verdict on the pairs the fast path hands over, as the twin gives it: ``events``
    (E, 4) ``(step, shape, obstacle, kind)`` (a contact within the tolerance, or a body
    whose point is inside the obstacle). Returns ``(step, shape, obstacle, distance,
    collides)`` per event."""
    out = []
    for k, j, o, _kind in events.tolist():
        pose = shape_poses(prep, inp, b, k, k + 1)[0, j]
        half = float(b.stream.half_length[k])
        d, hit = fs.contact(j, o, pose, half)
        if hit:
            d = fs.penetration(j, o, pose, half, 0.0)
        elif fs.inside(j, o, pose):  # buried, as the twin finds it
            hit = True
            d = fs.penetration(j, o, pose, half, d)
        out.append((k, j, o, d, hit))
    return out
