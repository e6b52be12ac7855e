"""The robot zoo (tests/data/zoo/, slow): public 6-axis ROS description packages that
ff3d does not ship, each on a wall serpentine and a ceiling raster within its reach,
planned as ``ff3d plan`` plans (the remedies on) and exactly checked: every plan
completes with no collision and no joint beyond its limits or its speed. The packages
are as their repositories hold them (the xacro expanded, the visual meshes left out, the
collision meshes decimated where zoo.json says so)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh

from ff3d.pipeline.plan import plan
from ff3d.planning.planner import prepare
from ff3d.planning.reach import check_reach
from ff3d.scene import load_scene

ZOO = Path(__file__).resolve().parents[2] / "data" / "zoo"
RECORD = json.loads((ZOO / "zoo.json").read_text())
#: Arms whose URDF is of the OPW class (the closed form); the rest get the numeric IK.
NUMERIC = {"ur3e", "ur5e", "ur10e"}


def test_the_zoo_holds_ten_robots_ff3d_does_not_ship() -> None:
    from ff3d.data import list_robots

    others = set(RECORD) - set(list_robots())
    assert len(others) >= 10, sorted(others)
    for maker in ("abb_", "kuka_", "fanuc_", "motoman_", "staubli_", "ur"):
        assert any(name.startswith(maker) for name in others), maker


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(RECORD))
def test_each_package_is_as_its_record_says(name: str) -> None:
    rec = RECORD[name]
    folder = ZOO / name
    assert (folder / rec["licence_file"]).is_file()
    assert (folder / "urdf" / f"{name}.urdf").is_file()
    assert not list(folder.rglob("visual/*")), "the visual meshes are left out"
    for path, faces in rec["meshes"].items():
        mesh = trimesh.load(folder / path, force="mesh")
        assert len(mesh.faces) == faces["kept_faces"] <= faces["faces"], path


@pytest.mark.slow
@pytest.mark.parametrize("job", ["wall", "ceiling"])
@pytest.mark.parametrize("name", sorted(RECORD))
def test_each_robot_plans_its_jobs_collision_free(name: str, job: str) -> None:
    scene = load_scene(ZOO / f"{name}_{job}.yaml")
    prep = prepare(scene)
    assert prep.ik.kind == ("numeric" if name in NUMERIC else "opw"), prep.ik.describe()
    assert check_reach(prep).ok  # the job is within reach
    traj = plan(scene, prepared=prep, verify=True, remedies=True)
    s = traj.summary()
    v = traj.verification
    assert v is not None
    rem = s["remedies"]
    assert traj.completed, (s["warnings"], rem)
    assert v.ok and not s["collisions"], (s["warnings"], rem)
    assert v.min_clearance_m is not None and v.min_clearance_m > 0.0
    assert rem["safe"] and (rem["chosen"] is not None) == rem["needed"]
    # what it says: the visual meshes missing, always; the remedy when one was needed
    assert any("visual meshes" in w for w in s["warnings"])
    assert not any(w.startswith("NOT SAFE") for w in s["warnings"])
    if rem["needed"]:
        assert any(rem["chosen"] in w for w in s["warnings"])
