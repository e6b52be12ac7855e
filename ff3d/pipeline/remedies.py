"""What ff3d tries when the exact check finds a collision, or the plan stops short of the
path's end (``plan(scene, verify=True, remedies=True)``, and ``ff3d plan`` by default): the
scene planned again with one change at a time, in this order, until one plan is safe:

1. ``damped``: ``planner.moment_mode: damped`` (the spring and the repulsion summed, an
   angular velocity damped by Kd: the spring is never switched off while a field pushes,
   so a stream that a field cannot turn any further is pulled back);
2. ``stiffer_spring``: ``planner.ksp`` times :data:`SPRING_FACTOR` (the stream returns to
   its planned orientation that much sooner once the fields let go);
3. ``damped_stiffer_spring``: both of the above;
4. ``joint_limit_field``: ``planner.joint_limit_gain`` :data:`JOINT_LIMIT_GAIN` (the
   joint-limit field, where the scene has none: the stream turned to keep the joints off
   their limits), then ``damped_joint_limit_field`` with the damped mode too;
5. ``start_branch``: the plan started from each other IK solution of the path's first
   pose (another elbow, shoulder or wrist branch: ``robot.home``), best margin to the
   joint limits first, at most :data:`MAX_START_BRANCHES`;
6. ``longer_stream``, ``shorter_stream``: the stream fixed at the top and the bottom of
   its range (``stream.length_m: [min, max]``), or, for a fixed stream, :data:`STREAM_FACTOR`
   longer and shorter (a spray gun's usual standoff tolerance).

A plan is safe when the exact check finds no collision and no joint-limit or joint-speed
violation; a remedy is taken when its plan is safe and completes the path. The first such
plan is returned; when there is none, the scene's own plan is, and its summary's
``warnings`` say so. Either way the trajectory's ``extra["remedies"]`` (the summary's and
the plan file's ``remedies``, docs/plan-format.md) lists every plan tried: what changed,
its steps, its colliding steps, its smallest clearance.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ff3d.errors import IKError
from ff3d.kinematics.arm import limit_margin
from ff3d.planning.planner import plan_path, prepare
from ff3d.planning.trajectory import PreparedPlan, Trajectory
from ff3d.scene import Scene
from ff3d.verification.check import verify as verify_plan

#: ``Trajectory.extra`` key of the remedies' record.
REMEDIES_KEY = "remedies"
#: How much stiffer the spring of the ``stiffer_spring`` remedy is.
SPRING_FACTOR = 4.0
#: The fixed stream's standoff tolerance the stream remedies try (a fraction).
STREAM_FACTOR = 0.1
#: The most start branches tried.
MAX_START_BRANCHES = 4
#: The joint-limit field's gain the ``joint_limit_field`` remedies try (the arm links' Kf).
JOINT_LIMIT_GAIN = 20.0


@dataclass(frozen=True)
class Remedy:
    """One change to a scene: its name, what it changes (scene paths and their new
    values) and the scene with it."""

    name: str
    changes: dict[str, Any]
    scene: Scene


def is_safe(traj: Trajectory) -> bool:
    """Checked: no collision and no joint-limit or joint-speed violation."""
    v = traj.verification
    return v is not None and v.ok


def _planner(scene: Scene, **changes: Any) -> Scene:
    return scene.replace(planner=dataclasses.replace(scene.planner, **changes))


def _stream_lengths(scene: Scene) -> list[tuple[str, float]]:
    st = scene.stream
    lo, hi = st.length_range_m
    if hi <= lo:
        lo, hi = st.length_m * (1.0 - STREAM_FACTOR), st.length_m * (1.0 + STREAM_FACTOR)
    return [("longer_stream", float(hi)), ("shorter_stream", float(lo))]


def _start_branches(scene: Scene, prep: PreparedPlan) -> list[np.ndarray]:
    """The other IK solutions of the first pose (not the one the plan started from),
    best limit margin first."""
    traj_home = np.asarray(prep.robot.home, dtype=np.float64)
    spot, R = prep.path.sample(0.0)
    T_nozzle = np.eye(4)
    T_nozzle[:3, :3] = R
    T_nozzle[:3, 3] = spot - scene.stream.length_m * R[:, 2]
    r = prep.robot
    try:
        sols = prep.ik.solve_all(
            T_nozzle @ np.linalg.inv(scene.robot.T_flange_nozzle),
            wrap_near=0.5 * (r.lower + r.upper),
        )
    except IKError:
        return []
    start = prep.ik.solve(T_nozzle @ np.linalg.inv(scene.robot.T_flange_nozzle), traj_home)
    others = [q for q in sols if np.abs(q - start).max() > 1e-3]
    others.sort(key=lambda q: -limit_margin(r, q))
    return others[:MAX_START_BRANCHES]


def remedies(scene: Scene, prep: PreparedPlan) -> Iterator[Remedy]:
    """The remedies of the module docstring, in order, each a scene (those that change
    nothing, such as ``damped`` for a scene already damped, are left out)."""
    cfg = scene.planner
    ksp = cfg.ksp * SPRING_FACTOR
    if cfg.moment_mode != "damped":
        yield Remedy(
            "damped", {"planner.moment_mode": "damped"}, _planner(scene, moment_mode="damped")
        )
    yield Remedy("stiffer_spring", {"planner.ksp": ksp}, _planner(scene, ksp=ksp))
    if cfg.moment_mode != "damped":
        yield Remedy(
            "damped_stiffer_spring", {"planner.moment_mode": "damped", "planner.ksp": ksp},
            _planner(scene, moment_mode="damped", ksp=ksp),
        )  # fmt: skip
    if cfg.joint_limit_gain == 0.0:
        gain = {"planner.joint_limit_gain": JOINT_LIMIT_GAIN}
        yield Remedy("joint_limit_field", gain, _planner(scene, joint_limit_gain=JOINT_LIMIT_GAIN))
        if cfg.moment_mode != "damped":
            yield Remedy(
                "damped_joint_limit_field", gain | {"planner.moment_mode": "damped"},
                _planner(scene, joint_limit_gain=JOINT_LIMIT_GAIN, moment_mode="damped"),
            )  # fmt: skip
    for q in _start_branches(scene, prep):
        home = tuple(float(v) for v in q)
        robot = dataclasses.replace(scene.robot, home=home, auto_home=False)
        yield Remedy("start_branch", {"robot.home": list(home)}, scene.replace(robot=robot))
    for name, length in _stream_lengths(scene):
        stream = dataclasses.replace(scene.stream, length_m=length, shorten_m=0.0, lengthen_m=0.0)
        if stream.problem() is None:
            yield Remedy(name, {"stream.length_m": length}, scene.replace(stream=stream))


def _attempt(name: str, changes: dict[str, Any], traj: Trajectory) -> dict[str, Any]:
    v = traj.verification
    assert v is not None
    return {
        "remedy": name,
        "changes": changes,
        "steps": traj.n_steps,
        "completed": traj.completed,
        "colliding_steps": int(np.sum(v.colliding)),
        "collisions": len(v.collisions),
        "limit_violations": len(v.joint_limit_violations) + len(v.joint_speed_violations),
        "min_clearance_m": v.min_clearance_m,
        "plan_s": traj.plan_s,
        "verify_s": v.compute_time_s,
    }


def _checked(scene: Scene, prep: PreparedPlan | None = None) -> Trajectory:
    prep = prep if prep is not None and prep.scene is scene else prepare(scene)
    traj = plan_path(scene, prepared=prep)
    traj.verification = verify_plan(traj, prep)
    return traj


def plan_with_remedies(scene: Scene, *, prepared: PreparedPlan | None = None) -> Trajectory:
    """The scene planned and checked; where the check finds a collision (or a limit
    violation) or the plan stops early, the remedies tried in order until one plan is
    safe and complete (module docstring).
    The plan returned carries the record in ``extra["remedies"]``: ``{"needed", "tried":
    [attempt...], "chosen": name or None, "safe"}``."""
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    own = _checked(scene, prep)
    record: dict[str, Any] = {"needed": False, "tried": [], "chosen": None, "safe": is_safe(own)}
    if record["safe"] and own.completed:
        own.extra[REMEDIES_KEY] = record
        return own
    record["needed"] = True
    record["tried"].append(_attempt("none", {}, own))
    best = own
    for remedy in remedies(scene, prep):
        traj = _checked(remedy.scene)
        record["tried"].append(_attempt(remedy.name, remedy.changes, traj))
        if is_safe(traj) and traj.completed:
            record["chosen"], record["safe"], best = remedy.name, True, traj
            record["changes"] = remedy.changes
            break
    best.extra[REMEDIES_KEY] = record
    return best


__all__ = [
    "JOINT_LIMIT_GAIN",
    "MAX_START_BRANCHES",
    "REMEDIES_KEY",
    "Remedy",
    "is_safe",
    "plan_with_remedies",
    "remedies",
]
