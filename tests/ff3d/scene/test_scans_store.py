"""Uploaded scans named by reference (``@scans/<sha256>.<suffix>``, resolved in the scan
stores), the typed refusals a server tells apart (a wrong scale, too many points), and
the view of one cloud without a whole scene geometry."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ff3d.data import SCAN_STORES_ENV, add_scan_store, resolve_scan_file, scan_ref, scan_stores
from ff3d.errors import CloudError, CloudScaleError, CloudTooLarge, Escapes, NotFound, SceneError
from ff3d.scene import SceneGeometry, scene_from_dict
from ff3d.scene.scans.load import load_cloud
from ff3d.scene.scans.view import cloud_view, view_of_cloud


@pytest.fixture
def wall() -> bytes:
    """A wall patch 0.6 m x 0.4 m on a 5 mm grid as a binary PLY."""
    u, v = np.meshgrid(np.arange(0, 0.6, 0.005), np.arange(0, 0.4, 0.005))
    p = np.column_stack([u.ravel(), np.full(u.size, 0.5), v.ravel() + 1.0])
    return trimesh.PointCloud(p).export(file_type="ply")


@pytest.fixture
def store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.delenv(SCAN_STORES_ENV, raising=False)
    return add_scan_store(tmp_path / "scans")


def test_a_reference_resolves_in_the_stores(tmp_path: Path, store: Path, wall: bytes) -> None:
    digest = hashlib.sha256(wall).hexdigest()
    (store / f"{digest}.ply").write_bytes(wall)
    ref = scan_ref(digest, ".PLY")
    assert ref == f"@scans/{digest}.ply"
    assert resolve_scan_file(tmp_path / "elsewhere", ref) == (store / f"{digest}.ply").resolve()
    # a second store is looked in first, the first still found
    other = add_scan_store(tmp_path / "other")
    assert scan_stores()[0] == other and store in scan_stores()
    assert resolve_scan_file(tmp_path, ref).parent == store.resolve()
    # plain names still resolve beside the scene, and may not leave it
    (tmp_path / "local.ply").write_bytes(wall)
    assert resolve_scan_file(tmp_path, "local.ply") == (tmp_path / "local.ply").resolve()
    with pytest.raises(Escapes, match="outside"):
        resolve_scan_file(tmp_path / "scans", "../local.ply")


@pytest.mark.parametrize(
    "ref", ["@scans/../../etc/passwd", "@scans/abc.ply", "@scans/" + "0" * 64, "@scans/" + "A" * 64 + ".ply",
            "@scans/" + "0" * 64 + "./x"],
)  # fmt: skip
def test_malformed_references_are_refused(tmp_path: Path, store: Path, ref: str) -> None:
    with pytest.raises(Escapes, match="not an uploaded scan's reference"):
        resolve_scan_file(tmp_path, ref)


def test_a_missing_upload_names_the_stores(tmp_path: Path, store: Path) -> None:
    with pytest.raises(NotFound, match=str(store)):
        resolve_scan_file(tmp_path, scan_ref("0" * 64, ".laz"))


@pytest.mark.slow
def test_a_scene_names_an_uploaded_scan(tmp_path: Path, store: Path, wall: bytes) -> None:
    digest = hashlib.sha256(wall).hexdigest()
    (store / f"{digest}.ply").write_bytes(wall)
    doc = {
        "name": "upload",
        "obstacles": [{"name": "wall", "cloud": {"file": scan_ref(digest, ".ply")}}],
    }
    scene = scene_from_dict(doc, base_dir=tmp_path)
    g = SceneGeometry(scene)
    assert g.clouds[0] is not None and g.clouds[0].cloud.report.points_kept == 120 * 80
    # gone from the store: the scene says where it looked, at the field
    doc["obstacles"][0]["cloud"]["file"] = scan_ref("1" * 64, ".ply")
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.cloud\.file.*no such uploaded scan"):
        scene_from_dict(doc, base_dir=tmp_path)


@pytest.mark.slow
def test_typed_refusals(tmp_path: Path, wall: bytes) -> None:
    f = tmp_path / "wall.ply"
    f.write_bytes(wall)
    with pytest.raises(CloudScaleError, match="millimetres read as metres"):
        load_cloud(f, scale=1000.0)
    with pytest.raises(CloudTooLarge, match="more than 5000 points"):
        load_cloud(f, max_points=5000)
    assert load_cloud(f, max_points=9600).report.points_read == 9600
    assert issubclass(CloudScaleError, CloudError) and issubclass(CloudTooLarge, CloudError)


@pytest.mark.slow
def test_the_view_of_one_cloud_is_the_scenes(tmp_path: Path, wall: bytes) -> None:
    (tmp_path / "wall.ply").write_bytes(wall)
    doc = {
        "name": "v",
        "obstacles": [{"name": "wall", "cloud": {"file": "wall.ply"},
                       "pose": {"xyz": [0.1, 0.2, 0.3], "rpy": [0.0, 0.0, 0.5]}}],
    }  # fmt: skip
    scene = scene_from_dict(doc, base_dir=tmp_path)
    g = SceneGeometry(scene)
    for by in ("height", "distance", "rgb"):
        a = cloud_view(g, "wall", colour_by=by, max_points=1000)
        b = view_of_cloud(g.clouds[0], scene.obstacles[0].T_world_obstacle,
                          scene.robot.T_world_base[:3, 3], colour_by=by, max_points=1000)  # fmt: skip
        assert (a.shown, a.total) == (b.shown, b.total) == (1000, 9600)
        assert np.array_equal(a.points, b.points) and np.array_equal(a.colors, b.colors)
