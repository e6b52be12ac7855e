"""A box's and a cylinder's triangles made without trimesh (ff3d.geometry.primitives):
trimesh's own, vertex for vertex and bit for bit, closed and convex as trimesh finds them;
None where trimesh's tolerances would merge or drop some (the caller asks trimesh)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh

from ff3d.geometry.primitives import box_triangles, cylinder_triangles


def _same(mesh: trimesh.Trimesh, made: tuple[np.ndarray, np.ndarray]) -> bool:
    v, f = made
    return bool(
        mesh.vertices.shape == v.shape
        and np.array_equal(mesh.vertices, v)
        and np.array_equal(np.signbit(mesh.vertices), np.signbit(v))
        and np.array_equal(mesh.faces, f)
        and f.dtype == np.int64
    )


SIZES = (1e-4, 1e-3, 0.02, 0.2, 1.97, 3.0, 40.0)


def test_box_is_trimeshs() -> None:
    made_some = 0
    for extents in itertools.product(SIZES, repeat=3):
        made = box_triangles(extents)
        if made is None:
            assert min(extents) * sorted(extents)[1] < 1e-6
            continue
        made_some += 1
        mesh = trimesh.creation.box(extents=extents)
        assert _same(mesh, made), extents
        assert mesh.is_watertight and mesh.is_convex
    assert made_some >= 280


@pytest.mark.slow
@pytest.mark.parametrize("sections", [8, 9, 31, 96, 97, 500, 4096])
def test_cylinder_is_trimeshs(sections: int) -> None:
    made_some = 0
    for radius, height in itertools.product((1e-3, 0.01, 0.0625, 0.1, 0.3, 1.0, 10.0), SIZES):
        made = cylinder_triangles(radius, height, sections)
        if made is None:
            continue
        made_some += 1
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
        assert _same(mesh, made), (radius, height)
        assert mesh.is_watertight and mesh.is_convex
    assert made_some >= 25


def test_too_small_for_trimeshs_tolerances_is_left_to_trimesh() -> None:
    # trimesh merges these cylinders' rim corners or drops their facets: not made here
    for radius, height, sections in ((0.001, 0.2, 1000), (0.01, 1e-5, 4096), (1e-5, 1.0, 96)):
        assert cylinder_triangles(radius, height, sections) is None
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
        assert len(mesh.faces) != 4 * sections or len(mesh.vertices) != 2 * sections + 2
    assert box_triangles((1e-8, 1.0, 1.0)) is None
    assert box_triangles((1e-3, 1e-3, 1.0)) is not None
