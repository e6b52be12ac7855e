"""Path authoring in the app (a real ViserServer in process): clicks on the work surface
add waypoints, the waypoint gizmo keeps them on it, insert, delete, clear and undo; a
spot out of the arm's reach is refused or marked with the reason, and the reachable part
of the surface is shaded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.viewer import AppHandle, palette
from app.viewer.controls.path import NONE
from tests.app.conftest import F32, click, drag, ray_to, wait_until


def test_clicks_on_the_work_surface_add_waypoints_and_plan(app: AppHandle) -> None:
    a, b = (0.10, 0.0, 3.0), (0.30, 0.0, 3.0)
    app.app.actions.clear_path()
    r = app.app.wait_drawn()
    assert r.traj is None and "0 waypoints" in r.error
    click(app, *ray_to(a))
    assert "1 waypoint" in app.app.wait_drawn().error
    click(app, *ray_to(b))
    r = app.app.wait_drawn()
    assert r.error is None and r.traj is not None
    # the ray met the ceiling's underside exactly where it was aimed
    np.testing.assert_allclose(r.traj.path.waypoints, [a, b], atol=1e-9)
    np.testing.assert_allclose(app.app.view.markers.batched_positions, [a, b], atol=F32)
    waypoint = app.app.controls.path.waypoint
    assert waypoint.options == (NONE, "1", "2")
    assert waypoint.value == "2"  # the new one is selected


@pytest.mark.slow
def test_a_click_off_the_work_surfaces_says_so_and_changes_nothing(app: AppHandle) -> None:
    scene, g = app.session.snapshot()
    wall = scene.obstacle("wall").T_world_obstacle[:3, 3]
    # from inside the room towards the wall (-y), below the flank
    click(app, wall + np.array([0.0, 1.0, -0.5]), np.array([0.0, -1.0, 0.0]))
    assert "'wall' is not a work surface" in app.app.messages.markdown.content
    assert app.session.generation == g and app.session.scene is scene


@pytest.mark.slow
def test_the_click_mode_selects_obstacles_or_does_nothing(app: AppHandle) -> None:
    c = app.app.controls.path
    scene, g = app.session.snapshot()
    c.click_mode.value = "selects an obstacle"
    click(app, *ray_to((0.2, 0.0, 3.0)))
    assert app.app.actions.selected_obstacle == "ceiling"
    assert app.app.controls.obstacles.obstacle.value == "ceiling"
    c.click_mode.value = "does nothing"
    click(app, *ray_to((0.3, 0.0, 3.0)))
    assert app.session.generation == g and app.session.scene is scene


@pytest.mark.slow
def test_dragging_a_waypoint_keeps_it_on_the_surface_and_replans(app: AppHandle) -> None:
    scene = app.session.scene
    app.app.controls.path.waypoint.value = "3"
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


@pytest.mark.slow
def test_insert_delete_clear_undo(app: AppHandle) -> None:
    c, actions = app.app.controls.path, app.app.actions
    wps0 = [w.point for w in app.session.scene.path.waypoints]
    c.waypoint.value = "1"
    c.insert.value = True  # the button's click
    wps = [w.point for w in app.session.scene.path.waypoints]
    assert len(wps) == len(wps0) + 1
    np.testing.assert_allclose(wps[1], 0.5 * (np.array(wps0[0]) + wps0[1]), atol=1e-9)
    assert c.waypoint.value == "2"
    c.delete.value = True
    assert [w.point for w in app.session.scene.path.waypoints] == wps0
    c.clear.value = True
    r = app.app.wait_drawn()
    assert r.traj is None and "click a work surface" in app.app.controls.status.summary.content
    assert not app.app.drawing.root.visible  # no stale plan on screen
    assert not c.undo.disabled and c.redo.disabled
    c.undo.value = True
    r = app.app.wait_drawn()
    assert [w.point for w in r.scene.path.waypoints] == wps0 and r.traj is not None
    assert app.app.drawing.root.visible
    assert not c.redo.disabled
    # an action that cannot work says why in the panel
    c.waypoint.value = NONE
    c.insert.value = True
    assert "select a waypoint first" in app.app.messages.markdown.content
    assert actions.selected_waypoint is None


def test_a_click_out_of_reach_is_refused_and_says_why(app: AppHandle) -> None:
    scene, g = app.session.snapshot()
    far = (1.40, 0.0, 3.0)  # on the ceiling, 1.4 m from the base's axis
    click(app, *ray_to(far))
    text = app.app.messages.markdown.content
    assert "cannot reach (1400, 0, 3000) mm" in text and "out of reach by" in text
    assert app.session.generation == g and app.session.scene is scene


@pytest.mark.slow
def test_a_waypoint_dragged_out_of_reach_is_marked_before_planning(app: AppHandle) -> None:
    app.app.controls.path.waypoint.value = "3"
    g = app.session.generation
    drag(app, app.app.view.waypoint_gizmo, (1.40, 0.0, 3.0))
    wait_until(lambda: app.session.generation > g, what="edit")
    assert 2 in app.app.unreachable and "out of reach by" in app.app.unreachable[2]
    assert 2 in app.app.view.out_of_reach  # labelled in the view
    assert app.app.view.out_of_reach[2].text == "3: out of reach"
    assert tuple(app.app.view.markers.batched_colors[2]) != tuple(palette.WAYPOINT)
    r = app.app.wait_drawn()
    texts = " ".join(t.content for t in app.app.controls.status.warning_texts)
    assert "Waypoint 3 is out of the arm's reach" in texts
    assert r.traj is None or r.traj.ik_failure is not None  # and the plan agrees


@pytest.mark.slow
def test_the_reachable_part_of_the_work_surface_is_shaded(app: AppHandle) -> None:
    sample = app.app.reach_view.wait()
    assert sample is not None and 0.05 < sample.fraction < 0.95
    # every waypoint of the case is reachable, and the sample agrees around each
    wps = np.array([w.point for w in app.session.scene.path.waypoints])
    for p in wps:
        near = np.linalg.norm(sample.points - p, axis=1) < 0.03
        assert near.any() and sample.ok[near].mean() > 0.5
    drawn = np.asarray(app.app.reach_view.cloud.points, dtype=np.float64)
    assert len(drawn) == int(sample.ok.sum())
    # moving the robot's base moves the shading (the reach follows what it depends on)
    base = app.session.scene.robot.T_world_base.copy()
    base[0, 3] += 0.5
    app.session.edit(
        lambda s: s.replace(robot=dataclasses.replace(s.robot, T_world_base=base)), "base"
    )
    moved = wait_until(
        lambda: (s := app.app.reach_view.wait()) is not sample and s, what="new shading"
    )
    ok = moved.points[moved.ok]
    assert ok[:, 0].mean() > sample.points[sample.ok][:, 0].mean() + 0.2
