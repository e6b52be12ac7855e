"""ROS 2: a ``control_msgs/action/FollowJointTrajectory`` goal as YAML, what ``ros2
action send_goal`` takes, with every timed sample (``positions``, ``velocities``,
``accelerations``: a ``joint_trajectory_controller`` then interpolates quintic
splines), ``time_from_start`` strictly increasing from the start state at 0, the last
velocities 0; and the spray's switches beside it (``NAME.spray.yaml``: the goal has no
place for them). Joint values are the URDF's (ROS's own convention), in rad.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ff3d.errors import ExportError
from ff3d.export.numtext import integer_field, rows_text, vector_field
from ff3d.export.program import Program
from ff3d.export.registry import Format, register
from ff3d.geometry.transforms import FloatArray


def duration(t: float) -> tuple[int, int]:
    """``builtin_interfaces/Duration`` of ``t`` s: ``(sec, nanosec)``, nanosec < 1e9."""
    sec = math.floor(t)
    ns = round((t - sec) * 1e9)
    if ns >= 1_000_000_000:
        sec, ns = sec + 1, ns - 1_000_000_000
    return int(sec), ns


def durations(t: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`duration` of every time of ``t`` (S,) s >= 0 at once: ``sec`` (S,),
    ``nanosec`` (S,) (both rounded half to even, as Python's ``round``)."""
    t = np.asarray(t, dtype=np.float64)
    sec = np.floor(t)
    ns = np.rint((t - sec) * 1e9).astype(np.int64)
    carry = ns >= 1_000_000_000
    return sec.astype(np.int64) + carry, ns - carry * 1_000_000_000


def goal_yaml(p: Program) -> bytes:
    """The goal's YAML text: every number to 1e-9 (rad, rad/s, rad/s²), positionally
    (:mod:`ff3d.export.numtext`: 1.8 million numbers in a fraction of a second)."""
    td = p.timed
    sec, ns = durations(td.time)
    if np.any(np.diff(sec * 1_000_000_000 + ns) <= 0):
        raise ExportError("two timed samples share a nanosecond: the trajectory cannot be a ROS goal")  # fmt: skip
    head = [f"# {c}" for c in p.comment_lines()]
    head += [f"# send it: ros2 action send_goal {p.spec.ros_action} control_msgs/action/FollowJointTrajectory \"$(cat FILE)\""]  # fmt: skip
    head += ["trajectory:", "  joint_names: [" + ", ".join(p.joint_names) + "]", "  points:", ""]
    vel = td.velocities.copy()
    vel[-1] = 0.0  # at rest (the law's is already 0 to rounding)
    return rows_text(
        [
            "  - positions: [", vector_field(td.joints),
            "\n    velocities: [", vector_field(vel),
            "\n    accelerations: [", vector_field(td.accelerations),
            "\n    time_from_start: {sec: ", integer_field(sec, ", nanosec: "), integer_field(ns, "}\n"),
        ],
        td.n_steps,
        head="\n".join(head).encode(),
        tail=b"path_tolerance: []\ngoal_tolerance: []\ngoal_time_tolerance: {sec: 0, nanosec: 500000000}\n",
    )  # fmt: skip


def spray_events(p: Program) -> list[tuple[float, bool]]:
    """``(time s, on)`` at every switch of the spray on the timed samples (the spray is
    on from sample k to k+1 when ``spray_on[k]``; off at the end)."""
    t = p.timed.time
    s = np.asarray(p.timed.spray_on[:-1] if p.timed.n_steps > 1 else p.timed.spray_on, dtype=bool)
    switches = np.flatnonzero(np.diff(np.concatenate([[False], s])))
    out = [(float(t[k]), bool(s[k])) for k in switches]
    if len(s) and s[-1]:
        out.append((float(t[-1]), False))
    return out


def spray_yaml(p: Program) -> str:
    lines = [f"# {c}" for c in p.comment_lines()]
    lines += [
        f"# the spray's switches on the goal's timeline (digital output {p.spec.spray_output})"
    ]
    lines += [f"spray_output: {p.spec.spray_output}", "events:"]
    for t, on in spray_events(p):
        sec, ns = duration(t)
        lines.append(f"- {{time_from_start: {{sec: {sec}, nanosec: {ns}}}, spray: {'true' if on else 'false'}}}")  # fmt: skip
    if lines[-1] == "events:":
        lines[-1] = "events: []"
    return "\n".join(lines) + "\n"


def render(p: Program) -> dict[str, bytes]:
    name = p.program_name("ROS 2", max_len=200)
    return {f"{name}.yaml": goal_yaml(p), f"{name}.spray.yaml": spray_yaml(p).encode()}


FORMAT = register(
    Format(
        name="ros2",
        suffixes=(".yaml", ".spray.yaml"),
        description="ROS 2 FollowJointTrajectory goal (YAML) of every timed sample, and the spray's switches",
        render=render,
        all_samples=True,
        loads_with='ros2 action send_goal /joint_trajectory_controller/follow_joint_trajectory control_msgs/action/FollowJointTrajectory "$(cat NAME.yaml)"',
    )
)

__all__ = ["FORMAT", "duration", "durations", "goal_yaml", "render", "spray_events", "spray_yaml"]
