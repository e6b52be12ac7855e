"""What the app draws is the plan (a real ViserServer in process): the ellipsoids,
min-Cx points, force arrows, stream and trail of a step are the trajectory's numbers,
the charts carry its series in display units with their values at the playback time,
playback moves them together (the time field and the cursor agree), the fields-off
ghost shows what it hits, and the warnings say it whole and jump to their time."""

from __future__ import annotations

import numpy as np
import pytest

from app.viewer import AppHandle, palette, plan_warnings
from app.viewer.compare_view import colliding_bodies, first_collision
from app.viewer.drawing import ARROW_AT_KF_M, TRAIL_CHUNK, force_rgb, planned_directions
from app.viewer.plots import MAX_POINTS, bucket, nice_ticks, tick_label
from app.viewer.scene_view import mix
from ff3d.geometry import transforms as tf
from ff3d.planning.field import ellipsoid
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
    np.testing.assert_allclose(d.robot.cfg, traj.joints[k], atol=1e-12)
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
    for f, fc in enumerate(fields):  # as a fraction of the link's Kf
        np.testing.assert_allclose(
            c.force.data[1 + f], np.linalg.norm(traj.force[:, f], axis=1) / fc.kf
        )
    if r.verify_state == "done":
        # the check's result reaches the charts through the session's listener thread
        wait_until(
            lambda: len(c.clearance.data[1]) == traj.n_steps, timeout=60, what="the clearance chart"
        )
        by = traj.verification.clearance_by_class  # one series per body class
        for i, key in enumerate(("robot", "tool", "stream", "stream_surface")):
            clear = np.asarray(by[key])
            np.testing.assert_allclose(
                c.clearance.data[1 + i], np.where(np.isfinite(clear), 1e3 * clear, np.nan)
            )
        assert np.isfinite(c.clearance.data[1]).all()  # the arm is measured at every step
        lo = 1e3 * traj.verification.min_clearance_m
        assert c.clearance.title == f"Exact clearance (mm): min {lo:.1f} mm"
    assert c.joints.axes[2]["splits"] == [pytest.approx(traj.time[k])]
    # the legends carry the values at the playback time, without hovering
    labels = [sr["label"] for sr in c.joints.series[1:]]
    assert labels == [f"J{j + 1} {np.degrees(traj.joints[k, j]):.1f}°" for j in range(6)]
    f_labels = [sr["label"] for sr in c.force.series[1:]]
    ratios = np.linalg.norm(traj.force[k], axis=1) / [fc.kf for fc in fields]
    assert f_labels == [f"{fc.name} {r:.2f}" for fc, r in zip(fields, ratios)]
    # every axis says its unit and starts the time at 0
    for chart in (c.joints, c.speed, c.force, c.clearance):
        x, y = chart.axes[0], chart.axes[1]
        assert x["label"] == "time (s)" and x["splits"][0] == 0.0
        assert "(" in y["label"] or "/" in y["label"]


def test_axes_get_round_ticks_with_zero() -> None:
    for lo, hi in ((0.0, 114.8), (-93.3, 107.1), (0.0, 61.0), (-3.2, 0.4), (12.7, 13.1)):
        start, end, ticks = nice_ticks(lo, hi)
        assert start <= lo + 1e-9 and end >= hi - 1e-9 and 4 <= len(ticks) <= 9
        if start <= 0.0 <= end:
            assert 0.0 in ticks  # 0 is a tick whenever it is in range
        steps = np.diff(ticks)
        np.testing.assert_allclose(steps, steps[0])
    assert nice_ticks(0.0, 114.8)[2] == [0.0, 25.0, 50.0, 75.0, 100.0, 125.0]
    assert [tick_label(t, [0.0, 0.25]) for t in (0.0, 0.25, 0.5)] == ["0.00", "0.25", "0.50"]
    assert tick_label(100.0, [0.0, 25.0]) == "100"


def test_long_plans_are_bucketed_without_losing_peaks() -> None:
    x = np.zeros(1000)
    x[517] = 7.0
    b = bucket(x, 100, how="max")
    assert len(b) == 100 and b.max() == 7.0 and b[51] == 7.0
    m = bucket(np.arange(10.0), 5)
    np.testing.assert_allclose(m, [0.5, 2.5, 4.5, 6.5, 8.5])
    assert bucket(-x, 100, how="min").min() == -7.0


@pytest.mark.slow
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
    np.testing.assert_allclose(app.app.drawing.robot.cfg, traj.joints[k], atol=1e-12)
    # one source of truth: the time field and the charts' cursor say the paused time
    assert p.time.value == pytest.approx(t, abs=1e-3)
    assert app.app.charts.cursor_time == pytest.approx(t)
    # scrubbing the time slider jumps there
    p.time.value = 20.0
    assert app.app.drawing.step == 200


@pytest.mark.slow
def test_a_late_playback_frame_never_overwrites_the_paused_time(app: AppHandle) -> None:
    # many pauses and seeks while playing fast: after each pause, the slider, the cursor
    # and the robot all show the clock's time (a frame read before the pause is dropped)
    pb, p = app.app.playback, app.app.controls.playback
    pb.set_speed(20.0)
    for i in range(8):
        pb.play()
        wait_until(lambda: app.app.drawing.step > 0, what="playing")
        pb.pause()
        t = pb.time
        assert p.time.value == pytest.approx(t, abs=1e-3)
        assert app.app.charts.cursor_time == pytest.approx(t)
        assert app.app.drawing.step == round(t / 0.1)
        pb.seek(3.0 * i)
        assert p.time.value == pytest.approx(3.0 * i) and app.app.charts.cursor_time == 3.0 * i


@pytest.mark.slow
def test_fields_off_comparison_lists_and_marks_what_it_hits(app: AppHandle) -> None:
    r = app.session.wait(what="compare_verify")
    app.app.wait_drawn(r.generation)
    cmp = r.compare
    assert not cmp.scene.planner.fields and cmp.force_magnitude.max() == 0
    assert r.compare_state == "done" and cmp.verification is not None
    d, c = app.app.drawing, app.app.controls.compare
    c.show.value = True  # the folder's checkbox shows the ghost (and the legend says so)
    assert d.ghost.root.visible and d.layer_visible("ghost")
    assert "hidden" not in app.app.controls.view.legend["ghost"].label
    np.testing.assert_allclose(d.ghost.path.points[:, 0], cmp.nozzle[:-1], atol=F32)
    # the case's fields-off collisions in words, with the bodies' names
    collisions = cmp.verification.collisions
    assert collisions, "case 1 with the fields off hits the flank"
    text = c.text.content
    assert "collides" in text and "wrist (link5) hits flank" in text
    assert "stream hits" in text
    # jump to the first: the ghost at that time, its colliding links red, the obstacle tinted
    first = first_collision(cmp)
    c.jump.value = True
    k = int(first["first_step"])
    assert not app.app.playback.playing and d.step == k and d.ghost.step == k
    hit = colliding_bodies(cmp)[k]
    assert first["body"] in hit
    assert d.ghost.robot.painted() == hit & d.ghost.robot.links and d.ghost.robot.painted()
    assert app.app.view.highlighted == first["obstacle"]
    # a step without collision: no red link
    free = next(j for j, b in enumerate(colliding_bodies(cmp)) if not b)
    app.app.actions.jump_to(free * 0.1)
    assert not d.ghost.robot.painted()


@pytest.mark.slow
def test_warnings_are_whole_name_bodies_and_jump_with_a_highlight(app: AppHandle) -> None:
    g = app.session.generation
    app.app.controls.parameters.input("planner.fields").value = False
    r = app.session.wait(g + 1, what="verify")
    app.app.wait_drawn(r.generation)
    if r.verify_state != "done":
        pytest.skip(f"verification {r.verify_state}: {r.verify_message}")
    warnings = [w for w in plan_warnings(r) if w.time_s is not None]
    assert warnings, "case 1 with the fields off should collide"
    status = app.app.controls.status
    wait_until(lambda: status.warning_buttons, what="warning buttons")
    first = warnings[0]
    assert first.kind == "collision" and first.body and first.obstacle
    text = status.warning_texts[0].content
    assert "wrist (link5) hits flank" in text and "mm deep" in text  # whole, not cut
    assert len(text) > 90
    status.warning_buttons[0].value = True  # click: jump there
    assert app.app.drawing.step == round(first.time_s / 0.1)
    assert not app.app.playback.playing
    assert app.app.drawing.highlighted == {first.body}
    assert first.body in app.app.drawing.robot.painted()
    assert app.app.view.highlighted == first.obstacle
    o = app.session.scene.obstacle(first.obstacle)
    tinted = mix(o.color, palette.COLLIDING_OBSTACLE_TINT, 0.6)
    assert tuple(app.app.view._drawn[first.obstacle].handle.color) == tinted
    # playing on clears the highlight
    app.app.actions.seek(0.0)
    assert not app.app.drawing.robot.painted() and app.app.view.highlighted is None


@pytest.mark.slow
def test_an_exact_check_is_shown_after_its_plan_and_timed(app: AppHandle) -> None:
    r = app.session.wait(what="verify")
    g = r.generation
    shown = app.app.wait_verified_shown(g, timeout=120)
    assert shown >= app.app.drawn_at[g]  # the plan first, then its check
    assert "planned and checked" in app.app.work.line.content
    with pytest.raises(TimeoutError, match=f"generation {g + 50} not shown"):
        app.app.wait_verified_shown(g + 50, timeout=0.2)
