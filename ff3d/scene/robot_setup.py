"""A scene's robot section made an arm: the arm standing on its base (:func:`setup_robot`),
the protected links of a scene that lists none (:func:`default_fields`), another arm in
the same set-up (:func:`scene_with_robot`) and the joints a plan starts from
(:func:`home_joints`).

These join the kinematics (:mod:`ff3d.kinematics.arm`) to the scene's model, so they
live in the scene's layer: kinematics knows nothing of scenes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ff3d.data import robot_urdf
from ff3d.errors import IKError
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.arm import mid_range, protected_links, start_configuration
from ff3d.kinematics.ik import IKSolver
from ff3d.kinematics.robot import Robot, load_robot
from ff3d.scene.model import FieldConfig, InlineRobot, RobotSetup, Scene, paper_fields
from ff3d.scene.params import group


def setup_robot(setup: RobotSetup) -> Robot:
    """The arm of a scene's robot section, standing on its base."""
    return load_robot(robot_urdf(setup.urdf), tip_link=setup.tip, T_world_base=setup.T_world_base)


#: The paper's arm: a scene with it and no ``fields`` gets the paper's three links.
PAPER_ROBOT = "denso_vs6556"


def default_fields(setup: RobotSetup, *, derive: bool = False) -> tuple[FieldConfig, ...]:
    """The protected links of a scene that lists none: for the paper's Denso VS-6556 the
    paper's three (section 4, with the forearm decision of docs/method-decisions.md)
    unless ``derive`` (a scene's ``fields: derived``); for any other arm the stream and
    every derived link (:func:`protected_links`: forearm, upper arm, wrist, flange and
    the tool) with the arm links' force-law values (Kf 20, Kp 1.1; Er 0.15, or the
    wrist's, flange's and tool's own shell)."""
    paper = paper_fields()
    if setup.urdf == PAPER_ROBOT and setup.tip is None and not derive:
        return paper
    law = {f.name: f for f in paper}
    arm = law["forearm"]
    derived = protected_links(setup_robot(setup), T_flange_nozzle=setup.T_flange_nozzle).links
    fields = [law["stream"]]
    for d in derived:
        f = dataclasses.replace(law.get(d.name, arm), name=d.name, link=d.link, p1=d.p1, p2=d.p2,
                                transfer=d.transfer)  # fmt: skip
        if d.er is not None and d.kp is not None:  # the wrist's, flange's, tool's own law
            f = dataclasses.replace(f, kp=d.kp, er=round(d.er, 6))
        fields.append(f)
    return tuple(fields)  # fmt: skip


def scene_with_robot(scene: Scene, urdf: str, inline: InlineRobot | None = None) -> Scene:
    """``scene`` with another arm (``urdf`` a robot in ``robots/``, or the staged
    reference of ``inline``) on the same base and tool: its protected links derived
    (:func:`default_fields`; a link of the same name keeps its force-law parameters),
    its home derived at the first waypoint.

    Raises:
        RobotModelError: the arm cannot be used.
    """
    setup = dataclasses.replace(
        scene.robot, urdf=urdf, urdf_file=None, packages=(), inline=inline, tip=None,
        auto_home=True,
    )  # fmt: skip
    setup = dataclasses.replace(setup, home=mid_range(setup_robot(setup)))
    law = [p.key for p in group("fields")]
    old = {f.name: f for f in scene.fields}
    fields = tuple(
        dataclasses.replace(f, **{k: getattr(old[f.name], k) for k in law}) if f.name in old else f
        for f in default_fields(setup)
    )
    return scene.replace(robot=setup, fields=fields)


def home_joints(
    setup: RobotSetup, ik: IKSolver, spot: FloatArray, R_plan: FloatArray, stream_m: float
) -> FloatArray:
    """The joints a plan starts nearest to: ``setup.home``, or when the scene gave none
    the :func:`start_configuration` of the path's first pose (the stream ``stream_m``
    long along ``R_plan``'s z onto ``spot``). If that pose has no IK solution the
    mid-range home stays, and the plan's first step says why."""
    if not setup.auto_home:
        return np.asarray(setup.home, dtype=np.float64)
    T_nozzle = np.eye(4)
    T_nozzle[:3, :3] = R_plan
    T_nozzle[:3, 3] = spot - stream_m * R_plan[:, 2]
    try:
        return start_configuration(ik, T_nozzle @ np.linalg.inv(setup.T_flange_nozzle))
    except IKError:
        return np.asarray(setup.home, dtype=np.float64)


__all__ = ["PAPER_ROBOT", "default_fields", "home_joints", "scene_with_robot", "setup_robot"]
