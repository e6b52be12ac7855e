"""The compiled step loop of :func:`ff3d.planning.planner.plan_path` (private: the planner builds its
arguments and reads its outputs).

The arguments come in tuples, each laid out, built and taken apart by the module that
owns it: the chain (:meth:`ff3d.kinematics.robot.Robot.kernel_args`), the IK
(:meth:`ff3d.kinematics.ik.IKSolver.kernel_args`), the obstacles
(:meth:`ff3d.geometry.bvh.ObstacleSet.kernel_args`), the protected links
(:func:`ff3d.planning.field.kernel_fields`), and here the stream's scalars
(:func:`dynamics_args`), the joint-limit field (:func:`joint_limit_args`) and the output
arrays (:func:`new_outputs`).

One step (docs/method-decisions.md, "Step order"): the orientation (and, for a variable
stream, the length) from last step's moment and force, by eq. 18 or the damped mode's
update; the nozzle and the flange; IK (where the new length is out of the arm's reach or
its joints' limits, the last step's length is kept and its rate stopped); FK; each protected link's field and moment; the
joint-limit field's moment; the moment and the length force that act on the next step.

Speed: a tuple of arrays costs a reference count per array wherever a function takes it,
so :func:`run_steps_nb` takes its own tuples apart once, before the loop; the functions
it calls per field (and their helpers down to the min-Cx walk) are inlined into it
(``inline="always"``), which keeps the loop as fast as the single function it was. What
the paper's mode does not use (the damped update, the variable length, the joint-limit
field) costs it one test each per step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.focal import STACK_SIZE, focal_work
from ff3d.geometry.transforms import (
    mat3_mul_bt_into_nb,
    mat3_mul_into_nb,
    mat4_mul_into_nb,
    so3_exp_nb,
)
from ff3d.kinematics.ik import ik_nearest_nb
from ff3d.kinematics.ik_common import IK_OK
from ff3d.kinematics.robot import fk_chain_nb
from ff3d.planning.field import STREAM_LINK, field_foci_nb, field_force_nb, joint_limit_torque_nb
from ff3d.planning.stream import (
    MOMENT_MODE,
    add_repulsive_moment_nb,
    damped_update_into_nb,
    length_force_nb,
    length_push_nb,
    select_moment_nb,
    update_length_nb,
    update_orientation_into_nb,
)

if TYPE_CHECKING:
    from ff3d.kinematics.robot import Robot
    from ff3d.scene import Scene

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: The arrays of :func:`new_outputs`, in order (T steps, F protected links).
OUTPUTS = (
    "q",  # (T, 6) joints
    "R",  # (T, 3, 3) stream orientation
    "nozzle",  # (T, 3)
    "foci",  # (T, F, 2, 3) world P1, P2
    "cx",  # (T, F)
    "er",  # (T, F)
    "force",  # (T, F, 3) eq. 8
    "point",  # (T, F, 3) smallest-Cx obstacle point
    "obs",  # (T, F) its obstacle, -1 none
    "moment",  # (T, 3) the moment that acted
    "branch",  # (T,) eq. 14's branch
    "info",  # (3,) the IK's detail on failure (ff3d.kinematics.ik.ik_all_nb)
    "length",  # (T,) the stream's length, nozzle to spot
    "jl_torque",  # (T, 6) the joint-limit field's torque per joint
    "jl_moment",  # (T, 3) its moment on the stream (part of "moment")
)

_DAMPED = MOMENT_MODE["damped"]

#: The rotation (rad) by which the joint-limit field's map from a turn of the stream to
#: the joints is taken, by finite differences of the IK.
JACOBIAN_STEP_RAD = 1e-6


def new_outputs(T: int, F: int) -> tuple:
    """Zeroed output arrays for ``T`` steps and ``F`` protected links (:data:`OUTPUTS`)."""
    return (
        np.zeros((T, 6)),
        np.zeros((T, 3, 3)),
        np.zeros((T, 3)),
        np.zeros((T, F, 2, 3)),
        np.zeros((T, F)),
        np.zeros((T, F)),
        np.zeros((T, F, 3)),
        np.zeros((T, F, 3)),
        np.zeros((T, F), dtype=np.int64),
        np.zeros((T, 3)),
        np.zeros(T, dtype=np.int64),
        np.zeros(3),
        np.zeros(T),
        np.zeros((T, 6)),
        np.zeros((T, 3)),
    )


def dynamics_args(scene: Scene) -> tuple:
    """The stream's scalars: ``(nominal stream length (m), spot margin (m), dt (s), Km,
    Ksp, moment mode (:data:`ff3d.planning.stream.MOMENT_MODE`), fields on, shortest and longest
    stream (m; equal for a fixed stream), length spring Ksl, damper Kd)``."""
    cfg, st = scene.planner, scene.stream
    lo, hi = st.length_range_m
    return (
        float(st.length_m),
        float(st.spot_margin_m),
        float(cfg.dt_s),
        float(cfg.km),
        float(cfg.ksp),
        MOMENT_MODE[cfg.moment_mode],
        bool(cfg.fields),
        float(lo),
        float(hi),
        float(st.length_ksp),
        float(cfg.kd),
    )


def joint_limit_args(scene: Scene, robot: Robot) -> tuple:
    """The joint-limit field: ``(lower (6,), upper (6,) rad, margin (rad), gain Kjl)``;
    a gain of 0 or the fields off turns it off."""
    cfg = scene.planner
    gain = float(cfg.joint_limit_gain) if cfg.fields else 0.0
    return (
        np.ascontiguousarray(robot.lower, dtype=np.float64),
        np.ascontiguousarray(robot.upper, dtype=np.float64),
        float(cfg.joint_limit_margin_rad),
        gain,
    )


@nb.njit(cache=True, inline="always")
def nozzle_and_flange_nb(
    R, spot, stream_len, T_nozzle_flange, T_nozzle, T_flange
):  # pragma: no cover
    """Eq. 20: the nozzle ``stream_len`` back from the spot along the stream, and the
    flange that holds it, into ``T_nozzle`` and ``T_flange``."""
    for r in range(3):
        for c in range(3):
            T_nozzle[r, c] = R[r, c]
        T_nozzle[r, 3] = spot[r] - stream_len * R[r, 2]
    T_nozzle[3, 0] = T_nozzle[3, 1] = T_nozzle[3, 2] = 0.0
    T_nozzle[3, 3] = 1.0
    mat4_mul_into_nb(T_nozzle, T_nozzle_flange, T_flange)


@nb.njit(cache=True)
def joint_limit_moment_nb(
    ik_args, R, spot, stream_len, T_nozzle_flange, q, torque, M
):  # pragma: no cover - compiled
    """The joint-limit field's moment on the stream into ``M``: ``M_a = sum_j torque_j
    dq_j/dw_a``, the joint torques carried through the map from a turn ``w`` of the
    stream about the spot to the joints (the work the torques would do, per radian of
    turn). The map is the IK's finite difference over :data:`JACOBIAN_STEP_RAD` about
    each world axis; an axis whose turned pose the IK cannot reach adds nothing."""
    h = JACOBIAN_STEP_RAD
    w = np.zeros(3)
    T_nozzle = np.zeros((4, 4))
    T_flange = np.zeros((4, 4))
    R_turned = np.empty((3, 3))
    q_turned = np.empty(6)
    info = np.zeros(3)
    for a in range(3):
        M[a] = 0.0
        w[:] = 0.0
        w[a] = h
        mat3_mul_into_nb(so3_exp_nb(w), R, R_turned)
        nozzle_and_flange_nb(R_turned, spot, stream_len, T_nozzle_flange, T_nozzle, T_flange)
        # np.bool_(True), not True: a literal argument makes numba compile the IK again
        if ik_nearest_nb(ik_args, T_flange, q, np.bool_(True), q_turned, info) == IK_OK:
            for j in range(6):
                M[a] += torque[j] * (q_turned[j] - q[j]) / h


# nogil: the step loop releases the GIL, so that an app's threads (its drawing, the
# editing of the next drag) go on beside a plan instead of waiting for it.
@nb.njit(cache=True, nogil=True)
def run_steps_nb(
    kin, ik_args, obstacles, fields, dynamics, joint_limits, T_nozzle_flange, spots, R_plan,
    q_home, outputs,
):  # fmt: skip  # pragma: no cover - compiled
    """The step loop over ``spots`` (T, 3) and the planned orientations ``R_plan`` (T, 3,
    3), from the joints ``q_home``, the nozzle held by the flange at ``T_nozzle_flange``.
    Returns ``(steps done, IK status)``; on failure ``outputs``' info holds the IK's
    detail (see :func:`ff3d.kinematics.ik.ik_all_nb`), its R the orientation and its length the
    stream length not reached.

    The tuples are taken apart here, once; per step and per field the helpers get plain
    arrays and scalars (and the obstacles, for the min-Cx query), and every buffer a step
    writes is made here, before the loop.
    """
    nominal, spot_margin, dt, km, ksp, mode, fields_on, len_lo, len_hi, ksl, kd = dynamics
    lower, upper, jl_margin, jl_gain = joint_limits
    link, p1, p2, kf, kp, er_fixed, speed_mode, er_floor, v_max, transfer = fields
    q_out, R_out, nozzle_out, foci_out, cx_out, er_out = outputs[:6]
    force_out, point_out, obs_out, moment_out, branch_out, info = outputs[6:12]
    length_out, jl_torque_out, jl_moment_out = outputs[12:]
    damped = mode == _DAMPED
    variable = len_hi > len_lo
    n_fields = link.shape[0]
    Ts = np.empty((kin[1].shape[0], 4, 4))
    T_nozzle = np.zeros((4, 4))
    T_flange = np.zeros((4, 4))
    R = R_plan[0].copy()
    R_next = np.empty((3, 3))
    dR_plan = np.empty((3, 3))
    turn = np.empty((2, 3, 3))  # the orientation update's scratch
    q = q_home.copy()
    q_new = np.empty(6)
    M = np.zeros(3)
    M_rep = np.zeros(3)
    omega = np.zeros(3)  # the damped mode's angular velocity (world frame), rad/s
    length, rate, length_force = nominal, 0.0, 0.0
    torque, M_jl = np.zeros(6), np.zeros(3)
    P1, P2, pt, Fv, nozzle = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    prev_p1 = np.zeros((n_fields, 3))
    hints = np.full((n_fields, 2), -1, dtype=np.int64)  # last step's best triangles
    stack = np.empty(STACK_SIZE + obstacles[0].shape[0], dtype=np.int64)
    work = focal_work(obstacles[0].shape[0])
    for k in range(spots.shape[0]):
        spot = spots[k]
        if k > 0:  # eq. 18 (or the damped update), after the plan's own rotation
            mat3_mul_bt_into_nb(R_plan[k], R_plan[k - 1], dR_plan)
            if damped:
                damped_update_into_nb(R, omega, M, km, kd, dt, dR_plan, turn, R_next)
            else:
                update_orientation_into_nb(R, M, km, dt, dR_plan, turn, R_next)
            R, R_next = R_next, R
            if variable:
                length, rate = update_length_nb(
                    length, rate, length_force, km, kd, dt, len_lo, len_hi, nominal, mode
                )
        nozzle_and_flange_nb(R, spot, length, T_nozzle_flange, T_nozzle, T_flange)
        status = ik_nearest_nb(ik_args, T_flange, q, np.bool_(True), q_new, info)
        if status != IK_OK and variable and k > 0 and length != length_out[k - 1]:
            length, rate = length_out[k - 1], 0.0  # the length gives way to the reach
            nozzle_and_flange_nb(R, spot, length, T_nozzle_flange, T_nozzle, T_flange)
            status = ik_nearest_nb(ik_args, T_flange, q, np.bool_(True), q_new, info)
        if status != IK_OK:
            R_out[k] = R
            length_out[k] = length
            return k, status
        for j in range(6):
            q[j] = q_new[j]
            q_out[k, j] = q_new[j]
        fk_chain_nb(kin, q, Ts)
        for r in range(3):
            for c in range(3):
                R_out[k, r, c] = R[r, c]
        length_out[k] = length
        for a in range(3):
            nozzle[a] = T_nozzle[a, 3]
            nozzle_out[k, a] = T_nozzle[a, 3]
        M_rep[0] = M_rep[1] = M_rep[2] = 0.0
        any_force = False
        along = 0.0
        for f in range(n_fields):  # each link's field (eqs 6-8) and moment (eqs 9-12)
            field_foci_nb(link, p1, p2, f, Ts, T_nozzle, spot, spot_margin, P1, P2)
            law = (kf[f], kp[f], er_fixed[f], speed_mode[f], er_floor[f], v_max[f])
            cx, er, o, pushes = field_force_nb(
                P1, P2, law, prev_p1, k > 0, dt, fields_on, obstacles, hints, f, stack, work,
                pt, Fv,
            )  # fmt: skip
            if pushes and add_repulsive_moment_nb(Fv, transfer[f], P1, P2, nozzle, spot, M_rep):
                any_force = True
                if variable:
                    along += length_push_nb(Fv, P1, P2, pt, cx, R, link[f] == STREAM_LINK)
            for a in range(3):
                foci_out[k, f, 0, a] = P1[a]
                foci_out[k, f, 1, a] = P2[a]
                force_out[k, f, a] = Fv[a]
                point_out[k, f, a] = pt[a]
                prev_p1[f, a] = P1[a]
            cx_out[k, f] = cx
            er_out[k, f] = er
            obs_out[k, f] = o
        if jl_gain > 0.0 and joint_limit_torque_nb(q, lower, upper, jl_margin, jl_gain, torque):
            joint_limit_moment_nb(ik_args, R, spot, length, T_nozzle_flange, q, torque, M_jl)
            any_force = True
            for a in range(3):
                M_rep[a] += M_jl[a]
                jl_moment_out[k, a] = M_jl[a]
            jl_torque_out[k] = torque
        # eqs 13-14: the spring or the repulsion (the length's too), for the next step
        branch_out[k] = select_moment_nb(M_rep, any_force, R_plan[k], R, ksp, mode, M)
        for a in range(3):
            moment_out[k, a] = M[a]
        if variable:
            length_force = length_force_nb(along, length, nominal, ksl, any_force, mode)
    return spots.shape[0], IK_OK
