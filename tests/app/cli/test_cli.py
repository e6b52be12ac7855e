"""The ``ff3d`` command: in-process through ``main([...])`` and once as the installed script."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
import yaml

from app.main import main
from app.service.kernels import WARM_UP_SCENE
from ff3d.data import scene_file

CASE1 = scene_file("case1_ceiling")


def _script() -> list[str]:
    exe = Path(sys.executable).parent / "ff3d"
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "app.main"]


def _scene_doc(**extra: Any) -> dict[str, Any]:
    """The API's warm-up scene (the arm under a ceiling, a duct beside the path) with the
    duct closer and a longer path, so that the duct's field pushes the stream."""
    doc: dict[str, Any] = copy.deepcopy(WARM_UP_SCENE)
    doc["name"] = "cli_test"
    doc["stream"]["spot_margin_m"] = 0.02
    duct = doc["obstacles"][1]
    duct["cylinder"]["radius"] = 0.08
    duct["pose"]["xyz"] = [0.3, -0.30, 2.85]
    doc["path"]["waypoints"] = [[0.25, -0.2, 2.97], [0.25, 0.2, 2.97], [0.4, 0.2, 2.97]]
    doc.update(extra)
    return doc


def _write(tmp_path: Path, doc: dict[str, Any], name: str = "scene.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------------------------------
# plan


def _exit_code_of(d: dict[str, Any]) -> int:
    """What ``ff3d plan`` must return for this plan: 0 completed, 1 stopped by IK."""
    return 0 if d["summary"]["completed"] else 1


@pytest.mark.slow
@pytest.mark.parametrize("which", ["case1_ceiling", "own scene"])
def test_plan_writes_plan_csv_and_figure(
    which: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = CASE1 if which == "case1_ceiling" else _write(tmp_path, _scene_doc())
    out, csv_path, png = tmp_path / "plan.json", tmp_path / "joints.csv", tmp_path / "fig.png"
    rc, stdout, stderr = _run(
        capsys, "plan", str(scene), "--out", str(out), "--csv", str(csv_path), "--plot", str(png)
    )
    assert "Traceback" not in stderr
    d = json.loads(out.read_text())
    # case 1 is being redesigned: whether it completes is its business, the exit code
    # must agree with it; the own scene is known to complete
    assert rc == _exit_code_of(d), stderr
    if which == "own scene":
        assert rc == 0 and d["summary"]["completed"] is True
        assert d["summary"]["repulsive_steps"] > 0 and "repulsive" in d["branch"]
    else:
        assert d["scene"] == "case1_ceiling"
    T = d["summary"]["steps"]
    assert d["format"] == "ff3d-plan/1"
    assert np.shape(d["joints"]) == (T, 6) and np.shape(d["spot"]) == (T, 3)
    assert d["fields"] is True
    # the summary table on stdout carries the plan's numbers
    assert d["scene"] in stdout
    assert f"{d['summary']['path_length_m']:.4f} m" in stdout
    assert f"{d['summary']['sim_time_s']:.4f} s" in stdout
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("time_s,j1,j2,j3,j4,j5,j6,spot_x")
    assert len(lines) == T + 1
    assert png.stat().st_size > 30_000
    assert np.shape(d["clearance_m"]) == (T,)
    assert d["summary"]["min_clearance_m"] is not None
    assert isinstance(d["summary"]["collisions"], list)


def test_plan_no_field_and_no_verify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "off.json"
    rc, _, stderr = _run(
        capsys,
        "plan",
        str(_write(tmp_path, _scene_doc())),
        "--no-field",
        "--no-verify",
        "--out",
        str(out),
    )
    assert rc == 0, stderr
    assert "warning" not in stderr  # --no-verify: no complaint about the verifier
    d = json.loads(out.read_text())
    assert d["fields"] is False and d["summary"]["fields"] is False
    np.testing.assert_array_equal(d["force"], 0.0)
    assert set(d["branch"]) == {"spring"}
    assert d["clearance_m"] is None and d["summary"]["min_clearance_m"] is None
    # fields off: the stream follows the planned orientation (normal to the ceiling)
    np.testing.assert_allclose(
        np.array(d["stream_dir"]), [[0.0, 0.0, 1.0]] * len(d["time"]), atol=1e-9
    )


@pytest.mark.slow
def test_plan_compare(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png, out = tmp_path / "cmp.png", tmp_path / "on.json"
    rc, stdout, stderr = _run(
        capsys,
        "plan",
        str(CASE1),
        "--compare",
        "--no-verify",
        "--plot",
        str(png),
        "--out",
        str(out),
    )
    assert rc == _exit_code_of(json.loads(out.read_text())), stderr
    head = [line for line in stdout.splitlines() if "fields on" in line]
    assert head and "fields off" in head[0]
    assert json.loads(out.read_text())["fields"] is True  # --out is the fields-on plan
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.ndim == 3 and float(img[..., :3].std()) > 0.05


def test_compare_and_no_field_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(capsys, "plan", str(CASE1), "--compare", "--no-field")
    assert rc == 2 and "not allowed" in err


def test_plan_by_scene_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.json"
    rc, _, err = _run(capsys, "plan", "case1_ceiling", "--no-verify", "--out", str(out))
    d = json.loads(out.read_text())
    assert rc == _exit_code_of(d), err
    assert d["scene"] == "case1_ceiling"


def test_plan_stopped_by_ik_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the second waypoint is far out of the arm's reach: the plan stops on the way there
    doc = _scene_doc(
        path={"surface": "ceiling", "waypoints": [[0.25, -0.2, 2.97], [1.4, -0.2, 2.97]]}
    )
    out = tmp_path / "partial.json"
    rc, _, stderr = _run(
        capsys, "plan", str(_write(tmp_path, doc)), "--no-verify", "--out", str(out)
    )
    assert rc == 1
    assert "Traceback" not in stderr
    assert "plan stopped: step" in stderr and "reach" in stderr
    d = json.loads(out.read_text())  # the partial plan is still written
    s = d["summary"]
    assert s["completed"] is False and len(s["ik_failures"]) == 1
    assert 0 < s["steps"] < s["planned_steps"] and len(d["time"]) == s["steps"]
    assert s["ik_failures"][0]["step"] == s["steps"]


@pytest.mark.slow
def test_plan_that_fails_at_the_first_step(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _scene_doc(
        path={"surface": "ceiling", "waypoints": [[1.4, -0.2, 2.97], [1.5, -0.2, 2.97]]}
    )
    out, csv_path, png = tmp_path / "p.json", tmp_path / "p.csv", tmp_path / "p.png"
    rc, _, err = _run(
        capsys, "plan", str(_write(tmp_path, doc)), "--no-verify",
        "--out", str(out), "--csv", str(csv_path), "--plot", str(png),
    )  # fmt: skip
    assert rc == 1 and "plan stopped: step 0" in err
    d = json.loads(out.read_text())
    assert d["time"] == [] and d["joints"] == [] and d["summary"]["steps"] == 0
    assert len(csv_path.read_text().splitlines()) == 1  # the header only
    assert png.stat().st_size > 10_000


# ---------------------------------------------------------------------------------------
# bad input: exit 2, `error: <message naming the field>`, no traceback


def _bad_scenes(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    unknown = _scene_doc()
    unknown["planner"]["sped"] = 0.03
    missing_mesh = _scene_doc()
    missing_mesh["obstacles"].append({"name": "part", "mesh": {"file": "nowhere.stl"}})
    nan_field = _scene_doc()
    nan_field["planner"]["speed_mps"] = math.nan
    negative_dt = _scene_doc()
    negative_dt["planner"]["dt_s"] = -0.1
    nan_focus = _scene_doc()
    nan_focus["fields"] = [
        {"name": "stream", "link": "stream", "kf": 50, "kp": float("nan"), "er": 0.025}
    ]
    return {
        "unknown key": (_write(tmp_path, unknown, "unknown.yaml"), "planner.sped"),
        "missing mesh": (_write(tmp_path, missing_mesh, "mesh.yaml"), "obstacles[2].mesh.file"),
        "nan": (_write(tmp_path, nan_field, "nan.yaml"), "planner.speed_mps"),
        "negative dt": (_write(tmp_path, negative_dt, "dt.yaml"), "planner.dt_s"),
        "nan in a field": (_write(tmp_path, nan_focus, "kp.yaml"), "fields[0].kp"),
    }


@pytest.mark.slow
@pytest.mark.parametrize(
    "case", ["unknown key", "missing mesh", "nan", "negative dt", "nan in a field"]
)
@pytest.mark.parametrize("command", ["plan", "check", "export-scene"])
def test_bad_scene_exits_2_naming_the_field(
    case: str, command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, field = _bad_scenes(tmp_path)[case]
    argv = [command, str(path)] + ([str(tmp_path / "x.glb")] if command == "export-scene" else [])
    rc, _, stderr = _run(capsys, *argv)
    assert rc == 2
    assert stderr.startswith("error: ")
    assert field in stderr, stderr
    assert str(path) in stderr  # and the file
    assert "Traceback" not in stderr
    assert not (tmp_path / "x.glb").exists()


def test_bad_scene_messages_say_what(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _bad_scenes(tmp_path)
    _, _, err = _run(capsys, "check", str(bad["unknown key"][0]))
    assert "unknown field" in err
    _, _, err = _run(capsys, "check", str(bad["negative dt"][0]))
    assert "must be > 0" in err and "-0.1" in err
    _, _, err = _run(capsys, "check", str(bad["nan"][0]))
    assert "finite" in err
    _, _, err = _run(capsys, "check", str(bad["missing mesh"][0]))
    assert "nowhere.stl" in err


def test_unknown_scene_name_lists_the_scenes(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(capsys, "plan", "no_such_scene")
    assert rc == 2 and err.startswith("error: ") and "case1_ceiling" in err


def test_missing_scene_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(capsys, "check", str(tmp_path / "absent.yaml"))
    assert rc == 2 and "no such scene file" in err


def test_not_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    rc, _, err = _run(capsys, "check", str(p))
    assert rc == 2 and "not valid YAML" in err and "Traceback" not in err


def test_path_beyond_max_steps_is_a_plan_input_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = _scene_doc()
    doc["planner"]["max_steps"] = 5
    rc, _, err = _run(capsys, "plan", str(_write(tmp_path, doc)), "--no-verify")
    assert rc == 2 and "planner.max_steps" in err


def test_unwritable_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _run(
        capsys, "plan", str(_write(tmp_path, _scene_doc())), "--no-verify",
        "--out", str(tmp_path / "no" / "such" / "dir.json"),
    )  # fmt: skip
    assert rc == 2 and err.startswith("error: cannot write")


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert main(["frobnicate"]) == 2
    assert main(["api", "--port", "99999"]) == 2
    assert main(["--help"]) == 0
    capsys.readouterr()


# ---------------------------------------------------------------------------------------
# scenes, check, export-scene


def test_scenes_lists_case1(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "scenes")
    assert rc == 0 and "case1_ceiling" in out.split()


def test_check_ok(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(capsys, "check", str(_write(tmp_path, _scene_doc())))
    assert rc == 0, err
    assert out.startswith("OK: cli_test") and "2 obstacles" in out


def test_export_scene(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.export(tmp_path / "cube.stl")
    doc = _scene_doc()
    doc["obstacles"].append(
        {"name": "cube", "mesh": {"file": "cube.stl"}, "pose": {"xyz": [1.0, 1.0, 2.0]}}
    )
    out = tmp_path / "scene.glb"
    rc, stdout, err = _run(capsys, "export-scene", str(_write(tmp_path, doc)), str(out))
    assert rc == 0, err
    assert "3 obstacles" in stdout
    loaded = trimesh.load(out)
    assert sorted(loaded.geometry) == ["ceiling", "cube", "duct"]
    np.testing.assert_allclose(
        loaded.geometry["cube"].bounds, [[0.95, 0.95, 1.95], [1.05, 1.05, 2.05]], atol=1e-6
    )
    np.testing.assert_allclose(
        loaded.geometry["ceiling"].bounds, [[-1.2, -1.5, 2.97], [1.8, 1.5, 3.17]], atol=1e-6
    )


# ---------------------------------------------------------------------------------------
# the faces: imported lazily, defaults, and a clear error when missing


def _fake(monkeypatch: pytest.MonkeyPatch, module: str, attr: str) -> list[dict[str, Any]]:
    calls: list[dict[str, Any]] = []
    mod = types.ModuleType(module)
    setattr(mod, attr, lambda **kw: calls.append(kw) or 0)
    monkeypatch.setitem(sys.modules, module, mod)
    return calls


def test_app_defaults(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    calls = _fake(monkeypatch, "app.serve.servers", "run_app_server")
    assert main(["app"]) == 0
    none = {"token": None, "state": None, "new": False}
    assert calls == [{"scene": None, "host": "127.0.0.1", "port": 8080, **none}]  # saved or case 1
    assert main(["app", "--scene", str(CASE1), "--host", "0.0.0.0", "--port", "9001"]) == 0
    assert calls[1] == {"scene": str(CASE1), "host": "0.0.0.0", "port": 9001, **none}
    assert main(["app", "--new", "--state", "/tmp/s"]) == 0
    assert calls[2] == {"scene": None, "host": "127.0.0.1", "port": 8080, "token": None,
                        "state": "/tmp/s", "new": True}  # fmt: skip


def test_app_refuses_a_bad_scene_before_starting(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    calls = _fake(monkeypatch, "app.serve.servers", "run_app_server")
    bad = _scene_doc()
    bad["planner"]["dt_s"] = -1.0
    rc, _, err = _run(capsys, "app", "--scene", str(_write(tmp_path, bad)))
    assert rc == 2 and "planner.dt_s" in err and calls == []


def test_api_serve_bench_arguments(monkeypatch: pytest.MonkeyPatch) -> None:
    api = _fake(monkeypatch, "app.api", "run_api")
    serve = _fake(monkeypatch, "app.serve.servers", "run_serve")
    bench = _fake(monkeypatch, "app.bench", "main")
    assert main(["api"]) == 0
    none = {"token": None, "state": None}
    assert api == [{"host": "127.0.0.1", "port": 8000, **none}]
    assert main(["serve"]) == 0
    assert serve == [
        {
            "host": "127.0.0.1",
            "api_port": 8000,
            "app_port": 8080,
            "scene": None,
            "new": False,
            **none,
        }
    ]
    assert (
        main(["serve", "--api-port", "7000", "--app-port", "7001", "--scene", "case1_ceiling"]) == 0
    )
    assert serve[1]["api_port"] == 7000 and serve[1]["app_port"] == 7001
    assert main(["bench"]) == 0
    assert main(["bench", "--quick", "--json", "b.json"]) == 0
    assert bench == [{"quick": False, "json_path": None}, {"quick": True, "json_path": "b.json"}]


def test_bench_exit_code_is_passed_on(monkeypatch: pytest.MonkeyPatch) -> None:
    mod = types.ModuleType("app.bench")
    mod.main = lambda **kw: 3  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "app.bench", mod)
    assert main(["bench", "--quick"]) == 3


# ---------------------------------------------------------------------------------------
# the installed console script


@pytest.mark.slow
def test_console_script_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "plan.json"
    r = subprocess.run(
        [*_script(), "plan", str(CASE1), "--out", str(out), "--csv", str(tmp_path / "j.csv")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    d = json.loads(out.read_text())
    assert r.returncode == _exit_code_of(d), r.stderr
    assert "case1_ceiling" in r.stdout
    T = len(d["time"])
    assert np.shape(d["joints"]) == (T, 6)
    np.testing.assert_allclose(np.linalg.norm(np.array(d["stream_dir"]), axis=1), 1.0, atol=1e-12)
    assert len((tmp_path / "j.csv").read_text().splitlines()) == T + 1

    bad = _scene_doc()
    bad["planner"]["dt_s"] = -0.1
    r = subprocess.run(
        [*_script(), "check", str(_write(tmp_path, bad))],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and "planner.dt_s" in r.stderr
    assert "Traceback" not in r.stderr

    r = subprocess.run([*_script(), "scenes"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "case1_ceiling" in r.stdout.split()


@pytest.mark.slow
def test_module_entry_point(tmp_path: Path) -> None:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "app.main",
            "export-scene",
            "case1_ceiling",
            str(tmp_path / "s.glb"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert len(trimesh.load(tmp_path / "s.glb").geometry) == len(
        yaml.safe_load(CASE1.read_text())["obstacles"]
    )


def test_plan_verified_by_default(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "v.json"
    rc, stdout, err = _run(capsys, "plan", str(CASE1), "--out", str(out))
    d = json.loads(out.read_text())
    assert rc == _exit_code_of(d), err
    T = len(d["time"])
    assert np.shape(d["clearance_m"]) == (T,)
    s = d["summary"]
    assert s["min_clearance_m"] == pytest.approx(min(c for c in d["clearance_m"] if c is not None))
    for key in ("collisions", "joint_limit_violations", "joint_speed_violations"):
        assert isinstance(s[key], list), key
    assert isinstance(s["verify_time_s"], float)
    assert "min clearance" in stdout
