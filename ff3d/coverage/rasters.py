"""Coverage paths: raster passes over a region of a work surface (``path.coverage``).

In the patch's plane (:mod:`ff3d.coverage.patches`; coordinates ``u`` along the passes,
``v`` across them) the raster is a set of lines ``spacing`` apart across the region and
its across overspray; on each line the passes are the region's extent within half a
spacing plus the across overspray of it (so that every part of the region is painted by
its nearest line and slanted edges get their overspray too), stretched by the along
overspray at both ends and cut to the surface. Lines are visited as a snake from the
start corner; the turn-arounds between them, the gaps in a line (a concave notch) and the
transits between the edge pass and the layers run with the spray off. A crosshatch adds a
second raster at right angles after the first. Every formula and choice: docs/coverage.md.

Nothing here plans or deposits: :mod:`ff3d.planning.path` turns a :class:`CoveragePath`
into the planned path, :mod:`ff3d.coverage.coat` lays the coat.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.coverage.patches import SCENE_KEY, CylinderPatch, Patch, Region, patch_and_region
from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import SceneGeometry
from ff3d.scene.model import CoverageSpec

#: A raster of more lines than this is refused (the spacing is too fine for the region).
MAX_LINES = 10_000


def _rotation(angle: float) -> FloatArray:
    """``uv = pq @ M``: u along the passes (at ``angle`` from the p axis), v across."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _merge(iv: FloatArray, gap: float = 0.0) -> FloatArray:
    """Sorted union ``(k, 2)`` of intervals ``(n, 2)`` (those ``gap`` apart joined)."""
    if len(iv) == 0:
        return np.zeros((0, 2))
    iv = iv[np.argsort(iv[:, 0])]
    ends = np.maximum.accumulate(iv[:, 1])
    new = np.concatenate([[True], iv[1:, 0] > ends[:-1] + gap])
    first = np.nonzero(new)[0]
    last = np.concatenate([first[1:] - 1, [len(iv) - 1]])
    return np.stack([iv[first, 0], ends[last]], axis=1)


def _chords(polys: list[FloatArray], y: float) -> FloatArray:
    """The intervals ``(k, 2)`` where the line ``v = y`` is inside the polygons."""
    out = []
    for P in polys:
        a, b = P, np.roll(P, -1, axis=0)
        hit = (a[:, 1] <= y) != (b[:, 1] <= y)
        if not hit.any():
            continue
        t = (y - a[hit, 1]) / (b[hit, 1] - a[hit, 1])
        u = np.sort(a[hit, 0] + t * (b[hit, 0] - a[hit, 0]))
        out.append(u.reshape(-1, 2))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _band(polys: list[FloatArray], lo: float, hi: float) -> FloatArray:
    """The projection onto u of the polygons' part in the band ``lo <= v <= hi``: the
    chords at both bounds and the u-extent of every edge's piece inside the band (the
    boundary of each piece of polygon-in-band is made of those, so their union is
    exactly its projection)."""
    parts = [_chords(polys, lo), _chords(polys, hi)]
    for P in polys:
        a, b = P, np.roll(P, -1, axis=0)
        y0, y1 = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
        keep = (y1 >= lo) & (y0 <= hi)
        if not keep.any():
            continue
        a, b = a[keep], b[keep]
        dy = b[:, 1] - a[:, 1]
        flat = np.abs(dy) < 1e-15
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(flat, 0.0, np.clip((lo - a[:, 1]) / dy, 0, 1))
            t1 = np.where(flat, 1.0, np.clip((hi - a[:, 1]) / dy, 0, 1))
        u0 = a[:, 0] + t0 * (b[:, 0] - a[:, 0])
        u1 = a[:, 0] + t1 * (b[:, 0] - a[:, 0])
        parts.append(np.stack([np.minimum(u0, u1), np.maximum(u0, u1)], axis=1))
    return _merge(np.concatenate(parts))


@dataclass(frozen=True, eq=False)
class Layer:
    """One raster: the passes run at ``angle`` (rad, from the patch's p axis); ``lines``
    (K,) are their ``v`` (m) and ``intervals[k]`` the ``(n, 2)`` spans of line k in u;
    the tool's x axis lies across passes at ``tool_angle`` (None: across its own; an
    edge pass of a round spray keeps its raster's roll); ``lean`` (K,): each line's
    stream leans this far (rad) from the normal towards +v (an edge pass aimed into its
    inside corner, the gun away from the face beside it; None: none)."""

    angle: float
    lines: FloatArray
    intervals: tuple[FloatArray, ...]
    tool_angle: float | None = None
    lean: FloatArray | None = None


def raster_layer(
    region: Region,
    clip: FloatArray | None,
    angle: float,
    spacing: float,
    overspray: tuple[float, float],
) -> Layer:
    """The lines and their passes (see the module's docstring)."""
    M = _rotation(angle)
    polys = [P @ M for P in region.polygons]
    along, across = overspray
    v = np.concatenate([P[:, 1] for P in polys])
    span = float(v.max() - v.min()) + 2 * across
    K = max(0, math.ceil(span / spacing - 1e-9))
    if K + 1 > MAX_LINES:
        raise SceneError(
            f"{SCENE_KEY}.spacing_m",
            f"{spacing:g} m across a region {span:.3f} m wide makes {K + 1} passes (at most {MAX_LINES})",
        )
    mid = 0.5 * float(v.max() + v.min())
    lines = mid + (np.arange(K + 1) - 0.5 * K) * spacing
    band = across + 0.5 * spacing
    clip_uv = None if clip is None else [clip @ M]
    keep_lines, intervals = [], []
    for y in lines:
        iv = _band(polys, y - band, y + band)
        iv = _merge(iv + [-along, along])
        if clip_uv is not None:
            c = _chords(clip_uv, y)
            if len(c) == 0:
                continue
            iv = np.stack([np.maximum(iv[:, 0], c[0, 0]), np.minimum(iv[:, 1], c[-1, 1])], axis=1)
        iv = iv[iv[:, 1] - iv[:, 0] > 1e-6]
        if len(iv):
            keep_lines.append(y)
            intervals.append(iv)
    return Layer(angle=angle, lines=np.array(keep_lines), intervals=tuple(intervals))


@dataclass
class _Leg:
    pq: FloatArray  # (n, 2) base coordinates
    spray: bool
    label: str
    layer: int  # which raster's across axis holds the tool x axis (-1: the first's)
    lean: float = 0.0  # the stream's lean towards the layer's +v (rad)


def _layer_legs(
    layer: Layer, index: int, order: tuple[bool, bool], first_pass: int
) -> tuple[list[_Leg], int]:
    """The snake over one layer, ``order`` = (lines reversed, first line backwards), and
    the number of the next pass (a line is one pass, its gaps included)."""
    Minv = _rotation(layer.angle).T
    ks = range(len(layer.lines))[:: -1 if order[0] else 1]
    legs: list[_Leg] = []
    backwards = order[1]
    n = first_pass
    tag = "" if index == 0 else f" (layer {index + 1})"
    for k in ks:
        iv = layer.intervals[k][::-1, ::-1] if backwards else layer.intervals[k]
        y = layer.lines[k]
        lean = 0.0 if layer.lean is None else float(layer.lean[k])
        for j, (u0, u1) in enumerate(iv):
            ends = np.array([[u0, y], [u1, y]]) @ Minv
            if legs:
                kind = "gap in pass" if j else "turn-around"
                legs.append(
                    _Leg(
                        np.stack([legs[-1].pq[-1], ends[0]]),
                        False,
                        f"{kind} before pass {n}{tag}",
                        index,
                        lean,
                    )
                )
            legs.append(_Leg(ends, True, f"pass {n}{tag}", index, lean))
        n += 1
        backwards = not backwards
    return legs, n


#: The four corners a snake can start from: (lines reversed, first line backwards).
_ORDERS = [(r, b) for r in (False, True) for b in (False, True)]


def _first_point(layer: Layer, order: tuple[bool, bool]) -> FloatArray:
    k = -1 if order[0] else 0
    iv = layer.intervals[k]
    u = iv[-1, 1] if order[1] else iv[0, 0]
    return np.array([u, layer.lines[k]]) @ _rotation(layer.angle).T


def _nearest_order(layer: Layer, patch: Patch, target: FloatArray) -> tuple[bool, bool]:
    firsts = np.array([_first_point(layer, o) for o in _ORDERS])
    P, _, _ = patch.to3d(firsts)
    return _ORDERS[int(np.argmin(np.linalg.norm(P - target, axis=1)))]


def _edge_legs(region: Region, patch: Patch, target: FloatArray) -> list[_Leg]:
    """A closed pass along each boundary loop, each from its vertex nearest to where the
    path is, with the spray off between loops."""
    legs: list[_Leg] = []
    loops = list(region.outline)
    here = target
    while loops:
        P3 = [patch.to3d(L)[0] for L in loops]
        dist = [np.linalg.norm(p - here, axis=1) for p in P3]
        i = int(np.argmin([d.min() for d in dist]))
        L = loops.pop(i)
        j = int(np.argmin(dist[i]))
        ring = np.concatenate([np.roll(L, -j, axis=0), np.roll(L, -j, axis=0)[:1]])
        if legs:
            legs.append(_Leg(np.stack([legs[-1].pq[-1], ring[0]]), False, "transit", 0))
        legs.append(_Leg(ring, True, "edge pass", 0))
        here = P3[i][j]
    return legs


@dataclass(frozen=True, eq=False)
class CoverageLayout:
    """What a coverage path was made from and of: the coat needs it (:mod:`ff3d.coverage.coat`).

    Attributes:
        surface: the work surface's name.
        patch, region: the surface's parameter plane and the region in it.
        spacing_m: between neighbouring passes.
        overspray_m: (along, across) the passes.
        layers: the rasters (one, or two for a crosshatch).
        passes: the spray-on passes of the rasters (not counting the edge pass).
        extent: ``(2, 2)``: the path's ``[min, max]`` in base coordinates.
        parts: a target of several patches (``faces_facing``): each one's layout (its
            map over its whole region); ``patch`` is then their unfolded union
            (:class:`ff3d.coverage.facing.UnionPatch`) and ``region`` all of theirs on it.
        cache: what :mod:`ff3d.coverage.coat` builds once per layout (the refined surface).
    """

    surface: str
    patch: Any
    region: Region
    spacing_m: float
    overspray_m: tuple[float, float]
    layers: tuple[Layer, ...]
    passes: int
    extent: FloatArray
    parts: tuple[CoverageLayout, ...] = ()
    cache: dict[Any, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class CoveragePath:
    """The coverage path's vertices, for :func:`ff3d.planning.path.build_path`.

    Attributes:
        points: ``(M, 3)`` on the surface (world, m).
        directions: ``(M, 3)`` the planned stream direction: into the surface.
        across: ``(M, 3)`` the tool x axis wanted (across the passes, in the surface).
        spray: ``(M,)`` whether the spray is on along the segment from each vertex (the
            last vertex: False).
        corners: ``(N,)`` the vertices where legs begin and end.
        legs: ``(first vertex, last vertex, label)`` of every leg in order.
        layout: what it was made from.
        normals: ``(M, 3)`` the surface's outward normals there (None: ``-directions``,
            the stream square on).
    """

    points: FloatArray
    directions: FloatArray
    across: FloatArray
    spray: NDArray[np.bool_]
    corners: NDArray[np.int64]
    legs: tuple[tuple[int, int, str], ...]
    layout: CoverageLayout
    normals: FloatArray | None = None


def _default_angle(region: Region) -> float:
    """The region's long axis: the principal axis of its area's second moments."""
    A = 0.0
    m1 = np.zeros(2)
    m2 = np.zeros((2, 2))
    for P in region.polygons:
        x, y = P[:, 0], P[:, 1]
        x1, y1 = np.roll(x, -1), np.roll(y, -1)
        c = x * y1 - x1 * y
        A += 0.5 * c.sum()
        m1 += [((x + x1) * c).sum() / 6, ((y + y1) * c).sum() / 6]
        m2[0, 0] += ((x * x + x * x1 + x1 * x1) * c).sum() / 12
        m2[1, 1] += ((y * y + y * y1 + y1 * y1) * c).sum() / 12
        m2[0, 1] += ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * c).sum() / 24
    m2[1, 0] = m2[0, 1]
    centre = m1 / A
    cov = m2 / A - np.outer(centre, centre)
    w, vec = np.linalg.eigh(cov)
    e = vec[:, int(np.argmax(w))]
    return math.atan2(float(e[1]), float(e[0]))


def pass_angle(spec: CoverageSpec, patch: Patch, region: Region) -> float:
    """The passes' angle in the patch (rad from its p axis): ``angle_rad``, ``direction``
    projected at the region's centre, along/around a cylinder, or the region's long axis."""
    if spec.angle_rad is not None:
        return float(spec.angle_rad)
    if isinstance(spec.direction, str):
        if not isinstance(patch, CylinderPatch):
            raise SceneError(f"{SCENE_KEY}.direction", "along or around: only on a cylinder's side")
        return math.pi / 2 if spec.direction == "along" else 0.0
    if spec.direction is None:
        return _default_angle(region)
    pts = np.concatenate(region.polygons)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    t1, t2 = patch.tangents(centre[None])
    d = np.asarray(spec.direction, dtype=np.float64)
    a, b = float(d @ t1[0]), float(d @ t2[0])
    if math.hypot(a, b) < 1e-6:
        raise SceneError(
            f"{SCENE_KEY}.direction",
            "is along the surface's normal; give a direction in the surface",
        )
    return math.atan2(b, a)


def generate(
    spec: CoverageSpec,
    geometry: SceneGeometry,
    surface: str,
    *,
    spacing: float,
    overspray: tuple[float, float],
    step_m: float,
) -> CoveragePath:
    """The coverage path of ``spec`` on ``surface``.

    Args:
        spacing: between passes, m (``auto`` already resolved, :func:`ff3d.coverage.coat.auto_spacing`).
        overspray: (along, across) the passes, m (``auto`` already resolved).
        step_m: vertex spacing along curved passes (``path.spacing_m``).
    """
    patch, region = patch_and_region(spec, geometry, surface)
    layers = raster_layers(spec, patch, region, spacing, overspray)
    start = (
        np.asarray(spec.start, dtype=np.float64)
        if spec.start is not None
        else geometry.scene.robot.T_world_base[:3, 3]
    )
    return raster_path(
        surface, patch, region, layers, spacing=spacing, overspray=overspray, start=start,
        edge_pass=spec.edge_pass, step_m=step_m,
    )  # fmt: skip


def raster_layers(
    spec: CoverageSpec,
    patch: Patch,
    region: Region,
    spacing: float,
    overspray: tuple[float, float],
) -> list[Layer]:
    """The raster (two for a crosshatch) of ``spec``'s passes over ``region``.

    Raises:
        SceneError: a raster with no pass on the surface.
    """
    angle = pass_angle(spec, patch, region)
    angles = [angle] + ([angle + math.pi / 2] if spec.pattern == "crosshatch" else [])
    layers = [raster_layer(region, patch.clip, a, spacing, overspray) for a in angles]
    for k, layer in enumerate(layers):
        if len(layer.lines) == 0:
            raise SceneError(SCENE_KEY, f"raster {k + 1} has no pass on the surface")
    return layers


def raster_path(
    surface: str,
    patch: Patch,
    region: Region,
    layers: list[Layer],
    *,
    spacing: float,
    overspray: tuple[float, float],
    start: FloatArray,
    edge_pass: bool,
    step_m: float,
) -> CoveragePath:
    """The path over ``layers`` (each a snake from its corner nearest to where the path
    is, the first from the one nearest to ``start``, world m), after an edge pass if
    asked: the vertices on the surface and the layout the coat needs."""
    legs = _edge_legs(region, patch, start) if edge_pass else []
    n_pass = 1
    for k, layer in enumerate(layers):
        here = start if not legs else patch.to3d(legs[-1].pq[-1:])[0][0]
        more, n_pass = _layer_legs(layer, k, _nearest_order(layer, patch, here), n_pass)
        if legs:
            legs.append(_Leg(np.stack([legs[-1].pq[-1], more[0].pq[0]]), False, "transit", k, more[0].lean))  # fmt: skip
        legs += more
    layout = CoverageLayout(
        surface=surface,
        patch=patch,
        region=region,
        spacing_m=spacing,
        overspray_m=overspray,
        layers=tuple(layers),
        passes=n_pass - 1,
        extent=np.zeros((2, 2)),
    )
    return _assemble(legs, layout, step_m)


def _densify(pq: FloatArray, step: float) -> FloatArray:
    out = [pq[:1]]
    for a, b in itertools.pairwise(pq):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def _stream_axes(layout: CoverageLayout, pq: FloatArray, N: FloatArray, layer: NDArray[np.int64], lean: FloatArray) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """``(M, 3)`` the planned stream at each vertex (into the surface of normals ``N``,
    leaning ``lean`` (M,) towards its layer's +v) and ``(M, 3)`` the tool x axis (across
    the passes of its layer's ``tool_angle``, or its own), vertex ``pq`` (M, 2) being of
    layer ``layer`` (M,)."""
    across = np.empty_like(N)
    directions = -N
    for k, lay in enumerate(layout.layers):
        m = layer == k
        t1, t2 = layout.patch.tangents(pq[m]) if m.any() else (np.zeros((0, 3)), np.zeros((0, 3)))  # fmt: skip
        a = lay.angle if lay.tool_angle is None else lay.tool_angle
        across[m] = -math.sin(a) * t1 + math.cos(a) * t2
        v = -math.sin(lay.angle) * t1 + math.cos(lay.angle) * t2  # the layer's +v
        lk = lean[m][:, None]
        directions[m] = -np.cos(lk) * N[m] + np.sin(lk) * v
    return np.asarray(directions), across


def _assemble(legs: list[_Leg], layout: CoverageLayout, step_m: float) -> CoveragePath:
    """Join the legs into vertices (densified on curved patches), map them onto the
    surface and fill the points a mesh does not have (spray off there)."""
    patch = layout.patch
    pieces: list[FloatArray] = []
    flags: list[NDArray[np.bool_]] = []
    layer_of: list[NDArray[np.int64]] = []
    lean_of: list[FloatArray] = []
    spans: list[tuple[int, int]] = []
    labels: list[str] = []
    n = 0
    for leg in legs:
        pq = _densify(leg.pq, step_m) if patch.curved else leg.pq
        if pieces and np.allclose(pq[0], pieces[-1][-1], rtol=0, atol=1e-12):
            pq = pq[1:]
            first = n - 1
        else:
            first = n
        if len(pq) == 0:
            continue
        pieces.append(pq)
        flags.append(np.full(len(pq), leg.spray))
        layer_of.append(np.full(len(pq), max(leg.layer, 0)))
        lean_of.append(np.full(len(pq), leg.lean))
        n += len(pq)
        spans.append((first, n - 1))
        labels.append(leg.label)
    pq = np.concatenate(pieces)
    # the spray of the segment from vertex i is its leg's: the leg that holds vertex i+1
    seg = np.concatenate(flags)[1:]
    P, N, ok = patch.to3d(pq)
    if not ok.any():
        raise SceneError(SCENE_KEY, f"no pass lands on the surface {layout.surface!r}")
    if not ok.all():
        seg = seg & ok[:-1] & ok[1:]
        idx = np.arange(len(pq))
        for a in range(3):
            P[~ok, a] = np.interp(idx[~ok], idx[ok], P[ok, a])
            N[~ok, a] = np.interp(idx[~ok], idx[ok], N[ok, a])
        N /= np.linalg.norm(N, axis=1, keepdims=True)
    directions, across = _stream_axes(layout, pq, N, np.concatenate(layer_of), np.concatenate(lean_of))  # fmt: skip
    extent = np.stack([pq.min(axis=0), pq.max(axis=0)])
    layout = dataclasses.replace(layout, extent=extent, cache={})
    corners = np.unique(np.array([i for span in spans for i in span], dtype=np.int64))
    return CoveragePath(
        points=P,
        directions=directions,
        across=across,
        spray=np.append(seg, False),
        corners=corners,
        legs=tuple((a, b, lab) for (a, b), lab in zip(spans, labels)),
        layout=layout,
        normals=N,
    )


__all__ = [
    "MAX_LINES",
    "CoverageLayout",
    "CoveragePath",
    "Layer",
    "generate",
    "pass_angle",
    "raster_layer",
    "raster_layers",
    "raster_path",
]
