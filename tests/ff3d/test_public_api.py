"""The names a script needs come from ``ff3d`` itself, and importing it is cheap."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import ff3d


def test_a_script_needs_nothing_deeper() -> None:
    from ff3d import InputError, SceneError, Trajectory, load_scene, plan, scene_file, verify

    traj = plan(load_scene(scene_file("case2_wall")), verify=True)
    assert isinstance(traj, Trajectory) and traj.joints.shape == (traj.n_steps, 6)
    assert traj.verification is not None and traj.summary()["collisions"] == []
    again = verify(traj, ff3d.prepare(traj.scene))
    np.testing.assert_array_equal(again.clearance, traj.verification.clearance)
    assert issubclass(SceneError, InputError)
    assert set(ff3d.__all__) <= set(dir(ff3d))
    for name in ff3d.__all__:
        assert getattr(ff3d, name) is not None, name


def test_importing_ff3d_loads_no_kernels() -> None:
    code = (
        "import sys, ff3d\n"
        "heavy = [m for m in ('numba', 'scipy', 'trimesh', 'fcl', 'yourdfpy', 'matplotlib')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"import ff3d loaded {out.stdout.strip()}"
