"""The remedies where the server plans (:func:`app.service.planning.plan_item`, what
``POST /plan``, the batches and the jobs run): the Fanuc M-10iA of the robot zoo, sent
inline, touches the ledge above its wall as written; asked as a REST request asks (its
``remedies`` default true), the plan answered is the first remedy's that the exact check
finds safe, timed too, and says so; ``remedies: false`` answers the colliding plan, NOT
SAFE."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from app.service.planning import plan_item
from app.service.schemas import PlanRequest
from app.service.settings import PlanLimits

ZOO = Path(__file__).resolve().parents[2] / "data" / "zoo"
PKG = ZOO / "fanuc_m10ia"


def _request(**options: Any) -> dict[str, Any]:
    """The zoo's M-10iA wall scene as an inline document, its robot package inline, as a
    client's ``POST /plan`` body validated by the API (defaults filled in)."""
    doc = yaml.safe_load((ZOO / "fanuc_m10ia_wall.yaml").read_text())
    robot = {k: v for k, v in doc["robot"].items() if k != "urdf"}
    robot["urdf_text"] = (PKG / "urdf" / "fanuc_m10ia.urdf").read_text()
    robot["urdf_path"] = "urdf/fanuc_m10ia.urdf"
    robot["meshes"] = {
        str(p.relative_to(PKG)): base64.b64encode(p.read_bytes()).decode()
        for p in sorted((PKG / "meshes").rglob("*.stl"))
    }
    doc["robot"] = robot
    body = {"scene": doc, "summary_only": True, **options}
    return PlanRequest.model_validate(body).as_item()


def _summary(request: dict[str, Any]) -> dict[str, Any]:
    r = plan_item(request, PlanLimits())
    assert r.status_code == 200, r.body[:500]
    return json.loads(r.body)["summary"]


@pytest.mark.slow
def test_a_served_plan_that_collides_as_written_is_remedied_and_says_so() -> None:
    as_written = _summary(_request(remedies=False))
    assert as_written["collisions"] and as_written["remedies"] is None
    assert any(w.startswith("NOT SAFE") for w in as_written["warnings"])

    served = _summary(_request())  # the REST default: remedies on
    rec = served["remedies"]
    assert rec["needed"] and rec["safe"] and rec["chosen"] == "damped_stiffer_spring"
    assert rec["tried"][0]["colliding_steps"] > 0
    assert served["collisions"] == [] and served["completed"]
    assert any("planned with the remedy 'damped_stiffer_spring'" in w for w in served["warnings"])
    assert not any(w.startswith("NOT SAFE") for w in served["warnings"])


@pytest.mark.slow
def test_a_timed_plan_is_timed_from_the_remedys_plan() -> None:
    r = plan_item(_request(timed=True, summary_only=False), PlanLimits())
    assert r.status_code == 200, r.body[:500]
    out = json.loads(r.body)
    s = out["summary"]
    assert s["remedies"]["chosen"] == "damped_stiffer_spring" and s["collisions"] == []
    timed = out["timed"]
    # the timed path, checked between its samples, is the remedy's plan's and is clear
    check = timed["verification"]
    assert check["ok"] and check["collisions"] == [] and check["samples"] > s["steps"]
    assert len(timed["time"]) == s["steps"] and timed["duration_s"] > 0
