"""The View folder: the camera's framed views and the legend.

The camera buttons frame the robot and its path (``scene``), the robot, the path, a
view from above and one from the side (:mod:`app.viewer.camera`), in the tab whose
button was clicked. The legend is one button per kind of thing drawn
(:data:`app.viewer.legend.KINDS`): its swatch, its name, what it is in the tooltip;
clicking shows or hides that kind in every tab. The shells' opacity is a slider. A
scene with scanned clouds adds their rows (the points, a work surface's fitted surface),
what the points are coloured by (height, distance to the robot, the scan's own colours)
and how many of them each tab is sent.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import viser

from app.viewer import clouds
from app.viewer.actions import Actions
from app.viewer.camera import VIEWS
from app.viewer.legend import KINDS, legend_label, swatch_svg
from app.viewer.wiring import Client, set_value
from ff3d.scene import Scene

#: The camera buttons' labels, by view.
VIEW_LABELS = {
    "scene": "Robot+path",
    "robot": "Robot",
    "path": "Path",
    "top": "Top",
    "side": "Side",
}
#: The legend buttons' background (a light grey: the swatches read on it).
LEGEND_BG = (241, 243, 245)


@dataclass
class ViewControls:
    actions: Actions
    frame: viser.GuiButtonGroupHandle
    legend: dict[str, viser.GuiButtonHandle]
    opacity: viser.GuiSliderHandle[float]
    scan_colours: viser.GuiDropdownHandle[str]
    scan_counts: viser.GuiMarkdownHandle
    shown: dict[str, bool] = field(default_factory=dict)

    def sync(self, scene: Scene) -> None:
        """The scans' rows, colouring and counts shown for a scene with clouds only."""
        counts = clouds.cloud_counts(scene)
        for k in KINDS:
            if k.scans:
                self.legend[k.key].visible = bool(counts)
        self.scan_colours.visible = bool(counts)
        self.scan_counts.visible = bool(counts)
        self.scan_counts.content = clouds.counts_markdown(counts)

    def show_kind(self, key: str, shown: bool) -> None:
        """The legend button of ``key`` says whether it is shown."""
        self.shown[key] = shown
        k = next(k for k in KINDS if k.key == key)
        b = self.legend[key]
        b.label = legend_label(k, shown)
        b._icon_html = swatch_svg(k, shown)  # viser's private prop: an SVG icon

    def toggle(self, key: str) -> None:
        self.actions.show_layer(key, not self.shown.get(key, True))

    def sync_opacity(self, opacity: float) -> None:
        with self.actions.wire.quiet():
            set_value(self.opacity, round(opacity, 2))


def build(gui: viser.GuiApi, actions: Actions) -> ViewControls:
    wire = actions.wire
    with gui.add_folder("View"):
        frame = gui.add_button_group("Camera", tuple(VIEW_LABELS[v] for v in VIEWS))
        with gui.add_folder("Legend (click to show or hide)"):
            legend = {
                k.key: gui.add_button(legend_label(k, k.shown), color=LEGEND_BG, hint=k.hint)
                for k in KINDS
            }
            opacity = gui.add_slider(
                "Shell opacity", min=0.05, max=1.0, step=0.05, initial_value=0.4,
                hint="the D_min shells' opacity (D_max shells are drawn fainter)",
            )  # fmt: skip
            scan_colours = gui.add_dropdown(
                "Scan colours", tuple(clouds.COLOURINGS.values()),
                initial_value=clouds.COLOURINGS["height"], visible=False,
                hint="the scan points' colours: low to high along viridis (purple, teal, "
                "yellow), or the colours the scanner recorded",
            )  # fmt: skip
            scan_counts = gui.add_markdown("", visible=False)
    c = ViewControls(actions, frame, legend, opacity, scan_colours, scan_counts)
    by_label = {label: view for view, label in VIEW_LABELS.items()}

    def framed(client: Client) -> None:
        actions.frame(by_label[frame.value], client)

    wire.on_click(frame, "Camera", framed)
    for key, button in legend.items():
        wire.on_click(button, "Legend", _toggler(c, key))
    wire.on_change(opacity, "Shell opacity", lambda v: actions.set_field_opacity(float(v)))
    by_colouring = {label: key for key, label in clouds.COLOURINGS.items()}
    wire.on_change(
        scan_colours, "Scan colours", lambda v: actions.set_scan_colours(by_colouring[str(v)])
    )
    for k in KINDS:
        c.show_kind(k.key, k.shown)
    return c


def _toggler(c: ViewControls, key: str):  # type: ignore[no-untyped-def]
    return lambda _client: c.toggle(key)
