"""What a scene is: the robot and where it stands, the obstacles and work surfaces, the
stream, the path and every planner parameter, as frozen dataclasses in SI units.

Nothing here reads files or builds geometry (:mod:`ff3d.scene.io` and
:mod:`ff3d.scene.geometry` do); change a scene with :meth:`Scene.replace` or
``dataclasses.replace``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.export_spec import ExportSpec
from ff3d.scene.scans.spec import CloudSpec
from ff3d.scene.stations import FacesFacing, StationsSpec

FORMAT = "ff3d-scene/2"
MM = 1e-3
DEG = math.pi / 180

#: A waypoint farther than this from its work surface is an error; closer ones are
#: projected onto it (m).
WAYPOINT_SNAP_M = 2 * MM
#: Hard caps that keep a scene file from asking for absurd work (the REST API has its own,
#: stricter, configurable limits).
MAX_WAYPOINTS = 10_000
MAX_STEPS = 1_000_000
MESH_FORMATS = ("stl", "obj", "ply", "glb", "gltf", "off")


@dataclass(frozen=True, kw_only=True)
class InlineRobot:
    """A robot sent as data (an upload, a REST request): its URDF and the files it names,
    read nowhere else.

    Attributes:
        urdf_text: the URDF.
        urdf_path: where the URDF sits among ``files``: relative mesh names resolve from
            its folder, ``package://NAME/REST`` finds REST from there upwards.
        files: ``(relative name, bytes)`` of its meshes.
    """

    urdf_text: str
    urdf_path: str = "robot.urdf"
    files: tuple[tuple[str, bytes], ...] = ()


@dataclass(frozen=True, kw_only=True)
class RobotSetup:
    """The arm, where it stands and what it holds.

    Attributes:
        urdf: the robot, as :func:`ff3d.data.robot_urdf` resolves it: a robot folder in
            ``robots/`` (default: the paper's Denso VS-6556), or a staged copy
            (``@<digest>``) of the URDF named by ``urdf_file`` or sent as ``inline``.
        urdf_file: the ``.urdf`` file as the scene file names it (relative to it), or None.
        packages: ``(NAME, FOLDER)``: where ``package://NAME/...`` points, FOLDER as the
            scene file names it (relative to it).
        inline: a robot sent as data, or None.
        tip: the flange link (default: ``tool0`` where it exists, else the chain's end).
        T_world_base: the arm's base on the lift platform, (4, 4).
        T_flange_nozzle: the spray gun: nozzle pose on the flange; the stream leaves along
            the nozzle's +z. Identity folds the gun into the stream, as the paper does.
        home: joint angles (rad) the first IK solution is chosen nearest to.
        auto_home: ``home`` was not given: the plan starts from the IK solution at the
            path's first pose with the most margin to the joint limits (``home`` then
            holds the joints' mid-range, a picture before the first plan).
    """

    urdf: str = "denso_vs6556"
    urdf_file: str | None = None
    packages: tuple[tuple[str, str], ...] = ()
    inline: InlineRobot | None = None
    tip: str | None = None
    T_world_base: FloatArray = field(default_factory=lambda: np.eye(4))
    T_flange_nozzle: FloatArray = field(default_factory=lambda: np.eye(4))
    home: tuple[float, ...] = (0.0, 0.0, 90 * DEG, 0.0, 0.0, 0.0)
    auto_home: bool = False

    @property
    def label(self) -> str:
        """What a user calls this robot: its folder in ``robots/``, its file, or the
        inline URDF's name."""
        if self.urdf_file is not None:
            return self.urdf_file
        if self.inline is not None:
            return f"{self.inline.urdf_path} (sent inline)"
        return self.urdf


@dataclass(frozen=True, kw_only=True)
class StreamConfig:
    """The virtual stream link from the nozzle to the spot.

    Attributes:
        length_m: nozzle to spot, m (paper case 2: 400 mm, case 3: 350 mm).
        spot_margin_m: the stream's second focus stops this far short of the spot, so the
            painted surface, which the stream touches at the spot, stays outside its force
            field while the stream is near its planned (normal) orientation. See
            The method decisions in docs/method-decisions.md say why.
        shorten_m, lengthen_m: how much shorter and longer than ``length_m`` the stream
            may become (the spray's standoff tolerance; 0 and 0: a fixed stream). With a
            range the length is a state of the dynamics: the forces' parts along the
            stream push it, a spring pulls it back to ``length_m``, the nominal length.
            A scene file may give the range as ``length_m: [min, max]`` (nominal: the
            middle).
        length_ksp: Ksl, the length's spring, on its stretch ``length / length_m - 1``
            (the moment unit per unit stretch; equal to Ksp it returns the length at the
            orientation's rate).
    """

    length_m: float = 400 * MM
    spot_margin_m: float = 20 * MM
    shorten_m: float = 0.0
    lengthen_m: float = 0.0
    length_ksp: float = 2.0

    @property
    def length_range_m(self) -> tuple[float, float]:
        """``(shortest, longest)`` stream, m: ``length_m - shorten_m``, ``length_m +
        lengthen_m`` (equal for a fixed stream)."""
        return (self.length_m - self.shorten_m, self.length_m + self.lengthen_m)

    @property
    def variable(self) -> bool:
        """Whether the length is a state of the dynamics (a range, not one number)."""
        return self.shorten_m > 0.0 or self.lengthen_m > 0.0

    def problem(self) -> tuple[str, str] | None:
        """What is wrong with a stream whose parameters are each in their range, as
        ``(key, message)``, or None: the shortest stream must be longer than twice the
        spot margin (and than nothing)."""
        shortest = self.length_range_m[0]
        if self.shorten_m >= self.length_m:
            return (
                "shorten_m",
                f"must be less than the stream length ({self.length_m:g} m), got {self.shorten_m:g}",
            )
        if self.spot_margin_m >= 0.5 * shortest:
            what = "the shortest stream" if self.variable else "the stream length"
            return (
                "spot_margin_m",
                f"must be less than half {what} ({shortest:g} m), got {self.spot_margin_m:g}",
            )
        return None


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """Step-loop parameters (paper section 4 defaults).

    Attributes:
        speed_mps: spot speed along the path, v_p (30 mm/s).
        dt_s: step, s (0.1).
        km: the stream's mass factor Km in eq. 18 (2).
        ksp: the restoring spring Ksp in eq. 13 (2).
        moment_mode: ``"switch"`` (eq. 14: the spring acts only when no force does),
            ``"sum"`` (repulsive moments and spring always added) or ``"damped"`` (added,
            and the stream's orientation gets an angular velocity and the damper ``kd``:
            the paper's "damper factor", which takes the corner oscillation away).
        kd: Kd, the damped mode's damper: moment per rad/s of the stream's angular
            velocity (and force per m/s of a variable length's rate).
        joint_limit_margin_rad: the joint-limit field acts on a joint within this of a
            limit.
        joint_limit_gain: Kjl, the joint-limit field's torque at the limit (the moment
            unit; 0: no joint-limit field, as the paper).
        fields: False plans with the force fields switched off (the spot follows the plan
            exactly), to show what the fields avoid.
        max_steps: refuse paths longer than this many steps.
        coat_speed: a coverage path is planned with the coat in mind: re-planned with a
            per-step spot speed that makes up for the film where the fields tilted the
            stream (slower where it came out thin, faster where thick; docs/coverage.md).
        coat_speed_min, coat_speed_max: the spot speed's bounds then, as fractions of
            ``speed_mps``.
    """

    speed_mps: float = 30 * MM
    dt_s: float = 0.1
    km: float = 2.0
    ksp: float = 2.0
    moment_mode: str = "switch"
    fields: bool = True
    max_steps: int = 200_000
    kd: float = 6.0
    joint_limit_margin_rad: float = 0.2
    joint_limit_gain: float = 0.0
    coat_speed: bool = False
    coat_speed_min: float = 0.5
    coat_speed_max: float = 1.5


@dataclass(frozen=True, kw_only=True)
class FieldConfig:
    """One protected link: an ellipsoid force field on two foci (paper eqs 1-8).

    Attributes:
        name: label (``stream``, ``forearm``, ``upper_arm``...).
        link: the robot link the foci are fixed to, or ``"stream"`` for the stream link
            (foci: the nozzle and the point ``spot_margin_m`` short of the spot).
        p1, p2: foci in the link frame, m. The force acts towards ``p1`` (eq. 8).
        kf: maximum repulsive force (50 stream, 20 arm links).
        kp: D_min ratio, > 1 (1.01 stream, 1.1 arm links).
        er: D_max - D_min ratio Er (0.025 stream, 0.15 arm links), fixed mode.
        er_mode: ``"fixed"`` or ``"speed"``: Er = max(er_floor, |v(p1)| / v_max) (eq. 5).
        er_floor: lower bound of the speed-scaled Er (eq. 7 divides by Er).
        v_max_mps: the speed at which the speed-scaled Er reaches 1.
        transfer: how the force turns the stream: ``"direct"`` (r x F at the nozzle;
            stream and forearm), ``"perpendicular"`` (the part along the link, p1 -> p2,
            dropped first; the upper arm), ``"none"`` (observed, no moment).
    """

    name: str
    link: str
    p1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kf: float = 20.0
    kp: float = 1.1
    er: float = 0.15
    er_mode: str = "fixed"
    er_floor: float = 0.01
    v_max_mps: float = 0.5
    transfer: str = "direct"


def paper_fields() -> tuple[FieldConfig, ...]:
    """The paper's three protected links (section 4) on the Denso VS-6556 frames."""
    return (
        FieldConfig(name="stream", link="stream", kf=50.0, kp=1.01, er=0.025, transfer="direct"),
        # forearm: along its axis (link4 frame) from J4 to 50 mm beyond the wrist centre
        # (p1, the wrist end where the force acts), so that D_min covers the forearm and
        # the wrist housing; foci at the joint centres leave the housing outside D_min
        FieldConfig(
            name="forearm",
            link="link4",
            p1=(0.0, 0.0, 0.345),
            p2=(0.0, 0.0, 0.0),
            kf=20.0,
            kp=1.1,
            er=0.15,
            transfer="direct",
        ),
        # upper arm: elbow (p1) to shoulder (J2, p2); the part along it is dropped
        FieldConfig(
            name="upper_arm",
            link="link2",
            p1=(0.0, 0.0, 0.270),
            p2=(0.0, 0.0, 0.0),
            kf=20.0,
            kp=1.1,
            er=0.15,
            transfer="perpendicular",
        ),
    )


@dataclass(frozen=True, kw_only=True)
class ObstacleSpec:
    """One obstacle: a primitive, a mesh or a scanned point cloud, with its pose.

    Attributes:
        name: unique label.
        shape: ``box`` (size x, y, z), ``cylinder`` (radius, length, along local z),
            ``sphere`` (radius,), ``mesh`` or ``cloud`` (``cloud``; docs/scans.md).
        size: the primitive's dimensions, m.
        sections: tessellation of cylinders and spheres (the mesh is the obstacle for the
            fields and the exact check alike).
        mesh_file: for ``mesh``: a file beside the scene (STL, OBJ, PLY, GLB).
        mesh_data: for ``mesh``: the file's bytes inline (the REST API, uploads).
        mesh_format: the inline data's format (``stl``, ``glb``, ``ply``, ``obj``).
        mesh_scale: scale applied to the mesh file's coordinates (e.g. 0.001 for mm).
        T_world_obstacle: pose, (4, 4).
        work_surface: True if paths may be painted on it.
        color: RGB in [0, 1] for the app.
        cloud: for ``cloud``: the scan and how it is read.
    """

    name: str
    shape: str
    size: tuple[float, ...] = ()
    sections: int = 96
    mesh_file: str | None = None
    mesh_data: bytes | None = None
    mesh_format: str | None = None
    mesh_scale: float = 1.0
    T_world_obstacle: FloatArray = field(default_factory=lambda: np.eye(4))
    work_surface: bool = False
    color: tuple[float, float, float] = (0.62, 0.64, 0.68)
    cloud: CloudSpec | None = None

    def geometry_key(self) -> str:
        """What the mesh depends on (not the pose): the cache key of its BVH."""
        h = hashlib.sha1()
        h.update(
            json.dumps(
                [
                    self.shape,
                    list(self.size),
                    self.sections,
                    self.mesh_file,
                    self.mesh_format,
                    self.mesh_scale,
                ]
            ).encode()
        )
        if self.mesh_data is not None:
            h.update(self.mesh_data)
        if self.cloud is not None:
            h.update(json.dumps(self.cloud.key()).encode())
        return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class SprayConfig:
    """The spray gun: its deposition model and the coat it should lay (docs/coverage.md).

    Attributes:
        model: ``"beta"`` (a round spray whose flux through the plane at the nominal
            standoff is the beta profile), ``"gaussian"`` (a truncated Gaussian) or
            ``"elliptic_beta"`` (a fan: the double-beta ellipse, its long axis along the
            nozzle's x axis).
        width_m: the spray's diameter (the fan's length) at the nominal standoff, which
            is ``stream.length_m``; every model deposits nothing beyond it.
        depth_m: ``elliptic_beta``: the fan's short diameter at the nominal standoff.
        beta: the beta profile's exponent beta (``elliptic_beta``: beta1, along the fan).
        beta2: ``elliptic_beta``: beta2, across the fan.
        sigma_m: ``gaussian``: its standard deviation at the nominal standoff.
        flow_lpm: wet paint through the gun, litres per minute.
        solids: the paint's volume fraction of solids (dry film per wet volume).
        transfer_efficiency: the fraction of the paint that reaches the surface.
        target_dry_um: the dry film thickness wanted, micrometres.
        tolerance: the accepted deviation from the target, as a fraction of it.
    """

    model: str = "beta"
    width_m: float = 0.10
    depth_m: float = 0.04
    beta: float = 2.5
    beta2: float = 2.0
    sigma_m: float = 0.02
    flow_lpm: float = 0.03
    solids: float = 0.5
    transfer_efficiency: float = 0.6
    target_dry_um: float = 100.0
    tolerance: float = 0.2

    @property
    def dry_rate_m3_s(self) -> float:
        """Q = flow x solids x transfer efficiency: dry film volume per second (m^3/s)."""
        return self.flow_lpm / 60e3 * self.solids * self.transfer_efficiency

    def problem(self) -> tuple[str, str] | None:
        """What is wrong with a spray whose parameters are each in their range, as
        ``(key, message)``, or None."""
        if self.model == "gaussian" and self.sigma_m > self.width_m:
            return (
                "sigma_m",
                f"must be at most the spray width ({self.width_m:g} m) for the gaussian "
                f"model (it is cut off at half the width), got {self.sigma_m:g}",
            )
        return None


#: ``path.coverage.pattern``: one raster, or a second one across it.
COVERAGE_PATTERNS = ("raster", "crosshatch")
#: ``path.coverage.face``: the named faces of the primitives (in the obstacle's frame).
BOX_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
CYLINDER_FACES = ("side", "top", "bottom")


@dataclass(frozen=True, kw_only=True)
class CoverageSpec:
    """A coverage path: raster passes over a region of the work surface (docs/coverage.md).

    The region is exactly one of ``region``, ``face``, ``faces`` and ``faces_facing``.

    Attributes:
        region: a polygon of points on the surface (world, m), at least 3, in order.
        face: a whole face of a primitive: ``+x`` ... ``-z`` of a box, ``side``, ``top``
            or ``bottom`` of a cylinder.
        faces: indices of the surface mesh's triangles (as drawn: primitives are
            tessellated), sliced by parallel planes.
        faces_facing: every triangle facing one way, split into patches (several rasters).
        direction: the passes run along this world vector (projected onto the surface),
            or, on a cylinder's side, ``"along"`` its axis or ``"around"`` it. None with
            ``angle_rad`` None: along the region's longest extent.
        angle_rad: instead of ``direction``: the passes' angle in the surface from its
            reference axis (docs/coverage.md names it per surface).
        spacing_m: between neighbouring passes, m; None: chosen from the spray model
            (``auto``).
        overspray_m: how far the raster reaches past the region, spray on, (along the
            passes, across them), m; None: half the spray width both ways, the reach at
            which the region's edges get the full coat.
        start: the raster starts at its corner nearest to this point (world, m); None:
            the corner nearest to the robot's base.
        pattern: ``raster`` or ``crosshatch`` (a second raster across the first).
        edge_pass: a pass along the region's boundary first.
    """

    region: tuple[tuple[float, ...], ...] = ()
    face: str | None = None
    faces: tuple[int, ...] = ()
    faces_facing: FacesFacing | None = None
    direction: tuple[float, ...] | str | None = None
    angle_rad: float | None = None
    spacing_m: float | None = None
    overspray_m: tuple[float, float] | None = None
    start: tuple[float, ...] | None = None
    pattern: str = "raster"
    edge_pass: bool = False


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """A path waypoint on a work surface; ``direction`` overrides the planned stream
    direction there (unit, nozzle towards spot; default: into the surface, along its normal)."""

    point: tuple[float, ...]
    direction: tuple[float, ...] | None = None


@dataclass(frozen=True, kw_only=True)
class PathSpec:
    """The planned spot path: waypoints, or a coverage of a region (``coverage``).

    Attributes:
        surface: the work surface (obstacle name) the waypoints are on.
        waypoints: at least two (none for a coverage path).
        follow_surface: True joins waypoints along the surface (a dense polyline of chord
            points projected onto it, for curved surfaces such as the ventilator); False
            by straight segments.
        spacing_m: polyline spacing when following the surface.
        roll_reference: world vector the planned tool x axis is aligned with (the roll
            about the stream only moves J6).
        coverage: instead of waypoints, raster passes over a region of the surface (the
            tool x axis across the passes; curved passes are polylines ``spacing_m``
            apart on the surface).
    """

    surface: str
    waypoints: tuple[Waypoint, ...] = ()
    follow_surface: bool = False
    spacing_m: float = 5 * MM
    roll_reference: tuple[float, float, float] = (1.0, 0.0, 0.0)
    coverage: CoverageSpec | None = None


@dataclass(frozen=True, kw_only=True)
class Scene:
    """A whole planning problem."""

    name: str
    description: str = ""
    robot: RobotSetup = field(default_factory=RobotSetup)
    stream: StreamConfig = field(default_factory=StreamConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    fields: tuple[FieldConfig, ...] = field(default_factory=paper_fields)
    obstacles: tuple[ObstacleSpec, ...] = ()
    path: PathSpec | None = None
    spray: SprayConfig = field(default_factory=SprayConfig)
    stations: StationsSpec | None = None  # where the base may stand (ff3d.stations)
    export: ExportSpec = field(default_factory=ExportSpec)
    source: str | None = None  # the file it came from, for messages
    base_dir: str | None = None  # where its mesh files are

    # -- editing helpers (the app and the API change scenes this way) -------------------
    def replace(self, **kw: Any) -> Scene:
        return dataclasses.replace(self, **kw)

    def obstacle(self, name: str) -> ObstacleSpec:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise SceneError(
            "obstacles",
            f"no obstacle {name!r}; obstacles: {', '.join(o.name for o in self.obstacles)}",
            self.source,
        )

    def with_obstacle_pose(self, name: str, T_world_obstacle: FloatArray) -> Scene:
        self.obstacle(name)
        obs = tuple(
            dataclasses.replace(o, T_world_obstacle=np.asarray(T_world_obstacle, dtype=float))
            if o.name == name
            else o
            for o in self.obstacles
        )
        return self.replace(obstacles=obs)
