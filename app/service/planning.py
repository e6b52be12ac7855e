"""One plan, as a worker process runs it for one ``POST /plan`` body.

:func:`plan_item` resolves the scene (a name in ``scenes/``, or an inline document whose
mesh and scan files may only come from ``scenes/``, or be scans uploaded to the scan store:
``@scans/...``), applies the request's overrides onto the
document (:mod:`app.service.overrides`), validates it with the engine's own checks, applies
the server's limits, plans and returns the answer as JSON bytes with its status code.
It never raises: the user's mistakes (:class:`ff3d.errors.InputError` from the engine,
:class:`~app.service.errors.ApiError` from here) are 4xx results naming the field; anything
else is a bug, logged with its traceback and answered as a short 500, and the worker
carries on.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from app.service.errors import (
    ApiError,
    InvalidInput,
    InvalidScene,
    LimitExceeded,
    Loc,
    named_scene_file,
)
from app.service.overrides import Overridden, apply_overrides
from app.service.settings import PlanLimits
from ff3d.errors import InputError, MeshError, PlanError, ProfileError, SceneError, report

log = logging.getLogger("ff3d.api")


class ItemResult(NamedTuple):
    """One plan's answer: the HTTP status and the JSON body (the plan, or
    ``{"detail": [...]}`` for an error)."""

    status_code: int
    body: bytes

    @staticmethod
    def of(error: ApiError) -> ItemResult:
        return ItemResult(error.status_code, error.json_bytes())

    @staticmethod
    def bug(msg: str) -> ItemResult:
        return ItemResult.of(ApiError([], msg))


@functools.lru_cache(maxsize=32)
def _scene_doc_cached(path: str, mtime_ns: int) -> Any:
    from ff3d.scene.io import decoded
    from ff3d.scene.reader import read_json, read_yaml

    # read as load_scene reads it (the same numbers, the same refusals); never mutated:
    # apply_overrides copies what it changes
    read = read_json if path.lower().endswith(".json") else read_yaml
    return read(decoded(Path(path).read_bytes(), path), path)


def read_named_scene(name: str) -> tuple[dict[str, Any], str, Path]:
    """The document of a scene in ``scenes/``, its source label and folder.

    Raises:
        NotFoundError: an unknown name. PathRefused: a name that leaves ``scenes/``.
        InvalidScene: a file that is not a scene document.
    """
    from ff3d.data import data_root
    from ff3d.errors import SceneError

    path = named_scene_file(name, ["body", "scene"])
    label = path.relative_to(data_root()).as_posix()
    try:
        doc = _scene_doc_cached(str(path), path.stat().st_mtime_ns)
    except SceneError as e:
        raise InvalidScene(["body", "scene"], f"{label}: {e.message}") from None
    except OSError as e:
        raise InvalidScene(["body", "scene"], f"{label}: cannot read: {e}") from None
    if not isinstance(doc, dict):
        raise InvalidScene(["body", "scene"], f"{label}: not a scene document")
    return doc, label, path.parent


def _check_waypoint_count(doc: Mapping[str, Any], ov: Overridden, limits: PlanLimits) -> None:
    path = doc.get("path")
    wps = path.get("waypoints") if isinstance(path, Mapping) else None
    if isinstance(wps, list) and len(wps) > limits.max_waypoints:
        raise LimitExceeded(
            ["body", "waypoints"] if ov.waypoints else ["body", "scene", "path", "waypoints"],
            f"{len(wps)} waypoints; this server plans at most {limits.max_waypoints} "
            "(FF3D_API_MAX_WAYPOINTS)",
        )


def _faces(scene: Any, i: int) -> int:
    """Obstacle ``i``'s triangles, counted without building its BVH; an inline mesh is
    checked first (:func:`ff3d.geometry.mesh_check.check_mesh_bytes`: truncated, NaN vertices,
    no surface are refused at ``obstacles[i].mesh.data``). A cloud has none: its file is in
    ``scenes/`` or was checked against the scan limits when it was uploaded."""
    from ff3d.geometry.mesh_check import check_mesh_bytes
    from ff3d.scene import obstacle_mesh

    o = scene.obstacles[i]
    if o.cloud is not None:
        return 0
    if o.mesh_data is None:
        return len(obstacle_mesh(o, scene.base_dir, f"obstacles[{i}].mesh")[0].faces)
    try:
        return check_mesh_bytes(o.mesh_data, o.mesh_format).faces
    except MeshError as e:
        raise SceneError(f"obstacles[{i}].mesh.data", e.message) from None


def _check_mesh_faces(scene: Any, limits: PlanLimits) -> None:
    """Count the obstacles' triangles before any BVH of an inline mesh is built."""
    total = 0
    for i, o in enumerate(scene.obstacles):
        n = _faces(scene, i)
        total += n
        if total > limits.max_mesh_faces:
            where: Loc = ["body", "scene", "obstacles", i]
            if o.shape == "mesh":
                where += ["mesh", "data" if o.mesh_data is not None else "file"]
            raise LimitExceeded(
                where,
                f"obstacle {o.name!r} has {n} triangles, {total} so far in the scene; this "
                f"server plans scenes of at most {limits.max_mesh_faces} "
                "(FF3D_API_MAX_MESH_FACES)",
            )


def _check_steps(prep: Any, ov: Overridden, limits: PlanLimits) -> None:
    cfg = prep.scene.planner
    n = prep.path.n_steps(cfg.speed_mps, cfg.dt_s)
    if n > limits.max_steps:
        raise LimitExceeded(
            ["body", "waypoints"] if ov.waypoints else ["body", "scene", "path"],
            f"the path needs {n} steps ({prep.path.length_m:.3f} m at {cfg.speed_mps:g} m/s, "
            f"dt {cfg.dt_s:g} s); this server plans at most {limits.max_steps} steps per "
            "plan (FF3D_API_MAX_STEPS): raise the speed or dt, or shorten the path",
        )


def _invalid(e: InputError, ov: Overridden, named: str | None) -> InvalidScene:
    """An engine input error as the request's 422, at the request's own field when the
    request set it; a named scene's message starts with its file."""
    if e.field:
        loc = ov.loc(e.field)
    else:
        loc = ["body", "scene", "path"] if isinstance(e, PlanError) else ["body", "scene"]
    named_here = named is not None and loc[1] == "scene"
    return InvalidScene(loc, f"{named}: {e.message}" if named_here else e.message)


# ---------------------------------------------------------------------------------------
# the request's robot

#: The robot section's keys that belong to one arm: a request's robot replaces them all.
_ARM_KEYS = ("urdf", "urdf_text", "urdf_path", "meshes", "packages", "tip", "home")


def with_robot(doc: Mapping[str, Any], robot: Mapping[str, Any] | None) -> dict[str, Any]:
    """The scene document planned with the request's ``robot`` (a robot in ``robots/``
    by name, or inline: the URDF's text and its meshes as base64): its keys replace the
    scene's robot section; a different arm drops the scene's arm-specific keys and its
    protected links (the new arm's are derived, by the names stream, forearm,
    upper_arm)."""
    if not robot:
        return dict(doc)
    section = dict(doc.get("robot") or {})
    out = dict(doc)
    if "urdf" in robot or "urdf_text" in robot:
        section = {k: v for k, v in section.items() if k not in _ARM_KEYS}
        out.pop("fields", None)
    out["robot"] = {**section, **robot}
    return out


def unzipped_robot(robot: Mapping[str, Any] | None) -> Mapping[str, Any] | None:
    """A request's ``robot`` with its ``zip`` (a package folder as one archive, base64)
    unpacked into the inline robot's ``urdf_text``, ``urdf_path`` and ``meshes``: the
    archive checked whole before anything is decompressed (:func:`app.service.uploads.read_zip`),
    then its one URDF and every collision mesh it names (a missing visual mesh is drawn
    with the collision geometry, as for an upload in the app).

    Raises:
        InvalidInput: at ``["body", "robot", "zip"]``: not base64, not a zip, a refused
            member (named), no URDF or several, a collision mesh missing (named).
    """
    import base64
    import binascii

    from app.service.uploads import read_zip
    from ff3d.kinematics.robot import robot_from_upload

    if not robot or robot.get("zip") is None:
        return robot
    where: Loc = ["body", "robot", "zip"]
    try:
        data = base64.b64decode(str(robot["zip"]), validate=True)
    except (binascii.Error, ValueError):
        raise InvalidInput(where, "expected the package's zip archive as base64") from None
    try:
        read_zip(data, "robot.zip")
        up = robot_from_upload({"robot.zip": data})
    except InputError as e:  # a refused member is named: its field
        raise InvalidInput(where, f"{e.field}: {e.message}" if e.field else e.message) from None
    if up.missing:
        names = ", ".join(sorted(up.missing))
        raise InvalidInput(where, f"the URDF names collision meshes the archive lacks: {names}")
    inline = {
        "urdf_text": up.urdf_text,
        "urdf_path": up.urdf_path,
        "meshes": {n: base64.b64encode(b).decode() for n, b in up.files.items()},
    }
    return {**{k: v for k, v in robot.items() if k != "zip"}, **inline}


def _with_default_fields(doc: dict[str, Any], source: str, base: Path) -> dict[str, Any]:
    """``doc`` with its protected links written out when it lists none: per-link
    overrides need their entries, and a robot other than the paper's derives its own
    (a document the engine cannot read is left for it to say why)."""
    from ff3d.scene import scene_from_dict, scene_to_dict

    if "fields" in doc or not isinstance(doc.get("robot", {}), Mapping):
        return doc
    try:
        robot_only = scene_from_dict({"name": "robot", "robot": doc.get("robot") or {}},
                                     source=source, base_dir=base)  # fmt: skip
    except InputError:
        return doc
    return {**doc, "fields": scene_to_dict(robot_only)["fields"]}


def _robot_invalid(e: InputError, request: Mapping[str, Any]) -> InvalidScene | None:
    """An engine error about a field the request's ``robot`` set, at that field."""
    robot = request.get("robot") or {}
    head, _, rest = e.field.partition(".")
    key, _, name = rest.partition(".")  # a mesh's name may hold dots: robot.meshes.a.stl
    if head == "robot" and "zip" in robot and key in ("urdf_text", "urdf_path", "meshes"):
        return InvalidScene(["body", "robot", "zip"], e.message)  # what the zip held
    if head != "robot" or key not in robot:
        return None
    return InvalidScene(["body", "robot", key, *([name] if name else [])], e.message)


@functools.lru_cache(maxsize=256)
def _mesh_faces(path: str) -> int:
    import trimesh

    return len(getattr(trimesh.load(path, force="mesh"), "faces", ()))


def _check_robot_faces(scene: Any, request: Mapping[str, Any], limits: PlanLimits) -> None:
    """The robot's collision meshes count against the server's triangle limit too (the
    exact check queries every one of them at every step)."""
    from ff3d.scene.robot_setup import setup_robot

    meshes = [s.mesh_path for s in setup_robot(scene.robot).collision if s.mesh_path]
    n = sum(_mesh_faces(str(m)) for m in meshes)
    if n > limits.max_mesh_faces:
        where: Loc = (
            ["body", "robot", "meshes"] if request.get("robot") else ["body", "scene", "robot"]
        )
        raise LimitExceeded(
            where,
            f"the robot's collision meshes have {n} triangles; this server plans with at "
            f"most {limits.max_mesh_faces} (FF3D_API_MAX_MESH_FACES)",
        )


def plan_request(request: Mapping[str, Any], limits: PlanLimits) -> Any:
    """The :class:`~ff3d.planning.trajectory.Trajectory` of one request (``timed``: also
    timed and its path checked between the samples, :func:`ff3d.pipeline.timed.plan_timed`).

    Raises:
        ApiError: the request's mistake, at its field (a 4xx).
    """
    from ff3d.data import scenes_dir
    from ff3d.pipeline.plan import plan
    from ff3d.pipeline.timed import plan_timed
    from ff3d.planning.planner import prepare
    from ff3d.scene import scene_from_dict

    timed = bool(request.get("timed", False))
    if timed and not request.get("verify", True):
        raise InvalidInput(["body", "verify"], "a timed plan is always checked exactly: leave verify true")  # fmt: skip
    scene_arg = request["scene"]
    if isinstance(scene_arg, str):
        doc, source, base = read_named_scene(scene_arg)
    else:
        doc, source, base = scene_arg, "request", scenes_dir()
    doc = with_robot(doc, unzipped_robot(request.get("robot")))
    if (request.get("parameters") or {}).get("fields"):
        doc = _with_default_fields(doc, source, base)
    doc, ov = apply_overrides(doc, request.get("waypoints"), request.get("parameters"))
    _check_waypoint_count(doc, ov, limits)
    try:
        scene = scene_from_dict(doc, source=source, base_dir=base)
        _check_mesh_faces(scene, limits)
        _check_robot_faces(scene, request, limits)
        prep = prepare(scene)
        _check_steps(prep, ov, limits)
        verify = bool(request.get("verify", True))
        remedies = verify and bool(request.get("remedies", False))
        if timed:
            speed_scale = request.get("speed_scale")
            return plan_timed(scene, prepared=prep, speed_scale=speed_scale, remedies=remedies)
        return plan(scene, prepared=prep, verify=verify, remedies=remedies)
    except ProfileError as e:  # the robot's limits, or the speed scale
        if e.field == "speed_scale":
            raise InvalidInput(["body", "speed_scale"], e.message) from None
        raise InvalidScene(["body", "scene", "robot"], str(e)) from None
    except InputError as e:
        named = source if isinstance(scene_arg, str) else None
        raise (_robot_invalid(e, request) or _invalid(e, ov, named)) from None


def _plan_body(request: Mapping[str, Any], limits: PlanLimits) -> bytes:
    from app.service.schemas import plan_json

    return plan_json(
        plan_request(request, limits),
        summary_only=bool(request.get("summary_only", False)),
        coat_map=bool(request.get("coat_map", True)),
    )


def plan_item(request: Mapping[str, Any], limits: PlanLimits) -> ItemResult:
    """Plan one request (:meth:`PlanRequest.as_item`). Never raises: input problems are
    4xx results naming the field; a bug is a 500 result whose message names the
    exception (the traceback goes to the server log)."""
    try:
        return ItemResult(200, _plan_body(request, limits))
    except ApiError as e:
        return ItemResult.of(e)
    except Exception as e:
        return ItemResult.bug(f"while planning: {report(e, log)}")
