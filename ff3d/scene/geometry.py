"""A scene's geometry: obstacle meshes in their own frames with their BVHs, and the
work-surface queries (closest point, projection, normal) that paths are built with.

Meshes are cached by what they depend on (shape, size, file, inline bytes), not by
pose, so moving an obstacle rebuilds nothing. A box's and a cylinder's triangles are
made without trimesh (:mod:`ff3d.geometry.primitives`, equal to trimesh's): a scene of
primitives is planned and checked without importing it, and its trimesh meshes
(:attr:`SceneGeometry.meshes`, what the viewer, the exporters and coverage use) are made
when first asked for.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ff3d.data import resolve_inside, scenes_dir
from ff3d.errors import DataPathError, MeshError, SceneError
from ff3d.geometry import transforms as tf
from ff3d.geometry.bvh import MeshBVH, ObstacleSet
from ff3d.geometry.cloud import CloudIndex
from ff3d.geometry.primitives import box_triangles, cylinder_triangles
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.model import ObstacleSpec, Scene

if TYPE_CHECKING:
    import trimesh

    from ff3d.scene.scans.obstacle import CloudObstacle


@dataclass(frozen=True, eq=False)
class Solid:
    """One obstacle's triangles in its own frame: ``vertices`` (V, 3) m, ``faces`` (F, 3),
    their BVH, and the trimesh mesh where trimesh made them (a sphere, a mesh file)."""

    vertices: FloatArray
    faces: NDArray[np.int64]
    bvh: MeshBVH
    spec_json: str
    made_by_trimesh: Any = None

    @property
    def closed(self) -> bool:
        """Watertight (a box or a cylinder is, by construction)."""
        m = self.made_by_trimesh
        return True if m is None else bool(m.is_watertight)

    @property
    def convex(self) -> bool:
        """Convex (a box or a cylinder is, by construction)."""
        m = self.made_by_trimesh
        return True if m is None else bool(m.is_convex)

    def mesh(self) -> trimesh.Trimesh:
        """The trimesh mesh (made by trimesh's own functions for a box or a cylinder)."""
        if self.made_by_trimesh is not None:
            return self.made_by_trimesh
        return _trimesh_primitive(self.spec_json)


@lru_cache(maxsize=256)
def _trimesh_primitive(spec_json: str) -> trimesh.Trimesh:
    import trimesh

    spec = json.loads(spec_json)
    if spec["shape"] == "box":
        return trimesh.creation.box(extents=spec["size"])
    if spec["shape"] == "cylinder":
        return trimesh.creation.cylinder(
            radius=spec["size"][0], height=spec["size"][1], sections=spec["sections"]
        )
    # an icosphere whose edge length is about that of the requested sections
    subdiv = int(np.clip(round(math.log2(max(spec["sections"], 8) / 5.0)), 1, 6))
    return trimesh.creation.icosphere(subdivisions=subdiv, radius=spec["size"][0])


def _mesh_file(spec: dict[str, Any], base_dir: str | None, mesh_data: bytes | None) -> Any:
    import trimesh

    if mesh_data is not None:
        data, fmt = io.BytesIO(mesh_data), spec["mesh_format"]
    else:
        data, fmt = (
            resolve_inside(
                Path(base_dir) if base_dir else scenes_dir(), spec["mesh_file"], "mesh file"
            ),
            None,
        )
    try:
        loaded = (
            trimesh.load(data, file_type=fmt, force="mesh")
            if fmt
            else trimesh.load(data, force="mesh")
        )
    except Exception as e:  # trimesh raises many types for unreadable files
        raise MeshError(f"cannot read the mesh: {e}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError("the file holds no triangles")
    mesh = loaded.copy()
    mesh.apply_scale(spec["mesh_scale"])
    return mesh


@lru_cache(maxsize=256)
def _solid_cached(key: str, spec_json: str, base_dir: str | None, mesh_data: bytes | None) -> Solid:
    spec = json.loads(spec_json)
    shape, size = spec["shape"], spec["size"]
    made = (
        box_triangles(size)
        if shape == "box"
        else cylinder_triangles(size[0], size[1], spec["sections"])
        if shape == "cylinder"
        else None
    )
    if made is not None:
        vertices, faces = made
        return Solid(vertices, faces, MeshBVH.build(vertices, faces), spec_json)
    mesh = (
        _trimesh_primitive(spec_json)
        if shape in ("box", "cylinder", "sphere")
        else _mesh_file(spec, base_dir, mesh_data)
    )
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    return Solid(vertices, np.asarray(mesh.faces, dtype=np.int64),
                 MeshBVH.build(mesh.vertices, mesh.faces), spec_json, mesh)  # fmt: skip


def obstacle_solid(spec: ObstacleSpec, base_dir: str | None = None, where: str = "") -> Solid:
    """The obstacle's triangles in its own frame and their BVH (cached by geometry, not
    pose). A cloud has none: :class:`SceneGeometry` holds its points and its fitted
    surface."""
    if spec.cloud is not None:
        raise SceneError(
            where or f"obstacle {spec.name!r}",
            "a point cloud has no mesh: use SceneGeometry(scene).clouds (its points, "
            "ff3d.scene.scans.view.cloud_view) and .meshes (its fitted work surface)",
        )
    spec_json = json.dumps(
        {
            "shape": spec.shape,
            "size": list(spec.size),
            "sections": spec.sections,
            "mesh_file": spec.mesh_file,
            "mesh_format": spec.mesh_format,
            "mesh_scale": spec.mesh_scale,
        }
    )
    try:
        return _solid_cached(
            spec.geometry_key(), spec_json, base_dir if spec.mesh_file else None, spec.mesh_data
        )
    except (MeshError, DataPathError) as e:
        raise SceneError(where or f"obstacle {spec.name!r}", str(e)) from None


def obstacle_mesh(
    spec: ObstacleSpec, base_dir: str | None = None, where: str = ""
) -> tuple[trimesh.Trimesh, MeshBVH]:
    """The obstacle's trimesh mesh in its own frame and its BVH (cached by geometry, not
    pose). A cloud has none: :class:`SceneGeometry` holds its points and its fitted
    surface."""
    solid = obstacle_solid(spec, base_dir, where)
    return solid.mesh(), solid.bvh


class SceneGeometry:
    """Obstacle meshes, their BVH set and work-surface queries for one scene.

    A cloud obstacle (docs/scans.md) is its points in ``obstacles`` (the fields and the
    exact check take the cloud), its entry of ``clouds`` (points, report, fitted surface),
    and, as a work surface, its fitted surface in ``meshes`` and ``surfaces`` (the set the
    work-surface queries use; the same set as ``obstacles`` when there is no cloud).
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.solids: list[Solid | None] = []  # None for a cloud
        bvhs: list[MeshBVH | CloudIndex] = []
        surfaces: list[MeshBVH | CloudIndex] = []
        self.clouds: list[CloudObstacle | None] = []
        self._meshes: list[trimesh.Trimesh] | None = None
        for i, o in enumerate(scene.obstacles):
            if o.cloud is not None:
                from ff3d.scene.scans.obstacle import cloud_obstacle

                c = cloud_obstacle(
                    o.cloud, scene.base_dir or scenes_dir(), work_surface=o.work_surface,
                    T_world_cloud=o.T_world_obstacle,
                    robot_at=scene.robot.T_world_base[:3, 3], where=f"obstacles[{i}].cloud",
                )  # fmt: skip
                self.clouds.append(c)
                self.solids.append(None)
                bvhs.append(c.index)
                surfaces.append(c.surface_bvh if c.surface_bvh is not None else c.index)
                continue
            solid = obstacle_solid(o, scene.base_dir, f"obstacles[{i}].mesh")
            self.solids.append(solid)
            bvhs.append(solid.bvh)
            surfaces.append(solid.bvh)
            self.clouds.append(None)
        names = [o.name for o in scene.obstacles]
        Ts = np.array([o.T_world_obstacle for o in scene.obstacles]).reshape(-1, 4, 4)
        self.obstacles = ObstacleSet.from_bvhs(names, bvhs, Ts)
        self.surfaces = (
            self.obstacles
            if all(c is None for c in self.clouds)
            else ObstacleSet.from_bvhs(names, surfaces, Ts)
        )
        self._check_painted_cloud()

    @property
    def meshes(self) -> list[trimesh.Trimesh]:
        """Each obstacle's trimesh mesh in its own frame (a cloud's: its fitted work surface,
        else an empty mesh), made when first asked for."""
        if self._meshes is None:
            from ff3d.scene.scans.obstacle import empty_mesh

            self._meshes = [
                s.mesh()
                if s is not None
                else c.surface.mesh
                if c is not None and c.surface is not None
                else empty_mesh()
                for s, c in zip(self.solids, self.clouds)
            ]
        return self._meshes

    def _check_painted_cloud(self) -> None:
        """A painted cloud inflated by its margin must stay outside the stream's field at
        the planned orientation, or the stream is pushed by its own surface all along."""
        scene = self.scene
        if scene.path is None or scene.path.surface not in self.obstacles.names:
            return
        c = self.clouds[self.obstacles.index(scene.path.surface)]
        stream = [f for f in scene.fields if f.link == "stream"]
        if c is None or not stream or not scene.planner.fields:
            return
        from ff3d.scene.scans.obstacle import min_spot_margin

        k = max(f.kp + (f.er if f.er_mode == "fixed" else 1.0) for f in stream)
        need = min_spot_margin(scene.stream.length_range_m[0], k, c.index.margin)
        if scene.stream.spot_margin_m < need:
            raise SceneError(
                "stream.spot_margin_m",
                f"{scene.stream.spot_margin_m:g} m is too short for the painted cloud "
                f"{scene.path.surface!r} (margin {c.index.margin * 1e3:.1f} mm): the stream's "
                f"field would reach the inflated scan at its planned orientation; give at "
                f"least {math.ceil(need * 1e3) / 1e3:g} m",
                scene.source,
            )

    def world_mesh(self, i: int) -> trimesh.Trimesh:
        """Obstacle ``i``'s trimesh mesh in the world (a copy)."""
        m = self.meshes[i].copy()
        m.apply_transform(self.scene.obstacles[i].T_world_obstacle)
        return m

    def closest_on(self, name: str, point: FloatArray) -> tuple[FloatArray, float]:
        """The closest point (world) of one obstacle's surface to ``point``, and the distance."""
        i = self.obstacles.index(name)
        only = np.zeros(len(self.obstacles), dtype=bool)
        only[i] = True
        val, q, _ = self.surfaces.with_active(only).min_focal_sum(point, point)
        return q, 0.5 * val

    def project_onto(self, name: str, point: FloatArray) -> FloatArray:
        """A point on one obstacle's surface under ``point``, for densifying paths.

        Curved primitives are first projected onto their ideal surface (radially), then
        onto the mesh from there: projecting a point deep inside straight onto a faceted
        mesh would jitter between facets.
        """
        i = self.obstacles.index(name)
        spec = self.scene.obstacles[i]
        if spec.shape in ("cylinder", "sphere"):
            T = spec.T_world_obstacle
            p = tf.transform_points(tf.invert(T), point)
            r = spec.size[0]
            radial = p.copy()
            if spec.shape == "cylinder":
                radial[2] = 0.0
            n = float(np.linalg.norm(radial))
            if n > 1e-9 and (spec.shape == "sphere" or abs(p[2]) < spec.size[1] / 2):
                p = p + radial / n * (r - n)
                point = tf.transform_points(T, p)
        return self.closest_on(name, point)[0]

    def normal_at(self, name: str, point: FloatArray) -> FloatArray:
        """Outward unit normal (world) of a work surface at a point on it.

        Analytic for primitives (smooth across the tessellation), the face normal of the
        nearest triangle for meshes.
        """
        i = self.obstacles.index(name)
        spec = self.scene.obstacles[i]
        T = spec.T_world_obstacle
        p = tf.transform_points(tf.invert(T), point)
        if spec.shape == "box":
            half = np.asarray(spec.size) / 2
            a = int(np.argmax(np.abs(p) - half))
            n = np.zeros(3)
            n[a] = np.sign(p[a]) or 1.0
        elif spec.shape == "cylinder":
            r, h = spec.size
            rho = math.hypot(p[0], p[1])
            if abs(abs(p[2]) - h / 2) < abs(rho - r) or rho < 1e-12:
                n = np.array([0.0, 0.0, np.sign(p[2]) or 1.0])
            else:
                n = np.array([p[0] / rho, p[1] / rho, 0.0])
        elif spec.shape == "sphere":
            n = p / np.linalg.norm(p)
        else:
            only = np.zeros(len(self.obstacles), dtype=bool)
            only[i] = True
            _, _, _, face = self.surfaces.with_active(only).query(point, point)
            n = self.meshes[i].face_normals[face]
        return T[:3, :3] @ n
