"""Writes the step loop's reference plans, tests/data/step_reference.npz, and plans them again.

The reference pins what the compiled step loop computes, so that a change made for speed
can be shown to give the same plans to 1e-12 (:mod:`test_step_reference`).
It was written by the code before the step loop was rewritten for speed; to write it again
from some other commit, run this file with that commit's ``ff3d`` first on the path::

    git archive <commit> | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old .venv/bin/python tests/ff3d/planning/step_reference.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

#: The plans pinned: ``name -> (scene file stem, moment mode or None for the scene's)``.
#: The paper's three cases, the corner in the damped mode (the damped update), and the
#: variable stream length (the length's dynamics).
CASES = {
    "case1": ("case1_ceiling", None),
    "case2": ("case2_wall", None),
    "case3": ("case3_ventilator", None),
    "corner_damped": ("case2_corner", "damped"),
    "variable": ("case3_variable_stream", None),
}
#: The trajectory's arrays compared: every per-step output of the step loop but the foci
#: (FK of the joints; half the file's size, and the Cx values, points and forces pin them).
ARRAYS = (
    "joints", "R_stream", "nozzle", "cx", "er", "force", "min_point", "min_obstacle",
    "moment", "branch", "stream_length", "joint_limit_torque", "joint_limit_moment",
)  # fmt: skip
REFERENCE = Path(__file__).resolve().parents[2] / "data" / "step_reference.npz"


def plan_case(name: str) -> dict[str, np.ndarray]:
    """The arrays of :data:`ARRAYS` of case ``name``'s plan (no exact check)."""
    from ff3d.data import scene_file
    from ff3d.pipeline.plan import plan
    from ff3d.scene import load_scene

    stem, mode = CASES[name]
    scene = load_scene(scene_file(stem))
    if mode is not None:
        scene = dataclasses.replace(
            scene, planner=dataclasses.replace(scene.planner, moment_mode=mode)
        )
    traj = plan(scene, verify=False)
    return {a: np.asarray(getattr(traj, a)) for a in ARRAYS}


def main() -> None:
    import ff3d

    out = {f"{name}/{a}": v for name in CASES for a, v in plan_case(name).items()}
    np.savez_compressed(REFERENCE, **out)
    print(f"{REFERENCE} from {Path(ff3d.__file__).parent}")
    for name in CASES:
        print(name, out[f"{name}/joints"].shape)


if __name__ == "__main__":
    main()
