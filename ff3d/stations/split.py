"""Who paints what: the target's raster (one per patch, as the coverage planner lays it
over the whole target) split among the chosen stations, and each station's path.

Every pass is sampled about every half spacing and each sample stands for its nearest
target point. A pass that one station reaches all of goes to it whole (the one with the
best mean pose score there); a pass that none does is cut where the best station of its
samples changes. Seams are blended over a band ``overlap_m`` wide:

- where the passes run along a seam (neighbouring lines go to different stations), the
  lines in the band are shared out between the two as the band is crossed: the first
  quarter the near station's, the middle half alternately one and the other, the last
  quarter the far station's (each line still painted once, by a station that reaches
  all of it): each station's film thins out over the band while the other's builds up;
- where a seam crosses the passes (a pass cut between two stations), the cuts of
  neighbouring lines are staggered by up to half the band, so that the pass ends of the
  two stations interleave instead of lining up.

Each line is still painted once, so the summed film is the single raster's wherever the
stations hold the stream as planned; the blend spreads what their differences do over
the band. A station's path is its share of each patch's raster, a snake as the coverage
planner makes one, the patches visited nearest first from its base and joined by
transits clear of the work (:func:`ff3d.coverage.facing.join_paths`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ff3d.coverage.facing import front_of, front_tilted, join_paths, leaned, visit_order
from ff3d.coverage.rasters import CoverageLayout, CoveragePath, Layer, _rotation, raster_path
from ff3d.geometry.transforms import FloatArray
from ff3d.stations.targets import Targets


@dataclass(frozen=True, eq=False)
class Share:
    """What the stations paint (S stations).

    Attributes:
        layers: ``layers[s][k]``: station s's share of patch k's rasters (empty: none).
        roll: ``(S, K)``: the roll station s paints patch k with (of ``n_rolls``).
        n_rolls: the rolls there are (a whole turn shared out).
        target_station: ``(N,)`` the station whose passes paint each target (-1: none).
        samples: ``(M, 2)`` the passes' samples (patch coordinates), ``sample_part``
            ``(M,)`` their patch and ``sample_station`` ``(M,)`` their station (-1).
    """

    layers: tuple[tuple[tuple[Layer, ...], ...], ...]
    roll: NDArray[np.int64]
    n_rolls: int
    target_station: NDArray[np.int64]
    samples: FloatArray
    sample_part: NDArray[np.int64]
    sample_station: NDArray[np.int64]


def _runs(station: NDArray[np.int64]) -> list[tuple[int, int, int]]:
    """``(first, last, station)`` of the runs of equal values."""
    out, a = [], 0
    for i in range(1, len(station) + 1):
        if i == len(station) or station[i] != station[a]:
            out.append((a, i - 1, int(station[a])))
            a = i
    return out


@dataclass
class _Piece:
    line: int
    v: float
    us: FloatArray  # (n,) samples along the piece
    targets: NDArray[np.int64]  # (n,) their nearest targets
    station: NDArray[np.int64]  # (n,) who paints each sample (-1: nobody)


def _assign(piece: _Piece, reach: NDArray[np.bool_], score: FloatArray) -> None:
    """A piece to the best station that reaches all of it, else sample by sample."""
    t = piece.targets
    whole = reach[:, t].all(axis=1)
    if whole.any():
        mean = np.where(whole, score[:, t].mean(axis=1), -1.0)
        piece.station[:] = int(np.argmax(mean))
        return
    s = np.where(reach[:, t], score[:, t], -1.0)
    best = np.argmax(s, axis=0)
    piece.station[:] = np.where(s[best, np.arange(len(t))] >= 0, best, -1)


def _blend_lines(pieces: list[_Piece], reach: NDArray[np.bool_], band: float) -> None:
    """Share the whole lines of a band about each seam between lines (module docstring)."""
    whole = [p for p in pieces if (p.station == p.station[0]).all() and p.station[0] >= 0]
    whole.sort(key=lambda p: p.v)
    first = [int(p.station[0]) for p in whole]  # before any is shared out
    for i in range(len(whole) - 1):
        a, b = whole[i], whole[i + 1]
        A, B = first[i], first[i + 1]
        if A == B:
            continue
        mid = 0.5 * (a.v + b.v)
        for k, p in enumerate(q for q in whole if abs(q.v - mid) <= 0.5 * band):
            f = (p.v - (mid - 0.5 * band)) / band  # 0 .. 1 across the band
            to = B if f > 0.75 or (0.25 <= f <= 0.75 and k % 2 == 1) else A
            if int(p.station[0]) != to and reach[to, p.targets].all():
                p.station[:] = to


#: A patch faces the front where its normal is within acos of this of the target's facing.
FRONT_COS = 0.95


def _beside(targets: Targets, pieces: list[_Piece], reach: NDArray[np.bool_], points: FloatArray, station: NDArray[np.int64], band: float) -> None:  # fmt: skip
    """A front face's passes within ``band`` of a face beside it (a stiffener's side) go
    to the station that paints that face where it reaches all of them: the overspray
    between the two is then one station's, whose coat-speed plan can even it out."""
    tree = cKDTree(points)
    for p in pieces:
        d, j = tree.query(targets.points[p.targets])
        near = d <= band
        if not near.any():
            continue
        s = int(np.bincount(station[j[near]][station[j[near]] >= 0], minlength=1).argmax()) if (station[j[near]] >= 0).any() else -1  # fmt: skip
        if s >= 0 and reach[s, p.targets].all():
            p.station[:] = s


def _stagger(piece: _Piece, reach: NDArray[np.bool_], band: float) -> None:
    """Move each cut between two stations along the piece by up to half the band (by
    the line's number), where the station taking the stretch reaches all of it."""
    shift = 0.5 * band * ((piece.line % 3) - 1)
    if shift == 0.0 or len(piece.us) < 2:
        return
    st = piece.station
    for i in range(len(st) - 1):
        A, B = int(st[i]), int(st[i + 1])
        if A == B or A < 0 or B < 0:
            continue
        cut = 0.5 * (piece.us[i] + piece.us[i + 1]) + shift * np.sign(piece.us[-1] - piece.us[0])
        lo, hi = sorted((0.5 * (piece.us[i] + piece.us[i + 1]), cut))
        moved = (piece.us > lo) & (piece.us < hi)
        to = A if shift > 0 else B
        if moved.any() and reach[to, piece.targets[moved]].all():
            st[moved] = to


def _pieces(targets: Targets, k: int, layer: Layer, step: float, tree: cKDTree, idx: NDArray[np.int64]) -> list[_Piece]:  # fmt: skip
    """The passes of one raster of patch k, sampled, each sample's nearest target."""
    Minv = _rotation(layer.angle).T
    out = []
    for j, (v, ivs) in enumerate(zip(layer.lines, layer.intervals)):
        for u0, u1 in ivs:
            n = max(2, math.ceil((u1 - u0) / step) + 1)
            us = np.linspace(u0, u1, n)
            pq = np.stack([us, np.full(n, v)], axis=1) @ Minv
            _, near = tree.query(pq)
            out.append(_Piece(j, float(v), us, idx[near], np.full(n, -1, dtype=np.int64)))
    return out


def _station_layer(layer: Layer, pieces: list[_Piece], s: int) -> Layer | None:
    """Station s's part of a raster: its runs of each piece, cut halfway between samples."""
    lines, intervals = [], []
    by_line: dict[int, list[tuple[float, float]]] = {}
    for p in pieces:
        for a, b, who in _runs(p.station):
            if who != s:
                continue
            u0 = p.us[0] if a == 0 else 0.5 * (p.us[a - 1] + p.us[a])
            u1 = p.us[-1] if b == len(p.us) - 1 else 0.5 * (p.us[b] + p.us[b + 1])
            if abs(u1 - u0) > 1e-6:
                by_line.setdefault(p.line, []).append((min(u0, u1), max(u0, u1)))
    for j in sorted(by_line):
        lines.append(layer.lines[j])
        intervals.append(np.array(sorted(by_line[j])))
    if not lines:
        return None
    lean = None if layer.lean is None else np.asarray(layer.lean)[sorted(by_line)]
    return Layer(angle=layer.angle, lines=np.array(lines), intervals=tuple(intervals),
                 tool_angle=layer.tool_angle, lean=lean)  # fmt: skip


def share_out(
    targets: Targets,
    reach: NDArray[np.bool_],
    score: FloatArray,
    roll: NDArray[np.int64],
    *,
    band: float,
    n_rolls: int,
) -> Share:
    """Split every patch's raster among S stations (``reach``, ``score``: (S, N) over the
    targets; ``roll`` (S, K): the roll each paints each patch with, of ``n_rolls``)."""
    S, K = len(reach), len(targets.parts)
    step = 0.5 * targets.spacing_m
    layers: list[list[list[Layer]]] = [[[] for _ in range(K)] for _ in range(S)]
    samples, sample_part, sample_station = [], [], []
    front = targets.parts.normals @ targets.parts.facing >= FRONT_COS
    side_points: list[FloatArray] = []
    side_station: list[NDArray[np.int64]] = []
    for k in [*np.nonzero(~front)[0], *np.nonzero(front)[0]]:  # the faces beside first
        idx = np.nonzero(targets.part == k)[0]
        if len(idx) == 0:
            continue
        tree = cKDTree(targets.pq[idx])
        for layer in targets.layers[k]:
            pieces = _pieces(targets, k, layer, step, tree, idx)
            for p in pieces:
                _assign(p, reach, score)
            if front[k] and side_points:
                _beside(targets, pieces, reach, np.concatenate(side_points), np.concatenate(side_station), band)  # fmt: skip
            if not front[k]:
                side_points.append(targets.points[np.concatenate([p.targets for p in pieces])])
                side_station.append(np.concatenate([p.station for p in pieces]))
            _blend_lines(pieces, reach, band)
            for p in pieces:
                _stagger(p, reach, band)
            Minv = _rotation(layer.angle).T
            for p in pieces:
                samples.append(np.stack([p.us, np.full(len(p.us), p.v)], axis=1) @ Minv)
                sample_part.append(np.full(len(p.us), k))
                sample_station.append(p.station)
            for s in range(S):
                mine = _station_layer(layer, pieces, s)
                if mine is not None:
                    layers[s][k].append(mine)
    P = np.concatenate(samples) if samples else np.zeros((0, 2))
    part = np.concatenate(sample_part).astype(np.int64) if samples else np.zeros(0, np.int64)
    who = np.concatenate(sample_station).astype(np.int64) if samples else np.zeros(0, np.int64)
    return Share(
        layers=tuple(tuple(tuple(x) for x in per) for per in layers),
        roll=np.asarray(roll, dtype=np.int64), n_rolls=n_rolls,
        target_station=_nearest_station(targets, P, part, who),
        samples=P, sample_part=part, sample_station=who,
    )  # fmt: skip


def _nearest_station(targets: Targets, P: FloatArray, part: NDArray[np.int64], who: NDArray[np.int64]) -> NDArray[np.int64]:  # fmt: skip
    """``(N,)`` the station of the pass sample nearest each target (-1 if none paints)."""
    out = np.full(len(targets), -1, dtype=np.int64)
    for k in range(len(targets.parts)):
        m = np.nonzero(targets.part == k)[0]
        s = part == k
        if len(m) and s.any():
            _, near = cKDTree(P[s]).query(targets.pq[m])
            out[m] = who[s][near]
    return out


def rolled(d: FloatArray, across: FloatArray, roll: int, n_rolls: int) -> FloatArray:
    """``across`` (n, 3) turned about the stream directions ``d`` (n, 3) by roll ``roll``
    of ``n_rolls`` (a whole turn shared out)."""
    a = 2.0 * math.pi * roll / n_rolls
    return np.asarray(math.cos(a) * across + math.sin(a) * np.cross(d, across))


def station_path(
    targets: Targets, share: Share, s: int, start: FloatArray, layout: CoverageLayout, *,
    step_m: float, tilt_max: float,
) -> CoveragePath | None:  # fmt: skip
    """Station s's path: its share of every patch's raster, the patches nearest first from
    ``start`` (world, m), over ``layout``, the stream turned towards the front by up to
    ``tilt_max`` (:func:`ff3d.coverage.facing.front_tilted`; None: the station paints
    nothing)."""
    parts = targets.parts
    mine = [k for k in range(len(parts)) if share.layers[s][k]]
    if not mine:
        return None
    here = np.asarray(start, dtype=np.float64)
    pieces = []
    for k in visit_order(parts, here, mine):
        cp = raster_path(
            layout.surface, parts.patches[k], parts.regions[k], list(share.layers[s][k]),
            spacing=targets.spacing_m, overspray=targets.overspray_m, start=here,
            edge_pass=False, step_m=step_m,
        )  # fmt: skip
        n = cp.normals if cp.normals is not None else -cp.directions
        d = leaned(front_tilted(n, parts.facing, tilt_max), n, cp.directions)
        cp = CoveragePath(
            points=cp.points, directions=d, across=rolled(d, cp.across, share.roll[s, k], share.n_rolls),
            spray=cp.spray, corners=cp.corners, legs=cp.legs, layout=cp.layout,
        )  # fmt: skip
        pieces.append((parts.names[k], cp))
        here = cp.points[-1]
    return join_paths(pieces, layout, parts.facing, front_of(parts))


__all__ = ["Share", "rolled", "share_out", "station_path"]
