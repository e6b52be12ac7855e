"""The keys a timed plan adds to the plan JSON (docs/plan-format.md, "The robot" and "The
timed trajectory"), as pydantic models: ``robot`` (a stable reference to the arm),
``export`` (the scene's export settings, defaults filled in) and ``timed`` (the time
law's trajectory and the exact check of the path between its samples). SI units: m,
rad, s. Like every plan model, keys beyond these are kept, and the tests assert there
are none.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class _Response(BaseModel):
    model_config = ConfigDict(extra="allow")


class RobotRef(_Response):
    """The arm by a reference that outlives the machine that planned it."""

    name: str | None = Field(description="a robot folder in robots/, or null")
    urdf: str | None = Field(
        description="the URDF: relative to the data folder (a robot in robots/), to "
        "`scene_dir` (a URDF the scene names), null for a robot sent as data"
    )
    tip: str | None = Field(description="the flange link (null: the default)")
    digest: str = Field(description="`sha256:` and the hex SHA-256 of the URDF's bytes")
    scene_dir: str | None = Field(None, description="the scene's folder (absolute)")
    urdf_text: str | None = Field(None, description="the URDF, for a robot sent as data")


class ExportSettings(_Response):
    """The scene's `export:` section (docs/scene-format.md, "Export")."""

    format: str | None
    program: str | None
    tool: str
    spray_output: int
    spray_signal: str
    zone_m: float
    cnt: int
    tolerance_m: float
    speed_scale: float
    servoj_lookahead_s: float
    servoj_gain: float
    ros_action: str


class LimitedSpan(_Response):
    """Where a stroke ran slower than planned."""

    stroke: int
    first_step: int
    last_step: int
    start_s: float
    end_s: float
    planned_speed_mps: float
    min_speed_mps: float
    mean_speed_mps: float
    cause: str = Field(description="`start at rest`, `end at rest`, `<joint> velocity`...")


class TimedLimits(_Response):
    """What the time law kept to (scaled by `speed_scale`)."""

    velocity_rad_s: list[float]
    acceleration_rad_s2: list[float]
    jerk_rad_s3: list[float] | None
    speed_scale: float
    acceleration_source: str


class PathCollision(_Response):
    body: str
    obstacle: str
    first_tau_s: float
    last_tau_s: float
    min_distance_m: float


class PathLimitViolation(_Response):
    joint: str
    first_tau_s: float
    last_tau_s: float
    worst_rad: float


class PathCheck(_Response):
    """The exact check of the path between the timed samples."""

    ok: bool
    samples: int
    max_motion_m: float
    motion_m: float
    min_clearance_m: float | None
    clearance_lower_bound_m: float | None
    collisions: list[PathCollision]
    joint_limit_violations: list[PathLimitViolation]
    compute_time_s: float


Row6 = tuple[float, float, float, float, float, float]


class Timed(_Response):
    """The timed trajectory (S samples): what a controller program is written from."""

    time: list[float] = Field(description="(S,) s from 0, strictly increasing")
    tau: list[float] = Field(description="(S,) s, each sample's planned time")
    joints: list[Row6] = Field(description="(S, 6) rad")
    velocities: list[Row6] = Field(description="(S, 6) rad/s, 0 at both ends")
    accelerations: list[Row6] = Field(description="(S, 6) rad/s²")
    spray_on: list[bool] = Field(description="(S,) the spray on from sample k to k+1")
    limited_spans: list[LimitedSpan]
    limits: TimedLimits
    duration_s: float = Field(description="the cycle time")
    planned_duration_s: float = Field(description="the plan's, at its fixed dt_s")
    compute_time_s: float = Field(description="the time law's wall time")
    verification: PathCheck | None


__all__ = [
    "ExportSettings",
    "LimitedSpan",
    "PathCheck",
    "PathCollision",
    "PathLimitViolation",
    "RobotRef",
    "Timed",
    "TimedLimits",
]
