"""``ff3d check`` and ``ff3d plan`` on scenes with point clouds: each cloud's report
printed, bad clouds refused with the engine's message (exit 2), ``scanned_soffit`` planned
as the engine plans it; a scene naming an uploaded scan (``@scans/...``) is found in the
scan store."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from app.main import main
from ff3d.data import SCAN_STORES_ENV, scene_file, scenes_dir

#: every test here is slow (the fast tier is `pytest -m "not slow"`)
pytestmark = pytest.mark.slow


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_check_prints_every_clouds_report(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, "check", "scanned_soffit")
    lines = out.splitlines()
    soffit = next(x for x in lines if x.startswith("cloud soffit"))
    flank = next(x for x in lines if x.startswith("cloud flank"))
    assert "(soffit.ply, PLY): 39,806 points read, 39,806 in the crop, 39,806 kept" in soffit
    assert "(flank.laz, LAS/LAZ): 38,014 points read, 37,893 in the crop, 37,893 kept" in flank
    for line in (soffit, flank):
        assert "spacing 7.4 mm" in line and "noise 2.5 mm" in line and "margin 14.9 mm" in line
        assert "box [" in line
    assert "work surface: a plane fitted within 2.5 mm RMS" in out
    assert not any(x.startswith("cloud ventilator") for x in lines)  # a CAD cylinder
    # the same path as the CAD scene, so the same reach verdict (and exit code)
    rc_cad, out_cad, _ = _run(capsys, "check", "coverage_ceiling")
    assert rc == rc_cad and "cloud " not in out_cad


def _scene(tmp_path: Path, file: str, **cloud: object) -> Path:
    """scanned_soffit beside its soffit scan, its flank scan replaced by ``file``."""
    (tmp_path / "scans").mkdir(exist_ok=True)
    soffit = tmp_path / "scans" / "soffit.ply"
    if not soffit.exists():
        soffit.write_bytes((scenes_dir() / "scans" / "soffit.ply").read_bytes())
    doc = yaml.safe_load(scene_file("scanned_soffit").read_text())
    doc["obstacles"][1]["cloud"] = {"file": file, **cloud}
    p = tmp_path / f"scene_{Path(file).stem}_{len(cloud)}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _wall(n: int = 100) -> np.ndarray:
    u, v = np.meshgrid(np.arange(n) * 0.005, np.arange(n) * 0.005)
    return np.column_stack([u.ravel(), np.full(u.size, 0.6), v.ravel() + 1.0])


@pytest.mark.parametrize("command", ["check", "plan"])
def test_bad_clouds_exit_2_with_the_engines_message(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = _wall()
    ply = trimesh.PointCloud(p).export(file_type="ply")
    (tmp_path / "wall.ply").write_bytes(ply)
    (tmp_path / "cut.ply").write_bytes(ply[: len(ply) // 2])
    nan = p.copy()
    nan[5] = np.nan
    (tmp_path / "nan.xyz").write_text(trimesh.PointCloud(nan).export(file_type="xyz"))
    (tmp_path / "notes.docx").write_bytes(b"x")
    cases = [
        (_scene(tmp_path, "wall.ply", scale=1000.0), "set scale: 0.001"),
        (_scene(tmp_path, "cut.ply"), "cut.ply: cannot read it as PLY"),
        (_scene(tmp_path, "nan.xyz"), "NaN or infinite coordinates (the first is point 5)"),
        (_scene(tmp_path, "notes.docx"), "unsupported scan format .docx"),
        (_scene(tmp_path, "../outside.ply"), "outside"),
    ]
    for path, msg in cases:
        rc, _, err = _run(capsys, command, str(path))
        assert rc == 2, err
        assert err.startswith("error: ") and "obstacles[1].cloud" in err and msg in err, err
        assert "Traceback" not in err


def test_plan_scanned_soffit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ff3d.pipeline.plan import plan
    from ff3d.scene import load_scene

    out_file = tmp_path / "plan.json"
    rc, out, _ = _run(capsys, "plan", "scanned_soffit", "--out", str(out_file))
    assert rc == 0
    summary = json.loads(out_file.read_text())["summary"]
    want = plan(load_scene(scene_file("scanned_soffit")), verify=True).summary()
    assert summary["steps"] == want["steps"] == 1807 and summary["completed"]
    assert summary["collisions"] == []
    assert summary["min_clearance_m"] == pytest.approx(want["min_clearance_m"], abs=1e-12)
    assert re.search(rf"\nmin clearance +{want['min_clearance_m']:.4f} m\n", out)  # the table


def test_a_scene_naming_an_uploaded_scan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The app's YAML export of a scene with an uploaded scan checks on the command line."""
    data = (scenes_dir() / "scans" / "soffit.ply").read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    state = tmp_path / "state"
    (state / "scans").mkdir(parents=True)
    (state / "scans" / f"{digest}.ply").write_bytes(data)
    doc = yaml.safe_load(scene_file("scanned_soffit").read_text())
    doc["obstacles"][0]["cloud"]["file"] = f"@scans/{digest}.ply"
    doc["obstacles"] = doc["obstacles"][:1] + doc["obstacles"][2:]  # no flank: no scans/ beside
    p = tmp_path / "exported.yaml"
    p.write_text(yaml.safe_dump(doc))
    monkeypatch.delenv(SCAN_STORES_ENV, raising=False)
    monkeypatch.setenv("FF3D_STATE", str(state))
    rc, out, err = _run(capsys, "check", str(p))
    assert rc in (0, 1), err
    assert "cloud soffit (" in out and "39,806 points read" in out
    monkeypatch.setenv("FF3D_STATE", str(tmp_path / "empty"))
    monkeypatch.delenv(SCAN_STORES_ENV, raising=False)
    rc, _, err = _run(capsys, "check", str(p))
    assert rc == 2 and "no such uploaded scan" in err and "obstacles[0].cloud.file" in err
