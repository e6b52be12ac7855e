"""Playback time: play, pause, speed, seek, on its own thread.

The clock runs in simulated seconds (the plan's time axis). A frame callback gets the
time at most :data:`FPS` times a second while playing, and once after every seek, so the
drawing code never runs faster than the browser can use.

One source of truth: the clock's time. Frames are numbered when their time is read and
delivered in that order only (a frame the clock thread read before a pause but
delivered after it is dropped), so whatever shows the time (the time field, the charts'
cursor) ends on the same, newest instant.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from ff3d.errors import report

log = logging.getLogger(__name__)

FPS = 30.0
SPEEDS = (0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)


class Playback:
    """A simulated-time clock.

    Args:
        on_frame: ``on_frame(t, playing)`` with the time in s; runs on the clock thread
            (or in the caller's thread for :meth:`seek`).
    """

    def __init__(self, on_frame: Callable[[float, bool], None], *, start: bool = True):
        self._on_frame = on_frame
        self._cond = threading.Condition()
        self._t = 0.0
        self._duration = 0.0
        self._playing = False
        self._speed = 5.0
        self.loop = True
        self._closed = False
        self._seq = 0  # frames numbered as their time is read (under _cond)
        self._delivered = -1
        self._emit_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="ff3d-playback", daemon=True)
        if start:
            self._thread.start()

    @property
    def time(self) -> float:
        with self._cond:
            return self._t

    @property
    def playing(self) -> bool:
        with self._cond:
            return self._playing

    @property
    def speed(self) -> float:
        with self._cond:
            return self._speed

    @property
    def duration(self) -> float:
        with self._cond:
            return self._duration

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"playback speed must be > 0, got {speed}")
        with self._cond:
            self._speed = float(speed)

    def set_loop(self, loop: bool) -> None:
        """Start again at the end (or stop there)."""
        self.loop = loop

    def set_duration(self, duration: float) -> None:
        """A new plan's length (s); the time is kept (clamped into it)."""
        with self._cond:
            self._duration = max(0.0, float(duration))
            self._t = min(self._t, self._duration)

    def play(self) -> None:
        with self._cond:
            if self._t >= self._duration:
                self._t = 0.0
            self._playing = True
            self._cond.notify_all()

    def pause(self) -> None:
        with self._cond:
            self._playing = False
            frame = self._frame()
        self._emit(*frame)

    def seek(self, t: float) -> None:
        """Jump to ``t`` (s, clamped) and draw it now."""
        with self._cond:
            self._t = min(max(0.0, float(t)), self._duration)
            frame = self._frame()
        self._emit(*frame)

    def _frame(self) -> tuple[int, float, bool]:
        """The next frame's number, time and playing flag (called under ``_cond``)."""
        self._seq += 1
        return self._seq, self._t, self._playing

    def _emit(self, seq: int, t: float, playing: bool) -> None:
        """Deliver a frame unless a newer one was delivered already."""
        with self._emit_lock:
            if seq <= self._delivered:
                return
            self._delivered = seq
            self._on_frame(t, playing)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        last = time.monotonic()
        while True:
            with self._cond:
                while not self._closed and not self._playing:
                    self._cond.wait()
                    last = time.monotonic()
                if self._closed:
                    return
            time.sleep(1.0 / FPS)
            now = time.monotonic()
            with self._cond:
                if not self._playing:
                    continue
                self._t += (now - last) * self._speed
                last = now
                if self._t >= self._duration:
                    if self.loop and self._duration > 0:
                        self._t = 0.0
                    else:
                        self._t = self._duration
                        self._playing = False
                frame = self._frame()
            try:
                self._emit(*frame)
            except Exception as e:  # drawing must not kill the clock
                report(e, log)
