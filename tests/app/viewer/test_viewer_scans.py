"""Scans in the app (a real ViserServer in process): ``scanned_soffit`` opens, plans and
is checked; its clouds are drawn as points (coloured by height or by the distance to the
robot, counted in the View folder), the soffit's fitted surface over them; clicks land on
the fitted surface and a coverage region picked there is coated; a cloud is moved and
turned as a whole about its centre, never resized; a scan uploaded through the mesh
upload is checked, kept in the scan store and drawn; a bad one changes nothing."""

from __future__ import annotations

import hashlib
import io
from collections.abc import Iterator
from pathlib import Path

import laspy
import numpy as np
import pytest
import trimesh
import yaml

from app.viewer import AppHandle, camera, clouds, coat, start_app
from app.viewer.actions import CLICK_SELECTS
from app.viewer.exports import export_file
from ff3d.geometry import transforms as tf
from ff3d.scene import SceneGeometry, parse_scene_text
from ff3d.scene.scans.view import _ramp
from tests.app.conftest import F32, FIRST_PLAN_S, click, drag, ray_to, upload, wait_until

#: every test here is slow (the fast tier is `pytest -m "not slow"`)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def soffit(tmp_path_factory: pytest.TempPathFactory) -> Iterator[AppHandle]:
    h = start_app("scanned_soffit", port=0, scans_dir=tmp_path_factory.mktemp("scans"))
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        yield h
    finally:
        h.stop()


def _world(h: AppHandle, name: str) -> np.ndarray:
    """The points drawn of cloud ``name``, in the world."""
    d = h.app.view._clouds[name]
    R = tf.matrix_from_quat(np.asarray(d.handle.wxyz))
    return np.asarray(d.handle.points, dtype=np.float64) @ R.T + np.asarray(d.handle.position)


def test_the_scanned_soffit_opens_plans_and_is_checked(soffit: AppHandle) -> None:
    h = soffit
    r = h.app.wait_drawn()
    assert r.error is None and r.traj is not None and r.traj.completed
    assert r.traj.n_steps == 1807
    h.app.wait_verified_shown(r.generation, timeout=120)
    v = h.session.latest.traj.verification
    assert v is not None and v.collisions == [] and v.min_clearance_m > 0.005
    # the clouds are points, the CAD duct a mesh
    assert set(h.app.view._clouds) == {"soffit", "flank"}
    assert set(h.app.view._drawn) == {"ventilator"}
    assert h.app.view.cloud_counts() == {"soffit": (39806, 39806), "flank": (37893, 37893)}
    counts = h.app.controls.view.scan_counts
    assert counts.visible and "soffit 39,806 of 39,806, flank 37,893 of 37,893" in counts.content
    soffit_d, flank_d = h.app.view._clouds["soffit"], h.app.view._clouds["flank"]
    assert soffit_d.surface is not None and flank_d.surface is None  # the fitted plane
    assert soffit_d.label is not None and "scanned work surface" in soffit_d.label.text
    assert 0.005 < soffit_d.handle.point_size < 0.01  # about the spacing
    # the points are the clouds where the scene puts them (float32 on the wire)
    g = SceneGeometry(h.session.scene)
    np.testing.assert_allclose(_world(h, "soffit"), g.clouds[0].cloud.points, atol=1e-5)
    # the legend lists the scan's rows, and they hide their layers
    legend = h.app.controls.view.legend
    for key in ("scan", "fitted"):
        assert legend[key].visible
        legend[key].value = True
        assert not h.app.actions.layers[key].visible and legend[key].label.endswith("(hidden)")
        legend[key].value = True
        assert h.app.actions.layers[key].visible


def _colours(h: AppHandle) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    names = ("soffit", "flank")
    pts = {n: _world(h, n) for n in names}
    return pts, {n: np.asarray(h.app.view._clouds[n].handle.colors) for n in names}


def test_points_are_coloured_by_height_or_distance(soffit: AppHandle) -> None:
    h = soffit
    view = h.app.controls.view
    assert view.scan_colours.visible and view.scan_colours.value == "by height"
    pts, col = _colours(h)
    # one ramp over both clouds' heights: the wall runs through it, the level soffit is
    # one colour (not its 2.5 mm noise stretched over the whole ramp)
    z = np.concatenate([pts["soffit"][:, 2], pts["flank"][:, 2]])
    lo, hi = z.min(), z.max()
    for n in pts:
        want = _ramp((pts[n][:, 2] - lo) / (hi - lo))
        # float32 positions, a span rounded to 0.1 mm: a step or so of the ramp
        assert np.abs(col[n].astype(int) - want).max() <= 4, n
    assert np.ptp((pts["soffit"][:, 2] - lo) / (hi - lo)) < 0.05
    assert np.ptp((pts["flank"][:, 2] - lo) / (hi - lo)) > 0.9
    handle = h.app.view._clouds["flank"].handle
    view.scan_colours.value = "by distance to the robot"
    assert h.app.view._clouds["flank"].handle is handle  # only the colours were sent
    pts, col = _colours(h)
    base = h.session.scene.robot.T_world_base[:3, 3]
    d = {n: np.linalg.norm(p - base, axis=1) for n, p in pts.items()}
    lo = min(x.min() for x in d.values())
    hi = max(x.max() for x in d.values())
    for n in pts:
        assert np.abs(col[n].astype(int) - _ramp((d[n] - lo) / (hi - lo))).max() <= 4, n
    view.scan_colours.value = "by height"


def test_the_camera_frames_the_robot_past_the_clouds(soffit: AppHandle) -> None:
    scene = soffit.session.scene
    v = camera.frame(scene)
    assert v.position[2] >= camera.FLOOR_Z + camera.MIN_HEIGHT_M
    rob = camera.Sight(camera.robot_points(scene, None))
    occ = camera._Occluders(scene)
    assert camera._visible(occ, v.position[None], rob)[0] > 0.8
    # the stand-in of the flank's points hides what is behind them
    flank = clouds.ray_mesh(scene, 1)
    assert len(flank.faces) > 0 and clouds.ray_mesh(scene, 1) is flank  # cached, with its rays
    behind = np.array([0.3, -0.9, 2.5])  # beyond the flank's wall, seen from the robot
    o = np.array([0.3, 0.0, 2.5])
    hit = occ.first_hit(o[None], ((behind - o) / np.linalg.norm(behind - o))[None])[0]
    assert hit < np.linalg.norm(behind - o)


def test_clicks_land_on_the_fitted_surface_and_pick_a_region(soffit: AppHandle) -> None:
    h = soffit
    scene0 = h.session.scene
    c = h.app.controls.coverage
    c.to_waypoints()
    # a click on the flank's points: no work surface, says so; with "selects": selects it
    click(h, *ray_to((0.3, -0.56, 2.6), (0.0, 1.0, 0.0)))
    assert "'flank' is not a work surface" in h.app.messages.markdown.content
    h.app.controls.path.click_mode.value = CLICK_SELECTS
    click(h, *ray_to((0.3, -0.56, 2.6), (0.0, 1.0, 0.0)))
    assert h.app.actions.selected_obstacle == "flank"
    h.app.controls.path.click_mode.value = "adds a waypoint"
    # clicks from below the soffit: waypoints on its fitted plane, not on a point
    for xy in ((0.12, -0.40), (0.40, -0.40), (0.40, 0.12)):
        click(h, *ray_to((*xy, 3.0)))
    wps = np.array([w.point for w in h.session.scene.path.waypoints])
    assert len(wps) == 3
    surface = clouds.scene_cloud(h.session.scene, 0).surface
    assert surface is not None and surface.kind == "plane"
    _, dist, _ = trimesh.proximity.closest_point(surface.mesh, wps)
    assert dist.max() < 1e-9
    g = h.session.generation
    c.from_waypoints()
    region = np.array(h.session.scene.path.coverage.region)
    _, d, _ = trimesh.proximity.closest_point(surface.mesh, region)
    assert len(region) == 4 and d.max() < 1e-9  # the polygon is on the fitted plane
    r = h.app.wait_drawn(g + 1, timeout=300)
    assert r.error is None and r.traj.coat is not None
    st = r.traj.coat.statistics
    assert st["within_tolerance_frac"] > 0.95 and 0.9 * 100 < st["mean_um"] < 1.1 * 100
    # the coat is drawn, on the fitted surface
    wait_until(lambda: c.drawn_generation >= r.generation, what="coat drawn")
    assert c.view.map is not None and c.view.colors is not None
    _, d, _ = trimesh.proximity.closest_point(surface.mesh, r.traj.coat.surface.vertices)
    assert d.max() < 1e-6
    # the map floats out of the scan's noise (3 sigma and half a spacing off the plane)
    # and shows the path's extent and a spray width, not the plane over the whole scan
    rep = clouds.scene_cloud(r.scene, 0).cloud.report
    assert coat.lift_m(r.traj) == pytest.approx(coat.LIFT_M + 3 * rep.noise_m + 0.5 * rep.spacing_m)
    assert 0.004 < coat.lift_m(r.traj) - coat.LIFT_M < 0.02
    faces = coat.shown_faces(r.traj)
    s = r.traj.coat.surface
    assert 0 < faces.sum() < 0.9 * len(faces)
    centres = np.asarray(s.vertices)[np.asarray(s.faces)[faces]].mean(axis=1)
    lo, hi = region.min(axis=0)[:2], region.max(axis=0)[:2]  # the region is level (z = 3)
    assert np.all(centres[:, :2] >= lo - 0.3) and np.all(centres[:, :2] <= hi + 0.3)
    all_c = np.asarray(s.vertices)[np.asarray(s.faces)].mean(axis=1)
    under = np.all((all_c[:, :2] >= lo) & (all_c[:, :2] <= hi), axis=1)
    assert np.all(faces[under])  # every face under the region is shown
    h.session.load(scene0, "back")
    h.app.wait_drawn()


def test_a_cloud_moves_and_turns_as_a_whole(soffit: AppHandle) -> None:
    h = soffit
    scene0 = h.session.scene
    o = h.app.controls.obstacles
    o.obstacle.value = "flank"
    gizmo = h.app.view.obstacle_gizmo
    centre = clouds.pivot(scene0, 1)  # its box's centre: the frame is the site's origin
    np.testing.assert_allclose(gizmo.position, centre, atol=F32)
    assert "scan: 37,893 points of flank.laz, margin 14.9 mm" in o.pose.content
    assert not any(hh.visible for hh in o.sizes().values())  # no size to type
    with pytest.raises(Exception, match="moved and turned as a whole, never resized"):
        h.app.actions.set_obstacle_size("flank", [1.0])
    handle = h.app.view._clouds["flank"].handle
    g = h.session.generation
    drag(h, gizmo, centre + [0.0, -0.05, 0.0])
    wait_until(lambda: h.session.generation > g, what="edit")
    T = h.session.scene.obstacle("flank").T_world_obstacle
    np.testing.assert_allclose(T[:3, 3], [0.0, -0.05, 0.0], atol=1e-6)
    assert h.app.view._clouds["flank"].handle is handle  # a pose, not the points again
    np.testing.assert_allclose(handle.position, T[:3, 3], atol=F32)
    # a turn about its centre keeps the centre where it is
    R = tf.matrix_from_rpy([0.0, 0.0, 0.1])
    g = h.session.generation
    drag(h, gizmo, centre + [0.0, -0.05, 0.0], tf.quat_from_matrix(R))
    wait_until(lambda: h.session.generation > g, what="edit")
    T = h.session.scene.obstacle("flank").T_world_obstacle
    np.testing.assert_allclose(T[:3, :3] @ centre + T[:3, 3], centre + [0, -0.05, 0], atol=1e-6)
    r = h.app.wait_drawn(timeout=300)
    assert r.error is None
    h.session.load(scene0, "back")
    h.app.wait_drawn()


def test_a_painted_clouds_spot_margin_is_refused_by_the_engines_rule(soffit: AppHandle) -> None:
    from ff3d.scene.params import param

    before = soffit.session.scene
    with pytest.raises(Exception, match=r"stream\.spot_margin_m.*too short for the painted cloud"):
        soffit.app.actions.set_param(param("stream.spot_margin_m"), 0.015)  # needs 19.8 mm
    assert soffit.session.scene is before


def test_exports_of_a_cloud_scene(soffit: AppHandle) -> None:
    h = soffit
    _, data = export_file("Scene YAML", h.session.scene, h.session.latest)
    doc = yaml.safe_load(data)
    assert doc["obstacles"][0]["cloud"]["file"] == "scans/soffit.ply"
    from ff3d.data import scenes_dir

    again = parse_scene_text(data.decode(), base_dir=scenes_dir())
    assert [o.name for o in again.obstacles] == ["soffit", "flank", "ventilator"]
    for kind in ("Plan JSON", "Joints CSV", "Figure PNG"):
        _, body = export_file(kind, h.session.scene, h.session.latest)
        assert len(body) > 1000, kind


def _laz_wall(n_u: int = 160, n_v: int = 100, offset: float = 0.0) -> bytes:
    u, v = np.meshgrid(np.arange(n_u) * 0.006, np.arange(n_v) * 0.006)
    p = np.column_stack([u.ravel() - 0.4, np.full(u.size, 1.0), v.ravel() + 2.0]) + offset
    p += np.random.default_rng(5).normal(0, 0.002, p.shape)
    header = laspy.LasHeader(point_format=0, version="1.4")
    header.scales = np.array([1e-4] * 3)
    header.offsets = np.floor(p.min(axis=0))
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    buf = io.BytesIO()
    las.write(buf, do_compress=True, laz_backend=laspy.LazBackend.Lazrs)
    return buf.getvalue()


def test_a_scan_uploaded_is_kept_and_drawn(tmp_path: Path) -> None:
    store = tmp_path / "scans"
    h = start_app("case1_ceiling", port=0, scans_dir=store)
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        c, message = h.app.controls.scene, h.app.messages.markdown
        before = h.session.scene
        data = _laz_wall()
        upload(c.add_mesh, "cut.laz", data[: len(data) // 3])
        assert "cut.laz" in message.content and h.session.scene is before
        c.mesh_units.value = "mm"
        upload(c.add_mesh, "site_scan.laz", data)  # metres read as millimetres
        assert "metres read as millimetres" in message.content and "units" in message.content
        assert h.session.scene is before
        assert list(store.iterdir()) == []  # nothing of a refused upload
        c.mesh_units.value = "m"
        upload(c.add_mesh, "site_scan.laz", data)
        o = h.session.scene.obstacles[-1]
        digest = hashlib.sha256(data).hexdigest()
        assert o.name == "site_scan" and o.shape == "cloud"
        assert o.cloud.file == f"@scans/{digest}.laz"
        assert (store / f"{digest}.laz").read_bytes() == data
        np.testing.assert_allclose(o.T_world_obstacle, np.eye(4))  # where it was scanned
        assert "16,000 points" in message.content and "where it was scanned" in message.content
        assert h.app.actions.selected_obstacle == "site_scan"
        assert h.app.view.cloud_counts()["site_scan"] == (16000, 16000)
        assert h.app.controls.view.scan_counts.visible
        r = h.app.wait_drawn(timeout=300)
        assert r.error is None and "site_scan" in r.traj.obstacle_names
        # a work surface now: its plane fitted and drawn
        h.app.controls.obstacles.work_surface.value = True
        assert h.session.scene.obstacle("site_scan").work_surface
        assert h.app.view._clouds["site_scan"].surface is not None
        # georeferenced coordinates: placed in front of the robot instead
        upload(c.add_mesh, "far.laz", _laz_wall(offset=5000.0))
        far = h.session.scene.obstacles[-1]
        assert "in front of the robot" in message.content
        assert np.linalg.norm(far.T_world_obstacle[:3, 3]) > 4000
        # a PLY with faces is a mesh, one without a scan
        mesh_ply = trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(file_type="ply")
        upload(c.add_mesh, "crate.ply", mesh_ply)
        assert h.session.scene.obstacles[-1].shape == "mesh"
        pts = trimesh.PointCloud(np.random.default_rng(1).uniform(0, 0.3, (2000, 3)) + [0, 1, 2])
        upload(c.add_mesh, "pile.ply", pts.export(file_type="ply"))
        assert h.session.scene.obstacles[-1].shape == "cloud"
    finally:
        h.stop()


def test_without_a_state_folder_scans_cannot_be_uploaded(app: AppHandle) -> None:
    before = app.session.scene
    upload(app.app.controls.scene.add_mesh, "wall.laz", _laz_wall())
    assert "keeps no state folder" in app.app.messages.markdown.content
    assert app.session.scene is before


def _transfer_start(h: AppHandle, button, name: str, size: int) -> str:
    """A browser's transfer-start message for an upload of ``size`` bytes through
    ``button``, into viser's handlers (viser's own, then the app's cap); its id."""
    import asyncio
    import uuid

    from viser import _messages

    tid = uuid.uuid4().hex
    msg = _messages.FileTransferStartUpload(
        source_component_uuid=button._impl.uuid, transfer_uuid=tid, filename=name,
        mime_type="", part_count=max(1, size // 524_288), size_bytes=size,
    )  # fmt: skip
    coro = h.server.gui._websock_interface._handle_incoming_message(0, msg)
    asyncio.run_coroutine_threadsafe(coro, h.server.get_event_loop()).result(timeout=10)
    return tid


def test_bad_scan_uploads_change_nothing_and_leave_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Through the app's upload: a truncated scan, NaN points, millimetres read as metres,
    a file past the cap (refused by the size the browser declares, before it sends the
    file), a name that is a path: each said in the panel, the scene as it was, nothing in
    the scan store or the temporary folder."""
    from app.service.scans import ScanLimits

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(__import__("tempfile"), "tempdir", str(tmp))
    store = tmp_path / "scans"
    data = _laz_wall()
    cap = 3 * len(data)
    h = start_app("case1_ceiling", port=0, plan=False, scans_dir=store,
                  scan_limits=ScanLimits(max_bytes=cap))  # fmt: skip
    try:
        c, message = h.app.controls.scene, h.app.messages.markdown
        before = h.session.scene
        nan = np.random.default_rng(2).uniform(0, 0.4, (3000, 3)) + [0.0, 1.0, 2.0]
        nan[5, 2] = np.inf
        cases = [
            ("cut.laz", data[: len(data) // 2], "m", "cut.laz"),
            ("nan.xyz", trimesh.PointCloud(nan).export(file_type="xyz").encode(), "m",
             "NaN or infinite coordinates (the first is point 5)"),
            ("site.laz", data, "mm", "metres read as millimetres"),
            ("big.laz", data * 4, "m", f"more than {cap} bytes"),
            ("../../evil.laz", data, "m", "is a path"),
        ]  # fmt: skip
        for name, body, units, says in cases:
            c.mesh_units.value = units
            upload(c.add_mesh, name, body)
            assert says in message.content, (name, message.content)
            assert h.session.scene is before, name
            assert list(store.iterdir()) == [], name
        assert not (tmp_path.parent / "evil.laz").exists()
        # a scan in millimetres read as metres: its points 6 m apart
        c.mesh_units.value = "m"
        upload(c.add_mesh, "site_mm.laz", _laz_wall_mm())
        assert "millimetres read as metres" in message.content and "units" in message.content
        assert h.session.scene is before and list(store.iterdir()) == []
        # past the cap by the size the browser says: dropped before any of it is sent
        states = h.server.gui._current_file_upload_states
        tid = _transfer_start(h, c.add_mesh, "site_4GB.laz", 4 * 2**30)
        assert tid not in states  # viser keeps none of the parts that follow
        wait_until(lambda: "site_4GB.laz" in message.content, what="the refusal said")
        assert f"of at most {cap:,} bytes" in message.content and "not read" in message.content
        ok = _transfer_start(h, c.add_mesh, "small.laz", cap)  # at the cap: taken
        assert ok in states
        states.pop(ok)
        assert h.session.scene is before and list(store.iterdir()) == []
        assert sorted(tmp.rglob("*")) == []
    finally:
        h.stop()


def _laz_wall_mm() -> bytes:
    """:func:`_laz_wall`'s wall with its coordinates in millimetres."""
    u, v = np.meshgrid(np.arange(160) * 6.0, np.arange(100) * 6.0)
    p = np.column_stack([u.ravel() - 400.0, np.full(u.size, 1000.0), v.ravel() + 2000.0])
    header = laspy.LasHeader(point_format=0, version="1.4")
    header.scales = np.array([0.1] * 3)
    header.offsets = np.floor(p.min(axis=0))
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    buf = io.BytesIO()
    las.write(buf, do_compress=True, laz_backend=laspy.LazBackend.Lazrs)
    return buf.getvalue()
