"""The corrected force law (eq. 7), Cx (eq. 6), the compiled field of one link and the
drawable ellipsoids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ff3d.data import scene_file
from ff3d.geometry.bvh import STACK_SIZE
from ff3d.planning.field import (
    STREAM_LINK,
    cx_of_points,
    ellipsoid,
    field_force_nb,
    force_magnitude,
    force_magnitude_nb,
    kernel_fields,
    printed_eq7,
)
from ff3d.planning.planner import prepare
from ff3d.planning.stream import TRANSFER
from ff3d.scene import load_scene

PAPER = [(50.0, 1.01, 0.025), (20.0, 1.1, 0.15)]  # (Kf, Kp, Er), section 4


@pytest.mark.parametrize(("kf", "kp", "er"), PAPER)
def test_force_law_landmarks(kf: float, kp: float, er: float) -> None:
    assert force_magnitude(kp, kf, kp, er) == pytest.approx(kf, abs=1e-12)  # at D_min
    assert force_magnitude(kp - 0.005, kf, kp, er) == pytest.approx(kf, abs=1e-12)  # inside
    assert force_magnitude(kp + 0.5 * er, kf, kp, er) == pytest.approx(
        kf / 2, abs=1e-12
    )  # mid-shell
    assert force_magnitude(kp + er, kf, kp, er) == 0.0  # at D_max
    assert force_magnitude(kp + 3 * er, kf, kp, er) == 0.0  # beyond
    for cx in np.linspace(kp - 0.1, kp + 1.5 * er, 301):
        assert force_magnitude_nb(cx, kf, kp, er) == pytest.approx(
            float(force_magnitude(cx, kf, kp, er)), abs=1e-12
        )


@pytest.mark.slow
@given(
    kf=st.floats(0.1, 100.0),
    kp=st.floats(1.001, 3.0),
    er=st.floats(0.005, 1.0),
    a=st.floats(0.0, 1.0),
    b=st.floats(0.0, 1.0),
)
@settings(max_examples=500, deadline=None)
def test_force_law_is_monotone_and_bounded(
    kf: float, kp: float, er: float, a: float, b: float
) -> None:
    lo, hi = sorted((a, b))
    c1, c2 = kp - 0.2 * er + 1.4 * er * lo, kp - 0.2 * er + 1.4 * er * hi
    f1, f2 = float(force_magnitude(c1, kf, kp, er)), float(force_magnitude(c2, kf, kp, er))
    assert 0.0 <= f2 <= f1 <= kf + 1e-9


@pytest.mark.parametrize(("kf", "kp", "er"), PAPER)
def test_force_law_is_continuous(kf: float, kp: float, er: float) -> None:
    cx = np.linspace(kp - er, kp + 2 * er, 200_001)
    f = force_magnitude(cx, kf, kp, er)
    # the steepest slope of the rescaled sigmoid is 2.5 Kf / Er / 0.9866: no jumps
    assert np.abs(np.diff(f)).max() <= 2.6 * kf / er * (cx[1] - cx[0])


def test_printed_eq7_is_not_what_runs() -> None:
    kf, kp, er = PAPER[0]
    far = kp + 10 * er
    # as printed, the "repulsion" grows with distance towards Kf^2
    assert printed_eq7(far, kf, kp, er) == pytest.approx(kf * kf, rel=1e-6)
    assert printed_eq7(kp, kf, kp, er) < printed_eq7(far, kf, kp, er)
    assert force_magnitude(far, kf, kp, er) == 0.0
    assert force_magnitude(kp, kf, kp, er) == kf


def test_ellipsoid_geometry_matches_cx_levels(rng: np.random.Generator) -> None:
    P1, P2 = np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.1, 0.5])
    L = np.linalg.norm(P2 - P1)
    for K in (1.01, 1.1, 1.25):
        e = ellipsoid(P1, P2, K)
        assert e.semi_axes[0] == pytest.approx(K * L / 2)
        assert e.semi_axes[1] == pytest.approx(L / 2 * np.sqrt(K * K - 1))
        np.testing.assert_allclose(e.R.T @ e.R, np.eye(3), atol=1e-12)
        # points on the drawn ellipsoid have Cx = K
        u = rng.normal(size=(200, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        surface = e.centre + (u * e.semi_axes) @ e.R.T
        np.testing.assert_allclose(cx_of_points(surface, P1, P2), K, atol=1e-12)
    # the stream (L = 0.4 m): D_min 28 mm thick, D_max 53 mm (docs/method-decisions.md)
    assert ellipsoid([0, 0, 0], [0, 0, 0.4], 1.01).semi_axes[1] == pytest.approx(0.0284, abs=1e-4)
    assert ellipsoid([0, 0, 0], [0, 0, 0.4], 1.035).semi_axes[1] == pytest.approx(0.0533, abs=1e-4)


def _field(obstacles, P1, P2, law, prev=None, on=True, hint=(-1, -1)):
    """field_force_nb for one link, returning (cx, er, obstacle, pushes, point, force)."""
    hints = np.array([hint], dtype=np.int64)
    prev_P1 = np.zeros((1, 3)) if prev is None else np.array([prev], dtype=np.float64)
    point, force = np.empty(3), np.empty(3)
    stack = np.empty(STACK_SIZE + len(obstacles), dtype=np.int64)
    P1, P2 = np.asarray(P1, dtype=np.float64), np.asarray(P2, dtype=np.float64)
    cx, er, o, pushes = field_force_nb(
        P1, P2, law, prev_P1, prev is not None, 0.1, on, obstacles.kernel_args(), hints, 0,
        stack, obstacles.work(), point, force,
    )  # fmt: skip
    assert hints[0, 0] == o  # the warm start follows the query
    return cx, er, o, pushes, point, force


@pytest.mark.slow  # the field kernel called from Python: its own specialisation compiled once
def test_compiled_field_is_the_query_the_law_and_eq8(rng: np.random.Generator) -> None:
    prep = prepare(load_scene(scene_file("case1_ceiling")))
    obstacles = prep.geometry.obstacles
    kf, kp, er = 20.0, 1.1, 0.15
    law = (kf, kp, er, False, 0.01, 0.5)
    pushed = 0
    for _ in range(200):
        P1 = rng.uniform([-0.5, -0.8, 2.4], [0.8, 0.8, 3.0])
        P2 = P1 + rng.normal(size=3) * 0.15
        cx, e, o, pushes, point, force = _field(obstacles, P1, P2, law)
        val, p_ref, o_ref = obstacles.min_focal_sum(P1, P2)
        assert o == o_ref and cx == pytest.approx(val / np.linalg.norm(P2 - P1), rel=1e-12)
        np.testing.assert_allclose(point, p_ref, atol=1e-12)
        assert e == er
        mag = float(force_magnitude(cx, kf, kp, er))
        # eq. 8: from the obstacle point towards P1, the corrected eq. 7's magnitude
        expected = (P1 - point) / np.linalg.norm(P1 - point) * mag
        np.testing.assert_allclose(force, expected, atol=1e-12)
        assert pushes == (mag > 0)
        pushed += pushes
        # the fields off: the same query, no force
        _, _, o_off, pushes_off, _, force_off = _field(obstacles, P1, P2, law, on=False)
        assert o_off == o and not pushes_off and not force_off.any()
        # a warm start from any triangle gives the same answer
        again = _field(obstacles, P1, P2, law, hint=(o, int(rng.integers(0, 12))))
        assert again[0] == cx and again[2] == o
    assert 0 < pushed < 200


def test_compiled_field_speed_scaled_er() -> None:
    obstacles = prepare(load_scene(scene_file("case1_ceiling"))).geometry.obstacles
    P1, P2 = np.array([0.3, 0.0, 2.9]), np.array([0.3, 0.0, 2.6])
    law = (20.0, 1.1, 0.15, True, 0.02, 0.1)  # Er = max(0.02, min(1, |v| / 0.1)), eq. 5
    assert _field(obstacles, P1, P2, law)[1] == 0.02  # no previous step: speed 0
    assert _field(obstacles, P1, P2, law, prev=P1 - [0.003, 0.004, 0.0])[1] == pytest.approx(0.5)
    assert _field(obstacles, P1, P2, law, prev=P1 - [0.0, 0.0, 0.5])[1] == 1.0


def test_kernel_fields_lay_out_the_scene_fields() -> None:
    prep = prepare(load_scene(scene_file("case1_ceiling")))
    fs = prep.scene.fields
    link, p1, p2, kf, kp, er, speed, er_floor, v_max, transfer = kernel_fields(fs, prep.field_link)
    assert list(link) == list(prep.field_link)
    assert [f.link == "stream" for f in fs] == list(link == STREAM_LINK)
    np.testing.assert_array_equal(p1, [f.p1 for f in fs])
    np.testing.assert_array_equal(p2, [f.p2 for f in fs])
    assert list(kf) == [f.kf for f in fs] and list(kp) == [f.kp for f in fs]
    assert list(er) == [f.er for f in fs] and list(er_floor) == [f.er_floor for f in fs]
    assert list(speed) == [f.er_mode == "speed" for f in fs] and speed.dtype == np.bool_
    assert list(v_max) == [f.v_max_mps for f in fs]
    assert list(transfer) == [TRANSFER[f.transfer] for f in fs] and transfer.dtype == np.int64
    empty = kernel_fields((), np.zeros(0, dtype=np.int64))
    assert [a.shape[0] for a in empty] == [0] * 10 and empty[1].shape == (0, 3)
