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
from typing import Any

import numpy as np

from ff3d.errors import IKError, PlanError, SceneError
from ff3d.geometry import transforms as tf
from ff3d.geometry.bvh import ObstacleSet, triangles_min_focal_sum
from ff3d.geometry.cloud import CloudIndex, points_min_focal_sum
from ff3d.kinematics.ik import IKSolver
from ff3d.kinematics.ik_common import IK_OK
from ff3d.planning.field import STREAM_LINK, force_magnitude, joint_limit_torque, kernel_fields
from ff3d.planning.path import PlannedPath, build_path
from ff3d.planning.step import (
    JACOBIAN_STEP_RAD,
    OUTPUTS,
    dynamics_args,
    joint_limit_args,
    new_outputs,
    run_steps_nb,
)
from ff3d.planning.stream import (
    damped_update,
    length_force,
    length_push,
    repulsive_moment,
    select_moment,
    spring_moment,
    transferred_force,
    update_length,
    update_orientation,
)
from ff3d.planning.trajectory import ROBOT_WARNINGS_KEY, IKFailure, PreparedPlan, Trajectory
from ff3d.scene import Scene, SceneGeometry
from ff3d.scene.robot_setup import home_joints, setup_robot

#: The compiled step loop, typed loosely (numba's dispatcher takes its arguments as given).
_STEP_LOOP: Any = run_steps_nb


def prepare(
    scene: Scene, geometry: SceneGeometry | None = None, path: PlannedPath | None = None
) -> PreparedPlan:
    """Load the robot, build the geometry and the path (``path``: one made already, for
    a part of the scene's coverage: a station's share); clear errors for what cannot work."""
    t0 = time.perf_counter()
    if scene.path is None:
        raise PlanError(f"scene {scene.name!r} has no path")
    problem = scene.stream.problem()
    if problem is not None:
        raise SceneError(f"stream.{problem[0]}", problem[1], scene.source)
    robot = setup_robot(scene.robot)  # the URDF (or a staged copy), its tip, its base
    ik = IKSolver(robot)  # the closed form if the arm is OPW, else the numeric IK
    geometry = (
        geometry if geometry is not None and geometry.scene is scene else SceneGeometry(scene)
    )
    path = path if path is not None else build_path(scene.path, geometry)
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
        scene=scene, robot=robot, ik=ik, geometry=geometry, path=path, field_link=links,
        prepare_s=time.perf_counter() - t0,
    )  # fmt: skip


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
        message=f"step {step} (t={step * dt:.1f} s, {where}): {error}{_hint(prep, error)}",
        waypoint=wp,
        segment=(i, i + 1),
    )


def _hint(prep: PreparedPlan, error: IKError) -> str:
    """What may help where the plan stopped at a joint limit: the joint-limit field."""
    cfg = prep.scene.planner
    if error.reason == "joint limit" and cfg.fields and cfg.joint_limit_gain == 0.0:
        return " (planner.joint_limit_gain > 0 turns on the joint-limit field, which turns the stream to keep the joints off their limits)"  # fmt: skip
    return ""


def plan_path(scene: Scene, *, prepared: PreparedPlan | None = None) -> Trajectory:
    """Plan the scene's path with the compiled step loop.

    Args:
        scene: the problem (``scene.planner.fields`` False plans without force fields).
        prepared: reuse robot, geometry and path built by :func:`prepare`.

    The exact check is not made here (:func:`ff3d.pipeline.plan.plan` with ``verify=True``
    makes both): the verifier sits above the planner and never imports it.

    The trajectory's times: ``prepare_s`` (:func:`prepare`, or the time ``prepared``
    took), ``plan_s`` (the path's steps, the step loop and the trajectory) and ``compile_s``
    (the step loop's first call in this process, which compiles it or loads it from
    numba's cache; never part of ``plan_s``).
    """
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    t1 = time.perf_counter()
    cfg = scene.planner
    s = prep.path.step_arc_lengths(cfg.speed_mps, cfg.dt_s)  # sampled once, in _run
    traj, compile_s = _run(prep, s)
    if cfg.coat_speed and traj.coat is not None:  # with the coat in mind: re-plan
        from ff3d.coverage.speed import COAT_SPEED_ITERATIONS, coat_speed_schedule

        for _ in range(COAT_SPEED_ITERATIONS):
            s = coat_speed_schedule(
                traj.coat, traj.s, traj.spray_on, cfg.speed_mps, cfg.dt_s,
                prep.path.length_m, cfg.coat_speed_min, cfg.coat_speed_max,
            )  # fmt: skip
            if len(s) > cfg.max_steps:
                raise SceneError(
                    "planner.max_steps",
                    f"the speed for the coat needs {len(s)} steps; the limit is {cfg.max_steps}",
                )
            traj, more = _run(prep, s)
            compile_s += more
    traj.prepare_s = prep.prepare_s
    traj.compile_s = compile_s
    traj.plan_s = time.perf_counter() - t1 - compile_s
    traj.compute_time_s = traj.prepare_s + traj.plan_s
    if prep.robot.warnings:  # visual meshes missing: the summary's warnings say so
        traj.extra[ROBOT_WARNINGS_KEY] = list(prep.robot.warnings)
    return traj


def plan_path_along(scene: Scene, prepared: PreparedPlan, s: np.ndarray) -> Trajectory:
    """:func:`plan_path` with the spot at the arc lengths ``s`` (T,) of one's own schedule
    (m along the path, increasing: the spot speed they make is followed exactly), without
    the coat-speed iterations (a schedule made with the coat in mind elsewhere: a
    station's of :mod:`ff3d.stations`)."""
    prep = prepared if prepared.scene is scene else prepare(scene)
    t1 = time.perf_counter()
    traj, compile_s = _run(prep, np.asarray(s, dtype=np.float64))
    traj.prepare_s, traj.compile_s = prep.prepare_s, compile_s
    traj.plan_s = time.perf_counter() - t1 - compile_s
    traj.compute_time_s = traj.prepare_s + traj.plan_s
    return traj


def _run(prep: PreparedPlan, s: np.ndarray) -> tuple[Trajectory, float]:
    """The step loop along the path at arc lengths ``s`` (T,): the trajectory, and how
    long compiling the loop took (0 once it is compiled)."""
    scene = prep.scene
    spots, R_plan = prep.path.sample(s)
    spots, R_plan = np.ascontiguousarray(spots), np.ascontiguousarray(R_plan)
    args = _kernel_args(prep)
    compile_s = _compile(args, spots, R_plan, len(scene.fields))
    T = len(s)
    outputs = new_outputs(T, len(scene.fields))
    done, status = _STEP_LOOP(*args[:-1], spots, R_plan, args[-1], outputs)
    out = dict(zip(OUTPUTS, outputs, strict=True))
    failure = None
    if status != IK_OK:
        R_fail = out["R"][done]
        nozzle = spots[done] - out["length"][done] * R_fail[:, 2]
        T_flange = tf.make_pose(R_fail, nozzle) @ args[6]  # T_nozzle_flange
        error = prep.ik.error_for(status, T_flange, out["info"])
        failure = _ik_failure(prep, done, error, float(s[done]))
    return _trajectory(prep, s, spots, R_plan, out, done, T, failure), compile_s


def _kernel_args(prep: PreparedPlan) -> tuple:
    """:func:`ff3d.planning.step.run_steps_nb`'s arguments but the steps and the outputs, the
    home joints last: ``(chain, IK, obstacles, fields, dynamics, joint limits,
    T_nozzle_flange, q_home)``."""
    scene = prep.scene
    return (
        prep.robot.kernel_args(),
        prep.ik.kernel_args(),
        prep.geometry.obstacles.kernel_args(),
        kernel_fields(scene.fields, prep.field_link),
        dynamics_args(scene),
        joint_limit_args(scene, prep.robot),
        tf.invert(scene.robot.T_flange_nozzle),
        np.asarray(prep.robot.home, dtype=np.float64),  # robot.home or derived
    )


def _compile(args: tuple, spots: np.ndarray, R_plan: np.ndarray, F: int) -> float:
    """Run the step loop on the first step alone; the seconds it took if that compiled
    it (or loaded it from numba's cache) for these argument types, else 0."""
    before = len(getattr(_STEP_LOOP, "overloads", ()))
    t = time.perf_counter()
    _STEP_LOOP(*args[:-1], spots[:1], R_plan[:1], args[-1], new_outputs(1, F))
    elapsed = time.perf_counter() - t
    return elapsed if len(getattr(_STEP_LOOP, "overloads", ())) > before else 0.0


def _trajectory(
    prep: PreparedPlan, s, spots, R_plan, out, done: int, planned: int, failure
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
        compute_time_s=0.0,
        ik_failure=failure,
        stream_length=out["length"][:n],
        joint_limit_torque=out["jl_torque"][:n],
        joint_limit_moment=out["jl_moment"][:n],
    )


def plan_reference(scene: Scene, *, max_steps: int | None = None) -> Trajectory:
    """The same algorithm as :func:`plan_path`, step by step in plain Python and numpy: forces
    by brute force over every triangle, moments and updates with scipy rotations, every
    moment mode, the variable stream and the joint-limit field. Slow; it exists so the
    tests can hold the compiled loop to it."""
    t0 = time.perf_counter()
    prep = prepare(scene)
    cfg, st = scene.planner, scene.stream
    s, spots, R_plan = prep.path.steps(cfg.speed_mps, cfg.dt_s)
    T = len(s) if max_steps is None else min(len(s), max_steps)
    obs = prep.geometry.obstacles
    world_tris = [obs.world_triangles(i) for i in range(len(obs))]
    T_nozzle_flange = tf.invert(scene.robot.T_flange_nozzle)
    lower, upper, jl_margin, jl_gain = joint_limit_args(scene, prep.robot)
    out = dict(zip(OUTPUTS, new_outputs(T, len(scene.fields)), strict=True))
    q = np.asarray(prep.robot.home, dtype=np.float64)
    R, M, omega = R_plan[0], np.zeros(3), np.zeros(3)
    length, rate, f_length = st.length_m, 0.0, 0.0
    prev_p1 = np.zeros((len(scene.fields), 3))
    failure, done = None, T
    for k in range(T):
        if k > 0:
            dR = R_plan[k] @ R_plan[k - 1].T
            R, omega, length, rate = _reference_update(
                scene, R, omega, M, dR, length, rate, f_length
            )
        try:
            last = float(out["length"][k - 1]) if st.variable and k > 0 else None
            q, length, rate = _reference_ik(
                prep.ik, R, spots[k], length, rate, last, q, T_nozzle_flange
            )
        except IKError as e:
            failure, done = _ik_failure(prep, k, e, float(s[k])), k
            break
        nozzle = spots[k] - length * R[:, 2]
        forces, along = _reference_fields(prep, world_tris, out, k, q, R, nozzle, spots[k], prev_p1)
        M_rep = repulsive_moment(nozzle, spots[k], forces) if forces else np.zeros(3)
        torque = joint_limit_torque(q, lower, upper, jl_margin, jl_gain)
        if jl_gain > 0 and np.any(torque != 0.0):
            M_jl = _reference_joint_limit_moment(
                prep.ik, R, spots[k], length, T_nozzle_flange, q, torque
            )
            M_rep = M_rep + M_jl
            out["jl_torque"][k], out["jl_moment"][k] = torque, M_jl
        any_force = bool(forces) or bool(np.any(out["jl_torque"][k] != 0.0))
        M_sp = spring_moment(R_plan[k], R, cfg.ksp)
        M, branch = select_moment(M_rep, M_sp, any_force, cfg.moment_mode)
        if st.variable:
            f_length = length_force(
                along, length, st.length_m, st.length_ksp, any_force, cfg.moment_mode
            )
        out["q"][k], out["R"][k], out["nozzle"][k], out["length"][k] = q, R, nozzle, length
        out["moment"][k], out["branch"][k] = M, branch
    traj = _trajectory(prep, s, spots, R_plan, out, done, len(s), failure)
    traj.plan_s = traj.compute_time_s = time.perf_counter() - t0
    return traj


def _reference_update(
    scene: Scene, R, omega, M, dR, length: float, rate: float, f_length: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """One step's update of the stream's orientation (eq. 18 on SO(3), or the damped
    mode's) and, for a variable stream, of its length: ``(R, omega, length, rate)``."""
    cfg, st = scene.planner, scene.stream
    if cfg.moment_mode == "damped":
        R, omega = damped_update(R, omega, M, cfg.km, cfg.kd, cfg.dt_s, dR)
    else:
        R = update_orientation(R, M, cfg.km, cfg.dt_s, dR)
    if st.variable:
        length, rate = update_length(
            length, rate, f_length, cfg.km, cfg.kd, cfg.dt_s, *st.length_range_m,
            st.length_m, cfg.moment_mode,
        )  # fmt: skip
    return R, omega, length, rate


def _reference_ik(
    ik: IKSolver, R, spot, length: float, rate: float, last: float | None, q, T_nozzle_flange
) -> tuple[np.ndarray, float, float]:
    """A step's joints, stream length and length rate: IK of the stream ``length`` long;
    where that fails and a variable stream changed its length from the last step's
    ``last``, that length with its rate stopped. Raises the IK's error where neither works."""
    try:
        return ik.solve(tf.make_pose(R, spot - length * R[:, 2]) @ T_nozzle_flange, q), length, rate
    except IKError:
        if last is None or last == length:
            raise
    return ik.solve(tf.make_pose(R, spot - last * R[:, 2]) @ T_nozzle_flange, q), last, 0.0


def _reference_fields(
    prep: PreparedPlan, world_tris: list, out: dict, k: int, q, R, nozzle, spot, prev_p1
) -> tuple[list, float]:
    """Step ``k``'s fields by brute force over every triangle, into ``out``; returns the
    transferred forces that turn the stream (eqs 6-11) and the sum of their fields'
    pushes on a variable stream's length (:func:`ff3d.planning.stream.length_push`)."""
    scene, cfg = prep.scene, prep.scene.planner
    Ts = prep.robot.fk(q)
    forces, along = [], 0.0
    for f, fc in enumerate(scene.fields):
        if fc.link == "stream":
            P1, P2 = nozzle, spot - scene.stream.spot_margin_m * R[:, 2]
        else:
            Tl = Ts[prep.field_link[f]]
            P1 = tf.transform_points(Tl, np.array(fc.p1))
            P2 = tf.transform_points(Tl, np.array(fc.p2))
        best, best_p, best_o = math.inf, np.full(3, np.nan), -1
        for o, tris in enumerate(world_tris):
            vals, pts = _obstacle_values(prep.geometry.obstacles, o, tris, P1, P2)
            j = int(np.argmin(vals))
            if vals[j] < best:
                best, best_p, best_o = float(vals[j]), pts[j], o
        cx = best / np.linalg.norm(P2 - P1)
        er = fc.er
        if fc.er_mode == "speed":
            v = np.linalg.norm(P1 - prev_p1[f]) / cfg.dt_s if k > 0 else 0.0
            er = max(fc.er_floor, min(1.0, v / fc.v_max_mps))
        mag = float(force_magnitude(cx, fc.kf, fc.kp, er)) if cfg.fields and best_o >= 0 else 0.0
        Fv = np.zeros(3)
        if mag > 0 and np.linalg.norm(P1 - best_p) > 0:
            Fv = (P1 - best_p) / np.linalg.norm(P1 - best_p) * mag
            if fc.transfer != "none":
                forces.append(transferred_force(Fv, fc.transfer, P1, P2))
                along += length_push(Fv, P1, P2, best_p, float(cx), R[:, 2], fc.link == "stream")
        out["foci"][k, f] = [P1, P2]
        out["cx"][k, f], out["er"][k, f], out["obs"][k, f] = cx, er, best_o
        out["force"][k, f], out["point"][k, f] = Fv, best_p
        prev_p1[f] = P1
    return forces, along


def _obstacle_values(obs: ObstacleSet, o: int, tris, P1, P2) -> tuple[np.ndarray, np.ndarray]:
    """Every element's min-Cx value and point of obstacle ``o``: its triangles' (world
    ``tris``), or a cloud's points' (inflated by its margin), by brute force."""
    b = obs.bvhs[o]
    if isinstance(b, CloudIndex):
        return points_min_focal_sum(obs.world_points(o), b.margin, P1, P2)
    return triangles_min_focal_sum(tris, P1, P2)


def _reference_joint_limit_moment(
    ik: IKSolver, R, spot, length: float, T_nozzle_flange, q, torque
) -> np.ndarray:
    """The joint-limit field's moment (:func:`ff3d.planning.step.joint_limit_moment_nb`): the
    torques through the IK's finite difference about each world axis."""
    M = np.zeros(3)
    for a in range(3):
        R_turned = tf.so3_exp(JACOBIAN_STEP_RAD * np.eye(3)[a]) @ R
        nozzle = spot - length * R_turned[:, 2]
        try:
            q_turned = ik.solve(tf.make_pose(R_turned, nozzle) @ T_nozzle_flange, q_prev=q)
        except IKError:
            continue
        M[a] = float(torque @ (q_turned - q)) / JACOBIAN_STEP_RAD
    return M


__all__ = ["plan_path", "plan_path_along", "plan_reference", "prepare"]
