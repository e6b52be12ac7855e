"""The Export tab: a download button per export (:mod:`app.viewer.exports`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.exports import EXPORTS
from app.viewer.wiring import Client


@dataclass
class ExportControls:
    buttons: dict[str, viser.GuiButtonHandle]


def build(gui: viser.GuiApi, actions: Actions) -> ExportControls:
    buttons = {kind: gui.add_button(kind, icon=viser.Icon.DOWNLOAD) for kind in EXPORTS}
    gui.add_markdown(
        "Plan JSON and joints CSV are written as `ff3d plan --out/--csv` writes them; "
        "the scene as a scene file you can open again."
    )
    for kind, button in buttons.items():
        actions.wire.on_click(button, f"Export {kind}", _download(actions, kind))
    return ExportControls(buttons)


def _download(actions: Actions, kind: str) -> Callable[[Client], object]:
    return lambda client: actions.export(kind, client)
