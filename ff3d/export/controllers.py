"""From a plan file to a controller program: :func:`export_plan` (``ff3d export PLAN.json
--format F --out PATH``; the REST API and the app's download call the same).

It reads the plan file alone (ff3d-plan/1, docs/plan-format.md): the robot by its stable
reference (its URDF found again and its digest checked), the robot profile beside it,
the scene's ``export`` settings, and the ``timed`` trajectory with the exact check of
its path. A plan that failed a check (a collision, a joint beyond its limits, a time law
that breaks a limit, a path whose timing was never checked) is refused unless ``force``,
which writes it with a loud warning at the top of the program.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ff3d.data import robot_urdf, stage_robot, write_atomic
from ff3d.errors import ExportError, InputError
from ff3d.export.program import Program
from ff3d.export.registry import Format
from ff3d.export.targets import deviation_m, keep_targets, lever_arms_m
from ff3d.export.writers import get_format
from ff3d.kinematics.profile import JointLimits, RobotProfile, joint_limits, load_profile
from ff3d.kinematics.robot import Robot, load_robot
from ff3d.scene.export_spec import ExportSpec
from ff3d.scene.robot_ref import resolve_robot
from ff3d.timing.law import time_path
from ff3d.timing.path import JointPath
from ff3d.timing.result import (
    TimedTrajectory,
    limit_violations,
    rows_array,
    timed_limits,
    timed_path,
)

PLAN_FORMAT = "ff3d-plan/1"
#: A job's file (:data:`ff3d.export.cover_file.COVER_FORMAT`, not imported: that reads
#: the stations' engine), whose stations each hold a plan.
COVER_FORMAT = "ff3d-cover/1"
#: The key a station's plan taken from a job's file carries its station's index under.
STATION_KEY = "station"
#: Without a format asked for, the scene's, the profile's, else this one.
DEFAULT_FORMAT = "ros2"


@dataclass(eq=False)
class ExportResult:
    """What :func:`export_plan` wrote.

    Attributes:
        format: the format's name. files: ``{relative name: bytes}``. written: the
            paths written (empty when no ``out`` was given).
        targets: targets kept (vendor programs) or samples written (ROS formats), of
            ``samples`` timed samples. max_deviation_m: joint-linear interpolation of
            the kept targets against the verified path (FK, nozzle and link origins).
        duration_s: the program's cycle time. retimed: the time law was run again (a
            speed scale or limits other than the plan's). forced: the checks the plan
            failed, exported anyway.
    """

    format: str
    files: dict[str, bytes]
    written: list[Path]
    targets: int
    samples: int
    max_deviation_m: float
    duration_s: float
    retimed: bool
    forced: list[str] = field(default_factory=list)
    compute_time_s: float = 0.0

    def summary(self) -> dict[str, Any]:
        """JSON-safe numbers for a face to print or return."""
        return {
            "format": self.format,
            "files": sorted(self.files),
            "written": [str(p) for p in self.written],
            "targets": self.targets,
            "samples": self.samples,
            "max_deviation_m": self.max_deviation_m,
            "duration_s": self.duration_s,
            "retimed": self.retimed,
            "forced": list(self.forced),
            "compute_time_s": self.compute_time_s,
        }


def load_plan(
    plan: dict[str, Any] | str | os.PathLike[str], *, station: int | None = None
) -> tuple[dict[str, Any], Path | None]:
    """A plan document and the folder of its file (None for a document given as data).

    A job's file (``ff3d-cover/1``, ``ff3d cover --timed``) holds one plan per station:
    ``station`` says which (required there unless the job has one station; refused for a
    plan file).

    Raises:
        ExportError: not a file, not JSON, not ``ff3d-plan/1`` or ``ff3d-cover/1``, or no
        such station.
    """
    folder = None
    if not isinstance(plan, dict):
        p = Path(plan)
        if not p.is_file():
            raise ExportError(f"no such plan file: {p}")
        try:
            doc = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ExportError(f"{p}: not a JSON plan file: {e}") from None
        folder = p.resolve().parent
    else:
        doc = plan
    got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
    if got == COVER_FORMAT:
        doc = _station_plan(doc, station)
    elif station is not None:
        raise ExportError(f"a station is chosen in a job's file ({COVER_FORMAT!r}), not in a {got!r} file", field="station")  # fmt: skip
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ExportError(f"expected a {PLAN_FORMAT!r} plan, got {got!r}", field="format")
    return doc, folder


def _station_plan(doc: dict[str, Any], station: int | None) -> Any:
    """Station ``station``'s plan in a job's file, the station's index under
    :data:`STATION_KEY`."""
    stations = doc.get("stations")
    if not isinstance(stations, list) or not stations:
        raise ExportError(f"a {COVER_FORMAT!r} file without stations", field="stations")
    n = len(stations)
    if station is None:
        if n > 1:
            raise ExportError(f"the job has {n} stations: choose one (station 0..{n - 1})", field="station")  # fmt: skip
        station = 0
    if not 0 <= station < n:
        raise ExportError(f"no station {station}: the job has {n} (0..{n - 1})", field="station")
    one = stations[station]
    plan = one.get("plan") if isinstance(one, dict) else None
    # its station said: one program per set-up, each its own name (Program.program_name)
    return {**plan, STATION_KEY: station} if isinstance(plan, dict) else plan


def plan_robot(doc: dict[str, Any], search: tuple[Path, ...]) -> tuple[Robot, RobotProfile]:
    """The plan's robot found again (digest checked) and its profile."""
    ref = doc.get("robot")
    urdf, text = resolve_robot(ref, search=search)
    tip = ref.get("tip") if isinstance(ref, dict) else None
    try:
        if urdf is None:
            assert text is not None  # a robot sent as data: staged again from its text
            robot = load_robot(robot_urdf(stage_robot(text.encode())), tip_link=tip)
            profile = RobotProfile()
        else:
            robot = load_robot(urdf, tip_link=tip)
            profile = load_profile(urdf)
    except InputError as e:
        raise ExportError(f"the plan's robot cannot be loaded: {e}", field="robot") from None
    names = tuple(doc.get("joint_names") or ())
    if names and names != robot.joint_names:
        raise ExportError(f"the plan's joints {list(names)} are not the robot's {list(robot.joint_names)}", field="joint_names")  # fmt: skip
    return robot, profile


def export_spec(doc: dict[str, Any]) -> ExportSpec:
    """The plan's ``export`` settings (the scene's section, defaults filled in)."""
    raw = doc.get("export") or {}
    known = {f.name for f in dataclasses.fields(ExportSpec)}
    try:
        return ExportSpec(**{k: v for k, v in raw.items() if k in known})
    except (InputError, TypeError) as e:
        raise ExportError(f"the plan's export settings: {e}", field="export") from None


def plan_problems(doc: dict[str, Any]) -> list[str]:
    """Why the plan must not go to a robot as it is (empty: it may)."""
    s = doc.get("summary") or {}
    out = []
    for f in s.get("ik_failures") or []:
        out.append(f"the plan stopped early at step {f.get('step')}: {f.get('message')}")
    if s.get("collisions") is None:
        out.append("the plan's steps were not checked exactly (plan it with --timed)")
    for c in s.get("collisions") or []:
        out.append(f"collision: {c['body']} with {c['obstacle']} at steps {c['first_step']}..{c['last_step']} ({c['min_distance_m']:.4f} m)")  # fmt: skip
    for v in s.get("joint_limit_violations") or []:
        out.append(f"{v['joint']} beyond its limits at steps {v['first_step']}..{v['last_step']}")
    timed = doc.get("timed")
    check = timed.get("verification") if isinstance(timed, dict) else None
    if timed is None:
        out.append("the plan has no timed trajectory: its path between the steps was not checked (plan it with --timed)")  # fmt: skip
    elif check is None:
        out.append("the timed trajectory's path was not checked exactly between its samples")
    else:
        for c in check.get("collisions") or []:
            out.append(f"collision between samples: {c['body']} with {c['obstacle']} at planned time {c['first_tau_s']:.2f}..{c['last_tau_s']:.2f} s")  # fmt: skip
        for v in check.get("joint_limit_violations") or []:
            out.append(f"{v['joint']} beyond its limits between samples at planned time {v['first_tau_s']:.2f} s")  # fmt: skip
    return out


def _same_limits(a: JointLimits, b: JointLimits) -> bool:
    return (
        a.speed_scale == b.speed_scale
        and np.allclose(a.velocity, b.velocity, rtol=1e-12)
        and np.allclose(a.acceleration, b.acceleration, rtol=1e-12)
    )


def plan_timed_trajectory(doc: dict[str, Any], limits: JointLimits) -> tuple[TimedTrajectory, bool]:
    """The plan's timed trajectory, timed again when ``limits`` are not the ones it kept
    (another speed scale or profile; the path, and so its check, is the same), or timed
    for the first time for an untimed plan. Returns it and whether it was (re)timed."""
    timed = doc.get("timed")
    if timed is not None:
        if _same_limits(timed_limits(timed), limits):
            return TimedTrajectory.from_dict(timed), False
        tau, q, spray = timed_path(timed)  # only what re-timing needs is read
    else:
        tau = np.asarray(doc["time"], dtype=np.float64)
        q = rows_array(doc["joints"])
        spray = np.asarray(doc.get("spray_on") or [True] * len(tau), dtype=bool)
    spot = rows_array(doc["spot"])
    planned = np.linalg.norm(np.diff(spot, axis=0), axis=1) / np.diff(tau)
    return time_path(JointPath.through(tau, q), spray, limits, planned_speed_mps=planned), True


def _choose_format(fmt: str | None, spec: ExportSpec, profile: RobotProfile) -> Format:
    return get_format(fmt or spec.format or profile.controller or DEFAULT_FORMAT)


def build_program(
    doc: dict[str, Any], fmt: Format, robot: Robot, profile: RobotProfile, td: TimedTrajectory, spec: ExportSpec
) -> Program:  # fmt: skip
    """The neutral program: the kept targets (every sample for a ROS format), their
    controller values and times, the header."""
    T_tool = np.asarray(doc.get("tool_pose") or np.eye(4), dtype=np.float64)
    switch = np.zeros(td.n_steps, dtype=bool)
    switch[1:] = td.spray_on[1:] != td.spray_on[:-1]
    if fmt.all_samples:
        index = np.arange(td.n_steps)
    else:
        lever = lever_arms_m(robot, T_tool)
        index = keep_targets(td.joints, td.time, lever, spec.tolerance_m, must_keep=switch)
    dev = 0.0 if fmt.all_samples else deviation_m(robot, T_tool, td.joints, td.time, index)
    ref = doc.get("robot") or {}
    header = [
        f"ff3d {fmt.name} export of plan {doc.get('scene')!r}"
        + ("" if doc.get(STATION_KEY) is None else f", station {doc[STATION_KEY]} of the job"),
        f"robot {robot.name} (URDF digest {ref.get('digest')})",
        f"{len(index)} targets of {td.n_steps} timed samples; joint-linear between them within {dev * 1e3:.3f} mm of the verified path",
        f"cycle time {td.duration_s:.2f} s (planned at fixed dt: {td.planned_duration_s:.2f} s), speed scale {td.limits.speed_scale:g}",
        f"acceleration limits: {td.limits.acceleration_source}",
        f"{len(td.limited_spans)} stretches of stroke slower than planned (see the plan's timed.limited_spans)",
    ]
    return Program(
        name=spec.program,
        scene=str(doc.get("scene") or "plan"),
        robot=robot.name,
        joint_names=robot.joint_names,
        spec=spec,
        T_flange_nozzle=T_tool,
        index=index,
        time=td.time[index],
        q_ctrl=profile.to_controller(td.joints[index]),
        spray_on=td.spray_on[index],
        timed=td,
        header=header,
        max_deviation_m=dev,
        station=doc.get(STATION_KEY),
    )


def write_files(fmt: Format, files: dict[str, bytes], out: str | os.PathLike[str]) -> list[Path]:
    """Put a program's files at ``out``: the file itself for a one-file format (its
    suffix added when ``out`` has none; a folder: inside it), ``out``'s stem with each
    file's suffix for several, or ``out`` as the folder of a bag."""
    p = Path(out)
    if fmt.folder:
        if p.exists():
            raise ExportError(f"{p} exists: a ROS 2 bag is written to a new folder", field="out")
        paths = [p / name for name in files]
    elif len(files) == 1:
        name = next(iter(files))
        paths = [p / name if p.is_dir() else p if p.suffix else p.with_suffix(Path(name).suffix)]
    else:
        stem = p / p.name if p.is_dir() else p.with_suffix("")
        paths = [stem.with_name(stem.name + "".join(Path(n).suffixes)) for n in files]
    for path, data in zip(paths, files.values()):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)
    return paths


def _problems(
    doc: dict[str, Any],
    td: TimedTrajectory,
    limits: JointLimits,
    names: tuple[str, ...],
    force: bool,
) -> list[str]:
    """What keeps a plan from being exported: its own checks' failures and the timed
    trajectory's first limit violations; raised as an :class:`ExportError` unless
    ``force`` (then the program's warning header)."""
    problems = plan_problems(doc)
    for v in limit_violations(td.time, td.joints, limits, names)[:3]:
        problems.append(f"{v['joint']} {v['kind']} {v['value']:.4g} above its limit {v['limit']:.4g} at sample {v['step']}")  # fmt: skip
    if problems and not force:
        raise ExportError(
            "the plan failed its checks (export with force to write it anyway, with a warning): "
            + "; ".join(problems[:5])
            + (f"; and {len(problems) - 5} more" if len(problems) > 5 else "")
        )
    return problems


def export_plan(
    plan: dict[str, Any] | str | os.PathLike[str],
    fmt: str | None = None,
    out: str | os.PathLike[str] | None = None,
    *,
    force: bool = False,
    speed_scale: float | None = None,
    robot_search: tuple[str | os.PathLike[str], ...] = (),
    station: int | None = None,
) -> ExportResult:
    """Write a plan as a controller program.

    Args:
        plan: the plan file (ff3d-plan/1) or its document, or a job's file
            (ff3d-cover/1, timed) and ``station`` the index of the station to write.
        fmt: a format name of :func:`ff3d.export.writers.formats` (default: the scene's
            ``export.format``, else the robot profile's ``controller``, else ros2).
        out: where to write (see :func:`write_files`); None: only return the bytes.
        force: export a plan that failed its checks, with a warning header.
        speed_scale: scale every limit of the time law (default: the scene's
            ``export.speed_scale``); another than the plan's re-times it.
        robot_search: more folders to look for a scene-relative URDF in.

    Raises:
        ExportError: the plan fails a check (without ``force``), its robot cannot be
            found or differs, or a setting is one the controller refuses.
    """
    t0 = _time.perf_counter()
    doc, folder = load_plan(plan, station=station)
    search = tuple(Path(f) for f in ((folder,) if folder else ()) + tuple(robot_search))
    robot, profile = plan_robot(doc, search)
    spec = export_spec(doc)
    format_ = _choose_format(fmt, spec, profile)
    s = spec.speed_scale if speed_scale is None else speed_scale
    limits = joint_limits(robot.velocity_limits, profile, speed_scale=s, names=robot.joint_names)
    td, retimed = plan_timed_trajectory(doc, limits)
    problems = _problems(doc, td, limits, robot.joint_names, force)
    program = build_program(doc, format_, robot, profile, td, spec)
    program.forced = problems
    files = format_.render(program)
    written = write_files(format_, files, out) if out is not None else []
    return ExportResult(
        format=format_.name,
        files=files,
        written=written,
        targets=program.n_targets,
        samples=td.n_steps,
        max_deviation_m=program.max_deviation_m,
        duration_s=td.duration_s,
        retimed=retimed,
        forced=problems,
        compute_time_s=_time.perf_counter() - t0,
    )


__all__ = [
    "DEFAULT_FORMAT",
    "ExportResult",
    "build_program",
    "export_plan",
    "export_spec",
    "load_plan",
    "plan_problems",
    "plan_robot",
    "plan_timed_trajectory",
    "write_files",
]
