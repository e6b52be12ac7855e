"""Rasters fitted to a flat face's edges (a ``faces_facing`` target's flat patches):
passes reach past its open edges and stop short of its closed ones (an inside corner,
a flange), lines run along its closed edges, and where the passes end at a closed edge
an edge pass runs along it (docs/coverage.md, "Faces facing one way").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ff3d.coverage.patches import SCENE_KEY, Region
from ff3d.coverage.rasters import MAX_LINES, Layer, _band, _chords, _merge, _rotation
from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray

#: Passes stop this short of a closed edge (m), and a line along a closed edge runs this
#: far inside it (the stream must not touch the face beside it).
PASS_END_M = 10e-3
EDGE_LINE_M = 12e-3
#: An edge pass along a closed edge across a face's passes (a web's bay under its
#: flange) leans its stream this far (rad) towards the edge: aimed into the inside
#: corner, the gun and the stream away from what stands proud beside it.
EDGE_LEAN_RAD = 0.2


def _moved_edges(clip: FloatArray, shift: FloatArray) -> FloatArray:
    """The convex polygon whose edges are ``clip``'s (counter-clockwise) each moved out
    by ``shift`` (m,) (in, where negative): each corner where two moved edges meet."""
    a, b = clip, np.roll(clip, -1, axis=0)
    t = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    u = np.stack([t[:, 1], -t[:, 0]], axis=1)
    c = np.einsum("ij,ij->i", u, a) + shift
    out = []
    for k in range(len(clip)):
        j = k - 1  # corner k joins edge k - 1 and edge k
        A = np.array([u[j], u[k]])
        out.append(np.linalg.solve(A, np.array([c[j], c[k]])))
    return np.array(out)


def _line_positions(lo: float, hi: float, lo_closed: bool, hi_closed: bool, spacing: float, across: float) -> FloatArray:  # fmt: skip
    """Where the lines cross ``v``: a line :data:`EDGE_LINE_M` inside each closed side,
    ``spacing`` apart from there (between two closed sides the spacing shrunk to fit),
    reaching ``across`` past an open side; centred between two open sides, one along
    the middle of a face no wider than the spacing between two open sides (a
    stiffener's front: more lines would only throw their paint past it)."""
    if not (lo_closed or hi_closed) and hi - lo <= spacing:
        return np.array([0.5 * (lo + hi)])
    a = lo + EDGE_LINE_M if lo_closed else lo - across
    b = hi - EDGE_LINE_M if hi_closed else hi + across
    if b - a <= 1e-9:
        return np.array([0.5 * (lo + hi)])
    K = max(1, math.ceil((b - a) / spacing - 1e-9))
    if lo_closed and hi_closed:
        return a + (b - a) * np.arange(K + 1) / K
    if lo_closed:
        return a + spacing * np.arange(K + 1)
    if hi_closed:
        return b - spacing * np.arange(K + 1)[::-1]
    return 0.5 * (a + b) + (np.arange(K + 1) - 0.5 * K) * spacing


def _across(clip: FloatArray, angle: float) -> NDArray[np.bool_]:
    """``(m,)``: which edges of ``clip`` (m, 2) are not parallel to passes at ``angle``."""
    cu = clip @ _rotation(angle)
    a, b = cu, np.roll(cu, -1, axis=0)
    return np.asarray(np.abs(b[:, 1] - a[:, 1]) > 1e-6 * np.maximum(1.0, np.abs(b[:, 0] - a[:, 0])))  # fmt: skip


def _fitted(
    region: Region,
    clip: FloatArray,
    closed: NDArray[np.bool_],
    angle: float,
    spacing: float,
    overspray: tuple[float, float],
    shift: FloatArray,
    lines: FloatArray | None = None,
) -> tuple[list[float], list[FloatArray]]:
    """The lines at ``angle`` (those fitted to the closed sides parallel to them, or
    ``lines``) and their passes, cut to ``clip`` with each edge moved out by ``shift``
    (m,) (in, where negative)."""
    M = _rotation(angle)
    along, across = overspray
    pass_clip = _moved_edges(clip, shift) @ M
    polys = [P @ M for P in region.polygons]
    if lines is None:
        v = np.concatenate([P[:, 1] for P in polys])
        lo, hi = float(v.min()), float(v.max())
        sides = (clip @ M)[closed & ~_across(clip, angle), 1]  # closed, along the passes
        lo_closed, hi_closed = (bool(np.any(np.abs(sides - x) <= 1e-6)) for x in (lo, hi))
        lines = _line_positions(lo, hi, lo_closed, hi_closed, spacing, across)
    if len(lines) > MAX_LINES:
        raise SceneError(f"{SCENE_KEY}.spacing_m", f"{len(lines)} passes on one face (at most {MAX_LINES})")  # fmt: skip
    band = across + 0.5 * spacing
    keep, intervals = [], []
    for y in lines:
        c = _chords([pass_clip], y)
        if len(c) == 0:
            continue
        iv = _merge(_band(polys, y - band, y + band) + [-along, along])
        iv = np.stack([np.maximum(iv[:, 0], c[0, 0]), np.minimum(iv[:, 1], c[-1, 1])], axis=1)
        iv = iv[iv[:, 1] - iv[:, 0] > 1e-6]
        if len(iv):
            keep.append(float(y))
            intervals.append(iv)
    return keep, intervals


def fitted_layer(
    region: Region,
    clip: FloatArray,
    closed: NDArray[np.bool_],
    angle: float,
    spacing: float,
    overspray: tuple[float, float],
) -> Layer:
    """A raster over a flat face fitted to its edges: passes reach past its open edges
    by the overspray and stop :data:`PASS_END_M` short of its closed ones; lines parallel
    to a closed edge start :data:`EDGE_LINE_M` inside it (see :func:`_line_positions`),
    so that an inside corner gets the film of the face's middle."""
    shift = np.where(closed, -PASS_END_M, max(overspray))
    keep, intervals = _fitted(region, clip, closed, angle, spacing, overspray, shift)
    if not keep:
        raise SceneError(SCENE_KEY, "a face of the target has no pass on it")
    return Layer(angle=angle, lines=np.array(keep), intervals=tuple(intervals))


def _edge_lines(clip: FloatArray, edges: NDArray[np.int64], angle: float) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The lines (their ``v`` at ``angle``, the edges' direction) :data:`EDGE_LINE_M`
    inside each of ``edges`` of the convex ``clip``, and each one's lean
    (:data:`EDGE_LEAN_RAD` towards its edge)."""
    cu = clip @ _rotation(angle)
    mid = float(cu[:, 1].mean())
    v = cu[edges, 1]
    inward = np.where(mid > v, 1.0, -1.0)
    return np.asarray(v + inward * EDGE_LINE_M), np.asarray(-inward * EDGE_LEAN_RAD)


def fitted_layers(
    region: Region,
    clip: FloatArray,
    closed: NDArray[np.bool_],
    angle: float,
    spacing: float,
    overspray: tuple[float, float],
    *,
    fan: bool = False,
) -> list[Layer]:
    """:func:`fitted_layer`, and where the passes end at closed edges (a web's bay under
    its flanges) a pass along each of those :data:`EDGE_LINE_M` inside it (an inside
    corner's "cut-in"), the passes stopping half a spacing short of it: the edge pass
    lays the film of one more line across the passes' ends, so that the film up to the
    corner is the face's (docs/coverage.md). The edge passes are one layer per direction
    of those edges, after the raster; the tool keeps the raster's roll on them unless
    the spray is a ``fan`` (whose long axis must lie across the pass it paints)."""
    ends = closed & _across(clip, angle)
    if not ends.any():
        return [fitted_layer(region, clip, closed, angle, spacing, overspray)]
    reach = max(overspray)
    shift = np.where(ends, -(EDGE_LINE_M + 0.5 * spacing), np.where(closed, -PASS_END_M, reach))
    keep, intervals = _fitted(region, clip, closed, angle, spacing, overspray, shift)
    out = [Layer(angle=angle, lines=np.array(keep), intervals=tuple(intervals))] if keep else []
    edge_shift = np.where(closed, -PASS_END_M, reach)
    t = np.roll(clip, -1, axis=0) - clip
    dirs = np.mod(np.arctan2(t[:, 1], t[:, 0]), math.pi)
    for d in np.unique(np.round(dirs[ends], 9)):
        edges = np.nonzero(ends & (np.abs(np.round(dirs, 9) - d) < 1e-12))[0]
        lines, lean = _edge_lines(clip, edges, float(d))
        order = np.argsort(lines)
        lines, lean = lines[order], lean[order]
        ek, ei = _fitted(region, clip, closed, float(d), spacing, overspray, edge_shift, lines)
        if len(ek) != len(lines):
            return [fitted_layer(region, clip, closed, angle, spacing, overspray)]
        out.append(Layer(angle=float(d), lines=np.array(ek), intervals=tuple(ei),
                         tool_angle=None if fan else angle, lean=lean))  # fmt: skip
    if not keep:  # too short for passes between the edge passes
        return [fitted_layer(region, clip, closed, angle, spacing, overspray)]
    return out


__all__ = ["EDGE_LEAN_RAD", "EDGE_LINE_M", "PASS_END_M", "fitted_layer", "fitted_layers"]
