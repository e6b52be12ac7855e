"""The URDF read without yourdfpy (ff3d.kinematics.urdf_tree): every shipped and zoo robot
the same model, bit for bit, as through yourdfpy; a URDF yourdfpy refuses refused with
its message; the origins equal trimesh's compose_matrix."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh.transformations as tra

from ff3d.errors import RobotModelError
from ff3d.kinematics import robot as robot_module
from ff3d.kinematics import urdf_tree
from ff3d.kinematics.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[3]
URDFS = sorted(
    [*ROOT.glob("robots/*/*.urdf"), *(ROOT / "tests" / "data").glob("**/*.urdf")],
    key=str,
)
DENSO = ROOT / "robots" / "denso_vs6556" / "denso_vs6556.urdf"


def _load(path: Path, light: bool, monkeypatch: pytest.MonkeyPatch) -> Robot | str:
    """The robot (or the error's message) through this reading or through yourdfpy."""
    with monkeypatch.context() as m:
        if not light:

            def refuse(root: Any) -> Any:
                raise ValueError("read by yourdfpy in this test")

            m.setattr(urdf_tree, "read_tree", refuse)
        robot_module._load.cache_clear()
        try:
            return load_robot(path)
        except RobotModelError as e:
            return str(e)
        finally:
            robot_module._load.cache_clear()


def _same_bits(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return bool(
            a.dtype == b.dtype
            and np.array_equal(a, b)
            and np.array_equal(np.signbit(a), np.signbit(b))
        )
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _same_bits(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same_bits(x, y) for x, y in zip(a, b))
    return bool(a == b)


def test_the_robots_found() -> None:
    assert len(URDFS) >= 15 and DENSO in URDFS


@pytest.mark.parametrize("path", URDFS, ids=lambda p: p.stem)
def test_every_robot_the_same_as_through_yourdfpy(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    urdf_tree.read_tree(urdf_tree.parse_urdf_xml(path.read_bytes(), str(path)))  # no fallback
    light, reference = _load(path, True, monkeypatch), _load(path, False, monkeypatch)
    assert isinstance(light, Robot), light
    assert _same_bits(light, reference)


BROKEN = {
    "mass": ('<mass value="8"/>', '<mass value="heavy"/>'),
    "color": ('rgba="0.92 0.91 0.85 1"', 'rgba="ivory"'),
    "inertia": ('ixx="', 'ixx="x'),
    "origin_xyz": ('<origin xyz="0 0 0.01"', '<origin xyz="0 0 zero"'),
    "origin_rpy": ('rpy="0 0 0"', 'rpy="0 0"'),
    "box": ('<box size="0.26 0.26 0.02"/>', "<box/>"),
    "cylinder": ('<cylinder radius="0.095" length="0.16"/>', '<cylinder radius="0.095"/>'),
    "no_shape": ('<geometry><box size="0.26 0.26 0.02"/></geometry>', "<geometry></geometry>"),
    "unknown_shape": ('<box size="0.26 0.26 0.02"/>', '<cone size="1"/>'),
    "parent": ('<parent link="base_link"/>', ""),
    "limit": ('lower="', 'lower="low'),
    "name": ('<link name="link1">', "<link>"),
}


@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_a_urdf_yourdfpy_refuses_is_refused_with_its_message(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    old, new = BROKEN[kind]
    text = DENSO.read_text()
    assert old in text
    path = tmp_path / "broken.urdf"
    path.write_text(text.replace(old, new, 1))
    light, reference = _load(path, True, monkeypatch), _load(path, False, monkeypatch)
    assert isinstance(reference, str) and isinstance(light, str)
    assert light == reference


def test_comments_and_defaults_read_as_yourdfpy_does(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = DENSO.read_text().replace("<geometry>", "<geometry><!-- a note -->")
    text = text.replace('<origin xyz="0 0 0.01" rpy="0 0 0"/>', "<origin/>", 1)
    path = tmp_path / "commented.urdf"
    path.write_text(text)
    light, reference = _load(path, True, monkeypatch), _load(path, False, monkeypatch)
    assert isinstance(light, Robot)
    assert _same_bits(light, reference)


def test_origins_equal_trimesh_compose_matrix(rng: np.random.Generator) -> None:
    from lxml import etree

    for xyz, rpy in zip(rng.uniform(-2, 2, (500, 3)), rng.uniform(-4, 4, (500, 3))):
        el = etree.fromstring(
            f'<origin xyz="{" ".join(map(repr, xyz.tolist()))}" rpy="{" ".join(map(repr, rpy.tolist()))}"/>'
        )
        want = tra.compose_matrix(translate=xyz, angles=rpy)
        assert _same_bits(urdf_tree._origin(el), want)
    half_pi = etree.fromstring('<origin xyz="0 0 0" rpy="1.570796327 0 -3.14159"/>')
    want = tra.compose_matrix(translate=np.zeros(3), angles=np.array([1.570796327, 0, -3.14159]))
    assert _same_bits(urdf_tree._origin(half_pi), want)
