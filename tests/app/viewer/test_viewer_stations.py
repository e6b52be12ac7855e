"""The Stations tab (a real ViserServer in process): the reach study runs on the task
worker (a second click meanwhile refused), its heat map's tiles are drawn one per cell
in the study's colours, a ctrl-click on a tile and the ranked list move the robot's base (the
path re-plans); a cover file (the engine's own, of the same small scene) draws a ghost
robot per station and the union coat in the coat's colours, and the stepper steps
through the stations in their order; a bad file is refused by its field; a scene without
a stations section shows the note instead."""

from __future__ import annotations

import io
import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
import viser

from app.viewer import AppHandle, start_app
from app.viewer.coat import coat_rgb
from app.viewer.controls.stations import TILE_CLICK
from app.viewer.stations_view import TILE_Z, reach_rgb, read_cover
from ff3d.export.cover_file import cover_json_bytes
from ff3d.scene import load_scene
from ff3d.stations.cover import cover
from ff3d.stations.place import PlaceResult, place
from tests.app.conftest import FIRST_PLAN_S, ray_to, upload, wait_until

#: A KUKA KR 6 before a small wall: 8 candidate bases (2 x 4 cells, one turn), a region
#: two stations share (a study and a cover of under a second each, once the kernels are loaded).
SCENE = """\
format: ff3d-scene/2
name: panel_wall
description: A KUKA KR 6 in front of a small wall, on a small floor area.
robot:
  urdf: kuka_kr6r700sixx
  base: {xyz: [0, 0, 0]}
  tool: {xyz: [0, 0, 0.06], rpy: [0, 0.7853981633974483, 0]}
stream: {length_m: 0.2, spot_margin_m: 0.02}
planner: {speed_mps: 0.1, dt_s: 0.05}
spray: {width_m: 0.1, flow_lpm: 0.1086}
obstacles:
  - name: wall
    box: {size: [0.1, 4.0, 1.5]}
    pose: {xyz: [0.75, 0.0, 0.75]}
    work_surface: true
path:
  surface: wall
  coverage:
    region: [[0.7, -0.7, 0.4], [0.7, 0.7, 0.4], [0.7, 0.7, 0.75], [0.7, -0.7, 0.75]]
    direction: [0, 0, 1]
stations:
  area: [[-0.25, -0.5], [0.25, -0.5], [0.25, 0.5], [-0.25, 0.5]]
  grid_m: 0.25
  yaw: 0.0
  setup_s: 300
"""


def ctrl_click(h: AppHandle, origin: Any, direction: Any) -> None:
    """A ctrl-click in the 3D view, delivered to its callbacks as viser delivers a
    browser's."""
    event = viser.SceneClickEvent(
        client=None,  # type: ignore[arg-type]  # no browser: no toast
        client_id=0,
        ray_origin=tuple(float(x) for x in origin),  # type: ignore[arg-type]
        ray_direction=tuple(float(x) for x in direction),  # type: ignore[arg-type]
        screen_pos=(0.5, 0.5),
        modifier=TILE_CLICK,
    )
    for entry in list(h.server.scene._scene_pointer_cb):
        if entry.event_type == "click" and entry.modifier == TILE_CLICK:
            entry.callback(event)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("stations") / "panel_wall.yaml"
    p.write_text(SCENE)
    return p


@pytest.fixture(scope="module")
def cover_bytes(scene_file: Path) -> bytes:
    """The engine's cover file of the small scene (run once)."""
    return cover_json_bytes(cover(load_scene(scene_file)))


@pytest.fixture
def app(scene_file: Path) -> Iterator[AppHandle]:
    h = start_app(str(scene_file), port=0)
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        yield h
    finally:
        h.stop()


@pytest.mark.slow
def test_the_study_draws_its_tiles_and_a_tile_moves_the_robot(app: AppHandle) -> None:
    c = app.app.controls.stations
    assert c.folder.visible and not c.note.visible
    gate = threading.Event()  # the task worker busy: the study waits its turn
    app.session.run_task("another task", gate.wait)
    c.study.value = True  # click
    assert c.running is not None and app.app.stations_view.tiles is None
    with pytest.raises(Exception, match="is running"):  # a second click is refused
        c.run_study()
    with pytest.raises(Exception, match="is running"):
        c.run_cover()
    gate.set()
    wait_until(lambda: c.place is not None and c.running is None, timeout=120, what="study")
    p = c.place
    assert isinstance(p, PlaceResult)
    # the same study as the engine's, one tile per cell (one turn, one height: per base)
    want = place(app.session.scene)
    np.testing.assert_array_equal(p.reach_frac, want.reach_frac)
    tiles = app.app.stations_view.tiles
    assert tiles is not None and len(tiles) == len(p.candidates) == 8
    mesh = app.app.stations_view.heat
    assert mesh is not None and app.server.scene.get_handle_by_name("/stations/heat") is mesh
    assert 0 < p.reach_frac.max() and p.reach_frac.min() < p.reach_frac.max()  # a real map
    # what was sent: a tile (4 corners, 2 triangles) per cell in its reach colour
    drawn = trimesh.load(io.BytesIO(mesh.glb_data), file_type="glb", force="mesh")
    assert len(drawn.vertices) == 4 * 8 and len(drawn.faces) == 2 * 8
    sent = np.asarray(drawn.visual.vertex_colors)[:, :3]
    want_rgb = np.repeat(reach_rgb(p.reach_frac[tiles.candidate]), 4, axis=0)
    assert sorted(map(tuple, sent)) == sorted(map(tuple, want_rgb))
    np.testing.assert_allclose(np.asarray(drawn.vertices)[:, 2], TILE_Z, atol=1e-6)
    assert c.candidate.options[0].startswith("1. ") and len(c.candidate.options) == 8
    # a click on the worst tile moves the base there (one edit: a new plan)
    worst = int(np.argmin(tiles.frac))
    x, y = tiles.centre[worst]
    gen0 = app.session.generation
    o, d = ray_to((x, y, TILE_Z), from_offset=(0.3, 0.2, 2.0))
    ctrl_click(app, o, d)
    gen = app.session.generation
    assert gen == gen0 + 1
    T = np.asarray(app.session.scene.robot.T_world_base)
    np.testing.assert_allclose(T, p.candidates.poses[tiles.candidate[worst]])
    assert c.pick_tile((9.0, 9.0, 1.0), (0.0, 0.0, -1.0)) is None  # off the map: nothing
    assert app.session.generation == gen
    # the ranked list's best candidate, and undo puts the tile's pose back
    c.candidate.value = c.candidate.options[0]
    c.move.value = True  # click
    wait_until(lambda: app.session.generation > gen, what="moved to the best")
    np.testing.assert_allclose(
        app.session.scene.robot.T_world_base, p.candidates.poses[int(p.ranking[0])]
    )
    app.app.wait_drawn(timeout=120)  # it re-plans from there
    app.app.actions.undo()
    np.testing.assert_allclose(app.session.scene.robot.T_world_base, T)


@pytest.mark.slow
def test_a_cover_file_draws_ghosts_and_the_union_coat_and_steps(
    app: AppHandle, cover_bytes: bytes
) -> None:
    c, v = app.app.controls.stations, app.app.stations_view
    doc = json.loads(cover_bytes)
    n = doc["station_count"]
    assert n >= 2  # the region is wider than one station reaches
    upload(c.open_cover, "panel_wall-cover.json", cover_bytes)
    assert c.cover is not None and len(v.ghosts) == n
    for s, ghost in zip(doc["stations"], v.ghosts):  # at the base, in the first joints
        np.testing.assert_allclose(ghost.cfg, s["plan"]["joints"][0], atol=1e-9)
    roots = [app.server.scene.get_handle_by_name(f"/stations/ghost{s['index']}") for s in doc["stations"]]  # fmt: skip
    for s, r in zip(doc["stations"], roots):
        assert r is not None
        np.testing.assert_allclose(r.position, np.asarray(s["base_pose"])[:3, 3], atol=1e-6)
    m = doc["coat"]["map"]
    assert v.coat is not None and len(v.coat.points) == len(m["thickness_um"])
    want = coat_rgb(np.asarray(m["thickness_um"]), doc["coat"]["target_dry_um"], doc["coat"]["tolerance"])  # fmt: skip
    np.testing.assert_array_equal(v.coat_colors, want)  # the map's own colours
    assert f"**{n}** stations" in c.job_line.content
    # the stepper: the first visited station highlighted with its numbers, then the next
    first, second = doc["order"][0], doc["order"][1]
    assert v.selected == first and f"Station **{first + 1}**" in c.station_line.content
    st = doc["stations"][first]
    assert f"{100 * st['coat']['within_tolerance_frac']:.1f} %" in c.station_line.content
    cycle = st["plan"]["time"][-1] - st["plan"]["time"][0]
    assert f"cycle time **{cycle:.0f} s**" in c.station_line.content
    assert v.ghosts[first].opacity is None and v.ghosts[second].opacity is not None
    mine = np.asarray(m["station"]) == first  # its points in the coat's colours, others pale
    np.testing.assert_array_equal(np.asarray(v.coat.colors)[mine], want[mine])
    assert not np.array_equal(np.asarray(v.coat.colors)[~mine], want[~mine])
    c.next.value = True  # click
    assert v.selected == second and f"Station **{second + 1}**" in c.station_line.content
    assert v.ghosts[second].opacity is None and v.ghosts[first].opacity is not None
    mine = np.asarray(m["station"]) == second
    np.testing.assert_array_equal(np.asarray(v.coat.colors)[mine], want[mine])
    assert not np.array_equal(np.asarray(v.coat.colors)[~mine], want[~mine])
    c.previous.value = True
    assert v.selected == first


@pytest.mark.slow
def test_a_bad_cover_file_is_refused_by_its_field(app: AppHandle, cover_bytes: bytes) -> None:
    c = app.app.controls.stations
    doc = json.loads(cover_bytes)
    doc["stations"][0]["base_pose"] = [[1, 0], [0, 1]]
    with pytest.raises(Exception, match=r"stations\[0\]\.base_pose"):
        read_cover(json.dumps(doc).encode(), "bad.json")
    with pytest.raises(Exception, match="ff3d-cover/1"):
        read_cover(b'{"format": "ff3d-plan/1"}', "plan.json")
    upload(c.open_cover, "bad.json", json.dumps(doc).encode())  # a message, nothing drawn
    assert c.cover is None and not app.app.stations_view.ghosts


@pytest.mark.slow
def test_a_scene_without_stations_shows_the_note() -> None:
    h = start_app("case1_ceiling", port=0)
    try:
        c = h.app.controls.stations
        assert c.note.visible and not c.folder.visible
        with pytest.raises(Exception, match="stations"):
            c.run_study()
    finally:
        h.stop()


@pytest.mark.slow
def test_plan_stations_runs_the_job_in_the_app_and_draws_it(app: AppHandle) -> None:
    c, v = app.app.controls.stations, app.app.stations_view
    want = cover(app.session.scene)
    c.plan.value = True  # click
    wait_until(lambda: c.cover is not None and c.running is None, timeout=300, what="job")
    assert c.cover is not None and len(c.cover.stations) == want.station_count == len(v.ghosts)
    assert c.cover_bytes is not None and c.cover_bytes.startswith(b'{"format":"ff3d-cover/1"')
    assert v.selected == want.job["order"][0] and "Station **" in c.station_line.content
