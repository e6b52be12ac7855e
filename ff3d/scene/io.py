"""Scene files: reading a YAML/JSON document (``docs/scene-format.md``) into a
:class:`~ff3d.scene.model.Scene`, with an error that names the first bad field, and
writing a scene back as a document that reads back to the same scene.

Tunable parameters (planner, stream, each protected link's field) are read, checked and
written by their rows of :data:`ff3d.scene.params.PARAMS`. Files of the first format
(``ff3d-scene/1``) are read with their old key names (:func:`upgrade_v1`).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from ff3d.data import scenes_dir
from ff3d.errors import SceneError
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.document import FORMAT_V1, V1_RENAMED
from ff3d.scene.export_parse import export_doc
from ff3d.scene.model import (
    FORMAT,
    CoverageSpec,
    FieldConfig,
    ObstacleSpec,
    PathSpec,
    RobotSetup,
    Scene,
)
from ff3d.scene.params import PARAMS, group
from ff3d.scene.parse import parse_scene
from ff3d.scene.reader import MAX_TEXT_BYTES, read_json, read_yaml
from ff3d.scene.scans.section import cloud_doc
from ff3d.scene.stations import faces_facing_doc, stations_doc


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


def _pose_doc(T: FloatArray) -> dict[str, list[float]]:
    return {
        "xyz": [float(x) for x in T[:3, 3]],
        "wxyz": [float(x) for x in tf.quat_from_matrix(T[:3, :3])],
    }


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
            return parse_scene(upgrade_v1(doc), source, base)
        except SceneError as e:
            raise _in_v1_names(e) from None
    return parse_scene(doc, source, base)


def _in_v1_names(e: SceneError) -> SceneError:
    """An error about an upgraded ``ff3d-scene/1`` document, in the names its file uses."""
    *head, last = e.field.split(".")
    old = {new: v1 for v1, new in V1_RENAMED.items()}.get(last)
    if old is None:
        return e
    return SceneError(".".join([*head, old]), e.message, e.source)


def _coverage_doc(coverage: CoverageSpec) -> dict[str, Any]:
    """``path.coverage`` as :func:`_parse_coverage` reads it."""
    d: dict[str, Any] = {}
    if coverage.region:
        d["region"] = [list(p) for p in coverage.region]
    elif coverage.face is not None:
        d["face"] = coverage.face
    elif coverage.faces_facing is not None:
        d["faces_facing"] = faces_facing_doc(coverage.faces_facing)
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


def load_scene(path: str | Path) -> Scene:
    """Read a scene file (``.yaml``, ``.yml`` or ``.json``); mesh files are looked up
    beside it and may not leave its folder. The text is read as :mod:`ff3d.scene.reader`
    says (caps on size, depth and aliases; a key twice refused)."""
    p = Path(path)
    if not p.is_file():
        raise SceneError("", f"no such scene file: {p}", str(p))
    size = p.stat().st_size
    if size > MAX_TEXT_BYTES:
        raise SceneError(
            "", f"the file is {size:,} bytes; at most {MAX_TEXT_BYTES:,} are read", str(p)
        )
    text = decoded(p.read_bytes(), str(p))
    read = read_json if p.suffix.lower() == ".json" else read_yaml
    return scene_from_dict(read(text, str(p)), source=str(p), base_dir=p.resolve().parent)


def decoded(data: bytes, source: str) -> str:
    """Scene text from its bytes (UTF-8, a byte-order mark allowed).

    Raises:
        SceneError: not UTF-8 (the line and column of the first bad byte).
    """
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise SceneError(
            "", f"not a text file (UTF-8): byte {e.start} (line {line}, column {column}) "
            f"is {data[e.start : e.start + 1]!r}", source,
        ) from None  # fmt: skip


def parse_scene_text(text: str, *, source: str = "<upload>", base_dir: Path | None = None) -> Scene:
    """Parse scene YAML or JSON text (an upload or a request body), as
    :func:`ff3d.scene.reader.read_yaml` reads it."""
    return scene_from_dict(read_yaml(text, source), source=source, base_dir=base_dir)


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as a document :func:`scene_from_dict` reads back (poses as xyz + wxyz)."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "name": scene.name,
        "description": scene.description,
        "robot": robot_doc(scene.robot),
        "stream": {p.key: getattr(scene.stream, p.key) for p in group("stream")},
        "planner": {p.key: getattr(scene.planner, p.key) for p in group("planner")},
        "spray": {p.key: getattr(scene.spray, p.key) for p in group("spray")},
        "fields": [_field_doc(f) for f in scene.fields],
        "obstacles": [_obstacle_doc(o) for o in scene.obstacles],
    }
    if scene.path is not None:
        doc["path"] = _path_doc(scene.path)
    if scene.stations is not None:
        doc["stations"] = stations_doc(scene.stations)
    if export_doc(scene.export):
        doc["export"] = export_doc(scene.export)
    return doc


def _field_doc(f: FieldConfig) -> dict[str, Any]:
    return {
        "name": f.name,
        "link": f.link,
        "p1": list(f.p1),
        "p2": list(f.p2),
        **{p.key: getattr(f, p.key) for p in group("fields")},
    }


def _obstacle_doc(o: ObstacleSpec) -> dict[str, Any]:
    d: dict[str, Any] = {"name": o.name}
    if o.shape == "box":
        d["box"] = {"size": list(o.size)}
    elif o.shape == "cylinder":
        d["cylinder"] = {"radius": o.size[0], "length": o.size[1], "sections": o.sections}
    elif o.shape == "sphere":
        d["sphere"] = {"radius": o.size[0], "sections": o.sections}
    elif o.cloud is not None:
        d["cloud"] = cloud_doc(o.cloud)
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


def _path_doc(path: PathSpec) -> dict[str, Any]:
    if path.coverage is not None:
        return {
            "surface": path.surface,
            "spacing_m": path.spacing_m,
            "coverage": _coverage_doc(path.coverage),
        }
    return {
        "surface": path.surface,
        "follow_surface": path.follow_surface,
        "spacing_m": path.spacing_m,
        "roll_reference": list(path.roll_reference),
        "waypoints": [
            list(w.point)
            if w.direction is None
            else {"point": list(w.point), "direction": list(w.direction)}
            for w in path.waypoints
        ],
    }


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write a scene as YAML (or JSON for a ``.json`` name)."""
    p = Path(path)
    doc = scene_to_dict(scene)
    p.write_text(
        json.dumps(doc, indent=2)
        if p.suffix.lower() == ".json"
        else yaml.safe_dump(doc, sort_keys=False)
    )


__all__ = [
    "load_scene",
    "parse_scene_text",
    "robot_doc",
    "save_scene",
    "scene_from_dict",
    "scene_to_dict",
    "upgrade_v1",
]
