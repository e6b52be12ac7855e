"""The Stations tab: where to put the robot, and a job of several stations.

For a scene with a ``stations`` section (where the base may stand):

- **Reach study** runs ``place`` (:func:`app.service.stations.run_stations`) on the
  session's task worker (tens of seconds on a big structure: the work line and the
  tab's line say how far it is; a second click while a study or a job runs is refused),
  then draws the heat map as floor tiles (:mod:`app.viewer.stations_view`). A click on a
  tile, or a candidate picked in the ranked list and "Move the robot here", moves the
  robot's base to that candidate (an undoable edit: the path re-plans from there).
- **Open a cover file** (an ``ff3d-cover/1`` JSON written by ``ff3d cover`` or the REST
  API) or **Plan stations** (``cover`` on the task worker: many minutes on a big
  structure) draws the job: each station as a translucent robot in its plan's first
  joints, the union coat's map in the coat's colours. Previous and next step through the
  stations in the order they are visited, highlighting one and showing its numbers.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.service.stations import check_stations_scene, result_bytes, run_stations
from app.viewer.actions import Actions
from app.viewer.stations_view import CoverFile, StationsView, heat_tiles, read_cover
from app.viewer.wiring import Client, set_options, set_value
from ff3d.data import robot_urdf
from ff3d.errors import InputError, report
from ff3d.scene import Scene
from ff3d.stations.place import PlaceResult

if TYPE_CHECKING:
    from ff3d.stations.cover import CoverResult

log = logging.getLogger(__name__)

#: The ranked list's entry before a study.
NO_STUDY = "(run the reach study first)"
#: The keys held for a click on the heat map (a plain click is the Path folder's).
TILE_CLICK = "cmd/ctrl"
#: The progress line is rewritten at most this often (s).
PROGRESS_EVERY_S = 0.5
#: What the tab says for a scene without a stations section.
NO_STATIONS = (
    "This scene has no `stations` section: add one (where the base may stand, "
    "docs/scene-format.md) to study where to put the robot and plan several stations."
)


def candidate_label(rank: int, place: PlaceResult, c: int) -> str:
    """One row of the ranked list: rank, place, turn, height and reach."""
    x, y = (float(v) for v in place.candidates.xy[c])
    yaw = math.degrees(float(place.candidates.yaw[c]))
    z = float(place.candidates.z[c])
    return (
        f"{rank + 1}. ({x:.2f}, {y:.2f}) m, yaw {yaw:.0f}°, z {z:.2f} m: reach "
        f"{100 * float(place.reach_frac[c]):.0f} %"
    )


def study_markdown(place: PlaceResult) -> str:
    """The study's numbers: candidates, targets, the best base and the union's reach."""
    best = int(place.ranking[0])
    union = float(place.reached.any(axis=0).mean()) if len(place.targets) else 0.0
    lost = f"; **{len(place.unreached)}** region(s) no base reaches" if place.unreached else ""
    return (
        f"**{len(place.candidates)}** candidate bases × **{len(place.targets)}** target "
        f"points in {place.study_time_s:.1f} s. Best base reaches "
        f"**{100 * float(place.reach_frac[best]):.0f} %** (score {float(place.score[best]):.2f}); "
        f"all together **{100 * union:.0f} %**{lost}."
    )


def job_markdown(cover: CoverFile) -> str:
    """The job's numbers: stations against the bound, the union coat, the total time."""
    c = cover.coat
    wt, mean = c.get("within_tolerance_frac"), c.get("mean_um")
    total = "" if cover.total_time_s is None else f", total **{cover.total_time_s / 3600:.2f} h**"
    coat = "" if wt is None else f"; union coat **{100 * float(wt):.1f} %** within tolerance"
    coat += "" if mean is None else f" (mean {float(mean):.0f} µm)"
    return (
        f"`{cover.name}`: **{len(cover.stations)}** stations (at least "
        f"{cover.lower_bound}){coat}{total}."
    )


def station_markdown(cover: CoverFile, step: int) -> str:
    """The numbers of the ``step``-th station visited: reach, cycle time, tolerance."""
    k = cover.order[step]
    s = cover.stations[k]
    x, y, z = (float(v) for v in s.T_world_base[:3, 3])
    share = f" of {cover.total_targets}" if cover.total_targets else ""
    pct = f" ({100 * s.targets / cover.total_targets:.0f} %)" if cover.total_targets else ""
    wt = "-" if s.within_tolerance_frac is None else f"{100 * s.within_tolerance_frac:.1f} %"
    hits = f", **{s.collisions} collisions**" if s.collisions else ", 0 collisions"
    return (
        f"Station **{s.index + 1}** (visited {step + 1} of {len(cover.order)}) at "
        f"({x:.2f}, {y:.2f}, {z:.2f}) m  \nreach: paints {s.targets}{share} target points"
        f"{pct}, {s.area_m2:.2f} m²  \ncycle time **{s.cycle_time_s:.0f} s**, within "
        f"tolerance **{wt}**{hits}"
    )


@dataclass
class StationsControls:
    """The tab's widgets and what they show (the study, the job, the station stepped to)."""

    actions: Actions
    view: StationsView
    note: viser.GuiMarkdownHandle
    folder: viser.GuiFolderHandle
    study: viser.GuiButtonHandle
    study_line: viser.GuiMarkdownHandle
    candidate: viser.GuiDropdownHandle[str]
    move: viser.GuiButtonHandle
    open_cover: viser.GuiUploadButtonHandle
    plan: viser.GuiButtonHandle
    job_line: viser.GuiMarkdownHandle
    previous: viser.GuiButtonHandle
    next: viser.GuiButtonHandle
    station_line: viser.GuiMarkdownHandle
    place: PlaceResult | None = None
    cover: CoverFile | None = None
    cover_bytes: bytes | None = None
    step: int | None = None
    running: str | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _serial: Any = field(default_factory=lambda: itertools.count(-1, -1))
    _said_at: float = 0.0

    # -- the scene -----------------------------------------------------------------------
    def sync(self, scene: Scene) -> None:
        """The tab's controls for a scene with a stations section, a note otherwise; a
        study of another scene (another name or stations section) is taken away."""
        has = scene.stations is not None
        self.note.visible = not has
        self.folder.visible = has
        p = self.place
        if p is not None and (p.scene.name != scene.name or p.scene.stations != scene.stations):
            self.show_place(None)

    # -- the reach study -----------------------------------------------------------------
    def _start(self, kind: str, label: str, fn: Callable[[], object]) -> Future[object]:
        with self._lock:
            if self.running is not None:
                raise InputError(f"{self.running} is running: wait for it to finish")
            self.running = label
        try:
            return self.actions.session.run_task(label, lambda: self._run(kind, fn))
        except Exception:
            with self._lock:
                self.running = None
            raise

    def _run(self, kind: str, fn: Callable[[], object]) -> object:
        try:
            return fn()
        except Exception as e:
            why = report(e, log)
            self.actions.wire.messages.notify(f"{kind}: {why}", error=True)
            line = self.study_line if kind == "Reach study" else self.job_line
            line.content = f"{kind} failed: {why}"
            return None
        finally:
            with self._lock:
                self.running = None

    def _progress(self, line: viser.GuiMarkdownHandle, what: str) -> Callable[[float, str], None]:
        def said(fraction: float, doing: str) -> None:
            now = time.monotonic()
            if now - self._said_at >= PROGRESS_EVERY_S or fraction >= 1.0:
                self._said_at = now
                line.content = f"{what}: {100 * fraction:.0f} % ({doing})"

        return said

    def run_study(self) -> Future[object]:
        """Start the reach study of the scene on the task worker; refused while a study
        or a job runs, or for a scene it cannot study (the field named)."""
        scene = self.actions.session.scene
        check_stations_scene(scene)
        label = f"Reach study of {scene.name!r} (a base at every cell of stations.area)"
        self.study_line.content = "Reach study: starting…"

        def study() -> PlaceResult:
            progress = self._progress(self.study_line, "Reach study")
            place = run_stations("place", scene, progress=progress)
            assert isinstance(place, PlaceResult)
            self.show_place(place)
            self.actions.notify(f"Reach study done: {study_markdown(place)}".replace("**", ""))
            return place

        return self._start("Reach study", label, study)

    def show_place(self, place: PlaceResult | None) -> None:
        """Draw a study's heat map and list its candidates, best first (None: none)."""
        self.place = place
        if place is None:
            self.view.set_heat(None)
            set_options(self.candidate, (NO_STUDY,))
            self.study_line.content = ""
            return
        self.view.set_heat(heat_tiles(place))
        labels = tuple(candidate_label(r, place, int(c)) for r, c in enumerate(place.ranking))
        with self.actions.wire.quiet():
            set_options(self.candidate, labels)
            set_value(self.candidate, labels[0])
        self.study_line.content = study_markdown(place)

    def pick_tile(self, origin: Any, direction: Any, client: Client = None) -> int | None:
        """A click ray on the heat map: the robot's base to the tile's best candidate
        (the session's new generation; None: the ray met no tile)."""
        i = self.view.tile_at(origin, direction)
        tiles, place = self.view.tiles, self.place
        if i is None or tiles is None or place is None:
            self.actions.notify("The click met no tile of the heat map.", client)
            return None
        return self.move_to(int(tiles.candidate[i]), client)

    def move_to(self, c: int, client: Client = None) -> int:
        """The robot's base to candidate ``c`` of the study (one undo step)."""
        place = self.place
        if place is None:
            raise InputError("run the reach study first")
        T = np.asarray(place.candidates.poses[c], dtype=np.float64)
        gen = self.actions.move_base(T, next(self._serial))
        rank = int(np.nonzero(place.ranking == c)[0][0])
        self.actions.notify(f"Robot moved to {candidate_label(rank, place, c)}.", client)
        return gen

    def move_to_picked(self, client: Client = None) -> int:
        """The robot's base to the candidate picked in the ranked list."""
        place, value = self.place, self.candidate.value
        if place is None or value == NO_STUDY:
            raise InputError("run the reach study first")
        rank = list(self.candidate.options).index(value)
        return self.move_to(int(place.ranking[rank]), client)

    # -- a job of several stations -------------------------------------------------------
    def open_cover_file(self, name: str, content: bytes) -> CoverFile:
        """An uploaded ``ff3d-cover/1`` file, drawn."""
        if not name.lower().endswith(".json"):
            raise InputError(f"{name!r}: a cover file ends in .json (ff3d-cover/1)")
        cover = read_cover(content, name)
        self.show_cover(cover, content)
        return cover

    def show_cover(self, cover: CoverFile | None, content: bytes | None = None) -> CoverFile | None:
        """Draw a job (None: none) and step to its first station."""
        scene = self.actions.session.scene
        if cover is not None and cover.robot and cover.robot != scene.robot.label:
            self.actions.notify(
                f"{cover.name}: planned for {cover.robot!r}; the stations are drawn with "
                f"{scene.robot.label!r}, the scene's robot."
            )
        self.view.set_cover(cover, robot_urdf(scene.robot.urdf))
        self.cover, self.cover_bytes = cover, content
        self.job_line.content = "" if cover is None else job_markdown(cover)
        self.step = None
        self.previous.disabled = self.next.disabled = cover is None
        if cover is not None:
            self.step_to(0)
        else:
            self.station_line.content = ""
        return cover

    def run_cover(self) -> Future[object]:
        """Start the job of several stations on the task worker (slow: it studies, covers,
        plans and checks every station)."""
        scene = self.actions.session.scene
        check_stations_scene(scene)
        label = f"Planning the stations of {scene.name!r} (minutes: every station planned and checked)"  # fmt: skip
        self.job_line.content = "Plan stations: starting (this takes minutes)…"

        def job() -> CoverResult:
            progress = self._progress(self.job_line, "Plan stations")
            result = run_stations("cover", scene, progress=progress)
            assert not isinstance(result, PlaceResult)
            data = result_bytes(result)
            cover = read_cover(data, f"{scene.name}-cover.json")
            self.show_cover(cover, data)
            self.actions.notify(f"Stations planned: {job_markdown(cover)}".replace("**", ""))
            return result

        return self._start("Plan stations", label, job)

    def step_to(self, step: int) -> None:
        """Highlight the ``step``-th station visited (wrapping) and show its numbers."""
        cover = self.cover
        if cover is None:
            raise InputError("open a cover file or plan the stations first")
        self.step = step % len(cover.order)
        self.view.highlight(cover.order[self.step])
        self.station_line.content = station_markdown(cover, self.step)

    def step_by(self, delta: int) -> None:
        self.step_to((self.step or 0) + delta)


def build(server: viser.ViserServer, actions: Actions, view: StationsView) -> StationsControls:
    gui, wire = server.gui, actions.wire
    note = gui.add_markdown(NO_STATIONS)
    with gui.add_folder("Stations") as folder:
        study = gui.add_button(
            "Reach study", icon=viser.Icon.MAP_PIN,
            hint="every candidate base in stations.area against every target point (tens of "
            "seconds on a big structure); the heat map's tiles: ctrl-click one to move the "
            "robot there",
        )  # fmt: skip
        study_line = gui.add_markdown("")
        candidate = gui.add_dropdown("Candidate", (NO_STUDY,), initial_value=NO_STUDY)
        move = gui.add_button("Move the robot here", icon=viser.Icon.ARROWS_MOVE)
        open_cover = gui.add_upload_button(
            "Open a cover file", icon=viser.Icon.FOLDER_OPEN, mime_type=".json",
            hint="an ff3d-cover/1 file (ff3d cover SCENE --out COVER.json, or POST /cover)",
        )  # fmt: skip
        plan = gui.add_button(
            "Plan stations (slow)", icon=viser.Icon.ROUTE,
            hint="choose the fewest stations, plan and check each, lay the union coat: many "
            "minutes on a big structure",
        )  # fmt: skip
        job_line = gui.add_markdown("")
        previous = gui.add_button("Previous station", icon=viser.Icon.PLAYER_TRACK_PREV, disabled=True)  # fmt: skip
        next_ = gui.add_button("Next station", icon=viser.Icon.PLAYER_TRACK_NEXT, disabled=True)
        station_line = gui.add_markdown("")
    c = StationsControls(
        actions, view, note, folder, study, study_line, candidate, move, open_cover, plan,
        job_line, previous, next_, station_line,
    )  # fmt: skip
    wire.on_scene_click(server.scene, c.pick_tile, modifier=TILE_CLICK)
    wire.on_click(study, "Reach study", lambda _client: c.run_study())
    wire.on_click(move, "Move the robot here", c.move_to_picked)
    wire.on_upload(open_cover, "Open", lambda f: c.open_cover_file(f.name, f.content))
    wire.on_click(plan, "Plan stations", lambda _client: c.run_cover())
    wire.on_click(previous, "Previous station", lambda _client: c.step_by(-1))
    wire.on_click(next_, "Next station", lambda _client: c.step_by(1))
    c.sync(actions.session.scene)
    return c
