"""The Parameters tab (a real ViserServer in process) is the engine's parameter table:
an input per GUI row, in the row's display unit, applied through the table; a change
re-plans, a bad value is refused by name, undo puts the inputs back, and a row added to
the table appears in the app with no change to the app."""

from __future__ import annotations

import dataclasses

import pytest

from app.viewer import AppHandle
from ff3d.scene import params
from ff3d.scene.params import PARAMS, get_value
from tests.app.conftest import wait_until


def test_every_gui_row_of_the_table_is_an_input_in_its_display_unit(app: AppHandle) -> None:
    c = app.app.controls.parameters
    scene = app.session.scene
    links = [f.name for f in scene.fields]
    assert set(c.links) == set(links) == {"stream", "forearm", "upper_arm"}
    expected = {
        (p.path, link)
        for p in PARAMS
        if p.gui
        for link in (links if p.group == "fields" else [None])
    }
    assert set(c.inputs) == expected
    for (path, link), handle in c.inputs.items():
        p = params.param(path)
        value = get_value(scene, p, link)
        if p.kind == "float":
            assert handle.value == pytest.approx(p.to_display(value))
            if p.shown_unit:
                assert handle.label == f"{p.label} ({p.shown_unit})"
        else:
            assert handle.value == value
        if p.equation:
            assert p.equation in handle.hint
    # the spot speed in mm/s, the stream length in mm
    speed = c.input("planner.speed_mps")
    assert speed.label == "v_p spot speed (mm/s)" and speed.value == 30.0
    assert c.input("stream.length_m").label == "Stream length (mm)"
    assert c.input("stream.length_m").value == 1e3 * scene.stream.length_m


@pytest.mark.slow
def test_a_parameter_change_replans(app: AppHandle) -> None:
    c = app.app.controls.parameters
    r0 = app.app.result
    g = app.session.generation
    c.input("fields[].kf", "stream").value = 10.0
    r = app.app.wait_drawn(g + 1)
    assert r.traj.scene.fields[0].kf == 10.0
    assert r.traj.force_magnitude[:, 0].max() <= 10.0 + 1e-9
    assert r0.traj.force_magnitude[:, 0].max() > 10.0  # it did bite before
    # the spot speed, typed in mm/s, sets the number of steps
    g = app.session.generation
    c.input("planner.speed_mps").value = 60.0
    r = app.app.wait_drawn(g + 1)
    assert r.traj.scene.planner.speed_mps == 0.06
    assert r.traj.n_steps == r.traj.path.n_steps(0.06, 0.1)
    assert r.traj.n_steps < r0.traj.n_steps
    # the stream length, typed in mm
    g = app.session.generation
    c.input("stream.length_m").value = 320.0
    r = app.app.wait_drawn(g + 1)
    assert r.scene.stream.length_m == pytest.approx(0.32, abs=1e-12)
    # a bad value: the message names the field, the scene keeps its value
    before = app.session.scene
    c.input("planner.dt_s").value = -0.5
    assert "planner.dt_s" in app.app.messages.markdown.content
    assert app.session.scene is before
    assert c.input("planner.dt_s").value == before.planner.dt_s  # the input is put back
    c.input("planner.speed_mps").value = -5.0  # refused in the unit it was typed in
    assert "must be > 0 mm/s, got -5 mm/s" in app.app.messages.markdown.content
    assert app.session.scene is before
    # fields off: no force anywhere
    g = app.session.generation
    c.input("planner.fields").value = False
    r = app.app.wait_drawn(g + 1)
    assert not r.traj.scene.planner.fields and r.traj.force_magnitude.max() == 0.0
    assert "fields off" in app.app.controls.status.summary.content


@pytest.mark.slow
def test_undo_restores_parameters_and_inputs(app: AppHandle) -> None:
    kp = app.app.controls.parameters.input("fields[].kp", "forearm")
    kp.value = 1.2
    kp.value = 1.25  # the same input moved on: one undo step
    assert app.session.scene.fields[1].kp == 1.25
    app.session.undo()
    assert app.session.scene.fields[1].kp == 1.1
    assert kp.value == 1.1  # the input follows


def test_a_row_added_to_the_table_is_an_input_with_no_change_to_the_app(monkeypatch, start) -> None:
    # the spot margin is in the table but not shown: show it, as a new row would be
    rows = tuple(
        dataclasses.replace(p, gui=True, gui_lo=0.0, gui_hi=100.0, gui_step=1.0)
        if p.path == "stream.spot_margin_m"
        else p
        for p in PARAMS
    )
    monkeypatch.setattr(params, "PARAMS", rows)
    monkeypatch.setattr(params, "_BY_PATH", {p.path: p for p in rows})
    h = start("case1_ceiling")
    margin = h.app.controls.parameters.input("stream.spot_margin_m")
    assert margin.label == "Spot margin (mm)"
    assert margin.value == pytest.approx(1e3 * h.session.scene.stream.spot_margin_m)
    g = h.session.generation
    margin.value = 30.0
    assert h.app.wait_drawn(g + 1).scene.stream.spot_margin_m == pytest.approx(0.03)


@pytest.mark.slow
def test_the_summary_shows_the_oscillation_measure_and_clearance_by_body(start) -> None:
    """case2_corner in the paper's switching and then in the damped mode, chosen in the
    Parameters tab: the status gives each plan's oscillation measure (as the plan's
    summary computes it) and, once checked exactly, the clearance of each body class."""
    h = start("case2_corner")
    r = h.session.wait(what="verify")
    text = h.app.controls.status.summary.content
    s = r.traj.summary()
    assert "oscillation (switch mode)" in text
    assert f"RMS {s['stream_ang_acc_rms_rad_s2']:.3f}" in text
    assert f"{s['stream_reversals']} reversals" in text
    arm = s["min_clearance_by_class_m"]["robot"]
    wait_until(lambda: f"arm {1e3 * arm:.1f}" in h.app.controls.status.summary.content)
    g = h.session.generation
    h.app.controls.parameters.input("planner.moment_mode").value = "damped"
    r2 = h.app.wait_drawn(g + 1)
    s2 = r2.traj.summary()
    text = h.app.controls.status.summary.content
    assert "oscillation (damped mode)" in text
    assert f"RMS {s2['stream_ang_acc_rms_rad_s2']:.3f}" in text
    assert s2["stream_ang_acc_rms_rad_s2"] < s["stream_ang_acc_rms_rad_s2"] / 5  # the corner
