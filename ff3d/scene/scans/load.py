"""A scan file read into a cloud ready for planning: chunk by chunk scaled, cropped and
voxel-thinned (float32 per chunk, numpy throughout, no loop over points), checked (empty,
non-finite, absurdly scaled), its spacing and noise estimated, and a report of it all.

The cloud's frame is the file's, scaled to metres (``scale``); the crop box is in that frame
too, so that the loaded cloud does not depend on where the scene places it (its pose).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ff3d.errors import CloudError, CloudScaleError, CloudTooLarge
from ff3d.geometry.cloud import cloud_margin
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.scans.chunk import Chunk
from ff3d.scene.scans.registry import format_name, reader_for

#: A cloud wider than this (m) is refused: a robot's site is not kilometres wide, and a
#: scan in millimetres read as metres is a thousand times too wide.
MAX_EXTENT_M = 2000.0
#: A cloud narrower than this (m) is refused (metres read with a millimetre scale).
MIN_EXTENT_M = 0.02
#: Points this far apart (median, m) are no scan of a surface (millimetres read as metres).
MAX_SPACING_M = 0.25
#: Voxel indices are packed 21 bits per axis: a cloud at most this many voxels across.
_VOXEL_SPAN = 1 << 20
#: Points used for the spacing and noise estimates (a random, seeded sample).
SPACING_SAMPLE = 20_000
SPACING_NEIGHBOURS = 12
NOISE_SAMPLE = 4_000
NOISE_NEIGHBOURS = 16
#: Voxel sums kept before they are merged (bounds the memory of a huge scan).
_MERGE_EVERY = 8_000_000


@dataclass(frozen=True, kw_only=True)
class CloudReport:
    """What loading a scan did, for the user (SI units; the box in the cloud's frame).

    Attributes:
        file, format: the file and its format.
        points_read: points in the file.
        points_cropped: points inside the crop box (all without one).
        points_kept: points after voxel thinning (the cloud as used).
        bbox_min, bbox_max: the kept points' box, m.
        voxel_m: the voxel size (None: no thinning).
        spacing_estimate_m: the kept points' spacing, ``sqrt`` of the surface's area per
            point (:func:`estimate_spacing`).
        noise_estimate_m: the median RMS distance of the points from their neighbours'
            plane (sensor noise, plus curvature where the surface bends).
        spacing_m, noise_m: the values the margin is made of (the scene's, else the
            estimates).
        margin_m: the margin (:func:`ff3d.geometry.cloud.cloud_margin`).
        load_s: seconds to read, thin and estimate.
    """

    file: str
    format: str
    points_read: int
    points_cropped: int
    points_kept: int
    bbox_min: tuple[float, float, float]
    bbox_max: tuple[float, float, float]
    voxel_m: float | None
    spacing_estimate_m: float
    noise_estimate_m: float
    spacing_m: float
    noise_m: float
    margin_m: float
    load_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        """One line for a log or a status bar."""
        return (
            f"{self.file}: {self.points_read} points read, {self.points_cropped} in the crop, "
            f"{self.points_kept} kept; spacing {self.spacing_m * 1e3:.1f} mm, noise "
            f"{self.noise_m * 1e3:.1f} mm, margin {self.margin_m * 1e3:.1f} mm ({self.load_s:.2f} s)"
        )


@dataclass(frozen=True, eq=False)
class LoadedCloud:
    """A cloud as used: ``points`` (n, 3) float64 m in the cloud's frame, ``rgb`` (n, 3)
    uint8 or None, and its :class:`CloudReport`."""

    points: FloatArray
    rgb: NDArray[np.uint8] | None
    report: CloudReport


class _Thinner:
    """Points accumulated chunk by chunk: kept as float32 offsets from ``origin``, or summed
    per voxel (``voxel`` m) into centroids."""

    def __init__(self, voxel: float | None):
        self.voxel = voxel
        self.origin: FloatArray | None = None
        self.parts: list[tuple[NDArray[np.float32], NDArray[np.uint8] | None]] = []
        self.keys: list[NDArray[np.int64]] = []
        self.sums: list[FloatArray] = []  # (k, 3 + 3 colour + 1 count)
        self.pending = 0
        self.colour = True

    def add(self, xyz: FloatArray, rel: NDArray[np.float32], rgb: NDArray[np.uint8] | None) -> None:
        """Points ``xyz`` (m, float64), the same as float32 offsets ``rel``, and colours."""
        self.colour = self.colour and rgb is not None
        if self.voxel is None:
            self.parts.append((rel, rgb))
            return
        assert self.origin is not None
        # the voxels of the whole frame (multiples of voxel_m), whatever the chunks are
        q = (np.floor(xyz / self.voxel) - np.floor(self.origin / self.voxel)).astype(np.int64)
        if len(q) and (q.min() <= -_VOXEL_SPAN or q.max() >= _VOXEL_SPAN):
            raise CloudError(
                f"the cloud spans more than {_VOXEL_SPAN} voxels of {self.voxel} m along an "
                "axis: crop it, or thin it with a larger voxel_m"
            )
        q += _VOXEL_SPAN
        key = (q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2]
        values = np.empty((len(rel), 7))
        values[:, :3] = rel
        values[:, 3:6] = rgb if rgb is not None else 0.0
        values[:, 6] = 1.0
        self._push(key, values)

    def _push(self, key: NDArray[np.int64], values: FloatArray) -> None:
        uniq, inv = np.unique(key, return_inverse=True)
        sums = np.stack([np.bincount(inv, weights=values[:, c], minlength=len(uniq))
                         for c in range(values.shape[1])], axis=1)  # fmt: skip
        self.keys.append(uniq)
        self.sums.append(sums)
        self.pending += len(uniq)
        if self.pending > _MERGE_EVERY and len(self.keys) > 1:
            self._merge()

    def _merge(self) -> None:
        key, values = np.concatenate(self.keys), np.concatenate(self.sums)
        self.keys, self.sums, self.pending = [], [], 0
        self._push(key, values)

    def result(self) -> tuple[FloatArray, NDArray[np.uint8] | None]:
        """The kept points (float64, offsets from the origin) and colours."""
        if self.voxel is None:
            if not self.parts:
                return np.zeros((0, 3)), None
            pts = np.concatenate([p for p, _ in self.parts]).astype(np.float64)
            rgb = np.concatenate([c for _, c in self.parts]) if self.colour else None  # type: ignore[misc]
            return pts, rgb
        if not self.keys:
            return np.zeros((0, 3)), None
        if len(self.keys) > 1:
            self._merge()
        s = self.sums[0]
        count = s[:, 6:7]
        rgb = np.clip(np.rint(s[:, 3:6] / count), 0, 255).astype(np.uint8) if self.colour else None
        return s[:, :3] / count, rgb


def _check_finite(xyz: NDArray[np.floating], read_before: int, name: str) -> None:
    bad = ~np.isfinite(xyz).all(axis=1)
    if bad.any():
        first = read_before + int(np.argmax(bad))
        raise CloudError(
            f"{name}: {int(bad.sum())} points of a chunk have NaN or infinite coordinates "
            f"(the first is point {first}): remove them from the scan"
        )


def read_cloud(
    path: Path,
    *,
    scale: float = 1.0,
    crop: tuple[FloatArray, FloatArray] | None = None,
    voxel_m: float | None = None,
    max_points: int | None = None,
) -> tuple[FloatArray, NDArray[np.uint8] | None, int, int]:
    """A scan file's points scaled to metres, cropped to ``crop`` (``(min, max)`` in that
    frame) and voxel-thinned (one point, the centroid, per cube of ``voxel_m``), chunk by
    chunk. Returns ``(points (n, 3) float64, rgb (n, 3) uint8 or None, points read,
    points inside the crop)``.

    Raises:
        CloudError: an unreadable file, NaN or infinite coordinates.
        CloudTooLarge: more than ``max_points`` points in the file (found when the chunk
            that passes it is read: a server's cap on an uploaded scan).
    """
    reader = reader_for(path)
    thin = _Thinner(voxel_m)
    n_read = n_crop = 0
    chunk: Chunk
    for chunk in reader(path):
        xyz = np.asarray(chunk.xyz)
        _check_finite(xyz, n_read, path.name)
        n_read += len(xyz)
        if max_points is not None and n_read > max_points:
            raise CloudTooLarge(
                f"{path.name}: holds more than {max_points} points, more than are taken here: "
                "thin it (voxels) or crop it first"
            )
        if not len(xyz):
            continue
        if thin.origin is None:  # float32 offsets from the first chunk's corner
            thin.origin = np.floor(xyz.min(axis=0).astype(np.float64) * scale)
        scaled = xyz * scale if scale != 1.0 else np.asarray(xyz, dtype=np.float64)
        rgb = chunk.rgb
        if crop is not None:
            inside = np.all((scaled >= crop[0]) & (scaled <= crop[1]), axis=1)
            scaled = scaled[inside]
            rgb = None if rgb is None else rgb[inside]
        n_crop += len(scaled)
        thin.add(scaled, (scaled - thin.origin).astype(np.float32), rgb)
    pts, rgb = thin.result()
    if thin.origin is not None:
        pts += thin.origin
    return pts, rgb, n_read, n_crop


def estimate_spacing(points: FloatArray, tree: cKDTree | None = None) -> float:
    """The sample spacing of a scanned surface, m: ``sqrt(area per point)``, the area per
    point measured by the disc that holds a point's :data:`SPACING_NEIGHBOURS` nearest
    neighbours (``r_k sqrt(pi / k)``; exactly ``s`` on a square grid of spacing ``s``, and,
    unlike the nearest neighbour's distance, not shortened by noise), the median over a
    seeded sample of :data:`SPACING_SAMPLE` points."""
    k = min(SPACING_NEIGHBOURS, len(points) - 1)
    if k < 1:
        return 0.0
    tree = cKDTree(points) if tree is None else tree
    sample = _sample(len(points), SPACING_SAMPLE)
    d, _ = tree.query(points[sample], k=k + 1)
    return float(np.median(d[:, k]) * math.sqrt(math.pi / k))


def estimate_noise(points: FloatArray, tree: cKDTree | None = None) -> float:
    """The median over a seeded sample of points of the RMS distance of their
    :data:`NOISE_NEIGHBOURS` nearest neighbours from those neighbours' least-squares plane
    (the smallest eigenvalue of their covariance), m: the noise, plus curvature."""
    k = min(NOISE_NEIGHBOURS, len(points))
    if k < 4:
        return 0.0
    tree = cKDTree(points) if tree is None else tree
    sample = _sample(len(points), NOISE_SAMPLE)
    _, idx = tree.query(points[sample], k=k)
    nb = points[idx]
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb) / k
    lam = np.linalg.eigvalsh(cov)[:, 0]
    return float(np.median(np.sqrt(np.clip(lam, 0.0, None))))


def _sample(n: int, m: int) -> NDArray[np.int64]:
    if n <= m:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, size=m, replace=False))


def check_scale(lo: FloatArray, hi: FloatArray, spacing: float, scale: float) -> None:
    """Refuse a cloud whose size or spacing says its unit is wrong (:class:`CloudScaleError`)."""
    extent = float(np.max(hi - lo))
    if extent > MAX_EXTENT_M:
        raise CloudScaleError(
            f"the cloud spans {extent:.0f} m (at scale {scale:g}): no robot site is that wide; "
            "a scan in millimetres read as metres? (set scale: 0.001) or crop it"
        )
    if extent < MIN_EXTENT_M:
        raise CloudScaleError(
            f"the cloud spans {extent * 1e3:.2f} mm (at scale {scale:g}): a scan in metres "
            "read as millimetres? (check scale)"
        )
    if spacing > MAX_SPACING_M:
        raise CloudScaleError(
            f"its points are {spacing:.2f} m apart (median, at scale {scale:g}): that is no "
            "scan of a surface; a scan in millimetres read as metres? (set scale: 0.001)"
        )


def load_cloud(
    path: Path,
    *,
    scale: float = 1.0,
    crop: tuple[FloatArray, FloatArray] | None = None,
    voxel_m: float | None = None,
    noise_m: float | None = None,
    spacing_m: float | None = None,
    max_points: int | None = None,
) -> LoadedCloud:
    """Read, thin and check a scan (:func:`read_cloud`), estimate its spacing and noise,
    and make the margin from them (or from ``noise_m``, ``spacing_m`` where given).

    Raises:
        CloudError: an unreadable, empty, non-finite or absurdly scaled cloud
            (:class:`~ff3d.errors.CloudScaleError` for the scale,
            :class:`~ff3d.errors.CloudTooLarge` past ``max_points``).
    """
    t0 = time.perf_counter()
    pts, rgb, n_read, n_crop = read_cloud(
        path, scale=scale, crop=crop, voxel_m=voxel_m, max_points=max_points
    )
    if n_read == 0:
        raise CloudError(f"{path.name}: holds no points")
    if len(pts) == 0:
        raise CloudError(f"{path.name}: none of its {n_read} points is inside the crop box")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
    spacing_est = estimate_spacing(pts, tree)
    check_scale(lo, hi, spacing_est, scale)
    noise_est = estimate_noise(pts, tree)
    spacing = spacing_est if spacing_m is None else spacing_m
    if voxel_m is not None and spacing_m is None:
        spacing = max(spacing, voxel_m)  # centroids of voxels are about a voxel apart
    noise = noise_est if noise_m is None else noise_m
    report = CloudReport(
        file=path.name,
        format=format_name(path),
        points_read=n_read,
        points_cropped=n_crop,
        points_kept=len(pts),
        bbox_min=tuple(float(x) for x in lo),  # type: ignore[arg-type]
        bbox_max=tuple(float(x) for x in hi),  # type: ignore[arg-type]
        voxel_m=voxel_m,
        spacing_estimate_m=spacing_est,
        noise_estimate_m=noise_est,
        spacing_m=float(spacing),
        noise_m=float(noise),
        margin_m=cloud_margin(spacing, noise),
        load_s=time.perf_counter() - t0,
    )
    if not math.isfinite(report.margin_m):
        raise CloudError(
            f"{path.name}: no margin can be made of spacing {spacing} and noise {noise}"
        )
    return LoadedCloud(points=pts, rgb=rgb, report=report)


__all__ = [
    "MAX_EXTENT_M",
    "MAX_SPACING_M",
    "MIN_EXTENT_M",
    "CloudReport",
    "LoadedCloud",
    "check_scale",
    "estimate_noise",
    "estimate_spacing",
    "load_cloud",
    "read_cloud",
]
