"""``ff3d place`` and ``ff3d cover`` in process: their files and figures written and read
back, the table, and the refusals (no stations section, a bad stations key, bad
``--workers``) with exit code 2; a timed job's station exported as a KUKA program that
reads back as that station's verified trajectory."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from app.main import main
from ff3d.timing.result import TimedTrajectory
from tests.ff3d.export.parsers import parse_krl
from tests.ff3d.stations.test_reach_place_cover import wall_doc

PNG = b"\x89PNG\r\n\x1a\n"


def _write(tmp_path: Path, doc: dict[str, Any]) -> str:
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(p)


def _rows(text: str) -> dict[str, str]:
    """The table's rows: label -> value (an indented line, two spaces or more between)."""
    pairs = (re.split(r"\s{2,}", line.strip(), maxsplit=1) for line in text.splitlines())
    return {p[0]: p[1] for p in pairs if len(p) == 2}


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.slow
def test_place_writes_the_study_and_its_heat_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    scene, out, png = _write(tmp_path, wall_doc()), tmp_path / "p.json", tmp_path / "p.png"
    rc, text, err = _run(capsys, "place", scene, "--out", str(out), "--figure", str(png))
    assert rc == 0, err
    doc = json.loads(out.read_text())
    assert doc["format"] == "ff3d-place/1" and doc["scene"] == "two_station_wall"
    rows = _rows(text)
    assert rows["candidate bases"] == str(len(doc["candidates"]))
    assert rows["target points"] == str(doc["targets"]["count"])
    assert rows["best base reach_frac"] == f"{doc['candidates'][0]['reach_frac']:.3g}"
    assert rows["reached by some base"] == f"{doc['reach_frac_union']:.3g}"
    assert rows["checks/s"].startswith(f"{doc['checks_per_s']:.3g} ({doc['checks']} in")
    assert png.read_bytes()[:8] == PNG
    assert "candidate bases" in err  # the progress, on stderr


@pytest.mark.slow
def test_cover_writes_the_job_and_prints_count_bound_and_coat(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    scene, out, png = _write(tmp_path, wall_doc()), tmp_path / "c.json", tmp_path / "c.png"
    rc, text, err = _run(capsys, "cover", scene, "--out", str(out), "--figure", str(png), "--quiet", "--timed")  # fmt: skip
    assert rc == 0, err
    assert err == ""
    doc = json.loads(out.read_text())
    assert doc["format"] == "ff3d-cover/1" and doc["station_count"] == 2
    rows = _rows(text)
    assert rows["stations"] == f"2 ({doc['set_cover']['method']})"
    assert rows["LP bound"] == f"{doc['lp_bound']:.2f} (at least {doc['lower_bound_stations']})"
    assert rows["within tolerance"] == f"{doc['coat']['within_tolerance_frac']:.1%}"
    assert rows["collisions"] == str(doc["collisions"]) == "0"
    assert rows["total time"] == f"{doc['total_time_s']:.0f} s"
    assert rows["area rate"] == f"{doc['m2_per_h']:.2f} m2/h"
    assert png.read_bytes()[:8] == PNG
    timed = [TimedTrajectory.from_dict(st["plan"]["timed"]) for st in doc["stations"]]
    assert rows["timed cycles"] == ", ".join(f"{t.duration_s:.1f}" for t in timed) + " s (timed paths checked clear)"  # fmt: skip
    assert all(st["plan"]["timed"]["verification"]["ok"] for st in doc["stations"])
    # station 1's plan as a KUKA program: its targets are station 1's timed samples, in
    # order from the first to the last (not station 0's: the two stand 0.45 m apart)
    rc, text, err = _run(capsys, "export", str(out), "--station", "1", "--format", "krl", "--out", str(tmp_path / "s1"))  # fmt: skip
    assert rc == 0, err
    prog = parse_krl((tmp_path / "s1.src").read_text(), (tmp_path / "s1.dat").read_text())
    q = np.deg2rad(prog.targets)
    mine, other = timed[1].joints, timed[0].joints
    nearest = np.array([np.abs(mine - t).max(axis=1).min() for t in q])
    assert nearest.max() < 1e-5  # written to 1e-4 deg
    assert np.allclose(q[0], mine[0], atol=1e-5) and np.allclose(q[-1], mine[-1], atol=1e-5)
    assert np.abs(other - q[len(q) // 2]).max(axis=1).min() > 1e-3
    assert f"{timed[1].duration_s:.2f} s" in text
    assert prog.name == "ff3d_two_station_wall_s1"  # each station's program its own name
    # a job's file without a station, and a station it does not have, are named
    rc, _, err = _run(capsys, "export", str(out), "--format", "krl", "--out", str(tmp_path / "x"))
    assert rc == 2 and "the job has 2 stations: choose one (station 0..1)" in err
    rc, _, err = _run(capsys, "export", str(out), "--station", "2", "--format", "krl", "--out", str(tmp_path / "x"))  # fmt: skip
    assert rc == 2 and "no station 2: the job has 2 (0..1)" in err and "Traceback" not in err


def test_a_scene_without_stations_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    doc = wall_doc()
    del doc["stations"]
    out = tmp_path / "p.json"
    rc, _, err = _run(capsys, "place", _write(tmp_path, doc), "--out", str(out))
    assert rc == 2 and "stations" in err and "no stations section" in err
    assert "Traceback" not in err and not out.exists()


def test_a_bad_stations_key_and_bad_workers_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    rc, _, err = _run(capsys, "cover", _write(tmp_path, wall_doc(grid_m=-1)), "--out", "x.json")
    assert rc == 2 and "stations.grid_m" in err
    rc, _, err = _run(capsys, "place", "girder_bay", "--out", "x.json", "--workers", "0")
    assert rc == 2 and "workers must be in 1.." in err
    rc, _, err = _run(capsys, "place", "girder_bay")  # no --out
    assert rc == 2 and "--out" in err
