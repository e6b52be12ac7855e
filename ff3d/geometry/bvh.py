"""Obstacle surfaces as triangle meshes with a bounding-volume hierarchy, and the exact
minimum of the ellipsoid ratio Cx over them.

For foci A, B the quantity ``f(p) = |p - A| + |p - B|`` (Cx = f / |A - B|, paper eq. 6) is
convex, so its minimum over a triangle has a closed form: the unconstrained minimum over
the triangle's plane (the mirror point, or the crossing point when A and B are on
opposite sides) if it falls inside the triangle, else the minimum over the three edges,
each again closed form (unfold A and B about the edge line). Nothing is sampled.

Each obstacle keeps its own BVH in its local frame. Cx is invariant under rigid motions,
so a query moves the foci into the obstacle's frame: moving an obstacle (dragging it in
the app) changes one 4x4 pose and rebuilds nothing. A branch-and-bound walk of the
BVH, with the lower bound ``dist(A, box) + dist(B, box)``, finds the exact global
minimum over all obstacles while visiting O(log n) nodes. The compiled query is
:mod:`ff3d.geometry.focal`'s; this module builds what it searches.

An obstacle may instead be a point cloud (:mod:`ff3d.geometry.cloud`): an
:class:`ObstacleSet` holds meshes and clouds side by side, and the query takes the
smaller of the two searches.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d._compile import key_on_sources
from ff3d.errors import MeshError
from ff3d.geometry.cloud import CloudIndex, concat_clouds
from ff3d.geometry.focal import (
    MAX_CULLED_TRIANGLES,
    STACK_SIZE,
    focal_work,
    min_focal_sum_nb,
    triangle_normals_nb,
)
from ff3d.geometry.transforms import FloatArray

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: Triangles per BVH leaf (2: a box face, or any quad, is one leaf with a tight box).
LEAF_SIZE = 2


@dataclass(frozen=True, eq=False)
class MeshBVH:
    """A triangle mesh in its own frame with its BVH.

    The node layout is compact for the cache: ``node_box[i] = (lo, hi)`` in one row, and
    ``node_first[i]`` is the first child (the second is ``first + 1``) of an inner node or
    the first triangle of a leaf (``node_count[i] > 0``).

    Attributes:
        triangles: ``(n, 3, 3)`` vertex coordinates of each triangle (m), BVH order.
        face_index: ``(n,)`` index of each triangle in the source mesh's faces.
        node_box: ``(m, 6)`` node AABBs, ``lo`` then ``hi``.
        node_first: ``(m,)`` first child or first triangle.
        node_count: ``(m,)`` triangles in a leaf, 0 for inner nodes.
        convex: the mesh is a closed convex solid with outward faces and at most
            :data:`MAX_CULLED_TRIANGLES` triangles (a box, a wedge): the min-Cx query
            then tests only the triangles that face a focus (:mod:`ff3d.geometry.focal`).
    """

    triangles: FloatArray
    face_index: NDArray[np.int64]
    node_box: FloatArray
    node_first: NDArray[np.int64]
    node_count: NDArray[np.int64]
    convex: bool = False

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @staticmethod
    def build(vertices: ArrayLike, faces: ArrayLike) -> MeshBVH:
        """Build from ``vertices (V, 3)`` and ``faces (F, 3)`` (indices)."""
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise MeshError(
                f"mesh: expected vertices (V, 3) and faces (F, 3), got {v.shape} and {f.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise MeshError("mesh: vertices contain NaN or infinite values")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"mesh: face indices outside 0..{len(v) - 1}")
        tris = np.ascontiguousarray(v[f])
        n = len(tris)
        max_nodes = 2 * n + 1  # a binary tree with at most n leaves
        order = np.arange(n, dtype=np.int64)
        box = np.empty((max_nodes, 6))
        first = np.zeros(max_nodes, dtype=np.int64)
        count = np.zeros(max_nodes, dtype=np.int64)
        m = _build_nb(tris, order, box, first, count, LEAF_SIZE)
        return MeshBVH(
            triangles=np.ascontiguousarray(tris[order]),
            face_index=order,
            node_box=box[:m].copy(),
            node_first=first[:m].copy(),
            node_count=count[:m].copy(),
            convex=n <= MAX_CULLED_TRIANGLES and closed_convex(v, f),
        )


def closed_convex(vertices: FloatArray, faces: NDArray[np.int64]) -> bool:
    """The faces close a convex solid and wind outwards: every edge is met once in each
    direction, every vertex is on or behind every face's plane (to 1e-9 of the mesh's
    size), and the enclosed volume is positive."""
    f = np.asarray(faces, dtype=np.int64)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    forward = {(int(a), int(b)) for a, b in edges}
    if len(forward) != len(edges) or any((b, a) not in forward for a, b in forward):
        return False
    tri = vertices[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    size = float(np.ptp(vertices, axis=0).max())
    if size <= 0.0 or np.any(np.linalg.norm(n, axis=1) <= 1e-12 * size * size):
        return False
    n /= np.linalg.norm(n, axis=1)[:, None]
    heights = np.einsum("fk,vk->fv", n, vertices) - np.einsum("fk,fk->f", n, tri[:, 0])[:, None]
    volume = float(np.einsum("fk,fk->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))) / 6.0
    return bool(heights.max() <= 1e-9 * size and volume > 0.0)


@nb.njit(cache=True)
def _build_nb(tris, order, box, first, count, leaf_size):  # pragma: no cover
    """Top-down object-median split on the longest axis of the centroid bounds; the two
    children of a node are allocated next to each other."""
    n = tris.shape[0]
    cent = np.empty((n, 3))
    tlo = np.empty((n, 3))
    thi = np.empty((n, 3))
    for i in range(n):
        for a in range(3):
            x0, x1, x2 = tris[i, 0, a], tris[i, 1, a], tris[i, 2, a]
            tlo[i, a] = min(x0, min(x1, x2))
            thi[i, a] = max(x0, max(x1, x2))
            cent[i, a] = (x0 + x1 + x2) / 3.0
    stack = np.empty((STACK_SIZE, 3), dtype=np.int64)  # (node, begin, end)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
    sp = 1
    n_nodes = 1
    clo = np.empty(3)
    chi = np.empty(3)
    while sp > 0:
        sp -= 1
        node, b, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        for a in range(3):
            box[node, a] = math.inf
            box[node, 3 + a] = -math.inf
            clo[a] = math.inf
            chi[a] = -math.inf
        for k in range(b, e):
            i = order[k]
            for a in range(3):
                box[node, a] = min(box[node, a], tlo[i, a])
                box[node, 3 + a] = max(box[node, 3 + a], thi[i, a])
                clo[a] = min(clo[a], cent[i, a])
                chi[a] = max(chi[a], cent[i, a])
        if e - b <= leaf_size:
            first[node] = b
            count[node] = e - b
            continue
        axis = 0
        ext = chi[0] - clo[0]
        for a in range(1, 3):
            if chi[a] - clo[a] > ext:
                ext = chi[a] - clo[a]
                axis = a
        seg = order[b:e].copy()
        keys = np.empty(e - b)
        for k in range(e - b):
            keys[k] = cent[seg[k], axis]
        srt = np.argsort(keys, kind="mergesort")
        for k in range(e - b):
            order[b + k] = seg[srt[k]]
        mid = (b + e) // 2
        child = n_nodes
        n_nodes += 2
        first[node] = child
        count[node] = 0
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = child + 1, mid, e
        sp += 1
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = child, b, mid
        sp += 1
    return n_nodes


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Every obstacle's BVH concatenated for the compiled queries, plus their poses.

    Build once with :meth:`from_bvhs`; :meth:`with_poses` and :meth:`with_active`
    return cheap copies sharing the triangle and node arrays (safe to hand to a planner
    thread while the user keeps editing). An entry of ``bvhs`` may be a
    :class:`~ff3d.geometry.cloud.CloudIndex`: a cloud's slot in the mesh arrays holds no
    triangles under a root box that no query enters, and its points are in ``clouds``.
    """

    names: tuple[str, ...]
    bvhs: tuple[MeshBVH | CloudIndex, ...]
    Ts_world_obs: FloatArray  # (n, 4, 4)
    Ts_obs_world: FloatArray  # (n, 4, 4)
    active: NDArray[np.bool_]  # (n,)
    root: NDArray[np.int64]
    tri_offset: NDArray[np.int64]
    tris: FloatArray
    tri_normal: FloatArray  # (n_tris, 4) focal.triangle_normals_nb of tris
    node_box: FloatArray
    node_first: NDArray[np.int64]
    node_count: NDArray[np.int64]
    convex: NDArray[np.bool_]  # (n,) MeshBVH.convex of each
    clouds: tuple = ()  # ff3d.geometry.cloud.concat_clouds of the clouds among bvhs

    @staticmethod
    def from_bvhs(
        names: list[str] | tuple[str, ...],
        bvhs: Sequence[MeshBVH | CloudIndex],
        Ts_world_obs: ArrayLike,
    ) -> ObstacleSet:
        Ts = np.asarray(Ts_world_obs, dtype=np.float64).reshape(len(bvhs), 4, 4)
        parts = tuple(b if isinstance(b, CloudIndex) else None for b in bvhs)
        meshes = [_NO_MESH if isinstance(b, CloudIndex) else b for b in bvhs]
        roots, offsets, firsts = [], [], []
        node_base = tri_base = 0
        for b in meshes:
            roots.append(node_base)
            offsets.append(tri_base)
            # inner nodes point at children: shift them into the concatenated node array;
            # leaves point at triangles, shifted at query time by the obstacle's offset
            firsts.append(np.where(b.node_count == 0, b.node_first + node_base, b.node_first))
            node_base += len(b.node_box)
            tri_base += b.n_triangles

        def cat(parts: list, shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
            return (
                np.ascontiguousarray(np.concatenate(parts))
                if parts
                else np.zeros(shape, dtype=dtype)
            )

        tris = cat([b.triangles for b in meshes], (0, 3, 3))
        return ObstacleSet(
            names=tuple(names),
            bvhs=tuple(bvhs),
            Ts_world_obs=np.ascontiguousarray(Ts),
            Ts_obs_world=np.ascontiguousarray(np.linalg.inv(Ts))
            if len(Ts)
            else np.zeros((0, 4, 4)),
            active=np.ones(len(bvhs), dtype=np.bool_),
            root=np.array(roots, dtype=np.int64),
            tri_offset=np.array(offsets, dtype=np.int64),
            tris=tris,
            node_box=cat([b.node_box for b in meshes], (0, 6)),
            node_first=cat(firsts, (0,), np.int64),
            node_count=cat([b.node_count for b in meshes], (0,), np.int64),
            convex=np.array([b.convex for b in meshes], dtype=np.bool_),
            clouds=concat_clouds(parts),
            tri_normal=triangle_normals_nb(tris),
        )

    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_triangles(self) -> int:
        return int(self.tris.shape[0])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no obstacle {name!r}; obstacles: {', '.join(self.names)}") from None

    def with_poses(self, Ts_world_obs: ArrayLike) -> ObstacleSet:
        Ts = np.ascontiguousarray(
            np.asarray(Ts_world_obs, dtype=np.float64).reshape(len(self), 4, 4)
        )
        return _replace(self, Ts_world_obs=Ts, Ts_obs_world=np.ascontiguousarray(np.linalg.inv(Ts)))

    def with_active(self, active: ArrayLike) -> ObstacleSet:
        return _replace(self, active=np.asarray(active, dtype=np.bool_).reshape(len(self)).copy())

    def kernel_args(self) -> tuple:
        """The obstacles for the compiled queries (:mod:`ff3d.geometry.focal`):
        ``(Ts_obs_world, Ts_world_obs, active, root, tri_offset, tris, node_box,
        node_first, node_count, convex)``, the clouds' eight arrays
        (:func:`ff3d.geometry.cloud.concat_clouds`), then the triangles' unit normals
        (:func:`ff3d.geometry.focal.triangle_normals_nb`)."""
        return (
            self.Ts_obs_world,
            self.Ts_world_obs,
            self.active,
            self.root,
            self.tri_offset,
            self.tris,
            self.node_box,
            self.node_first,
            self.node_count,
            self.convex,
            *self.clouds,
            self.tri_normal,
        )

    def scratch(self) -> NDArray[np.int64]:
        """The int64 scratch of :func:`~ff3d.geometry.focal.min_focal_sum_nb` (one per
        thread)."""
        return np.empty(STACK_SIZE + len(self), dtype=np.int64)

    def work(self) -> FloatArray:
        """The float64 scratch of :func:`~ff3d.geometry.focal.min_focal_sum_work_nb`
        (one per thread)."""
        return focal_work(len(self))

    def world_triangles(self, obstacle: int) -> FloatArray:
        """``(n, 3, 3)`` triangles of one obstacle in the world frame."""
        b = self.bvhs[obstacle]
        if isinstance(b, CloudIndex):
            return np.zeros((0, 3, 3))
        T = self.Ts_world_obs[obstacle]
        return np.einsum("ij,nkj->nki", T[:3, :3], b.triangles) + T[:3, 3]

    def world_points(self, obstacle: int) -> FloatArray:
        """``(n, 3)`` points of one cloud obstacle in the world frame (none for a mesh)."""
        b = self.bvhs[obstacle]
        if not isinstance(b, CloudIndex):
            return np.zeros((0, 3))
        T = self.Ts_world_obs[obstacle]
        return b.points @ T[:3, :3].T + T[:3, 3]

    def query(self, A: ArrayLike, B: ArrayLike) -> tuple[float, FloatArray, int, int]:
        """Exact ``min |p-A| + |p-B|`` over all active obstacles.

        Returns ``(value, point (world), obstacle index, face index in that obstacle's
        mesh)``; ``(inf, nan, -1, -1)`` with no active obstacle. With ``A == B`` this is
        twice the distance to the closest surface point. For a cloud the face index is
        the point's index in the cloud it was built from (its value: the point's, the
        cloud inflated by its margin).
        """
        A = np.ascontiguousarray(A, dtype=np.float64)
        B = np.ascontiguousarray(B, dtype=np.float64)
        pt = np.empty(3)
        val, o, t = min_focal_sum_nb(A, B, self.kernel_args(), -1, -1, self.scratch(), pt)
        face = -1
        if o >= 0:
            b = self.bvhs[o]
            if isinstance(b, CloudIndex):
                face = int(b.order[-2 - t - self.clouds[1][o]])
            else:
                face = int(b.face_index[t - self.tri_offset[o]])
        return float(val), pt, int(o), face

    def min_focal_sum(self, A: ArrayLike, B: ArrayLike) -> tuple[float, FloatArray, int]:
        """``(value, point, obstacle)`` of :meth:`query`."""
        val, pt, o, _ = self.query(A, B)
        return val, pt, o


#: A cloud's slot in the mesh arrays: no triangles, under a root box (lo = +inf, hi =
#: -inf) whose bound is infinite, so that the mesh search never enters it.
_NO_MESH = MeshBVH(
    triangles=np.zeros((0, 3, 3)),
    face_index=np.zeros(0, dtype=np.int64),
    node_box=np.array([[math.inf] * 3 + [-math.inf] * 3]),
    node_first=np.zeros(1, dtype=np.int64),
    node_count=np.zeros(1, dtype=np.int64),
)


def _replace(s: ObstacleSet, **kw) -> ObstacleSet:
    import dataclasses

    return dataclasses.replace(s, **kw)


def triangles_min_focal_sum(
    tris: ArrayLike, A: ArrayLike, B: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Plain-numpy twin of :func:`triangle_min_nb`, vectorised over ``(n, 3, 3)`` triangles.

    Returns ``(values (n,), points (n, 3))``. Used as the brute-force reference.
    """
    T = np.asarray(tris, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    v0, v1, v2 = T[:, 0], T[:, 1], T[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    n = np.cross(e1, e2)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-300
    n = n / np.where(ok, nn, 1.0)[:, None]
    ha = np.einsum("ij,ij->i", A - v0, n)
    hb = np.einsum("ij,ij->i", B - v0, n)
    cross = ha * hb <= 0
    coplanar = (ha == 0) & (hb == 0)
    Bm = np.where(cross[:, None], B, B - 2 * hb[:, None] * n)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, ha / (ha - hb), ha / (ha + hb))
    d00 = np.einsum("ij,ij->i", e1, e1)
    d01 = np.einsum("ij,ij->i", e1, e2)
    d11 = np.einsum("ij,ij->i", e2, e2)

    def inside_of(p: FloatArray) -> NDArray[np.bool_]:
        w = p - v0
        d20 = np.einsum("ij,ij->i", w, e1)
        d21 = np.einsum("ij,ij->i", w, e2)
        with np.errstate(divide="ignore", invalid="ignore"):
            den = d00 * d11 - d01 * d01
            bv = (d11 * d20 - d01 * d21) / den
            bw = (d00 * d21 - d01 * d20) / den
        return ok & (bv >= 0) & (bw >= 0) & (bv + bw <= 1)

    p = np.where(coplanar[:, None], A, A + np.nan_to_num(s)[:, None] * (Bm - A))
    inside = inside_of(p)
    b_inside = coplanar & ~inside & inside_of(np.broadcast_to(B, p.shape))
    p = np.where(b_inside[:, None], B, p)
    inside = inside | b_inside
    best = np.where(inside, np.linalg.norm(p - A, axis=1) + np.linalg.norm(p - B, axis=1), np.inf)
    best_p = np.where(inside[:, None], p, np.nan)
    return _edge_minima(T, A, B, inside, best, best_p)


def _edge_minima(
    T: FloatArray,
    A: FloatArray,
    B: FloatArray,
    inside: NDArray[np.bool_],
    best: FloatArray,
    best_p: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """The focal sum's minimum over the triangles' edges where it is not inside them."""
    for k in range(3):
        u, wv = T[:, k], T[:, (k + 1) % 3]
        e = wv - u
        ell = np.linalg.norm(e, axis=1)
        eh = e / np.where(ell > 0, ell, 1.0)[:, None]
        sa = np.einsum("ij,ij->i", A - u, eh)
        sb = np.einsum("ij,ij->i", B - u, eh)
        ra = np.sqrt(np.maximum(0, np.einsum("ij,ij->i", A - u, A - u) - sa**2))
        rb = np.sqrt(np.maximum(0, np.einsum("ij,ij->i", B - u, B - u) - sb**2))
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ra + rb > 0, sa + (sb - sa) * ra / (ra + rb), 0.5 * (sa + sb))
        t = np.clip(t, 0, ell)
        q = u + t[:, None] * eh
        val = np.linalg.norm(q - A, axis=1) + np.linalg.norm(q - B, axis=1)
        better = ~inside & (val < best)
        best = np.where(better, val, best)
        best_p = np.where(better[:, None], q, best_p)
    return best, best_p
