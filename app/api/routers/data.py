"""``GET /health``, ``/robots``, ``/scenes`` and ``/scenes/{name}``: what the server
has. Reading URDFs and scene files runs in a thread, off the event loop."""

from __future__ import annotations

import asyncio
import importlib.metadata
import math
from typing import Any

from fastapi import APIRouter

from app.api.deps import PoolDep, SettingsDep
from app.api.json_body import StrictJsonRoute
from app.api.links import link, with_links
from app.service.errors import (
    ApiError,
    InvalidScene,
    NotFoundError,
    PathRefused,
    error_responses,
    named_scene_file,
)
from app.service.examples import (
    EXAMPLE_HEALTH,
    EXAMPLE_ROBOTS,
    EXAMPLE_SCENE_DOCUMENT,
    EXAMPLE_SCENES,
    response_example,
)
from app.service.schemas import Health, RobotIK, RobotInfo, RobotList, SceneInfo, SceneList

router = APIRouter(route_class=StrictJsonRoute, tags=["data"], responses=error_responses(ApiError))


def version() -> str:
    """The installed ff3d's version."""
    try:
        return importlib.metadata.version("ff3d")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - run from a checkout
        return "0.0.0"


@router.get(
    "/health",
    response_model=Health,
    summary="Is the server up, how many workers, which limits",
    responses=response_example(EXAMPLE_HEALTH),
)
async def health(pool: PoolDep, settings: SettingsDep) -> dict[str, Any]:
    return {
        "status": "ok",
        "version": version(),
        "workers": pool.workers,
        "pool_ready": pool.ready,
        "kernels": pool.kernels.state,
        "limits": settings.as_dict(),
    }


_FIRST_SCENE = "$response.body#/scenes/0/name"
#: What a scene's name in GET /scenes is for.
SCENE_LINKS = {
    "GetScene": link("/scenes/{name}", "get", "the first scene's document", {"name": _FIRST_SCENE}),
    "PlanScene": link(
        "/plan", "post", "plan the first scene (its summary)",
        request_body={"scene": _FIRST_SCENE, "summary_only": True, "verify": False},
    ),
    "PlanSceneInBackground": link(
        "/jobs", "post", "plan the first scene as a job",
        request_body={"items": [{"scene": _FIRST_SCENE, "summary_only": True, "verify": False}]},
    ),
}  # fmt: skip
#: What a robot's name in GET /robots is for.
ROBOT_LINKS = {
    "PlanWithRobot": link(
        "/plan", "post", "plan case 1 with the first robot instead of its own",
        request_body={
            "scene": "case1_ceiling", "robot": {"urdf": "$response.body#/robots/0/name"},
            "summary_only": True, "verify": False,
        },
    ),
}  # fmt: skip


@router.get(
    "/robots",
    response_model=RobotList,
    summary="The robots in robots/",
    responses=with_links(response_example(EXAMPLE_ROBOTS), 200, ROBOT_LINKS),
)
async def robots() -> RobotList:
    return await asyncio.to_thread(robot_list)


@router.get(
    "/scenes",
    response_model=SceneList,
    summary="The scenes in scenes/",
    responses=with_links(response_example(EXAMPLE_SCENES), 200, SCENE_LINKS),
)
async def scenes() -> SceneList:
    return await asyncio.to_thread(scene_list)


@router.get(
    "/scenes/{name:path}",
    summary="A scene document (the JSON form of its file, every default filled in)",
    response_model=dict[str, Any],
    responses={
        **response_example(EXAMPLE_SCENE_DOCUMENT),
        **error_responses(PathRefused, NotFoundError, InvalidScene),
    },
)
async def scene(name: str) -> dict[str, Any]:
    return await asyncio.to_thread(scene_document, name)


# ---------------------------------------------------------------------------------------
# the answers (run in a thread)


def robot_list() -> RobotList:
    """Each robot in ``robots/`` with its limits, the IK it gets (the closed form's OPW
    parameters, or why the numeric IK), its reach and its warnings."""
    from app.service.robot_info import ik_info
    from ff3d.data import data_root, list_robots, robot_urdf
    from ff3d.kinematics.arm import geometry_warnings, reach_m
    from ff3d.kinematics.ik import IKSolver
    from ff3d.kinematics.robot import load_robot

    out = []
    for name in list_robots():
        path = robot_urdf(name)
        r = load_robot(path)
        out.append(
            RobotInfo(
                name=name,
                urdf=path.relative_to(data_root()).as_posix(),
                joint_names=list(r.joint_names),
                link_names=list(r.link_names),
                joint_limits_rad=[(float(a), float(b)) for a, b in zip(r.lower, r.upper)],
                velocity_limits_rad_s=[
                    float(v) if math.isfinite(v) else None for v in r.velocity_limits
                ],
                ik=RobotIK(**ik_info(IKSolver(r))),
                reach_m=reach_m(r),
                warnings=geometry_warnings(r),
            )
        )
    return RobotList(robots=out)


def _scene_info(name: str) -> SceneInfo:
    from ff3d.data import scene_file
    from ff3d.errors import InputError
    from ff3d.scene import load_scene

    try:
        s = load_scene(scene_file(name))
    except InputError as e:
        return SceneInfo(
            name=name, description="", obstacles=[], work_surfaces=[], waypoints=0, error=str(e)
        )
    return SceneInfo(
        name=name,
        description=s.description.strip(),
        obstacles=[o.name for o in s.obstacles],
        work_surfaces=[o.name for o in s.obstacles if o.work_surface],
        waypoints=len(s.path.waypoints) if s.path else 0,
        error=None,
    )


def scene_list() -> SceneList:
    from ff3d.data import list_scenes

    return SceneList(scenes=[_scene_info(name) for name in list_scenes()])


def scene_document(name: str) -> dict[str, Any]:
    """The scene of that name in ``scenes/`` as a document, every default filled in.

    Raises:
        NotFoundError, PathRefused, InvalidScene: by the engine's error's type.
    """
    from ff3d.errors import InputError
    from ff3d.scene import load_scene, scene_to_dict

    path = named_scene_file(name, ["path", "name"])
    try:
        return scene_to_dict(load_scene(path))
    except InputError as e:
        raise InvalidScene(["path", "name"], str(e)) from None
