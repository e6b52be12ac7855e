"""The plan's time series as uPlot charts in the side panel, with a playback cursor.

Four charts: joint angles (deg), end-effector (nozzle) speed (mm/s), force per protected
link (the Kf scale, 0 to Kf), and the exact clearance of robot and stream to the scene
(mm, from the verification). Units are in SI in the code; the charts show deg, mm and
mm/s because those are the numbers an engineer reads.

Light on the wire: a chart's data is sent once per plan (at most :data:`MAX_POINTS`
samples, and at most a few times a second while a drag re-plans continuously); the
cursor is a one-split axis whose grid line marks the playback time, so moving it sends a
few hundred bytes, not the data.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot as up

from app.viewer import palette
from app.viewer.palette import hex_rgb
from ff3d.trajectory import Trajectory
from ff3d.transforms import FloatArray

#: Samples per chart at most (a plan's steps are bucketed down to this).
MAX_POINTS = 300
#: Seconds between data updates while plans keep coming (a drag), and between cursor
#: moves during playback.
DATA_INTERVAL_S = 0.25
CURSOR_INTERVAL_S = 0.2
CURSOR_STROKE = hex_rgb(palette.CURSOR)
#: Seconds of simulated time, not calendar time (uPlot's default x scale).
X_SCALE = {"x": up.Scale(time=False)}
JOINT_COLORS = tuple(hex_rgb(c) for c in palette.JOINTS)
FIELD_COLORS = tuple(hex_rgb(c) for c in palette.FIELDS)


def bucket(x: FloatArray, n: int = MAX_POINTS, how: str = "mean") -> FloatArray:
    """``x (T, ...)`` reduced to at most ``n`` rows: bucket means, maxima or minima (so
    a force peak or a clearance dip is never lost)."""
    x = np.asarray(x, dtype=np.float64)
    T = len(x)
    if T <= n:
        return x
    edges = np.linspace(0, T, n + 1).round().astype(int)
    starts = edges[:-1]
    if how == "max":
        return np.asarray(np.maximum.reduceat(x, starts, axis=0))
    if how == "min":
        return np.asarray(np.minimum.reduceat(x, starts, axis=0))
    sums = np.add.reduceat(x, starts, axis=0)
    counts = np.diff(edges).reshape(-1, *([1] * (x.ndim - 1)))
    return np.asarray(sums / counts)


@dataclass(frozen=True)
class ChartData:
    """What one chart shows: x (s) and the series, already in display units."""

    time: FloatArray
    series: tuple[FloatArray, ...]


def joint_data(traj: Trajectory) -> ChartData:
    t = bucket(traj.time)
    q = bucket(np.degrees(traj.joints))
    return ChartData(t, tuple(q[:, j] for j in range(q.shape[1])))


def speed_data(traj: Trajectory) -> ChartData:
    return ChartData(bucket(traj.time), (bucket(traj.nozzle_speed() * 1e3, how="max"),))


def force_data(traj: Trajectory) -> ChartData:
    f = bucket(traj.force_magnitude, how="max")
    return ChartData(bucket(traj.time), tuple(f[:, i] for i in range(f.shape[1])))


def clearance_data(traj: Trajectory) -> ChartData | None:
    """Clearance in mm per step, or None before the verification has run."""
    v = traj.verification
    c = getattr(v, "clearance", None)  # ff3d.trajectory.Verification.clearance, (T,) m
    if c is None:
        return None
    c = np.asarray(c, dtype=np.float64).reshape(-1)
    c = np.where(np.isfinite(c), c, np.nan)  # inf: nothing to measure
    if len(c) != traj.n_steps:
        return None
    return ChartData(bucket(traj.time), (bucket(c * 1e3, how="min"),))


def _cursor_axis(t: float | None) -> up.Axis:
    return up.Axis(
        scale="x",
        side=0,
        size=14,
        splits=[] if t is None else [float(t)],  # type: ignore[typeddict-item]
        values=["▼"] if t is not None else [],  # type: ignore[typeddict-item]
        stroke=CURSOR_STROKE,
        grid=up.Axis_Grid(show=True, stroke=CURSOR_STROKE, width=2),
        ticks=up.Axis_Ticks(show=False),
    )


def _axes(y_label: str, t: float | None) -> tuple[up.Axis, ...]:
    return (
        up.Axis(label="time (s)"),
        up.Axis(label=y_label, size=56),
        _cursor_axis(t),
    )


def build(server: viser.ViserServer) -> Charts:
    """The charts, in a "Plots" panel docked on the left of the view."""
    panel = server.gui.add_panel()
    with panel.add_tab("Plots", viser.Icon.CHART_LINE):
        charts = Charts(server.gui)
    panel.dock_left()
    panel.set_width(380)
    return charts


class Charts:
    """The four charts and the playback cursor on them (thread-safe)."""

    def __init__(self, gui: viser.GuiApi):
        self._lock = threading.RLock()
        self._cursor_t: float | None = None
        self._cursor_sent_at = 0.0
        self._data_sent_at = 0.0
        self._pending: Trajectory | None = None
        self._timer: threading.Timer | None = None
        self._closed = False
        self.traj: Trajectory | None = None
        self.field_names: tuple[str, ...] = ()
        empty = (np.zeros(2), np.full(2, np.nan))
        self.joints = gui.add_uplot(
            (np.zeros(2), *[np.full(2, np.nan)] * 6),
            (up.Series(label="time (s)"),)
            + tuple(
                up.Series(label=f"J{j + 1} (deg)", stroke=JOINT_COLORS[j], width=1.5)
                for j in range(6)
            ),
            title="Joint angles",
            scales=X_SCALE,
            axes=_axes("deg", None),
            aspect=1.6,
        )
        self.speed = gui.add_uplot(
            empty,
            (
                up.Series(label="time (s)"),
                up.Series(label="nozzle (mm/s)", stroke=hex_rgb(palette.TRAIL)),
            ),
            title="End-effector speed",
            scales=X_SCALE,
            axes=_axes("mm/s", None),
            aspect=2.2,
        )
        self.force = gui.add_uplot(
            empty,
            (up.Series(label="time (s)"), up.Series(label="force", stroke=FIELD_COLORS[0])),
            title="Force per protected link (|F|, 0 to Kf)",
            scales=X_SCALE,
            axes=_axes("|F|", None),
            aspect=2.2,
        )
        self.clearance = gui.add_uplot(
            empty,
            (
                up.Series(label="time (s)"),
                up.Series(label="clearance (mm)", stroke=hex_rgb(palette.CLEARANCE)),
            ),
            title="Exact clearance (verification pending)",
            scales=X_SCALE,
            axes=_axes("mm", None),
            aspect=2.2,
        )

    # -- data ---------------------------------------------------------------------------
    def set_plan(self, traj: Trajectory | None, *, now: bool = False) -> None:
        """New plan data; sent at once, or within :data:`DATA_INTERVAL_S` when plans
        come faster than that (only the newest is sent)."""
        with self._lock:
            self._pending = traj
            wait = DATA_INTERVAL_S - (time.monotonic() - self._data_sent_at)
            if now or wait <= 0:
                self._flush()
            elif self._timer is None and not self._closed:
                self._timer = threading.Timer(wait, self._flush)
                self._timer.daemon = True
                self._timer.start()

    def close(self) -> None:
        """Cancel a pending data update (the server is stopping)."""
        with self._lock:
            self._closed = True
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

    def flush(self) -> None:
        """Send pending data now (tests)."""
        with self._lock:
            self._flush()

    def _flush(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            if self._closed:
                return
            traj = self._pending
            self._data_sent_at = time.monotonic()
            self.traj = traj
            if traj is None or traj.n_steps == 0:
                return
            j = joint_data(traj)
            self.joints.data = (j.time, *j.series)
            s = speed_data(traj)
            self.speed.data = (s.time, *s.series)
            f = force_data(traj)
            names = traj.field_names
            if names != self.field_names:
                self.force.series = (up.Series(label="time (s)"),) + tuple(
                    up.Series(label=n, stroke=FIELD_COLORS[i % len(FIELD_COLORS)], width=1.5)
                    for i, n in enumerate(names)
                )
                self.field_names = names
            self.force.data = (f.time, *f.series)
            self._set_clearance(traj)

    def set_verification(self, traj: Trajectory, state: str, message: str = "") -> None:
        """The verification of the current plan finished (or failed): ``traj`` is
        the same plan with its verification."""
        with self._lock:
            self._pending = traj
            if self._timer is not None:
                return  # the pending data update draws it
            self.traj = traj
            if state == "done":
                self._set_clearance(traj)
                return
            titles = {
                "pending": "Exact clearance (verification pending)",
                "failed": "Exact clearance (verification failed)",
                "off": "Exact clearance (verification off)",
            }
            self.clearance.title = titles.get(state, "Exact clearance")

    def _set_clearance(self, traj: Trajectory) -> None:
        c = clearance_data(traj)
        if c is None:
            self.clearance.data = (np.zeros(2), np.full(2, np.nan))
            self.clearance.title = "Exact clearance (verification pending)"
            return
        self.clearance.data = (c.time, *c.series)
        lo = np.nanmin(c.series[0]) if np.any(np.isfinite(c.series[0])) else math.nan
        self.clearance.title = f"Exact clearance (min {lo:.1f} mm)"

    # -- cursor -------------------------------------------------------------------------
    def set_cursor(self, t: float | None, *, now: bool = False) -> None:
        """Move the playback cursor to ``t`` (s); during playback at most every
        :data:`CURSOR_INTERVAL_S` (``now`` for a scrub or a pause)."""
        with self._lock:
            if t == self._cursor_t:
                return
            if not now and time.monotonic() - self._cursor_sent_at < CURSOR_INTERVAL_S:
                return
            self._cursor_t = t
            self._cursor_sent_at = time.monotonic()
            for chart, label in (
                (self.joints, "deg"),
                (self.speed, "mm/s"),
                (self.force, "|F|"),
                (self.clearance, "mm"),
            ):
                chart.axes = _axes(label, t)

    @property
    def cursor_time(self) -> float | None:
        with self._lock:
            return self._cursor_t
