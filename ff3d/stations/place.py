"""Base placement (``ff3d place``): a reach study of the scene's coverage target from every
candidate base in ``stations.area``, scored as a REACH study does, ranked, and mapped.

:func:`place` samples the target points (:mod:`ff3d.stations.targets`) and the candidate
bases (:mod:`ff3d.stations.candidates`), runs the study (:mod:`ff3d.stations.study`) and
returns a :class:`PlaceResult`: per candidate its ``reach_frac`` (the share of the target
points it reaches), its ``score`` (the pose scores summed over every target point, an
unreached one adding 0, over the number of points: REACH's normalised total score) and
the per-point records (reached, pose score, why not); the targets nobody reaches, by
region; and the heat map of ``reach_frac`` over the floor (the best turn and height per
grid cell). :meth:`PlaceResult.to_dict` is the file ``ff3d-place/1`` (docs/plan-format.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ff3d.errors import PlanError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import Scene, SceneGeometry
from ff3d.stations.candidates import Candidates, candidate_bases
from ff3d.stations.reach import REACHED, REASONS
from ff3d.stations.study import Progress, StudyArrays, TargetArrays, reach_model, run_study
from ff3d.stations.targets import Targets, coverage_target, target_regions

PLACE_FORMAT = "ff3d-place/1"


@dataclass(frozen=True, eq=False)
class PlaceResult:
    """A reach study of every candidate base (C) against every target point (N).

    Attributes:
        scene: what was studied. targets: the target points. candidates: the bases.
        study: the per-pair records (:class:`ff3d.stations.study.StudyArrays`).
        reach_frac: ``(C,)`` the share of the target points each base reaches.
        score: ``(C,)`` the pose scores summed over the targets over N (0 to 1).
        ranking: ``(C,)`` the bases best first (reach_frac, then score).
        unreached: the regions of target points no base reaches (:func:`target_regions`).
        compute_time_s: the whole call's wall time; study_time_s: the study's.
        workers: processes the study ran on.
    """

    scene: Scene
    targets: Targets
    candidates: Candidates
    study: StudyArrays
    reach_frac: FloatArray
    score: FloatArray
    ranking: NDArray[np.int64]
    unreached: list[dict[str, Any]]
    compute_time_s: float
    study_time_s: float
    workers: int

    @property
    def reached(self) -> NDArray[np.bool_]:
        """``(C, N)`` which base reaches which target point."""
        return np.asarray(self.study.code == REACHED)

    @property
    def checks(self) -> int:
        """Candidate-target pairs studied."""
        return len(self.candidates) * len(self.targets)

    @property
    def checks_per_s(self) -> float:
        return self.checks / self.study_time_s if self.study_time_s > 0 else math.inf

    @property
    def study_cpu_s(self) -> float:
        """The CPU time the study's processes spent on it (s): over ``study_time_s``, the
        cores it got."""
        return self.study.cpu_s

    def heat_map(self) -> dict[str, Any]:
        """The best ``reach_frac`` per cell of the floor grid (over turns and heights) and
        the base that has it: ``{origin [x, y] m, cell_m, columns, rows, reach_frac
        (rows x columns; None outside the area), candidate (the same; None)}``."""
        nx, ny = self.candidates.shape
        frac = np.full((ny, nx), np.nan)
        best = np.full((ny, nx), -1, dtype=np.int64)
        for c, (i, j) in enumerate(self.candidates.cell):
            if np.isnan(frac[j, i]) or self.reach_frac[c] > frac[j, i]:
                frac[j, i], best[j, i] = self.reach_frac[c], c
        return {
            "origin": [float(x) for x in self.candidates.origin],
            "cell_m": self.candidates.grid_m,
            "columns": nx,
            "rows": ny,
            "reach_frac": [[None if np.isnan(v) else float(v) for v in row] for row in frac],
            "candidate": [[None if b < 0 else int(b) for b in row] for row in best],
        }

    def to_dict(self, *, records: bool = True) -> dict[str, Any]:
        """The file ``ff3d-place/1`` (docs/plan-format.md), JSON-safe; ``records`` False
        leaves out the per-point records of every candidate."""
        st, t = self.scene.stations, self.targets
        assert st is not None
        return {
            "format": PLACE_FORMAT,
            "scene": self.scene.name,
            "robot": self.scene.robot.label,
            "settings": _settings(self.scene),
            "targets": {
                "count": len(t),
                "points": t.points.tolist(),
                "normals": t.normals.tolist(),
                "area_m2": t.area.tolist(),
                "patch": t.part.tolist(),
                "patches": list(t.parts.names),
            },
            "candidates": [
                self._candidate(int(c), rank, records) for rank, c in enumerate(self.ranking)
            ],
            "reasons": {str(k): v for k, v in REASONS.items()},
            "reach_frac_union": float(self.reached.any(axis=0).mean()) if len(t) else 0.0,
            "unreached": self.unreached,
            "heat_map": self.heat_map(),
            "checks": self.checks,
            "checks_per_s": self.checks_per_s,
            "ik_calls": int(self.study.counts[0]),
            "collision_checks": int(self.study.counts[1]),
            "study_time_s": self.study_time_s,
            "compute_time_s": self.compute_time_s,
            "workers": self.workers,
        }

    def _candidate(self, c: int, rank: int, records: bool) -> dict[str, Any]:
        cand = self.candidates
        out: dict[str, Any] = {
            "rank": rank,
            "index": c,
            "base_pose": cand.poses[c].tolist(),
            "xy": cand.xy[c].tolist(),
            "z": float(cand.z[c]),
            "yaw_rad": float(cand.yaw[c]),
            "reach_frac": float(self.reach_frac[c]),
            "score": float(self.score[c]),
        }
        if records:
            out["reached"] = [bool(x) for x in self.study.code[c] == REACHED]
            out["pose_score"] = [round(float(x), 6) for x in self.study.score[c]]
            out["reason"] = [int(x) for x in self.study.code[c]]
        return out


def _settings(scene: Scene) -> dict[str, Any]:
    st = scene.stations
    assert st is not None
    return {
        "grid_m": st.grid_m, "angle_tol_rad": st.angle_tol_rad,
        "target_spacing_m": st.target_spacing_m, "clearance_m": st.clearance_m,
        "tilt_rings": st.tilt_rings, "tilt_ring_points": st.tilt_ring_points,
        "heights_m": st.heights(), "yaws_rad": st.yaws(),
        "stream_length_m": scene.stream.length_m,
    }  # fmt: skip


def place(scene: Scene, *, workers: int = 1, progress: Progress | None = None) -> PlaceResult:
    """The reach study of ``scene``'s coverage target from every candidate base.

    Args:
        scene: a scene with a coverage path (``path.coverage``) and ``stations``.
        workers: processes to study the candidates on (1: this one).
        progress: called with (fraction done, what) as candidates are studied.

    Raises:
        PlanError: no ``stations`` section, no coverage path, or no candidate base in
            the area.
        SceneError: a coverage target the coverage planner refuses.
    """
    t0 = time.perf_counter()
    st = scene.stations
    if st is None:
        raise PlanError(f"scene {scene.name!r} has no stations section: where may the base stand?")  # fmt: skip
    if workers < 1:
        raise ValueError(f"workers: expected at least 1, got {workers}")
    geometry = SceneGeometry(scene)
    targets = coverage_target(scene, geometry)
    candidates = candidate_bases(st, scene.robot.T_world_base)
    if len(candidates) == 0:
        raise PlanError(f"stations.area: no grid point {st.grid_m:g} m apart lies inside the area")  # fmt: skip
    model = reach_model(scene, geometry, st)
    arrays = TargetArrays(
        points=np.ascontiguousarray(targets.points),
        dirs=targets.directions(st.angle_tol_rad, st.tilt_rings, st.tilt_ring_points),
        across=np.ascontiguousarray(targets.across),
        part=targets.part,
        n_parts=len(targets.parts),
    )
    if progress is not None:
        progress(0.0, f"{len(candidates)} candidate bases, {len(targets)} target points")
    study, study_s = run_study(scene, model, candidates.poses, arrays, workers=workers, progress=progress)  # fmt: skip
    reached = study.code == REACHED
    frac = reached.mean(axis=1) if len(targets) else np.zeros(len(candidates))
    score = study.score.sum(axis=1) / max(len(targets), 1)
    ranking = np.lexsort((-score, -frac)).astype(np.int64)
    nobody = ~reached.any(axis=0)
    why = [REASONS[int(c)] for c in _furthest(study.code)]
    return PlaceResult(
        scene=scene, targets=targets, candidates=candidates, study=study, reach_frac=frac,
        score=score, ranking=ranking, unreached=target_regions(targets, nobody, why),
        compute_time_s=time.perf_counter() - t0, study_time_s=study_s, workers=workers,
    )  # fmt: skip


def _furthest(code: NDArray[np.int8]) -> NDArray[np.int64]:
    """``(N,)`` per target the furthest any base got (reached, then collision, joint
    limit, out of reach; a base that collides itself counts least)."""
    rank = np.array([4, 1, 2, 3, 0])  # by code: reached > collision > joint limit > reach
    best = np.argmax(rank[code.astype(np.int64)], axis=0) if len(code) else np.zeros(0, np.int64)
    return np.asarray(code[best, np.arange(code.shape[1])], dtype=np.int64) if len(code) else best


__all__ = ["PLACE_FORMAT", "PlaceResult", "place"]
