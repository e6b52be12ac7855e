"""The Playback folder: play and pause, the time field and slider, the speed and
looping. The time shown here and the charts' cursor are written together from the
playback clock's frames (:meth:`~app.viewer.app.ViewerApp.show_time`)."""

from __future__ import annotations

from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.playback import SPEEDS
from app.viewer.wiring import set_value


def speed_label(s: float) -> str:
    return f"{s:g}×"


@dataclass
class PlaybackControls:
    actions: Actions
    play: viser.GuiButtonHandle
    time: viser.GuiSliderHandle[float]
    speed: viser.GuiDropdownHandle[str]
    loop: viser.GuiCheckboxHandle

    def show_playing(self, playing: bool) -> None:
        label = "Pause" if playing else "Play"
        if self.play.label != label:
            self.play.label = label
            self.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def show_time(self, t: float) -> None:
        """The time field at ``t`` (s), written quietly (not taken for a user's seek)."""
        with self.actions.wire.quiet():
            set_value(self.time, round(t, 3))

    def set_duration(self, duration: float, dt: float) -> None:
        """A new plan of ``duration`` s in steps of ``dt`` s."""
        with self.actions.wire.quiet():
            self.time.max = max(duration, dt)
            self.time.step = dt


def build(gui: viser.GuiApi, actions: Actions) -> PlaybackControls:
    wire, pb = actions.wire, actions.playback
    with gui.add_folder("Playback"):
        play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        slider = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0)
        speed = gui.add_dropdown(
            "Speed", tuple(speed_label(s) for s in SPEEDS), initial_value=speed_label(pb.speed),
            hint="simulated seconds per second of playback",
        )  # fmt: skip
        loop = gui.add_checkbox("Loop", pb.loop)
    c = PlaybackControls(actions, play, slider, speed, loop)
    wire.on_click(play, "Play", lambda _: c.show_playing(actions.play_pause()))
    wire.on_change(slider, "Time", lambda t: actions.seek(float(t)))
    wire.on_change(speed, "Speed", lambda s: pb.set_speed(float(s.rstrip("×"))))
    wire.on_change(loop, "Loop", lambda on: pb.set_loop(bool(on)))
    return c
