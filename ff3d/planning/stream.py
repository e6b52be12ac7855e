"""Stream-link dynamics: repulsive moments about the spot, the restoring spring and the
orientation update (paper eqs 9-14 and 18, corrected as docs/method-decisions.md says).

Every protected link's force acts on the robot end of the stream (the nozzle) and turns
the stream about the spot, the virtual spherical joint. With ``r = nozzle - spot``:

- ``transfer = "direct"`` (the stream, the forearm): ``M = r x F`` (eqs 9, 10; F's part
  along the stream would not turn it, so eq. 10's F2' gives the same moment);
- ``transfer = "perpendicular"`` (the upper arm): F's part along the link (towards the
  shoulder) is dropped, the rest carried along the forearm to the wrist: ``M = r x F'``
  (eq. 11);
- ``transfer = "none"``: the field is drawn and reported but turns nothing.

The sign is the one that moves the nozzle *away* from the obstacle (a rotation ``w``
moves the nozzle by ``w x r``, and ``(r x F) x r = |r|^2 F_perp``).

Spring (eq. 13 corrected): ``M_sp = Ksp log(R_planned R^T)``, a torque from the actual
towards the planned orientation. Switch (eq. 14): ``M = M_rep`` while any force acts,
else ``M_sp`` (``moment_mode="switch"``); ``"sum"`` adds them always.

Update (eq. 18 on SO(3)): ``R_next = exp(Km 0.5 M dt^2) dR_plan R``, where ``dR_plan`` is
the planned orientation's own change over the step (identity on flat surfaces), so the
dynamics act on the deviation from the plan and a curved path is tracked without lag.

Past the paper (docs/method-decisions.md, "The damped mode" and "The variable stream"):

- ``moment_mode="damped"``, the paper's "damper factor": the orientation gets an angular
  velocity state ``w`` (world frame, of the deviation from the plan) driven by spring and
  repulsion together and a damping moment ``-Kd w``: ``w' = (dR_plan w + Km dt M) / (1 +
  Km dt Kd)`` (the damping implicit, so stable for any Kd), ``R_next = exp(0.5 (dR_plan w
  + w') dt) dR_plan R``. From rest with Kd = 0 one step is exactly eq. 18's.
- a variable stream length ``l`` in ``[l_min, l_max]``: its stretch ``u = l / l_0 - 1``
  (``l_0`` the nominal length) is one more coordinate beside the orientation's three,
  with the same mass factor Km, mode and damper Kd: pushed by each field as hard as a
  change of length moves that field's foci away from its obstacle (:func:`length_push`),
  times ``l_0`` (the virtual work per unit stretch, so that a force moves the nozzle as
  far along the stream as across it), and pulled back by the spring ``-Ksl u`` (Ksl =
  Ksp returns it at the orientation's rate): :func:`length_force` and
  :func:`update_length`.

The step loop runs the compiled twins: :func:`add_repulsive_moment_nb` per link,
:func:`select_moment_nb`, :func:`update_orientation_into_nb` or
:func:`damped_update_into_nb` (into buffers the loop keeps: no allocation, no BLAS call
per step), :func:`length_push_nb` per link, :func:`length_force_nb` and
:func:`update_length_nb`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d._compile import key_on_sources
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import (
    FloatArray,
    mat3_mul_bt_parts_nb,
    mat3_mul_into_nb,
    mat3_vec_parts_nb,
    so3_exp_into_nb,
    so3_log_parts_nb,
)

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

TRANSFER = {"direct": 0, "perpendicular": 1, "none": 2}
MOMENT_MODE = {"switch": 0, "sum": 1, "damped": 2}
_PERPENDICULAR = TRANSFER["perpendicular"]
_NONE = TRANSFER["none"]
_SWITCH = MOMENT_MODE["switch"]
_SUM = MOMENT_MODE["sum"]
_DAMPED = MOMENT_MODE["damped"]
BRANCH_SPRING = 0
BRANCH_REPULSIVE = 1
BRANCH_SUM = 2
BRANCH_NAMES = ("spring", "repulsive", "sum")


def transferred_force(force: ArrayLike, transfer: str, P1: ArrayLike, P2: ArrayLike) -> FloatArray:
    """The part of a link's force that turns the stream."""
    F = np.asarray(force, dtype=np.float64)
    if transfer == "none":
        return np.zeros(3)
    if transfer == "perpendicular":
        u = np.asarray(P2, dtype=np.float64) - np.asarray(P1, dtype=np.float64)
        u /= np.linalg.norm(u)
        return np.asarray(F - np.dot(F, u) * u)
    return F


def repulsive_moment(nozzle: ArrayLike, spot: ArrayLike, forces: ArrayLike) -> FloatArray:
    """Eq. 12: ``sum_i (nozzle - spot) x F_i'`` for transferred forces ``(n, 3)``."""
    r = np.asarray(nozzle, dtype=np.float64) - np.asarray(spot, dtype=np.float64)
    return np.asarray(np.cross(r, np.asarray(forces, dtype=np.float64).reshape(-1, 3)).sum(axis=0))


def spring_moment(R_planned: ArrayLike, R: ArrayLike, ksp: float) -> FloatArray:
    """Eq. 13 corrected: ``Ksp log(R_planned R^T)`` (world frame rotation vector)."""
    return ksp * tf.so3_log(np.asarray(R_planned) @ np.asarray(R).T)


def select_moment(
    M_rep: ArrayLike, M_sp: ArrayLike, any_force: bool, mode: str = "switch"
) -> tuple[FloatArray, int]:
    """Eq. 14: the moment that acts and which branch it came from (``"damped"`` sums
    like ``"sum"``: its damping acts in :func:`damped_update`)."""
    if mode in ("sum", "damped"):
        return np.asarray(M_rep) + np.asarray(M_sp), BRANCH_SUM
    if any_force:
        return np.asarray(M_rep, dtype=np.float64), BRANCH_REPULSIVE
    return np.asarray(M_sp, dtype=np.float64), BRANCH_SPRING


def update_orientation(
    R: ArrayLike, M: ArrayLike, km: float, dt: float, dR_plan: ArrayLike | None = None
) -> FloatArray:
    """Eq. 18 on SO(3): ``exp(Km 0.5 M dt^2) dR_plan R``."""
    R = np.asarray(R, dtype=np.float64)
    if dR_plan is not None:
        R = np.asarray(dR_plan, dtype=np.float64) @ R
    return tf.so3_exp(km * 0.5 * np.asarray(M) * dt * dt) @ R


def damped_update(
    R: ArrayLike,
    w: ArrayLike,
    M: ArrayLike,
    km: float,
    kd: float,
    dt: float,
    dR_plan: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The damped mode's step: ``(R_next, w_next)`` from the orientation ``R``, its
    angular velocity ``w`` (rad/s, world frame) and the moment ``M``:
    ``w_next = (dR_plan w + Km dt M) / (1 + Km dt Kd)``, ``R_next = exp(0.5 (dR_plan w +
    w_next) dt) dR_plan R``."""
    R = np.asarray(R, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if dR_plan is not None:
        dR = np.asarray(dR_plan, dtype=np.float64)
        R, w = dR @ R, dR @ w
    w_next = (w + km * dt * np.asarray(M, dtype=np.float64)) / (1.0 + km * dt * kd)
    return tf.so3_exp(0.5 * (w + w_next) * dt) @ R, w_next


def length_push(
    force: ArrayLike, P1: ArrayLike, P2: ArrayLike, point: ArrayLike, cx: float,
    direction: ArrayLike, stream: bool,
) -> float:  # fmt: skip
    """A field's push on a variable stream's length (+: longer): its force's magnitude
    times the rate at which a longer stream raises the field's Cx (eq. 6) over Cx's
    steepest rate under a move of the foci, so that a field pushes the length as hard as
    a longer stream would move it away from its obstacle ``point``. For an arm link, whose
    foci move with the nozzle: ``-d . unit(u1 + u2)``, ``u_i = unit(P_i - point)``; for
    the stream, whose nozzle end alone moves and whose ellipsoid grows with it: ``-d . u1
    - Cx`` (never positive: a shorter stream is farther from everything). ``direction``
    is the stream's, nozzle -> spot."""
    mag = float(np.linalg.norm(force))
    d = np.asarray(direction, dtype=np.float64)
    p = np.asarray(point, dtype=np.float64)
    u1 = np.asarray(P1, dtype=np.float64) - p
    u1 = u1 / np.linalg.norm(u1)
    if stream:
        return mag * (-float(u1 @ d) - cx)
    u2 = np.asarray(P2, dtype=np.float64) - p
    n2 = np.linalg.norm(u2)
    g = u1 + (u2 / n2 if n2 > 0 else 0.0)
    n = np.linalg.norm(g)
    return 0.0 if n == 0 else float(-mag * float(g @ d) / n)


def length_force(
    along: float, length: float, nominal: float, ksl: float, any_force: bool,
    mode: str = "switch",
) -> float:  # fmt: skip
    """The generalised force on the stream's stretch ``u = length / nominal - 1``: the
    fields' pushes (:func:`length_push`, summed in ``along``) times ``nominal`` (their
    virtual work per unit stretch) and the spring ``-Ksl u``; switched like eq. 14 in
    ``"switch"`` mode, summed otherwise."""
    spring = ksl * (1.0 - length / nominal)
    if mode == "switch":
        return nominal * along if any_force else spring
    return nominal * along + spring


def update_length(
    length: float, rate: float, force: float, km: float, kd: float, dt: float,
    lo: float, hi: float, nominal: float, mode: str = "switch",
) -> tuple[float, float]:  # fmt: skip
    """The length's step, ``(length_next, rate_next)`` (m; the stretch's rate, 1/s) from
    the generalised force of :func:`length_force`, held in ``[lo, hi]`` (the rate zeroed
    at a bound): the stretch moves as one more coordinate of the orientation, by eq.
    18 (``Km 0.5 F dt^2``, no rate) or in ``"damped"`` mode as :func:`damped_update`."""
    if mode == "damped":
        rate_next = (rate + km * dt * force) / (1.0 + km * dt * kd)
        nxt = length + nominal * 0.5 * (rate + rate_next) * dt
    else:
        rate_next = 0.0
        nxt = length + nominal * km * 0.5 * force * dt * dt
    if nxt <= lo or nxt >= hi:
        return min(hi, max(lo, nxt)), 0.0
    return nxt, rate_next


@nb.njit(cache=True)
def transferred_force_nb(F, transfer, P1, P2, out):  # pragma: no cover - compiled
    """:func:`transferred_force` with ``transfer`` a :data:`TRANSFER` code, into ``out``."""
    if transfer == _NONE:
        out[0] = out[1] = out[2] = 0.0
        return
    out[0], out[1], out[2] = F[0], F[1], F[2]
    if transfer == _PERPENDICULAR:
        ux, uy, uz = P2[0] - P1[0], P2[1] - P1[1], P2[2] - P1[2]
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / n, uy / n, uz / n
        d = F[0] * ux + F[1] * uy + F[2] * uz
        out[0] -= d * ux
        out[1] -= d * uy
        out[2] -= d * uz


@nb.njit(cache=True, inline="always")
def add_repulsive_moment_nb(F, transfer, P1, P2, nozzle, spot, M):  # pragma: no cover
    """Eqs 9-12 for one link's force ``F`` (its foci P1, P2; ``transfer`` a
    :data:`TRANSFER` code): adds ``(nozzle - spot) x F'`` to ``M``. Returns whether the
    force turns the stream (False for ``"none"``, and ``M`` is left alone). The
    arithmetic of :func:`transferred_force_nb`, in registers."""
    if transfer == _NONE:
        return False
    f0, f1, f2 = F[0], F[1], F[2]
    if transfer == _PERPENDICULAR:
        ux, uy, uz = P2[0] - P1[0], P2[1] - P1[1], P2[2] - P1[2]
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / n, uy / n, uz / n
        d = F[0] * ux + F[1] * uy + F[2] * uz
        f0 -= d * ux
        f1 -= d * uy
        f2 -= d * uz
    rx, ry, rz = nozzle[0] - spot[0], nozzle[1] - spot[1], nozzle[2] - spot[2]
    M[0] += ry * f2 - rz * f1
    M[1] += rz * f0 - rx * f2
    M[2] += rx * f1 - ry * f0
    return True


@nb.njit(cache=True, inline="always")
def select_moment_nb(M_rep, any_force, R_planned, R, ksp, mode, M):  # pragma: no cover
    """Eq. 14 with the corrected spring (eq. 13, ``Ksp log(R_planned R^T)``): the moment
    that acts into ``M``; returns its branch. ``mode`` is a :data:`MOMENT_MODE` code
    (damped sums, as sum does). The spring is computed only where it acts."""
    if mode == _SWITCH and any_force:
        M[0], M[1], M[2] = M_rep[0], M_rep[1], M_rep[2]
        return BRANCH_REPULSIVE
    e00, e01, e02, e10, e11, e12, e20, e21, e22 = mat3_mul_bt_parts_nb(R_planned, R)
    lg = so3_log_parts_nb(e00, e01, e02, e10, e11, e12, e20, e21, e22)
    if mode != _SWITCH:
        for a in range(3):
            M[a] = M_rep[a] + ksp * lg[a]
        return BRANCH_SUM
    for a in range(3):
        M[a] = ksp * lg[a]
    return BRANCH_SPRING


@nb.njit(cache=True, inline="always")
def _turn_into(R, x, y, z, dR_plan, tmp, out):  # pragma: no cover - compiled
    """``out = exp([x, y, z]) (dR_plan R)``; ``tmp`` (2, 3, 3) scratch."""
    mat3_mul_into_nb(dR_plan, R, tmp[0])
    so3_exp_into_nb(x, y, z, tmp[1])
    mat3_mul_into_nb(tmp[1], tmp[0], out)


@nb.njit(cache=True, inline="always")
def update_orientation_into_nb(R, M, km, dt, dR_plan, tmp, out):  # pragma: no cover
    """:func:`update_orientation` (eq. 18 on SO(3)), ``exp(Km 0.5 M dt^2) dR_plan R``,
    into ``out`` (3, 3); ``tmp`` (2, 3, 3) scratch."""
    c = km * 0.5
    _turn_into(R, c * M[0] * dt * dt, c * M[1] * dt * dt, c * M[2] * dt * dt, dR_plan, tmp, out)


@nb.njit(cache=True)
def update_orientation_nb(R, M, km, dt, dR_plan):  # pragma: no cover - compiled
    """:func:`update_orientation` (eq. 18 on SO(3)): ``exp(Km 0.5 M dt^2) dR_plan R``."""
    out = np.empty((3, 3))
    update_orientation_into_nb(R, M, km, dt, dR_plan, np.empty((2, 3, 3)), out)
    return out


@nb.njit(cache=True, inline="always")
def damped_update_into_nb(R, w, M, km, kd, dt, dR_plan, tmp, out):  # pragma: no cover
    """:func:`damped_update` into ``out`` (3, 3): ``w`` (3,) becomes ``w_next``; ``tmp``
    (2, 3, 3) scratch."""
    wt0, wt1, wt2 = mat3_vec_parts_nb(dR_plan, w[0], w[1], w[2])
    c = 1.0 / (1.0 + km * dt * kd)
    w[0] = (wt0 + km * dt * M[0]) * c
    w[1] = (wt1 + km * dt * M[1]) * c
    w[2] = (wt2 + km * dt * M[2]) * c
    h0, h1, h2 = 0.5 * (wt0 + w[0]) * dt, 0.5 * (wt1 + w[1]) * dt, 0.5 * (wt2 + w[2]) * dt
    _turn_into(R, h0, h1, h2, dR_plan, tmp, out)


@nb.njit(cache=True)
def damped_update_nb(R, w, M, km, kd, dt, dR_plan):  # pragma: no cover - compiled
    """:func:`damped_update`: returns ``R_next``; ``w`` (3,) becomes ``w_next``."""
    out = np.empty((3, 3))
    damped_update_into_nb(R, w, M, km, kd, dt, dR_plan, np.empty((2, 3, 3)), out)
    return out


@nb.njit(cache=True, inline="always")
def length_push_nb(F, P1, P2, point, cx, R, stream):  # pragma: no cover - compiled
    """:func:`length_push` with the stream direction the z column of ``R``."""
    mag = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])
    u1, u2 = np.empty(3), np.empty(3)
    n1 = math.sqrt((P1[0] - point[0]) ** 2 + (P1[1] - point[1]) ** 2 + (P1[2] - point[2]) ** 2)
    n2 = math.sqrt((P2[0] - point[0]) ** 2 + (P2[1] - point[1]) ** 2 + (P2[2] - point[2]) ** 2)
    for a in range(3):
        u1[a] = (P1[a] - point[a]) / n1
        u2[a] = (P2[a] - point[a]) / n2 if n2 > 0.0 else 0.0
    if stream:
        return mag * (-(u1[0] * R[0, 2] + u1[1] * R[1, 2] + u1[2] * R[2, 2]) - cx)
    g0, g1, g2 = u1[0] + u2[0], u1[1] + u2[1], u1[2] + u2[2]
    n = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if n == 0.0:
        return 0.0
    return -mag * (g0 * R[0, 2] + g1 * R[1, 2] + g2 * R[2, 2]) / n


@nb.njit(cache=True, inline="always")
def length_force_nb(along, length, nominal, ksl, any_force, mode):  # pragma: no cover
    """:func:`length_force` (``mode`` a :data:`MOMENT_MODE` code)."""
    spring = ksl * (1.0 - length / nominal)
    if mode == _SWITCH:
        return nominal * along if any_force else spring
    return nominal * along + spring


@nb.njit(cache=True, inline="always")
def update_length_nb(length, rate, force, km, kd, dt, lo, hi, nominal, mode):  # pragma: no cover
    """:func:`update_length` (``mode`` a :data:`MOMENT_MODE` code)."""
    if mode == _DAMPED:
        rate_next = (rate + km * dt * force) / (1.0 + km * dt * kd)
        nxt = length + nominal * 0.5 * (rate + rate_next) * dt
    else:
        rate_next = 0.0
        nxt = length + nominal * km * 0.5 * force * dt * dt
    if nxt <= lo or nxt >= hi:
        return min(hi, max(lo, nxt)), 0.0
    return nxt, rate_next
