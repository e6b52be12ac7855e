"""Stream dynamics: the moment's sign, the spring, and the SO(3) update (eqs 9-14, 18);
the compiled twins the step loop runs."""

from __future__ import annotations

import numpy as np
import pytest

from ff3d.geometry import transforms as tf
from ff3d.planning.stream import (
    BRANCH_REPULSIVE,
    BRANCH_SPRING,
    BRANCH_SUM,
    MOMENT_MODE,
    TRANSFER,
    add_repulsive_moment_nb,
    repulsive_moment,
    select_moment,
    select_moment_nb,
    spring_moment,
    transferred_force,
    update_orientation,
    update_orientation_nb,
)

KM, DT, KSP = 2.0, 0.1, 2.0  # paper section 4


def test_obstacle_on_plus_x_of_the_wrist_moves_it_to_minus_x() -> None:
    spot = np.array([0.0, 0.0, 3.0])
    R = np.eye(3)
    R[:, 2] = [0, 0, 1]  # stream straight up into a ceiling
    nozzle = spot - 0.4 * R[:, 2]
    obstacle = nozzle + [0.05, 0.0, 0.0]  # +x of the wrist end
    F = (nozzle - obstacle) / 0.05 * 20.0  # eq. 8: from the obstacle towards the link
    M = repulsive_moment(nozzle, spot, [F])
    R_next = update_orientation(R, M, KM, DT)
    nozzle_next = spot - 0.4 * R_next[:, 2]
    assert nozzle_next[0] < nozzle[0] - 1e-3
    assert abs(nozzle_next[1] - nozzle[1]) < 1e-12
    # the spot does not move: only the orientation turns about it
    np.testing.assert_allclose(np.linalg.norm(nozzle_next - spot), 0.4, atol=1e-12)
    # the sign written with the stream direction (nozzle -> spot) steers into the obstacle
    wrong = update_orientation(R, np.cross(spot - nozzle, F), KM, DT)
    assert (spot - 0.4 * wrong[:, 2])[0] > nozzle[0]


def test_upper_arm_force_along_the_link_is_dropped() -> None:
    elbow, shoulder = np.array([0.0, 0.0, 0.6]), np.array([0.0, 0.0, 0.3])
    F = np.array([3.0, 0.0, 4.0])
    Fp = transferred_force(F, "perpendicular", elbow, shoulder)
    np.testing.assert_allclose(Fp, [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(transferred_force(F, "direct", elbow, shoulder), F)
    np.testing.assert_allclose(transferred_force(F, "none", elbow, shoulder), 0.0)


def test_spring_brings_a_disturbed_stream_back(rng: np.random.Generator) -> None:
    R_plan = tf.so3_exp([0.2, -0.4, 1.0])
    R = tf.so3_exp([0.35, 0.1, -0.2]) @ R_plan
    err0 = np.linalg.norm(tf.so3_log(R_plan @ R.T))
    errors = []
    for _ in range(600):  # 60 s
        M, branch = select_moment(np.zeros(3), spring_moment(R_plan, R, KSP), any_force=False)
        assert branch == BRANCH_SPRING
        R = update_orientation(R, M, KM, DT)
        errors.append(np.linalg.norm(tf.so3_log(R_plan @ R.T)))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0)  # monotone return, no overshoot
    # each step removes Km * 0.5 * Ksp * dt^2 = 2 % of the error
    assert errors[-1] == pytest.approx(err0 * (1 - KM * 0.5 * KSP * DT * DT) ** 600, rel=1e-6)


def test_eq13_as_printed_would_push_away() -> None:
    R_plan = np.eye(3)
    R = tf.so3_exp([0.1, 0.0, 0.0])
    printed = KSP * tf.so3_log(R @ R_plan.T)  # Ksp (A - T): actual minus planned
    away = update_orientation(R, printed, KM, DT)
    back = update_orientation(R, spring_moment(R_plan, R, KSP), KM, DT)
    assert np.linalg.norm(tf.so3_log(away)) > 0.1 > np.linalg.norm(tf.so3_log(back))


def test_switching_rule() -> None:
    M_rep, M_sp = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert select_moment(M_rep, M_sp, True)[1] == BRANCH_REPULSIVE
    np.testing.assert_allclose(select_moment(M_rep, M_sp, True)[0], M_rep)
    np.testing.assert_allclose(select_moment(M_rep, M_sp, False)[0], M_sp)
    M, b = select_moment(M_rep, M_sp, True, "sum")
    assert b == BRANCH_SUM
    np.testing.assert_allclose(M, [1, 1, 0])


def test_update_has_no_euler_singularity_at_a_horizontal_stream() -> None:
    # stream horizontal (pointing at a wall, +y): Z-Y-X Euler angles are at gimbal lock here
    R = tf.rotation_between([0, 0, 1], [0, 1, 0])
    for M in ([0.3, 0, 0], [0, 0.3, 0], [0, 0, 0.3], [0.2, -0.1, 0.3]):
        R_next = update_orientation(R, np.array(M), KM, DT)
        assert tf.is_rotation(R_next, 1e-12)
        # the rotation is exactly exp of the commanded rotation vector, in any direction
        np.testing.assert_allclose(
            tf.so3_log(R_next @ R.T), KM * 0.5 * np.array(M) * DT * DT, atol=1e-12
        )


@pytest.mark.slow
def test_compiled_twins_equal_the_plain_functions(rng: np.random.Generator) -> None:
    for _ in range(50):
        R_plan = tf.so3_exp(rng.normal(size=3))
        R = tf.so3_exp(rng.normal(size=3) * 0.2) @ R_plan
        M_rep = rng.normal(size=3)
        M_sp = spring_moment(R_plan, R, KSP)
        for mode in ("switch", "sum"):
            for any_force in (False, True):
                M = np.empty(3)
                branch = select_moment_nb(M_rep, any_force, R_plan, R, KSP, MOMENT_MODE[mode], M)
                M_ref, b_ref = select_moment(M_rep, M_sp, any_force, mode)
                assert branch == b_ref
                np.testing.assert_allclose(M, M_ref, atol=1e-12)
        dR = tf.so3_exp(rng.normal(size=3) * 0.01)
        np.testing.assert_allclose(
            update_orientation_nb(R, M_rep, KM, DT, dR),
            update_orientation(R, M_rep, KM, DT, dR),
            atol=1e-12,
        )
        spot, nozzle = rng.normal(size=3), rng.normal(size=3)
        P1, P2, F = nozzle, nozzle + rng.normal(size=3), rng.normal(size=3)
        for name, code in TRANSFER.items():
            M = np.full(3, 0.5)
            turns = add_repulsive_moment_nb(F, code, P1, P2, nozzle, spot, M)
            assert turns == (name != "none")
            extra = repulsive_moment(nozzle, spot, [transferred_force(F, name, P1, P2)])
            np.testing.assert_allclose(M, 0.5 + extra, atol=1e-12)


@pytest.mark.slow
def test_damped_twins_equal_the_plain_functions(rng: np.random.Generator) -> None:
    from ff3d.planning.stream import (
        damped_update,
        damped_update_nb,
        length_force,
        length_force_nb,
        length_push,
        length_push_nb,
        update_length,
        update_length_nb,
    )

    for _ in range(50):
        R = tf.so3_exp(rng.normal(size=3))
        w, M = rng.normal(size=3), rng.normal(size=3)
        dR = tf.so3_exp(rng.normal(size=3) * 0.01)
        kd = float(rng.uniform(0, 20))
        R_ref, w_ref = damped_update(R, w, M, KM, kd, DT, dR)
        w_nb = w.copy()
        np.testing.assert_allclose(damped_update_nb(R, w_nb, M, KM, kd, DT, dR), R_ref, atol=1e-12)
        np.testing.assert_allclose(w_nb, w_ref, atol=1e-12)
        F, P1, P2, pt = rng.normal(size=(4, 3))
        cx = float(rng.uniform(1.0, 1.2))
        for stream in (True, False):
            np.testing.assert_allclose(
                length_push_nb(F, P1, P2, pt, cx, R, stream),
                length_push(F, P1, P2, pt, cx, R[:, 2], stream),
                atol=1e-12,
            )
        along, L = float(rng.normal()), float(rng.uniform(0.3, 0.5))
        for mode, code in MOMENT_MODE.items():
            for any_force in (False, True):
                f = length_force(along, L, 0.4, KSP, any_force, mode)
                assert length_force_nb(along, L, 0.4, KSP, any_force, code) == pytest.approx(f)
                got = update_length_nb(L, 0.1, f, KM, kd, DT, 0.3, 0.5, 0.4, code)
                np.testing.assert_allclose(
                    got, update_length(L, 0.1, f, KM, kd, DT, 0.3, 0.5, 0.4, mode), atol=1e-15
                )


def test_the_damper_turns_the_spring_into_a_damped_oscillator() -> None:
    from ff3d.planning.stream import damped_update

    R_plan = np.eye(3)
    errors = {}
    for kd in (0.5, 6.0):
        R, w = tf.so3_exp([0.2, 0.0, 0.0]), np.zeros(3)
        e = []
        for _ in range(400):
            M, _ = select_moment(np.zeros(3), spring_moment(R_plan, R, KSP), False, "damped")
            R, w = damped_update(R, w, M, KM, kd, DT)
            e.append(tf.so3_log(R)[0])
        errors[kd] = np.array(e)
    # light damping overshoots (the stream swings through its plan), the default's does
    # not, and both come back
    assert errors[0.5].min() < -0.05
    assert errors[6.0].min() > -1e-9 and np.all(np.diff(errors[6.0]) <= 1e-12)
    assert abs(errors[0.5][-1]) < 0.01 and abs(errors[6.0][-1]) < 0.02


def test_the_stretch_takes_the_steps_of_the_orientation() -> None:
    from ff3d.planning.stream import length_force, update_length

    # eq. 18's step on the stretch: Km 0.5 F dt^2 of the nominal length, held in range
    L, rate = update_length(0.4, 0.0, 5.0, KM, 6.0, DT, 0.3, 0.5, 0.4, "switch")
    assert (L, rate) == (pytest.approx(0.4 + 0.4 * KM * 0.5 * 5.0 * DT * DT), 0.0)
    assert update_length(0.49, 0.0, 1e3, KM, 6.0, DT, 0.3, 0.5, 0.4, "sum") == (0.5, 0.0)
    assert update_length(0.31, 2.0, -1e3, KM, 6.0, DT, 0.3, 0.5, 0.4, "damped") == (0.3, 0.0)
    # the spring pulls back to nominal; in switch mode only while no force acts
    assert length_force(0.0, 0.44, 0.4, KSP, False) == pytest.approx(-KSP * 0.1)
    assert length_force(3.0, 0.44, 0.4, KSP, True) == pytest.approx(0.4 * 3.0)
    assert length_force(3.0, 0.44, 0.4, KSP, True, "sum") == pytest.approx(1.2 - 0.2)
