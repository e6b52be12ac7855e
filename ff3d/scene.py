"""Scenes: the robot and where it stands, the obstacles and work surfaces, the stream,
the path and every planner parameter, read from and written to a documented YAML/JSON
format (``docs/scene-format.md``), validated with errors that name the bad field.

:class:`Scene` is the pure description (frozen dataclasses, SI units). Geometry is built
from it by :class:`SceneGeometry`: obstacle meshes in their own frames, their BVHs and
the work-surface queries (closest point, normal), cached so that moving an obstacle
rebuilds nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml

from ff3d import transforms as tf
from ff3d.data import resolve_inside, robot_urdf, scenes_dir
from ff3d.errors import DataPathError, MeshError, SceneError
from ff3d.geometry import MeshBVH, ObstacleSet
from ff3d.transforms import FloatArray

FORMAT = "ff3d-scene/1"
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


# ---------------------------------------------------------------------------------------
# the description


@dataclass(frozen=True, kw_only=True)
class RobotSetup:
    """The arm, where it stands and what it holds.

    Attributes:
        urdf: a robot folder in ``robots/`` (default: the paper's Denso VS-6556).
        T_world_base: the arm's base on the lift platform, (4, 4).
        T_flange_nozzle: the spray gun: nozzle pose on the flange; the stream leaves along
            the nozzle's +z. Identity folds the gun into the stream, as the paper does.
        home: joint angles (rad) the first IK solution is chosen nearest to.
    """

    urdf: str = "denso_vs6556"
    T_world_base: FloatArray = field(default_factory=lambda: np.eye(4))
    T_flange_nozzle: FloatArray = field(default_factory=lambda: np.eye(4))
    home: tuple[float, ...] = (0.0, 0.0, 90 * DEG, 0.0, 0.0, 0.0)


@dataclass(frozen=True, kw_only=True)
class StreamConfig:
    """The virtual stream link from the nozzle to the spot.

    Attributes:
        length_m: nozzle to spot, m (paper case 2: 400 mm, case 3: 350 mm).
        spot_margin_m: the stream's second focus stops this far short of the spot, so the
            painted surface, which the stream touches at the spot, stays outside its force
            field while the stream is near its planned (normal) orientation. See
            docs/method-decisions.md.
    """

    length_m: float = 400 * MM
    spot_margin_m: float = 20 * MM


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """Step-loop parameters (paper section 4 defaults).

    Attributes:
        speed_mps: spot speed along the path, v_p (30 mm/s).
        dt_s: step, s (0.1).
        km: the stream's mass factor Km in eq. 18 (2).
        ksp: the restoring spring Ksp in eq. 13 (2).
        moment_mode: ``"switch"`` (eq. 14: the spring acts only when no force does) or
            ``"sum"`` (repulsive moments and spring always added).
        fields: False plans with the force fields switched off (the spot follows the plan
            exactly), to show what the fields avoid.
        max_steps: refuse paths longer than this many steps.
    """

    speed_mps: float = 30 * MM
    dt_s: float = 0.1
    km: float = 2.0
    ksp: float = 2.0
    moment_mode: str = "switch"
    fields: bool = True
    max_steps: int = 200_000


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
    """One obstacle: a primitive or a mesh, with its pose.

    Attributes:
        name: unique label.
        shape: ``box`` (size x, y, z), ``cylinder`` (radius, length, along local z),
            ``sphere`` (radius,) or ``mesh``.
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
        return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """A path waypoint on a work surface; ``direction`` overrides the planned stream
    direction there (unit, nozzle towards spot; default: into the surface, along its normal)."""

    point: tuple[float, ...]
    direction: tuple[float, ...] | None = None


@dataclass(frozen=True, kw_only=True)
class PathSpec:
    """The planned spot path.

    Attributes:
        surface: the work surface (obstacle name) the waypoints are on.
        waypoints: at least two.
        follow_surface: True joins waypoints along the surface (a dense polyline of chord
            points projected onto it, for curved surfaces such as the ventilator); False
            by straight segments.
        spacing_m: polyline spacing when following the surface.
        roll_reference: world vector the planned tool x axis is aligned with (the roll
            about the stream only moves J6).
    """

    surface: str
    waypoints: tuple[Waypoint, ...]
    follow_surface: bool = False
    spacing_m: float = 5 * MM
    roll_reference: tuple[float, float, float] = (1.0, 0.0, 0.0)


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
    source: str | None = None  # the file it came from, for messages
    base_dir: str | None = None  # where its mesh files are

    # -- editing helpers (the app and the API change scenes this way) -------------------
    def replace(self, **kw: Any) -> Scene:
        return dataclasses.replace(self, **kw)

    def obstacle(self, name: str) -> ObstacleSpec:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(
            f"no obstacle {name!r}; obstacles: {', '.join(o.name for o in self.obstacles)}"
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

    def with_waypoints(
        self, points: Sequence[Sequence[float]], directions: Sequence[Any] | None = None
    ) -> Scene:
        if self.path is None:
            raise SceneError("path", "the scene has no path to edit")
        dirs = list(directions) if directions is not None else [None] * len(points)
        wps = tuple(
            Waypoint(
                point=tuple(map(float, p)), direction=None if d is None else tuple(map(float, d))
            )
            for p, d in zip(points, dirs)
        )  # type: ignore[arg-type]
        return self.replace(path=dataclasses.replace(self.path, waypoints=wps))

    def to_dict(self) -> dict[str, Any]:
        return scene_to_dict(self)


# ---------------------------------------------------------------------------------------
# reading and validating


class _Doc:
    """A mapping being validated, with the dotted path used in errors."""

    def __init__(self, data: Any, where: str, source: str | None):
        self.where = where
        self.source = source
        if not isinstance(data, Mapping):
            self.fail("", f"expected a mapping, got {type(data).__name__}")
        self.data: Mapping[str, Any] = data
        self.used: set[str] = set()

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, msg: str) -> None:
        raise SceneError(self.path(key) if key else self.where, msg, self.source)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                self.fail(key, "required field is missing")
            return default
        return self.data[key]

    def sub(self, key: str, required: bool = False) -> _Doc:
        v = self.raw(key, ... if required else {})
        if v is None:
            v = {}
        return _Doc(v, self.path(key), self.source)

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        integer: bool = False,
    ) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, f"expected a number, got {v!r}")
        x = float(v)
        if not math.isfinite(x):
            self.fail(key, f"must be finite, got {v!r}")
        if integer and x != int(x):
            self.fail(key, f"expected an integer, got {v!r}")
        if lo is not None and (x <= lo if lo_open else x < lo):
            self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {x:g}")
        if hi is not None and x > hi:
            self.fail(key, f"must be <= {hi:g}, got {x:g}")
        return x

    def boolean(self, key: str, default: bool) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            self.fail(key, f"expected true or false, got {v!r}")
        return bool(v)

    def string(self, key: str, default: Any = ..., choices: Sequence[str] | None = None) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str) or not v:
            self.fail(key, f"expected a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}; got {v!r}")
        return str(v)

    def vector(
        self, key: str, n: int, default: Any = ..., *, positive: bool = False, unit: bool = False
    ) -> tuple[float, ...]:
        v = self.raw(key, default)
        return _vector(v, n, self.path(key), self.source, positive=positive, unit=unit)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            self.fail(
                extra[0], f"unknown field (allowed here: {', '.join(sorted(self.used)) or 'none'})"
            )


def _vector(
    v: Any, n: int, where: str, source: str | None, *, positive: bool = False, unit: bool = False
) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise SceneError(where, f"expected a list of {n} numbers, got {v!r}", source)
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
            raise SceneError(f"{where}[{i}]", f"expected a finite number, got {x!r}", source)
        if positive and float(x) <= 0:
            raise SceneError(f"{where}[{i}]", f"must be > 0, got {x!r}", source)
        out.append(float(x))
    if unit:
        norm = math.sqrt(sum(x * x for x in out))
        if norm < 1e-9:
            raise SceneError(where, "must be a non-zero direction", source)
        out = [x / norm for x in out]
    return tuple(out)


def _pose(d: _Doc, key: str) -> FloatArray:
    if not d.has(key):
        d.used.add(key)
        return np.eye(4)
    p = d.sub(key)
    xyz = p.vector("xyz", 3, (0.0, 0.0, 0.0))
    if p.has("wxyz") and p.has("rpy"):
        p.fail("rpy", "give either rpy or wxyz, not both")
    if p.has("wxyz"):
        q = p.vector("wxyz", 4)
        if abs(math.sqrt(sum(x * x for x in q)) - 1.0) > 1e-3:
            p.fail("wxyz", f"quaternion must have unit norm, got {q}")
        R = tf.matrix_from_quat(q)
    else:
        R = tf.matrix_from_rpy(p.vector("rpy", 3, (0.0, 0.0, 0.0)))
    p.done()
    return tf.make_pose(R, xyz)


def _pose_doc(T: FloatArray) -> dict[str, list[float]]:
    return {
        "xyz": [float(x) for x in T[:3, 3]],
        "wxyz": [float(x) for x in tf.quat_from_matrix(T[:3, :3])],
    }


def _parse_obstacle(d: _Doc, base_dir: Path | None, seen: set[str]) -> ObstacleSpec:
    name = d.string("name")
    if name in seen:
        d.fail("name", f"duplicate obstacle name {name!r}")
    if name == "stream":
        d.fail("name", "'stream' is reserved for the stream link")
    seen.add(name)
    kinds = [k for k in ("box", "cylinder", "sphere", "mesh") if d.has(k)]
    if len(kinds) != 1:
        d.fail("", f"give exactly one of box, cylinder, sphere, mesh (got {kinds or 'none'})")
    kind = kinds[0]
    g = d.sub(kind, required=True)
    kw: dict[str, Any] = {}
    if kind == "box":
        kw["size"] = g.vector("size", 3, positive=True)
    elif kind == "cylinder":
        kw["size"] = (
            g.number("radius", lo=0, lo_open=True),
            g.number("length", lo=0, lo_open=True),
        )
        kw["sections"] = int(g.number("sections", 96, lo=8, hi=4096, integer=True))
    elif kind == "sphere":
        kw["size"] = (g.number("radius", lo=0, lo_open=True),)
        kw["sections"] = int(g.number("sections", 96, lo=8, hi=4096, integer=True))
    else:
        kw["mesh_scale"] = g.number("scale", 1.0, lo=0, lo_open=True)
        if g.has("data"):
            import base64
            import binascii

            raw = g.raw("data")
            if not isinstance(raw, str):
                g.fail("data", "expected base64 text")
            try:
                kw["mesh_data"] = base64.b64decode(raw, validate=True)
            except (binascii.Error, ValueError):
                g.fail("data", "not valid base64")
            kw["mesh_format"] = g.string("format", choices=MESH_FORMATS)
        else:
            fn = g.string("file")
            ext = fn.rsplit(".", 1)[-1].lower()
            if ext not in MESH_FORMATS:
                g.fail(
                    "file", f"unsupported mesh format .{ext}; use one of {', '.join(MESH_FORMATS)}"
                )
            try:
                resolve_inside(base_dir or scenes_dir(), fn, "mesh file")
            except DataPathError as e:
                g.fail("file", str(e))
            kw["mesh_file"] = fn
    g.done()
    spec = ObstacleSpec(
        name=name,
        shape=kind,
        T_world_obstacle=_pose(d, "pose"),
        work_surface=d.boolean("work_surface", False),
        color=d.vector("color", 3, (0.62, 0.64, 0.68)),  # type: ignore[arg-type]
        **kw,
    )
    if any(not 0 <= c <= 1 for c in spec.color):
        d.fail("color", f"RGB components must be in [0, 1], got {list(spec.color)}")
    d.done()
    return spec


def _parse_field(d: _Doc, seen: set[str]) -> FieldConfig:
    name = d.string("name")
    if name in seen:
        d.fail("name", f"duplicate field name {name!r}")
    seen.add(name)
    link = d.string("link")
    f = FieldConfig(
        name=name,
        link=link,
        p1=d.vector("p1", 3, (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
        p2=d.vector("p2", 3, (0.0, 0.0, 0.0)),  # type: ignore[arg-type]
        kf=d.number("kf", lo=0, lo_open=True),
        kp=d.number("kp", lo=1, lo_open=True, hi=10),
        er=d.number("er", lo=0, lo_open=True, hi=10),
        er_mode=d.string("er_mode", "fixed", ("fixed", "speed")),
        er_floor=d.number("er_floor", 0.01, lo=0, lo_open=True, hi=10),
        v_max_mps=d.number("v_max", 0.5, lo=0, lo_open=True),
        transfer=d.string("transfer", "direct", ("direct", "perpendicular", "none")),
    )
    if link != "stream" and math.dist(f.p1, f.p2) < 1e-6:
        d.fail("p2", "the two foci must be distinct (at least 1 micrometre apart)")
    d.done()
    return f


def scene_from_dict(
    doc: Any, *, source: str | None = None, base_dir: Path | str | None = None
) -> Scene:
    """Validate a scene document (the parsed YAML/JSON) into a :class:`Scene`.

    Raises:
        SceneError: naming the first bad field, e.g. ``obstacles[2].box.size[1]``.
    """
    base = Path(base_dir) if base_dir is not None else scenes_dir()
    d = _Doc(doc, "", source)
    fmt = d.raw("format", FORMAT)
    if fmt != FORMAT:
        d.fail("format", f"expected {FORMAT!r}, got {fmt!r}")
    name = d.string("name")
    description = d.raw("description", "")
    if not isinstance(description, str):
        d.fail("description", "expected text")

    r = d.sub("robot")
    urdf = r.string("urdf", "denso_vs6556")
    try:
        robot_urdf(urdf)
    except DataPathError as e:
        r.fail("urdf", str(e))
    home = r.vector("home", 6, RobotSetup().home)
    robot = RobotSetup(
        urdf=urdf, T_world_base=_pose(r, "base"), T_flange_nozzle=_pose(r, "tool"), home=home
    )
    r.done()

    s = d.sub("stream")
    stream = StreamConfig(
        length_m=s.number("length", 0.4, lo=0.01, hi=5.0),
        spot_margin_m=s.number("spot_margin", 0.02, lo=0.0),
    )
    if stream.spot_margin_m >= 0.5 * stream.length_m:
        s.fail(
            "spot_margin",
            f"must be less than half the stream length ({stream.length_m:g} m), got {stream.spot_margin_m:g}",
        )
    s.done()

    p = d.sub("planner")
    planner = PlannerConfig(
        speed_mps=p.number("speed", 0.03, lo=0, lo_open=True, hi=10.0),
        dt_s=p.number("dt", 0.1, lo=0, lo_open=True, hi=10.0),
        km=p.number("km", 2.0, lo=0, lo_open=True),
        ksp=p.number("ksp", 2.0, lo=0),
        moment_mode=p.string("moment_mode", "switch", ("switch", "sum")),
        fields=p.boolean("fields", True),
        max_steps=int(p.number("max_steps", 200_000, lo=1, hi=MAX_STEPS, integer=True)),
    )
    p.done()

    if d.has("fields"):
        raw = d.raw("fields")
        if not isinstance(raw, list) or not raw:
            d.fail("fields", "expected a non-empty list of protected links")
        seen_f: set[str] = set()
        fields = tuple(
            _parse_field(_Doc(x, f"fields[{i}]", source), seen_f) for i, x in enumerate(raw)
        )
    else:
        d.used.add("fields")
        fields = paper_fields()

    raw_obs = d.raw("obstacles", [])
    if not isinstance(raw_obs, list):
        d.fail("obstacles", "expected a list")
    seen_o: set[str] = set()
    obstacles = tuple(
        _parse_obstacle(_Doc(x, f"obstacles[{i}]", source), base, seen_o)
        for i, x in enumerate(raw_obs)
    )

    path = None
    if d.has("path"):
        path = _parse_path(d.sub("path"), obstacles)
    else:
        d.used.add("path")
    d.done()
    scene = Scene(
        name=name,
        description=description,
        robot=robot,
        stream=stream,
        planner=planner,
        fields=fields,
        obstacles=obstacles,
        path=path,
        source=source,
        base_dir=str(base),
    )
    _check_fields_against_robot(scene)
    return scene


def _parse_path(d: _Doc, obstacles: tuple[ObstacleSpec, ...]) -> PathSpec:
    surface = d.string("surface")
    work = [o.name for o in obstacles if o.work_surface]
    if surface not in work:
        d.fail(
            "surface",
            f"{surface!r} is not a work surface; work surfaces: {', '.join(work) or 'none (set work_surface: true on an obstacle)'}",
        )
    raw = d.raw("waypoints")
    if not isinstance(raw, list) or len(raw) < 2:
        d.fail(
            "waypoints",
            f"need at least 2 waypoints, got {len(raw) if isinstance(raw, list) else raw!r}",
        )
    if len(raw) > MAX_WAYPOINTS:
        d.fail("waypoints", f"at most {MAX_WAYPOINTS} waypoints, got {len(raw)}")
    wps: list[Waypoint] = []
    for i, w in enumerate(raw):
        where = d.path(f"waypoints[{i}]")
        if isinstance(w, Mapping):
            wd = _Doc(w, where, d.source)
            wp = Waypoint(
                point=wd.vector("point", 3),
                direction=wd.vector("direction", 3, None, unit=True)
                if wd.has("direction")
                else None,
            )  # type: ignore[arg-type]
            wd.done()
        else:
            wp = Waypoint(point=_vector(w, 3, where, d.source))  # type: ignore[arg-type]
        if wps and math.dist(wps[-1].point, wp.point) < 1e-6:
            d.fail(f"waypoints[{i}]", "repeats the previous waypoint")
        wps.append(wp)
    spec = PathSpec(
        surface=surface,
        waypoints=tuple(wps),
        follow_surface=d.boolean("follow_surface", False),
        spacing_m=d.number("spacing", 5 * MM, lo=0.1 * MM, hi=1.0),
        roll_reference=d.vector("roll_reference", 3, (1.0, 0.0, 0.0), unit=True),  # type: ignore[arg-type]
    )
    d.done()
    return spec


def _check_fields_against_robot(scene: Scene) -> None:
    from ff3d.robot import load_robot

    robot = load_robot(robot_urdf(scene.robot.urdf))
    for i, f in enumerate(scene.fields):
        if f.link != "stream" and f.link not in robot.link_names:
            raise SceneError(
                f"fields[{i}].link",
                f"robot {robot.name!r} has no link {f.link!r}; links: stream, {', '.join(robot.link_names)}",
                scene.source,
            )


def load_scene(path: str | Path) -> Scene:
    """Read a scene file (``.yaml``, ``.yml`` or ``.json``); mesh files are looked up
    beside it and may not leave its folder."""
    p = Path(path)
    if not p.is_file():
        raise SceneError("", f"no such scene file: {p}", str(p))
    text = p.read_text()
    try:
        doc = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        raise SceneError(
            "", f"not valid {'JSON' if p.suffix.lower() == '.json' else 'YAML'}: {e}", str(p)
        ) from None
    return scene_from_dict(doc, source=str(p), base_dir=p.resolve().parent)


def parse_scene_text(text: str, *, source: str = "<upload>", base_dir: Path | None = None) -> Scene:
    """Parse scene YAML or JSON text (an upload or a request body)."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SceneError("", f"not valid YAML or JSON: {e}", source) from None
    return scene_from_dict(doc, source=source, base_dir=base_dir)


# ---------------------------------------------------------------------------------------
# writing


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as a document :func:`scene_from_dict` reads back (poses as xyz + wxyz)."""
    import base64

    def obstacle_doc(o: ObstacleSpec) -> dict[str, Any]:
        d: dict[str, Any] = {"name": o.name}
        if o.shape == "box":
            d["box"] = {"size": list(o.size)}
        elif o.shape == "cylinder":
            d["cylinder"] = {"radius": o.size[0], "length": o.size[1], "sections": o.sections}
        elif o.shape == "sphere":
            d["sphere"] = {"radius": o.size[0], "sections": o.sections}
        else:
            m: dict[str, Any] = {"scale": o.mesh_scale}
            if o.mesh_data is not None:
                m["data"] = base64.b64encode(o.mesh_data).decode()
                m["format"] = o.mesh_format
            else:
                m["file"] = o.mesh_file
            d["mesh"] = m
        d["pose"] = _pose_doc(o.T_world_obstacle)
        d["work_surface"] = o.work_surface
        d["color"] = list(o.color)
        return d

    doc: dict[str, Any] = {
        "format": FORMAT,
        "name": scene.name,
        "description": scene.description,
        "robot": {
            "urdf": scene.robot.urdf,
            "base": _pose_doc(scene.robot.T_world_base),
            "tool": _pose_doc(scene.robot.T_flange_nozzle),
            "home": list(scene.robot.home),
        },
        "stream": {"length": scene.stream.length_m, "spot_margin": scene.stream.spot_margin_m},
        "planner": {
            "speed": scene.planner.speed_mps,
            "dt": scene.planner.dt_s,
            "km": scene.planner.km,
            "ksp": scene.planner.ksp,
            "moment_mode": scene.planner.moment_mode,
            "fields": scene.planner.fields,
            "max_steps": scene.planner.max_steps,
        },
        "fields": [
            {
                "name": f.name,
                "link": f.link,
                "p1": list(f.p1),
                "p2": list(f.p2),
                "kf": f.kf,
                "kp": f.kp,
                "er": f.er,
                "er_mode": f.er_mode,
                "er_floor": f.er_floor,
                "v_max": f.v_max_mps,
                "transfer": f.transfer,
            }
            for f in scene.fields
        ],
        "obstacles": [obstacle_doc(o) for o in scene.obstacles],
    }
    if scene.path is not None:
        doc["path"] = {
            "surface": scene.path.surface,
            "follow_surface": scene.path.follow_surface,
            "spacing": scene.path.spacing_m,
            "roll_reference": list(scene.path.roll_reference),
            "waypoints": [
                list(w.point)
                if w.direction is None
                else {"point": list(w.point), "direction": list(w.direction)}
                for w in scene.path.waypoints
            ],
        }
    return doc


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write a scene as YAML (or JSON for a ``.json`` name)."""
    p = Path(path)
    doc = scene_to_dict(scene)
    p.write_text(
        json.dumps(doc, indent=2)
        if p.suffix.lower() == ".json"
        else yaml.safe_dump(doc, sort_keys=False)
    )


# ---------------------------------------------------------------------------------------
# geometry


@lru_cache(maxsize=256)
def _mesh_cached(
    key: str, spec_json: str, base_dir: str | None, mesh_data: bytes | None
) -> tuple[trimesh.Trimesh, MeshBVH]:
    spec = json.loads(spec_json)
    shape = spec["shape"]
    if shape == "box":
        mesh = trimesh.creation.box(extents=spec["size"])
    elif shape == "cylinder":
        mesh = trimesh.creation.cylinder(
            radius=spec["size"][0], height=spec["size"][1], sections=spec["sections"]
        )
    elif shape == "sphere":
        # an icosphere whose edge length is about that of the requested sections
        subdiv = int(np.clip(round(math.log2(max(spec["sections"], 8) / 5.0)), 1, 6))
        mesh = trimesh.creation.icosphere(subdivisions=subdiv, radius=spec["size"][0])
    else:
        if mesh_data is not None:
            data, fmt = io.BytesIO(mesh_data), spec["mesh_format"]
        else:
            data, fmt = (
                resolve_inside(
                    Path(base_dir) if base_dir else scenes_dir(), spec["mesh_file"], "mesh file"
                ),
                None,
            )
        try:
            loaded = (
                trimesh.load(data, file_type=fmt, force="mesh")
                if fmt
                else trimesh.load(data, force="mesh")
            )
        except Exception as e:  # trimesh raises many types for unreadable files
            raise MeshError(f"cannot read the mesh: {e}") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise MeshError("the file holds no triangles")
        mesh = loaded.copy()
        mesh.apply_scale(spec["mesh_scale"])
    return mesh, MeshBVH.build(mesh.vertices, mesh.faces)


def obstacle_mesh(
    spec: ObstacleSpec, base_dir: str | None = None, where: str = ""
) -> tuple[trimesh.Trimesh, MeshBVH]:
    """The obstacle's mesh in its own frame and its BVH (cached by geometry, not pose)."""
    spec_json = json.dumps(
        {
            "shape": spec.shape,
            "size": list(spec.size),
            "sections": spec.sections,
            "mesh_file": spec.mesh_file,
            "mesh_format": spec.mesh_format,
            "mesh_scale": spec.mesh_scale,
        }
    )
    try:
        return _mesh_cached(
            spec.geometry_key(), spec_json, base_dir if spec.mesh_file else None, spec.mesh_data
        )
    except (MeshError, DataPathError) as e:
        raise SceneError(where or f"obstacle {spec.name!r}", str(e)) from None


class SceneGeometry:
    """Obstacle meshes, their BVH set and work-surface queries for one scene."""

    def __init__(self, scene: Scene):
        self.scene = scene
        meshes, bvhs = [], []
        for i, o in enumerate(scene.obstacles):
            m, b = obstacle_mesh(o, scene.base_dir, f"obstacles[{i}].mesh")
            meshes.append(m)
            bvhs.append(b)
        self.meshes: list[trimesh.Trimesh] = meshes
        names = [o.name for o in scene.obstacles]
        Ts = np.array([o.T_world_obstacle for o in scene.obstacles]).reshape(-1, 4, 4)
        self.obstacles = ObstacleSet.from_bvhs(names, bvhs, Ts)

    def world_mesh(self, i: int) -> trimesh.Trimesh:
        m = self.meshes[i].copy()
        m.apply_transform(self.scene.obstacles[i].T_world_obstacle)
        return m

    def closest_on(self, name: str, point: FloatArray) -> tuple[FloatArray, float]:
        """The closest point (world) of one obstacle's surface to ``point``, and the distance."""
        i = self.obstacles.index(name)
        only = np.zeros(len(self.obstacles), dtype=bool)
        only[i] = True
        val, q, _ = self.obstacles.with_active(only).min_focal_sum(point, point)
        return q, 0.5 * val

    def project_onto(self, name: str, point: FloatArray) -> FloatArray:
        """A point on one obstacle's surface under ``point``, for densifying paths.

        Curved primitives are first projected onto their ideal surface (radially), then
        onto the mesh from there: projecting a point deep inside straight onto a faceted
        mesh would jitter between facets.
        """
        i = self.obstacles.index(name)
        spec = self.scene.obstacles[i]
        if spec.shape in ("cylinder", "sphere"):
            T = spec.T_world_obstacle
            p = tf.transform_points(tf.invert(T), point)
            r = spec.size[0]
            radial = p.copy()
            if spec.shape == "cylinder":
                radial[2] = 0.0
            n = float(np.linalg.norm(radial))
            if n > 1e-9 and (spec.shape == "sphere" or abs(p[2]) < spec.size[1] / 2):
                p = p + radial / n * (r - n)
                point = tf.transform_points(T, p)
        return self.closest_on(name, point)[0]

    def normal_at(self, name: str, point: FloatArray) -> FloatArray:
        """Outward unit normal (world) of a work surface at a point on it.

        Analytic for primitives (smooth across the tessellation), the face normal of the
        nearest triangle for meshes.
        """
        i = self.obstacles.index(name)
        spec = self.scene.obstacles[i]
        T = spec.T_world_obstacle
        p = tf.transform_points(tf.invert(T), point)
        if spec.shape == "box":
            half = np.asarray(spec.size) / 2
            a = int(np.argmax(np.abs(p) - half))
            n = np.zeros(3)
            n[a] = np.sign(p[a]) or 1.0
        elif spec.shape == "cylinder":
            r, h = spec.size
            rho = math.hypot(p[0], p[1])
            if abs(abs(p[2]) - h / 2) < abs(rho - r) or rho < 1e-12:
                n = np.array([0.0, 0.0, np.sign(p[2]) or 1.0])
            else:
                n = np.array([p[0] / rho, p[1] / rho, 0.0])
        elif spec.shape == "sphere":
            n = p / np.linalg.norm(p)
        else:
            only = np.zeros(len(self.obstacles), dtype=bool)
            only[i] = True
            _, _, _, face = self.obstacles.with_active(only).query(point, point)
            n = self.meshes[i].face_normals[face]
        return T[:3, :3] @ n
