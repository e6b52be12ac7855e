"""The plan JSON (``ff3d-plan/1``, ``docs/plan-format.md``): :func:`plan_to_dict` is the one
place a :class:`~ff3d.planning.trajectory.Trajectory` becomes JSON; ``ff3d plan --out``
writes it and the REST API returns it unchanged. Everything in it is JSON-safe: nested
lists of floats, ints, strings, bools and ``None`` (never NaN or inf).

Every export is first bytes (here :func:`plan_json_bytes`), which the browser app and the
REST API send as they are; the ``write_*`` functions put those bytes in a file atomically
(:func:`ff3d.data.write_atomic`), so an interrupted export never leaves a half-written
file and an existing one stays as it was.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from ff3d.data import data_root, robot_urdf
from ff3d.kinematics.robot import load_robot
from ff3d.planning.stream import BRANCH_NAMES
from ff3d.scene import Scene
from ff3d.scene.robot_ref import robot_reference

if TYPE_CHECKING:
    from ff3d.planning.trajectory import Trajectory
from ff3d.data import write_atomic

PLAN_FORMAT = "ff3d-plan/1"

#: Every ``summary`` key of plan-format.md; missing ones are written as ``null``.
SUMMARY_KEYS = (
    "scene",
    "fields",
    "steps",
    "planned_steps",
    "completed",
    "sim_time_s",
    "compute_time_s",
    "path_length_m",
    "spot_travel_m",
    "max_spot_path_error_m",
    "spot_speed_min_mps",
    "spot_speed_max_mps",
    "nozzle_speed_max_mps",
    "max_joint_speed_rad_s",
    "min_cx",
    "max_force",
    "repulsive_steps",
    "ik_failures",
    "min_clearance_m",
    "min_clearance_by_class_m",
    "collisions",
    "joint_limit_violations",
    "joint_speed_violations",
    "verify_time_s",
    "prepare_s",
    "plan_s",
    "compile_s",
    "verify_s",
    "stream_ang_acc_rms_rad_s2",
    "stream_ang_acc_max_rad_s2",
    "stream_reversals",
    "nozzle_speed_jitter_mps",
    "stream_length_min_m",
    "stream_length_max_m",
    "joint_limit_steps",
    "remedies",
    "warnings",
)

PathOrBuffer = str | os.PathLike[str] | IO[bytes]


def json_safe(value: Any) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers, tuples
    into lists and every non-finite float into ``None`` (recursively)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.ndarray):
        if value.ndim and value.dtype.kind in "biu":
            return value.tolist()  # Python ints and bools already
        if value.ndim and value.dtype.kind == "f" and np.isfinite(value).all():
            return value.tolist()  # Python floats, every one finite: nothing to replace
        return json_safe(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return x if math.isfinite(x) else None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, Path):
        return value.as_posix()
    raise TypeError(f"cannot write {type(value).__name__} as JSON: {value!r}")


def _urdf_relative(scene: Scene) -> str:
    p = robot_urdf(scene.robot.urdf)
    try:
        return p.relative_to(data_root()).as_posix()
    except ValueError:  # pragma: no cover - robot_urdf stays inside robots/
        return p.as_posix()


def plan_summary(traj: Trajectory) -> dict[str, Any]:
    """``traj.summary()`` with every key of plan-format.md present (``None`` where the
    verification was not run), JSON-safe."""
    summary = dict(traj.summary())
    for key in SUMMARY_KEYS:
        summary.setdefault(key, None)
    return json_safe(summary)


def plan_to_dict(traj: Trajectory, *, coat_map: bool = True) -> dict[str, Any]:
    """The plan file ``ff3d-plan/1`` (docs/plan-format.md) as a JSON-safe dict.

    A coverage plan has two more keys (:func:`coverage_keys`): ``spray_on`` (T,) and
    the ``coat`` block, with its map unless ``coat_map`` is False.

    Shapes (T steps, F protected links, N waypoints, M path vertices): ``time`` (T,),
    ``joints`` (T, 6), ``spot``/``stream_dir``/``nozzle``/``moment`` (T, 3),
    ``stream_length`` (T,), ``cx`` and
    ``min_obstacle`` (T, F), ``force``/``min_point`` (T, F, 3), ``branch`` (T,),
    ``clearance_m`` (T,) or ``None``, ``path_waypoints`` (N, 3), ``path_polyline`` (M, 3).
    Where a link had no obstacle (``min_obstacle`` -1) its ``cx`` and ``min_point`` are
    ``None``.
    """
    out = {"format": PLAN_FORMAT} | _setup_keys(traj) | _step_keys(traj)
    out |= {"summary": plan_summary(traj)} | coverage_keys(traj, coat_map=coat_map)
    return out | timed_keys(traj)


def timed_keys(traj: Trajectory) -> dict[str, Any]:
    """A timed plan's (:func:`ff3d.pipeline.timed.plan_timed`) last keys: ``robot`` (a
    stable reference with the URDF's digest), ``export`` (the scene's export settings)
    and ``timed`` (docs/plan-format.md, "The timed trajectory": what a controller program
    is written from); nothing for an untimed plan."""
    timed = traj.extra.get("timed")
    if timed is None:
        return {}
    scene = traj.scene
    return {
        "robot": json_safe(robot_reference(scene.robot, scene.base_dir)),
        "export": json_safe(dataclasses.asdict(scene.export)),
        "timed": json_safe(timed.to_dict()),
    }


def _setup_keys(traj: Trajectory) -> dict[str, Any]:
    """What the plan was made with: scene, robot, tool, names, step and stream, the path."""
    scene = traj.scene
    robot = load_robot(robot_urdf(scene.robot.urdf))
    return {
        "scene": scene.name,
        "robot_urdf": _urdf_relative(scene),
        "base_pose": json_safe(np.asarray(scene.robot.T_world_base, dtype=np.float64)),
        "tool_pose": json_safe(np.asarray(scene.robot.T_flange_nozzle, dtype=np.float64)),
        "joint_names": list(robot.joint_names),
        "field_names": list(traj.field_names),
        "obstacle_names": list(traj.obstacle_names),
        "dt_s": float(scene.planner.dt_s),
        "stream_length_m": float(scene.stream.length_m),
        "stream_length_range_m": [float(x) for x in scene.stream.length_range_m],
        "fields": bool(scene.planner.fields),
        "path_waypoints": json_safe(traj.path.waypoints),
        "path_polyline": json_safe(traj.path.points),
    }


def _step_keys(traj: Trajectory) -> dict[str, Any]:
    """One row per step: time, joints, stream, the fields' minima and forces, clearance."""
    T, F = traj.n_steps, len(traj.field_names)
    none_obstacle = np.asarray(traj.min_obstacle).reshape(T, F) < 0
    cx: list[list[float | None]] = json_safe(np.asarray(traj.cx).reshape(T, F))
    min_point: list[list[list[float] | None]] = json_safe(
        np.asarray(traj.min_point).reshape(T, F, 3)
    )
    for k, f in zip(*np.nonzero(none_obstacle)):
        cx[k][f] = None
        min_point[k][f] = None
    clearance = None
    if traj.verification is not None:
        clearance = json_safe(np.asarray(traj.verification.clearance, dtype=np.float64).reshape(T))
    return {
        "time": json_safe(traj.time),
        "joints": json_safe(np.asarray(traj.joints).reshape(T, 6)),
        "spot": json_safe(np.asarray(traj.spot).reshape(T, 3)),
        "stream_dir": json_safe(np.asarray(traj.stream_dir).reshape(T, 3)),
        "nozzle": json_safe(np.asarray(traj.nozzle).reshape(T, 3)),
        "stream_length": json_safe(np.asarray(traj.lengths, dtype=np.float64).reshape(T)),
        "cx": cx,
        "force": json_safe(np.asarray(traj.force).reshape(T, F, 3)),
        "min_point": min_point,
        "min_obstacle": json_safe(np.asarray(traj.min_obstacle, dtype=np.int64).reshape(T, F)),
        "moment": json_safe(np.asarray(traj.moment).reshape(T, 3)),
        "branch": [BRANCH_NAMES[int(b)] for b in traj.branch],
        "clearance_m": clearance,
    }


def plan_json_bytes(traj: Trajectory) -> bytes:
    """:func:`plan_to_dict` as the plan file's bytes: strict JSON (no NaN), compact, one
    line ending in a newline, UTF-8."""
    text = json.dumps(plan_to_dict(traj), allow_nan=False, separators=(",", ":"))
    return (text + "\n").encode("utf-8")


def write_plan_json(traj: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write :func:`plan_json_bytes` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, plan_json_bytes(traj))


def coverage_keys(traj: Trajectory, *, coat_map: bool = True) -> dict[str, Any]:
    """A coverage plan's ``spray_on`` (T,), its planned ``spot_speed_mps`` (T,: step k
    to k+1; the last repeats the one before) and ``coat`` block (docs/plan-format.md),
    JSON-safe; nothing for a waypoint path."""
    if traj.coat is None:
        return {}
    v = np.diff(traj.s) / traj.scene.planner.dt_s if traj.n_steps > 1 else np.zeros(0)
    return {
        "spray_on": [bool(x) for x in traj.spray_on],
        "spot_speed_mps": json_safe(np.append(v, v[-1:]) if len(v) else np.zeros(traj.n_steps)),
        "coat": json_safe(traj.coat.to_dict(with_map=coat_map)),
    }


__all__ = [
    "PLAN_FORMAT",
    "SUMMARY_KEYS",
    "PathOrBuffer",
    "coverage_keys",
    "json_safe",
    "plan_json_bytes",
    "plan_summary",
    "plan_to_dict",
    "timed_keys",
    "write_plan_json",
]
