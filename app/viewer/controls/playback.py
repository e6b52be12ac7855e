"""The Playback folder: play and pause, the time slider, the speed, looping, and the
fields-off ghost."""

from __future__ import annotations

import time
from dataclasses import dataclass

import viser

from app.viewer.actions import Actions
from app.viewer.playback import SPEEDS
from app.viewer.wiring import set_value

#: Time-slider updates per second while playing (each one is a GUI message).
SLIDER_HZ = 8.0


def speed_label(s: float) -> str:
    return f"{s:g}×"


@dataclass
class PlaybackControls:
    actions: Actions
    play: viser.GuiButtonHandle
    time: viser.GuiSliderHandle[float]
    speed: viser.GuiDropdownHandle[str]
    loop: viser.GuiCheckboxHandle
    compare: viser.GuiCheckboxHandle
    _slider_sent: float = 0.0

    def show_playing(self, playing: bool) -> None:
        self.play.label = "Pause" if playing else "Play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def show_frame(self, t: float, playing: bool) -> None:
        """The playback is at ``t`` (s): the slider follows (a few times a second while
        playing), the button says whether it plays."""
        now = time.monotonic()
        if not playing or now - self._slider_sent >= 1.0 / SLIDER_HZ:
            self._slider_sent = now
            with self.actions.wire.quiet():
                set_value(self.time, round(t, 3))
        if not playing:
            self.show_playing(False)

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
            "Speed", tuple(speed_label(s) for s in SPEEDS), initial_value=speed_label(pb.speed)
        )
        loop = gui.add_checkbox("Loop", pb.loop)
        compare = gui.add_checkbox(
            "Show plan with fields off", False,
            hint="a grey ghost robot and nozzle path: the plan without force fields",
        )  # fmt: skip
    c = PlaybackControls(actions, play, slider, speed, loop, compare)
    wire.on_click(play, "Play", lambda _: c.show_playing(actions.play_pause()))
    wire.on_change(slider, "Time", lambda t: pb.seek(float(t)))
    wire.on_change(speed, "Speed", lambda s: pb.set_speed(float(s.rstrip("×"))))
    wire.on_change(loop, "Loop", lambda on: pb.set_loop(bool(on)))
    wire.on_change(compare, "Show plan with fields off", lambda on: actions.show_compare(on))
    return c
