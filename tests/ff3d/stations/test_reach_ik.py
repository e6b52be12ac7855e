"""The reach kernel's closed-form IK (:func:`ff3d.stations.reach._opw_all`, its constants in
one array) answers as :func:`ff3d.kinematics.ik.ik_all_nb` does, bit for bit: status,
which solutions are valid, the solutions, and the out-of-reach and joint-limit details;
on reachable, out-of-reach and joint-limited flange poses of every shipped OPW arm."""

from __future__ import annotations

import numpy as np
import pytest

from ff3d.data import robot_urdf
from ff3d.kinematics.ik import IKSolver, ik_all_nb
from ff3d.kinematics.robot import load_robot
from ff3d.stations.reach import _opw_all, opw_table


def _poses(robot, rng: np.random.Generator, n: int) -> np.ndarray:
    """Flange poses: in-limit configurations, the same pushed out of reach, and ones past
    the joint limits (n of each)."""
    inside = robot.fk(robot.random_configurations(n, rng))[:, -1]
    far = inside.copy()
    far[:, :3, 3] *= rng.uniform(1.5, 3.0, size=(n, 1))
    span = robot.upper - robot.lower
    q = robot.lower + rng.uniform(-0.3, 1.3, size=(n, 6)) * span
    past = robot.fk(q)[:, -1]
    return np.ascontiguousarray(np.concatenate([inside, far, past]))


@pytest.mark.parametrize("name", ["abb_irb4600_60_205", "kuka_kr6r700sixx", "denso_vs6577"])
def test_opw_all_matches_ik_all(name: str) -> None:
    robot = load_robot(robot_urdf(name)).with_base_pose(np.eye(4))
    ik = IKSolver(robot)
    args = ik.kernel_args()
    if args[0] != 0:
        pytest.skip(f"{name} is not an OPW arm")
    tab = opw_table(args)
    mid = 0.5 * (robot.lower + robot.upper)
    scr = (np.empty((3, 3)), np.empty(3), np.empty(6), np.empty((8, 6)), np.empty(8, np.bool_), np.empty((4, 4)))  # fmt: skip
    statuses = set()
    for T in _poses(robot, np.random.default_rng(3), 300):
        o1, v1, i1 = np.zeros((8, 6)), np.zeros(8, np.bool_), np.zeros(3)
        o2, v2, i2 = np.zeros((8, 6)), np.zeros(8, np.bool_), np.zeros(3)
        s1 = ik_all_nb(args, T, mid, False, o1, v1, i1)
        s2 = _opw_all(tab, T, o2, v2, i2, scr)
        statuses.add(s1)
        assert s1 == s2
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(o1[v1], o2[v2])
        np.testing.assert_array_equal(i1, i2)
    assert len(statuses) >= 3  # reached, out of reach and joint-limited poses were tried


@pytest.mark.slow
def test_an_arm_that_is_not_opw_is_studied_by_the_numeric_ik() -> None:
    """The kernel's other branch (the numeric IK's one solution): a UR10e before the wall
    reaches targets, each with the nozzle the stream's length from its point."""
    from ff3d.scene import scene_from_dict
    from ff3d.scene.robot_setup import setup_robot
    from ff3d.stations.place import place
    from ff3d.stations.reach import REACHED
    from tests.ff3d.stations.test_reach_place_cover import wall_doc

    doc = wall_doc()
    doc["robot"]["urdf"] = "ur10e"
    scene = scene_from_dict(doc)
    robot = setup_robot(scene.robot).with_base_pose(np.eye(4))
    assert IKSolver(robot).kernel_args()[0] != 0  # not OPW
    r = place(scene)
    reached = np.argwhere(r.study.code == REACHED)
    assert len(reached) > 0
    T_fn = np.asarray(scene.robot.T_flange_nozzle)
    for c, i in reached[:: max(1, len(reached) // 25)]:
        T_wf = r.candidates.poses[c] @ robot.fk(r.study.q[c, i].astype(np.float64)[None])[0, -1]
        nozzle = (T_wf @ T_fn)[:3, 3]
        gap = np.linalg.norm(nozzle - r.targets.points[i])
        assert abs(gap - scene.stream.length_m) < 1e-3
