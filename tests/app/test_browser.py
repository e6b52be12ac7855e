"""The app in a real browser: Debian's Chromium driven by Playwright.

The page connects, the canvas shows the robot, a GUI button re-plans, dragging an
obstacle's gizmo arrow with the mouse re-plans, and a second tab joins the same scene.
Screenshots go to ``artifacts/`` for a person to look at.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from app.bench.chromium import CHROMIUM, chromium
from app.viewer import AppHandle
from ff3d import transforms as tf
from tests.app.conftest import wait_until

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="no /usr/bin/chromium: install Debian's chromium: apt-get install -y chromium",
    ),
]


@pytest.fixture
def browser() -> Iterator[Any]:
    """A headless Chromium context with a fresh, empty profile."""
    pytest.importorskip("playwright.sync_api")
    with chromium() as ctx:
        yield ctx


def open_page(ctx: Any, h: AppHandle, n_clients: int) -> Any:
    page = ctx.new_page()
    page.goto(h.url)
    page.get_by_text("Connected").first.wait_for(timeout=30_000)
    page.locator("canvas").first.wait_for(timeout=30_000)
    wait_until(lambda: len(h.server.get_clients()) >= n_clients, what="client registered")
    return page


def canvas_pixels(page: Any) -> np.ndarray:
    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def project(camera: Any, p: np.ndarray) -> tuple[float, float]:
    """World point -> canvas pixel, from the camera the browser reported (OpenCV
    convention: x right, y down, z forward; ``fov`` vertical)."""
    R = tf.matrix_from_quat(np.asarray(camera.wxyz))
    pc = R.T @ (np.asarray(p, dtype=np.float64) - camera.position)
    f = 0.5 * camera.image_height / np.tan(camera.fov / 2)
    return camera.image_width / 2 + f * pc[0] / pc[2], camera.image_height / 2 + f * pc[1] / pc[2]


def test_browser_connects_shows_robot_and_replans(app: AppHandle, browser: Any, artifacts) -> None:
    h = app
    page = open_page(browser, h, 1)
    # the canvas is rendered (not blank) and the robot is in it
    wait_until(lambda: canvas_pixels(page).std() > 10, what="canvas rendered")
    page.screenshot(path=str(artifacts / "browser_1_case1.png"))
    shown = canvas_pixels(page)
    hidden: list[np.ndarray] = []

    def robot_pixels_changed(reference: np.ndarray) -> bool:
        now = canvas_pixels(page)
        hidden[:] = [now]
        return int((np.abs(now - reference).sum(axis=2) > 30).sum()) > 1500

    h.app.drawing.robot_base.visible = False
    wait_until(lambda: robot_pixels_changed(shown), what="the robot's pixels go when hidden")
    without = hidden[0]
    h.app.drawing.robot_base.visible = True
    wait_until(lambda: robot_pixels_changed(without), what="and come back when shown")

    # a GUI button in the page re-plans: add a box
    g = h.session.generation
    n = len(h.session.scene.obstacles)
    page.get_by_role("button", name="box", exact=True).click()
    wait_until(lambda: h.session.generation > g, what="the button's edit")
    r = h.app.wait_drawn()
    assert len(r.scene.obstacles) == n + 1 and r.scene.obstacles[-1].shape == "box"
    assert len(r.traj.obstacle_names) == n + 1
    assert h.app.actions.selected_obstacle == "box" and h.app.view.obstacle_gizmo.visible

    # drag the gizmo's x arrow with the mouse: the box moves along x and it re-plans
    client = next(iter(h.server.get_clients().values()))
    cam = client.camera
    gizmo = h.app.view.obstacle_gizmo
    c = np.array(gizmo.position)
    x0 = float(c[0])
    box = page.locator("canvas").first.bounding_box()
    sx, sy = box["width"] / cam.image_width, box["height"] / cam.image_height
    u0, v0 = project(cam, c + [0.75 * gizmo.scale, 0.0, 0.0])
    u1, v1 = project(cam, c + [0.95 * gizmo.scale, 0.0, 0.0])
    d = np.array([u1 - u0, v1 - v0])
    d /= np.linalg.norm(d)
    start = np.array([box["x"] + u0 * sx, box["y"] + v0 * sy])
    g = h.session.generation
    page.mouse.move(*start)
    page.mouse.down()
    for i in range(1, 4):  # each move re-plans and redraws: few, large steps
        page.mouse.move(*(start + d * 27 * i))
    page.mouse.up()
    wait_until(lambda: h.session.generation > g, what="the drag's edit")
    wait_until(lambda: not h.app.wire.dragging, what="the drag's end")
    r = h.app.wait_drawn()
    T = r.scene.obstacle("box").T_world_obstacle
    assert T[0, 3] - x0 > 0.01, f"the box moved {T[0, 3] - x0:+.4f} m along x"
    np.testing.assert_allclose(T[1:3, 3], c[1:3], atol=1e-4)  # only along the arrow
    np.testing.assert_allclose(h.app.view._drawn["box"].handle.position, T[:3, 3], atol=1e-5)
    page.screenshot(path=str(artifacts / "browser_2_after_drag.png"))

    # a second tab joins the same scene and sees the same plan
    page2 = open_page(browser, h, 2)
    steps = f"{r.traj.n_steps} steps"
    page2.get_by_text(steps).first.wait_for(timeout=20_000)
    # drawn, not still fading in: as much contrast as in the first tab (same scene and
    # initial camera; a tab still fading in is a washed-out grey)
    contrast = canvas_pixels(page).std()
    wait_until(
        lambda: canvas_pixels(page2).std() > 0.8 * contrast, timeout=30,
        what="the second tab draws the scene",
    )  # fmt: skip
    page2.screenshot(path=str(artifacts / "browser_3_second_tab.png"))
    assert len(h.server.get_clients()) == 2
