"""The browser app in process, on a real ViserServer(port=0): the paper's cases load,
plan and are drawn; the case picker and the uploads open scenes and add meshes, and a
bad file says why and changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from app.viewer import AppHandle, editing
from ff3d.data import scene_file
from ff3d.scene import load_scene
from tests.app.conftest import F32, case_names, upload, wait_until


def test_the_paper_cases_exist() -> None:
    assert "case1_ceiling" in case_names()


@pytest.mark.slow
@pytest.mark.parametrize("case", case_names())
def test_each_case_loads_plans_and_draws(start, case: str) -> None:
    h = start(case)
    r = h.app.wait_drawn()
    scene = load_scene(scene_file(case))
    assert r.error is None, r.error
    assert r.traj is not None and r.traj.n_steps > 1
    # every obstacle is drawn where the scene puts it, the work surfaces labelled
    drawn = h.app.view._drawn
    assert set(drawn) == {o.name for o in scene.obstacles}
    for o in scene.obstacles:
        np.testing.assert_allclose(
            drawn[o.name].handle.position, o.T_world_obstacle[:3, 3], atol=F32
        )
        assert (drawn[o.name].label is not None) == o.work_surface
    # the waypoints, the robot at the plan's first step, the case in the picker
    assert len(h.app.view.markers.batched_positions) == len(scene.path.waypoints)
    assert h.app.drawing.step == 0
    np.testing.assert_allclose(h.app.drawing.robot.cfg, r.traj.joints[0], atol=1e-12)
    assert set(case_names()) <= set(h.app.controls.scene.case.options)
    assert h.app.controls.scene.case.value == case


@pytest.mark.slow
def test_the_case_picker_opens_another_case(app: AppHandle) -> None:
    others = [c for c in case_names() if c != "case1_ceiling"]
    if not others:
        pytest.skip("only case 1 exists in scenes/ so far")
    g = app.session.generation
    app.app.controls.scene.case.value = others[0]
    r = app.app.wait_drawn(g + 1)
    assert r.scene.name == others[0]
    assert r.traj is not None and r.traj.n_steps > 1
    assert app.session.can_undo  # opening is undoable: nothing done is lost
    app.session.undo()
    assert app.app.wait_drawn().scene.name == "case1_ceiling"


@pytest.mark.slow
def test_uploads_good_and_bad(app: AppHandle) -> None:
    c, message = app.app.controls.scene, app.app.messages.markdown
    before = app.session.scene
    upload(c.add_mesh, "junk.stl", b"this is not a mesh at all")
    assert "cannot read" in message.content or "no triangles" in message.content
    upload(c.add_mesh, "notes.txt", b"hello")
    assert "unsupported mesh format" in message.content
    upload(c.open_scene, "bad.yaml", b"format: ff3d-scene/1\nname: x\nplanner: {dt: -1}\n")
    assert "planner.dt" in message.content and "must be > 0" in message.content
    upload(c.open_scene, "bin.yaml", b"\xff\xfe\x00garbage")
    assert "not a text file" in message.content
    upload(
        c.open_scene,
        "evil.yaml",
        b"format: ff3d-scene/1\nname: x\nobstacles: [{name: m, mesh: {file: ../../etc/passwd.stl}}]\n",
    )
    assert "outside the scenes/ folder" in message.content
    assert app.session.scene is before  # nothing lost
    # a real mesh, in millimetres
    c.mesh_units.value = "mm"
    stl = trimesh.creation.box(extents=(100.0, 200.0, 50.0)).export(file_type="stl")
    upload(c.add_mesh, "crate.stl", stl)
    o = app.session.scene.obstacles[-1]
    assert o.name == "crate" and o.shape == "mesh" and o.mesh_scale == 1e-3
    np.testing.assert_allclose(
        editing.local_mesh(app.session.scene, "crate").extents, [0.1, 0.2, 0.05]
    )
    assert app.app.actions.selected_obstacle == "crate"
    # a scene file opens
    upload(c.open_scene, "mine.yaml", scene_file("case1_ceiling").read_bytes())
    assert app.app.wait_drawn().scene.source == "mine.yaml"


@pytest.mark.slow
def test_a_bug_is_reported_as_a_bug_not_as_the_users_mistake(app: AppHandle) -> None:
    app.app.wire.attempt("Try", None, lambda: {}["missing"])
    text = app.app.messages.markdown.content
    assert "internal error (KeyError" in text and "details are in the log" in text


@pytest.mark.slow
def test_the_robot_can_be_hidden_and_stands_on_its_lift(app: AppHandle) -> None:
    c = app.app.controls.robot
    base = app.session.scene.robot.T_world_base[:3, 3]
    assert f"{base[2]:.3f}) m" in c.base.content
    c.show.value = False
    assert not app.app.drawing.robot_base.visible
    c.show.value = True
    wait_until(lambda: app.app.drawing.robot_base.visible, what="robot shown")
