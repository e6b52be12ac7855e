"""Clouds as obstacles: the compiled KD-tree min-Cx search against brute force over every
point (alone and mixed with meshes), the first-order value against the true minimum over
each ball, and the margin rule: a scanned plane's cloud, inflated by its margin, is never
nearer a body than the plane itself is, in the compiled check and in the FCL twin alike."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
import trimesh

from ff3d.geometry.bvh import MeshBVH, ObstacleSet, triangles_min_focal_sum
from ff3d.geometry.cloud import CloudIndex, cloud_margin, points_min_focal_sum
from ff3d.geometry.cloud_distance import cloud_body_dist_nb
from ff3d.geometry.distance import BOX, CAPSULE, CYLINDER, MESH, SPHERE, STACK_DEPTH
from ff3d.verification.fcl_cloud import CloudTwin


def _plane_scan(
    rng: np.random.Generator, spacing: float, noise: float, size: float = 1.0
) -> np.ndarray:
    """A scan of the plane z = 0 over [0, size]^2: a jittered grid, Gaussian noise."""
    u = np.arange(0.0, size + 1e-9, spacing)
    U, V = np.meshgrid(u, u)
    p = np.column_stack([U.ravel(), V.ravel(), np.zeros(U.size)])
    p[:, :2] += rng.uniform(-0.2 * spacing, 0.2 * spacing, (len(p), 2))
    return p + rng.normal(0.0, noise, p.shape)


def _pose(rng: np.random.Generator, at: np.ndarray) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])  # fmt: skip
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, at
    return T


@pytest.mark.slow
def test_the_search_is_brute_force_over_every_point_and_triangle() -> None:
    rng = np.random.default_rng(3)
    cloud = _plane_scan(rng, 0.01, 0.002)
    index = CloudIndex.build(cloud, 0.012)
    box = trimesh.creation.box(extents=[0.3, 0.2, 0.4])
    T_box, T_cloud = _pose(rng, np.array([0.5, 0.5, 0.4])), _pose(rng, np.array([-0.2, 0.1, 0.0]))
    obs = ObstacleSet.from_bvhs(["box", "scan"], [MeshBVH.build(box.vertices, box.faces), index],
                                np.stack([T_box, T_cloud]))  # fmt: skip
    world = cloud @ T_cloud[:3, :3].T + T_cloud[:3, 3]
    for _ in range(400):
        A = rng.uniform(-1.0, 1.5, 3)
        B = A + rng.normal(size=3) * rng.uniform(0.05, 0.6)
        val, p, o, face = obs.query(A, B)
        vc, pc = points_min_focal_sum(world, 0.012, A, B)
        vm, _ = triangles_min_focal_sum(obs.world_triangles(0), A, B)
        assert val == pytest.approx(min(vc.min(), vm.min()), abs=1e-12)
        if vc.min() < vm.min() and np.sort(vc)[1] > vc.min() + 1e-12:
            assert o == 1 and face == int(np.argmin(vc))
            np.testing.assert_allclose(p, pc[face], atol=1e-12)
    # the hint (the last step's best) does not change the answer
    only = obs.with_active([False, True])
    A, B = np.array([0.3, 0.4, 0.3]), np.array([0.35, 0.45, 0.05])
    from ff3d.geometry.focal import min_focal_sum_nb

    pt = np.empty(3)
    v0, o0, e0 = min_focal_sum_nb(A, B, only.kernel_args(), -1, -1, only.scratch(), pt)
    v1, o1, e1 = min_focal_sum_nb(A, B, only.kernel_args(), 1, -2 - 17, only.scratch(), pt)
    assert (v0, o0, e0) == (v1, o1, e1) and e0 <= -2


def test_a_point_value_bounds_the_ball_from_below_to_first_order() -> None:
    """Over a ball of radius m about c the focal sum's true minimum (dense sampling of the
    sphere) is never below the value, and exceeds it by at most O(m^2 / distance)."""
    rng = np.random.default_rng(5)
    d = rng.normal(size=(20000, 3))
    sphere = d / np.linalg.norm(d, axis=1, keepdims=True)
    m = 0.015
    for _ in range(200):
        c = rng.uniform(-0.5, 0.5, 3)
        A = rng.uniform(-0.5, 0.5, 3)
        B = A + rng.normal(size=3) * 0.2
        v, _ = points_min_focal_sum(c[None], m, A, B)
        surf = c + m * sphere
        true = (np.linalg.norm(surf - A, axis=1) + np.linalg.norm(surf - B, axis=1)).min()
        true = (
            min(true, float(np.linalg.norm(A - B)))
            if np.linalg.norm(c - A) < m or np.linalg.norm(c - B) < m
            else true
        )
        near = min(np.linalg.norm(c - A), np.linalg.norm(c - B))
        assert v[0] <= true + 1e-9
        assert true - v[0] <= 2 * m * m / max(near - m, 1e-3) + 1e-6


def _bodies() -> list[tuple[int, np.ndarray, fcl.CollisionGeometry]]:
    return [
        (SPHERE, np.array([0.05, 0.0, 0.0]), fcl.Sphere(0.05)),
        (BOX, np.array([0.06, 0.04, 0.1]), fcl.Box(0.12, 0.08, 0.2)),
        (CYLINDER, np.array([0.05, 0.0, 0.12]), fcl.Cylinder(0.05, 0.24)),
        (CAPSULE, np.array([0.03, 0.0, 0.15]), fcl.Capsule(0.03, 0.3)),
    ]


def _compiled(kind, h, T_cloud_body, index, meshes=None, b=0):
    R, t = T_cloud_body[:3, :3], T_cloud_body[:3, 3]
    if kind == MESH:
        c_loc, e_loc = h
        c = R @ c_loc + t
        e = np.abs(R) @ e_loc
        h = e_loc
    else:
        c = t.copy()
        e = np.abs(R) @ (h if kind == BOX else np.array([h[0], h[0], h[2] + h[0]]))
    obs = ObstacleSet.from_bvhs(["scan"], [index], np.eye(4)[None])
    if meshes is None:
        m0 = MeshBVH.build(trimesh.creation.box().vertices, trimesh.creation.box().faces)
        ms = ObstacleSet.from_bvhs(["m"], [m0], np.eye(4)[None])
        meshes = (ms.root, ms.tri_offset, ms.tris, ms.node_box, ms.node_first, ms.node_count)
    return cloud_body_dist_nb(kind, h, R, t, c, e, obs.clouds, 0, math.inf, -1, meshes, b,
                              np.empty(STACK_DEPTH, dtype=np.int64))  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("spacing,noise", [(0.005, 0.001), (0.008, 0.0025), (0.012, 0.003)])
def test_the_margin_rule_a_scanned_plane_is_never_nearer_than_the_plane(
    spacing: float, noise: float
) -> None:
    """Bodies posed at random above a scanned plane: their distance to the cloud less the
    margin is at most their distance to the plane (safe: the exact check against the
    true surface stays collision-free), by no more than the margin plus the noise (not
    wildly conservative); the compiled check and the FCL twin agree to 1e-9 m."""
    rng = np.random.default_rng(int(spacing * 1e4))
    pts = _plane_scan(rng, spacing, noise, size=0.8)
    margin = cloud_margin(spacing, noise)
    index = CloudIndex.build(pts, margin)
    twin = CloudTwin(index, np.eye(4))
    for kind, h, geom in _bodies():
        obj = fcl.CollisionObject(geom, fcl.Transform())
        for _ in range(40):
            T = _pose(
                rng, np.array([rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.6), rng.uniform(0.1, 0.3)])
            )
            d_plane = fcl.distance(obj_at(obj, T), fcl.CollisionObject(fcl.Box(3, 3, 1e-9), fcl.Transform()),
                                   fcl.DistanceRequest(), fcl.DistanceResult())  # fmt: skip
            d, exact, _ = _compiled(kind, h, T, index)
            bound_r = float(np.linalg.norm(h if kind == BOX else [h[0], h[2] + h[0], 0]))
            d_twin, _ = twin.distance(obj_at(obj, T), T[:3, 3], bound_r)
            assert exact
            assert d == pytest.approx(d_twin, abs=1e-9)
            if d_plane < 0:  # the body reaches through the plane (FCL says -1): so the cloud
                assert d <= 0.0
                continue
            assert d <= d_plane + 1e-9
            assert d >= d_plane - margin - 4 * noise


def obj_at(obj: fcl.CollisionObject, T: np.ndarray) -> fcl.CollisionObject:
    obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
    return obj


def test_a_mesh_body_and_a_point_inside_it() -> None:
    body = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    mb = MeshBVH.build(body.vertices, body.faces)
    ms = ObstacleSet.from_bvhs(["b"], [mb], np.eye(4)[None])
    meshes = (ms.root, ms.tri_offset, ms.tris, ms.node_box, ms.node_first, ms.node_count)
    lo, hi = body.vertices.min(axis=0), body.vertices.max(axis=0)
    h = (0.5 * (lo + hi), 0.5 * (hi - lo))
    pts = np.array([[0.3, 0.0, 0.0], [0.0, 0.25, 0.0], [0.02, 0.01, 0.0]])  # the last inside
    index = CloudIndex.build(pts[:2], 0.0)
    T = np.eye(4)
    d, exact, _ = _compiled(MESH, h, T, index, meshes, 0)
    ref = trimesh.proximity.closest_point(body, pts[:2])[1].min()
    assert exact and d == pytest.approx(ref, abs=1e-12)
    d, _, _ = _compiled(MESH, h, T, CloudIndex.build(pts, 0.01), meshes, 0)
    assert d == pytest.approx(-0.01)  # a point inside the body: 0, less the margin
