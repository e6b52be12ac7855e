"""A scene's robot section for any arm: a .urdf file beside the scene (package map,
confinement), an inline URDF with its meshes, the flange (tip), protected links derived
when ``fields`` is omitted, the start when ``home`` is; and the three shipped robots'
scenes planned end to end (collision-free by the exact check, fields off colliding)."""

from __future__ import annotations

import base64
import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from ff3d.data import robot_urdf, scene_file
from ff3d.errors import SceneError
from ff3d.kinematics.arm import limit_margin, protected_links, shape_points, start_configuration
from ff3d.kinematics.ik import IKSolver
from ff3d.kinematics.robot import load_robot
from ff3d.pipeline.plan import plan
from ff3d.planning.planner import prepare
from ff3d.scene import RobotSetup, load_scene, paper_fields, scene_from_dict, scene_to_dict
from ff3d.scene.robot_setup import PAPER_ROBOT, default_fields, setup_robot

FIXTURES = Path(__file__).resolve().parents[2] / "data" / "robots"
PKG = FIXTURES / "kr6r700sixx_support"


def _doc(robot: dict, **extra) -> dict:
    """A small wall job in the KR 6's reach."""
    return {
        "name": "t",
        "robot": robot,
        "stream": {"length_m": 0.2},
        "obstacles": [
            {
                "name": "wall",
                "box": {"size": [0.1, 2.0, 1.5]},
                "pose": {"xyz": [0.75, 0, 0.75]},
                "work_surface": True,
            },
        ],
        "path": {"surface": "wall", "waypoints": [[0.7, -0.1, 0.5], [0.7, 0.1, 0.5]]},
        **extra,
    }


@pytest.fixture
def site(tmp_path: Path) -> Path:
    """A job folder with the KUKA's ROS package inside it."""
    shutil.copytree(PKG, tmp_path / "robots" / "kr6r700sixx_support")
    return tmp_path


def test_a_urdf_file_beside_the_scene(site: Path) -> None:
    urdf = "robots/kr6r700sixx_support/urdf/kr6r700sixx.urdf"
    scene = scene_from_dict(_doc({"urdf": urdf}), source="job.yaml", base_dir=site)
    assert scene.robot.urdf.startswith("@") and scene.robot.urdf_file == urdf
    assert scene.robot.label == urdf
    robot = setup_robot(scene.robot)
    assert robot.n_joints == 6 and {s.kind for s in robot.collision} == {"mesh"}
    assert all(s.mesh_path.is_relative_to(site) for s in robot.collision)
    # written back as the scene file named it
    doc = scene_to_dict(scene)
    assert doc["robot"]["urdf"] == urdf and "home" not in doc["robot"]
    again = scene_from_dict(doc, source="job.yaml", base_dir=site)
    assert again.robot.urdf == scene.robot.urdf and again.fields == scene.fields


def test_a_package_map(site: Path) -> None:
    moved = site / "meshes_elsewhere"
    shutil.move(site / "robots" / "kr6r700sixx_support" / "meshes", moved / "meshes")
    robot = {"urdf": "robots/kr6r700sixx_support/urdf/kr6r700sixx.urdf"}
    with pytest.raises(
        SceneError,
        match=r"robot\.urdf: .*link 'base_link'.*package 'kr6r700sixx_support' not found",
    ):
        scene_from_dict(_doc(robot), base_dir=site)
    robot["packages"] = {"kr6r700sixx_support": "meshes_elsewhere"}
    scene = scene_from_dict(_doc(robot), base_dir=site)
    assert all(s.mesh_path.is_relative_to(moved) for s in setup_robot(scene.robot).collision)
    assert scene_to_dict(scene)["robot"]["packages"] == {"kr6r700sixx_support": "meshes_elsewhere"}
    robot["packages"] = {"kr6r700sixx_support": "../.."}
    with pytest.raises(SceneError, match=r"robot\.packages\.kr6r700sixx_support: .*outside"):
        scene_from_dict(_doc(robot), base_dir=site)


def test_robot_files_stay_inside_the_scene_folder(site: Path, tmp_path: Path) -> None:
    outside = tmp_path.parent / f"{tmp_path.name}_outside.urdf"
    outside.write_text(robot_urdf("kuka_kr6r700sixx").read_text())
    for name in (f"../{outside.name}", str(outside)):
        with pytest.raises(SceneError, match=r"robot\.urdf: URDF .*(outside|absolute)"):
            scene_from_dict(_doc({"urdf": name}), base_dir=site)
    # a URDF inside whose mesh points out of the folder
    evil = (
        robot_urdf("kuka_kr6r700sixx")
        .read_text()
        .replace(
            "</robot>",
            '<link name="x"><visual><geometry><mesh filename="file:///etc/hostname"/></geometry></visual></link>'
            '<joint name="xj" type="fixed"><parent link="base_link"/><child link="x"/></joint></robot>',
        )
    )
    (site / "evil.urdf").write_text(evil)
    with pytest.raises(
        SceneError, match=r"robot\.urdf: .*link 'x': mesh 'file:///etc/hostname'.*outside"
    ):
        scene_from_dict(_doc({"urdf": "evil.urdf"}), base_dir=site)


def test_robot_section_errors_name_the_field(site: Path) -> None:
    with pytest.raises(SceneError, match=r"robot\.urdf: robot 'nope'.*robots: .*ur10e"):
        scene_from_dict(_doc({"urdf": "nope"}), base_dir=site)
    with pytest.raises(SceneError, match=r"robot\.urdf: '@.*' is not a robot name"):
        scene_from_dict(_doc({"urdf": "@" + "0" * 64}), base_dir=site)
    with pytest.raises(SceneError, match=r"robot\.tip: .*no link 'flange9'"):
        scene_from_dict(_doc({"urdf": "kuka_kr6r700sixx", "tip": "flange9"}), base_dir=site)
    with pytest.raises(SceneError, match=r"robot\.packages: only for a \.urdf file"):
        scene_from_dict(_doc({"urdf": "kuka_kr6r700sixx", "packages": {"a": "b"}}), base_dir=site)
    five = robot_urdf("kuka_kr6r700sixx").read_text().replace('type="revolute"', 'type="fixed"', 1)
    (site / "five.urdf").write_text(five)
    with pytest.raises(SceneError, match=r"robot\.urdf: .*5 revolute joints .*an arm needs 6"):
        scene_from_dict(_doc({"urdf": "five.urdf"}), base_dir=site)


def test_an_inline_robot(site: Path) -> None:
    text = (PKG / "urdf" / "kr6r700sixx.urdf").read_text()
    meshes = {
        f"meshes/{p.name}": base64.b64encode(p.read_bytes()).decode()
        for p in (PKG / "meshes").glob("*.stl")
    }
    robot = {"urdf_text": text, "urdf_path": "urdf/kr6r700sixx.urdf", "meshes": meshes}
    scene = scene_from_dict(_doc(robot), source="request")
    assert scene.robot.inline is not None and scene.robot.label.endswith("(sent inline)")
    assert {s.kind for s in setup_robot(scene.robot).collision} == {"mesh"}
    doc = scene_to_dict(scene)
    assert doc["robot"]["meshes"] == meshes and doc["robot"]["urdf_text"] == text
    assert scene_from_dict(doc).robot.urdf == scene.robot.urdf
    with pytest.raises(SceneError, match=r"robot\.meshes\.meshes/link_1\.stl: not valid base64"):
        scene_from_dict(_doc({**robot, "meshes": {**meshes, "meshes/link_1.stl": "%%%"}}))
    with pytest.raises(SceneError, match=r"robot\.urdf_text: .*DTD or entities"):
        scene_from_dict(_doc({"urdf_text": '<!DOCTYPE r [<!ENTITY a "b">]><robot name="&a;"/>'}))
    with pytest.raises(SceneError, match=r"robot\.urdf: give either urdf .* or urdf_text"):
        scene_from_dict(_doc({**robot, "urdf": "ur10e"}))
    missing = dict(meshes)
    missing.pop("meshes/link_2.stl")
    with pytest.raises(SceneError, match=r"robot\.urdf_text: .*link 'link_2'"):
        scene_from_dict(_doc({**robot, "meshes": missing}))


# ---------------------------------------------------------------------------------------
# derived protected links and start


def test_fields_omitted_are_the_papers_on_the_denso_and_derived_elsewhere() -> None:
    assert PAPER_ROBOT == RobotSetup().urdf
    denso = scene_from_dict(_doc({"urdf": "denso_vs6556"}))
    assert denso.fields == paper_fields()
    kuka = scene_from_dict(_doc({"urdf": "kuka_kr6r700sixx"}))
    assert [(f.name, f.link, f.transfer) for f in kuka.fields] == [
        ("stream", "stream", "direct"),
        ("forearm", "link_4", "direct"),
        ("upper_arm", "link_2", "perpendicular"),
        ("elbow", "link_3", "direct"),
        ("wrist", "link_5", "direct"),
        ("flange", "link_6", "direct"),
    ]
    # the paper's force laws on the paper's links; the arm links' Kf on the others, each
    # with its own Kp and Er (tests/ff3d/kinematics/test_small_links.py)
    paper = {f.name: f for f in paper_fields()}
    for f in kuka.fields[:3]:
        assert (f.kf, f.kp, f.er) == (paper[f.name].kf, paper[f.name].kp, paper[f.name].er)
    assert all(f.kf == paper["forearm"].kf for f in kuka.fields[3:])
    assert kuka.fields[1].p2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)  # J4 at the elbow
    assert kuka.fields[2].p1 == pytest.approx((0.315, 0.0, 0.0), abs=1e-12)  # c2 to J3


def _world_foci(robot, field, q):
    T = robot.fk(q)[robot.link_index(field.link)]
    return (T[:3, :3] @ np.array(field.p1) + T[:3, 3], T[:3, :3] @ np.array(field.p2) + T[:3, 3])


def test_the_derivation_reproduces_the_denso_decision() -> None:
    robot = load_robot(robot_urdf("denso_vs6556"))
    derived = {d.name: d for d in protected_links(robot).links}
    paper = {f.name: f for f in paper_fields()}
    for q in robot.random_configurations(20, np.random.default_rng(3)):
        # the upper arm: the paper's foci exactly
        for a, b in zip(
            _world_foci(robot, derived["upper_arm"], q), _world_foci(robot, paper["upper_arm"], q)
        ):
            np.testing.assert_allclose(a, b, atol=1e-12)
        # the forearm: the same P2 and axis, P1 past the wrist centre, at least the
        # paper's 50 mm (it covers the J5 housing at every J5 angle, which 50 mm does not)
        (d1, d2), (p1, p2) = (
            _world_foci(robot, derived["forearm"], q),
            _world_foci(robot, paper["forearm"], q),
        )
        np.testing.assert_allclose(d2, p2, atol=1e-12)
        axis = (p1 - p2) / np.linalg.norm(p1 - p2)
        np.testing.assert_allclose((d1 - d2) / np.linalg.norm(d1 - d2), axis, atol=1e-12)
        assert np.linalg.norm(d1 - d2) >= np.linalg.norm(p1 - p2) - 1e-12


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["abb_irb4600_60_205", "kuka_kr6r700sixx", "ur10e", "denso_vs6556"]
)
def test_forearm_d_min_covers_the_wrist_housing(name: str) -> None:
    robot = load_robot(robot_urdf(name))
    derived = protected_links(robot)
    fore = derived.links[0]
    roll = robot.name != "ur10e"
    moved = [robot.joint_of_link[i] for i in range(robot.n_links)]
    housing = [i for i in range(robot.n_links) if (4 if roll else 3) <= _moved_by(moved, i) <= 4]
    for q in robot.random_configurations(30, np.random.default_rng(1)):
        P1, P2 = _world_foci(robot, fore, q)
        Ts = robot.fk(q)
        L = np.linalg.norm(P1 - P2)
        for s in robot.collision:
            if s.link in housing:
                pts = shape_points(s) @ Ts[s.link, :3, :3].T + Ts[s.link, :3, 3]
                cx = (np.linalg.norm(pts - P1, axis=1) + np.linalg.norm(pts - P2, axis=1)) / L
                assert cx.max() <= 1.1 + 2e-3, (name, robot.link_names[s.link], cx.max())
    assert not [w for w in derived.warnings if "does not cover" in w]


def _moved_by(joint_of_link: list[int], i: int) -> int:
    """The last joint before chain link i (its link moves with that joint)."""
    return max(j for j in joint_of_link[: i + 1])


def test_home_omitted_starts_with_the_most_margin() -> None:
    scene = load_scene(scene_file("kuka_kr6r700sixx_wall"))
    assert scene.robot.auto_home
    prep = prepare(scene)
    spot, R = prep.path.sample(0.0)
    T_nozzle = np.eye(4)
    T_nozzle[:3, :3], T_nozzle[:3, 3] = R, spot - scene.stream.length_m * R[:, 2]
    T_flange = T_nozzle @ np.linalg.inv(scene.robot.T_flange_nozzle)
    ik = IKSolver(prep.robot)
    sols = ik.solve_all(T_flange, wrap_near=0.5 * (prep.robot.lower + prep.robot.upper))
    best = max(limit_margin(prep.robot, q) for q in sols)
    assert len(sols) >= 2
    assert limit_margin(prep.robot, prep.robot.home) == pytest.approx(best, abs=1e-12)
    np.testing.assert_allclose(prep.robot.home, start_configuration(ik, T_flange), atol=1e-12)
    traj = plan(scene, prepared=prep)
    np.testing.assert_allclose(traj.joints[0], prep.robot.home, atol=1e-9)
    # a scene that gives home starts nearest to it
    given = scene.replace(
        robot=dataclasses.replace(scene.robot, home=tuple(sols[0]), auto_home=False)
    )
    np.testing.assert_allclose(plan(given).joints[0], sols[0], atol=1e-9)


# ---------------------------------------------------------------------------------------
# the shipped robots' scenes, end to end


@pytest.mark.slow
@pytest.mark.parametrize(
    "name, kind",
    [("abb_irb4600_wall", "opw"), ("kuka_kr6r700sixx_wall", "opw"), ("ur10e_wall", "numeric")],
)
def test_robot_scene_plans_collision_free(name: str, kind: str) -> None:
    scene = load_scene(scene_file(name))
    assert scene.robot.auto_home and scene.fields == default_fields(scene.robot)
    prep = prepare(scene)
    assert prep.ik.kind == kind
    traj = plan(scene, prepared=prep, verify=True)
    v = traj.verification
    assert traj.completed and traj.n_steps == traj.planned_steps
    assert v.collisions == [] and v.min_clearance_m > 0.01
    assert v.joint_limit_violations == []
    speed = traj.spot_speed()
    np.testing.assert_allclose(speed, scene.planner.speed_mps, rtol=1e-9)
    assert traj.spot_path_error().max() < 1e-9
    assert np.all(traj.joints >= prep.robot.lower - 1e-12) and np.all(
        traj.joints <= prep.robot.upper + 1e-12
    )
    # the flange holds the nozzle where the stream says, at every step
    Ts = prep.robot.fk(traj.joints)[:, -1] @ scene.robot.T_flange_nozzle
    np.testing.assert_allclose(Ts[:, :3, 3], traj.nozzle, atol=1e-6)
    off = scene.replace(planner=dataclasses.replace(scene.planner, fields=False))
    off_v = plan(off, verify=True).verification
    assert off_v.collisions and off_v.min_clearance_m < -0.01
    assert math.isfinite(v.min_clearance_m)
