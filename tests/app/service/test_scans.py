"""The scan store's refusals (what both faces' uploads go through: ``POST /scans`` and the
app's "Add mesh or scan"): a truncated file, NaN points, a scan in millimetres read as
metres, a file past the bytes cap (refused as it streams in, the rest never read), a
name that is a path. Each names the field to fix, and nothing of it stays on disk: not
in the store, not in the system's temporary folder."""

from __future__ import annotations

import io
import tempfile
from collections.abc import Iterator
from pathlib import Path

import laspy
import numpy as np
import pytest
import trimesh

from app.service.scans import ScanLimits, ScanStore, ScanTooLarge, ScanUploadError
from ff3d.data import SCAN_STORES_ENV

MAX_BYTES = 1_000_000


def wall(scale: float = 1.0) -> np.ndarray:
    """A scanned wall patch 0.6 m x 0.4 m on a 5 mm grid, 1.5 mm noise, in ``1/scale`` m."""
    u, v = np.meshgrid(np.arange(120) * 0.005, np.arange(80) * 0.005)
    p = np.column_stack([u.ravel(), np.full(u.size, 0.6), v.ravel() + 1.0])
    return (p + np.random.default_rng(3).normal(0, 0.0015, p.shape)) / scale


def laz(p: np.ndarray) -> bytes:
    header = laspy.LasHeader(point_format=0, version="1.4")
    header.scales = np.array([1e-4] * 3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    buf = io.BytesIO()
    las.write(buf, do_compress=True, laz_backend=laspy.LazBackend.Lazrs)
    return buf.getvalue()


@pytest.fixture
def tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The system's temporary folder for the test (every library's temporary files)."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.fixture
def store(tmp_path: Path, tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[ScanStore]:
    monkeypatch.delenv(SCAN_STORES_ENV, raising=False)
    s = ScanStore(tmp_path / "state" / "scans", ScanLimits(max_bytes=MAX_BYTES))
    yield s
    # nothing of any refused upload anywhere under the test's folders
    assert sorted(p.name for p in tmp.rglob("*")) == []


def everything(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def refused(store: ScanStore, name: str, data, scale: float = 1.0) -> ScanUploadError:
    with pytest.raises(ScanUploadError) as e:
        store.add(name, data, scale)
    assert list(store.folder.iterdir()) == [], f"{name}: left {list(store.folder.iterdir())}"
    assert ".upload-" not in e.value.message  # named as uploaded, not as kept
    return e.value


def test_truncated_files(store: ScanStore) -> None:
    ply = trimesh.PointCloud(wall()).export(file_type="ply")
    for name, data in (("cut.ply", ply[: len(ply) // 2]), ("cut.laz", laz(wall())[:3000])):
        e = refused(store, name, data)
        assert e.field == "file" and name in e.message, e.message
    e = refused(store, "header_only.ply", ply[: ply.index(b"end_header") + 11])
    assert e.field == "file" and "header_only.ply" in e.message


def test_nan_points(store: ScanStore) -> None:
    p = wall()
    p[17, 1] = np.nan
    for name, data in (
        ("nan.xyz", trimesh.PointCloud(p).export(file_type="xyz").encode()),
        ("nan.ply", trimesh.PointCloud(p).export(file_type="ply")),
    ):
        e = refused(store, name, data)
        assert e.field == "file" and "NaN or infinite coordinates (the first is point 17)" in (
            e.message
        ), e.message


@pytest.mark.slow
def test_millimetres_read_as_metres(store: ScanStore) -> None:
    mm = laz(wall(scale=0.001))  # the same wall, its coordinates in millimetres
    e = refused(store, "site_mm.laz", mm)  # read as metres: points 5 m apart
    assert e.field == "scale" and "millimetres read as metres" in e.message
    assert "set scale: 0.001" in e.message
    e = refused(store, "site_m.laz", laz(wall()), scale=0.001)  # metres read as mm
    assert e.field == "scale" and "metres read as millimetres" in e.message
    # with its unit said, the same bytes are kept
    kept = store.add("site_mm.laz", mm, 0.001)
    assert kept.report.points_kept == 120 * 80 and kept.path.parent == store.folder
    np.testing.assert_allclose(kept.report.bbox_min, wall().min(axis=0), atol=1e-3)


def test_a_file_past_the_cap_is_refused_as_it_streams(store: ScanStore) -> None:
    pulled = 0

    def endless() -> Iterator[bytes]:  # a client that would send forever
        nonlocal pulled
        while True:
            pulled += 1
            yield b"\0" * 65_536

    with pytest.raises(ScanTooLarge) as e:
        store.add("huge.laz", endless())
    assert e.value.field == "file" and f"more than {MAX_BYTES} bytes" in e.value.message
    # it stopped at the cap: one chunk past it was pulled, and none of that was kept
    assert pulled == MAX_BYTES // 65_536 + 1
    assert list(store.folder.iterdir()) == []
    # the cap's default, set by FF3D_API_MAX_SCAN_BYTES for the API and the app
    from app.service.settings import ApiSettings

    assert ApiSettings().scan_limits().max_bytes == ScanLimits().max_bytes == 256 * 2**20
    assert ApiSettings.from_env({"FF3D_API_MAX_SCAN_BYTES": "1000"}).max_scan_bytes == 1000


@pytest.mark.parametrize(
    "name",
    ["../../evil.laz", "../scans/x.laz", "/etc/cron.d/x.ply", "sub/dir.las", "..\\..\\evil.e57",
     "C:evil.xyz", "a\0b.ply", "line\nbreak.pcd"],
)  # fmt: skip
def test_a_name_that_is_a_path(store: ScanStore, tmp_path: Path, name: str) -> None:
    before = everything(tmp_path)
    e = refused(store, name, laz(wall()))
    assert e.field == "filename" and "is a path" in e.message and repr(name) in e.message
    assert everything(tmp_path) == before  # nothing written anywhere, in or out of the store


@pytest.mark.slow
def test_a_good_scan_is_kept_by_digest_only(store: ScanStore) -> None:
    data = laz(wall())
    kept = store.add("Site scan 3 (east).laz", data)
    assert [p.name for p in store.folder.iterdir()] == [kept.path.name]
    assert kept.path.name == kept.file.removeprefix("@scans/") and kept.path.read_bytes() == data
    assert kept.report.file == "Site scan 3 (east).laz"
