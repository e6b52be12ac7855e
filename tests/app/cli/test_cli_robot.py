"""``ff3d robot URDF_OR_NAME``: what ff3d makes of an arm, and its errors; ``ff3d plan``
on a shipped robot's scene."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli.common import EXIT_BAD_INPUT, EXIT_OK
from app.main import main

FIXTURES = Path(__file__).resolve().parents[2] / "data" / "robots"


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_robot_by_name_opw_with_signs_and_offsets(capsys) -> None:
    code, out, _ = _run(capsys, "robot", "kuka_kr6r700sixx")
    assert code == EXIT_OK
    assert "IK: analytic OPW IK" in out
    assert "a1 0.0250  a2 -0.0350  b 0.0000  c1 0.4000  c2 0.3150  c3 0.3650  c4 0.0800" in out
    assert "axis signs: -1 +1 +1 -1 +1 -1" in out
    assert "zero offsets (deg): 0.0 -90.0 0.0 0.0 0.0 0.0" in out
    assert "joint_a2" in out and "-190.0" in out and "300 deg/s" in out  # limits and speeds
    assert "forearm    on link_4" in out and "upper_arm  on link_2" in out
    assert "reach: 0.78" in out and "warnings: none" in out


@pytest.mark.slow
def test_robot_numeric_and_warnings(capsys, tmp_path: Path) -> None:
    code, out, _ = _run(capsys, "robot", "ur10e")
    assert code == EXIT_OK
    assert "IK: numeric IK" in out and "joint 4's axis is not perpendicular" in out
    # a URDF file: the J6-offset fixture; then one with a moving link without geometry
    fixture = FIXTURES / "abb_irb4600_j6_offset" / "abb_irb4600_j6_offset.urdf"
    code, out, _ = _run(capsys, "robot", str(fixture))
    assert code == EXIT_OK and "joint 6's axis misses the wrist centre by 5.000 mm" in out
    text = fixture.read_text()
    start = text.index('<link name="link_3">')
    end = text.index("</link>", start) + len("</link>")
    bare = tmp_path / "bare.urdf"
    bare.write_text(text[:start] + '<link name="link_3"/>' + text[end:])
    code, out, _ = _run(capsys, "robot", str(bare))
    assert code == EXIT_OK
    assert "link 'link_3' has no collision geometry: the exact check cannot see it" in out


def test_robot_package_and_tip_options(capsys, tmp_path: Path) -> None:
    urdf = FIXTURES / "kr6r700sixx_support" / "urdf" / "kr6r700sixx.urdf"
    code, out, _ = _run(capsys, "robot", str(urdf), "--tip", "link_6")
    assert code == EXIT_OK and "flange 'link_6'" in out and "7 mesh on 7" in out
    code, _, err = _run(capsys, "robot", str(urdf), "--package", f"kr6r700sixx_support={tmp_path}")
    assert code == EXIT_BAD_INPUT
    assert "link 'base_link'" in err and "no meshes/base_link.stl in package" in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["robot", "nope"], "robot 'nope': no such file in robots/ (robots: abb_irb4600_60_205"),
        (["robot", "missing.urdf"], "no such URDF file: missing.urdf"),
        (["robot", "ur10e", "--package", "a=b"], "--package: only for a URDF file"),
        (["robot", "kuka_kr6r700sixx", "--tip", "nope"], "no link 'nope'"),
    ],
)
def test_robot_errors_exit_2(capsys, argv: list[str], message: str) -> None:
    code, _, err = _run(capsys, *argv)
    assert code == EXIT_BAD_INPUT and message in err, err


def test_plan_a_robot_scene(capsys, tmp_path: Path) -> None:
    out_json = tmp_path / "plan.json"
    code, out, _ = _run(capsys, "plan", "kuka_kr6r700sixx_wall", "--out", str(out_json))
    assert code == EXIT_OK and out_json.is_file()
    assert "collisions" in out and "IK failures" in out
