"""The Parameters tab, built from the engine's table of tunable parameters
(:data:`ff3d.scene.params.PARAMS`): one input per row the app shows (``gui=True``), the
planner's and the stream's once, each protected link's field rows once per link.

An input shows its row's value in the row's display unit (the spot speed in mm/s, the
stream length in mm) with the unit in its label and the paper's equation in its hint;
a change is applied by :func:`~ff3d.scene.params.with_value` in the display unit (which
checks the row's range; a refused value is named by its field, worded in the unit the
input shows, and the input goes back). Adding a
parameter to the app is adding a row to the table: nothing here names one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import viser

from app.viewer.actions import Actions
from app.viewer.wiring import set_value
from ff3d.scene import Scene
from ff3d.scene.params import Group, Param, get_value, group, param

#: The folders, in order, and the groups of rows each holds.
FOLDERS: tuple[tuple[str, Group], ...] = (
    ("Planner", "planner"),
    ("Stream", "stream"),
    ("Spray", "spray"),
)
LINKS_FOLDER = "Protected links"

#: An input's key: the row's path and, for a field row, the protected link's name.
Key = tuple[str, str | None]


def label(p: Param) -> str:
    """The row's label with the unit it is shown in: ``v_p spot speed (mm/s)``."""
    unit = p.shown_unit if p.kind in ("float", "int") else ""
    return f"{p.label} ({unit})" if unit else p.label


def hint(p: Param) -> str:
    return f"{p.equation}: {p.doc}" if p.equation else p.doc


def shown(p: Param, value: Any) -> Any:
    """A value (SI) as the input shows it (its display unit)."""
    if p.kind in ("float", "int"):
        return round(p.to_display(float(value)), 9)  # 0.3 m is 300 mm, not 300.00000000000006
    return value


def taken(p: Param, value: Any) -> Any:
    """An input's value as :meth:`~app.viewer.actions.Actions.set_param` takes it with
    ``display=True`` (numbers stay in the display unit, so that a refusal says mm/s)."""
    if p.kind in ("float", "int"):
        return float(value)
    return bool(value) if p.kind == "bool" else str(value)


def add_input(gui: viser.GuiApi, actions: Actions, p: Param, value: Any, link: str | None) -> Any:
    """The input of row ``p`` (of protected link ``link``) showing ``value`` (SI), wired
    to set it."""
    if p.kind == "bool":
        handle: Any = gui.add_checkbox(label(p), bool(value), hint=hint(p))
    elif p.kind == "choice":
        handle = gui.add_dropdown(label(p), p.choices, initial_value=str(value), hint=hint(p))
    else:
        x = float(shown(p, value))
        lo, hi = p.gui_lo, p.gui_hi
        initial = min(max(x, lo if lo is not None else x), hi if hi is not None else x)
        handle = gui.add_number(
            label(p), initial, min=lo, max=hi, step=p.gui_step, hint=hint(p)
        )  # the widget's range; sync shows a scene value outside it as it is
    what = p.label if link is None else f"{link} {p.label}"
    actions.wire.on_change(
        handle, what, lambda v: actions.set_param(p, taken(p, v), link, display=True)
    )
    return handle


@dataclass
class ParameterControls:
    actions: Actions
    gui: viser.GuiApi
    links_folder: viser.GuiFolderHandle
    inputs: dict[Key, Any]
    #: "Find a safe plan": the remedies tried on the scene (Actions.find_safe_plan).
    safe_plan: viser.GuiButtonHandle
    #: One folder per protected link, by its name.
    links: dict[str, viser.GuiFolderHandle] = field(default_factory=dict)

    def input(self, path: str, link: str | None = None) -> Any:
        """The input of a row (``planner.speed_mps``; ``fields[].kf`` with ``link``)."""
        return self.inputs[(path, link)]

    def sync(self, scene: Scene) -> None:
        names = tuple(f.name for f in scene.fields)
        if names != tuple(self.links):
            self._build_links(scene)
        for (path, link), handle in self.inputs.items():
            p = param(path)
            set_value(handle, shown(p, get_value(scene, p, link)))

    def _build_links(self, scene: Scene) -> None:
        """(Re)build a folder of inputs per protected link of ``scene``."""
        for folder in self.links.values():
            folder.remove()
        self.links = {}
        self.inputs = {k: h for k, h in self.inputs.items() if k[1] is None}
        rows = [p for p in group("fields") if p.gui]
        with self.links_folder:
            for f in scene.fields:
                self.links[f.name] = self.gui.add_folder(f.name)
                with self.links[f.name]:
                    for p in rows:
                        v = get_value(scene, p, f.name)
                        self.inputs[(p.path, f.name)] = add_input(
                            self.gui, self.actions, p, v, f.name
                        )


def build(gui: viser.GuiApi, actions: Actions, scene: Scene) -> ParameterControls:
    safe_plan = gui.add_button(
        "Find a safe plan", icon=viser.Icon.SHIELD_CHECK,
        hint="Where the exact check finds a collision: plan again with one change at a time "
        "(damped moments, a stiffer stream spring, the joint-limit field, another IK branch "
        "at the start, a longer or shorter stream) and apply the first safe one (undoable)",
    )  # fmt: skip
    actions.wire.on_click(safe_plan, "Find a safe plan", actions.find_safe_plan)
    inputs: dict[Key, Any] = {}
    for title, name in FOLDERS:
        with gui.add_folder(title):
            for p in group(name):
                if p.gui:
                    inputs[(p.path, None)] = add_input(gui, actions, p, get_value(scene, p), None)
    c = ParameterControls(actions, gui, gui.add_folder(LINKS_FOLDER), inputs, safe_plan)
    c._build_links(scene)
    return c
