"""The REST API while the planner's kernels compile (the install's ``ff3d compile`` was
skipped): it answers at once, says ``compiling`` in ``/health``, refuses a plan with 503
and Retry-After (never a hang), lets a job wait, and plans once the compile is done. The
compile is a real child process standing in for it (a few seconds), the workers real."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_api
from app.service.kernels import WARM_UP_SCENE, Kernels

COMPILE_S = 3.0


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    kernels = Kernels(
        command=(sys.executable, "-c", f"import time; time.sleep({COMPILE_S})"),
        is_ready=lambda: False,
    )
    with TestClient(create_api(ApiSettings(workers=1), kernels=kernels)) as c:
        yield c


@pytest.mark.slow
def test_plans_are_refused_with_retry_after_while_compiling_then_made(client: TestClient) -> None:
    t0 = time.monotonic()
    health = client.get("/health").json()
    assert health["kernels"] == "compiling" and health["pool_ready"] is False
    body = {"scene": WARM_UP_SCENE, "summary_only": True}
    r = client.post("/plan", json=body)
    assert r.status_code == 503, r.text
    assert r.json()["detail"][0]["type"] == "compiling"
    assert "ff3d compile" in r.json()["detail"][0]["msg"]
    assert 5 <= int(r.headers["Retry-After"]) <= 600
    assert time.monotonic() - t0 < COMPILE_S  # answered at once, not after the compile
    job = client.post("/jobs", json={"items": [body]})  # a job waits for the workers
    assert job.status_code == 202, job.text
    deadline = time.monotonic() + 120
    while not (health := client.get("/health").json())["pool_ready"]:
        assert time.monotonic() < deadline, "the workers never started"
        time.sleep(0.1)
    assert health["kernels"] == "ready"
    r = client.post("/plan", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["summary"]["collisions"] == []
    job_id = job.json()["id"]
    while (status := client.get(f"/jobs/{job_id}").json())["status"] in ("queued", "running"):
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert status["status"] == "done", status
