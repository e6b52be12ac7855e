"""The Coat tab: the coat a coverage path lays, and its region and passes edited.

- the coat's numbers (mean, CV, min, max, % within tolerance, uncovered area, overspray,
  paint, m²/h, cycle time) for the plan and, beside them, for the plan with the fields
  off (and what that one hits); the colour scale in µm; the thickness maps in the view
  (:class:`~app.viewer.coat.CoatView`), the fields-off one beside the plan's;
- the passes: spacing (mm, or auto from the spray model), angle in the surface (deg),
  overspray (mm, or auto), pattern, edge pass;
- the region: its corners (pick one, drag its gizmo: it stays on the surface; insert
  after, delete), a region made from the waypoints' area, back to waypoints; a
  shift-click on a work surface adds or removes that triangle (a triangle region, the
  way to pick part of a mesh).

The spray's own parameters (width, beta, flow...) are rows of the parameter table, in
the Parameters tab. Every edit goes through the session (undoable) and re-plans; the
coat is drawn when the plan is (:attr:`CoverageControls.drawn_at`).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import viser

from app.viewer import coverage_edits as edits
from app.viewer import palette
from app.viewer.actions import Actions
from app.viewer.clouds import ray_mesh
from app.viewer.coat import CoatView, legend_html
from app.viewer.session import PlanResult
from app.viewer.wiring import Client, set_options, set_value
from ff3d.errors import SceneError
from ff3d.geometry import transforms as tf
from ff3d.planning.trajectory import Trajectory
from ff3d.scene import Scene
from ff3d.scene.model import COVERAGE_PATTERNS

NONE = "(none)"


def coat_markdown(traj: Trajectory | None, off: Trajectory | None) -> str:
    """The coat's numbers for the panel (the fields-off plan's beside them)."""
    if traj is None or traj.coat is None:
        return "*No coat: the path is waypoints. Make a region below to coat one.*"
    st = traj.coat.statistics
    lines = [
        f"**Coat**: mean {st['mean_um']:.1f} µm, CV {100 * (st['cv'] or 0):.1f} %, "
        f"min {st['min_um']:.1f}, max {st['max_um']:.1f} µm",
        f"within {st['target_dry_um']:g} µm ± {100 * st['tolerance']:g} %: "
        f"**{100 * st['within_tolerance_frac']:.1f} %** of {st['region_area_m2']:.3f} m²; "
        f"uncovered {st['uncovered_m2']:.4f} m²",
        f"overspray {100 * (st['overspray_frac'] or 0):.0f} %, paint {st['paint_l']:.3f} L, "
        f"{st['m2_per_h'] or 0:.2f} m²/h, cycle {st['cycle_time_s']:.1f} s; "
        f"{st['passes']} passes {1e3 * st['spacing_m']:.1f} mm apart",
    ]
    if off is not None and off.coat is not None:
        so = off.coat.statistics
        hits = (
            "" if off.verification is None else f", {len(off.verification.collisions)} collisions"
        )
        stop = "" if off.completed else f", stops at step {off.n_steps} (IK)"
        lines.append(
            f"**Fields off**: {100 * so['within_tolerance_frac']:.1f} % within tolerance, "
            f"mean {so['mean_um']:.1f} µm, min {so['min_um']:.1f} µm{hits}{stop}"
        )
    return "  \n".join(lines)


def region_corners(scene: Scene) -> list[tuple[float, ...]]:
    c = None if scene.path is None else scene.path.coverage
    return [] if c is None else list(c.region)


def pick_face(scene: Scene, origin: Any, direction: Any) -> tuple[str, int] | None:
    """The work surface and triangle a ray meets first (in the obstacle's own frame, as
    the app's picking does; a scan's fitted surface), or None."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    best: tuple[float, str, int] | None = None
    for i, spec in enumerate(scene.obstacles):
        if not spec.work_surface:
            continue
        mesh = ray_mesh(scene, i)
        T = tf.invert(spec.T_world_obstacle)
        o_l, d_l = T[:3, :3] @ o + T[:3, 3], T[:3, :3] @ d
        locs, _, tri = mesh.ray.intersects_location([o_l], [d_l], multiple_hits=True)
        for p, f in zip(locs, tri):
            t = float((p - o_l) @ d_l)
            if t > 1e-9 and (best is None or t < best[0]):
                best = (t, spec.name, int(f))
    return None if best is None else (best[1], best[2])


@dataclass
class CoverageControls:
    actions: Actions
    server: viser.ViserServer
    view: CoatView
    stats: viser.GuiMarkdownHandle
    legend: viser.GuiHtmlHandle
    show_off: viser.GuiCheckboxHandle
    auto_spacing: viser.GuiCheckboxHandle
    spacing: viser.GuiNumberHandle
    angle: viser.GuiSliderHandle
    auto_overspray: viser.GuiCheckboxHandle
    overspray: viser.GuiNumberHandle
    pattern: viser.GuiDropdownHandle[str]
    edge_pass: viser.GuiCheckboxHandle
    corner: viser.GuiDropdownHandle[str]
    gizmo: viser.TransformControlsHandle
    corners: Any = None  # the corner markers (a point cloud)
    selected: int | None = None
    drawn_generation: int = 0
    #: generation -> perf_counter() when its coat was drawn (the bench reads it)
    drawn_at: dict[int, float] = field(default_factory=dict)
    _lock: threading.RLock = field(default_factory=threading.RLock)

    # -- the scene's values --------------------------------------------------------------
    def sync(self, scene: Scene) -> None:
        """Show ``scene``'s coverage in the widgets and its corners in the view."""
        c = None if scene.path is None else scene.path.coverage
        with self.actions.wire.quiet():
            set_value(self.auto_spacing, c is None or c.spacing_m is None)
            if c is not None and c.spacing_m is not None:
                set_value(self.spacing, round(1e3 * c.spacing_m, 3))
            set_value(self.auto_overspray, c is None or c.overspray_m is None)
            if c is not None and c.overspray_m is not None:
                set_value(self.overspray, round(1e3 * c.overspray_m[0], 3))
            if c is not None:
                set_value(self.pattern, c.pattern)
                set_value(self.edge_pass, c.edge_pass)
                if c.angle_rad is not None:
                    set_value(self.angle, round(math.degrees(c.angle_rad), 3))
            pts = region_corners(scene)
            if self.selected is not None and self.selected >= len(pts):
                self.selected = None
            set_options(self.corner, (NONE, *[str(i + 1) for i in range(len(pts))]))
            set_value(self.corner, NONE if self.selected is None else str(self.selected + 1))
        self._draw_corners(pts)

    def _draw_corners(self, pts: list[tuple[float, ...]]) -> None:
        with self._lock:
            if self.corners is not None:
                self.corners.remove()
                self.corners = None
            if pts:
                self.corners = self.server.scene.add_point_cloud(
                    "/coat/corners", np.array(pts), palette.COAT_CORNER, point_size=0.03,
                    point_shape="circle",
                )  # fmt: skip
            dragging = "corner" in self.actions.wire.dragging
            if self.selected is not None and self.selected < len(pts) and not dragging:
                self.gizmo.position = np.asarray(pts[self.selected], dtype=np.float64)
            self.gizmo.visible = self.selected is not None and self.selected < len(pts)

    # -- plans ---------------------------------------------------------------------------
    def on_result(self, result: PlanResult, what: str) -> None:
        """Draw the coat of a plan (and the fields-off one) as it comes; an older
        generation is never drawn over a newer one."""
        with self._lock:
            if result.generation < self.drawn_generation:
                return
            if what == "plan":
                self.view.set_plan(result.traj)
                self.drawn_generation = result.generation
                self.drawn_at[result.generation] = time.perf_counter()
                for g in [g for g in self.drawn_at if g < result.generation - 64]:
                    del self.drawn_at[g]
                self._show_angle(result.traj)
            elif what in ("compare", "compare_verify"):
                self.view.set_compare(result.compare)
            traj = result.traj
            if traj is not None and traj.coat is not None:
                self.legend.content = legend_html(
                    traj.coat.spray.target_dry_um, traj.coat.spray.tolerance
                )
            self.stats.content = coat_markdown(traj, result.compare)

    def _show_angle(self, traj: Trajectory | None) -> None:
        """The passes' angle the plan used (a ``direction`` given as a vector, or the
        default long axis, is shown as the angle it came to)."""
        if traj is None or traj.path.coverage is None:
            return
        with self.actions.wire.quiet():
            set_value(self.angle, round(math.degrees(traj.path.coverage.layers[0].angle), 3))

    # -- edits ---------------------------------------------------------------------------
    def _edit(self, change: Any, label: str, **kw: Any) -> int:
        return self.actions._edit(change, label, **kw)

    def set_spacing(self) -> int:
        value = None if self.auto_spacing.value else 1e-3 * float(self.spacing.value)
        return self._edit(
            lambda s: edits.set_spacing(s, value),
            "set pass spacing",
            coalesce=("coverage", "spacing"),
        )

    def set_angle(self, degrees: float) -> int:
        return self._edit(
            lambda s: edits.set_angle(s, math.radians(degrees)), "set pass angle",
            coalesce=("coverage", "angle"),
        )  # fmt: skip

    def set_overspray(self) -> int:
        value = None if self.auto_overspray.value else 1e-3 * float(self.overspray.value)
        return self._edit(
            lambda s: edits.set_overspray(s, value), "set overspray",
            coalesce=("coverage", "overspray"),
        )  # fmt: skip

    def select_corner(self, index: int | None) -> None:
        """Select a corner (its gizmo shows) or none; the list follows."""
        self.selected = index
        with self.actions.wire.quiet():
            set_value(self.corner, NONE if index is None else str(index + 1))
        self._draw_corners(region_corners(self.actions.session.scene))

    def drag_corner(self, pose: tuple[np.ndarray, np.ndarray], serial: int) -> None:
        i = self.selected
        if i is None:
            return
        geometry = self.actions.geometry
        self.actions.session.edit(
            lambda s: edits.move_corner(s, geometry.get(s), i, pose[1]),
            f"move region corner {i + 1}",
            coalesce=("corner", i, serial),
        )

    def insert_corner(self) -> int:
        i = self._selected_corner()
        gen = self._edit(
            lambda s: edits.insert_corner(s, self.actions.geometry.get(s), i), "insert corner"
        )
        self.select_corner(i + 1)
        return gen

    def delete_corner(self) -> int:
        i = self._selected_corner()
        gen = self._edit(lambda s: edits.delete_corner(s, i), "delete corner")
        self.select_corner(None)
        return gen

    def _selected_corner(self) -> int:
        if self.selected is None:
            raise SceneError("path.coverage.region", "pick a corner first (the Corner list)")
        return self.selected

    def from_waypoints(self) -> int:
        return self._edit(
            lambda s: edits.region_from_waypoints(s, self.actions.geometry.get(s)),
            "coat the waypoints' area",
        )

    def to_waypoints(self) -> int:
        self.select_corner(None)
        return self._edit(edits.to_waypoints, "back to waypoints")

    def shift_click(self, origin: Any, direction: Any, client: Client) -> None:
        """A shift-click in the view: add or remove the work-surface triangle under it."""
        scene = self.actions.session.scene
        hit = pick_face(scene, origin, direction)
        if hit is None:
            self.actions.notify("The shift-click met no work surface.", client)
            return
        surface, face = hit
        self._edit(lambda s: edits.toggle_face(s, surface, face), f"toggle triangle {face}")


def build(server: viser.ViserServer, actions: Actions) -> CoverageControls:
    """The Coat tab's widgets, the coat's drawing and their wiring."""
    gui, wire = server.gui, actions.wire
    view = CoatView(server)
    actions.layers["coat"] = view.layer
    stats = gui.add_markdown(coat_markdown(None, None))
    legend = gui.add_html(legend_html(100.0, 0.2))
    show_off = gui.add_checkbox(
        "Show the fields-off coat", True, hint="beside the plan's: the coat without avoidance, "
        "red dots where that plan collides",
    )  # fmt: skip
    with gui.add_folder("Passes"):
        auto_spacing = gui.add_checkbox("Spacing from the spray (auto)", True)
        spacing = gui.add_number("Pass spacing (mm)", 50.0, min=1.0, max=2000.0, step=0.5)
        angle = gui.add_slider("Pass angle (deg)", -180.0, 180.0, 1.0, 0.0)
        auto_overspray = gui.add_checkbox("Overspray half the width (auto)", True)
        overspray = gui.add_number("Overspray (mm)", 50.0, min=0.0, max=2000.0, step=1.0)
        pattern = gui.add_dropdown("Pattern", COVERAGE_PATTERNS, initial_value="raster")
        edge_pass = gui.add_checkbox("Edge pass first", False)
    with gui.add_folder("Region"):
        corner = gui.add_dropdown("Corner", (NONE,), initial_value=NONE)
        insert = gui.add_button("Insert corner after", icon=viser.Icon.PLUS)
        delete = gui.add_button("Delete corner", icon=viser.Icon.TRASH)
        from_wp = gui.add_button("Coat the waypoints' area", icon=viser.Icon.PAINT)
        to_wp = gui.add_button("Back to waypoints", icon=viser.Icon.ROUTE)
        gui.add_markdown("*Shift-click a work surface to add or remove a triangle.*")
    gizmo = server.scene.add_transform_controls(
        "/edit/corner_gizmo", scale=0.15, disable_rotations=True, visible=False, depth_test=False
    )
    c = CoverageControls(
        actions, server, view, stats, legend, show_off, auto_spacing, spacing, angle,
        auto_overspray, overspray, pattern, edge_pass, corner, gizmo,
    )  # fmt: skip
    wire.on_change(show_off, "Show the fields-off coat", lambda v: view.show_compare(bool(v)))
    for h in (auto_spacing, spacing):
        wire.on_change(h, "Pass spacing", lambda _: c.set_spacing())
    wire.on_change(angle, "Pass angle", lambda v: c.set_angle(float(v)))
    for h in (auto_overspray, overspray):
        wire.on_change(h, "Overspray", lambda _: c.set_overspray())
    wire.on_change(
        pattern, "Pattern",
        lambda v: c._edit(lambda s: edits.with_coverage(s, pattern=str(v)), "set pattern"),
    )  # fmt: skip
    wire.on_change(
        edge_pass, "Edge pass",
        lambda v: c._edit(lambda s: edits.with_coverage(s, edge_pass=bool(v)), "edge pass"),
    )  # fmt: skip
    wire.on_change(corner, "Corner", lambda v: c.select_corner(None if v == NONE else int(v) - 1))
    wire.on_click(insert, "Insert corner", lambda _: c.insert_corner())
    wire.on_click(delete, "Delete corner", lambda _: c.delete_corner())
    wire.on_click(from_wp, "Coat the waypoints' area", lambda _: c.from_waypoints())
    wire.on_click(to_wp, "Back to waypoints", lambda _: c.to_waypoints())
    wire.on_drag(gizmo, "corner", "Move corner", c.drag_corner)
    wire.on_scene_click(server.scene, c.shift_click, modifier="shift")
    session = actions.session
    session.subscribe(c.on_result)
    session.on_scene_change(lambda scene, _gen: c.sync(scene))
    c.sync(session.scene)
    return c
