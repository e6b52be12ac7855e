"""The scene's stations section and faces_facing targets: read, written back, every
mistake named; the faces split into patches that each face one way, faces in contact
with another obstacle left out, a raster fitted to each face's closed and open edges, one
map over them all; and the shipped girder's mesh is its script's."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ff3d.coverage.facing import (
    EDGE_LEAN_RAD,
    EDGE_LINE_M,
    PASS_END_M,
    facing_parts,
    front_tilted,
    part_layers,
    unfold,
    union_layout,
)
from ff3d.coverage.surface import refined_surface
from ff3d.errors import SceneError
from ff3d.planning.path import build_path
from ff3d.scene import SceneGeometry, load_scene, scene_from_dict, scene_to_dict
from ff3d.stations.candidates import candidate_bases

ROOT = Path(__file__).resolve().parents[3]


def _doc(**stations: Any) -> dict[str, Any]:
    return {
        "name": "s",
        "obstacles": [{"name": "w", "box": {"size": [1, 1, 1]}, "work_surface": True}],
        "path": {
            "surface": "w",
            "coverage": {"faces_facing": {"normal": [0, 2, 0], "max_angle_deg": 95}},
        },
        "stations": {"area": [[0, 1], [2, 1], [2, 2], [0, 2]], **stations},
    }


def test_stations_and_faces_facing_read_and_write_back() -> None:
    scene = scene_from_dict(_doc(z=[0.0, 0.5], yaw=[-1.6, -1.5], grid_m=0.5, setup_s=120))
    st = scene.stations
    assert st is not None and st.z_m == (0.0, 0.5) and st.yaw_rad == (-1.6, -1.5)
    assert st.heights() == [0.0, 0.25, 0.5] and st.setup_s == 120 and st.overlap_m is None
    ff = scene.path.coverage.faces_facing  # type: ignore[union-attr]
    assert ff is not None and ff.normal == (0.0, 1.0, 0.0) and ff.max_angle_deg == 95
    again = scene_from_dict(scene_to_dict(scene))
    assert again.stations == st and again.path == scene.path
    free = scene_from_dict(_doc()).stations
    assert free is not None and free.yaw_rad is None and len(free.yaws()) == 8


@pytest.mark.parametrize(
    ("stations", "field", "words"),
    [
        ({"area": [[0, 0], [1, 1]]}, "stations.area", "at least 3 corners"),
        ({"area": [[0, 0], [1, 1], [1, 0], [0, 1]]}, "stations.area", "crosses itself"),
        ({"area": [[0, 0], [1, "a"], [0, 1]]}, "stations.area[1][1]", "finite number"),
        ({"yaw": "sideways"}, "stations.yaw", "free"),
        ({"z": [1.0, 0.0]}, "stations.z", "min <= max"),
        ({"grid_m": 0.011}, "stations.grid_m", "candidate bases"),
        ({"angle_tol_rad": 2.0}, "stations.angle_tol_rad", "<= 1.5708"),
        ({"setup": 3}, "stations.setup", "unknown field"),
    ],
)
def test_a_bad_stations_section_names_its_field(
    stations: dict[str, Any], field: str, words: str
) -> None:
    doc = _doc()
    doc["stations"].update(stations)
    with pytest.raises(SceneError) as e:
        scene_from_dict(doc)
    assert e.value.field == field and words in e.value.message


def test_a_bad_faces_facing_names_its_field() -> None:
    doc = _doc()
    doc["path"]["coverage"]["faces_facing"] = {"normal": [0, 0, 0]}
    with pytest.raises(SceneError, match="non-zero") as e:
        scene_from_dict(doc)
    assert e.value.field == "path.coverage.faces_facing.normal"
    doc["path"]["coverage"] = {"faces_facing": {"normal": [0, 1, 0]}, "face": "+y"}
    with pytest.raises(SceneError, match="exactly one"):
        scene_from_dict(doc)


def test_candidates_are_the_grid_points_inside_the_area_at_every_turn() -> None:
    doc = _doc(grid_m=0.5, yaw=[0.0, 1.0], yaw_step_rad=0.5)
    doc["stations"]["area"] = [[0, 0], [2, 0], [0, 2]]  # a triangle
    scene = scene_from_dict(doc)
    cand = candidate_bases(scene.stations, scene.robot.T_world_base)  # type: ignore[arg-type]
    xy = np.unique(cand.xy, axis=0)
    assert np.all(xy.sum(axis=1) < 2.0) and len(xy) == 6
    assert len(cand) == 3 * len(xy)  # three turns: 0, 0.5, 1 rad
    np.testing.assert_allclose(cand.poses[:, :3, 3], np.c_[cand.xy, cand.z])
    yaw = np.arctan2(cand.poses[:, 1, 0], cand.poses[:, 0, 0])
    np.testing.assert_allclose(yaw, cand.yaw, atol=1e-12)


def test_the_girder_mesh_is_its_scripts_and_splits_into_faces_that_face_one_way() -> None:
    import sys

    sys.path.insert(0, str(ROOT / "scenes"))
    try:
        import make_girder_bay
    finally:
        sys.path.pop(0)
    assert (ROOT / "scenes" / "girder_bay_web.stl").read_bytes() == make_girder_bay.stl_bytes()
    scene = load_scene(ROOT / "scenes" / "girder_bay.yaml")
    geometry = SceneGeometry(scene)
    spec = scene.path.coverage  # type: ignore[union-attr]
    parts = facing_parts(spec, geometry, "web")
    # six bays, ten stiffener sides, five stiffener fronts, the web's two ends; the web's
    # top and bottom (under the flanges) and the stiffeners' ends are in contact: left out
    assert len(parts) == 23
    n = parts.normals
    assert np.sum(n[:, 1] > 0.99) == 11 and np.sum(np.abs(n[:, 0]) > 0.99) == 12
    assert not np.any(np.abs(n[:, 2]) > 0.5)
    world = geometry.world_mesh(0)
    for k, region in enumerate(parts.regions):
        assert np.all(world.face_normals[region.faces] @ n[k] > 0.999)  # flat faces
    areas = sorted(round(r.area_m2, 4) for r in parts.regions)
    assert areas[-1] == pytest.approx(1.985 * 1.2, abs=1e-3)  # a whole bay
    web = 10 * 1.2 - 5 * 0.015 * 1.2
    stiffeners = 5 * 1.2 * (2 * 0.15 + 0.015)
    assert sum(areas) == pytest.approx(web + stiffeners + 2 * 0.016 * 1.2, rel=1e-5)


def test_a_faces_raster_fits_its_closed_edges_and_reaches_past_its_open_ones() -> None:
    scene = load_scene(ROOT / "scenes" / "girder_bay.yaml")
    geometry = SceneGeometry(scene)
    spec = scene.path.coverage  # type: ignore[union-attr]
    parts = facing_parts(spec, geometry, "web")
    bay = next(k for k in range(len(parts)) if parts.normals[k][1] > 0.99)
    side = next(k for k in range(len(parts)) if parts.normals[k][0] > 0.99 and parts.regions[k].area_m2 > 0.1)  # fmt: skip
    over = (0.05, 0.05)
    # a bay: every edge closed (stiffeners, flanges): the lines start at its sides, the
    # passes stop half a spacing short of the edge passes that run along the flanges
    assert parts.closed[bay] is not None and parts.closed[bay].all()
    layer, edges = part_layers(spec, parts, bay, 0.054, over)
    pts = np.concatenate(parts.regions[bay].polygons)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    v = layer.lines  # the passes run up (along q): the lines are across p
    assert v.min() == pytest.approx(lo[0] + EDGE_LINE_M) and v.max() == pytest.approx(
        hi[0] - EDGE_LINE_M
    )
    assert np.diff(v).max() <= 0.054 + 1e-12
    iv = np.concatenate(layer.intervals)
    short = EDGE_LINE_M + 0.027
    assert iv[:, 0].min() == pytest.approx(lo[1] + short) and iv[:, 1].max() == pytest.approx(
        hi[1] - short
    )
    # the edge passes: along p, EDGE_LINE_M inside each flange, leaning towards it, from
    # PASS_END_M inside one stiffener to PASS_END_M inside the other; the raster's roll
    assert len(edges.lines) == 2 and edges.tool_angle == layer.angle
    assert abs(math.cos(edges.angle - layer.angle)) < 1e-9
    q = np.sort(np.abs(edges.lines))
    np.testing.assert_allclose(q, np.sort(np.abs([lo[1] + EDGE_LINE_M, hi[1] - EDGE_LINE_M])), atol=1e-9)  # fmt: skip
    assert edges.lean is not None and np.all(np.abs(edges.lean) == EDGE_LEAN_RAD)
    ev = np.concatenate(edges.intervals)
    assert np.ptp(ev) == pytest.approx(hi[0] - lo[0] - 2 * PASS_END_M)
    # a stiffener's side: closed at the web, the flanges; open at its free edge
    assert parts.closed[side] is not None and 0 < parts.closed[side].sum() < 4
    layer, edges = part_layers(spec, parts, side, 0.054, over)
    pts = np.concatenate(parts.regions[side].polygons)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert layer.lines.min() < lo[0] or layer.lines.max() > hi[0]  # past the free edge
    ev = np.concatenate(edges.intervals)  # the edge passes reach past it too
    assert ev.min() < lo[0] or ev.max() > hi[0]


@pytest.mark.slow
def test_one_map_lies_over_every_face_and_the_planned_path_visits_each() -> None:
    scene = load_scene(ROOT / "scenes" / "girder_bay.yaml")
    geometry = SceneGeometry(scene)
    spec = scene.path.coverage  # type: ignore[union-attr]
    parts = facing_parts(spec, geometry, "web")
    layers = [part_layers(spec, parts, k, 0.054, (0.05, 0.05)) for k in range(len(parts))]
    union = unfold(parts)
    assert np.all(np.diff(np.sort(union.spans, axis=0), axis=0)[:, 0] > 0)  # side by side
    layout = union_layout("web", parts, union, layers, spacing=0.054, overspray=(0.05, 0.05))
    surface = refined_surface(layout, scene.spray)
    assert surface.weight.sum() == pytest.approx(layout.region.area_m2, rel=2e-3)
    # every map vertex on the web mesh: within the sagitta of nothing (flat faces)
    _, d, _ = geometry.world_mesh(0).nearest.on_surface(surface.vertices[::97])
    assert d.max() < 1e-6
    path = build_path(scene.path, geometry)  # ff3d plan's path: every patch, in one
    assert path.coverage is not None and len(path.coverage.parts) == 23
    visited = {label.split(":")[0] for _, _, label in path.legs if not label.startswith("transit")}
    assert visited == set(parts.names)
    assert path.spray is not None
    for f, t, label in path.legs:  # the transits run with the spray off, off the surface
        if label.startswith("transit"):
            assert not path.spray[f:t].any()


def test_faces_beside_the_front_are_sprayed_from_its_side() -> None:
    n = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [-math.sqrt(0.5), math.sqrt(0.5), 0.0]])
    d = front_tilted(n, np.array([0.0, 1.0, 0.0]), 0.35)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    np.testing.assert_allclose(d[0], [0.0, -1.0, 0.0])  # facing the front: square on
    ang = np.arccos(np.clip(-np.einsum("ij,ij->i", d, n), -1, 1))
    np.testing.assert_allclose(ang[1:], [0.35, 0.35])  # turned by the tolerance, no more
    assert d[1][1] < 0 and d[2][1] < -0.7  # the nozzle on the front's side
