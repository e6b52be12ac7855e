"""Remedies (ff3d.pipeline.remedies): the reported failure of an arm ff3d had never seen
reproduced with the three protected links derived before, and gone with the wrist's,
flange's and tool's fields; a scene that collides as written planned with the first
remedy that the exact check finds safe, and said so; a scene no remedy can save returned
as it is, NOT SAFE first among its warnings; ``ff3d plan`` prints them."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from app.main import main
from ff3d.pipeline.plan import plan
from ff3d.pipeline.remedies import SPRING_FACTOR, remedies
from ff3d.planning.planner import prepare
from ff3d.scene import load_scene

DATA = Path(__file__).resolve().parents[2] / "data"
FIXTURE = DATA / "abb_j6_offset_wall.yaml"
#: The Fanuc M-10iA on its zoo wall: link_3 touches the ledge at steps 24-25 as written.
M10IA = DATA / "zoo" / "fanuc_m10ia_wall.yaml"


@pytest.mark.slow
def test_the_reported_failure_and_the_wrists_fields() -> None:
    scene = load_scene(FIXTURE)
    # (its gun turns on the flange with no offset: no tool body, no tool field)
    assert [f.name for f in scene.fields] == [
        "stream", "forearm", "upper_arm", "elbow", "wrist", "flange",
    ]  # fmt: skip
    before = plan(scene.replace(fields=scene.fields[:3]), verify=True)  # the three of old
    v = before.verification
    assert v is not None and before.completed
    bodies = {c["body"] for c in v.collisions}
    assert {"link_4", "link_5"} <= bodies and int(np.sum(v.colliding)) > 100
    now = plan(scene, verify=True)
    assert now.completed and now.verification is not None and now.verification.ok
    assert now.verification.min_clearance_m is not None and now.verification.min_clearance_m > 0


@pytest.mark.slow
def test_the_first_safe_remedy_is_taken_and_said() -> None:
    scene = load_scene(M10IA)
    own = plan(scene, verify=True)
    assert own.verification is not None and own.verification.collisions
    traj = plan(scene, verify=True, remedies=True)
    rec = traj.extra["remedies"]
    assert [a["remedy"] for a in rec["tried"]] == [
        "none", "damped", "stiffer_spring", "damped_stiffer_spring",
    ]  # fmt: skip
    assert rec["needed"] and rec["safe"] and rec["chosen"] == "damped_stiffer_spring"
    assert rec["tried"][0]["colliding_steps"] == int(np.sum(own.verification.colliding)) > 0
    assert all(a["colliding_steps"] > 0 or not a["completed"] for a in rec["tried"][:3])
    # the plan returned is the remedy's, planned from the changed scene, and it is safe
    assert traj.scene.planner.moment_mode == "damped"
    assert traj.scene.planner.ksp == pytest.approx(SPRING_FACTOR * scene.planner.ksp)
    assert rec["changes"] == {
        "planner.moment_mode": "damped",
        "planner.ksp": traj.scene.planner.ksp,
    }
    assert traj.completed and traj.verification is not None and traj.verification.ok
    warnings = traj.summary()["warnings"]
    assert any("planned with the remedy 'damped_stiffer_spring'" in w for w in warnings)
    assert not any(w.startswith("NOT SAFE") for w in warnings)


def _in_a_pillar(folder: Path) -> Path:
    """The M-10iA's wall scene in ``folder`` (its package beside it), the robot's base
    inside a pillar: every plan of it collides."""
    doc = yaml.safe_load(M10IA.read_text())
    doc["obstacles"].append({"name": "pillar", "box": {"size": [0.6, 0.6, 0.3]}})
    shutil.copytree(M10IA.parent / "fanuc_m10ia", folder / "fanuc_m10ia")
    out = folder / "pillar.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


@pytest.mark.slow
def test_no_remedy_saves_a_robot_standing_in_a_pillar(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _in_a_pillar(tmp_path)
    scene = load_scene(path)
    n_remedies = len(list(remedies(scene, prepare(scene))))
    traj = plan(scene, verify=True, remedies=True)
    rec = traj.extra["remedies"]
    assert rec["needed"] and not rec["safe"] and rec["chosen"] is None
    assert len(rec["tried"]) == 1 + n_remedies >= 8
    assert all(a["colliding_steps"] > 0 for a in rec["tried"])
    # the scene's own plan comes back, NOT SAFE first
    own = plan(scene, verify=True)
    np.testing.assert_array_equal(traj.joints, own.joints)
    warnings = traj.summary()["warnings"]
    not_safe = [w for w in warnings if w.startswith("NOT SAFE")]
    assert not_safe[0].startswith("NOT SAFE: no remedy gave a collision-free plan")
    assert any("pillar" in w for w in not_safe[1:])
    # ff3d plan prints them; --no-remedies plans the scene as written and only reports
    assert main(["plan", str(path), "--no-remedies"]) == 0
    err = capsys.readouterr().err
    assert "NOT SAFE" in err and "pillar" in err and "no remedy" not in err
