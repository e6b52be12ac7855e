"""The compiled step loop plans what it planned before it was rewritten for speed: the
paper's three cases, the corner in the damped mode and the variable stream, every
per-step array within 1e-12 of the stored reference (tests/ff3d/planning/step_reference.py
wrote it from the code before the rewrite)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ff3d.planning.step_reference import ARRAYS, CASES, REFERENCE, plan_case

ATOL = 1e-12  # absolute, in the arrays' SI units (rad, m, N, N m); integers exactly


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
def test_plan_matches_reference(name: str, reference: dict[str, np.ndarray]) -> None:
    got = plan_case(name)
    assert len(got["joints"]) > 500  # a whole plan, not one that stopped early
    for a in ARRAYS:
        want = reference[f"{name}/{a}"]
        assert got[a].shape == want.shape, (name, a)
        if np.issubdtype(want.dtype, np.integer):
            np.testing.assert_array_equal(got[a], want, err_msg=f"{name}: {a}")
        else:
            np.testing.assert_allclose(got[a], want, rtol=0.0, atol=ATOL, err_msg=f"{name}: {a}")
