"""A plan made ready for a controller: planned (:mod:`ff3d.planning`), timed by the time
law (:mod:`ff3d.timing`) and its timed path checked exactly between the samples
(:mod:`ff3d.verification.densified`), so that what is exported is what was verified.

``ff3d plan --timed`` is :func:`plan_timed`; the plan file then holds the ``timed``
block (docs/plan-format.md), which :func:`ff3d.export.controllers.export_plan` writes out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ff3d.kinematics.profile import JointLimits, RobotProfile, joint_limits, load_profile
from ff3d.pipeline.plan import plan
from ff3d.planning.planner import prepare
from ff3d.planning.trajectory import PreparedPlan, Trajectory
from ff3d.scene import Scene
from ff3d.scene.robot_ref import source_urdf
from ff3d.scene.robot_setup import setup_robot
from ff3d.timing.law import time_path
from ff3d.timing.path import JointPath
from ff3d.timing.result import TimedTrajectory
from ff3d.verification.densified import MAX_MOTION_M, PathVerification, verify_path

#: ``Trajectory.extra`` key of a plan's :class:`TimedPlan`.
TIMED_KEY = "timed"


@dataclass(eq=False)
class TimedPlan:
    """A plan's timed trajectory and the exact check of the path it follows."""

    timed: TimedTrajectory
    path_check: PathVerification | None

    def to_dict(self) -> dict[str, Any]:
        """The plan file's ``timed`` block (docs/plan-format.md)."""
        out = self.timed.to_dict()
        out["verification"] = None if self.path_check is None else self.path_check.to_dict()
        return out


def scene_profile(scene: Scene) -> RobotProfile:
    """The robot profile of a scene's robot (beside its URDF; the defaults without one)."""
    urdf = source_urdf(scene.robot, scene.base_dir)
    return load_profile(urdf) if urdf is not None else RobotProfile()


def scene_limits(scene: Scene, *, speed_scale: float | None = None) -> JointLimits:
    """The time law's limits for a scene's robot: its URDF's velocities, its profile's
    accelerations (``ff3d robot`` prints :func:`ff3d.kinematics.profile.limits_lines` of
    them), scaled by ``speed_scale`` (default: the scene's ``export.speed_scale``)."""
    robot = setup_robot(scene.robot)
    s = scene.export.speed_scale if speed_scale is None else speed_scale
    return joint_limits(
        robot.velocity_limits, scene_profile(scene), speed_scale=s, names=robot.joint_names
    )


def time_plan(traj: Trajectory, *, speed_scale: float | None = None) -> TimedTrajectory:
    """The time law on a planned trajectory (its spray strokes at their planned speed
    times ``speed_scale``; default the scene's ``export.speed_scale``)."""
    limits = scene_limits(traj.scene, speed_scale=speed_scale)
    path = JointPath.through(traj.time, traj.joints)
    planned = np.diff(traj.s) / np.diff(traj.time) if traj.n_steps > 1 else None
    return time_path(path, traj.spray_on, limits, planned_speed_mps=planned)


def check_timed_path(
    traj: Trajectory, prep: PreparedPlan, *, max_motion_m: float = MAX_MOTION_M
) -> PathVerification:
    """The exact check of the path a timed trajectory of ``traj`` follows (any speed scale)."""
    path = JointPath.through(traj.time, traj.joints)
    return verify_path(path, traj.nozzle, traj.spot, prep, max_motion_m=max_motion_m)


def plan_timed(
    scene: Scene,
    *,
    prepared: PreparedPlan | None = None,
    speed_scale: float | None = None,
    max_motion_m: float = MAX_MOTION_M,
    remedies: bool = False,
) -> Trajectory:
    """Plan (and check) the scene, time the plan and check its timed path exactly.

    ``remedies``: where the exact check finds a collision, try the remedies first
    (:func:`ff3d.pipeline.remedies.plan_with_remedies`); the plan timed is the one taken
    (its ``scene`` the changed one), and its ``extra["remedies"]`` says what was tried.

    Returns:
        The trajectory, verified, with ``extra["timed"]`` its :class:`TimedPlan` (the
        plan file's ``timed`` block).
    """
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    traj = plan(scene, prepared=prep, verify=True, remedies=remedies)
    if traj.scene is not scene:  # a remedy's plan: its own scene prepared for the check
        prep = prepare(traj.scene)
    attach_timed(traj, prep, speed_scale=speed_scale, max_motion_m=max_motion_m)
    return traj


def attach_timed(
    traj: Trajectory,
    prep: PreparedPlan,
    *,
    speed_scale: float | None = None,
    max_motion_m: float = MAX_MOTION_M,
) -> None:
    """Time a planned trajectory and check its timed path exactly against what it was
    planned from (``prep``), into ``traj.extra["timed"]`` (nothing for a single step)."""
    if traj.n_steps > 1:
        timed = time_plan(traj, speed_scale=speed_scale)
        traj.extra[TIMED_KEY] = TimedPlan(timed, check_timed_path(traj, prep, max_motion_m=max_motion_m))  # fmt: skip


__all__ = [
    "TIMED_KEY",
    "TimedPlan",
    "attach_timed",
    "check_timed_path",
    "plan_timed",
    "scene_limits",
    "scene_profile",
    "time_plan",
]
