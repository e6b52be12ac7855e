"""The triangles of a box and of a cylinder, without a mesh library.

They are trimesh's (``trimesh.creation.box`` and ``cylinder``), vertex for vertex in the
same order and bit for bit, made with the same numpy operations (the tests compare them
over many sizes and section counts): a scene of primitives is planned and checked
without importing trimesh (with networkx, scipy's sparse matrices and its optimisers: a
third of a second of a command's start), while the meshes the viewer and the exporters
draw stay trimesh's. Both are closed and convex.

trimesh merges vertices nearer than 1e-8 m and drops triangles of less area than 1e-8
m^2 (a cylinder of a micrometre's radius loses its caps): where any edge or triangle
of the shape comes within ten times of that (:data:`SMALLEST_EDGE_M`,
:data:`SMALLEST_AREA_M2`), these functions return None and the caller asks trimesh.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d.geometry.transforms import FloatArray

#: The shortest edge (m) and the smallest triangle (m^2) made here: ten times trimesh's
#: tolerances.
SMALLEST_EDGE_M = 1e-7
SMALLEST_AREA_M2 = 1e-7

#: A unit cube's corners (at 0 and 1 on each axis) and its 12 triangles, wound outward.
_BOX_VERTICES = (
    (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 1.0, 1.0),
    (1.0, 0.0, 0.0), (1.0, 0.0, 1.0), (1.0, 1.0, 0.0), (1.0, 1.0, 1.0),
)  # fmt: skip
_BOX_FACES = (
    (1, 3, 0), (4, 1, 0), (0, 3, 2), (2, 4, 0), (1, 7, 3), (5, 1, 4),
    (5, 7, 1), (3, 7, 2), (6, 4, 2), (2, 7, 6), (6, 5, 4), (7, 5, 6),
)  # fmt: skip


def box_triangles(extents: ArrayLike) -> tuple[FloatArray, NDArray[np.int64]] | None:
    """A box of edge lengths ``extents`` (3,) m centred on its frame: vertices (8, 3) and
    faces (12, 3); None for a box too thin for them (see the module's docstring)."""
    e = np.sort(np.asarray(extents, dtype=np.float64))
    if not (e[0] >= SMALLEST_EDGE_M and 0.5 * e[0] * e[1] >= SMALLEST_AREA_M2):
        return None
    vertices = np.array(_BOX_VERTICES, order="C", dtype=np.float64)
    vertices -= 0.5
    vertices *= np.asarray(extents, dtype=np.float64)
    return vertices, np.array(_BOX_FACES, order="C", dtype=np.int64)


def cylinder_triangles(
    radius: float, height: float, sections: int
) -> tuple[FloatArray, NDArray[np.int64]] | None:
    """A cylinder about its frame's z axis, centred: ``sections`` (>= 3) facets round it,
    each with a triangle of either cap. Vertices ``(2 sections + 2, 3)``: the bottom cap's
    centre, the first facet's bottom and top corners, the top cap's centre, then each
    further facet's bottom and top corners; faces ``(4 sections, 3)``. None for one too
    small for them (see the module's docstring)."""
    if sections < 3:
        return None
    chord = 2.0 * radius * np.sin(np.pi / sections)
    cap = 0.5 * radius * radius * np.sin(2.0 * np.pi / sections)
    if (
        min(chord, abs(height)) < SMALLEST_EDGE_M
        or min(cap, 0.5 * chord * abs(height)) < SMALLEST_AREA_M2
    ):
        return None
    half = abs(float(height)) / 2.0
    theta = np.linspace(0, np.pi * 2.0, sections + 1)[:-1]  # the last equals the first
    rim = np.column_stack((np.cos(theta), np.sin(theta))) * np.float64(radius)
    vertices = np.empty((2 * sections + 2, 3))
    vertices[0] = (0.0, 0.0, -half)
    vertices[3] = (0.0, 0.0, half)
    bottom = np.array([1, *range(4, 2 * sections + 2, 2)], dtype=np.int64)
    top = np.array([2, *range(5, 2 * sections + 2, 2)], dtype=np.int64)
    vertices[bottom, :2] = rim
    vertices[top, :2] = rim
    vertices[bottom, 2] = -half
    vertices[top, 2] = half
    b1, t1 = np.roll(bottom, -1), np.roll(top, -1)
    zero, three = np.zeros(sections, dtype=np.int64), np.full(sections, 3, dtype=np.int64)
    faces = np.stack(
        [
            np.column_stack((bottom, zero, b1)),
            np.column_stack((bottom, b1, top)),
            np.column_stack((top, b1, t1)),
            np.column_stack((top, t1, three)),
        ],
        axis=1,
    ).reshape(-1, 3)
    return vertices, faces
