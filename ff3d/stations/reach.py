"""The reach study's inner loop, compiled: for one candidate base and every target point,
an IK solution within the joint limits, free of collision (robot, gun and stream, by
the exact check's distance kernels), with the nozzle at the standoff along the target's
normal or tilted within the angle tolerance; and its pose score.

Per target: a sphere test first (the spot farther from joint 1 than the arm, the gun and
the stream reach: no pose can reach it), then each stream direction in turn (the planned
one, then the cones of tilts within the tolerance), each direction's closed-form IK
solutions (:func:`ff3d.kinematics.ik.ik_all_nb`, all of them, each joint wrapped nearest
the middle of its range) best score first, until one is free of collision. The base
only changes ``T_world_base``: the flange pose is taken into the base frame and the IK is
the arm's at the identity.

What makes it fast without changing an answer: the planned stream's IK at every roll is
solved once (the patch's roll is chosen by it) and kept for the attempts; a solution's
pose score is computed only where its bound (the square root of its joint-limit margin)
could make it the next best; the stream, the same for every solution and roll of one
direction, is checked once, after the first solution whose robot is clear; the scratch
arrays are allocated once per base.

Collision is the exact check's verdict on a static configuration (the kernels of
:mod:`ff3d.verification.clearance` and :mod:`ff3d.geometry.distance`): every moving shape
of the robot and the gun must stay ``clearance`` from every obstacle, the stream (from
the nozzle to ``stop`` short of the spot) must not touch any, and no body may be inside
one (a winding number where the boxes overlap). Each distance query is a decision: it
stops as soon as nothing can be nearer than the margin.

The pose score (docs/coverage.md): ``sqrt(m · j)`` with ``m = min(1, |det J| / w_max)``
the manipulability (the geometric Jacobian's determinant at the flange, over the largest
of :data:`MANIPULABILITY_SAMPLES` random in-limit configurations) and ``j`` the joint-limit
margin (the smallest distance of a joint to its nearer limit over half its range): 1 in
the middle of everything, 0 at a singularity or a limit.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.cloud_distance import cloud_body_dist_nb
from ff3d.geometry.distance import (
    MESH,
    STACK_DEPTH,
    body_convex_dist,
    body_mesh_dist,
    box_gap,
    mesh_mesh_dist,
)
from ff3d.kinematics.ik import ik_nearest_nb
from ff3d.kinematics.ik_common import (
    IK_JOINT_LIMIT,
    IK_OK,
    IK_SINGULAR,
    IK_UNREACHABLE,
    limit_violation,
    pose_status,
    wrap_into_limits,
)
from ff3d.kinematics.numeric_ik import tip_pose_jacobian_nb
from ff3d.kinematics.opw import opw_solutions_nb
from ff3d.verification.bodies import STREAM_MIN_LENGTH_M
from ff3d.verification.clearance import _in_obstacle, _pose_shapes, _winding_inside

# this module's kernels are keyed on every kernel source (ff3d._compile)
key_on_sources(__file__, "ff3d.verification.bodies")

#: Why a target was not reached from a base (the furthest stage a pose got to).
REACHED, OUT_OF_REACH, JOINT_LIMIT, COLLISION, BASE_COLLISION = 0, 1, 2, 3, 4
REASONS = {
    REACHED: "reached",
    OUT_OF_REACH: "out of reach",
    JOINT_LIMIT: "joint limit",
    COLLISION: "collision",
    BASE_COLLISION: "the base collides",
}
#: Configurations sampled for the manipulability's scale.
MANIPULABILITY_SAMPLES = 4096
#: A distance below this is a contact (the exact check's tolerance), m.
CONTACT_M = 1e-6
#: The tool's frame turns by at most this times the stream's tilt (its x axis, made
#: normal to the tilted stream, turns a little with it): the bound by which a tilt that
#: cannot bring the wrist centre into reach is skipped.
TURN_SLACK = 1.2
#: Where :func:`opw_table` keeps the closed-form IK's constants: the OPW parameters (7),
#: the joints' signs and offsets (6 each), T_tip_opwflange and T_opw_world (4 x 4, by
#: rows), the lower and upper limits and their middle (6 each), the kind (0 OPW).
_PAR, _SGN, _OFS, _TIP, _OPW, _LO, _UP, _MID, _KIND = 0, 7, 13, 19, 35, 51, 57, 63, 69


def opw_table(ik_args: tuple[Any, ...]) -> np.ndarray:
    """The IK's constants (:meth:`ff3d.kinematics.ik.IKSolver.kernel_args`) in one array
    (70,), laid out as the offsets ``_PAR`` ... ``_KIND`` say: the reach kernel's IK reads
    them from it, one array handed down instead of a tuple of them (an arm that is not
    OPW: only its limits, their middle and the kind are used)."""
    kind, params, signs, offsets, T_tip, T_opw, lower, upper = ik_args[:8]
    return np.concatenate([
        np.asarray(params, dtype=np.float64), signs, offsets, np.ravel(T_tip), np.ravel(T_opw),
        lower, upper, 0.5 * (lower + upper), [float(kind)],
    ]).astype(np.float64)  # fmt: skip


@nb.njit(cache=True)
def det6_nb(A):  # pragma: no cover - compiled
    """The determinant of a (6, 6) matrix (LU with partial pivoting on a copy)."""
    M = A.copy()
    n = M.shape[0]
    det = 1.0
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if M[p, c] == 0.0:
            return 0.0
        if p != c:
            for k in range(n):
                M[c, k], M[p, k] = M[p, k], M[c, k]
            det = -det
        det *= M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
    return det


@nb.njit(cache=True)
def manipulability_nb(chain, q, work):  # pragma: no cover - compiled
    """``|det J(q)|`` of the flange's geometric Jacobian (base frame); ``work`` is
    ``(T (4, 4), J (6, 6), tmp (4, 4), Rj (4, 4), origins (6, 3), dirs (6, 3))``."""
    T, J, tmp, Rj, origins, dirs = work
    tip_pose_jacobian_nb(chain, q, T, J, tmp, Rj, origins, dirs)
    return abs(det6_nb(J))


@nb.njit(cache=True, inline="always")
def _limit_margin(q, lower, upper):  # pragma: no cover - compiled
    """The joint-limit margin of ``q``: the smallest distance of a joint to its nearer
    limit over half its range (1 in the middle, 0 at a limit, < 0 beyond)."""
    margin = 1.0
    for j in range(6):
        half = 0.5 * (upper[j] - lower[j])
        margin = min(margin, min(q[j] - lower[j], upper[j] - q[j]) / half)
    return margin


@nb.njit(cache=True)
def pose_score_nb(chain, q, lower, upper, w_max, work):  # pragma: no cover - compiled
    """The pose score ``sqrt(min(1, |det J| / w_max) · margin)`` (module docstring)."""
    margin = _limit_margin(q, lower, upper)
    if margin <= 0.0:
        return 0.0
    m = min(1.0, manipulability_nb(chain, q, work) / w_max)
    return math.sqrt(m * margin)


@nb.njit(cache=True)
def collides_nb(
    kin, bodies, hs, check, q, nozzle, spot, stop, obstacles, margin, state
):  # pragma: no cover
    """Whether the configuration ``q`` (the stream from ``nozzle`` towards ``spot``,
    stopping ``stop`` short) collides: a shape ``check`` marks (the robot's, then the
    stream last) within ``margin`` (the stream: touching) of an obstacle, or inside one.

    ``kin``, ``bodies``, ``obstacles`` as :func:`ff3d.verification.clearance.clearance_steps_nb`
    takes them; ``hs`` (S, 3) the shapes' parameters; ``state`` is workspace:
    ``(Ts_link, poses, h, hints (S, O), dirs (S, O, 3), work, scratch)``.

    The arrays are taken out of the tuples once, before the pairs: a kernel handed the
    tuples per pair (as the exact check's measure is) counts a reference to every array
    in them per pair, which cost more than the measure."""
    kind, center, ref, v_of, mesh_b = bodies[0], bodies[3], bodies[4], bodies[5], bodies[6]
    link, T_ls = bodies[7], bodies[8]
    Ts_obs, root, node_box = obstacles[0], obstacles[1], obstacles[5]
    mesh = (obstacles[1], obstacles[2], obstacles[4], obstacles[5], obstacles[6], obstacles[7])
    convex, verts, vert_offset, clouds = obstacles[9], obstacles[10], obstacles[11], obstacles[12:]  # fmt: skip
    Ts_link, poses, h, hints, dirs, work, scratch = state
    R, t, cb, e = work
    stack, pstack, P, W, dw = scratch
    S, O = kind.shape[0], Ts_obs.shape[0]
    half = _pose_shapes(kin, q, link, T_ls, nozzle, spot, stop, Ts_link, poses)
    for j in range(S):
        for a in range(3):
            h[j, a] = hs[j, a]
    h[S - 1, 2] = max(half, 0.0)
    for j in range(S):
        if not check[j] or (j == S - 1 and 2.0 * half <= STREAM_MIN_LENGTH_M):
            continue
        m = (margin if j < S - 1 else 0.0) + CONTACT_M
        Tw, kj, hj, cj = poses[j], kind[j], h[j], center[j]
        for o in range(O):
            _in_obstacle(Tw, kj, hj, cj, Ts_obs[o], R, t, cb, e)
            gap = box_gap(cb, e, node_box[root[o]])
            if gap >= m:
                continue
            # the exact check's measure (clearance._measure), its arrays taken out once
            if clouds[0][o] >= 0:  # a cloud: its nearest point less its margin
                d, exact, _ = cloud_body_dist_nb(kj, hj, R, t, cb, e, clouds, o, m, hints[j, o], mesh_b, v_of[j], stack)  # fmt: skip
            elif kj == MESH:
                d, exact = mesh_mesh_dist(R, t, mesh_b, v_of[j], mesh, o, m, pstack, P, W)
            elif convex[o]:
                d, exact = body_convex_dist(kj, hj, R, t, verts, vert_offset[o], vert_offset[o + 1], m, W, dirs[j, o])  # fmt: skip
            else:
                d, exact, tri = body_mesh_dist(kj, hj, R, t, e, mesh, o, m, hints[j, o], dirs[j, o], stack, W, dw)  # fmt: skip
                if exact and tri >= 0:
                    hints[j, o] = tri
            if exact and d < m:
                return True
            if gap <= 0.0 and _winding_inside(Tw, ref[j], Ts_obs[o], o, obstacles):
                return True
    return False


@nb.njit(cache=True)
def new_state(S, O, n_links):  # pragma: no cover - compiled
    """Workspace for :func:`collides_nb` (S shapes, O obstacles)."""
    work = (np.empty((3, 3)), np.empty(3), np.empty(3), np.empty(3))
    scratch = (
        np.empty(STACK_DEPTH, dtype=np.int64),
        np.empty((STACK_DEPTH * 4, 2), dtype=np.int64),
        np.empty((3, 3)),
        np.empty((8, 3)),
        np.empty(3),
    )
    return (
        np.empty((n_links, 4, 4)), np.empty((S, 4, 4)), np.empty((S, 3)),
        np.full((S, O), -1, dtype=np.int64), np.zeros((S, O, 3)), work, scratch,
    )  # fmt: skip


@nb.njit(cache=True, inline="always")
def _frame(d, x_ref, R):  # pragma: no cover - compiled
    """``R`` (3, 3): z along the unit ``d``, x along ``x_ref`` made normal to it (or
    another axis where they are nearly parallel)."""
    xx, xy, xz = 0.0, 0.0, 0.0
    for k in range(3):
        if k == 0:
            ax, ay, az = x_ref[0], x_ref[1], x_ref[2]
        elif k == 1:
            ax, ay, az = 0.0, 1.0, 0.0
        else:
            ax, ay, az = 1.0, 0.0, 0.0
        dot = ax * d[0] + ay * d[1] + az * d[2]
        px, py, pz = ax - dot * d[0], ay - dot * d[1], az - dot * d[2]
        n = math.sqrt(px * px + py * py + pz * pz)
        if n > 0.1:
            xx, xy, xz = px / n, py / n, pz / n
            break
    R[0, 0], R[1, 0], R[2, 0] = xx, xy, xz
    R[0, 2], R[1, 2], R[2, 2] = d[0], d[1], d[2]
    R[0, 1] = d[1] * xz - d[2] * xy
    R[1, 1] = d[2] * xx - d[0] * xz
    R[2, 1] = d[0] * xy - d[1] * xx


@nb.njit(cache=True)
def _flange_in_base(T_base_world, R, nozzle, T_nozzle_flange, A, out):  # pragma: no cover
    """``out`` = T_base_world · [R, nozzle] · T_nozzle_flange (4, 4); ``A`` (4, 4) scratch."""
    for r in range(3):
        for c in range(4):
            A[r, c] = R[r, 0] * T_nozzle_flange[0, c] + R[r, 1] * T_nozzle_flange[1, c] + R[r, 2] * T_nozzle_flange[2, c]  # fmt: skip
        A[r, 3] += nozzle[r]
    A[3, 0], A[3, 1], A[3, 2], A[3, 3] = 0.0, 0.0, 0.0, 1.0
    for r in range(4):
        for c in range(4):
            out[r, c] = (
                T_base_world[r, 0] * A[0, c] + T_base_world[r, 1] * A[1, c]
                + T_base_world[r, 2] * A[2, c] + T_base_world[r, 3] * A[3, c]
            )  # fmt: skip


@nb.njit(cache=True, inline="always")
def _flange_pose(pose, point, d, across, roll, n_rolls, frame):  # pragma: no cover - compiled
    """One pose: the stream along ``d`` (unit, world) onto ``point``, the tool x axis
    ``across`` turned about the stream by roll ``roll`` of ``n_rolls``. ``pose`` is
    ``(L, T_nozzle_flange, T_base_world)``; ``frame`` the scratch ``(R (3, 3), noz (3,),
    x_ref (3,), A (4, 4), T (4, 4))``: the nozzle (world) into ``noz``, the flange pose
    (base frame) into ``T``."""
    L, T_nozzle_flange, T_base_world = pose
    R, noz, x_ref, A, T = frame
    c, sn = math.cos(2.0 * math.pi * roll / n_rolls), math.sin(2.0 * math.pi * roll / n_rolls)
    for r in range(3):  # across turned about the stream by the roll
        y = d[(r + 1) % 3] * across[(r + 2) % 3] - d[(r + 2) % 3] * across[(r + 1) % 3]
        x_ref[r] = c * across[r] + sn * y
    _frame(d, x_ref, R)
    for r in range(3):
        noz[r] = point[r] - L * d[r]
    _flange_in_base(T_base_world, R, noz, T_nozzle_flange, A, T)


@nb.njit(cache=True, inline="always")
def _feasible(ik, T, sols, valid, solve):  # pragma: no cover - compiled
    """The IK of the flange pose ``T`` (base frame) into ``sols`` (8, 6) / ``valid`` (8,):
    ``(n, miss)``: ``n`` > 0 valid solutions and the flange could also be the reach
    margin farther out from joint 1, 0 it could not, < 0 minus the IK status where no
    solution is valid; ``miss`` how far the wrist centre is out of reach (m). ``ik`` is
    ``(num, tab, reach_margin, sphere, T_base_world)`` (:func:`_solutions`); ``solve``
    the scratch ``(info (3,), Tm (4, 4), sols2 (8, 6), valid2 (8,), counts (3,), scr)``
    (``scr``: :func:`_opw_all`'s)."""
    num, tab, reach_margin, sphere, T_base_world = ik
    info, Tm, sols2, valid2, counts, scr = solve
    counts[0] += 1
    n = _solutions(num, tab, T, sols, valid, info, scr)
    miss = info[0]
    if n < 0:
        return n, miss
    if reach_margin > 0.0 and not _slack(num, tab, T, T_base_world, sphere, reach_margin, info, Tm, sols2, valid2, scr):  # fmt: skip
        return 0, miss
    return n, miss


@nb.njit(cache=True, inline="always")
def _ranked(sols, valid, lower, upper, order, score, ub):  # pragma: no cover - compiled
    """The valid solutions of ``sols`` listed by index into ``order``, each one's bound
    on its pose score (the square root of its joint-limit margin) into ``ub`` and its
    score not yet computed (-1) into ``score``: how many."""
    left = 0
    for s in range(8):
        if valid[s]:
            m = _limit_margin(sols[s], lower, upper)
            order[left], ub[left], score[left] = s, math.sqrt(m) if m > 0.0 else 0.0, -1.0
            left += 1
    return left


@nb.njit(cache=True, inline="always")
def _next_best(rank, sols, order, score, ub, left):  # pragma: no cover - compiled
    """Of the first ``left`` solutions ``order`` lists (by index), the position of the best
    scored (ties: the first), computing scores (``score``; < 0 not yet) best bound
    (``ub``) first until no bound left can beat (or tie) the best score known; ``rank``
    is ``(chain, w_max, lower, upper, jac)``."""
    chain, w_max, lower, upper, jac = rank
    while True:
        best, bi = -1.0, -1
        for b in range(left):
            if score[b] >= 0.0 and score[b] > best:
                best, bi = score[b], b
        ui, top = -1, -1.0
        for b in range(left):
            if score[b] < 0.0 and ub[b] > top:
                ui, top = b, ub[b]
        if ui < 0 or (bi >= 0 and top < best):
            return max(bi, 0)
        score[ui] = pose_score_nb(chain, sols[order[ui]], lower, upper, w_max, jac)


@nb.njit(cache=True, inline="always")
def _wrist(tab, T, T_base_world, point):  # pragma: no cover - compiled
    """The distance (m) of the wrist centre of the flange pose ``T`` (base frame) from
    the spot ``point`` (world); inf for an arm that is not OPW (``tab``: :func:`opw_table`)."""
    if tab[_KIND] != 0.0:
        return math.inf
    c4, t = tab[_PAR + 6], _TIP
    r2 = 0.0
    for r in range(3):  # the OPW flange's origin less c4 along its z, less the spot
        o = T[r, 0] * tab[t + 3] + T[r, 1] * tab[t + 7] + T[r, 2] * tab[t + 11] + T[r, 3]
        z = T[r, 0] * tab[t + 2] + T[r, 1] * tab[t + 6] + T[r, 2] * tab[t + 10]
        p = T_base_world[r, 0] * point[0] + T_base_world[r, 1] * point[1] + T_base_world[r, 2] * point[2] + T_base_world[r, 3]  # fmt: skip
        v = (o - c4 * z) - p
        r2 += v * v
    return math.sqrt(r2)


@nb.njit(cache=True, inline="always")
def _widest(dirs):  # pragma: no cover - compiled
    """The largest turn (rad) from the planned stream ``dirs[0]`` to a tilted one of
    ``dirs`` (D, 3) (NaN rows: none)."""
    widest = 0.0
    for dd in range(1, dirs.shape[0]):
        if math.isnan(dirs[dd, 0]):
            break
        cos_a = dirs[0, 0] * dirs[dd, 0] + dirs[0, 1] * dirs[dd, 1] + dirs[0, 2] * dirs[dd, 2]
        widest = max(widest, math.acos(min(1.0, max(-1.0, cos_a))))
    return widest


@nb.njit(cache=True)
def new_workspace(S, O, n_links, moving):  # pragma: no cover - compiled
    """The scratch arrays the kernels below :func:`reach_candidate_nb` work in (S
    shapes, the stream last, of which ``moving`` (S,) are checked; O obstacles):
    ``(state, masks, jac, frame, solve, pick)``: the exact check's
    (:func:`new_state`), the robot's and the stream's shapes to check, the Jacobian's
    (:func:`manipulability_nb`), a pose's (:func:`_flange_pose`), the IK's
    (:func:`_feasible`), the solutions' ``(sols (8, 6), valid (8,), score (8,), order
    (8,), ub (8,), q (6,))``."""
    jac = (np.empty((4, 4)), np.empty((6, 6)), np.empty((4, 4)), np.zeros((4, 4)), np.empty((6, 3)), np.empty((6, 3)))  # fmt: skip
    robot_mask, stream_mask = moving.copy(), np.zeros(S, dtype=np.bool_)
    robot_mask[S - 1], stream_mask[S - 1] = False, moving[S - 1]
    frame = (np.empty((3, 3)), np.empty(3), np.empty(3), np.empty((4, 4)), np.empty((4, 4)))
    scr = (np.empty((3, 3)), np.empty(3), np.empty(6), np.empty((8, 6)), np.empty(8, dtype=np.bool_), np.empty((4, 4)))  # fmt: skip
    solve = (np.zeros(3), np.empty((4, 4)), np.empty((8, 6)), np.empty(8, dtype=np.bool_), np.zeros(3, dtype=np.int64), scr)  # fmt: skip
    pick = (np.empty((8, 6)), np.empty(8, dtype=np.bool_), np.empty(8), np.empty(8, dtype=np.int64), np.empty(8), np.empty(6))  # fmt: skip
    return new_state(S, O, n_links), (robot_mask, stream_mask), jac, frame, solve, pick


def new_ik_cache(N: int, n_rolls: int) -> tuple[np.ndarray, ...]:
    """Where :func:`reach_candidate_nb` keeps the planned stream's IK at every roll of
    each of N targets (``(n, miss)`` of :func:`_feasible`, the solutions and which are
    valid), allocated once for a run of candidates."""
    return (
        np.empty((N, n_rolls), dtype=np.int64), np.empty((N, n_rolls)),
        np.empty((N, n_rolls, 8, 6)), np.empty((N, n_rolls, 8), dtype=np.bool_),
    )  # fmt: skip


@nb.njit(cache=True)
def reach_candidate_nb(
    model,
    T_base_world,
    points,
    dirs,
    across,
    part,
    n_parts,
    n_rolls,
    out_code,
    out_score,
    out_q,
    out_dir,
    out_roll,
    counts,
    ik_cache,
):  # pragma: no cover
    """Every target from one base (N targets on ``n_parts`` patches, D directions each).

    ``model``: ``(num, chain, kin, bodies, hs, moving, obstacles, L, stop,
    T_nozzle_flange, margin, reach_margin, sphere, w_max, tab)``: the numeric IK's
    arguments (:meth:`IKSolver.kernel_args`: an arm that is not OPW gets its one solution
    nearest the middle of the ranges; None for an OPW arm, whose closed form reads
    ``tab``, :func:`opw_table`), the arm's ``(Ts_parent_joint, axes,
    joint_of_link)``, the FK at this base, the exact check's bodies, their parameters
    and obstacles, the shapes to check (``moving``: the robot's moving ones and the
    stream), the stream's length and where its body stops short of the spot, the gun
    (inverted), the robot's clearance (m), the reach margin (a pose counts only if the
    flange could also be that much farther out from joint 1, m), joint 1's point (world)
    and the farthest a spot can be from it (``sphere`` (4,)), the manipulability's scale,
    the IK's constants.

    ``points`` (N, 3), ``dirs`` (N, D, 3): the stream directions to try (the planned one
    first; NaN: none), ``across`` (N, 3) the tool x axis the raster wants, ``part`` (N,)
    each target's patch.

    First each patch's roll of the tool about the stream (of ``n_rolls``, a whole turn
    shared out: 4 for a round spray, 2 for a fan whose x must lie across the passes): the
    one whose planned streams have an IK solution at most of the patch's targets
    (``out_roll`` (n_parts,)); those IK solutions are kept. Then each target with the
    planned stream at its patch's roll, the exact check included; where that fails, the
    planned stream at the other rolls, then the tilted streams (as planned and rolled
    over) until one reaches, skipping those that cannot: a wrist centre out of reach by
    more than the widest tilt can move it.

    Out, per target: ``out_code`` (:data:`REASONS`), ``out_score`` (0 unreached),
    ``out_q`` (6,) the solution, ``out_dir`` ``n_rolls · direction + roll`` (-1: none;
    ``out_dir == out_roll[part]``: reached as its patch is painted).
    ``counts`` (3,) += (IK calls, collision checks, targets past the sphere test).
    ``ik_cache`` (:func:`new_ik_cache` of N targets and ``n_rolls``) is scratch.

    The model and the scratch are unpacked once here and handed down in the small
    groups each kernel below needs: every array a compiled call or binding receives is
    reference-counted (an atomic add and subtract), and handing the whole model down
    per target and attempt cost more than the IK and the exact check together."""
    N = points.shape[0]
    num, chain, kin, bodies, hs, _, obstacles, L, stop, T_nozzle_flange, margin, reach_margin, sphere, w_max, tab = model  # fmt: skip
    lower, upper = tab[_LO : _LO + 6], tab[_UP : _UP + 6]
    state, masks, jac, frame, solve, pick = new_workspace(bodies[0].shape[0], obstacles[0].shape[0], kin[1].shape[0], model[5])  # fmt: skip
    pose = (L, T_nozzle_flange, T_base_world)
    ik = (num, tab, reach_margin, sphere, T_base_world)
    check = (kin, bodies, hs, obstacles, stop, margin, state, masks[0], masks[1])
    rank = (chain, w_max, lower, upper, jac)
    inside = np.zeros(N, dtype=np.bool_)
    votes = np.zeros((n_parts, n_rolls), dtype=np.int64)
    ik_n, ik_miss, ik_sols, ik_valid = ik_cache
    T = frame[4]
    for i in range(N):
        dx, dy, dz = points[i, 0] - sphere[0], points[i, 1] - sphere[1], points[i, 2] - sphere[2]
        inside[i] = dx * dx + dy * dy + dz * dz <= sphere[3] * sphere[3]
        if inside[i]:
            for r in range(n_rolls):
                _flange_pose(pose, points[i], dirs[i, 0], across[i], r, n_rolls, frame)
                n, miss = _feasible(ik, T, ik_sols[i, r], ik_valid[i, r], solve)
                ik_n[i, r], ik_miss[i, r] = n, miss
                votes[part[i], r] += n > 0
    for k in range(n_parts):
        out_roll[k] = int(np.argmax(votes[k]))
    for i in range(N):
        out_code[i], out_score[i], out_dir[i] = OUT_OF_REACH, 0.0, -1
        out_q[i, :] = 0.0
        if inside[i]:
            counts[2] += 1
            code, sc, d = _reach_target(pose, ik, check, rank, frame, solve, pick, points[i], dirs[i], across[i], out_roll[part[i]], n_rolls, ik_n[i], ik_miss[i], ik_sols[i], ik_valid[i])  # fmt: skip
            out_code[i], out_score[i], out_dir[i] = code, sc, d
            if code == REACHED:
                out_q[i] = pick[5]
    for j in range(3):
        counts[j] += solve[4][j]


@nb.njit(cache=True)
def _reach_target(
    pose, ik, check, rank, frame, solve, pick, point, dirs, across, roll0, n_rolls, ik_n,
    ik_miss, ik_sols, ik_valid,
):  # pragma: no cover  # fmt: skip
    """One target (in reach of the sphere test) as :func:`reach_candidate_nb` tries it:
    the planned stream at the rolls from its patch's ``roll0`` on (their IK given:
    ``ik_n``, ``ik_miss`` (n_rolls,), ``ik_sols`` (n_rolls, 8, 6), ``ik_valid``), then
    the tilts at ``roll0``: ``(code, score, direction)`` (:data:`REASONS`; the pose score;
    ``n_rolls · direction + roll``, -1), the solution reached into ``pick``'s ``q``.

    Per attempt, the valid solutions best score first (ties: the lower index first) until
    one is free of collision; a score is computed only where its bound could make it the
    next best (:func:`_next_best`). The stream is the same for every solution (and every
    roll of the planned stream): it is checked once, after the first solution whose robot
    is clear. The attempts are one loop, the check written out in it: a kernel called
    per attempt would take the check's arrays again each time."""
    kin, bodies, hs, obstacles, stop, margin, state, robot_mask, stream_mask = check
    tab, T_base_world, lower, upper = ik[1], ik[4], rank[2], rank[3]
    sols, valid, score, order, ub, q = pick
    noz, T, counts = frame[1], frame[4], solve[4]
    D = dirs.shape[0]
    worst, miss0, wrist0, sflag = OUT_OF_REACH, 0.0, 0.0, -1  # sflag: the stream's verdict
    for a in range(n_rolls + D - 1):
        if a < n_rolls:  # the planned stream at roll r: its IK solved in the roll vote
            r, dd = (roll0 + a) % n_rolls, 0
            if a == 0:  # the nozzle, the same at every roll, and the wrist's distance
                _flange_pose(pose, point, dirs[0], across, r, n_rolls, frame)
                wrist0 = _wrist(tab, T, T_base_world, point)
            n, miss = ik_n[r], ik_miss[r]
            sols[:, :] = ik_sols[r]
            valid[:] = ik_valid[r]
        else:  # a tilt, as the patch is painted
            r, dd = roll0, a - n_rolls + 1
            if math.isnan(dirs[dd, 0]):
                break
            # the frame turns by the widest tilt and the little the tool x axis turns with it
            if dd == 1 and miss0 > wrist0 * 2.0 * math.sin(min(math.pi, TURN_SLACK * _widest(dirs)) / 2.0) + 1e-3:  # fmt: skip
                break  # no tilt within the cone brings the wrist centre into reach
            _flange_pose(pose, point, dirs[dd], across, r, n_rolls, frame)
            n, miss = _feasible(ik, T, sols, valid, solve)
            sflag = -1
        if n <= 0:
            code = JOINT_LIMIT if n == -IK_JOINT_LIMIT else OUT_OF_REACH
            if a == 0 and n < 0 and code == OUT_OF_REACH:
                miss0 = miss
            worst = max(worst, code)
            continue
        left = _ranked(sols, valid, lower, upper, order, score, ub)
        while left > 0:
            b = _next_best(rank, sols, order, score, ub, left)
            s, sc = order[b], score[b]
            for k in range(b, left - 1):  # out of the list, the rest kept in index order
                order[k], score[k], ub[k] = order[k + 1], score[k + 1], ub[k + 1]
            left -= 1
            counts[1] += 1
            if collides_nb(kin, bodies, hs, robot_mask, sols[s], noz, point, stop, obstacles, margin, state):  # fmt: skip
                continue
            if sflag < 0:  # the robot is clear: the stream's verdict is the pose's
                counts[1] += 1
                hit = collides_nb(kin, bodies, hs, stream_mask, sols[s], noz, point, stop, obstacles, margin, state)  # fmt: skip
                sflag = 1 if hit else 0
            if sflag == 1:
                break
            for j in range(6):
                q[j] = sols[s, j]
            return REACHED, sc, dd * n_rolls + r
        worst = max(worst, COLLISION)
    return worst, 0.0, -1


@nb.njit(cache=True)
def _slack(num, tab, T, T_base_world, sphere, reach_margin, info, Tm, sols, valid, scr):  # pragma: no cover  # fmt: skip
    """Whether the flange pose ``T`` (base frame) moved ``reach_margin`` farther out from
    joint 1 (``sphere[:3]``, world) still has an IK solution within the limits (``Tm``
    (4, 4), ``sols`` (8, 6), ``valid`` (8,) scratch)."""
    c0 = T_base_world[0, 0] * sphere[0] + T_base_world[0, 1] * sphere[1] + T_base_world[0, 2] * sphere[2] + T_base_world[0, 3]  # fmt: skip
    c1 = T_base_world[1, 0] * sphere[0] + T_base_world[1, 1] * sphere[1] + T_base_world[1, 2] * sphere[2] + T_base_world[1, 3]  # fmt: skip
    c2 = T_base_world[2, 0] * sphere[0] + T_base_world[2, 1] * sphere[1] + T_base_world[2, 2] * sphere[2] + T_base_world[2, 3]  # fmt: skip
    dx, dy, dz = T[0, 3] - c0, T[1, 3] - c1, T[2, 3] - c2
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n <= 0.0:
        return True
    Tm[:, :] = T
    Tm[0, 3] += reach_margin * dx / n
    Tm[1, 3] += reach_margin * dy / n
    Tm[2, 3] += reach_margin * dz / n
    return _solutions(num, tab, Tm, sols, valid, info, scr) > 0


@nb.njit(cache=True)
def _solutions(num, tab, T, sols, valid, info, scr):  # pragma: no cover - compiled
    """The IK solutions of the flange pose ``T`` (base frame) into ``sols``/``valid``: how
    many are valid, or minus the IK status where none is. The closed form (``num`` None,
    :func:`_opw_all`) gives every one (each joint wrapped nearest the middle of its
    range); the numeric IK (``num`` its arguments) one, nearest the middle."""
    if num is None:  # (numba compiles only the branch of the type it is given)
        status = _opw_all(tab, T, sols, valid, info, scr)
    else:
        status = ik_nearest_nb(num, T, tab[_MID : _MID + 6], False, sols[0], info)
        valid[:] = False
        valid[0] = status == IK_OK
    if status != IK_OK and status != IK_SINGULAR:
        return -status
    n = 0
    for s in range(8):
        if valid[s]:
            n += 1
    return n if n > 0 else -IK_JOINT_LIMIT


@nb.njit(cache=True)
def _opw_all(tab, T, out, valid, info, scr):  # pragma: no cover - compiled
    """Every closed-form IK solution of the flange pose ``T`` (base frame) within the
    limits, each joint wrapped nearest the middle of its range: the IK status, ``out``
    (8, 6), ``valid`` (8,), ``info`` as :func:`ff3d.kinematics.ik.ik_all_nb` gives them,
    the same arithmetic (a test compares them), from the constants in one array ``tab``
    (:func:`opw_table`) and in the scratch ``scr`` ``(R (3, 3), p (3,), raw_prev (6,),
    raw (8, 6), ok (8,), Tb (4, 4))``: a kernel called twice per pose by the study, which
    the IK's tuple of arguments and its own allocations made cost twice the solving."""
    status = pose_status(T)
    if status != IK_OK:
        return status
    R, p, raw_prev, raw, ok, Tb = scr
    for r in range(4):  # T_opw_world @ T, then @ T_tip_opwflange (as ik._opw_pose)
        for c in range(4):
            o = _OPW + 4 * r
            Tb[r, c] = tab[o] * T[0, c] + tab[o + 1] * T[1, c] + tab[o + 2] * T[2, c] + tab[o + 3] * T[3, c]  # fmt: skip
    for r in range(3):
        for c in range(3):
            R[r, c] = Tb[r, 0] * tab[_TIP + c] + Tb[r, 1] * tab[_TIP + 4 + c] + Tb[r, 2] * tab[_TIP + 8 + c]  # fmt: skip
        p[r] = Tb[r, 0] * tab[_TIP + 3] + Tb[r, 1] * tab[_TIP + 7] + Tb[r, 2] * tab[_TIP + 11] + Tb[r, 3]  # fmt: skip
    for j in range(6):
        raw_prev[j] = tab[_MID + j] * tab[_SGN + j] - tab[_OFS + j]
    singular = opw_solutions_nb(tab[_PAR : _PAR + 7], R, p, raw_prev, False, raw, ok, info)
    any_geom, best_violation = False, math.inf
    info[1], info[2] = -1.0, 0.0
    for i in range(8):
        valid[i] = False
        if not ok[i]:
            continue
        any_geom, good = True, True
        for j in range(6):
            theta = (raw[i, j] + tab[_OFS + j]) * tab[_SGN + j]
            t = wrap_into_limits(theta, tab[_LO + j], tab[_UP + j], tab[_MID + j])
            if math.isnan(t):
                good = False
                v, tw = limit_violation(theta, tab[_LO + j], tab[_UP + j])
                if v < best_violation:
                    best_violation, info[1], info[2] = v, j, tw
                break
            out[i, j] = t
        valid[i] = good
    if not any_geom:
        return IK_UNREACHABLE
    n_valid = 0
    for i in range(8):
        n_valid += valid[i]
    if n_valid == 0:
        return IK_JOINT_LIMIT
    return IK_SINGULAR if singular else IK_OK


@nb.njit(cache=True)
def max_manipulability_nb(chain, Q):  # pragma: no cover - compiled
    """The largest ``|det J|`` over configurations ``Q`` (n, 6)."""
    work = (np.empty((4, 4)), np.empty((6, 6)), np.empty((4, 4)), np.zeros((4, 4)), np.empty((6, 3)), np.empty((6, 3)))  # fmt: skip
    best = 0.0
    for k in range(Q.shape[0]):
        best = max(best, manipulability_nb(chain, Q[k], work))
    return best


__all__ = [
    "BASE_COLLISION",
    "COLLISION",
    "JOINT_LIMIT",
    "MANIPULABILITY_SAMPLES",
    "OUT_OF_REACH",
    "REACHED",
    "REASONS",
    "collides_nb",
    "det6_nb",
    "max_manipulability_nb",
    "new_ik_cache",
    "new_state",
    "opw_table",
    "pose_score_nb",
    "reach_candidate_nb",
]
