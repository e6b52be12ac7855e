"""Stream-link dynamics: repulsive moments about the spot, the restoring spring and the
orientation update (paper eqs 9-14 and 18, corrected as METHOD.md says).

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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike

from ff3d import transforms as tf
from ff3d.transforms import FloatArray

TRANSFER = {"direct": 0, "perpendicular": 1, "none": 2}
MOMENT_MODE = {"switch": 0, "sum": 1}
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
def cross_nb(a, b, out):  # pragma: no cover - compiled
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@nb.njit(cache=True)
def transferred_force_nb(F, transfer, P1, P2, out):  # pragma: no cover - compiled
    if transfer == 2:
        out[0] = out[1] = out[2] = 0.0
        return
    out[0], out[1], out[2] = F[0], F[1], F[2]
    if transfer == 1:
        ux, uy, uz = P2[0] - P1[0], P2[1] - P1[1], P2[2] - P1[2]
        n = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / n, uy / n, uz / n
        d = F[0] * ux + F[1] * uy + F[2] * uz
        out[0] -= d * ux
        out[1] -= d * uy
        out[2] -= d * uz
