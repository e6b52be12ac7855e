"""The REST API's JSON as pydantic models: request bodies, the plan (the same JSON
``ff3d plan --out`` writes, ``docs/plan-format.md``), batches, jobs and the data
endpoints' answers.

This is the app side's only JSON <-> array code: :func:`plan_json` turns a
:class:`~ff3d.planning.trajectory.Trajectory` into response bytes through
:func:`ff3d.export.plan_file.plan_to_dict` (the CLI's writer) and validates them against
:class:`PlanResponse` on the way. SI units throughout: m, rad, s.

Request models check types (finite numbers, known keys); ranges are checked by the
engine's own scene validation, so a body and a scene file are held to the same rules.
The ``parameters`` model is generated from the engine's parameter table
(:mod:`app.service.overrides`). Error bodies are :class:`app.service.errors.ErrorResponse`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from app.service.errors import ErrorResponse
from app.service.examples import PLAN_EXAMPLES
from app.service.overrides import Parameters
from app.service.timed_schemas import ExportSettings, RobotRef, Timed
from ff3d.export.plan_file import PLAN_FORMAT, plan_summary, plan_to_dict

#: How deeply an inline scene document may nest (a real one nests about 5 levels).
MAX_DOCUMENT_DEPTH = 32

Vec3 = tuple[float, float, float]
Row4 = tuple[float, float, float, float]
Matrix4 = tuple[Row4, Row4, Row4, Row4]
Branch = Literal["spring", "repulsive", "sum"]
PlanFormat = Literal[PLAN_FORMAT]  # type: ignore[valid-type]  # the one format string


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _Response(BaseModel):
    # Keys beyond the contract are kept (not dropped), so the API never hides what the
    # CLI writes; tests assert there are none.
    model_config = ConfigDict(extra="allow")


# ---------------------------------------------------------------------------------------
# requests

_WAYPOINTS_SCHEMA: dict[str, Any] = {
    "type": "array",
    "description": (
        "Replace the scene's path waypoints (world frame, m, on the path's work surface, "
        "at least 2). Each is `[x, y, z]` or `{point: [x, y, z], direction: [dx, dy, dz]}` "
        "(the planned stream direction there, nozzle towards spot)."
    ),
    "items": {
        "anyOf": [
            {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
            {
                "type": "object",
                "properties": {
                    "point": {"type": "array", "items": {"type": "number"}},
                    "direction": {"type": "array", "items": {"type": "number"}},
                },
                "required": ["point"],
                "additionalProperties": False,
            },
        ]
    },
    "example": [[0.25, -0.35, 2.97], [0.25, 0.35, 2.97]],
}

_SCENE_SCHEMA: dict[str, Any] = {
    "description": (
        "The name of a scene in `scenes/` (see `GET /scenes`), or a whole scene document "
        "(docs/scene-format.md; the JSON form of a scene file, e.g. from `GET /scenes/{name}`). "
        "Inline meshes: `mesh: {data: <base64>, format: stl|glb|ply|obj}`; `mesh.file` "
        "names a file inside `scenes/` only."
    ),
    "anyOf": [{"type": "string"}, {"type": "object"}],
    "example": "case1_ceiling",
}


def _depth(value: Any) -> int:
    """Nesting depth of a JSON value, without recursion."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        v, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_DOCUMENT_DEPTH:
            break
        if isinstance(v, dict):
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            stack.extend((x, d + 1) for x in v)
    return deepest


class RobotRequest(_Request):
    """The robot to plan with instead of the scene's: one in ``robots/`` by name (``GET
    /robots``), or sent inline: the URDF's text and the mesh files it names (base64). A
    different arm replaces the scene's arm, its home and its protected links (the new
    arm's are derived); ``base``, ``tool``, ``tip`` and ``home``, if given, replace the
    scene's. Checked as a scene file's robot section: no DTD or entity in the URDF, no
    file read but the ones sent (``FF3D_API_MAX_BODY_BYTES`` caps the request; at most
    256 files and 64 MiB decoded)."""

    urdf: str | None = Field(None, description="a robot in robots/ (see GET /robots)")
    urdf_text: str | None = Field(None, description="an inline URDF, as text")
    urdf_path: str | None = Field(
        None,
        description="where the inline URDF sits among its meshes (default `robot.urdf`): "
        "relative mesh names resolve from its folder, `package://NAME/REST` finds REST "
        "from there upwards",
    )
    meshes: dict[str, str] | None = Field(
        None, description="the inline URDF's files: relative path -> base64 (STL, DAE, OBJ, PLY)"
    )
    zip: str | None = Field(
        None,
        description="instead of urdf_text and meshes: the robot's package folder as one "
        "zip archive, base64 (its one .urdf and the meshes it names; checked before "
        "anything is decompressed: no name outside the archive's folder, no link, no "
        "decompression bomb; as inline, at most 256 files and 64 MiB decompressed)",
    )
    tip: str | None = Field(
        None, description="the flange link (default tool0, else the chain's end)"
    )
    base: dict[str, Any] | None = Field(None, description="T_world_base: {xyz, rpy | wxyz}")
    tool: dict[str, Any] | None = Field(None, description="T_flange_nozzle: {xyz, rpy | wxyz}")
    home: list[float] | None = Field(
        None, description="rad; default: derived at the first waypoint"
    )

    @model_validator(mode="after")
    def _one_robot(self) -> RobotRequest:
        if self.zip is not None and (self.urdf or self.urdf_text or self.meshes):
            raise ValueError("give either zip (a package) or urdf / urdf_text and meshes, not both")  # fmt: skip
        return self

    def as_section(self) -> dict[str, Any]:
        """The keys given, as a scene file's robot section has them (a ``zip`` stays: the
        worker unpacks it, :func:`app.service.planning.unzipped_robot`)."""
        return self.model_dump(exclude_none=True)


def scene_name_or_document(v: Any) -> Any:
    """A request's ``scene``: a scene name or a document (not too deep)."""
    if isinstance(v, str):
        if not v:
            raise ValueError("empty scene name")
        return v
    if isinstance(v, dict):
        if _depth(v) > MAX_DOCUMENT_DEPTH:
            raise ValueError(f"the scene document nests deeper than {MAX_DOCUMENT_DEPTH} levels")
        return v
    raise ValueError(
        f"expected a scene name or a scene document (an object), got {type(v).__name__}"
    )


class PlanRequest(_Request):
    """One plan: a scene, optional waypoint and parameter overrides, what to return."""

    scene: Annotated[Any, WithJsonSchema(_SCENE_SCHEMA)]
    waypoints: Annotated[list[Any] | None, WithJsonSchema(_WAYPOINTS_SCHEMA)] = None
    parameters: Parameters | None = None  # type: ignore[valid-type]  # generated
    robot: RobotRequest | None = None
    summary_only: bool = Field(
        False, description="return only the summary, not the per-step arrays"
    )
    verify: bool = Field(
        True,
        description="run the exact clearance check (collisions, min clearance); false "
        "leaves those summary keys null",
    )
    remedies: bool = Field(
        True,
        description="where the exact check finds a collision (or a joint-limit or speed "
        "violation, or the plan stops short), plan again with the remedies in turn (the "
        "damped moment mode, a stiffer stream spring, the joint-limit field, another IK "
        "branch at the start, a longer or shorter stream) and answer the first safe plan; "
        "the summary's `remedies` says what was tried and `warnings` what changed. false "
        "answers the scene's own plan as it is (a sweep never tries them: it explores)",
    )
    coat_map: bool = Field(
        True,
        description="a coverage plan's coat block carries its thickness map (vertices, faces, "
        "dry_um, in_region: about 1 MB for coverage_ceiling); false leaves the map out, "
        "the coat's numbers stay",
    )
    timed: bool = Field(
        False,
        description="also run the time law on the plan and check the path it follows "
        "exactly between the samples (`ff3d plan --timed`): the answer then ends in "
        "`robot`, `export` and `timed` (docs/plan-format.md), what `POST /export` needs",
    )
    speed_scale: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description="a timed plan's limits scaled (velocity by s, acceleration by s²; "
        "commissioning runs at 0.1-0.25); default the scene's `export.speed_scale`",
    )

    @field_validator("scene")
    @classmethod
    def _scene_name_or_document(cls, v: Any) -> Any:
        return scene_name_or_document(v)

    def as_item(self) -> dict[str, Any]:
        """The request as a worker plans it (plain data: it is sent to another process)."""
        return {
            "scene": self.scene,
            "waypoints": self.waypoints,
            "parameters": None
            if self.parameters is None
            else self.parameters.model_dump(exclude_none=True),
            "robot": None if self.robot is None else self.robot.as_section(),
            "summary_only": self.summary_only,
            "verify": self.verify,
            "remedies": self.remedies,
            "coat_map": self.coat_map,
            "timed": self.timed,
            "speed_scale": self.speed_scale,
        }

    @field_validator("waypoints")
    @classmethod
    def _shallow(cls, v: list[Any] | None) -> list[Any] | None:
        if v is not None and _depth(v) > 4:  # list > {point} > [x, y, z] > number
            raise ValueError("expected [x, y, z] points or {point, direction} objects")
        return v

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [ex["value"] for ex in PLAN_EXAMPLES.values()][:2]},
    )


class BatchRequest(_Request):
    """Several plans at once (parameter sweeps): run in parallel, answered in order."""

    # Each item is validated on its own (a bad item is a 422 item, not a 422 batch).
    items: list[Annotated[Any, WithJsonSchema({"$ref": "#/components/schemas/PlanRequest"})]] = (
        Field(min_length=1, description="the plans (`POST /plan` bodies), in order")
    )


class StationsRequest(_Request):
    """A reach study (``POST /place``) or a job of several stations (``POST /cover``) of a
    scene with a ``stations`` section and a coverage target (docs/coverage.md)."""

    scene: Annotated[Any, WithJsonSchema(_SCENE_SCHEMA)]
    workers: int = Field(
        1, ge=1, description="processes the reach study runs on (at most the server's cores)"
    )
    timed: bool = Field(
        False,
        description="`POST /cover`: time every station's plan for its controller and check "
        "its timed path exactly (then `POST /export` with `station` writes its program)",
    )
    speed_scale: float | None = Field(
        None, gt=0.0, le=1.0, description="with `timed`: every limit of the time law scaled"
    )

    @field_validator("scene")
    @classmethod
    def _scene_name_or_document(cls, v: Any) -> Any:
        return scene_name_or_document(v)

    @field_validator("workers")
    @classmethod
    def _cores(cls, v: int) -> int:
        cores = os.cpu_count() or 1
        if v > cores:
            raise ValueError(f"{v} workers; this server has {cores} cores")
        return v


# ---------------------------------------------------------------------------------------
# the plan (docs/plan-format.md)


class IKFailureOut(_Response):
    step: int
    time_s: float
    reason: str
    message: str
    waypoint: int


class CollisionOut(_Response):
    body: str
    obstacle: str
    first_step: int
    last_step: int
    first_time_s: float
    last_time_s: float
    min_distance_m: float


class JointLimitViolationOut(_Response):
    joint: str
    first_step: int
    last_step: int
    worst_rad: float


class JointSpeedViolationOut(_Response):
    joint: str
    first_step: int
    last_step: int
    max_speed_rad_s: float
    limit_rad_s: float


class CoatStats(_Response):
    """The dry film a coverage plan lays (docs/coverage.md gives every formula): statistics
    over the region's vertices weighted by their area in the region."""

    model: str
    target_dry_um: float
    tolerance: float = Field(description="a fraction of the target")
    mean_um: float | None
    std_um: float | None
    cv: float | None = Field(description="null where no paint landed")
    min_um: float | None
    max_um: float | None
    within_tolerance_frac: float | None
    uncovered_m2: float = Field(description="region area below half the target")
    region_area_m2: float
    overspray_frac: float | None = Field(description="null where nothing was sprayed")
    paint_l: float = Field(description="wet paint used, litres")
    m2_per_h: float
    cycle_time_s: float
    spray_time_s: float
    sprayed_m3: float = Field(description="dry volume that left the gun towards the surface")
    deposited_m3: float
    spacing_m: float | None
    passes: int
    map_edge_m: float
    compute_time_s: float


class CoatMap(_Response):
    """The thickness map: the refined work surface."""

    vertices: list[Vec3] = Field(description="(V, 3) m, world")
    faces: list[tuple[int, int, int]] = Field(description="(F, 3) vertex indices")
    dry_um: list[float | None] = Field(description="(V,) dry film per vertex")
    in_region: list[bool] = Field(description="(V,) whether the vertex is in the region")


class Coat(CoatStats):
    """``coat``: the statistics and, unless ``coat_map`` was false, the map."""

    map: CoatMap | None = None


class PlanSummary(_Response):
    """The numbers a user checks first. Verification keys are null when it did not run."""

    scene: str
    fields: bool
    steps: int
    planned_steps: int
    completed: bool = Field(description="false: stopped early by an IK failure")
    sim_time_s: float
    compute_time_s: float
    path_length_m: float
    spot_travel_m: float
    max_spot_path_error_m: float
    spot_speed_min_mps: float
    spot_speed_max_mps: float
    nozzle_speed_max_mps: float
    max_joint_speed_rad_s: float
    min_cx: dict[str, float | None]
    max_force: dict[str, float | None]
    repulsive_steps: int
    ik_failures: list[IKFailureOut]
    min_clearance_m: float | None
    min_clearance_by_class_m: dict[str, float | None] | None = Field(
        description="the smallest distance of each body class, m: robot (links), tool, stream "
        "(against every obstacle but its painted surface), stream_surface (against that "
        "surface; about spot_margin by design); null for a class with nothing to measure"
    )
    collisions: list[CollisionOut] | None
    joint_limit_violations: list[JointLimitViolationOut] | None
    joint_speed_violations: list[JointSpeedViolationOut] | None
    verify_time_s: float | None
    prepare_s: float = Field(description="preparing the scene: robot, meshes, BVHs, path (s)")
    plan_s: float = Field(description="the step loop and the trajectory, never compiling (s)")
    compile_s: float = Field(description="compiling (or loading) the step loop first (s)")
    verify_s: float | None = Field(description="the exact check (s), null if not run")
    stream_ang_acc_rms_rad_s2: float = Field(description="RMS of the stream direction's angular acceleration")  # fmt: skip
    stream_ang_acc_max_rad_s2: float = Field(description="its largest magnitude")
    stream_reversals: int = Field(description="reversals of its angular velocity while a field acts")  # fmt: skip
    nozzle_speed_jitter_mps: float = Field(description="RMS of the nozzle speed off its 1 s moving average")  # fmt: skip
    stream_length_min_m: float | None
    stream_length_max_m: float | None
    joint_limit_steps: int = Field(description="steps where the joint-limit field acted")
    remedies: dict[str, Any] | None = Field(
        None, description="what was tried where the exact check found a collision "
        "(docs/plan-format.md, Remedies); null when remedies were not asked for",
    )  # fmt: skip
    warnings: list[str] = Field(
        default_factory=list, description="what must not be missed: NOT SAFE when the plan "
        "collides or breaks a joint limit, the remedy a safe plan needed, missing visual meshes",
    )  # fmt: skip
    coat: CoatStats | None = Field(None, description="a coverage plan's coat (absent otherwise)")


class PlanSummaryResponse(_Response):
    """``summary_only: true``: the plan's identity and summary, no per-step arrays."""

    format: PlanFormat
    scene: str
    summary: PlanSummary


class PlanResponse(_Response):
    """The plan file ``ff3d-plan/1``: T steps, F protected links, rows are steps."""

    format: PlanFormat
    scene: str
    robot_urdf: str
    base_pose: Matrix4 = Field(description="T_world_base")
    tool_pose: Matrix4 = Field(description="T_flange_nozzle")
    joint_names: list[str]
    field_names: list[str]
    obstacle_names: list[str]
    dt_s: float
    stream_length_m: float
    stream_length_range_m: tuple[float, float] = Field(description="m, a variable stream's [min, max]")  # fmt: skip
    fields: bool
    path_waypoints: list[Vec3]
    path_polyline: list[Vec3]
    time: list[float] = Field(description="(T,) s")
    joints: list[tuple[float, float, float, float, float, float]] = Field(description="(T, 6) rad")
    spot: list[Vec3]
    stream_dir: list[Vec3]
    nozzle: list[Vec3]
    stream_length: list[float] = Field(description="(T,) m, nozzle to spot")
    cx: list[list[float | None]] = Field(description="(T, F), null without an obstacle")
    force: list[list[Vec3]] = Field(description="(T, F, 3) eq. 8")
    min_point: list[list[Vec3 | None]]
    min_obstacle: list[list[int]] = Field(description="(T, F) index into obstacle_names, -1")
    moment: list[Vec3]
    branch: list[Branch]
    clearance_m: list[float | None] | None
    summary: PlanSummary
    spray_on: list[bool] | None = Field(None, description="(T,) a coverage plan's spray (absent otherwise)")  # fmt: skip
    spot_speed_mps: list[float] | None = Field(None, description="(T,) a coverage plan's planned spot speed")  # fmt: skip
    coat: Coat | None = Field(None, description="a coverage plan's coat and its map")
    robot: RobotRef | None = Field(None, description="a timed plan's arm, by a stable reference")
    export: ExportSettings | None = Field(None, description="a timed plan's export settings")
    timed: Timed | None = Field(None, description="a timed plan's time law and its check")


class BatchItem(BaseModel):
    """One plan of a batch: its result, or its error as a single ``POST /plan`` would give
    it (``status_code`` and ``error.detail``), or ``cancelled``."""

    index: int
    state: Literal["ok", "error", "cancelled"]
    status_code: int | None
    result: PlanResponse | PlanSummaryResponse | None = None
    error: ErrorResponse | None = None


class BatchResponse(BaseModel):
    total: int
    succeeded: int
    failed: int
    cancelled: int
    items: list[BatchItem] = Field(description="in request order")


#: ``interrupted``: the server stopped before the job finished (``message`` says what
#: was kept); ``done``, ``cancelled`` and ``interrupted`` are final.
JobState = Literal["queued", "running", "done", "cancelled", "interrupted"]


class JobStatus(BaseModel):
    id: str
    status: JobState
    total: int
    done: int = Field(description="items finished (ok or error)")
    succeeded: int
    failed: int
    cancelled: int
    progress: float = Field(description="done / total, 0..1")
    created_at: float = Field(description="Unix time, s")
    started_at: float | None
    finished_at: float | None
    elapsed_s: float | None
    message: str | None = Field(
        None, description="why an interrupted job stopped; what a stations job is doing"
    )


# ---------------------------------------------------------------------------------------
# data


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    workers: int
    pool_ready: bool
    #: the planner's kernels: ``ready`` (compiled ahead: the workers load them),
    #: ``compiling`` (the install's ``ff3d compile`` was skipped: plans are refused with
    #: ``Retry-After`` until they are), ``failed`` (the workers compile what they need)
    kernels: Literal["idle", "ready", "compiling", "failed"]
    limits: dict[str, int]


class RobotIK(BaseModel):
    """The inverse kinematics an arm gets: the closed form (an OPW arm) or the numeric IK."""

    kind: Literal["opw", "numeric"]
    opw: dict[str, float] | None = Field(
        None, description="OPW parameters a1, a2, b, c1, c2, c3, c4 (m), for kind opw"
    )
    signs: list[int] | None = Field(None, description="per-joint sign corrections (opw)")
    offsets_rad: list[float] | None = Field(None, description="per-joint zero offsets (opw)")
    reason: str | None = Field(None, description="why the closed form does not fit (numeric)")


class RobotInfo(BaseModel):
    name: str
    urdf: str = Field(description="relative to the data folder")
    joint_names: list[str]
    link_names: list[str]
    joint_limits_rad: list[tuple[float, float]]
    velocity_limits_rad_s: list[float | None]
    ik: RobotIK
    reach_m: float = Field(description="how far the flange gets from J1's axis")
    warnings: list[str] = Field(description="e.g. a moving link without collision geometry")


class RobotList(BaseModel):
    robots: list[RobotInfo]


class SceneInfo(BaseModel):
    name: str
    description: str
    obstacles: list[str]
    work_surfaces: list[str]
    waypoints: int
    error: str | None = Field(None, description="set when the scene file is invalid")


class SceneList(BaseModel):
    scenes: list[SceneInfo]


class ScanReport(BaseModel):
    """What reading an uploaded scan found (SI units; the box in the scan's own frame)."""

    file: str = Field(description="the name it was uploaded as")
    format: str
    points_read: int
    points_cropped: int
    points_kept: int
    bbox_min: list[float]
    bbox_max: list[float]
    voxel_m: float | None
    spacing_estimate_m: float
    noise_estimate_m: float
    spacing_m: float
    noise_m: float
    margin_m: float = Field(
        description="spacing + 3 x noise: the fields and the check inflate the cloud by it"
    )
    load_s: float


class ScanResponse(BaseModel):
    """An uploaded scan, kept: name it in a scene's obstacle as ``cloud: {file: <file>}``."""

    file: str = Field(description="the scan's reference, `@scans/<sha256>.<suffix>`")
    bytes: int
    report: ScanReport


# ---------------------------------------------------------------------------------------
# trajectory -> JSON


def plan_dict(traj: Any, *, summary_only: bool = False, coat_map: bool = True) -> dict[str, Any]:
    """The plan JSON of a :class:`~ff3d.planning.trajectory.Trajectory` as a dict (the CLI's
    writer; ``coat_map=False`` leaves a coverage plan's thickness map out)."""
    if summary_only:
        return {"format": PLAN_FORMAT, "scene": traj.scene.name, "summary": plan_summary(traj)}
    return plan_to_dict(traj, coat_map=coat_map)


def plan_json(traj: Any, *, summary_only: bool = False, coat_map: bool = True) -> bytes:
    """:func:`plan_dict` validated against :class:`PlanResponse` (or
    :class:`PlanSummaryResponse`), as compact JSON bytes (no NaN: non-finite is null).
    Keys a plan does not have (a waypoint plan's coverage keys) stay absent, as in the
    CLI's file."""
    model = PlanSummaryResponse if summary_only else PlanResponse
    return (
        model.model_validate(plan_dict(traj, summary_only=summary_only, coat_map=coat_map))
        .model_dump_json(exclude_unset=True)
        .encode()
    )


def batch_json(results: Sequence[tuple[int, bytes] | None]) -> bytes:
    """A :class:`BatchResponse` from per-item ``(status_code, body)`` results (``None``:
    cancelled), in order. The bodies are already-validated JSON and are embedded as is."""
    parts, ok, failed = [], 0, 0
    for i, r in enumerate(results):
        if r is None:
            parts.append(b'{"index":%d,"state":"cancelled","status_code":null}' % i)
        elif r[0] == 200:
            ok += 1
            parts.append(b'{"index":%d,"state":"ok","status_code":200,"result":%s}' % (i, r[1]))
        else:
            failed += 1
            parts.append(
                b'{"index":%d,"state":"error","status_code":%d,"error":%s}' % (i, r[0], r[1])
            )
    head = b'{"total":%d,"succeeded":%d,"failed":%d,"cancelled":%d,"items":[' % (
        len(results),
        ok,
        failed,
        len(results) - ok - failed,
    )
    return head + b",".join(parts) + b"]}"
