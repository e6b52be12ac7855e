"""The coat in the 3D view: the dry film thickness of the plan as a colour map on the
work surface, the region's outline and corners, and the fields-off plan's coat beside it
with the spots where that plan collides.

The map is the coat's refined surface (:mod:`ff3d.coverage.coat`) over the path's extent and
a spray width around it, sent once per plan as a mesh with vertex colours, lifted
:data:`LIFT_M` off the surface along its normals so that it never flickers against it (off
a scanned work surface's fitted surface: out of its points' noise too, :func:`lift_m`). Its
colours run through :func:`coat_rgb` (red thin, white on target, blue thick; the surface's
own grey where no paint landed), the same scale the legend (:func:`legend_html`) and the
plan's figure use. Everything hangs from one frame, the legend's ``coat`` layer.
"""

from __future__ import annotations

import itertools
import threading
from typing import Any

import numpy as np
import trimesh
import viser

from app.viewer import clouds, palette
from ff3d.coverage.rasters import CoverageLayout
from ff3d.geometry.transforms import FloatArray
from ff3d.planning.trajectory import Trajectory

#: The map floats this far off the surface, along its normals (m).
LIFT_M = 0.002
#: The fields-off coat is drawn beside the plan's, this far past its edge (m).
BESIDE_GAP_M = 0.08
#: Below this fraction of the target the surface counts as bare.
BARE = 0.02


def coat_range(target_um: float, tolerance: float) -> tuple[float, float]:
    """The colour scale's ends (µm): the tolerance band twice over, as in the figure."""
    return target_um * (1 - 2 * tolerance), target_um * (1 + 2 * tolerance)


def coat_rgb(dry_um: FloatArray, target_um: float, tolerance: float) -> np.ndarray:
    """uint8 RGB ``(V, 3)`` for film thicknesses: :data:`palette.COAT_SCALE` from the
    scale's low end through the target to its top (linear between its stops),
    :data:`palette.COAT_BARE` where no paint landed."""
    lo, hi = coat_range(target_um, tolerance)
    t = np.asarray(dry_um, dtype=np.float64)
    x = np.clip((t - lo) / (hi - lo), 0.0, 1.0)
    stops = np.array(palette.COAT_SCALE, dtype=np.float64)
    at = np.linspace(0.0, 1.0, len(stops))
    rgb = np.stack([np.interp(x, at, stops[:, c]) for c in range(3)], axis=1)
    rgb[t < BARE * target_um] = palette.COAT_BARE
    return np.asarray(rgb.round().astype(np.uint8))


def legend_html(target_um: float, tolerance: float) -> str:
    """The colour scale as an HTML bar with its ticks in µm (the tolerance band marked)."""
    lo, hi = coat_range(target_um, tolerance)
    stops = ", ".join(palette.hex_rgb(c) for c in palette.COAT_SCALE)
    ticks = [lo, target_um * (1 - tolerance), target_um, target_um * (1 + tolerance), hi]
    labels = "".join(
        f"<span style='position:absolute;left:{100 * (v - lo) / (hi - lo):.1f}%;"
        f"transform:translateX(-50%)'>{v:.0f}</span>"
        for v in ticks
    )
    band = (
        "<div style='position:absolute;left:25%;width:50%;top:0;height:14px;"
        "border-left:1px solid #222;border-right:1px solid #222'></div>"
    )
    return (
        "<div style='font-size:0.8em;margin:2px 4px 14px 4px'>dry film (µm; the lines: "
        f"{target_um:g} µm ± {100 * tolerance:g} %; grey: no paint)"
        f"<div style='position:relative;height:14px;margin-top:2px;"
        f"background:linear-gradient(to right, {stops})'>{band}</div>"
        f"<div style='position:relative;height:12px'>{labels}</div></div>"
    )


def _outline(layout: CoverageLayout, lift: float) -> FloatArray:
    """The region's boundary as line segments ``(n, 2, 3)`` on the surface."""
    segs = []
    for loop in layout.region.outline:
        ring = np.vstack([loop, loop[:1]])
        if layout.patch.curved:  # densified so that it lies on a curved surface
            steps = [np.linspace(a, b, 12, endpoint=False) for a, b in itertools.pairwise(ring)]
            ring = np.vstack([*steps, ring[-1:]])
        P, N, _ = layout.patch.to3d(ring)
        P = P + lift * N
        segs.append(np.stack([P[:-1], P[1:]], axis=1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3))


def lift_m(traj: Trajectory) -> float:
    """How far the map floats off its surface (m): :data:`LIFT_M`, and on a scanned work
    surface's fitted surface beyond its points too (three noise sigmas and half a spacing:
    the scan's points would hide the coat)."""
    scene, layout = traj.scene, traj.path.coverage
    names = [o.name for o in scene.obstacles]
    if layout is None or layout.surface not in names:
        return LIFT_M
    i = names.index(layout.surface)
    if scene.obstacles[i].cloud is None:
        return LIFT_M
    r = clouds.scene_cloud(scene, i).cloud.report
    return LIFT_M + 3.0 * r.noise_m + 0.5 * r.spacing_m


def shown_faces(traj: Trajectory) -> np.ndarray:
    """``(F,)`` the refined surface's triangles the map shows: those over the path's extent
    and a spray width around it (a fitted surface's coat spans the whole scan)."""
    coat, layout = traj.coat, traj.path.coverage
    assert coat is not None and layout is not None
    s = coat.surface
    pq = layout.patch.to2d(np.asarray(s.vertices)[np.asarray(s.faces)].mean(axis=1))
    pad = coat.spray.width_m
    lo, hi = np.asarray(layout.extent[0]) - pad, np.asarray(layout.extent[1]) + pad
    return np.asarray(np.all((pq >= lo) & (pq <= hi), axis=1))


def beside(layout: CoverageLayout) -> FloatArray:
    """Where the fields-off coat is drawn: the plan's map moved along the surface's first
    axis by its own width and a gap (a translation, m)."""
    (p0, _), (p1, _) = layout.extent
    t1, _ = layout.patch.tangents(layout.extent.mean(axis=0, keepdims=True))
    return np.asarray(t1[0] * (p1 - p0 + 2 * BESIDE_GAP_M + 0.2))


class CoatView:
    """The coat's part of the 3D view (thread-safe: plans arrive on worker threads).

    Attributes (live viser handles, read by the tests): ``layer`` (the legend's frame),
    ``map`` and ``region`` (the plan's coat and its region's outline), ``off_map``,
    ``off_region``, ``off_hits`` (the fields-off coat beside it and its collisions),
    ``off_label``.
    """

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self._lock = threading.RLock()
        self.layer = server.scene.add_frame("/coat", show_axes=False)
        self.map: viser.GlbHandle | None = None
        self.region: viser.LineSegmentsHandle | None = None
        self.off_map: viser.GlbHandle | None = None
        self.off_region: viser.LineSegmentsHandle | None = None
        self.off_hits: viser.PointCloudHandle | None = None
        self.off_label: viser.LabelHandle | None = None
        self.colors: np.ndarray | None = None  # the coat's colours, per refined-surface vertex
        self.off_shown = True

    def _draw(self, name: str, traj: Trajectory, shift: FloatArray) -> tuple[Any, Any]:
        coat, layout = traj.coat, traj.path.coverage
        assert coat is not None and layout is not None
        s = coat.surface
        colors = coat_rgb(coat.dry_m * 1e6, coat.spray.target_dry_um, coat.spray.tolerance)
        lift = lift_m(traj)
        faces = np.asarray(s.faces)[shown_faces(traj)]
        used, faces = np.unique(faces, return_inverse=True)
        mesh = trimesh.Trimesh(
            (np.asarray(s.vertices) + lift * np.asarray(s.normals) + shift)[used],
            faces.reshape(-1, 3), vertex_colors=colors[used], process=False,
        )  # fmt: skip
        m = self.server.scene.add_mesh_trimesh(f"/coat/{name}", mesh, cast_shadow=False)
        line = self.server.scene.add_line_segments(
            f"/coat/{name}_region", _outline(layout, lift + LIFT_M) + shift, palette.COAT_REGION,
            thickness=0.004,
        )  # fmt: skip
        if name == "map":
            self.colors = colors
        return m, line

    def set_plan(self, traj: Trajectory | None) -> None:
        """Draw the plan's coat (nothing for a waypoint path); the fields-off one goes."""
        with self._lock:
            self._clear(("map", "region"))
            self.set_compare(None)
            if traj is None or traj.coat is None:
                self.colors = None
                return
            self.map, self.region = self._draw("map", traj, np.zeros(3))

    def set_compare(self, off: Trajectory | None) -> None:
        """The fields-off plan's coat beside the plan's, its colliding spots marked
        (once it is checked exactly)."""
        with self._lock:
            self._clear(("off_map", "off_region", "off_hits", "off_label"))
            if off is None or off.coat is None or off.path.coverage is None:
                return
            shift = beside(off.path.coverage)
            self.off_map, self.off_region = self._draw("off_map", off, shift)
            top = off.coat.surface.vertices.max(axis=0)
            self.off_label = self.server.scene.add_label(
                "/coat/off_label", "coat with the fields off", position=tuple(top + shift),
            )  # fmt: skip
            v = off.verification
            if v is not None and np.any(v.colliding):
                spots = off.spot[np.asarray(v.colliding)] + shift
                self.off_hits = self.server.scene.add_point_cloud(
                    "/coat/off_hits", spots, palette.COLLIDING, point_size=0.012,
                    point_shape="circle",
                )  # fmt: skip
            for h in (self.off_map, self.off_region, self.off_hits, self.off_label):
                if h is not None:
                    h.visible = self.off_shown

    def show_compare(self, shown: bool) -> None:
        with self._lock:
            self.off_shown = shown
            for h in (self.off_map, self.off_region, self.off_hits, self.off_label):
                if h is not None:
                    h.visible = shown

    def _clear(self, names: tuple[str, ...]) -> None:
        for n in names:
            h = getattr(self, n)
            if h is not None:
                h.remove()
                setattr(self, n, None)


__all__ = ["CoatView", "beside", "coat_range", "coat_rgb", "legend_html", "lift_m", "shown_faces"]
