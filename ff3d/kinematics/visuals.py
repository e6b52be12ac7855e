"""A URDF's visual meshes: where one is missing (a trimmed package keeps only its
collision meshes), the link is drawn with its collision geometry instead, and that is
said (:func:`fall_back_to_collision`, :func:`visual_warnings`).

The planner and the exact check read only the collision geometry; the visuals are for
the app. A missing visual mesh is therefore no reason to refuse a robot.
"""

from __future__ import annotations

import copy
from typing import Any

from ff3d.data import MeshSearch, resolve_mesh_uri
from ff3d.errors import DataPathError, NotFound

#: The ``name`` of a ``<visual>`` ff3d made from a link's collision geometry.
COLLISION_VISUAL = "ff3d:collision"


def _missing(visual: Any, search: MeshSearch) -> str | None:
    """The URI of the visual's mesh if it names no file, else None (an escaping URI is
    refused where the collision meshes are resolved, not here)."""
    for mesh in visual.iter("mesh"):
        uri = mesh.get("filename") or ""
        try:
            resolve_mesh_uri(uri, search)
        except NotFound:
            return uri
        except DataPathError:
            return None
    return None


def fall_back_to_collision(root: Any, search: MeshSearch) -> list[str]:
    """Replace every ``<visual>`` whose mesh is missing by the link's ``<collision>``
    elements made visuals (named :data:`COLLISION_VISUAL`), in the XML ``root``; the
    links changed."""
    changed = []
    for link in root.iter("link"):
        visuals = [v for v in link.findall("visual") if _missing(v, search) is not None]
        if not visuals:
            continue
        for v in visuals:
            link.remove(v)
        for c in link.findall("collision"):
            v = copy.deepcopy(c)
            v.tag = "visual"
            v.set("name", COLLISION_VISUAL)
            link.append(v)
        changed.append(link.get("name", "?"))
    return changed


def visual_warnings(root: Any, search: MeshSearch) -> list[str]:
    """What :func:`fall_back_to_collision` did or would do to the URDF ``root``: one
    warning naming the links (none when every visual mesh is there)."""
    links = []
    for link in root.iter("link"):
        if any(
            v.get("name") == COLLISION_VISUAL or _missing(v, search) is not None
            for v in link.findall("visual")
        ):
            links.append(link.get("name", "?"))
    if not links:
        return []
    return [
        f"the visual meshes of {len(links)} link(s) are missing ({', '.join(links)}): they "
        "are drawn with their collision geometry (planning and the exact check use only that)"
    ]


__all__ = ["COLLISION_VISUAL", "fall_back_to_collision", "visual_warnings"]
