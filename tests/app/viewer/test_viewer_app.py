"""The browser app in process, on a real ViserServer(port=0): scenes load, edits through
the widgets' and gizmos' callbacks re-plan, and what is drawn is the trajectory's
numbers."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import trimesh
import yaml

from app.viewer import AppHandle, editing, plan_warnings
from app.viewer.drawing import ARROW_AT_KF_M, TRAIL_CHUNK, force_rgb, planned_directions
from app.viewer.panels import NONE, set_value
from app.viewer.plots import MAX_POINTS, bucket
from ff3d import transforms as tf
from ff3d.data import scene_file
from ff3d.field import ellipsoid
from ff3d.scene import load_scene
from ff3d.scene.geometry import _mesh_cached
from tests.app.conftest import case_names, drag, ray_to, wait_until

# float32 on the wire (viser stores positions, scales and points as float32)
F32 = 2e-6


def short_path(h: AppHandle, points: list[tuple[float, float, float]]) -> None:
    """Replace the path by the given waypoints (clicked in the view) and wait for it."""
    h.app.clear_path()
    for p in points:
        h.app.handle_click(*ray_to(p))
    h.app.wait_drawn()


# -- loading -----------------------------------------------------------------------------


def test_the_paper_cases_exist() -> None:
    assert "case1_ceiling" in case_names()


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
    np.testing.assert_allclose(h.app.drawing.robot._urdf.cfg, r.traj.joints[0], atol=1e-12)
    assert set(case_names()) <= set(h.app.panels.case.options)
    assert h.app.panels.case.value == case


def test_the_case_picker_opens_another_case(app: AppHandle) -> None:
    others = [c for c in case_names() if c != "case1_ceiling"]
    if not others:
        pytest.skip("only case 1 exists in scenes/ so far")
    g = app.session.generation
    set_value(app.app.panels.case, others[0])
    r = app.app.wait_drawn(g + 1)
    assert r.scene.name == others[0]
    assert r.traj is not None and r.traj.n_steps > 1
    assert app.session.can_undo  # opening is undoable: nothing done is lost
    app.session.undo()
    assert app.app.wait_drawn().scene.name == "case1_ceiling"


# -- path authoring ----------------------------------------------------------------------


def test_clicks_on_the_work_surface_add_waypoints_and_plan(app: AppHandle) -> None:
    a, b = (0.10, 0.0, 3.0), (0.30, 0.0, 3.0)
    app.app.clear_path()
    r = app.app.wait_drawn()
    assert r.traj is None and "0 waypoints" in r.error
    app.app.handle_click(*ray_to(a))
    assert "1 waypoint" in app.app.wait_drawn().error
    app.app.handle_click(*ray_to(b))
    r = app.app.wait_drawn()
    assert r.error is None and r.traj is not None
    # the ray met the ceiling's underside exactly where it was aimed
    np.testing.assert_allclose(r.traj.path.waypoints, [a, b], atol=1e-9)
    np.testing.assert_allclose(app.app.view.markers.batched_positions, [a, b], atol=F32)
    assert app.app.panels.waypoint.options == (NONE, "1", "2")
    assert app.app.panels.waypoint.value == "2"  # the new one is selected


def test_a_click_off_the_work_surfaces_says_so_and_changes_nothing(app: AppHandle) -> None:
    scene, g = app.session.snapshot()
    wall = scene.obstacle("wall").T_world_obstacle[:3, 3]
    # from inside the room towards the wall (-y), below the flank
    app.app.handle_click(wall + np.array([0.0, 1.0, -0.5]), np.array([0.0, -1.0, 0.0]))
    assert "'wall' is not a work surface" in app.app.panels.message.content
    assert app.session.generation == g and app.session.scene is scene


def test_dragging_a_waypoint_keeps_it_on_the_surface_and_replans(app: AppHandle) -> None:
    scene = app.session.scene
    set_value(app.app.panels.waypoint, "3")
    gizmo = app.app.view.waypoint_gizmo
    assert gizmo.visible
    np.testing.assert_allclose(gizmo.position, scene.path.waypoints[2].point, atol=F32)
    g = app.session.generation
    target = np.array(scene.path.waypoints[2].point) + [0.03, 0.05, -0.08]  # 8 cm off it
    drag(app, gizmo, target)
    wait_until(lambda: app.session.generation > g, what="edit")
    r = app.app.wait_drawn()
    moved = np.array(app.session.scene.path.waypoints[2].point)
    np.testing.assert_allclose(moved, [target[0], target[1], 3.0], atol=1e-9)  # projected
    np.testing.assert_allclose(r.traj.path.waypoints[2], moved, atol=1e-9)
    # after the drag the gizmo snaps back onto the surface
    wait_until(lambda: abs(gizmo.position[2] - 3.0) < 1e-5, what="gizmo snapped")
    # the whole drag is one undo step
    app.session.undo()
    np.testing.assert_allclose(
        app.session.scene.path.waypoints[2].point, scene.path.waypoints[2].point
    )


def test_insert_delete_clear_undo(app: AppHandle) -> None:
    wps0 = [w.point for w in app.session.scene.path.waypoints]
    set_value(app.app.panels.waypoint, "1")
    app.app.insert_waypoint()
    wps = [w.point for w in app.session.scene.path.waypoints]
    assert len(wps) == len(wps0) + 1
    np.testing.assert_allclose(wps[1], 0.5 * (np.array(wps0[0]) + wps0[1]), atol=1e-9)
    assert app.app.panels.waypoint.value == "2"
    app.app.delete_waypoint()
    assert [w.point for w in app.session.scene.path.waypoints] == wps0
    app.app.clear_path()
    r = app.app.wait_drawn()
    assert r.traj is None and "click a work surface" in app.app.panels.summary.content
    assert not app.app.drawing.root.visible  # no stale plan on screen
    app.session.undo()
    r = app.app.wait_drawn()
    assert [w.point for w in r.scene.path.waypoints] == wps0 and r.traj is not None
    assert app.app.drawing.root.visible
    # an action that cannot work says why in the panel
    set_value(app.app.panels.waypoint, NONE)
    app.app.panels.insert.value = True  # the button's click
    assert "select a waypoint first" in app.app.panels.message.content


# -- obstacles ---------------------------------------------------------------------------


def test_dragging_an_obstacle_replans_without_rebuilding_meshes(app: AppHandle) -> None:
    r0 = app.app.result
    set_value(app.app.panels.obstacle, "ventilator")
    gizmo = app.app.view.obstacle_gizmo
    assert gizmo.visible
    T0 = app.session.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(gizmo.position, T0[:3, 3], atol=F32)
    R = tf.matrix_from_rpy([0.0, 0.0, 0.2]) @ T0[:3, :3]
    target = T0[:3, 3] + [0.0, 0.0, -0.12]  # lower the duct into the stream's way
    misses = _mesh_cached.cache_info().misses
    g = app.session.generation
    drag(app, gizmo, target, tf.quat_from_matrix(R))
    wait_until(lambda: app.session.generation > g, what="edit")
    r = app.app.wait_drawn()
    T = r.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(T[:3, 3], target, atol=1e-6)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-6)
    mesh = app.app.view._drawn["ventilator"].handle
    np.testing.assert_allclose(mesh.position, target, atol=F32)
    assert _mesh_cached.cache_info().misses == misses  # poses only: no mesh rebuilt
    # the fields felt it: the closest obstacle points moved
    assert not np.allclose(r.traj.min_point, r0.traj.min_point[: len(r.traj.min_point)], atol=1e-6)


def test_dragging_the_work_surface_carries_the_path(app: AppHandle) -> None:
    set_value(app.app.panels.obstacle, "ceiling")
    T0 = app.session.scene.obstacle("ceiling").T_world_obstacle
    wps0 = np.array([w.point for w in app.session.scene.path.waypoints])
    g = app.session.generation
    drag(app, app.app.view.obstacle_gizmo, T0[:3, 3] + [0.02, -0.03, 0.04])
    wait_until(lambda: app.session.generation > g, what="edit")
    r = app.app.wait_drawn()
    wps = np.array([w.point for w in r.scene.path.waypoints])
    np.testing.assert_allclose(wps - wps0, np.tile([0.02, -0.03, 0.04], (len(wps), 1)), atol=1e-9)
    assert r.error is None  # still on the surface: it plans


def test_add_and_delete_obstacles(app: AppHandle) -> None:
    n = len(app.session.scene.obstacles)
    for shape in ("box", "cylinder", "sphere"):
        app.app.panels.add_shape.value = shape  # a click on that button of the group
    scene = app.session.scene
    assert [o.shape for o in scene.obstacles[n:]] == ["box", "cylinder", "sphere"]
    assert app.app.selected_obstacle == scene.obstacles[-1].name
    r = app.app.wait_drawn()
    assert r.traj is not None and len(r.traj.obstacle_names) == n + 3
    assert set(app.app.view._drawn) == {o.name for o in scene.obstacles}
    app.app.delete_obstacle()
    assert len(app.session.scene.obstacles) == n + 2
    assert set(app.app.view._drawn) == {o.name for o in app.session.scene.obstacles}
    # the surface the path is painted on cannot go while the path is on it
    set_value(app.app.panels.obstacle, "ceiling")
    before = app.session.scene
    app.app.panels.delete_obstacle.value = True
    assert "clear the path first" in app.app.panels.message.content
    assert app.session.scene is before


def test_uploads_good_and_bad(app: AppHandle) -> None:
    # viser dispatches an upload only to a connected browser: call what it calls
    a, p = app.app, app.app.panels
    before = app.session.scene
    a.on_mesh_upload("junk.stl", b"this is not a mesh at all")
    assert "cannot read" in p.message.content or "no triangles" in p.message.content
    a.on_mesh_upload("notes.txt", b"hello")
    assert "unsupported mesh format" in p.message.content
    a.on_scene_upload("bad.yaml", b"format: ff3d-scene/1\nname: x\nplanner: {dt: -1}\n")
    assert "planner.dt" in p.message.content and "must be > 0" in p.message.content
    a.on_scene_upload("bin.yaml", b"\xff\xfe\x00garbage")
    assert "not a text file" in p.message.content
    a.on_scene_upload(
        "evil.yaml",
        b"format: ff3d-scene/1\nname: x\nobstacles: [{name: m, mesh: {file: ../../etc/passwd.stl}}]\n",
    )
    assert "outside the scenes/ folder" in p.message.content
    assert app.session.scene is before  # nothing lost
    # a real mesh, in millimetres
    set_value(p.mesh_units, "mm")
    stl = trimesh.creation.box(extents=(100.0, 200.0, 50.0)).export(file_type="stl")
    a.on_mesh_upload("crate.stl", stl)
    o = app.session.scene.obstacles[-1]
    assert o.name == "crate" and o.shape == "mesh" and o.mesh_scale == 1e-3
    np.testing.assert_allclose(
        editing.local_mesh(app.session.scene, "crate").extents, [0.1, 0.2, 0.05]
    )
    # a scene file opens
    text = scene_file("case1_ceiling").read_bytes()
    a.on_scene_upload("mine.yaml", text)
    assert app.app.wait_drawn().scene.source == "mine.yaml"


# -- parameters --------------------------------------------------------------------------


def test_a_parameter_change_replans(app: AppHandle) -> None:
    r0 = app.app.result
    links = app.app.panels.link_controls
    assert set(links) == {"stream", "forearm", "upper_arm"}
    g = app.session.generation
    set_value(links["stream"].kf, 10.0)
    r = app.app.wait_drawn(g + 1)
    assert r.traj.scene.fields[0].kf == 10.0
    assert r.traj.force_magnitude[:, 0].max() <= 10.0 + 1e-9
    assert r0.traj.force_magnitude[:, 0].max() > 10.0  # it did bite before
    # the spot speed sets the number of steps
    g = app.session.generation
    set_value(app.app.panels.speed_mps, 0.06)
    r = app.app.wait_drawn(g + 1)
    assert r.traj.n_steps == r.traj.path.n_steps(0.06, 0.1)
    assert r.traj.n_steps < r0.traj.n_steps
    # a bad value: the message names the field, the scene keeps its value
    before = app.session.scene
    set_value(app.app.panels.dt_s, -0.5)
    assert "planner.dt" in app.app.panels.message.content
    assert app.session.scene is before
    assert app.app.panels.dt_s.value == before.planner.dt_s  # the widget is put back
    # fields off: no force anywhere
    g = app.session.generation
    set_value(app.app.panels.fields_on, False)
    r = app.app.wait_drawn(g + 1)
    assert not r.traj.scene.planner.fields and r.traj.force_magnitude.max() == 0.0
    assert "fields off" in app.app.panels.summary.content


def test_undo_restores_parameters_and_widgets(app: AppHandle) -> None:
    links = app.app.panels.link_controls
    set_value(links["forearm"].kp, 1.2)
    set_value(links["forearm"].kp, 1.25)  # the same input moved on: one undo step
    assert app.session.scene.fields[1].kp == 1.25
    app.session.undo()
    assert app.session.scene.fields[1].kp == 1.1
    assert links["forearm"].kp.value == 1.1  # the widget follows


# -- what is drawn is the plan -----------------------------------------------------------


def test_drawn_fields_arrows_trail_and_plots_match_the_trajectory(app: AppHandle) -> None:
    # a short path (under MAX_POINTS steps) so the charts carry every step
    short_path(app, [(0.40, -0.40, 3.0), (0.40, -0.10, 3.0), (0.46, -0.10, 3.0)])
    r = app.session.wait(what="verify")
    r = app.app.wait_drawn(r.generation)
    traj = r.traj
    assert 2 < traj.n_steps <= MAX_POINTS
    k = int(np.argmax(traj.force_magnitude.max(axis=1)))  # the step with the largest force
    assert traj.force_magnitude[k].max() > 0, "the path should bring a link into a field"
    app.app.jump_to(float(traj.time[k]))
    d = app.app.drawing
    assert d.step == k
    fields = traj.scene.fields
    for f, fc in enumerate(fields):
        for handle, K in ((d.dmin, fc.kp), (d.dmax, fc.kp + traj.er[k, f])):
            e = ellipsoid(traj.foci[k, f, 0], traj.foci[k, f, 1], K)
            np.testing.assert_allclose(handle.batched_positions[f], e.centre, atol=F32)
            np.testing.assert_allclose(handle.batched_scales[f], e.semi_axes, rtol=1e-6)
            R = tf.matrix_from_quat(np.asarray(handle.batched_wxyzs[f], dtype=np.float64))
            np.testing.assert_allclose(R[:, 0] * np.sign(R[:, 0] @ e.R[:, 0]), e.R[:, 0], atol=1e-5)
        ratio = np.linalg.norm(traj.force[k, f]) / fc.kf
        np.testing.assert_array_equal(d.dmin.batched_colors[f], force_rgb(ratio))
        arrow = d.arrows[f]
        assert arrow.visible == (ratio > 1e-6)
        if arrow.visible:
            P1 = traj.foci[k, f, 0]
            np.testing.assert_allclose(
                arrow.points[0], [P1, P1 + traj.force[k, f] / fc.kf * ARROW_AT_KF_M], atol=F32
            )
        if traj.min_obstacle[k, f] >= 0:
            np.testing.assert_allclose(
                d.points.batched_positions[f], traj.min_point[k, f], atol=F32
            )
    np.testing.assert_allclose(d.stream.points[0], [traj.nozzle[k], traj.spot[k]], atol=F32)
    np.testing.assert_allclose(d.robot._urdf.cfg, traj.joints[k], atol=1e-12)
    np.testing.assert_allclose(d.trail_points(), traj.nozzle[: k + 1], atol=F32)
    assert len(d.trail_chunks) == k // TRAIL_CHUNK
    np.testing.assert_allclose(d.directions.points, planned_directions(traj), atol=F32)
    # the charts: every step, in display units, and the cursor at the playback time
    c = app.app.charts
    c.flush()
    np.testing.assert_allclose(c.joints.data[0], traj.time)
    for j in range(6):
        np.testing.assert_allclose(c.joints.data[1 + j], np.degrees(traj.joints[:, j]))
    np.testing.assert_allclose(c.speed.data[1], 1e3 * traj.nozzle_speed())
    for f in range(len(fields)):
        np.testing.assert_allclose(c.force.data[1 + f], np.linalg.norm(traj.force[:, f], axis=1))
    if r.verify_state == "done":
        clear = np.asarray(traj.verification.clearance)
        np.testing.assert_allclose(
            c.clearance.data[1], np.where(np.isfinite(clear), 1e3 * clear, np.nan)
        )
    assert c.joints.axes[2]["splits"] == [pytest.approx(traj.time[k])]


def test_long_plans_are_bucketed_without_losing_peaks() -> None:
    x = np.zeros(1000)
    x[517] = 7.0
    b = bucket(x, 100, how="max")
    assert len(b) == 100 and b.max() == 7.0 and b[51] == 7.0
    m = bucket(np.arange(10.0), 5)
    np.testing.assert_allclose(m, [0.5, 2.5, 4.5, 6.5, 8.5])
    assert bucket(-x, 100, how="min").min() == -7.0


def test_playback_moves_robot_and_cursor(app: AppHandle) -> None:
    traj = app.app.result.traj
    p = app.app.panels
    set_value(p.speed, "20×")
    assert app.app.playback.speed == 20.0
    p.play.value = True  # click Play
    assert p.play.label == "Pause"
    wait_until(lambda: app.app.drawing.step > 5, what="playback advances")
    p.play.value = True  # click Pause
    k = app.app.drawing.step
    assert not app.app.playback.playing and p.play.label == "Play"
    t = app.app.playback.time
    assert k == round(t / 0.1)
    np.testing.assert_allclose(app.app.drawing.robot._urdf.cfg, traj.joints[k], atol=1e-12)
    assert p.time.value == pytest.approx(t, abs=1e-3)
    assert app.app.charts.cursor_time == pytest.approx(t)
    # scrubbing the time slider jumps there
    set_value(p.time, 20.0)
    assert app.app.drawing.step == 200


def test_fields_off_comparison_and_warnings_jump(app: AppHandle) -> None:
    r = app.session.wait(what="compare")
    app.app.wait_drawn(r.generation)
    set_value(app.app.panels.compare, True)
    d = app.app.drawing
    wait_until(lambda: d.compare is not None, what="comparison drawn")
    assert d.ghost_root.visible
    np.testing.assert_allclose(d.ghost_path.points[:, 0], r.compare.nozzle[:-1], atol=F32)
    assert not r.compare.scene.planner.fields and r.compare.force_magnitude.max() == 0
    # plan with the fields off: the case says the wrist runs into the flank
    g = app.session.generation
    set_value(app.app.panels.fields_on, False)
    r = app.session.wait(g + 1, what="verify")
    app.app.wait_drawn(r.generation)
    if r.verify_state != "done":
        pytest.skip(f"verification {r.verify_state}: {r.verify_message}")
    warnings = [w for w in plan_warnings(r) if w.time_s is not None]
    assert warnings, "case 1 with the fields off should collide"
    wait_until(lambda: app.app.panels.warning_buttons, what="warning buttons")
    buttons = app.app.panels.warning_buttons
    assert "Collision" in buttons[0].label
    buttons[0].value = True  # click: jump there
    assert app.app.drawing.step == round(warnings[0].time_s / 0.1)
    assert not app.app.playback.playing


def test_exports_are_what_the_cli_writes(app: AppHandle, tmp_path) -> None:
    from ff3d import export

    r = app.session.wait(what="verify")
    app.app.wait_drawn(r.generation)
    name, data = app.app.export_file("Plan JSON")
    assert name == "case1_ceiling_plan.json"
    export.write_plan_json(app.app.result.traj, tmp_path / "cli.json")
    assert json.loads(data) == json.loads((tmp_path / "cli.json").read_text())
    name, data = app.app.export_file("Joints CSV")
    export.write_joints_csv(app.app.result.traj, tmp_path / "cli.csv")
    assert data == (tmp_path / "cli.csv").read_bytes()
    name, data = app.app.export_file("Figure PNG")
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    # the edited scene round-trips
    app.app.add_primitive("box")
    name, data = app.app.export_file("Scene YAML")
    doc = yaml.safe_load(io.BytesIO(data))
    assert [o["name"] for o in doc["obstacles"]][-1] == "box"
    # the export button itself (no browser: kept for the test)
    app.app.panels.export["Scene YAML"].value = True
    assert app.app.last_export is not None and app.app.last_export[0] == "case1_ceiling.yaml"
    # nothing to export says why
    app.app.clear_path()
    app.app.wait_drawn()
    app.app.panels.export["Plan JSON"].value = True
    assert "no plan to export" in app.app.panels.message.content


# -- concurrency -------------------------------------------------------------------------


def test_rapid_edits_end_on_the_newest_plan(app: AppHandle) -> None:
    drawn: list[int] = []
    app.session.subscribe(lambda r, what: drawn.append(r.generation) if what == "plan" else None)
    set_value(app.app.panels.obstacle, "flank")
    gizmo = app.app.view.obstacle_gizmo
    T0 = app.session.scene.obstacle("flank").T_world_obstacle
    drag(app, gizmo, T0[:3, 3], phases=("start",))
    for i in range(1, 31):
        drag(app, gizmo, T0[:3, 3] + [0.0, 0.001 * i, 0.0], phases=("update",))
    drag(app, gizmo, T0[:3, 3] + [0.0, 0.030, 0.0], phases=("end",))
    final = T0[:3, 3] + [0.0, 0.030, 0.0]
    wait_until(
        lambda: np.allclose(app.session.scene.obstacle("flank").T_world_obstacle[:3, 3], final),
        what="last pose applied",
    )
    r = app.app.wait_drawn()
    assert r.generation == app.session.generation
    np.testing.assert_allclose(r.scene.obstacle("flank").T_world_obstacle[:3, 3], final)
    assert drawn == sorted(drawn)  # never an older plan over a newer one
    # one drag, one undo step
    app.session.undo()
    np.testing.assert_allclose(app.session.scene.obstacle("flank").T_world_obstacle, T0)
