"""Writes the reach study's reference records of the girder bay,
tests/data/girder_reach_reference.npz, and studies them again.

The reference pins what the compiled reach kernel answers (per candidate base and target
point: the verdict, the pose score, the stream direction and roll it reached with; per
base and patch the roll), so that a change made for speed can be shown to give the same
answers (:mod:`test_reach_reference`). It was written by the code before the kernel was
rewritten for speed; to write it again from some other commit, run this file with that
commit's ``ff3d`` first on the path::

    git archive <commit> | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old .venv/bin/python tests/ff3d/stations/reach_reference.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Every this many-th candidate base of the girder bay is pinned (22 of its 88).
EVERY = 4
#: The records compared (:class:`ff3d.stations.study.StudyArrays`' fields).
ARRAYS = ("code", "score", "direction", "roll")
REFERENCE = Path(__file__).resolve().parents[2] / "data" / "girder_reach_reference.npz"


def study_girder() -> dict[str, np.ndarray]:
    """The records of :data:`ARRAYS` of every :data:`EVERY`-th girder bay candidate
    (studied in this process)."""
    from ff3d.data import scene_file
    from ff3d.scene import SceneGeometry, load_scene
    from ff3d.stations.candidates import candidate_bases
    from ff3d.stations.study import TargetArrays, reach_model, study_candidates
    from ff3d.stations.targets import coverage_target

    scene = load_scene(scene_file("girder_bay"))
    st = scene.stations
    assert st is not None
    geometry = SceneGeometry(scene)
    targets = coverage_target(scene, geometry)
    poses = candidate_bases(st, scene.robot.T_world_base).poses[::EVERY]
    arrays = TargetArrays(
        points=np.ascontiguousarray(targets.points),
        dirs=targets.directions(st.angle_tol_rad, st.tilt_rings, st.tilt_ring_points),
        across=np.ascontiguousarray(targets.across),
        part=targets.part,
        n_parts=len(targets.parts),
    )
    study = study_candidates(reach_model(scene, geometry, st), poses, arrays)
    return {a: np.asarray(getattr(study, a)) for a in ARRAYS}


def main() -> None:
    import ff3d

    np.savez_compressed(REFERENCE, **study_girder())
    print(f"{REFERENCE} from {Path(ff3d.__file__).parent}")


if __name__ == "__main__":
    main()
