"""The compiled step loop of :func:`ff3d.planner.plan` (private: the planner builds its
arguments and reads its outputs).

The arguments come in tuples, each laid out, built and taken apart by the module that
owns it: the chain (:meth:`ff3d.robot.Robot.kernel_args`), the IK
(:meth:`ff3d.ik.IKSolver.kernel_args`), the obstacles
(:meth:`ff3d.geometry.ObstacleSet.kernel_args`), the protected links
(:func:`ff3d.field.kernel_fields`), and here the stream's scalars
(:func:`dynamics_args`) and the output arrays (:func:`new_outputs`).

Speed: a tuple of arrays costs a reference count per array wherever a function takes it,
so :func:`run_steps_nb` takes its own tuples apart once, before the loop; the functions
it calls per field (and their helpers down to the min-Cx walk) are inlined into it
(``inline="always"``), which keeps the loop as fast as the single function it was.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from ff3d.field import field_foci_nb, field_force_nb
from ff3d.geometry import STACK_SIZE
from ff3d.ik import IK_OK, ik_nearest_nb
from ff3d.robot import fk_chain_nb
from ff3d.stream import (
    MOMENT_MODE,
    add_repulsive_moment_nb,
    select_moment_nb,
    update_orientation_nb,
)

if TYPE_CHECKING:
    from ff3d.scene import Scene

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
    "info",  # (3,) the IK's detail on failure (ff3d.ik.ik_all_nb)
)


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
    )


def dynamics_args(scene: Scene) -> tuple[float, float, float, float, float, int, bool]:
    """The stream's scalars: ``(stream length (m), spot margin (m), dt (s), Km, Ksp, moment
    mode (:data:`ff3d.stream.MOMENT_MODE`), fields on)``."""
    cfg = scene.planner
    return (
        float(scene.stream.length_m),
        float(scene.stream.spot_margin_m),
        float(cfg.dt_s),
        float(cfg.km),
        float(cfg.ksp),
        MOMENT_MODE[cfg.moment_mode],
        bool(cfg.fields),
    )


@nb.njit(cache=True, inline="always")
def _nozzle_and_flange(
    R, spot, stream_len, T_nozzle_flange, T_nozzle, T_flange
):  # pragma: no cover
    """Eq. 20: the nozzle ``stream_len`` back from the spot along the stream, and the
    flange that holds it, into ``T_nozzle`` and ``T_flange``."""
    for r in range(3):
        for c in range(3):
            T_nozzle[r, c] = R[r, c]
        T_nozzle[r, 3] = spot[r] - stream_len * R[r, 2]
    T_nozzle[3, 3] = 1.0
    T_flange[:, :] = T_nozzle @ T_nozzle_flange


@nb.njit(cache=True)
def run_steps_nb(
    kin, ik_args, obstacles, fields, dynamics, T_nozzle_flange, spots, R_plan, q_home, outputs
):  # pragma: no cover - compiled
    """The step loop over ``spots`` (T, 3) and the planned orientations ``R_plan`` (T, 3,
    3), from the joints ``q_home``, the nozzle held by the flange at ``T_nozzle_flange``.
    Returns ``(steps done, IK status)``; on failure ``outputs``' info holds the IK's
    detail (see :func:`ff3d.ik.ik_all_nb`) and its R the orientation not reached.

    The tuples are taken apart here, once; per step and per field the helpers get plain
    arrays and scalars (and the obstacles, for the min-Cx query).
    """
    stream_len, spot_margin, dt, km, ksp, mode, fields_on = dynamics
    link, p1, p2, kf, kp, er_fixed, speed_mode, er_floor, v_max, transfer = fields
    q_out, R_out, nozzle_out, foci_out, cx_out, er_out = outputs[:6]
    force_out, point_out, obs_out, moment_out, branch_out, info = outputs[6:]
    Ts = np.empty((kin[1].shape[0], 4, 4))
    T_nozzle = np.zeros((4, 4))
    T_flange = np.zeros((4, 4))
    R = R_plan[0].copy()
    q = q_home.copy()
    q_new = np.empty(6)
    M = np.zeros(3)
    M_rep = np.zeros(3)
    P1, P2, pt, Fv = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    prev_p1 = np.zeros((link.shape[0], 3))
    hints = np.full((link.shape[0], 2), -1, dtype=np.int64)  # last step's best triangles
    stack = np.empty(STACK_SIZE + obstacles[0].shape[0], dtype=np.int64)
    for k in range(spots.shape[0]):
        spot = spots[k]
        if k > 0:  # eq. 18, after the plan's own rotation over the step
            R = update_orientation_nb(R, M, km, dt, R_plan[k] @ R_plan[k - 1].T)
        _nozzle_and_flange(R, spot, stream_len, T_nozzle_flange, T_nozzle, T_flange)
        status = ik_nearest_nb(ik_args, T_flange, q, True, q_new, info)
        if status != IK_OK:
            R_out[k] = R
            return k, status
        q[:] = q_new
        fk_chain_nb(kin, q, Ts)
        q_out[k] = q
        R_out[k] = R
        for a in range(3):
            nozzle_out[k, a] = T_nozzle[a, 3]
        M_rep[:] = 0.0
        any_force = False
        for f in range(link.shape[0]):  # each link's field (eqs 6-8) and moment (eqs 9-12)
            field_foci_nb(link, p1, p2, f, Ts, T_nozzle, spot, spot_margin, P1, P2)
            law = (kf[f], kp[f], er_fixed[f], speed_mode[f], er_floor[f], v_max[f])
            cx, er, o, pushes = field_force_nb(
                P1, P2, law, prev_p1, k > 0, dt, fields_on, obstacles, hints, f, stack, pt, Fv
            )
            if pushes and add_repulsive_moment_nb(
                Fv, transfer[f], P1, P2, T_nozzle[:3, 3], spot, M_rep
            ):
                any_force = True
            for a in range(3):
                foci_out[k, f, 0, a] = P1[a]
                foci_out[k, f, 1, a] = P2[a]
                force_out[k, f, a] = Fv[a]
                point_out[k, f, a] = pt[a]
                prev_p1[f, a] = P1[a]
            cx_out[k, f] = cx
            er_out[k, f] = er
            obs_out[k, f] = o
        # eqs 13-14: the spring or the repulsion, for the next step
        branch_out[k] = select_moment_nb(M_rep, any_force, R_plan[k], R, ksp, mode, M)
        moment_out[k] = M
    return spots.shape[0], IK_OK
