"""The reach study and the job of several stations, end to end on a wall two stations
share: the reach kernel's verdicts against FCL and the closed-form IK, the pose score, the
place file, a target nobody can reach reported by region, the seam between two stations
within tolerance where neither alone is, the cover file with a complete plan per station,
and the same study on two processes."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from ff3d.coverage.deposit import deposit, samples
from ff3d.export.cover_file import COVER_FORMAT, cover_json_bytes, place_json_bytes
from ff3d.export.plan_file import PLAN_FORMAT
from ff3d.export.stations_figure import cover_figure_png, place_figure_png
from ff3d.geometry import transforms as tf
from ff3d.kinematics.ik import IKSolver
from ff3d.planning.planner import prepare
from ff3d.scene import Scene, SceneGeometry, scene_from_dict
from ff3d.scene.robot_setup import setup_robot
from ff3d.stations.cover import CoverResult, cover
from ff3d.stations.place import PLACE_FORMAT, PlaceResult, place
from ff3d.stations.reach import REACHED, det6_nb, manipulability_nb, pose_score_nb
from ff3d.stations.study import reach_model
from ff3d.verification.bodies import Inputs, bodies
from ff3d.verification.fcl import FclScene

TOOL = {"xyz": [0, 0, 0.06], "rpy": [0, math.pi / 4, 0]}  # a 45 deg gun


def wall_doc(y0: float = -0.45, y1: float = 0.45, **extra: Any) -> dict[str, Any]:
    """A KUKA KR 6 in front of a wall; the region is wider than one station reaches."""
    return {
        "name": "two_station_wall",
        "robot": {"urdf": "kuka_kr6r700sixx", "base": {"xyz": [0, 0, 0]}, "tool": TOOL},
        "stream": {"length_m": 0.2, "spot_margin_m": 0.02},
        "planner": {"speed_mps": 0.1, "dt_s": 0.05},
        "spray": {"width_m": 0.1, "flow_lpm": 0.1086},
        "obstacles": [
            {
                "name": "wall",
                "box": {"size": [0.1, 4.0, 1.5]},
                "pose": {"xyz": [0.75, 0.0, 0.75]},
                "work_surface": True,
            },
        ],
        "path": {
            "surface": "wall",
            "coverage": {
                "region": [[0.7, y0, 0.4], [0.7, y1, 0.4], [0.7, y1, 0.75], [0.7, y0, 0.75]],
                "direction": [0, 0, 1],
            },
        },
        "stations": {
            "area": [[-0.05, -0.5], [0.05, -0.5], [0.05, 0.5], [-0.05, 0.5]],
            "grid_m": 0.45,
            "yaw": 0.0,
            "setup_s": 300,
            **extra,
        },
    }


@pytest.fixture(scope="module")
def wall() -> Scene:
    return scene_from_dict(wall_doc())


@pytest.fixture(scope="module")
def placed(wall: Scene) -> PlaceResult:
    return place(wall)


@pytest.fixture(scope="module")
def covered(wall: Scene, placed: PlaceResult) -> CoverResult:
    return cover(wall, placement=placed)


def test_det6_and_the_manipulability_are_numpy_s(rng: np.random.Generator) -> None:
    for _ in range(20):
        A = rng.normal(size=(6, 6))
        assert det6_nb(A) == pytest.approx(np.linalg.det(A), rel=1e-9, abs=1e-12)
    robot = setup_robot(scene_from_dict(wall_doc()).robot).with_base_pose(np.eye(4))
    chain = (robot.Ts_parent_joint, robot.axes, robot.joint_of_link)
    work = (np.empty((4, 4)), np.empty((6, 6)), np.empty((4, 4)), np.zeros((4, 4)), np.empty((6, 3)), np.empty((6, 3)))  # fmt: skip
    for q in robot.random_configurations(10, rng):
        J = np.zeros((6, 6))  # the geometric Jacobian by central differences of the FK
        T0 = robot.fk(q)[-1]
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = 1e-6
            Tp, Tm = robot.fk(q + dq)[-1], robot.fk(q - dq)[-1]
            J[:3, j] = (Tp[:3, 3] - Tm[:3, 3]) / 2e-6
            J[3:, j] = tf.so3_log(Tp[:3, :3] @ Tm[:3, :3].T) / 2e-6
        assert manipulability_nb(chain, q, work) == pytest.approx(abs(np.linalg.det(J)), rel=1e-5)
        assert T0.shape == (4, 4)
        s = pose_score_nb(chain, q, robot.lower, robot.upper, 1.0, work)
        assert 0.0 <= s <= 1.0


@pytest.mark.slow  # an FCL query per reached pose: about a minute
def test_every_reached_pose_is_the_ik_s_and_clear_by_fcl(wall: Scene, placed: PlaceResult) -> None:
    """The study's solution for each reached target: the flange where the stream wants it
    (the nozzle at the standoff, within the tolerance of the normal) and FCL finds every
    link of the robot clear of the wall by the clearance (the kernel's decision)."""
    t, study, cand = placed.targets, placed.study, placed.candidates
    st = wall.stations
    assert st is not None
    checked = 0
    for c in range(len(cand)):
        robot = setup_robot(wall.robot).with_base_pose(cand.poses[c])
        for i in np.nonzero(study.code[c] == REACHED)[0][::2]:
            q = study.q[c, i].astype(np.float64)
            T = robot.fk(q)[-1] @ wall.robot.T_flange_nozzle
            d = (t.points[i] - T[:3, 3]) / wall.stream.length_m
            assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-5)  # at the standoff
            assert np.arccos(np.clip(-d @ t.normals[i], -1, 1)) <= st.angle_tol_rad + 1e-5
            assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
            assert _fcl_clearance(wall, cand.poses[c], q) >= st.clearance_m - 1e-6
            checked += 1
    assert checked > 20


def _fcl_clearance(scene: Scene, pose: np.ndarray, q: np.ndarray) -> float:
    """The smallest distance FCL (the exact check's twin) finds from any of the robot's
    shapes and the gun at ``q`` to any obstacle, the base at ``pose``."""
    import dataclasses

    scene = scene.replace(robot=dataclasses.replace(scene.robot, T_world_base=pose))
    prep = prepare(scene)
    z = np.zeros((1, 3))
    inp = Inputs(q=q[None], nozzle=z, spot=z, times=np.zeros(1), stop=0.0, painted=np.zeros(1, np.int64))  # fmt: skip
    b = bodies(prep, inp)
    fs = FclScene(prep, b)
    Ts = prep.robot.fk(q)
    return min(
        fs.distance(j, o, Ts[b.link[j]] @ b.T_link_shape[j], 0.0)
        for j in range(b.n_robot)
        for o in range(len(fs))
    )


def test_the_place_file_ranks_every_base_and_maps_them(wall: Scene, placed: PlaceResult) -> None:
    doc = json.loads(place_json_bytes(placed))
    assert doc["format"] == PLACE_FORMAT and doc["scene"] == wall.name
    assert doc["targets"]["count"] == len(placed.targets) == len(doc["targets"]["points"])
    fracs = [c["reach_frac"] for c in doc["candidates"]]
    assert fracs == sorted(fracs, reverse=True) and len(fracs) == len(placed.candidates) == 2
    for c in doc["candidates"]:
        assert np.asarray(c["base_pose"]).shape == (4, 4)
        assert len(c["reached"]) == len(c["pose_score"]) == len(c["reason"]) == len(placed.targets)
        assert c["reach_frac"] == pytest.approx(np.mean(c["reached"]))
        assert c["score"] == pytest.approx(np.mean(c["pose_score"]), abs=1e-5)
        assert all((s > 0) == r for s, r in zip(c["pose_score"], c["reached"]))
    hm = doc["heat_map"]
    assert hm["rows"] == len(hm["reach_frac"]) and hm["columns"] == len(hm["reach_frac"][0])
    assert max(v for row in hm["reach_frac"] for v in row if v is not None) == fracs[0]
    assert doc["reach_frac_union"] == 1.0 and doc["unreached"] == []
    assert doc["checks"] == 2 * len(placed.targets) and doc["ik_calls"] > 0
    assert place_figure_png(placed)[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_a_target_nobody_reaches_is_reported_by_region() -> None:
    # the region runs on to y = 1.6 m: its far end is out of every base's reach
    scene = scene_from_dict(wall_doc(y1=1.6))
    result = place(scene)
    far = result.targets.points[:, 1] > 1.2
    assert not result.reached[:, far].any()
    (region,) = [r for r in result.unreached if r["bounds"][1][1] > 1.5]
    assert region["targets"] >= far.sum() and region["patch"] == "the region"
    assert region["area_m2"] > 0.1 and region["reasons"] == {"out of reach": region["targets"]}
    assert region["bounds"][0][1] > 0.5  # it starts past what the bases reach
    job = cover(scene, placement=result)
    assert job.unreached == result.unreached or job.unreached[0]["bounds"][1][1] > 1.5
    st = job.coat.statistics  # still in the coat: uncovered, not dropped
    assert st["region_area_m2"] == pytest.approx(2.05 * 0.35, rel=1e-6)
    assert st["uncovered_m2"] > 0.25 * region["area_m2"]


def test_two_stations_blend_their_seam_within_tolerance(covered: CoverResult) -> None:
    """Each station alone lays too little film across the seam between them; together
    they lay the target's, within tolerance everywhere."""
    job = covered
    assert job.station_count == 2 and job.set_cover.lower_bound == 2 and job.set_cover.optimal
    assert job.collisions == 0 and all(p.trajectory.completed for p in job.stations)
    st = job.coat.statistics
    assert st["within_tolerance_frac"] >= 0.99 and st["cv"] < 0.05
    surface, spray, L = job.coat.surface, job.scene.spray, job.scene.stream.length_m
    alone = []
    for p in job.stations:
        t = p.trajectory
        s = samples(spray, L, job.scene.planner.dt_s, t.spot, t.nozzle, t.R_stream, t.R_planned, t.spray_on)  # fmt: skip
        alone.append(deposit(surface, spray, L, s) * 1e6)
    assert np.allclose(alone[0] + alone[1], job.coat.dry_m * 1e6)
    y = surface.vertices[:, 1]
    region = surface.in_region
    both = region & (alone[0] > 5.0) & (alone[1] > 5.0)  # where both stations lay film
    assert both.sum() > 200
    lo, hi = y[both].min(), y[both].max()
    seam = region & (y >= lo) & (y <= hi)
    target = spray.target_dry_um
    ok = lambda f: np.abs(f - target) <= spray.tolerance * target  # noqa: E731
    union = job.coat.dry_m * 1e6
    w = surface.weight
    assert w[seam] @ ok(union[seam]) / w[seam].sum() >= 0.99
    for f in alone:
        assert w[seam] @ ok(f[seam]) / w[seam].sum() < 0.6


@pytest.mark.slow
def test_the_cover_file_holds_a_complete_plan_per_station(covered: CoverResult) -> None:
    doc = json.loads(cover_json_bytes(covered))
    assert doc["format"] == COVER_FORMAT and doc["station_count"] == len(doc["stations"]) == 2
    assert doc["lower_bound_stations"] <= doc["station_count"]
    assert sorted(doc["order"]) == [0, 1] and len(doc["moves"]) == 1
    for s in doc["stations"]:
        plan = s["plan"]
        assert plan["format"] == PLAN_FORMAT
        assert np.asarray(s["base_pose"]).shape == (4, 4) == np.asarray(plan["base_pose"]).shape
        np.testing.assert_allclose(s["base_pose"], plan["base_pose"])
        T = len(plan["time"])
        assert np.asarray(plan["joints"]).shape == (T, 6) and len(plan["spray_on"]) == T
        assert plan["summary"]["collisions"] == [] and plan["summary"]["completed"]
        assert 0.0 <= plan["coat"]["within_tolerance_frac"] <= 1.0
    m = doc["coat"]["map"]
    assert len(m["points"]) == len(m["normals"]) == len(m["thickness_um"]) > 100
    assert doc["coat"]["within_tolerance_frac"] >= 0.99
    total = doc["cycle_time_s"] + doc["move_time_s"] + doc["setup_time_s"]
    assert doc["total_time_s"] == pytest.approx(total) and doc["setup_time_s"] == 600
    assert doc["m2_per_h"] == pytest.approx(doc["coat"]["region_area_m2"] / total * 3600)
    assert cover_figure_png(covered)[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_the_study_on_two_processes_is_the_same(wall: Scene, placed: PlaceResult) -> None:
    scene = scene_from_dict(wall_doc(grid_m=0.05))  # 40 bases: the pool gets work
    one, two = place(scene), place(scene, workers=2)
    np.testing.assert_array_equal(one.study.code, two.study.code)
    np.testing.assert_allclose(one.study.score, two.study.score)
    assert one.study.counts.tolist() == two.study.counts.tolist()
    assert two.workers == 2 and len(one.candidates) == 40


def test_the_reach_model_knows_the_arm(wall: Scene) -> None:
    assert wall.stations is not None
    model = reach_model(wall, SceneGeometry(wall), wall.stations)
    robot = setup_robot(wall.robot)
    assert IKSolver(robot).kind == "opw" and model.n_rolls == 4
    assert model.moving[-1] and not model.moving.all()  # the stream moves, the base stands
    assert model.w_max > 0 and model.reach > model.L
