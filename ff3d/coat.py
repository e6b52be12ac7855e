"""The coat a plan lays: spray models, the refined work surface, the deposit over the
plan's steps, the film statistics and the pass spacing chosen from the model.

The spray is a cone from the nozzle along the stream direction u whose flux through the
plane at the nominal standoff L (``stream.length_m``) is the model's profile q(X, Y)
(dry film volume per second and square metre). A surface point p then gathers, with
d = |p - n|, alpha the angle between u and p - n, theta the incidence between
-(p - n)/d and the surface normal and (X, Y) = L tan(alpha) (cos, sin) in the stream's
frame (X along the nozzle's x axis)::

    rate(p) = q(X, Y) · (L / d)² · cos(theta) / cos³(alpha)

For the ``beta`` model q = Q·β/(πR²)·(1 − r²/R²)^(β−1) for r < R, with Q = flow ·
solids · transfer efficiency and R = width / 2; the other models in docs/coverage.md.
The rate is integrated over the plan's intervals with the spray on, each at the
**actual** stream pose (nozzle and direction as planned, every tilt the fields caused
included), at the middle of the interval, or of as many equal parts of it as it takes
for the spot and the nozzle to move at most a tenth of the spray's width in each.

The coat is laid on a refined copy of the work surface around the path (vertices no
farther apart than a tenth of the spray width), compiled with numba and run in
parallel over chunks of the samples.
"""

from __future__ import annotations

import functools
import hashlib
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.special import beta as beta_fn
from scipy.special import erf

from ff3d.coverage import CoverageLayout, MeshPatch, Region
from ff3d.errors import SceneError
from ff3d.scene.model import SprayConfig
from ff3d.transforms import FloatArray

MODELS = ("beta", "gaussian", "elliptic_beta")
#: The refined surface's vertices are at most this fraction of the spray width apart.
REFINE = 0.1
#: A sample's spray may move at most this fraction of the spray width.
SUBSTEP = 0.1
#: A refined surface of more vertices than this is refused.
MAX_VERTICES = 3_000_000
#: The deposit runs in parallel from this many samples on.
PARALLEL_SAMPLES = 4000
#: ``auto`` spacing: the ideal raster's CV may be at most this fraction of the tolerance.
AUTO_CV_OF_TOLERANCE = 0.1


# ---------------------------------------------------------------------------------------
# the models


def support_radius(spray: SprayConfig) -> float:
    """The largest distance from the stream's axis at which a model deposits, at the
    nominal standoff (m)."""
    if spray.model == "elliptic_beta":
        return 0.5 * max(spray.width_m, spray.depth_m)
    return 0.5 * spray.width_m


def model_params(spray: SprayConfig) -> tuple[int, FloatArray]:
    """The kernel's model number and its six constants (see :func:`_profile_nb`)."""
    Q = spray.dry_rate_m3_s
    R = 0.5 * spray.width_m
    prm = np.zeros(6)
    if spray.model == "beta":
        prm[:3] = R * R, Q * spray.beta / (math.pi * R * R), spray.beta - 1.0
        return 0, prm
    if spray.model == "gaussian":
        s2 = spray.sigma_m**2
        mass = 1.0 - math.exp(-R * R / (2 * s2))  # the share of the Gaussian inside R
        prm[:3] = R * R, Q / (2 * math.pi * s2 * mass), 1.0 / (2 * s2)
        return 1, prm
    a, b = 0.5 * spray.width_m, 0.5 * spray.depth_m
    b1, b2 = spray.beta, spray.beta2
    f_max = Q / (a * b * beta_fn(0.5, b2) * beta_fn(0.5, b1 + 0.5))
    prm[:5] = a * a, b * b, f_max, b1 - 1.0, b2 - 1.0
    return 2, prm


@nb.njit(cache=True, inline="always")
def _profile_nb(model, X, Y, prm):  # pragma: no cover - compiled
    """The flux (m³/s/m²) through the plane at the nominal standoff at (X, Y) in the
    stream's frame (X along the nozzle's x axis)."""
    if model == 2:  # elliptic double beta
        xa = X * X / prm[0]
        if xa >= 1.0:
            return 0.0
        w = 1.0 - xa
        yb = Y * Y / (prm[1] * w)
        if yb >= 1.0:
            return 0.0
        return prm[2] * _power_nb(w, prm[3]) * _power_nb(1.0 - yb, prm[4])
    r2 = X * X + Y * Y
    if r2 >= prm[0]:
        return 0.0
    if model == 0:  # beta
        return prm[1] * _power_nb(1.0 - r2 / prm[0], prm[2])
    return prm[1] * math.exp(-r2 * prm[2])  # gaussian, cut at R


@nb.njit(cache=True, inline="always")
def _power_nb(x, e):  # pragma: no cover - compiled
    """``x ** e`` for ``x`` in [0, 1]: by multiplications and one square root when ``e``
    is a whole or half number up to 8 (the usual betas: 1.5, 2, 2.5...), else ``pow``."""
    n2 = e * 2.0
    if n2 == math.floor(n2) and 0.0 <= n2 <= 16.0:
        k = int(n2)
        out = math.sqrt(x) if k % 2 == 1 else 1.0
        for _ in range(k // 2):
            out *= x
        return out
    return x**e


def profile(spray: SprayConfig, X: Any, Y: Any) -> FloatArray:
    """:func:`_profile_nb` on arrays (m³/s/m²)."""
    model, prm = model_params(spray)
    X, Y = np.broadcast_arrays(np.asarray(X, dtype=np.float64), np.asarray(Y, dtype=np.float64))
    return np.array([_profile_nb(model, x, y, prm) for x, y in zip(X.ravel(), Y.ravel())]).reshape(
        X.shape
    )


def cross_profile(spray: SprayConfig, x: Any) -> FloatArray:
    """The profile integrated along a pass, P(x) = ∫ q(x, y) dy (m³/s per m), at a
    distance ``x`` across it (the fan's long axis across the pass): a pass at speed v
    on a plate normal to the stream at the nominal standoff lays P(x) / v of dry film.

    beta: Q·β·B(1/2, β)/(πR)·(1 − x²/R²)^(β − 1/2); gaussian: its Gaussian times
    σ√(2π)·erf(√(R² − x²)/(σ√2)), normalised; elliptic_beta: f_max·b·B(1/2, β2)·(1 −
    x²/a²)^(β1 − 1/2) (B the beta function)."""
    x = np.asarray(x, dtype=np.float64)
    Q = spray.dry_rate_m3_s
    R = 0.5 * spray.width_m
    if spray.model == "beta":
        w = np.clip(1.0 - x * x / (R * R), 0.0, None)
        return np.asarray(
            Q * spray.beta * beta_fn(0.5, spray.beta) / (math.pi * R) * w ** (spray.beta - 0.5)
        )
    if spray.model == "gaussian":
        _, prm = model_params(spray)
        s = spray.sigma_m
        half = np.sqrt(np.clip(R * R - x * x, 0.0, None))
        return np.asarray(
            prm[1]
            * np.exp(-x * x * prm[2])
            * s
            * math.sqrt(2 * math.pi)
            * erf(half / (s * math.sqrt(2)))
        )
    _, prm = model_params(spray)
    a, b = 0.5 * spray.width_m, 0.5 * spray.depth_m
    w = np.clip(1.0 - x * x / (a * a), 0.0, None)
    return np.asarray(prm[2] * b * beta_fn(0.5, spray.beta2) * w ** (spray.beta - 0.5))


def raster_cv(spray: SprayConfig, spacing: float, samples: int = 256) -> float:
    """The coefficient of variation across an endless raster of straight passes
    ``spacing`` apart (ideal: normal stream, flat plate, nominal standoff)."""
    R = 0.5 * spray.width_m
    x = np.arange(samples) * (spacing / samples)
    k = np.arange(-math.ceil(R / spacing) - 1, math.ceil(R / spacing) + 2)
    T = cross_profile(spray, x[:, None] - k[None, :] * spacing).sum(axis=1)
    return float(T.std() / T.mean())


@functools.lru_cache(maxsize=64)
def _auto_spacing(spray: SprayConfig) -> float:
    W = spray.width_m
    goal = AUTO_CV_OF_TOLERANCE * spray.tolerance
    grid = np.linspace(W / 20, W, 600)
    cv = np.array([raster_cv(spray, s) for s in grid])
    ok = np.nonzero(cv <= goal)[0]
    best = int(ok.max()) if len(ok) else int(np.argmin(cv))
    near = np.nonzero((grid >= 0.85 * grid[best]) & (grid <= grid[best]))[0]
    return float(grid[near[np.argmin(cv[near])]])


def auto_spacing(spray: SprayConfig) -> float:
    """``spacing_m: auto``: the largest spacing (between a twentieth of the spray width
    and the width) at which the ideal raster's CV (:func:`raster_cv`) is at most a tenth
    of the tolerance, moved to the least CV within 15 % below it (the bottom of the
    dip it is in, where the CV is least sensitive to the spacing)."""
    return _auto_spacing(spray)


# ---------------------------------------------------------------------------------------
# the refined surface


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


def _grid_mesh(
    layout: CoverageLayout, lo: FloatArray, hi: FloatArray, h: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A grid of equilateral triangles with sides ``h`` over ``[lo, hi]`` (base
    coordinates; every other row shifted by half a side), cut to the patch's face:
    ``(uv (V, 2), faces (F, 3))``, counter-clockwise."""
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
        faces = faces[inside[faces].all(axis=1)]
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


def refined_surface(layout: CoverageLayout, spray: SprayConfig) -> RefinedSurface:
    """The work surface around the path (its extent and a spray width more each way,
    rounded out to half widths), triangulated with edges at most a tenth of the spray
    width (cached per layout, and across layouts of the same region and bounds)."""
    W = spray.width_m
    key = ("refined", W)
    if key in layout.cache:
        return layout.cache[key]
    half = 0.5 * W
    lo = np.floor((layout.extent[0] - W) / half) * half
    hi = np.ceil((layout.extent[1] + W) / half) * half
    mk = _map_key(layout, W, lo, hi)
    with _MAPS_LOCK:
        if mk in _MAPS:
            _MAPS.move_to_end(mk)
            layout.cache[key] = _MAPS[mk]
            return _MAPS[mk]
    if isinstance(layout.patch, MeshPatch):
        V, F, N, in_face = _mesh_refined(layout, lo, hi, REFINE * W)
        uv = layout.patch.to2d(V)
    else:
        uv, F = _grid_mesh(layout, lo, hi, REFINE * W)
        V, N, _ = layout.patch.to3d(uv)
        in_face = layout.region.share(uv, F)
    area = _vertex_areas(V, F, np.ones(len(F)))
    weight = _vertex_areas(V, F, in_face)
    edges = np.concatenate(
        [V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 1]], V[F[:, 0]] - V[F[:, 2]]]
    )
    cell = 0.125 * W
    origin = V.min(axis=0) - 1e-9
    dims = np.floor((V.max(axis=0) - origin) / cell).astype(np.int64) + 1
    ijk = np.floor((V - origin) / cell).astype(np.int64)
    cid = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    items = np.argsort(cid, kind="stable").astype(np.int64)
    start = np.searchsorted(cid[items], np.arange(int(np.prod(dims)) + 1)).astype(np.int64)
    surface = RefinedSurface(
        vertices=V, faces=F.astype(np.int64), normals=N, uv=uv, area=area, weight=weight,
        in_region=weight > 0, edge_m=float(np.linalg.norm(edges, axis=1).max()),
        cell=cell, origin=origin, dims=dims, start=start, items=items,
    )  # fmt: skip
    layout.cache[key] = surface
    with _MAPS_LOCK:
        _MAPS[mk] = surface
        while len(_MAPS) > _MAPS_KEPT:
            _MAPS.popitem(last=False)
    return surface


# ---------------------------------------------------------------------------------------
# the deposit


@nb.njit(cache=True)
def _deposit_range(
    k0,
    k1,
    row,
    pairs,
    verts,
    normals,
    grid,
    nozzle,
    u,
    ex,
    centre,
    radius,
    weight,
    model,
    L,
    reach2,
    prm,
):  # pragma: no cover - compiled
    """Dry film (m) per vertex from samples ``k0`` to ``k1`` (excluded) added into
    ``row`` (V,): ``rate · weight`` (see the module's docstring), over the vertices in
    the grid cells within each sample's search radius of its centre (``reach2``: the
    square of the model's support radius at the nominal standoff ``L``).

    With ``row`` empty, each (sample, vertex, film) goes into ``pairs`` = ``(sample
    (n,), vertex (n,), film (n,), count (1,))`` instead (:func:`deposit_pairs`); the
    count goes on past ``n``, so that a caller sees when the arrays were too short."""
    origin, cell, dims, start, items = grid
    for k in range(k0, k1):
        ux, uy, uz = u[k, 0], u[k, 1], u[k, 2]
        xx, xy, xz = ex[k, 0], ex[k, 1], ex[k, 2]
        yx, yy, yz = uy * xz - uz * xy, uz * xx - ux * xz, ux * xy - uy * xx
        r = radius[k]
        i0 = max(0, int((centre[k, 0] - r - origin[0]) / cell))
        i1 = min(dims[0] - 1, int((centre[k, 0] + r - origin[0]) / cell))
        j0 = max(0, int((centre[k, 1] - r - origin[1]) / cell))
        j1 = min(dims[1] - 1, int((centre[k, 1] + r - origin[1]) / cell))
        m0 = max(0, int((centre[k, 2] - r - origin[2]) / cell))
        m1 = min(dims[2] - 1, int((centre[k, 2] + r - origin[2]) / cell))
        cx, cy, cz = centre[k, 0] - origin[0], centre[k, 1] - origin[1], centre[k, 2] - origin[2]
        for i in range(i0, i1 + 1):
            gx = max(0.0, i * cell - cx, cx - (i + 1) * cell)
            for j in range(j0, j1 + 1):
                gy = max(0.0, j * cell - cy, cy - (j + 1) * cell)
                for m in range(m0, m1 + 1):
                    gz = max(0.0, m * cell - cz, cz - (m + 1) * cell)
                    if gx * gx + gy * gy + gz * gz > r * r:  # the cell is out of reach
                        continue
                    cid = (i * dims[1] + j) * dims[2] + m
                    for t in range(start[cid], start[cid + 1]):
                        v = items[t]
                        dx = verts[v, 0] - nozzle[k, 0]
                        dy = verts[v, 1] - nozzle[k, 1]
                        dz = verts[v, 2] - nozzle[k, 2]
                        w = dx * ux + dy * uy + dz * uz  # d cos(alpha)
                        if w <= 0.0:
                            continue
                        d2 = dx * dx + dy * dy + dz * dz
                        if L * L * (d2 - w * w) >= reach2 * w * w:  # r >= the support
                            continue
                        s = L / w
                        X = s * (dx * xx + dy * xy + dz * xz)
                        Y = s * (dx * yx + dy * yy + dz * yz)
                        q = _profile_nb(model, X, Y, prm)
                        if q <= 0.0:
                            continue
                        d = math.sqrt(d2)
                        cos_t = -(dx * normals[v, 0] + dy * normals[v, 1] + dz * normals[v, 2]) / d
                        if cos_t <= 0.0:
                            continue
                        cos_a = w / d
                        val = q * (L * L / d2) * cos_t / (cos_a * cos_a * cos_a) * weight[k]
                        if row.shape[0]:
                            row[v] += val
                        else:
                            n = pairs[3][0]
                            if n < pairs[0].shape[0]:
                                pairs[0][n] = k
                                pairs[1][n] = v
                                pairs[2][n] = val
                            pairs[3][0] = n + 1


@nb.njit(cache=True, parallel=True)
def _deposit_parallel(
    verts, normals, grid, nozzle, u, ex, centre, radius, weight, model, L, reach2, prm, n_chunks
):  # pragma: no cover - compiled
    """:func:`_deposit_range` over all samples in ``n_chunks`` chunks run in parallel,
    each into its own row, summed at the end (the same total whatever the threads)."""
    V = verts.shape[0]
    S = nozzle.shape[0]
    acc = np.zeros((n_chunks, V))
    none = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64))
    for c in nb.prange(n_chunks):
        _deposit_range(
            c * S // n_chunks, (c + 1) * S // n_chunks, acc[c], none, verts, normals,
            grid, nozzle, u, ex, centre, radius, weight, model, L, reach2, prm,
        )  # fmt: skip
    out = np.zeros(V)
    for c in range(n_chunks):
        out += acc[c]
    return out


@dataclass(frozen=True, eq=False)
class Samples:
    """The spray's poses the deposit sums (S samples): ``nozzle``, ``u`` (unit stream
    direction), ``ex`` (unit nozzle x axis, normal to u), ``centre`` (the spot), the
    search ``radius`` (m), the ``weight`` (s) of each and the ``step`` it is part of."""

    nozzle: FloatArray
    u: FloatArray
    ex: FloatArray
    centre: FloatArray
    radius: FloatArray
    weight: FloatArray
    step: NDArray[np.int64]

    @property
    def spray_time_s(self) -> float:
        return float(self.weight.sum())


def _unit(a: FloatArray) -> FloatArray:
    return np.asarray(a / np.linalg.norm(a, axis=-1, keepdims=True))


def samples(
    spray: SprayConfig,
    stream_length_m: float,
    dt: float,
    spot: FloatArray,
    nozzle: FloatArray,
    R_stream: FloatArray,
    R_planned: FloatArray,
    spray_on: NDArray[np.bool_],
    *,
    curved: bool = True,
) -> Samples:
    """The intervals between steps k and k+1 with the spray on at step k, each cut into
    as many equal parts as it takes for the spot and the nozzle to move at most a tenth
    of the spray width in each, sampled at their middles, the pose interpolated (shapes:
    T steps; ``R_*`` (T, 3, 3), z the stream's direction).

    The search radius about the spot is where a cone tilted by ``tilt`` from the planned
    direction reaches on a plane, ``d sin(alpha) / cos(tilt + alpha)`` (alpha: the
    support's half angle; grazing cones capped at ten times ``d sin(alpha)``), a fifth
    more on a ``curved`` surface, plus half the map's edge (a twentieth of the width)."""
    on = np.nonzero(np.asarray(spray_on[:-1], dtype=bool))[0]
    if len(on) == 0:
        z = np.zeros((0, 3))
        return Samples(z, z, z, z, np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64))
    step = SUBSTEP * spray.width_m
    move = np.maximum(
        np.linalg.norm(spot[on + 1] - spot[on], axis=1),
        np.linalg.norm(nozzle[on + 1] - nozzle[on], axis=1),
    )
    parts = np.maximum(1, np.ceil(move / step - 1e-12).astype(np.int64))
    k = np.repeat(on, parts)
    first = np.repeat(np.cumsum(parts) - parts, parts)
    f = ((np.arange(len(k)) - first) + 0.5) / np.repeat(parts, parts)
    fc = f[:, None]

    def lerp(a: FloatArray) -> FloatArray:
        return np.asarray(a[k] + fc * (a[k + 1] - a[k]))

    u = _unit(lerp(R_stream[:, :, 2]))
    ex = lerp(R_stream[:, :, 0])
    ex = _unit(ex - np.einsum("ij,ij->i", ex, u)[:, None] * u)
    centre = lerp(spot)
    noz = lerp(nozzle)
    d = np.linalg.norm(centre - noz, axis=1)
    alpha = math.atan(support_radius(spray) / stream_length_m)
    tilt = np.arccos(np.clip(np.einsum("ij,ij->i", u, R_planned[k, :, 2]), -1.0, 1.0))
    reach = d * math.sin(alpha) / np.maximum(np.cos(tilt + alpha), 0.1)
    radius = (1.2 if curved else 1.0) * reach + 0.5 * REFINE * spray.width_m
    return Samples(noz, u, ex, centre, radius, np.repeat(dt / parts, parts), k)


def deposit(
    surface: RefinedSurface,
    spray: SprayConfig,
    stream_length_m: float,
    s: Samples,
    *,
    parallel: bool | None = None,
) -> FloatArray:
    """Dry film thickness (m) per vertex of ``surface`` from the samples: in parallel
    over numba's threads when there are at least :data:`PARALLEL_SAMPLES` samples (a
    shorter plan costs less than waking the threads; ``parallel`` True or False forces
    the choice), one after another otherwise."""
    if len(s.weight) == 0:
        return np.zeros(len(surface.vertices))
    args = _kernel_args(surface, spray, stream_length_m, s)
    threads = nb.get_num_threads()
    if threads > 1 and (len(s.weight) >= PARALLEL_SAMPLES if parallel is None else parallel):
        kernel: Any = _deposit_parallel  # numba's stubs do not count *args
        return np.asarray(kernel(*args, 4 * threads))
    row = np.zeros(len(surface.vertices))
    _deposit_range(0, len(s.weight), row, _no_pairs(), *args)
    return row


def _kernel_args(
    surface: RefinedSurface, spray: SprayConfig, stream_length_m: float, s: Samples
) -> tuple[Any, ...]:
    """:func:`_deposit_range`'s arguments after the samples' range and the outputs."""
    model, prm = model_params(spray)
    grid = (surface.origin, surface.cell, surface.dims, surface.start, surface.items)
    return (
        surface.vertices, surface.normals, grid, s.nozzle, s.u, s.ex, s.centre, s.radius,
        s.weight, model, float(stream_length_m), support_radius(spray) ** 2, prm,
    )  # fmt: skip


def _no_pairs() -> tuple[Any, ...]:
    """What :func:`_deposit_range` writes no pairs into (the film goes to its row)."""
    return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(1, np.int64))


def deposit_pairs(
    surface: RefinedSurface, spray: SprayConfig, stream_length_m: float, s: Samples
) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """Every sample's film at every vertex it reaches: ``(sample, vertex, film (m))``,
    each ``(n,)`` (the deposit is their sum per vertex; the speed control weighs each
    step's part of it, :func:`coat_speed_schedule`)."""
    cap = max(1024, 256 * len(s.weight))
    args = _kernel_args(surface, spray, stream_length_m, s)
    while True:
        pairs = (
            np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64), np.empty(cap),
            np.zeros(1, dtype=np.int64),
        )  # fmt: skip
        if len(s.weight):
            _deposit_range(0, len(s.weight), np.zeros(0), pairs, *args)
        n = int(pairs[3][0])
        if n <= cap:
            return pairs[0][:n], pairs[1][:n], pairs[2][:n]
        cap = n


# ---------------------------------------------------------------------------------------
# the coat


@dataclass(frozen=True, eq=False)
class Coat:
    """The coat of one plan: the film on the refined surface and its statistics.

    Attributes:
        spray: the model it was laid with.
        surface: the refined work surface.
        dry_m: ``(V,)`` dry film thickness per vertex, m.
        samples: the spray's poses it was laid from; stream_length_m: the nominal
            standoff.
        spray_time_s: how long the spray was on. cycle_time_s: the plan's duration.
        sprayed_m3: the dry volume that left the gun towards the surface, Q x spray time.
        spacing_m, passes: the raster's.
        region_area_m2: the region's area on the surface.
        compute_time_s: wall time of the refined surface (when not cached) and the deposit.
    """

    spray: SprayConfig
    surface: RefinedSurface
    dry_m: FloatArray
    samples: Samples
    stream_length_m: float
    spray_time_s: float
    cycle_time_s: float
    sprayed_m3: float
    spacing_m: float
    passes: int
    region_area_m2: float
    compute_time_s: float

    @functools.cached_property
    def statistics(self) -> dict[str, Any]:
        """The coat block's numbers (the map aside): SI, with the film in µm."""
        sp, s = self.spray, self.surface
        target = sp.target_dry_um
        w = s.weight[s.in_region]
        t = self.dry_m[s.in_region] * 1e6
        W = float(w.sum())
        if W <= 0:  # a region smaller than the map's triangles
            raise SceneError("path.coverage", "the region holds none of the coat map's triangles")
        mean = float(w @ t / W)
        std = math.sqrt(float(w @ (t - mean) ** 2 / W))
        in_region_m3 = mean * 1e-6 * self.region_area_m2
        return {
            "model": sp.model,
            "target_dry_um": target,
            "tolerance": sp.tolerance,
            "mean_um": mean,
            "std_um": std,
            "cv": std / mean if mean > 0 else None,
            "min_um": float(t.min()),
            "max_um": float(t.max()),
            "within_tolerance_frac": min(1.0, float(w @ (np.abs(t - target) <= sp.tolerance * target) / W)),
            "uncovered_m2": self.region_area_m2 * float(w @ (t < 0.5 * target) / W),
            "region_area_m2": self.region_area_m2,
            "overspray_frac": 1.0 - in_region_m3 / self.sprayed_m3 if self.sprayed_m3 > 0 else None,
            "paint_l": sp.flow_lpm * self.spray_time_s / 60.0,
            "m2_per_h": self.region_area_m2 / self.cycle_time_s * 3600.0 if self.cycle_time_s > 0 else None,
            "cycle_time_s": self.cycle_time_s,
            "spray_time_s": self.spray_time_s,
            "sprayed_m3": self.sprayed_m3,
            "deposited_m3": float(s.area @ self.dry_m),
            "spacing_m": self.spacing_m,
            "passes": self.passes,
            "map_edge_m": s.edge_m,
            "compute_time_s": self.compute_time_s,
        }  # fmt: skip

    def to_dict(self, *, with_map: bool = True) -> dict[str, Any]:
        """The plan JSON's ``coat`` block (docs/plan-format.md); ``with_map`` False leaves
        the map out."""
        out = dict(self.statistics)
        if with_map:
            out["map"] = {
                "vertices": self.surface.vertices,
                "faces": self.surface.faces,
                "dry_um": self.dry_m * 1e6,
                "in_region": self.surface.in_region,
            }
        return out


def compute_coat(
    layout: CoverageLayout,
    spray: SprayConfig,
    stream_length_m: float,
    dt: float,
    spot: FloatArray,
    nozzle: FloatArray,
    R_stream: FloatArray,
    R_planned: FloatArray,
    spray_on: NDArray[np.bool_],
) -> Coat:
    """The coat a plan of T steps lays on its coverage region (the arrays as in
    :func:`samples`)."""
    t0 = time.perf_counter()
    surface = refined_surface(layout, spray)
    s = samples(
        spray, stream_length_m, dt, spot, nozzle, R_stream, R_planned, spray_on,
        curved=layout.patch.curved,
    )  # fmt: skip
    dry = deposit(surface, spray, stream_length_m, s)
    area = layout.region.area_m2
    return Coat(
        spray=spray,
        surface=surface,
        dry_m=dry,
        samples=s,
        stream_length_m=stream_length_m,
        spray_time_s=s.spray_time_s,
        cycle_time_s=dt * max(len(spot) - 1, 0),
        sprayed_m3=spray.dry_rate_m3_s * s.spray_time_s,
        spacing_m=layout.spacing_m,
        passes=layout.passes,
        region_area_m2=float(surface.weight.sum()) if area is None else area,
        compute_time_s=time.perf_counter() - t0,
    )


# ---------------------------------------------------------------------------------------
# planning with the coat in mind

#: The speed control re-plans this many times (docs/coverage.md: a third changes the
#: share within tolerance by less than 0.1 %).
COAT_SPEED_ITERATIONS = 2


#: The speed control's smoothing: the weight of the speed's change from step to step
#: against the film's error over the region (a fraction of its area times target²).
COAT_SPEED_SMOOTHING = 0.002

#: Each inner least-squares solve of the bounded problem stops after this many LSMR
#: iterations (the speed is smooth; more iterations change the film by far less than
#: the tolerance, and cost seconds).
LSMR_MAXITER = 100


def _runs(on: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``(T - 1,)``: whether steps k and k+1 are in one run of ``on``."""
    return np.asarray(on[:-1] & on[1:], dtype=bool)


def coat_speed_schedule(
    coat: Coat,
    s: FloatArray,
    spray_on: NDArray[np.bool_],
    speed: float,
    dt: float,
    length: float,
    lo: float,
    hi: float,
) -> FloatArray:
    """The arc lengths ``(T',)`` of a new plan of the same path whose spot speed makes
    up for the coat this plan (steps at ``s`` (T,)) laid.

    A step's film is proportional to the time it spends per metre of path, ``g = 1/f``
    (``f`` its speed as a fraction of ``speed``): with ``A[v, k]`` step k's film at the
    region's vertex v per unit of ``g_k`` (this plan's film over its ``g``), the
    spraying steps' ``g`` minimise ``Σ_v w_v (Σ_k A[v, k] g_k − target)² + λ Σ_k
    (g_k+1 − g_k)²`` (``w_v`` the vertex's area in the region, λ
    :data:`COAT_SPEED_SMOOTHING` × Σw × target², the second sum within each pass) with
    ``1/hi <= g <= 1/lo`` (bounded linear least squares). The spray-off steps keep their
    speed. The new speed is then integrated from 0 (``s' = s + speed f(s) dt``) to the
    path's ``length``."""
    from scipy.optimize import lsq_linear
    from scipy.sparse import coo_matrix, vstack

    T = len(s)
    f = np.ones(T)
    if T > 1:
        f[:-1] = np.diff(s) / (speed * dt)
        f[-1] = f[-2]
    surf = coat.surface
    smp, vtx, film = deposit_pairs(surf, coat.spray, coat.stream_length_m, coat.samples)
    rows = np.cumsum(surf.in_region) - 1
    keep = surf.in_region[vtx]
    step = coat.samples.step[smp[keep]]
    on = np.asarray(spray_on, dtype=bool)
    free = on & (np.bincount(step, minlength=T)[:T] > 0)
    if not free.any():
        return np.asarray(s, dtype=np.float64)
    col = np.cumsum(free) - 1
    w = np.sqrt(surf.weight[surf.in_region])
    A = coo_matrix(
        (film[keep] * 1e6 * f[step] * w[rows[vtx[keep]]], (rows[vtx[keep]], col[step])),
        shape=(int(surf.in_region.sum()), int(free.sum())),
    ).tocsr()
    target = coat.spray.target_dry_um
    pairs = np.flatnonzero(_runs(free))
    lam = COAT_SPEED_SMOOTHING * float(surf.weight.sum()) * target**2
    n = len(pairs)
    D = coo_matrix(
        (
            np.r_[-np.ones(n), np.ones(n)],
            (np.r_[np.arange(n), np.arange(n)], np.r_[col[pairs], col[pairs + 1]]),
        ),
        shape=(n, int(free.sum())),
    )
    M = vstack([A, math.sqrt(lam) * D]).tocsr()
    rhs = np.r_[target * w, np.zeros(len(pairs))]
    g = lsq_linear(
        M, rhs, bounds=(1.0 / hi, 1.0 / lo), tol=1e-6, lsmr_tol="auto", lsmr_maxiter=LSMR_MAXITER
    ).x
    new = f.copy()
    new[free] = 1.0 / g
    out = [0.0]
    while True:
        nxt = out[-1] + speed * dt * float(np.interp(out[-1], s, new))
        if nxt > length + 1e-9:
            return np.array(out)
        out.append(nxt)


def warm_up() -> None:
    """Compile (or load from numba's cache) the deposit's kernels, one after another and
    in parallel, on a map of one triangle: the app's compile-ahead calls it."""
    V = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    normals = np.tile([0.0, 0.0, -1.0], (3, 1))
    surface = RefinedSurface(
        vertices=V, faces=np.array([[0, 1, 2]], dtype=np.int64), normals=normals,
        uv=V[:, :2].copy(), area=np.full(3, 1.6e-5), weight=np.full(3, 1.6e-5),
        in_region=np.ones(3, dtype=bool), edge_m=0.0142, cell=0.05, origin=V.min(axis=0) - 1e-9,
        dims=np.ones(3, dtype=np.int64), start=np.array([0, 3], dtype=np.int64),
        items=np.arange(3, dtype=np.int64),
    )  # fmt: skip
    spray = SprayConfig()
    s = Samples(
        nozzle=np.array([[0.0, 0.0, -0.3]]), u=np.array([[0.0, 0.0, 1.0]]),
        ex=np.array([[1.0, 0.0, 0.0]]), centre=np.zeros((1, 3)), radius=np.array([0.06]),
        weight=np.array([0.1]), step=np.zeros(1, dtype=np.int64),
    )  # fmt: skip
    deposit(surface, spray, 0.3, s, parallel=False)
    deposit(surface, spray, 0.3, s, parallel=True)
    deposit_pairs(surface, spray, 0.3, s)


__all__ = [
    "COAT_SPEED_ITERATIONS",
    "MODELS",
    "Coat",
    "RefinedSurface",
    "Samples",
    "auto_spacing",
    "coat_speed_schedule",
    "compute_coat",
    "cross_profile",
    "deposit",
    "deposit_pairs",
    "model_params",
    "profile",
    "raster_cv",
    "refined_surface",
    "samples",
    "support_radius",
    "warm_up",
]
