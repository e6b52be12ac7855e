"""Scans over the REST API, on a real uvicorn server on 127.0.0.1: ``POST /scans`` takes a
file of each format (written by the format's own library), keeps it in the scan store
under the SHA-256 of its bytes and answers its reference and report; a scene document
names it and plans exactly as the scene with the file beside it; bad files (truncated,
NaN points, millimetres read as metres, too large, too many points, no reader, a name
that is a path) are 4xx naming the field, and leave nothing on disk; a body declared too
large is refused without being read (before any of it, for a client that waits for
``100 Continue``). ``POST /plan`` of ``scanned_soffit`` answers
the engine's summary, the exact check against the clouds included."""

from __future__ import annotations

import contextlib
import hashlib
import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import laspy
import numpy as np
import pytest
import trimesh

from app.api import ApiSettings
from app.api.body_limit import drain_limit
from app.bench.rest import api_server
from app.service.schemas import ScanResponse
from ff3d.data import scenes_dir

#: every test here is slow (the fast tier is `pytest -m "not slow"`)
pytestmark = pytest.mark.slow

MAX_BYTES = 4_000_000
MAX_POINTS = 200_000


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("state") / "scans"


@pytest.fixture(scope="module")
def base_url(store: Path) -> Iterator[str]:
    settings = ApiSettings(workers=1, max_scan_bytes=MAX_BYTES, max_scan_points=MAX_POINTS)
    with api_server(1, settings, scans_dir=store) as url:
        yield url


def wall(n_u: int = 120, n_v: int = 80, step: float = 0.005) -> np.ndarray:
    """A scanned wall patch in metres: a grid with 1.5 mm noise."""
    u, v = np.meshgrid(np.arange(n_u) * step, np.arange(n_v) * step)
    p = np.column_stack([u.ravel(), np.full(u.size, 0.6), v.ravel() + 1.0])
    return p + np.random.default_rng(3).normal(0, 0.0015, p.shape)


def _las(p: np.ndarray, laz: bool) -> bytes:
    header = laspy.LasHeader(point_format=0, version="1.4")
    header.scales = np.array([1e-4] * 3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = p[:, 0], p[:, 1], p[:, 2]
    import io

    buf = io.BytesIO()
    las.write(buf, do_compress=laz, laz_backend=laspy.LazBackend.Lazrs if laz else None)
    return buf.getvalue()


def _pcd(p: np.ndarray, tmp: Path) -> bytes:
    from pypcd4 import Encoding, PointCloud

    f = tmp / "w.pcd"
    PointCloud.from_xyz_points(p.astype(np.float32)).save(str(f), encoding=Encoding.BINARY)
    return f.read_bytes()


def _e57(p: np.ndarray, tmp: Path) -> bytes:
    import pye57

    f = tmp / "w.e57"
    e = pye57.E57(str(f), mode="w")
    e.write_scan_raw({"cartesianX": p[:, 0], "cartesianY": p[:, 1], "cartesianZ": p[:, 2]})
    e.close()
    return f.read_bytes()


def files(tmp: Path, p: np.ndarray) -> dict[str, bytes]:
    """The wall in every format, each written by its own library."""
    return {
        "wall.ply": trimesh.PointCloud(p).export(file_type="ply"),
        "wall.xyz": trimesh.PointCloud(p).export(file_type="xyz").encode(),
        "wall.las": _las(p, laz=False),
        "wall.laz": _las(p, laz=True),
        "wall.pcd": _pcd(p, tmp),
        "wall.e57": _e57(p, tmp),
    }


def upload(http: httpx.Client, name: str, data: Any, **params: Any) -> httpx.Response:
    return http.post(
        "/scans", params={"filename": name, **params}, content=data,
        headers={"Content-Type": "application/octet-stream"},
    )  # fmt: skip


def kept(store: Path) -> set[str]:
    """Every file in the store (temporary ones included)."""
    return {p.name for p in store.iterdir()} if store.exists() else set()


def test_every_format_is_kept_under_its_digest(base_url: str, store: Path, tmp_path: Path) -> None:
    p = wall()
    with httpx.Client(base_url=base_url, timeout=120) as http:
        for name, data in files(tmp_path, p).items():
            r = upload(http, name, data)
            assert r.status_code == 201, (name, r.text)
            got = ScanResponse.model_validate(r.json())
            digest = hashlib.sha256(data).hexdigest()
            suffix = Path(name).suffix
            assert got.file == f"@scans/{digest}{suffix}" and got.bytes == len(data)
            assert (store / f"{digest}{suffix}").read_bytes() == data
            rep = got.report
            assert rep.file == name and rep.points_read == rep.points_kept == len(p)
            np.testing.assert_allclose(rep.bbox_min, p.min(axis=0), atol=1e-4)
            np.testing.assert_allclose(rep.bbox_max, p.max(axis=0), atol=1e-4)
            assert rep.spacing_estimate_m == pytest.approx(0.005, rel=0.15)
            assert rep.margin_m == pytest.approx(rep.spacing_m + 3 * rep.noise_m)
        # the same bytes again: the same reference, one file
        again = upload(http, "again.ply", files(tmp_path, p)["wall.ply"])
        assert again.status_code == 201
        assert len([n for n in kept(store) if n.endswith(".ply")]) == 1
    assert not [n for n in kept(store) if n.startswith(".")]  # no temporary file left


def test_a_scene_plans_with_an_uploaded_scan(base_url: str) -> None:
    """scanned_soffit sent inline with its flank scan uploaded: the same plan."""
    flank = (scenes_dir() / "scans" / "flank.laz").read_bytes()
    with httpx.Client(base_url=base_url, timeout=600) as http:
        r = upload(http, "site_flank.laz", flank)
        assert r.status_code == 201, r.text
        ref = r.json()["file"]
        doc = http.get("/scenes/scanned_soffit").json()
        flank_doc = next(o for o in doc["obstacles"] if o["name"] == "flank")
        assert flank_doc["cloud"]["file"] == "scans/flank.laz"
        flank_doc["cloud"]["file"] = ref
        mine = http.post("/plan", json={"scene": doc, "summary_only": True})
        named = http.post("/plan", json={"scene": "scanned_soffit", "summary_only": True})
    assert mine.status_code == named.status_code == 200, mine.text
    a, b = mine.json()["summary"], named.json()["summary"]
    assert a["steps"] == b["steps"] and a["completed"] and a["collisions"] == []
    assert a["min_clearance_m"] == pytest.approx(b["min_clearance_m"], abs=1e-12)
    assert a["min_clearance_by_class_m"] == pytest.approx(b["min_clearance_by_class_m"], abs=1e-12)


def _detail(r: httpx.Response) -> tuple[list[Any], str, str]:
    d = r.json()["detail"][0]
    return d["loc"], d["msg"], d["type"]


def test_bad_scans_are_refused_naming_the_field(base_url: str, store: Path, tmp_path: Path) -> None:
    p = wall()
    ply = trimesh.PointCloud(p).export(file_type="ply")
    nan = p.copy()
    nan[17] = np.nan
    many = wall(500, 450)  # 225,000 points > MAX_POINTS, 2.7 MB < MAX_BYTES
    cases = [
        ("cut.ply", ply[: len(ply) // 2], {}, 422, ["body"], "cut.ply: cannot read it as PLY"),
        ("cut.laz", _las(p, True)[:5000], {}, 422, ["body"], "cut.laz"),
        ("cut.e57", _e57(p, tmp_path)[:20000], {}, 422, ["body"], "cut.e57"),
        ("nan.xyz", trimesh.PointCloud(nan).export(file_type="xyz").encode(), {}, 422, ["body"],
         "NaN or infinite coordinates (the first is point 17)"),
        ("mm.ply", ply, {"scale": 1000.0}, 422, ["query", "scale"], "set scale: 0.001"),
        ("tiny.ply", ply, {"scale": 0.001}, 422, ["query", "scale"], "metres read as millimetres"),
        ("nan_scale.ply", ply, {"scale": "nan"}, 422, ["query", "scale"], "must be > 0"),
        ("empty.ply", b"", {}, 422, ["body"], "is empty"),
        ("notes.docx", ply, {}, 422, ["query", "filename"], "no scan reader for .docx"),
        ("noext", ply, {}, 422, ["query", "filename"], "scans are .e57"),
        ("big.ply", b"\0" * (MAX_BYTES + 1), {}, 413, ["body"], "FF3D_API_MAX_SCAN_BYTES"),
        ("many.ply", trimesh.PointCloud(many).export(file_type="ply"), {}, 422, ["body"],
         f"more than {MAX_POINTS} points"),
        ("../../evil.ply", ply, {}, 422, ["query", "filename"], "'../../evil.ply' is a path"),
        ("..\\scans\\x.laz", _las(p, True), {}, 422, ["query", "filename"], "is a path"),
        ("/etc/cron.d/x.xyz", ply, {}, 422, ["query", "filename"], "is a path"),
    ]  # fmt: skip
    before = kept(store)
    with httpx.Client(base_url=base_url, timeout=120) as http:
        for name, data, params, status, loc, msg in cases:
            r = upload(http, name, data, **params)
            assert r.status_code == status, (name, r.text)
            got_loc, got_msg, _ = _detail(r)
            assert got_loc == loc and msg in got_msg, (name, got_loc, got_msg)
            assert ".upload-" not in got_msg  # named as uploaded, not as stored
            assert kept(store) == before, name  # nothing left on disk
        # a body streamed without a length is counted as it comes
        r = upload(http, "stream.ply", iter([b"\0" * 1_000_000] * 5))
        assert r.status_code == 413 and "FF3D_API_MAX_SCAN_BYTES" in _detail(r)[1]
        r = upload(http, "junk.ply", b"this is no scan")
        assert r.status_code == 422 and _detail(r)[0] == ["body"] and "junk.ply" in _detail(r)[1]
        r = http.post("/scans", content=ply)  # no filename
        assert r.status_code == 422 and _detail(r)[0] == ["query", "filename"]
    assert kept(store) == before
    assert not (store.parent.parent / "evil.ply").exists() and not list(store.parent.rglob("x.*"))


def _raw_post(base_url: str, headers: dict[str, str]) -> socket.socket:
    """A connection that has sent ``POST /scans`` with ``headers`` and no body yet."""
    host, port = base_url.removeprefix("http://").split(":")
    sock = socket.create_connection((host, int(port)), timeout=30)
    head = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
    sock.sendall(f"POST /scans?filename=huge.laz HTTP/1.1\r\nHost: x\r\n{head}\r\n".encode())
    return sock


def _response(sock: socket.socket) -> tuple[bytes, dict[str, Any]]:
    """The status line and JSON body of the answer on ``sock`` (read to its end)."""
    data = b""
    with contextlib.suppress(ConnectionResetError):
        while chunk := sock.recv(65536):
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return head.split(b"\r\n")[0], json.loads(body)


def test_a_huge_scan_is_refused_by_its_size_unread(base_url: str, store: Path) -> None:
    """A terabyte declared: a client that waits to be told (``Expect: 100-continue``, as
    curl does for large files) is refused before it sends a byte; one that sends at once
    is refused after at most the drain limit was read, and the connection closed."""
    before = kept(store)
    declared = 10**12
    sock = _raw_post(base_url, {"Content-Length": str(declared), "Expect": "100-continue"})
    with sock:
        status, body = _response(sock)  # no body sent at all
    assert status == b"HTTP/1.1 413 Request Entity Too Large", status
    d = body["detail"][0]
    assert d["loc"] == ["body"] and f"the request body is {declared} bytes" in d["msg"]
    assert f"at most {MAX_BYTES} (FF3D_API_MAX_SCAN_BYTES)" in d["msg"]
    # without the Expect header: sent until the server stops reading and closes
    sock = _raw_post(base_url, {"Content-Length": str(declared)})
    sent, block = 0, b"\0" * 65536
    with sock:
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            while sent < 200 * 2**20:  # a server that read it all would take all of this
                sock.sendall(block)
                sent += len(block)
    most = drain_limit(MAX_BYTES, ApiSettings().max_body_bytes)
    assert most <= sent < most + 16 * 2**20, sent  # the drain limit and the socket buffers
    assert kept(store) == before


def test_plan_scanned_soffit_by_name_is_the_engines(base_url: str) -> None:
    from ff3d.data import scene_file
    from ff3d.pipeline.plan import plan
    from ff3d.scene import load_scene

    with httpx.Client(base_url=base_url, timeout=600) as http:
        r = http.post("/plan", json={"scene": "scanned_soffit", "summary_only": True})
    assert r.status_code == 200, r.text
    s = r.json()["summary"]
    want = plan(load_scene(scene_file("scanned_soffit")), verify=True).summary()
    assert s["steps"] == want["steps"] == 1807 and s["completed"]
    assert s["collisions"] == [] and s["ik_failures"] == []
    assert s["min_clearance_m"] == pytest.approx(want["min_clearance_m"], abs=1e-12)
    for k, v in want["min_clearance_by_class_m"].items():
        assert s["min_clearance_by_class_m"][k] == pytest.approx(v, abs=1e-12), k
    assert s["min_clearance_m"] > 0.005  # clear of the clouds' margins
    assert s["coat"]["within_tolerance_frac"] == pytest.approx(
        want["coat"]["within_tolerance_frac"], abs=1e-12
    )
