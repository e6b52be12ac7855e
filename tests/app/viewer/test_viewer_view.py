"""What a newcomer meets (a real ViserServer in process): the work line from the first
frame (planning before the first plan, ready after, failed and why), the previous plan
dimmed while a slow one is computed, the compile-ahead's compile detection, each case
framed on its robot and path from above the floor, the camera buttons, and the legend's
toggles and shell opacity."""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest

from app.service.kernels import COMPILE_ESTIMATE_S, watch_compiles
from app.viewer import AppHandle, camera, start_app
from app.viewer.camera import FLOOR_Z, MIN_HEIGHT_M, VIEWS, above_floor, fov_for, frame
from app.viewer.legend import KINDS
from app.viewer.progress import work_state
from ff3d.data import scene_file
from ff3d.scene import load_scene
from tests.app.conftest import FIRST_PLAN_S, case_names, wait_until


def in_view(view: camera.View, points: np.ndarray, aspect: float) -> np.ndarray:
    """Which points a camera at ``view`` (up +z, the app's field of view) sees in frame."""
    z = view.look_at - view.position
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rel = points - view.position
    depth = rel @ z
    tan_y = math.tan(fov_for(aspect) / 2)
    return (
        (depth > 0)
        & (np.abs(rel @ x) <= tan_y * aspect * depth)
        & (np.abs(rel @ y) <= tan_y * depth)
    )


@pytest.mark.slow
@pytest.mark.parametrize("case", case_names())
def test_each_case_is_framed_on_robot_and_path_from_above_the_floor(case: str) -> None:
    scene = load_scene(scene_file(case))
    robot = camera.robot_points(scene, None)
    path = camera.path_points(scene)
    for aspect in (0.6, 1.05, 1.8):
        v = frame(scene, "scene", aspect=aspect)
        assert v.position[2] >= FLOOR_Z + MIN_HEIGHT_M
        assert in_view(v, robot, aspect).all() and in_view(v, path, aspect).all()
        d = v.position - v.look_at
        elevation = math.degrees(math.asin(d[2] / np.linalg.norm(d)))
        assert -20.0 <= elevation <= 40.0  # a readable three-quarter view, not a plan view
        for which in VIEWS:
            assert frame(scene, which, aspect=aspect).position[2] >= FLOOR_Z + MIN_HEIGHT_M
    top = frame(scene, "top")
    assert np.degrees(np.arccos((top.look_at - top.position)[2] * -1 / np.linalg.norm(
        top.look_at - top.position
    ))) < 5.0  # fmt: skip
    side = frame(scene, "side")
    assert abs(side.position[2] - side.look_at[2]) < 0.1 * np.linalg.norm(
        side.position - side.look_at
    )


def test_an_orbit_below_the_floor_is_put_back_above_it() -> None:
    look = np.array([0.0, 0.0, 1.0])
    assert above_floor(look, np.array([1.0, 0.0, 2.0])) is None
    p = above_floor(look, np.array([2.0, 0.0, -1.0]))
    assert p is not None and p[2] == pytest.approx(FLOOR_Z + MIN_HEIGHT_M)
    assert np.linalg.norm(p - look) == pytest.approx(np.linalg.norm([2.0, 0.0, -2.0]))
    assert p[0] > 0 and p[1] == pytest.approx(0.0)  # same side, same distance


@pytest.mark.slow
def test_the_camera_buttons_frame_their_view(app: AppHandle) -> None:
    scene = app.session.scene
    c = app.app.controls.view
    robot = app.session.latest.prepared.robot
    for label, which in (("Top", "top"), ("Side", "side"), ("Robot", "robot"), ("Path", "path")):
        c.frame.value = label  # a click on that button (no tab here: the initial camera)
        expected = frame(scene, which, app.app.drawing.joints_shown(), robot)
        np.testing.assert_allclose(app.app.cameras.view.position, expected.position, atol=1e-9)
        np.testing.assert_allclose(
            app.app.server.initial_camera.look_at, expected.look_at, atol=1e-9
        )
    # opening a case frames it for every tab (and new ones)
    other = next(n for n in case_names() if n != scene.name)
    app.app.controls.scene.case.value = other
    np.testing.assert_allclose(
        app.app.cameras.view.position, frame(app.session.scene).position, atol=1e-9
    )


def test_the_legend_shows_and_hides_each_kind(app: AppHandle) -> None:
    d, legend = app.app.drawing, app.app.controls.view.legend
    app.app.controls.compare.show.value = True
    frames = {**d.layers, **app.app.actions.layers}
    # what is off at first (the reach dots cover the path) says so, and its layer is off
    assert not frames["reach"].visible and legend["reach"].label.endswith("(hidden)")
    legend["reach"].value = True  # click: shown
    assert frames["reach"].visible and not legend["reach"].label.endswith("(hidden)")
    for k in KINDS:
        before = d.ghost.shown if k.key == "ghost" else frames[k.key].visible
        assert before, k.key
        legend[k.key].value = True  # click: hidden
        hidden = d.ghost.root.visible if k.key == "ghost" else frames[k.key].visible
        assert not hidden, k.key
        assert legend[k.key].label.endswith("(hidden)")
        assert "opacity:0.25" in legend[k.key]._icon_html
        legend[k.key].value = True  # click again: shown
        assert d.ghost.shown if k.key == "ghost" else frames[k.key].visible, k.key
        assert not legend[k.key].label.endswith("(hidden)")
    assert app.app.controls.compare.show.value  # the ghost's checkbox follows the legend
    # the shells' opacity
    app.app.controls.view.opacity.value = 0.8
    assert d.dmin.opacity == pytest.approx(0.8) and d.dmax.opacity < d.dmin.opacity


@pytest.mark.slow
def test_the_work_line_says_planning_then_ready_and_why_it_failed() -> None:
    h = start_app("case1_ceiling", port=0, plan=False)
    try:
        w = h.app.work.refresh()
        assert w.kind in ("planning", "compiling")
        assert w.animated and w.percent < 100
        assert w.kind in h.app.work.line.content
        h.session.start()
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        h.session.wait(what="verify", timeout=60)
        w = wait_until(lambda: h.app.work.work if h.app.work.work.kind == "ready" else None)
        assert w.text.startswith("Ready:") and w.percent == 100 and not w.animated
        assert h.app.work.bar.value == 100 and h.app.work.bar.color == "green"
        g = h.session.generation
        h.app.actions.clear_path()
        h.app.wait_drawn(g + 1)
        w = h.app.work.refresh()
        assert w.kind == "failed" and "0 waypoints" in w.text and h.app.work.bar.color == "red"
    finally:
        h.stop()


@pytest.mark.slow
def test_the_previous_plan_is_dimmed_while_a_slow_plan_is_computed(app: AppHandle) -> None:
    d = app.app.drawing
    assert not d.dimmed
    g = app.session.generation
    # a path that follows the surface every 0.5 mm: its preparation takes a while
    app.session.edit(
        lambda s: s.replace(
            path=dataclasses.replace(s.path, follow_surface=True, spacing_m=0.0005)
        ),
        "a dense path",
    )
    wait_until(lambda: d.dimmed, what="the drawn plan dimmed")
    assert d.robot is not None
    assert all(h.opacity is not None and h.opacity < 1 for h, _, _ in d.robot.meshes)
    assert d.dmin.opacity < d.field_opacity
    assert app.app.work.refresh().kind == "planning"
    assert "previous plan" in app.app.work.refresh().text
    app.app.wait_drawn(g + 1, timeout=120)
    assert not d.dimmed and all(h.opacity is None for h, _, _ in d.robot.meshes)


def test_compiling_is_what_numba_says_and_shown_with_its_time() -> None:
    watch = watch_compiles()
    seen: list[bool] = []
    watch.listeners.append(seen.append)
    before = watch.total
    f = numba.njit(lambda x: x * 2 + 1)  # a new function: compiled on its first call
    assert f(3) == 7
    assert watch.total > before and seen[:1] == [True] and seen[-1] is False
    watch.listeners.remove(seen.append)
    w = work_state(12.0, 1, None)
    assert w.kind == "compiling" and "Compiling the planner" in w.text and "12 s so far" in w.text
    assert f"about {COMPILE_ESTIMATE_S:.0f} s" in w.text and "ff3d compile" in w.text
    assert work_state(24.0, 1, None).percent > w.percent


@pytest.mark.slow
def test_the_points_framed_are_the_robots_links_at_the_step_drawn(app: AppHandle) -> None:
    r = app.app.wait_drawn()
    robot = r.prepared.robot
    q = r.traj.joints[0]
    pts = camera.robot_points(r.scene, q, robot)
    Ts = robot.fk(q)
    np.testing.assert_allclose(pts[: len(Ts)], Ts[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(pts[-1], r.traj.nozzle[0], atol=1e-9)  # and the nozzle
