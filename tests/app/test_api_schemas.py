"""The API's response models are the plan-file contract (docs/plan-format.md): the CLI's
JSON (ff3d.export.plan_to_dict) validates against them and comes back unchanged."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from app.schemas import PlanResponse, PlanSummary, PlanSummaryResponse, plan_json
from ff3d.export import plan_to_dict
from ff3d.planner import plan
from ff3d.scene import scene_from_dict

DOC = Path(__file__).resolve().parents[2] / "docs" / "plan-format.md"

SCENE: dict[str, Any] = {
    "format": "ff3d-scene/1",
    "name": "schema-test",
    "robot": {"base": {"xyz": [0.0, 0.0, 2.0]}, "home": [0.0, 0.0, 1.5708, 0.0, -1.5708, 0.0]},
    "stream": {"length": 0.3},
    "obstacles": [
        {
            "name": "ceiling",
            "box": {"size": [3.0, 3.0, 0.2]},
            "pose": {"xyz": [0.3, 0.0, 3.07]},
            "work_surface": True,
        },
        {"name": "beam", "box": {"size": [0.05, 0.02, 0.1]}, "pose": {"xyz": [0.25, 0.0, 2.8]}},
    ],
    "path": {"surface": "ceiling", "waypoints": [[0.25, -0.1, 2.97], [0.25, 0.1, 2.97]]},
}


def doc_keys() -> tuple[list[str], list[str]]:
    """The top-level keys (the table) and the summary keys of plan-format.md."""
    text = DOC.read_text()
    top = re.findall(r"^\| `(\w+)` \|", text, flags=re.M)
    listed = re.search(r"`(scene,.*?)`", text.split("`summary` keys", 1)[1], flags=re.S)
    assert listed is not None
    keys = listed.group(1)
    while True:  # drop the nested {...} and [{...}] descriptions
        shorter = re.sub(r"\[[^\[\]]*\]|\{[^{}]*\}", "", keys)
        if shorter == keys:
            break
        keys = shorter
    summary = [k.strip() for k in keys.split(",")]
    return top, summary


@pytest.fixture(scope="module", params=[True, False], ids=["verified", "unverified"])
def cli_plan(request: pytest.FixtureRequest) -> dict[str, Any]:
    if request.param:
        pytest.importorskip("ff3d.verify")
    traj = plan(scene_from_dict(SCENE), verify=request.param)
    return json.loads(json.dumps(plan_to_dict(traj), allow_nan=False))


def test_models_have_the_documented_keys() -> None:
    top, summary = doc_keys()
    assert len(top) > 20 and len(summary) > 20
    assert list(PlanResponse.model_fields) == top
    assert list(PlanSummary.model_fields) == summary


def test_cli_plan_json_validates_and_round_trips(cli_plan: dict[str, Any]) -> None:
    model = PlanResponse.model_validate(cli_plan)
    assert model.model_extra == {} and model.summary.model_extra == {}
    assert model.model_dump(mode="json") == cli_plan
    assert json.loads(model.model_dump_json()) == cli_plan
    short = PlanSummaryResponse.model_validate(
        {"format": cli_plan["format"], "scene": cli_plan["scene"], "summary": cli_plan["summary"]}
    )
    assert short.model_dump(mode="json")["summary"] == cli_plan["summary"]


def test_plan_json_is_the_cli_json() -> None:
    traj = plan(scene_from_dict(SCENE))
    assert json.loads(plan_json(traj)) == json.loads(json.dumps(plan_to_dict(traj)))
    assert (
        json.loads(plan_json(traj, summary_only=True))["summary"]
        == (json.loads(json.dumps(plan_to_dict(traj)))["summary"])
    )


def test_the_model_refuses_a_wrong_shape(cli_plan: dict[str, Any]) -> None:
    from pydantic import ValidationError

    bad = dict(cli_plan, joints=[row[:5] for row in cli_plan["joints"]])
    with pytest.raises(ValidationError, match="joints"):
        PlanResponse.model_validate(bad)
    bad = dict(cli_plan, branch=["sideways"] * len(cli_plan["branch"]))
    with pytest.raises(ValidationError, match="branch"):
        PlanResponse.model_validate(bad)
