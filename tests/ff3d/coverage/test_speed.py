"""The coat-speed least squares: the box-bounded solver against scipy's, the knots."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear
from scipy.sparse import csr_matrix
from scipy.sparse import random as sparse_random

from ff3d.coverage.speed import _knots, box_least_squares


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_active_set_solver_finds_scipy_s_bounded_optimum(seed: int) -> None:
    """A sparse bounded least-squares problem with bounds active on both sides: the
    active-set solution of its normal equations is scipy's (its objective no larger)."""
    rng = np.random.default_rng(seed)
    A = sparse_random(300, 80, density=0.08, random_state=seed, format="csr") + csr_matrix(np.eye(300, 80))  # fmt: skip
    b = rng.normal(0.0, 3.0, 300)
    lo, hi = -0.5, 0.7
    ref = lsq_linear(A.toarray(), b, bounds=(lo, hi), method="bvls", tol=1e-12).x
    c = box_least_squares((A.T @ A).tocsc(), A.T @ b, lo, hi)
    assert np.all(c >= lo) and np.all(c <= hi)
    assert ((ref <= lo + 1e-9) | (ref >= hi - 1e-9)).sum() > 5  # bounds do bind
    obj = lambda x: float(np.sum((A @ x - b) ** 2))  # noqa: E731
    assert obj(c) <= obj(ref) * (1 + 1e-9)
    np.testing.assert_allclose(c, ref, atol=1e-6)


def test_the_knots_interpolate_each_pass_and_keep_its_smoothing_exact() -> None:
    """Two passes of free steps (7 and 3, apart): knots every 3 steps and at each pass's
    ends; g linear between them; D's squares sum to the step-to-step changes within the
    passes only."""
    free = np.array([1, 1, 1, 1, 1, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    B, D = _knots(free, 3)
    assert B.shape == (10, 3 + 2)  # knots at 0, 3, 6 | 0, 2
    c = np.array([1.0, 2.0, 5.0, -1.0, 1.0])
    g = B @ c
    np.testing.assert_allclose(g, [1, 4 / 3, 5 / 3, 2, 3, 4, 5, -1, 0, 1])
    within = np.r_[np.diff(g[:7]), np.diff(g[7:])]
    assert float(np.sum((D @ c) ** 2)) == pytest.approx(float(np.sum(within**2)))
