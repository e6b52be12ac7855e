"""Ellipsoid force fields around protected links (paper eqs 1-8), corrected.

A protected link has two foci P1, P2 (L = |P2 - P1|). For an obstacle point p,
``Cx = (|p - P1| + |p - P2|) / L`` (eq. 6): inside D_min when Cx < Kp, in the shell when
Kp <= Cx < Kp + Er, outside D_max beyond. The obstacle point that matters is the one of
smallest Cx over every obstacle *surface* (exact, see :mod:`ff3d.geometry.bvh`).

**Force law (eq. 7 corrected).** The printed eq. 7, ``Kf * Kf / (1 + exp(-10 (Cx - Kp -
0.5 Er) / Er))``, grows with distance towards Kf^2. The intended smooth step falls from
about Kf at D_min to about 0 at D_max; we use that sigmoid *rescaled* so that it is
exactly Kf at D_min (and inside), exactly Kf/2 at mid-shell and exactly 0 at and beyond
D_max, continuous and monotone (docs/method-decisions.md):

    x = (Cx - Kp) / Er,  s(x) = 1 / (1 + exp(10 (x - 0.5))),
    |F| = Kf (s(x) - s(1)) / (s(0) - s(1))   for 0 <= x < 1.

Direction (eq. 8): from the obstacle point towards P1, pushing the link away.

The step loop evaluates every protected link with :func:`field_force_nb`, over the
per-field arrays of :func:`kernel_fields`.

**The joint-limit field** (past the paper, docs/method-decisions.md): a joint within
``margin`` (rad) of a limit feels a torque away from it, the same falling law with the
limit as D_min and the margin's edge as D_max (``Kjl`` at the limit, ``Kjl/2`` at half the
margin, 0 beyond): :func:`joint_limit_torque`. The step loop turns it into a moment on
the stream (:mod:`ff3d.planning.step`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d._compile import key_on_sources
from ff3d.geometry.focal import min_focal_sum_work_nb
from ff3d.geometry.transforms import FloatArray
from ff3d.planning.stream import TRANSFER

if TYPE_CHECKING:
    from ff3d.scene import FieldConfig

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: The link index of the stream's field in :func:`kernel_fields` (the robot's links are 0..).
STREAM_LINK = -1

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


def joint_limit_torque(
    q: ArrayLike, lower: ArrayLike, upper: ArrayLike, margin: float, gain: float
) -> FloatArray:
    """The joint-limit field: ``(n,)`` torques for joints ``q`` (n,) with limits
    ``lower``, ``upper`` (n,): ``+|T|`` near the lower limit, ``-|T|`` near the upper one,
    ``|T| = force_magnitude(distance to the limit, gain, 0, margin)`` (rad, moment)."""
    q, lo, hi = (np.asarray(a, dtype=np.float64) for a in (q, lower, upper))
    down = force_magnitude(q - lo, gain, 0.0, margin)
    up = force_magnitude(hi - q, gain, 0.0, margin)
    return np.asarray(np.where(q - lo <= hi - q, down, -up))


@nb.njit(cache=True)
def joint_limit_torque_nb(q, lower, upper, margin, gain, out):  # pragma: no cover
    """:func:`joint_limit_torque` into ``out``; returns whether any torque is not zero."""
    active = False
    for j in range(q.shape[0]):
        d_lo, d_hi = q[j] - lower[j], upper[j] - q[j]
        if d_lo <= d_hi:
            out[j] = force_magnitude_nb(d_lo, gain, 0.0, margin)
        else:
            out[j] = -force_magnitude_nb(d_hi, gain, 0.0, margin)
        if out[j] != 0.0:
            active = True
    return active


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


def kernel_fields(fields: Sequence[FieldConfig], links: ArrayLike) -> tuple:
    """The protected links for the compiled step loop and :func:`field_force_nb`, one
    entry per field: ``(link (F,) int64 (the robot link's index, or STREAM_LINK), p1 (F,
    3), p2 (F, 3) (the foci in the link's frame), kf, kp, er (F,), speed_mode (F,) bool
    (Er scaled by the speed of P1, eq. 5), er_floor, v_max (F,), transfer (F,) int64
    (:data:`ff3d.planning.stream.TRANSFER`))``."""
    n = len(fields)

    def col(values: list, dtype: type = np.float64) -> np.ndarray:
        return np.array(values, dtype=dtype).reshape(n)

    return (
        np.asarray(links, dtype=np.int64).reshape(n),
        np.array([f.p1 for f in fields], dtype=np.float64).reshape(n, 3),
        np.array([f.p2 for f in fields], dtype=np.float64).reshape(n, 3),
        col([f.kf for f in fields]),
        col([f.kp for f in fields]),
        col([f.er for f in fields]),
        col([f.er_mode == "speed" for f in fields], np.bool_),
        col([f.er_floor for f in fields]),
        col([f.v_max_mps for f in fields]),
        col([TRANSFER[f.transfer] for f in fields], np.int64),
    )


@nb.njit(cache=True, inline="always")
def field_foci_nb(link, p1, p2, f, Ts, T_nozzle, spot, spot_margin, P1, P2):  # pragma: no cover
    """The world foci of field ``f`` into ``P1``, ``P2`` (``link``, ``p1``, ``p2`` of
    :func:`kernel_fields`): a robot link's from its pose in ``Ts`` (FK); the stream's
    from the nozzle pose ``T_nozzle`` to ``spot_margin`` short of the spot."""
    i = link[f]
    if i == STREAM_LINK:
        for a in range(3):
            P1[a] = T_nozzle[a, 3]
            P2[a] = spot[a] - spot_margin * T_nozzle[a, 2]
    else:
        for r in range(3):
            P1[r] = (
                Ts[i, r, 0] * p1[f, 0]
                + Ts[i, r, 1] * p1[f, 1]
                + Ts[i, r, 2] * p1[f, 2]
                + Ts[i, r, 3]
            )
            P2[r] = (
                Ts[i, r, 0] * p2[f, 0]
                + Ts[i, r, 1] * p2[f, 1]
                + Ts[i, r, 2] * p2[f, 2]
                + Ts[i, r, 3]
            )


@nb.njit(cache=True, inline="always")
def field_force_nb(
    P1, P2, law, prev_P1, has_prev, dt, on, obstacles, hints, f, stack, work, point, force
):  # pragma: no cover - compiled
    """The field of one protected link with world foci P1, P2 and the force law ``law`` =
    ``(kf, kp, er, speed_mode, er_floor, v_max)`` (row ``f`` of :func:`kernel_fields`).

    The smallest-Cx obstacle point goes into ``point`` (:func:`ff3d.geometry.focal.
    min_focal_sum_work_nb` over ``obstacles`` with the int64 scratch ``stack`` and the
    float64 ``work`` (:meth:`ff3d.geometry.bvh.ObstacleSet.work`), warm-started by
    ``hints[f]`` = the (obstacle, triangle) of the link's last query, then updated).
    Er is fixed, or scaled by the speed of P1 since ``prev_P1[f]`` over ``dt`` (eq. 5;
    speed 0 without ``has_prev``). The eq. 8 force (the corrected eq. 7's magnitude,
    from the point towards P1) goes into ``force``, zero when ``on`` is False. Returns
    ``(cx, er, obstacle, pushes)``: ``pushes`` when the force is not zero.
    """
    kf, kp, er, speed_mode, er_floor, v_max = law
    L = math.sqrt((P2[0] - P1[0]) ** 2 + (P2[1] - P1[1]) ** 2 + (P2[2] - P1[2]) ** 2)
    val, o, t = min_focal_sum_work_nb(
        P1, P2, obstacles, hints[f, 0], hints[f, 1], stack, work, point
    )
    hints[f, 0] = o
    hints[f, 1] = t
    cx = val / L
    if speed_mode:
        v = 0.0
        if has_prev:
            dx, dy, dz = P1[0] - prev_P1[f, 0], P1[1] - prev_P1[f, 1], P1[2] - prev_P1[f, 2]
            v = math.sqrt(dx**2 + dy**2 + dz**2) / dt
        er = max(er_floor, min(1.0, v / v_max))
    mag = 0.0
    if on and o >= 0:
        mag = force_magnitude_nb(cx, kf, kp, er)
    force[0] = force[1] = force[2] = 0.0
    pushes = False
    if mag > 0.0:
        dx, dy, dz = P1[0] - point[0], P1[1] - point[1], P1[2] - point[2]
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dn > 0.0:
            force[0], force[1], force[2] = mag * dx / dn, mag * dy / dn, mag * dz / dn
            pushes = True
    return cx, er, o, pushes
