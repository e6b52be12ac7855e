"""The inside corners of a girder's bay, covered from one station: one bay of the shipped
girder (its web between two stiffeners and under its flanges, 0.6 m deep), the real
planner, coat-speed plan and exact check.

Before the edge passes under the flanges the film within 2 cm of a flange was 53 to 72
µm (0 to 4 % of it within 100 µm ± 20 %); before a piece's first step was asked only to
touch nothing, a stiffener's side lost its pass along the web (16 µm there)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from ff3d.scene import scene_from_dict
from ff3d.stations.cover import CoverResult, _vertex_targets, cover

ROOT = Path(__file__).resolve().parents[3]
Z0, Z1 = 0.93, 1.53  # the web between the flanges
X_SIDE = (0.1075, 0.8925)  # the stiffeners' sides facing the bay
TARGET, TOL = 100.0, 0.2


def _girder_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bay_girder", ROOT / "scenes" / "make_girder_bay.py")  # fmt: skip
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def bay_doc(folder: Path) -> dict[str, Any]:
    """The shipped girder's scene cut to one bay 0.77 m wide (stiffeners at x = 0.1 and
    0.9 m), its base fixed in front of the bay's middle."""
    mod: Any = _girder_module()
    mod.LENGTH, mod.STIFF_X, mod.WEB_Z0, mod.WEB_Z1 = 1.0, (0.1, 0.9), Z0, Z1
    (folder / "bay_web.stl").write_bytes(mod.stl_bytes())
    flange = lambda name, z: {"name": name, "box": {"size": [1.0, 0.40, 0.03]}, "pose": {"xyz": [0.5, 0.0, z]}}  # noqa: E731  # fmt: skip
    return {
        "name": "girder_one_bay",
        "robot": {
            "urdf": "abb_irb4600_60_205",
            "base": {"xyz": [0.5, 1.4, 0.0], "rpy": [0, 0, -math.pi / 2]},
            "tool": {"xyz": [0.0, 0.0, 0.15], "rpy": [0, math.pi / 4, 0]},
        },
        "stream": {"length_m": 0.30, "spot_margin_m": 0.02},
        "planner": {
            "speed_mps": 0.10,
            "dt_s": 0.05,
            "km": 2.0,
            "ksp": 2.0,
            "moment_mode": "switch",
            "fields": True,
            "coat_speed": True,
            "coat_speed_min": 0.4,
            "coat_speed_max": 2.0,
        },
        "spray": {
            "model": "beta",
            "width_m": 0.10,
            "beta": 2.5,
            "flow_lpm": 0.1086,
            "solids": 0.5,
            "transfer_efficiency": 0.6,
            "target_dry_um": TARGET,
            "tolerance": TOL,
        },
        "obstacles": [
            {"name": "web", "mesh": {"file": "bay_web.stl"}, "work_surface": True},
            flange("top_flange", Z1 + 0.015),
            flange("bottom_flange", Z0 - 0.015),
        ],
        "path": {
            "surface": "web",
            "coverage": {
                "faces_facing": {"normal": [0, 1, 0], "max_angle_deg": 95},
                "direction": [0, 0, 1],
            },
        },
        "stations": {
            "area": [[0.4, 1.3], [0.6, 1.3], [0.6, 1.5], [0.4, 1.5]],
            "z": 0.0,
            "yaw": -math.pi / 2,
            "grid_m": 0.25,
            "angle_tol_rad": 0.35,
            "target_spacing_m": 0.1,
        },
    }


@pytest.fixture(scope="module")
def bay(tmp_path_factory: pytest.TempPathFactory) -> CoverResult:
    folder = tmp_path_factory.mktemp("bay")
    return cover(scene_from_dict(bay_doc(folder), base_dir=folder))


def _share(job: CoverResult) -> tuple[np.ndarray, ...]:
    """The station's share of the map: vertices, normals, film (µm), area weights."""
    s = job.coat.surface
    vt = _vertex_targets(job.placement.targets, s)
    mine = (vt >= 0) & (job.share.target_station[np.maximum(vt, 0)] == 0) & s.in_region
    return s.vertices[mine], s.normals[mine], job.coat.dry_m[mine] * 1e6, s.weight[mine]


def _within(t: np.ndarray, w: np.ndarray) -> float:
    return float(np.sum(w * (np.abs(t - TARGET) <= TOL * TARGET)) / np.sum(w))


@pytest.mark.slow
def test_one_station_coats_a_bay_into_its_inside_corners(bay: CoverResult) -> None:
    assert bay.station_count == 1 and bay.collisions == 0
    V, N, t, w = _share(bay)
    front = (N[:, 1] > 0.9) & (V[:, 1] < 0.05) & (V[:, 0] > X_SIDE[0]) & (V[:, 0] < X_SIDE[1])
    to_flange = np.minimum(V[:, 2] - Z0, Z1 - V[:, 2])
    corner = front & (to_flange < 0.02)  # the web's 2 cm under each flange
    assert corner.sum() > 100
    assert _within(t[corner], w[corner]) >= 0.8
    assert np.average(t[corner], weights=w[corner]) >= 90.0
    # a stiffener's side the station paints (the study gives it the roll most of its
    # targets have IK at): its 2 cm along the web get the film of its pass there
    painted = [x for x in X_SIDE if np.any((np.abs(V[:, 0] - x) < 1e-3) & (np.abs(N[:, 0]) > 0.9))]
    assert painted
    for x in painted:
        side = (np.abs(V[:, 0] - x) < 1e-3) & (np.abs(N[:, 0]) > 0.9) & (to_flange > 0.05)
        along_web = side & (V[:, 1] - 0.008 < 0.02)
        assert along_web.sum() > 20
        assert np.average(t[along_web], weights=w[along_web]) >= 60.0  # 16 µm without it
    bay_and_sides = front | ((np.abs(N[:, 0]) > 0.9) & np.isin(np.round(V[:, 0], 4), np.round(X_SIDE, 4)))  # fmt: skip
    assert _within(t[bay_and_sides], w[bay_and_sides]) >= 0.95
