"""A scene document (the parsed YAML/JSON) validated into a :class:`~ff3d.scene.model.Scene`,
section by section: robot, obstacles, fields, stream, path (waypoints or coverage),
spray and planner. Tunable parameters are read and checked by their rows of
:data:`ff3d.scene.params.PARAMS`.
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ff3d.data import STAGED, MeshSearch, list_robots, resolve_inside, robot_urdf, scenes_dir
from ff3d.errors import DataPathError, RobotModelError, SceneError, shown
from ff3d.kinematics.arm import mid_range
from ff3d.kinematics.robot import stage_inline_robot, stage_urdf_file
from ff3d.scene.document import FORMAT_V1, Doc, read_pose, read_vector
from ff3d.scene.export_parse import parse_export
from ff3d.scene.model import (
    BOX_FACES,
    COVERAGE_PATTERNS,
    CYLINDER_FACES,
    FORMAT,
    MAX_WAYPOINTS,
    MESH_FORMATS,
    MM,
    CoverageSpec,
    FieldConfig,
    InlineRobot,
    ObstacleSpec,
    PathSpec,
    PlannerConfig,
    RobotSetup,
    Scene,
    SprayConfig,
    StreamConfig,
    Waypoint,
)
from ff3d.scene.params import group, param
from ff3d.scene.robot_setup import default_fields, setup_robot
from ff3d.scene.scans.section import parse_cloud
from ff3d.scene.stations_parse import parse_faces_facing, parse_stations

#: The longest description a scene takes (characters).
MAX_DESCRIPTION = 100_000


def _parse_robot(r: Doc, base: Path) -> RobotSetup:
    """``robot:``: a robot folder in ``robots/``, a ``.urdf`` file beside the scene (its
    ``packages``), or an inline URDF (``urdf_text`` and its ``meshes``); the flange
    (``tip``), base, tool and home. The arm is loaded here, so that every problem with
    it (a bad URDF, a missing mesh, 5 joints) names this section's field."""
    if r.has("urdf_text") or r.has("meshes") or r.has("urdf_path"):
        if r.has("urdf"):
            r.fail(
                "urdf", "give either urdf (a robot or a .urdf file) or urdf_text (inline), not both"
            )
        where, kw = "urdf_text", _inline_robot(r)
    else:
        where, kw = "urdf", _robot_file(r, base)
    tip = r.raw("tip", None)
    if tip is not None and (not isinstance(tip, str) or not tip):
        r.fail("tip", f"expected a link name, got {shown(tip)}")
    setup = RobotSetup(
        **kw, tip=tip, T_world_base=read_pose(r, "base"), T_flange_nozzle=read_pose(r, "tool")
    )
    try:
        robot = setup_robot(setup)
    except RobotModelError as e:
        r.fail("tip" if tip is not None and f"no link {tip!r}" in e.message else where, e.message)
    if r.has("home"):
        setup = dataclasses.replace(setup, home=r.vector("home", 6))
    else:
        r.used.add("home")
        setup = dataclasses.replace(setup, home=mid_range(robot), auto_home=True)
    r.done()
    return setup


def _robot_file(r: Doc, base: Path) -> dict[str, Any]:
    urdf = r.string("urdf", RobotSetup().urdf)
    raw = r.raw("packages", {}) or {}
    if not isinstance(raw, Mapping) or not all(
        isinstance(k, str) and isinstance(v, str) and k and v for k, v in raw.items()
    ):
        r.fail("packages", "expected a mapping of package names to folders")
    if not urdf.lower().endswith(".urdf"):
        if raw:
            r.fail(
                "packages", "only for a .urdf file named by its path (robots/ are found by name)"
            )
        if urdf.startswith(STAGED):
            r.fail("urdf", f"{urdf!r} is not a robot name")
        try:
            robot_urdf(urdf)
        except DataPathError as e:
            r.fail("urdf", f"{e} (robots: {', '.join(list_robots())})")
        return {"urdf": urdf}
    try:
        path = resolve_inside(base, urdf, "URDF")
    except DataPathError as e:
        r.fail("urdf", str(e))
    folders = []
    for name, folder in raw.items():
        try:
            folders.append((name, resolve_inside(base, folder, f"package {name!r}")))
        except DataPathError as e:
            r.fail(f"packages.{name}", str(e))
    try:
        ref = stage_urdf_file(path, MeshSearch(path.parent, base, tuple(folders)))
    except RobotModelError as e:
        r.fail("urdf", e.message)
    return {"urdf": ref, "urdf_file": urdf, "packages": tuple(raw.items())}


def _inline_robot(r: Doc) -> dict[str, Any]:
    text = r.raw("urdf_text")
    if not isinstance(text, str) or not text.strip():
        r.fail("urdf_text", "expected the URDF's text")
    where = r.string("urdf_path", InlineRobot(urdf_text="").urdf_path)
    raw = r.raw("meshes", {}) or {}
    if not isinstance(raw, Mapping):
        r.fail("meshes", "expected a mapping of file names to base64 data")
    files = []
    for name, data in raw.items():
        if not isinstance(data, str):
            r.fail(f"meshes.{name}", "expected base64 text")
        try:
            files.append((str(name), base64.b64decode(data, validate=True)))
        except (binascii.Error, ValueError):
            r.fail(f"meshes.{name}", "not valid base64")
    inline = InlineRobot(urdf_text=text, urdf_path=where, files=tuple(sorted(files)))
    try:
        ref = stage_inline_robot(text, where, dict(inline.files), r.source or "request")
    except RobotModelError as e:
        r.fail("urdf_text", e.message)
    return {"urdf": ref, "inline": inline}


def _parse_obstacle(d: Doc, base_dir: Path | None, seen: set[str]) -> ObstacleSpec:
    name = d.string("name")
    if name in seen:
        d.fail("name", f"duplicate obstacle name {name!r}")
    if name == "stream":
        d.fail("name", "'stream' is reserved for the stream link")
    seen.add(name)
    kinds = [k for k in ("box", "cylinder", "sphere", "mesh", "cloud") if d.has(k)]
    if len(kinds) != 1:
        d.fail(
            "", f"give exactly one of box, cylinder, sphere, mesh, cloud (got {kinds or 'none'})"
        )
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
    elif kind == "cloud":
        kw = parse_cloud(g, base_dir or scenes_dir(), d)  # docs/scans.md; its pose too
    else:
        kw = _parse_mesh(g, base_dir)
    g.done()
    spec = ObstacleSpec(
        name=name,
        shape=kind,
        T_world_obstacle=kw.pop("T_world_obstacle") if kind == "cloud" else read_pose(d, "pose"),
        work_surface=d.boolean("work_surface", False),
        color=d.vector("color", 3, (0.62, 0.64, 0.68)),  # type: ignore[arg-type]
        **kw,
    )
    if any(not 0 <= c <= 1 for c in spec.color):
        d.fail("color", f"RGB components must be in [0, 1], got {list(spec.color)}")
    d.done()
    return spec


def _parse_mesh(g: Doc, base_dir: Path | None) -> dict[str, Any]:
    """An obstacle's ``mesh`` section: its scale and its data (base64 with a format) or
    file (inside the scene's folder); the ObstacleSpec fields."""
    kw: dict[str, Any] = {"mesh_scale": g.number("scale", 1.0, lo=0, lo_open=True)}
    if g.has("data"):
        raw = g.raw("data")
        if not isinstance(raw, str):
            g.fail("data", "expected base64 text")
        try:
            kw["mesh_data"] = base64.b64decode(raw, validate=True)
        except (binascii.Error, ValueError):
            g.fail("data", "not valid base64")
        kw["mesh_format"] = g.string("format", choices=MESH_FORMATS)
        return kw
    fn = g.string("file")
    ext = fn.rsplit(".", 1)[-1].lower()
    if ext not in MESH_FORMATS:
        g.fail("file", f"unsupported mesh format .{ext}; use one of {', '.join(MESH_FORMATS)}")
    try:
        resolve_inside(base_dir or scenes_dir(), fn, "mesh file")
    except DataPathError as e:
        g.fail("file", str(e))
    kw["mesh_file"] = fn
    return kw


def _parse_field(d: Doc, seen: set[str]) -> FieldConfig:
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
        **d.params(group("fields")),
    )
    if link != "stream" and math.dist(f.p1, f.p2) < 1e-6:
        d.fail("p2", "the two foci must be distinct (at least 1 micrometre apart)")
    d.done()
    return f


def parse_scene(doc: Any, source: str | None, base: Path) -> Scene:
    d = Doc(doc, "", source)
    fmt = d.raw("format", FORMAT)
    if fmt != FORMAT:
        d.fail("format", f"expected {FORMAT!r} (or {FORMAT_V1!r}), got {shown(fmt)}")
    name = d.string("name")
    description = d.raw("description", "")
    if not isinstance(description, str):
        d.fail("description", "expected text")
    if len(description) > MAX_DESCRIPTION:
        d.fail("description", f"at most {MAX_DESCRIPTION:,} characters, got {len(description):,}")

    robot = _parse_robot(d.sub("robot"), base)

    stream = _parse_stream(d.sub("stream"))

    p = d.sub("planner")
    planner = PlannerConfig(**p.params(group("planner")))
    p.done()

    spray = _parse_spray(d.sub("spray"))

    fields = _parse_fields(d, robot)
    obstacles = _parse_obstacles(d, base)

    stations = parse_stations(d.sub("stations")) if d.has("stations") else None
    path = None
    if d.has("path"):
        path = _parse_path(d.sub("path"), obstacles)
    else:
        d.used.add("path")
    export = parse_export(d.sub("export"))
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
        spray=spray,
        stations=stations,
        export=export,
        source=source,
        base_dir=str(base),
    )
    _check_fields_against_robot(scene)
    return scene


def _parse_fields(d: Doc, robot: RobotSetup) -> tuple[FieldConfig, ...]:
    """The protected links, or the robot's default ones where the scene lists none."""
    if not d.has("fields"):
        d.used.add("fields")
        return default_fields(robot)
    raw = d.raw("fields")
    if raw == "derived":  # every link's field derived, the paper's Denso too
        return default_fields(robot, derive=True)
    if not isinstance(raw, list) or not raw:
        d.fail("fields", "expected a non-empty list of protected links, or derived")
    seen: set[str] = set()
    return tuple(_parse_field(Doc(x, f"fields[{i}]", d.source), seen) for i, x in enumerate(raw))


def _parse_obstacles(d: Doc, base: Path) -> tuple[ObstacleSpec, ...]:
    raw = d.raw("obstacles", [])
    if not isinstance(raw, list):
        d.fail("obstacles", "expected a list")
    seen: set[str] = set()
    return tuple(
        _parse_obstacle(Doc(x, f"obstacles[{i}]", d.source), base, seen) for i, x in enumerate(raw)
    )


def _parse_stream(s: Doc) -> StreamConfig:
    """The stream; ``length_m`` may be a range ``[min, max]`` (nominal: the middle), the
    same as ``length_m: (min + max) / 2`` with ``shorten_m`` and ``lengthen_m`` half the
    range."""
    raw = s.data.get("length_m")
    if not isinstance(raw, (list, tuple)):
        stream = StreamConfig(**s.params(group("stream")))
    else:
        lo, hi = read_vector(raw, 2, s.path("length_m"), s.source)
        length = param("stream.length_m")
        for i, x in enumerate((lo, hi)):
            length.check(x, s.path(f"length_m[{i}]"), s.source)
        if not lo < hi:
            s.fail("length_m", f"a range [min, max] needs min < max, got {list(raw)}")
        for key in ("shorten_m", "lengthen_m"):
            if s.has(key):
                s.fail(key, "give the range as length_m: [min, max] or by shorten_m and "
                       "lengthen_m, not both")  # fmt: skip
        half = 0.5 * (hi - lo)
        values = s.params(tuple(p for p in group("stream") if p.key != "length_m"))
        stream = StreamConfig(**{**values, "length_m": lo + half, "shorten_m": half,
                                 "lengthen_m": half})  # fmt: skip
        s.used.add("length_m")
    problem = stream.problem()
    if problem is not None:
        s.fail(*problem)
    s.done()
    return stream


def _parse_path(d: Doc, obstacles: tuple[ObstacleSpec, ...]) -> PathSpec:
    surface = d.string("surface")
    work = [o.name for o in obstacles if o.work_surface]
    if surface not in work:
        d.fail(
            "surface",
            f"{surface!r} is not a work surface; work surfaces: {', '.join(work) or 'none (set work_surface: true on an obstacle)'}",
        )
    if d.has("coverage"):
        return _parse_coverage_path(d, next(o for o in obstacles if o.name == surface))
    raw = d.raw("waypoints")
    if not isinstance(raw, list) or len(raw) < 2:
        d.fail(
            "waypoints",
            f"need at least 2 waypoints, got {len(raw) if isinstance(raw, list) else shown(raw)}",
        )
    if len(raw) > MAX_WAYPOINTS:
        d.fail("waypoints", f"at most {MAX_WAYPOINTS} waypoints, got {len(raw)}")
    wps: list[Waypoint] = []
    for i, w in enumerate(raw):
        where = d.path(f"waypoints[{i}]")
        if isinstance(w, Mapping):
            wd = Doc(w, where, d.source)
            wp = Waypoint(
                point=wd.vector("point", 3),
                direction=wd.vector("direction", 3, None, unit=True)
                if wd.has("direction")
                else None,
            )  # type: ignore[arg-type]
            wd.done()
        else:
            wp = Waypoint(point=read_vector(w, 3, where, d.source))  # type: ignore[arg-type]
        if wps and math.dist(wps[-1].point, wp.point) < 1e-6:
            d.fail(f"waypoints[{i}]", "repeats the previous waypoint")
        wps.append(wp)
    spec = PathSpec(
        surface=surface,
        waypoints=tuple(wps),
        follow_surface=d.boolean("follow_surface", False),
        spacing_m=d.number("spacing_m", 5 * MM, lo=0.1 * MM, hi=1.0),
        roll_reference=d.vector("roll_reference", 3, (1.0, 0.0, 0.0), unit=True),  # type: ignore[arg-type]
    )
    d.done()
    return spec


def _parse_spray(s: Doc) -> SprayConfig:
    spray = SprayConfig(**s.params(group("spray")))
    problem = spray.problem()
    if problem is not None:
        s.fail(*problem)
    s.done()
    return spray


#: Keys of a waypoint path that a coverage path refuses, and why.
_NOT_WITH_COVERAGE = {
    "waypoints": "give either waypoints or coverage, not both",
    "follow_surface": "a coverage path always follows its surface (remove follow_surface)",
    "roll_reference": "a coverage path holds the tool x axis across its passes "
    "(remove roll_reference)",
}


def _parse_coverage_path(d: Doc, surface: ObstacleSpec) -> PathSpec:
    for key, why in _NOT_WITH_COVERAGE.items():
        if d.has(key):
            d.fail(key, why)
    spec = PathSpec(
        surface=surface.name,
        spacing_m=d.number("spacing_m", 5 * MM, lo=0.1 * MM, hi=1.0),
        coverage=_parse_coverage(d.sub("coverage"), surface),
    )
    d.done()
    return spec


def _auto_or_number(c: Doc, key: str, *, lo: float, hi: float, lo_open: bool) -> float | None:
    """``auto`` (None) or a number in its range."""
    if c.data.get(key) == "auto":
        c.used.add(key)
        return None
    return c.number(key, lo=lo, hi=hi, lo_open=lo_open) if c.has(key) else c.raw(key, None)


def _parse_coverage(c: Doc, surface: ObstacleSpec) -> CoverageSpec:
    """``path.coverage``; what needs the geometry (points on the surface, triangle
    indices in range) is checked when the path is built (:mod:`ff3d.coverage.patches`)."""
    kinds = [k for k in ("region", "face", "faces", "faces_facing") if c.has(k)]
    if len(kinds) != 1:
        c.fail(
            "",
            "give exactly one of region (a polygon of points on the surface), face (a "
            "whole face of a primitive), faces (triangle indices) or faces_facing (every "
            f"triangle facing one way); got {kinds or 'none'}",
        )
    kw: dict[str, Any] = {}
    if kinds == ["region"]:
        kw["region"] = _coverage_region(c)
    elif kinds == ["face"]:
        names = {"box": BOX_FACES, "cylinder": CYLINDER_FACES}.get(surface.shape)
        if names is None:
            c.fail("face", f"a {surface.shape} has no named faces; give region or faces")
        kw["face"] = c.string("face", choices=names)
    elif kinds == ["faces_facing"]:
        kw["faces_facing"] = parse_faces_facing(c.sub("faces_facing"))
    else:
        kw["faces"] = _coverage_faces(c)
    if c.has("direction") and c.has("angle_rad"):
        c.fail("angle_rad", "give either direction or angle_rad, not both")
    if isinstance(c.data.get("direction"), str):
        if surface.shape != "cylinder":
            c.fail("direction", "along or around: only on a cylinder; give a vector")
        kw["direction"] = c.string("direction", choices=("along", "around"))
    elif c.has("direction"):
        kw["direction"] = c.vector("direction", 3, unit=True)
    if c.has("angle_rad"):
        kw["angle_rad"] = c.number("angle_rad", lo=-2 * math.pi, hi=2 * math.pi)
    kw["spacing_m"] = _auto_or_number(c, "spacing_m", lo=0.1 * MM, hi=10.0, lo_open=False)
    if isinstance(c.data.get("overspray_m"), list):
        kw["overspray_m"] = c.vector("overspray_m", 2)
        for i, x in enumerate(kw["overspray_m"]):
            if not 0 <= x <= 10:
                c.fail(f"overspray_m[{i}]", f"must be in [0, 10] m, got {x:g}")
    else:
        x = _auto_or_number(c, "overspray_m", lo=0.0, hi=10.0, lo_open=False)
        kw["overspray_m"] = None if x is None else (x, x)
    if c.has("start"):
        kw["start"] = c.vector("start", 3)
    kw["pattern"] = c.string("pattern", "raster", choices=COVERAGE_PATTERNS)
    kw["edge_pass"] = c.boolean("edge_pass", False)
    c.done()
    return CoverageSpec(**kw)


def _coverage_region(c: Doc) -> tuple[tuple[float, ...], ...]:
    raw = c.raw("region")
    if not isinstance(raw, list) or len(raw) < 3:
        c.fail("region", f"a polygon needs at least 3 points, got {shown(raw)}")
    if len(raw) > MAX_WAYPOINTS:
        c.fail("region", f"at most {MAX_WAYPOINTS} points, got {len(raw)}")
    pts = [read_vector(x, 3, c.path(f"region[{i}]"), c.source) for i, x in enumerate(raw)]
    for i, p in enumerate(pts):
        if math.dist(p, pts[i - 1]) < 1e-6:
            what = "the previous point" if i else "the last point (the polygon closes itself)"
            c.fail(f"region[{i}]", f"repeats {what}")
    return tuple(pts)


def _coverage_faces(c: Doc) -> tuple[int, ...]:
    raw = c.raw("faces")
    if not isinstance(raw, list) or not raw:
        c.fail("faces", f"expected a non-empty list of triangle indices, got {shown(raw)}")
    seen: set[int] = set()
    for i, x in enumerate(raw):
        if isinstance(x, bool) or not isinstance(x, int) or x < 0:
            c.fail(f"faces[{i}]", f"expected a triangle index (an integer >= 0), got {shown(x)}")
        if x in seen:
            c.fail(f"faces[{i}]", f"triangle {x} is listed twice")
        seen.add(x)
    return tuple(raw)


def _check_fields_against_robot(scene: Scene) -> None:
    robot = setup_robot(scene.robot)
    for i, f in enumerate(scene.fields):
        if f.link != "stream" and f.link not in robot.link_names:
            raise SceneError(
                f"fields[{i}].link",
                f"robot {robot.name!r} has no link {f.link!r}; links: stream, {', '.join(robot.link_names)}",
                scene.source,
            )


__all__ = ["parse_scene"]
