"""Coverage paths: raster passes over a region of a work surface (``path.coverage``).

The region lives in a two-dimensional parameter plane of its surface, a *patch*: a flat
face's own plane (:class:`FlatPatch`), a cylinder's side unrolled into (arc length,
height) (:class:`CylinderPatch`), or a mesh's triangles projected onto their mean plane
(:class:`MeshPatch`: the passes are mapped back onto the mesh by casting rays along the
mean normal, so that each pass is the mesh cut by one plane, the plane slicer's idea).

In that plane (coordinates ``u`` along the passes, ``v`` across them) the raster is a
set of lines ``spacing`` apart across the region and its across overspray; on each
line the passes are the region's extent within half a spacing plus the across overspray
of it (so that every part of the region is painted by its nearest line and slanted
edges get their overspray too), stretched by the along overspray at both ends and cut
to the surface. Lines are visited as a snake from the start corner; the turn-arounds
between them, the gaps in a line (a concave notch) and the transits between the edge
pass and the layers run with the spray off. A crosshatch adds a second raster at right
angles after the first. Every formula and choice: docs/coverage.md.

Nothing here plans or deposits: :mod:`ff3d.path` turns a :class:`CoveragePath` into
the planned path, :mod:`ff3d.coat` lays the coat.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d import transforms as tf
from ff3d.errors import SceneError
from ff3d.scene import WAYPOINT_SNAP_M, SceneGeometry
from ff3d.scene.model import CoverageSpec
from ff3d.transforms import FloatArray

#: A raster of more lines than this is refused (the spacing is too fine for the region).
MAX_LINES = 10_000
#: A face of a mesh region must face within this of the region's mean normal (cosine).
MIN_FACING = 0.25
_WHERE = "path.coverage"


# ---------------------------------------------------------------------------------------
# patches: a surface's parameter plane


class Patch(Protocol):
    """A surface's parameter plane: base coordinates ``(p, q)`` (m) and their map."""

    @property
    def curved(self) -> bool:
        """Passes need vertices along them (``path.spacing_m`` apart)."""
        ...

    @property
    def clip(self) -> FloatArray | None:
        """The ``(n, 2)`` convex polygon the surface occupies, or None (no bound)."""
        ...

    def to3d(self, pq: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Points ``(n, 3)``, outward unit normals ``(n, 3)`` and which exist ``(n,)``."""
        ...

    def to2d(self, points: FloatArray) -> FloatArray:
        """Base coordinates ``(n, 2)`` of points on (or near) the surface."""
        ...

    def tangents(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Unit tangents ``(n, 3)`` of the ``p`` and ``q`` axes at ``pq``."""
        ...


@dataclass(frozen=True, eq=False)
class FlatPatch:
    """A plane: ``origin + p e1 + q e2``, normal ``e1 x e2``; ``clip`` the face."""

    origin: FloatArray
    e1: FloatArray
    e2: FloatArray
    clip: FloatArray | None = None
    curved: bool = False

    @property
    def normal(self) -> FloatArray:
        return np.cross(self.e1, self.e2)

    def to3d(self, pq: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        P = self.origin + pq[:, :1] * self.e1 + pq[:, 1:2] * self.e2
        return P, np.tile(self.normal, (len(pq), 1)), np.ones(len(pq), dtype=bool)

    def to2d(self, points: FloatArray) -> FloatArray:
        d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin
        return np.stack([d @ self.e1, d @ self.e2], axis=1)

    def tangents(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.tile(self.e1, (len(pq), 1)), np.tile(self.e2, (len(pq), 1))


@dataclass(frozen=True, eq=False)
class CylinderPatch:
    """A cylinder's side unrolled: ``p`` the arc length from the angle ``phi0``, ``q`` the
    height along its axis (its local z), both m; outward normals."""

    T_world_cylinder: FloatArray
    radius: float
    half_length: float
    phi0: float
    curved: bool = True

    @property
    def clip(self) -> FloatArray:
        a, h = math.pi * self.radius, self.half_length
        return np.array([[-a, -h], [a, -h], [a, h], [-a, h]])

    def _local(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi = self.phi0 + pq[:, 0] / self.radius
        radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
        return phi, radial

    def to3d(self, pq: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        _, radial = self._local(pq)
        local = radial * self.radius
        local[:, 2] = pq[:, 1]
        T = self.T_world_cylinder
        return (
            tf.transform_points(T, local),
            radial @ T[:3, :3].T,
            np.ones(len(pq), dtype=bool),
        )

    def to2d(self, points: FloatArray) -> FloatArray:
        local = tf.transform_points(tf.invert(self.T_world_cylinder), points).reshape(-1, 3)
        phi = np.arctan2(local[:, 1], local[:, 0]) - self.phi0
        phi = (phi + math.pi) % (2 * math.pi) - math.pi
        return np.stack([phi * self.radius, local[:, 2]], axis=1)

    def tangents(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        phi, _ = self._local(pq)
        R = self.T_world_cylinder[:3, :3]
        t_p = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=1) @ R.T
        return t_p, np.tile(R[:, 2], (len(pq), 1))


@dataclass(frozen=True, eq=False)
class MeshPatch:
    """A mesh seen along ``-normal`` from its mean plane ``origin + p e1 + q e2``: a
    point of the plane maps to the first triangle a ray from above it along ``-normal``
    hits (among the triangles that face ``normal``), so that the points of a line of
    the plane map onto the mesh's cut by the plane through that line and the normal.

    Attributes:
        mesh: the facing triangles in world coordinates (with smooth vertex normals).
        faces: their indices in the obstacle's mesh.
    """

    mesh: trimesh.Trimesh
    faces: NDArray[np.int64]
    origin: FloatArray
    e1: FloatArray
    e2: FloatArray
    clip: FloatArray | None = None
    curved: bool = True

    @property
    def normal(self) -> FloatArray:
        return np.cross(self.e1, self.e2)

    def to2d(self, points: FloatArray) -> FloatArray:
        d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - self.origin
        return np.stack([d @ self.e1, d @ self.e2], axis=1)

    def to3d(self, pq: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        n = self.normal
        height = float(np.max((self.mesh.vertices - self.origin) @ n)) + 1.0
        origins = self.origin + pq[:, :1] * self.e1 + pq[:, 1:2] * self.e2 + height * n
        P = np.zeros((len(pq), 3))
        N = np.tile(n, (len(pq), 1))
        ok = np.zeros(len(pq), dtype=bool)
        if len(pq) == 0:
            return P, N, ok
        loc, ray, tri = self.mesh.ray.intersects_location(
            origins, np.tile(-n, (len(pq), 1)), multiple_hits=False
        )
        if len(ray):
            P[ray] = loc
            ok[ray] = True
            corners = self.mesh.triangles[tri]
            bary = trimesh.triangles.points_to_barycentric(corners, loc)
            vn = self.mesh.vertex_normals[self.mesh.faces[tri]]  # (k, 3, 3)
            smooth = np.einsum("kj,kjd->kd", bary, vn)
            N[ray] = smooth / np.linalg.norm(smooth, axis=1, keepdims=True)
        return P, N, ok

    def tangents(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        _, N, _ = self.to3d(pq)

        def along(e: FloatArray) -> FloatArray:
            t = e - (N @ e)[:, None] * N
            return np.asarray(t / np.linalg.norm(t, axis=1, keepdims=True))

        return along(self.e1), along(self.e2)


# ---------------------------------------------------------------------------------------
# the region


@dataclass(frozen=True, eq=False)
class Region:
    """The region to coat, in its patch's base coordinates.

    Attributes:
        polygons: its pieces, ``(n_i, 2)`` each (one polygon, or a mesh's triangles).
        outline: its boundary loops ``(n_i, 2)`` (the edge pass, the drawing).
        area_m2: its area on the surface when known exactly (None: the coat measures it).
        faces: the mesh triangles it is made of (face sets), else None.
    """

    polygons: tuple[FloatArray, ...]
    outline: tuple[FloatArray, ...]
    area_m2: float | None
    faces: NDArray[np.int64] | None = None

    def contains(self, pq: FloatArray) -> NDArray[np.bool_]:
        """Which base-coordinate points ``(n, 2)`` lie inside (boundary included)."""
        pq = np.asarray(pq, dtype=np.float64).reshape(-1, 2)
        inside = np.zeros(len(pq), dtype=bool)
        for P in self.polygons:
            inside |= _in_polygon(P, pq)
        return inside

    def share(self, uv: FloatArray, faces: NDArray[np.int64]) -> FloatArray:
        """The fraction ``(F,)`` of each triangle (vertices ``uv``, base coordinates)
        that lies inside: 1 or 0 where all three corners are on one side and no corner
        of the region is in it, else the area of the clipped triangle over its own."""
        tri = uv[faces]  # (F, 3, 2)
        inside = self.contains(uv)[faces]
        out = np.asarray(inside.all(axis=1), dtype=np.float64)
        cut = inside.any(axis=1) & ~inside.all(axis=1)
        corners = np.concatenate(self.polygons)
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        for c in corners:  # a corner of the region inside a triangle makes it a cut one
            cut |= (lo <= c).all(axis=1) & (c <= hi).all(axis=1)
        polys = [[(float(x), float(y)) for x, y in P] for P in self.polygons]
        for f in np.nonzero(cut)[0]:
            T = [(float(x), float(y)) for x, y in tri[f]]
            whole = _area(T)
            if whole < 0:
                T, whole = T[::-1], -whole
            got = sum(abs(_area(_clip(P, T))) for P in polys)
            out[f] = min(1.0, got / whole) if whole > 0 else 0.0
        return out


Pt = tuple[float, float]


def _area(P: list[Pt]) -> float:
    """Signed area of a polygon of points (positive counter-clockwise)."""
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(P, P[1:] + P[:1]))


def _clip(P: list[Pt], T: list[Pt]) -> list[Pt]:
    """Sutherland-Hodgman: the polygon ``P`` cut by the counter-clockwise triangle ``T``
    (a concave ``P`` may come out as one polygon joined along T's edges by seams of no
    area, which leave its area right). Plain floats: the polygons are small."""
    out = P
    for a, b in zip(T, T[1:] + T[:1]):
        if not out:
            break
        ex, ey = b[0] - a[0], b[1] - a[1]
        pts, out = out, []
        side = [ex * (p[1] - a[1]) - ey * (p[0] - a[0]) for p in pts]
        for i, p in enumerate(pts):
            q, dp, dq = pts[i - 1], side[i], side[i - 1]
            if (dp >= 0) != (dq >= 0):
                f = dq / (dq - dp)
                out.append((q[0] + (p[0] - q[0]) * f, q[1] + (p[1] - q[1]) * f))
            if dp >= 0:
                out.append(p)
    return out


def _in_polygon(P: FloatArray, pts: FloatArray, eps: float = 1e-9) -> NDArray[np.bool_]:
    """Crossing-number test of points ``(n, 2)`` against the polygon ``P`` (m, 2), with
    points within ``eps`` of an edge counted inside (in blocks of about 2**20 pairs)."""
    a, b = P, np.roll(P, -1, axis=0)
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    out = np.zeros(len(pts), dtype=bool)
    block = max(1, (1 << 20) // len(P))
    for k in range(0, len(pts), block):
        q = pts[k : k + block]
        x, y = q[:, :1], q[:, 1:2]
        ay, by = a[:, 1][None], b[:, 1][None]
        crosses = (ay <= y) != (by <= y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a[:, 0][None] + (y - ay) * ab[:, 0][None] / (by - ay)
        inside = (np.sum(crosses & (x < xc), axis=1) % 2) == 1
        t = np.clip(((q[:, None, :] - a[None]) * ab[None]).sum(-1) / L2, 0.0, 1.0)
        near = np.linalg.norm(q[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=-1)
        out[k : k + block] = inside | (near.min(axis=1) <= eps)
    return out


def polygon_area(P: FloatArray) -> float:
    """Signed area of a polygon ``(n, 2)`` (positive counter-clockwise)."""
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _check_simple(P: FloatArray, where: str) -> None:
    """A polygon that crosses itself is an error naming two of its edges."""
    n = len(P)
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        for j in range(i + 2, n):
            if (j + 1) % n == i:
                continue
            c, d = P[j], P[(j + 1) % n]
            d1, d2 = _orient(a, b, c), _orient(a, b, d)
            d3, d4 = _orient(c, d, a), _orient(c, d, b)
            if d1 * d2 < 0 and d3 * d4 < 0:
                raise SceneError(
                    where,
                    f"the polygon crosses itself (edges {i}-{(i + 1) % n} and {j}-{(j + 1) % n})",
                )


def _orient(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _snap(geometry: SceneGeometry, surface: str, points: Any) -> FloatArray:
    out = []
    for i, p in enumerate(points):
        q, d = geometry.closest_on(surface, np.asarray(p, dtype=np.float64))
        if d > WAYPOINT_SNAP_M:
            raise SceneError(
                f"{_WHERE}.region[{i}]",
                f"{d:.4f} m from work surface {surface!r} (a region's points must be on it, "
                f"within {WAYPOINT_SNAP_M * 1000:.0f} mm)",
            )
        out.append(q)
    return np.array(out)


def _polygon_region(P: FloatArray, exact_area: bool) -> Region:
    if polygon_area(P) < 0:
        P = P[::-1].copy()
    _check_simple(P, f"{_WHERE}.region")
    area = polygon_area(P)
    if area < 1e-8:
        raise SceneError(f"{_WHERE}.region", f"the polygon encloses no area ({area:.2e} m²)")
    return Region(polygons=(P,), outline=(P,), area_m2=area if exact_area else None)


def _box_face(spec_size: Any, T: FloatArray, axis: int, sign: float) -> FlatPatch:
    """The patch of one box face: normal ``sign`` x local ``axis``; e1, e2 the next two
    local axes (z -> x, x -> y, y -> z), e2 flipped on a negative face."""
    half = np.asarray(spec_size, dtype=np.float64) / 2
    i1, i2 = (axis + 1) % 3, (axis + 2) % 3
    R = T[:3, :3]
    centre = np.zeros(3)
    centre[axis] = sign * half[axis]
    clip = np.array(  # the same rectangle in base coordinates on either face
        [[-half[i1], -half[i2]], [half[i1], -half[i2]], [half[i1], half[i2]], [-half[i1], half[i2]]]
    )
    return FlatPatch(
        origin=tf.transform_points(T, centre),
        e1=R[:, i1].copy(),
        e2=sign * R[:, i2],
        clip=clip,
    )


def _cylinder_cap(size: Any, sections: int, T: FloatArray, sign: float) -> FlatPatch:
    r, h = size
    R = T[:3, :3]
    ang = 2 * math.pi * np.arange(sections) / sections
    disc = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    return FlatPatch(
        origin=tf.transform_points(T, np.array([0.0, 0.0, sign * h / 2])),
        e1=R[:, 0].copy(),
        e2=sign * R[:, 1],
        clip=disc,
    )


def _robot_angle(geometry: SceneGeometry, T: FloatArray) -> float:
    """The robot base's angle about a cylinder's axis (its local frame)."""
    base = geometry.scene.robot.T_world_base[:3, 3]
    local = tf.transform_points(tf.invert(T), base)
    return math.atan2(float(local[1]), float(local[0]))


def patch_and_region(
    spec: CoverageSpec, geometry: SceneGeometry, surface: str
) -> tuple[Patch, Region]:
    """The patch of the region's surface and the region in it.

    Raises:
        SceneError: a region whose points are off the surface or on different faces, a
            polygon that crosses itself or encloses nothing, a triangle index out of
            range, a mesh region that does not face one way.
    """
    i = geometry.obstacles.index(surface)
    obs = geometry.scene.obstacles[i]
    T = obs.T_world_obstacle
    if spec.faces:
        return _mesh_faces(geometry, i, np.asarray(spec.faces, dtype=np.int64))
    if spec.face is not None:
        patch: FlatPatch | CylinderPatch
        if obs.shape == "box":
            axis = "xyz".index(spec.face[1])
            patch = _box_face(obs.size, T, axis, 1.0 if spec.face[0] == "+" else -1.0)
        elif spec.face == "side":
            patch = CylinderPatch(
                T, obs.size[0], obs.size[1] / 2, _robot_angle(geometry, T) + math.pi
            )
        else:
            patch = _cylinder_cap(obs.size, obs.sections, T, 1.0 if spec.face == "top" else -1.0)
        assert patch.clip is not None  # a whole face is its clip polygon
        return patch, _polygon_region(patch.clip, exact_area=True)
    points = _snap(geometry, surface, spec.region)
    if obs.shape == "box":
        return _box_polygon(geometry, surface, obs.size, T, points)
    if obs.shape == "cylinder":  # by the points' angles and heights: the ideal surface's
        return _cylinder_polygon(geometry, surface, obs, np.array(spec.region, dtype=np.float64))
    return _mesh_polygon(geometry, i, points)


def _box_polygon(
    geometry: SceneGeometry, surface: str, size: Any, T: FloatArray, points: FloatArray
) -> tuple[Patch, Region]:
    local_n = [tf.invert(T)[:3, :3] @ geometry.normal_at(surface, p) for p in points]
    faces = [(int(np.argmax(np.abs(n))), float(np.sign(n[np.argmax(np.abs(n))]))) for n in local_n]
    for k, f in enumerate(faces):
        if f != faces[0]:
            name = lambda f: f"{'+' if f[1] > 0 else '-'}{'xyz'[f[0]]}"  # noqa: E731
            raise SceneError(
                f"{_WHERE}.region[{k}]",
                f"on face {name(f)} of {surface!r}, but region[0] is on face {name(faces[0])}: "
                "a region is on one flat face",
            )
    patch = _box_face(size, T, *faces[0])
    return patch, _polygon_region(patch.to2d(points), exact_area=True)


def _cylinder_polygon(
    geometry: SceneGeometry, surface: str, obs: Any, points: FloatArray
) -> tuple[Patch, Region]:
    T = obs.T_world_obstacle
    r, h = obs.size
    local = tf.transform_points(tf.invert(T), points)
    on_cap = np.abs(np.abs(local[:, 2]) - h / 2) < np.abs(np.hypot(local[:, 0], local[:, 1]) - r)
    if on_cap.all() and np.all(np.sign(local[:, 2]) == np.sign(local[0, 2])):
        patch: Patch = _cylinder_cap(obs.size, obs.sections, T, float(np.sign(local[0, 2])))
        return patch, _polygon_region(patch.to2d(points), exact_area=True)
    if on_cap.any():
        k = int(np.argmax(on_cap != on_cap[0]))
        raise SceneError(
            f"{_WHERE}.region[{k}]",
            f"on {'an end' if on_cap[k] else 'the side'} of cylinder {surface!r}, region[0] "
            f"on {'an end' if on_cap[0] else 'the side'}: a region is on one face",
        )
    phi = np.arctan2(local[:, 1], local[:, 0])
    phi0 = math.atan2(float(np.sin(phi).mean()), float(np.cos(phi).mean()))
    patch = CylinderPatch(T, r, h / 2, phi0)
    pq = patch.to2d(points)
    if np.any(np.abs(np.diff(np.append(pq[:, 0], pq[0, 0]))) > math.pi * r):
        raise SceneError(
            f"{_WHERE}.region", f"the region wraps more than half way round cylinder {surface!r}"
        )
    return patch, _polygon_region(pq, exact_area=True)


def _mesh_patch(
    geometry: SceneGeometry, i: int, normal: FloatArray, centre: FloatArray
) -> MeshPatch:
    world = geometry.world_mesh(i)
    n = normal / np.linalg.norm(normal)
    facing = np.nonzero(world.face_normals @ n > MIN_FACING)[0]
    sub = trimesh.Trimesh(world.vertices, world.faces[facing], process=False)
    sub.remove_unreferenced_vertices()
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ n) * n
    e1 /= np.linalg.norm(e1)
    return MeshPatch(mesh=sub, faces=facing, origin=centre, e1=e1, e2=np.cross(n, e1))


def _mesh_faces(geometry: SceneGeometry, i: int, faces: NDArray[np.int64]) -> tuple[Patch, Region]:
    world = geometry.world_mesh(i)
    nf = len(world.faces)
    bad = np.nonzero(faces >= nf)[0]
    if len(bad):
        raise SceneError(
            f"{_WHERE}.faces[{int(bad[0])}]",
            f"no triangle {int(faces[bad[0]])}: the mesh of {geometry.scene.obstacles[i].name!r} has {nf}",
        )
    areas = world.area_faces[faces]
    normal = (world.face_normals[faces] * areas[:, None]).sum(axis=0)
    if np.linalg.norm(normal) < 1e-12:
        raise SceneError(f"{_WHERE}.faces", "the triangles face every way (no mean normal)")
    normal /= np.linalg.norm(normal)
    away = np.nonzero(world.face_normals[faces] @ normal <= MIN_FACING)[0]
    if len(away):
        ang = math.degrees(math.acos(MIN_FACING))
        raise SceneError(
            f"{_WHERE}.faces[{int(away[0])}]",
            f"triangle {int(faces[away[0]])} turns more than {ang:.0f}° from the region's mean "
            "normal: a region of a mesh must face one way to be sliced (split it)",
        )
    centre = (world.triangles_center[faces] * areas[:, None]).sum(axis=0) / areas.sum()
    patch = _mesh_patch(geometry, i, normal, centre)
    tris = tuple(patch.to2d(world.triangles[f]) for f in faces)
    tris = tuple(t if polygon_area(t) >= 0 else t[::-1].copy() for t in tris)
    outline = tuple(
        patch.to2d(world.vertices[loop]) for loop in _boundary_loops(world.faces[faces])
    )
    return patch, Region(polygons=tris, outline=outline, area_m2=float(areas.sum()), faces=faces)


def _mesh_polygon(geometry: SceneGeometry, i: int, points: FloatArray) -> tuple[Patch, Region]:
    name = geometry.scene.obstacles[i].name
    normal = np.sum([geometry.normal_at(name, p) for p in points], axis=0)
    if np.linalg.norm(normal) < 1e-9:
        raise SceneError(f"{_WHERE}.region", "the region's points face every way (no mean normal)")
    patch = _mesh_patch(geometry, i, normal, points.mean(axis=0))
    return patch, _polygon_region(patch.to2d(points), exact_area=False)


def _boundary_loops(faces: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """The closed loops of vertex indices along the edges that one triangle only uses."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[count[inv.ravel()] == 1]
    nxt: dict[int, int] = {int(a): int(b) for a, b in boundary}
    loops = []
    while nxt:
        start = next(iter(nxt))
        loop = [start]
        v = nxt.pop(start)
        while v != start and v in nxt:
            loop.append(v)
            v = nxt.pop(v)
        loops.append(np.array(loop, dtype=np.int64))
    return loops


# ---------------------------------------------------------------------------------------
# the raster in the plane


def _rotation(angle: float) -> FloatArray:
    """``uv = pq @ M``: u along the passes (at ``angle`` from the p axis), v across."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _merge(iv: FloatArray, gap: float = 0.0) -> FloatArray:
    """Sorted union ``(k, 2)`` of intervals ``(n, 2)`` (those ``gap`` apart joined)."""
    if len(iv) == 0:
        return np.zeros((0, 2))
    iv = iv[np.argsort(iv[:, 0])]
    ends = np.maximum.accumulate(iv[:, 1])
    new = np.concatenate([[True], iv[1:, 0] > ends[:-1] + gap])
    first = np.nonzero(new)[0]
    last = np.concatenate([first[1:] - 1, [len(iv) - 1]])
    return np.stack([iv[first, 0], ends[last]], axis=1)


def _chords(polys: list[FloatArray], y: float) -> FloatArray:
    """The intervals ``(k, 2)`` where the line ``v = y`` is inside the polygons."""
    out = []
    for P in polys:
        a, b = P, np.roll(P, -1, axis=0)
        hit = (a[:, 1] <= y) != (b[:, 1] <= y)
        if not hit.any():
            continue
        t = (y - a[hit, 1]) / (b[hit, 1] - a[hit, 1])
        u = np.sort(a[hit, 0] + t * (b[hit, 0] - a[hit, 0]))
        out.append(u.reshape(-1, 2))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _band(polys: list[FloatArray], lo: float, hi: float) -> FloatArray:
    """The projection onto u of the polygons' part in the band ``lo <= v <= hi``: the
    chords at both bounds and the u-extent of every edge's piece inside the band (the
    boundary of each piece of polygon-in-band is made of those, so their union is
    exactly its projection)."""
    parts = [_chords(polys, lo), _chords(polys, hi)]
    for P in polys:
        a, b = P, np.roll(P, -1, axis=0)
        y0, y1 = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
        keep = (y1 >= lo) & (y0 <= hi)
        if not keep.any():
            continue
        a, b = a[keep], b[keep]
        dy = b[:, 1] - a[:, 1]
        flat = np.abs(dy) < 1e-15
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(flat, 0.0, np.clip((lo - a[:, 1]) / dy, 0, 1))
            t1 = np.where(flat, 1.0, np.clip((hi - a[:, 1]) / dy, 0, 1))
        u0 = a[:, 0] + t0 * (b[:, 0] - a[:, 0])
        u1 = a[:, 0] + t1 * (b[:, 0] - a[:, 0])
        parts.append(np.stack([np.minimum(u0, u1), np.maximum(u0, u1)], axis=1))
    return _merge(np.concatenate(parts))


@dataclass(frozen=True, eq=False)
class Layer:
    """One raster: the passes run at ``angle`` (rad, from the patch's p axis); ``lines``
    (K,) are their ``v`` (m) and ``intervals[k]`` the ``(n, 2)`` spans of line k in u."""

    angle: float
    lines: FloatArray
    intervals: tuple[FloatArray, ...]


def raster_layer(
    region: Region,
    clip: FloatArray | None,
    angle: float,
    spacing: float,
    overspray: tuple[float, float],
) -> Layer:
    """The lines and their passes (see the module's docstring)."""
    M = _rotation(angle)
    polys = [P @ M for P in region.polygons]
    along, across = overspray
    v = np.concatenate([P[:, 1] for P in polys])
    span = float(v.max() - v.min()) + 2 * across
    K = max(0, math.ceil(span / spacing - 1e-9))
    if K + 1 > MAX_LINES:
        raise SceneError(
            f"{_WHERE}.spacing_m",
            f"{spacing:g} m across a region {span:.3f} m wide makes {K + 1} passes (at most {MAX_LINES})",
        )
    mid = 0.5 * float(v.max() + v.min())
    lines = mid + (np.arange(K + 1) - 0.5 * K) * spacing
    band = across + 0.5 * spacing
    clip_uv = None if clip is None else [clip @ M]
    keep_lines, intervals = [], []
    for y in lines:
        iv = _band(polys, y - band, y + band)
        iv = _merge(iv + [-along, along])
        if clip_uv is not None:
            c = _chords(clip_uv, y)
            if len(c) == 0:
                continue
            iv = np.stack([np.maximum(iv[:, 0], c[0, 0]), np.minimum(iv[:, 1], c[-1, 1])], axis=1)
        iv = iv[iv[:, 1] - iv[:, 0] > 1e-6]
        if len(iv):
            keep_lines.append(y)
            intervals.append(iv)
    return Layer(angle=angle, lines=np.array(keep_lines), intervals=tuple(intervals))


# ---------------------------------------------------------------------------------------
# legs: the path as pieces with the spray on or off


@dataclass
class _Leg:
    pq: FloatArray  # (n, 2) base coordinates
    spray: bool
    label: str
    layer: int  # which raster's across axis holds the tool x axis (-1: the first's)


def _layer_legs(
    layer: Layer, index: int, order: tuple[bool, bool], first_pass: int
) -> tuple[list[_Leg], int]:
    """The snake over one layer, ``order`` = (lines reversed, first line backwards), and
    the number of the next pass (a line is one pass, its gaps included)."""
    Minv = _rotation(layer.angle).T
    ks = range(len(layer.lines))[:: -1 if order[0] else 1]
    legs: list[_Leg] = []
    backwards = order[1]
    n = first_pass
    tag = "" if index == 0 else f" (layer {index + 1})"
    for k in ks:
        iv = layer.intervals[k][::-1, ::-1] if backwards else layer.intervals[k]
        y = layer.lines[k]
        for j, (u0, u1) in enumerate(iv):
            ends = np.array([[u0, y], [u1, y]]) @ Minv
            if legs:
                kind = "gap in pass" if j else "turn-around"
                legs.append(
                    _Leg(
                        np.stack([legs[-1].pq[-1], ends[0]]),
                        False,
                        f"{kind} before pass {n}{tag}",
                        index,
                    )
                )
            legs.append(_Leg(ends, True, f"pass {n}{tag}", index))
        n += 1
        backwards = not backwards
    return legs, n


#: The four corners a snake can start from: (lines reversed, first line backwards).
_ORDERS = [(r, b) for r in (False, True) for b in (False, True)]


def _first_point(layer: Layer, order: tuple[bool, bool]) -> FloatArray:
    k = -1 if order[0] else 0
    iv = layer.intervals[k]
    u = iv[-1, 1] if order[1] else iv[0, 0]
    return np.array([u, layer.lines[k]]) @ _rotation(layer.angle).T


def _nearest_order(layer: Layer, patch: Patch, target: FloatArray) -> tuple[bool, bool]:
    firsts = np.array([_first_point(layer, o) for o in _ORDERS])
    P, _, _ = patch.to3d(firsts)
    return _ORDERS[int(np.argmin(np.linalg.norm(P - target, axis=1)))]


def _edge_legs(region: Region, patch: Patch, target: FloatArray) -> list[_Leg]:
    """A closed pass along each boundary loop, each from its vertex nearest to where the
    path is, with the spray off between loops."""
    legs: list[_Leg] = []
    loops = list(region.outline)
    here = target
    while loops:
        P3 = [patch.to3d(L)[0] for L in loops]
        dist = [np.linalg.norm(p - here, axis=1) for p in P3]
        i = int(np.argmin([d.min() for d in dist]))
        L = loops.pop(i)
        j = int(np.argmin(dist[i]))
        ring = np.concatenate([np.roll(L, -j, axis=0), np.roll(L, -j, axis=0)[:1]])
        if legs:
            legs.append(_Leg(np.stack([legs[-1].pq[-1], ring[0]]), False, "transit", 0))
        legs.append(_Leg(ring, True, "edge pass", 0))
        here = P3[i][j]
    return legs


# ---------------------------------------------------------------------------------------
# the coverage path


@dataclass(frozen=True, eq=False)
class CoverageLayout:
    """What a coverage path was made from and of: the coat needs it (:mod:`ff3d.coat`).

    Attributes:
        surface: the work surface's name.
        patch, region: the surface's parameter plane and the region in it.
        spacing_m: between neighbouring passes.
        overspray_m: (along, across) the passes.
        layers: the rasters (one, or two for a crosshatch).
        passes: the spray-on passes of the rasters (not counting the edge pass).
        extent: ``(2, 2)``: the path's ``[min, max]`` in base coordinates.
        cache: what :mod:`ff3d.coat` builds once per layout (the refined surface).
    """

    surface: str
    patch: Any
    region: Region
    spacing_m: float
    overspray_m: tuple[float, float]
    layers: tuple[Layer, ...]
    passes: int
    extent: FloatArray
    cache: dict[Any, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class CoveragePath:
    """The coverage path's vertices, for :func:`ff3d.path.build_path`.

    Attributes:
        points: ``(M, 3)`` on the surface (world, m).
        directions: ``(M, 3)`` the planned stream direction: into the surface.
        across: ``(M, 3)`` the tool x axis wanted (across the passes, in the surface).
        spray: ``(M,)`` whether the spray is on along the segment from each vertex (the
            last vertex: False).
        corners: ``(N,)`` the vertices where legs begin and end.
        legs: ``(first vertex, last vertex, label)`` of every leg in order.
        layout: what it was made from.
    """

    points: FloatArray
    directions: FloatArray
    across: FloatArray
    spray: NDArray[np.bool_]
    corners: NDArray[np.int64]
    legs: tuple[tuple[int, int, str], ...]
    layout: CoverageLayout


def _default_angle(region: Region) -> float:
    """The region's long axis: the principal axis of its area's second moments."""
    A = 0.0
    m1 = np.zeros(2)
    m2 = np.zeros((2, 2))
    for P in region.polygons:
        x, y = P[:, 0], P[:, 1]
        x1, y1 = np.roll(x, -1), np.roll(y, -1)
        c = x * y1 - x1 * y
        A += 0.5 * c.sum()
        m1 += [((x + x1) * c).sum() / 6, ((y + y1) * c).sum() / 6]
        m2[0, 0] += ((x * x + x * x1 + x1 * x1) * c).sum() / 12
        m2[1, 1] += ((y * y + y * y1 + y1 * y1) * c).sum() / 12
        m2[0, 1] += ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * c).sum() / 24
    m2[1, 0] = m2[0, 1]
    centre = m1 / A
    cov = m2 / A - np.outer(centre, centre)
    w, vec = np.linalg.eigh(cov)
    e = vec[:, int(np.argmax(w))]
    return math.atan2(float(e[1]), float(e[0]))


def _pass_angle(spec: CoverageSpec, patch: Patch, region: Region) -> float:
    if spec.angle_rad is not None:
        return float(spec.angle_rad)
    if isinstance(spec.direction, str):
        if not isinstance(patch, CylinderPatch):
            raise SceneError(f"{_WHERE}.direction", "along or around: only on a cylinder's side")
        return math.pi / 2 if spec.direction == "along" else 0.0
    if spec.direction is None:
        return _default_angle(region)
    pts = np.concatenate(region.polygons)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    t1, t2 = patch.tangents(centre[None])
    d = np.asarray(spec.direction, dtype=np.float64)
    a, b = float(d @ t1[0]), float(d @ t2[0])
    if math.hypot(a, b) < 1e-6:
        raise SceneError(
            f"{_WHERE}.direction",
            "is along the surface's normal; give a direction in the surface",
        )
    return math.atan2(b, a)


def generate(
    spec: CoverageSpec,
    geometry: SceneGeometry,
    surface: str,
    *,
    spacing: float,
    overspray: tuple[float, float],
    step_m: float,
) -> CoveragePath:
    """The coverage path of ``spec`` on ``surface``.

    Args:
        spacing: between passes, m (``auto`` already resolved, :func:`ff3d.coat.auto_spacing`).
        overspray: (along, across) the passes, m (``auto`` already resolved).
        step_m: vertex spacing along curved passes (``path.spacing_m``).
    """
    patch, region = patch_and_region(spec, geometry, surface)
    angle = _pass_angle(spec, patch, region)
    angles = [angle] + ([angle + math.pi / 2] if spec.pattern == "crosshatch" else [])
    layers = [raster_layer(region, patch.clip, a, spacing, overspray) for a in angles]
    for k, layer in enumerate(layers):
        if len(layer.lines) == 0:
            raise SceneError(_WHERE, f"raster {k + 1} has no pass on the surface")
    target = (
        np.asarray(spec.start, dtype=np.float64)
        if spec.start is not None
        else geometry.scene.robot.T_world_base[:3, 3]
    )
    legs = _edge_legs(region, patch, target) if spec.edge_pass else []
    n_pass = 1
    for k, layer in enumerate(layers):
        here = target if not legs else patch.to3d(legs[-1].pq[-1:])[0][0]
        more, n_pass = _layer_legs(layer, k, _nearest_order(layer, patch, here), n_pass)
        if legs:
            legs.append(_Leg(np.stack([legs[-1].pq[-1], more[0].pq[0]]), False, "transit", k))
        legs += more
    layout = CoverageLayout(
        surface=surface,
        patch=patch,
        region=region,
        spacing_m=spacing,
        overspray_m=overspray,
        layers=tuple(layers),
        passes=n_pass - 1,
        extent=np.zeros((2, 2)),
    )
    return _assemble(legs, layout, step_m)


def _densify(pq: FloatArray, step: float) -> FloatArray:
    out = [pq[:1]]
    for a, b in itertools.pairwise(pq):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def _assemble(legs: list[_Leg], layout: CoverageLayout, step_m: float) -> CoveragePath:
    """Join the legs into vertices (densified on curved patches), map them onto the
    surface and fill the points a mesh does not have (spray off there)."""
    patch = layout.patch
    pieces: list[FloatArray] = []
    flags: list[NDArray[np.bool_]] = []
    layer_of: list[NDArray[np.int64]] = []
    spans: list[tuple[int, int]] = []
    labels: list[str] = []
    n = 0
    for leg in legs:
        pq = _densify(leg.pq, step_m) if patch.curved else leg.pq
        if pieces and np.allclose(pq[0], pieces[-1][-1], rtol=0, atol=1e-12):
            pq = pq[1:]
            first = n - 1
        else:
            first = n
        if len(pq) == 0:
            continue
        pieces.append(pq)
        flags.append(np.full(len(pq), leg.spray))
        layer_of.append(np.full(len(pq), max(leg.layer, 0)))
        n += len(pq)
        spans.append((first, n - 1))
        labels.append(leg.label)
    pq = np.concatenate(pieces)
    # the spray of the segment from vertex i is its leg's: the leg that holds vertex i+1
    seg = np.concatenate(flags)[1:]
    P, N, ok = patch.to3d(pq)
    if not ok.any():
        raise SceneError(_WHERE, f"no pass lands on the surface {layout.surface!r}")
    if not ok.all():
        seg = seg & ok[:-1] & ok[1:]
        idx = np.arange(len(pq))
        for a in range(3):
            P[~ok, a] = np.interp(idx[~ok], idx[ok], P[ok, a])
            N[~ok, a] = np.interp(idx[~ok], idx[ok], N[ok, a])
        N /= np.linalg.norm(N, axis=1, keepdims=True)
    layers = np.concatenate(layer_of)
    across = np.empty_like(P)
    for k, layer in enumerate(layout.layers):
        m = layers == k
        t1, t2 = patch.tangents(pq[m]) if m.any() else (np.zeros((0, 3)), np.zeros((0, 3)))
        s, c = math.sin(layer.angle), math.cos(layer.angle)
        across[m] = -s * t1 + c * t2
    extent = np.stack([pq.min(axis=0), pq.max(axis=0)])
    layout = dataclasses.replace(layout, extent=extent, cache={})
    corners = np.unique(np.array([i for span in spans for i in span], dtype=np.int64))
    return CoveragePath(
        points=P,
        directions=-N,
        across=across,
        spray=np.append(seg, False),
        corners=corners,
        legs=tuple((a, b, lab) for (a, b), lab in zip(spans, labels)),
        layout=layout,
    )


__all__ = [
    "MAX_LINES",
    "CoverageLayout",
    "CoveragePath",
    "CylinderPatch",
    "FlatPatch",
    "Layer",
    "MeshPatch",
    "Region",
    "generate",
    "patch_and_region",
    "polygon_area",
    "raster_layer",
]
