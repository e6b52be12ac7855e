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

import numpy as np

from ff3d import transforms as tf
from ff3d._step import OUTPUTS, dynamics_args, new_outputs, run_steps_nb
from ff3d.arm import home_joints, setup_robot
from ff3d.errors import IKError, PlanError, SceneError
from ff3d.field import STREAM_LINK, force_magnitude, kernel_fields
from ff3d.geometry import triangles_min_focal_sum
from ff3d.ik import IK_OK, IKSolver
from ff3d.path import build_path
from ff3d.scene import Scene, SceneGeometry
from ff3d.stream import (
    repulsive_moment,
    select_moment,
    spring_moment,
    transferred_force,
    update_orientation,
)
from ff3d.trajectory import IKFailure, PreparedPlan, Trajectory


def prepare(scene: Scene, geometry: SceneGeometry | None = None) -> PreparedPlan:
    """Load the robot, build the geometry and the path; clear errors for what cannot work."""
    if scene.path is None:
        raise PlanError(f"scene {scene.name!r} has no path")
    robot = setup_robot(scene.robot)  # the URDF (or a staged copy), its tip, its base
    ik = IKSolver(robot)  # the closed form if the arm is OPW, else the numeric IK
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
    spot, R_start = path.sample(0.0)
    robot = robot.with_home(home_joints(scene.robot, ik, spot, R_start, scene.stream.length_m))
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
    if path.coverage is not None:  # its waypoints are the passes' corners
        where = path.where(s_k)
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
        verify: also run the exact FCL check (:func:`ff3d.verification.verify`).
    """
    t0 = time.perf_counter()
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    cfg = scene.planner
    s, spots, R_plan = prep.path.steps(cfg.speed_mps, cfg.dt_s)
    T = len(s)
    outputs = new_outputs(T, len(scene.fields))
    T_nozzle_flange = tf.invert(scene.robot.T_flange_nozzle)
    done, status = run_steps_nb(
        prep.robot.kernel_args(),
        prep.ik.kernel_args(),
        prep.geometry.obstacles.kernel_args(),
        kernel_fields(scene.fields, prep.field_link),
        dynamics_args(scene),
        T_nozzle_flange,
        np.ascontiguousarray(spots),
        np.ascontiguousarray(R_plan),
        np.asarray(prep.robot.home, dtype=np.float64),  # robot.home or derived
        outputs,
    )
    out = dict(zip(OUTPUTS, outputs, strict=True))
    failure = None
    if status != IK_OK:
        R_fail = out["R"][done]
        T_flange = (
            tf.make_pose(R_fail, spots[done] - scene.stream.length_m * R_fail[:, 2])
            @ T_nozzle_flange
        )
        error = prep.ik.error_for(status, T_flange, out["info"])
        failure = _ik_failure(prep, done, error, float(s[done]))
    traj = _trajectory(prep, s, spots, R_plan, out, done, T, time.perf_counter() - t0, failure)
    if verify:
        from ff3d.verification import verify as run_verify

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
    out = dict(zip(OUTPUTS, new_outputs(T, F), strict=True))
    q = np.asarray(prep.robot.home, dtype=np.float64)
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
