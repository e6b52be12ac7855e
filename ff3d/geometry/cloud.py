"""Obstacles given as points (the paper's own "points" representation of obstacles): a
scanned cloud under a KD-tree of boxes, and the minimum of the ellipsoid ratio Cx over it,
compiled.

**A cloud is a sampled surface inflated by a margin.** The true surface lies between the
samples, and each sample is off it by the sensor's noise, so a point of the true surface
may be up to about a spacing ``s`` from its nearest sample plus a few noise sigmas. ff3d
treats a cloud as the union of balls of radius :func:`cloud_margin` ``= s + 3 sigma`` about
its points: every point of the true surface within that of a sample is inside the
inflated cloud, so a body clear of the inflated cloud is clear of the surface
(docs/method-decisions.md, "Clouds as obstacles"). The exact check's distance to a cloud is
the distance to its nearest point less the margin (:mod:`ff3d.geometry.cloud_distance`).

**Cx over a ball.** The focal sum ``f(p) = |p - A| + |p - B|`` is convex, so over a ball of
radius ``m`` about a point ``c`` it is at least its tangent plane's minimum,
``f(c) - m |g(c)|`` with ``g = (c - A)/|c - A| + (c - B)/|c - B|`` (and at least ``|AB|``,
its global minimum). That bound, exact to first order in ``m`` and never above the true
minimum, is a cloud point's value: the fields never see the inflated cloud farther than it
is. Its point, ``c - m g/|g|``, is where the force acts from (eq. 8).

**The search.** A KD-tree (median splits on the longest axis, leaves of
:data:`LEAF_POINTS`, each node's box tight about its points) built here in compiled code;
a query walks it branch-and-bound with the lower bound ``max(0, dist(A, box) - m) +
max(0, dist(B, box) - m)``, nearer child first, in the obstacle's own frame (Cx is
invariant under rigid motions: moving a cloud rebuilds nothing). The result is the exact
minimum of the values over every point, in O(log n) nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d._compile import key_on_sources
from ff3d.errors import CloudError
from ff3d.geometry.transforms import FloatArray
from ff3d.geometry.traversal import push_children_nb

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: Points per KD-tree leaf (a node of more is split; leaves hold 8 to 16).
LEAF_POINTS = 16
#: The noise sigmas in the margin: a sample is within this many sigmas of its true place
#: (99.7 % of Gaussian noise along any one direction).
MARGIN_SIGMAS = 3.0
#: Depth of the KD-tree stacks (a median split halves a node: 64 levels hold any cloud).
KD_STACK = 192


def cloud_margin(spacing_m: float, noise_m: float) -> float:
    """The margin a cloud of sample spacing ``s`` and noise ``sigma`` (m) is inflated by:
    ``s + 3 sigma`` (m). A point of the true surface is at most about a spacing from a
    sample's true place (a spacing, not half of one: scans are irregular, and a voxel's
    centroid may sit anywhere in it) and each sample is within 3 sigma of its true place."""
    return float(spacing_m + MARGIN_SIGMAS * noise_m)


@dataclass(frozen=True, eq=False)
class CloudIndex:
    """A point cloud in its own frame under its KD-tree.

    Attributes:
        points: ``(n, 3)`` float64 m, in tree order (a leaf's points are contiguous).
        order: ``(n,)`` each point's index in the cloud it was built from.
        node_box: ``(m, 6)`` each node's box about its points, ``lo`` then ``hi``.
        node_first: ``(m,)`` first child (the second is ``first + 1``) of an inner node,
            or the first point of a leaf.
        node_count: ``(m,)`` points in a leaf, 0 for an inner node.
        margin: m, the cloud is inflated by it (:func:`cloud_margin`).
    """

    points: FloatArray
    order: NDArray[np.int64]
    node_box: FloatArray
    node_first: NDArray[np.int64]
    node_count: NDArray[np.int64]
    margin: float

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def box(self) -> FloatArray:
        """``(6,)`` the points' box, ``lo`` then ``hi`` (not inflated)."""
        return self.node_box[0]

    @staticmethod
    def build(points: ArrayLike, margin: float) -> CloudIndex:
        """Build from ``points (n, 3)`` (m) and the margin (m)."""
        p = np.ascontiguousarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            raise CloudError(f"cloud: expected points (n, 3), n > 0, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise CloudError("cloud: points contain NaN or infinite values")
        if not (math.isfinite(margin) and margin >= 0.0):
            raise CloudError(f"cloud: the margin must be finite and >= 0, got {margin}")
        n = len(p)
        max_nodes = 2 * (n // ((LEAF_POINTS + 1) // 2) + 1) + 1
        order = np.arange(n, dtype=np.int64)
        box = np.empty((max_nodes, 6))
        first = np.zeros(max_nodes, dtype=np.int64)
        count = np.zeros(max_nodes, dtype=np.int64)
        m = _build_kd_nb(p, order, box, first, count, LEAF_POINTS)
        return CloudIndex(
            points=np.ascontiguousarray(p[order]),
            order=order,
            node_box=box[:m].copy(),
            node_first=first[:m].copy(),
            node_count=count[:m].copy(),
            margin=float(margin),
        )


@nb.njit(cache=True)
def _select_nb(pts, order, b, e, k, axis):  # pragma: no cover - compiled
    """Reorder ``order[b:e]`` so that ``order[k]`` is the point of rank ``k - b`` along
    ``axis``, those before it not above it and those after not below (quickselect, median
    of three pivots)."""
    lo, hi = b, e - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a, m, c = pts[order[lo], axis], pts[order[mid], axis], pts[order[hi], axis]
        pivot = max(min(a, m), min(max(a, m), c))
        i, j = lo, hi
        while i <= j:
            while pts[order[i], axis] < pivot:
                i += 1
            while pts[order[j], axis] > pivot:
                j -= 1
            if i <= j:
                order[i], order[j] = order[j], order[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break


@nb.njit(cache=True)
def _build_kd_nb(pts, order, box, first, count, leaf):  # pragma: no cover - compiled
    """Top-down median split on the longest axis of each node's box; the two children of
    a node are allocated next to each other. Returns the number of nodes."""
    n = pts.shape[0]
    stack = np.empty((KD_STACK, 3), dtype=np.int64)  # (node, begin, end)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
    sp = 1
    n_nodes = 1
    while sp > 0:
        sp -= 1
        node, b, e = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        for a in range(3):
            box[node, a] = math.inf
            box[node, 3 + a] = -math.inf
        for k in range(b, e):
            i = order[k]
            for a in range(3):
                box[node, a] = min(box[node, a], pts[i, a])
                box[node, 3 + a] = max(box[node, 3 + a], pts[i, a])
        if e - b <= leaf:
            first[node] = b
            count[node] = e - b
            continue
        axis = 0
        ext = box[node, 3] - box[node, 0]
        for a in range(1, 3):
            if box[node, 3 + a] - box[node, a] > ext:
                ext = box[node, 3 + a] - box[node, a]
                axis = a
        mid = (b + e) // 2
        _select_nb(pts, order, b, e, mid, axis)
        child = n_nodes
        n_nodes += 2
        first[node] = child
        count[node] = 0
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = child + 1, mid, e
        sp += 1
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = child, b, mid
        sp += 1
    return n_nodes


@nb.njit(cache=True, inline="always")
def _inflated_bound(A, B, box, m, best):  # pragma: no cover - compiled
    """``max(0, dist(A, box) - m) + max(0, dist(B, box) - m)``: a lower bound of the
    value of any point in the box (a ``(lo, hi)`` row) inflated by ``m``; ``inf`` once it
    is clear that it reaches ``best``."""
    da = 0.0
    db = 0.0
    for a in range(3):
        lo, hi = box[a], box[3 + a]
        x = A[a]
        if x < lo:
            da += (lo - x) * (lo - x)
        elif x > hi:
            da += (x - hi) * (x - hi)
        y = B[a]
        if y < lo:
            db += (lo - y) * (lo - y)
        elif y > hi:
            db += (y - hi) * (y - hi)
    ra = max(0.0, math.sqrt(da) - m)
    rb = max(0.0, math.sqrt(db) - m)
    v = ra + rb
    return math.inf if v >= best else v


@nb.njit(cache=True, inline="always")
def point_value_nb(A, B, px, py, pz, m, ab, out):  # pragma: no cover - compiled
    """The lower bound of ``|p - A| + |p - B|`` over the ball of radius ``m`` about the
    point ``(px, py, pz)``: ``max(|AB|, f - m |g|)`` (module docstring); ``ab`` is
    ``|AB|``. The ball's point that the tangent plane meets first goes into ``out``."""
    ax, ay, az = px - A[0], py - A[1], pz - A[2]
    bx, by, bz = px - B[0], py - B[1], pz - B[2]
    da = math.sqrt(ax * ax + ay * ay + az * az)
    db = math.sqrt(bx * bx + by * by + bz * bz)
    v = da + db
    out[0], out[1], out[2] = px, py, pz
    if m > 0.0:
        if da > 0.0 and db > 0.0:
            gx, gy, gz = ax / da + bx / db, ay / da + by / db, az / da + bz / db
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            v -= m * gn
            if gn > 0.0:
                s = m / gn
                out[0], out[1], out[2] = px - s * gx, py - s * gy, pz - s * gz
        else:
            v = ab  # the ball holds a focus
    return max(v, ab)


@nb.njit(cache=True, inline="always")
def cloud_hinted_nb(
    A, B, Ts_obs_world, active, clouds, hint_obs, hint_el, best, best_obs, best_el, best_local
):  # pragma: no cover - compiled
    """The hinted cloud point's value as the starting bound, when the hint names one
    (``hint_el = -2 - point``) of an active cloud and it beats ``best``: ``(best,
    obstacle, element)``, its point (local) into ``best_local``."""
    cloud_root, pt_offset, pt_count, pts, margin = (
        clouds[0],
        clouds[1],
        clouds[2],
        clouds[3],
        clouds[7],
    )
    p = -2 - hint_el
    if (
        hint_el <= -2
        and hint_obs >= 0
        and hint_obs < Ts_obs_world.shape[0]
        and active[hint_obs]
        and cloud_root[hint_obs] >= 0
        and p >= pt_offset[hint_obs]
        and p < pt_offset[hint_obs] + pt_count[hint_obs]
    ):
        T = Ts_obs_world[hint_obs]
        la = np.empty(3)
        lb = np.empty(3)
        for r in range(3):
            la[r] = T[r, 0] * A[0] + T[r, 1] * A[1] + T[r, 2] * A[2] + T[r, 3]
            lb[r] = T[r, 0] * B[0] + T[r, 1] * B[1] + T[r, 2] * B[2] + T[r, 3]
        ab = math.sqrt((la[0] - lb[0]) ** 2 + (la[1] - lb[1]) ** 2 + (la[2] - lb[2]) ** 2)
        pt = np.empty(3)
        v = point_value_nb(la, lb, pts[p, 0], pts[p, 1], pts[p, 2], margin[hint_obs], ab, pt)
        if v < best:
            best_local[0], best_local[1], best_local[2] = pt[0], pt[1], pt[2]
            return v, hint_obs, hint_el
    return best, best_obs, best_el


@nb.njit(cache=True, inline="always")
def cloud_min_focal_sum_nb(
    A, B, Ts_obs_world, active, clouds, best, best_obs, best_el, best_local, stack
):  # pragma: no cover - compiled
    """The smallest point value (:func:`point_value_nb`) over every active cloud if it
    beats ``best`` (world foci A, B): ``(best, obstacle, element)``, element ``-2 -
    point`` (an index into the concatenated points) for a cloud's, the point (the
    obstacle's frame) into ``best_local``. ``clouds`` is :meth:`ff3d.geometry.bvh.
    ObstacleSet.kernel_args`' cloud part: ``(cloud_root, pt_offset, pt_count, points,
    node_box, node_first, node_count, margin)`` (``cloud_root`` -1: a mesh); ``stack``
    int64 scratch of :data:`KD_STACK` or more."""
    cloud_root, pt_offset, pts = clouds[0], clouds[1], clouds[3]
    node_box, node_first, node_count, margin = clouds[4], clouds[5], clouds[6], clouds[7]
    la = np.empty(3)
    lb = np.empty(3)
    pt = np.empty(3)
    for o in range(Ts_obs_world.shape[0]):
        if cloud_root[o] < 0 or not active[o]:
            continue
        T = Ts_obs_world[o]
        for r in range(3):
            la[r] = T[r, 0] * A[0] + T[r, 1] * A[1] + T[r, 2] * A[2] + T[r, 3]
            lb[r] = T[r, 0] * B[0] + T[r, 1] * B[1] + T[r, 2] * B[2] + T[r, 3]
        m = margin[o]
        ab = math.sqrt((la[0] - lb[0]) ** 2 + (la[1] - lb[1]) ** 2 + (la[2] - lb[2]) ** 2)
        off = pt_offset[o]
        if _inflated_bound(la, lb, node_box[cloud_root[o]], m, best) >= best:
            continue
        stack[0] = cloud_root[o]
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            c = node_count[node]
            if c > 0:
                s = node_first[node] + off
                for i in range(s, s + c):
                    v = point_value_nb(la, lb, pts[i, 0], pts[i, 1], pts[i, 2], m, ab, pt)
                    if v < best:
                        best, best_obs, best_el = v, o, -2 - i
                        best_local[0], best_local[1], best_local[2] = pt[0], pt[1], pt[2]
                continue
            left = node_first[node]
            bl = _inflated_bound(la, lb, node_box[left], m, best)
            br = _inflated_bound(la, lb, node_box[left + 1], m, best)
            sp = push_children_nb(stack, sp, left, bl, br, best)
    return best, best_obs, best_el


def points_min_focal_sum(
    points: ArrayLike, margin: float, A: ArrayLike, B: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Plain-numpy twin of :func:`point_value_nb` over ``points (n, 3)`` (one frame):
    ``(values (n,), points (n, 3))``, the brute-force reference of the search."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    a, b = p - A, p - B
    da, db = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    ab = float(np.linalg.norm(A - B))
    v = da + db
    out = p.copy()
    if margin > 0.0:
        ok = (da > 0) & (db > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            g = a / da[:, None] + b / db[:, None]
        gn = np.linalg.norm(g, axis=1)
        v = np.where(ok, v - margin * gn, ab)
        move = ok & (gn > 0)
        out[move] -= (margin / gn[move])[:, None] * g[move]
    return np.maximum(v, ab), out


__all__ = [
    "KD_STACK",
    "LEAF_POINTS",
    "MARGIN_SIGMAS",
    "CloudIndex",
    "cloud_hinted_nb",
    "cloud_margin",
    "cloud_min_focal_sum_nb",
    "concat_clouds",
    "point_value_nb",
    "points_min_focal_sum",
]


def concat_clouds(parts: tuple[CloudIndex | None, ...]) -> tuple:
    """The clouds among an obstacle set's ``parts`` (None: a mesh) for the compiled
    queries: ``(cloud_root (n,) (-1: a mesh), pt_offset (n,), pt_count (n,), points (P,
    3), node_box (M, 6), node_first (M,), node_count (M,), margin (n,))``, the points and
    nodes of every cloud concatenated (a leaf's ``node_first`` is shifted by its cloud's
    ``pt_offset`` at query time, an inner node's is shifted here)."""
    n = len(parts)
    root = np.full(n, -1, dtype=np.int64)
    offset = np.zeros(n, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    margin = np.zeros(n)
    pts, boxes, firsts, counts = [], [], [], []
    node_base = pt_base = 0
    for i, c in enumerate(parts):
        if c is None:
            continue
        root[i], offset[i], count[i], margin[i] = node_base, pt_base, c.n_points, c.margin
        pts.append(c.points)
        boxes.append(c.node_box)
        firsts.append(np.where(c.node_count == 0, c.node_first + node_base, c.node_first))
        counts.append(c.node_count)
        node_base += len(c.node_box)
        pt_base += c.n_points

    def cat(xs: list, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        return np.ascontiguousarray(np.concatenate(xs)) if xs else np.zeros(shape, dtype=dtype)

    return (
        root, offset, count, cat(pts, (0, 3)), cat(boxes, (0, 6)),
        cat(firsts, (0,), np.int64), cat(counts, (0,), np.int64), margin,
    )  # fmt: skip
