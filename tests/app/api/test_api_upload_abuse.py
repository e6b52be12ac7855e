"""Robot uploads over REST refused whole, on a real uvicorn server (127.0.0.1, a free
port): a robot sent inline (``POST /plan``'s ``robot``: the URDF's text and its meshes as
base64) with a name that leaves its folder, a mesh it does not send, names that clash, a
body that is not JSON, a declared 2 GB body over a short one, a chunked body that never
ends; each a clear 4xx naming what, and nothing left in the robot cache (``FF3D_CACHE``)
or the temporary folder afterwards. The server's process and its workers run with
their own cache and temporary folders, so that what the test counts is theirs alone."""

from __future__ import annotations

import base64
import os
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.api.body_limit import DRAIN_FACTOR, DRAIN_IDLE_S
from app.bench.rest import api_server
from app.service.settings import ApiSettings

PKG = Path(__file__).resolve().parents[2] / "data" / "robots" / "kr6r700sixx_support"
SCENE = "kuka_kr6r700sixx_wall"
LIMIT = ApiSettings().max_body_bytes
URDF = (PKG / "urdf" / "kr6r700sixx.urdf").read_text()
MESHES = {
    f"meshes/{p.name}": base64.b64encode(p.read_bytes()).decode()
    for p in sorted((PKG / "meshes").glob("*.stl"))
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path, Path]]:
    """The API with its own robot cache and temporary folder: (its URL, the cache, the
    temporary folder), both empty before any upload."""
    root = tmp_path_factory.mktemp("upload-abuse")
    cache, tmp = root / "cache", root / "tmp"
    tmp.mkdir()
    saved = {k: os.environ.get(k) for k in ("FF3D_CACHE", "TMPDIR")}
    saved_tempdir = tempfile.tempdir
    os.environ.update(FF3D_CACHE=str(cache), TMPDIR=str(tmp))  # the workers inherit them
    tempfile.tempdir = str(tmp)  # this process (the server's) read TMPDIR already
    try:
        with api_server(workers=1) as url:
            yield url, cache / "robots", tmp
    finally:
        tempfile.tempdir = saved_tempdir
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _files(folder: Path) -> set[str]:
    return (
        {p.relative_to(folder).as_posix() for p in folder.rglob("*")} if folder.exists() else set()
    )


def _plan(http: httpx.Client, robot: dict[str, Any]) -> httpx.Response:
    return http.post("/plan", json={"scene": SCENE, "robot": robot, "summary_only": True})


#: name: (the robot section, the loc, a piece of the message)
BAD_ROBOTS: dict[str, tuple[dict[str, Any], list[Any], str]] = {
    "a mesh named ../../x": (
        {"urdf_text": URDF, "urdf_path": "urdf/r.urdf", "meshes": {**MESHES, "../../x.stl": "eA=="}},
        ["body", "robot", "urdf_text"], "file '../../x.stl': a relative name inside the robot",
    ),
    "an absolute mesh name": (
        {"urdf_text": URDF, "urdf_path": "urdf/r.urdf", "meshes": {**MESHES, "/etc/x.stl": "eA=="}},
        ["body", "robot", "urdf_text"], "a relative name inside the robot",
    ),
    "the URDF outside its folder": (
        {"urdf_text": URDF, "urdf_path": "../r.urdf", "meshes": MESHES},
        ["body", "robot", "urdf_text"], "file '../r.urdf': a relative name inside the robot",
    ),
    "a mesh it does not send": (
        {"urdf_text": URDF, "urdf_path": "urdf/r.urdf",
         "meshes": {k: v for k, v in MESHES.items() if "link_3" not in k}},
        ["body", "robot", "urdf_text"], "no meshes/link_3.stl in the robot's files/urdf, the robot's files",
    ),
    "names that clash": (
        {"urdf_text": URDF, "urdf_path": "urdf/r.urdf",
         "meshes": {**MESHES, "meshes/link_1.stl/x": "eA=="}},
        ["body", "robot", "urdf_text"], "its name clashes with another's",
    ),
    "a truncated mesh's base64": (
        {"urdf_text": URDF, "urdf_path": "urdf/r.urdf",
         "meshes": {**MESHES, "meshes/link_1.stl": MESHES["meshes/link_1.stl"][:-3]}},
        ["body", "robot", "meshes", "meshes/link_1.stl"], "not valid base64",
    ),
    "a URDF cut short": (
        {"urdf_text": URDF[: len(URDF) // 2], "urdf_path": "urdf/r.urdf", "meshes": MESHES},
        ["body", "robot", "urdf_text"], "not valid XML",
    ),
}  # fmt: skip


@pytest.mark.slow
def test_a_bad_inline_robot_is_a_422_and_leaves_nothing(server: tuple[str, Path, Path]) -> None:
    url, cache, tmp = server
    cached, temporary = _files(cache), _files(tmp)
    with httpx.Client(base_url=url, timeout=120) as http:
        for name, (robot, loc, msg) in BAD_ROBOTS.items():
            r = _plan(http, robot)
            assert r.status_code == 422, (name, r.text[:300])
            (d,) = r.json()["detail"]
            assert d["loc"] == loc and msg in d["msg"], (name, d)
            assert str(cache) not in d["msg"] and str(tmp) not in d["msg"], d  # no server path
        r = http.post("/plan", content=(PKG / "meshes" / "link_1.stl").read_bytes(),
                      headers={"content-type": "application/zip"})  # fmt: skip
        assert r.status_code == 422 and "send the body as JSON" in r.json()["detail"][0]["msg"]
    assert _files(cache) == cached and _files(tmp) == temporary


def _connect(url: str) -> socket.socket:
    host, port = url.removeprefix("http://").split(":")
    return socket.create_connection((host, int(port)), timeout=60)


def _status(reply: bytes) -> int:
    return int(reply.split(b" ", 2)[1])


@pytest.mark.slow
def test_a_declared_2_gb_body_is_refused_at_once(server: tuple[str, Path, Path]) -> None:
    """``Content-Length: 2 GB`` and 100 bytes, then the client waits: the 413 comes after
    the drain's pause (it came never: the server waited for the 2 GB)."""
    url, cache, tmp = server
    cached, temporary = _files(cache), _files(tmp)
    with _connect(url) as s:
        s.sendall(
            b"POST /plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Content-Length: 2147483648\r\n\r\n" + b'{"scene": {"robot": {"meshes": "' + b"x" * 60
        )
        t = time.monotonic()
        reply = s.recv(65536)
        waited = time.monotonic() - t
        while chunk := s.recv(65536):  # the body may come in a packet of its own
            reply += chunk
    assert _status(reply) == 413 and b"2147483648 bytes" in reply and b"connection: close" in reply
    assert waited < 10 * DRAIN_IDLE_S + 5  # a guard against the hang, not a speed check
    assert _files(cache) == cached and _files(tmp) == temporary


@pytest.mark.slow
def test_an_endless_chunked_body_is_read_no_further_than_the_drain(
    server: tuple[str, Path, Path],
) -> None:
    """A chunked body that would go on to 2 GB: the server reads at most DRAIN_FACTOR
    times the limit (and what the sockets' buffers hold), answers 413 and closes."""
    url, cache, tmp = server
    cached, temporary = _files(cache), _files(tmp)
    chunk, sent, reply = b"x" * 2**20, 0, b""
    with _connect(url) as s:
        s.sendall(
            b"POST /plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b"Transfer-Encoding: chunked\r\n\r\n"
        )
        try:
            while sent < 2**31:
                s.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
                sent += len(chunk)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server closed the connection: it reads no more
        try:
            reply = s.recv(65536)
        except ConnectionResetError:
            reply = b""
    assert sent <= (DRAIN_FACTOR + 1) * LIMIT + 32 * 2**20, f"{sent / 2**20:.0f} MiB were taken"
    assert not reply or (_status(reply) == 413 and b"body_too_large" in reply), reply[:200]
    assert _files(cache) == cached and _files(tmp) == temporary
