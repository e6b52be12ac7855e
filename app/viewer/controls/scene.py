"""The Scene folder: the paper's cases, a scene file to open, a mesh or scan file to add
as an obstacle (in the units it was drawn or scanned in): a scan (PLY without faces, PCD,
LAS/LAZ, E57, XYZ) is checked and kept in the state folder's scan store."""

from __future__ import annotations

from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.wiring import set_options, set_value
from ff3d.data import list_scenes
from ff3d.scene import Scene

#: The length unit of an uploaded mesh or scan file, in m.
MESH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254}


def case_options(current: str) -> tuple[str, ...]:
    """The scenes in ``scenes/``, and the current scene's name if it is not one."""
    names = list_scenes()
    return tuple(names if current in names else [*names, current])


@dataclass
class SceneControls:
    case: viser.GuiDropdownHandle[str]
    description: viser.GuiMarkdownHandle
    open_scene: viser.GuiUploadButtonHandle
    mesh_units: viser.GuiDropdownHandle[str]
    add_mesh: viser.GuiUploadButtonHandle

    def sync(self, scene: Scene) -> None:
        set_options(self.case, case_options(scene.name))
        set_value(self.case, scene.name)
        self.description.content = scene.description.strip()


def build(gui: viser.GuiApi, actions: Actions, scene: Scene) -> SceneControls:
    wire = actions.wire
    with gui.add_folder("Scene"):
        case = gui.add_dropdown("Case", case_options(scene.name), initial_value=scene.name)
        description = gui.add_markdown("")
        open_scene = gui.add_upload_button(
            "Open scene file", icon=viser.Icon.FOLDER_OPEN, mime_type=".yaml,.yml,.json",
            hint="a scene file (YAML or JSON, docs/scene-format.md)",
        )  # fmt: skip
        units = gui.add_dropdown("File units", tuple(MESH_UNITS), initial_value="m")
        add_mesh = gui.add_upload_button(
            "Add mesh or scan", icon=viser.Icon.UPLOAD,
            mime_type=".stl,.obj,.ply,.glb,.off,.pcd,.las,.laz,.e57,.xyz",
            hint="a mesh (STL, OBJ, PLY, GLB, OFF: it appears beside the path, drag it into "
            "place) or a scan (PLY point cloud, PCD, LAS/LAZ, E57, XYZ: it appears where it "
            "was scanned)",
        )  # fmt: skip
    wire.on_change(case, "Open case", actions.open_case)
    wire.on_upload(open_scene, "Open", lambda f: actions.open_scene_file(f.name, f.content))
    wire.on_upload(
        add_mesh, "Add",
        lambda f: actions.add_upload(f.name, f.content, MESH_UNITS[units.value]),
    )  # fmt: skip
    return SceneControls(case, description, open_scene, units, add_mesh)
