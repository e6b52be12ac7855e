"""The 3D-F² step loop: from a scene to a :class:`Trajectory`.

Per step k (state: spot S_k, stream orientation R_k, joints q_k):

1. FK of q_k; the foci of every protected link (the stream's from S_k and R_k).
2. Each link's smallest-Cx obstacle point, Cx and force (eqs 6-8).
3. The moment about the spot (eqs 9-14) that turns the stream for the next step.
4. S_{k+1} from the path at constant speed (eqs 15-17); R_{k+1} by eq. 18 on SO(3);
   q_{k+1} by analytic IK nearest to q_k (eqs 19-23).

What step k records is the state and the fields *at* that state, so the robot, the
ellipsoids and the arrows drawn for one instant belong together. The loop is compiled
(numba); :func:`plan_reference` is the same algorithm in plain Python/numpy, kept to
test that the fast path gives the same numbers. IK failure stops the plan at that step
and says why; nothing is invented.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np

from ff3d import transforms as tf
from ff3d.data import robot_urdf
from ff3d.errors import IKError, PlanError, SceneError
from ff3d.field import force_magnitude, force_magnitude_nb
from ff3d.geometry import STACK_SIZE, min_focal_sum_nb, triangles_min_focal_sum
from ff3d.ik import IK_OK, IKSolver, ik_nearest_nb
from ff3d.path import build_path
from ff3d.robot import fk_chain_nb, load_robot
from ff3d.scene import Scene, SceneGeometry
from ff3d.stream import (
    BRANCH_REPULSIVE,
    BRANCH_SPRING,
    BRANCH_SUM,
    MOMENT_MODE,
    TRANSFER,
    cross_nb,
    repulsive_moment,
    select_moment,
    spring_moment,
    transferred_force,
    transferred_force_nb,
    update_orientation,
)
from ff3d.trajectory import IKFailure, PreparedPlan, Trajectory
from ff3d.transforms import so3_exp_nb, so3_log_nb

STREAM_LINK = -1


@nb.njit(cache=True)
def _apply(T, p, out):  # pragma: no cover - compiled
    for r in range(3):
        out[r] = T[r, 0] * p[0] + T[r, 1] * p[1] + T[r, 2] * p[2] + T[r, 3]


@nb.njit(cache=True)
def run_steps_nb(
    T_world_base,
    Ts_parent_joint,
    axes,
    joint_of_link,
    opw,
    signs,
    offsets,
    R_corr,
    T_base_world,
    lower,
    upper,
    weights,
    T_nozzle_flange,
    stream_len,
    spot_margin,
    f_link,
    f_p1,
    f_p2,
    f_kf,
    f_kp,
    f_er,
    f_speed_mode,
    f_er_floor,
    f_vmax,
    f_transfer,
    Ts_obs_world,
    Ts_world_obs,
    active,
    root,
    tri_offset,
    tris,
    node_box,
    node_first,
    node_count,
    spots,
    R_plan,
    dt,
    km,
    ksp,
    mode,
    fields_on,
    q_home,
    out_q,
    out_R,
    out_nozzle,
    out_foci,
    out_cx,
    out_er,
    out_force,
    out_point,
    out_obs,
    out_moment,
    out_branch,
    info,
):  # pragma: no cover - compiled
    """The step loop. Returns ``(steps done, IK status)``; on failure ``info`` holds the
    IK's detail (see :func:`ff3d.ik.ik_all_nb`)."""
    n_steps = spots.shape[0]
    n_links = Ts_parent_joint.shape[0]
    n_f = f_link.shape[0]
    Ts = np.empty((n_links, 4, 4))
    T_nozzle = np.zeros((4, 4))
    T_flange = np.zeros((4, 4))
    R = R_plan[0].copy()
    q = q_home.copy()
    q_new = np.empty(6)
    M = np.zeros(3)
    P1 = np.empty(3)
    P2 = np.empty(3)
    pt = np.empty(3)
    Fv = np.empty(3)
    Ft = np.empty(3)
    rxF = np.empty(3)
    w = np.empty(3)
    prev_p1 = np.zeros((n_f, 3))
    hint_obs = np.full(n_f, -1, dtype=np.int64)
    hint_tri = np.full(n_f, -1, dtype=np.int64)
    scratch = np.empty(STACK_SIZE + Ts_obs_world.shape[0], dtype=np.int64)
    for k in range(n_steps):
        if k > 0:
            # eq. 18 on SO(3), after the plan's own rotation over the step
            dR = R_plan[k] @ R_plan[k - 1].T
            for a in range(3):
                w[a] = km * 0.5 * M[a] * dt * dt
            R = so3_exp_nb(w) @ (dR @ R)
        # eq. 20: nozzle and flange from the spot, the orientation and the stream length
        for r in range(3):
            for c in range(3):
                T_nozzle[r, c] = R[r, c]
            T_nozzle[r, 3] = spots[k, r] - stream_len * R[r, 2]
        T_nozzle[3, 3] = 1.0
        T_flange[:, :] = T_nozzle @ T_nozzle_flange
        status = ik_nearest_nb(
            opw,
            signs,
            offsets,
            R_corr,
            T_base_world,
            T_flange,
            lower,
            upper,
            weights,
            q,
            True,
            q_new,
            info,
        )
        if status != IK_OK:
            out_R[k] = R  # the orientation that could not be reached, for the message
            return k, status
        q[:] = q_new
        fk_chain_nb(T_world_base, Ts_parent_joint, axes, joint_of_link, q, Ts)
        out_q[k] = q
        out_R[k] = R
        for a in range(3):
            out_nozzle[k, a] = T_nozzle[a, 3]
        # fields
        M_rep = np.zeros(3)
        any_force = False
        for f in range(n_f):
            if f_link[f] == STREAM_LINK:
                for a in range(3):
                    P1[a] = T_nozzle[a, 3]
                    P2[a] = spots[k, a] - spot_margin * R[a, 2]
            else:
                _apply(Ts[f_link[f]], f_p1[f], P1)
                _apply(Ts[f_link[f]], f_p2[f], P2)
            L = math.sqrt((P2[0] - P1[0]) ** 2 + (P2[1] - P1[1]) ** 2 + (P2[2] - P1[2]) ** 2)
            # warm start: last step's best triangle of this field bounds the search
            val, o, t = min_focal_sum_nb(
                P1,
                P2,
                Ts_obs_world,
                Ts_world_obs,
                active,
                root,
                tri_offset,
                tris,
                node_box,
                node_first,
                node_count,
                hint_obs[f],
                hint_tri[f],
                scratch,
                pt,
            )
            hint_obs[f] = o
            hint_tri[f] = t
            cx = val / L
            er = f_er[f]
            if f_speed_mode[f]:
                v = 0.0
                if k > 0:
                    v = (
                        math.sqrt(
                            (P1[0] - prev_p1[f, 0]) ** 2
                            + (P1[1] - prev_p1[f, 1]) ** 2
                            + (P1[2] - prev_p1[f, 2]) ** 2
                        )
                        / dt
                    )
                er = max(f_er_floor[f], min(1.0, v / f_vmax[f]))
            mag = 0.0
            if fields_on and o >= 0:
                mag = force_magnitude_nb(cx, f_kf[f], f_kp[f], er)
            Fv[0] = Fv[1] = Fv[2] = 0.0
            if mag > 0.0:
                dx, dy, dz = P1[0] - pt[0], P1[1] - pt[1], P1[2] - pt[2]
                dn = math.sqrt(dx * dx + dy * dy + dz * dz)
                if dn > 0.0:
                    Fv[0], Fv[1], Fv[2] = mag * dx / dn, mag * dy / dn, mag * dz / dn
                    transferred_force_nb(Fv, f_transfer[f], P1, P2, Ft)
                    if f_transfer[f] != 2:
                        any_force = True
                        r_vec = T_nozzle[:3, 3] - spots[k]
                        cross_nb(r_vec, Ft, rxF)
                        for a in range(3):
                            M_rep[a] += rxF[a]
            for a in range(3):
                out_foci[k, f, 0, a] = P1[a]
                out_foci[k, f, 1, a] = P2[a]
                out_force[k, f, a] = Fv[a]
                out_point[k, f, a] = pt[a]
                prev_p1[f, a] = P1[a]
            out_cx[k, f] = cx
            out_er[k, f] = er
            out_obs[k, f] = o
        # eq. 13 corrected, eq. 14
        lg = so3_log_nb(R_plan[k] @ R.T)
        if mode == 1:
            for a in range(3):
                M[a] = M_rep[a] + ksp * lg[a]
            out_branch[k] = BRANCH_SUM
        elif any_force:
            M[:] = M_rep
            out_branch[k] = BRANCH_REPULSIVE
        else:
            for a in range(3):
                M[a] = ksp * lg[a]
            out_branch[k] = BRANCH_SPRING
        out_moment[k] = M
    return n_steps, IK_OK


def prepare(scene: Scene, geometry: SceneGeometry | None = None) -> PreparedPlan:
    """Load the robot, build the geometry and the path; clear errors for what cannot work."""
    if scene.path is None:
        raise PlanError(f"scene {scene.name!r} has no path")
    robot = load_robot(robot_urdf(scene.robot.urdf), T_world_base=scene.robot.T_world_base)
    ik = IKSolver(robot)
    geometry = (
        geometry if geometry is not None and geometry.scene is scene else SceneGeometry(scene)
    )
    path = build_path(scene.path, geometry)
    n = path.n_steps(scene.planner.speed_mps, scene.planner.dt_s)
    if n > scene.planner.max_steps:
        raise SceneError(
            "planner.max_steps",
            f"the path needs {n} steps ({path.length_m:.3f} m at {scene.planner.speed_mps} m/s, dt {scene.planner.dt_s} s); the limit is {scene.planner.max_steps}",
        )
    links = np.array(
        [STREAM_LINK if f.link == "stream" else robot.link_index(f.link) for f in scene.fields],
        dtype=np.int64,
    )
    return PreparedPlan(
        scene=scene, robot=robot, ik=ik, geometry=geometry, path=path, field_link=links
    )


def _ik_failure(prep: PreparedPlan, step: int, error: IKError, s_k: float) -> IKFailure:
    dt = prep.scene.planner.dt_s
    path = prep.path
    wp = path.nearest_waypoint(s_k)
    s_wp = path.s[path.waypoint_vertex]
    i = int(np.clip(np.searchsorted(s_wp, s_k, side="right") - 1, 0, len(s_wp) - 2))
    where = f"on path.waypoints[{i}] -> [{i + 1}], {s_k - s_wp[i]:.3f} m after [{i}]"
    return IKFailure(
        step=step,
        time_s=step * dt,
        reason=error.reason,
        message=f"step {step} (t={step * dt:.1f} s, {where}): {error}",
        waypoint=wp,
        segment=(i, i + 1),
    )


def plan(scene: Scene, *, prepared: PreparedPlan | None = None, verify: bool = False) -> Trajectory:
    """Plan the scene's path with the compiled step loop.

    Args:
        scene: the problem (``scene.planner.fields`` False plans without force fields).
        prepared: reuse robot, geometry and path built by :func:`prepare`.
        verify: also run the exact FCL check (:func:`ff3d.verify.verify`).
    """
    t0 = time.perf_counter()
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    cfg = scene.planner
    s, spots, R_plan = prep.path.steps(cfg.speed_mps, cfg.dt_s)
    T = len(s)
    F = len(scene.fields)
    robot, ik = prep.robot, prep.ik
    out = dict(
        q=np.zeros((T, 6)),
        R=np.zeros((T, 3, 3)),
        nozzle=np.zeros((T, 3)),
        foci=np.zeros((T, F, 2, 3)),
        cx=np.zeros((T, F)),
        er=np.zeros((T, F)),
        force=np.zeros((T, F, 3)),
        point=np.zeros((T, F, 3)),
        obs=np.zeros((T, F), dtype=np.int64),
        moment=np.zeros((T, 3)),
        branch=np.zeros(T, dtype=np.int64),
    )
    info = np.zeros(3)
    fs = scene.fields
    T_nozzle_flange = tf.invert(scene.robot.T_flange_nozzle)
    done, status = run_steps_nb(  # type: ignore[call-arg]  # (numba dispatcher)
        robot.T_world_base, robot.Ts_parent_joint, robot.axes, robot.joint_of_link,
        *ik.kernel_args(),
        T_nozzle_flange, scene.stream.length_m, scene.stream.spot_margin_m,
        prep.field_link,
        np.array([f.p1 for f in fs], dtype=np.float64).reshape(F, 3),
        np.array([f.p2 for f in fs], dtype=np.float64).reshape(F, 3),
        np.array([f.kf for f in fs]), np.array([f.kp for f in fs]), np.array([f.er for f in fs]),
        np.array([f.er_mode == "speed" for f in fs]), np.array([f.er_floor for f in fs]), np.array([f.v_max_mps for f in fs]),
        np.array([TRANSFER[f.transfer] for f in fs], dtype=np.int64),
        *prep.geometry.obstacles.kernel_args(),
        np.ascontiguousarray(spots), np.ascontiguousarray(R_plan), cfg.dt_s, cfg.km, cfg.ksp, MOMENT_MODE[cfg.moment_mode], cfg.fields,
        np.asarray(scene.robot.home, dtype=np.float64),
        out["q"], out["R"], out["nozzle"], out["foci"], out["cx"], out["er"], out["force"], out["point"], out["obs"], out["moment"], out["branch"], info,
    )  # fmt: skip
    failure = None
    if status != IK_OK:
        R_fail = out["R"][done]
        T_flange = (
            tf.make_pose(R_fail, spots[done] - scene.stream.length_m * R_fail[:, 2])
            @ T_nozzle_flange
        )
        failure = _ik_failure(prep, done, ik.error_for(status, T_flange, info), float(s[done]))
    traj = _trajectory(prep, s, spots, R_plan, out, done, T, time.perf_counter() - t0, failure)
    if verify:
        from ff3d.verify import verify as run_verify

        traj.verification = run_verify(traj, prep)
    return traj


def _trajectory(
    prep: PreparedPlan, s, spots, R_plan, out, done: int, planned: int, elapsed: float, failure
) -> Trajectory:
    n = done
    return Trajectory(
        scene=prep.scene,
        path=prep.path,
        field_names=tuple(f.name for f in prep.scene.fields),
        obstacle_names=prep.geometry.obstacles.names,
        time=np.arange(n) * prep.scene.planner.dt_s,
        s=s[:n],
        spot=spots[:n],
        R_stream=out["R"][:n],
        R_planned=R_plan[:n],
        joints=out["q"][:n],
        nozzle=out["nozzle"][:n],
        foci=out["foci"][:n],
        cx=out["cx"][:n],
        er=out["er"][:n],
        force=out["force"][:n],
        min_point=out["point"][:n],
        min_obstacle=out["obs"][:n],
        moment=out["moment"][:n],
        branch=out["branch"][:n],
        planned_steps=planned,
        compute_time_s=elapsed,
        ik_failure=failure,
    )


def plan_reference(scene: Scene, *, max_steps: int | None = None) -> Trajectory:
    """The same algorithm as :func:`plan`, step by step in plain Python and numpy: forces
    by brute force over every triangle, moments and updates with scipy rotations. Slow;
    it exists so the tests can hold the compiled loop to it."""
    t0 = time.perf_counter()
    prep = prepare(scene)
    cfg = scene.planner
    s, spots, R_plan = prep.path.steps(cfg.speed_mps, cfg.dt_s)
    T = len(s) if max_steps is None else min(len(s), max_steps)
    F = len(scene.fields)
    obs = prep.geometry.obstacles
    world_tris = [obs.world_triangles(i) for i in range(len(obs))]
    T_nozzle_flange = tf.invert(scene.robot.T_flange_nozzle)
    out = dict(
        q=np.zeros((T, 6)), R=np.zeros((T, 3, 3)), nozzle=np.zeros((T, 3)), foci=np.zeros((T, F, 2, 3)), cx=np.zeros((T, F)),
        er=np.zeros((T, F)), force=np.zeros((T, F, 3)), point=np.zeros((T, F, 3)), obs=np.zeros((T, F), dtype=np.int64),
        moment=np.zeros((T, 3)), branch=np.zeros(T, dtype=np.int64),
    )  # fmt: skip
    q = np.asarray(scene.robot.home, dtype=np.float64)
    R = R_plan[0]
    M = np.zeros(3)
    prev_p1 = np.zeros((F, 3))
    failure = None
    done = T
    for k in range(T):
        if k > 0:
            R = update_orientation(R, M, cfg.km, cfg.dt_s, R_plan[k] @ R_plan[k - 1].T)
        nozzle = spots[k] - scene.stream.length_m * R[:, 2]
        T_flange = tf.make_pose(R, nozzle) @ T_nozzle_flange
        try:
            q = prep.ik.solve(T_flange, q_prev=q)
        except IKError as e:
            failure = _ik_failure(prep, k, e, float(s[k]))
            done = k
            break
        Ts = prep.robot.fk(q)
        forces = []
        for f, fc in enumerate(scene.fields):
            if fc.link == "stream":
                P1, P2 = nozzle, spots[k] - scene.stream.spot_margin_m * R[:, 2]
            else:
                Tl = Ts[prep.field_link[f]]
                P1 = tf.transform_points(Tl, np.array(fc.p1))
                P2 = tf.transform_points(Tl, np.array(fc.p2))
            best, best_p, best_o = math.inf, np.full(3, np.nan), -1
            for o, tris in enumerate(world_tris):
                vals, pts = triangles_min_focal_sum(tris, P1, P2)
                j = int(np.argmin(vals))
                if vals[j] < best:
                    best, best_p, best_o = float(vals[j]), pts[j], o
            cx = best / np.linalg.norm(P2 - P1)
            er = fc.er
            if fc.er_mode == "speed":
                v = np.linalg.norm(P1 - prev_p1[f]) / cfg.dt_s if k > 0 else 0.0
                er = max(fc.er_floor, min(1.0, v / fc.v_max_mps))
            mag = (
                float(force_magnitude(cx, fc.kf, fc.kp, er)) if cfg.fields and best_o >= 0 else 0.0
            )
            Fv = np.zeros(3)
            if mag > 0 and np.linalg.norm(P1 - best_p) > 0:
                Fv = (P1 - best_p) / np.linalg.norm(P1 - best_p) * mag
                if fc.transfer != "none":
                    forces.append(transferred_force(Fv, fc.transfer, P1, P2))
            out["foci"][k, f] = [P1, P2]
            out["cx"][k, f], out["er"][k, f], out["obs"][k, f] = cx, er, best_o
            out["force"][k, f], out["point"][k, f] = Fv, best_p
            prev_p1[f] = P1
        M_rep = repulsive_moment(nozzle, spots[k], forces) if forces else np.zeros(3)
        M_sp = spring_moment(R_plan[k], R, cfg.ksp)
        M, branch = select_moment(M_rep, M_sp, bool(forces), cfg.moment_mode)
        out["q"][k], out["R"][k], out["nozzle"][k] = q, R, nozzle
        out["moment"][k], out["branch"][k] = M, branch
    return _trajectory(prep, s, spots, R_plan, out, done, len(s), time.perf_counter() - t0, failure)


__all__ = ["plan", "plan_reference", "prepare"]
