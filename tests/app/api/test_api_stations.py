"""``POST /place`` and ``POST /cover`` as jobs on the real app (its lifespan, pool and jobs
database; each job in a process of its own): progress while it runs, the file from
``GET /place|cover/{id}/result``, 422s that name the field, and cancelling a running job."""

from __future__ import annotations

import io
import time
import zipfile
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
import yaml
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_api
from app.service.schemas import JobStatus, StationsRequest
from app.service.stations import FORMATS
from tests.ff3d.stations.test_reach_place_cover import wall_doc


@pytest.fixture(scope="module")
def client(plan_pool: Callable[[int], Any]) -> Iterator[TestClient]:
    with TestClient(create_api(ApiSettings(workers=1), pool=plan_pool(1))) as c:
        yield c


def _follow(c: TestClient, job_id: str, timeout_s: float = 300) -> tuple[dict[str, Any], list[dict[str, Any]]]:  # fmt: skip
    """Poll the job until it finishes: its last status and every running one seen."""
    seen, deadline = [], time.monotonic() + timeout_s
    while True:
        s = JobStatus.model_validate(c.get(f"/jobs/{job_id}").json()).model_dump()
        if s["finished_at"] is not None:
            return s, seen
        if s["status"] == "running":
            seen.append(s)
        assert time.monotonic() < deadline, s
        time.sleep(0.05)


def _detail(r: Any) -> list[dict[str, Any]]:
    assert r.status_code == 422, r.text
    return list(r.json()["detail"])


@pytest.mark.slow
def test_a_reach_study_runs_as_a_job_and_its_file_downloads(client: TestClient) -> None:
    # 40 bases on two processes: the job's process starts the study's own pool
    r = client.post("/place", json={"scene": wall_doc(grid_m=0.05), "workers": 2})
    assert r.status_code == 202, r.text
    job = r.json()
    assert job["status"] in ("queued", "running") and job["total"] == 1
    end, seen = _follow(client, job["id"])
    assert end["status"] == "done" and end["succeeded"] == 1 and end["progress"] == 1.0
    assert any(s["message"] and "candidate bases" in s["message"] for s in seen)
    assert all(0.0 <= s["progress"] <= 1.0 for s in seen)
    doc = client.get(f"/place/{job['id']}/result").json()
    assert doc["format"] == "ff3d-place/1" and doc["scene"] == "two_station_wall"
    assert len(doc["candidates"][0]["reached"]) == doc["targets"]["count"] > 0
    assert doc["workers"] == 2 and len(doc["candidates"]) == 40
    assert client.get(f"/cover/{job['id']}/result").status_code == 404  # not a cover job


@pytest.mark.slow
def test_a_job_of_several_stations_answers_the_cover_file(client: TestClient) -> None:
    job = client.post("/cover", json={"scene": wall_doc(), "timed": True}).json()
    end, seen = _follow(client, job["id"])
    assert end["status"] == "done" and end["succeeded"] == 1
    assert any(s["message"] and "planning station" in s["message"] for s in seen)
    doc = client.get(f"/cover/{job['id']}/result").json()
    assert doc["format"] == "ff3d-cover/1" and doc["station_count"] == len(doc["stations"]) == 2
    assert doc["collisions"] == 0 and doc["stations"][0]["plan"]["format"] == "ff3d-plan/1"
    assert doc["lower_bound_stations"] <= doc["station_count"]
    # timed: each station's program from POST /export, the station's own timed trajectory
    for k in (0, 1):
        timed = doc["stations"][k]["plan"]["timed"]
        assert timed["verification"]["ok"]
        r = client.post("/export", json={"plan": doc, "station": k, "format": "ros2"})
        assert r.status_code == 200, r.text
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:  # the goal and its spray events
            (name,) = [n for n in z.namelist() if not n.endswith(".spray.yaml")]
            goal = yaml.safe_load(z.read(name))
        points = goal["trajectory"]["points"]
        assert np.allclose([p["positions"] for p in points], timed["joints"], atol=1e-8)
    (d,) = _detail(client.post("/export", json={"plan": doc, "format": "ros2"}))
    assert d["loc"] == ["body", "station"] and "the job has 2 stations" in d["msg"]
    (d,) = _detail(client.post("/export", json={"plan": doc, "station": 7, "format": "ros2"}))
    assert d["loc"] == ["body", "station"] and "no station 7" in d["msg"]


@pytest.mark.slow
def test_bad_requests_are_422s_naming_the_field(client: TestClient) -> None:
    doc = wall_doc()
    del doc["stations"]
    (d,) = _detail(client.post("/place", json={"scene": doc}))
    assert d["loc"] == ["body", "scene", "stations"] and "no stations section" in d["msg"]
    (d,) = _detail(client.post("/cover", json={"scene": wall_doc(grid_m=-1)}))
    assert d["loc"] == ["body", "scene", "stations", "grid_m"]
    (d,) = _detail(client.post("/place", json={"scene": wall_doc(), "workers": 0}))
    assert d["loc"] == ["body", "workers"]
    (d,) = _detail(client.post("/place", json={"scene": wall_doc(), "workers": 10_000}))
    assert d["loc"] == ["body", "workers"] and "cores" in d["msg"]
    (d,) = _detail(client.post("/cover", json={"scene": wall_doc(), "what": 1}))
    assert d["loc"] == ["body", "what"]
    (d,) = _detail(client.post("/place", json={"scene": "case1_ceiling"}))  # no stations
    assert d["loc"] == ["body", "scene", "stations"] and "case1_ceiling" in d["msg"]
    assert client.post("/place", json={"scene": "no_such_scene"}).status_code == 404
    (d,) = _detail(client.post("/place", json={"scene": wall_doc(), "timed": True}))
    assert d["loc"] == ["body", "timed"] and "POST /cover" in d["msg"]
    (d,) = _detail(client.post("/cover", json={"scene": wall_doc(), "speed_scale": 0.5}))
    assert d["loc"] == ["body", "speed_scale"] and "timed" in d["msg"]


@pytest.mark.slow
def test_a_running_job_is_cancelled_and_has_no_file(client: TestClient) -> None:
    job = client.post("/cover", json={"scene": wall_doc(grid_m=0.05)}).json()
    deadline = time.monotonic() + 120
    while client.get(f"/jobs/{job['id']}").json()["status"] != "running":
        assert time.monotonic() < deadline
        time.sleep(0.05)
    s = client.delete(f"/jobs/{job['id']}").json()
    assert s["status"] == "cancelled"
    end, _ = _follow(client, job["id"], timeout_s=60)
    assert end["status"] == "cancelled" and end["done"] == 0 and end["cancelled"] == 1
    r = client.get(f"/cover/{job['id']}/result")
    assert r.status_code == 404 and "before its file was made" in r.text


def test_the_endpoints_have_examples_that_validate() -> None:
    spec = create_api(ApiSettings(workers=1)).openapi()  # not started: no pool
    for path in ("/place", "/cover"):
        op = spec["paths"][path]["post"]
        assert "example" in op["responses"]["202"]["content"]["application/json"]
        assert {"422", "429"} <= set(op["responses"])
        for ex in op["requestBody"]["content"]["application/json"]["examples"].values():
            StationsRequest.model_validate(ex["value"])
        res = spec["paths"][f"{path}/{{job_id}}/result"]["get"]["responses"]
        assert res["200"]["content"]["application/json"]["example"]["format"] == FORMATS[path[1:]]
        assert {"404", "409"} <= set(res)
