"""The scene's ``stations`` section (where the robot's base may stand, for a reach study
and a job of several set-ups) and a coverage target's ``faces_facing`` (every triangle
of the work surface that faces one way), with their readers and writers.

They are read by :mod:`ff3d.scene.stations_parse` (which :mod:`ff3d.scene.parse` calls)
and written back by :func:`stations_doc` and :func:`faces_facing_doc` (which
:mod:`ff3d.scene.io` calls). The study and the job are
:mod:`ff3d.stations`'s; docs/scene-format.md lists the keys, docs/coverage.md the method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: A reach study of more candidate bases than this is refused (coarsen ``grid_m``).
MAX_CANDIDATES = 50_000


@dataclass(frozen=True, kw_only=True)
class FacesFacing:
    """``path.coverage.faces_facing``: every triangle of the work surface whose outward
    normal is within ``max_angle_deg`` of ``normal``; ff3d splits them into patches that
    each face one way (docs/coverage.md).

    Attributes:
        normal: the direction the faces should face (world, unit).
        max_angle_deg: the largest angle between a triangle's normal and ``normal``,
            degrees (the file's unit for this key), in (0, 180].
    """

    normal: tuple[float, float, float]
    max_angle_deg: float = 80.0

    @property
    def max_angle_rad(self) -> float:
        return math.radians(self.max_angle_deg)


@dataclass(frozen=True, kw_only=True)
class StationsSpec:
    """Where the robot's base may stand and how a job of several stations is costed.

    Attributes:
        area: the floor polygon the base may stand in, ``(x, y)`` world, m, at least 3
            corners in order, not crossing itself.
        z_m: the base's height ``(lowest, highest)``, m (equal: a fixed height; a range:
            a lift, sampled every ``z_step_m``).
        z_step_m: between the heights sampled in a range, m.
        yaw_rad: the base's turn about world z ``(min, max)``, rad, on top of the scene's
            base orientation; None: free (a whole turn).
        yaw_step_rad: between the turns sampled, rad (default pi/4: 8 for a free yaw).
        grid_m: between the base positions sampled in ``area``, m (a square grid).
        angle_tol_rad: how far the stream may tilt from the target's normal, rad.
        target_spacing_m: between the target points sampled on the coverage target, m.
        clearance_m: the least clearance of the robot's links and gun in a reached pose,
            m (the stream must only not touch anything).
        reach_margin_m: a target counts as reached only if the flange could also be this
            much farther out from joint 1, m (the arm never at full stretch: the planner's
            fields tilt the stream).
        min_score: a station is chosen for a target only with a pose score of at least
            this there (0 to 1: away from singularities and joint limits).
        tilt_rings: tilted streams tried when the planned one fails: this many cones
            within ``angle_tol_rad``, each of ``tilt_ring_points`` directions.
        tilt_ring_points: directions per cone.
        move_speed_mps: how fast the robot is moved between stations, m/s.
        setup_s: the time one set-up takes (levelling, referencing), s.
        overlap_m: the seam band between stations' parts, m; None: the spray width.
        time_limit_s: the set cover's integer program gets this long before the greedy
            cover is taken, s.
    """

    area: tuple[tuple[float, float], ...]
    z_m: tuple[float, float] = (0.0, 0.0)
    z_step_m: float = 0.25
    yaw_rad: tuple[float, float] | None = None
    yaw_step_rad: float = math.pi / 4
    grid_m: float = 0.25
    angle_tol_rad: float = 0.35
    target_spacing_m: float = 0.1
    clearance_m: float = 0.01
    reach_margin_m: float = 0.05
    min_score: float = 0.05
    tilt_rings: int = 2
    tilt_ring_points: int = 6
    move_speed_mps: float = 0.5
    setup_s: float = 600.0
    overlap_m: float | None = None
    time_limit_s: float = 30.0

    def heights(self) -> list[float]:
        """The base heights sampled, m."""
        lo, hi = self.z_m
        n = max(1, math.floor((hi - lo) / self.z_step_m + 1e-9) + 1) if hi > lo else 1
        return [lo + (hi - lo) * k / (n - 1) for k in range(n)] if n > 1 else [lo]

    def yaws(self) -> list[float]:
        """The base turns sampled, rad (a free yaw: a whole turn, the last one left out)."""
        if self.yaw_rad is None:
            n = max(1, round(2 * math.pi / self.yaw_step_rad))
            return [2 * math.pi * k / n for k in range(n)]
        lo, hi = self.yaw_rad
        n = max(1, math.floor((hi - lo) / self.yaw_step_rad + 1e-9) + 1) if hi > lo else 1
        return [lo + (hi - lo) * k / (n - 1) for k in range(n)] if n > 1 else [lo]


def stations_doc(spec: StationsSpec) -> dict[str, Any]:
    """The ``stations`` section as :func:`parse_stations` reads it back."""
    lo, hi = spec.z_m
    return {
        "area": [list(p) for p in spec.area],
        "z": lo if lo == hi else [lo, hi],
        "z_step_m": spec.z_step_m,
        "yaw": "free" if spec.yaw_rad is None else list(spec.yaw_rad),
        "yaw_step_rad": spec.yaw_step_rad,
        "grid_m": spec.grid_m,
        "angle_tol_rad": spec.angle_tol_rad,
        "target_spacing_m": spec.target_spacing_m,
        "clearance_m": spec.clearance_m,
        "reach_margin_m": spec.reach_margin_m,
        "min_score": spec.min_score,
        "tilt_rings": spec.tilt_rings,
        "tilt_ring_points": spec.tilt_ring_points,
        "move_speed_mps": spec.move_speed_mps,
        "setup_s": spec.setup_s,
        "overlap_m": "auto" if spec.overlap_m is None else spec.overlap_m,
        "time_limit_s": spec.time_limit_s,
    }


def faces_facing_doc(spec: FacesFacing) -> dict[str, Any]:
    """``faces_facing`` as :func:`parse_faces_facing` reads it back."""
    return {"normal": list(spec.normal), "max_angle_deg": spec.max_angle_deg}


__all__ = [
    "MAX_CANDIDATES",
    "FacesFacing",
    "StationsSpec",
    "faces_facing_doc",
    "stations_doc",
]
