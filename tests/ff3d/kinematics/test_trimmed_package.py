"""A trimmed ROS package (its visual meshes left out, its collision meshes kept): the
robot loads with a warning that names the links, plans exactly as the whole package does,
its staged copy draws the collision geometry, an upload of it waits for no visual mesh;
a missing collision mesh is still refused by name."""

from __future__ import annotations

import io
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
import yourdfpy

from ff3d.data import MeshSearch, robot_urdf, scene_file
from ff3d.errors import RobotModelError
from ff3d.kinematics.arm import robot_report
from ff3d.kinematics.robot import (
    load_robot,
    robot_from_upload,
    stage_inline_robot,
    stage_urdf_file,
)
from ff3d.kinematics.visuals import COLLISION_VISUAL
from ff3d.pipeline.plan import plan
from ff3d.scene import load_scene

PKG = Path(__file__).resolve().parents[2] / "data" / "robots" / "kr6r700sixx_support"
URDF = "kr6r700sixx_support/urdf/kr6r700sixx.urdf"
LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6")


def _visual_uri(link: str) -> str:
    return f"package://kr6r700sixx_support/meshes/visual/{link}.dae"


def trimmed_package(into: Path) -> Path:
    """The fixture package copied into ``into`` with its visuals pointed at COLLADA files
    under ``meshes/visual/`` that the copy leaves out (as a trimmed package does); its
    URDF."""
    shutil.copytree(PKG, into / PKG.name)
    urdf = into / URDF
    text = urdf.read_text()
    out, n = re.subn(
        r'(<visual>.*?<mesh filename=")package://kr6r700sixx_support/meshes/(\w+)\.stl',
        lambda m: m.group(1) + _visual_uri(m.group(2)),
        text,
        flags=re.S,
    )
    assert n == len(LINKS)
    urdf.write_text(out)
    return urdf


def test_loads_with_a_warning_naming_the_links(tmp_path: Path) -> None:
    whole = load_robot(PKG / "urdf" / "kr6r700sixx.urdf")
    trimmed = load_robot(trimmed_package(tmp_path))
    assert whole.warnings == ()
    (warning,) = trimmed.warnings
    assert f"the visual meshes of {len(LINKS)} link(s) are missing" in warning
    assert all(link in warning for link in LINKS) and "collision geometry" in warning
    # the same arm: the same collision geometry (the same files, from the copy)
    assert len(trimmed.collision) == len(whole.collision) == len(LINKS)
    for a, b in zip(trimmed.collision, whole.collision, strict=True):
        assert (a.link, a.kind, a.size) == (b.link, b.kind, b.size)
        assert a.mesh_path is not None and b.mesh_path is not None
        assert a.mesh_path.read_bytes() == b.mesh_path.read_bytes()
        np.testing.assert_array_equal(a.T_link_shape, b.T_link_shape)
    np.testing.assert_array_equal(trimmed.fk(np.full(6, 0.3)), whole.fk(np.full(6, 0.3)))


def test_one_missing_visual_names_only_its_link(tmp_path: Path) -> None:
    shutil.copytree(PKG, tmp_path / PKG.name)
    urdf = tmp_path / URDF
    text = urdf.read_text()
    old = '<visual>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <geometry><mesh filename="package://kr6r700sixx_support/meshes/link_3.stl"/>'
    assert old in text, "the fixture's link_3 visual"
    urdf.write_text(text.replace(old, old.replace("meshes/link_3.stl", "meshes/visual/link_3.dae")))
    (warning,) = load_robot(urdf).warnings
    assert "of 1 link(s) are missing (link_3)" in warning


def test_a_missing_collision_mesh_is_still_refused(tmp_path: Path) -> None:
    urdf = trimmed_package(tmp_path)
    (tmp_path / PKG.name / "meshes" / "link_4.stl").unlink()
    with pytest.raises(RobotModelError, match=r"link 'link_4'.*meshes/link_4\.stl"):
        load_robot(urdf)


def test_the_staged_copy_draws_the_collision_geometry(tmp_path: Path) -> None:
    urdf = trimmed_package(tmp_path)
    staged = robot_urdf(stage_urdf_file(urdf, MeshSearch(urdf.parent, tmp_path)))
    text = staged.read_text()
    assert "meshes/visual" not in text and text.count(f'name="{COLLISION_VISUAL}"') == len(LINKS)
    # the staged copy still says what was left out
    (warning,) = load_robot(staged).warnings
    assert all(link in warning for link in LINKS)
    # a URDF reader (yourdfpy, what the app draws with) loads its visuals: the meshes
    model = yourdfpy.URDF.load(str(staged), load_meshes=True, build_collision_scene_graph=False)
    assert len(model.scene.geometry) == len(LINKS)
    whole = yourdfpy.URDF.load(str(PKG / "urdf" / "kr6r700sixx.urdf"), load_meshes=True)
    for name, mesh in model.scene.geometry.items():
        assert len(mesh.faces) > 0, name
    assert sum(len(m.faces) for m in model.scene.geometry.values()) == sum(
        len(m.faces) for m in whole.scene.geometry.values()
    )


def _zip(folder: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, f"{folder.name}/{p.relative_to(folder).as_posix()}")
    return buf.getvalue()


def test_an_upload_of_the_trimmed_package_waits_for_no_visual_mesh(tmp_path: Path) -> None:
    trimmed_package(tmp_path)
    up = robot_from_upload({"kr6.zip": _zip(tmp_path / PKG.name)})
    assert up.missing == ()
    assert sorted(up.missing_visuals) == sorted(_visual_uri(link) for link in LINKS)
    r = load_robot(robot_urdf(stage_inline_robot(up.urdf_text, up.urdf_path, up.files, "u")))
    assert len(r.collision) == len(LINKS) and len(r.warnings) == 1
    # loose files: the URDF alone still waits for its collision meshes, not its visuals
    loose = robot_from_upload({"kr6r700sixx.urdf": (tmp_path / URDF).read_bytes()})
    assert len(loose.missing) == len(LINKS) and all(u.endswith(".stl") for u in loose.missing)
    files = {"kr6r700sixx.urdf": (tmp_path / URDF).read_bytes()}
    files |= {p.name: p.read_bytes() for p in (tmp_path / PKG.name / "meshes").glob("*.stl")}
    assert robot_from_upload(files).missing == ()


def scene_beside(folder: Path) -> Path:
    """The shipped KUKA wall scene with its arm read from the package in ``folder``."""
    doc = yaml.safe_load(scene_file("kuka_kr6r700sixx_wall").read_text())
    doc["robot"]["urdf"] = URDF
    out = folder / "kr6_wall.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


@pytest.mark.slow
def test_plans_as_the_whole_package_does_and_says_so(tmp_path: Path) -> None:
    (tmp_path / "whole").mkdir()
    shutil.copytree(PKG, tmp_path / "whole" / PKG.name)
    (tmp_path / "trimmed").mkdir()
    trimmed_urdf = trimmed_package(tmp_path / "trimmed")
    whole = plan(load_scene(scene_beside(tmp_path / "whole")), verify=True)
    trimmed = plan(load_scene(scene_beside(tmp_path / "trimmed")), verify=True)
    assert trimmed.completed and trimmed.verification is not None
    np.testing.assert_array_equal(trimmed.joints, whole.joints)
    assert trimmed.verification.min_clearance_m == whole.verification.min_clearance_m
    s = trimmed.summary()
    assert s["warnings"][0] == load_robot(trimmed_urdf).warnings[0]
    assert not any("visual meshes" in w for w in whole.summary()["warnings"])
    # `ff3d robot` says it too
    assert s["warnings"][0] in robot_report(load_robot(trimmed_urdf)).warnings
