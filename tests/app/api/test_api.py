"""The REST API through FastAPI's TestClient: every endpoint, every error class, batch
isolation, jobs with progress and cancel. Real worker processes plan real scenes.

Scenes are small inline documents where a test needs control (an unreachable waypoint
for an IK failure, a beam across the path for a collision); the named scene is only
used as "a scene in scenes/", never for its numbers.
"""

from __future__ import annotations

import base64
import copy
import json
import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import trimesh
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_api
from app.service.errors import ErrorResponse
from app.service.examples import (
    EXAMPLE_BATCH_RESPONSE,
    EXAMPLE_ERROR,
    EXAMPLE_HEALTH,
    EXAMPLE_JOB,
    EXAMPLE_JOB_CANCELLED,
    EXAMPLE_JOB_CREATED,
    EXAMPLE_PLAN,
    EXAMPLE_ROBOTS,
    EXAMPLE_SCENES,
    EXAMPLE_SUMMARY_RESPONSE,
)
from app.service.kernels import WARM_UP_SCENE
from app.service.planning import plan_item
from app.service.schemas import (
    BatchResponse,
    Health,
    JobStatus,
    PlanRequest,
    PlanResponse,
    PlanSummaryResponse,
    RobotList,
    SceneList,
)
from app.service.settings import ENV_VARS, PlanLimits
from ff3d.data import list_scenes
from ff3d.errors import InputError, MeshError, PlanError, SceneError
from ff3d.scene import FORMAT, FORMAT_V1, scene_from_dict

NAMED = "case1_ceiling"

#: The workers' warm-up scene: a ceiling over the robot, a duct beside the path; 0.2 m
#: of path, 67 steps.
SCENE: dict[str, Any] = WARM_UP_SCENE


def scene(**changes: Any) -> dict[str, Any]:
    """A copy of :data:`SCENE` with top-level keys replaced."""
    doc = copy.deepcopy(SCENE)
    doc.update(copy.deepcopy(changes))
    return doc


def slow_scene() -> dict[str, Any]:
    """About 1000 steps: long enough that a job of many is still running when asked."""
    return scene(planner={"speed_mps": 0.01, "dt_s": 0.02})


def beam_scene(**changes: Any) -> dict[str, Any]:
    """:data:`SCENE` with a small beam hanging across the path, in the stream's way."""
    doc = scene(**changes)
    doc["obstacles"].append(
        {"name": "beam", "box": {"size": [0.05, 0.02, 0.1]}, "pose": {"xyz": [0.25, 0.0, 2.8]}}
    )
    return doc


def strict_json(text: str) -> Any:
    """Parse JSON that must not hold NaN or Infinity."""

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name} in the response")

    return json.loads(text, parse_constant=refuse)


def detail(r: Any) -> list[dict[str, Any]]:
    body = r.json()
    assert set(body) == {"detail"}, body
    assert body["detail"] and all(set(d) == {"loc", "msg", "type"} for d in body["detail"])
    return body["detail"]  # type: ignore[no-any-return]


def first_loc(r: Any) -> list[Any]:
    return detail(r)[0]["loc"]  # type: ignore[no-any-return]


def mesh_b64(mesh: trimesh.Trimesh, fmt: str) -> str:
    data = mesh.export(file_type=fmt)
    return base64.b64encode(data.encode() if isinstance(data, str) else data).decode()


@pytest.fixture(scope="module")
def client(plan_pool: Callable[[int], Any]) -> Iterator[TestClient]:
    with TestClient(create_api(ApiSettings(workers=2), pool=plan_pool(2))) as c:
        yield c


@pytest.fixture(scope="module")
def limited() -> Iterator[TestClient]:
    """Small limits, one worker, room for two jobs."""
    settings = ApiSettings(
        workers=1,
        max_steps=2_000,
        max_waypoints=5,
        max_mesh_faces=1_000,
        max_batch=4,
        max_body_bytes=256 * 1024,
        max_jobs=2,
    )
    with TestClient(create_api(settings)) as c:
        yield c


def post_plan(client: TestClient, body: dict[str, Any]) -> Any:
    return client.post("/plan", json=body)


def wait_finished(client: TestClient, job_id: str) -> list[dict[str, Any]]:
    """Poll a job until it has finished; every status seen, in order."""
    seen = []
    while True:
        r = client.get(f"/jobs/{job_id}")
        assert r.status_code == 200
        s = JobStatus.model_validate(r.json()).model_dump()
        seen.append(s)
        if s["finished_at"] is not None:
            return seen
        time.sleep(0.02)


# ---------------------------------------------------------------------------------------
# data endpoints


@pytest.mark.slow
def test_health_reports_workers_and_limits(client: TestClient) -> None:
    r = client.get("/health")
    assert r.status_code == 200
    h = Health.model_validate(r.json())
    assert h.status == "ok" and h.workers == 2 and h.pool_ready is True
    assert h.kernels == "ready"  # the suite compiled them first
    assert set(h.limits) == set(ENV_VARS)


def test_robots_lists_the_denso_arms(client: TestClient) -> None:
    robots = {r["name"]: r for r in client.get("/robots").json()["robots"]}
    assert "denso_vs6556" in robots
    arm = robots["denso_vs6556"]
    assert len(arm["joint_names"]) == 6 and len(arm["joint_limits_rad"]) == 6
    assert arm["urdf"].startswith("robots/") and arm["urdf"].endswith(".urdf")
    assert all(lo < hi for lo, hi in arm["joint_limits_rad"])


@pytest.mark.slow
def test_scenes_lists_every_scene_file(client: TestClient) -> None:
    listed = client.get("/scenes").json()["scenes"]
    assert [s["name"] for s in listed] == list_scenes()
    assert all(s["error"] is None for s in listed)


def test_scene_document_plans_like_the_scene_by_name(client: TestClient) -> None:
    r = client.get(f"/scenes/{NAMED}")
    assert r.status_code == 200
    doc = r.json()
    assert doc["format"] == FORMAT and doc["name"] == NAMED
    by_name = post_plan(client, {"scene": NAMED, "summary_only": True, "verify": False})
    inline = post_plan(client, {"scene": doc, "summary_only": True, "verify": False})
    assert by_name.status_code == inline.status_code == 200
    a, b = by_name.json()["summary"], inline.json()["summary"]
    for key in ("steps", "completed", "path_length_m", "min_cx", "max_force", "repulsive_steps"):
        assert a[key] == b[key], key


def test_unknown_scene_is_404(client: TestClient) -> None:
    r = client.get("/scenes/no_such_scene")
    assert r.status_code == 404
    assert first_loc(r) == ["path", "name"] and "no_such_scene" in detail(r)[0]["msg"]
    r = post_plan(client, {"scene": "no_such_scene"})
    assert r.status_code == 404 and first_loc(r) == ["body", "scene"]


@pytest.mark.parametrize(
    "name", ["..%2F..%2Fetc%2Fpasswd", "%2Fetc%2Fpasswd", "..%2Fpyproject.toml", "..%2F..%2F"]
)
def test_scene_names_outside_scenes_are_refused(client: TestClient, name: str) -> None:
    r = client.get(f"/scenes/{name}")
    assert r.status_code == 400, r.text
    assert first_loc(r) == ["path", "name"] and detail(r)[0]["type"] == "path_refused"
    assert "root:" not in r.text


@pytest.mark.parametrize("name", ["../../etc/passwd", "/etc/passwd", "../pyproject.toml"])
def test_plan_of_a_scene_name_outside_scenes_is_refused(client: TestClient, name: str) -> None:
    r = post_plan(client, {"scene": name})
    assert r.status_code == 400
    assert first_loc(r) == ["body", "scene"] and detail(r)[0]["type"] == "path_refused"


@pytest.mark.parametrize("file", ["../../etc/passwd.stl", "/etc/passwd.stl", "../robots/x.stl"])
def test_inline_mesh_file_outside_scenes_is_refused(client: TestClient, file: str) -> None:
    doc = scene()
    doc["obstacles"].append({"name": "sneaky", "mesh": {"file": file}})
    r = post_plan(client, {"scene": doc})
    assert r.status_code == 422
    assert first_loc(r) == ["body", "scene", "obstacles", 2, "mesh", "file"]
    assert "outside" in detail(r)[0]["msg"] or "absolute" in detail(r)[0]["msg"]


@pytest.mark.slow
def test_docs_and_openapi_have_an_example_for_every_endpoint(client: TestClient) -> None:
    assert client.get("/docs").status_code == 200
    spec = client.get("/openapi.json").json()
    for var in ENV_VARS.values():
        assert var in spec["info"]["description"]
    paths = spec["paths"]
    expected = {
        ("/health", "get"), ("/robots", "get"), ("/scenes", "get"),
        ("/scenes/{name}", "get"), ("/plan", "post"), ("/plans", "post"), ("/jobs", "post"),
        ("/jobs/{job_id}", "get"), ("/jobs/{job_id}/result", "get"),
        ("/jobs/{job_id}", "delete"),
    }  # fmt: skip
    found = {(p, m) for p, ops in paths.items() for m in ops}
    assert expected <= found
    for p, m in expected:
        op = paths[p][m]
        ok = op["responses"].get("200") or op["responses"].get("202")
        content = ok["content"]["application/json"]
        assert "example" in content or "examples" in content, (p, m)
        if m == "post":
            body = op["requestBody"]["content"]["application/json"]
            assert body.get("examples"), (p, m)
    assert "PlanRequest" in spec["components"]["schemas"]


def test_openapi_examples_are_valid() -> None:
    app = create_api(ApiSettings(workers=1))  # not started: no pool
    spec = app.openapi()
    for name, ex in spec["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"][
        "examples"
    ].items():
        assert PlanRequest.model_validate(ex["value"]), name
    for item in spec["paths"]["/plans"]["post"]["requestBody"]["content"]["application/json"][
        "examples"
    ]["speed sweep"]["value"]["items"]:
        PlanRequest.model_validate(item)
    dumped = PlanResponse.model_validate(EXAMPLE_PLAN).model_dump(mode="json", exclude_unset=True)
    assert dumped == EXAMPLE_PLAN
    PlanSummaryResponse.model_validate(EXAMPLE_SUMMARY_RESPONSE)
    BatchResponse.model_validate(EXAMPLE_BATCH_RESPONSE)
    for job in (EXAMPLE_JOB, EXAMPLE_JOB_CREATED, EXAMPLE_JOB_CANCELLED):
        JobStatus.model_validate(job)
    Health.model_validate(EXAMPLE_HEALTH)
    RobotList.model_validate(EXAMPLE_ROBOTS)
    SceneList.model_validate(EXAMPLE_SCENES)
    ErrorResponse.model_validate(EXAMPLE_ERROR)
    # the inline scene example is a scene the engine reads
    inline = spec["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]
    scene_from_dict(inline["examples"]["inline scene"]["value"]["scene"])


# ---------------------------------------------------------------------------------------
# POST /plan


def test_plan_by_name_summary_only(client: TestClient) -> None:
    r = post_plan(client, {"scene": NAMED, "summary_only": True})
    assert r.status_code == 200
    body = strict_json(r.text)
    assert set(body) == {"format", "scene", "summary"}
    s = PlanSummaryResponse.model_validate(body).summary
    assert s.scene == NAMED and s.steps > 0 and s.planned_steps >= s.steps


def test_plan_full_is_the_cli_plan_json(client: TestClient) -> None:
    """The API returns exactly what `ff3d plan --out` writes (ff3d.export.plan_file.plan_to_dict)."""
    from ff3d.export.plan_file import plan_to_dict
    from ff3d.pipeline.plan import plan
    from ff3d.scene import scene_from_dict

    r = post_plan(client, {"scene": SCENE})
    assert r.status_code == 200
    api = strict_json(r.text)
    PlanResponse.model_validate(api)
    cli_plan = plan(scene_from_dict(SCENE), verify=True, remedies=True)  # as ff3d plan does
    cli = json.loads(json.dumps(plan_to_dict(cli_plan)))
    for d in (api, cli):
        timings = ("compute_time_s", "verify_time_s", "prepare_s", "plan_s", "compile_s")
        for key in (*timings, "verify_s"):
            d["summary"].pop(key)
    assert api == cli


def test_plan_full_shapes(client: TestClient) -> None:
    r = post_plan(client, {"scene": SCENE})
    p = PlanResponse.model_validate(strict_json(r.text))
    T, F = p.summary.steps, len(p.field_names)
    assert T > 10 and len(p.time) == len(p.joints) == len(p.spot) == len(p.branch) == T
    assert all(len(row) == F for row in p.cx) and all(len(row) == F for row in p.force)
    assert p.obstacle_names == ["ceiling", "duct"]
    assert math.isclose(p.time[1] - p.time[0], p.dt_s, rel_tol=1e-12)
    for d in p.stream_dir:
        assert math.isclose(math.hypot(*d), 1.0, rel_tol=1e-9)
    assert p.clearance_m is not None and len(p.clearance_m) == T


def test_plan_parameter_overrides_apply(client: TestClient) -> None:
    base = PlanResponse.model_validate(post_plan(client, {"scene": SCENE}).json())
    body = {
        "scene": SCENE,
        "parameters": {
            "planner": {"dt_s": 0.05, "speed_mps": 0.02},
            "stream": {"length_m": 0.32},
        },
    }
    r = post_plan(client, body)
    assert r.status_code == 200, r.text
    p = PlanResponse.model_validate(r.json())
    assert p.dt_s == 0.05 and p.stream_length_m == 0.32
    assert p.summary.completed and p.summary.path_length_m == base.summary.path_length_m
    # the spot moves speed * dt per step
    assert p.summary.steps == math.floor(p.summary.path_length_m / (0.02 * 0.05) + 1e-9) + 1


def test_old_override_names_are_refused_naming_the_field(client: TestClient) -> None:
    """One name per quantity: the override keys are the scene file's (``ff3d-scene/2``)."""
    for group, old in (("planner", "speed"), ("planner", "dt"), ("stream", "length")):
        r = post_plan(client, {"scene": SCENE, "parameters": {group: {old: 0.05}}})
        assert r.status_code == 422, r.text
        assert first_loc(r) == ["body", "parameters", group, old]


def test_a_v1_scene_document_takes_the_overrides(client: TestClient) -> None:
    """An inline ``ff3d-scene/1`` document (old key names) is read as the engine reads
    such a file, and the overrides (new names) apply onto it."""
    v1 = scene(format=FORMAT_V1, stream={"length": 0.3}, planner={"speed": 0.03, "dt": 0.1})
    body = {
        "scene": v1,
        "parameters": {"planner": {"speed_mps": 0.02}, "stream": {"length_m": 0.32}},
    }
    r = post_plan(client, {**body, "verify": False})
    assert r.status_code == 200, r.text
    p = PlanResponse.model_validate(r.json())
    assert p.dt_s == 0.1 and p.stream_length_m == 0.32
    assert p.summary.steps == math.floor(p.summary.path_length_m / (0.02 * 0.1) + 1e-9) + 1


def test_plan_field_override_changes_the_force(client: TestClient) -> None:
    def max_force(body: dict[str, Any]) -> float:
        r = post_plan(client, {"scene": beam_scene(), "summary_only": True, **body})
        assert r.status_code == 200, r.text
        return r.json()["summary"]["max_force"]["stream"]  # type: ignore[no-any-return]

    assert max_force({}) > 7.5
    assert 0.0 < max_force({"parameters": {"fields": {"stream": {"kf": 7.5}}}}) <= 7.5 + 1e-9


def test_plan_fields_off_by_parameter(client: TestClient) -> None:
    r = post_plan(
        client, {"scene": SCENE, "parameters": {"planner": {"fields": False}}, "verify": False}
    )
    p = PlanResponse.model_validate(r.json())
    assert p.fields is False and p.summary.repulsive_steps == 0
    assert all(f == [0.0, 0.0, 0.0] for row in p.force for f in map(list, row))


def test_plan_waypoint_override(client: TestClient) -> None:
    wps = [[0.3, -0.05, 2.97], {"point": [0.3, 0.05, 2.97], "direction": [0.0, 0.0, 1.0]}]
    r = post_plan(client, {"scene": SCENE, "waypoints": wps, "verify": False})
    assert r.status_code == 200, r.text
    p = PlanResponse.model_validate(r.json())
    for got, want in zip(p.path_waypoints, [[0.3, -0.05, 2.97], [0.3, 0.05, 2.97]]):
        assert math.dist(got, want) < 1e-12
    assert math.isclose(p.summary.path_length_m, 0.1, abs_tol=1e-9)


def test_ik_failure_is_a_200_result(client: TestClient) -> None:
    far = {"scene": SCENE, "waypoints": [[0.25, 0.0, 2.97], [1.6, 0.0, 2.97]]}
    r = post_plan(client, {**far, "summary_only": True})
    assert r.status_code == 200
    s = r.json()["summary"]
    assert s["completed"] is False and s["steps"] < s["planned_steps"]
    (fail,) = s["ik_failures"]
    assert fail["step"] == s["steps"] and fail["reason"] and "step" in fail["message"]
    full = PlanResponse.model_validate(post_plan(client, far).json())
    assert len(full.time) == s["steps"]


def test_collisions_are_a_200_result(client: TestClient) -> None:
    r = post_plan(client, {"scene": beam_scene(planner={"fields": False}), "summary_only": True})
    assert r.status_code == 200
    s = r.json()["summary"]
    assert s["completed"] is True and s["min_clearance_m"] < 0
    assert any(c["obstacle"] == "beam" for c in s["collisions"])


def test_verify_false_leaves_the_verification_null(client: TestClient) -> None:
    s = post_plan(client, {"scene": SCENE, "summary_only": True, "verify": False}).json()
    for key in ("min_clearance_m", "collisions", "joint_limit_violations", "verify_time_s"):
        assert s["summary"][key] is None


@pytest.mark.parametrize("fmt", ["stl", "glb", "ply", "obj"])
def test_inline_mesh_obstacle(client: TestClient, fmt: str) -> None:
    doc = scene()
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    doc["obstacles"].append(
        {
            "name": "crate",
            "mesh": {"data": mesh_b64(box, fmt), "format": fmt},
            "pose": {"xyz": [0.6, 0.5, 2.5]},
        }
    )
    r = post_plan(client, {"scene": doc, "verify": False})
    assert r.status_code == 200, r.text
    p = PlanResponse.model_validate(r.json())
    assert p.obstacle_names == ["ceiling", "duct", "crate"]


# ---------------------------------------------------------------------------------------
# invalid input: 422 naming the field


def nan_body(body: dict[str, Any]) -> str:
    return json.dumps(body)  # json.dumps writes NaN for float("nan"), as a careless client would


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        # NaN
        ({"scene": SCENE, "parameters": {"planner": {"dt_s": math.nan}}}, ["body", "parameters", "planner", "dt_s"]),
        ({"scene": scene(planner={"dt_s": math.nan})}, ["body", "scene", "planner", "dt_s"]),
        ({"scene": SCENE, "waypoints": [[0.25, 0.0, 2.97], [0.25, math.nan, 2.97]]}, ["body", "waypoints", 1, 1]),
        ({"scene": SCENE, "parameters": {"stream": {"length_m": math.inf}}}, ["body", "parameters", "stream", "length_m"]),
        # negative dt, out-of-range parameters
        ({"scene": SCENE, "parameters": {"planner": {"dt_s": -0.1}}}, ["body", "parameters", "planner", "dt_s"]),
        ({"scene": scene(planner={"dt_s": -0.1})}, ["body", "scene", "planner", "dt_s"]),
        ({"scene": SCENE, "parameters": {"fields": {"stream": {"kp": 0.5}}}}, ["body", "parameters", "fields", "stream", "kp"]),
        ({"scene": SCENE, "parameters": {"planner": {"moment_mode": "maybe"}}}, ["body", "parameters", "planner", "moment_mode"]),
        ({"scene": SCENE, "parameters": {"fields": {"elbow": {"kf": 1.0}}}}, ["body", "parameters", "fields", "elbow"]),
        # empty or bad path
        ({"scene": SCENE, "waypoints": []}, ["body", "waypoints"]),
        ({"scene": scene(path={"surface": "ceiling", "waypoints": []})}, ["body", "scene", "path", "waypoints"]),
        ({"scene": SCENE, "waypoints": [[0.25, 0.0, 2.97], [0.25, 0.1]]}, ["body", "waypoints", 1]),
        ({"scene": SCENE, "waypoints": [[0.25, 0.0, 2.97], [0.25, 0.1, 2.5]]}, ["body", "waypoints", 1]),
        ({"scene": scene(path={"surface": "duct", "waypoints": [[0, 0, 0], [1, 0, 0]]})}, ["body", "scene", "path", "surface"]),
        # bad pose
        ({"scene": scene(robot={"base": {"xyz": [0, 0, 2], "wxyz": [1, 1, 0, 0]}})}, ["body", "scene", "robot", "base", "wxyz"]),
        ({"scene": scene(robot={"base": {"xyz": [0, 0], "rpy": [0, 0, 0]}})}, ["body", "scene", "robot", "base", "xyz"]),
        ({"scene": scene(robot={"base": {"xyz": [0, 0, "up"]}})}, ["body", "scene", "robot", "base", "xyz", 2]),
        # bad scene documents and bodies
        ({"scene": scene(obstacles=[{"name": "x", "box": {"size": [1, -1, 1]}}])}, ["body", "scene", "obstacles", 0, "box", "size", 1]),
        ({"scene": scene(robot={"urdf": "../../etc"})}, ["body", "scene", "robot", "urdf"]),
        ({"scene": scene(colour="red")}, ["body", "scene", "colour"]),
        ({"scene": {k: v for k, v in SCENE.items() if k != "path"}}, ["body", "scene", "path"]),
        ({"scene": 42}, ["body", "scene"]),
        ({"scene": ""}, ["body", "scene"]),
        ({"scene": SCENE, "bogus": 1}, ["body", "bogus"]),
        ({"waypoints": [[0, 0, 0]]}, ["body", "scene"]),
        ({"scene": SCENE, "parameters": {"planner": {"dt_s": "fast"}}}, ["body", "parameters", "planner", "dt_s"]),
    ],
)  # fmt: skip
def test_invalid_input_is_422_naming_the_field(
    client: TestClient, body: dict[str, Any], loc: list[Any]
) -> None:
    r = client.post("/plan", content=nan_body(body), headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert first_loc(r) == loc, detail(r)
    assert detail(r)[0]["msg"]


def test_bad_inline_mesh_data_is_422(client: TestClient) -> None:
    for mesh, loc_end in [
        ({"data": "not base64!", "format": "stl"}, ["mesh", "data"]),
        ({"data": base64.b64encode(b"garbage" * 10).decode(), "format": "ply"}, ["mesh", "data"]),
        ({"data": mesh_b64(trimesh.creation.box(), "stl"), "format": "dwg"}, ["mesh", "format"]),
    ]:
        doc = scene()
        doc["obstacles"].append({"name": "m", "mesh": mesh})
        r = post_plan(client, {"scene": doc})
        assert r.status_code == 422, r.text
        assert first_loc(r) == ["body", "scene", "obstacles", 2, *loc_end]


def test_malformed_and_non_json_bodies_are_4xx(client: TestClient) -> None:
    r = client.post("/plan", content=b'{"scene": ', headers={"content-type": "application/json"})
    assert r.status_code == 422 and detail(r)[0]["type"] == "json_invalid"
    r = client.post("/plan", content=b"scene=case1", headers={"content-type": "text/plain"})
    assert r.status_code == 422 and "Content-Type: application/json" in detail(r)[0]["msg"]
    deep = '{"scene": {"name": ' + "[" * 200 + "]" * 200 + "}}"
    r = client.post("/plan", content=deep, headers={"content-type": "application/json"})
    assert r.status_code == 422 and first_loc(r) == ["body", "scene"]
    deeper = "[" * 100_000 + "]" * 100_000
    r = client.post("/plan", content=deeper, headers={"content-type": "application/json"})
    assert r.status_code in (400, 422)
    assert client.get("/nowhere").status_code == 404
    assert client.put("/plan", json={}).status_code == 405


# ---------------------------------------------------------------------------------------
# limits


@pytest.mark.slow
def test_too_many_steps_is_422(limited: TestClient) -> None:
    r = post_plan(limited, {"scene": scene(planner={"speed_mps": 0.001, "dt_s": 0.05})})
    assert r.status_code == 422
    d = detail(r)[0]
    assert d["loc"] == ["body", "scene", "path"] and d["type"] == "limit_exceeded"
    assert "FF3D_API_MAX_STEPS" in d["msg"] and "2000" in d["msg"]


def test_too_many_waypoints_is_422(limited: TestClient) -> None:
    wps = [[0.25, -0.1 + 0.02 * i, 2.97] for i in range(6)]
    r = post_plan(limited, {"scene": SCENE, "waypoints": wps})
    assert r.status_code == 422 and first_loc(r) == ["body", "waypoints"]
    assert detail(r)[0]["type"] == "limit_exceeded"
    r = post_plan(limited, {"scene": scene(path={"surface": "ceiling", "waypoints": wps})})
    assert r.status_code == 422 and first_loc(r) == ["body", "scene", "path", "waypoints"]


def test_too_many_mesh_faces_is_422(limited: TestClient) -> None:
    doc = scene()
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.05)  # 1280 faces
    doc["obstacles"].append(
        {"name": "ball", "mesh": {"data": mesh_b64(ball, "stl"), "format": "stl"},
         "pose": {"xyz": [0.6, 0.5, 2.5]}}
    )  # fmt: skip
    r = post_plan(limited, {"scene": doc})
    assert r.status_code == 422
    d = detail(r)[0]
    assert d["loc"] == ["body", "scene", "obstacles", 2, "mesh", "data"]
    assert d["type"] == "limit_exceeded" and "FF3D_API_MAX_MESH_FACES" in d["msg"]
    doc = scene()
    doc["obstacles"].append({"name": "ball", "sphere": {"radius": 0.05, "sections": 4096}})
    r = post_plan(limited, {"scene": doc})
    assert r.status_code == 422 and first_loc(r) == ["body", "scene", "obstacles", 2]


def test_too_large_batch_is_422(limited: TestClient) -> None:
    r = limited.post("/plans", json={"items": [{"scene": SCENE}] * 5})
    assert r.status_code == 422 and first_loc(r) == ["body", "items"]
    assert "FF3D_API_MAX_BATCH" in detail(r)[0]["msg"]
    assert limited.post("/jobs", json={"items": [{"scene": SCENE}] * 5}).status_code == 422
    assert limited.post("/plans", json={"items": []}).status_code == 422


def test_oversized_body_is_413(limited: TestClient) -> None:
    big = {"scene": scene(description="x" * 300_000)}
    r = post_plan(limited, big)
    assert r.status_code == 413
    assert first_loc(r) == ["body"] and "FF3D_API_MAX_BODY_BYTES" in detail(r)[0]["msg"]

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted while read
        yield b'{"scene": {"description": "'
        for _ in range(40):
            yield b"x" * 10_000
        yield b'"}}'

    r = limited.post("/plan", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and detail(r)[0]["type"] == "body_too_large"
    assert post_plan(limited, {"scene": SCENE, "summary_only": True}).status_code == 200


def test_settings_from_environment() -> None:
    env = {var: "7" for var in ENV_VARS.values()}
    s = ApiSettings.from_env(env)
    assert all(v == 7 for v in s.as_dict().values())
    assert ApiSettings.from_env({}, workers=3).workers == 3
    assert ApiSettings.from_env({}) == ApiSettings()
    for bad in ("0", "-1", "many", "1.5"):
        with pytest.raises(ValueError, match="FF3D_API_MAX_STEPS"):
            ApiSettings.from_env({"FF3D_API_MAX_STEPS": bad})


# ---------------------------------------------------------------------------------------
# batches


def test_batch_results_in_order_and_isolated(client: TestClient) -> None:
    far = [[0.25, 0.0, 2.97], [1.6, 0.0, 2.97]]
    items: list[Any] = [
        {"scene": SCENE, "parameters": {"planner": {"speed_mps": 0.02}}, "summary_only": True},
        {"scene": "no_such_scene"},
        {"scene": SCENE, "parameters": {"planner": {"dt_s": -1.0}}},
        {"scene": SCENE, "waypoints": far, "summary_only": True},
        {"scene": SCENE, "parameters": {"planner": {"dt_s": "NaN"}}},
        {"scene": SCENE, "parameters": {"planner": {"speed_mps": 0.04}}, "summary_only": True},
        "not an object",
        {"scene": SCENE},
    ]
    r = client.post("/plans", json={"items": items})
    assert r.status_code == 200
    batch = BatchResponse.model_validate(strict_json(r.text))
    assert [it.index for it in batch.items] == list(range(len(items)))
    assert [it.status_code for it in batch.items] == [200, 404, 422, 200, 422, 200, 422, 200]
    assert (batch.total, batch.succeeded, batch.failed, batch.cancelled) == (8, 4, 4, 0)
    # each item is what a single POST /plan of the same body gives
    for item, got in zip(items, batch.items):
        single = client.post("/plan", json=item)
        assert single.status_code == got.status_code
        if got.state == "ok":
            assert got.result is not None
            a, b = got.result.summary, single.json()["summary"]
            assert (a.steps, a.completed, a.path_length_m) == (
                b["steps"],
                b["completed"],
                b["path_length_m"],
            )
        else:
            assert got.error is not None
            assert got.error.model_dump() == single.json()
    steps = [batch.items[i].result.summary.steps for i in (0, 5)]  # type: ignore[union-attr]
    assert steps[0] > steps[1]  # slower spot, more steps: the results are not shuffled
    assert batch.items[3].result.summary.completed is False  # type: ignore[union-attr]


# ---------------------------------------------------------------------------------------
# jobs


def test_job_progress_and_result(client: TestClient) -> None:
    items = [
        {
            "scene": SCENE,
            "parameters": {"planner": {"speed_mps": 0.01 + 0.005 * i}},
            "summary_only": True,
        }
        for i in range(6)
    ] + [{"scene": "no_such_scene"}]
    r = client.post("/jobs", json={"items": items})
    assert r.status_code == 202
    job = JobStatus.model_validate(r.json())
    assert job.status in ("queued", "running") and job.total == 7
    seen = wait_finished(client, job.id)
    done = [s["done"] for s in seen]
    assert done == sorted(done) and all(0 <= d <= 7 for d in done)
    assert all(0.0 <= s["progress"] <= 1.0 for s in seen)
    final = seen[-1]
    assert final["status"] == "done" and final["done"] == 7 and final["progress"] == 1.0
    assert (final["succeeded"], final["failed"], final["cancelled"]) == (6, 1, 0)
    res = client.get(f"/jobs/{job.id}/result")
    assert res.status_code == 200
    batch = BatchResponse.model_validate(res.json())
    assert [it.status_code for it in batch.items] == [200] * 6 + [404]
    steps = [it.result.summary.steps for it in batch.items[:6]]  # type: ignore[union-attr]
    assert steps == sorted(steps, reverse=True)  # faster spot, fewer steps: in order


def test_job_result_before_the_end_is_409_and_cancel(client: TestClient) -> None:
    items = [{"scene": slow_scene(), "summary_only": True}] * 40
    job = client.post("/jobs", json={"items": items}).json()
    r = client.get(f"/jobs/{job['id']}/result")
    assert r.status_code == 409 and detail(r)[0]["type"] == "not_finished"
    r = client.delete(f"/jobs/{job['id']}")
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    final = wait_finished(client, job["id"])[-1]
    assert final["status"] == "cancelled"
    assert final["cancelled"] > 0
    assert final["done"] + final["cancelled"] == 40 == final["total"]
    batch = BatchResponse.model_validate(client.get(f"/jobs/{job['id']}/result").json())
    states = [it.state for it in batch.items]
    assert states.count("cancelled") == final["cancelled"] == batch.cancelled
    assert all(it.result is not None for it in batch.items if it.state == "ok")
    # a cancelled job stays cancelled
    assert client.delete(f"/jobs/{job['id']}").json()["status"] == "cancelled"


def test_unknown_job_is_404(client: TestClient) -> None:
    for r in (
        client.get("/jobs/nope"),
        client.get("/jobs/nope/result"),
        client.delete("/jobs/nope"),
    ):
        assert r.status_code == 404 and first_loc(r) == ["path", "job_id"]


def test_job_store_is_bounded(limited: TestClient) -> None:
    long = {"items": [{"scene": slow_scene(), "summary_only": True}] * 4}
    a = limited.post("/jobs", json=long).json()["id"]
    b = limited.post("/jobs", json=long).json()["id"]
    r = limited.post("/jobs", json=long)
    assert r.status_code == 429 and "FF3D_API_MAX_JOBS" in detail(r)[0]["msg"]
    assert detail(r)[0]["type"] == "too_many_jobs" and int(r.headers["retry-after"]) >= 1
    for job in (a, b):
        limited.delete(f"/jobs/{job}")
        wait_finished(limited, job)
    c = limited.post("/jobs", json={"items": [{"scene": SCENE, "summary_only": True}]})
    assert c.status_code == 202  # finished jobs make room for running ones...
    for job in (a, b):  # ...and stay retrievable (expiry: tests/app/api/test_jobs_persist.py)
        assert limited.get(f"/jobs/{job}").json()["status"] == "cancelled"
    wait_finished(limited, c.json()["id"])


# ---------------------------------------------------------------------------------------
# the last resort


def test_unexpected_errors_are_a_clear_500_without_traceback() -> None:
    app = create_api(ApiSettings(workers=1))

    @app.get("/boom")
    async def boom() -> None:
        raise RuntimeError("secret internals")

    r = TestClient(app, raise_server_exceptions=False).get("/boom")  # no lifespan: no pool
    assert r.status_code == 500
    d = detail(r)[0]
    assert d["type"] == "internal_error" and "RuntimeError" in d["msg"]
    assert "secret" not in r.text and "Traceback" not in r.text


@pytest.mark.parametrize("error", [ZeroDivisionError("inside"), ValueError("bare")])
def test_worker_turns_a_bug_into_a_logged_500_result(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, error: Exception
) -> None:
    """Anything that is not an InputError is a bug, a bare ValueError too: logged with
    its traceback, a short 500, and the next plan works."""

    def broken(*a: Any, **k: Any) -> None:
        raise error

    monkeypatch.setattr("ff3d.pipeline.plan.plan", broken)
    with caplog.at_level("ERROR", logger="ff3d.api"):
        r = plan_item({"scene": SCENE}, PlanLimits())
    assert r.status_code == 500
    (d,) = json.loads(r.body)["detail"]
    assert d["type"] == "internal_error" and type(error).__name__ in d["msg"]
    assert "Traceback" not in r.body.decode()
    assert "Traceback" in caplog.text and type(error).__name__ in caplog.text
    monkeypatch.undo()
    assert plan_item({"scene": SCENE, "summary_only": True}, PlanLimits()).status_code == 200


@pytest.mark.parametrize(
    ("error", "loc"),
    [
        (MeshError("the file holds no triangles"), ["body", "scene"]),
        (PlanError("nothing to plan"), ["body", "scene", "path"]),
        (SceneError("planner.dt_s", "too fine"), ["body", "parameters", "planner", "dt_s"]),
        (SceneError("fields[0].kf", "too strong"), ["body", "scene", "fields", 0, "kf"]),
    ],
    ids=["MeshError", "PlanError", "overridden field", "scene field"],
)
def test_every_engine_input_error_is_a_422_at_its_field(
    monkeypatch: pytest.MonkeyPatch, error: InputError, loc: list[Any]
) -> None:
    """The engine's InputError, of any kind, is the user's: a 422, by its type and its
    field, never a 500."""

    def refuses(*a: Any, **k: Any) -> None:
        raise error

    monkeypatch.setattr("ff3d.planning.planner.prepare", refuses)
    body = {"scene": SCENE, "parameters": {"planner": {"dt_s": 0.05}}}
    r = plan_item(body, PlanLimits())
    assert r.status_code == 422
    (d,) = json.loads(r.body)["detail"]
    assert d["loc"] == loc and d["type"] == "invalid_scene" and error.message in d["msg"]


@pytest.mark.slow
def test_a_dead_worker_is_replaced() -> None:
    import os
    import signal

    with TestClient(create_api(ApiSettings(workers=1))) as c:
        body = {"scene": SCENE, "summary_only": True, "verify": False}
        assert post_plan(c, body).status_code == 200
        pool = c.app.state.pool  # type: ignore[attr-defined]
        (pid,) = pool._executor._processes
        os.kill(pid, signal.SIGKILL)
        codes = []
        while not codes or codes[-1] != 200:
            r = post_plan(c, body)
            codes.append(r.status_code)
            if r.status_code != 200:  # the plans caught by the death: a clear 500 each
                assert r.status_code == 500 and "worker died" in detail(r)[0]["msg"]
            assert len(codes) < 5, codes
        assert pid not in pool._executor._processes
