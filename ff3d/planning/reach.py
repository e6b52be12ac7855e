"""The workspace check before planning: which waypoints and which stretches of the path
the arm cannot reach with the stream at its planned orientation and nominal length, and
by how much (out of reach by so many metres, or a joint beyond its limit by so many
radians).

It asks the planner's own IK (:func:`ff3d.kinematics.ik.ik_nearest_nb`) at every step the planner
will take (the path sampled at the planned speed) and at every waypoint, in one compiled
loop: about a microsecond per pose, cheap enough to run on every edit (the browser app
shades the path with :attr:`ReachReport.reachable`). The fields may tilt the stream and
a variable stream may change its length, so a stretch this check passes may still end
out of reach in the plan, and the plan says so where it stops; a stretch it fails is one
the planned orientation cannot paint.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from ff3d._compile import key_on_sources
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.ik import ik_nearest_nb
from ff3d.kinematics.ik_common import IK_JOINT_LIMIT, IK_OK, IK_UNREACHABLE
from ff3d.planning.trajectory import PreparedPlan

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: The reasons of :attr:`ReachReport.status`, by IK status code.
REASONS = {IK_UNREACHABLE: "out of reach", IK_JOINT_LIMIT: "joint limit"}


@nb.njit(cache=True)
def reach_nb(ik_args, T_flanges, q_home, status, info):  # pragma: no cover - compiled
    """IK of every flange pose ``T_flanges`` (N, 4, 4) nearest to ``q_home``: the status
    codes into ``status`` (N,) and the IK's detail into ``info`` (N, 3) (see
    :func:`ff3d.kinematics.ik.ik_all_nb`).

    An arm of the closed form is solved from ``q_home`` at every pose. The numeric IK is
    warm-started from the last pose's solution where that one was found (the poses are a
    path's steps, each near the last); a pose it does not solve so is solved from
    ``q_home`` as before, so every pose reached from ``q_home`` is reached, and a pose
    not reached has the same status and detail. From ``q_home`` at every step, most
    steps fell through to the IK's seeds: 0.5 s of a UR10e's first plan."""
    q = np.empty(6)
    detail = np.zeros(3)
    numeric = ik_args[0] != 0
    seed = q_home.copy()
    warm = False  # seed is the last pose's solution, not q_home
    for i in range(T_flanges.shape[0]):
        detail[:] = 0.0
        # np.bool_(True), not True: a literal argument makes numba compile the IK again
        st = ik_nearest_nb(ik_args, T_flanges[i], seed, np.bool_(True), q, detail)
        if numeric and st != IK_OK and warm:  # as before: from the home joints
            detail[:] = 0.0
            st = ik_nearest_nb(ik_args, T_flanges[i], q_home, np.bool_(True), q, detail)
        status[i] = st
        info[i] = detail
        if numeric:
            warm = st == IK_OK
            seed[:] = q if warm else q_home


@dataclass(frozen=True)
class ReachIssue:
    """A waypoint, or the stretch of a segment, the arm cannot reach.

    Attributes:
        field: where: ``path.waypoints[3]`` or ``path.waypoints[2] -> [3]``.
        waypoint: the waypoint's index (a waypoint), or the segment's first (a segment).
        segment: the segment's waypoints ``(i, i + 1)``, or None for a waypoint.
        from_m, to_m: the stretch, in metres of path after waypoint ``waypoint`` (0 and 0
            for a waypoint).
        reason: ``out of reach`` or ``joint limit`` (the first where both occur).
        out_of_reach_m: the most the wrist is beyond the arm's reach (None: in reach).
        joint: the joint most beyond its limit (None: none), and by how much, rad.
        message: all of it in a sentence.
    """

    field: str
    waypoint: int
    segment: tuple[int, int] | None
    from_m: float
    to_m: float
    reason: str
    out_of_reach_m: float | None
    joint: str | None
    beyond_rad: float | None
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "field": self.field,
            "waypoint": self.waypoint,
            "segment": None if self.segment is None else list(self.segment),
            "from_m": self.from_m,
            "to_m": self.to_m,
            "reason": self.reason,
            "out_of_reach_m": self.out_of_reach_m,
            "joint": self.joint,
            "beyond_rad": self.beyond_rad,
            "message": self.message,
        }


@dataclass(frozen=True, eq=False)
class ReachReport:
    """The reach of a path, ``N`` poses: the plan's steps (the first ``n_steps``), then
    the waypoints.

    Attributes:
        s: (N,) arc length of each pose on the path, m.
        points: (N, 3) the spots.
        status: (N,) IK status (0: reachable; :data:`REASONS`).
        out_of_reach_m: (N,) how far the wrist is beyond the arm's reach (0 in reach).
        joint: (N,) the joint beyond its limit (-1 none); beyond_rad: (N,) by how much.
        n_steps: how many of the poses are the plan's steps.
        issues: the waypoints, then the segments, out of reach, in path order.
        compute_time_s: the check's wall time.
    """

    s: FloatArray
    points: FloatArray
    status: NDArray[np.int64]
    out_of_reach_m: FloatArray
    joint: NDArray[np.int64]
    beyond_rad: FloatArray
    n_steps: int
    issues: tuple[ReachIssue, ...]
    compute_time_s: float

    @property
    def ok(self) -> bool:
        """Every pose reachable."""
        return not self.issues

    @property
    def reachable(self) -> NDArray[np.bool_]:
        """(N,) True where the pose is reachable."""
        return np.asarray(self.status == IK_OK)

    def messages(self) -> list[str]:
        return [i.message for i in self.issues]

    def to_dict(self) -> dict[str, Any]:
        """The issues and the plan steps' reach, JSON-safe: ``{ok, issues, step_s,
        step_reachable, compute_time_s}``."""
        n = self.n_steps
        return {
            "ok": self.ok,
            "issues": [i.to_dict() for i in self.issues],
            "step_s": [float(x) for x in self.s[:n]],
            "step_reachable": [bool(x) for x in self.reachable[:n]],
            "compute_time_s": self.compute_time_s,
        }


def check_reach(prep: PreparedPlan) -> ReachReport:
    """The reach of ``prep``'s path at its planned orientations, with the stream at its
    nominal length: at every step of the plan and at every waypoint."""
    t0 = time.perf_counter()
    scene, path = prep.scene, prep.path
    s_steps, spots, R = path.steps(scene.planner.speed_mps, scene.planner.dt_s)
    s_wp = path.s[path.waypoint_vertex]
    wp_spots, wp_R = path.sample(s_wp)
    s = np.concatenate([s_steps, s_wp])
    points = np.concatenate([spots, wp_spots])
    R_all = np.concatenate([R, wp_R])
    T_nozzle = np.tile(np.eye(4), (len(s), 1, 1))
    T_nozzle[:, :3, :3] = R_all
    T_nozzle[:, :3, 3] = points - scene.stream.length_m * R_all[:, :, 2]
    T_flanges = np.ascontiguousarray(T_nozzle @ tf.invert(scene.robot.T_flange_nozzle))
    status = np.zeros(len(s), dtype=np.int64)
    info = np.zeros((len(s), 3))
    q_home = np.asarray(scene.robot.home, dtype=np.float64)
    reach_nb(prep.ik.kernel_args(), T_flanges, q_home, status, info)
    poses = _poses(prep, status, info)
    issues = _waypoint_issues(prep, poses, len(s_steps))
    issues += _segment_issues(prep, poses, s_steps)
    return ReachReport(
        s=s,
        points=points,
        status=status,
        out_of_reach_m=poses.far,
        joint=poses.joint,
        beyond_rad=poses.beyond,
        n_steps=len(s_steps),
        issues=tuple(issues),
        compute_time_s=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class _Poses:
    """Per pose: the IK status, out of reach by (m), the joint beyond its limit (-1) and
    by how much (rad)."""

    status: NDArray[np.int64]
    far: FloatArray
    joint: NDArray[np.int64]
    beyond: FloatArray

    def take(self, idx: Any) -> _Poses:
        return _Poses(self.status[idx], self.far[idx], self.joint[idx], self.beyond[idx])


def _poses(prep: PreparedPlan, status: NDArray[np.int64], info: FloatArray) -> _Poses:
    far = np.where(status == IK_UNREACHABLE, info[:, 0], 0.0)
    limit = status == IK_JOINT_LIMIT
    joint = np.where(limit, info[:, 1], -1).astype(np.int64)
    lower, upper = prep.robot.lower, prep.robot.upper
    j = np.clip(joint, 0, len(lower) - 1)
    over = np.maximum(lower[j] - info[:, 2], info[:, 2] - upper[j])
    return _Poses(status, far, joint, np.where(limit, np.maximum(over, 0.0), 0.0))


def _issue(
    prep: PreparedPlan, poses: _Poses, field: str, waypoint: int,
    segment: tuple[int, int] | None = None, span: tuple[float, float] = (0.0, 0.0),
) -> ReachIssue:  # fmt: skip
    """The issue of a group of poses that are not all reachable: out of reach if any
    is (by the most), else the joint most beyond its limit."""
    one = segment is None
    by = "by" if one else "by up to"
    out = poses.status == IK_UNREACHABLE
    limit = poses.status == IK_JOINT_LIMIT
    d = name = b = None
    if out.any():
        reason, d = "out of reach", float(poses.far[out].max())
        phrase = f"out of reach {by} {d:.3f} m"
    elif limit.any():
        i = int(np.argmax(np.where(limit, poses.beyond, -1.0)))
        reason, name = "joint limit", prep.robot.joint_names[int(poses.joint[i])]
        b = float(poses.beyond[i])
        phrase = f"beyond the limit of {name} {by} {math.degrees(b):.1f} deg"
        if prep.scene.planner.joint_limit_gain == 0.0:
            phrase += " (planner.joint_limit_gain > 0 turns on the joint-limit field)"
    else:
        reason = "no IK solution"
        phrase = f"no IK solution (status {sorted({int(x) for x in poses.status})})"
    if one:
        at = np.round(prep.path.waypoints[waypoint], 4).tolist()
        message = f"{field} {at}: {phrase}"
    else:
        message = f"{field}: {phrase}, from {span[0]:.3f} m to {span[1]:.3f} m after [{waypoint}]"
    return ReachIssue(field, waypoint, segment, *span, reason, d, name, b, message)


def _waypoint_issues(prep: PreparedPlan, poses: _Poses, n_steps: int) -> list[ReachIssue]:
    return [
        _issue(prep, poses.take(slice(k, k + 1)), f"path.waypoints[{i}]", i)
        for i, k in enumerate(range(n_steps, len(poses.status)))
        if poses.status[k] != IK_OK
    ]


def _segment_issues(prep: PreparedPlan, poses: _Poses, s_steps: FloatArray) -> list[ReachIssue]:
    """One issue per segment that has steps out of reach: the stretch from its first to
    its last such step."""
    s_wp = prep.path.s[prep.path.waypoint_vertex]
    seg = np.clip(np.searchsorted(s_wp, s_steps, side="right") - 1, 0, len(s_wp) - 2)
    bad_step = poses.status[: len(s_steps)] != IK_OK
    out = []
    for i in range(len(s_wp) - 1):
        bad = np.nonzero((seg == i) & bad_step)[0]
        if len(bad):
            span = (float(s_steps[bad[0]] - s_wp[i]), float(s_steps[bad[-1]] - s_wp[i]))
            where = f"path.waypoints[{i}] -> [{i + 1}]"
            out.append(_issue(prep, poses.take(bad), where, i, (i, i + 1), span))
    return out


__all__ = ["REASONS", "ReachIssue", "ReachReport", "check_reach", "reach_nb"]
