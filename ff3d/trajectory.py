"""What a plan is: :class:`Trajectory` (one row per step), why it stopped early
(:class:`IKFailure`), and what it was planned from (:class:`PreparedPlan`).

These are the planner's outputs and the verifier's inputs; they live apart from both so
that neither depends on the other.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ff3d.ik import IKSolver
from ff3d.path import PlannedPath
from ff3d.robot import Robot
from ff3d.scene import Scene, SceneGeometry
from ff3d.stream import BRANCH_SPRING
from ff3d.transforms import FloatArray

if TYPE_CHECKING:
    from ff3d.verify import Verification


@dataclass(frozen=True)
class IKFailure:
    """Why the plan stopped: the step, its time, the reason, the path segment it was on
    (waypoint indices) and the nearest waypoint."""

    step: int
    time_s: float
    reason: str
    message: str
    waypoint: int
    segment: tuple[int, int]

    def to_dict(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "time_s": self.time_s,
            "reason": self.reason,
            "message": self.message,
            "waypoint": self.waypoint,
            "segment": list(self.segment),
        }


@dataclass(eq=False)
class Trajectory:
    """The plan: one row per step. Shapes: T steps, F protected links.

    Attributes:
        time: (T,) s. spot: (T, 3). s: (T,) planned arc length of the spot.
        R_stream: (T, 3, 3) stream orientation (z: nozzle towards spot).
        R_planned: (T, 3, 3). joints: (T, 6) rad. nozzle: (T, 3) end-effector position.
        foci: (T, F, 2, 3) world foci (P1, P2). cx: (T, F). er: (T, F).
        force: (T, F, 3) eq. 8 force vectors. min_point: (T, F, 3) smallest-Cx points.
        min_obstacle: (T, F) obstacle index (-1 none). moment: (T, 3) the moment that
        acted (drives step k+1). branch: (T,) 0 spring, 1 repulsive, 2 sum (eq. 14).
    """

    scene: Scene
    path: PlannedPath
    field_names: tuple[str, ...]
    obstacle_names: tuple[str, ...]
    time: FloatArray
    s: FloatArray
    spot: FloatArray
    R_stream: FloatArray
    R_planned: FloatArray
    joints: FloatArray
    nozzle: FloatArray
    foci: FloatArray
    cx: FloatArray
    er: FloatArray
    force: FloatArray
    min_point: FloatArray
    min_obstacle: NDArray[np.int64]
    moment: FloatArray
    branch: NDArray[np.int64]
    planned_steps: int
    compute_time_s: float
    ik_failure: IKFailure | None = None
    verification: Verification | None = None  # the exact check, when run
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return len(self.time)

    @property
    def completed(self) -> bool:
        return self.ik_failure is None

    @property
    def stream_dir(self) -> FloatArray:
        return self.R_stream[:, :, 2]

    @property
    def force_magnitude(self) -> FloatArray:
        return np.linalg.norm(self.force, axis=-1)

    def nozzle_speed(self) -> FloatArray:
        """End-effector (nozzle) speed per step, m/s (the paper's Figs 8 and 11); 0 at step 0."""
        v = np.zeros(self.n_steps)
        if self.n_steps > 1:
            v[1:] = np.linalg.norm(np.diff(self.nozzle, axis=0), axis=1) / np.diff(self.time)
        return v

    @functools.cached_property
    def _spot_projection(self) -> tuple[FloatArray, FloatArray]:
        return self.path.project(self.spot)

    def spot_speed(self) -> FloatArray:
        """Spot speed along the path, measured independently: each spot projected onto the
        path polyline, arc-length differences over dt (m/s, T-1 values)."""
        s, _ = self._spot_projection
        return np.diff(s) / np.diff(self.time) if self.n_steps > 1 else np.zeros(0)

    def spot_path_error(self) -> FloatArray:
        """Distance of each spot from the path polyline (m)."""
        return self._spot_projection[1]

    def joint_speed(self) -> FloatArray:
        """(T-1, 6) joint speeds, rad/s."""
        return (
            np.diff(self.joints, axis=0) / np.diff(self.time)[:, None]
            if self.n_steps > 1
            else np.zeros((0, 6))
        )

    def summary(self) -> dict[str, Any]:
        """The numbers a user checks first (SI units)."""
        speed = self.spot_speed()
        jv = self.joint_speed()
        out: dict[str, Any] = {
            "scene": self.scene.name,
            "fields": self.scene.planner.fields,
            "steps": self.n_steps,
            "planned_steps": self.planned_steps,
            "completed": self.completed,
            "sim_time_s": float(self.time[-1]) if self.n_steps else 0.0,
            "compute_time_s": self.compute_time_s,
            "path_length_m": self.path.length_m,
            "spot_travel_m": float(self.s[-1]) if self.n_steps else 0.0,
            "max_spot_path_error_m": float(self.spot_path_error().max()) if self.n_steps else 0.0,
            "spot_speed_min_mps": float(speed.min()) if len(speed) else 0.0,
            "spot_speed_max_mps": float(speed.max()) if len(speed) else 0.0,
            "nozzle_speed_max_mps": float(self.nozzle_speed().max()) if self.n_steps else 0.0,
            "max_joint_speed_rad_s": float(np.abs(jv).max()) if len(jv) else 0.0,
            "min_cx": {n: float(self.cx[:, i].min()) for i, n in enumerate(self.field_names)}
            if self.n_steps
            else {},
            "max_force": {
                n: float(self.force_magnitude[:, i].max()) for i, n in enumerate(self.field_names)
            }
            if self.n_steps
            else {},
            "repulsive_steps": int(np.sum(self.branch != BRANCH_SPRING)),
            "ik_failures": [] if self.ik_failure is None else [self.ik_failure.to_dict()],
        }
        if self.verification is not None:
            out.update(self.verification.summary())
        else:
            out.update(
                {
                    "min_clearance_m": None,
                    "collisions": None,
                    "joint_limit_violations": None,
                    "joint_speed_violations": None,
                }
            )
        return out




@dataclass(frozen=True, eq=False)
class PreparedPlan:
    """Everything the step loop needs, built once per scene (edits rebuild only what
    changed: obstacle poses reuse the BVHs)."""

    scene: Scene
    robot: Robot
    ik: IKSolver
    geometry: SceneGeometry
    path: PlannedPath
    field_link: NDArray[np.int64]


__all__ = ["IKFailure", "PreparedPlan", "Trajectory"]
