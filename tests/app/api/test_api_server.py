"""The API on a real uvicorn server on 127.0.0.1 (a free port), driven with httpx."""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterator
from typing import Any

import httpx
import pytest

from app.api import ApiSettings
from app.bench.rest import api_server
from app.service.kernels import WARM_UP_SCENE
from app.service.schemas import BatchResponse, PlanResponse, PlanSummaryResponse

SCENE = WARM_UP_SCENE


@pytest.fixture(scope="module")
def base_url(plan_pool: Callable[[int], Any]) -> Iterator[str]:
    with api_server(
        workers=2, pool=plan_pool(2)
    ) as url:  # uvicorn on a free loopback port, pool warm
        yield url


@pytest.mark.slow
def test_health_plan_and_batch_over_http(base_url: str) -> None:
    with httpx.Client(base_url=base_url, timeout=120) as http:
        assert http.get("/health").json()["status"] == "ok"
        r = http.post("/plan", json={"scene": SCENE})
        assert r.status_code == 200 and r.headers["content-type"] == "application/json"
        p = PlanResponse.model_validate(r.json())
        assert p.summary.completed and len(p.time) == p.summary.steps > 1

        r = http.post("/plan", json={"scene": "case1_ceiling", "summary_only": True})
        assert r.status_code == 200
        PlanSummaryResponse.model_validate(r.json())

        speeds = [0.02, 0.03, 0.04, 0.05]
        items: list[dict[str, Any]] = [
            {"scene": SCENE, "parameters": {"planner": {"speed_mps": v}}, "summary_only": True}
            for v in speeds
        ]
        items.insert(2, {"scene": SCENE, "parameters": {"planner": {"dt_s": 0.0}}})
        r = http.post("/plans", json={"items": items})
        assert r.status_code == 200
        batch = BatchResponse.model_validate(r.json())
        assert [it.status_code for it in batch.items] == [200, 200, 422, 200, 200]
        steps = [it.result.summary.steps for it in batch.items if it.result is not None]
        assert steps == sorted(steps, reverse=True) and len(set(steps)) == 4


def test_a_raw_dot_dot_path_reads_nothing(base_url: str) -> None:
    """`GET /scenes/../../etc/passwd` sent as is (httpx would normalise the dots away)."""
    host, port = base_url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=30) as s:
        s.sendall(b"GET /scenes/../../etc/passwd HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
    status = int(reply.split(b" ", 2)[1])
    assert status in (400, 404), reply[:200]
    assert b"root:" not in reply


@pytest.mark.slow
def test_oversized_body_over_http_is_413(base_url: str) -> None:
    limit = ApiSettings().max_body_bytes
    with httpx.Client(base_url=base_url, timeout=120) as http:
        r = http.post(
            "/plan",
            content=b'{"scene": "' + b"x" * (limit + 1) + b'"}',
            headers={"content-type": "application/json"},
        )
    assert r.status_code == 413
    assert r.json()["detail"][0]["type"] == "body_too_large"
