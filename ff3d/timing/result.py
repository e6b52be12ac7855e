"""What the time law gives: :class:`TimedTrajectory` (the samples a controller runs) and
its :class:`LimitedSpan` (where a stroke had to go slower than planned), and the check
of a timed trajectory against its limits by finite differences (:func:`limit_violations`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.errors import TimingError
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.profile import JointLimits

#: A limit counts as kept up to this relative excess (rounding of the finite differences).
LIMIT_REL_TOL = 1e-6


@dataclass(frozen=True)
class LimitedSpan:
    """A stretch of a spray stroke where the spot moved slower than planned.

    Attributes:
        stroke: the stroke's index (0 the first run of sprayed steps).
        first_step, last_step: the samples it spans (inclusive).
        start_s, end_s: its times on the timed trajectory, s.
        planned_speed_mps: the planned spot speed there (times the speed scale), m/s.
        min_speed_mps, mean_speed_mps: the spot speed reached (from the sample times).
        cause: what held it back: ``"start at rest"``, ``"end at rest"`` or
            ``"<joint> velocity"`` / ``"<joint> acceleration"`` (the limit nearest to
            binding at its slowest sample).
    """

    stroke: int
    first_step: int
    last_step: int
    start_s: float
    end_s: float
    planned_speed_mps: float
    min_speed_mps: float
    mean_speed_mps: float
    cause: str

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(eq=False)
class TimedTrajectory:
    """A planned path with the times a controller will run it at (T samples, n joints).

    Attributes:
        tau: (T,) the planned time of each sample, s (its place on the path, the plan's
            step times).
        time: (T,) s, strictly increasing from 0. joints: (T, n) rad (the planned ones).
        velocities: (T, n) rad/s. accelerations: (T, n) rad/s² (the path acceleration
            of the interval from each sample; the last of the interval before it).
        spray_on: (T,) the spray on from sample k to k+1.
        limited_spans: where a stroke went slower than planned.
        limits: the limits it keeps (scaled by ``limits.speed_scale``).
        planned_duration_s: the plan's own duration (fixed dt).
        compute_time_s: how long the time law took.
    """

    tau: FloatArray
    time: FloatArray
    joints: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    spray_on: NDArray[np.bool_]
    limits: JointLimits
    limited_spans: list[LimitedSpan] = field(default_factory=list)
    planned_duration_s: float = 0.0
    compute_time_s: float = 0.0

    @property
    def n_steps(self) -> int:
        return len(self.time)

    @property
    def duration_s(self) -> float:
        return float(self.time[-1] - self.time[0]) if self.n_steps else 0.0

    def to_dict(self) -> dict[str, Any]:
        """The plan file's ``timed`` block (docs/plan-format.md), JSON-safe."""
        return {
            "time": self.time.tolist(),
            "tau": self.tau.tolist(),
            "joints": self.joints.tolist(),
            "velocities": self.velocities.tolist(),
            "accelerations": self.accelerations.tolist(),
            "spray_on": [bool(x) for x in self.spray_on],
            "limited_spans": [s.to_dict() for s in self.limited_spans],
            "limits": self.limits.to_dict(),
            "duration_s": self.duration_s,
            "planned_duration_s": self.planned_duration_s,
            "compute_time_s": self.compute_time_s,
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "timed") -> TimedTrajectory:
        """A ``timed`` block read back (TimingError naming the bad key)."""
        if not isinstance(d, dict):
            raise TimingError(f"{where}: expected an object")
        try:
            q = rows_array(d["joints"])
            T = len(q)
            arrays = {k: rows_array(d[k]) for k in ("time", "tau", "velocities", "accelerations")}
            limits = timed_limits(d, where)
            spans = [LimitedSpan(**s) for s in d.get("limited_spans", [])]
            spray = np.asarray(d["spray_on"], dtype=bool)
        except (KeyError, TypeError, ValueError) as e:
            raise TimingError(
                f"{where}: not a timed trajectory ({type(e).__name__}: {e})"
            ) from None
        for k, shape in (("time", (T,)), ("tau", (T,)), ("velocities", q.shape), ("accelerations", q.shape)):  # fmt: skip
            if arrays[k].shape != shape:
                raise TimingError(f"{where}.{k}: expected shape {shape}, got {arrays[k].shape}")
        if spray.shape != (T,):
            raise TimingError(f"{where}.spray_on: expected {T} booleans, got {spray.shape}")
        return cls(
            tau=arrays["tau"], time=arrays["time"], joints=q, velocities=arrays["velocities"],
            accelerations=arrays["accelerations"], spray_on=spray, limits=limits,
            limited_spans=spans, planned_duration_s=float(d.get("planned_duration_s", 0.0)),
            compute_time_s=float(d.get("compute_time_s", 0.0)),
        )  # fmt: skip


def timed_limits(d: Any, where: str = "timed") -> JointLimits:
    """The limits a ``timed`` block kept (``d["limits"]``; TimingError naming it)."""
    try:
        lim = d["limits"]
        jerk = lim.get("jerk_rad_s3")
        return JointLimits(
            velocity=np.asarray(lim["velocity_rad_s"], dtype=np.float64),
            acceleration=np.asarray(lim["acceleration_rad_s2"], dtype=np.float64),
            jerk=None if jerk is None else np.asarray(jerk, dtype=np.float64),
            speed_scale=float(lim["speed_scale"]),
            acceleration_source=str(lim.get("acceleration_source", "")),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise TimingError(f"{where}.limits: not the limits of a time law ({type(e).__name__}: {e})") from None  # fmt: skip


def timed_path(d: Any, where: str = "timed") -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """A ``timed`` block's path alone, what re-timing it needs: ``tau`` (T,) s, ``joints``
    (T, n) rad, ``spray_on`` (T,) (TimingError naming a bad key)."""
    try:
        q = rows_array(d["joints"])
        tau = rows_array(d["tau"])
        spray = np.asarray(d["spray_on"], dtype=bool)
    except (KeyError, TypeError, ValueError) as e:
        raise TimingError(f"{where}: not a timed trajectory ({type(e).__name__}: {e})") from None
    for k, a in (("tau", tau), ("spray_on", spray)):
        if a.shape != (len(q),):
            raise TimingError(f"{where}.{k}: expected shape {(len(q),)}, got {a.shape}")
    return tau, q, spray


def rows_array(value: Any) -> FloatArray:
    """A float64 array of a JSON list (of numbers, or of rows of numbers of one length):
    a list of rows is read a number at a time (twice as fast as ``np.asarray`` on the
    99,892 rows of a long plan); anything else as ``np.asarray`` reads it."""
    if isinstance(value, list) and value and isinstance(value[0], list):
        n = len(value[0])
        if all(isinstance(r, list) and len(r) == n for r in value):
            flat = itertools.chain.from_iterable(value)
            return np.fromiter(flat, dtype=np.float64, count=n * len(value)).reshape(-1, n)
    return np.asarray(value, dtype=np.float64)


def finite_differences(time: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Velocities (T-1, n) of each interval and accelerations (T-2, n) at the interior
    samples, from positions ``q`` (T, n) at ``time`` (T,) alone."""
    dt = np.diff(time)
    v = np.diff(q, axis=0) / dt[:, None]
    a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    return v, a


def limit_violations(
    time: FloatArray, q: FloatArray, limits: JointLimits, names: tuple[str, ...] = ()
) -> list[dict[str, Any]]:
    """Where samples ``q`` (T, n) at ``time`` (T,) break a velocity or acceleration limit,
    by finite differences: ``{kind, joint, step, value, limit}`` (step k: the interval
    from k to k+1 for a velocity, the sample k for an acceleration), worst first."""
    out: list[dict[str, Any]] = []
    if len(time) < 2:
        return out
    v, a = finite_differences(time, q)
    n = q.shape[1]
    names = names or tuple(f"joint {i + 1}" for i in range(n))
    for kind, arr, lim, k0 in (("velocity", v, limits.velocity, 0), ("acceleration", a, limits.acceleration, 1)):  # fmt: skip
        ratio = np.abs(arr) / lim[None, :]
        for k, j in zip(*np.nonzero(ratio > 1.0 + LIMIT_REL_TOL)):
            out.append({"kind": kind, "joint": names[j], "step": int(k) + k0,
                        "value": float(abs(arr[k, j])), "limit": float(lim[j])})  # fmt: skip
    out.sort(key=lambda d: -d["value"] / d["limit"])
    return out


__all__ = [
    "LIMIT_REL_TOL",
    "LimitedSpan",
    "TimedTrajectory",
    "finite_differences",
    "limit_violations",
    "rows_array",
    "timed_limits",
    "timed_path",
]
