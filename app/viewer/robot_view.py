"""A robot drawn from its URDF with one plain mesh per visual, so that the app can
colour each link (a collision shown in red) and make the whole arm translucent (the
previous plan dimmed while a new one is computed, the fields-off ghost).

viser's :class:`~viser.extras.ViserUrdf` makes the link frames and poses them from a
configuration; with a colour override it draws every visual as a simple mesh, whose
colour and opacity are plain properties. Each mesh gets its URDF material's colour back
(or the ghost's), and an ``inflate`` grows every mesh about its own centre (the ghost
is drawn 2 % larger than the robot, so that where the two coincide, at the base, the
translucent shell lies outside the opaque arm instead of fighting it for the same
pixels). A URDF whose visual meshes are missing is drawn with its collision geometry.
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np
import viser
from viser.extras import ViserUrdf

from app.viewer.palette import RGB

#: The opacity of a dimmed robot (the previous plan, while a new one is computed).
DIMMED_OPACITY = 0.35
#: The robot's opacity while the fields-off ghost is shown beside it (the ghost's links
#: stay visible where the two overlap).
SEE_THROUGH_OPACITY = 0.55


def _visuals_missing(urdf: Path) -> tuple[str, ...]:
    """The loader's warnings about missing visual meshes (none: draw the visuals)."""
    from ff3d.kinematics.robot import load_robot

    try:
        return load_robot(urdf).warnings
    except Exception:  # not an arm ff3d plans with: viser draws what it can
        return ()


class RobotView:
    """One drawing of a URDF under ``root`` (a frame the caller places on the base).

    Args:
        server: the viser server.
        urdf: the URDF file.
        root: the scene node the robot hangs from.
        color: one colour for every link (the ghost), or None for the URDF materials.
        opacity: the meshes' opacity (None: opaque).
        inflate: grow each mesh by this fraction about its centre.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        urdf: Path,
        root: str,
        *,
        color: RGB | None = None,
        opacity: float | None = None,
        inflate: float = 0.0,
    ):
        # visual meshes missing (a trimmed package): the collision geometry is drawn
        self.collision = bool(_visuals_missing(urdf))
        grey = (0.5, 0.5, 0.5)
        self.urdf = ViserUrdf(
            server, urdf, root_node_name=root, mesh_color_override=grey,
            collision_mesh_color_override=grey, load_meshes=not self.collision,
            load_collision_meshes=self.collision,
        )  # fmt: skip
        self.opacity = opacity
        self._dimmed = False
        self._see_through = False
        drawn = self.urdf._urdf.collision_scene if self.collision else self.urdf._urdf.scene
        geometry = drawn.geometry
        parents = drawn.graph.transforms.parents
        #: every mesh handle with its link and own colour
        self.meshes: list[tuple[viser.MeshHandle, str, RGB]] = []
        for node in self.urdf._meshes:
            handle = cast(viser.MeshHandle, node)  # simple meshes: the override makes them
            geom = handle.name.rsplit("/", 1)[-1]
            link = str(parents.get(geom, ""))
            own = color
            if own is None:
                c = getattr(geometry[geom].visual, "main_color", None) if geom in geometry else None
                own = (200, 200, 200) if c is None else (int(c[0]), int(c[1]), int(c[2]))
            if inflate:
                v = np.asarray(handle.vertices, dtype=np.float64)
                c0 = 0.5 * (v.min(axis=0) + v.max(axis=0))
                handle.vertices = (c0 + (1.0 + inflate) * (v - c0)).astype(np.float32)
            handle.color = own
            handle.opacity = opacity
            handle.cast_shadow = False
            self.meshes.append((handle, link, own))
        self._shown: dict[int, tuple[RGB, float | None]] = {
            id(h): (own, opacity) for h, _, own in self.meshes
        }
        self._red: frozenset[str] = frozenset()
        self._red_rgb: RGB = (230, 30, 30)

    @property
    def links(self) -> frozenset[str]:
        """The links that have a visual."""
        return frozenset(link for _, link, _ in self.meshes)

    def update_cfg(self, q: np.ndarray) -> None:
        self.urdf.update_cfg(q)

    @property
    def cfg(self) -> np.ndarray:
        """The joint angles drawn now (rad)."""
        return np.asarray(self.urdf._urdf.cfg, dtype=np.float64)

    def paint(self, links: frozenset[str] | set[str], color: RGB) -> None:
        """Links ``links`` in ``color``, every other link in its own colour (only the
        meshes whose look changes are sent)."""
        self._red = frozenset(links)
        self._red_rgb = color
        self._apply()

    def set_dimmed(self, dimmed: bool) -> None:
        """Translucent (the plan it shows is being replaced) or as it was."""
        if dimmed != self._dimmed:
            self._dimmed = dimmed
            self._apply()

    def set_see_through(self, on: bool) -> None:
        """Translucent while something is drawn inside it (the fields-off ghost)."""
        if on != self._see_through:
            self._see_through = on
            self._apply()

    def _apply(self) -> None:
        for handle, link, own in self.meshes:
            rgb = self._red_rgb if link in self._red else own
            alpha = self.opacity
            for on, most in (
                (self._see_through, SEE_THROUGH_OPACITY),
                (self._dimmed, DIMMED_OPACITY),
            ):
                if on:
                    alpha = min(most, alpha if alpha is not None else 1.0)
            if self._shown.get(id(handle)) != (rgb, alpha):
                handle.color = rgb
                handle.opacity = alpha
                self._shown[id(handle)] = (rgb, alpha)

    def painted(self) -> frozenset[str]:
        """The links drawn in the paint colour now (tests)."""
        return self._red

    def remove(self) -> None:
        """Remove the drawing: its root frames, which take every link and mesh along
        (ViserUrdf's own remove visits each child again, warning for each)."""
        for name in ("_visual_root_frame", "_collision_root_frame"):
            root = getattr(self.urdf, name, None)
            if root is not None:
                root.remove()
