"""``POST /plan`` with ``timed: true``, ``POST /export`` and ``GET /export/formats`` on a
real uvicorn server on 127.0.0.1 (a free port), driven with httpx: the programs that
come back are parsed (tests/ff3d/export's strict parsers, zipfile, rosbags) and held to
the plan's timed trajectory; every refusal is a 4xx naming its field."""

from __future__ import annotations

import copy
import io
import json
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from app.bench.rest import api_server
from app.service.kernels import WARM_UP_SCENE
from app.service.schemas import PlanResponse
from ff3d.export.writers import formats
from tests.ff3d.export.parsers import parse_krl, parse_rapid

SCENE: dict[str, Any] = WARM_UP_SCENE
BEAM = {"name": "beam", "box": {"size": [0.05, 0.02, 0.1]}, "pose": {"xyz": [0.25, 0.0, 2.8]}}


@pytest.fixture(scope="module")
def http(plan_pool: Callable[[int], Any]) -> Iterator[httpx.Client]:
    with (
        api_server(workers=1, pool=plan_pool(1)) as url,
        httpx.Client(base_url=url, timeout=300) as client,
    ):
        yield client


@pytest.fixture(scope="module")
def timed_doc(http: httpx.Client) -> dict[str, Any]:
    r = http.post("/plan", json={"scene": SCENE, "timed": True})
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def _detail(r: httpx.Response) -> dict[str, Any]:
    body = r.json()
    assert set(body) == {"detail"} and len(body["detail"]) == 1, body
    return body["detail"][0]  # type: ignore[no-any-return]


def _numbers(r: httpx.Response) -> dict[str, Any]:
    return json.loads(r.headers["x-ff3d-export"])  # type: ignore[no-any-return]


@pytest.mark.slow
def test_a_timed_plan_answers_robot_export_and_timed(http: httpx.Client, timed_doc: dict[str, Any]) -> None:  # fmt: skip
    p = PlanResponse.model_validate(timed_doc)
    assert p.timed is not None and p.robot is not None and p.export is not None
    assert p.timed.verification is not None and p.timed.verification.ok
    assert len(p.timed.time) == len(p.time) and p.timed.limits.speed_scale == 1.0
    assert p.robot.name == "denso_vs6556" and p.robot.digest.startswith("sha256:")
    slow = http.post("/plan", json={"scene": SCENE, "timed": True, "speed_scale": 0.5}).json()
    assert slow["timed"]["limits"]["speed_scale"] == 0.5
    assert slow["timed"]["duration_s"] > 1.5 * timed_doc["timed"]["duration_s"]
    untimed = http.post("/plan", json={"scene": SCENE}).json()
    assert not {"robot", "export", "timed"} & set(untimed)
    r = http.post("/plan", json={"scene": SCENE, "timed": True, "verify": False})
    assert r.status_code == 422 and _detail(r)["loc"] == ["body", "verify"]
    r = http.post("/plan", json={"scene": SCENE, "timed": True, "speed_scale": 2})
    assert r.status_code == 422 and _detail(r)["loc"] == ["body", "speed_scale"]


def test_formats_lists_every_format(http: httpx.Client) -> None:
    listed = {f["name"]: f for f in http.get("/export/formats").json()["formats"]}
    assert list(listed) == list(formats())
    assert listed["rapid"]["media_type"] == "text/plain" and listed["rapid"]["files"] == "one"
    assert listed["krl"]["files"] == "several" and listed["krl"]["media_type"] == "application/zip"
    assert listed["rosbag2"]["files"] == "folder" and listed["csv"]["media_type"] == "text/csv"
    assert all(f["description"] and f["loads_with"] for f in listed.values())


def test_export_rapid_is_the_module_itself(http: httpx.Client, timed_doc: dict[str, Any]) -> None:
    r = http.post("/export", json={"plan": timed_doc, "format": "rapid"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain")
    assert r.headers["content-disposition"] == 'attachment; filename="ff3d_warm_up.mod"'
    parsed = parse_rapid(r.text)
    q = np.deg2rad(parsed.targets)
    timed = timed_doc["timed"]
    numbers = _numbers(r)
    assert numbers["targets"] == len(q) and numbers["samples"] == len(timed["time"])
    assert numbers["forced"] == [] and numbers["retimed"] is False
    np.testing.assert_allclose(q[[0, -1]], np.asarray(timed["joints"])[[0, -1]], atol=2e-6)
    assert parsed.move_times is not None
    np.testing.assert_allclose(parsed.times[-1], timed["duration_s"], atol=1e-5)


def test_export_krl_is_a_zip_of_its_pair(http: httpx.Client, timed_doc: dict[str, Any]) -> None:
    r = http.post("/export", json={"plan": timed_doc, "format": "krl", "speed_scale": 0.25})
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert r.headers["content-disposition"] == 'attachment; filename="ff3d_warm_up.zip"'
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert sorted(z.namelist()) == ["ff3d_warm_up.dat", "ff3d_warm_up.src"]
    parsed = parse_krl(z.read("ff3d_warm_up.src").decode(), z.read("ff3d_warm_up.dat").decode())
    assert len(parsed.targets) == _numbers(r)["targets"] >= 2
    assert _numbers(r)["retimed"] is True
    assert _numbers(r)["duration_s"] > 3 * timed_doc["timed"]["duration_s"]


def test_export_of_a_plan_request_plans_it_timed_first(http: httpx.Client, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    r = http.post("/export", json={"request": {"scene": SCENE}, "format": "rosbag2"})
    assert r.status_code == 200, r.text
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert sorted(z.namelist()) == ["ff3d_warm_up/ff3d_warm_up.mcap", "ff3d_warm_up/metadata.yaml"]
    z.extractall(tmp_path)
    with AnyReader([tmp_path / "ff3d_warm_up"], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:  # fmt: skip
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert (
        counts["/joint_states"] == _numbers(r)["samples"] > 10 and counts["/joint_trajectory"] == 1
    )


@pytest.mark.slow
def test_every_refusal_names_its_field(http: httpx.Client, timed_doc: dict[str, Any]) -> None:
    def export(body: dict[str, Any]) -> dict[str, Any]:
        r = http.post("/export", json=body)
        assert r.status_code == 422, r.text
        return _detail(r)

    d = export({"plan": timed_doc, "format": "abb"})
    assert d["loc"] == ["body", "format"] and "rapid, krl, urscript" in d["msg"]
    untimed = http.post("/plan", json={"scene": SCENE}).json()
    d = export({"plan": untimed, "format": "rapid"})
    assert d["loc"] == ["body", "plan", "timed"] and "timed: true" in d["msg"]
    changed = copy.deepcopy(timed_doc)
    changed["robot"]["digest"] = "sha256:" + "0" * 64
    d = export({"plan": changed, "format": "rapid"})
    assert d["loc"] == ["body", "plan", "robot", "digest"] and "not the URDF" in d["msg"]
    gone = copy.deepcopy(timed_doc)
    gone["robot"]["name"] = "no_such_arm"
    assert export({"plan": gone, "format": "rapid"})["loc"] == ["body", "plan", "robot", "name"]
    io_ = copy.deepcopy(timed_doc)
    io_["export"]["spray_output"] = 99
    d = export({"plan": io_, "format": "urscript"})
    assert d["loc"] == ["body", "plan", "export", "spray_output"] and "0..7" in d["msg"]
    d = export({"plan": {"format": "something"}, "format": "rapid"})
    assert d["loc"] == ["body", "plan", "format"]
    assert export({"format": "rapid"})["loc"] == ["body", "plan"]  # neither plan nor request
    d = export({"request": {"scene": SCENE, "parameters": {"planner": {"dt_s": -1}}}, "format": "csv"})  # fmt: skip
    assert d["loc"][:3] == ["body", "request", "parameters"]
    r = http.post("/export", json={"plan": timed_doc, "format": "csv", "speed_scale": 0})
    assert r.status_code == 422 and _detail(r)["loc"] == ["body", "speed_scale"]


@pytest.mark.slow
def test_a_colliding_plan_is_refused_unless_forced(http: httpx.Client) -> None:
    beam = {**SCENE, "obstacles": [*SCENE["obstacles"], BEAM]}
    r = http.post("/export", json={"request": {"scene": beam}, "format": "urscript"})
    assert r.status_code == 422
    d = _detail(r)
    assert (
        d["loc"] == ["body", "request"] and "failed its checks" in d["msg"] and "beam" in d["msg"]
    )
    r = http.post("/export", json={"request": {"scene": beam}, "format": "urscript", "force": True})
    assert r.status_code == 200 and any("beam" in p for p in _numbers(r)["forced"])
    assert "FAILED ITS CHECKS" in "\n".join(r.text.splitlines()[:6])


def test_the_export_examples_in_api_md_are_valid_bodies() -> None:
    import re

    from app.service.programs import ExportRequest

    text = (Path(__file__).resolve().parents[3] / "docs" / "api.md").read_text()
    blocks = [json.loads(b) for b in re.findall(r"```json\n(.*?)```", text, flags=re.S)]
    bodies = [b for b in blocks if "format" in b and ("plan" in b or "request" in b)]
    assert len(bodies) == 2
    for body in bodies:
        item = ExportRequest.model_validate(body).as_item()
        assert item["format"] in formats()


def test_the_openapi_page_has_valid_export_examples() -> None:
    from app.api import ApiSettings, create_api
    from app.service.programs import ExportRequest

    spec = create_api(ApiSettings(workers=1)).openapi()  # not started: no pool
    examples = spec["paths"]["/export"]["post"]["requestBody"]["content"]["application/json"]["examples"]  # fmt: skip
    assert examples
    for ex in examples.values():
        ExportRequest.model_validate(ex["value"]).as_item()
    assert (
        "FormatList" in spec["components"]["schemas"] and "Timed" in spec["components"]["schemas"]
    )
