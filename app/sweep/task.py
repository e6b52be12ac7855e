"""One plan of a sweep as a task: what travels to the worker, what the worker does, and
the row the driver makes of its answer.

A :class:`PlanTask` is self-contained: the scene document (its meshes inlined by
:mod:`app.sweep.spec`) and the robot's files (:class:`RobotFiles`: the URDF and any
mesh it names) travel with it, so that a worker on another machine needs ff3d installed
and nothing else (no shared file system). The worker (:func:`run_task`) stages the robot
into its robot cache unless it has the very same robot in its own ``robots/``, then plans
through the REST API's :func:`app.api.planning.plan_item` (the same validation, limits
and errors as ``POST /plan``) and answers the plan's JSON: the summary, or the whole plan
when the sweep keeps plans. The driver turns that into a row (:func:`row_of`).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.api.errors import InvalidScene
from app.api.planning import ItemResult, plan_item
from app.api.settings import PlanLimits
from ff3d.errors import InputError, RobotModelError

#: The robot a scene gets without ``robot.urdf`` (the scene reader's default).
DEFAULT_ROBOT = "denso_vs6556"

#: A row's ``status``: the plan ran to the end without a collision; it collided; IK
#: stopped it; the engine refused a value; a bug or a worker that died twice; not run.
STATUSES = ("ok", "collision", "ik_failure", "invalid", "error", "cancelled")


@dataclass(frozen=True)
class RobotFiles:
    """A robot as data: its reference in the scene (``robot.urdf``), the URDF's bytes
    with mesh URIs rewritten to names among ``files``, and those files."""

    name: str
    urdf: bytes
    files: tuple[tuple[str, bytes], ...] = ()

    def local_reference(self) -> str:
        """What the scene's ``robot.urdf`` should say on this machine: the same name
        when this machine's ``robots/`` has the very same URDF (and it names no mesh),
        else the reference of a staged copy (:func:`ff3d.robot.stage_inline_robot`).

        Raises:
            RobotModelError: the files are not a usable robot.
        """
        from ff3d.data import robot_urdf
        from ff3d.errors import DataPathError

        if not self.files and not self.name.startswith("@"):
            try:
                if robot_urdf(self.name).read_bytes() == self.urdf:
                    return self.name
            except (DataPathError, OSError):
                pass
        return _staged(self)


@functools.lru_cache(maxsize=16)
def _staged(robot: RobotFiles) -> str:
    from ff3d.robot import stage_inline_robot

    return stage_inline_robot(
        robot.urdf.decode(), "robot.urdf", dict(robot.files), f"robot {robot.name!r}"
    )


@dataclass(frozen=True)
class PlanTask:
    """What one worker needs for one plan.

    Attributes:
        index: the plan's index in the sweep (its row).
        request: a ``POST /plan`` body: the scene document, ``summary_only``, ``verify``.
        robot: the robot's files, or None to use the worker's own ``robots/`` (a worker
            on this machine).
    """

    index: int
    request: Mapping[str, Any]
    robot: RobotFiles | None = None


def run_task(task: PlanTask, limits: PlanLimits) -> ItemResult:
    """Plan one task in this worker; never raises (as :func:`plan_item`)."""
    request = task.request
    if task.robot is not None:
        try:
            ref = task.robot.local_reference()
        except InputError as e:
            return ItemResult.of(InvalidScene(["body", "scene", "robot", "urdf"], str(e)))
        scene = request["scene"]
        robot = {**scene.get("robot", {}), "urdf": ref}
        request = {**request, "scene": {**scene, "robot": robot}}
    return plan_item(request, limits)


# ---------------------------------------------------------------------------------------
# the driver's side: packing the robot, reading the answer


def robot_name(doc: Mapping[str, Any]) -> str:
    robot = doc.get("robot")
    name = robot.get("urdf") if isinstance(robot, Mapping) else None
    return name if isinstance(name, str) else DEFAULT_ROBOT


@functools.lru_cache(maxsize=16)
def pack_robot(name: str) -> RobotFiles:
    """The robot a scene names, as data (read once per name).

    Raises:
        InputError: an unknown robot, or a mesh it names that cannot be read.
    """
    from ff3d.data import robot_urdf

    path = robot_urdf(name)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise RobotModelError(f"{path}: cannot read: {e.strerror or e}") from None
    if b"<mesh" not in data:
        return RobotFiles(name, data)
    return _pack_meshes(name, path, data)


def _pack_meshes(name: str, path: Path, data: bytes) -> RobotFiles:
    """A URDF that names mesh files: each file read as the engine resolves it, renamed
    ``meshes/<k>_<file name>`` in the rewritten URDF."""
    from lxml import etree

    from ff3d.data import MeshSearch, resolve_mesh_uri, robots_dir
    from ff3d.errors import DataPathError
    from ff3d.robot import parse_urdf_xml

    root = parse_urdf_xml(data, str(path))
    files: dict[str, bytes] = {}
    seen: dict[Path, str] = {}
    search = MeshSearch(path.parent, robots_dir())
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename") or ""
        try:
            file = resolve_mesh_uri(uri, search)
            if file not in seen:
                seen[file] = f"meshes/{len(seen)}_{file.name}"
                files[seen[file]] = file.read_bytes()
        except (DataPathError, OSError) as e:
            raise RobotModelError(f"{path}: mesh {uri!r}: {e}") from None
        mesh.set("filename", seen[file])
    urdf = bytes(etree.tostring(root, xml_declaration=True, encoding="utf-8"))
    return RobotFiles(name, urdf, tuple(sorted(files.items())))


#: Summary lists reported by their length (the table's ``collisions`` is a count).
COUNTED = ("collisions", "ik_failures", "joint_limit_violations", "joint_speed_violations")


def flatten(summary: Mapping[str, Any]) -> dict[str, Any]:
    """Every scalar of a plan summary under its summary name: nested mappings as
    ``min_cx.stream``, lists as their length (``collisions`` is a count), ``None`` kept
    (a figure that does not exist). The summary's own ``scene`` (the scene's name) is
    left to the row's ``scene``."""
    out: dict[str, Any] = {}

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, Mapping):
            for k, x in v.items():
                walk(f"{prefix}.{k}" if prefix else str(k), x)
        elif isinstance(v, list):
            out[prefix] = len(v)
        elif v is None or isinstance(v, (bool, int, float, str)):
            out[prefix] = v

    for key, value in summary.items():
        if key != "scene":
            walk(key, value)
    for key in COUNTED:
        if summary.get(key) is None and key in out:
            out[key] = None
    return out


def _collision_text(collisions: list[Mapping[str, Any]]) -> str:
    c = collisions[0]
    more = f" (and {len(collisions) - 1} more)" if len(collisions) > 1 else ""
    return (
        f"{len(collisions)} collision(s): {c.get('body')} with {c.get('obstacle')} from "
        f"{c.get('first_time_s', 0):.1f} s to {c.get('last_time_s', 0):.1f} s, "
        f"{c.get('min_distance_m', 0) * 1e3:.1f} mm{more}"
    )


def _error_text(body: bytes) -> str:
    """An error answer's message, its field as the scene's dotted path."""
    try:
        items = json.loads(body)["detail"]
    except (ValueError, KeyError, TypeError):
        return body[:500].decode(errors="replace")
    parts = []
    for it in items:
        loc = [x for x in it.get("loc", []) if x not in ("body", "scene")]
        field = "".join(f"[{x}]" if isinstance(x, int) else f".{x}" for x in loc).lstrip(".")
        parts.append(f"{field}: {it.get('msg')}" if field else str(it.get("msg")))
    return "; ".join(parts)


def outcome(result: ItemResult) -> tuple[str, str, dict[str, Any], bytes | None]:
    """``(status, error, summary columns, the plan JSON if it is a whole plan)`` of a
    worker's answer."""
    if result.status_code != 200:
        status = "invalid" if 400 <= result.status_code < 500 else "error"
        return status, _error_text(result.body), {}, None
    doc = json.loads(result.body)
    summary = doc["summary"]
    plan = result.body if "joints" in doc else None
    failures = summary.get("ik_failures") or []
    collisions = summary.get("collisions") or []
    if failures:
        status, error = "ik_failure", str(failures[0].get("message", ""))
    elif collisions:
        status, error = "collision", _collision_text(collisions)
    else:
        status, error = "ok", ""
    return status, error, flatten(summary), plan
