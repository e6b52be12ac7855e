"""A plan made whole: the path planned by the paper's method (:mod:`ff3d.planning`),
then, when asked, checked exactly (:mod:`ff3d.verification`) and, where the check finds a
collision, planned again with the remedies of :mod:`ff3d.pipeline.remedies`.

This is what :func:`ff3d.plan` is; the layers below it never import each other this way
round (the verifier knows the planner's result types, not the planner).
"""

from __future__ import annotations

from ff3d.planning.planner import plan_path, prepare
from ff3d.planning.trajectory import PreparedPlan, Trajectory
from ff3d.scene import Scene
from ff3d.verification.check import verify as verify_plan


def plan(
    scene: Scene,
    *,
    prepared: PreparedPlan | None = None,
    verify: bool = False,
    remedies: bool = False,
) -> Trajectory:
    """Plan the scene's path with the compiled step loop, and check it exactly.

    Args:
        scene: the problem (``scene.planner.fields`` False plans without force fields).
        prepared: reuse robot, geometry and path built by :func:`ff3d.prepare`.
        verify: also run the exact check (:func:`ff3d.verify`); its result is the
            trajectory's ``verification``.
        remedies: (implies ``verify``) where the check finds a collision, try the
            remedies in order (:func:`ff3d.pipeline.remedies.plan_with_remedies`): the
            first safe plan is returned (its ``scene`` the changed one), else the scene's
            own; ``extra["remedies"]`` and the summary's ``remedies`` and ``warnings``
            say what was tried.

    The trajectory's times are :func:`ff3d.planning.planner.plan_path`'s.
    """
    prep = prepared if prepared is not None and prepared.scene is scene else prepare(scene)
    if remedies:
        from ff3d.pipeline.remedies import plan_with_remedies

        return plan_with_remedies(scene, prepared=prep)
    traj = plan_path(scene, prepared=prep)
    if verify:
        traj.verification = verify_plan(traj, prep)
    return traj


__all__ = ["plan", "prepare"]
