"""The reach kernel answers what it answered before it was rewritten for speed: on the
girder bay, every pinned candidate base's verdict per target point (reached or why not),
its pose score, the stream direction and roll it reached with, and each patch's roll,
exactly as the stored reference (tests/ff3d/stations/reach_reference.py wrote it from the
code before the rewrite)."""

from __future__ import annotations

import numpy as np
import pytest

from ff3d.stations.reach import REACHED
from tests.ff3d.stations.reach_reference import ARRAYS, REFERENCE, study_girder


@pytest.mark.slow
def test_girder_study_matches_reference() -> None:
    with np.load(REFERENCE) as z:
        want = {k: z[k] for k in z.files}
    got = study_girder()
    reached = want["code"] == REACHED
    assert 0.1 < reached.mean() < 0.9  # a study that reaches some and misses some
    for a in ARRAYS:
        assert got[a].shape == want[a].shape, a
        np.testing.assert_array_equal(got[a], want[a], err_msg=a)
