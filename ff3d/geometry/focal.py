"""The exact minimum of the focal sum ``f(p) = |p - A| + |p - B|`` over obstacle surfaces
(Cx = f / |A - B|, paper eq. 6), compiled: the query of :mod:`ff3d.geometry.bvh`'s
obstacle sets.

``f`` is convex, so its minimum over a triangle has a closed form: the unconstrained
minimum over the triangle's plane (the mirror point, or the crossing point when A and B
are on opposite sides) if it falls inside the triangle, else the minimum over the three
edges, each again closed form (unfold A and B about the edge line). Nothing is sampled.
A branch-and-bound walk of each obstacle's BVH (in the obstacle's own frame), with the
lower bound ``dist(A, box) + dist(B, box)``, finds the exact global minimum over all
obstacles while visiting O(log n) nodes; a small closed convex obstacle has only the
triangles that face a focus tested (:func:`_convex_min`).

Speed (the step loop asks this three times a step): every helper reads the triangles,
the boxes and the foci by index from the arrays that hold them, and returns its point as
numbers. A row of an array taken as an array of its own (``tris[t]``) costs a reference
count, and a small array made per call an allocation: about half of the query's time
before this was written so. The caller hands in the scratch (:func:`focal_work`), and
each triangle's unit normal is worked out once, with the obstacle set
(:func:`triangle_normals_nb`), not at every test: a third of a test that the plane's
minimum settles. The arithmetic, and so every result, is the same as before, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.cloud import cloud_hinted_nb, cloud_min_focal_sum_nb
from ff3d.geometry.traversal import push_children_nb

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: Maximum BVH depth the query stack allows for (the builder stays far below it).
MAX_DEPTH = 96
#: Scratch the query needs: the traversal stack, then the obstacle order.
STACK_SIZE = 2 * MAX_DEPTH + 8
#: The most triangles a convex obstacle may have for the min-Cx query to test its
#: triangles one by one, those facing a focus only, instead of walking its BVH.
MAX_CULLED_TRIANGLES = 16
#: Columns of :func:`focal_work`: the foci in an obstacle's frame (A then B), a bound.
WORK_COLUMNS = 7


@nb.njit(cache=True)
def focal_work(n_obstacles):  # pragma: no cover - compiled
    """The query's float64 scratch, ``(n_obstacles, 7)``: row ``o`` holds the foci in
    obstacle ``o``'s frame (A in columns 0-2, B in 3-5); column 6 the obstacles' bounds
    in the order they are searched. One per thread."""
    return np.empty((n_obstacles, WORK_COLUMNS))


@nb.njit(cache=True)
def triangle_normals_nb(tris):  # pragma: no cover - compiled
    """``(n, 4)``: each triangle's unit normal ``(e1 x e2) / |e1 x e2|`` (``e1``, ``e2`` the
    edges from its first vertex) and that length, which a query reads instead of working
    them out again for every triangle it tests (the same arithmetic, so the same bits;
    the normal is 0 for a sliver of length <= 1e-300, which has no plane)."""
    out = np.zeros((tris.shape[0], 4))
    for t in range(tris.shape[0]):
        v0x, v0y, v0z = tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2]
        e1x, e1y, e1z = tris[t, 1, 0] - v0x, tris[t, 1, 1] - v0y, tris[t, 1, 2] - v0z
        e2x, e2y, e2z = tris[t, 2, 0] - v0x, tris[t, 2, 1] - v0y, tris[t, 2, 2] - v0z
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        out[t, 3] = nn
        if nn > 1e-300:
            out[t, 0], out[t, 1], out[t, 2] = nx / nn, ny / nn, nz / nn
    return out


@nb.njit(cache=True, inline="always")
def _box_bound(W, r, node_box, i, best):  # pragma: no cover - compiled
    """dist(A, box) + dist(B, box) for the foci of row ``r`` of ``W`` and the box
    ``node_box[i]`` (``lo``, ``hi``): a lower bound of ``|p - A| + |p - B|`` over
    anything inside the box; ``inf`` as soon as it is clear that it reaches ``best``
    (each term alone does, judged on squares: no square root)."""
    da = 0.0
    db = 0.0
    for a in range(3):
        lo, hi = node_box[i, a], node_box[i, 3 + a]
        x = W[r, a]
        if x < lo:
            da += (lo - x) * (lo - x)
        elif x > hi:
            da += (x - hi) * (x - hi)
        y = W[r, 3 + a]
        if y < lo:
            db += (lo - y) * (lo - y)
        elif y > hi:
            db += (y - hi) * (y - hi)
    b2 = best * best
    if da >= b2 or db >= b2:
        return math.inf
    return math.sqrt(da) + math.sqrt(db)


@nb.njit(cache=True, inline="always")
def _edge_min(tris, t, i, j, W, r, best):  # pragma: no cover - compiled
    """min over the edge from vertex ``i`` to vertex ``j`` of triangle ``t`` of |p-A| +
    |p-B| (the foci of row ``r`` of ``W``) if it is below ``best``: ``(value, px, py,
    pz)``, value ``inf`` when it cannot beat ``best``."""
    ux, uy, uz = tris[t, i, 0], tris[t, i, 1], tris[t, i, 2]
    ex, ey, ez = tris[t, j, 0] - ux, tris[t, j, 1] - uy, tris[t, j, 2] - uz
    Ax, Ay, Az, Bx, By, Bz = W[r, 0], W[r, 1], W[r, 2], W[r, 3], W[r, 4], W[r, 5]
    ell = math.sqrt(ex * ex + ey * ey + ez * ez)
    px, py, pz = ux, uy, uz
    if ell > 1e-300:
        ex, ey, ez = ex / ell, ey / ell, ez / ell
        ax, ay, az = Ax - ux, Ay - uy, Az - uz
        bx, by, bz = Bx - ux, By - uy, Bz - uz
        sa = ax * ex + ay * ey + az * ez
        sb = bx * ex + by * ey + bz * ez
        ra = math.sqrt(max(0.0, ax * ax + ay * ay + az * az - sa * sa))
        rb = math.sqrt(max(0.0, bx * bx + by * by + bz * bz - sb * sb))
        # unfold A and B to opposite sides of the line: the straight line between them
        # is the minimum over the whole line, a lower bound for the segment
        if (sb - sa) * (sb - sa) + (ra + rb) * (ra + rb) >= best * best:
            return math.inf, px, py, pz
        if ra + rb > 0.0:
            s = sa + (sb - sa) * ra / (ra + rb)  # where that line crosses the axis
        else:
            s = 0.5 * (sa + sb)
        s = min(ell, max(0.0, s))
        px, py, pz = ux + s * ex, uy + s * ey, uz + s * ez
    da = math.sqrt((px - Ax) * (px - Ax) + (py - Ay) * (py - Ay) + (pz - Az) * (pz - Az))
    db = math.sqrt((px - Bx) * (px - Bx) + (py - By) * (py - By) + (pz - Bz) * (pz - Bz))
    return da + db, px, py, pz


@nb.njit(cache=True, inline="always")
def _in_triangle(px, py, pz, v0x, v0y, v0z, e1x, e1y, e1z, e2x, e2y, e2z):  # pragma: no cover
    """Barycentric test of a point in the triangle's plane."""
    wx, wy, wz = px - v0x, py - v0y, pz - v0z
    d00 = e1x * e1x + e1y * e1y + e1z * e1z
    d01 = e1x * e2x + e1y * e2y + e1z * e2z
    d11 = e2x * e2x + e2y * e2y + e2z * e2z
    d20 = wx * e1x + wy * e1y + wz * e1z
    d21 = wx * e2x + wy * e2y + wz * e2z
    den = d00 * d11 - d01 * d01
    if not den > 0.0:  # a sliver (zero area to double precision) has no inside; its
        return False  # edges, measured apart, give its minimum
    bv = (d11 * d20 - d01 * d21) / den
    bw = (d00 * d21 - d01 * d20) / den
    return bv >= 0.0 and bw >= 0.0 and bv + bw <= 1.0


@nb.njit(cache=True)
def _triangle_min(tris, normals, t, W, r, best):  # pragma: no cover - compiled
    """Exact min over triangle ``t`` of |p-A| + |p-B| (the foci of row ``r`` of ``W``)
    when it is below ``best``: ``(value, px, py, pz)``; value ``inf`` when the triangle
    cannot beat ``best`` (the point is then meaningless). ``normals`` is
    :func:`triangle_normals_nb` of ``tris``.

    The minimum over the triangle's plane (the mirror point, or |AB| when A and B are on
    either side) bounds the triangle from below, and each edge line's minimum bounds that
    edge: most triangles of a query are settled by one square root.
    """
    v0x, v0y, v0z = tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2]
    e1x, e1y, e1z = tris[t, 1, 0] - v0x, tris[t, 1, 1] - v0y, tris[t, 1, 2] - v0z
    e2x, e2y, e2z = tris[t, 2, 0] - v0x, tris[t, 2, 1] - v0y, tris[t, 2, 2] - v0z
    Ax, Ay, Az, Bx, By, Bz = W[r, 0], W[r, 1], W[r, 2], W[r, 3], W[r, 4], W[r, 5]
    if normals[t, 3] > 1e-300:
        nx, ny, nz = normals[t, 0], normals[t, 1], normals[t, 2]
        ha = (Ax - v0x) * nx + (Ay - v0y) * ny + (Az - v0z) * nz
        hb = (Bx - v0x) * nx + (By - v0y) * ny + (Bz - v0z) * nz
        if ha == 0.0 and hb == 0.0:
            # both foci in the plane: |AB| wherever the segment AB meets the triangle; an
            # endpoint inside is checked here, a crossing of an edge by the edges below
            dab = math.sqrt((Ax - Bx) ** 2 + (Ay - By) ** 2 + (Az - Bz) ** 2)
            if dab >= best:
                return math.inf, Ax, Ay, Az
            if _in_triangle(Ax, Ay, Az, v0x, v0y, v0z, e1x, e1y, e1z, e2x, e2y, e2z):
                return dab, Ax, Ay, Az
            if _in_triangle(Bx, By, Bz, v0x, v0y, v0z, e1x, e1y, e1z, e2x, e2y, e2z):
                return dab, Bx, By, Bz
        else:
            if ha * hb <= 0.0:
                s = ha / (ha - hb)  # AB crosses the plane: the global minimum |AB|
                bx, by, bz = Bx, By, Bz
            else:
                # mirror B through the plane; the line A -> B' crosses it at the minimum
                bx, by, bz = Bx - 2 * hb * nx, By - 2 * hb * ny, Bz - 2 * hb * nz
                s = ha / (ha + hb)
            plane = math.sqrt((bx - Ax) ** 2 + (by - Ay) ** 2 + (bz - Az) ** 2)
            if plane >= best:
                return math.inf, Ax, Ay, Az  # not even the whole plane beats the best
            px = Ax + s * (bx - Ax)
            py = Ay + s * (by - Ay)
            pz = Az + s * (bz - Az)
            if _in_triangle(px, py, pz, v0x, v0y, v0z, e1x, e1y, e1z, e2x, e2y, e2z):
                return plane, px, py, pz
    # the plane's minimum is outside the triangle: by convexity it lies on an edge
    val, qx, qy, qz = _edge_min(tris, t, 0, 1, W, r, best)
    if val < best:
        best = val
    v, px, py, pz = _edge_min(tris, t, 1, 2, W, r, best)
    if v < val:
        val, qx, qy, qz = v, px, py, pz
        best = min(best, v)
    v, px, py, pz = _edge_min(tris, t, 2, 0, W, r, best)
    if v < val:
        val, qx, qy, qz = v, px, py, pz
    return val, qx, qy, qz


@nb.njit(cache=True)
def triangle_min_nb(tris, t, A, B, out):  # pragma: no cover - compiled
    """Exact min over triangle ``t`` of ``tris`` (n, 3, 3) of |p-A| + |p-B| (foci A, B
    (3,) in the triangles' frame); the point into ``out`` (3,)."""
    W = np.empty((1, WORK_COLUMNS))
    for a in range(3):
        W[0, a], W[0, 3 + a] = A[a], B[a]
    normals = triangle_normals_nb(tris[t : t + 1])
    val, out[0], out[1], out[2] = _triangle_min(tris[t : t + 1], normals, 0, W, 0, math.inf)
    return val


@nb.njit(cache=True, inline="always")
def _to_frame(T, o, p, W, r, c):  # pragma: no cover - compiled
    """``W[r, c:c + 3] = T[o] p`` for rigid (4, 4) poses ``T`` and a point ``p`` (3,)."""
    for a in range(3):
        W[r, c + a] = T[o, a, 0] * p[0] + T[o, a, 1] * p[1] + T[o, a, 2] * p[2] + T[o, a, 3]


@nb.njit(cache=True)
def _convex_min(tris, normals, t0, t1, W, r, best):  # pragma: no cover - compiled
    """The min of |p-A| + |p-B| (the foci of row ``r`` of ``W``) over the triangles
    ``t0:t1`` of a closed convex solid with outward faces, if below ``best``: ``(value,
    triangle, px, py, pz)``, or ``(inf, -1, nan, nan, nan)``.

    Only the triangles that have a focus strictly in front of their plane are tested.
    That is exact: |p-A| + |p-B| is convex, so at its minimum p* over the solid (when the
    segment AB misses it) minus its gradient g = (A-p*)/|A-p*| + (B-p*)/|B-p*| lies in
    the cone of the outward normals n_i of the faces at p*, g = sum l_i n_i with l_i >= 0;
    if every such face had both foci on or behind it, each g.n_i would be <= 0, so
    g.g = sum l_i g.n_i <= 0 and g = 0, which only a point of the segment AB gives. So
    p* is on a face with a focus in front. When AB meets the solid, it leaves through a
    face that the outer focus is in front of, where the minimum |AB| is reached. With
    both foci inside (nothing in front) every triangle is tested.
    """
    best_t = -1
    value = math.inf
    px = py = pz = math.nan
    Ax, Ay, Az, Bx, By, Bz = W[r, 0], W[r, 1], W[r, 2], W[r, 3], W[r, 4], W[r, 5]
    for cull in (True, False):
        tested = 0
        for t in range(t0, t1):
            if cull:
                v0x, v0y, v0z = tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2]
                e1x, e1y, e1z = tris[t, 1, 0] - v0x, tris[t, 1, 1] - v0y, tris[t, 1, 2] - v0z
                e2x, e2y, e2z = tris[t, 2, 0] - v0x, tris[t, 2, 1] - v0y, tris[t, 2, 2] - v0z
                nx = e1y * e2z - e1z * e2y
                ny = e1z * e2x - e1x * e2z
                nz = e1x * e2y - e1y * e2x
                ha = (Ax - v0x) * nx + (Ay - v0y) * ny + (Az - v0z) * nz
                hb = (Bx - v0x) * nx + (By - v0y) * ny + (Bz - v0z) * nz
                if ha <= 0.0 and hb <= 0.0:
                    continue
            tested += 1
            val, qx, qy, qz = _triangle_min(tris, normals, t, W, r, best)
            if val < value:
                value, best_t = val, t
                px, py, pz = qx, qy, qz
                best = min(best, val)
        if tested:  # else both foci are inside the solid (or on it): every triangle
            break
    return value, best_t, px, py, pz


@nb.njit(cache=True, inline="always")
def _obstacles_by_bound(A, B, obstacles, best, order, W):  # pragma: no cover - compiled
    """The active obstacles whose root box may beat ``best``, nearest first by that bound
    (insertion sort; a handful of obstacles): their indices into ``order``, their bounds
    into ``W[:, 6]``, the foci in each one's frame into its row of ``W``. Returns how
    many."""
    Ts_obs_world, active, root, node_box = obstacles[0], obstacles[2], obstacles[3], obstacles[6]
    n_vis = 0
    for o in range(Ts_obs_world.shape[0]):
        if not active[o]:
            continue
        _to_frame(Ts_obs_world, o, A, W, o, 0)
        _to_frame(Ts_obs_world, o, B, W, o, 3)
        bnd = _box_bound(W, o, node_box, root[o], best)
        if bnd >= best:
            continue
        j = n_vis
        while j > 0 and W[j - 1, 6] > bnd:
            order[j] = order[j - 1]
            W[j, 6] = W[j - 1, 6]
            j -= 1
        order[j] = o
        W[j, 6] = bnd
        n_vis += 1
    return n_vis


@nb.njit(cache=True, inline="always")
def _walk(
    o, node0, tri_offset, tris, normals, node_box, node_first, node_count, W, stack, found
):  # pragma: no cover - compiled
    """Branch and bound down obstacle ``o``'s BVH from its root ``node0``, the nearer child first, for a value
    below ``found[0]``: ``found = (best, obstacle, triangle, px, py, pz)`` (the point in
    the obstacle's frame), updated; returns it."""
    best, best_obs, best_tri, bx, by, bz = found
    stack[0] = node0
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        c = node_count[node]
        if c > 0:
            s = node_first[node] + tri_offset[o]
            for t in range(s, s + c):
                val, px, py, pz = _triangle_min(tris, normals, t, W, o, best)
                if val < best:
                    best, best_obs, best_tri, bx, by, bz = val, o, t, px, py, pz
            continue
        l_node = node_first[node]
        bl = _box_bound(W, o, node_box, l_node, best)
        br = _box_bound(W, o, node_box, l_node + 1, best)
        sp = push_children_nb(stack, sp, l_node, bl, br, best)  # the nearer expanded first
    return best, best_obs, best_tri, bx, by, bz


@nb.njit(cache=True, inline="always")
def min_focal_sum_work_nb(
    A, B, obstacles, hint_obs, hint_tri, stack, W, out_point
):  # pragma: no cover - compiled
    """:func:`min_focal_sum_nb` with its float64 scratch ``W`` (:func:`focal_work`)
    handed in: the step loop's query, which allocates nothing."""
    Ts_obs_world, Ts_world_obs, active, root, tri_offset, tris, node_box, node_first, node_count = (
        obstacles[:9]
    )
    convex, normals = obstacles[9], obstacles[18]
    n_obs = Ts_obs_world.shape[0]
    best, best_obs, best_tri = math.inf, -1, -1
    bx = by = bz = 0.0
    if (
        hint_obs >= 0
        and hint_obs < n_obs
        and active[hint_obs]
        and hint_tri >= tri_offset[hint_obs]
        and hint_tri < tris.shape[0]
    ):  # the hinted triangle's value starts the bound
        _to_frame(Ts_obs_world, hint_obs, A, W, hint_obs, 0)
        _to_frame(Ts_obs_world, hint_obs, B, W, hint_obs, 3)
        val, px, py, pz = _triangle_min(tris, normals, hint_tri, W, hint_obs, math.inf)
        best, best_obs, best_tri = val, hint_obs, hint_tri
        if val < math.inf:
            bx, by, bz = px, py, pz
    order = stack[STACK_SIZE:]  # the tail of the scratch; the head is the BVH stack
    n_vis = _obstacles_by_bound(A, B, obstacles, best, order, W)
    found = (best, best_obs, best_tri, bx, by, bz)
    for oi in range(n_vis):
        o = order[oi]
        if W[oi, 6] >= found[0]:
            continue
        if convex[o]:  # its triangles facing a focus, one by one: no BVH walk
            t1 = tri_offset[o + 1] if o + 1 < n_obs else tris.shape[0]
            val, t, px, py, pz = _convex_min(tris, normals, tri_offset[o], t1, W, o, found[0])
            if val < found[0]:
                found = (val, o, t, px, py, pz)
            continue
        found = _walk(
            o, root[o], tri_offset, tris, normals, node_box, node_first, node_count, W, stack,
            found,
        )  # fmt: skip
    best, best_obs, best_tri, bx, by, bz = found
    if obstacles[13].shape[0] > 0:  # the clouds' points (none: a mesh-only set)
        clouds = obstacles[10:18]
        best_local = np.empty(3)
        best_local[0], best_local[1], best_local[2] = bx, by, bz
        best, best_obs, best_tri = cloud_hinted_nb(
            A, B, Ts_obs_world, active, clouds, hint_obs, hint_tri, best, best_obs, best_tri,
            best_local,
        )  # fmt: skip
        best, best_obs, best_tri = cloud_min_focal_sum_nb(
            A, B, Ts_obs_world, active, clouds, best, best_obs, best_tri, best_local, stack
        )
        bx, by, bz = best_local[0], best_local[1], best_local[2]
    if best_obs >= 0:
        T = Ts_world_obs
        o = best_obs
        for a in range(3):
            out_point[a] = T[o, a, 0] * bx + T[o, a, 1] * by + T[o, a, 2] * bz + T[o, a, 3]
    else:
        out_point[0] = out_point[1] = out_point[2] = math.nan
    return best, best_obs, best_tri


@nb.njit(cache=True, inline="always")
def min_focal_sum_nb(A, B, obstacles, hint_obs, hint_tri, stack, out_point):  # pragma: no cover
    """Exact min over every active obstacle of |p-A| + |p-B| (world foci A, B); over a
    cloud, of its points' values (:func:`ff3d.geometry.cloud.point_value_nb`: the cloud
    inflated by its margin).

    ``obstacles`` is :meth:`ff3d.geometry.bvh.ObstacleSet.kernel_args`.
    ``hint_obs``/``hint_tri`` (or -1) name a triangle (or a cloud point, ``-2 - point``)
    evaluated first (the previous step's best, say): its value starts the bound, so the
    walk prunes from the top; the result does not depend on it. ``stack`` is int64
    scratch of :data:`STACK_SIZE` + the number of obstacles. Returns ``(value, obstacle,
    element)``, the minimising point (world) into ``out_point``; ``element`` indexes the
    concatenated ``tris``, or is ``-2 - point`` for a cloud's point (an index into the
    concatenated points). ``(inf, -1, -1)`` when there is no active obstacle.
    """
    W = focal_work(obstacles[0].shape[0])
    return min_focal_sum_work_nb(A, B, obstacles, hint_obs, hint_tri, stack, W, out_point)


__all__ = [
    "MAX_CULLED_TRIANGLES",
    "MAX_DEPTH",
    "STACK_SIZE",
    "focal_work",
    "min_focal_sum_nb",
    "min_focal_sum_work_nb",
    "triangle_min_nb",
    "triangle_normals_nb",
]
