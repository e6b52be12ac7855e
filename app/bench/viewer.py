"""The app's numbers for ``ff3d bench`` (no test asserts a time), measured in a process of
its own (``python -m app.bench.viewer``) so that its memory is the app's alone.

- **Drag to plan drawn**: an obstacle's gizmo moved through viser's own handler for a
  browser's transform-controls message (:func:`app.bench.driver.send_gizmo`), timed from
  just before the message to the moment the re-planned trajectory's handles are updated
  (``ViewerApp.drawn_at``); and on to the exact verification's result. Also as a
  continuous drag at 20 Hz (newer edits supersede older ones).
- **Bytes per second per client** during playback and **server memory** with three
  clients: three tabs of a real headless Chromium (:mod:`app.bench.chromium`) on the
  app, the websocket frames each receives counted through Playwright, and the server
  process's resident memory read from ``/proc``.
"""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from app.bench.chromium import CHROMIUM, chromium
from app.bench.driver import send_gizmo
from app.bench.engine import CASES
from app.viewer import AppHandle, start_app


def rss_mib() -> float:
    """This process's resident memory (MiB), from ``/proc/self/status``."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _percentile(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q))


@contextlib.contextmanager
def _dragging(h: AppHandle, obstacle: str) -> Iterator[tuple[Any, np.ndarray]]:
    """Select ``obstacle`` and hold its gizmo as one drag (start ... end); yields the
    gizmo and its starting position."""
    app = h.app
    app.select_obstacle(obstacle)
    gizmo = app.view.obstacle_gizmo
    p0 = np.array(gizmo.position, dtype=np.float64)
    send_gizmo(h.server, gizmo, "start")
    app.wait_gizmo_events()
    try:
        yield gizmo, p0
    finally:
        send_gizmo(h.server, gizmo, "end")
        app.wait_gizmo_events()


def measure_drag(h: AppHandle, n: int, obstacle: str = "ventilator") -> dict[str, Any]:
    """Median time from a gizmo update of ``obstacle`` to its plan drawn, and to its
    exact verification, over ``n`` moves of 1 cm out and back during one drag."""
    app = h.app
    drawn: list[float] = []
    verified: list[float] = []
    with _dragging(h, obstacle) as (gizmo, p0):
        for i in range(n):
            p = p0 + np.array([0.01 if i % 2 == 0 else 0.0, 0.0, 0.0])  # out and back
            t0 = time.perf_counter()
            send_gizmo(h.server, gizmo, "update", position=p)
            app.wait_gizmo_events()
            gen = h.session.generation
            app.wait_drawn(gen)
            drawn.append((app.drawn_at[gen] - t0) * 1e3)
            h.session.wait(gen, what="verify")
            verified.append((time.perf_counter() - t0) * 1e3)
    return {
        "drag_to_plan_ms": statistics.median(drawn),
        "drag_to_plan_ms_p90": _percentile(drawn, 90),
        "drag_to_verified_ms": statistics.median(verified),
        "drag_samples": n,
    }


def measure_continuous_drag(
    h: AppHandle, seconds: float, hz: float = 20.0, obstacle: str = "ventilator"
) -> dict[str, Any]:
    """A drag as a hand makes it: gizmo updates at ``hz`` for ``seconds`` without waiting
    for plans (newer edits supersede older ones, the exact check of each drawn plan runs
    beside). For every plan drawn, the time from its update to it drawn."""
    app = h.app
    sent: dict[int, float] = {}
    n = int(seconds * hz)
    half = max(n // 2, 1)
    step = 0.10 / half
    with _dragging(h, obstacle) as (gizmo, p0):
        t_start = time.perf_counter()
        for i in range(n):
            while time.perf_counter() < t_start + i / hz:
                time.sleep(0.001)
            # a sweep of 10 cm out and back, every update a new pose
            x = step * (i + 1) if i < half else step * (n - i) - step / 2
            t0 = time.perf_counter()
            send_gizmo(h.server, gizmo, "update", position=p0 + [x, 0.0, 0.0])
            app.wait_gizmo_events()
            sent[h.session.generation] = t0
        app.wait_drawn(h.session.generation)
    lat = [(app.drawn_at[g] - t) * 1e3 for g, t in sent.items() if g in app.drawn_at]
    return {
        "continuous_drag_hz": hz,
        "continuous_drag_updates": n,
        "continuous_drag_plans_drawn": len(lat),
        "continuous_drag_to_plan_ms": statistics.median(lat),
        "continuous_drag_to_plan_ms_p90": _percentile(lat, 90),
    }


def measure_clients(h: AppHandle, seconds: float, n_clients: int = 3) -> dict[str, Any]:
    """Bytes per second each of ``n_clients`` Chromium tabs receives over the websocket
    while the plan plays, and the server's memory before and with them."""
    if not CHROMIUM.exists():
        return {"clients_error": "no /usr/bin/chromium (apt-get install -y chromium)"}
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return {"clients_error": "playwright not installed (pip install -e '.[test]')"}
    app = h.app
    app.playback.pause()
    rss_before = rss_mib()
    counts = [0] * n_clients
    counting = [False]

    def counter(i: int) -> Any:
        def on_frame(payload: str | bytes) -> None:
            if counting[0]:
                counts[i] += len(payload)  # viser's frames are binary: bytes as sent

        return on_frame

    def watcher(i: int) -> Any:
        def on_websocket(ws: Any) -> None:
            ws.on("framereceived", counter(i))

        return on_websocket

    with chromium() as ctx:
        pages = []
        for i in range(n_clients):
            page = ctx.new_page()
            page.on("websocket", watcher(i))
            page.goto(h.url)
            pages.append(page)
        # Playwright delivers its events only while it is called: wait in it
        pump = pages[0].wait_for_timeout
        deadline = time.monotonic() + 90
        while len(h.server.get_clients()) < n_clients:
            if time.monotonic() > deadline:
                raise TimeoutError(f"{n_clients} tabs did not connect within 90 s")
            pump(100)
        pump(3000)  # the initial scene sent to every tab
        rss_idle = rss_mib()
        app.playback.seek(0.0)
        app.playback.play()
        counting[0] = True
        t0 = time.perf_counter()
        pump(seconds * 1e3)
        elapsed = time.perf_counter() - t0
        counting[0] = False
        rss_playing = rss_mib()
        app.playback.pause()
    rates = [c / elapsed for c in counts]
    return {
        "clients": n_clients,
        "playback_speed": app.playback.speed,
        "bytes_per_s_per_client": statistics.median(rates),
        "bytes_per_s_per_client_max": max(rates),
        "server_rss_mib_no_client": rss_before,
        "server_rss_mib_3_clients": max(rss_idle, rss_playing),
    }


def measure_app(quick: bool = False, browser: bool = True) -> dict[str, Any]:
    """The app's numbers for ``ff3d bench``: drag-to-plan latency on case 1 and, with
    Chromium, bytes per second per client and server memory with three clients."""
    h = start_app(CASES[0], port=0)
    try:
        h.app.wait_drawn()
        h.session.wait(what="verify")
        out = measure_drag(h, 6 if quick else 20)
        out.update(measure_continuous_drag(h, 3.0 if quick else 8.0))
        if browser:
            out.update(measure_clients(h, 4.0 if quick else 10.0))
        return out
    finally:
        h.stop()


def main(argv: list[str] | None = None) -> int:
    """``python -m app.bench.viewer [--quick] [--no-browser] [--json]``: the numbers as a
    list, or as one JSON line (what ``ff3d bench`` reads)."""
    import argparse
    import json

    ap = argparse.ArgumentParser(
        description="The app's speed: drag to plan, bytes per tab, memory."
    )
    ap.add_argument("--quick", action="store_true", help="fewer samples, shorter playback")
    ap.add_argument("--no-browser", action="store_true", help="the drag latency only")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    a = ap.parse_args(argv)
    r = measure_app(quick=a.quick, browser=not a.no_browser)
    if a.json:
        print(json.dumps(r))
        return 0
    for k, v in r.items():
        print(f"{k:28} {v:.1f}" if isinstance(v, float) else f"{k:28} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
