"""The side panel's widgets (built here, wired in ``app/viewer.py``).

Layout: a message line and the playback controls on top, the status below them, then
tabs for editing (scene, path, obstacles), parameters and export. The charts live in a
second panel docked on the left. Every number shows its unit in its label.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import viser

from app.viewer.playback import SPEEDS
from ff3d.data import list_scenes
from ff3d.scene import Scene

CLICK_MODES = ("adds a waypoint", "selects an obstacle", "does nothing")
NONE = "(none)"
MESH_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254}
EXPORTS = ("Plan JSON", "Joints CSV", "Scene YAML", "Figure PNG")


def set_value(handle: Any, value: Any) -> None:
    """Assign a widget's value (viser's stubs declare ``value`` read-only; it is not)."""
    handle.value = value


def speed_label(s: float) -> str:
    return f"{s:g}×"


@dataclass
class FieldControls:
    """Kf, Kp, Er of one protected link."""

    folder: viser.GuiFolderHandle
    kf: viser.GuiNumberHandle[float]
    kp: viser.GuiNumberHandle[float]
    er: viser.GuiNumberHandle[float]


@dataclass
class Panels:
    """Handles of every widget the app reads or updates."""

    message: viser.GuiMarkdownHandle
    # playback
    play: viser.GuiButtonHandle
    time: viser.GuiSliderHandle[float]
    speed: viser.GuiDropdownHandle[str]
    loop: viser.GuiCheckboxHandle
    compare: viser.GuiCheckboxHandle
    # status
    summary: viser.GuiMarkdownHandle
    warnings_folder: viser.GuiFolderHandle
    warnings_note: viser.GuiMarkdownHandle
    # scene
    case: viser.GuiDropdownHandle[str]
    description: viser.GuiMarkdownHandle
    open_scene: viser.GuiUploadButtonHandle
    mesh_units: viser.GuiDropdownHandle[str]
    add_mesh: viser.GuiUploadButtonHandle
    # path
    click_mode: viser.GuiDropdownHandle[str]
    waypoint: viser.GuiDropdownHandle[str]
    insert: viser.GuiButtonHandle
    delete_waypoint: viser.GuiButtonHandle
    clear: viser.GuiButtonHandle
    follow_surface: viser.GuiCheckboxHandle
    undo: viser.GuiButtonHandle
    redo: viser.GuiButtonHandle
    # obstacles
    obstacle: viser.GuiDropdownHandle[str]
    add_shape: viser.GuiButtonGroupHandle
    delete_obstacle: viser.GuiButtonHandle
    pose: viser.GuiMarkdownHandle
    # parameters
    params_folder: viser.GuiFolderHandle
    speed_mps: viser.GuiNumberHandle[float]
    dt_s: viser.GuiNumberHandle[float]
    stream_m: viser.GuiNumberHandle[float]
    ksp: viser.GuiNumberHandle[float]
    km: viser.GuiNumberHandle[float]
    fields_on: viser.GuiCheckboxHandle
    moment_mode: viser.GuiDropdownHandle[str]
    links_folder: viser.GuiFolderHandle
    # export
    export: dict[str, viser.GuiButtonHandle]
    link_controls: dict[str, FieldControls] = field(default_factory=dict)
    warning_buttons: list[viser.GuiButtonHandle] = field(default_factory=list)


def case_options(current: str) -> tuple[str, ...]:
    names = list_scenes()
    return tuple(names if current in names else [*names, current])


def build_panels(server: viser.ViserServer, scene: Scene) -> Panels:
    gui = server.gui
    message = gui.add_markdown("Loading…")
    with gui.add_folder("Playback"):
        play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        time = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0)
        speed = gui.add_dropdown(
            "Speed", tuple(speed_label(s) for s in SPEEDS), initial_value=speed_label(5.0)
        )
        loop = gui.add_checkbox("Loop", True)
        compare = gui.add_checkbox(
            "Show plan with fields off",
            False,
            hint="a grey ghost robot and nozzle path: the plan without force fields",
        )
    with gui.add_folder("Status"):
        summary = gui.add_markdown("")
        warnings_folder = gui.add_folder("Warnings")
        with warnings_folder:
            warnings_note = gui.add_markdown("None.")
    tabs = gui.add_tab_group()
    with tabs.add_tab("Edit", viser.Icon.PENCIL):
        with gui.add_folder("Scene"):
            case = gui.add_dropdown("Case", case_options(scene.name), initial_value=scene.name)
            description = gui.add_markdown("")
            open_scene = gui.add_upload_button(
                "Open scene file", icon=viser.Icon.FOLDER_OPEN, mime_type=".yaml,.yml,.json",
                hint="a scene file (YAML or JSON, docs/scene-format.md)",
            )  # fmt: skip
            mesh_units = gui.add_dropdown("Mesh file units", tuple(MESH_UNITS), initial_value="m")
            add_mesh = gui.add_upload_button(
                "Add mesh obstacle", icon=viser.Icon.UPLOAD, mime_type=".stl,.obj,.ply,.glb,.off",
                hint="STL, OBJ, PLY, GLB or OFF; it appears beside the path, drag it into place",
            )  # fmt: skip
        with gui.add_folder("Path"):
            click_mode = gui.add_dropdown(
                "Click in view", CLICK_MODES, initial_value=CLICK_MODES[0]
            )
            waypoint = gui.add_dropdown("Waypoint", (NONE,), initial_value=NONE)
            insert = gui.add_button("Insert after", icon=viser.Icon.PLUS)
            delete_waypoint = gui.add_button("Delete waypoint", icon=viser.Icon.TRASH)
            clear = gui.add_button("Clear path", icon=viser.Icon.ERASER)
            follow_surface = gui.add_checkbox(
                "Follow surface", False, hint="join waypoints along a curved surface"
            )
            undo = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
            redo = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP, disabled=True)
        with gui.add_folder("Obstacles"):
            obstacle = gui.add_dropdown("Obstacle", (NONE,), initial_value=NONE)
            add_shape = gui.add_button_group("Add", ("box", "cylinder", "sphere"))
            delete_obstacle = gui.add_button("Delete obstacle", icon=viser.Icon.TRASH)
            pose = gui.add_markdown("")
    with tabs.add_tab("Parameters", viser.Icon.ADJUSTMENTS):
        params_folder = gui.add_folder("Planner")
        with params_folder:
            p = scene.planner
            speed_mps = gui.add_number(
                "v_p spot speed (m/s)", p.speed_mps, min=0.001, max=1.0, step=0.001
            )
            dt_s = gui.add_number("dt step (s)", p.dt_s, min=0.005, max=1.0, step=0.005)
            stream_m = gui.add_number(
                "Stream length (m)", scene.stream.length_m, min=0.05, max=2.0, step=0.01
            )
            ksp = gui.add_number(
                "Ksp spring (moment/rad)", p.ksp, min=0.0, max=100.0, step=0.1,
                hint="eq. 13: the restoring moment per radian off the planned orientation",
            )  # fmt: skip
            km = gui.add_number(
                "Km (rad per moment·s²)", p.km, min=0.01, max=100.0, step=0.1,
                hint="eq. 18: rotation per unit moment and step",
            )  # fmt: skip
            fields_on = gui.add_checkbox("Force fields on", p.fields)
            moment_mode = gui.add_dropdown(
                "Moment (eq. 14)", ("switch", "sum"), initial_value=p.moment_mode
            )
        links_folder = gui.add_folder("Protected links")
    with tabs.add_tab("Export", viser.Icon.DOWNLOAD):
        export = {name: gui.add_button(name, icon=viser.Icon.DOWNLOAD) for name in EXPORTS}
        gui.add_markdown(
            "Plan JSON and joints CSV are written as `ff3d plan --out/--csv` writes them; "
            "the scene as a scene file you can open again."
        )
    panels = Panels(
        message=message, play=play, time=time, speed=speed, loop=loop, compare=compare,
        summary=summary, warnings_folder=warnings_folder, warnings_note=warnings_note,
        case=case, description=description, open_scene=open_scene, mesh_units=mesh_units,
        add_mesh=add_mesh, click_mode=click_mode, waypoint=waypoint, insert=insert,
        delete_waypoint=delete_waypoint, clear=clear, follow_surface=follow_surface,
        undo=undo, redo=redo, obstacle=obstacle, add_shape=add_shape,
        delete_obstacle=delete_obstacle, pose=pose, params_folder=params_folder,
        speed_mps=speed_mps, dt_s=dt_s, stream_m=stream_m, ksp=ksp, km=km,
        fields_on=fields_on, moment_mode=moment_mode, links_folder=links_folder, export=export,
    )  # fmt: skip
    return panels


def build_link_controls(server: viser.ViserServer, panels: Panels, scene: Scene) -> None:
    """(Re)build the Kf, Kp, Er inputs, one folder per protected link of ``scene``."""
    for c in panels.link_controls.values():
        c.folder.remove()
    panels.link_controls = {}
    gui = server.gui
    with panels.links_folder:
        for f in scene.fields:
            folder = gui.add_folder(f.name)
            with folder:
                kf = gui.add_number(
                    "Kf max force", f.kf, min=0.01, max=1000.0, step=0.5,
                    hint="eq. 7: the force at D_min (the planner's force unit)",
                )  # fmt: skip
                kp = gui.add_number(
                    "Kp D_min ratio (–)", f.kp, min=1.001, max=10.0, step=0.005,
                    hint="eq. 6: D_min is the ellipsoid Cx = Kp",
                )  # fmt: skip
                er = gui.add_number(
                    "Er shell ratio (–)", f.er, min=0.001, max=10.0, step=0.005,
                    hint="eq. 5: D_max is the ellipsoid Cx = Kp + Er",
                )  # fmt: skip
            panels.link_controls[f.name] = FieldControls(folder, kf, kp, er)
