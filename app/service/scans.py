"""Scans users upload (PLY, PCD, LAS/LAZ, E57, XYZ, a scanned mesh's OBJ/STL/OFF) kept
where scenes can name them.

A :class:`ScanStore` is one folder, ``<state>/scans/`` (:func:`app.service.state.scans_folder`),
shared by the servers of a state folder. An upload (:meth:`ScanStore.begin`, or
:meth:`ScanStore.add` for bytes in hand) is written to a temporary file *in that folder*
as it arrives (counted against :attr:`ScanLimits.max_bytes` and hashed on the way), then
read whole by the engine's own loader (:func:`ff3d.scene.scans.load.load_cloud`: the
checks a scene's cloud gets, a cap of :attr:`ScanLimits.max_points` points) and kept under
the SHA-256 of its bytes, or removed: nothing of a refused upload stays on disk. A scene
names the kept file by its reference, ``@scans/<sha256>.<suffix>``
(:func:`ff3d.data.resolve_scan_file` finds it in the stores this process registered).

Refusals are :class:`ScanUploadError` whose ``field`` says what to fix: ``filename`` (a
suffix no reader takes, a path rather than a name), ``scale`` (not a positive number, or
a unit the cloud's size says is wrong), ``file`` (empty, truncated, unreadable, NaN
points, no points);
:class:`ScanTooLarge` past the bytes cap, :class:`ScanHasTooManyPoints` past the points cap.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import secrets
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from ff3d.data import add_scan_store, scan_ref
from ff3d.errors import CloudError, CloudScaleError, CloudTooLarge, InputError

if TYPE_CHECKING:
    from ff3d.scene.scans.load import CloudReport

#: What an upload that may be a mesh or a scan is taken as a scan by: these suffixes (a
#: PLY is a scan when it holds no faces: :func:`ply_is_cloud`; ``.txt`` is left to scene
#: files, too many text files are no scan).
SCAN_ONLY_SUFFIXES = (".las", ".laz", ".e57", ".pcd", ".xyz")


def ply_is_cloud(data: bytes) -> bool:
    """Whether a PLY file's header declares no faces (a point cloud, not a mesh)."""
    head = data[:4096].split(b"end_header", 1)[0].decode("ascii", errors="replace")
    for line in head.splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == "element" and words[1] == "face":
            return words[2] == "0"
    return True


def is_scan_upload(filename: str, data: bytes) -> bool:
    """Whether an upload of a mesh or a scan is a scan (:data:`SCAN_ONLY_SUFFIXES`, a PLY
    without faces)."""
    suffix = Path(filename).suffix.lower()
    return suffix in SCAN_ONLY_SUFFIXES or (suffix == ".ply" and ply_is_cloud(data))


class ScanUploadError(InputError):
    """An upload that is refused; ``field`` is ``filename``, ``scale`` or ``file``."""

    def __init__(self, field: str, message: str, source: str | None = None):
        super().__init__(message, field=field, source=source)


class ScanTooLarge(ScanUploadError):
    """More bytes than :attr:`ScanLimits.max_bytes`."""


class ScanHasTooManyPoints(ScanUploadError):
    """More points than :attr:`ScanLimits.max_points`."""


@dataclass(frozen=True, kw_only=True)
class ScanLimits:
    """Caps on one uploaded scan.

    Attributes:
        max_bytes: the file, bytes (a LAZ of 10^7 points is about 40 MB, a binary PLY 120 MB).
        max_points: points in it (the loader stops reading past them).
    """

    max_bytes: int = 256 * 2**20
    max_points: int = 10_000_000

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ScanLimits.{f.name} must be a positive integer, got {v!r}")


@dataclass(frozen=True)
class StoredScan:
    """A kept scan: ``file`` its reference for a scene's ``cloud.file``, ``path`` where
    it is, ``size`` its bytes, ``report`` what the loader read (named as uploaded)."""

    file: str
    path: Path
    size: int
    report: CloudReport

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "bytes": self.size, "report": self.report.to_dict()}


def scan_suffix(filename: str) -> str:
    """The suffix of an uploaded scan's name, lower case (``.laz``).

    Raises:
        ScanUploadError: at ``filename``, a suffix no scan reader takes (the message
            lists those there are), or a path (folders, a drive, control characters).
    """
    from ff3d.scene.scans.registry import suffixes

    if any(c in filename for c in "/\\:") or any(ord(c) < 32 for c in filename):
        raise ScanUploadError(
            "filename",
            f"{filename!r} is a path (or holds control characters): give the file's own "
            "name, such as site_scan.laz (it is kept under its digest, never under this name)",
        )
    suffix = Path(filename).suffix.lower()
    if not Path(filename).stem or suffix not in suffixes():
        raise ScanUploadError(
            "filename",
            f"{filename!r}: no scan reader for {suffix or 'a name without a suffix'}; "
            f"scans are {', '.join(suffixes())}",
        )
    return suffix


def _checked_scale(scale: float) -> float:
    try:
        s = float(scale)
    except (TypeError, ValueError):
        raise ScanUploadError("scale", f"must be a number, got {scale!r}") from None
    if not (math.isfinite(s) and 0.0 < s <= 1e3):
        raise ScanUploadError(
            "scale", f"must be > 0 (the file's unit in m) and at most 1000, got {s}"
        )
    return s


class Upload:
    """One scan being uploaded: :meth:`write` its bytes as they come, then :meth:`finish`
    (check and keep) or :meth:`discard`; as a context manager it is discarded unless
    finished."""

    def __init__(self, store: ScanStore, filename: str):
        self.store = store
        self.filename = filename
        self.suffix = scan_suffix(filename)
        self.size = 0
        self._hash = hashlib.sha256()
        self.tmp = store.folder / f".upload-{secrets.token_hex(8)}{self.suffix}"
        self._fh: BinaryIO | None = open(self.tmp, "xb")

    def __enter__(self) -> Upload:
        return self

    def __exit__(self, *exc: object) -> None:
        self.discard()

    def write(self, chunk: bytes) -> None:
        """Append bytes.

        Raises:
            ScanTooLarge: past :attr:`ScanLimits.max_bytes` (nothing more is written).
        """
        assert self._fh is not None, "the upload is finished"
        self.size += len(chunk)
        cap = self.store.limits.max_bytes
        if self.size > cap:
            raise ScanTooLarge(
                "file",
                f"{self.filename!r} is more than {cap} bytes; scans of at most {cap} are taken",
            )
        self._hash.update(chunk)
        self._fh.write(chunk)

    def finish(self, scale: float = 1.0) -> StoredScan:
        """Read the whole file with the engine's loader and keep it under its digest.

        Raises:
            ScanUploadError: see the module (the temporary file is removed).
        """
        assert self._fh is not None, "the upload is finished"
        self._fh.flush()
        os.fsync(self._fh.fileno())  # on disk whole before it is renamed into place
        self._fh.close()
        self._fh = None
        try:
            s = _checked_scale(scale)
            if self.size == 0:
                raise ScanUploadError("file", f"{self.filename!r} is empty")
            report = self._check(s)
            digest = self._hash.hexdigest()
            final = self.store.folder / f"{digest}{self.suffix}"
            os.replace(self.tmp, final)  # the same bytes under the same name: atomic
        finally:
            with contextlib.suppress(FileNotFoundError):
                self.tmp.unlink()
        return StoredScan(scan_ref(digest, self.suffix), final, self.size, report)

    def _check(self, scale: float) -> CloudReport:
        from ff3d.scene.scans.load import load_cloud

        try:
            cloud = load_cloud(self.tmp, scale=scale, max_points=self.store.limits.max_points)
        except CloudTooLarge as e:
            raise ScanHasTooManyPoints("file", self._named(e.message)) from None
        except CloudScaleError as e:
            raise ScanUploadError("scale", self._named(e.message)) from None
        except CloudError as e:
            raise ScanUploadError("file", self._named(e.message)) from None
        return dataclasses.replace(cloud.report, file=self.filename)

    def _named(self, message: str) -> str:
        """The loader's message with the temporary file's name replaced by the upload's."""
        return message.replace(self.tmp.name, self.filename)

    def discard(self) -> None:
        """Drop the upload (nothing of it stays on disk)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()


class ScanStore:
    """The folder uploaded scans are kept in, registered with the engine so that scenes
    of this process (and of the processes it starts later) can name them."""

    def __init__(self, folder: str | os.PathLike[str], limits: ScanLimits | None = None):
        self.folder = add_scan_store(folder)
        self.limits = limits or ScanLimits()

    def begin(self, filename: str) -> Upload:
        """A new upload of a file called ``filename`` (its suffix picks the reader).

        Raises:
            ScanUploadError: at ``filename``, a suffix no reader takes.
        """
        return Upload(self, filename)

    def add(self, filename: str, data: bytes | Iterable[bytes], scale: float = 1.0) -> StoredScan:
        """Check and keep a whole upload (bytes, or chunks of them).

        Raises:
            ScanUploadError: see the module.
        """
        with self.begin(filename) as up:
            for chunk in [data] if isinstance(data, bytes | bytearray) else data:
                up.write(bytes(chunk))
            return up.finish(scale)


__all__ = [
    "SCAN_ONLY_SUFFIXES",
    "ScanHasTooManyPoints",
    "ScanLimits",
    "ScanStore",
    "ScanTooLarge",
    "ScanUploadError",
    "StoredScan",
    "Upload",
    "is_scan_upload",
    "ply_is_cloud",
    "scan_suffix",
]
