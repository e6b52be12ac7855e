"""The REST API's robots: ``GET /robots`` with each arm's IK kind, and ``POST /plan``
with a robot sent inline (the URDF text and its meshes as base64, or the package folder
as one zip archive), over HTTP on a real uvicorn server on 127.0.0.1; the inline robot is
checked (no entity, no file outside the upload, no zip-slip or bomb, its meshes counted
against the triangle limit) and errors name the request's field."""

from __future__ import annotations

import base64
import io
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.bench.rest import api_server
from app.service.planning import plan_item
from app.service.schemas import PlanSummaryResponse, RobotList
from app.service.settings import PlanLimits
from ff3d.data import list_robots

PKG = Path(__file__).resolve().parents[2] / "data" / "robots" / "kr6r700sixx_support"
KUKA_SCENE = "kuka_kr6r700sixx_wall"


def _inline_kuka() -> dict[str, Any]:
    """The KUKA's ROS package as a request sends it."""
    return {
        "urdf_text": (PKG / "urdf" / "kr6r700sixx.urdf").read_text(),
        "urdf_path": "urdf/kr6r700sixx.urdf",
        "meshes": {
            f"meshes/{p.name}": base64.b64encode(p.read_bytes()).decode()
            for p in sorted((PKG / "meshes").glob("*.stl"))
        },
    }


def _zipped(files: dict[str, bytes]) -> str:
    """A zip archive of ``files`` (name -> bytes), base64, as a request sends it."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(name, data)
    return base64.b64encode(buf.getvalue()).decode()


def _package_files(skip: str = "") -> dict[str, bytes]:
    """The KUKA's ROS package folder as a zip holds it (``kr6r700sixx_support/...``)."""
    return {
        f"kr6r700sixx_support/{p.relative_to(PKG)}": p.read_bytes()
        for p in sorted(PKG.rglob("*"))
        if p.is_file() and (not skip or skip not in p.name)
    }


@pytest.fixture(scope="module")
def base_url(plan_pool: Callable[[int], Any]) -> Iterator[str]:
    with api_server(
        workers=1, pool=plan_pool(1)
    ) as url:  # uvicorn on a free loopback port, pool warm
        yield url


@pytest.mark.slow
def test_robots_lists_each_arm_with_its_ik(base_url: str) -> None:
    with httpx.Client(base_url=base_url, timeout=120) as http:
        r = http.get("/robots")
    assert r.status_code == 200
    robots = {x.name: x for x in RobotList.model_validate(r.json()).robots}
    assert sorted(robots) == list_robots()
    assert robots["ur10e"].ik.kind == "numeric" and "not an OPW arm" in (
        robots["ur10e"].ik.reason or ""
    )
    kuka = robots["kuka_kr6r700sixx"].ik
    assert kuka.kind == "opw" and kuka.signs == [-1, 1, 1, -1, 1, -1]
    assert kuka.opw is not None and kuka.opw["c2"] == pytest.approx(0.315)
    assert kuka.offsets_rad is not None and kuka.offsets_rad[1] == pytest.approx(
        -1.5707963, abs=1e-6
    )
    assert robots["abb_irb4600_60_205"].reach_m == pytest.approx(2.18, abs=0.02)


@pytest.mark.slow
def test_plan_an_inline_robot_over_http(base_url: str) -> None:
    robot = _inline_kuka()
    with httpx.Client(base_url=base_url, timeout=300) as http:
        # the named scene with the robot sent inline instead of robots/kuka_kr6r700sixx
        r = http.post("/plan", json={"scene": KUKA_SCENE, "robot": robot, "summary_only": True})
        assert r.status_code == 200, r.text
        s = PlanSummaryResponse.model_validate(r.json()).summary
        assert s.completed and s.collisions == [] and (s.min_clearance_m or 0) > 0.01
        named = http.post("/plan", json={"scene": KUKA_SCENE, "summary_only": True}).json()
        assert s.steps == named["summary"]["steps"]
        assert s.min_clearance_m == pytest.approx(named["summary"]["min_clearance_m"], abs=1e-9)
        # the robot inside an inline scene document, the whole plan back
        doc = http.get(f"/scenes/{KUKA_SCENE}").json()
        doc["robot"] = {**{k: v for k, v in doc["robot"].items() if k != "urdf"}, **robot}
        r = http.post("/plan", json={"scene": doc})
        assert r.status_code == 200, r.text
        plan = r.json()
        assert plan["joint_names"] == [f"joint_a{i}" for i in range(1, 7)]
        assert plan["summary"]["collisions"] == []


def _detail(r: httpx.Response) -> tuple[list[Any], str]:
    d = r.json()["detail"][0]
    return d["loc"], d["msg"]


@pytest.mark.slow
def test_inline_robot_errors_name_the_field(base_url: str) -> None:
    robot = _inline_kuka()
    xxe = '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]><robot name="&x;"/>'
    missing = {**robot, "meshes": {k: v for k, v in robot["meshes"].items() if "link_2" not in k}}
    cases = [
        ({"urdf_text": xxe}, ["body", "robot", "urdf_text"], "DTD or entities"),
        ({**robot, "meshes": {**robot["meshes"], "meshes/link_1.stl": "@@"}},
         ["body", "robot", "meshes", "meshes/link_1.stl"], "not valid base64"),
        (missing, ["body", "robot", "urdf_text"], "link 'link_2'"),
        ({"urdf": "nope"}, ["body", "robot", "urdf"], "robots: abb_irb4600_60_205"),
        ({"urdf": "../robots/ur10e/ur10e.urdf"}, ["body", "robot", "urdf"], "outside"),
        ({**robot, "meshes": {"../../etc/passwd": "eA=="}}, ["body", "robot", "urdf_text"],
         "a relative name inside the robot"),
    ]  # fmt: skip
    with httpx.Client(base_url=base_url, timeout=120) as http:
        for given, loc, msg in cases:
            r = http.post("/plan", json={"scene": KUKA_SCENE, "robot": given, "summary_only": True})
            assert r.status_code == 422, (given.keys(), r.text)
            got_loc, got_msg = _detail(r)
            assert got_loc == loc and msg in got_msg, (got_loc, got_msg)
            assert "root:" not in got_msg  # never a file's content
        # a robot file named by an inline document stays inside scenes/
        doc = http.get(f"/scenes/{KUKA_SCENE}").json()
        doc["robot"]["urdf"] = "../robots/kuka_kr6r700sixx/kuka_kr6r700sixx.urdf"
        r = http.post("/plan", json={"scene": doc, "summary_only": True})
        assert r.status_code == 422
        assert _detail(r)[0] == ["body", "scene", "robot", "urdf"] and "outside" in _detail(r)[1]


@pytest.mark.slow
def test_plan_a_robot_sent_as_its_package_zip(base_url: str) -> None:
    with httpx.Client(base_url=base_url, timeout=300) as http:
        body = {"scene": KUKA_SCENE, "robot": {"zip": _zipped(_package_files())}}
        r = http.post("/plan", json={**body, "summary_only": True})
        assert r.status_code == 200, r.text
        s = PlanSummaryResponse.model_validate(r.json()).summary
        named = http.post("/plan", json={"scene": KUKA_SCENE, "summary_only": True}).json()
        assert s.completed and s.collisions == [] and s.steps == named["summary"]["steps"]
        assert s.min_clearance_m == pytest.approx(named["summary"]["min_clearance_m"], abs=1e-9)


@pytest.mark.slow
def test_a_bad_robot_zip_is_a_422_naming_what(base_url: str) -> None:
    urdf = (PKG / "urdf" / "kr6r700sixx.urdf").read_bytes()
    bomb = {"robot.urdf": urdf, "meshes/huge.stl": b"\0" * (64 * 2**20 + 1)}
    cases = [
        ({"zip": "@@not base64"}, "as base64"),
        ({"zip": base64.b64encode(b"PK\x03\x04 truncated").decode()}, "zip"),
        ({"zip": _zipped({"../escape.urdf": urdf})}, "../escape.urdf"),
        ({"zip": _zipped(bomb)}, "meshes/huge.stl"),
        ({"zip": _zipped({"README": b"no robot"})}, "no .urdf file"),
        ({"zip": _zipped(_package_files(skip="link_2"))}, "link_2"),
    ]
    with httpx.Client(base_url=base_url, timeout=120) as http:
        for given, msg in cases:
            r = http.post("/plan", json={"scene": KUKA_SCENE, "robot": given, "summary_only": True})
            assert r.status_code == 422, r.text
            loc, got = _detail(r)
            assert loc == ["body", "robot", "zip"] and msg in got, (loc, got)
        both = {"zip": _zipped(_package_files()), "urdf": "ur10e"}
        r = http.post("/plan", json={"scene": KUKA_SCENE, "robot": both, "summary_only": True})
        assert r.status_code == 422 and "not both" in r.text


@pytest.mark.slow
def test_per_link_overrides_on_a_derived_robot(base_url: str) -> None:
    with httpx.Client(base_url=base_url, timeout=300) as http:
        r = http.post(
            "/plan",
            json={
                "scene": "ur10e_wall",
                "parameters": {"fields": {"forearm": {"kf": 25.0}}},
                "summary_only": True,
                "verify": False,
            },
        )
        assert r.status_code == 200, r.text
        assert r.json()["summary"]["completed"]


@pytest.mark.slow
def test_robot_meshes_count_against_the_triangle_limit() -> None:
    request = {"scene": KUKA_SCENE, "robot": _inline_kuka(), "summary_only": True, "verify": False}
    result = plan_item(request, PlanLimits(max_mesh_faces=50))
    assert result.status_code == 422, result.body
    assert b'"limit_exceeded"' in result.body
    assert b"robot's collision meshes have" in result.body and b'"robot", "meshes"' in result.body
