"""Robot zip uploads that the app refuses whole (the Robot folder's upload button, a real
ViserServer in process): a truncated archive, a corrupt member, a declared and a hidden
decompression bomb, names that leave the package (``../../x``, absolute), a symbolic
link, a file that is not a zip, a package whose URDF is no 6-axis arm. Each: the panel
says what (and which member), the scene stays, and nothing new is left in the robot
cache (``FF3D_CACHE``) or the temporary folder."""

from __future__ import annotations

import io
import os
import stat
import struct
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.viewer import AppHandle, start_app
from tests.app.conftest import FIRST_PLAN_S, upload

PKG = Path(__file__).resolve().parents[2] / "data" / "robots" / "kr6r700sixx_support"
URDF = (PKG / "urdf" / "kr6r700sixx.urdf").read_text()


def _zip(members: dict[str, bytes], link: str = "") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            info = zipfile.ZipInfo(name)
            info.compress_type = zipfile.ZIP_DEFLATED
            if name == link:
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            z.writestr(info, data)
    return buf.getvalue()


def _package(urdf: str = URDF) -> dict[str, bytes]:
    files = {f"pkg/meshes/{p.name}": p.read_bytes() for p in sorted((PKG / "meshes").glob("*.stl"))}
    return {"pkg/urdf/robot.urdf": urdf.encode(), **files}


def _lying(data: bytes, size: int) -> bytes:
    """Every member's uncompressed size rewritten to ``size`` (local and central headers)."""
    out = bytearray(data)
    for sig, offset in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        at = out.find(sig)
        while at != -1:
            out[at + offset : at + offset + 4] = struct.pack("<I", size)
            at = out.find(sig, at + 4)
    return bytes(out)


def _corrupt(data: bytes) -> bytes:
    """The first member's compressed bytes overwritten (headers intact)."""
    out = bytearray(data)
    start = 30 + struct.unpack("<H", out[26:28])[0] + struct.unpack("<H", out[28:30])[0]
    out[start + 10 : start + 60] = b"\xff" * 50
    return bytes(out)


GOOD = _zip(_package())
#: name: (the upload, what the panel says)
BAD_ZIPS: dict[str, tuple[bytes, str]] = {
    "truncated": (GOOD[: len(GOOD) // 2], "not a zip archive"),
    "cut before its last bytes": (GOOD[:-10], "not a zip archive"),
    "a corrupt member": (_corrupt(GOOD), "pkg/urdf/robot.urdf: cannot be decompressed"),
    "a declared bomb": (
        _zip({"pkg/meshes/bomb.stl": bytes(64 * 2**20)}),
        "pkg/meshes/bomb.stl: compressed ",  # about 1000 to 1, by the zlib at hand
    ),
    "a hidden bomb": (
        _lying(_zip({"pkg/meshes/small.stl": bytes(8 * 2**20)}), 1000),
        "pkg/meshes/small.stl: cannot be decompressed: Bad CRC-32",  # read to 1000 bytes
    ),
    "../../x": (
        _zip({**_package(), "../../x.stl": b"x"}),
        "../../x.stl: a name outside the upload's folder is refused",
    ),
    "an absolute name": (
        _zip({**_package(), "/tmp/x.stl": b"x"}),
        "/tmp/x.stl: a name outside the upload's folder is refused",
    ),
    "a symbolic link": (
        _zip({**_package(), "pkg/meshes/link.stl": b"/etc/passwd"}, link="pkg/meshes/link.stl"),
        "pkg/meshes/link.stl: a symbolic link is refused",
    ),
    "not a zip": ((PKG / "meshes" / "link_1.stl").read_bytes()[:4000], "not a zip archive"),
    "no arm": (
        _zip(_package(URDF.replace('type="revolute"', 'type="fixed"', 1))),
        "5 revolute joints",
    ),
}


@pytest.fixture(scope="module")
def viewer(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[AppHandle, Path, Path]]:
    """The app on the KUKA's wall, with its own robot cache and temporary folder."""
    root = tmp_path_factory.mktemp("robot-abuse")
    cache, tmp = root / "cache", root / "tmp"
    tmp.mkdir()
    saved, saved_tempdir = os.environ.get("FF3D_CACHE"), tempfile.tempdir
    os.environ["FF3D_CACHE"], tempfile.tempdir = str(cache), str(tmp)
    h = start_app("kuka_kr6r700sixx_wall", port=0)
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        yield h, cache / "robots", tmp
    finally:
        h.stop()
        tempfile.tempdir = saved_tempdir
        if saved is None:
            os.environ.pop("FF3D_CACHE", None)
        else:
            os.environ["FF3D_CACHE"] = saved


def _files(folder: Path) -> set[str]:
    return (
        {p.relative_to(folder).as_posix() for p in folder.rglob("*")} if folder.exists() else set()
    )


def test_the_bad_zips_are_what_they_say() -> None:
    with zipfile.ZipFile(io.BytesIO(BAD_ZIPS["a declared bomb"][0])) as z:
        (info,) = z.infolist()
        assert info.file_size == 64 * 2**20 and info.compress_size < 70_000
    with zipfile.ZipFile(io.BytesIO(BAD_ZIPS["a hidden bomb"][0])) as z:
        assert z.infolist()[0].file_size == 1000  # inflates to 8 MiB


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BAD_ZIPS))
def test_a_bad_robot_zip_is_refused_and_leaves_nothing(
    viewer: tuple[AppHandle, Path, Path], name: str
) -> None:
    h, cache, tmp = viewer
    data, says = BAD_ZIPS[name]
    scene, g = h.session.scene, h.session.generation
    cached, temporary = _files(cache), _files(tmp)
    upload(h.app.controls.robot.upload, "robot.zip", data)
    message = h.app.messages.markdown.content
    assert says in message and "internal error" not in message, (name, message[:300])
    if name == "a declared bomb":  # refused by its declared ratio, before any inflating
        assert "(a decompression bomb?); at most 200 to 1" in message
    assert h.session.scene is scene and h.session.generation == g
    assert h.app.controls.robot.uploaded == {}  # nothing kept for a next upload either
    assert _files(cache) == cached, f"left in the robot cache: {_files(cache) - cached}"
    assert _files(tmp) == temporary, f"left in the temporary folder: {_files(tmp) - temporary}"
