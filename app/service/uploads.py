"""Zip archives from users (a robot package: its URDF and meshes), read within caps and
never outside their folder.

:func:`read_zip` returns the archive's files (relative names -> bytes) after checking,
before anything is decompressed, the archive's size, its number of files, each member's
name and declared size and compression ratio; then each member is decompressed with a
counter, so that a member lying about its size stops at its cap, not at the end of the
memory. :func:`extract_zip` writes them into a new folder, atomically (the folder is
complete or absent). Refused, each with an :class:`UploadError` naming the member:

- **zip-slip**: an absolute name, a drive letter, ``..``, a backslash, a NUL, a symbolic
  link: no member can land outside the upload's folder;
- **decompression bombs**: more than ``max_total_bytes`` in all or ``max_file_bytes``
  in one file once decompressed, or a ratio over ``max_ratio``, whether declared or
  found while decompressing;
- too many files, an archive over ``max_zip_bytes``, duplicate names, encrypted members,
  a file that is not a zip.
"""

from __future__ import annotations

import io
import os
import shutil
import stat
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ff3d.errors import InputError

_CHUNK = 1 << 16


class UploadError(InputError):
    """An upload that is refused; the message names the member and the cap."""

    def __init__(self, source: str, message: str, member: str = ""):
        super().__init__(message, field=member, source=source)


@dataclass(frozen=True, kw_only=True)
class UploadLimits:
    """Caps on one archive.

    Attributes:
        max_zip_bytes: the archive itself, bytes.
        max_files: files in it (folders do not count).
        max_file_bytes: one file, decompressed, bytes.
        max_total_bytes: every file, decompressed, bytes.
        max_ratio: decompressed over compressed size of one member.
    """

    max_zip_bytes: int = 64 * 2**20
    max_files: int = 1000
    max_file_bytes: int = 64 * 2**20
    max_total_bytes: int = 256 * 2**20
    max_ratio: int = 200


def member_name(name: str, source: str) -> str:
    """A member's name as a clean relative POSIX path.

    Raises:
        UploadError: absolute, a drive letter, ``..``, a backslash or a NUL in it.
    """
    bad = (
        not name
        or "\x00" in name
        or "\\" in name
        or name.startswith("/")
        or (len(name) > 1 and name[1] == ":")
    )
    parts = PurePosixPath(name).parts
    if bad or ".." in parts or not parts:
        raise UploadError(source, "a name outside the upload's folder is refused", name)
    return PurePosixPath(*parts).as_posix()


def _members(z: zipfile.ZipFile, source: str, limits: UploadLimits) -> list[zipfile.ZipInfo]:
    """The file members, every check that needs no decompression done."""
    files = [i for i in z.infolist() if not i.is_dir()]
    if len(files) > limits.max_files:
        raise UploadError(source, f"{len(files)} files; at most {limits.max_files} are taken")
    total, seen = 0, set()
    for info in files:
        name = member_name(info.filename, source)
        if stat.S_ISLNK(info.external_attr >> 16):
            raise UploadError(source, "a symbolic link is refused", info.filename)
        if info.flag_bits & 0x1:
            raise UploadError(source, "an encrypted member is refused", info.filename)
        if name in seen:
            raise UploadError(source, "the name appears twice", info.filename)
        seen.add(name)
        _check_size(info.file_size, info.compress_size, info.filename, source, limits)
        total += info.file_size
        if total > limits.max_total_bytes:
            raise UploadError(
                source, f"over {limits.max_total_bytes} bytes once decompressed", info.filename
            )
    return files


def _check_size(size: int, packed: int, member: str, source: str, limits: UploadLimits) -> None:
    if size > limits.max_file_bytes:
        raise UploadError(
            source, f"{size} bytes once decompressed; at most {limits.max_file_bytes}", member
        )
    if size > limits.max_ratio * max(packed, 1) and size > _CHUNK:
        raise UploadError(
            source,
            f"compressed {size / max(packed, 1):.0f} to 1 (a decompression bomb?); at most "
            f"{limits.max_ratio} to 1",
            member,
        )


def _read_member(
    z: zipfile.ZipFile, info: zipfile.ZipInfo, budget: int, source: str, limits: UploadLimits
) -> bytes:
    """One member decompressed with a counter: never more than its declared size, its
    caps or the archive's remaining ``budget``, whatever its header says."""
    cap = min(info.file_size, limits.max_file_bytes, budget)
    out = bytearray()
    with z.open(info) as fh:
        while chunk := fh.read(_CHUNK):
            out += chunk
            if len(out) > cap:
                raise UploadError(
                    source, "decompresses to more than its header says or its cap", info.filename
                )
            _check_size(len(out), info.compress_size, info.filename, source, limits)
    return bytes(out)


def read_zip(data: bytes, source: str, limits: UploadLimits | None = None) -> dict[str, bytes]:
    """The files of the zip archive ``data``: clean relative names -> bytes.

    Raises:
        UploadError: see the module (not a zip, too large, too many files, a name
            outside the folder, a bomb, an encrypted or duplicate member).
    """
    limits = limits or UploadLimits()
    if len(data) > limits.max_zip_bytes:
        raise UploadError(
            source, f"the archive is {len(data)} bytes; at most {limits.max_zip_bytes}"
        )
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise UploadError(source, f"not a zip archive: {e}") from None
    out: dict[str, bytes] = {}
    budget = limits.max_total_bytes
    with z:
        for info in _members(z, source, limits):
            try:
                body = _read_member(z, info, budget, source, limits)
            except (
                zipfile.BadZipFile,
                zlib.error,
                OSError,
                EOFError,
                ValueError,
                RuntimeError,
            ) as e:
                raise UploadError(source, f"cannot be decompressed: {e}", info.filename) from None
            budget -= len(body)
            out[member_name(info.filename, source)] = body
    return out


def extract_zip(
    data: bytes, dest: str | os.PathLike[str], source: str, limits: UploadLimits | None = None
) -> list[Path]:
    """Write the files of the archive into the new folder ``dest`` (complete or absent:
    written beside it, then renamed); the files written.

    Raises:
        UploadError: as :func:`read_zip`, or ``dest`` exists already.
    """
    files = read_zip(data, source, limits)
    target = Path(dest)
    if target.exists():
        raise UploadError(source, f"{target} exists already")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".upload-", dir=target.parent))
    try:
        for name, body in files.items():
            path = (tmp / name).resolve()
            if not path.is_relative_to(tmp.resolve()):  # member_name makes this impossible
                raise UploadError(source, "a name outside the upload's folder is refused", name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(body)
        os.rename(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [target / name for name in files]


__all__ = ["UploadError", "UploadLimits", "extract_zip", "member_name", "read_zip"]
