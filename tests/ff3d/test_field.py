"""The corrected force law (eq. 7), Cx (eq. 6) and the drawable ellipsoids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ff3d.field import cx_of_points, ellipsoid, force_magnitude, force_magnitude_nb, printed_eq7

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
    # the stream (L = 0.4 m): D_min 28 mm thick, D_max 53 mm (METHOD.md)
    assert ellipsoid([0, 0, 0], [0, 0, 0.4], 1.01).semi_axes[1] == pytest.approx(0.0284, abs=1e-4)
    assert ellipsoid([0, 0, 0], [0, 0, 0.4], 1.035).semi_axes[1] == pytest.approx(0.0533, abs=1e-4)
