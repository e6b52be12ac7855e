"""The app in a real browser: Debian's Chromium driven by Playwright.

From the first frame the page says what it is doing ("Planning…" before the first plan,
"Ready" after); each paper case opens with its robot in the middle of the view and its
path in it; the legend's buttons hide their kind (its pixels go) and bring it back; the
fields-off plan's collisions are in the page's text; an obstacle's position typed in the
page moves it and re-plans; dragging an obstacle's gizmo arrow with the mouse re-plans;
a second tab joins the same scene. Screenshots go to ``artifacts/`` for a person to look
at.
"""

from __future__ import annotations

import io
import itertools
import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from app.bench.chromium import CHROMIUM, chromium
from app.bench.figures import PAPER_CASES
from app.viewer import AppHandle, start_app
from ff3d.geometry import transforms as tf
from tests.app.conftest import FIRST_PLAN_S, wait_until

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="no /usr/bin/chromium: install Debian's chromium: apt-get install -y chromium",
    ),
]

#: A software renderer on a busy machine is slow to connect and to draw.
PAGE_TIMEOUT_MS = 120_000
#: The panel's title: the server sends it over the websocket, so a page that shows it
#: is connected (viser shows "Connected" only in a panel without a title).
PANEL_TITLE = "ff3d · 3D-F² spray planner"
#: How far a pixel's colour may move (sum over R, G, B of 0-255) and still be "the same".
SAME_COLOUR = 30
#: The page's render resolution held at the screen's: viser lowers it while frames are
#: slow (a software renderer on a busy machine) and raises it again as they speed up,
#: which redraws every edge a pixel off; pixels counted across such a change lie.
FIXED_DPR = "fixedDpr=1"
#: How many pixels may differ between two screenshots of a canvas at rest.
STILL_PX = 20


@pytest.fixture
def browser() -> Iterator[Any]:
    """A headless Chromium context with a fresh, empty profile."""
    pytest.importorskip("playwright.sync_api")
    with chromium() as ctx:
        yield ctx


def open_page(ctx: Any, h: AppHandle, n_clients: int, close_notice: bool = True) -> Any:
    """A new tab on the app, connected; the software-WebGL notice closed
    (``close_notice``: it covers the top of the view, a user closes it once)."""
    page = ctx.new_page()
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.goto(f"{h.url}/?{FIXED_DPR}")
    page.get_by_text(PANEL_TITLE).first.wait_for(timeout=PAGE_TIMEOUT_MS)
    page.locator("canvas").first.wait_for(timeout=PAGE_TIMEOUT_MS)
    wait_until(lambda: len(h.server.get_clients()) >= n_clients, what="client registered")
    if close_notice:
        notice = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
        try:
            notice.first.wait_for(timeout=15_000)
        except Exception:  # a GPU, or a Chromium that does not say: nothing to close
            return page
        # not waited for: it fades out while the page draws (a screenshot that counts
        # pixels waits for a still canvas anyway)
        notice.first.locator("button").first.click(force=True)
    return page


def canvas_pixels(page: Any) -> np.ndarray:
    from PIL import Image

    # the page's pixels in the canvas's box (no wait for the element to be "stable", which
    # costs frames of a software renderer)
    png = page.screenshot(clip=page.locator("canvas").first.bounding_box())
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Where two screenshots of the canvas differ (a boolean mask)."""
    return np.abs(a - b).sum(axis=2) > SAME_COLOUR


def central(mask: np.ndarray) -> int:
    """Pixels of ``mask`` in the central half of the canvas (each way)."""
    h, w = mask.shape
    return int(mask[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4].sum())


def save_pixels(path: Any, *images: np.ndarray) -> None:
    """Images side by side in one PNG (masks in white), for a person to look at."""
    from PIL import Image

    rgb = [np.repeat(255 * i[..., None], 3, axis=2) if i.ndim == 2 else i for i in images]
    Image.fromarray(np.hstack(rgb).astype(np.uint8)).save(path)


def settled(page: Any, timeout: float = 90.0) -> np.ndarray:
    """The canvas once three screenshots a moment apart are the same (drawn, not fading
    in, the camera at rest): an idle canvas is the same to the pixel, while a camera
    still gliding to a view the server sent changes only a few hundred pixels a frame,
    which a looser test takes for settled (and then sees everything shift by a pixel)."""
    shots: list[np.ndarray] = [canvas_pixels(page)]

    def same() -> bool:
        page.wait_for_timeout(300)
        shots.append(canvas_pixels(page))
        del shots[:-3]
        return (
            len(shots) == 3
            and shots[-1].std() > 10
            and all(changed(a, b).sum() <= STILL_PX for a, b in itertools.pairwise(shots))
        )

    wait_until(same, timeout=timeout, what="the canvas settles")
    return shots[-1]


def pixels_go(page: Any, before: np.ndarray, hide: Any, at_least: int, where=None):
    """Hide a kind (``hide()``) and wait until at least ``at_least`` pixels differ from
    ``before`` (counted by ``where``, default: over the whole canvas); the mask of the
    pixels that went and the canvas without the kind."""
    hide()
    now: list[np.ndarray] = [before]

    def went() -> bool:
        now[0] = canvas_pixels(page)
        m = changed(now[0], before)
        return (int(m.sum()) if where is None else where(m)) >= at_least

    wait_until(went, timeout=90, what="the kind's pixels go")
    return changed(now[0], before), now[0]


def pixels_come_back(
    page: Any, before: np.ndarray, gone: np.ndarray, show: Any, what: str, artifacts
) -> None:
    """Show the kind again (``show()``) and wait until the pixels that went (``gone``)
    are as in ``before`` again: all but 2 % of them (an edge's antialiasing); the canvas
    then. Only those pixels: the rest of the canvas is another kind's business."""
    show()
    now: list[np.ndarray] = [before]

    def back() -> bool:
        now[0] = canvas_pixels(page)
        return float(changed(now[0], before)[gone].mean()) < 0.02

    try:
        wait_until(back, timeout=90, what=f"{what}: the pixels that went come back")
    except AssertionError:
        save_pixels(artifacts / f"browser_not_back_{what}.png", before, now[0], gone)
        raise
    return now[0]


def project(camera: Any, p: np.ndarray) -> tuple[float, float]:
    """World point -> canvas pixel, from the camera the browser reported (OpenCV
    convention: x right, y down, z forward; ``fov`` vertical)."""
    R = tf.matrix_from_quat(np.asarray(camera.wxyz))
    pc = R.T @ (np.asarray(p, dtype=np.float64) - camera.position)
    f = 0.5 * camera.image_height / np.tan(camera.fov / 2)
    return camera.image_width / 2 + f * pc[0] / pc[2], camera.image_height / 2 + f * pc[1] / pc[2]


@pytest.mark.timeout(900)  # three cases planned and drawn by a software renderer
def test_first_frame_status_framing_legend_and_comparison(browser: Any, artifacts) -> None:
    h = start_app("case1_ceiling", port=0, plan=False)
    try:
        page = open_page(browser, h, 1)
        # before the first plan the page says the work is under way, not "ready"
        busy = re.compile(r"Planning…|Starting the planner|Compiling the planner")
        page.get_by_text(busy).first.wait_for(timeout=PAGE_TIMEOUT_MS)
        assert page.get_by_text("Ready:").count() == 0
        page.screenshot(path=str(artifacts / "browser_0_before_the_first_plan.png"))
        h.session.start()
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        page.get_by_text("Ready:").first.wait_for(timeout=PAGE_TIMEOUT_MS)
        # the fields-off plan's collisions, in words, in the page
        page.get_by_text("With the fields off it collides").first.wait_for(timeout=PAGE_TIMEOUT_MS)
        assert page.get_by_text(re.compile(r"wrist \(link5\) hits flank")).count() >= 1
        robot = h.app.drawing.robot_base
        path_button = page.get_by_role("button", name="Planned path", exact=True)
        hidden_path_button = page.get_by_role("button", name="Planned path (hidden)")
        reach_button = page.get_by_role("button", name="Reachable area", exact=True)
        hidden_reach_button = page.get_by_role("button", name="Reachable area (hidden)")
        for i, case in enumerate(PAPER_CASES):
            if i:  # the case picker (the shared widget the page shows)
                g = h.session.generation
                h.app.controls.scene.case.value = case
                h.app.wait_drawn(g + 1, timeout=60)
                page.get_by_text(f"Opened '{case}'").first.wait_for(timeout=PAGE_TIMEOUT_MS)
            shown = settled(page)
            page.screenshot(path=str(artifacts / f"browser_1_{case}.png"))
            if not i:
                shown = first_view(page, h, shown, artifacts)
            # the robot is in the middle of the view: its pixels fill the central region
            robot_went, no_robot = pixels_go(
                page, shown, lambda: setattr(robot, "visible", False), 3000, central
            )
            n = central(robot_went)
            assert n >= 3000, f"{case}: {n} robot pixels in the central region"
            # and the path is in the view: the legend's button hides it (its pixels go)
            path_went, _ = pixels_go(page, no_robot, lambda: path_button.click(force=True), 150)
            save_pixels(
                artifacts / f"browser_1_{case}_robot_and_path.png", shown, robot_went, path_went
            )
            robot.visible = True
            if i:
                hidden_path_button.click(force=True)
                path_button.wait_for()
                continue
            # case 1: the legend's button shows the path again, the robot is shown
            # again: their pixels come back
            shown = pixels_come_back(
                page, shown, robot_went | path_went, lambda: hidden_path_button.click(force=True), "robot and path",
                artifacts,
            )  # fmt: skip
            # another of the legend's kinds (off at first): its pixels come and go again
            reach_came, _ = pixels_go(
                page, shown, lambda: hidden_reach_button.click(force=True), 400
            )
            pixels_come_back(
                page, shown, reach_came, lambda: reach_button.click(force=True),
                "reachable area hidden again", artifacts,
            )  # fmt: skip
    finally:
        h.stop()


def first_view(page: Any, h: AppHandle, shown: np.ndarray, artifacts) -> np.ndarray:
    """The first frame of case 1 is worth the wait: the reach dots are off (their legend
    button says hidden), the work surface fills a good part of the view, and the path is
    drawn unhidden along its whole length (its pixels lie along the path's projection
    with the robot, the obstacles and the fields all shown). The canvas afterwards."""
    assert page.get_by_role("button", name="Reachable area (hidden)").count() == 1
    assert not h.app.reach_view.layer.visible
    # the work surface: hiding it changes a good share of the canvas
    surface = h.app.view._drawn["ceiling"].handle
    went, _ = pixels_go(page, shown, lambda: setattr(surface, "visible", False), 1)
    page.wait_for_timeout(500)
    went = changed(canvas_pixels(page), shown)
    assert went.mean() >= 0.08, f"the ceiling is {went.mean():.1%} of the first view"
    shown = pixels_come_back(
        page, shown, went, lambda: setattr(surface, "visible", True), "work surface", artifacts
    )
    # the path: its pixels go where its projection is, nearly everywhere along it
    path_button = page.get_by_role("button", name="Planned path", exact=True)
    path_went, _ = pixels_go(page, shown, lambda: path_button.click(force=True), 150)
    camera = next(iter(h.app.server.get_clients().values())).camera
    spots = np.asarray(h.app.result.traj.spot)[:: max(1, len(h.app.result.traj.spot) // 200)]
    sx, sy = path_went.shape[1] / camera.image_width, path_went.shape[0] / camera.image_height
    near = np.zeros(path_went.shape, dtype=bool)
    ys, xs = np.nonzero(path_went)
    for dy in range(-4, 5):  # a path pixel within 4 px of a projected spot counts
        for dx in range(-4, 5):
            near[np.clip(ys + dy, 0, near.shape[0] - 1), np.clip(xs + dx, 0, near.shape[1] - 1)] = (
                True
            )
    seen, inside = 0, 0
    for p in spots:
        u, v = project(camera, p)
        x, y = int(np.rint(u * sx)), int(np.rint(v * sy))
        if 0 <= x < near.shape[1] and 0 <= y < near.shape[0]:
            inside += 1
            seen += bool(near[y, x])
    save_pixels(artifacts / "browser_1_first_view_path.png", shown, path_went)
    assert inside >= 0.95 * len(spots), f"{inside} of {len(spots)} path samples in the view"
    assert seen >= 0.85 * inside, f"the path is drawn unhidden at {seen} of {inside} samples"
    hidden = page.get_by_role("button", name="Planned path (hidden)")
    return pixels_come_back(page, shown, path_went, lambda: hidden.click(force=True), "path", artifacts)  # fmt: skip


def gizmo_arrow(camera: Any, gizmo: Any, box: dict, margin: float = 20.0):
    """The gizmo's arrow to drag: the least foreshortened of its three whose grip
    (three quarters along it) and the drag's end are inside the canvas, ``margin`` px
    from its edges; (axis, the grip in page px, the arrow's direction on the page)."""
    c = np.asarray(gizmo.position, dtype=np.float64)
    sx, sy = box["width"] / camera.image_width, box["height"] / camera.image_height
    best = None
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = gizmo.scale
        u0, v0 = project(camera, c + 0.75 * e)
        u1, v1 = project(camera, c + 0.95 * e)
        grip = np.array([box["x"] + u0 * sx, box["y"] + v0 * sy])
        d = np.array([(u1 - u0) * sx, (v1 - v0) * sy])
        end = grip + d / np.linalg.norm(d) * DRAG_PX
        inside = all(
            box["x"] + margin <= p[0] <= box["x"] + box["width"] - margin
            and box["y"] + margin <= p[1] <= box["y"] + box["height"] - margin
            for p in (grip, end)
        )
        if inside and (best is None or np.linalg.norm(d) > np.linalg.norm(best[2])):
            best = (axis, grip, d)
    assert best is not None, (
        f"no gizmo arrow inside the view (gizmo at {c}, camera at {camera.position})"
    )
    return best[0], best[1], best[2] / np.linalg.norm(best[2])


#: How far the mouse drags a gizmo's arrow (px, in three moves: each move re-plans).
DRAG_PX = 81.0


def test_typed_position_drag_and_a_second_tab(app: AppHandle, browser: Any, artifacts) -> None:
    h = app
    page = open_page(browser, h, 1)
    # an obstacle's position typed in the page: it moves there and re-plans
    h.app.select_obstacle("ventilator")
    x_input = page.locator(f"[id='{h.app.controls.obstacles.position._impl.uuid}']")
    x_input.wait_for(timeout=PAGE_TIMEOUT_MS)
    x0 = float(h.session.scene.obstacle("ventilator").T_world_obstacle[0, 3])
    g = h.session.generation
    x_input.fill(f"{1e3 * x0 + 80:.0f}")
    x_input.press("Tab")
    wait_until(lambda: h.session.generation > g, timeout=60, what="the typed edit")
    r = h.app.wait_drawn(timeout=60)
    x1 = float(r.scene.obstacle("ventilator").T_world_obstacle[0, 3])
    assert x1 == pytest.approx(round(1e3 * x0 + 80) / 1e3, abs=1e-9)
    assert r.traj is not None and r.traj.obstacle_names == tuple(o.name for o in r.scene.obstacles)
    np.testing.assert_allclose(h.app.view._drawn["ventilator"].handle.position[0], x1, atol=1e-5)

    # a GUI button in the page re-plans: add a box (in free space in front of the robot)
    n = len(h.session.scene.obstacles)
    g = h.session.generation
    page.get_by_role("button", name="box", exact=True).click()
    wait_until(lambda: h.session.generation > g, timeout=60, what="the button's edit")
    r = h.app.wait_drawn(timeout=60)
    assert len(r.scene.obstacles) == n + 1 and r.scene.obstacles[-1].shape == "box"
    assert h.app.actions.selected_obstacle == "box" and h.app.view.obstacle_gizmo.visible
    assert not h.app.view.waypoint_gizmo.visible

    # drag a gizmo arrow with the mouse: the box moves along it and it re-plans (the
    # software-WebGL notice gone: nothing covers the view where the mouse goes)
    page.locator(".mantine-Notification-root").first.wait_for(state="detached")
    contrast = settled(page).std()
    client = next(iter(h.server.get_clients().values()))
    gizmo = h.app.view.obstacle_gizmo
    c = np.array(gizmo.position)
    axis, start, d = gizmo_arrow(client.camera, gizmo, page.locator("canvas").first.bounding_box())
    g = h.session.generation
    page.mouse.move(*start)
    page.mouse.down()
    for i in range(1, 4):  # each move re-plans and redraws: few, large steps
        page.mouse.move(*(start + d * DRAG_PX * i / 3))
    page.mouse.up()
    wait_until(lambda: h.session.generation > g, timeout=60, what="the drag's edit")
    wait_until(lambda: not h.app.wire.dragging, timeout=60, what="the drag's end")
    r = h.app.wait_drawn(timeout=60)
    T = r.scene.obstacle("box").T_world_obstacle
    others = [k for k in range(3) if k != axis]
    assert T[axis, 3] - c[axis] > 0.01, (
        f"the box moved {T[axis, 3] - c[axis]:+.4f} m along axis {axis}"
    )
    np.testing.assert_allclose(T[others, 3], c[others], atol=1e-4)  # only along the arrow
    np.testing.assert_allclose(h.app.view._drawn["box"].handle.position, T[:3, 3], atol=1e-5)
    page.screenshot(path=str(artifacts / "browser_3_after_drag.png"))

    # a second tab joins the same scene and sees the same plan
    page2 = open_page(browser, h, 2, close_notice=False)
    page2.get_by_text(f"{r.traj.n_steps} steps").first.wait_for()
    assert len(h.server.get_clients()) == 2
    # the first tab closed (two software renderers share two busy cores), the second
    # draws the scene: as much contrast as the first (a tab still fading in is grey)
    page.close()
    wait_until(lambda: len(h.server.get_clients()) == 1, timeout=60, what="the closed tab leaves")
    wait_until(
        lambda: canvas_pixels(page2).std() > 0.8 * contrast, timeout=90,
        what="the second tab draws the scene",
    )  # fmt: skip
    page2.screenshot(path=str(artifacts / "browser_4_second_tab.png"))
