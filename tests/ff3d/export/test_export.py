"""The plan file, the joints CSV, the figure, the summary table and the scene GLB."""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
import yaml

from ff3d.data import data_root, scene_file, write_atomic
from ff3d.export import plan_file
from ff3d.export.figure import (
    field_force_magnitude,
    plan_figure,
    plan_figure_png,
    write_plan_figure,
)
from ff3d.export.glb import scene_glb, write_scene_glb
from ff3d.export.joints_csv import joints_csv_bytes, joints_csv_header, write_joints_csv
from ff3d.export.plan_file import (
    PLAN_FORMAT,
    SUMMARY_KEYS,
    json_safe,
    plan_json_bytes,
    plan_to_dict,
    write_plan_json,
)
from ff3d.export.tables import summary_table
from ff3d.geometry import transforms as tf
from ff3d.pipeline.plan import plan
from ff3d.planning.stream import BRANCH_NAMES
from ff3d.planning.trajectory import Trajectory
from ff3d.scene import Scene, load_scene, scene_from_dict

ROOT = Path(__file__).resolve().parents[3]
PLAN_FORMAT_DOC = ROOT / "docs" / "plan-format.md"

#: The top-level keys of docs/plan-format.md, in its order.
PLAN_KEYS = (
    "format",
    "scene",
    "robot_urdf",
    "base_pose",
    "tool_pose",
    "joint_names",
    "field_names",
    "obstacle_names",
    "dt_s",
    "stream_length_m",
    "stream_length_range_m",
    "fields",
    "path_waypoints",
    "path_polyline",
    "time",
    "joints",
    "spot",
    "stream_dir",
    "nozzle",
    "stream_length",
    "cx",
    "force",
    "min_point",
    "min_obstacle",
    "moment",
    "branch",
    "clearance_m",
    "summary",
)
VERIFY_KEYS = (
    "min_clearance_m",
    "collisions",
    "joint_limit_violations",
    "joint_speed_violations",
    "verify_time_s",
)


# ---------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="module")
def case1() -> Scene:
    return load_scene(scene_file("case1_ceiling"))


@pytest.fixture(scope="module")
def traj(case1: Scene) -> Trajectory:
    return plan(case1)


@pytest.fixture(scope="module")
def traj_off(case1: Scene) -> Trajectory:
    return plan(case1.replace(planner=dataclasses.replace(case1.planner, fields=False)))


class FakeVerification:
    """What the export reads of ``ff3d.planning.trajectory.Verification``: ``clearance`` (T,),
    ``summary()`` and what the summary's warnings name (the collisions, the colliding
    steps, the violations), so the verified branch of the export is tested without the
    verifier."""

    def __init__(self, clearance: np.ndarray):
        self.clearance = clearance
        self.n_steps = len(clearance)
        self.colliding = np.zeros(self.n_steps, dtype=bool)
        self.colliding[3:6] = True
        self.collisions = [
            {
                "body": "link3",
                "obstacle": "wall",
                "first_step": 3,
                "last_step": 5,
                "first_time_s": 0.3,
                "last_time_s": 0.5,
                "min_distance_m": 0.0,
            }
        ]
        self.joint_limit_violations: list[dict[str, Any]] = []
        self.joint_speed_violations: list[dict[str, Any]] = []

    def summary(self) -> dict[str, Any]:
        return {
            "min_clearance_m": float(np.min(self.clearance)),
            "collisions": self.collisions,
            "joint_limit_violations": self.joint_limit_violations,
            "joint_speed_violations": self.joint_speed_violations,
            "verify_time_s": 0.25,
        }


@pytest.fixture
def verified(traj: Trajectory) -> Trajectory:
    v = dataclasses.replace(traj)
    v.verification = FakeVerification(0.05 + 0.04 * np.sin(traj.time))
    return v


def _dump(d: dict[str, Any]) -> dict[str, Any]:
    """Through strict JSON and back (fails on NaN, inf and non-JSON types)."""
    return json.loads(json.dumps(d, allow_nan=False))


# ---------------------------------------------------------------------------------------
# the plan dict


def test_plan_keys_follow_the_documented_contract() -> None:
    text = PLAN_FORMAT_DOC.read_text()
    table = re.findall(r"^\| `([a-z_]+)` \|", text, flags=re.M)
    coverage = ("spray_on", "spot_speed_mps", "coat")  # a coverage plan's, after summary
    timed = ("robot", "export", "timed")  # a timed plan's, last (their own sections below)
    assert tuple(table) == PLAN_KEYS + coverage + timed
    assert "ends in the last\nthree keys: `robot`" in text
    m = re.search(r"`summary` keys \(.*?\):\s*`([^`]+)`", text, flags=re.S)
    assert m is not None
    flat = re.sub(r"\{[^}]*\}|\[[^\]]*\]", "", m.group(1))  # drop the nested keys
    documented = [k.strip() for k in flat.split(",")]
    assert tuple(documented) == (*SUMMARY_KEYS, "coat")  # coat: a coverage plan's only


def test_plan_dict_has_every_key_with_its_shape(traj: Trajectory, case1: Scene) -> None:
    d = _dump(plan_to_dict(traj))
    assert tuple(d) == PLAN_KEYS
    T, F = traj.n_steps, len(case1.fields)
    N = len(case1.path.waypoints) if case1.path else 0
    assert T > 1
    assert d["format"] == PLAN_FORMAT == "ff3d-plan/1"
    assert d["scene"] == case1.name
    assert np.shape(d["base_pose"]) == (4, 4) and np.shape(d["tool_pose"]) == (4, 4)
    np.testing.assert_array_equal(d["base_pose"], case1.robot.T_world_base)
    np.testing.assert_array_equal(d["tool_pose"], case1.robot.T_flange_nozzle)
    assert len(d["joint_names"]) == 6 and all(isinstance(n, str) for n in d["joint_names"])
    assert d["field_names"] == [f.name for f in case1.fields]
    assert d["obstacle_names"] == [o.name for o in case1.obstacles]
    assert d["dt_s"] == case1.planner.dt_s
    assert d["stream_length_m"] == case1.stream.length_m
    assert d["fields"] is True
    assert np.shape(d["path_waypoints"]) == (N, 3)
    assert np.shape(d["path_polyline"])[1] == 3 and len(d["path_polyline"]) >= N
    assert np.shape(d["time"]) == (T,)
    for key in ("spot", "stream_dir", "nozzle", "moment"):
        assert np.shape(d[key]) == (T, 3), key
    assert np.shape(d["joints"]) == (T, 6)
    assert np.shape(d["cx"]) == (T, F) and np.shape(d["min_obstacle"]) == (T, F)
    assert np.shape(d["force"]) == (T, F, 3) and np.shape(d["min_point"]) == (T, F, 3)
    assert len(d["branch"]) == T
    assert d["clearance_m"] is None  # not verified


def test_plan_dict_values_are_the_trajectory(traj: Trajectory) -> None:
    d = _dump(plan_to_dict(traj))
    # JSON round-trips float64 exactly (repr), so equality is exact
    np.testing.assert_array_equal(d["spot"], traj.spot)
    np.testing.assert_array_equal(d["joints"], traj.joints)
    np.testing.assert_array_equal(d["time"], traj.time)
    np.testing.assert_array_equal(d["nozzle"], traj.nozzle)
    np.testing.assert_array_equal(d["force"], traj.force)
    np.testing.assert_array_equal(d["moment"], traj.moment)
    np.testing.assert_array_equal(d["min_obstacle"], traj.min_obstacle)
    np.testing.assert_array_equal(d["path_waypoints"], traj.path.waypoints)
    np.testing.assert_array_equal(d["path_polyline"], traj.path.points)
    sd = np.array(d["stream_dir"])
    np.testing.assert_allclose(np.linalg.norm(sd, axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(sd, traj.R_stream[:, :, 2])
    # the stream ends on the spot: nozzle + l_s * dir = spot
    np.testing.assert_allclose(
        np.array(d["nozzle"]) + d["stream_length_m"] * sd, d["spot"], atol=1e-12
    )
    assert d["branch"] == [BRANCH_NAMES[b] for b in traj.branch]
    assert set(d["branch"]) <= {"spring", "repulsive", "sum"}
    assert all(-1 <= o < len(d["obstacle_names"]) for row in d["min_obstacle"] for o in row)
    urdf = data_root() / d["robot_urdf"]
    assert not Path(d["robot_urdf"]).is_absolute() and urdf.is_file()
    assert d["robot_urdf"].endswith(".urdf")


@pytest.mark.slow
def test_plan_summary_has_every_key_null_when_unverified(traj: Trajectory) -> None:
    s = _dump(plan_to_dict(traj))["summary"]
    assert tuple(s) == tuple(k for k in traj.summary()) + tuple(
        k for k in SUMMARY_KEYS if k not in traj.summary()
    )
    assert set(s) == set(SUMMARY_KEYS)
    for key in VERIFY_KEYS:
        assert s[key] is None, key
    assert s["steps"] == traj.n_steps and s["completed"] is (traj.ik_failure is None)
    assert s["scene"] == traj.scene.name
    assert set(s["min_cx"]) == set(traj.field_names) == set(s["max_force"])
    assert len(s["ik_failures"]) == (0 if s["completed"] else 1)


def test_plan_dict_with_verification(verified: Trajectory) -> None:
    d = _dump(plan_to_dict(verified))
    assert np.shape(d["clearance_m"]) == (verified.n_steps,)
    np.testing.assert_array_equal(d["clearance_m"], verified.verification.clearance)
    s = d["summary"]
    assert s["min_clearance_m"] == pytest.approx(float(np.min(verified.verification.clearance)))
    assert s["verify_time_s"] == 0.25
    assert s["collisions"][0]["obstacle"] == "wall"


def test_links_without_obstacle_are_null_not_nan(traj: Trajectory) -> None:
    t = dataclasses.replace(
        traj,
        cx=traj.cx.copy(),
        min_point=traj.min_point.copy(),
        min_obstacle=traj.min_obstacle.copy(),
        moment=traj.moment.copy(),
    )
    # what the engine records for a link with no active obstacle: (inf, nan, -1)
    t.cx[:, 1] = np.inf
    t.min_point[:, 1] = np.nan
    t.min_obstacle[:, 1] = -1
    t.moment[0, 0] = np.nan  # any stray non-finite value becomes null, too
    d = plan_to_dict(t)
    json.dumps(d, allow_nan=False)
    assert all(row[1] is None for row in d["cx"])
    assert all(row[1] is None for row in d["min_point"])
    assert all(row[1] == -1 for row in d["min_obstacle"])
    assert all(row[0] is not None for row in d["cx"])
    assert d["moment"][0][0] is None
    assert d["summary"]["min_cx"][t.field_names[1]] is None


def test_json_safe() -> None:
    out = json_safe(
        {
            "a": np.array([[1.0, np.nan], [np.inf, -np.inf]]),
            "b": np.float32(0.5),
            "c": np.int64(3),
            "d": (np.bool_(True), None, "x"),
            "e": {1: Path("robots/x.urdf")},
        }
    )
    assert out == {
        "a": [[1.0, None], [None, None]],
        "b": 0.5,
        "c": 3,
        "d": [True, None, "x"],
        "e": {"1": "robots/x.urdf"},
    }
    assert type(out["c"]) is int and type(out["d"][0]) is bool
    with pytest.raises(TypeError, match="object"):
        json_safe(object())


@pytest.mark.slow
def test_write_plan_json(traj: Trajectory, tmp_path: Path) -> None:
    p = tmp_path / "plan.json"
    write_plan_json(traj, p)
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == _dump(plan_to_dict(traj))
    # the file is exactly the bytes: one compact line and a newline
    assert p.read_bytes() == plan_json_bytes(traj)
    assert text.endswith("}\n") and text.count("\n") == 1 and ": " not in text[:200]
    assert os.listdir(tmp_path) == ["plan.json"]  # no temporary file left


# ---------------------------------------------------------------------------------------
# atomic files


def test_a_failure_producing_the_bytes_leaves_the_file_untouched(
    traj: Trajectory, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = tmp_path / "plan.json"
    p.write_bytes(b"the plan of yesterday\n")

    def broken(_traj: Trajectory) -> dict[str, Any]:
        raise RuntimeError("the planner's arrays went away halfway")

    monkeypatch.setattr(plan_file, "plan_to_dict", broken)
    with pytest.raises(RuntimeError, match="halfway"):
        write_plan_json(traj, p)
    assert p.read_bytes() == b"the plan of yesterday\n"
    assert os.listdir(tmp_path) == ["plan.json"]


@pytest.mark.parametrize("fails", ["fsync", "replace"])
def test_a_failure_writing_leaves_the_file_untouched_and_no_temporary_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fails: str
) -> None:
    p = tmp_path / "plan.json"
    p.write_bytes(b"old")
    written: list[str] = []
    real = getattr(os, fails)

    def boom(*args: Any) -> None:
        # the temporary file exists, in the same folder, with the new bytes so far
        written.extend(n for n in os.listdir(tmp_path) if n != "plan.json")
        raise OSError(28, "No space left on device", args[0] if fails == "replace" else None)

    monkeypatch.setattr(os, fails, boom)
    with pytest.raises(OSError, match="No space left") as e:
        write_atomic(p, b"new " * 1000)
    monkeypatch.setattr(os, fails, real)
    assert written and written[0].startswith(".plan.json.") and written[0].endswith(".tmp")
    assert p.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["plan.json"]
    if fails == "replace":  # the error names the file asked for, not the temporary one
        assert e.value.filename == str(p)


def test_an_interrupt_while_writing_leaves_no_temporary_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def interrupted(_fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(tmp_path / "a.csv", b"x")
    assert os.listdir(tmp_path) == []


def test_write_atomic_replaces_keeps_the_mode_and_writes_through_links(tmp_path: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    p = tmp_path / "a.json"
    write_atomic(p, b"1")
    assert p.read_bytes() == b"1"
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() would create it
    p.chmod(0o640)
    write_atomic(p, b"2")
    assert p.read_bytes() == b"2" and p.stat().st_mode & 0o777 == 0o640
    link = tmp_path / "latest.json"
    link.symlink_to(p)
    write_atomic(link, b"3")
    assert link.is_symlink() and p.read_bytes() == b"3"
    assert sorted(os.listdir(tmp_path)) == ["a.json", "latest.json"]


def test_write_atomic_into_a_missing_folder_names_the_file(tmp_path: Path) -> None:
    target = tmp_path / "no" / "plan.json"
    with pytest.raises(FileNotFoundError) as e:
        write_atomic(target, b"x")
    assert e.value.filename == str(target)


# ---------------------------------------------------------------------------------------
# CSV


def test_joints_csv(traj: Trajectory, tmp_path: Path) -> None:
    p = tmp_path / "joints.csv"
    write_joints_csv(traj, p)
    assert p.read_bytes() == joints_csv_bytes(traj)
    assert p.read_bytes().count(b"\r\n") == traj.n_steps + 1  # csv's line ends
    with open(p, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    names = traj.field_names
    assert header == joints_csv_header(names)
    assert header[:7] == ["time_s", "j1", "j2", "j3", "j4", "j5", "j6"]
    assert header[7:16] == [f"{w}_{a}" for w in ("spot", "nozzle", "dir") for a in "xyz"]
    assert header[16:] == [f"cx_{n}" for n in names]
    assert len(body) == traj.n_steps
    table = np.array(body, dtype=np.float64)
    np.testing.assert_array_equal(table[:, 0], traj.time)
    np.testing.assert_array_equal(table[:, 1:7], traj.joints)
    np.testing.assert_array_equal(table[:, 7:10], traj.spot)
    np.testing.assert_array_equal(table[:, 10:13], traj.nozzle)
    np.testing.assert_array_equal(table[:, 13:16], traj.stream_dir)
    np.testing.assert_array_equal(table[:, 16:], traj.cx)


def test_joints_csv_leaves_cx_empty_without_obstacle(traj: Trajectory, tmp_path: Path) -> None:
    t = dataclasses.replace(traj, cx=traj.cx.copy(), min_obstacle=traj.min_obstacle.copy())
    t.cx[:, 0] = np.inf
    t.min_obstacle[:, 0] = -1
    write_joints_csv(t, tmp_path / "j.csv")
    with open(tmp_path / "j.csv", newline="") as fh:
        body = list(csv.reader(fh))[1:]
    assert all(row[16] == "" for row in body)
    assert all(row[17] != "" for row in body)


# ---------------------------------------------------------------------------------------
# figure and table


def _read_png(path_or_bytes: Path | bytes) -> np.ndarray:
    import matplotlib.image as mpimg

    src = io.BytesIO(path_or_bytes) if isinstance(path_or_bytes, bytes) else path_or_bytes
    return np.asarray(mpimg.imread(src, format="png"))


@pytest.mark.slow
def test_plan_figure(traj: Trajectory, tmp_path: Path) -> None:
    p = tmp_path / "fig.png"
    write_plan_figure(traj, p)
    assert p.read_bytes() == plan_figure_png(traj)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert p.stat().st_size > 30_000
    img = _read_png(p)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert img.shape[0] > 600 and img.shape[1] > 800
    assert float(img[..., :3].std()) > 0.05  # not a blank canvas
    # five panels without verification (joints, nozzle speed, spot speed, force, the
    # stream's angular acceleration)
    assert img.shape[0] == round((2.3 * 5 + 1.0) * 100)


@pytest.mark.slow
def test_plan_figure_compare_and_verified(
    traj_off: Trajectory, verified: Trajectory, tmp_path: Path
) -> None:
    data = plan_figure_png(verified, compare=traj_off)
    img = _read_png(data)
    assert img.shape[0] == round((2.3 * 6 + 1.0) * 100)  # + the clearance panel
    assert float(img[..., :3].std()) > 0.05
    buf = io.BytesIO()
    plan_figure(verified, buf, compare=traj_off)
    assert buf.getvalue() == data


@pytest.mark.slow
def test_export_imports_matplotlib_lazily_and_never_pyplot(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "import ff3d.export.figure as ex\n"
        "assert 'matplotlib' not in sys.modules, 'import ff3d.export.figure loaded matplotlib'\n"
        "from ff3d.data import scene_file\n"
        "from ff3d.pipeline.plan import plan\n"
        "from ff3d.scene import load_scene\n"
        "ex.write_plan_figure(plan(load_scene(scene_file('case1_ceiling'))), sys.argv[1])\n"
        "assert 'matplotlib' in sys.modules\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'plan_figure used pyplot'\n"
    )
    out = tmp_path / "f.png"
    r = subprocess.run(
        [sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 30_000


def test_fields_off_force_panel_shows_what_would_act(
    traj: Trajectory, traj_off: Trajectory
) -> None:
    np.testing.assert_array_equal(traj_off.force_magnitude, 0.0)
    np.testing.assert_array_equal(field_force_magnitude(traj), traj.force_magnitude)
    would = field_force_magnitude(traj_off)
    assert would.shape == (traj_off.n_steps, len(traj_off.field_names))
    # the same formula the planner applies, so where both plans are in the same state the
    # would-be force equals the acting one (step 0: same start, same Cx)
    np.testing.assert_allclose(would[0], traj.force_magnitude[0], atol=1e-12)
    assert np.all((would >= 0) & (would <= max(f.kf for f in traj_off.scene.fields)))


def test_summary_table(traj: Trajectory, traj_off: Trajectory, verified: Trajectory) -> None:
    text = summary_table(traj.summary())
    lines = text.splitlines()
    assert len({len(line) for line in lines}) == 1  # fixed width
    assert traj.scene.name in text
    for label in ("steps", "simulated time", "path length", "nozzle speed max", "IK failures"):
        assert label in text
    for name in traj.field_names:
        assert f"min Cx {name}" in text and f"max force {name}" in text
    assert f"{traj.summary()['sim_time_s']:.4f} s" in text

    both = summary_table(traj.summary(), compare=traj_off.summary())
    head = both.splitlines()[1]
    assert "fields on" in head and "fields off" in head
    assert len({len(line) for line in both.splitlines()}) == 1

    v = summary_table(verified.summary())
    assert "collision: link3 with wall, steps 3-5" in v
    assert "min clearance" in v


# ---------------------------------------------------------------------------------------
# the scene as GLB


def _glb_scene(tmp_path: Path) -> Scene:
    box = trimesh.creation.box(extents=(0.2, 0.4, 0.1))
    box.export(tmp_path / "part.stl")
    doc = yaml.safe_load(scene_file("case1_ceiling").read_text())
    doc = copy.deepcopy(doc)
    doc["obstacles"] = [
        {
            "name": "plate",
            "box": {"size": [2.0, 1.0, 0.1]},
            "pose": {"xyz": [0.5, 0.0, 3.0], "rpy": [0.0, 0.0, math.pi / 2]},
            "work_surface": True,
            "color": [0.9, 0.1, 0.2],
        },
        {
            "name": "duct",
            "cylinder": {"radius": 0.1, "length": 2.0, "sections": 64},
            "pose": {"xyz": [0.3, -0.4, 2.8], "rpy": [0.0, math.pi / 2, 0.0]},
        },
        {
            "name": "part",
            "mesh": {"file": "part.stl", "scale": 2.0},
            "pose": {"xyz": [-0.5, 0.5, 2.5]},
            "color": [0.1, 0.8, 0.3],
        },
    ]
    doc.pop("path", None)
    return scene_from_dict(doc, source=str(tmp_path / "s.yaml"), base_dir=tmp_path)


def test_scene_glb_world_geometry(tmp_path: Path) -> None:
    scene = _glb_scene(tmp_path)
    path = tmp_path / "scene.glb"
    write_scene_glb(scene, path)
    assert path.read_bytes()[:4] == b"glTF"
    assert path.read_bytes() == scene_glb(scene)
    loaded = trimesh.load(path)
    assert isinstance(loaded, trimesh.Scene)
    assert sorted(loaded.geometry) == sorted(o.name for o in scene.obstacles)
    assert sorted(loaded.graph.nodes_geometry) == sorted(o.name for o in scene.obstacles)
    dumped = {
        loaded.graph[n][1]: loaded.geometry[loaded.graph[n][1]]
        .copy()
        .apply_transform(loaded.graph[n][0])
        for n in loaded.graph.nodes_geometry
    }
    # the plate, turned 90 deg about z: x extent 1.0, y extent 2.0 (GLB stores float32)
    np.testing.assert_allclose(
        dumped["plate"].bounds, [[0.0, -1.0, 2.95], [1.0, 1.0, 3.05]], atol=1e-6
    )
    # the duct along world x after the 90 deg pitch; 64 sections put vertices at +-r
    np.testing.assert_allclose(
        dumped["duct"].bounds, [[-0.7, -0.5, 2.7], [1.3, -0.3, 2.9]], atol=1e-6
    )
    # the mesh file, scaled by 2 and moved
    np.testing.assert_allclose(
        dumped["part"].bounds, [[-0.7, 0.1, 2.4], [-0.3, 0.9, 2.6]], atol=1e-6
    )
    np.testing.assert_allclose(loaded.bounds, [[-0.7, -1.0, 2.4], [1.3, 1.0, 3.05]], atol=1e-6)
    # the triangles are the planner's own, in world coordinates
    from ff3d.scene import SceneGeometry

    geo = SceneGeometry(scene)
    for i, o in enumerate(scene.obstacles):
        np.testing.assert_allclose(
            np.sort(dumped[o.name].vertices, axis=0),
            np.sort(geo.world_mesh(i).vertices, axis=0),
            atol=1e-6,
        )
        color = dumped[o.name].visual.material.baseColorFactor
        np.testing.assert_allclose(np.asarray(color[:3]) / 255.0, o.color, atol=1 / 255)


def test_scene_glb_of_case1(case1: Scene) -> None:
    loaded = trimesh.load(io.BytesIO(scene_glb(case1)), file_type="glb")
    assert sorted(loaded.geometry) == sorted(o.name for o in case1.obstacles)
    from ff3d.scene import SceneGeometry

    geo = SceneGeometry(case1)
    world = np.vstack([geo.world_mesh(i).bounds for i in range(len(case1.obstacles))])
    np.testing.assert_allclose(loaded.bounds, [world.min(axis=0), world.max(axis=0)], atol=1e-5)


def test_scene_glb_pose_with_rotation_matches_transform() -> None:
    # a sanity check of the expected-bounds arithmetic used above
    T = tf.make_pose(tf.matrix_from_rpy((0.0, 0.0, math.pi / 2)), (0.5, 0.0, 3.0))
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-0.5, 0.5) for z in (-0.05, 0.05)])
    w = tf.transform_points(T, corners)
    np.testing.assert_allclose(w.min(axis=0), [0.0, -1.0, 2.95], atol=1e-12)
