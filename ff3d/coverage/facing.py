"""A coverage target of several patches: ``path.coverage.faces_facing`` (every triangle of
the work surface facing within an angle of a direction), split into patches that each
face one way, and paths over several patches joined by transits clear of the work.

- :func:`facing_parts`: the triangles selected (those in contact with another obstacle
  left out: they cannot be painted), grown into patches across edges whose normals stay
  within :data:`CREASE_RAD` of the patch's first triangle (each then faces one way, the
  rule of :mod:`ff3d.coverage.patches`); a flat patch is a :class:`FlatPatch` cut to its
  outline, a curved one a :class:`MeshPatch` of its own triangles;
- :class:`UnionPatch`: the patches laid side by side ("unfolded", each as seen from the
  front, its up along world z where it can be), the parameter plane of the whole target,
  on which the coat's map of all of them is drawn;
- :func:`union_layout`: the layout of the whole target (its ``parts`` the patches'
  layouts; :mod:`ff3d.coverage.surface` lays one map over all of them);
- :func:`join_paths`: patch paths in one path, each transit from one to the next lifted
  off the surface, out in front of the whole target and back (spray off);
- :func:`generate_facing`: the path over every patch of a ``faces_facing`` target, each
  a raster as :mod:`ff3d.coverage.rasters` makes one, visited nearest first.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from ff3d.coverage.fitted import (
    EDGE_LEAN_RAD,
    EDGE_LINE_M,
    PASS_END_M,
    fitted_layer,
    fitted_layers,
)
from ff3d.coverage.patches import (
    MIN_FACING,
    SCENE_KEY,
    FlatPatch,
    MeshPatch,
    Patch,
    Region,
    _boundary_loops,
    patch_and_region,
    polygon_area,
)
from ff3d.coverage.rasters import (
    CoverageLayout,
    CoveragePath,
    Layer,
    pass_angle,
    raster_layers,
    raster_path,
)
from ff3d.errors import SceneError
from ff3d.geometry.transforms import FloatArray
from ff3d.scene import SceneGeometry
from ff3d.scene.model import CoverageSpec

#: A patch grows across an edge to a triangle whose normal is within this of the
#: patch's first triangle's (rad): its triangles then face within twice this of each
#: other, well inside the one-way rule (:data:`ff3d.coverage.patches.MIN_FACING`).
CREASE_RAD = math.radians(30.0)
#: A triangle whose centre, this far out along its normal, is inside another obstacle
#: is in contact with it (a web's edge under a flange): not a target (m).
CONTACT_M = 1e-3
#: Transits leave a surface this far along its normal before they move on (m).
LIFT_M = 0.10
#: ... and pass this far in front of the whole target (m): clear of what stands proud
#: of it (a flange beside a web), so that an arm can turn its joints there.
FRONT_M = 0.30
#: Between the patches laid side by side on the unfolded plane (m).
UNFOLD_GAP_M = 0.05
#: Flat: normals within this (rad) and vertices within this of one plane (m).
FLAT_RAD, FLAT_M = 1e-6, 1e-6
#: A flat patch's edge is *closed* where, this far beyond it in its plane (and
#: :data:`CONTACT_M` in front), there is an obstacle (an inside corner, a flange), else
#: *open* (a free edge): its raster is fitted to them (:mod:`ff3d.coverage.fitted`).
PROBE_M = 5e-3


@dataclass(frozen=True, eq=False)
class UnionPatch:
    """Several patches laid side by side on one plane (unfolded): part k's base
    coordinates ``(p, q)`` are at ``(p, q) + offsets[k]``, its ``p`` in ``spans[k]``.

    Attributes:
        parts: the patches. names: what each is called in messages (``patch 3 (facing
            +x)``). normals: ``(P, 3)`` each one's mean outward normal.
        offsets: ``(P, 2)`` m. spans: ``(P, 2)`` each part's ``[p_min, p_max]`` unfolded.
    """

    parts: tuple[Any, ...]
    names: tuple[str, ...]
    normals: FloatArray
    offsets: FloatArray
    spans: FloatArray
    curved: bool = True  # the coat searches a fifth farther, as on a curved surface
    clip: None = None

    def part_of(self, pq: FloatArray) -> NDArray[np.int64]:
        """``(n,)`` the part each unfolded point ``(n, 2)`` belongs to (the nearest span)."""
        p = np.asarray(pq, dtype=np.float64).reshape(-1, 2)[:, 0]
        gap = np.maximum(self.spans[None, :, 0] - p[:, None], p[:, None] - self.spans[None, :, 1])
        return np.asarray(np.argmin(np.maximum(gap, 0.0), axis=1), dtype=np.int64)

    def to3d(self, pq: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        pq = np.asarray(pq, dtype=np.float64).reshape(-1, 2)
        P, N, ok = np.zeros((len(pq), 3)), np.zeros((len(pq), 3)), np.zeros(len(pq), bool)
        k = self.part_of(pq)
        for i, part in enumerate(self.parts):
            m = k == i
            if m.any():
                P[m], N[m], ok[m] = part.to3d(pq[m] - self.offsets[i])
        return P, N, ok

    def to2d(self, points: FloatArray) -> FloatArray:
        """Unfolded coordinates of points on (or near) the surface: in the part whose
        surface is nearest."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        best = np.full(len(pts), np.inf)
        out = np.zeros((len(pts), 2))
        for i, part in enumerate(self.parts):
            uv = part.to2d(pts)
            back, _, ok = part.to3d(uv)
            d = np.where(ok, np.linalg.norm(back - pts, axis=1), np.inf)
            lo, hi = self.spans[i] - self.offsets[i, 0]
            d = d + np.maximum(0.0, np.maximum(lo - uv[:, 0], uv[:, 0] - hi))
            better = d < best
            best[better], out[better] = d[better], uv[better] + self.offsets[i]
        return out

    def tangents(self, pq: FloatArray) -> tuple[FloatArray, FloatArray]:
        pq = np.asarray(pq, dtype=np.float64).reshape(-1, 2)
        t1, t2 = np.zeros((len(pq), 3)), np.zeros((len(pq), 3))
        k = self.part_of(pq)
        for i, part in enumerate(self.parts):
            m = k == i
            if m.any():
                t1[m], t2[m] = part.tangents(pq[m] - self.offsets[i])
        return t1, t2


def _axes(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """In-plane axes ``e1, e2`` of a face with normal ``n``, ``e1 x e2 = n``: e2 along
    world z made normal to n (up, as the face is seen from the front), else world y."""
    for up in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])):
        e2 = up - (up @ n) * n
        if np.linalg.norm(e2) > 0.1:
            e2 /= np.linalg.norm(e2)
            return np.cross(e2, n), e2
    raise AssertionError("unreachable: z and y cannot both be along one normal")


def _convex_hull(P: FloatArray) -> FloatArray:
    """The convex hull ``(m, 2)`` of points ``(n, 2)``, counter-clockwise (monotone chain)."""
    pts = sorted({(round(float(x), 12), round(float(y), 12)) for x, y in P})

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while (
                len(out) >= 2
                and (
                    (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                    - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])
                )
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


def _in_contact(geometry: SceneGeometry, i: int, world: trimesh.Trimesh, faces: NDArray[np.int64]) -> NDArray[np.bool_]:  # fmt: skip
    """``(len(faces),)``: the triangle touches another obstacle (its centre, moved
    :data:`CONTACT_M` out along its normal, is inside one)."""
    probe = world.triangles_center[faces] + CONTACT_M * world.face_normals[faces]
    hidden = np.zeros(len(faces), dtype=bool)
    for j in range(len(geometry.scene.obstacles)):
        if j != i:
            other = geometry.world_mesh(j)
            lo, hi = other.bounds
            near = np.all((probe >= lo - 1e-9) & (probe <= hi + 1e-9), axis=1)
            if near.any():
                hidden[near] |= other.contains(probe[near])
    return hidden


def _grow(world: trimesh.Trimesh, selected: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """The selected triangles in groups: each grown from its largest triangle across
    shared edges to triangles within :data:`CREASE_RAD` of that one's normal."""
    chosen = set(int(f) for f in selected)
    neighbours: dict[int, list[int]] = {f: [] for f in chosen}
    for a, b in world.face_adjacency:
        if int(a) in chosen and int(b) in chosen:
            neighbours[int(a)].append(int(b))
            neighbours[int(b)].append(int(a))
    order = sorted(chosen, key=lambda f: (-float(world.area_faces[f]), f))
    left, groups, cos_crease = set(chosen), [], math.cos(CREASE_RAD)
    for seed in order:
        if seed not in left:
            continue
        n0 = world.face_normals[seed]
        group, todo = [seed], [seed]
        left.discard(seed)
        while todo:
            f = todo.pop()
            for g in neighbours[f]:
                if g in left and float(world.face_normals[g] @ n0) >= cos_crease:
                    left.discard(g)
                    group.append(g)
                    todo.append(g)
        groups.append(np.array(sorted(group), dtype=np.int64))
    return groups


def _facing_name(k: int, n: FloatArray) -> str:
    axis = int(np.argmax(np.abs(n)))
    if abs(n[axis]) > 1 - 1e-6:
        return f"patch {k + 1} (facing {'+' if n[axis] > 0 else '-'}{'xyz'[axis]})"
    return f"patch {k + 1} (facing [{n[0]:.2f}, {n[1]:.2f}, {n[2]:.2f}])"


def _inside_any(geometry: SceneGeometry, points: FloatArray) -> NDArray[np.bool_]:
    """``(n,)``: the point is inside one of the scene's obstacles (the surface included)."""
    out = np.zeros(len(points), dtype=bool)
    for j in range(len(geometry.scene.obstacles)):
        mesh = geometry.world_mesh(j)
        lo, hi = mesh.bounds
        near = np.all((points >= lo - 1e-9) & (points <= hi + 1e-9), axis=1) & ~out
        if near.any():
            out[near] = mesh.contains(points[near])
    return out


def _closed_edges(geometry: SceneGeometry, patch: FlatPatch, clip: FloatArray) -> NDArray[np.bool_]:
    """``(m,)``: which edges of the patch's counter-clockwise ``clip`` (m, 2) are closed
    (an obstacle just beyond them: probed at five points along each)."""
    a, b = clip, np.roll(clip, -1, axis=0)
    t = b - a
    out2 = np.stack([t[:, 1], -t[:, 0]], axis=1) / np.linalg.norm(t, axis=1, keepdims=True)
    f = np.linspace(0.1, 0.9, 5)
    pts2 = a[:, None] + f[None, :, None] * t[:, None]  # (m, 5, 2)
    P, _, _ = patch.to3d(pts2.reshape(-1, 2))
    out3 = out2[:, None, 0, None] * patch.e1 + out2[:, None, 1, None] * patch.e2  # (m, 1, 3)
    probe = P.reshape(len(clip), 5, 3) + PROBE_M * out3 + CONTACT_M * patch.normal
    return np.asarray(_inside_any(geometry, probe.reshape(-1, 3)).reshape(len(clip), 5).any(axis=1))


def _part(
    geometry: SceneGeometry, world: trimesh.Trimesh, faces: NDArray[np.int64]
) -> tuple[Patch, Region, FloatArray, NDArray[np.bool_] | None]:
    """One group of triangles as a patch, its region, its mean normal and (a flat one)
    which edges of its outline are closed."""
    areas = world.area_faces[faces]
    normal = (world.face_normals[faces] * areas[:, None]).sum(axis=0)
    normal /= np.linalg.norm(normal)
    centre = (world.triangles_center[faces] * areas[:, None]).sum(axis=0) / areas.sum()
    e1, e2 = _axes(normal)
    vids = np.unique(world.faces[faces])
    flat = bool(
        np.all(world.face_normals[faces] @ normal >= math.cos(FLAT_RAD))
        and np.all(np.abs((world.vertices[vids] - centre) @ normal) <= FLAT_M)
    )
    closed = None
    if flat:
        base = FlatPatch(origin=centre, e1=e1, e2=e2)
        hull = _convex_hull(base.to2d(world.vertices[vids]))
        patch: Patch = FlatPatch(origin=centre, e1=e1, e2=e2, clip=hull)
        closed = _closed_edges(geometry, base, hull)
    else:
        sub = trimesh.Trimesh(world.vertices, world.faces[faces], process=False)
        sub.remove_unreferenced_vertices()
        patch = MeshPatch(mesh=sub, faces=faces, origin=centre, e1=e1, e2=e2)
    tris = tuple(patch.to2d(world.triangles[f]) for f in faces)
    tris = tuple(t if polygon_area(t) >= 0 else t[::-1].copy() for t in tris)
    outline = tuple(
        patch.to2d(world.vertices[loop]) for loop in _boundary_loops(world.faces[faces])
    )
    region = Region(polygons=tris, outline=outline, area_m2=float(areas.sum()), faces=faces)
    return patch, region, normal, closed


@dataclass(frozen=True, eq=False)
class FacingParts:
    """A ``faces_facing`` target: its patches and regions, their names and normals,
    which edges of each flat patch's outline (its ``clip``) are closed (None: a curved
    one), and the direction it faces (the transits pass in front of it along that)."""

    patches: tuple[Patch, ...]
    regions: tuple[Region, ...]
    names: tuple[str, ...]
    normals: FloatArray
    closed: tuple[NDArray[np.bool_] | None, ...]
    facing: FloatArray

    def __len__(self) -> int:
        return len(self.patches)


def facing_parts(spec: CoverageSpec, geometry: SceneGeometry, surface: str) -> FacingParts:
    """The patches of ``spec.faces_facing`` on ``surface``, largest first.

    Raises:
        SceneError: no triangle of the surface faces that way (or every one that does
            touches another obstacle).
    """
    ff = spec.faces_facing
    assert ff is not None
    i = geometry.obstacles.index(surface)
    world = geometry.world_mesh(i)
    n = np.asarray(ff.normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    selected = np.nonzero(world.face_normals @ n >= math.cos(ff.max_angle_rad) - 1e-9)[0]
    selected = selected[~_in_contact(geometry, i, world, selected)]
    if len(selected) == 0:
        raise SceneError(
            f"{SCENE_KEY}.faces_facing",
            f"no triangle of {surface!r} faces within {ff.max_angle_deg:g} deg of "
            f"{list(ff.normal)} (apart from those touching another obstacle)",
        )
    made = [_part(geometry, world, g) for g in _grow(world, selected)]
    made.sort(key=lambda m: -float(m[1].area_m2 or 0.0))
    normals = np.array([m[2] for m in made])
    for k, (_, region, normal, _) in enumerate(made):
        tri_n = world.face_normals[region.faces]
        if np.any(tri_n @ normal <= MIN_FACING):  # the crease rule makes this impossible
            raise AssertionError(f"patch {k + 1} does not face one way")
    return FacingParts(
        patches=tuple(m[0] for m in made),
        regions=tuple(m[1] for m in made),
        names=tuple(_facing_name(k, m[2]) for k, m in enumerate(made)),
        normals=normals,
        closed=tuple(m[3] for m in made),
        facing=n,
    )


def part_layers(
    spec: CoverageSpec,
    parts: FacingParts,
    k: int,
    spacing: float,
    overspray: tuple[float, float],
    *,
    fan: bool = False,
) -> list[Layer]:
    """Part k's rasters: a curved part's as :func:`ff3d.coverage.rasters.raster_layers`
    makes them; a flat part's fitted to its edges (:func:`fitted_layers`; ``fan``: the
    spray is a fan, whose long axis must lie across each raster's own passes)."""
    patch, region, closed = parts.patches[k], parts.regions[k], parts.closed[k]
    if closed is None:
        return raster_layers(spec, patch, region, spacing, overspray)
    angle = pass_angle(spec, patch, region)
    angles = [angle] + ([angle + math.pi / 2] if spec.pattern == "crosshatch" else [])
    assert patch.clip is not None  # a flat part is cut to its outline
    return [
        layer
        for a in angles
        for layer in fitted_layers(region, patch.clip, closed, a, spacing, overspray, fan=fan)
    ]


def target_parts(spec: CoverageSpec, geometry: SceneGeometry, surface: str) -> FacingParts:
    """The coverage target as parts: a ``faces_facing`` target's patches
    (:func:`facing_parts`), or the one patch of a region, face or faces (closed edges
    unknown: its raster is :func:`ff3d.coverage.rasters.raster_layers`')."""
    if spec.faces_facing is not None:
        return facing_parts(spec, geometry, surface)
    patch, region = patch_and_region(spec, geometry, surface)
    pts = np.concatenate(region.polygons)
    n = patch.to3d((0.5 * (pts.min(axis=0) + pts.max(axis=0)))[None])[1][0]
    return FacingParts(
        patches=(patch,), regions=(region,), names=("the region",), normals=n[None],
        closed=(None,), facing=n,
    )  # fmt: skip


def _region_box(region: Region) -> FloatArray:
    pts = np.concatenate(region.polygons)
    return np.stack([pts.min(axis=0), pts.max(axis=0)])


def unfold(parts: FacingParts) -> UnionPatch:
    """The parts laid side by side, left to right as the target is seen from its front
    (along ``-facing``, world z up), each at its height above its centre."""
    up = np.array([0.0, 0.0, 1.0]) if abs(parts.facing[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(up, parts.facing)
    right /= np.linalg.norm(right)
    centres = []
    for patch, region in zip(parts.patches, parts.regions):
        box = _region_box(region)
        centres.append(patch.to3d(box.mean(axis=0, keepdims=True))[0][0])
    order = np.argsort([float(c @ right) for c in centres], kind="stable")
    offsets = np.zeros((len(parts), 2))
    spans = np.zeros((len(parts), 2))
    cursor = 0.0
    for k in order:
        box = _region_box(parts.regions[k])
        height = float(centres[k] @ up)
        offsets[k] = (cursor - box[0, 0], height - 0.5 * (box[0, 1] + box[1, 1]))
        spans[k] = (cursor, cursor + box[1, 0] - box[0, 0])
        cursor = spans[k, 1] + UNFOLD_GAP_M
    return UnionPatch(
        parts=parts.patches, names=parts.names, normals=parts.normals, offsets=offsets,
        spans=spans,
    )  # fmt: skip


def union_layout(
    surface: str,
    parts: FacingParts,
    union: UnionPatch,
    layers: Sequence[Sequence[Layer]],
    *,
    spacing: float,
    overspray: tuple[float, float],
) -> CoverageLayout:
    """The layout of the whole target: one region on the unfolded plane, and each part's
    own layout (``parts``: its rasters ``layers[k]``, its map over its whole region)."""
    own = []
    for k, (patch, region) in enumerate(zip(parts.patches, parts.regions)):
        own.append(
            CoverageLayout(
                surface=surface,
                patch=patch,
                region=region,
                spacing_m=spacing,
                overspray_m=overspray,
                layers=tuple(layers[k]),
                passes=sum(len(layer.lines) for layer in layers[k]),
                extent=_region_box(region),
            )
        )
    shifted = [
        (tuple(P + union.offsets[k] for P in r.polygons), tuple(L + union.offsets[k] for L in r.outline))
        for k, r in enumerate(parts.regions)
    ]  # fmt: skip
    region = Region(
        polygons=tuple(P for polys, _ in shifted for P in polys),
        outline=tuple(L for _, loops in shifted for L in loops),
        area_m2=float(sum(r.area_m2 or 0.0 for r in parts.regions)),
        faces=np.concatenate(faces)
        if (faces := [r.faces for r in parts.regions if r.faces is not None])
        else None,
    )
    lo = np.min([union.offsets[k] + _region_box(r)[0] for k, r in enumerate(parts.regions)], axis=0)
    hi = np.max([union.offsets[k] + _region_box(r)[1] for k, r in enumerate(parts.regions)], axis=0)
    return CoverageLayout(
        surface=surface, patch=union, region=region, spacing_m=spacing, overspray_m=overspray,
        layers=(), passes=sum(p.passes for p in own), extent=np.stack([lo, hi]), parts=tuple(own),
    )  # fmt: skip


def _transit(
    a: FloatArray, da: FloatArray, na: FloatArray, b: FloatArray, db: FloatArray,
    nb: FloatArray, facing: FloatArray, front: float,
) -> tuple[FloatArray, FloatArray, int, int]:  # fmt: skip
    """The inner vertices ``(k, 3)`` of a transit from ``a`` (outward normal ``na``) to
    ``b``: off the surface by :data:`LIFT_M`, out to ``front`` along ``facing``, over,
    back in; their planned stream directions (``a``'s until in front, then ``b``'s); and
    which two of them start and end the move in front."""
    a1, b1 = a + LIFT_M * na, b + LIFT_M * nb
    a2 = a1 + max(0.0, front - float(a1 @ facing)) * facing
    b2 = b1 + max(0.0, front - float(b1 @ facing)) * facing
    pts: list[FloatArray] = []
    dirs: list[FloatArray] = []
    at: list[int] = []
    for p, d in ((a1, da), (a2, da), (b2, db), (b1, db)):
        if np.linalg.norm(p - (pts[-1] if pts else a)) > 1e-6:
            pts.append(p)
            dirs.append(d)
        at.append(len(pts) - 1)
    if pts and np.linalg.norm(b - pts[-1]) <= 1e-6:
        pts.pop(), dirs.pop()
        at = [min(x, len(pts) - 1) for x in at]
    return np.array(pts).reshape(-1, 3), np.array(dirs).reshape(-1, 3), at[1], at[2]


#: The label of a transit's move in front of the work (a station's plan may change the
#: arm's configuration there: :mod:`ff3d.stations.assemble`).
IN_FRONT = "in front of the work"


def join_paths(
    pieces: Sequence[tuple[str, CoveragePath]], layout: CoverageLayout, facing: FloatArray, front: float
) -> CoveragePath:  # fmt: skip
    """The paths of several parts (``(name, path)`` in the order visited) as one path
    over ``layout``, each transit between two clear of the work (:func:`_transit`, in
    front of the plane ``x . facing = front``); every leg's label names its part, a
    transit's three legs say ``off the surface``, :data:`IN_FRONT` and ``onto``."""
    P: list[FloatArray] = []
    D: list[FloatArray] = []
    X: list[FloatArray] = []
    S: list[NDArray[np.bool_]] = []
    corners: list[NDArray[np.int64]] = []
    legs: list[tuple[int, int, str]] = []
    n = 0
    for name, cp in pieces:
        if P:
            a, b = P[-1][-1], cp.points[0]
            mid, dirs, i2, j2 = _transit(a, D[-1][-1], -D[-1][-1], b, cp.directions[0], -cp.directions[0], facing, front)  # fmt: skip
            S[-1][-1] = False
            P.append(mid)
            D.append(dirs)
            X.append(np.repeat(X[-1][-1:], len(mid), axis=0))
            S.append(np.zeros(len(mid), dtype=bool))
            ends = [n - 1, n + i2, n + j2, n + len(mid)]
            for (f, t), what in zip(itertools.pairwise(ends), ("off the surface", IN_FRONT, f"onto {name}")):  # fmt: skip
                if t > f:
                    legs.append((f, t, f"transit to {name}: {what}"))
            corners.append(np.array(ends, dtype=np.int64))
            n += len(mid)
        P.append(cp.points)
        D.append(cp.directions)
        X.append(cp.across)
        S.append(cp.spray.copy())
        corners.append(cp.corners + n)
        legs += [(f + n, last + n, f"{name}: {label}") for f, last, label in cp.legs]
        n += len(cp.points)
    spray = np.concatenate(S)
    spray[-1] = False
    return CoveragePath(
        points=np.concatenate(P), directions=np.concatenate(D), across=np.concatenate(X),
        spray=spray, corners=np.unique(np.concatenate(corners)), legs=tuple(legs),
        layout=layout,
    )  # fmt: skip


def front_tilted(normals: FloatArray, facing: FloatArray, tilt_max: float) -> FloatArray:
    """``(n, 3)`` stream directions into a surface of outward ``normals`` ``(n, 3)``,
    each turned from its normal towards ``facing`` (the way the whole target faces) by
    the angle between the two, at most ``tilt_max`` (rad): a face that turns away from
    the front (a stiffener's side beside the web) is sprayed from the front's side, the
    gun clear of the inside corner; a face that faces the front is sprayed square on."""
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    m = np.asarray(facing, dtype=np.float64)
    side = m[None] - (n @ m)[:, None] * n
    length = np.linalg.norm(side, axis=1)
    angle = np.arccos(np.clip(n @ m, -1.0, 1.0))
    tau = np.where(length > 1e-9, np.minimum(angle, tilt_max), 0.0)
    side = side / np.where(length > 1e-9, length, 1.0)[:, None]
    return np.asarray(-(np.cos(tau)[:, None] * n + np.sin(tau)[:, None] * side))


def leaned(d: FloatArray, normals: FloatArray, planned: FloatArray) -> FloatArray:
    """``d`` (n, 3) turned as the raster's ``planned`` directions are from square on
    (``-normals``): an edge pass's lean kept on the front-tilted stream (Rodrigues'
    rotation taking ``-normals`` to ``planned``)."""
    a = -normals
    axis = np.cross(a, planned)
    c = np.einsum("ij,ij->i", a, planned)[:, None]
    k = axis / (1.0 + np.maximum(c, -1.0 + 1e-12))
    return np.asarray(d * c + np.cross(axis, d) + k * np.einsum("ij,ij->i", axis, d)[:, None])


def front_of(parts: FacingParts) -> float:
    """Where transits pass: :data:`FRONT_M` in front of the whole target along its facing."""
    far = max(float(np.max(r_pts @ parts.facing)) for r_pts in (
        p.to3d(np.concatenate(r.polygons))[0] for p, r in zip(parts.patches, parts.regions)
    ))  # fmt: skip
    return far + FRONT_M


def visit_order(parts: FacingParts, start: FloatArray, which: Sequence[int] | None = None) -> list[int]:  # fmt: skip
    """The parts (all, or ``which``) nearest first from ``start``, each next the nearest
    to the last (by their regions' centres)."""
    left = list(range(len(parts))) if which is None else list(which)
    centres = {
        k: parts.patches[k].to3d(_region_box(parts.regions[k]).mean(axis=0, keepdims=True))[0][0]
        for k in left
    }
    here, order = np.asarray(start, dtype=np.float64), []
    while left:
        k = min(left, key=lambda j: (float(np.linalg.norm(centres[j] - here)), j))
        order.append(k)
        left.remove(k)
        here = centres[k]
    return order


def generate_facing(
    spec: CoverageSpec,
    geometry: SceneGeometry,
    surface: str,
    *,
    spacing: float,
    overspray: tuple[float, float],
    step_m: float,
) -> CoveragePath:
    """The path over every patch of a ``faces_facing`` target: each patch's raster (as
    :func:`ff3d.coverage.rasters.generate` makes one), nearest first from ``start`` (or
    the robot's base), joined by transits clear of the work."""
    parts = facing_parts(spec, geometry, surface)
    union = unfold(parts)
    fan = geometry.scene.spray.model == "elliptic_beta"
    layers = [part_layers(spec, parts, k, spacing, overspray, fan=fan) for k in range(len(parts))]
    layout = union_layout(surface, parts, union, layers, spacing=spacing, overspray=overspray)
    here = (
        np.asarray(spec.start, dtype=np.float64)
        if spec.start is not None
        else geometry.scene.robot.T_world_base[:3, 3]
    )
    pieces = []
    for k in visit_order(parts, here):
        cp = raster_path(
            surface, parts.patches[k], parts.regions[k], layers[k], spacing=spacing,
            overspray=overspray, start=here, edge_pass=spec.edge_pass, step_m=step_m,
        )  # fmt: skip
        pieces.append((parts.names[k], cp))
        here = cp.points[-1]
    return join_paths(pieces, layout, parts.facing, front_of(parts))


__all__ = [
    "CONTACT_M",
    "CREASE_RAD",
    "EDGE_LEAN_RAD",
    "EDGE_LINE_M",
    "FRONT_M",
    "IN_FRONT",
    "LIFT_M",
    "PASS_END_M",
    "FacingParts",
    "UnionPatch",
    "facing_parts",
    "fitted_layer",
    "fitted_layers",
    "front_of",
    "front_tilted",
    "generate_facing",
    "join_paths",
    "leaned",
    "part_layers",
    "target_parts",
    "unfold",
    "union_layout",
    "visit_order",
]
