"""ff3d: the three-dimensional force field (3D-F²) planner for spray-painting and
sand-blasting robot arms, as a library.

A script needs these names and nothing deeper::

    from ff3d import load_scene, plan

    traj = plan(load_scene("scenes/case1_ceiling.yaml"), verify=True)
    print(traj.summary()["min_clearance_m"], traj.joints.shape)  # (T, 6) rad

- scenes: :func:`load_scene`, :func:`scene_from_dict`, :func:`save_scene`, :class:`Scene`,
  :data:`PARAMS` (the tunable parameters), :func:`list_scenes`, :func:`scene_file`;
- planning: :func:`plan` (with ``verify=True``, the exact check too), :func:`prepare`,
  :func:`verify`, :class:`Trajectory`, :class:`IKFailure`, :class:`PreparedPlan`;
- robots: :func:`load_robot`, :class:`Robot`, :class:`IKSolver`;
- whole structures: :func:`place` (a reach study of the candidate bases: ``ff3d-place/1``)
  and :func:`cover` (the fewest stations, each planned, and the union coat);
- errors: :class:`InputError` (every mistake of the user's) and its kinds.

Importing ``ff3d`` is cheap: the names load their modules (and compiled kernels) when
first used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ff3d.errors import (
    DataPathError,
    Escapes,
    IKError,
    InputError,
    MeshError,
    NotFound,
    PlanError,
    RobotModelError,
    SceneError,
)

if TYPE_CHECKING:
    from ff3d.data import list_scenes, scene_file
    from ff3d.kinematics.ik import IKSolver
    from ff3d.kinematics.robot import Robot, load_robot
    from ff3d.pipeline.plan import plan
    from ff3d.planning.planner import prepare
    from ff3d.planning.trajectory import IKFailure, PreparedPlan, Trajectory
    from ff3d.scene import PARAMS, Scene, load_scene, save_scene, scene_from_dict
    from ff3d.stations.cover import cover
    from ff3d.stations.place import place
    from ff3d.verification.check import verify


def _engine() -> dict[str, Any]:
    from ff3d.data import list_scenes, scene_file
    from ff3d.kinematics.ik import IKSolver
    from ff3d.kinematics.robot import Robot, load_robot
    from ff3d.pipeline.plan import plan
    from ff3d.planning.planner import prepare
    from ff3d.planning.trajectory import IKFailure, PreparedPlan, Trajectory
    from ff3d.scene import PARAMS, Scene, load_scene, save_scene, scene_from_dict
    from ff3d.stations.cover import cover
    from ff3d.stations.place import place
    from ff3d.verification.check import verify

    return {
        "IKFailure": IKFailure, "IKSolver": IKSolver, "PARAMS": PARAMS,
        "PreparedPlan": PreparedPlan, "Robot": Robot, "Scene": Scene,
        "Trajectory": Trajectory, "list_scenes": list_scenes, "load_robot": load_robot,
        "load_scene": load_scene, "plan": plan, "prepare": prepare, "save_scene": save_scene,
        "scene_file": scene_file, "scene_from_dict": scene_from_dict, "verify": verify,
        "place": place, "cover": cover,
    }  # fmt: skip


_ERRORS = frozenset(
    {"DataPathError", "Escapes", "IKError", "InputError", "MeshError", "NotFound", "PlanError",
     "RobotModelError", "SceneError"}
)  # fmt: skip


def __getattr__(name: str) -> Any:
    """The engine's names, imported on first use (``import ff3d`` loads no kernels).

    Only the exported names: anything else (``from ff3d import transforms`` asks for a
    submodule that is not loaded yet) is not this function's to import."""
    if name not in __all__ or name in _ERRORS:
        raise AttributeError(f"module 'ff3d' has no attribute {name!r}")
    names = _engine()
    globals().update(names)
    return names[name]


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "PARAMS",
    "DataPathError",
    "Escapes",
    "IKError",
    "IKFailure",
    "IKSolver",
    "InputError",
    "MeshError",
    "NotFound",
    "PlanError",
    "PreparedPlan",
    "Robot",
    "RobotModelError",
    "Scene",
    "SceneError",
    "Trajectory",
    "cover",
    "list_scenes",
    "load_robot",
    "load_scene",
    "place",
    "plan",
    "prepare",
    "save_scene",
    "scene_file",
    "scene_from_dict",
    "verify",
]
