"""``scanned_soffit`` in a real browser (Debian's Chromium driven by Playwright): the page
says it is ready and how many scan points it was sent, and shows the clouds (the level
soffit's points one yellow, the flank's wall through the height ramp to purple); the
legend's "Scan points" button hides them and brings them back. Then a coverage region is
picked on the scan with the mouse: three clicks in the canvas on the soffit's points land
on its fitted plane as waypoints, "Coat the waypoints' area" makes them a region, the
plan is made and drawn: its coat covers the region on the screen and its path is in the
view. The screenshots go to ``artifacts/`` for a person to look at."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import trimesh
from matplotlib.path import Path as Polygon

from app.viewer import AppHandle, camera, clouds, start_app
from tests.app.conftest import FIRST_PLAN_S, wait_until
from tests.app.test_browser import (  # noqa: F401  (browser: the fixture)
    PAGE_TIMEOUT_MS,
    browser,
    changed,
    open_page,
    pixels_come_back,
    pixels_go,
    project,
    save_pixels,
    settled,
)
from tests.app.test_browser import pytestmark as browser_marks

pytestmark = [*browser_marks, pytest.mark.slow]

#: A view of the scans from below, in front and to the left: the soffit above, the
#: flank's wall behind the robot; a ray from here to the soffit's region meets neither
#: the ventilator duct (x > 0.42 m) nor the flank (y < -0.45 m) before the soffit.
LOOK_AT, POSITION = (0.25, -0.1, 2.7), (-0.7, 1.9, 1.45)
#: viridis's top (the level soffit is the highest of the scene's points) and bottom.
YELLOW = np.array([253, 231, 37])
PURPLE = np.array([68, 1, 84])
#: Where the three clicks aim on the soffit (world x, y m; its plane is at z = 3.0 m):
#: inside the scene's own region, so that the new one plans as it does.
TARGETS = ((0.12, -0.38), (0.36, -0.38), (0.36, 0.10))


def near(img: np.ndarray, rgb: np.ndarray, tol: int) -> np.ndarray:
    return np.abs(img - rgb).sum(axis=2) < tol


def yellow(img: np.ndarray) -> np.ndarray:
    return near(img, YELLOW, 60)


def _page_xy(page: Any, cam: Any, p: np.ndarray) -> np.ndarray:
    """World point -> the page's coordinates (px) of the canvas pixel it is drawn on."""
    box = page.locator("canvas").first.bounding_box()
    u, v = project(cam, p)
    return np.array(
        [
            box["x"] + u * box["width"] / cam.image_width,
            box["y"] + v * box["height"] / cam.image_height,
        ]
    )


def _canvas_mask(img: np.ndarray, cam: Any, corners: np.ndarray) -> np.ndarray:
    """The canvas pixels inside the polygon ``corners`` (world, (n, 3)) projects to."""
    h, w = img.shape[:2]
    sx, sy = w / cam.image_width, h / cam.image_height
    poly = Polygon([(u * sx, v * sy) for u, v in (project(cam, c) for c in corners)])
    yy, xx = np.mgrid[0:h, 0:w]
    return poly.contains_points(np.column_stack([xx.ravel() + 0.5, yy.ravel() + 0.5])).reshape(h, w)


def _grown(corners: np.ndarray, by: float) -> np.ndarray:
    """A level rectangle's corners moved ``by`` (m) outwards from its centre."""
    c = corners.mean(axis=0)
    d = corners - c
    d[:, 2] = 0.0
    return corners + by * np.sign(d)


def _points_shown(page: Any, h: AppHandle, artifacts) -> np.ndarray:
    """The clouds on the canvas: the soffit's yellow, the flank's ramp; the legend's
    button hides them and shows them again. The canvas with them."""
    shown = settled(page, timeout=300)
    page.screenshot(path=str(artifacts / "browser_scanned_soffit.png"))
    n_yellow = int(yellow(shown).sum())
    assert n_yellow > 20_000, f"{n_yellow} pixels of the soffit's points"
    n_purple = int(near(shown, PURPLE, 90).sum())  # the bottom of the flank's wall
    assert n_purple > 500, f"{n_purple} purple pixels of the flank's points"
    button = page.get_by_role("button", name="Scan points", exact=True)
    hidden = page.get_by_role("button", name="Scan points (hidden)")
    went, without = pixels_go(
        page, shown, lambda: button.click(force=True), int(0.8 * n_yellow),
        where=lambda m: int((m & yellow(shown)).sum()),
    )  # fmt: skip
    assert yellow(without).sum() < 0.05 * n_yellow
    save_pixels(artifacts / "browser_scanned_soffit_points.png", shown, without, went)
    pixels_come_back(page, shown, went, lambda: hidden.click(force=True), "scan points", artifacts)
    return shown


def _pick_region(page: Any, h: AppHandle) -> list[np.ndarray]:
    """Three clicks in the canvas on the soffit's points (the Coat tab's "Back to
    waypoints" first): each adds a waypoint on the fitted plane where the mouse was."""
    page.get_by_role("tab", name="Coat").click()
    g = h.session.generation
    page.get_by_role("button", name="Back to waypoints").click()
    wait_until(lambda: h.session.generation > g, timeout=60, what="back to waypoints")
    assert h.session.scene.path.coverage is None and not h.session.scene.path.waypoints
    client = next(iter(h.server.get_clients().values()))
    plane = clouds.scene_cloud(h.session.scene, 0).surface
    assert plane is not None and plane.kind == "plane"
    picked = []
    for i, (x, y) in enumerate(TARGETS):
        target = np.array([x, y, 3.0])
        page.mouse.click(*_page_xy(page, client.camera, target))
        try:
            wait_until(
                lambda n=i + 1: len(h.session.scene.path.waypoints) >= n, timeout=60,
                what=f"click {i + 1}'s waypoint",
            )  # fmt: skip
        except AssertionError as e:
            raise AssertionError(f"{e}; the app says: {h.app.messages.markdown.content}") from None
        wps = h.session.scene.path.waypoints
        assert len(wps) == i + 1
        p = np.asarray(wps[-1].point)
        _, d, _ = trimesh.proximity.closest_point(plane.mesh, p[None])
        assert d[0] < 1e-9  # on the fitted plane, not on a noisy point
        assert np.linalg.norm(p - target) < 0.02, f"click {i + 1} landed at {p}, aimed at {target}"
        picked.append(p)
    return picked


#: The first plan, three clicks (each a re-plan), a coverage plan and its exact check,
#: and a software renderer drawing 77,000 points on two busy cores: minutes.
@pytest.mark.timeout(900)
def test_the_scanned_soffit_in_the_browser(browser: Any, artifacts) -> None:  # noqa: F811
    h = start_app("scanned_soffit", port=0)
    try:
        page = open_page(browser, h, 1)
        h.app.wait_drawn(timeout=FIRST_PLAN_S)
        page.get_by_text("Ready:").first.wait_for(timeout=PAGE_TIMEOUT_MS)
        text = "Scan points shown: soffit 39,806 of 39,806, flank 37,893 of 37,893."
        assert page.get_by_text(text).count() == 1
        h.app.cameras.show(lambda aspect: camera.View(np.array(LOOK_AT), np.array(POSITION)))
        _points_shown(page, h, artifacts)

        picked = _pick_region(page, h)
        g = h.session.generation
        page.get_by_role("button", name="Coat the waypoints' area").click()
        r = h.app.wait_drawn(g + 1, timeout=300)
        assert r.error is None and r.traj is not None and r.traj.completed
        region = np.array(r.scene.path.coverage.region)
        lo, hi = np.min(picked, axis=0), np.max(picked, axis=0)
        np.testing.assert_allclose(region[:, :2].min(axis=0), lo[:2], atol=1e-3)
        np.testing.assert_allclose(region[:, :2].max(axis=0), hi[:2], atol=1e-3)
        st = r.traj.coat.statistics
        assert st["within_tolerance_frac"] > 0.95, st
        h.app.wait_verified_shown(r.generation, timeout=300)
        v = h.session.latest.traj.verification
        assert v is not None and v.collisions == []
        cov = h.app.controls.coverage
        wait_until(lambda: cov.drawn_generation >= r.generation, timeout=60, what="coat drawn")
        page.get_by_text(f"{r.traj.n_steps} steps").first.wait_for(timeout=PAGE_TIMEOUT_MS)

        # the plan drawn: the coat covers the region on the screen, the path is in view
        # (the Edit tab's legend hides each: their pixels go)
        page.get_by_role("tab", name="Edit").click()
        shown = settled(page, timeout=300)
        page.screenshot(path=str(artifacts / "browser_scanned_soffit_coat.png"))
        client = next(iter(h.server.get_clients().values()))
        inside = _canvas_mask(shown, client.camera, region)
        coat = page.get_by_role("button", name="Coat (dry film)", exact=True)
        coat_went, no_coat = pixels_go(
            page, shown, lambda: coat.click(force=True), int(0.6 * inside.sum()),
            where=lambda m: int((m & inside).sum()),
        )  # fmt: skip
        frac = float(coat_went[inside].mean())
        assert frac > 0.6, f"the coat covers {frac:.0%} of the region's {inside.sum()} pixels"
        # the path runs on the fitted plane, among the soffit's points: they hide first
        points = page.get_by_role("button", name="Scan points", exact=True)
        pixels_go(
            page, no_coat, lambda: points.click(force=True), int(0.5 * yellow(no_coat).sum()),
            where=lambda m: int((m & yellow(no_coat)).sum()),
        )  # fmt: skip
        bare = settled(page, timeout=300)
        path = page.get_by_role("button", name="Planned path", exact=True)
        path_went, _ = pixels_go(page, bare, lambda: path.click(force=True), 300)
        near_region = _canvas_mask(shown, client.camera, _grown(region, 0.1))
        n_path = int(path_went.sum())
        assert (path_went & near_region).sum() > 0.8 * n_path, "the path is on the region"
        save_pixels(
            artifacts / "browser_scanned_soffit_coat_and_path.png", shown, coat_went, path_went
        )
    finally:
        h.stop()
