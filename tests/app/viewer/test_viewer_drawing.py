"""What the app draws is the plan (a real ViserServer in process): the ellipsoids,
min-Cx points, force arrows, stream and trail of a step are the trajectory's numbers,
the charts carry its series in display units, playback moves them together, the
fields-off ghost and the warnings jump to their time."""

from __future__ import annotations

import numpy as np
import pytest

from app.viewer import AppHandle, plan_warnings
from app.viewer.drawing import ARROW_AT_KF_M, TRAIL_CHUNK, force_rgb, planned_directions
from app.viewer.plots import MAX_POINTS, bucket
from ff3d import transforms as tf
from ff3d.field import ellipsoid
from tests.app.conftest import F32, click, ray_to, wait_until


def short_path(h: AppHandle, points: list[tuple[float, float, float]]) -> None:
    """Replace the path by the given waypoints (clicked in the view) and wait for it."""
    h.app.actions.clear_path()
    for p in points:
        click(h, *ray_to(p))
    h.app.wait_drawn()


def test_drawn_fields_arrows_trail_and_plots_match_the_trajectory(app: AppHandle) -> None:
    # a short path (under MAX_POINTS steps) so the charts carry every step
    short_path(app, [(0.40, -0.40, 3.0), (0.40, -0.10, 3.0), (0.46, -0.10, 3.0)])
    r = app.session.wait(what="verify")
    r = app.app.wait_drawn(r.generation)
    traj = r.traj
    assert 2 < traj.n_steps <= MAX_POINTS
    k = int(np.argmax(traj.force_magnitude.max(axis=1)))  # the step with the largest force
    assert traj.force_magnitude[k].max() > 0, "the path should bring a link into a field"
    app.app.actions.jump_to(float(traj.time[k]))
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
    p = app.app.controls.playback
    p.speed.value = "20×"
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
    p.time.value = 20.0
    assert app.app.drawing.step == 200


def test_fields_off_comparison_and_warnings_jump(app: AppHandle) -> None:
    r = app.session.wait(what="compare")
    app.app.wait_drawn(r.generation)
    app.app.controls.playback.compare.value = True
    d = app.app.drawing
    wait_until(lambda: d.compare is not None, what="comparison drawn")
    assert d.ghost_root.visible
    np.testing.assert_allclose(d.ghost_path.points[:, 0], r.compare.nozzle[:-1], atol=F32)
    assert not r.compare.scene.planner.fields and r.compare.force_magnitude.max() == 0
    # plan with the fields off: the case says the wrist runs into the flank
    g = app.session.generation
    app.app.controls.parameters.input("planner.fields").value = False
    r = app.session.wait(g + 1, what="verify")
    app.app.wait_drawn(r.generation)
    if r.verify_state != "done":
        pytest.skip(f"verification {r.verify_state}: {r.verify_message}")
    warnings = [w for w in plan_warnings(r) if w.time_s is not None]
    assert warnings, "case 1 with the fields off should collide"
    wait_until(lambda: app.app.controls.status.warning_buttons, what="warning buttons")
    buttons = app.app.controls.status.warning_buttons
    assert "Collision" in buttons[0].label
    buttons[0].value = True  # click: jump there
    assert app.app.drawing.step == round(warnings[0].time_s / 0.1)
    assert not app.app.playback.playing
