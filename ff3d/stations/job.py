"""The job of several stations: the order they are visited in (the shortest route through
all of them, starting at whichever end makes it shortest), the moves between them, and
the time it all takes (cycle times, moves and set-ups).

The route is the shortest open path through the stations' bases (straight moves on the
floor, the lift's height change added): exact (Held-Karp dynamic programming) for up to
:data:`EXACT_STATIONS` stations, nearest neighbour improved by 2-opt beyond.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from ff3d.geometry.transforms import FloatArray

#: Up to this many stations the route is exact.
EXACT_STATIONS = 12


def _length(D: FloatArray, order: list[int]) -> float:
    return float(sum(D[a, b] for a, b in itertools.pairwise(order)))


def _held_karp(D: FloatArray) -> list[int]:
    """The shortest open path through every node (any start, any end)."""
    n = len(D)
    best: dict[tuple[int, int], tuple[float, int]] = {}
    for j in range(n):
        best[(1 << j, j)] = (0.0, -1)
    for size in range(2, n + 1):
        for subset in itertools.combinations(range(n), size):
            mask = sum(1 << j for j in subset)
            for j in subset:
                prev = mask & ~(1 << j)
                best[(mask, j)] = min((best[(prev, i)][0] + D[i, j], i) for i in subset if i != j)
    full = (1 << n) - 1
    j = min(range(n), key=lambda k: (best[(full, k)][0], k))
    order, mask = [], full
    while j >= 0:
        order.append(j)
        j, mask = best[(mask, j)][1], mask & ~(1 << j)
    return order[::-1]


def _two_opt(D: FloatArray) -> list[int]:
    """Nearest neighbour from every start, the shortest improved by 2-opt."""
    n = len(D)
    routes = []
    for s in range(n):
        order, left = [s], set(range(n)) - {s}
        while left:
            nxt = min(left, key=lambda k: (D[order[-1], k], k))
            order.append(nxt)
            left.remove(nxt)
        routes.append(order)
    order = min(routes, key=lambda r: _length(D, r))
    better = True
    while better:
        better = False
        for i in range(n - 1):
            for j in range(i + 2, n + 1):
                new = order[: i + 1] + order[i + 1 : j][::-1] + order[j:]
                if _length(D, new) < _length(D, order) - 1e-12:
                    order, better = new, True
    return order


def station_order(positions: FloatArray) -> list[int]:
    """The stations (their bases ``(S, 3)``, m) in the order of the shortest route."""
    P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(P) <= 2:
        return list(range(len(P)))
    D = np.linalg.norm(P[:, None] - P[None], axis=-1)
    return _held_karp(D) if len(P) <= EXACT_STATIONS else _two_opt(D)


def job_summary(
    positions: FloatArray, cycle_s: list[float], paint_l: list[float], area_m2: float,
    *, move_speed_mps: float, setup_s: float,
) -> dict[str, Any]:  # fmt: skip
    """The job: ``order``, ``moves`` (``{from, to, distance_m, time_s}``), the times
    (``cycle_time_s``, ``move_time_s``, ``setup_time_s``, ``total_time_s``), ``paint_l``
    and ``m2_per_h`` (the target's area over the total time)."""
    P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    order = station_order(P)
    moves = []
    for a, b in itertools.pairwise(order):
        d = float(np.linalg.norm(P[b] - P[a]))
        moves.append({"from": a, "to": b, "distance_m": d, "time_s": d / move_speed_mps})
    cycle, move = float(sum(cycle_s)), float(sum(m["time_s"] for m in moves))
    setup = setup_s * len(P)
    total = cycle + move + setup
    return {
        "order": order,
        "moves": moves,
        "cycle_time_s": cycle,
        "move_time_s": move,
        "setup_time_s": setup,
        "total_time_s": total,
        "paint_l": float(sum(paint_l)),
        "m2_per_h": area_m2 / total * 3600.0 if total > 0 else None,
        "route_m": float(sum(m["distance_m"] for m in moves)),
        "route": "shortest (exact)" if len(P) <= EXACT_STATIONS else "nearest neighbour, 2-opt",
    }


def route_length(positions: FloatArray, order: list[int]) -> float:
    """The length of the route ``order`` through ``positions`` (S, 3), m."""
    P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    return float(sum(math.dist(P[a], P[b]) for a, b in itertools.pairwise(order)))


__all__ = ["EXACT_STATIONS", "job_summary", "route_length", "station_order"]
