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
minimum over all obstacles while visiting O(log n) nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d.transforms import FloatArray

#: Triangles per BVH leaf.
LEAF_SIZE = 4
#: Maximum BVH depth the query stack allows for (the builder stays far below it).
MAX_DEPTH = 96


@dataclass(frozen=True, eq=False)
class MeshBVH:
    """A triangle mesh in its own frame with its BVH.

    Attributes:
        triangles: ``(n, 3, 3)`` vertex coordinates of each triangle (m), BVH order.
        face_index: ``(n,)`` index of each triangle in the source mesh's faces.
        node_lo, node_hi: ``(m, 3)`` node AABBs.
        node_left, node_right: ``(m,)`` children (-1 in leaves).
        node_start, node_count: ``(m,)`` triangle range of leaves (count 0 in inner nodes).
    """

    triangles: FloatArray
    face_index: NDArray[np.int64]
    node_lo: FloatArray
    node_hi: FloatArray
    node_left: NDArray[np.int64]
    node_right: NDArray[np.int64]
    node_start: NDArray[np.int64]
    node_count: NDArray[np.int64]

    @property
    def n_triangles(self) -> int:
        return int(self.triangles.shape[0])

    @staticmethod
    def build(vertices: ArrayLike, faces: ArrayLike) -> MeshBVH:
        """Build from ``vertices (V, 3)`` and ``faces (F, 3)`` (indices)."""
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise ValueError(
                f"mesh: expected vertices (V, 3) and faces (F, 3), got {v.shape} and {f.shape}"
            )
        if not np.all(np.isfinite(v)):
            raise ValueError("mesh: vertices contain NaN or infinite values")
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"mesh: face indices outside 0..{len(v) - 1}")
        tris = np.ascontiguousarray(v[f])
        n = len(tris)
        max_nodes = 2 * n + 1  # a binary tree with at most n leaves
        order = np.arange(n, dtype=np.int64)
        lo = np.empty((max_nodes, 3))
        hi = np.empty((max_nodes, 3))
        left = np.full(max_nodes, -1, dtype=np.int64)
        right = np.full(max_nodes, -1, dtype=np.int64)
        start = np.zeros(max_nodes, dtype=np.int64)
        count = np.zeros(max_nodes, dtype=np.int64)
        m = _build_nb(tris, order, lo, hi, left, right, start, count, LEAF_SIZE)
        return MeshBVH(
            triangles=np.ascontiguousarray(tris[order]),
            face_index=order,
            node_lo=lo[:m].copy(),
            node_hi=hi[:m].copy(),
            node_left=left[:m].copy(),
            node_right=right[:m].copy(),
            node_start=start[:m].copy(),
            node_count=count[:m].copy(),
        )


@nb.njit(cache=True)
def _build_nb(tris, order, lo, hi, left, right, start, count, leaf_size):  # pragma: no cover
    """Top-down object-median split on the longest axis of the centroid bounds."""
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
    # explicit stack of (node, begin, end)
    stack = np.empty((2 * MAX_DEPTH + 8, 3), dtype=np.int64)
    sp = 0
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
    sp = 1
    n_nodes = 1
    while sp > 0:
        sp -= 1
        node, b, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        for a in range(3):
            lo[node, a] = math.inf
            hi[node, a] = -math.inf
        clo = np.full(3, math.inf)
        chi = np.full(3, -math.inf)
        for k in range(b, e):
            i = order[k]
            for a in range(3):
                lo[node, a] = min(lo[node, a], tlo[i, a])
                hi[node, a] = max(hi[node, a], thi[i, a])
                clo[a] = min(clo[a], cent[i, a])
                chi[a] = max(chi[a], cent[i, a])
        if e - b <= leaf_size:
            start[node] = b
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
        l_node = n_nodes
        r_node = n_nodes + 1
        n_nodes += 2
        left[node] = l_node
        right[node] = r_node
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = r_node, mid, e
        sp += 1
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = l_node, b, mid
        sp += 1
    return n_nodes


@nb.njit(cache=True)
def _box_dist(p0, p1, p2, lo, hi):  # pragma: no cover - compiled
    """Euclidean distance from point (p0, p1, p2) to an AABB."""
    d = 0.0
    x = (p0, p1, p2)
    for a in range(3):
        if x[a] < lo[a]:
            t = lo[a] - x[a]
            d += t * t
        elif x[a] > hi[a]:
            t = x[a] - hi[a]
            d += t * t
    return math.sqrt(d)


@nb.njit(cache=True)
def _edge_min(u, w, A, B, out):  # pragma: no cover - compiled
    """min over the segment u-w of |p-A| + |p-B|; the point into ``out``; returns the value."""
    ex, ey, ez = w[0] - u[0], w[1] - u[1], w[2] - u[2]
    ell = math.sqrt(ex * ex + ey * ey + ez * ez)
    if ell < 1e-300:
        t = 0.0
    else:
        ex, ey, ez = ex / ell, ey / ell, ez / ell
        ax, ay, az = A[0] - u[0], A[1] - u[1], A[2] - u[2]
        bx, by, bz = B[0] - u[0], B[1] - u[1], B[2] - u[2]
        sa = ax * ex + ay * ey + az * ez
        sb = bx * ex + by * ey + bz * ez
        ra = math.sqrt(max(0.0, ax * ax + ay * ay + az * az - sa * sa))
        rb = math.sqrt(max(0.0, bx * bx + by * by + bz * bz - sb * sb))
        if ra + rb > 0.0:
            # unfold A and B to opposite sides of the line: the straight line between
            # them crosses the axis at the minimiser
            t = sa + (sb - sa) * ra / (ra + rb)
        else:
            t = 0.5 * (sa + sb)
        t = min(ell, max(0.0, t))
    px = u[0] + t * ex if ell >= 1e-300 else u[0]
    py = u[1] + t * ey if ell >= 1e-300 else u[1]
    pz = u[2] + t * ez if ell >= 1e-300 else u[2]
    out[0], out[1], out[2] = px, py, pz
    da = math.sqrt((px - A[0]) ** 2 + (py - A[1]) ** 2 + (pz - A[2]) ** 2)
    db = math.sqrt((px - B[0]) ** 2 + (py - B[1]) ** 2 + (pz - B[2]) ** 2)
    return da + db


@nb.njit(cache=True)
def _in_triangle(px, py, pz, v0, e1x, e1y, e1z, e2x, e2y, e2z):  # pragma: no cover
    """Barycentric test of a point in the triangle's plane."""
    wx, wy, wz = px - v0[0], py - v0[1], pz - v0[2]
    d00 = e1x * e1x + e1y * e1y + e1z * e1z
    d01 = e1x * e2x + e1y * e2y + e1z * e2z
    d11 = e2x * e2x + e2y * e2y + e2z * e2z
    d20 = wx * e1x + wy * e1y + wz * e1z
    d21 = wx * e2x + wy * e2y + wz * e2z
    den = d00 * d11 - d01 * d01
    bv = (d11 * d20 - d01 * d21) / den
    bw = (d00 * d21 - d01 * d20) / den
    return bv >= 0.0 and bw >= 0.0 and bv + bw <= 1.0


@nb.njit(cache=True)
def triangle_min_nb(tri, A, B, out):  # pragma: no cover - compiled
    """Exact min over triangle ``tri`` (3, 3) of |p-A| + |p-B|; the point into ``out``."""
    v0, v1, v2 = tri[0], tri[1], tri[2]
    e1x, e1y, e1z = v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2]
    e2x, e2y, e2z = v2[0] - v0[0], v2[1] - v0[1], v2[2] - v0[2]
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    nn = math.sqrt(nx * nx + ny * ny + nz * nz)
    dab = math.sqrt((A[0] - B[0]) ** 2 + (A[1] - B[1]) ** 2 + (A[2] - B[2]) ** 2)
    if nn > 1e-300:
        nx, ny, nz = nx / nn, ny / nn, nz / nn
        ha = (A[0] - v0[0]) * nx + (A[1] - v0[1]) * ny + (A[2] - v0[2]) * nz
        hb = (B[0] - v0[0]) * nx + (B[1] - v0[1]) * ny + (B[2] - v0[2]) * nz
        if ha == 0.0 and hb == 0.0:
            # both foci in the plane: |AB| wherever the segment AB meets the triangle; an
            # endpoint inside is checked here, a crossing of an edge by the edges below
            if _in_triangle(A[0], A[1], A[2], v0, e1x, e1y, e1z, e2x, e2y, e2z):
                out[0], out[1], out[2] = A[0], A[1], A[2]
                return dab
            if _in_triangle(B[0], B[1], B[2], v0, e1x, e1y, e1z, e2x, e2y, e2z):
                out[0], out[1], out[2] = B[0], B[1], B[2]
                return dab
        else:
            if ha * hb <= 0.0:
                s = ha / (ha - hb)  # AB crosses the plane: the global minimum |AB|
                bx, by, bz = B[0], B[1], B[2]
            else:
                # mirror B through the plane; the line A -> B' crosses it at the minimum
                bx, by, bz = B[0] - 2 * hb * nx, B[1] - 2 * hb * ny, B[2] - 2 * hb * nz
                s = ha / (ha + hb)
            px = A[0] + s * (bx - A[0])
            py = A[1] + s * (by - A[1])
            pz = A[2] + s * (bz - A[2])
            if _in_triangle(px, py, pz, v0, e1x, e1y, e1z, e2x, e2y, e2z):
                out[0], out[1], out[2] = px, py, pz
                da = math.sqrt((px - A[0]) ** 2 + (py - A[1]) ** 2 + (pz - A[2]) ** 2)
                db = math.sqrt((px - B[0]) ** 2 + (py - B[1]) ** 2 + (pz - B[2]) ** 2)
                return da + db
    # the plane's minimum is outside the triangle: by convexity it lies on an edge
    best = math.inf
    tmp = np.empty(3)
    for k in range(3):
        val = _edge_min(tri[k], tri[(k + 1) % 3], A, B, tmp)
        if val < best:
            best = val
            out[0], out[1], out[2] = tmp[0], tmp[1], tmp[2]
    return best


@nb.njit(cache=True)
def _apply_inv(T_obs_world, p, out):  # pragma: no cover - compiled
    for r in range(3):
        out[r] = (
            T_obs_world[r, 0] * p[0]
            + T_obs_world[r, 1] * p[1]
            + T_obs_world[r, 2] * p[2]
            + T_obs_world[r, 3]
        )


@nb.njit(cache=True)
def min_focal_sum_nb(
    A,
    B,
    Ts_obs_world,
    Ts_world_obs,
    active,
    root,
    tri_offset,
    tris,
    node_lo,
    node_hi,
    node_left,
    node_right,
    node_start,
    node_count,
    out_point,
):  # pragma: no cover - compiled
    """Exact min over every active obstacle of |p-A| + |p-B| (world foci A, B).

    Returns ``(value, obstacle, triangle)``; the minimising point (world) into
    ``out_point``. ``triangle`` indexes the concatenated ``tris``. ``(inf, -1, -1)``
    when there is no active obstacle.
    """
    n_obs = Ts_obs_world.shape[0]
    best = math.inf
    best_obs = -1
    best_tri = -1
    la = np.empty(3)
    lb = np.empty(3)
    pt = np.empty(3)
    best_local = np.zeros(3)
    stack = np.empty(2 * MAX_DEPTH + 8, dtype=np.int64)
    # visit obstacles nearest-first by the bound of their root box
    bounds = np.empty(n_obs)
    for o in range(n_obs):
        if not active[o]:
            bounds[o] = math.inf
            continue
        _apply_inv(Ts_obs_world[o], A, la)
        _apply_inv(Ts_obs_world[o], B, lb)
        r = root[o]
        bounds[o] = _box_dist(la[0], la[1], la[2], node_lo[r], node_hi[r]) + _box_dist(
            lb[0], lb[1], lb[2], node_lo[r], node_hi[r]
        )
    visit = np.argsort(bounds)
    for oi in range(n_obs):
        o = visit[oi]
        if bounds[o] >= best:
            break
        _apply_inv(Ts_obs_world[o], A, la)
        _apply_inv(Ts_obs_world[o], B, lb)
        sp = 0
        stack[0] = root[o]
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            bnd = _box_dist(la[0], la[1], la[2], node_lo[node], node_hi[node]) + _box_dist(
                lb[0], lb[1], lb[2], node_lo[node], node_hi[node]
            )
            if bnd >= best:
                continue
            c = node_count[node]
            if c > 0:
                s = node_start[node] + tri_offset[o]
                for t in range(s, s + c):
                    val = triangle_min_nb(tris[t], la, lb, pt)
                    if val < best:
                        best = val
                        best_obs = o
                        best_tri = t
                        best_local[0], best_local[1], best_local[2] = pt[0], pt[1], pt[2]
            else:
                l_node = node_left[node]
                r_node = node_right[node]
                bl = _box_dist(la[0], la[1], la[2], node_lo[l_node], node_hi[l_node]) + _box_dist(
                    lb[0], lb[1], lb[2], node_lo[l_node], node_hi[l_node]
                )
                br = _box_dist(la[0], la[1], la[2], node_lo[r_node], node_hi[r_node]) + _box_dist(
                    lb[0], lb[1], lb[2], node_lo[r_node], node_hi[r_node]
                )
                # push the farther child first so the nearer one is expanded first
                if bl <= br:
                    if br < best:
                        stack[sp] = r_node
                        sp += 1
                    if bl < best:
                        stack[sp] = l_node
                        sp += 1
                else:
                    if bl < best:
                        stack[sp] = l_node
                        sp += 1
                    if br < best:
                        stack[sp] = r_node
                        sp += 1
    if best_obs >= 0:
        T = Ts_world_obs[best_obs]
        for r in range(3):
            out_point[r] = (
                T[r, 0] * best_local[0]
                + T[r, 1] * best_local[1]
                + T[r, 2] * best_local[2]
                + T[r, 3]
            )
    else:
        out_point[0] = out_point[1] = out_point[2] = math.nan
    return best, best_obs, best_tri


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """Every obstacle's BVH concatenated for the compiled queries, plus their poses.

    Build once with :meth:`from_bvhs`; :meth:`with_poses` and :meth:`with_active`
    return cheap copies sharing the triangle and node arrays (safe to hand to a planner
    thread while the user keeps editing).
    """

    names: tuple[str, ...]
    bvhs: tuple[MeshBVH, ...]
    Ts_world_obs: FloatArray  # (n, 4, 4)
    Ts_obs_world: FloatArray  # (n, 4, 4)
    active: NDArray[np.bool_]  # (n,)
    root: NDArray[np.int64]
    tri_offset: NDArray[np.int64]
    tris: FloatArray
    node_lo: FloatArray
    node_hi: FloatArray
    node_left: NDArray[np.int64]
    node_right: NDArray[np.int64]
    node_start: NDArray[np.int64]
    node_count: NDArray[np.int64]

    @staticmethod
    def from_bvhs(
        names: list[str] | tuple[str, ...],
        bvhs: list[MeshBVH] | tuple[MeshBVH, ...],
        Ts_world_obs: ArrayLike,
    ) -> ObstacleSet:
        Ts = np.asarray(Ts_world_obs, dtype=np.float64).reshape(len(bvhs), 4, 4)
        roots, offsets = [], []
        node_base = tri_base = 0
        for b in bvhs:
            roots.append(node_base)
            offsets.append(tri_base)
            node_base += len(b.node_lo)
            tri_base += b.n_triangles

        def cat(attr: str, shift: bool = False, dtype=np.float64, shape=(0,)):
            parts = []
            for b, r in zip(bvhs, roots):
                a = getattr(b, attr)
                if shift:
                    a = np.where(a >= 0, a + r, -1)
                parts.append(a)
            return (
                np.ascontiguousarray(np.concatenate(parts))
                if parts
                else np.zeros(shape, dtype=dtype)
            )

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
            tris=cat("triangles", shape=(0, 3, 3)),
            node_lo=cat("node_lo", shape=(0, 3)),
            node_hi=cat("node_hi", shape=(0, 3)),
            node_left=cat("node_left", True, np.int64),
            node_right=cat("node_right", True, np.int64),
            node_start=cat("node_start", dtype=np.int64),
            node_count=cat("node_count", dtype=np.int64),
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
        """The arrays :func:`min_focal_sum_nb` takes after the foci."""
        return (
            self.Ts_obs_world,
            self.Ts_world_obs,
            self.active,
            self.root,
            self.tri_offset,
            self.tris,
            self.node_lo,
            self.node_hi,
            self.node_left,
            self.node_right,
            self.node_start,
            self.node_count,
        )

    def world_triangles(self, obstacle: int) -> FloatArray:
        """``(n, 3, 3)`` triangles of one obstacle in the world frame."""
        b = self.bvhs[obstacle]
        T = self.Ts_world_obs[obstacle]
        return np.einsum("ij,nkj->nki", T[:3, :3], b.triangles) + T[:3, 3]

    def query(self, A: ArrayLike, B: ArrayLike) -> tuple[float, FloatArray, int, int]:
        """Exact ``min |p-A| + |p-B|`` over all active obstacles.

        Returns ``(value, point (world), obstacle index, face index in that obstacle's
        mesh)``; ``(inf, nan, -1, -1)`` with no active obstacle. With ``A == B`` this is
        twice the distance to the closest surface point.
        """
        A = np.ascontiguousarray(A, dtype=np.float64)
        B = np.ascontiguousarray(B, dtype=np.float64)
        pt = np.empty(3)
        val, o, t = min_focal_sum_nb(A, B, *self.kernel_args(), pt)  # type: ignore[call-arg]
        face = int(self.bvhs[o].face_index[t - self.tri_offset[o]]) if o >= 0 else -1
        return float(val), pt, int(o), face

    def min_focal_sum(self, A: ArrayLike, B: ArrayLike) -> tuple[float, FloatArray, int]:
        """``(value, point, obstacle)`` of :meth:`query`."""
        val, pt, o, _ = self.query(A, B)
        return val, pt, o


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
