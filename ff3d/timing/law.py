"""The time law: how fast to run along a planned path (:class:`~ff3d.timing.path.JointPath`).

The path parameter is the planned time ``tau``, so a path speed ``sd = dtau/dt`` of 1 is
the planned motion and the spot's speed is the planned one times ``sd``. The law:

- along a spray stroke (the spray on), ``sd <= speed_scale`` (the coat asks for the
  planned spot speed) and as close to it as the limits allow;
- elsewhere (air moves: turn-arounds, transits) as fast as the limits allow;
- every joint within its velocity and acceleration limit
  (:class:`~ff3d.kinematics.profile.JointLimits`), at rest at both ends.

It is TOPP-RA (``toppra``: path-constrained time-optimal parameterisation, Pham & Pham
2018) with the stroke's speed cap as one more bound on ``sd²``. TOPP-RA's cost is a
small LP per grid point, in Python: about 35 µs a point. Most samples of a long plan lie
on strokes the arm can run at the planned speed with a margin to every limit: there
``sd`` is the cap and the path acceleration 0, which is what TOPP-RA would answer, so
those stretches are kept as they are and TOPP-RA runs only on the rest (air moves,
slow spots, the ends), each stretch widened until its ends can join the planned speed.

Limits hold at every sample: the law keeps a margin (``margin``), then checks its own
samples by finite differences (:func:`ff3d.timing.result.limit_violations`) and, where
one breaks a limit (the spline's curvature between grid points), tightens the limits
there and solves that stretch again.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np
import toppra
from numpy.typing import NDArray
from toppra.constraint import DiscretizationType, LinearConstraint
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

from ff3d.errors import TimingError
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.profile import JointLimits
from ff3d.timing.path import JointPath
from ff3d.timing.result import LimitedSpan, TimedTrajectory, limit_violations

#: The law keeps to this fraction of each limit at the grid points at first.
MARGIN = 0.99
#: A stretch solved by TOPP-RA starts this many samples before the first one that cannot
#: run at the cap (and ends as many after the last), doubled while its ends cannot join.
PAD_STEPS = 8
#: Rounds of tightening where a finite difference still breaks a limit.
MAX_ROUNDS = 8


class _SubPath(toppra.interpolator.AbstractGeometricPath):
    """A stretch ``[lo, hi]`` of the whole path's spline, as TOPP-RA asks for a path."""

    def __init__(self, path: JointPath, lo: float, hi: float):
        self._path, self._interval = path, np.array([lo, hi])

    def __call__(self, ss, order=0):  # type: ignore[no-untyped-def]
        return self._path(ss, order)

    @property
    def dof(self) -> int:
        return int(self._path.joints.shape[1])

    @property
    def path_interval(self):  # type: ignore[no-untyped-def]
        return self._interval


class _SpeedBound(LinearConstraint):
    """``0 <= sd² <= xmax`` per grid point (the stroke's cap and every joint's velocity)."""

    def __init__(self, xmax: FloatArray):
        super().__init__()
        self._xmax = xmax

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):  # type: ignore[no-untyped-def]
        xbound = np.stack([np.zeros(len(self._xmax)), self._xmax], axis=1)
        return None, None, None, None, None, None, xbound


class _AccelerationBound(LinearConstraint):
    """``|q' u + q'' x| <= a`` per joint at both ends of every interval (TOPP-RA's
    interpolation scheme), ``a`` scaled per grid point by ``tight``."""

    def __init__(self, d1: FloatArray, d2: FloatArray, amax: FloatArray, tight: FloatArray):
        super().__init__()
        self.discretization_type = DiscretizationType.Interpolation
        self.identical = True
        self._a = d1 / tight[:, None]
        self._b = d2 / tight[:, None]
        self._amax = amax

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):  # type: ignore[no-untyped-def]
        n = self._a.shape[1]
        F = np.vstack([np.eye(n), -np.eye(n)])
        g = np.concatenate([self._amax, self._amax])
        return canlinear_colloc_to_interpolate(
            self._a, self._b, np.zeros_like(self._a), F, g, None, None, gridpoints, identical=True
        )


@dataclass
class _Problem:
    """The path's derivatives at the samples, the cap on ``sd`` (inf off the strokes)
    and the limits."""

    path: JointPath
    d1: FloatArray
    d2: FloatArray
    cap: FloatArray
    limits: JointLimits

    def xmax(self, tight: FloatArray) -> FloatArray:
        """(T,) the largest ``sd²`` at each sample: the cap's and every joint's velocity's."""
        with np.errstate(divide="ignore"):
            v_sd = np.min(self.limits.velocity[None, :] * tight[:, None] / np.abs(self.d1), axis=1)
        return np.minimum(self.cap, v_sd) ** 2

    def free(self, tight: FloatArray) -> NDArray[np.bool_]:
        """(T,) samples that run at the cap with no path acceleration, every limit kept."""
        c = np.where(np.isfinite(self.cap), self.cap, 0.0)[:, None]
        ok = np.all(np.abs(self.d1) * c <= self.limits.velocity * tight[:, None], axis=1)
        ok &= np.all(np.abs(self.d2) * c**2 <= self.limits.acceleration * tight[:, None], axis=1)
        ok &= np.isfinite(self.cap)
        ok[0] = ok[-1] = False  # at rest at both ends
        return ok


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b) - 1) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def _stretches(busy: NDArray[np.bool_], pad: int) -> list[tuple[int, int]]:
    """Runs of ``busy`` samples widened by ``pad`` each side, merged where they touch."""
    out: list[tuple[int, int]] = []
    for a, b in _runs(busy):
        a, b = max(0, a - pad), min(len(busy) - 1, b + pad)
        if out and a <= out[-1][1] + 1:
            out[-1] = (out[-1][0], max(b, out[-1][1]))
        else:
            out.append((a, b))
    return out


def _solve_stretch(
    pb: _Problem, a: int, b: int, xmax: FloatArray, tight: FloatArray
) -> tuple[FloatArray, FloatArray] | None:
    """TOPP-RA on samples a..b: ``(x (b-a+1,), u (b-a,))``, or None where no solution
    starts and ends as it must (at rest at the path's ends, at the cap elsewhere)."""
    tau = pb.path.tau
    T = len(tau)
    sl = slice(a, b + 1)
    cons = [
        _SpeedBound(xmax[sl]),
        _AccelerationBound(pb.d1[sl], pb.d2[sl], pb.limits.acceleration, tight[sl]),
    ]
    algo = toppra.algorithm.TOPPRA(
        cons, _SubPath(pb.path, tau[a], tau[b]), gridpoints=tau[sl], solver_wrapper="seidel"
    )
    sd0 = 0.0 if a == 0 else float(pb.cap[a])
    sd1 = 0.0 if b == T - 1 else float(pb.cap[b])
    _, sd, _ = algo.compute_parameterization(sd0, sd1)
    if sd is None or not np.all(np.isfinite(sd)):
        return None
    x = np.maximum(np.asarray(sd, dtype=np.float64), 0.0) ** 2
    u = np.diff(x) / (2.0 * np.diff(tau[sl]))  # the path acceleration TOPP-RA's x imply
    return x, u


def _solve(pb: _Problem, tight: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``x = sd²`` (T,) and ``u`` (T-1,) over the whole path (the module docstring)."""
    T = len(pb.path.tau)
    xmax = pb.xmax(tight)
    free = pb.free(tight)
    x = np.where(free, pb.cap**2, np.nan)
    u = np.zeros(T - 1)
    todo = _stretches(~free, PAD_STEPS)
    i = 0
    while i < len(todo):
        a, b = todo[i]
        grow = PAD_STEPS
        while (res := _solve_stretch(pb, a, b, xmax, tight)) is None:
            if a == 0 and b == T - 1:
                raise TimingError(
                    "no time law keeps every joint within its limits along this path "
                    f"(samples {a}..{b}): the limits leave no admissible speed"
                )
            a, b, grow = max(0, a - grow), min(T - 1, b + grow), 2 * grow
            while i > 0 and todo[i - 1][1] + 1 >= a:  # swallow the stretch before
                a = min(a, todo.pop(i - 1)[0])
                i -= 1
            while i + 1 < len(todo) and todo[i + 1][0] <= b + 1:  # and the one after
                b = max(b, todo.pop(i + 1)[1])
        todo[i] = (a, b)
        x[a : b + 1], u[a:b] = res
        i += 1
    return x, u


def _times(tau: FloatArray, x: FloatArray) -> FloatArray:
    sd = np.sqrt(np.maximum(x, 0.0))
    step = np.diff(tau)
    dt = 2.0 * step / (sd[:-1] + sd[1:])  # constant path acceleration over each interval
    if not np.all(np.isfinite(dt)):
        k = int(np.flatnonzero(~np.isfinite(dt))[0])
        raise TimingError(f"the time law stops the path between samples {k} and {k + 1}")
    return np.concatenate([[0.0], np.cumsum(dt)])


def stroke_samples(spray_on: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(T,) samples on a spray stroke: the spray is on from k to k+1 or from k-1 to k."""
    on = np.asarray(spray_on, dtype=bool).copy()
    on[1:] |= np.asarray(spray_on, dtype=bool)[:-1]
    return on


def time_path(
    path: JointPath,
    spray_on: NDArray[np.bool_],
    limits: JointLimits,
    *,
    planned_speed_mps: FloatArray | None = None,
    margin: float = MARGIN,
) -> TimedTrajectory:
    """The time law on a path (module docstring).

    Args:
        path: the planned joints and their planned times (T samples).
        spray_on: (T,) the spray on from sample k to k+1.
        limits: the joints' limits, already scaled by their ``speed_scale`` (the
            strokes' cap is ``speed_scale`` times the planned speed).
        planned_speed_mps: (T-1,) the planned spot speed of each interval, for the
            limited spans' speeds (None: reported as fractions of the planned speed, 1).
        margin: the fraction of each limit kept at the grid points at first.

    Raises:
        TimingError: limits that leave the path no admissible speed.
    """
    t0 = _time.perf_counter()
    tau, T = path.tau, path.n_steps
    spray = np.asarray(spray_on, dtype=bool).reshape(-1)
    if spray.shape != (T,):
        raise TimingError(f"spray_on: expected {T} booleans, got {spray.shape}")
    cap = np.where(stroke_samples(spray), limits.speed_scale, math.inf)
    pb = _Problem(path, path(tau, 1), path(tau, 2), cap, limits)
    x, u, t = _solve_within_limits(pb, path, limits, margin)
    sd = np.sqrt(np.maximum(x, 0.0))
    u_at = np.append(u, u[-1:])  # each sample's: the interval from it (the last: before it)
    timed = TimedTrajectory(
        tau=tau.copy(),
        time=t,
        joints=path.joints.copy(),
        velocities=pb.d1 * sd[:, None],
        accelerations=pb.d2 * (sd**2)[:, None] + pb.d1 * u_at[:, None],
        spray_on=spray.copy(),
        limits=limits,
        planned_duration_s=float(tau[-1] - tau[0]),
    )
    timed.limited_spans = limited_spans(timed, pb, planned_speed_mps)
    timed.compute_time_s = _time.perf_counter() - t0
    return timed


def _solve_within_limits(
    pb: _Problem, path: JointPath, limits: JointLimits, margin: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The speed profile ``x`` (squared path speeds), its path accelerations ``u`` and
    the times ``t``, solved again with the limits tightened around every sample the
    exact recomputation finds over a limit (at most :data:`MAX_ROUNDS` times).

    Raises:
        TimingError: a limit still exceeded after the last round.
    """
    tau, T = path.tau, path.n_steps
    tight = np.full(T, float(margin))
    for _ in range(MAX_ROUNDS):
        x, u = _solve(pb, tight)
        t = _times(tau, x)
        bad = limit_violations(t, path.joints, limits)
        if not bad:
            return x, u, t
        for v in bad:  # tighten around each sample involved, by how far it is over
            k = v["step"]
            lo, hi = max(0, k - 2), min(T, k + 3)
            tight[lo:hi] = np.minimum(tight[lo:hi], tight[lo:hi] * 0.98 * v["limit"] / v["value"])
    v = bad[0]
    raise TimingError(
        f"the time law could not keep {v['joint']}'s {v['kind']} limit at sample "
        f"{v['step']} ({v['value']:.4g} > {v['limit']:.4g})"
    )


def limited_spans(
    timed: TimedTrajectory, pb: _Problem, planned_speed_mps: FloatArray | None
) -> list[LimitedSpan]:
    """The stretches of each stroke where the spot ran slower than its (scaled) planned
    speed, with what held it back."""
    T = timed.n_steps
    ratio = np.diff(timed.tau) / np.diff(timed.time)  # the mean sd of each interval
    s = timed.limits.speed_scale
    slow = timed.spray_on[:-1] & (ratio < s * (1.0 - 1e-6))
    planned = np.ones(T - 1) if planned_speed_mps is None else np.asarray(planned_speed_mps)
    stroke_id = (
        np.cumsum(np.diff(np.concatenate([[False], timed.spray_on[:-1]]).astype(int)) == 1) - 1
    )
    out = []
    for a, b in _runs(slow):
        k = a + int(np.argmin(ratio[a : b + 1]))
        out.append(
            LimitedSpan(
                stroke=int(stroke_id[a]),
                first_step=a,
                last_step=b + 1,
                start_s=float(timed.time[a]),
                end_s=float(timed.time[b + 1]),
                planned_speed_mps=float(np.mean(planned[a : b + 1]) * s),
                min_speed_mps=float(np.min(planned[a : b + 1] * ratio[a : b + 1])),
                mean_speed_mps=float(
                    np.sum(planned[a : b + 1] * np.diff(timed.tau)[a : b + 1])
                    / (timed.time[b + 1] - timed.time[a])
                ),
                cause=_cause(timed, pb, k, a, b + 1),
            )
        )
    return out


def _cause(timed: TimedTrajectory, pb: _Problem, k: int, a: int, b: int) -> str:
    """What held a slow span back: the rest at either end, or the joint limit nearest to
    binding at its slowest interval k."""
    if a == 0:
        return "start at rest"
    if b == timed.n_steps - 1:
        return "end at rest"
    names = timed.limits.names or tuple(f"joint {i + 1}" for i in range(timed.joints.shape[1]))
    vr = np.abs(timed.velocities[k]) / timed.limits.velocity
    ar = np.abs(timed.accelerations[k]) / timed.limits.acceleration
    j_v, j_a = int(np.argmax(vr)), int(np.argmax(ar))
    return f"{names[j_v]} velocity" if vr[j_v] >= ar[j_a] else f"{names[j_a]} acceleration"


__all__ = ["MARGIN", "PAD_STEPS", "limited_spans", "stroke_samples", "time_path"]
