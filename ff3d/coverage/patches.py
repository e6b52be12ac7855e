"""Work-surface patches and coverage regions (``path.coverage``).

The region lives in a two-dimensional parameter plane of its surface, a *patch*: a flat
face's own plane (:class:`FlatPatch`), a cylinder's side unrolled into (arc length,
height) (:class:`CylinderPatch`), or a mesh's triangles projected onto their mean plane
(:class:`MeshPatch`: the passes are mapped back onto the mesh by casting rays along the
mean normal, so that each pass is the mesh cut by one plane, the plane slicer's idea).
:func:`patch_and_region` makes both from a scene's coverage section; the passes over them
are :mod:`ff3d.coverage.rasters`'s. Every formula and choice: docs/coverage.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d.errors import SceneError
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import WAYPOINT_SNAP_M, SceneGeometry
from ff3d.scene.model import CoverageSpec

#: A face of a mesh region must face within this of the region's mean normal (cosine).
MIN_FACING = 0.25

#: Where a coverage section sits in a scene file (the prefix of its errors).
SCENE_KEY = "path.coverage"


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
                f"{SCENE_KEY}.region[{i}]",
                f"{d:.4f} m from work surface {surface!r} (a region's points must be on it, "
                f"within {WAYPOINT_SNAP_M * 1000:.0f} mm)",
            )
        out.append(q)
    return np.array(out)


def _polygon_region(P: FloatArray, exact_area: bool) -> Region:
    if polygon_area(P) < 0:
        P = P[::-1].copy()
    _check_simple(P, f"{SCENE_KEY}.region")
    area = polygon_area(P)
    if area < 1e-8:
        raise SceneError(f"{SCENE_KEY}.region", f"the polygon encloses no area ({area:.2e} m²)")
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
    if spec.faces_facing is not None:
        raise SceneError(
            f"{SCENE_KEY}.faces_facing",
            "faces facing one way make several patches (ff3d.coverage.facing), not one",
        )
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
                f"{SCENE_KEY}.region[{k}]",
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
            f"{SCENE_KEY}.region[{k}]",
            f"on {'an end' if on_cap[k] else 'the side'} of cylinder {surface!r}, region[0] "
            f"on {'an end' if on_cap[0] else 'the side'}: a region is on one face",
        )
    phi = np.arctan2(local[:, 1], local[:, 0])
    phi0 = math.atan2(float(np.sin(phi).mean()), float(np.cos(phi).mean()))
    patch = CylinderPatch(T, r, h / 2, phi0)
    pq = patch.to2d(points)
    if np.any(np.abs(np.diff(np.append(pq[:, 0], pq[0, 0]))) > math.pi * r):
        raise SceneError(
            f"{SCENE_KEY}.region", f"the region wraps more than half way round cylinder {surface!r}"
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
            f"{SCENE_KEY}.faces[{int(bad[0])}]",
            f"no triangle {int(faces[bad[0]])}: the mesh of {geometry.scene.obstacles[i].name!r} has {nf}",
        )
    areas = world.area_faces[faces]
    normal = (world.face_normals[faces] * areas[:, None]).sum(axis=0)
    if np.linalg.norm(normal) < 1e-12:
        raise SceneError(f"{SCENE_KEY}.faces", "the triangles face every way (no mean normal)")
    normal /= np.linalg.norm(normal)
    away = np.nonzero(world.face_normals[faces] @ normal <= MIN_FACING)[0]
    if len(away):
        ang = math.degrees(math.acos(MIN_FACING))
        raise SceneError(
            f"{SCENE_KEY}.faces[{int(away[0])}]",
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
        raise SceneError(
            f"{SCENE_KEY}.region", "the region's points face every way (no mean normal)"
        )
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


__all__ = [
    "MIN_FACING",
    "CylinderPatch",
    "FlatPatch",
    "MeshPatch",
    "Patch",
    "Pt",
    "Region",
    "patch_and_region",
    "polygon_area",
]
