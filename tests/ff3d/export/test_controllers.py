"""Controller programs written from a real timed plan (the coverage scene: eight strokes,
the spray off in the turn-arounds), read back with the parsers of ``parsers.py`` (and
yaml, csv, rosbags, rapidchecker), and held to the verified trajectory: joint count,
every target on the path (FK), joint-linear interpolation within the tolerance, the
spray switches on the strokes' ends, times strictly increasing, limits by finite
differences."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ff3d.data import robot_urdf
from ff3d.errors import ExportError
from ff3d.export.controllers import COVER_FORMAT, export_plan
from ff3d.export.cover_file import COVER_FORMAT as WRITTEN_COVER_FORMAT
from ff3d.export.writers import formats
from ff3d.kinematics.profile import RobotProfile, parse_profile
from ff3d.kinematics.robot import Robot, load_robot
from ff3d.timing.result import TimedTrajectory, finite_differences
from tests.ff3d.export.parsers import (
    Parsed,
    ParseError,
    parse_fanuc,
    parse_krl,
    parse_pac,
    parse_rapid,
    parse_urscript,
)

TOL_M = 0.5e-3  # the scene's export.tolerance_m (the default)
ROUND_M = 2e-5  # targets written to 1e-4 deg / 1e-6 rad: at most ~1e-5 m at the nozzle
DEG_FORMATS = {"rapid", "krl", "fanuc", "pac"}
#: How finely each timed format writes its move times (s): RAPID's \T and servoj's t to
#: 1 µs, Fanuc's sec to 1 ms (the arrival times rounded, so no drift).
TIME_RESOLUTION_S = {"rapid": 1e-6, "urscript": 1e-6, "fanuc": 1e-3}


@pytest.fixture(scope="module")
def arm(coverage_doc: dict[str, Any]) -> Robot:
    return load_robot(robot_urdf(coverage_doc["robot"]["name"]))


@pytest.fixture(scope="module")
def timed(coverage_doc: dict[str, Any]) -> TimedTrajectory:
    return TimedTrajectory.from_dict(coverage_doc["timed"])


def _points(robot: Robot, T_tool: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(K, L+1, 3): every link origin and the nozzle (base frame)."""
    Ts = robot.fk(q)
    return np.concatenate([Ts[:, :, :3, 3], (Ts[:, -1] @ T_tool)[:, None, :3, 3]], axis=1)


def timed_switches(td: TimedTrajectory) -> list[tuple[int, bool]]:
    """The spray's switches on the timed samples: on at k when on from k, off at the end."""
    out, prev = [], False
    for k, on in enumerate(td.spray_on[:-1]):
        if bool(on) != prev:
            out.append((k, bool(on)))
            prev = bool(on)
    if prev:
        out.append((td.n_steps - 1, False))
    return out


def parse(fmt: str, files: dict[str, bytes]) -> Parsed:
    text = {Path(n).suffix: b.decode() for n, b in files.items()}
    if fmt == "rapid":
        return parse_rapid(text[".mod"])
    if fmt == "krl":
        return parse_krl(text[".src"], text[".dat"])
    if fmt == "fanuc":
        return parse_fanuc(text[".ls"])
    if fmt == "urscript":
        return parse_urscript(text[".script"])
    return parse_pac(text[".pcs"])


def _read_back(paths: list[Path]) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in paths}


def _match(q: np.ndarray, td: TimedTrajectory) -> np.ndarray:
    """The timed sample each target is (nearest in joint space, in order)."""
    idx = np.array([int(np.argmin(np.abs(td.joints - t).max(axis=1))) for t in q])
    assert np.all(np.diff(idx) > 0), "targets must go forward along the path"
    return idx


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["rapid", "krl", "urscript", "fanuc", "pac"])
def test_vendor_program_reproduces_the_verified_trajectory(
    fmt: str, coverage_plan_file: Path, coverage_doc: dict[str, Any], arm: Robot,
    timed: TimedTrajectory, tmp_path: Path,
) -> None:  # fmt: skip
    r = export_plan(coverage_plan_file, fmt, tmp_path / "prog")
    assert r.written and all(p.is_file() for p in r.written)
    p = parse(fmt, _read_back(r.written))
    assert p.targets.shape == (r.targets, len(arm.joint_names)) == (r.targets, 6)
    assert 2 < r.targets < timed.n_steps  # targets dropped, not all
    q = np.deg2rad(p.targets) if fmt in DEG_FORMATS else p.targets
    idx = _match(q, timed)
    assert idx[0] == 0 and idx[-1] == timed.n_steps - 1
    T_tool = np.asarray(coverage_doc["tool_pose"])
    # every target on the verified path, to the rounding of the file's numbers
    on_path = np.linalg.norm(
        _points(arm, T_tool, q) - _points(arm, T_tool, timed.joints[idx]), axis=2
    )
    assert on_path.max() < ROUND_M
    # joint-linear between the targets stays within the tolerance at every timed sample
    t = timed.time
    seg = np.clip(np.searchsorted(idx, np.arange(timed.n_steps), side="right") - 1, 0, len(idx) - 2)
    a, b = idx[seg], idx[seg + 1]
    lam = (t - t[a]) / (t[b] - t[a])
    line = q[seg] + lam[:, None] * (q[seg + 1] - q[seg])
    dev = np.linalg.norm(_points(arm, T_tool, line) - _points(arm, T_tool, timed.joints), axis=2)
    assert dev.max() <= TOL_M + ROUND_M
    assert r.max_deviation_m <= TOL_M
    # the spray switches on the targets where the timed trajectory's strokes begin and end
    assert [(int(idx[k]), on) for k, on in p.switches] == timed_switches(timed)
    assert sum(on for _, on in p.switches) == 8  # the scene's eight strokes
    if p.move_times is not None:  # the timed formats: the file's times are the law's
        assert np.all(p.move_times > 0)
        res = TIME_RESOLUTION_S[fmt]
        assert np.abs(p.times - (t[idx] - t[0])).max() <= 0.5 * res + 1e-9
        # the limits by finite differences of the exported targets (at the law's times
        # where the file's resolution is coarser than the shortest moves: Fanuc's 1 ms)
        times = p.times if res < 1e-3 else t[idx]
        v, acc = finite_differences(times, q)
        assert np.all(np.abs(v) <= timed.limits.velocity * 1.02)
        assert np.all(np.abs(acc) <= timed.limits.acceleration * 1.02)
    else:  # the percentage formats: every move at or below its joints' top speed
        assert p.percents is not None and np.all((p.percents >= 1) & (p.percents <= 100))


@pytest.mark.slow
def test_rapid_passes_rapidchecker(coverage_plan_file: Path) -> None:
    from rapidchecker.check import check_format
    from rapidchecker.whitespace_checks import check_whitespace

    text = export_plan(coverage_plan_file, "rapid").files
    module = next(iter(text.values())).decode()
    assert check_format(module) == [] and check_whitespace(module) == []
    # the checker is live: the same module with one statement broken fails it
    broken = module.replace("SetDO doSpray, 1;", "SetDO doSpray, 1", 1)
    assert check_format(broken)


@pytest.mark.slow
def test_ros2_goal_is_the_timed_trajectory(
    coverage_plan_file: Path, arm: Robot, timed: TimedTrajectory, tmp_path: Path
) -> None:
    r = export_plan(coverage_plan_file, "ros2", tmp_path / "goal.yaml")
    files = _read_back(r.written)
    goal = yaml.safe_load(files["goal.yaml"])
    assert set(goal) == {"trajectory", "path_tolerance", "goal_tolerance", "goal_time_tolerance"}
    traj = goal["trajectory"]
    assert traj["joint_names"] == list(arm.joint_names)  # the URDF's, in chain order
    pts = traj["points"]
    assert len(pts) == timed.n_steps
    q = np.array([p["positions"] for p in pts])
    np.testing.assert_allclose(q, timed.joints, atol=1e-8)
    t = np.array(
        [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in pts]
    )
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in pts)
    assert np.all(np.array(pts[-1]["velocities"]) == 0.0) and np.all(
        np.array(pts[0]["velocities"]) == 0.0
    )
    v, acc = finite_differences(t, q)
    assert np.all(np.abs(v) <= timed.limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(acc) <= timed.limits.acceleration * (1 + 1e-6))
    assert np.all(np.abs([p["velocities"] for p in pts]) <= timed.limits.velocity * (1 + 1e-6))
    spray = yaml.safe_load(files["goal.spray.yaml"])
    ev = [
        (e["time_from_start"]["sec"] + 1e-9 * e["time_from_start"]["nanosec"], e["spray"])
        for e in spray["events"]
    ]
    want = [(float(timed.time[k]), on) for k, on in timed_switches(timed)]
    assert [on for _, on in ev] == [on for _, on in want]
    np.testing.assert_allclose([x for x, _ in ev], [x for x, _ in want], atol=1e-9)


@pytest.mark.slow
def test_rosbag2_reads_back_with_rosbags(
    coverage_plan_file: Path, arm: Robot, timed: TimedTrajectory, tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "bag"
    export_plan(coverage_plan_file, "rosbag2", bag)
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/joint_states", "/spray", "/joint_trajectory"}
        js = [
            (t, reader.deserialize(raw, c.msgtype))
            for c, t, raw in reader.messages([topics["/joint_states"]])
        ]
        spray = [
            (t, reader.deserialize(raw, c.msgtype).data)
            for c, t, raw in reader.messages([topics["/spray"]])
        ]
        trajs = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages([topics["/joint_trajectory"]])
        ]
    assert len(js) == timed.n_steps
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in js])
    np.testing.assert_allclose(stamps, timed.time, atol=1e-9)
    np.testing.assert_allclose(np.array([t for t, _ in js]) * 1e-9, timed.time, atol=1e-9)
    assert list(js[0][1].name) == list(arm.joint_names)
    np.testing.assert_array_equal(np.array([m.position for _, m in js]), timed.joints)
    assert [d for _, d in spray] == [on for _, on in timed_switches(timed)]
    assert len(trajs) == 1 and len(trajs[0].points) == timed.n_steps


@pytest.mark.slow
def test_csv_is_the_timed_trajectory(coverage_plan_file: Path, timed: TimedTrajectory) -> None:
    text = next(iter(export_plan(coverage_plan_file, "csv").files.values())).decode()
    rows = list(csv.reader(line for line in io.StringIO(text) if not line.startswith("#")))
    assert (
        rows[0][:7] == ["time_s", "j1", "j2", "j3", "j4", "j5", "j6"] and rows[0][-1] == "spray_on"
    )
    table = np.array(rows[1:], dtype=float)
    assert len(table) == timed.n_steps and np.all(np.diff(table[:, 0]) > 0)
    np.testing.assert_allclose(table[:, 1:7], timed.joints, atol=1e-8)
    np.testing.assert_array_equal(table[:, -1].astype(bool), timed.spray_on)


def test_the_job_format_read_is_the_one_written() -> None:
    assert COVER_FORMAT == WRITTEN_COVER_FORMAT


def test_registry_names_every_format() -> None:
    table = formats()
    assert set(table) == {"rapid", "krl", "urscript", "fanuc", "pac", "ros2", "rosbag2", "csv"}
    for f in table.values():
        assert f.suffixes and f.description and f.loads_with


# ---------------------------------------------------------------------------------------
# the axis convention: a profile's signs, offsets and Fanuc's J2/J3 coupling


@pytest.mark.slow
def test_fanuc_targets_are_in_the_controllers_axis_convention(
    coverage_doc: dict[str, Any], timed: TimedTrajectory, tmp_path: Path
) -> None:
    arm_dir = tmp_path / "scene" / "arm"
    arm_dir.mkdir(parents=True)
    src = robot_urdf("denso_vs6556")
    (arm_dir / src.name).write_bytes(src.read_bytes())
    profile_doc = {
        "format": "ff3d-robot-profile/1", "controller": "fanuc",
        "axes": {"sign": [1, -1, 1, -1, 1, 1], "offset_rad": [0, 0.5, -0.25, 0, 0, 0.1],
                 "coupling": [{"joint": 3, "from": 2, "factor": 1.0}]},
    }  # fmt: skip
    (arm_dir / "profile.yaml").write_text(yaml.safe_dump(profile_doc))
    doc = json.loads(json.dumps(coverage_doc))
    doc["robot"] |= {"name": None, "urdf": f"arm/{src.name}", "scene_dir": str(tmp_path / "scene")}
    r = export_plan(doc)  # the profile's controller is the default format
    assert r.format == "fanuc"
    p = parse_fanuc(next(iter(r.files.values())).decode())
    profile: RobotProfile = parse_profile(profile_doc, "profile.yaml")
    q = profile.from_controller(np.deg2rad(p.targets))
    idx = _match(q, timed)
    np.testing.assert_allclose(q, timed.joints[idx], atol=2e-3 * np.pi / 180)  # .ls: 1e-3 deg
    c = np.deg2rad(p.targets)  # J3 on the controller is the URDF's J3 plus J2 (sign, offset)
    np.testing.assert_allclose(c[:, 2], timed.joints[idx, 2] - 0.25 + timed.joints[idx, 1], atol=1e-5)  # fmt: skip
    assert not np.allclose(c, timed.joints[idx], atol=1e-3)


# ---------------------------------------------------------------------------------------
# what is refused, and what force writes


def _doc(coverage_doc: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(coverage_doc))


@pytest.mark.slow
def test_a_plan_with_a_collision_is_refused_unless_forced(coverage_doc: dict[str, Any]) -> None:
    doc = _doc(coverage_doc)
    doc["summary"]["collisions"] = [{"body": "link_5", "obstacle": "flank", "first_step": 40,
                                     "last_step": 42, "min_distance_m": -0.003}]  # fmt: skip
    with pytest.raises(ExportError, match=r"collision: link_5 with flank at steps 40\.\.42"):
        export_plan(doc, "rapid")
    r = export_plan(doc, "rapid", force=True)
    text = next(iter(r.files.values())).decode()
    assert r.forced and "EXPORTED WITH --force" in text.splitlines()[2]
    assert "collision: link_5 with flank" in text


def test_an_untimed_plan_is_refused(coverage_doc: dict[str, Any]) -> None:
    doc = _doc(coverage_doc)
    del doc["timed"]
    with pytest.raises(ExportError, match="no timed trajectory"):
        export_plan(doc, "ros2")
    r = export_plan(doc, "ros2", force=True)
    assert r.retimed and r.forced  # timed now, exported with the warning


@pytest.mark.slow
def test_a_jobs_station_is_exported_and_a_plan_has_none(coverage_doc: dict[str, Any]) -> None:
    job = {"format": COVER_FORMAT, "stations": [{"index": 0, "plan": _doc(coverage_doc)},
                                                {"index": 1, "plan": _doc(coverage_doc)}]}  # fmt: skip
    job["stations"][1]["plan"]["export"]["speed_scale"] = 0.5
    one, two = (export_plan(job, "ros2", station=k) for k in (0, 1))
    assert two.duration_s > 1.5 * one.duration_s  # station 1's own plan, at half speed
    with pytest.raises(ExportError, match=r"the job has 2 stations: choose one \(station 0..1\)"):
        export_plan(job, "ros2")
    with pytest.raises(ExportError, match=r"no station 5: the job has 2"):
        export_plan(job, "ros2", station=5)
    with pytest.raises(ExportError, match="a station is chosen in a job's file"):
        export_plan(_doc(coverage_doc), "ros2", station=0)


@pytest.mark.slow
def test_a_collision_between_samples_is_refused(coverage_doc: dict[str, Any]) -> None:
    doc = _doc(coverage_doc)
    doc["timed"]["verification"]["collisions"] = [{"body": "stream", "obstacle": "ventilator", "first_tau_s": 12.3, "last_tau_s": 12.4, "min_distance_m": 0.0}]  # fmt: skip
    with pytest.raises(ExportError, match="collision between samples: stream with ventilator"):
        export_plan(doc, "krl")


def test_a_robot_whose_urdf_changed_is_refused(coverage_doc: dict[str, Any]) -> None:
    doc = _doc(coverage_doc)
    doc["robot"]["digest"] = "sha256:" + "0" * 64
    with pytest.raises(ExportError, match="not the URDF the plan was made with") as e:
        export_plan(doc, "rapid")
    assert e.value.field == "robot.digest"


@pytest.mark.slow
def test_a_robot_that_cannot_be_found_is_refused(
    coverage_doc: dict[str, Any], tmp_path: Path
) -> None:
    doc = _doc(coverage_doc)
    doc["robot"]["name"] = "no_such_robot"
    with pytest.raises(ExportError, match="'no_such_robot' not found"):
        export_plan(doc, "rapid")
    doc["robot"] |= {"name": None, "urdf": "urdf/arm.urdf", "scene_dir": str(tmp_path)}
    with pytest.raises(
        ExportError, match=r"robot URDF 'urdf/arm.urdf' not found; looked at .*urdf/arm.urdf"
    ):
        export_plan(doc, "rapid")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("fmt", "key", "value", "message"),
    [
        ("urscript", "spray_output", 8, "addresses digital outputs 0..7, not 8"),
        ("krl", "spray_output", 0, "addresses digital outputs 1..4096, not 0"),
        ("rapid", "program", "1spray", "is not a RAPID program name"),
        ("krl", "program", "a_program_name_of_more_than_24", "is not a KRL program name"),
        ("rapid", "spray_signal", "do spray", "is not a RAPID name"),
    ],
)
def test_settings_the_controller_refuses(
    coverage_doc: dict[str, Any], fmt: str, key: str, value: Any, message: str
) -> None:
    doc = _doc(coverage_doc)
    doc["export"][key] = value
    with pytest.raises(ExportError, match=message) as e:
        export_plan(doc, fmt)
    assert e.value.field == f"export.{key}"


@pytest.mark.slow
def test_a_speed_scale_retimes_the_same_path(
    coverage_doc: dict[str, Any], timed: TimedTrajectory
) -> None:
    r = export_plan(coverage_doc, "ros2", speed_scale=0.25)
    assert r.retimed and not r.forced
    np.testing.assert_allclose(r.duration_s, timed.duration_s / 0.25, rtol=1e-5)
    goal = yaml.safe_load(r.files[next(n for n in r.files if not n.endswith("spray.yaml"))])
    q = np.array([p["positions"] for p in goal["trajectory"]["points"]])
    np.testing.assert_allclose(q, timed.joints, atol=1e-8)  # the same samples, slower


def test_an_unknown_format_names_the_formats(coverage_doc: dict[str, Any]) -> None:
    with pytest.raises(ExportError, match="no format 'gcode'; formats: rapid, krl"):
        export_plan(coverage_doc, "gcode")


def test_the_parsers_refuse_what_they_do_not_know() -> None:
    with pytest.raises(ParseError):
        parse_urscript("def p():\n  movel(p[0,0,0,0,0,0])\nend\n")
    with pytest.raises(ParseError):
        parse_pac('\'!TITLE "p"\r\nSub Main\r\n\tGo P1\r\nEnd Sub\r\n')
