"""A coverage scene through the REST API: the plan answers the coat (its numbers and,
unless ``coat_map`` is false, its thickness map), per-step ``spray_on`` and the planned
spot speed, as the CLI's plan file has them; a waypoint plan has none of them."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_api
from app.service.schemas import PlanResponse
from ff3d.data import scene_file
from ff3d.export.plan_file import plan_to_dict
from ff3d.pipeline.plan import plan
from ff3d.scene import load_scene

#: every test here is slow (the fast tier is `pytest -m "not slow"`)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def client(plan_pool: Callable[[int], Any]) -> Iterator[TestClient]:
    with TestClient(create_api(ApiSettings(workers=1), pool=plan_pool(1))) as c:
        yield c


@pytest.fixture(scope="module")
def cli_plan() -> dict[str, Any]:
    """What ``ff3d plan coverage_ceiling`` writes (verified, map included)."""
    traj = plan(load_scene(scene_file("coverage_ceiling")), verify=True)
    return json.loads(json.dumps(plan_to_dict(traj), allow_nan=False))


def test_a_coverage_plan_answers_its_coat_and_map(client: TestClient, cli_plan: Any) -> None:
    r = client.post("/plan", json={"scene": "coverage_ceiling"})
    assert r.status_code == 200, r.text
    body = r.json()
    model = PlanResponse.model_validate(body)  # every key is in the contract
    assert model.model_extra == {} and model.coat is not None and model.coat.model_extra == {}
    assert model.summary.coat is not None and model.summary.coat.model_extra == {}
    steps = body["summary"]["steps"]
    assert len(body["spray_on"]) == steps == len(body["spot_speed_mps"])
    assert 0 < sum(body["spray_on"]) < steps  # off in the turn-arounds
    np.testing.assert_allclose(body["spot_speed_mps"], 0.03, atol=1e-12)
    coat, mine = body["coat"], cli_plan["coat"]
    for key in ("mean_um", "cv", "within_tolerance_frac", "paint_l", "passes", "m2_per_h"):
        assert coat[key] == pytest.approx(mine[key], rel=1e-12), key
    m = coat["map"]
    assert len(m["vertices"]) == len(m["dry_um"]) == len(m["in_region"]) > 1000
    np.testing.assert_allclose(m["dry_um"], mine["map"]["dry_um"], rtol=1e-12)
    assert body["summary"]["coat"]["mean_um"] == pytest.approx(coat["mean_um"], rel=1e-12)
    assert "map" not in body["summary"]["coat"]


def test_coat_map_false_keeps_the_numbers_without_the_map(client: TestClient) -> None:
    whole = client.post("/plan", json={"scene": "coverage_ceiling", "verify": False})
    full = whole.json()
    r = client.post("/plan", json={"scene": "coverage_ceiling", "verify": False, "coat_map": False})
    assert r.status_code == 200, r.text
    small = r.json()
    assert "map" not in small["coat"] and small["coat"]["mean_um"] == full["coat"]["mean_um"]
    assert len(r.content) < 0.8 * len(whole.content)  # the map is a third of the answer
    short = client.post("/plan", json={"scene": "coverage_ceiling", "summary_only": True}).json()
    assert (
        short["summary"]["coat"]["within_tolerance_frac"] == full["coat"]["within_tolerance_frac"]
    )


def test_a_waypoint_plan_has_no_coverage_keys(client: TestClient) -> None:
    body = client.post("/plan", json={"scene": "case2_wall", "verify": False}).json()
    assert not {"spray_on", "spot_speed_mps", "coat"} & set(body)
    assert "coat" not in body["summary"]
    r = client.post("/plan", json={"scene": "case2_wall", "coat_map": "yes please"})
    assert r.status_code == 422 and "coat_map" in r.text
