"""The Export tab: a download button per export (:mod:`app.viewer.exports`), and a
controller program of the plan in the format picked ("Download program": timed, checked
between its samples and exported on the session's task worker)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.exports import EXPORTS
from app.viewer.wiring import Client

#: The formats of the dropdown (ff3d.export.writers.formats(), without importing the
#: writers when the panel is built; a test holds the two together).
PROGRAM_FORMATS = ("rapid", "krl", "urscript", "fanuc", "pac", "ros2", "rosbag2", "csv")


@dataclass
class ExportControls:
    buttons: dict[str, viser.GuiButtonHandle]
    program_format: viser.GuiDropdownHandle[str]
    program_button: viser.GuiButtonHandle


def build(gui: viser.GuiApi, actions: Actions) -> ExportControls:
    buttons = {kind: gui.add_button(kind, icon=viser.Icon.DOWNLOAD) for kind in EXPORTS}
    gui.add_markdown(
        "Plan JSON and joints CSV are written as `ff3d plan --out/--csv` writes them; "
        "the scene as a scene file you can open again."
    )
    for kind, button in buttons.items():
        actions.wire.on_click(button, f"Export {kind}", _download(actions, kind))
    with gui.add_folder("Controller program"):
        fmt = gui.add_dropdown("Format", PROGRAM_FORMATS, initial_value="rapid")
        program = gui.add_button("Download program", icon=viser.Icon.ROBOT)
        gui.add_markdown(
            "The plan timed by the time law and its path checked exactly between the "
            "samples, then written as `ff3d export` writes it (several files: a zip). A "
            "plan that collides or breaks a limit is refused, saying why."
        )
    actions.wire.on_click(
        program, "Download program", lambda client: actions.download_program(fmt.value, client)
    )
    return ExportControls(buttons, fmt, program)


def _download(actions: Actions, kind: str) -> Callable[[Client], object]:
    return lambda client: actions.export(kind, client)
