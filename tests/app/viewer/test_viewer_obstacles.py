"""Obstacles in the app (a real ViserServer in process): the gizmo moves one (the path
rides along with its work surface), so do its typed position, orientation and size, add
(in free space in front of the robot) and delete, one gizmo at a time, and a burst of
drag events ends on the newest plan."""

from __future__ import annotations

import numpy as np
import pytest

from app.viewer import AppHandle, editing
from ff3d.geometry import transforms as tf
from ff3d.scene.geometry import _solid_cached, _trimesh_primitive
from tests.app.conftest import F32, drag, wait_until


@pytest.mark.slow
def test_dragging_an_obstacle_replans_without_rebuilding_meshes(app: AppHandle) -> None:
    r0 = app.app.result
    app.app.controls.obstacles.obstacle.value = "ventilator"
    gizmo = app.app.view.obstacle_gizmo
    assert gizmo.visible
    T0 = app.session.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(gizmo.position, T0[:3, 3], atol=F32)
    assert "**ventilator**" in app.app.controls.obstacles.pose.content
    R = tf.matrix_from_rpy([0.0, 0.0, 0.2]) @ T0[:3, :3]
    target = T0[:3, 3] + [0.0, 0.0, -0.12]  # lower the duct into the stream's way
    misses = _solid_cached.cache_info().misses, _trimesh_primitive.cache_info().misses
    g = app.session.generation
    drag(app, gizmo, target, tf.quat_from_matrix(R))
    wait_until(lambda: app.session.generation > g, what="edit")
    r = app.app.wait_drawn()
    T = r.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(T[:3, 3], target, atol=1e-6)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-6)
    mesh = app.app.view._drawn["ventilator"].handle
    np.testing.assert_allclose(mesh.position, target, atol=F32)
    # poses only: no triangles, BVH or trimesh mesh rebuilt
    assert (_solid_cached.cache_info().misses, _trimesh_primitive.cache_info().misses) == misses
    # the fields felt it: the closest obstacle points moved
    assert not np.allclose(r.traj.min_point, r0.traj.min_point[: len(r.traj.min_point)], atol=1e-6)


@pytest.mark.slow
def test_dragging_the_work_surface_carries_the_path(app: AppHandle) -> None:
    app.app.controls.obstacles.obstacle.value = "ceiling"
    T0 = app.session.scene.obstacle("ceiling").T_world_obstacle
    wps0 = np.array([w.point for w in app.session.scene.path.waypoints])
    g = app.session.generation
    drag(app, app.app.view.obstacle_gizmo, T0[:3, 3] + [0.02, -0.03, 0.04])
    wait_until(lambda: app.session.generation > g, what="edit")
    r = app.app.wait_drawn()
    wps = np.array([w.point for w in r.scene.path.waypoints])
    np.testing.assert_allclose(wps - wps0, np.tile([0.02, -0.03, 0.04], (len(wps), 1)), atol=1e-9)
    assert r.error is None  # still on the surface: it plans


@pytest.mark.slow
def test_add_and_delete_obstacles(app: AppHandle) -> None:
    c = app.app.controls.obstacles
    n = len(app.session.scene.obstacles)
    for shape in ("box", "cylinder", "sphere"):
        c.add_shape.value = shape  # a click on that button of the group
    scene = app.session.scene
    assert [o.shape for o in scene.obstacles[n:]] == ["box", "cylinder", "sphere"]
    assert app.app.actions.selected_obstacle == scene.obstacles[-1].name
    r = app.app.wait_drawn()
    assert r.traj is not None and len(r.traj.obstacle_names) == n + 3
    assert set(app.app.view._drawn) == {o.name for o in scene.obstacles}
    c.delete.value = True
    assert len(app.session.scene.obstacles) == n + 2
    assert set(app.app.view._drawn) == {o.name for o in app.session.scene.obstacles}
    # the surface the path is painted on cannot go while the path is on it
    c.obstacle.value = "ceiling"
    before = app.session.scene
    c.delete.value = True
    assert "clear the path first" in app.app.messages.markdown.content
    assert app.session.scene is before


@pytest.mark.slow
def test_rapid_edits_end_on_the_newest_plan(app: AppHandle) -> None:
    drawn: list[int] = []
    app.session.subscribe(lambda r, what: drawn.append(r.generation) if what == "plan" else None)
    app.app.controls.obstacles.obstacle.value = "flank"
    gizmo = app.app.view.obstacle_gizmo
    T0 = app.session.scene.obstacle("flank").T_world_obstacle
    drag(app, gizmo, T0[:3, 3], phases=("start",))
    assert app.app.wire.dragging == {"obstacle"}
    for i in range(1, 31):
        drag(app, gizmo, T0[:3, 3] + [0.0, 0.001 * i, 0.0], phases=("update",))
    drag(app, gizmo, T0[:3, 3] + [0.0, 0.030, 0.0], phases=("end",))
    assert not app.app.wire.dragging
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


@pytest.mark.slow
def test_position_orientation_and_size_are_typed_in_mm_and_deg(app: AppHandle) -> None:
    c = app.app.controls.obstacles
    c.obstacle.value = "ventilator"
    o = app.session.scene.obstacle("ventilator")
    assert c.position.visible and c.rotation.visible and c.cylinder.visible
    assert not c.box.visible and not c.sphere.visible
    np.testing.assert_allclose(c.position.value, 1e3 * o.T_world_obstacle[:3, 3], atol=0.05)
    np.testing.assert_allclose(c.cylinder.value, 1e3 * np.array(o.size), atol=0.05)
    # a new position, typed: it moves there (the rotation kept exactly) and re-plans
    g = app.session.generation
    x, y, z = c.position.value
    c.position.value = (x + 100.0, y, z)
    r = app.app.wait_drawn(g + 1)
    T = r.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(T[:3, 3], 1e-3 * np.array([x + 100.0, y, z]), atol=1e-9)
    np.testing.assert_array_equal(T[:3, :3], o.T_world_obstacle[:3, :3])
    np.testing.assert_allclose(
        app.app.view._drawn["ventilator"].handle.position, T[:3, 3], atol=F32
    )
    assert r.traj is not None
    # an orientation typed in degrees
    c.rotation.value = (90.0, 0.0, 30.0)
    T = app.session.scene.obstacle("ventilator").T_world_obstacle
    np.testing.assert_allclose(
        T[:3, :3], tf.matrix_from_rpy(np.radians([90.0, 0.0, 30.0])), atol=1e-12
    )
    # a size typed in mm
    c.cylinder.value = (120.0, 1500.0)
    assert app.session.scene.obstacle("ventilator").size == pytest.approx((0.12, 1.5))
    # a bad one is refused by its field, the scene and the input unchanged
    before = app.session.scene
    c.cylinder.value = (-5.0, 1500.0)
    assert "obstacles[" in app.app.messages.markdown.content
    assert "cylinder.radius: must be > 0 mm" in app.app.messages.markdown.content
    assert app.session.scene is before
    np.testing.assert_allclose(c.cylinder.value, (120.0, 1500.0))
    # a box's three sizes
    c.add_shape.value = "box"
    assert c.box.visible and not c.cylinder.visible
    c.box.value = (300.0, 100.0, 50.0)
    assert app.session.scene.obstacles[-1].size == pytest.approx((0.3, 0.1, 0.05))


@pytest.mark.slow
def test_a_new_obstacle_appears_in_free_space_in_front_of_the_robot(app: AppHandle) -> None:
    scene = app.session.scene
    base, ahead = editing._in_front(scene)
    for shape in ("box", "cylinder", "sphere"):
        app.app.controls.obstacles.add_shape.value = shape
        new = app.session.scene.obstacles[-1]
        p = new.T_world_obstacle[:3, 3]
        assert (p - base) @ ahead > 0.3  # in front of the robot
        others = editing.SceneGeometry(
            app.session.scene.replace(obstacles=app.session.scene.obstacles[:-1])
        )
        d, _, _ = others.obstacles.min_focal_sum(p, p)
        r = editing._bounding_radius(new.shape, new.size)
        assert 0.5 * d >= r + editing.DROP_CLEARANCE_M - 1e-9  # clear of every obstacle
        assert not editing._inside_any(others, p)
    r = app.app.wait_drawn()
    assert r.traj is not None and r.traj.completed


@pytest.mark.slow
def test_only_the_selected_item_shows_a_gizmo(app: AppHandle) -> None:
    view, c = app.app.view, app.app.controls
    c.obstacles.obstacle.value = "flank"
    assert view.obstacle_gizmo.visible and not view.waypoint_gizmo.visible
    c.path.waypoint.value = "2"
    assert view.waypoint_gizmo.visible and not view.obstacle_gizmo.visible
    assert c.obstacles.obstacle.value == "(none)" and not c.obstacles.position.visible
    c.obstacles.obstacle.value = "flank"
    assert view.obstacle_gizmo.visible and not view.waypoint_gizmo.visible
    assert c.path.waypoint.value == "(none)"
