"""The API's response models are the plan-file contract (docs/plan-format.md): the CLI's
JSON (ff3d.export.plan_file.plan_to_dict) validates against them and comes back unchanged."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from app.service.kernels import WARM_UP_SCENE
from app.service.schemas import PlanResponse, PlanSummary, PlanSummaryResponse, plan_json
from ff3d.export.plan_file import plan_to_dict
from ff3d.pipeline.plan import plan
from ff3d.pipeline.timed import plan_timed
from ff3d.scene import scene_from_dict

DOC = Path(__file__).resolve().parents[3] / "docs" / "plan-format.md"

#: The workers' warm-up scene with a beam hanging across the path (its collisions fill
#: the verification keys).
SCENE: dict[str, Any] = {
    **WARM_UP_SCENE,
    "obstacles": [
        *WARM_UP_SCENE["obstacles"],
        {"name": "beam", "box": {"size": [0.05, 0.02, 0.1]}, "pose": {"xyz": [0.25, 0.0, 2.8]}},
    ],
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


@pytest.fixture(scope="module", params=["verified", "unverified", "timed"])
def cli_plan(request: pytest.FixtureRequest) -> dict[str, Any]:
    if request.param == "timed":  # the time law and the check between samples: three more keys
        traj = plan_timed(scene_from_dict(SCENE))
    else:
        traj = plan(scene_from_dict(SCENE), verify=request.param == "verified")
    doc = json.loads(json.dumps(plan_to_dict(traj), allow_nan=False))
    assert ("timed" in doc) == (request.param == "timed")
    return doc


def test_models_have_the_documented_keys() -> None:
    top, summary = doc_keys()
    assert len(top) > 20 and len(summary) > 20
    assert list(PlanResponse.model_fields) == top
    assert list(PlanSummary.model_fields) == summary


def test_cli_plan_json_validates_and_round_trips(cli_plan: dict[str, Any]) -> None:
    model = PlanResponse.model_validate(cli_plan)
    assert model.model_extra == {} and model.summary.model_extra == {}
    if model.timed is not None:  # every nested key of a timed plan is modelled
        assert model.robot is not None and model.export is not None
        t = model.timed
        nested = [model.robot, model.export, t, t.limits, t.verification, *t.limited_spans]
        assert t.verification is not None and t.verification.collisions  # the beam
        nested += [*t.verification.collisions, *t.verification.joint_limit_violations]
        assert all(m is not None and m.model_extra == {} for m in nested)
    assert model.model_dump(mode="json", exclude_unset=True) == cli_plan
    assert json.loads(model.model_dump_json(exclude_unset=True)) == cli_plan
    short = PlanSummaryResponse.model_validate(
        {"format": cli_plan["format"], "scene": cli_plan["scene"], "summary": cli_plan["summary"]}
    )
    assert short.model_dump(mode="json", exclude_unset=True)["summary"] == cli_plan["summary"]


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


def test_the_request_examples_in_api_md_are_valid_bodies() -> None:
    """The JSON request bodies shown in docs/api.md validate (their parameter names are
    the current ones) and their scene is one the engine reads."""
    from app.service.schemas import BatchRequest, PlanRequest, StationsRequest

    text = (DOC.parent / "api.md").read_text()
    blocks = [json.loads(b) for b in re.findall(r"```json\n(.*?)```", text, flags=re.S)]
    # the reach study's and the stations job's bodies (POST /place, /cover) name workers
    studies = [b for b in blocks if "scene" in b and "workers" in b]
    assert studies
    for body in studies:
        StationsRequest.model_validate(body)
    plans = [b for b in blocks if "scene" in b and "workers" not in b]
    batches = [b for b in blocks if "items" in b and all("scene" in it for it in b["items"])]
    assert plans and batches
    for body in plans + [it for b in batches for it in BatchRequest.model_validate(b).items]:
        PlanRequest.model_validate(body)
