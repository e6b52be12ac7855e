"""A controller program before it is written in any language: the kept targets in the
controller's axis convention with their times, the spray switches on them, the full
timed samples (for the ROS formats, which take every one) and the header every format
writes as comments. Each writer (:mod:`ff3d.export.registry`) turns one into files.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ff3d.errors import ExportError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.export_spec import ExportSpec
from ff3d.timing.result import TimedTrajectory

DEG = 180.0 / math.pi


@dataclass(eq=False)
class Program:
    """What every writer needs (K kept targets, S timed samples, n joints).

    Attributes:
        name: the program name the scene's ``export.program`` asks for (None: derive it).
        scene: the scene's name. robot: the robot's name. joint_names: (n,) URDF order.
        spec: the scene's export section. T_flange_nozzle: (4, 4) the gun.
        index: (K,) the timed samples kept as targets (the first and last included).
        time: (K,) s, when each target is reached. q_ctrl: (K, n) rad, the targets in
            the controller's axis convention. spray_on: (K,) on from target k to k+1.
        timed: the whole timed trajectory (URDF convention: ROS's).
        header: comment lines every program starts with. forced: why the plan failed its
            checks when exported with ``force`` (empty: it passed).
        max_deviation_m: joint-linear between targets against the verified path (FK).
        station: the station's index where the plan is one station's of a job (its
            default name then ends ``_s<K>``), else None.
    """

    name: str | None
    scene: str
    robot: str
    joint_names: tuple[str, ...]
    spec: ExportSpec
    T_flange_nozzle: FloatArray
    index: NDArray[np.int64]
    time: FloatArray
    q_ctrl: FloatArray
    spray_on: NDArray[np.bool_]
    timed: TimedTrajectory
    header: list[str] = field(default_factory=list)
    forced: list[str] = field(default_factory=list)
    max_deviation_m: float = 0.0
    station: int | None = None

    @property
    def n_targets(self) -> int:
        return len(self.time)

    @property
    def q_deg(self) -> FloatArray:
        """(K, n) the targets in degrees (controller convention)."""
        return self.q_ctrl * DEG

    def segment_times(self, decimals: int | None = None) -> FloatArray:
        """(K-1,) s, the time of each move (target k to k+1); with ``decimals``, the
        differences of the arrival times rounded to them (a program that writes times
        to a resolution never drifts from the time law by more than half of it)."""
        t = self.time - self.time[0]
        return np.diff(t if decimals is None else np.round(t, decimals))

    def switches(self) -> list[tuple[int, bool]]:
        """``(target, on)`` where the spray switches: on at target k when it is on from k
        (and was off before it, or k is the first)."""
        out = []
        prev = False
        for k, on in enumerate(self.spray_on[:-1] if self.n_targets > 1 else self.spray_on):
            if bool(on) != prev:
                out.append((k, bool(on)))
                prev = bool(on)
        if prev:
            out.append((self.n_targets - 1, False))  # the gun off at the end
        return out

    def joint_speed_percent(self, velocity_rad_s: FloatArray) -> FloatArray:
        """(K-1,) each move's speed as a percentage of the top joint speed of its leading
        joint (``velocity_rad_s`` (n,), the URDF's: the controller's 100 %), for the
        formats that give joint moves a percentage."""
        dq = np.abs(np.diff(self.q_ctrl, axis=0))
        dt = self.segment_times()
        return 100.0 * np.max(dq / (dt[:, None] * velocity_rad_s[None, :]), axis=1)

    def percent_speeds(self) -> tuple[NDArray[np.int64], str]:
        """Each move's speed in whole percent (1..100) of its leading joint's top speed
        (the URDF's), and a comment line saying how far that rounding moves the moves'
        times from the time law's (the path stays the verified one)."""
        top = self.timed.limits.velocity / self.timed.limits.speed_scale
        exact = self.joint_speed_percent(top)
        pct = np.clip(np.rint(exact), 1, 100).astype(np.int64)
        ratio = exact / pct if len(pct) else np.ones(1)
        note = (
            f"speeds in whole percent of the top joint speed: each move takes "
            f"{ratio.min():.2f}..{ratio.max():.2f} of the time law's time"
        )
        return pct, note

    def program_name(self, fmt: str, *, max_len: int, pattern: str = r"[A-Za-z][A-Za-z0-9_]*", upper: bool = False) -> str:  # fmt: skip
        """The program's name for a format: the scene's ``export.program`` checked
        (ExportError naming ``export.program``), or ``ff3d_<scene>`` made valid (a job's
        station's: ``ff3d_<scene>_s<K>``, the scene's name cut to leave the station's
        number, so that the stations' programs on one controller never share a name)."""
        if self.name is not None:
            name = self.name.upper() if upper else self.name
            if len(name) > max_len or not re.fullmatch(pattern, name):
                raise ExportError(
                    f"{self.name!r} is not a {fmt} program name: {max_len} characters at "
                    "most, a letter first, then letters, digits or underscores",
                    field="export.program",
                )
            return name
        suffix = "" if self.station is None else f"_s{self.station}"
        base = re.sub(r"[^A-Za-z0-9_]", "_", f"ff3d_{self.scene}")[: max_len - len(suffix)] + suffix
        return base.upper() if upper else base

    def check_output(self, fmt: str, lo: int, hi: int) -> int:
        """The spray output's number, checked against what the format addresses."""
        n = self.spec.spray_output
        if not lo <= n <= hi:
            raise ExportError(
                f"{fmt} addresses digital outputs {lo}..{hi}, not {n}", field="export.spray_output"
            )
        return n

    def comment_lines(self) -> list[str]:
        """The header, with the loud warning first when the plan failed its checks."""
        loud = []
        if self.forced:
            loud = ["!" * 60, "WARNING: EXPORTED WITH --force: THIS PLAN FAILED ITS CHECKS:"]
            loud += [f"  - {r}" for r in self.forced]
            loud += ["DO NOT RUN IT ON A ROBOT WITHOUT REVIEWING IT", "!" * 60]
        return loud + self.header


__all__ = ["DEG", "Program"]
