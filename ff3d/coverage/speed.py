"""The spot speed that evens the coat out (``planner.coat_speed``): a speed along the path,
solved from the plan's own coat by least squares and smoothed, for the planner to
re-plan with.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.coverage.coat import Coat
from ff3d.coverage.deposit import deposit_pairs
from ff3d.geometry.transforms import FloatArray

#: The speed control re-plans this many times (docs/coverage.md: a third changes the
#: share within tolerance by less than 0.1 %).
COAT_SPEED_ITERATIONS = 2

#: The speed control's smoothing: the weight of the speed's change from step to step
#: against the film's error over the region (a fraction of its area times target²).
COAT_SPEED_SMOOTHING = 0.002

#: The speed's knots along a pass, this many spray widths apart (linear between): the
#: film is the footprint swept along the pass, so a speed that changes over less than
#: a tenth of the width lays nothing the smoothing would keep.
KNOT_WIDTHS = 0.1

#: The active-set solver stops after this many iterations (each one sparse solve).
ACTIVE_SET_MAX_ITER = 50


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
    up for the coat this plan (steps at ``s`` (T,)) laid: :func:`coat_speed_fractions`
    integrated from 0 (``s' = s + speed f(s) dt``) to the path's ``length``."""
    new = coat_speed_fractions(coat, s, spray_on, speed, dt, lo, hi)
    return integrate_speed(s, new, speed, dt, length)


def coat_speed_fractions(
    coat: Coat,
    s: FloatArray,
    spray_on: NDArray[np.bool_],
    speed: float,
    dt: float,
    lo: float,
    hi: float,
    *,
    max_iter: int | None = None,
    background_um: FloatArray | None = None,
) -> FloatArray:
    """Each step's new spot speed ``(T,)`` as a fraction of ``speed`` that makes up for
    the coat this plan (steps at ``s`` (T,)) laid (``max_iter``: the active-set solver's
    iterations at most; None: :data:`ACTIVE_SET_MAX_ITER`; ``background_um`` (V,): film
    other plans laid on the map already, the target less it being what this one must
    lay).

    A step's film is proportional to the time it spends per metre of path, ``g = 1/f``
    (``f`` its speed as a fraction of ``speed``): with ``A[v, k]`` step k's film at the
    region's vertex v per unit of ``g_k`` (this plan's film over its ``g``), the
    spraying steps' ``g`` minimise ``Σ_v w_v (Σ_k A[v, k] g_k − target)² + λ Σ_k
    (g_k+1 − g_k)²`` (``w_v`` the vertex's area in the region, λ
    :data:`COAT_SPEED_SMOOTHING` × Σw × target², the second sum within each pass) with
    ``1/hi <= g <= 1/lo``, ``g`` linear between knots :data:`KNOT_WIDTHS` spray widths
    apart along each pass (:func:`_knots`): a box-bounded least-squares problem in the
    knots, solved exactly on its normal equations (:func:`box_least_squares`). The
    spray-off steps keep their speed."""
    from scipy.sparse import csc_matrix

    f = _speed_fractions(s, speed, dt)
    system = _film_system(coat, spray_on, f)
    if system is None:
        return f
    A, free, _, w = system
    target = coat.spray.target_dry_um
    lam = COAT_SPEED_SMOOTHING * float(coat.surface.weight.sum()) * target**2
    step = max(1, round(KNOT_WIDTHS * coat.spray.width_m / (speed * dt)))
    B, D = _knots(free, step)
    AB = (A @ B).tocsc()
    H = csc_matrix(AB.T @ AB + lam * (D.T @ D))
    want = np.full(len(w), target)
    if background_um is not None:
        want = target - np.asarray(background_um)[coat.surface.in_region]
    r = np.asarray(AB.T @ (want * w)).ravel()
    c = box_least_squares(H, r, 1.0 / hi, 1.0 / lo, max_iter=max_iter or ACTIVE_SET_MAX_ITER)
    new = f.copy()
    new[free] = 1.0 / np.clip(B @ c, 1.0 / hi, 1.0 / lo)
    return new


def _knots(free: NDArray[np.bool_], step: int) -> tuple[Any, Any]:
    """``(B, D)``: the free steps' ``g`` from the knots' (``B`` (F, K): linear between
    knots ``step`` steps apart along each run of free steps, one at each run's ends), and
    one row ``(c_i+1 − c_i) / √n_i`` per pair of neighbouring knots ``n_i`` steps apart
    (``Σ (D c)² = Σ_k (g_k+1 − g_k)²`` within the runs, exactly)."""
    from scipy.sparse import coo_matrix

    F = int(free.sum())
    pair = _runs(free)[np.flatnonzero(free)[:-1]] if F > 1 else np.zeros(0, dtype=bool)
    cuts = np.flatnonzero(~pair) + 1  # where a new run of free columns starts
    b_rows, b_cols, b_vals, d_cols, d_vals = [], [], [], [], []
    k0 = 0
    for a, b in zip(np.r_[0, cuts], np.r_[cuts - 1, F - 1]):
        n = int(b - a)
        knots = np.unique(np.r_[np.arange(0, n, step), n])
        j = np.arange(n + 1)
        if len(knots) == 1:  # a run of one step: its own knot
            b_rows.append(a + j)
            b_cols.append(np.full(1, k0))
            b_vals.append(np.ones(1))
        else:
            i = np.clip(np.searchsorted(knots, j, side="right") - 1, 0, len(knots) - 2)
            t = (j - knots[i]) / (knots[i + 1] - knots[i])
            b_rows += [a + j, a + j]
            b_cols += [k0 + i, k0 + i + 1]
            b_vals += [1.0 - t, t]
            gap = np.sqrt(np.diff(knots).astype(float))
            d_cols.append(np.stack([k0 + np.arange(len(gap)), k0 + np.arange(1, len(gap) + 1)], axis=1))  # fmt: skip
            d_vals.append(np.stack([-1.0 / gap, 1.0 / gap], axis=1))
        k0 += len(knots)
    B = coo_matrix((np.concatenate(b_vals), (np.concatenate(b_rows), np.concatenate(b_cols))), shape=(F, k0))  # fmt: skip
    dc = np.concatenate(d_cols) if d_cols else np.zeros((0, 2), dtype=np.int64)
    dv = np.concatenate(d_vals) if d_vals else np.zeros((0, 2))
    rows = np.repeat(np.arange(len(dc)), 2)
    D = coo_matrix((dv.ravel(), (rows, dc.ravel())), shape=(len(dc), k0))
    return B.tocsr(), D.tocsr()


def box_least_squares(H: Any, r: FloatArray, lo: float, hi: float, *, max_iter: int = 50) -> FloatArray:  # fmt: skip
    """``argmin ½ cᵀ H c − rᵀ c`` subject to ``lo <= c <= hi`` (``H`` (n, n) sparse,
    symmetric positive definite): the primal-dual active-set method (each iteration one
    sparse solve on the free unknowns; it stops when the active sets repeat, the exact
    optimum, or after ``max_iter``, the last iterate clipped to the bounds)."""
    from scipy.sparse.linalg import splu

    n = len(r)
    H = H.tocsc()
    ridge = 1e-12 * float(np.abs(H.diagonal()).max() or 1.0)
    rho = np.maximum(H.diagonal(), ridge)
    c = np.zeros(n)
    mu = np.zeros(n)
    active: tuple[Any, Any] | None = None
    for _ in range(max_iter):
        up = c + mu / rho > hi
        down = c + mu / rho < lo
        if active is not None and np.array_equal(up, active[0]) and np.array_equal(down, active[1]):
            break
        active = (up, down)
        fixed = up | down
        c = np.where(up, hi, np.where(down, lo, 0.0))
        F = np.flatnonzero(~fixed)
        if len(F):
            HF = H[F][:, F] + ridge * _eye(len(F))
            # a symmetric ordering (minimum degree on H): H is symmetric positive definite
            lu = splu(HF.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            c[F] = lu.solve(r[F] - H[F] @ c)
        mu = np.where(fixed, r - H @ c, 0.0)
    return np.asarray(np.clip(c, lo, hi))


def _eye(n: int) -> Any:
    from scipy.sparse import identity

    return identity(n, format="csc")


def _speed_fractions(s: FloatArray, speed: float, dt: float) -> FloatArray:
    """Each step's spot speed as a fraction of ``speed`` (the last one's as its previous)."""
    T = len(s)
    f = np.ones(T)
    if T > 1:
        f[:-1] = np.diff(s) / (speed * dt)
        f[-1] = f[-2]
    return f


def _film_system(
    coat: Coat, spray_on: NDArray[np.bool_], f: FloatArray
) -> tuple[Any, NDArray[np.bool_], NDArray[np.int64], FloatArray] | None:
    """``(A, free, col, w)``: the film at the region's vertices per unit of each spraying
    step's ``g`` (rows weighted by the square root of the vertex's area ``w``), which steps
    are free (spraying and laying film), and each step's column; None when none is free."""
    from scipy.sparse import coo_matrix

    T = len(f)
    surf = coat.surface
    smp, vtx, film = deposit_pairs(surf, coat.spray, coat.stream_length_m, coat.samples)
    rows = np.cumsum(surf.in_region) - 1
    keep = surf.in_region[vtx]
    step = coat.samples.step[smp[keep]]
    on = np.asarray(spray_on, dtype=bool)
    free = on & (np.bincount(step, minlength=T)[:T] > 0)
    if not free.any():
        return None
    col = np.cumsum(free) - 1
    w = np.sqrt(surf.weight[surf.in_region])
    A = coo_matrix(
        (film[keep] * 1e6 * f[step] * w[rows[vtx[keep]]], (rows[vtx[keep]], col[step])),
        shape=(int(surf.in_region.sum()), int(free.sum())),
    ).tocsr()
    return A, free, col, w


def integrate_speed(
    s: FloatArray, f: FloatArray, speed: float, dt: float, length: float
) -> FloatArray:
    """The arc lengths of steps ``dt`` apart at the speed ``speed f`` (``f`` given at the
    arc lengths ``s``), from 0 to the path's ``length``."""
    out = [0.0]
    while True:
        nxt = out[-1] + speed * dt * float(np.interp(out[-1], s, f))
        if nxt > length + 1e-9:
            return np.array(out)
        out.append(nxt)


__all__ = [
    "ACTIVE_SET_MAX_ITER",
    "COAT_SPEED_ITERATIONS",
    "COAT_SPEED_SMOOTHING",
    "KNOT_WIDTHS",
    "box_least_squares",
    "coat_speed_fractions",
    "coat_speed_schedule",
    "integrate_speed",
]
