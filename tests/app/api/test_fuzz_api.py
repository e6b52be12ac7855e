"""Property tests over REST bodies: whatever a client sends to ``POST /plan``, ``/plans``
or ``/jobs`` (any JSON, any bytes, a valid body with any part replaced), the answer is
never a 5xx, and every 4xx has the one error shape. And the malformed meshes: each gets
a clear 422 naming ``obstacles[i].mesh.data``, or is planned (documented in
docs/api.md). Real worker processes; derandomized (the same examples every run)."""

from __future__ import annotations

import base64
import copy
import json
import struct
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient
from hypothesis import event, given, settings
from hypothesis import strategies as st

from app.api import ApiSettings, create_api
from app.service.kernels import WARM_UP_SCENE
from tests.fuzzing import SETTINGS, json_values, paths, replace_or_delete, scene_text

VALID: dict[str, Any] = {
    "scene": WARM_UP_SCENE,
    "waypoints": [[0.25, -0.1, 2.97], {"point": [0.25, 0.1, 2.97], "direction": [0, 0, 1]}],
    "parameters": {
        "planner": {"speed_mps": 0.03, "dt_s": 0.1, "moment_mode": "switch"},
        "stream": {"length_m": 0.3},
        "fields": {"stream": {"kf": 50.0}, "forearm": {"er": 0.15}},
    },
    "summary_only": True,
    "verify": False,
}


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = ApiSettings(workers=1, max_steps=400, max_body_bytes=2**20)
    with TestClient(create_api(settings), raise_server_exceptions=False) as c:
        yield c


def post(client: TestClient, route: str, body: Any) -> Any:
    """POST ``body`` as Python's json writes it (NaN and Infinity included: the server
    must refuse them by validation, naming the field)."""
    return client.post(
        route, content=json.dumps(body), headers={"content-type": "application/json"}
    )


def answered(r: Any) -> int:
    """The status, after checking it is no 5xx and that an error has the one shape."""
    assert r.status_code < 500, r.text[:500]
    if r.status_code >= 400:
        body = r.json()
        assert set(body) == {"detail"} and body["detail"], body
        assert all(set(d) == {"loc", "msg", "type"} for d in body["detail"]), body
    event(str(r.status_code))
    return int(r.status_code)


@pytest.mark.slow
@settings(SETTINGS, max_examples=60)
@given(st.sampled_from(["/plan", "/plans", "/jobs"]), json_values)
def test_any_json_body_is_never_a_server_error(client: TestClient, route: str, body: Any) -> None:
    answered(post(client, route, body))


@settings(SETTINGS, max_examples=40)
@given(st.sampled_from(["/plan", "/plans", "/jobs"]), st.binary(max_size=200))
def test_any_bytes_are_never_a_server_error(client: TestClient, route: str, body: bytes) -> None:
    answered(client.post(route, content=body, headers={"content-type": "application/json"}))


@pytest.mark.slow
@settings(SETTINGS, max_examples=150)
@given(st.data(), json_values, st.booleans(), st.sampled_from(["plan", "batch", "job"]))
def test_a_valid_body_with_any_part_replaced_is_never_a_server_error(
    client: TestClient, data: st.DataObject, value: Any, delete: bool, how: str
) -> None:
    body = copy.deepcopy(VALID)
    replace_or_delete(body, data.draw(st.sampled_from(paths(body)[1:])), value, delete)
    if how == "plan":
        answered(post(client, "/plan", body))
        return
    r = post(client, "/plans" if how == "batch" else "/jobs", {"items": [body]})
    if answered(r) == 200:
        (item,) = r.json()["items"]
        assert item["status_code"] is None or item["status_code"] < 500, item
    elif r.status_code == 202:
        client.delete(f"/jobs/{r.json()['id']}")


# ---------------------------------------------------------------------------------------
# malformed meshes


def _stl(vertices: Any, faces: Any) -> bytes:
    return trimesh.Trimesh(vertices, faces, process=False).export(file_type="stl")  # type: ignore[no-any-return]


BOX = trimesh.creation.box((0.2, 0.2, 0.2))
GOOD = _stl(BOX.vertices, BOX.faces)


def _nan_vertex() -> bytes:
    v = BOX.vertices.copy()
    v[0] = np.nan
    return _stl(v, BOX.faces)


#: name: (the STL, the status, a piece of the message)
MALFORMED: dict[str, tuple[bytes, int, str]] = {
    "truncated binary STL": (GOOD[: len(GOOD) // 2], 422, "it is truncated"),
    "header only": (GOOD[:84], 422, "it is truncated"),
    "a count of 10^9 triangles": (GOOD[:80] + struct.pack("<I", 10**9) + GOOD[84:], 422, "truncated"),
    "empty file": (b"", 422, "holds no triangles"),
    "NaN vertex": (_nan_vertex(), 422, "NaN or infinite"),
    "zero-area faces among good ones": (
        _stl(BOX.vertices, np.vstack([BOX.faces, [[0, 0, 1], [2, 2, 2]]])), 200, ""
    ),
    "only zero-area faces": (_stl([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], [[0, 1, 2]]), 422, "zero area"),
    "duplicate faces": (_stl(BOX.vertices, np.vstack([BOX.faces] * 50)), 200, ""),
}  # fmt: skip


def _with_mesh(stl: bytes) -> dict[str, Any]:
    doc = copy.deepcopy(WARM_UP_SCENE)
    doc["obstacles"].append(
        {"name": "part", "mesh": {"data": base64.b64encode(stl).decode(), "format": "stl"},
         "pose": {"xyz": [0.8, 0.8, 2.5]}}
    )  # fmt: skip
    return {"scene": doc, "summary_only": True}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_a_malformed_mesh_gets_a_clear_error_or_is_planned(client: TestClient, name: str) -> None:
    stl, status, msg = MALFORMED[name]
    r = client.post("/plan", json=_with_mesh(stl))
    assert r.status_code == status, r.text[:300]
    if status == 422:
        (d,) = r.json()["detail"]
        assert d["loc"] == ["body", "scene", "obstacles", 2, "mesh", "data"]
        assert msg in d["msg"] and d["type"] == "invalid_scene"
    else:
        assert r.json()["summary"]["completed"]


@pytest.mark.slow
def test_a_million_duplicate_faces_are_refused_by_the_face_limit() -> None:
    """10^6 copies of one triangle (a 50 MB STL): over the body limit inline by default
    (413); with room for the body, a 422 at the mesh naming FF3D_API_MAX_MESH_FACES."""
    stl = _stl(BOX.vertices, np.vstack([BOX.faces, np.repeat(BOX.faces[:1], 10**6, axis=0)]))
    body = _with_mesh(stl)
    with TestClient(create_api(ApiSettings(workers=1))) as c:
        r = c.post("/plan", json=body)
        assert r.status_code == 413 and r.json()["detail"][0]["type"] == "body_too_large"
    with TestClient(create_api(ApiSettings(workers=1, max_body_bytes=2**27))) as c:
        r = c.post("/plan", json=body)
    assert r.status_code == 422, r.text[:300]
    (d,) = r.json()["detail"]
    assert d["loc"] == ["body", "scene", "obstacles", 2, "mesh", "data"]
    assert d["type"] == "limit_exceeded" and "FF3D_API_MAX_MESH_FACES" in d["msg"]


# ---------------------------------------------------------------------------------------
# scene text: the inline scene of POST /plan written with something nasty in it


def _plan_body(scene_json: bytes) -> bytes:
    return b'{"scene": ' + scene_json + b', "summary_only": true, "verify": false}'


def _says_where(r: Any) -> None:
    """A 422 names the field (``loc`` below ``body``) or where the JSON broke."""
    if r.status_code == 422:
        (d,) = r.json()["detail"]
        assert len(d["loc"]) >= 2 and d["loc"][0] == "body", d
        assert len(d["msg"]) < 1000, f"a message of {len(d['msg'])} characters"


SCENE_JSON = json.dumps(WARM_UP_SCENE)
#: name: (the body, the status, the type, the loc, a piece of the message)
NASTY_BODIES: dict[str, tuple[bytes, int, str, list[Any], str]] = {
    "1000 nested lists": (
        _plan_body(b'{"name": "x", "robot": ' + b"[" * 1000 + b"]" * 1000 + b"}"),
        422, "json_invalid", ["body", 287], "the body nests deeper than 256 levels",
    ),
    "100,000 nested lists": (
        b"[" * 100_000 + b"]" * 100_000, 422, "json_invalid", ["body", 256], "nests deeper"
    ),
    "a key twice": (
        b'{"scene": "case1_ceiling", "scene": "case2_wall"}',
        422, "json_invalid", ["body", 27], "the key 'scene' is given twice in one object",
    ),
    "a key twice in the scene": (
        _plan_body(SCENE_JSON[:-1].encode() + b', "name": "again"}'),
        422, "json_invalid", ["body", len(SCENE_JSON) + 11], "the key 'name' is given twice",
    ),
    "an integer of 5000 digits": (
        _plan_body(b'{"name": "x", "planner": {"speed_mps": ' + b"9" * 5000 + b"}}"),
        422, "json_invalid", ["body", 49], "an integer of more than 4300 digits",
    ),
    "10**400": (
        _plan_body(SCENE_JSON.replace('"dt_s": 0.1', '"dt_s": 1' + "0" * 400).encode()),
        422, "invalid_scene", ["body", "scene", "planner", "dt_s"], "must be finite, got 1000",
    ),
    "1e400": (
        _plan_body(SCENE_JSON.replace('"dt_s": 0.1', '"dt_s": 1e400').encode()),
        422, "invalid_scene", ["body", "scene", "planner", "dt_s"], "must be finite, got inf",
    ),
    "NaN": (
        _plan_body(SCENE_JSON.replace('"dt_s": 0.1', '"dt_s": NaN').encode()),
        422, "invalid_scene", ["body", "scene", "planner", "dt_s"], "must be finite, got nan",
    ),
    "not UTF-8": (
        b'{"scene": "\xff\xfe"}', 422, "json_invalid", ["body", 11], "not UTF-8 at byte 11"
    ),
    "a 500 kB description": (
        _plan_body(SCENE_JSON[:-1].encode() + b', "description": "' + b"x" * 500_000 + b'"}'),
        422, "invalid_scene", ["body", "scene", "description"], "at most 100,000 characters",
    ),
    "a 10 MB name (over the body limit)": (
        _plan_body(SCENE_JSON.replace('"name": "warm-up"', '"name": "' + "x" * 10_000_000 + '"').encode()),
        413, "body_too_large", ["body"], "accepts at most 1048576 (FF3D_API_MAX_BODY_BYTES)",
    ),
}  # fmt: skip


def test_the_warm_up_scene_has_what_the_nasty_bodies_replace() -> None:
    assert '"dt_s": 0.1' in SCENE_JSON and '"name": "warm-up"' in SCENE_JSON


@pytest.mark.parametrize("name", list(NASTY_BODIES))
def test_a_nasty_scene_body_gets_a_clear_4xx(client: TestClient, name: str) -> None:
    body, status, kind, loc, msg = NASTY_BODIES[name]
    r = client.post("/plan", content=body, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text[:300]
    (d,) = r.json()["detail"]
    assert d["type"] == kind and d["loc"] == loc and msg in d["msg"], d


@settings(SETTINGS, max_examples=30)
@given(st.data())
def test_any_scene_text_in_a_plan_is_never_a_server_error(
    client: TestClient, data: st.DataObject
) -> None:
    r = client.post(
        "/plan",
        content=_plan_body(scene_text(data, WARM_UP_SCENE, "json")),
        headers={"content-type": "application/json"},
    )
    answered(r)
    _says_where(r)


@pytest.mark.slow
@settings(SETTINGS, max_examples=200)
@given(st.data())
def test_any_scene_text_in_a_plan_is_never_a_server_error_many(
    client: TestClient, data: st.DataObject
) -> None:
    r = client.post(
        "/plan",
        content=_plan_body(scene_text(data, WARM_UP_SCENE, "json")),
        headers={"content-type": "application/json"},
    )
    answered(r)
    _says_where(r)
