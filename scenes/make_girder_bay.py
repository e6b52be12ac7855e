"""Generate ``scenes/girder_bay_web.stl``: the web of the steel I-girder of
``scenes/girder_bay.yaml`` with its stiffeners on one side, as one closed mesh.

The girder runs along world x from 0 to ``LENGTH``; its web is a plate ``WEB_T`` thick
(y from -WEB_T/2 to WEB_T/2) between the flanges (z from ``WEB_Z0`` to ``WEB_Z1``); the
transverse stiffeners are plates ``STIFF_T`` thick (along x) and ``STIFF_W`` wide (along
+y) welded to the web's +y side at ``STIFF_X`` and running the web's whole height. The
flanges are boxes in the scene file. Seen from above the web and its stiffeners are a
comb, so the mesh is that outline extruded from ``WEB_Z0`` to ``WEB_Z1``: walls along
every edge of the outline and end caps cut into rectangles that share their corners with
the walls (every edge of the mesh has two triangles: a closed, consistently wound mesh,
whose front faces between stiffeners are the web's bays).

Run ``python scenes/make_girder_bay.py`` (from a checkout) to rewrite the file; the
tests check that the committed file equals this script's output.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import trimesh

LENGTH = 10.0
WEB_T = 0.016
WEB_Z0, WEB_Z1 = 0.63, 1.83
STIFF_T, STIFF_W = 0.015, 0.15
STIFF_X = (1.0, 3.0, 5.0, 7.0, 9.0)

OUT = Path(__file__).resolve().parent / "girder_bay_web.stl"


def _outline() -> list[tuple[float, float]]:
    """The comb's outline seen from above, counter-clockwise, every corner of the caps'
    rectangles on it (the web's back split where the stiffeners are)."""
    h = WEB_T / 2
    teeth = [(x - STIFF_T / 2, x + STIFF_T / 2) for x in STIFF_X]
    xs = [0.0] + [x for t in teeth for x in t] + [LENGTH]
    out = [(x, -h) for x in xs]  # the back, left to right
    out.append((LENGTH, h))
    for a, b in reversed(teeth):  # the front, right to left, round every stiffener
        out += [(b, h), (b, h + STIFF_W), (a, h + STIFF_W), (a, h)]
    out.append((0.0, h))
    return out


def _caps() -> list[tuple[float, float, float, float]]:
    """The cap as rectangles ``(x0, x1, y0, y1)``: the web between breakpoints, and each
    stiffener."""
    h = WEB_T / 2
    teeth = [(x - STIFF_T / 2, x + STIFF_T / 2) for x in STIFF_X]
    xs = [0.0] + [x for t in teeth for x in t] + [LENGTH]
    rects = [(a, b, -h, h) for a, b in itertools.pairwise(xs)]
    rects += [(a, b, h, h + STIFF_W) for a, b in teeth]
    return rects


def girder_web() -> trimesh.Trimesh:
    """The web and its stiffeners, closed, outward normals."""
    verts: list[tuple[float, float, float]] = []
    index: dict[tuple[float, float, float], int] = {}

    def v(x: float, y: float, z: float) -> int:
        key = (round(x, 9), round(y, 9), round(z, 9))
        if key not in index:
            index[key] = len(verts)
            verts.append(key)
        return index[key]

    faces: list[tuple[int, int, int]] = []
    ring = _outline()
    for (x0, y0), (x1, y1) in zip(ring, ring[1:] + ring[:1]):  # walls, outward
        a, b = v(x0, y0, WEB_Z0), v(x1, y1, WEB_Z0)
        c, d = v(x1, y1, WEB_Z1), v(x0, y0, WEB_Z1)
        faces += [(a, b, c), (a, c, d)]
    for x0, x1, y0, y1 in _caps():
        lo = [v(x0, y0, WEB_Z0), v(x1, y0, WEB_Z0), v(x1, y1, WEB_Z0), v(x0, y1, WEB_Z0)]
        hi = [v(x0, y0, WEB_Z1), v(x1, y0, WEB_Z1), v(x1, y1, WEB_Z1), v(x0, y1, WEB_Z1)]
        faces += [(lo[0], lo[2], lo[1]), (lo[0], lo[3], lo[2])]  # facing -z
        faces += [(hi[0], hi[1], hi[2]), (hi[0], hi[2], hi[3])]  # facing +z
    mesh = trimesh.Trimesh(np.array(verts), np.array(faces), process=False)
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise AssertionError("the girder's web is not a closed outward mesh")
    return mesh


def stl_bytes() -> bytes:
    """The mesh as binary STL."""
    return bytes(trimesh.exchange.stl.export_stl(girder_web()))


def main() -> int:
    OUT.write_bytes(stl_bytes())
    print(f"wrote {OUT} ({len(girder_web().faces)} triangles)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
