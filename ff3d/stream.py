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

The step loop runs the compiled twins: :func:`add_repulsive_moment_nb` per link,
:func:`select_moment_nb` and :func:`update_orientation_nb`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d import transforms as tf
from ff3d.transforms import FloatArray, so3_exp_nb, so3_log_nb

TRANSFER = {"direct": 0, "perpendicular": 1, "none": 2}
MOMENT_MODE = {"switch": 0, "sum": 1}
_PERPENDICULAR = TRANSFER["perpendicular"]
_NONE = TRANSFER["none"]
_SUM = MOMENT_MODE["sum"]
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
    """Eq. 14: the moment that acts and which branch it came from."""
    if mode == "sum":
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
    force turns the stream (False for ``"none"``, and ``M`` is left alone)."""
    if transfer == _NONE:
        return False
    Ft = np.empty(3)
    transferred_force_nb(F, transfer, P1, P2, Ft)
    rx, ry, rz = nozzle[0] - spot[0], nozzle[1] - spot[1], nozzle[2] - spot[2]
    M[0] += ry * Ft[2] - rz * Ft[1]
    M[1] += rz * Ft[0] - rx * Ft[2]
    M[2] += rx * Ft[1] - ry * Ft[0]
    return True


@nb.njit(cache=True, inline="always")
def select_moment_nb(M_rep, any_force, R_planned, R, ksp, mode, M):  # pragma: no cover
    """Eq. 14 with the corrected spring (eq. 13, ``Ksp log(R_planned R^T)``): the moment
    that acts into ``M``; returns its branch. ``mode`` is a :data:`MOMENT_MODE` code."""
    lg = so3_log_nb(R_planned @ R.T)
    if mode == _SUM:
        for a in range(3):
            M[a] = M_rep[a] + ksp * lg[a]
        return BRANCH_SUM
    if any_force:
        M[:] = M_rep
        return BRANCH_REPULSIVE
    for a in range(3):
        M[a] = ksp * lg[a]
    return BRANCH_SPRING


@nb.njit(cache=True, inline="always")
def update_orientation_nb(R, M, km, dt, dR_plan):  # pragma: no cover - compiled
    """:func:`update_orientation` (eq. 18 on SO(3)): ``exp(Km 0.5 M dt^2) dR_plan R``."""
    w = np.empty(3)
    for a in range(3):
        w[a] = km * 0.5 * M[a] * dt * dt
    return so3_exp_nb(w) @ (dR_plan @ R)
