"""Scene files: reading a YAML/JSON document (``docs/scene-format.md``) into a
:class:`~ff3d.scene.model.Scene`, with an error that names the first bad field, and
writing a scene back as a document that reads back to the same scene.

Tunable parameters (planner, stream, each protected link's field) are read, checked and
written by their rows of :data:`ff3d.scene.params.PARAMS`. Files of the first format
(``ff3d-scene/1``) are read with their old key names (:func:`upgrade_v1`).
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ff3d import transforms as tf
from ff3d.arm import default_fields, mid_range, setup_robot
from ff3d.data import STAGED, MeshSearch, list_robots, resolve_inside, robot_urdf, scenes_dir
from ff3d.errors import DataPathError, RobotModelError, SceneError
from ff3d.robot import stage_inline_robot, stage_urdf_file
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
from ff3d.scene.params import PARAMS, Param, group, param
from ff3d.transforms import FloatArray

#: The first scene format: the same document with unit-less key names.
FORMAT_V1 = "ff3d-scene/1"
#: ``ff3d-scene/1`` key -> its name since ``ff3d-scene/2``.
_RENAMED = {p.v1_key: p.key for p in PARAMS if p.v1_key} | {"spacing": "spacing_m"}


def upgrade_v1(doc: Mapping[str, Any]) -> dict[str, Any]:
    """An ``ff3d-scene/1`` document in the names of the current format (a copy): the
    parameters whose keys gained their unit (``planner.speed`` -> ``planner.speed_mps``,
    ``stream.length`` -> ``stream.length_m``, ``fields[].v_max`` -> ``v_max_mps``,
    ``path.spacing`` -> ``spacing_m``...). Anything else is left for the reader to judge."""
    out = dict(doc)
    out["format"] = FORMAT

    def renamed(section: Any, keys: dict[str, str]) -> Any:
        if not isinstance(section, Mapping):
            return section
        new = dict(section)
        for old, key in keys.items():
            if old in new and key not in new:
                new[key] = new.pop(old)
        return new

    by_group: dict[str, dict[str, str]] = {}
    for p in PARAMS:
        if p.v1_key:
            by_group.setdefault(p.group, {})[p.v1_key] = p.key
    for g in ("planner", "stream"):
        if g in out:
            out[g] = renamed(out[g], by_group.get(g, {}))
    if isinstance(out.get("fields"), list):
        out["fields"] = [renamed(f, by_group.get("fields", {})) for f in out["fields"]]
    if "path" in out:
        out["path"] = renamed(out["path"], {"spacing": "spacing_m"})
    return out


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

    def param(self, p: Param) -> Any:
        """A tunable parameter's value, checked by its row of the table."""
        return p.check(
            self.raw(p.key, ... if p.required else p.default), self.path(p.key), self.source
        )

    def params(self, rows: tuple[Param, ...]) -> dict[str, Any]:
        return {p.key: self.param(p) for p in rows}

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            new = _RENAMED.get(extra[0])
            if new in self.used:
                self.fail(
                    extra[0],
                    f"unknown field: it is {new!r} since {FORMAT} (a file that says "
                    f"format: {FORMAT_V1} is read with the old names)",
                )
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


# ---------------------------------------------------------------------------------------
# the robot section


def _parse_robot(r: _Doc, base: Path) -> RobotSetup:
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
        r.fail("tip", f"expected a link name, got {tip!r}")
    setup = RobotSetup(
        **kw, tip=tip, T_world_base=_pose(r, "base"), T_flange_nozzle=_pose(r, "tool")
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


def _robot_file(r: _Doc, base: Path) -> dict[str, Any]:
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


def _inline_robot(r: _Doc) -> dict[str, Any]:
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


def robot_doc(setup: RobotSetup) -> dict[str, Any]:
    """The robot section of a scene document, as :func:`_parse_robot` reads it back."""
    doc: dict[str, Any] = {}
    if setup.inline is not None:
        doc["urdf_text"] = setup.inline.urdf_text
        doc["urdf_path"] = setup.inline.urdf_path
        doc["meshes"] = {n: base64.b64encode(b).decode() for n, b in setup.inline.files}
    elif setup.urdf_file is not None:
        doc["urdf"] = setup.urdf_file
        if setup.packages:
            doc["packages"] = dict(setup.packages)
    else:
        doc["urdf"] = setup.urdf
    if setup.tip is not None:
        doc["tip"] = setup.tip
    doc["base"] = _pose_doc(setup.T_world_base)
    doc["tool"] = _pose_doc(setup.T_flange_nozzle)
    if not setup.auto_home:
        doc["home"] = list(setup.home)
    return doc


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
        **d.params(group("fields")),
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
    if isinstance(doc, Mapping) and doc.get("format") == FORMAT_V1:
        try:
            return _scene_from_dict(upgrade_v1(doc), source, base)
        except SceneError as e:
            raise _in_v1_names(e) from None
    return _scene_from_dict(doc, source, base)


def _in_v1_names(e: SceneError) -> SceneError:
    """An error about an upgraded ``ff3d-scene/1`` document, in the names its file uses."""
    *head, last = e.field.split(".")
    old = {new: v1 for v1, new in _RENAMED.items()}.get(last)
    if old is None:
        return e
    return SceneError(".".join([*head, old]), e.message, e.source)


def _scene_from_dict(doc: Any, source: str | None, base: Path) -> Scene:
    d = _Doc(doc, "", source)
    fmt = d.raw("format", FORMAT)
    if fmt != FORMAT:
        d.fail("format", f"expected {FORMAT!r} (or {FORMAT_V1!r}), got {fmt!r}")
    name = d.string("name")
    description = d.raw("description", "")
    if not isinstance(description, str):
        d.fail("description", "expected text")

    robot = _parse_robot(d.sub("robot"), base)

    stream = _parse_stream(d.sub("stream"))

    p = d.sub("planner")
    planner = PlannerConfig(**p.params(group("planner")))
    p.done()

    spray = _parse_spray(d.sub("spray"))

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
        fields = default_fields(robot)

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
        spray=spray,
        source=source,
        base_dir=str(base),
    )
    _check_fields_against_robot(scene)
    return scene


def _parse_stream(s: _Doc) -> StreamConfig:
    """The stream; ``length_m`` may be a range ``[min, max]`` (nominal: the middle), the
    same as ``length_m: (min + max) / 2`` with ``shorten_m`` and ``lengthen_m`` half the
    range."""
    raw = s.data.get("length_m")
    if not isinstance(raw, (list, tuple)):
        stream = StreamConfig(**s.params(group("stream")))
    else:
        lo, hi = _vector(raw, 2, s.path("length_m"), s.source)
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


def _parse_path(d: _Doc, obstacles: tuple[ObstacleSpec, ...]) -> PathSpec:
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
        spacing_m=d.number("spacing_m", 5 * MM, lo=0.1 * MM, hi=1.0),
        roll_reference=d.vector("roll_reference", 3, (1.0, 0.0, 0.0), unit=True),  # type: ignore[arg-type]
    )
    d.done()
    return spec


def _parse_spray(s: _Doc) -> SprayConfig:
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


def _parse_coverage_path(d: _Doc, surface: ObstacleSpec) -> PathSpec:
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


def _auto_or_number(c: _Doc, key: str, *, lo: float, hi: float, lo_open: bool) -> float | None:
    """``auto`` (None) or a number in its range."""
    if c.data.get(key) == "auto":
        c.used.add(key)
        return None
    return c.number(key, lo=lo, hi=hi, lo_open=lo_open) if c.has(key) else c.raw(key, None)


def _parse_coverage(c: _Doc, surface: ObstacleSpec) -> CoverageSpec:
    """``path.coverage``; what needs the geometry (points on the surface, triangle
    indices in range) is checked when the path is built (:mod:`ff3d.coverage`)."""
    kinds = [k for k in ("region", "face", "faces") if c.has(k)]
    if len(kinds) != 1:
        c.fail(
            "",
            "give exactly one of region (a polygon of points on the surface), face (a "
            f"whole face of a primitive) or faces (triangle indices); got {kinds or 'none'}",
        )
    kw: dict[str, Any] = {}
    if kinds == ["region"]:
        kw["region"] = _coverage_region(c)
    elif kinds == ["face"]:
        names = {"box": BOX_FACES, "cylinder": CYLINDER_FACES}.get(surface.shape)
        if names is None:
            c.fail("face", f"a {surface.shape} has no named faces; give region or faces")
        kw["face"] = c.string("face", choices=names)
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


def _coverage_region(c: _Doc) -> tuple[tuple[float, ...], ...]:
    raw = c.raw("region")
    if not isinstance(raw, list) or len(raw) < 3:
        c.fail("region", f"a polygon needs at least 3 points, got {raw!r}")
    if len(raw) > MAX_WAYPOINTS:
        c.fail("region", f"at most {MAX_WAYPOINTS} points, got {len(raw)}")
    pts = [_vector(x, 3, c.path(f"region[{i}]"), c.source) for i, x in enumerate(raw)]
    for i, p in enumerate(pts):
        if math.dist(p, pts[i - 1]) < 1e-6:
            what = "the previous point" if i else "the last point (the polygon closes itself)"
            c.fail(f"region[{i}]", f"repeats {what}")
    return tuple(pts)


def _coverage_faces(c: _Doc) -> tuple[int, ...]:
    raw = c.raw("faces")
    if not isinstance(raw, list) or not raw:
        c.fail("faces", f"expected a non-empty list of triangle indices, got {raw!r}")
    seen: set[int] = set()
    for i, x in enumerate(raw):
        if isinstance(x, bool) or not isinstance(x, int) or x < 0:
            c.fail(f"faces[{i}]", f"expected a triangle index (an integer >= 0), got {x!r}")
        if x in seen:
            c.fail(f"faces[{i}]", f"triangle {x} is listed twice")
        seen.add(x)
    return tuple(raw)


def _coverage_doc(coverage: CoverageSpec) -> dict[str, Any]:
    """``path.coverage`` as :func:`_parse_coverage` reads it."""
    d: dict[str, Any] = {}
    if coverage.region:
        d["region"] = [list(p) for p in coverage.region]
    elif coverage.face is not None:
        d["face"] = coverage.face
    else:
        d["faces"] = list(coverage.faces)
    if coverage.direction is not None:
        d["direction"] = (
            coverage.direction if isinstance(coverage.direction, str) else list(coverage.direction)
        )
    if coverage.angle_rad is not None:
        d["angle_rad"] = coverage.angle_rad
    d["spacing_m"] = "auto" if coverage.spacing_m is None else coverage.spacing_m
    d["overspray_m"] = "auto" if coverage.overspray_m is None else list(coverage.overspray_m)
    if coverage.start is not None:
        d["start"] = list(coverage.start)
    d["pattern"] = coverage.pattern
    d["edge_pass"] = coverage.edge_pass
    return d


def _check_fields_against_robot(scene: Scene) -> None:
    robot = setup_robot(scene.robot)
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
        "robot": robot_doc(scene.robot),
        "stream": {p.key: getattr(scene.stream, p.key) for p in group("stream")},
        "planner": {p.key: getattr(scene.planner, p.key) for p in group("planner")},
        "spray": {p.key: getattr(scene.spray, p.key) for p in group("spray")},
        "fields": [
            {
                "name": f.name,
                "link": f.link,
                "p1": list(f.p1),
                "p2": list(f.p2),
                **{p.key: getattr(f, p.key) for p in group("fields")},
            }
            for f in scene.fields
        ],
        "obstacles": [obstacle_doc(o) for o in scene.obstacles],
    }
    if scene.path is not None and scene.path.coverage is not None:
        doc["path"] = {
            "surface": scene.path.surface,
            "spacing_m": scene.path.spacing_m,
            "coverage": _coverage_doc(scene.path.coverage),
        }
    elif scene.path is not None:
        doc["path"] = {
            "surface": scene.path.surface,
            "follow_surface": scene.path.follow_surface,
            "spacing_m": scene.path.spacing_m,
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
