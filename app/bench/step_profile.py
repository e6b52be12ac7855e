"""Where a step of the planner goes: case 1's step loop taken apart (``ff3d bench``'s
"step loop" rows, ``python benchmarks/bench_step_profile.py``).

The step loop is one compiled function, so no sampling profiler sees into it. Each part is
timed here instead by a compiled loop of its own that does that part's work, with the
step loop's own functions, over the steps of case 1's plan (their states recorded by the
plan): the stream's turn (eq. 18 and the eq. 13-14 moment), the nozzle pose and the IK,
FK, and the fields (every protected link's foci, min-Cx query, force and moment). What
the whole loop takes beyond their sum is the loop's own bookkeeping (the per-step output
rows); what :func:`ff3d.planning.planner.plan_path` takes beyond the loop is Python (the
path's samples, the kernels' arguments, the outputs, the trajectory).
"""

from __future__ import annotations

import time
from typing import Any

import numba as nb
import numpy as np

from ff3d._compile import key_on_sources
from ff3d.geometry.focal import STACK_SIZE, focal_work
from ff3d.geometry.transforms import mat3_mul_bt_into_nb
from ff3d.kinematics.ik import ik_nearest_nb
from ff3d.kinematics.robot import fk_chain_nb
from ff3d.planning.field import field_foci_nb, field_force_nb
from ff3d.planning.step import dynamics_args, nozzle_and_flange_nb
from ff3d.planning.stream import (
    BRANCH_REPULSIVE,
    add_repulsive_moment_nb,
    select_moment_nb,
    update_orientation_into_nb,
)

# this module's kernels inline the step loop's: keyed on every kernel source (ff3d._compile)
key_on_sources(__file__)

#: The step time ff3d aims at for case 1, µs (set on the developers' machine: compare the
#: IK reference printed beside it to carry it to another).
TARGET_STEP_US = 10.0
#: The exact check of case 1's plan aimed at, ms.
TARGET_CHECK_MS = 25.0
#: The parts, in the order of a step.
PARTS = ("orientation", "ik", "fk", "fields", "loop_rest", "python")


@nb.njit(cache=True)
def _orientation_nb(R_stream, R_plan, moment, branch, km, ksp, mode, dt):  # pragma: no cover
    """Eq. 18 from each step's state to the next, and the moment that acts (eqs 13-14)."""
    dR = np.empty((3, 3))
    turn = np.empty((2, 3, 3))
    R_next = np.empty((3, 3))
    M = np.empty(3)
    total = 0.0
    for k in range(1, R_stream.shape[0]):
        mat3_mul_bt_into_nb(R_plan[k], R_plan[k - 1], dR)
        update_orientation_into_nb(R_stream[k - 1], moment[k - 1], km, dt, dR, turn, R_next)
        any_force = branch[k] == BRANCH_REPULSIVE
        select_moment_nb(moment[k], any_force, R_plan[k], R_next, ksp, mode, M)
        total += R_next[0, 0] + M[0]
    return total


@nb.njit(cache=True)
def _ik_nb(ik_args, R_stream, spots, lengths, T_nozzle_flange, joints):  # pragma: no cover
    """The nozzle and flange poses (eq. 20) and the IK nearest to the last step's joints."""
    T_nozzle = np.zeros((4, 4))
    T_flange = np.zeros((4, 4))
    q = np.empty(6)
    info = np.zeros(3)
    total = 0
    for k in range(1, R_stream.shape[0]):
        nozzle_and_flange_nb(R_stream[k], spots[k], lengths[k], T_nozzle_flange, T_nozzle, T_flange)
        total += ik_nearest_nb(ik_args, T_flange, joints[k - 1], np.bool_(True), q, info)
    return total


@nb.njit(cache=True)
def _fk_nb(kin, joints):  # pragma: no cover - compiled
    """FK of every step's joints, one step at a time as the loop makes it."""
    Ts = np.empty((kin[1].shape[0], 4, 4))
    total = 0.0
    for k in range(joints.shape[0]):
        fk_chain_nb(kin, joints[k], Ts)
        total += Ts[-1, 0, 3]
    return total


@nb.njit(cache=True)
def _fields_nb(
    Ts_all, nozzles, R_stream, spots, obstacles, fields, spot_margin, dt
):  # pragma: no cover
    """Every protected link's foci, min-Cx query (warm-started as in the loop), force and
    moment about the spot, at each step's recorded link poses ``Ts_all`` (T, n, 4, 4)."""
    link, p1, p2, kf, kp, er_fixed, speed_mode, er_floor, v_max, transfer = fields
    n_f = link.shape[0]
    hints = np.full((n_f, 2), -1, dtype=np.int64)
    prev_p1 = np.zeros((n_f, 3))
    stack = np.empty(STACK_SIZE + obstacles[0].shape[0], dtype=np.int64)
    work = focal_work(obstacles[0].shape[0])
    T_nozzle = np.zeros((4, 4))
    P1, P2, pt, Fv, M = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.zeros(3)
    total = 0.0
    for k in range(spots.shape[0]):
        for r in range(3):
            for c in range(3):
                T_nozzle[r, c] = R_stream[k, r, c]
            T_nozzle[r, 3] = nozzles[k, r]
        for f in range(n_f):
            field_foci_nb(link, p1, p2, f, Ts_all[k], T_nozzle, spots[k], spot_margin, P1, P2)
            law = (kf[f], kp[f], er_fixed[f], speed_mode[f], er_floor[f], v_max[f])
            cx, _, _, pushes = field_force_nb(
                P1, P2, law, prev_p1, k > 0, dt, True, obstacles, hints, f, stack, work, pt, Fv
            )
            if pushes:
                add_repulsive_moment_nb(Fv, transfer[f], P1, P2, nozzles[k], spots[k], M)
            for a in range(3):
                prev_p1[f, a] = P1[a]
            total += cx
    return total + M[0]


def _per_step_us(fn: Any, steps: int, repeats: int) -> float:
    """Median µs per step of ``fn()`` in the CPU time of this thread (one warm-up call
    first: it may load or compile). CPU time, not wall-clock: on a shared machine the
    time a part waits for a core is not the part's."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.thread_time()
        fn()
        times.append(time.thread_time() - t)
    return float(np.median(times)) / steps * 1e6


def profile_step(scene_name: str = "case1_ceiling", repeats: int = 15) -> dict[str, Any]:
    """CPU µs per step of each of :data:`PARTS` of ``scene_name``'s plan, the whole loop
    (``loop``), the whole plan (``plan``, :func:`~ff3d.planning.planner.plan_path` with the
    scene prepared) and the steps."""
    from ff3d.data import scene_file
    from ff3d.pipeline.plan import plan
    from ff3d.planning import planner
    from ff3d.planning.step import new_outputs
    from ff3d.scene import load_scene

    scene = load_scene(scene_file(scene_name))
    prep = planner.prepare(scene)
    traj = plan(scene, prepared=prep)
    T = traj.n_steps
    args = planner._kernel_args(prep)
    spots, R_plan = np.ascontiguousarray(traj.spot), np.ascontiguousarray(traj.R_planned)
    R, q = np.ascontiguousarray(traj.R_stream), np.ascontiguousarray(traj.joints)
    outs = new_outputs(T, len(scene.fields))
    _, margin, dt, km, ksp, mode = dynamics_args(scene)[:6]
    Ts_all = prep.robot.fk(q)
    loop: Any = planner.run_steps_nb
    nozzle, lengths = np.ascontiguousarray(traj.nozzle), np.ascontiguousarray(traj.stream_length)
    out = {
        "steps": T,
        "plan": _per_step_us(lambda: plan(scene, prepared=prep), T, repeats),
        "loop": _per_step_us(lambda: loop(*args[:-1], spots, R_plan, args[-1], outs), T, repeats),
        "orientation": _per_step_us(
            lambda: _orientation_nb(R, R_plan, traj.moment, traj.branch, km, ksp, mode, dt),
            T, repeats,
        ),
        "ik": _per_step_us(lambda: _ik_nb(args[1], R, spots, lengths, args[6], q), T, repeats),
        "fk": _per_step_us(lambda: _fk_nb(args[0], q), T, repeats),
        "fields": _per_step_us(
            lambda: _fields_nb(Ts_all, nozzle, R, spots, args[2], args[3], margin, dt),
            T, repeats,
        ),
    }  # fmt: skip
    parts = out["orientation"] + out["ik"] + out["fk"] + out["fields"]
    out["loop_rest"] = out["loop"] - parts
    out["python"] = out["plan"] - out["loop"]
    return out


def bench_step_loop(repeats: int) -> dict[str, Any]:
    """Case 1's step profile, its exact check (wall-clock and CPU ms) and the IK reference,
    with the targets."""
    from app.bench.engine import bench_kinematics, median_time
    from ff3d.data import scene_file
    from ff3d.pipeline.plan import plan
    from ff3d.planning.planner import prepare
    from ff3d.scene import load_scene
    from ff3d.verification.check import verify

    prof = profile_step("case1_ceiling", repeats)
    scene = load_scene(scene_file("case1_ceiling"))
    prep = prepare(scene)
    traj = plan(scene, prepared=prep)
    check_ms = median_time(lambda: verify(traj, prep), repeats) * 1e3
    check_cpu_ms = _per_step_us(lambda: verify(traj, prep), 1, repeats) * 1e-3
    ik_us = bench_kinematics(repeats)["ik_us_median"]
    return {
        "profile_us": prof,
        "check_ms": check_ms,
        "check_cpu_ms": check_cpu_ms,
        "ik_us": ik_us,
        "step_vs_target": prof["plan"] / TARGET_STEP_US,
        "check_vs_target": check_cpu_ms / TARGET_CHECK_MS,
    }


def lines(r: dict[str, Any]) -> list[str]:
    """The printed rows of :func:`bench_step_loop`."""
    p = r["profile_us"]
    parts = "  ".join(f"{k} {p[k]:.2f}" for k in PARTS)
    return [
        f"step loop (case 1, {p['steps']} steps): {p['plan']:.2f} us/step "
        f"(target {TARGET_STEP_US:g}: x{r['step_vs_target']:.2f}), the compiled loop "
        f"{p['loop']:.2f} (CPU time); exact check {r['check_ms']:.1f} ms wall, "
        f"{r['check_cpu_ms']:.1f} ms CPU (target {TARGET_CHECK_MS:g}: x{r['check_vs_target']:.2f}); "
        f"IK from Python {r['ik_us']:.2f} us (the reference)",
        f"  CPU us/step by part: {parts}",
    ]
