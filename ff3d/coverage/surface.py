"""The refined work surface the coat is laid on: a copy of the work surface around the path
with vertices no farther apart than a tenth of the spray width, each with its area, its
normal and its place in the region (a few maps kept, keyed on what made them).
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d.coverage.patches import MeshPatch, Region
from ff3d.coverage.rasters import CoverageLayout
from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.model import SprayConfig

#: The refined surface's vertices are at most this fraction of the spray width apart.
REFINE = 0.1

#: A refined surface of more vertices than this is refused.
MAX_VERTICES = 3_000_000


@dataclass(frozen=True, eq=False)
class RefinedSurface:
    """A triangulated copy of the work surface around the path (V vertices, F faces).

    Attributes:
        vertices: ``(V, 3)`` world, m. faces: ``(F, 3)``. normals: ``(V, 3)`` outward.
        uv: ``(V, 2)`` the patch's base coordinates (the drawing).
        area: ``(V,)`` a third of the area of every triangle at the vertex (m²).
        weight: ``(V,)`` the same over the region's triangles only (m²).
        in_region: ``(V,)`` the vertex belongs to a triangle of the region.
        edge_m: the longest edge, m.
        cell, origin, dims, start, items: a uniform grid of the vertices (cell size,
            lowest corner, cells per axis, CSR offsets per cell, vertex indices).
    """

    vertices: FloatArray
    faces: NDArray[np.int64]
    normals: FloatArray
    uv: FloatArray
    area: FloatArray
    weight: FloatArray
    in_region: NDArray[np.bool_]
    edge_m: float
    cell: float
    origin: FloatArray
    dims: NDArray[np.int64]
    start: NDArray[np.int64]
    items: NDArray[np.int64]


def _vertex_areas(V: FloatArray, F: NDArray[np.int64], share: FloatArray) -> FloatArray:
    """A third of ``share`` of each triangle's area at each of its vertices, summed."""
    a = V[F[:, 1]] - V[F[:, 0]]
    b = V[F[:, 2]] - V[F[:, 0]]
    third = share * 0.5 * np.linalg.norm(np.cross(a, b), axis=1) / 3
    out = np.zeros(len(V))
    for c in range(3):
        np.add.at(out, F[:, c], third)
    return out


def _onto_polygon(P: FloatArray, pts: FloatArray) -> FloatArray:
    """The points ``(n, 2)`` moved onto the nearest point of the polygon ``(m, 2)``'s boundary."""
    a, b = P, np.roll(P, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nmj,mj->nm", pts[:, None] - a[None], ab) / np.einsum("mj,mj->m", ab, ab), 0.0, 1.0)  # fmt: skip
    near = a[None] + t[..., None] * ab[None]
    k = np.argmin(np.linalg.norm(near - pts[:, None], axis=-1), axis=1)
    return np.asarray(near[np.arange(len(pts)), k])


def _grid_mesh(
    layout: CoverageLayout, lo: FloatArray, hi: FloatArray, h: float, to_the_edge: bool = False
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A grid of equilateral triangles with sides ``h`` over ``[lo, hi]`` (base
    coordinates; every other row shifted by half a side), cut to the patch's face:
    ``(uv (V, 2), faces (F, 3))``, counter-clockwise. ``to_the_edge``: the triangles the
    face's (convex) outline cuts are kept, their corners outside moved onto it, so that
    the map covers the whole face (a face that is a target to its edges)."""
    dy = h * math.sqrt(3) / 2
    nx = max(1, math.ceil((hi[0] - lo[0]) / h)) + 1
    ny = max(1, math.ceil((hi[1] - lo[1]) / dy))
    if (nx + 1) * (ny + 1) > MAX_VERTICES:
        raise SceneError(
            "spray.width_m",
            f"the coat's map of this region with vertices {h:.4f} m apart (a tenth of the "
            f"spray width) needs {(nx + 1) * (ny + 1)} vertices (at most {MAX_VERTICES})",
        )
    j, i = np.meshgrid(np.arange(ny + 1), np.arange(nx + 1), indexing="ij")
    uv = np.stack([lo[0] + h * (i + 0.5 * (j % 2)), lo[1] + dy * j], axis=-1).reshape(-1, 2)
    idx = np.arange(len(uv)).reshape(ny + 1, nx + 1)
    a, b = idx[:-1, :-1], idx[:-1, 1:]  # row j: i, i + 1
    c, d = idx[1:, :-1], idx[1:, 1:]  # row j + 1: i, i + 1
    even = (np.arange(ny) % 2 == 0)[:, None] & np.ones((1, nx), dtype=bool)
    faces = np.concatenate(
        [
            np.stack([a, b, c], -1)[even], np.stack([b, d, c], -1)[even],  # row j unshifted
            np.stack([a, d, c], -1)[~even], np.stack([a, b, d], -1)[~even],  # row j shifted
        ]
    )  # fmt: skip
    clip = layout.patch.clip
    if clip is not None:
        inside = Region(polygons=(clip,), outline=(), area_m2=None).contains(uv)
        faces = faces[inside[faces].any(axis=1) if to_the_edge else inside[faces].all(axis=1)]
        if to_the_edge:
            out = np.unique(faces[~inside[faces]])
            uv = uv.copy()
            uv[out] = _onto_polygon(np.asarray(clip, dtype=np.float64), uv[out])
    used = np.unique(faces)
    remap = np.full(len(uv), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return uv[used], remap[faces]


def _mesh_refined(
    layout: CoverageLayout, lo: FloatArray, hi: FloatArray, h: float
) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
    """The patch's triangles over ``[lo, hi]``, subdivided to edges at most ``h``:
    ``(vertices, faces, normals, each face's share in the region)``."""
    patch: MeshPatch = layout.patch
    m = patch.mesh
    t2 = patch.to2d(m.triangles.reshape(-1, 3)).reshape(-1, 3, 2)
    keep = np.nonzero((t2.max(axis=1) >= lo).all(axis=1) & (t2.min(axis=1) <= hi).all(axis=1))[0]
    V, F, origin = trimesh.remesh.subdivide_to_size(
        m.vertices, m.faces[keep], max_edge=h, max_iter=30, return_index=True
    )
    src = keep[origin]
    if layout.region.faces is not None:
        in_face = np.isin(patch.faces[src], layout.region.faces).astype(np.float64)
    else:
        in_face = layout.region.share(patch.to2d(V), F)
    # each new vertex's normal interpolated in the original triangle it lies on
    N = np.zeros_like(V)
    bary = trimesh.triangles.points_to_barycentric(
        np.repeat(m.triangles[src], 3, axis=0), V[F].reshape(-1, 3)
    )
    vn = np.repeat(m.vertex_normals[m.faces[src]], 3, axis=0)
    N[F.reshape(-1)] = np.einsum("kj,kjd->kd", bary, vn)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    return V, F, N, in_face


#: Refined surfaces kept across layouts (an edit of the spacing or the spray's flow
#: re-plans the same region on the same map).
_MAPS: OrderedDict[str, RefinedSurface] = OrderedDict()
_MAPS_KEPT = 8
_MAPS_LOCK = threading.Lock()


def _map_key(layout: CoverageLayout, W: float, lo: FloatArray, hi: FloatArray) -> str:
    """What a map depends on: the patch, the region, its bounds and the spray width."""
    h = hashlib.sha1(repr((type(layout.patch).__name__, W, lo.tolist(), hi.tolist())).encode())
    for v in vars(layout.patch).values():
        if isinstance(v, np.ndarray):
            h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, trimesh.Trimesh):
            h.update(np.ascontiguousarray(v.vertices).tobytes())
            h.update(np.ascontiguousarray(v.faces).tobytes())
        else:
            h.update(repr(v).encode())
    for P in layout.region.polygons:
        h.update(np.ascontiguousarray(P).tobytes())
    if layout.region.faces is not None:
        h.update(layout.region.faces.tobytes())
    return h.hexdigest()


def gridded(
    V: FloatArray, F: NDArray[np.int64], N: FloatArray, uv: FloatArray, area: FloatArray,
    weight: FloatArray, width_m: float,
) -> RefinedSurface:  # fmt: skip
    """A refined surface of these vertices (shapes as :class:`RefinedSurface`'s), with
    its uniform grid of cells an eighth of the spray width."""
    edges = np.concatenate(
        [V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 1]], V[F[:, 0]] - V[F[:, 2]]]
    )
    cell = 0.125 * width_m
    origin = V.min(axis=0) - 1e-9
    dims = np.floor((V.max(axis=0) - origin) / cell).astype(np.int64) + 1
    ijk = np.floor((V - origin) / cell).astype(np.int64)
    cid = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    items = np.argsort(cid, kind="stable").astype(np.int64)
    start = np.searchsorted(cid[items], np.arange(int(np.prod(dims)) + 1)).astype(np.int64)
    return RefinedSurface(
        vertices=V, faces=F, normals=N, uv=uv, area=area, weight=weight,
        in_region=weight > 0, edge_m=float(np.linalg.norm(edges, axis=1).max()),
        cell=cell, origin=origin, dims=dims, start=start, items=items,
    )  # fmt: skip


def _union_surface(layout: CoverageLayout, spray: SprayConfig) -> RefinedSurface:
    """The maps of a target's parts in one (each part's uv moved to its place unfolded),
    each over its whole face to its edges."""
    maps = [refined_surface(part, spray, to_the_edge=True) for part in layout.parts]
    offsets = layout.patch.offsets
    first = np.cumsum([0] + [len(m.vertices) for m in maps])
    if first[-1] > MAX_VERTICES:
        raise SceneError(
            "spray.width_m",
            f"the coat's map of this target needs {first[-1]} vertices (at most {MAX_VERTICES})",
        )
    return gridded(
        np.concatenate([m.vertices for m in maps]),
        np.concatenate([m.faces + first[k] for k, m in enumerate(maps)]),
        np.concatenate([m.normals for m in maps]),
        np.concatenate([m.uv + offsets[k] for k, m in enumerate(maps)]),
        np.concatenate([m.area for m in maps]),
        np.concatenate([m.weight for m in maps]),
        spray.width_m,
    )


def refined_surface(
    layout: CoverageLayout, spray: SprayConfig, *, to_the_edge: bool = False
) -> RefinedSurface:
    """The work surface around the path (its extent and a spray width more each way,
    rounded out to half widths), triangulated with edges at most a tenth of the spray
    width (cached per layout, and across layouts of the same region and bounds). A
    target of several parts gets their maps in one, each over its whole region and, on
    a flat face, to its edges (``to_the_edge``: :func:`_grid_mesh`)."""
    W = spray.width_m
    key = ("refined", W, to_the_edge) if to_the_edge else ("refined", W)
    if key in layout.cache:
        return layout.cache[key]
    if layout.parts:
        layout.cache[key] = _union_surface(layout, spray)
        return layout.cache[key]
    half = 0.5 * W
    lo = np.floor((layout.extent[0] - W) / half) * half
    hi = np.ceil((layout.extent[1] + W) / half) * half
    mk = _map_key(layout, W, lo, hi) + ("+edge" if to_the_edge else "")
    with _MAPS_LOCK:
        if mk in _MAPS:
            _MAPS.move_to_end(mk)
            layout.cache[key] = _MAPS[mk]
            return _MAPS[mk]
    if isinstance(layout.patch, MeshPatch):
        V, F, N, in_face = _mesh_refined(layout, lo, hi, REFINE * W)
        uv = layout.patch.to2d(V)
    else:
        uv, F = _grid_mesh(layout, lo, hi, REFINE * W, to_the_edge)
        V, N, _ = layout.patch.to3d(uv)
        in_face = layout.region.share(uv, F)
    area = _vertex_areas(V, F, np.ones(len(F)))
    weight = _vertex_areas(V, F, in_face)
    surface = gridded(V, F.astype(np.int64), N, uv, area, weight, W)
    layout.cache[key] = surface
    with _MAPS_LOCK:
        _MAPS[mk] = surface
        while len(_MAPS) > _MAPS_KEPT:
            _MAPS.popitem(last=False)
    return surface


__all__ = ["MAX_VERTICES", "REFINE", "RefinedSurface", "gridded", "refined_surface"]
