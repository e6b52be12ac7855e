"""Exact distances between the verifier's bodies and triangle meshes, compiled (numba).

A body is a box (half extents), a sphere (radius), a cylinder or a capsule (radius and
half length along its z axis), or a triangle mesh with its own BVH; an obstacle is a
triangle mesh under its BVH (:class:`ff3d.geometry.bvh.MeshBVH`'s layout), in its own frame.
The distance of a body to one triangle is

- a point's (sphere) or a segment's (capsule) distance to the triangle, closed form,
  less the radius;
- for a box or a cylinder, GJK (Gilbert, Johnson and Keerthi) on the Minkowski
  difference of body and triangle: it stops when its upper bound ``|v|`` and its lower
  bound ``v·w/|v|`` are within :data:`GJK_TOL_M` of each other, so it is exact to that
  (a box is a polytope: GJK ends on the exact simplex; a cylinder's curved side
  converges to the tolerance);
- for a mesh, the smallest of the two triangles' edge-against-triangle distances.

A body against a mesh is a branch and bound down the mesh's BVH: a node is skipped when
the gap between the body's bounding box (in the obstacle's frame) and the node's box
reaches the best distance so far, so only the triangles that can be nearest are ever
measured; a hinted triangle (the last step's nearest, say) is measured first and starts
the bound. Every query takes a ``cutoff``: a distance at or above it is not needed, and
the query then only says so (``exact`` False, the value a lower bound, at least the
cutoff), which is what lets the verifier keep only the distances that matter.

:mod:`ff3d.verification.clearance` is the verifier's per-step loop over these queries.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.traversal import push_children_nb

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

# body kinds
BOX, SPHERE, CYLINDER, CAPSULE, MESH = 0, 1, 2, 3, 4
#: GJK stops when its upper and lower bounds of the distance are this close (m).
GJK_TOL_M = 1e-10
#: GJK's iteration limit (a box ends in a handful; a cylinder's side in a few dozen).
GJK_MAX_ITER = 200
#: Depth of the BVH traversal stacks (the BVH builder stays far below it).
STACK_DEPTH = 256


# ---------------------------------------------------------------------------------------
# points, segments and triangles


@nb.njit(cache=True)
def point_triangle_sq(px, py, pz, tri):  # pragma: no cover - compiled
    """Squared distance from a point to a triangle ``tri`` (3, 3) (Voronoi regions)."""
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    abx, aby, abz = tri[1, 0] - ax, tri[1, 1] - ay, tri[1, 2] - az
    acx, acy, acz = tri[2, 0] - ax, tri[2, 1] - ay, tri[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = px - tri[1, 0], py - tri[1, 1], pz - tri[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bpx * bpx + bpy * bpy + bpz * bpz
    cpx, cpy, cpz = px - tri[2, 0], py - tri[2, 1], pz - tri[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cpx * cpx + cpy * cpy + cpz * cpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        qx, qy, qz = apx - t * abx, apy - t * aby, apz - t * abz
        return qx * qx + qy * qy + qz * qz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        qx, qy, qz = apx - t * acx, apy - t * acy, apz - t * acz
        return qx * qx + qy * qy + qz * qz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bcx, bcy, bcz = tri[2, 0] - tri[1, 0], tri[2, 1] - tri[1, 1], tri[2, 2] - tri[1, 2]
        qx, qy, qz = bpx - t * bcx, bpy - t * bcy, bpz - t * bcz
        return qx * qx + qy * qy + qz * qz
    den = va + vb + vc
    if not den > 0.0:  # a degenerate (flat) triangle: its edges hold the answer
        return min(
            segment_segment_sq(px, py, pz, px, py, pz, tri[0], tri[1]),
            segment_segment_sq(px, py, pz, px, py, pz, tri[1], tri[2]),
            segment_segment_sq(px, py, pz, px, py, pz, tri[2], tri[0]),
        )
    v = vb / den
    w = vc / den
    qx = apx - abx * v - acx * w
    qy = apy - aby * v - acy * w
    qz = apz - abz * v - acz * w
    return qx * qx + qy * qy + qz * qz


@nb.njit(cache=True)
def segment_segment_sq(p1x, p1y, p1z, q1x, q1y, q1z, p2, q2):  # pragma: no cover
    """Squared distance between the segments p1-q1 (scalars) and p2-q2 ((3,) each)."""
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1x - p2[0], p1y - p2[1], p1z - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-300
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = min(1.0, max(0.0, f / e))
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t = 0.0
            s = min(1.0, max(0.0, -c / a))
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            den = a * e - b * b
            s = min(1.0, max(0.0, (b * f - c * e) / den)) if den > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(1.0, max(0.0, -c / a))
            elif t > 1.0:
                t = 1.0
                s = min(1.0, max(0.0, (b - c) / a))
    x = rx + d1x * s - d2x * t
    y = ry + d1y * s - d2y * t
    z = rz + d1z * s - d2z * t
    return x * x + y * y + z * z


@nb.njit(cache=True)
def segment_triangle_dist(px, py, pz, qx, qy, qz, tri):  # pragma: no cover - compiled
    """Distance from the segment p-q to a triangle ``tri`` (3, 3): 0 where it pierces
    the triangle, else the nearest of its ends to the triangle and of it to the edges."""
    abx, aby, abz = tri[1, 0] - tri[0, 0], tri[1, 1] - tri[0, 1], tri[1, 2] - tri[0, 2]
    acx, acy, acz = tri[2, 0] - tri[0, 0], tri[2, 1] - tri[0, 1], tri[2, 2] - tri[0, 2]
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    hp = nx * (px - tri[0, 0]) + ny * (py - tri[0, 1]) + nz * (pz - tri[0, 2])
    hq = nx * (qx - tri[0, 0]) + ny * (qy - tri[0, 1]) + nz * (qz - tri[0, 2])
    if hp * hq <= 0.0 and hp != hq:  # the segment reaches the plane: inside the triangle?
        t = hp / (hp - hq)
        x, y, z = px + t * (qx - px), py + t * (qy - py), pz + t * (qz - pz)
        wx, wy, wz = x - tri[0, 0], y - tri[0, 1], z - tri[0, 2]
        d00 = abx * abx + aby * aby + abz * abz
        d01 = abx * acx + aby * acy + abz * acz
        d11 = acx * acx + acy * acy + acz * acz
        d20 = wx * abx + wy * aby + wz * abz
        d21 = wx * acx + wy * acy + wz * acz
        den = d00 * d11 - d01 * d01
        if den > 0.0:
            bv = (d11 * d20 - d01 * d21) / den
            bw = (d00 * d21 - d01 * d20) / den
            if bv >= 0.0 and bw >= 0.0 and bv + bw <= 1.0:
                return 0.0
    d2 = min(point_triangle_sq(px, py, pz, tri), point_triangle_sq(qx, qy, qz, tri))
    d2 = min(d2, segment_segment_sq(px, py, pz, qx, qy, qz, tri[0], tri[1]))
    d2 = min(d2, segment_segment_sq(px, py, pz, qx, qy, qz, tri[1], tri[2]))
    d2 = min(d2, segment_segment_sq(px, py, pz, qx, qy, qz, tri[2], tri[0]))
    return math.sqrt(d2)


@nb.njit(cache=True)
def triangle_triangle_dist(A, B):  # pragma: no cover - compiled
    """Distance between two triangles (3, 3) in one frame: the smallest of each one's
    edges against the other (0 where they intersect)."""
    d = math.inf
    for i in range(3):
        a0, a1 = A[i], A[(i + 1) % 3]
        d = min(d, segment_triangle_dist(a0[0], a0[1], a0[2], a1[0], a1[1], a1[2], B))
        b0, b1 = B[i], B[(i + 1) % 3]
        d = min(d, segment_triangle_dist(b0[0], b0[1], b0[2], b1[0], b1[1], b1[2], A))
    return d


# ---------------------------------------------------------------------------------------
# GJK: a box or a cylinder against a triangle


@nb.njit(cache=True, inline="always")
def _support(kind, h, R, t, dx, dy, dz):  # pragma: no cover - compiled
    """The body's farthest point in direction d, both in the frame the body is posed in
    by ``R``, ``t``: a box (half extents ``h``), a cylinder (radius ``h[0]``, half
    length ``h[2]`` along z), or the core of a capsule (the segment ±``h[2]`` along z)
    or of a sphere (its centre)."""
    lx = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
    ly = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
    lz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
    sx, sy, sz = 0.0, 0.0, 0.0
    if kind == BOX:
        sx = h[0] if lx >= 0.0 else -h[0]
        sy = h[1] if ly >= 0.0 else -h[1]
        sz = h[2] if lz >= 0.0 else -h[2]
    elif kind == CYLINDER or kind == CAPSULE:
        sz = h[2] if lz >= 0.0 else -h[2]
        rr = math.sqrt(lx * lx + ly * ly)
        if kind == CYLINDER and rr > 0.0:
            sx, sy = h[0] * lx / rr, h[0] * ly / rr
    return (
        R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sz + t[0],
        R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sz + t[1],
        R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sz + t[2],
    )


@nb.njit(cache=True, inline="always")
def _minkowski_support(kind, h, R, t, V, first, last, dx, dy, dz):  # pragma: no cover
    """The support point of (body - conv(V[first:last])) in direction d: the body's
    farthest point along d less the vertices' farthest along -d."""
    ax, ay, az = _support(kind, h, R, t, dx, dy, dz)
    b = first
    bd = dx * V[first, 0] + dy * V[first, 1] + dz * V[first, 2]
    for r in range(first + 1, last):
        dr = dx * V[r, 0] + dy * V[r, 1] + dz * V[r, 2]
        if dr < bd:
            b, bd = r, dr
    return ax - V[b, 0], ay - V[b, 1], az - V[b, 2]


@nb.njit(cache=True)
def _closest_on_segment(W, i, j):  # pragma: no cover - compiled
    """The point of segment W[i]-W[j] nearest the origin: ``(kept, i', j', x, y, z)``
    where ``kept`` (1 or 2) vertices ``i', j'`` span the feature it lies on."""
    ax, ay, az = W[i, 0], W[i, 1], W[i, 2]
    ex, ey, ez = W[j, 0] - ax, W[j, 1] - ay, W[j, 2] - az
    ee = ex * ex + ey * ey + ez * ez
    t = -(ax * ex + ay * ey + az * ez) / ee if ee > 0.0 else 1.0
    if t <= 0.0:
        return 1, i, i, ax, ay, az
    if t >= 1.0:
        return 1, j, j, W[j, 0], W[j, 1], W[j, 2]
    return 2, i, j, ax + t * ex, ay + t * ey, az + t * ez


@nb.njit(cache=True)
def _closest_on_triangle(W, i, j, k):  # pragma: no cover - compiled
    """The point of triangle W[i], W[j], W[k] nearest the origin (Voronoi regions):
    ``(kept, a, b, c, x, y, z)`` with the ``kept`` vertices of its feature first."""
    ax, ay, az = W[i, 0], W[i, 1], W[i, 2]
    abx, aby, abz = W[j, 0] - ax, W[j, 1] - ay, W[j, 2] - az
    acx, acy, acz = W[k, 0] - ax, W[k, 1] - ay, W[k, 2] - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1, i, i, i, ax, ay, az
    bx, by, bz = W[j, 0], W[j, 1], W[j, 2]
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        return 1, j, j, j, bx, by, bz
    cx, cy, cz = W[k, 0], W[k, 1], W[k, 2]
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        return 1, k, k, k, cx, cy, cz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return 2, i, j, j, ax + t * abx, ay + t * aby, az + t * abz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return 2, i, k, k, ax + t * acx, ay + t * acy, az + t * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 2, j, k, k, bx + t * (cx - bx), by + t * (cy - by), bz + t * (cz - bz)
    den = va + vb + vc
    if not den > 0.0:  # flat: the nearest of its edges
        best_n, best_a, best_b = 0, i, i
        bx_, by_, bz_, bd = 0.0, 0.0, 0.0, math.inf
        for p, q in ((i, j), (j, k), (k, i)):
            n, a, b, x, y, z = _closest_on_segment(W, p, q)
            d = x * x + y * y + z * z
            if d < bd:
                best_n, best_a, best_b, bx_, by_, bz_, bd = n, a, b, x, y, z, d
        return best_n, best_a, best_b, best_b, bx_, by_, bz_
    # inside the face: the origin's projection onto its plane, from the normal (far
    # better conditioned than the barycentric sum when the vertices are far apart, as
    # a large obstacle's support points are, and the face is thin)
    nx = aby * acz - abz * acy
    ny = abz * acx - abx * acz
    nz = abx * acy - aby * acx
    s = (nx * ax + ny * ay + nz * az) / (nx * nx + ny * ny + nz * nz)
    return 3, i, j, k, s * nx, s * ny, s * nz


@nb.njit(cache=True)
def _closest_on_simplex(W, n):  # pragma: no cover - compiled
    """Reduce the simplex W[:n] to the feature nearest the origin (in place): ``(n',
    x, y, z)``; ``n' == 4`` when the origin is inside the tetrahedron."""
    if n == 1:
        return 1, W[0, 0], W[0, 1], W[0, 2]
    if n == 2:
        # np.int64: numba compiles a callee once per literal argument, these once for all
        m3, a3, b3, x, y, z = _closest_on_segment(W, np.int64(0), np.int64(1))
        c3 = b3
    elif n == 3:
        m3, a3, b3, c3, x, y, z = _closest_on_triangle(W, np.int64(0), np.int64(1), np.int64(2))
    else:
        m3, a3, b3, c3, x, y, z = _closest_on_tetrahedron(W)
        if m3 == 4:
            return 4, 0.0, 0.0, 0.0
    kept = (a3, b3, c3)
    for r in range(m3):
        W[4 + r, 0], W[4 + r, 1], W[4 + r, 2] = W[kept[r], 0], W[kept[r], 1], W[kept[r], 2]
    for r in range(m3):
        W[r, 0], W[r, 1], W[r, 2] = W[4 + r, 0], W[4 + r, 1], W[4 + r, 2]
    return m3, x, y, z


@nb.njit(cache=True)
def _closest_on_tetrahedron(W):  # pragma: no cover - compiled
    """The tetrahedron W[0:4]'s point nearest the origin: ``(kept, a, b, c, x, y, z)``,
    ``kept == 4`` when the origin is inside (strictly on the inner side of every face).
    Otherwise the nearest point of its four faces: all four are measured, since the side
    tests of a nearly flat tetrahedron cannot be trusted to say which faces face the
    origin."""
    best = math.inf
    out = (4, 0, 0, 0, 0.0, 0.0, 0.0)
    inside = True
    for f in range(4):
        # face (i, j, k) and the vertex o opposite it
        i, j, k, o = 0, 1, 2, 3
        if f == 0:
            i, o = 3, 0
        elif f == 1:
            j, o = 3, 1
        elif f == 2:
            k, o = 3, 2
        ex, ey, ez = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
        gx, gy, gz = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
        nx, ny, nz = ey * gz - ez * gy, ez * gx - ex * gz, ex * gy - ey * gx
        s_origin = -(nx * W[i, 0] + ny * W[i, 1] + nz * W[i, 2])
        s_opp = nx * (W[o, 0] - W[i, 0]) + ny * (W[o, 1] - W[i, 1]) + nz * (W[o, 2] - W[i, 2])
        if not s_origin * s_opp > 0.0:
            inside = False
        m, a, b, c, x, y, z = _closest_on_triangle(W, i, j, k)
        d = x * x + y * y + z * z
        if d < best:
            best = d
            out = (m, a, b, c, x, y, z)
    if inside:
        return (4, 0, 0, 0, 0.0, 0.0, 0.0)
    return out


@nb.njit(cache=True)
def gjk_dist(kind, h, R, t, V, first, last, cutoff, W, d0):  # pragma: no cover - compiled
    """Distance from a convex body (``kind``, ``h``, posed at ``R``, ``t``: see
    :func:`_support`; a capsule's or sphere's core) to the convex hull of the points
    ``V[first:last]`` (a triangle, or a convex obstacle's vertices), one frame:
    ``(d, exact)``; ``exact`` False when the distance is at least ``cutoff`` (``d`` is
    then a lower bound, ``>= cutoff``). ``W`` is (8, 3) scratch; ``d0`` (3,) the search
    direction to start from (the last answer's, say: any nonzero vector will do) is set
    to this answer's (from the hull towards the body)."""
    dx, dy, dz = d0[0], d0[1], d0[2]
    if dx == 0.0 and dy == 0.0 and dz == 0.0:
        dx = 1.0
    vx, vy, vz = _minkowski_support(kind, h, R, t, V, first, last, -dx, -dy, -dz)
    W[0, 0], W[0, 1], W[0, 2] = vx, vy, vz
    cut2 = cutoff * cutoff
    n = 1
    for _ in range(GJK_MAX_ITER):
        wx, wy, wz = _minkowski_support(kind, h, R, t, V, first, last, -vx, -vy, -vz)
        vv = vx * vx + vy * vy + vz * vz
        vw = vx * wx + vy * wy + vz * wz
        if vw > 0.0 and vw * vw >= cut2 * vv:
            d0[0], d0[1], d0[2] = vx, vy, vz
            return vw / math.sqrt(vv), False  # the supporting plane is beyond the cutoff
        if vv - vw <= GJK_TOL_M * math.sqrt(vv):
            break
        new = True
        for r in range(n):
            if W[r, 0] == wx and W[r, 1] == wy and W[r, 2] == wz:
                new = False  # no new support point: converged
        if not new:
            break
        W[n, 0], W[n, 1], W[n, 2] = wx, wy, wz
        n, x, y, z = _closest_on_simplex(W, n + 1)
        nv = x * x + y * y + z * z
        if n == 4 or nv <= 1e-30:
            return 0.0, True
        if nv >= vv:
            break  # rounding: no more progress
        vx, vy, vz = x, y, z
    d0[0], d0[1], d0[2] = vx, vy, vz
    return math.sqrt(vx * vx + vy * vy + vz * vz), True


@nb.njit(cache=True)
def body_triangle_dist(kind, h, R, t, tri, cutoff, W, d0):  # pragma: no cover - compiled
    """Distance from a primitive body (``kind``, parameters ``h``: box half extents;
    sphere radius ``h[0]``; cylinder and capsule radius ``h[0]``, half length ``h[2]``)
    posed at ``R``, ``t`` in the triangle's frame, to triangle ``tri`` (3, 3):
    ``(d, exact)`` as :func:`gjk_dist` (closed forms for a sphere and a capsule)."""
    if kind == SPHERE:
        return math.sqrt(point_triangle_sq(t[0], t[1], t[2], tri)) - h[0], True
    if kind == CAPSULE:
        ax, ay, az = R[0, 2] * h[2], R[1, 2] * h[2], R[2, 2] * h[2]
        d = segment_triangle_dist(
            t[0] - ax, t[1] - ay, t[2] - az, t[0] + ax, t[1] + ay, t[2] + az, tri
        )
        return d - h[0], True
    return gjk_dist(kind, h, R, t, tri, np.int64(0), np.int64(3), cutoff, W, d0)  # not literals


@nb.njit(cache=True)
def body_convex_dist(kind, h, R, t, V, first, last, cutoff, W, d0):  # pragma: no cover
    """Distance from a primitive body (as :func:`body_triangle_dist`) to a convex
    obstacle, the hull of its vertices ``V[first:last]``: GJK on the whole obstacle at
    once (a sphere's and a capsule's core, less the radius). ``(d, exact)``; 0 where
    they overlap (the body touches or enters the obstacle)."""
    r = h[0] if kind == SPHERE or kind == CAPSULE else 0.0
    d, exact = gjk_dist(kind, h, R, t, V, first, last, cutoff + r, W, d0)
    return max(d - r, 0.0) if d > 0.0 else 0.0, exact


@nb.njit(cache=True, inline="always")
def box_gap(c, e, box):  # pragma: no cover - compiled
    """Distance between the box ``c ± e`` and a ``(lo, hi)`` row: a lower bound of the
    distance between anything in the one and anything in the other."""
    g = 0.0
    for a in range(3):
        d = max(box[a] - (c[a] + e[a]), (c[a] - e[a]) - box[3 + a])
        if d > 0.0:
            g += d * d
    return math.sqrt(g)


@nb.njit(cache=True, inline="always")
def _towards(t, tri, d):  # pragma: no cover - compiled
    """``d`` = from a triangle's centroid to the point ``t``: where GJK starts."""
    for a in range(3):
        d[a] = t[a] - (tri[0, a] + tri[1, a] + tri[2, a]) / 3.0


@nb.njit(cache=True)
def body_mesh_dist(kind, h, R, t, ext, mesh, o, cutoff, hint, d0, stack, W, d):  # pragma: no cover
    """Distance from a primitive body (as :func:`body_triangle_dist`, posed in obstacle
    ``o``'s frame, ``ext`` its half extents there) to that obstacle's mesh: ``(d, exact,
    triangle)``; ``exact`` False (``d = cutoff``, a lower bound) when no triangle is
    nearer than ``cutoff``. ``mesh`` is ``(root, tri_offset, tris, node_box, node_first,
    node_count)`` (:meth:`ff3d.geometry.bvh.ObstacleSet.kernel_args`' layout); ``hint``, a
    triangle index into ``tris`` (or -1), is measured first, GJK starting from ``d0``
    (3,) (its last direction; updated). ``d`` (3,) scratch."""
    root, tri_offset, tris, node_box, node_first, node_count = mesh
    best = cutoff
    best_tri = -1
    exact = False
    if hint >= 0:
        dist, ex = body_triangle_dist(kind, h, R, t, tris[hint], best, W, d0)
        if ex and dist < best:
            best, best_tri, exact = dist, hint, True
    stack[0] = root[o]
    sp = 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        c = node_count[node]
        if c > 0:
            s = node_first[node] + tri_offset[o]
            for tr in range(s, s + c):
                if tr == hint:
                    continue
                _towards(t, tris[tr], d)
                dist, ex = body_triangle_dist(kind, h, R, t, tris[tr], best, W, d)
                if ex and dist < best:
                    best, best_tri, exact = dist, tr, True
                    d0[0], d0[1], d0[2] = d[0], d[1], d[2]
            continue
        left = node_first[node]
        bl = box_gap(t, ext, node_box[left])
        br = box_gap(t, ext, node_box[left + 1])
        sp = push_children_nb(stack, sp, left, bl, br, best)
    return best, exact, best_tri


@nb.njit(cache=True)
def mesh_mesh_dist(R, t, body, b, mesh, o, cutoff, stack, A, B):  # pragma: no cover
    """Distance from body mesh ``b`` (in ``body``, the same layout as ``mesh``) posed at
    ``R``, ``t`` in obstacle ``o``'s frame to that obstacle's mesh: ``(d, exact)`` as
    :func:`body_mesh_dist`. A branch and bound over node pairs, each bounded by the gap
    between the body node's box (as a box in the obstacle's frame) and the obstacle's.
    ``stack`` (STACK_DEPTH * 4, 2) int64, ``A``, ``B`` (3, 3) scratch."""
    b_root, b_off, b_tris, b_box, b_first, b_count = body
    root, tri_offset, tris, node_box, node_first, node_count = mesh
    best = cutoff
    exact = False
    c = np.empty(3)
    e = np.empty(3)
    stack[0, 0], stack[0, 1] = b_root[b], root[o]
    sp = 1
    while sp > 0:
        sp -= 1
        nb_, no = stack[sp, 0], stack[sp, 1]
        _node_in_frame(b_box[nb_], R, t, c, e)
        if box_gap(c, e, node_box[no]) >= best:
            continue
        cb, co = b_count[nb_], node_count[no]
        if cb > 0 and co > 0:
            sb = b_first[nb_] + b_off[b]
            so = node_first[no] + tri_offset[o]
            for i in range(sb, sb + cb):
                for r in range(3):
                    x, y, z = b_tris[i, r, 0], b_tris[i, r, 1], b_tris[i, r, 2]
                    A[r, 0] = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0]
                    A[r, 1] = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1]
                    A[r, 2] = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2]
                for j in range(so, so + co):
                    d = triangle_triangle_dist(A, tris[j])
                    if d < best:
                        best, exact = d, True
            continue
        # split the node with the larger box (a leaf never splits)
        vol_b = (b_box[nb_, 3] - b_box[nb_, 0]) + (b_box[nb_, 4] - b_box[nb_, 1])
        vol_b += b_box[nb_, 5] - b_box[nb_, 2]
        vol_o = (node_box[no, 3] - node_box[no, 0]) + (node_box[no, 4] - node_box[no, 1])
        vol_o += node_box[no, 5] - node_box[no, 2]
        if co > 0 or (cb == 0 and vol_b >= vol_o):
            left = b_first[nb_]
            stack[sp, 0], stack[sp, 1] = left + 1, no
            stack[sp + 1, 0], stack[sp + 1, 1] = left, no
        else:
            left = node_first[no]
            stack[sp, 0], stack[sp, 1] = nb_, left + 1
            stack[sp + 1, 0], stack[sp + 1, 1] = nb_, left
        sp += 2
    return best, exact


@nb.njit(cache=True, inline="always")
def _node_in_frame(box, R, t, c, e):  # pragma: no cover - compiled
    """The box ``c ± e`` (another frame's axes) holding the ``(lo, hi)`` row ``box``
    moved by ``R``, ``t``."""
    for a in range(3):
        c[a] = t[a]
        e[a] = 0.0
    for j in range(3):
        m = 0.5 * (box[j] + box[3 + j])
        r = 0.5 * (box[3 + j] - box[j])
        for a in range(3):
            c[a] += R[a, j] * m
            e[a] += abs(R[a, j]) * r


# ---------------------------------------------------------------------------------------
# inside an obstacle


@nb.njit(cache=True)
def winding_number(px, py, pz, tris, first, last):  # pragma: no cover - compiled
    """The generalised winding number of a point about triangles ``tris[first:last]``
    (one frame): their solid angles (Van Oosterom and Strackee) over 4 pi; 1 inside a
    closed mesh, 0 outside."""
    total = 0.0
    for i in range(first, last):
        ax, ay, az = tris[i, 0, 0] - px, tris[i, 0, 1] - py, tris[i, 0, 2] - pz
        bx, by, bz = tris[i, 1, 0] - px, tris[i, 1, 1] - py, tris[i, 1, 2] - pz
        cx, cy, cz = tris[i, 2, 0] - px, tris[i, 2, 1] - py, tris[i, 2, 2] - pz
        la = math.sqrt(ax * ax + ay * ay + az * az)
        lb = math.sqrt(bx * bx + by * by + bz * bz)
        lc = math.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
        den = (
            la * lb * lc
            + (ax * bx + ay * by + az * bz) * lc
            + (bx * cx + by * cy + bz * cz) * la
            + (cx * ax + cy * ay + cz * az) * lb
        )
        total += math.atan2(det, den)
    return total / (2.0 * math.pi)
