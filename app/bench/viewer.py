"""The app's numbers for ``ff3d bench`` (no test asserts a time), measured in a process of
its own (``python -m app.bench.viewer``) so that its memory is the app's alone.

- **Drag to plan drawn**: an obstacle's gizmo moved through viser's own handler for a
  browser's transform-controls message (:func:`app.bench.driver.send_gizmo`), timed from
  just before the message to the moment the re-planned trajectory's handles are updated
  (``ViewerApp.drawn_at``); and on to the exact verification's result. Also as a
  continuous drag at 20 Hz (newer edits supersede older ones).
- **Click to waypoint re-planned**, server side: a click on the work surface (a ray from
  the camera, delivered to the app's scene-click callbacks as viser delivers a
  browser's, :func:`click`) adds a waypoint after the last one; timed from just before
  the click to the re-planned trajectory drawn (its handles updated). Each click is then
  undone (not timed), so every sample plans the same path plus one waypoint.
- **Click to shown in the page**: the same in a real headless Chromium (software WebGL
  through SwiftShader): a mouse click on the canvas where the work surface is, timed
  until the page's panel shows the re-planned plan's step count (the DOM) and until the
  canvas around the clicked pixel shows the new waypoint (clip screenshots, polled: their
  own cost, about a tenth of a second each here, bounds the resolution); the server's
  part of each is its click-to-drawn time, so the page's own time is the rest.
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
import viser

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
    exact verification shown (:meth:`~app.viewer.app.ViewerApp.wait_verified_shown`),
    over ``n`` moves of 1 cm out and back during one drag."""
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
            verified.append((app.wait_verified_shown(gen) - t0) * 1e3)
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


def click(h: AppHandle, origin: Any, direction: Any, client: Any = None) -> None:
    """A click in the 3D view along the ray ``origin + t * direction``, delivered to the
    scene's click callbacks as viser delivers a browser's (here in this thread)."""
    event = viser.SceneClickEvent(
        client=client,
        client_id=0,
        ray_origin=tuple(float(x) for x in origin),  # type: ignore[arg-type]
        ray_direction=tuple(float(x) for x in direction),  # type: ignore[arg-type]
        screen_pos=(0.5, 0.5),
        modifier=None,
    )
    for entry in list(h.server.scene._scene_pointer_cb):
        if entry.event_type == "click":
            entry.callback(event)


def _click_targets(h: AppHandle) -> list[np.ndarray]:
    """Points on the path's first segment, a third and two thirds along it: where the
    clicks go (each adds a waypoint after the first, the path's shape unchanged)."""
    scene = h.session.scene
    assert scene.path is not None and len(scene.path.waypoints) >= 2
    a, b = (np.array(w.point) for w in scene.path.waypoints[:2])
    return [a + t * (b - a) for t in (1 / 3, 2 / 3)]


def measure_click(h: AppHandle, n: int) -> dict[str, Any]:
    """Median time from a click on the work surface to the re-planned trajectory with
    the new waypoint drawn, over ``n`` clicks (each undone afterwards)."""
    app = h.app
    drawn: list[float] = []
    for i in range(n):
        app.actions.select_waypoint(0)  # the click adds a waypoint after the first
        p = _click_targets(h)[i % 2]
        origin = p - np.array([0.0, 0.0, 1.0])  # from below, up to the ceiling
        g = h.session.generation
        t0 = time.perf_counter()
        click(h, origin, p - origin)
        gen = h.session.generation
        if gen == g:
            raise RuntimeError(
                f"the click at {p} added no waypoint: {app.messages.markdown.content}"
            )
        app.wait_drawn(gen)
        drawn.append((app.drawn_at[gen] - t0) * 1e3)
        h.session.undo()
        app.wait_drawn()
        h.session.wait(what="verify")
    return {
        "click_to_plan_ms": statistics.median(drawn),
        "click_to_plan_ms_p90": _percentile(drawn, 90),
        "click_samples": n,
    }


def _project(camera: Any, p: np.ndarray) -> tuple[float, float]:
    """World point -> canvas pixel, from the camera the browser reported."""
    from ff3d.geometry import transforms as tf

    R = tf.matrix_from_quat(np.asarray(camera.wxyz))
    pc = R.T @ (np.asarray(p, dtype=np.float64) - camera.position)
    f = 0.5 * camera.image_height / np.tan(camera.fov / 2)
    return camera.image_width / 2 + f * pc[0] / pc[2], camera.image_height / 2 + f * pc[1] / pc[2]


def _clip(page: Any, x: float, y: float, r: int = 14) -> np.ndarray:
    import io

    from PIL import Image

    png = page.screenshot(clip={"x": x - r, "y": y - r, "width": 2 * r, "height": 2 * r})
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def measure_click_page(h: AppHandle, n: int) -> dict[str, Any]:
    """In headless Chromium: a mouse click on the canvas where the work surface is, timed
    to the page's panel showing the re-planned plan and to the canvas showing the new
    waypoint; and the server's click-to-drawn time of the same click."""
    if not CHROMIUM.exists():
        return {"click_page_error": "no /usr/bin/chromium (apt-get install -y chromium)"}
    app = h.app
    dom, canvas, server = [], [], []
    with chromium() as ctx:
        page = ctx.new_page()
        # the render resolution held: viser lowers it while software frames are slow and
        # raises it again, which changes the pixels around the click by itself
        page.goto(f"{h.url}/?fixedDpr=1")
        page.get_by_text("Ready:").first.wait_for(timeout=180_000)
        page.wait_for_timeout(8000)  # the scene fades in on a software renderer
        cam = next(iter(h.server.get_clients().values())).camera
        box = page.locator("canvas").first.bounding_box()
        sx, sy = box["width"] / cam.image_width, box["height"] / cam.image_height
        for i in range(n):
            app.actions.select_waypoint(0)
            p = _click_targets(h)[i % 2]
            u, v = _project(cam, p)
            x, y = box["x"] + u * sx, box["y"] + v * sy
            before = _clip(page, x, y)
            g = h.session.generation
            t0 = time.perf_counter()
            page.mouse.click(x, y)
            while h.session.generation == g:
                page.wait_for_timeout(5)
                if time.perf_counter() - t0 > 30:
                    raise RuntimeError(f"the click at {p} added no waypoint")
            gen = h.session.generation
            r = app.wait_drawn(gen)
            assert r.traj is not None
            page.get_by_text(f"{r.traj.n_steps} steps").first.wait_for(timeout=60_000)
            dom.append((time.perf_counter() - t0) * 1e3)
            while (np.abs(_clip(page, x, y) - before).sum(axis=2) > 60).sum() < 20:
                if time.perf_counter() - t0 > 60:
                    raise RuntimeError("the new waypoint did not show on the canvas")
            canvas.append((time.perf_counter() - t0) * 1e3)
            server.append((app.drawn_at[gen] - t0) * 1e3)
            h.session.undo()
            back = app.wait_drawn()
            steps = back.traj.n_steps if back.traj is not None else 0
            page.get_by_text(f"{steps} steps").first.wait_for(timeout=60_000)
            h.session.wait(what="verify")
    return {
        "click_page_samples": n,
        "click_page_server_ms": statistics.median(server),
        "click_page_panel_ms": statistics.median(dom),
        "click_page_canvas_ms": statistics.median(canvas),
    }


def click_lines(app: dict[str, Any]) -> list[str]:
    """The bench table's lines for the click measurements (none if they were not run)."""
    lines = []
    if "click_to_plan_ms" in app:
        lines.append(
            f"  a click on the surface -> waypoint re-planned, drawn {app['click_to_plan_ms']:.0f} ms"
            f" median (p90 {app['click_to_plan_ms_p90']:.0f}, {app['click_samples']} clicks)"
        )
    if "click_page_error" in app:
        lines.append("  click in the page: " + app["click_page_error"])
    elif "click_page_panel_ms" in app:
        lines.append(
            f"  in Chromium (software WebGL): click -> the panel shows the new plan "
            f"{app['click_page_panel_ms']:.0f} ms, the canvas the new waypoint "
            f"{app['click_page_canvas_ms']:.0f} ms (server part {app['click_page_server_ms']:.0f} ms; "
            f"{app['click_page_samples']} clicks, medians)"
        )
    return lines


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
        _wait_connected(h, n_clients, pump)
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


def _wait_connected(h: AppHandle, n_clients: int, pump: Any) -> None:
    """Until ``n_clients`` tabs are connected (at most 90 s), then 3 s for the initial
    scene sent to each; ``pump(ms)`` waits inside Playwright."""
    deadline = time.monotonic() + 90
    while len(h.server.get_clients()) < n_clients:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{n_clients} tabs did not connect within 90 s")
        pump(100)
    pump(3000)


def measure_app(quick: bool = False, browser: bool = True) -> dict[str, Any]:
    """The app's numbers for ``ff3d bench``: drag-to-plan and click-to-plan latency on
    case 1 and, with Chromium, a click's time to show in the page, bytes per second per
    client and server memory with three clients."""
    h = start_app(CASES[0], port=0)
    try:
        h.app.wait_drawn()
        h.session.wait(what="verify")
        out = measure_drag(h, 6 if quick else 20)
        out.update(measure_continuous_drag(h, 3.0 if quick else 8.0))
        out.update(measure_click(h, 6 if quick else 20))
        if browser:
            out.update(measure_click_page(h, 3 if quick else 6))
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
        description="The app's speed: drag and click to plan, in the page, bytes per tab, memory."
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
