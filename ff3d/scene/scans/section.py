"""A scene's ``cloud:`` obstacle section read from a scene document (:func:`parse_cloud`,
errors naming the field) and written back (:func:`cloud_doc`); docs/scene-format.md."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ff3d.data import resolve_scan_file
from ff3d.errors import DataPathError
from ff3d.scene.document import Doc, read_pose
from ff3d.scene.scans.registry import suffixes
from ff3d.scene.scans.spec import FITS, MAX_NOISE_M, MAX_SPACING_M, MIN_VOXEL_M, CloudSpec


def parse_cloud(g: Doc, base: Path, d: Doc) -> dict[str, Any]:
    """The ``cloud:`` section ``g`` (a :class:`~ff3d.scene.document.Doc`) of obstacle ``d``
    as :class:`~ff3d.scene.model.ObstacleSpec` keywords: ``cloud`` and, from
    ``cloud.frame`` (the scan's pose in the world; ``xyz`` and ``rpy`` or ``wxyz``), the
    obstacle's pose. The file must be in the scene's folder (as mesh files), or be an
    uploaded scan's reference (``@scans/<sha256>.<suffix>``, :func:`~ff3d.data.resolve_scan_file`)."""
    fn = g.string("file")
    ext = Path(fn).suffix.lower()
    if ext not in suffixes():
        g.fail(
            "file", f"unsupported scan format {ext or '(none)'}; use one of {', '.join(suffixes())}"
        )
    try:
        resolve_scan_file(base, fn)
    except DataPathError as e:
        g.fail("file", str(e))
    kw: dict[str, Any] = {"file": fn, "scale": g.number("scale", 1.0, lo=0, lo_open=True)}
    if g.has("crop"):
        c = g.sub("crop")
        lo, hi = c.vector("min", 3), c.vector("max", 3)
        for i in range(3):
            if not lo[i] < hi[i]:
                c.fail(f"max[{i}]", f"must be above min[{i}] ({lo[i]:g}), got {hi[i]:g}")
        c.done()
        kw["crop_min"], kw["crop_max"] = lo, hi
    for key, lo_, hi_ in (("voxel_m", MIN_VOXEL_M, 1.0), ("noise_m", 0.0, MAX_NOISE_M),
                          ("spacing_m", 0.0, MAX_SPACING_M)):  # fmt: skip
        if g.has(key) and g.raw(key) is not None:
            kw[key] = g.number(key, lo=lo_, hi=hi_, lo_open=key == "voxel_m")
        else:
            g.used.add(key)
    kw["fit"] = g.string("fit", "auto", choices=FITS)
    if g.has("frame") and d.has("pose"):
        d.fail("pose", "give the scan's pose as cloud.frame or as pose, not both")
    pose = read_pose(g, "frame") if g.has("frame") else read_pose(d, "pose")
    g.done()
    return {"cloud": CloudSpec(**kw), "T_world_obstacle": pose}


def cloud_doc(c: CloudSpec) -> dict[str, Any]:
    """The ``cloud:`` section as :func:`parse_cloud` reads it back (the pose is written as
    the obstacle's ``pose``)."""
    d: dict[str, Any] = {"file": c.file, "scale": c.scale}
    if c.crop_min is not None and c.crop_max is not None:
        d["crop"] = {"min": list(c.crop_min), "max": list(c.crop_max)}
    for key in ("voxel_m", "noise_m", "spacing_m"):
        v = getattr(c, key)
        if v is not None and math.isfinite(v):
            d[key] = v
    d["fit"] = c.fit
    return d


__all__ = ["cloud_doc", "parse_cloud"]
