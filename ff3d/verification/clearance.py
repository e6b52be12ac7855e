"""The fast exact check's per-step loop, compiled: every body class's exact smallest
distance at every step, with the fewest distance queries.

Per step: forward kinematics of the planned joints poses the robot's shapes (and the
stream from the nozzle to ``stop`` short of the spot); then each (shape, obstacle) pair
gets a lower bound of its distance and is measured (:mod:`ff3d.geometry.distance`) only if that
bound is below the best distance of its class so far, or if a collision is possible.
The bounds are

- temporal: a pair's distance shrinks from one step to the next by at most how far any
  point of the shape moved (for a rigid shape ``|Δc| + ‖R' - R‖ ρ`` with ``ρ`` its
  bounding radius about its centre ``c``, ``‖R' - R‖ = sqrt(3 - tr(Rᵀ R'))``; for the
  stream the larger move of its two ends), so last step's distance (or bound) less that
  motion bounds this step's, at the cost of a few multiplications;
- spatial, when that is not enough: the gap between the shape's bounding box in the
  obstacle's frame and the obstacle's own box.

Each class's search starts with the pair that was its nearest last step, measured from
that pair's last nearest triangle, so the best distance is known at once and the other
pairs are ruled out by their bounds. The result at every step is exact: every pair that
could be nearer than the best was measured. A pair whose distance is below
``contact_tol``, and a body whose point is inside an obstacle, is reported as an event
for FCL to decide (:mod:`ff3d.verification.fcl`).

Inside or outside: for a closed obstacle mesh, a point of the body that stays farther
from the surface than it moves cannot cross it, so the inside test (a winding number)
runs only when a pair's boxes overlap and its temporal bound no longer rules a crossing
out; for an open mesh it runs whenever the boxes overlap.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.cloud_distance import cloud_body_dist_nb
from ff3d.geometry.distance import (
    BOX,
    CYLINDER,
    MESH,
    SPHERE,
    STACK_DEPTH,
    body_convex_dist,
    body_mesh_dist,
    box_gap,
    mesh_mesh_dist,
    winding_number,
)
from ff3d.kinematics.robot import fk_chain_nb
from ff3d.verification.bodies import STREAM_MIN_LENGTH_M

# this module's kernels are keyed on every kernel source (ff3d._compile)
key_on_sources(__file__, "ff3d.verification.bodies")


#: The classes of :mod:`ff3d.verification.bodies`: the stream against the painted surface is the
#: stream's pair whose obstacle is that step's painted one.
STREAM_CLASS, STREAM_SURFACE_CLASS = 2, 3
#: Event kinds: a pair nearer than the contact tolerance (FCL gives the verdict), and a
#: body whose reference point is inside an obstacle.
EVENT_CONTACT, EVENT_BURIED = 0, 1
#: Inside-test states of a pair.
UNKNOWN, OUTSIDE, INSIDE = -1, 0, 1
#: Added to every motion bound (m): rounding in the poses cannot make a bound unsafe.
MOTION_PAD_M = 1e-12


@nb.njit(cache=True)
def _pose_shapes(kin, q, link, T_ls, nozzle, spot, stop, Ts_link, poses):  # pragma: no cover
    """World poses (S, 4, 4) of the robot's shapes (``link``, ``T_ls``; the chain's FK
    of ``q`` into ``Ts_link``) and of the stream (last: z along nozzle -> spot, centred
    on its body from the nozzle to ``stop`` short of the spot). Returns the stream's
    half length (<= 0: no stream body)."""
    fk_chain_nb(kin, q, Ts_link)
    for j in range(link.shape[0]):
        A = Ts_link[link[j]]
        B = T_ls[j]
        for r in range(3):
            for c in range(4):
                poses[j, r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]
            poses[j, r, 3] += A[r, 3]
    s = poses.shape[0] - 1
    ux, uy, uz = spot[0] - nozzle[0], spot[1] - nozzle[1], spot[2] - nozzle[2]
    reach = math.sqrt(ux * ux + uy * uy + uz * uz)
    if reach > 0.0:
        ux, uy, uz = ux / reach, uy / reach, uz / reach
    half = 0.5 * (reach - stop)
    # x: across the stream (any will do: the capsule is round), y = z × x
    ax, ay = (1.0, 0.0) if abs(ux) < 0.9 else (0.0, 1.0)
    xx, xy, xz = ay * uz, -ax * uz, ax * uy - ay * ux
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    if n > 0.0:
        xx, xy, xz = xx / n, xy / n, xz / n
    yx, yy, yz = uy * xz - uz * xy, uz * xx - ux * xz, ux * xy - uy * xx
    poses[s, 0, 0], poses[s, 0, 1], poses[s, 0, 2] = xx, yx, ux
    poses[s, 1, 0], poses[s, 1, 1], poses[s, 1, 2] = xy, yy, uy
    poses[s, 2, 0], poses[s, 2, 1], poses[s, 2, 2] = xz, yz, uz
    hp = max(half, 0.0)
    poses[s, 0, 3] = nozzle[0] + hp * ux
    poses[s, 1, 3] = nozzle[1] + hp * uy
    poses[s, 2, 3] = nozzle[2] + hp * uz
    poses[s, 3, 0], poses[s, 3, 1], poses[s, 3, 2], poses[s, 3, 3] = 0.0, 0.0, 0.0, 1.0
    return half


@nb.njit(cache=True)
def _motion(A, B, center, bound_r, capsule_half_a, capsule_half_b):  # pragma: no cover
    """How far any point of a shape moves from pose ``A`` to ``B`` (4, 4), at most: a
    rigid shape about its ``center`` within ``bound_r``; a capsule of changing half
    length (>= 0: the stream) by its ends."""
    if capsule_half_a >= 0.0:
        m = 0.0
        for sgn in (-1.0, 1.0):
            d = 0.0
            for r in range(3):
                ea = A[r, 3] + sgn * capsule_half_a * A[r, 2]
                eb = B[r, 3] + sgn * capsule_half_b * B[r, 2]
                d += (ea - eb) * (ea - eb)
            m = max(m, math.sqrt(d))
        return m + MOTION_PAD_M
    dc = 0.0
    tr = 0.0
    for r in range(3):
        ca = A[r, 3] + A[r, 0] * center[0] + A[r, 1] * center[1] + A[r, 2] * center[2]
        cb = B[r, 3] + B[r, 0] * center[0] + B[r, 1] * center[1] + B[r, 2] * center[2]
        dc += (ca - cb) * (ca - cb)
        for c in range(3):
            tr += A[c, r] * B[c, r]
    return math.sqrt(dc) + math.sqrt(max(0.0, 3.0 - tr)) * bound_r + MOTION_PAD_M


@nb.njit(cache=True)
def _in_obstacle(Tw, kind, h, center, To, R, t, c, e):  # pragma: no cover - compiled
    """A shape's pose (world ``Tw``) in an obstacle's frame (``To``: world to obstacle):
    rotation ``R``, origin ``t``, and its bounding box there, centre ``c`` and half
    extents ``e`` (3,)."""
    for a in range(3):
        for b in range(3):
            R[a, b] = To[a, 0] * Tw[0, b] + To[a, 1] * Tw[1, b] + To[a, 2] * Tw[2, b]
        t[a] = To[a, 0] * Tw[0, 3] + To[a, 1] * Tw[1, 3] + To[a, 2] * Tw[2, 3] + To[a, 3]
    for a in range(3):
        c[a] = t[a]
        if kind == BOX or kind == MESH:
            x = 0.0
            for b in range(3):
                x += abs(R[a, b]) * h[b]
                c[a] += R[a, b] * center[b]
        elif kind == SPHERE:
            x = h[0]
        else:  # cylinder, capsule: along the axis, and a disc or a ball across it
            ax = R[a, 2]
            across = math.sqrt(max(0.0, 1.0 - ax * ax)) if kind == CYLINDER else 1.0
            x = h[2] * abs(ax) + h[0] * across
        e[a] = x


@nb.njit(cache=True)
def _winding_inside(Tw, ref, To, o, obstacles):  # pragma: no cover - compiled
    """Whether a shape's reference point (``ref``, its frame) is inside obstacle ``o``:
    within its box and of winding number above one half."""
    root, tri_offset, tri_end, tris, node_box = (
        obstacles[1],
        obstacles[2],
        obstacles[3],
        obstacles[4],
        obstacles[5],
    )
    q = np.empty(3)
    for a in range(3):
        p0 = Tw[0, 0] * ref[0] + Tw[0, 1] * ref[1] + Tw[0, 2] * ref[2] + Tw[0, 3]
        p1 = Tw[1, 0] * ref[0] + Tw[1, 1] * ref[1] + Tw[1, 2] * ref[2] + Tw[1, 3]
        p2 = Tw[2, 0] * ref[0] + Tw[2, 1] * ref[1] + Tw[2, 2] * ref[2] + Tw[2, 3]
        q[a] = To[a, 0] * p0 + To[a, 1] * p1 + To[a, 2] * p2 + To[a, 3]
    box = node_box[root[o]]
    for a in range(3):
        if q[a] < box[a] or q[a] > box[3 + a]:
            return False
    return abs(winding_number(q[0], q[1], q[2], tris, tri_offset[o], tri_end[o])) > 0.5


@nb.njit(cache=True, inline="always")
def _measure(
    j, o, kind, h, R, t, e, bodies, obstacles, cutoff, hints, dirs, scratch
):  # pragma: no cover
    """Shape j against obstacle o (posed by ``R``, ``t``; box half extents ``e``):
    ``(d, exact)`` as :func:`ff3d.geometry.distance.body_mesh_dist`; a convex obstacle at once
    (GJK against its vertices), another by its BVH; the pair's hint and GJK direction
    updated."""
    stack, pstack, P, W, d = scratch
    mesh = (obstacles[1], obstacles[2], obstacles[4], obstacles[5], obstacles[6], obstacles[7])
    if kind == MESH:
        return mesh_mesh_dist(R, t, bodies[6], bodies[5][j], mesh, o, cutoff, pstack, P, W)
    convex, verts, vert_offset = obstacles[9], obstacles[10], obstacles[11]
    if convex[o]:
        return body_convex_dist(
            kind, h, R, t, verts, vert_offset[o], vert_offset[o + 1], cutoff, W, dirs[j, o]
        )
    dist, exact, tri = body_mesh_dist(
        kind, h, R, t, e, mesh, o, cutoff, hints[j, o], dirs[j, o], stack, W, d
    )
    if exact and tri >= 0:
        hints[j, o] = tri
    return dist, exact


@nb.njit(cache=True, inline="always")
def _pair(
    j,
    o,
    c,
    kk,
    k,
    poses,
    h,
    bodies,
    obstacles,
    best,
    by_class,
    arg,
    bound,
    status,
    hints,
    dirs,
    events,
    n_ev,
    contact_tol,
    scratch,
    work,
    counts,
):  # pragma: no cover
    """One pair at one step (see the module docstring): its temporal bound (``bound``
    holds it, already less the motion), its box gap and its measurement when those do
    not rule it out; the class's best, minimum and pair, the pair's bound and inside
    state, and the events updated. Returns the event count."""
    kind, _, _, center, ref = bodies[0], bodies[1], bodies[2], bodies[3], bodies[4]
    Ts_obs, closed = obstacles[0], obstacles[8]
    O = Ts_obs.shape[0]
    R, t, cb, e = work
    lp = bound[j, o]
    # a closed mesh's inside state cannot change while the bound stays positive
    keep = closed[o] and status[j, o] != UNKNOWN and lp > 0.0
    _in_obstacle(poses[j], kind[j], h, center[j], Ts_obs[o], R, t, cb, e)
    counts[2] += 1
    gap = box_gap(cb, e, obstacles[5][obstacles[1][o]])
    lb = max(lp, gap)
    if gap > 0.0:
        status[j, o] = OUTSIDE  # the shape's box is clear of the obstacle's
    wind = gap <= 0.0 and not keep  # the inside state must be looked at
    inside = gap <= 0.0 and keep and status[j, o] == INSIDE
    if lb >= contact_tol and lb >= best[c]:  # neither nearer than the best nor touching
        bound[j, o] = lb
        if wind:
            inside = _winding_inside(poses[j], ref[j], Ts_obs[o], o, obstacles)
            counts[1] += 1
            status[j, o] = INSIDE if inside else OUTSIDE
        if not inside:
            return n_ev
        return _event(events, n_ev, k, j, o, EVENT_BURIED, best, c, 0.0)
    cutoff = best[c] if lb >= contact_tol else max(best[c], contact_tol)
    if obstacles[12][o] >= 0:  # a cloud: its nearest point less its margin
        d, exact, pt = cloud_body_dist_nb(
            kind[j], h, R, t, cb, e, obstacles[12:], o, cutoff, hints[j, o], bodies[6],
            bodies[5][j], scratch[0],
        )  # fmt: skip
        if exact:
            hints[j, o] = pt
    else:
        d, exact = _measure(
            j, o, kind[j], h, R, t, e, bodies, obstacles, cutoff, hints, dirs, scratch
        )
    counts[0] += 1
    bound[j, o] = d
    if exact and d < contact_tol:
        status[j, o] = UNKNOWN  # FCL decides; the next step looks again
        return _event(events, n_ev, k, j, o, EVENT_CONTACT, best, c, d)
    if wind:
        inside = _winding_inside(poses[j], ref[j], Ts_obs[o], o, obstacles)
        counts[1] += 1
        status[j, o] = INSIDE if inside else OUTSIDE
    if inside:
        return _event(events, n_ev, k, j, o, EVENT_BURIED, best, c, 0.0)
    if exact:
        if d < by_class[c, kk]:
            by_class[c, kk] = d
            arg[c, kk] = j * O + o
        if d < best[c]:
            best[c] = d
    return n_ev


@nb.njit(cache=True, inline="always")
def _event(events, n_ev, k, j, o, kind, best, c, d):  # pragma: no cover - compiled
    """Record an event ``(step, shape, obstacle, kind)``; the class's best becomes at
    most ``d`` (a contact's distance, or 0: a buried body collides)."""
    events[n_ev, 0], events[n_ev, 1], events[n_ev, 2], events[n_ev, 3] = k, j, o, kind
    if d < best[c]:
        best[c] = d
    return n_ev + 1


@nb.njit(cache=True, nogil=True)  # beside an app's drawing threads (as the step loop)
def clearance_steps_nb(
    kin, bodies, q, nozzle, spot, stop, painted, obstacles, k0, contact_tol, state, out
):  # pragma: no cover
    """Each class's exact smallest distance at steps ``k0 .. k0 + n - 1``.

    ``kin``: :meth:`ff3d.kinematics.robot.Robot.kernel_args`. ``bodies``: ``(kind (S,), h (S, 3),
    cls (S,), center (S, 3), ref (S, 3), mesh_index (S,), meshes, link (S-1,), T_ls (S-1,
    4, 4), bound_r (S,))``: the robot's shapes, then the stream (last; ``h[2]`` set per
    step); ``h`` holds a box's half extents, or a radius and a half length (z);
    ``meshes`` the robot meshes' BVHs in the obstacles' layout. ``q`` (n, n_joints),
    ``nozzle``, ``spot`` (n, 3), ``stop`` m, ``painted`` (n,) the painted obstacle (-1).
    ``obstacles``: ``(Ts_obs_world, root, tri_offset, tri_end, tris, node_box,
    node_first, node_count, closed, convex, verts, vert_offset)`` (``verts`` every
    obstacle's vertices, those of obstacle o at ``vert_offset[o]:vert_offset[o + 1]``),
    then the clouds' eight arrays (:func:`ff3d.geometry.cloud.concat_clouds`; a cloud's
    slot in the mesh arrays has no triangles under its inflated box).
    ``state`` (carried across chunks): ``(bound (S, O), status (S, O), hints (S, O),
    dirs (S, O, 3), last_arg (C,), prev_poses (S, 4, 4), prev (2,):
    whether a previous step exists, and the stream's half length then; counts (3,): the
    distance queries, inside tests and box gaps made)``.

    Into ``out = (by_class (C, n), arg (C, n), events (E, 4))``: each class's smallest
    distance (inf: none) and its pair ``shape * O + obstacle`` (-1), and the events.
    Returns the number of events.
    """
    kind, hs, cls = bodies[0], bodies[1], bodies[2]
    link, T_ls = bodies[7], bodies[8]
    bound, status, hints, dirs, last_arg, prev_poses, prev, counts = state
    closed = obstacles[8]
    by_class, arg, events = out
    O = obstacles[0].shape[0]
    S = kind.shape[0]
    C = by_class.shape[0]
    Ts_link = np.empty((kin[1].shape[0], 4, 4))
    poses = np.empty((S, 4, 4))
    best = np.empty(C)
    h = np.empty((S, 3))
    seen = np.zeros(S * O, dtype=np.bool_)
    work = (np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3))
    scratch = (
        np.empty(STACK_DEPTH, dtype=np.int64),
        np.empty((STACK_DEPTH * 4, 2), dtype=np.int64),
        np.empty((3, 3)),
        np.empty((8, 3)),
        np.empty(3),
    )
    n_ev = 0
    for kk in range(q.shape[0]):
        k = k0 + kk
        half = _pose_shapes(kin, q[kk], link, T_ls, nozzle[kk], spot[kk], stop, Ts_link, poses)
        present = 2.0 * half > STREAM_MIN_LENGTH_M
        _step_bounds(poses, half, present, bodies, bound, status, prev_poses, prev, h, hs)
        _class_start(kind, cls, present, painted[kk], O, best)
        for c in range(C):
            by_class[c, kk] = math.inf
            arg[c, kk] = -1
        seen[:] = False
        for i in range(C + S * O):  # last step's nearest pair of each class first, then all
            p = last_arg[i] if i < C else i - C
            if p < 0 or seen[p]:
                continue
            seen[p] = True
            j = p // O
            o = p - j * O
            if j == S - 1 and not present:
                continue
            c = cls[j]
            if c == STREAM_CLASS and o == painted[kk]:
                c = STREAM_SURFACE_CLASS
            if best[c] == -math.inf:
                continue
            lp = bound[j, o]
            if lp >= contact_tol and lp >= best[c] and status[j, o] == OUTSIDE and closed[o]:
                continue  # ruled out by its motion alone: nothing else to look at
            n_ev = _pair(
                j, o, c, kk, k, poses, h[j], bodies, obstacles, best, by_class, arg,
                bound, status, hints, dirs, events, n_ev, contact_tol, scratch, work, counts,
            )  # fmt: skip
        for c in range(C):
            last_arg[c] = arg[c, kk]
    return n_ev


@nb.njit(cache=True)
def _step_bounds(
    poses, half, present, bodies, bound, status, prev_poses, prev, h, hs
):  # pragma: no cover
    """This step's shape parameters (``h``: the stream's half length set) and every
    pair's temporal bound: last step's less the shape's motion since (-inf without a
    last step or a stream body then); the poses kept for the next step."""
    center, bound_r = bodies[3], bodies[9]
    S, O = bound.shape
    for j in range(S):
        for a in range(3):
            h[j, a] = hs[j, a]
    h[S - 1, 2] = max(half, 0.0)
    stream_before = prev[1] > 0.0
    for j in range(S):
        if prev[0] == 0.0 or (j == S - 1 and not (present and stream_before)):
            for o in range(O):
                bound[j, o] = -math.inf
                status[j, o] = UNKNOWN
        else:
            cap = (prev[1], half) if j == S - 1 else (-1.0, -1.0)
            m = _motion(prev_poses[j], poses[j], center[j], bound_r[j], cap[0], cap[1])
            for o in range(O):
                bound[j, o] -= m
        prev_poses[j, :, :] = poses[j]
    prev[0] = 1.0
    prev[1] = half if present else -1.0


@nb.njit(cache=True)
def _class_start(kind, cls, present, painted, O, best):  # pragma: no cover - compiled
    """Each class's best before the step's search: inf for a class with something to
    measure, -inf for one without (it holds no search open)."""
    for c in range(best.shape[0]):
        best[c] = -math.inf
    S = kind.shape[0]
    for j in range(S - 1):
        best[cls[j]] = math.inf
    if present:
        if painted >= 0:
            best[STREAM_SURFACE_CLASS] = math.inf
        if O > (1 if painted >= 0 else 0):
            best[STREAM_CLASS] = math.inf
