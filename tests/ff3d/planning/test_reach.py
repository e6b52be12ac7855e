"""The reach check of a numeric-IK arm, warm-started from each step's solution, reaches
every pose that the IK solved from the home joints at that pose alone reaches, and a pose
it misses is missed for the same reason (the closed form's check is unchanged: it never
warm-starts)."""

from __future__ import annotations

import numpy as np
import pytest

from ff3d.data import scene_file
from ff3d.kinematics.ik_common import IK_OK
from ff3d.planning import reach
from ff3d.planning.planner import prepare
from ff3d.scene import load_scene


def _flanges_and_home(prep):  # the poses check_reach solves, as it builds them
    scene, path = prep.scene, prep.path
    _, spots, R = path.steps(scene.planner.speed_mps, scene.planner.dt_s)
    T = np.tile(np.eye(4), (len(spots), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = spots - scene.stream.length_m * R[:, :, 2]
    T_flanges = np.ascontiguousarray(T @ np.linalg.inv(scene.robot.T_flange_nozzle))
    return T_flanges, np.asarray(scene.robot.home, dtype=np.float64)


def _each_alone(prep, T_flanges, q_home):
    """Every pose solved by itself, from the home joints (the check's old way)."""
    status = np.zeros(len(T_flanges), dtype=np.int64)
    for i in range(len(T_flanges)):
        s, info = np.zeros(1, dtype=np.int64), np.zeros((1, 3))
        reach.reach_nb(prep.ik.kernel_args(), T_flanges[i : i + 1], q_home, s, info)
        status[i] = s[0]
    return status


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur10e_wall", "case1_ceiling"])
def test_warm_started_reach_reaches_what_the_home_start_reaches(name: str) -> None:
    prep = prepare(load_scene(scene_file(name)))
    assert prep.ik.kind == ("numeric" if name.startswith("ur10e") else "opw")
    T_flanges, q_home = _flanges_and_home(prep)
    together = np.zeros(len(T_flanges), dtype=np.int64)
    reach.reach_nb(prep.ik.kernel_args(), T_flanges, q_home, together, np.zeros((len(T_flanges), 3)))  # fmt: skip
    alone = _each_alone(prep, T_flanges, q_home)
    assert (alone == IK_OK).mean() > 0.5  # a path the arm mostly reaches
    assert np.all(together[alone == IK_OK] == IK_OK)  # every pose reached is reached
    missed = together != IK_OK  # and one it misses is missed for the same reason
    np.testing.assert_array_equal(together[missed], alone[missed])
    if prep.ik.kind == "opw":  # the closed form: the same answer pose by pose
        np.testing.assert_array_equal(together, alone)
