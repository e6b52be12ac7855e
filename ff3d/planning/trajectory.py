"""What a plan is: :class:`Trajectory` (one row per step), why it stopped early
(:class:`IKFailure`), its exact check (:class:`Verification`) and what it was planned
from (:class:`PreparedPlan`).

These are the planner's outputs and the verifier's inputs and output; they live apart
from both so that neither depends on the other, and both depend on this module only
(:mod:`ff3d.verification.check` computes a :class:`Verification`, this module never imports it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.ik import IKSolver
from ff3d.kinematics.robot import Robot
from ff3d.planning import oscillation as osc
from ff3d.planning.path import PlannedPath
from ff3d.planning.stream import BRANCH_SPRING
from ff3d.scene import Scene, SceneGeometry

if TYPE_CHECKING:  # the coat's module loads with the first coat (a coverage path)
    from ff3d.coverage.coat import Coat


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
class Verification:
    """The exact check of one trajectory (``T`` steps, ``B`` bodies, ``O`` obstacles).

    Distances are in metres, world frame, body surface to obstacle surface; <= 0 where
    a body collides: the negative penetration depth where FCL can compute it (convex
    obstacles), else 0 for a body crossing an obstacle's surface and minus the body's
    distance to the surface for a body buried inside a non-convex obstacle (a lower
    bound of the depth). ``inf`` where there is nothing to measure (no obstacle, no
    stream).

    Attributes:
        body_names: the bodies: the links that have collision geometry (chain order),
            then ``"tool"`` (if the scene has a tool offset) and ``"stream"``.
        obstacle_names: the scene's obstacles, in order.
        time: (T,) s, the trajectory's.
        clearance: (T,) the clearance that means something about the set-up: the
            smallest of ``robot_clearance``, ``tool_clearance`` and ``stream_clearance``,
            and of ``stream_surface_clearance`` where that is a collision (<= 0).
        robot_clearance: (T,) the robot's links against every obstacle.
        tool_clearance: (T,) the spray gun's (inf without a ``"tool"`` body).
        stream_clearance: (T,) the stream against every obstacle except the surface it
            paints at that step.
        stream_surface_clearance: (T,) the stream against the surface it paints: its
            body stops ``stream_stop_m`` short of the spot, so this is about that margin
            (times the cosine of the stream's tilt) by design, and only a collision
            (<= 0: the stream crosses its own surface before the spot) is news.
        painted_obstacle: (T,) index into ``obstacle_names`` of the surface painted at
            each step (-1 none).
        nearest_body: (T,) index into ``body_names`` of the body at ``clearance`` (-1 none).
        nearest_obstacle: (T,) index into ``obstacle_names`` (-1 none).
        collisions: intervals of consecutive colliding steps of one body/obstacle pair:
            ``{body, obstacle, first_step, last_step, first_time_s, last_time_s,
            min_distance_m}``, sorted by first step.
        joint_limit_violations: ``{joint, first_step, last_step, worst_rad}``: steps
            where the joint is beyond its URDF limits; ``worst_rad`` is the joint angle
            farthest beyond them.
        joint_speed_violations: ``{joint, first_step, last_step, max_speed_rad_s,
            limit_rad_s}``: step k is the move from step k-1 to k.
        compute_time_s: wall time of :func:`ff3d.verification.check.verify`.
        stream_stop_m: how far short of the spot the stream body stopped.
        exact_queries: the distance queries made (the compiled check's, or FCL's in its
            twin ``verify_reference``), against ``T * n_pairs`` for brute force.
        n_pairs: (shape, obstacle) pairs per step.
    """

    body_names: tuple[str, ...]
    obstacle_names: tuple[str, ...]
    time: FloatArray
    clearance: FloatArray
    robot_clearance: FloatArray
    tool_clearance: FloatArray
    stream_clearance: FloatArray
    stream_surface_clearance: FloatArray
    painted_obstacle: NDArray[np.int64]
    nearest_body: NDArray[np.int64]
    nearest_obstacle: NDArray[np.int64]
    collisions: list[dict[str, Any]]
    joint_limit_violations: list[dict[str, Any]]
    joint_speed_violations: list[dict[str, Any]]
    compute_time_s: float
    stream_stop_m: float
    exact_queries: int = 0
    n_pairs: int = 0

    @property
    def n_steps(self) -> int:
        return len(self.time)

    @property
    def colliding(self) -> NDArray[np.bool_]:
        """(T,) True where any body collides with any obstacle."""
        return self.clearance <= 0.0

    @property
    def min_clearance_m(self) -> float | None:
        """The smallest ``clearance`` of the whole trajectory; None if nothing was measured."""
        return _finite_min(self.clearance)

    @property
    def clearance_by_class(self) -> dict[str, FloatArray]:
        """(T,) per body class: ``robot`` (the links), ``tool``, ``stream`` (against every
        obstacle but the painted surface) and ``stream_surface`` (against it)."""
        return {
            "robot": self.robot_clearance,
            "tool": self.tool_clearance,
            "stream": self.stream_clearance,
            "stream_surface": self.stream_surface_clearance,
        }

    @property
    def min_clearance_by_class_m(self) -> dict[str, float | None]:
        """The smallest distance of each body class over the trajectory (None where the
        class has nothing to measure: no gun, no obstacle but the painted surface...)."""
        return {c: _finite_min(a) for c, a in self.clearance_by_class.items()}

    def nearest(self, step: int) -> tuple[str | None, str | None]:
        """Names of the body and obstacle nearest to each other at one step."""
        b, o = int(self.nearest_body[step]), int(self.nearest_obstacle[step])
        return (
            self.body_names[b] if b >= 0 else None,
            self.obstacle_names[o] if o >= 0 else None,
        )

    @property
    def ok(self) -> bool:
        """No collision and no joint limit or speed violation."""
        return not (self.collisions or self.joint_limit_violations or self.joint_speed_violations)

    def summary(self) -> dict[str, Any]:
        """The verification's part of :meth:`Trajectory.summary` (SI units;
        ``min_clearance_m`` is None when there was nothing to measure)."""
        return {
            "min_clearance_m": self.min_clearance_m,
            "min_clearance_by_class_m": self.min_clearance_by_class_m,
            "collisions": [dict(c) for c in self.collisions],
            "joint_limit_violations": [dict(v) for v in self.joint_limit_violations],
            "joint_speed_violations": [dict(v) for v in self.joint_speed_violations],
            "verify_time_s": self.compute_time_s,
        }


#: ``Trajectory.extra`` key of what the robot's loader let pass (visual meshes missing).
ROBOT_WARNINGS_KEY = "robot_warnings"
#: Most collision intervals a warning names (the rest are counted).
WARNED_COLLISIONS = 3


def plan_warnings(v: Verification | None, remedies: dict[str, Any] | None) -> list[str]:
    """What a user must not miss about a checked plan: that it collides (every body and
    obstacle pair, where) or breaks a joint's limit or speed, and which remedy made it
    safe (the plan then differs from the scene as written) or that none did."""
    out: list[str] = []
    if remedies and remedies.get("needed"):
        tried = ", ".join(a["remedy"] for a in remedies["tried"][1:]) or "none"
        if remedies.get("chosen"):
            changes = ", ".join(f"{k} = {v}" for k, v in remedies.get("changes", {}).items())
            out.append(
                f"the scene as written collides; planned with the remedy {remedies['chosen']!r}"
                f" ({changes}), which the exact check finds collision-free (tried: {tried})"
            )
        elif not remedies.get("safe"):
            out.append(
                f"NOT SAFE: no remedy gave a collision-free plan (tried: {tried}); change the "
                "set-up (the base, the tool, the path or the protected links)"
            )
        else:
            out.append(
                f"no remedy gave a plan that completes the path (tried: {tried}); the plan "
                "stops where its IK failure says"
            )
    if v is None:
        return out
    if v.collisions:
        steps = int(np.sum(v.colliding))
        where = "; ".join(
            f"{c['body']} with {c['obstacle']} at steps {c['first_step']}-{c['last_step']}"
            f" (depth {max(0.0, -c['min_distance_m']) * 1e3:.0f} mm)"
            for c in v.collisions[:WARNED_COLLISIONS]
        )
        more = len(v.collisions) - WARNED_COLLISIONS
        out.append(
            f"NOT SAFE: the exact check finds collisions at {steps} of {v.n_steps} steps: "
            f"{where}" + (f"; and {more} more" if more > 0 else "")
        )
    for lim in v.joint_limit_violations:
        out.append(
            f"NOT SAFE: joint {lim['joint']} beyond its limits at steps {lim['first_step']}-{lim['last_step']}"
        )
    for sp in v.joint_speed_violations:
        out.append(
            f"NOT SAFE: joint {sp['joint']} faster than its limit at steps {sp['first_step']}-{sp['last_step']}"
        )
    return out


def _finite_min(a: FloatArray) -> float | None:
    """The smallest value of ``a`` (T,); None if it holds no finite value."""
    finite = np.isfinite(a)
    return float(a[finite].min()) if finite.any() else None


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
        acted (drives step k+1). branch: (T,) 0 spring, 1 repulsive, 2 sum (eq. 14; the
        damped mode sums).
        stream_length: (T,) m, nozzle to spot (None: the scene's fixed length; see
            :attr:`lengths`). joint_limit_torque: (T, 6) the joint-limit field's torque
            per joint; joint_limit_moment: (T, 3) its moment on the stream, part of
            ``moment`` (None: no field).
        compute_time_s: ``prepare_s + plan_s``. prepare_s: the scene's preparation
            (robot, meshes, BVHs, path: :attr:`PreparedPlan.prepare_s`). plan_s: the path's steps,
            the step loop and this trajectory. compile_s: the step loop's compilation (or
            loading from numba's cache) in this process, in neither.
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
    stream_length: FloatArray | None = None
    joint_limit_torque: FloatArray | None = None
    joint_limit_moment: FloatArray | None = None
    prepare_s: float = 0.0
    plan_s: float = 0.0
    compile_s: float = 0.0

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

    @property
    def lengths(self) -> FloatArray:
        """(T,) the stream's length at each step, m (the fixed length broadcast when the
        trajectory does not hold them)."""
        if self.stream_length is not None:
            return np.asarray(self.stream_length)
        return np.full(self.n_steps, float(self.scene.stream.length_m))

    def field_acting(self) -> NDArray[np.bool_]:
        """(T,) True where a protected link's force or the joint-limit field's torque is
        not zero."""
        acting = np.any(self.force_magnitude > 0.0, axis=1) if self.n_steps else np.zeros(0, bool)
        if self.joint_limit_torque is not None:
            acting = acting | np.any(self.joint_limit_torque != 0.0, axis=1)
        return np.asarray(acting, dtype=bool)

    def stream_angular_acceleration(self) -> FloatArray:
        """(T,) rad/s², the stream direction's angular acceleration, NaN at both ends
        (:func:`ff3d.planning.oscillation.angular_acceleration`)."""
        return osc.angular_acceleration(self.stream_dir, self.scene.planner.dt_s)

    def oscillation(self) -> osc.Oscillation:
        """The oscillation measure (:mod:`ff3d.planning.oscillation`, docs/plan-format.md)."""
        return osc.measure(
            self.stream_dir, self.nozzle, self.field_acting(), self.scene.planner.dt_s
        )

    @functools.cached_property
    def spray_on(self) -> NDArray[np.bool_]:
        """(T,) whether the spray is on at each step (always along a waypoint path); it
        stays on from step k to k+1 if it is on at step k."""
        return self.path.spray_at(self.s)

    @functools.cached_property
    def coat(self) -> Coat | None:
        """The coat this plan lays on its coverage region (:mod:`ff3d.coverage.coat`), from the
        stream's actual pose at every step; None for a waypoint path."""
        if self.path.coverage is None:
            return None
        from ff3d.coverage.coat import compute_coat

        return compute_coat(
            self.path.coverage,
            self.scene.spray,
            self.scene.stream.length_m,
            self.scene.planner.dt_s,
            self.spot,
            self.nozzle,
            self.R_stream,
            self.R_planned,
            self.spray_on,
        )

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
            "prepare_s": self.prepare_s,
            "plan_s": self.plan_s,
            "compile_s": self.compile_s,
            **self.oscillation().summary(),
            "stream_length_min_m": float(self.lengths.min()) if self.n_steps else None,
            "stream_length_max_m": float(self.lengths.max()) if self.n_steps else None,
            "joint_limit_steps": 0
            if self.joint_limit_torque is None
            else int(np.sum(np.any(self.joint_limit_torque != 0.0, axis=1))),
        }
        if self.verification is not None:
            out.update(self.verification.summary())
        else:
            out.update(
                {
                    "min_clearance_m": None,
                    "min_clearance_by_class_m": None,
                    "collisions": None,
                    "joint_limit_violations": None,
                    "joint_speed_violations": None,
                }
            )
        if self.coat is not None:  # a coverage path: the coat's numbers (its map aside)
            out["coat"] = self.coat.statistics
        out["verify_s"] = out.get("verify_time_s")
        out["remedies"] = self.extra.get("remedies")
        out["warnings"] = list(self.extra.get(ROBOT_WARNINGS_KEY, ())) + plan_warnings(
            self.verification, out["remedies"]
        )
        return out


@dataclass(frozen=True, eq=False)
class PreparedPlan:
    """Everything the step loop needs, built once per scene (edits rebuild only what
    changed: obstacle poses reuse the BVHs); ``prepare_s``: how long that took."""

    scene: Scene
    robot: Robot
    ik: IKSolver
    geometry: SceneGeometry
    path: PlannedPath
    field_link: NDArray[np.int64]
    prepare_s: float = 0.0


__all__ = [
    "ROBOT_WARNINGS_KEY",
    "IKFailure",
    "PreparedPlan",
    "Trajectory",
    "Verification",
    "plan_warnings",
]
