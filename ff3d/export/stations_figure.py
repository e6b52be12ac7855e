"""Figures of a reach study and of a job of several stations, as PNG bytes.

- :func:`place_figure_png`: the heat map of ``reach_frac`` over the floor (each grid
  cell coloured by its best base), the area the base may stand in, the target points
  seen from above and the best base;
- :func:`cover_figure_png`: the job seen from above (the stations in their order, the
  route, each target point coloured by the station that paints it) and the union coat on
  the target unfolded (every patch laid side by side as seen from the front), coloured
  about the target film with the tolerance band's edges as contours.

matplotlib is imported inside the functions (``import ff3d`` stays light) and the figures
are drawn on the Agg canvas, never through pyplot (safe from a server thread).
"""

from __future__ import annotations

import io
import os
from typing import Any

import numpy as np

from ff3d.data import write_atomic
from ff3d.stations.cover import CoverResult
from ff3d.stations.place import PlaceResult


def _figure(w: float, h: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _heat(ax: Any, result: PlaceResult, alpha: float = 1.0) -> Any:
    """The heat map on ``ax`` (world x, y), the area outlined; the image for a colour bar."""
    hm = result.heat_map()
    frac = np.array([[np.nan if v is None else v for v in row] for row in hm["reach_frac"]])
    x0, y0, g = hm["origin"][0], hm["origin"][1], hm["cell_m"]
    extent = (x0, x0 + g * hm["columns"], y0, y0 + g * hm["rows"])
    im = ax.imshow(frac, origin="lower", extent=extent, cmap="viridis", vmin=0.0,
                   vmax=max(1e-9, float(np.nanmax(frac)) if np.isfinite(frac).any() else 1.0),
                   alpha=alpha, interpolation="nearest")  # fmt: skip
    st = result.scene.stations
    assert st is not None
    ring = np.vstack([st.area, st.area[:1]])
    ax.plot(ring[:, 0], ring[:, 1], color="k", lw=1.0)
    return im


def place_figure_png(result: PlaceResult) -> bytes:
    """The reach study's heat map (module docstring) as PNG bytes."""
    fig = _figure(10.0, 4.5)
    ax = fig.subplots()
    im = _heat(ax, result)
    t = result.targets.points
    ax.scatter(t[:, 0], t[:, 1], s=2, c="0.5", label="target points (seen from above)")
    best = int(result.ranking[0])
    b = result.candidates.xy[best]
    ax.plot(b[0], b[1], "*", color="r", ms=12, label=f"best base: reach {100 * result.reach_frac[best]:.0f} %")  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(
        f"{result.scene.name}: share of the {len(result.targets)} target points reached per base "
        f"(best turn and height per cell); {len(result.candidates)} bases, "
        f"{result.checks_per_s:,.0f} checks/s",
        fontsize="small",
    )
    fig.colorbar(im, ax=ax, label="reach_frac", shrink=0.8)
    return _png(fig)


def write_place_figure(result: PlaceResult, path: str | os.PathLike[str]) -> None:
    """Write :func:`place_figure_png` to ``path`` atomically."""
    write_atomic(path, place_figure_png(result))


def _top_view(ax: Any, result: CoverResult) -> None:
    _heat(ax, result.placement, alpha=0.35)
    t = result.placement.targets.points
    who = result.share.target_station
    ax.scatter(t[:, 0], t[:, 1], s=3, c=np.where(who >= 0, who, -1), cmap="tab10", vmin=-1, vmax=9)
    P = np.array([p.T_world_base[:3, 3] for p in result.stations]).reshape(-1, 3)
    order = result.job["order"]
    if len(order) > 1:
        ax.plot(P[order, 0], P[order, 1], "--", color="k", lw=0.8)
    for rank, k in enumerate(order):
        ax.plot(P[k, 0], P[k, 1], "o", color="k", ms=7)
        ax.annotate(f"{rank + 1}", P[k, :2], xytext=(4, 4), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    sc = result.set_cover
    ax.set_title(
        f"{result.station_count} stations (LP bound {sc.lp_bound:.2f}, {sc.method}), in their "
        f"order; targets coloured by station",
        fontsize="small",
    )


def _unfolded(fig: Any, ax: Any, result: CoverResult) -> None:
    coat, st = result.coat, result.coat.statistics
    s = coat.surface
    um = coat.dry_m * 1e6
    target, tol = coat.spray.target_dry_um, coat.spray.tolerance
    lo, hi = target * (1 - 2 * tol), target * (1 + 2 * tol)
    ax.set_facecolor("0.9")
    keep = s.in_region[s.faces].all(axis=1)
    tpc = ax.tripcolor(s.uv[:, 0], s.uv[:, 1], s.faces[keep], np.clip(um, lo, hi),
                       shading="gouraud", cmap="RdBu", vmin=lo, vmax=hi)  # fmt: skip
    ax.tricontour(s.uv[:, 0], s.uv[:, 1], s.faces[keep], um,
                  levels=[target * (1 - tol), target * (1 + tol)], colors="k", linewidths=0.4)  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("unfolded, as seen from the front (m)")
    ax.set_ylabel("height (m)")
    ax.set_title(
        f"union coat: mean {st['mean_um']:.0f} µm, CV {100 * (st['cv'] or 0):.1f} %, "
        f"{100 * st['within_tolerance_frac']:.1f} % within {target:g} µm ± {100 * tol:g} %, "
        f"{result.collisions} collisions, job {result.job['total_time_s'] / 3600:.2f} h",
        fontsize="small",
    )
    fig.colorbar(tpc, ax=ax, label="dry film (µm)", shrink=0.8, extend="both")


def cover_figure_png(result: CoverResult) -> bytes:
    """The job's figure (module docstring) as PNG bytes."""
    fig = _figure(12.0, 7.5)
    top, bottom = fig.subplots(2, 1, height_ratios=[1.0, 1.2])
    _top_view(top, result)
    _unfolded(fig, bottom, result)
    return _png(fig)


def write_cover_figure(result: CoverResult, path: str | os.PathLike[str]) -> None:
    """Write :func:`cover_figure_png` to ``path`` atomically."""
    write_atomic(path, cover_figure_png(result))


__all__ = ["cover_figure_png", "place_figure_png", "write_cover_figure", "write_place_figure"]
