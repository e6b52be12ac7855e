"""The fewest stations that reach every target point: a set cover of the target points by
the candidate bases, solved exactly as an integer program with HiGHS (``highspy``)::

    minimise  sum_b (1 + eps (1 - score_b)) y_b
    such that sum_{b reaches t} y_b >= 1   for every target t some base reaches
              y_b in {0, 1}

(``eps`` = 1 / (2 C): among the covers with the fewest bases, the best scored). Its LP
relaxation (y_b in [0, 1], cost 1 each) is the reported lower bound on the count; past
the time limit the integer program's best cover or the greedy one (each next the base
that reaches most of what is left; within ln(n) of the optimum), whichever is smaller.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ff3d.geometry.transforms import FloatArray


@dataclass(frozen=True)
class SetCover:
    """The stations chosen.

    Attributes:
        chosen: the candidate bases (indices), in the order found.
        lp_bound: the LP relaxation's optimum (a lower bound on the count).
        lower_bound: ``ceil(lp_bound)``: no cover has fewer bases.
        method: ``integer program`` (optimal), ``integer program, time limit`` (its best
            cover when time ran out) or ``greedy, time limit``.
        optimal: the count is proven the least.
        solve_time_s: the LP and the integer program (or greedy) together.
    """

    chosen: tuple[int, ...]
    lp_bound: float
    lower_bound: int
    method: str
    optimal: bool
    solve_time_s: float

    @property
    def count(self) -> int:
        return len(self.chosen)

    @property
    def gap(self) -> float:
        """How far the count is above the LP bound, as a fraction of it."""
        return self.count / self.lp_bound - 1.0 if self.lp_bound > 0 else 0.0


def _model(reach: NDArray[np.bool_], cost: FloatArray, integer: bool) -> highspy.HighsLp:
    C, N = reach.shape
    A = sp.csc_matrix(reach.T.astype(np.float64))  # rows: targets, columns: bases
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = C, N
    lp.col_cost_ = np.asarray(cost, dtype=np.float64)
    lp.col_lower_, lp.col_upper_ = np.zeros(C), np.ones(C)
    lp.row_lower_, lp.row_upper_ = np.ones(N), np.full(N, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_ = A.indptr, A.indices
    lp.a_matrix_.value_ = A.data
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * C
    return lp


def _solve(lp: highspy.HighsLp, time_limit_s: float | None) -> highspy.Highs:
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("threads", 1)
    if time_limit_s is not None:
        h.setOptionValue("time_limit", float(time_limit_s))
    h.passModel(lp)
    h.run()
    return h


def greedy_cover(reach: NDArray[np.bool_]) -> list[int]:
    """The greedy set cover of every target some base reaches: each next the base that
    reaches most of what is still uncovered (the lowest index among equals)."""
    left = reach.any(axis=0).copy()
    out: list[int] = []
    while left.any():
        gain = (reach & left).sum(axis=1)
        b = int(np.argmax(gain))
        out.append(b)
        left &= ~reach[b]
    return out


def solve_set_cover(
    reach: NDArray[np.bool_], score: FloatArray | None = None, *, time_limit_s: float = 30.0
) -> SetCover:
    """The fewest bases (rows of ``reach`` (C, N)) that together reach every target
    (column) some base reaches; ``score`` (C,) breaks ties (higher is better)."""
    t0 = time.perf_counter()
    reach = np.asarray(reach, dtype=bool)
    reach = reach[:, reach.any(axis=0)]
    C, N = reach.shape
    if N == 0:
        return SetCover((), 0.0, 0, "nothing to cover", True, time.perf_counter() - t0)
    lp = _solve(_model(reach, np.ones(C), integer=False), None)
    lp_bound = float(lp.getInfo().objective_function_value)
    w = np.zeros(C) if score is None else np.clip(np.asarray(score, dtype=np.float64), 0, 1)
    h = _solve(_model(reach, 1.0 + (1.0 - w) / (2.0 * C), integer=True), time_limit_s)
    status = h.getModelStatus()
    chosen: list[int] = []
    if status in (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kTimeLimit):
        y = np.asarray(h.getSolution().col_value)
        if len(y) == C:
            chosen = [int(b) for b in np.nonzero(y > 0.5)[0]]
    optimal = status == highspy.HighsModelStatus.kOptimal
    ok = bool(chosen) and bool(reach[chosen].any(axis=0).all())
    method = "integer program" if optimal else "integer program, time limit"
    if not (optimal and ok):
        greedy = greedy_cover(reach)
        if not ok or len(greedy) < len(chosen):
            chosen, method, optimal = greedy, "greedy, time limit", False
    lower = math.ceil(lp_bound - 1e-6)
    return SetCover(tuple(chosen), lp_bound, lower, method, optimal, time.perf_counter() - t0)


__all__ = ["SetCover", "greedy_cover", "solve_set_cover"]
