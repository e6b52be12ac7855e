"""What a plan is written as: the plan JSON (``docs/plan-format.md``), a joints CSV, the
paper's figures as one PNG, a terminal summary table, and the scene as one GLB.

:func:`plan_to_dict` is the one place a :class:`~ff3d.trajectory.Trajectory` becomes
JSON: ``ff3d plan --out`` writes it and the REST API returns it unchanged. Everything in
it is JSON-safe: nested lists of floats, ints, strings, bools and ``None`` (never NaN or
inf).

Every export is first bytes (:func:`plan_json_bytes`, :func:`joints_csv_bytes`,
:func:`plan_figure_png`, :func:`scene_glb`), which the browser app and the REST API send
as they are; the ``write_*`` functions put those bytes in a file atomically
(:func:`write_atomic`: a temporary file in the same folder, flushed to disk, then renamed
onto the name), so an interrupted export never leaves a half-written file and an
existing one stays as it was.

matplotlib is imported inside :func:`plan_figure` only, so ``import ff3d`` stays fast,
and the figure is drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas, not
through pyplot, so it is safe to call from a server thread.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import secrets
import stat
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from ff3d.data import data_root, robot_urdf
from ff3d.field import force_magnitude
from ff3d.robot import load_robot
from ff3d.scene import Scene, SceneGeometry
from ff3d.stream import BRANCH_NAMES
from ff3d.transforms import FloatArray

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ff3d.trajectory import Trajectory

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
)

PathOrBuffer = str | os.PathLike[str] | IO[bytes]


# ---------------------------------------------------------------------------------------
# JSON


def json_safe(value: Any) -> Any:
    """``value`` with numpy arrays and scalars turned into lists and Python numbers, tuples
    into lists and every non-finite float into ``None`` (recursively)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.ndarray):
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
    scene = traj.scene
    robot = load_robot(robot_urdf(scene.robot.urdf))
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

    out: dict[str, Any] = {
        "format": PLAN_FORMAT,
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
        "summary": plan_summary(traj),
    }
    return out | coverage_keys(traj, coat_map=coat_map)


def plan_json_bytes(traj: Trajectory) -> bytes:
    """:func:`plan_to_dict` as the plan file's bytes: strict JSON (no NaN), compact, one
    line ending in a newline, UTF-8."""
    text = json.dumps(plan_to_dict(traj), allow_nan=False, separators=(",", ":"))
    return (text + "\n").encode("utf-8")


def write_plan_json(traj: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write :func:`plan_json_bytes` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, plan_json_bytes(traj))


# ---------------------------------------------------------------------------------------
# CSV


def joints_csv_header(field_names: Sequence[str], *, spray: bool = False) -> list[str]:
    """The CSV columns: ``time_s, j1..j6, spot_xyz, nozzle_xyz, dir_xyz, cx_<field>...``
    and, for a coverage plan (``spray``), ``spray_on`` (1 or 0) last."""
    return (
        ["time_s"]
        + [f"j{i}" for i in range(1, 7)]
        + [f"{what}_{a}" for what in ("spot", "nozzle", "dir") for a in "xyz"]
        + [f"cx_{name}" for name in field_names]
        + (["spray_on"] if spray else [])
    )


def _cell(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ""


def joints_csv_bytes(traj: Trajectory) -> bytes:
    """The joints CSV: :func:`joints_csv_header`, then one row per step (SI: s, rad, m;
    lines end in CRLF, UTF-8); a link without an obstacle leaves its ``cx`` empty; a
    coverage plan's ``spray_on`` is 1 or 0."""
    T, F = traj.n_steps, len(traj.field_names)
    spray = traj.path.coverage is not None
    cx = np.asarray(traj.cx, dtype=np.float64).reshape(T, F).copy()
    cx[np.asarray(traj.min_obstacle).reshape(T, F) < 0] = np.nan
    table = np.hstack(
        [
            np.asarray(traj.time).reshape(T, 1),
            np.asarray(traj.joints).reshape(T, 6),
            np.asarray(traj.spot).reshape(T, 3),
            np.asarray(traj.nozzle).reshape(T, 3),
            np.asarray(traj.stream_dir).reshape(T, 3),
            cx,
        ]
        + ([np.asarray(traj.spray_on, dtype=np.float64).reshape(T, 1)] if spray else [])
    )
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(joints_csv_header(traj.field_names, spray=spray))
    for row in table:
        w.writerow([_cell(x) for x in row])
    return buf.getvalue().encode("utf-8")


def write_joints_csv(traj: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write :func:`joints_csv_bytes` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, joints_csv_bytes(traj))


# ---------------------------------------------------------------------------------------
# terminal


def _fmt(value: Any, unit: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value}{' ' + unit if unit else ''}"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        a = abs(value)
        text = f"{value:.4f}" if a == 0 or 1e-3 <= a < 1e4 else f"{value:.3e}"
        return f"{text}{' ' + unit if unit else ''}"
    return str(value)


def _time(t: Any) -> str:
    return f"{t:.1f} s" if isinstance(t, (int, float)) and math.isfinite(t) else "-"


#: (key, label, unit) rows of :func:`summary_table`.
_ROWS = (
    ("scene", "scene", ""),
    ("fields", "force fields", ""),
    ("completed", "completed", ""),
    ("steps", "steps", ""),
    ("planned_steps", "planned steps", ""),
    ("sim_time_s", "simulated time", "s"),
    ("compute_time_s", "compute time", "s"),
    ("path_length_m", "path length", "m"),
    ("spot_travel_m", "spot travel", "m"),
    ("max_spot_path_error_m", "max spot path error", "m"),
    ("spot_speed_min_mps", "spot speed min", "m/s"),
    ("spot_speed_max_mps", "spot speed max", "m/s"),
    ("nozzle_speed_max_mps", "nozzle speed max", "m/s"),
    ("max_joint_speed_rad_s", "max joint speed", "rad/s"),
    ("repulsive_steps", "repulsive steps", ""),
    ("min_clearance_m", "min clearance", "m"),
    ("verify_time_s", "verify time", "s"),
    ("prepare_s", "prepare time", "s"),
    ("plan_s", "plan time", "s"),
    ("compile_s", "compile time", "s"),
    ("stream_ang_acc_rms_rad_s2", "stream ang. accel. RMS", "rad/s²"),
    ("stream_ang_acc_max_rad_s2", "stream ang. accel. max", "rad/s²"),
    ("stream_reversals", "stream reversals", ""),
    ("nozzle_speed_jitter_mps", "nozzle speed jitter", "m/s"),
    ("stream_length_min_m", "stream length min", "m"),
    ("stream_length_max_m", "stream length max", "m"),
    ("joint_limit_steps", "joint-limit field steps", ""),
)


def _summary_rows(s: Mapping[str, Any]) -> list[tuple[str, str]]:
    rows = [(label, _fmt(s.get(key), unit)) for key, label, unit in _ROWS]
    for name, v in (s.get("min_cx") or {}).items():
        rows.append((f"min Cx {name}", _fmt(v)))
    for name, v in (s.get("max_force") or {}).items():
        rows.append((f"max force {name}", _fmt(v)))
    for name, v in (s.get("min_clearance_by_class_m") or {}).items():
        rows.append((f"min clearance {name}", _fmt(v, "m")))
    rows += coat_rows(s.get("coat") or {})
    for key, label in (
        ("collisions", "collisions"),
        ("joint_limit_violations", "joint limit violations"),
        ("joint_speed_violations", "joint speed violations"),
        ("ik_failures", "IK failures"),
    ):
        v = s.get(key)
        rows.append((label, "-" if v is None else str(len(v))))
    return rows


def _detail_lines(s: Mapping[str, Any]) -> list[str]:
    out = []
    for f in s.get("ik_failures") or []:
        out.append(f"  IK failure: {f.get('message', f)}")
    for c in s.get("collisions") or []:
        out.append(
            f"  collision: {c.get('body')} with {c.get('obstacle')}, steps {c.get('first_step')}"
            f"-{c.get('last_step')} (t={_time(c.get('first_time_s'))} to "
            f"{_time(c.get('last_time_s'))}), min distance {_fmt(c.get('min_distance_m'), 'm')}"
        )
    for v in s.get("joint_limit_violations") or []:
        out.append(
            f"  joint limit: {v.get('joint')}, steps {v.get('first_step')}-{v.get('last_step')},"
            f" worst {_fmt(v.get('worst_rad'), 'rad')}"
        )
    for v in s.get("joint_speed_violations") or []:
        out.append(
            f"  joint speed: {v.get('joint')}, steps {v.get('first_step')}-{v.get('last_step')},"
            f" max {_fmt(v.get('max_speed_rad_s'), 'rad/s')} (limit {_fmt(v.get('limit_rad_s'), 'rad/s')})"
        )
    return out


def summary_table(
    summary: Mapping[str, Any],
    *,
    compare: Mapping[str, Any] | None = None,
    titles: tuple[str, str] = ("fields on", "fields off"),
) -> str:
    """A fixed-width text table of a plan summary (``Trajectory.summary()``), SI units.

    With ``compare`` (a second summary, e.g. the fields-off plan) the two are side by side
    under ``titles``. Collisions, violations and IK failures are listed below the table.
    """
    rows = _summary_rows(summary)
    if compare is None:
        w0 = max(len(r[0]) for r in rows)
        w1 = max(len(r[1]) for r in rows)
        lines = [f"{label:<{w0}}  {value:>{w1}}" for label, value in rows]
        rule = "-" * (w0 + 2 + w1)
        details = _detail_lines(summary)
    else:
        other = dict(_summary_rows(compare))
        labels = [r[0] for r in rows] + [lb for lb in other if lb not in dict(rows)]
        a, b = dict(rows), other
        w0 = max(len(lb) for lb in labels)
        w1 = max(len(titles[0]), *(len(a.get(lb, "")) for lb in labels))
        w2 = max(len(titles[1]), *(len(b.get(lb, "")) for lb in labels))
        lines = [f"{'':<{w0}}  {titles[0]:>{w1}}  {titles[1]:>{w2}}"]
        lines += [f"{lb:<{w0}}  {a.get(lb, ''):>{w1}}  {b.get(lb, ''):>{w2}}" for lb in labels]
        rule = "-" * (w0 + 4 + w1 + w2)
        details = [f"[{titles[0]}]", *_detail_lines(summary)] if _detail_lines(summary) else []
        if _detail_lines(compare):
            details += [f"[{titles[1]}]", *_detail_lines(compare)]
    return "\n".join([rule, *lines, rule, *details])


#: The rows of :func:`modes_table`: what the moment modes, the joint-limit field and a
#: variable stream change (labels of :func:`_summary_rows`; "max force" and "min
#: clearance" stand for their rows per link and per body class).
_MODE_LABELS = (
    "completed",
    "steps",
    "stream ang. accel. RMS",
    "stream ang. accel. max",
    "stream reversals",
    "nozzle speed jitter",
    "nozzle speed max",
    "max joint speed",
    "min clearance",
    "max force",
    "joint-limit field steps",
    "stream length min",
    "stream length max",
    "collisions",
    "IK failures",
)


def modes_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """Plan summaries side by side, one column each (the paper's mode and what goes past
    it, :mod:`ff3d.modes`), on the rows the modes change; then the first column's RMS
    angular acceleration over each other's, and each plan's IK failure."""
    names = list(summaries)
    cols = {n: dict(_summary_rows(s)) for n, s in summaries.items()}
    first = cols[names[0]]
    labels = [
        lb for want in _MODE_LABELS for lb in first if lb == want or lb.startswith(want + " ")
    ]
    w0 = max(len(lb) for lb in labels)
    ws = [max(len(n), *(len(cols[n].get(lb, "")) for lb in labels)) for n in names]
    lines = [f"{'':<{w0}}  " + "  ".join(f"{n:>{w}}" for n, w in zip(names, ws))]
    for lb in labels:
        lines.append(f"{lb:<{w0}}  " + "  ".join(f"{cols[n].get(lb, ''):>{w}}" for n, w in zip(names, ws)))  # fmt: skip
    rule = "-" * len(lines[0])
    notes = []
    key = "stream_ang_acc_rms_rad_s2"
    base = summaries[names[0]].get(key)
    for n in names[1:]:
        other = summaries[n].get(key)
        if base and other:
            notes.append(f"stream ang. accel. RMS, {names[0]} / {n}: {base / other:.2f}x")
    for n in names:
        for f in summaries[n].get("ik_failures") or []:
            notes.append(f"[{n}] IK failure: {f.get('message', f)}")
    return "\n".join([rule, *lines, rule, *notes])


# ---------------------------------------------------------------------------------------
# the paper's figures


def _waypoint_times(traj: Trajectory) -> FloatArray:
    """Time (s) at which the spot reaches each waypoint, for those it reaches (the last
    one may lie up to one step beyond the last step: the plan stops at the last full step)."""
    cfg = traj.scene.planner
    t = traj.path.s[traj.path.waypoint_vertex] / cfg.speed_mps
    t_end = float(traj.time[-1]) if traj.n_steps else 0.0
    return np.asarray(t[t <= t_end + cfg.dt_s + 1e-9], dtype=np.float64)


def field_force_magnitude(traj: Trajectory) -> FloatArray:
    """(T, F) force magnitudes (eq. 7). For a plan with the fields off, the forces the
    fields *would* have exerted at its states (what the fields-off plan runs into)."""
    if traj.scene.planner.fields:
        return np.asarray(traj.force_magnitude)
    fs = traj.scene.fields
    mag = force_magnitude(
        traj.cx,
        np.array([f.kf for f in fs]),
        np.array([f.kp for f in fs]),
        traj.er,
    )
    return np.where(np.asarray(traj.min_obstacle) < 0, 0.0, mag)


def _outcome(s: Mapping[str, Any]) -> list[str]:
    """What a plan's summary says of its outcome, for a figure title."""
    parts = [f"nozzle max {s['nozzle_speed_max_mps'] * 1e3:.0f} mm/s"]
    if s.get("min_clearance_m") is not None:
        parts.append(f"min clearance {s['min_clearance_m'] * 1e3:.1f} mm")
    if s.get("collisions") is not None:
        parts.append(f"{len(s['collisions'])} collisions")
    if not s["completed"]:
        parts.append(f"STOPPED at step {s['steps']} (IK)")
    return parts


def _title(traj: Trajectory, compare: Trajectory | None) -> str:
    s = traj.summary()
    parts = [
        f"{s['steps']} steps",
        f"sim {s['sim_time_s']:.1f} s",
        f"path {s['path_length_m']:.3f} m",
        f"compute {s['compute_time_s']:.2f} s",
        *_outcome(s),
    ]
    fields = "fields on" if traj.scene.planner.fields else "fields off"
    title = f"{traj.scene.name} ({fields}): " + ", ".join(parts)
    if compare is not None:
        title += f"\ndashed: {_compare_name(compare)}: " + ", ".join(_outcome(compare.summary()))
    return title


def _compare_name(compare: Trajectory) -> str:
    """What a compared plan is called in the figure: fields off, or its moment mode."""
    cfg = compare.scene.planner
    return "fields off" if not cfg.fields else f"{cfg.moment_mode} mode"


def plan_figure_png(traj: Trajectory, *, compare: Trajectory | None = None) -> bytes:
    """The paper's plots of a plan as one PNG (its bytes).

    Panels against time (s): joint angles in degrees (Figs 5, 7, 10), end-effector
    (nozzle) speed (Figs 8, 11), the spot speed along the path, the force magnitude per
    protected link (and the joint-limit field's largest torque), the stream direction's
    angular acceleration with its reversals (the oscillation measure), a variable
    stream's length and, when a plan was verified, the exact clearance of each body
    class (robot links, tool, stream, the stream on its own surface). Waypoints are
    marked by dotted lines numbered from 1 (the paper's points 1-4), an IK stop by a red
    line.

    Args:
        traj: the plan.
        compare: a second plan (the fields-off one) drawn dashed on the same axes; its
            force panel shows the forces the fields would have exerted on it.
    """
    buf = io.BytesIO()
    _draw_plan_figure(traj, compare).savefig(buf, format="png")
    return buf.getvalue()


def write_plan_figure(
    traj: Trajectory, path: str | os.PathLike[str], *, compare: Trajectory | None = None
) -> None:
    """Write :func:`plan_figure_png` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, plan_figure_png(traj, compare=compare))


def plan_figure(
    traj: Trajectory, path_or_buffer: PathOrBuffer, *, compare: Trajectory | None = None
) -> None:
    """:func:`plan_figure_png` into a binary file object, or to a file name atomically
    (:func:`write_plan_figure`)."""
    if isinstance(path_or_buffer, (str, os.PathLike)):
        write_plan_figure(traj, path_or_buffer, compare=compare)
    else:
        path_or_buffer.write(plan_figure_png(traj, compare=compare))


def _draw_plan_figure(traj: Trajectory, compare: Trajectory | None) -> Figure:
    """The :func:`plan_figure_png` figure, on the Agg canvas (never pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    plans = [(traj, "-", "")]
    if compare is not None:
        off = f" ({_compare_name(compare)})"
        plans.append((compare, "--", off))
    verified = any(p.verification is not None for p, _, _ in plans)
    variable = any(p.scene.stream.variable for p, _, _ in plans)
    n_rows = 5 + int(variable) + int(verified)
    coated = [(p, suffix) for p, _, suffix in plans if p.coat is not None]
    map_h = 4.6 if coated else 0.0
    fig = Figure(figsize=(11, 2.3 * n_rows + 1.0 + map_h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    top: Any = fig
    if coated:  # the thickness maps below the time plots
        subs: Any = fig.subfigures(2, 1, height_ratios=[2.3 * n_rows + 1.0, map_h])
        top = subs[0]
        draw_coat_maps(subs[1], coated)
    axes = top.subplots(n_rows, 1, sharex=True, squeeze=False)[:, 0]
    _draw_joints(axes[0], plans)
    _draw_nozzle_speed(axes[1], plans)
    _draw_spot_speed(axes[2], plans)
    _draw_forces(axes[3], plans)
    _draw_oscillation(axes[4], plans)
    if variable:
        _draw_stream_length(axes[5], plans)
    if verified:
        _draw_clearance(axes[-1], plans)
    _mark_events(axes, traj, plans)
    axes[-1].set_xlabel("time (s)")
    title = "\n".join(textwrap.fill(line, 140) for line in _title(traj, compare).split("\n"))
    fig.suptitle(title, fontsize="medium")
    return fig


def _draw_joints(ax: Any, plans: list) -> None:
    """Every plan's joint angles (deg), one colour per joint, the compared plan dashed."""
    from matplotlib.lines import Line2D

    for p, ls, suffix in plans:
        deg = np.degrees(p.joints)
        for j in range(deg.shape[1]):
            ax.plot(
                p.time, deg[:, j], ls, color=f"C{j}", lw=1.2, label=None if suffix else f"J{j + 1}"
            )
    handles, labels = ax.get_legend_handles_labels()
    if len(plans) > 1:
        handles.append(Line2D([], [], color="k", ls="--", lw=1.2))
        labels.append(plans[1][2].strip(" ()"))
    ax.legend(handles, labels, loc="upper right", ncol=len(labels), fontsize="small")
    ax.set_ylabel("joint angle (deg)")


def _draw_nozzle_speed(ax: Any, plans: list) -> None:
    for p, ls, suffix in plans:
        ax.plot(p.time, p.nozzle_speed() * 1e3, ls, color="C0", lw=1.2, label="nozzle" + suffix)
    ax.set_ylabel("nozzle speed (mm/s)")
    ax.set_ylim(bottom=0.0)


def _draw_spot_speed(ax: Any, plans: list) -> None:
    """The spot's measured speed against the planned one (the first plan's)."""
    v_plan = plans[0][0].scene.planner.speed_mps * 1e3
    top = 1.5 * v_plan
    for p, ls, suffix in plans:
        if p.n_steps > 1:
            v = p.spot_speed() * 1e3
            top = max(top, 1.1 * float(np.max(v)))
            ax.plot(p.time[1:], v, ls, color="C2", lw=1.2, label="spot" + suffix)
    ax.axhline(v_plan, color="0.4", lw=0.8, ls=":", label="planned")
    ax.set_ylim(
        min(0.0, *(float(np.min(p.spot_speed(), initial=0.0)) * 1e3 for p, _, _ in plans)), top
    )
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_ylabel("spot speed (mm/s)")


def _draw_forces(ax: Any, plans: list) -> None:
    """Each protected link's |F| (eq. 7; a fields-off plan's as it would act) and the
    joint-limit field's torque."""
    for p, ls, suffix in plans:
        mag = field_force_magnitude(p)
        tag = suffix if p.scene.planner.fields else suffix[:-1] + ", would act)"
        for f, name in enumerate(p.field_names):
            ax.plot(p.time, mag[:, f], ls, color=f"C{f}", lw=1.2, label=name + tag)
    _draw_joint_limit_torque(ax, plans)
    ax.set_ylabel("force |F| (eq. 7)")


def _mark_events(axes: Any, traj: Trajectory, plans: list) -> None:
    """On every panel: the spray-off spans or the waypoints' times (numbered on the
    first), the IK failures in red, a grid and the legend."""
    for ax in axes:
        if traj.path.coverage is not None:
            mark_spray_off(ax, traj)
        for i, t in enumerate(_waypoint_times(traj) if traj.path.coverage is None else ()):
            ax.axvline(t, color="0.6", lw=0.8, ls=":")
            if ax is axes[0]:
                ax.annotate(
                    str(i + 1),
                    (t, 0.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(2, 3),
                    textcoords="offset points",
                    fontsize="small",
                    color="0.3",
                )
        for p, _, _ in plans:
            if p.ik_failure is not None:
                ax.axvline(p.ik_failure.time_s, color="red", lw=1.0)
        ax.grid(True, lw=0.3, alpha=0.6)
        if ax is not axes[0]:
            ax.legend(loc="upper right", fontsize="small", ncol=2)


#: The clearance classes of :attr:`ff3d.trajectory.Verification.clearance_by_class`:
#: their labels and colours in the figure.
_CLEARANCE_CLASSES = {
    "robot": ("robot links", "C3"),
    "tool": ("tool", "C4"),
    "stream": ("stream", "C0"),
    "stream_surface": ("stream on its surface", "C7"),
}


def _draw_joint_limit_torque(ax: Any, plans: list) -> None:
    """The joint-limit field's largest torque per step, where it acted."""
    for p, ls, suffix in plans:
        torque = p.joint_limit_torque
        if torque is not None and np.any(torque != 0.0):
            top = np.abs(np.asarray(torque)).max(axis=1)
            ax.plot(p.time, top, ls, color="C5", lw=1.2, label="joint limits" + suffix)


def _draw_oscillation(ax: Any, plans: list) -> None:
    """The stream direction's angular acceleration (ff3d.oscillation), its reversals
    while a field acts marked."""
    for p, ls, suffix in plans:
        osc = p.oscillation()
        label = f"stream (RMS {osc.ang_acc_rms_rad_s2:.3f}, {osc.reversals} reversals)"
        ax.plot(p.time, p.stream_angular_acceleration(), ls, color="C1", lw=1.0, label=label + suffix)  # fmt: skip
        if osc.reversals:
            t = p.time[osc.reversal_steps]
            ax.plot(t, np.zeros(len(t)), "|", color="C3", ms=8)
    ax.set_ylabel("angular accel. (rad/s²)")
    ax.set_ylim(bottom=0.0)


def _draw_stream_length(ax: Any, plans: list) -> None:
    """A variable stream's length per step, its range dotted."""
    for p, ls, suffix in plans:
        ax.plot(p.time, p.lengths * 1e3, ls, color="C6", lw=1.2, label="stream length" + suffix)
        if p.scene.stream.variable:
            for x in p.scene.stream.length_range_m:
                ax.axhline(x * 1e3, color="0.4", lw=0.8, ls=":")
    ax.set_ylabel("stream length (mm)")


def _draw_clearance(ax: Any, plans: list) -> None:
    """The exact clearance of each body class (or the overall one of a check that has no
    classes), off-scale depths marked."""
    lows, highs = [], []
    for p, ls, suffix in plans:
        v = p.verification
        if v is None:
            continue
        by_class = getattr(v, "clearance_by_class", None) or {"all": v.clearance}
        for name, values in by_class.items():
            label, colour = _CLEARANCE_CLASSES.get(name, ("clearance", "C3"))
            mm = np.asarray(values, dtype=np.float64) * 1e3
            mm = np.where(np.isfinite(mm), mm, np.nan)  # nothing measured at that step
            if np.isfinite(mm).any():
                ax.plot(p.time, mm, ls, color=colour, lw=1.2, label=label + suffix)
                lows.append(float(np.nanmin(mm)))
                highs.append(float(np.nanmax(mm)))
    ax.axhline(0.0, color="k", lw=0.8)
    if lows:
        # a deep penetration would flatten everything else: keep the view near zero
        # (at most 5x the largest clearance below it) and say where the minimum is
        top = max(max(highs), 1.0)
        floor = -5.0 * top
        low = min(lows)
        if low < floor:
            ax.set_ylim(floor, 1.1 * top)
            ax.text(0.01, 0.05, f"off scale: min {low:.1f} mm", transform=ax.transAxes,
                    fontsize="small", color="C3")  # fmt: skip
    ax.set_ylabel("exact clearance (mm)")


# ---------------------------------------------------------------------------------------
# the coat of a coverage plan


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


#: (key, label, unit, scale) rows of the coat in :func:`summary_table`.
_COAT_ROWS = (
    ("mean_um", "coat mean", "µm", 1.0),
    ("std_um", "coat std", "µm", 1.0),
    ("cv", "coat CV", "%", 100.0),
    ("min_um", "coat min", "µm", 1.0),
    ("max_um", "coat max", "µm", 1.0),
    ("within_tolerance_frac", "coat within tolerance", "%", 100.0),
    ("uncovered_m2", "coat uncovered", "m²", 1.0),
    ("region_area_m2", "coat region", "m²", 1.0),
    ("overspray_frac", "coat overspray", "%", 100.0),
    ("paint_l", "paint used", "L", 1.0),
    ("m2_per_h", "area painted per hour", "m²/h", 1.0),
    ("cycle_time_s", "cycle time", "s", 1.0),
    ("spacing_m", "pass spacing", "m", 1.0),
    ("passes", "passes", "", 1.0),
)


def coat_rows(coat: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The coat block's rows of :func:`summary_table` (none for a waypoint path)."""
    if not coat:
        return []
    rows = [("coat target", f"{coat['target_dry_um']:g} µm ± {coat['tolerance'] * 100:g} %")]
    for key, label, unit, scale in _COAT_ROWS:
        v = coat.get(key)
        rows.append((label, _fmt(v * scale if isinstance(v, float) else v, unit)))
    return rows


def mark_spray_off(ax: Any, traj: Trajectory) -> None:
    """Shade the time spans with the spray off (turn-arounds, gaps, transits)."""
    off = ~np.asarray(traj.spray_on, dtype=bool)
    if not off.any() or traj.n_steps < 2:
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(np.int8), [0]])))
    dt = traj.scene.planner.dt_s
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(a * dt, min(b, traj.n_steps - 1) * dt, color="0.85", lw=0, zorder=0)


def _map_coordinates(patch: Any, uv: FloatArray) -> tuple[FloatArray, tuple[str, str]]:
    """Where a map shows base coordinates ``uv`` (n, 2), and its axes' labels: a plane
    whose axes lie along world axes in those world coordinates (a ceiling as on its
    drawing, seen from above), another plane in its own (p, q), a cylinder's side as
    arc and height."""
    from ff3d.coverage import CylinderPatch

    if isinstance(patch, CylinderPatch):
        return uv, ("arc round the axis (m)", "along the axis (m)")
    out, labels = np.array(uv, dtype=np.float64), []
    for k, (e, name) in enumerate(((patch.e1, "p"), (patch.e2, "q"))):
        i = int(np.argmax(np.abs(e)))
        if abs(e[i]) > 1 - 1e-9:  # along world axis i: show that coordinate
            out[:, k] = np.sign(e[i]) * (uv[:, k] + patch.origin @ e)
            labels.append(f"{'xyz'[i]} (m)")
        else:
            labels.append(f"{name} (m)")
    return out, (labels[0], labels[1])


def draw_coat_maps(fig: Any, coated: Sequence[tuple[Trajectory, str]]) -> None:
    """The dry film thickness on the refined surface, one map per plan side by side,
    seen from the spray's side: the region outlined, the colour centred on the target
    (blue thick, red thin), the tolerance band's edges as contours, and, for a plan
    that was checked, the spots where it collided marked."""
    axes = fig.subplots(1, len(coated), squeeze=False)[0]
    for ax, (p, suffix) in zip(axes, coated):
        coat, layout = p.coat, p.path.coverage
        assert coat is not None and layout is not None
        st = coat.statistics
        patch = layout.patch
        uv, (xl, yl) = _map_coordinates(patch, coat.surface.uv)
        um = coat.dry_m * 1e6
        target, tol = coat.spray.target_dry_um, coat.spray.tolerance
        lo, hi = target * (1 - 2 * tol), target * (1 + 2 * tol)
        F = coat.surface.faces
        bare = (um[F] < 0.02 * target).all(axis=1)  # no paint: left out, the grey shows
        ax.set_facecolor("0.9")
        tpc = ax.tripcolor(
            uv[:, 0], uv[:, 1], F, np.clip(um, lo, hi), mask=bare,
            shading="gouraud", cmap="RdBu", vmin=lo, vmax=hi,
        )  # fmt: skip
        ax.tricontour(
            uv[:, 0], uv[:, 1], F, um, levels=[target * (1 - tol), target * (1 + tol)],
            colors="k", linewidths=0.6,
        )  # fmt: skip
        for loop in layout.region.outline:
            ring, _ = _map_coordinates(patch, np.vstack([loop, loop[:1]]))
            ax.plot(ring[:, 0], ring[:, 1], color="k", lw=1.4)
        v = p.verification
        if v is not None and np.any(v.colliding):
            hit, _ = _map_coordinates(patch, patch.to2d(p.spot[np.asarray(v.colliding)]))
            ax.plot(hit[:, 0], hit[:, 1], "x", color="m", ms=3, label="spot while colliding")
            ax.legend(loc="upper right", fontsize="small")
        ax.set_aspect("equal")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        which = suffix.strip(" ()") or ("fields on" if p.scene.planner.fields else "fields off")
        ax.set_title(
            f"coat ({which}): mean {st['mean_um']:.0f} µm, CV {100 * (st['cv'] or 0):.1f} %, "
            f"{100 * st['within_tolerance_frac']:.1f} % within {target:g} µm ± {100 * tol:g} %",
            fontsize="small",
        )
        fig.colorbar(tpc, ax=ax, label="dry film (µm)", shrink=0.9, extend="both")


# ---------------------------------------------------------------------------------------
# the scene as GLB


def scene_glb(scene: Scene, geometry: SceneGeometry | None = None) -> bytes:
    """All obstacles in world coordinates (m, z up as in the scene) as GLB bytes: one node
    and one mesh per obstacle, named after it, with its colour as the material."""
    import trimesh

    geometry = (
        geometry if geometry is not None and geometry.scene is scene else SceneGeometry(scene)
    )
    out = trimesh.Scene()
    for i, spec in enumerate(scene.obstacles):
        mesh = geometry.world_mesh(i)
        rgba = [float(c) for c in spec.color] + [1.0]
        mesh.visual = trimesh.visual.TextureVisuals(
            material=trimesh.visual.material.PBRMaterial(
                name=spec.name,
                baseColorFactor=rgba,
                metallicFactor=0.0,
                roughnessFactor=0.8,
                doubleSided=True,
            )
        )
        mesh.metadata["name"] = spec.name
        out.add_geometry(mesh, node_name=spec.name, geom_name=spec.name)
    return bytes(out.export(file_type="glb"))


def write_scene_glb(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write :func:`scene_glb` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, scene_glb(scene))


# ---------------------------------------------------------------------------------------
# files


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Put ``data`` in the file ``path`` so that it holds either all of it or what it held
    before, whatever happens meanwhile.

    The bytes go to a new temporary file in the same folder (created with the permissions
    a plain ``open`` would give, or the existing file's), are flushed and fsynced, and the
    temporary file is then renamed onto the name (``os.replace``, atomic within a file
    system); the folder is fsynced so that the rename survives a crash too. On any error
    the temporary file is removed. A symbolic link is written through (its target is
    replaced), as ``open`` would.

    Raises:
        OSError: the file cannot be written; its ``filename`` is ``path`` (not the
            temporary file's).
    """
    target = os.path.realpath(os.fspath(path))
    folder, name = os.path.split(target)
    tmp = os.path.join(folder, f".{name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as e:
        raise OSError(e.errno, e.strerror, os.fspath(path)) from e
    try:
        with os.fdopen(fd, "wb") as fh:
            with contextlib.suppress(FileNotFoundError):
                os.chmod(fh.fileno(), stat.S_IMODE(os.stat(target).st_mode))
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.filename == tmp:
            raise OSError(e.errno, e.strerror, os.fspath(path)) from e
        raise
    with contextlib.suppress(OSError):  # a folder cannot be fsynced everywhere
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


__all__ = [
    "PLAN_FORMAT",
    "SUMMARY_KEYS",
    "coat_rows",
    "coverage_keys",
    "draw_coat_maps",
    "field_force_magnitude",
    "joints_csv_bytes",
    "joints_csv_header",
    "json_safe",
    "mark_spray_off",
    "modes_table",
    "plan_figure",
    "plan_figure_png",
    "plan_json_bytes",
    "plan_summary",
    "plan_to_dict",
    "scene_glb",
    "summary_table",
    "write_atomic",
    "write_joints_csv",
    "write_plan_figure",
    "write_plan_json",
    "write_scene_glb",
]
