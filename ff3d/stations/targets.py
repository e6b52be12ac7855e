"""The target points of a reach study: the scene's coverage target (``path.coverage``:
a region, a face, faces, or every face facing one way, split into patches) sampled into
points with their outward normals, the stream directions to try at each (the planned
one along the normal, then cones of tilts within the angle tolerance) and the tool x
axis the raster wants there (across its passes); and the regions a set of them makes
(the targets nobody reaches, reported by region).

Each patch is sampled on a grid about ``stations.target_spacing_m`` apart fitted to its
region's box in the patch's own coordinates, its outermost rows and columns
:data:`EDGE_INSET_M` inside the box (where the raster's edge passes run): a target is a
grid node that lies in the region, and stands for the area about it (a node on the box's
edge for half a cell, on its corner for a quarter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.coverage.facing import (
    FacingParts,
    UnionPatch,
    front_tilted,
    leaned,
    part_layers,
    target_parts,
    unfold,
    union_layout,
)
from ff3d.coverage.rasters import CoverageLayout, Layer, _rotation
from ff3d.coverage.spray import auto_spacing
from ff3d.errors import PlanError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import Scene, SceneGeometry


@dataclass(frozen=True, eq=False)
class Targets:
    """N target points on the coverage target.

    Attributes:
        points: ``(N, 3)`` world, m. normals: ``(N, 3)`` outward, unit.
        across: ``(N, 3)`` the tool x axis the raster wants there (unit, in the surface).
        planned: ``(N, 3)`` the stream direction a station plans there: into the surface,
            turned towards the front by up to the angle tolerance
            (:func:`ff3d.coverage.facing.front_tilted`).
        part: ``(N,)`` the patch each is on (index into ``parts``). cell: ``(N, 2)`` its
            cell in that patch's grid. pq: ``(N, 2)`` its patch coordinates, m.
        area: ``(N,)`` the area each stands for, m².
        parts: the target's patches; layers: each patch's rasters; layout: the whole
            target's layout (its map is the union coat's); spacing_m, overspray_m: the
            raster's.
    """

    points: FloatArray
    normals: FloatArray
    across: FloatArray
    planned: FloatArray
    part: NDArray[np.int64]
    cell: NDArray[np.int64]
    pq: FloatArray
    area: FloatArray
    parts: FacingParts
    layers: tuple[tuple[Layer, ...], ...]
    layout: CoverageLayout
    spacing_m: float
    overspray_m: tuple[float, float]

    def __len__(self) -> int:
        return len(self.points)

    @property
    def union(self) -> UnionPatch:
        patch: UnionPatch = self.layout.patch
        return patch

    def directions(self, angle_tol: float, rings: int, ring_points: int) -> FloatArray:
        """``(N, D, 3)`` the stream directions tried at each target: the planned one
        (:attr:`planned`), then ``rings`` cones about the normal of ``ring_points``
        directions tilted by ``angle_tol · k / rings`` (k = 1 .. rings; each cone turned
        half a step from the one before)."""
        d0 = -self.normals
        u1 = self.across - np.einsum("ij,ij->i", self.across, d0)[:, None] * d0
        u1 /= np.linalg.norm(u1, axis=1, keepdims=True)
        u2 = np.cross(d0, u1)
        out = [self.planned]
        for k in range(1, rings + 1 if angle_tol > 0 else 1):
            a = angle_tol * k / rings
            for j in range(ring_points):
                phi = 2 * math.pi * (j + 0.5 * (k % 2 == 0)) / ring_points
                out.append(
                    math.cos(a) * d0 + math.sin(a) * (math.cos(phi) * u1 + math.sin(phi) * u2)
                )
        return np.ascontiguousarray(np.stack(out, axis=1))


#: The targets' outermost rows and columns run this far inside their patch's box (m):
#: the raster's lines along a closed edge run there too.
EDGE_INSET_M = 12e-3


def _nodes(region_polys: tuple[FloatArray, ...], spacing: float) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:  # fmt: skip
    """Nodes ``(n, 2)`` of a grid of about ``spacing`` over the polygons' box (inset by
    :data:`EDGE_INSET_M`), the area each stands for, and each node's ``(i, j)``."""
    pts = np.concatenate(region_polys)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = np.maximum(hi - lo, 1e-9)
    inset = np.minimum(EDGE_INSET_M, 0.25 * size)
    a, b = lo + inset, hi - inset
    n = np.maximum(1, np.round((b - a) / spacing)).astype(np.int64)
    axes, weights = [], []
    for d in range(2):
        x = np.linspace(a[d], b[d], n[d] + 1)
        w = np.full(n[d] + 1, size[d] / n[d])
        w[[0, -1]] *= 0.5
        axes.append(x)
        weights.append(w)
    i, j = np.meshgrid(np.arange(n[0] + 1), np.arange(n[1] + 1), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], axis=1)
    nodes = np.stack([axes[0][ij[:, 0]], axes[1][ij[:, 1]]], axis=1)
    return nodes, weights[0][ij[:, 0]] * weights[1][ij[:, 1]], ij


def _grid(region_polys: tuple[FloatArray, ...], spacing: float) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:  # fmt: skip
    """Cell centres ``(n, 2)`` of a grid of about ``spacing`` fitted to the polygons'
    box, each cell's area, and each cell's ``(i, j)``."""
    pts = np.concatenate(region_polys)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = np.maximum(hi - lo, 1e-9)
    n = np.maximum(1, np.round(size / spacing)).astype(np.int64)
    step = size / n
    i, j = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], axis=1)
    centres = lo + (ij + 0.5) * step
    return centres, np.full(len(centres), float(step[0] * step[1])), ij


def _edge_leaned(layers: tuple[Layer, ...] | list[Layer], pq: FloatArray, N: FloatArray, t1: FloatArray, t2: FloatArray) -> FloatArray:  # fmt: skip
    """``(n, 3)`` the stream into the surface at each target ``pq`` (n, 2) (outward
    normals ``N``, tangents ``t1``, ``t2``): square on, or leaning as the edge pass it
    lies on does (:data:`ff3d.coverage.facing.EDGE_LEAN_RAD`: the targets' outermost
    rows run where the edge passes do)."""
    lean = np.zeros(len(pq))
    v3 = np.zeros_like(N)
    for layer in layers:
        if layer.lean is None:
            continue
        uv = pq @ _rotation(layer.angle)
        along = -math.sin(layer.angle) * t1 + math.cos(layer.angle) * t2  # the layer's +v
        for v, iv, angle in zip(layer.lines, layer.intervals, layer.lean):
            on = (np.abs(uv[:, 1] - v) <= LINE_TOL_M) & (uv[:, 0] >= iv.min() - LINE_TOL_M) & (uv[:, 0] <= iv.max() + LINE_TOL_M)  # fmt: skip
            lean[on] = angle
            v3[on] = along[on]
    return np.asarray(-np.cos(lean)[:, None] * N + np.sin(lean)[:, None] * v3)


#: A target lies on an edge pass within this of its line (m).
LINE_TOL_M = 2e-3


def coverage_target(scene: Scene, geometry: SceneGeometry) -> Targets:
    """The target points of the scene's coverage path (docs/coverage.md).

    Raises:
        PlanError: the scene has no coverage path.
        SceneError: as the coverage path's own (a region off the surface...).
    """
    path, st = scene.path, scene.stations
    if path is None or path.coverage is None:
        raise PlanError(f"scene {scene.name!r} has no coverage path (path.coverage): nothing to reach")  # fmt: skip
    spec = path.coverage
    spacing = spec.spacing_m if spec.spacing_m is not None else auto_spacing(scene.spray)
    over = spec.overspray_m if spec.overspray_m is not None else (scene.spray.width_m / 2,) * 2
    parts = target_parts(spec, geometry, path.surface)
    fan = scene.spray.model == "elliptic_beta"
    layers = tuple(
        tuple(part_layers(spec, parts, k, spacing, over, fan=fan)) for k in range(len(parts))
    )
    union = unfold(parts)
    layout = union_layout(path.surface, parts, union, layers, spacing=spacing, overspray=over)
    ts = st.target_spacing_m if st is not None else 0.1
    tilt = st.angle_tol_rad if st is not None else 0.0
    rows: list[dict[str, Any]] = []
    for k, (patch, region) in enumerate(zip(parts.patches, parts.regions)):
        centres, area, ij = _nodes(region.polygons, ts)
        inside = region.contains(centres)
        if not inside.any():  # a face narrower than the grid: its middle
            inside[np.argmin(np.linalg.norm(centres - centres.mean(axis=0), axis=1))] = True
        pq = centres[inside]
        P, N, ok = patch.to3d(pq)
        t1, t2 = patch.tangents(pq)
        psi = layers[k][0].angle
        across = -math.sin(psi) * t1 + math.cos(psi) * t2
        D = _edge_leaned(layers[k], pq, N, t1, t2)
        rows.append({"P": P[ok], "N": N[ok], "X": across[ok], "pq": pq[ok], "D": D[ok],
                     "area": area[inside][ok], "ij": ij[inside][ok], "k": k})  # fmt: skip
    cat = lambda key: np.concatenate([r[key] for r in rows])  # noqa: E731
    return Targets(
        points=cat("P"), normals=cat("N"), across=cat("X"),
        planned=leaned(front_tilted(cat("N"), parts.facing, tilt), cat("N"), cat("D")),
        part=np.concatenate([np.full(len(r["P"]), r["k"], dtype=np.int64) for r in rows]),
        cell=cat("ij").astype(np.int64), pq=cat("pq"), area=cat("area"), parts=parts,
        layers=layers, layout=layout, spacing_m=spacing, overspray_m=over,
    )  # fmt: skip


def target_regions(targets: Targets, which: NDArray[np.bool_], reasons: list[str] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """The targets ``which`` (N,) marks as regions: on one patch, neighbouring grid
    cells joined; each ``{patch, targets, area_m2, centre, bounds: [min, max], reasons}``
    (world, m; ``reasons``: how many of its targets each reason in ``reasons`` (N,)
    holds), largest first."""
    idx = np.nonzero(which)[0]
    parent = {int(i): int(i) for i in idx}

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    at = {
        (int(targets.part[i]), int(targets.cell[i, 0]), int(targets.cell[i, 1])): int(i)
        for i in idx
    }
    for (k, i, j), t in at.items():
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            u = at.get((k, i + di, j + dj))
            if u is not None:
                parent[find(u)] = find(t)
    groups: dict[int, list[int]] = {}
    for t in idx:
        groups.setdefault(find(int(t)), []).append(int(t))
    out = []
    for members in groups.values():
        m = np.array(members)
        P = targets.points[m]
        why: dict[str, int] = {}
        for t in m if reasons is not None else ():
            why[reasons[int(t)]] = why.get(reasons[int(t)], 0) + 1  # type: ignore[index]
        out.append({
            "patch": targets.parts.names[int(targets.part[m[0]])],
            "targets": len(m),
            "area_m2": float(targets.area[m].sum()),
            "centre": P.mean(axis=0).tolist(),
            "bounds": [P.min(axis=0).tolist(), P.max(axis=0).tolist()],
            "reasons": why,
        })  # fmt: skip
    out.sort(key=lambda r: -r["area_m2"])
    return out


__all__ = ["EDGE_INSET_M", "Targets", "coverage_target", "target_regions"]
