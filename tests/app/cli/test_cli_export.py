"""``ff3d plan --timed`` and ``ff3d export``: a timed plan file written, then exported to
programs that are read back (the strict parsers of tests/ff3d/export, rosbags) and held
to the file's timed trajectory; every refusal exits 2 naming what is wrong; ``ff3d
robot`` says where the time law's limits come from."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from app.cli.common import EXIT_BAD_INPUT, EXIT_OK
from app.cli.export import FORMATS
from app.main import main
from app.service.kernels import WARM_UP_SCENE
from ff3d.export.writers import formats
from tests.ff3d.export.parsers import parse_krl, parse_rapid, parse_urscript

BEAM = {"name": "beam", "box": {"size": [0.05, 0.02, 0.1]}, "pose": {"xyz": [0.25, 0.0, 2.8]}}


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _scene(tmp_path: Path, name: str, **changes: Any) -> Path:
    doc = copy.deepcopy(WARM_UP_SCENE) | {"name": name} | copy.deepcopy(changes)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


@pytest.fixture(scope="module")
def timed_plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The warm-up scene planned with --timed: the plan file and what ff3d printed."""
    tmp = tmp_path_factory.mktemp("timed")
    scene = _scene(tmp, "timed_cli")
    out = tmp / "plan.json"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["plan", str(scene), "--timed", "--out", str(out)])
    assert rc == EXIT_OK
    return out, buf.getvalue()


def test_plan_timed_writes_the_timed_block_and_prints_its_table(
    timed_plan: tuple[Path, str],
) -> None:
    path, printed = timed_plan
    doc = json.loads(path.read_text())
    timed = doc["timed"]
    assert doc["robot"]["digest"].startswith("sha256:") and doc["export"]["speed_scale"] == 1.0
    assert len(timed["time"]) == len(doc["time"]) and timed["verification"]["ok"] is True
    assert f"{timed['duration_s']:.4f} s" in printed  # the cycle time, as the table prints it
    assert "cycle time (fixed dt)" in printed and "limited spans" in printed
    assert "between samples" in printed and f"{timed['verification']['samples']}" in printed
    assert "acceleration limits: defaults" in printed
    assert f"wrote plan: {path}" in printed


@pytest.mark.parametrize("fmt", ["rapid", "urscript"])
def test_export_writes_a_program_that_reads_back_as_the_timed_trajectory(
    fmt: str, timed_plan: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = timed_plan
    doc = json.loads(path.read_text())
    q_timed = np.asarray(doc["timed"]["joints"])
    out = tmp_path / ("prog.mod" if fmt == "rapid" else "prog.script")
    rc, printed, err = _run(capsys, "export", str(path), "--format", fmt, "--out", str(out))
    assert rc == EXIT_OK, err
    parsed = (parse_rapid if fmt == "rapid" else parse_urscript)(out.read_text())
    q = np.deg2rad(parsed.targets) if fmt == "rapid" else parsed.targets
    assert f"wrote {fmt} program: {out}" in printed
    assert f"targets: {len(q)} of {len(q_timed)} timed samples kept" in printed
    np.testing.assert_allclose(q[0], q_timed[0], atol=2e-6)  # starts and ends where the plan does
    np.testing.assert_allclose(q[-1], q_timed[-1], atol=2e-6)
    assert f"cycle time: {doc['timed']['duration_s']:.2f} s" in printed
    assert parsed.move_times is not None
    np.testing.assert_allclose(parsed.times[-1], doc["timed"]["duration_s"], atol=1e-5)


def test_export_krl_pair_and_ros_formats(
    timed_plan: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path, _ = timed_plan
    n = len(json.loads(path.read_text())["timed"]["time"])
    rc, printed, _ = _run(capsys, "export", str(path), "--format", "krl", "--out", str(tmp_path / "spray"))  # fmt: skip
    assert rc == EXIT_OK and "spray.src" in printed and "spray.dat" in printed
    parsed = parse_krl((tmp_path / "spray.src").read_text(), (tmp_path / "spray.dat").read_text())
    assert 2 <= len(parsed.targets) <= n
    rc, printed, _ = _run(capsys, "export", str(path), "--format", "ros2", "--out", str(tmp_path / "goal.yaml"), "--speed-scale", "0.5")  # fmt: skip
    goal = yaml.safe_load((tmp_path / "goal.yaml").read_text())
    assert rc == EXIT_OK and len(goal["trajectory"]["points"]) == n
    assert f"targets: every one of the {n} timed samples" in printed and "re-timed at speed scale 0.5" in printed  # fmt: skip
    bag = tmp_path / "bag"
    rc, printed, _ = _run(capsys, "export", str(path), "--format", "rosbag2", "--out", str(bag))
    assert rc == EXIT_OK and f"{bag}/" in printed
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/joint_states"] == n and counts["/joint_trajectory"] == 1


def test_export_refusals_exit_2_naming_what_is_wrong(
    timed_plan: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = timed_plan
    doc = json.loads(path.read_text())
    out = str(tmp_path / "p.mod")
    rc, _, err = _run(capsys, "export", str(path), "--format", "abb", "--out", out)
    assert rc == EXIT_BAD_INPUT and "no format 'abb'" in err and ", ".join(FORMATS) in err

    def variant(name: str, change: Any) -> str:
        d = copy.deepcopy(doc)
        change(d)
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(d))
        return str(p)

    untimed = variant("untimed", lambda d: [d.pop(k) for k in ("timed", "robot", "export")])
    rc, _, err = _run(capsys, "export", untimed, "--format", "rapid", "--out", out)
    assert (
        rc == EXIT_BAD_INPUT and "no timed trajectory" in err and "ff3d plan SCENE --timed" in err
    )
    unchecked = variant("unchecked", lambda d: d["timed"].update(verification=None))
    rc, _, err = _run(capsys, "export", unchecked, "--format", "rapid", "--out", out)
    assert rc == EXIT_BAD_INPUT and "not checked exactly between its samples" in err
    changed = variant("changed", lambda d: d["robot"].update(digest="sha256:" + "0" * 64))
    rc, _, err = _run(capsys, "export", changed, "--format", "rapid", "--out", out)
    assert rc == EXIT_BAD_INPUT and "robot.digest" in err and "not the URDF the plan was made with" in err  # fmt: skip
    missing = variant("missing", lambda d: d["robot"].update(name="no_such_arm"))
    rc, _, err = _run(capsys, "export", missing, "--format", "rapid", "--out", out)
    assert rc == EXIT_BAD_INPUT and "robot 'no_such_arm' not found" in err
    io_ = variant("io", lambda d: d["export"].update(spray_output=9))
    rc, _, err = _run(capsys, "export", io_, "--format", "urscript", "--out", out)
    assert rc == EXIT_BAD_INPUT and "export.spray_output" in err and "0..7" in err
    assert not Path(out).exists()
    rc, _, err = _run(capsys, "export", str(tmp_path / "absent.json"), "--format", "rapid", "--out", out)  # fmt: skip
    assert rc == EXIT_BAD_INPUT and "no such plan file" in err


def test_a_colliding_plan_is_refused_and_forced_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = _scene(tmp_path, "beam_cli", obstacles=[*WARM_UP_SCENE["obstacles"], BEAM])
    plan = tmp_path / "beam.json"
    rc, _, err = _run(capsys, "plan", str(scene), "--timed", "--out", str(plan))
    assert rc == EXIT_OK and "collision" in err
    out = tmp_path / "beam.script"
    rc, _, err = _run(capsys, "export", str(plan), "--format", "urscript", "--out", str(out))
    assert rc == EXIT_BAD_INPUT and "failed its checks" in err and "beam" in err
    assert not out.exists()
    rc, _, err = _run(capsys, "export", str(plan), "--format", "urscript", "--out", str(out), "--force")  # fmt: skip
    assert rc == EXIT_OK and "exported anyway (--force)" in err and "beam" in err
    head = out.read_text().splitlines()[:6]
    assert any("WARNING" in line and "FAILED ITS CHECKS" in line for line in head)


def test_timed_options_that_do_not_go_together(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = str(_scene(tmp_path, "opts"))
    rc, _, err = _run(capsys, "plan", scene, "--timed", "--no-verify")
    assert rc == EXIT_BAD_INPUT and "exclude each other" in err
    rc, _, err = _run(capsys, "plan", scene, "--speed-scale", "0.5")
    assert rc == EXIT_BAD_INPUT and "give --timed too" in err
    rc, _, err = _run(capsys, "plan", scene, "--timed", "--speed-scale", "0")
    assert rc == EXIT_BAD_INPUT and "must be in (0, 1]" in err


def test_robot_prints_the_time_law_limits_and_their_source(
    capsys: pytest.CaptureFixture[str],
) -> None:
    rc, out, _ = _run(capsys, "robot", "denso_vs6556")
    assert rc == EXIT_OK
    assert "velocity limits (URDF): 262, 240, 300, 300, 300, 480 deg/s" in out
    assert "acceleration limits: defaults (robots/denso_vs6556/profile.yaml gives none): velocity / 0.5 s: 525, 480" in out  # fmt: skip
    assert "jerk limits: none" in out


def test_the_help_lists_the_registered_formats() -> None:
    assert tuple(formats()) == FORMATS
