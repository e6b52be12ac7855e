"""schemathesis in stateful mode over every endpoint of the REST API (its own OpenAPI
document, in process through ASGI, a real worker pool): sequences of requests, each
generated from the schema, an id in one answer fed to the next request by the OpenAPI
links (``POST /jobs`` -> ``GET /jobs/{job_id}``, its result, ``DELETE``; ``POST /sweeps``
-> its progress, table, figure, best, plans, ``DELETE``; ``GET /scenes`` -> a scene and
its plan; ``POST /scans`` -> a scene naming the scan). Each answer is checked: never
a 5xx, and its body conforms to the schema documented for its status. Derandomized,
bounded (12 scenarios of up to 8 steps, then 5 requests to each operation that no
link reaches: 21 s on a shared 2-core machine, up to 100 s under a load of 8)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.python.asgi import shutdown_lifespans
from schemathesis.specs.openapi.checks import response_schema_conformance

from app.api import ApiSettings, create_api
from app.service.errors import NotFinished
from tests.fuzzing import SETTINGS

#: Small limits, so that a generated batch, job or sweep stays quick.
LIMITS = ApiSettings(workers=1, max_steps=300, max_batch=4, max_jobs=8, max_body_bytes=2**20)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_api_statefully_never_errs_and_answers_as_documented(tmp_path: Path) -> None:
    app = create_api(LIMITS, scans_dir=tmp_path / "scans")
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    calls: Counter[tuple[str, str, int]] = Counter()

    class Workflow(schema.as_state_machine()):  # type: ignore[misc]
        def after_call(self, response: Any, case: Any) -> None:
            super().after_call(response, case)
            calls[(case.method.upper(), case.path, response.status_code)] += 1

        def validate_response(self, response: Any, case: Any, *args: Any, **kw: Any) -> None:
            case.validate_response(
                response, checks=[not_a_server_error, response_schema_conformance]
            )

    operations = [r.ok() for r in schema.get_all_operations()]
    try:
        Workflow.run(settings=settings(SETTINGS, max_examples=12, stateful_step_count=8))
        reached = {(m, p) for m, p, _ in calls}
        # the operations no link leads to or from (GET /health, POST /plans): on their own
        for op in operations:
            if (op.method.upper(), op.path) not in reached:
                _alone(op, calls)
    finally:
        shutdown_lifespans()  # the app's lifespan: its pool's workers stop
    print(sorted(calls.items()))
    assert {(op.method.upper(), op.path) for op in operations} <= {(m, p) for m, p, _ in calls}
    assert not [c for c in calls if c[2] >= 500]
    # the links lead where they say: a job's id from POST /jobs, a scene's name from GET
    # /scenes reach later requests. The walk takes them or not as the answers before
    # decide (a job done or not yet: 200 or 409), so a link the walk did not take with
    # success is followed by hand, from the answer its expression reads
    with TestClient(app) as c:
        for source, body, name, target in (
            ("/scenes", None, "GetScene", "/scenes/{name}"),
            ("/jobs", {"items": [{"scene": "case1_ceiling", "summary_only": True}]}, "GetJob", "/jobs/{job_id}"),
        ):  # fmt: skip
            if calls[("GET", target, 200)] == 0:
                assert _by_link(c, source, body, name).status_code == 200, (target, sorted(calls))  # fmt: skip
                calls[("GET", target, 200)] += 1
    found = calls[("GET", "/jobs/{job_id}/result", 200)] + calls[("GET", "/jobs/{job_id}/result", NotFinished.status_code)]  # fmt: skip
    assert found > 0, sorted(calls)


def _by_link(c: TestClient, source: str, body: Any, name: str) -> Any:
    """Answer ``GET``/``POST source`` (``body``: POST), then follow its link ``name`` as
    the OpenAPI document writes it: its path parameters read from the answer by their
    runtime expressions (``$response.body#/JSON pointer``)."""
    r = c.post(source, json=body) if body is not None else c.get(source)
    assert r.status_code in (200, 202), r.text
    op = c.get("/openapi.json").json()["paths"][source]["post" if body is not None else "get"]
    (links,) = [v["links"] for k, v in op["responses"].items() if k == str(r.status_code)]
    ln = links[name]
    ref = ln["operationRef"].removeprefix("#/paths/").split("/")
    path = ref[0].replace("~1", "/")
    for param, expr in ln["parameters"].items():
        value: Any = r.json()
        for part in expr.removeprefix("$response.body#/").split("/"):
            value = value[int(part)] if isinstance(value, list) else value[part]
        path = path.replace("{" + param + "}", str(value))
    return c.get(path)


def _alone(op: Any, calls: Counter[tuple[str, str, int]]) -> None:
    """A few generated requests to one operation, each answer checked."""

    @settings(SETTINGS, max_examples=5)
    @given(case=op.as_strategy())
    def one(case: Any) -> None:
        response = case.call()
        calls[(case.method.upper(), case.path, response.status_code)] += 1
        case.validate_response(response, checks=[not_a_server_error, response_schema_conformance])

    one()
