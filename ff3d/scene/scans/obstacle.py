"""A scene's cloud obstacle built once (cached by what it depends on, not by its pose): the
cloud read and thinned (:mod:`.load`), its KD-tree (:class:`ff3d.geometry.cloud.CloudIndex`),
and, for a work surface, the surface fitted to it (:mod:`.surface`)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ff3d.data import resolve_scan_file
from ff3d.errors import CloudError, DataPathError, SceneError
from ff3d.geometry.bvh import MeshBVH
from ff3d.geometry.cloud import CloudIndex
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.scans.load import LoadedCloud, load_cloud
from ff3d.scene.scans.spec import CloudSpec
from ff3d.scene.scans.surface import FittedSurface, fit_surface


@dataclass(frozen=True, eq=False)
class CloudObstacle:
    """A cloud obstacle ready for planning: ``cloud`` (points, colours, report), ``index``
    (its KD-tree, inflated by its margin), ``surface`` (the fitted work surface, or None)
    and ``surface_bvh`` (its BVH, or None); all in the cloud's frame."""

    cloud: LoadedCloud
    index: CloudIndex
    surface: FittedSurface | None
    surface_bvh: MeshBVH | None


@lru_cache(maxsize=16)
def _loaded(key: str, base_dir: str) -> tuple[LoadedCloud, CloudIndex]:
    spec = CloudSpec(**json.loads(key))
    path = resolve_scan_file(Path(base_dir), spec.file)
    crop = None
    if spec.crop_min is not None and spec.crop_max is not None:
        crop = (
            np.asarray(spec.crop_min, dtype=np.float64),
            np.asarray(spec.crop_max, dtype=np.float64),
        )
    cloud = load_cloud(path, scale=spec.scale, crop=crop, voxel_m=spec.voxel_m,
                       noise_m=spec.noise_m, spacing_m=spec.spacing_m)  # fmt: skip
    return cloud, CloudIndex.build(cloud.points, cloud.report.margin_m)


@lru_cache(maxsize=16)
def _fitted(key: str, base_dir: str, towards: tuple[float, ...]) -> tuple[FittedSurface, MeshBVH]:
    spec = CloudSpec(**json.loads(key))
    cloud, _ = _loaded(key, base_dir)
    r = cloud.report
    surface = fit_surface(cloud.points, np.array(towards), fit=spec.fit, noise_m=r.noise_m,
                          spacing_m=r.spacing_m)  # fmt: skip
    return surface, MeshBVH.build(surface.mesh.vertices, surface.mesh.faces)


def _key(spec: CloudSpec) -> str:
    d: dict[str, Any] = dict(vars(spec))
    return json.dumps(d, sort_keys=True)


def cloud_obstacle(
    spec: CloudSpec,
    base_dir: str | Path,
    *,
    work_surface: bool,
    T_world_cloud: FloatArray,
    robot_at: FloatArray,
    where: str,
) -> CloudObstacle:
    """The cloud obstacle of a scene (cached), its surface fitted facing the robot's base
    ``robot_at`` (3,) world when it is a work surface.

    Raises:
        SceneError: naming ``where`` (``obstacles[2].cloud``) for an unreadable, empty,
            non-finite or absurdly scaled scan or a surface that cannot be fitted.
    """
    key = _key(spec)
    try:
        cloud, index = _loaded(key, str(base_dir))
        surface = bvh = None
        if work_surface:
            T = np.asarray(T_world_cloud, dtype=np.float64)
            local = T[:3, :3].T @ (np.asarray(robot_at, dtype=np.float64) - T[:3, 3])
            towards = tuple(round(float(x), 3) for x in local)  # mm: a cache key, not a pose
            surface, bvh = _fitted(key, str(base_dir), towards)
    except (CloudError, DataPathError) as e:
        raise SceneError(where, e.message) from None
    return CloudObstacle(cloud, index, surface, bvh)


def empty_mesh() -> trimesh.Trimesh:
    """What a cloud that is no work surface has for a mesh: none (its points are drawn)."""
    return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), process=False)


def min_spot_margin(length_m: float, k: float, margin_m: float) -> float:
    """The spot margin (m) a stream of ``length_m`` with field ratio ``k`` (Kp + Er) needs
    for a painted cloud inflated by ``margin_m`` to stay outside its field at the planned
    (normal) orientation: the inflated surface is ``margin_m`` nearer both foci, and
    ``((l - m) + (d - m)) / (l - d) >= k`` gives ``d >= ((k - 1) l + 2 m) / (1 + k)``."""
    return ((k - 1.0) * length_m + 2.0 * margin_m) / (1.0 + k) if math.isfinite(k) else 0.0


__all__ = ["CloudObstacle", "cloud_obstacle", "empty_mesh", "min_spot_margin"]
