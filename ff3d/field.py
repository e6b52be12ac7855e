"""Ellipsoid force fields around protected links (paper eqs 1-8), corrected.

A protected link has two foci P1, P2 (L = |P2 - P1|). For an obstacle point p,
``Cx = (|p - P1| + |p - P2|) / L`` (eq. 6): inside D_min when Cx < Kp, in the shell when
Kp <= Cx < Kp + Er, outside D_max beyond. The obstacle point that matters is the one of
smallest Cx over every obstacle *surface* (exact, see :mod:`ff3d.geometry`).

**Force law (eq. 7 corrected).** The printed eq. 7, ``Kf * Kf / (1 + exp(-10 (Cx - Kp -
0.5 Er) / Er))``, grows with distance towards Kf^2. The intended smooth step falls from
about Kf at D_min to about 0 at D_max; we use that sigmoid *rescaled* so that it is
exactly Kf at D_min (and inside), exactly Kf/2 at mid-shell and exactly 0 at and beyond
D_max, continuous and monotone (docs/method-decisions.md):

    x = (Cx - Kp) / Er,  s(x) = 1 / (1 + exp(10 (x - 0.5))),
    |F| = Kf (s(x) - s(1)) / (s(0) - s(1))   for 0 <= x < 1.

Direction (eq. 8): from the obstacle point towards P1, pushing the link away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d.geometry import ObstacleSet
from ff3d.transforms import FloatArray

_S0 = 1.0 / (1.0 + math.exp(-5.0))  # s(0): the raw sigmoid at D_min, 0.9933
_S1 = 1.0 / (1.0 + math.exp(5.0))  # s(1): at D_max, 0.0067


def force_magnitude(cx: ArrayLike, kf: ArrayLike, kp: ArrayLike, er: ArrayLike) -> FloatArray:
    """The corrected eq. 7, vectorised: Kf inside D_min, Kf/2 at mid-shell, 0 from D_max on."""
    cx, kf, kp, er = (np.asarray(a, dtype=np.float64) for a in (cx, kf, kp, er))
    x = np.clip((cx - kp) / er, 0.0, 1.0)
    s = 1.0 / (1.0 + np.exp(10.0 * (x - 0.5)))
    f = np.clip(kf * (s - _S1) / (_S0 - _S1), 0.0, kf)
    # the shell's bounds decided on Cx itself, so "at D_max" is exactly zero
    return np.asarray(np.where(cx >= kp + er, 0.0, np.where(cx <= kp, kf, f)))


def printed_eq7(cx: ArrayLike, kf: ArrayLike, kp: ArrayLike, er: ArrayLike) -> FloatArray:
    """Eq. 7 exactly as printed in the paper (wrong: kept to test that it is not used)."""
    cx, kf, kp, er = (np.asarray(a, dtype=np.float64) for a in (cx, kf, kp, er))
    return np.asarray(kf * (kf / (1.0 + np.exp(-10.0 * (cx - kp - 0.5 * er) / er))))


@nb.njit(cache=True)
def force_magnitude_nb(cx, kf, kp, er):  # pragma: no cover - compiled
    if cx >= kp + er:
        return 0.0
    if cx <= kp:
        return kf
    x = (cx - kp) / er
    s = 1.0 / (1.0 + math.exp(10.0 * (x - 0.5)))
    return min(kf, max(0.0, kf * (s - _S1) / (_S0 - _S1)))


def cx_of_points(points: ArrayLike, P1: ArrayLike, P2: ArrayLike) -> FloatArray:
    """Eq. 6 for points ``(..., 3)``."""
    p = np.asarray(points, dtype=np.float64)
    P1 = np.asarray(P1, dtype=np.float64)
    P2 = np.asarray(P2, dtype=np.float64)
    L = np.linalg.norm(P2 - P1)
    return np.asarray((np.linalg.norm(p - P1, axis=-1) + np.linalg.norm(p - P2, axis=-1)) / L)


@dataclass(frozen=True)
class Ellipsoid:
    """A drawable field ellipsoid: ``centre`` (3,), ``R`` (3, 3) whose x column is the
    major axis (P1 -> P2), ``semi_axes`` (a, b, b) in m."""

    centre: FloatArray
    R: FloatArray
    semi_axes: FloatArray


def ellipsoid(P1: ArrayLike, P2: ArrayLike, K: float) -> Ellipsoid:
    """The ellipsoid ``Cx = K``: semi-major ``K L / 2`` along P1-P2, semi-minor
    ``(L / 2) sqrt(K^2 - 1)``, centred at the midpoint."""
    P1 = np.asarray(P1, dtype=np.float64)
    P2 = np.asarray(P2, dtype=np.float64)
    d = P2 - P1
    L = float(np.linalg.norm(d))
    x = d / L
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    a = K * L / 2
    b = L / 2 * math.sqrt(max(K * K - 1.0, 0.0))
    return Ellipsoid(
        centre=(P1 + P2) / 2, R=np.stack([x, y, z], axis=1), semi_axes=np.array([a, b, b])
    )


@dataclass(frozen=True)
class FieldHit:
    """The field of one protected link at one instant."""

    cx: float  # smallest Cx over the obstacles (inf if none)
    point: FloatArray  # where (world), (3,)
    obstacle: int  # index in the obstacle set, -1 if none
    force: FloatArray  # (3,) force vector (eq. 8)


def evaluate_field(
    obstacles: ObstacleSet, P1: ArrayLike, P2: ArrayLike, kf: float, kp: float, er: float
) -> FieldHit:
    """Cx, its obstacle point and the force on one link (plain Python over the compiled query)."""
    P1 = np.asarray(P1, dtype=np.float64)
    P2 = np.asarray(P2, dtype=np.float64)
    L = float(np.linalg.norm(P2 - P1))
    val, point, o = obstacles.min_focal_sum(P1, P2)
    cx = val / L
    mag = float(force_magnitude(cx, kf, kp, er)) if o >= 0 else 0.0
    force = np.zeros(3)
    if mag > 0:
        d = P1 - point
        n = float(np.linalg.norm(d))
        if n > 0:
            force = d / n * mag
    return FieldHit(cx=cx, point=point, obstacle=o, force=force)
