"""A timed plan of the coverage scene (eight strokes, the spray off in the turn-arounds),
planned, timed and its timed path checked once per run for the time law's and the export's
tests, as the plan file ``ff3d plan --timed`` writes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ff3d.data import scene_file
from ff3d.export.plan_file import plan_json_bytes
from ff3d.pipeline.timed import plan_timed
from ff3d.planning.trajectory import Trajectory
from ff3d.scene import load_scene


@pytest.fixture(scope="session")
def coverage_timed() -> Trajectory:
    return plan_timed(load_scene(scene_file("coverage_ceiling")))


@pytest.fixture(scope="session")
def coverage_plan_file(
    coverage_timed: Trajectory, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    path = tmp_path_factory.mktemp("plan") / "coverage.plan.json"
    path.write_bytes(plan_json_bytes(coverage_timed))
    return path


@pytest.fixture(scope="session")
def coverage_doc(coverage_plan_file: Path) -> dict[str, Any]:
    return json.loads(coverage_plan_file.read_text())
