"""The Robot folder in the app (a real ViserServer in process): upload a robot (a .zip
of its ROS package, or its .urdf and then its meshes one by one) and the path re-plans
with it; a bad upload says why in the page and the scene stays; pick another arm from
robots/; move the base with the gizmo or by typing and the path re-plans; a trimmed
package (no visual meshes) is drawn with its collision geometry and the warning says so."""

from __future__ import annotations

import io
import stat
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from app.viewer import AppHandle
from tests.app.conftest import FIRST_PLAN_S, drag, upload, wait_until

PKG = Path(__file__).resolve().parents[2] / "data" / "robots" / "kr6r700sixx_support"
SCENE = "kuka_kr6r700sixx_wall"


def _package_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for p in sorted(PKG.rglob("*")):
            if p.is_file():
                z.write(p, f"kr6r700sixx_support/{p.relative_to(PKG).as_posix()}")
    return buf.getvalue()


def _message(h: AppHandle) -> str:
    return h.app.messages.markdown.content


def _drawn_after(h: AppHandle, generation: int):
    wait_until(lambda: h.session.generation > generation, what="edit")
    return h.app.wait_drawn(timeout=FIRST_PLAN_S)


@pytest.mark.slow
def test_upload_a_zipped_package_and_replan(start: Callable[..., AppHandle]) -> None:
    h = start(SCENE)
    before = h.app.result
    c = h.app.controls.robot
    assert c.robot.value == "kuka_kr6r700sixx" and "IK: analytic" in c.info.content
    g = h.session.generation
    upload(c.upload, "kr6r700sixx_support.zip", _package_zip())
    r = _drawn_after(h, g)
    assert r.error is None and r.traj is not None and r.traj.completed
    assert r.scene.robot.inline is not None and r.scene.robot.urdf.startswith("@")
    assert "Uploaded robot 'kr6r700sixx': analytic OPW IK" in _message(h)
    assert {s.kind for s in r.prepared.robot.collision} == {"mesh"}
    # the same arm as robots/kuka_kr6r700sixx: the same plan
    np.testing.assert_allclose(r.traj.joints, before.traj.joints, atol=1e-9)
    assert c.robot.value == r.scene.robot.label  # the picker shows the uploaded robot
    assert h.app.drawing.robot is not None  # drawn from the staged copy with its meshes
    h.session.undo()  # the upload is one undo step
    assert h.session.scene.robot.urdf == "kuka_kr6r700sixx"


@pytest.mark.slow
def test_upload_a_urdf_then_its_meshes(start: Callable[..., AppHandle]) -> None:
    h = start(SCENE)
    c = h.app.controls.robot
    g = h.session.generation
    upload(c.upload, "kr6r700sixx.urdf", (PKG / "urdf" / "kr6r700sixx.urdf").read_bytes())
    assert "7 mesh file(s) still to upload" in _message(h) and "link_3.stl" in _message(h)
    meshes = sorted((PKG / "meshes").glob("*.stl"))
    for p in meshes[:-1]:
        upload(c.upload, p.name, p.read_bytes())
    assert h.session.generation == g  # nothing changed until the last mesh came
    assert "1 mesh file(s) still to upload" in _message(h)
    upload(c.upload, meshes[-1].name, meshes[-1].read_bytes())
    r = _drawn_after(h, g)
    assert r.error is None and r.traj is not None and r.traj.completed
    assert r.scene.robot.inline is not None and c.uploaded == {}


@pytest.mark.slow
def test_a_trimmed_package_is_drawn_with_its_collision_geometry(
    start: Callable[..., AppHandle], tmp_path: Path
) -> None:
    from tests.ff3d.kinematics.test_trimmed_package import LINKS, trimmed_package

    h = start(SCENE)
    c = h.app.controls.robot
    trimmed_package(tmp_path)  # the visual meshes left out, the collision meshes kept
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for p in sorted((tmp_path / PKG.name).rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(tmp_path).as_posix())
    g = h.session.generation
    upload(c.upload, "trimmed.zip", buf.getvalue())
    r = _drawn_after(h, g)
    assert r.error is None and r.traj is not None and r.traj.completed
    assert "Note: the visual meshes of 7 link(s) are missing" in _message(h)
    drawn = h.app.drawing.robot
    assert drawn is not None and drawn.collision  # the collision meshes, one per link
    assert len(drawn.meshes) == len(LINKS) and drawn.links == frozenset(LINKS)
    assert all(len(m.vertices) > 0 for m, _, _ in drawn.meshes)
    shown = lambda: [t.content for t in h.app.controls.status.warning_texts]  # noqa: E731
    wait_until(lambda: any("visual meshes" in t for t in shown()), what="the warning shown")


@pytest.mark.slow
def test_a_bad_upload_says_why_and_the_scene_stays(start: Callable[..., AppHandle]) -> None:
    h = start(SCENE)
    c = h.app.controls.robot
    scene, g = h.session.scene, h.session.generation
    xxe = b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="&x;"/>'
    upload(c.upload, "evil.urdf", xxe)
    assert "DTD or entities" in _message(h) and "root:" not in _message(h)
    upload(c.upload, "broken.zip", b"PK not really")
    assert "not a zip archive" in _message(h)
    # an archive is checked whole before it is read (app.service.uploads.read_zip): a name
    # outside its folder, a symbolic link, a decompression bomb
    for member, data, says in (
        ("../../evil.urdf", b"<robot/>", "a name outside the upload's folder is refused"),
        ("pkg/urdf/link.urdf", b"/etc/passwd", "a symbolic link is refused"),
        ("pkg/meshes/bomb.stl", bytes(20 * 2**20), "a decompression bomb"),
    ):
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            info = zipfile.ZipInfo(member)
            if "link" in member:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, data, zipfile.ZIP_DEFLATED)
        upload(c.upload, "bad.zip", buf.getvalue())
        assert says in _message(h), (member, _message(h))
    five = (
        (PKG / "urdf" / "kr6r700sixx.urdf")
        .read_text()
        .replace('type="revolute"', 'type="fixed"', 1)
    )
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("pkg/urdf/five.urdf", five)
        for p in (PKG / "meshes").glob("*.stl"):
            z.write(p, f"pkg/meshes/{p.name}")
    upload(c.upload, "five.zip", buf.getvalue())
    assert "5 revolute joints" in _message(h) and "an arm needs 6" in _message(h)
    assert h.session.scene is scene and h.session.generation == g


@pytest.mark.slow
def test_pick_a_robot_and_move_its_base(start: Callable[..., AppHandle]) -> None:
    h = start(SCENE)
    c = h.app.controls.robot
    g = h.session.generation
    c.robot.value = "ur10e"  # a user's pick in the dropdown
    r = _drawn_after(h, g)
    assert r.scene.robot.urdf == "ur10e" and r.prepared.ik.kind == "numeric"
    assert [(f.name, f.link) for f in r.scene.fields] == [
        ("stream", "stream"), ("forearm", "forearm_link"), ("upper_arm", "upper_arm_link"),
        ("wrist", "wrist_2_link"), ("flange", "wrist_3_link"), ("tool", "tool0"),
    ]  # fmt: skip
    assert "IK: numeric" in c.info.content and "Robot 'ur10e': numeric IK" in _message(h)
    # the base gizmo: the lift moves and the whole path re-plans
    c.move.value = True
    assert c.gizmo.visible
    g = h.session.generation
    target = np.array([0.05, -0.04, 0.02])
    drag(h, c.gizmo, target)
    r = _drawn_after(h, g)
    np.testing.assert_allclose(r.scene.robot.T_world_base[:3, 3], target, atol=1e-6)
    np.testing.assert_allclose(r.prepared.robot.T_world_base[:3, 3], target, atol=1e-6)
    assert r.traj is not None and r.traj.n_steps > 1
    np.testing.assert_allclose(c.position.value, 1e3 * target, atol=0.1)
    # typed
    g = h.session.generation
    c.position.value = (0.0, 0.0, 150.0)
    r = _drawn_after(h, g)
    np.testing.assert_allclose(r.scene.robot.T_world_base[:3, 3], [0, 0, 0.15], atol=1e-9)
    assert "base at (0.000, 0.000, 0.150) m" in c.base.content
