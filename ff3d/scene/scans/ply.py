"""PLY scans (ASCII or binary, points or a scanned mesh's vertices), read by trimesh."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ff3d.errors import CloudError
from ff3d.scene.scans.chunk import Chunk, chunks_of


def load_points(path: Path, file_type: str) -> tuple[np.ndarray, np.ndarray | None]:
    """A file trimesh reads, as ``(points (n, 3), rgb (n, 3) uint8 or None)``: a point
    cloud's points, or a mesh's vertices (a scanned mesh is a cloud of its vertices)."""
    import trimesh  # imported when a scan of its formats is first read (.registry)

    try:
        loaded = trimesh.load(str(path), file_type=file_type, process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise CloudError(f"{path.name}: cannot read it as {file_type.upper()}: {e}") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = list(loaded.dump()) if loaded.geometry else []
        if not geoms:
            raise CloudError(f"{path.name}: holds no points")
        loaded = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
    if not isinstance(loaded, (trimesh.PointCloud, trimesh.Trimesh)):
        raise CloudError(f"{path.name}: holds no points ({type(loaded).__name__})")
    xyz = np.asarray(loaded.vertices)
    rgb = None
    colors = loaded.colors if isinstance(loaded, trimesh.PointCloud) else None
    visual = getattr(loaded, "visual", None) if isinstance(loaded, trimesh.Trimesh) else None
    if colors is None and getattr(visual, "kind", None) == "vertex":
        colors = visual.vertex_colors  # type: ignore[union-attr]
    if colors is not None and len(colors) == len(xyz) and len(xyz):
        rgb = np.asarray(colors)[:, :3].astype(np.uint8)
    return xyz, rgb


def read(path: Path) -> Iterator[Chunk]:
    """The PLY's points (its ``vertex`` element), in chunks."""
    xyz, rgb = load_points(path, "ply")
    yield from chunks_of(xyz, rgb)
