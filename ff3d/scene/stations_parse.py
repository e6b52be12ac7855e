"""Reading the scene's ``stations`` section and a coverage target's ``faces_facing``
(:mod:`ff3d.scene.stations` holds what they become), every value checked where it is,
every error naming its field (``stations.area[2]``)."""

from __future__ import annotations

import math
from typing import Any

from ff3d.scene.document import Doc, read_vector
from ff3d.scene.stations import MAX_CANDIDATES, FacesFacing, StationsSpec


def _polygon_area(P: list[tuple[float, float]]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(P, P[1:] + P[:1]))


def _crossing(P: list[tuple[float, float]]) -> tuple[int, int] | None:
    """Two edges of the polygon that cross, or None."""

    def orient(a: Any, b: Any, c: Any) -> float:
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    n = len(P)
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        for j in range(i + 2, n):
            if (j + 1) % n == i:
                continue
            c, d = P[j], P[(j + 1) % n]
            if orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0:
                return i, j
    return None


def _area(s: Doc) -> tuple[tuple[float, float], ...]:
    raw = s.raw("area")
    if not isinstance(raw, list) or len(raw) < 3:
        s.fail("area", f"a floor polygon needs at least 3 corners [x, y], got {raw!r}")
    pts = [read_vector(p, 2, s.path(f"area[{i}]"), s.source) for i, p in enumerate(raw)]
    P = [(float(p[0]), float(p[1])) for p in pts]
    for i, p in enumerate(P):
        if math.dist(p, P[i - 1]) < 1e-6:
            s.fail(f"area[{i}]", "repeats the corner before it")
    cross = _crossing(P)
    if cross is not None:
        i, j = cross
        s.fail("area", f"the polygon crosses itself (edges {i}-{(i + 1) % len(P)} and {j}-{(j + 1) % len(P)})")  # fmt: skip
    if abs(_polygon_area(P)) < 1e-6:
        s.fail("area", "the polygon encloses no area")
    return tuple(P)


def _range(s: Doc, key: str, default: Any, lo: float, hi: float) -> tuple[float, float] | None:
    """A number (both ends), ``[min, max]``, or ``free`` (None) where allowed."""
    raw = s.raw(key, default)
    if raw == "free" and key == "yaw":
        return None
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        v = s.number(key, default, lo=lo, hi=hi)
        return (v, v)
    if not isinstance(raw, list):
        what = "a number, [min, max] or free" if key == "yaw" else "a number or [min, max]"
        s.fail(key, f"expected {what}, got {raw!r}")
    a, b = read_vector(raw, 2, s.path(key), s.source)
    for i, x in enumerate((a, b)):
        if not lo <= x <= hi:
            s.fail(f"{key}[{i}]", f"must be in [{lo:g}, {hi:g}], got {x:g}")
    if a > b:
        s.fail(key, f"a range [min, max] needs min <= max, got {list(raw)}")
    return (a, b)


def parse_stations(s: Doc) -> StationsSpec:
    """The ``stations`` section (docs/scene-format.md), every value checked where it is."""
    yaw = _range(s, "yaw", "free", -4 * math.pi, 4 * math.pi)
    z = _range(s, "z", 0.0, -100.0, 100.0)
    assert z is not None
    over = s.raw("overlap_m", "auto")
    spec = StationsSpec(
        area=_area(s),
        z_m=z,
        z_step_m=s.number("z_step_m", 0.25, lo=0.01, hi=100.0),
        yaw_rad=yaw,
        yaw_step_rad=s.number("yaw_step_rad", math.pi / 4, lo=0.001, hi=2 * math.pi),
        grid_m=s.number("grid_m", 0.25, lo=0.01, hi=100.0),
        angle_tol_rad=s.number("angle_tol_rad", 0.35, lo=0.0, hi=math.pi / 2),
        target_spacing_m=s.number("target_spacing_m", 0.1, lo=0.005, hi=10.0),
        clearance_m=s.number("clearance_m", 0.01, lo=0.0, hi=1.0),
        reach_margin_m=s.number("reach_margin_m", 0.05, lo=0.0, hi=1.0),
        min_score=s.number("min_score", 0.05, lo=0.0, hi=1.0),
        tilt_rings=int(s.number("tilt_rings", 2, lo=0, hi=10, integer=True)),
        tilt_ring_points=int(s.number("tilt_ring_points", 6, lo=3, hi=64, integer=True)),
        move_speed_mps=s.number("move_speed_mps", 0.5, lo=0.0, lo_open=True, hi=100.0),
        setup_s=s.number("setup_s", 600.0, lo=0.0, hi=1e6),
        overlap_m=None if over == "auto" else s.number("overlap_m", lo=0.0, hi=10.0),
        time_limit_s=s.number("time_limit_s", 30.0, lo=0.0, lo_open=True, hi=1e5),
    )
    n = _candidate_count(spec)
    if n > MAX_CANDIDATES:
        s.fail("grid_m", f"{n} candidate bases (positions x turns x heights); at most {MAX_CANDIDATES}: coarsen the grid")  # fmt: skip
    s.done()
    return spec


def _candidate_count(spec: StationsSpec) -> int:
    """About how many candidate bases the area's grid makes (its bounding box's)."""
    xs, ys = [p[0] for p in spec.area], [p[1] for p in spec.area]
    cells = (math.floor((max(xs) - min(xs)) / spec.grid_m) + 1) * (
        math.floor((max(ys) - min(ys)) / spec.grid_m) + 1
    )
    return cells * len(spec.yaws()) * len(spec.heights())


def parse_faces_facing(f: Doc) -> FacesFacing:
    """``path.coverage.faces_facing``: ``{normal: [nx, ny, nz], max_angle_deg: 80}``."""
    normal = f.vector("normal", 3, unit=True)
    spec = FacesFacing(
        normal=(normal[0], normal[1], normal[2]),
        max_angle_deg=f.number("max_angle_deg", 80.0, lo=0.0, lo_open=True, hi=180.0),
    )
    f.done()
    return spec


__all__ = ["parse_faces_facing", "parse_stations"]
