"""Paths: constant speed exactly on the polyline, corners, curved surfaces, orientations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ff3d.errors import SceneError
from ff3d.planning.path import build_path, frame_from_direction
from ff3d.scene import SceneGeometry, scene_from_dict

V, DT = 0.03, 0.1


def _scene(waypoints, surface="ceiling", **path):
    return scene_from_dict(
        {
            "name": "p",
            "obstacles": [
                {
                    "name": "ceiling",
                    "box": {"size": [3, 3, 0.2]},
                    "pose": {"xyz": [0, 0, 3.1]},
                    "work_surface": True,
                },
                {
                    "name": "duct",
                    "cylinder": {"radius": 0.25, "length": 2.0, "sections": 128},
                    "pose": {"xyz": [0, 0, 2.0], "rpy": [0, math.pi / 2, 0]},
                    "work_surface": True,
                },
            ],
            "path": {"surface": surface, "waypoints": waypoints, **path},
        }
    )


def test_constant_speed_exactly_on_the_polyline_around_corners() -> None:
    wps = [[0.0, 0.0, 3.0], [0.4013, 0.0, 3.0], [0.4013, 0.2507, 3.0], [0.1, 0.3, 3.0]]
    scene = _scene(wps)
    path = build_path(scene.path, SceneGeometry(scene))
    s, spots, R = path.steps(V, DT)
    assert path.length_m == pytest.approx(0.4013 + 0.2507 + math.hypot(0.3013, 0.0493))
    assert len(s) == math.floor(path.length_m / (V * DT)) + 1
    # independent check: project every spot back onto the polyline
    s_proj, dist = path.project(spots)
    assert dist.max() <= 1e-12
    np.testing.assert_allclose(
        np.diff(s_proj), V * DT, atol=1e-12
    )  # the remainder is carried around corners
    # the step that crosses the first corner is shorter as a chord, not along the path
    k = int(np.searchsorted(s, 0.4013))
    chord = np.linalg.norm(spots[k] - spots[k - 1])
    assert chord < V * DT - 1e-4
    # planned stream direction: into the ceiling, +z; roll reference x kept
    np.testing.assert_allclose(R[:, :, 2], np.tile([0, 0, 1.0], (len(s), 1)), atol=1e-12)
    np.testing.assert_allclose(R[:, :, 0], np.tile([1.0, 0, 0], (len(s), 1)), atol=1e-12)


def test_follow_surface_on_a_cylinder() -> None:
    # half way round the underside of a duct along x (radius 0.25, axis at z = 2)
    a, b = -0.9, 0.9  # angles from straight down, rad
    wps = [
        [0.1, 0.25 * math.sin(a), 2 - 0.25 * math.cos(a)],
        [0.3, 0.25 * math.sin(b), 2 - 0.25 * math.cos(b)],
    ]
    scene = _scene(wps, surface="duct", follow_surface=True, spacing_m=0.005)
    path = build_path(scene.path, SceneGeometry(scene))
    rho = np.hypot(path.points[:, 1], path.points[:, 2] - 2.0)
    sagitta = 0.25 * (1 - math.cos(math.pi / 128))
    assert (
        rho.min() >= 0.25 - sagitta - 1e-9 and rho.max() <= 0.25 + 1e-9
    )  # on the (tessellated) surface
    # the chord's points projected radially onto the true cylinder, integrated densely
    t = np.linspace(0, 1, 200_001)[:, None]
    chord = np.array(wps[0]) + t * (np.array(wps[1]) - np.array(wps[0]))
    off = chord - [0, 0, 2.0]
    off[:, 0] = 0
    curve = chord - off + 0.25 * off / np.linalg.norm(off, axis=1, keepdims=True)
    expected = np.linalg.norm(np.diff(curve, axis=0), axis=1).sum()
    assert path.length_m == pytest.approx(expected, rel=1e-3)
    _, spots, R = path.steps(V, DT)
    # planned direction: into the duct, along the (smooth) radial normal
    radial = np.stack([0 * spots[:, 0], spots[:, 1], spots[:, 2] - 2.0], axis=1)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    cosang = np.einsum("ij,ij->i", R[:, :, 2], -radial)
    assert np.degrees(np.arccos(np.clip(cosang, -1, 1))).max() < 1.5
    # and it turns smoothly
    turn = np.linalg.norm(np.diff(R[:, :, 2], axis=0), axis=1)
    assert turn.max() < 0.02


def test_direction_override_and_slerp() -> None:
    tilt = [0.0, math.sin(0.3), math.cos(0.3)]
    scene = _scene([[0.0, 0.0, 3.0], {"point": [0.3, 0.0, 3.0], "direction": tilt}])
    path = build_path(scene.path, SceneGeometry(scene))
    _, _, R = path.steps(V, DT)
    np.testing.assert_allclose(R[0, :, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R[-1, :, 2], tilt, atol=1e-12)
    ang = np.arccos(np.clip(R[:, 2, 2], -1, 1))
    assert np.all(np.diff(ang) > 0)


def test_waypoints_off_the_surface() -> None:
    scene = _scene([[0.0, 0.0, 3.001], [0.3, 0.0, 3.0]])
    path = build_path(scene.path, SceneGeometry(scene))
    assert path.points[0][2] == pytest.approx(3.0, abs=1e-12)  # snapped (within 2 mm)
    scene = _scene([[0.0, 0.0, 2.9], [0.3, 0.0, 3.0]])
    with pytest.raises(
        SceneError, match=r"path\.waypoints\[0\]: 0\.1000 m from work surface 'ceiling'"
    ):
        build_path(scene.path, SceneGeometry(scene))


def test_frame_from_direction_is_a_rotation() -> None:
    for d in ([0, 0, 1], [1, 0, 0], [0.3, -0.2, 0.9]):
        R = frame_from_direction(d)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(R[:, 2], np.array(d) / np.linalg.norm(d), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.slow
def test_projection_matches_a_point_by_point_search() -> None:
    """``project`` (blocks of points against every segment) equals a plain nearest-point
    search per point and per segment, for points on, off and beyond a dense polyline."""
    duct = _scene([[-0.5, 0.0, 2.25], [0.0, 0.25, 2.0]], surface="duct", follow_surface=True)
    assert duct.path is not None
    path = build_path(duct.path, SceneGeometry(duct))
    assert len(path.points) > 20  # a dense polyline along the duct
    rng = np.random.default_rng(3)
    s = rng.uniform(-0.05, path.length_m + 0.05, 300)
    P = path.sample(s)[0] + rng.normal(0.0, 0.03, (300, 3))
    got_s, got_d = path.project(P)
    a, b = path.points[:-1], path.points[1:]
    for k, p in enumerate(P):
        best = (math.inf, 0.0)
        for j in range(len(a)):
            ab = b[j] - a[j]
            t = min(1.0, max(0.0, float(np.dot(p - a[j], ab) / np.dot(ab, ab))))
            d = float(np.linalg.norm(a[j] + t * ab - p))
            if d < best[0]:
                best = (d, float(path.s[j] + t * np.linalg.norm(ab)))
        assert got_d[k] == pytest.approx(best[0], abs=1e-12)
        assert got_s[k] == pytest.approx(best[1], abs=1e-9)
