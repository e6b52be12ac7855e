"""Fixtures for the app tests: a real viser server on a free loopback port, and helpers
that drive it the way a browser does.

Gizmo drags go through viser's own handler for the client's transform-controls messages
(:func:`app.bench.driver.send_gizmo`), so the handle's pose is updated and the registered
callbacks are dispatched exactly as for a browser. Clicks in the 3D view and uploads
reach the app's callbacks as viser delivers a browser's (:func:`app.bench.viewer.click`,
:func:`upload`): they go through the app's wiring, messages and all.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import viser

from app.bench.driver import send_gizmo
from app.bench.viewer import click  # noqa: F401  (the tests click through it)
from app.viewer import AppHandle, start_app
from ff3d.data import list_scenes

#: float32 on the wire (viser stores positions, scales and points as float32)
F32 = 2e-6
#: The first plan of a test run may compile the planner's kernels (once after an
#: install or an engine change, about half a minute; more on a busy machine).
FIRST_PLAN_S = 300.0


def case_names() -> list[str]:
    """Every paper case in ``scenes/`` (``case*``); case 1 at least."""
    return [n for n in list_scenes() if n.startswith("case")]


def wait_until(cond: Callable[[], Any], timeout: float = 20.0, what: str = "condition") -> Any:
    """Poll ``cond`` until it is truthy (a guard against hanging, not a speed check)."""
    deadline = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not reached within {timeout} s")
        time.sleep(0.01)


def drag(
    h: AppHandle,
    handle: viser.TransformControlsHandle,
    position: Any,
    wxyz: Any = None,
    phases: tuple[str, ...] = ("start", "update", "end"),
) -> None:
    """Drag a gizmo to a pose as a browser would (messages into viser's handlers), and
    wait until the app has applied the events."""
    for phase in phases:
        send_gizmo(h.server, handle, phase, position=position, wxyz=wxyz)
    h.app.wait_gizmo_events()


def upload(handle: viser.GuiUploadButtonHandle, name: str, content: bytes) -> None:
    """A file uploaded through ``handle``, its callbacks called as viser calls them when
    a browser's upload completes (here in this thread)."""
    handle._impl.value = viser.UploadedFile(name=name, content=content)
    for cb in list(handle._impl.update_cb):
        cb(viser.GuiEvent(client=None, client_id=None, target=handle))


def ray_to(point: Any, from_offset: Any = (0.0, 0.0, -1.0)) -> tuple[np.ndarray, np.ndarray]:
    """A click ray that hits ``point`` from ``point + from_offset``."""
    p = np.asarray(point, dtype=np.float64)
    o = p + np.asarray(from_offset, dtype=np.float64)
    d = p - o
    return o, d / np.linalg.norm(d)


@pytest.fixture
def app() -> Iterator[AppHandle]:
    """The app on case 1, planned and drawn."""
    h = start_app("case1_ceiling", port=0)
    try:
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        yield h
    finally:
        h.stop()


@pytest.fixture
def start() -> Iterator[Callable[..., AppHandle]]:
    """Start apps on other scenes; all stopped at the end."""
    handles: list[AppHandle] = []

    def make(scene: str | None = None) -> AppHandle:
        h = start_app(scene, port=0)
        handles.append(h)
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        return h

    yield make
    for h in handles:
        h.stop()


@pytest.fixture(scope="session")
def plan_pool() -> Iterator[Callable[[int], Any]]:
    """Warm planning pools (by their number of workers, the default limits) that the REST
    API tests' apps share (``create_api(settings, pool=plan_pool(1))``): each app would
    otherwise spawn and warm its own workers, a few seconds a time. The fault tests, the
    compile tests and the apps with other limits or a scan store make their own."""
    from app.service.pool import PlanPool
    from app.service.settings import ApiSettings

    pools: dict[int, Any] = {}

    def get(workers: int) -> Any:
        if workers not in pools:
            settings = ApiSettings(workers=workers)
            pools[workers] = PlanPool(workers, settings.plan_limits(), settings.queue_per_worker)
            pools[workers].start()
        return pools[workers]

    try:
        yield get
    finally:
        for pool in pools.values():
            pool.shutdown()
