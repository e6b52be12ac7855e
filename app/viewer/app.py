"""The app on one viser server: its parts composed, and how it follows the session.

**One shared scene.** Every browser tab sees and edits the same
:class:`~app.viewer.session.Session`: the same scene, path, parameters, plan, playback
time and undo history; only the camera is per tab. A spray job is one physical set-up,
so two tabs (an engineer at the desk and one at the lift, or a supervisor watching)
should never disagree about it; a second tab costs no extra planning and almost no
memory, and viser's server-scoped nodes and widgets keep every tab in step by themselves.
Edits from several tabs at once are serialised by the session lock (the last one wins,
each is one undo step).

**What a newcomer sees first**: the work line and bar on top of the panel (compiling,
planning, checking exactly, ready or failed and why: :mod:`app.viewer.progress`), the
robot and its path framed from a three-quarter view (:mod:`app.viewer.camera`), and the
legend of what is drawn (:mod:`app.viewer.legend`).

Threads: viser runs sync callbacks on its pool; they only edit the session (short, under
its lock) and update handles. Planning runs on the session's worker threads; playback
on its own clock thread; the reach shading on its own worker. Nothing blocks viser's
event loop.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import viser

from app.service.kernels import Kernels, watch_compiles
from app.service.scans import ScanLimits, ScanStore
from app.viewer import camera, icons, plots, status
from app.viewer.actions import Actions
from app.viewer.controls import (
    compare,
    coverage,
    export,
    obstacles,
    parameters,
    path,
    playback,
    robot,
)
from app.viewer.controls import scene as scene_controls
from app.viewer.controls import stations as stations_controls
from app.viewer.controls import sweep as sweep_controls
from app.viewer.controls import view as view_controls
from app.viewer.drawing import PlanDrawing, step_at
from app.viewer.legend import kind
from app.viewer.playback import Playback
from app.viewer.progress import DIM_AFTER_S, Work, WorkStatus, work_state
from app.viewer.reach import ReachCheck, ReachView
from app.viewer.scene_view import SceneView
from app.viewer.session import PlanResult, Session
from app.viewer.stations_view import StationsView
from app.viewer.upload_cap import UploadCaps
from app.viewer.wiring import Messages, Wiring
from ff3d.errors import InputError
from ff3d.scene import Scene

icons.install()  # before the side panel is built: its icons read in one pass

WELCOME = (
    "Click the work surface to add waypoints (Reachable area in the legend under View "
    "shows where the arm reaches); select an obstacle to move it. The legend says what "
    "each colour is."
)
#: How often the time field and the charts' cursor follow the playback (Hz); the 3D
#: view follows every frame.
DISPLAY_HZ = 5.0


@dataclass
class Controls:
    """The side panel: every folder's and tab's controls."""

    wire: Wiring
    playback: playback.PlaybackControls
    status: status.StatusControls
    view: view_controls.ViewControls
    compare: compare.CompareControls
    scene: scene_controls.SceneControls
    path: path.PathControls
    obstacles: obstacles.ObstacleControls
    robot: robot.RobotControls
    parameters: parameters.ParameterControls
    export: export.ExportControls
    coverage: coverage.CoverageControls
    stations: stations_controls.StationsControls

    def sync(self, scene: Scene) -> None:
        """Show ``scene``'s values (quietly: not taken for the user's edits)."""
        with self.wire.quiet():
            for c in (
                self.scene,
                self.path,
                self.obstacles,
                self.robot,
                self.parameters,
                self.view,
                self.stations,
            ):
                c.sync(scene)


def build_controls(
    server: viser.ViserServer, actions: Actions, scene: Scene, stations: StationsView
) -> Controls:
    """The panel's layout: playback, status, the view (camera and legend) and the
    fields-off plan on top, then tabs for editing, the coat, the stations, the
    parameters, the exports and sweeps."""
    gui = server.gui
    playback_c = playback.build(gui, actions)
    status_c = status.build(gui, actions)
    view_c = view_controls.build(gui, actions)
    compare_c = compare.build(gui, actions)
    tabs = gui.add_tab_group()
    with tabs.add_tab("Edit", viser.Icon.PENCIL):
        scene_c = scene_controls.build(gui, actions, scene)
        path_c = path.build(server, actions)
        obstacles_c = obstacles.build(server, actions)
        robot_c = robot.build(server, actions)
    with tabs.add_tab("Coat", viser.Icon.PAINT):
        coverage_c = coverage.build(server, actions)
    with tabs.add_tab("Stations", viser.Icon.MAP_PIN):
        stations_c = stations_controls.build(server, actions, stations)
    with tabs.add_tab("Parameters", viser.Icon.ADJUSTMENTS):
        parameters_c = parameters.build(gui, actions, scene)
    with tabs.add_tab("Export", viser.Icon.DOWNLOAD):
        export_c = export.build(gui, actions)
    with tabs.add_tab("Sweep", viser.Icon.CHART_DOTS):
        sweep_controls.build(gui, actions)  # kept alive by its widgets' callbacks
    return Controls(
        actions.wire, playback_c, status_c, view_c, compare_c, scene_c, path_c, obstacles_c,
        robot_c, parameters_c, export_c, coverage_c, stations_c,
    )  # fmt: skip


class ViewerApp:
    """The app on one viser server; every tab shares ``session``.

    Parts: the work line (:attr:`work`), the scene being edited in the 3D view
    (:attr:`view`), the plan in it (:attr:`drawing`), the reach shading, the cameras, the
    charts, the playback clock, the user's actions, the controls. It follows the
    session: an edit redraws the scene and syncs the controls; a plan, its comparison
    and their checks are drawn as they come (never an older one over a newer one); a
    playback frame shows one instant.

    Args:
        server, session: the viser server and the shared session.
        kernels: the planner's kernels (:class:`~app.service.kernels.Kernels`): a compile
            beside the app that the session's planner waits for is shown while it runs.
        start: start the session's planners now (tests may start them later).
        scans: where uploaded scans are kept (None: scans cannot be uploaded).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        session: Session,
        kernels: Kernels | None = None,
        *,
        start: bool = True,
        scans: ScanStore | None = None,
    ):
        self.server, self.session = server, session
        self.kernels = kernels or Kernels()
        self._lock = threading.RLock()  # what is drawn
        self._drawn_cond = threading.Condition(self._lock)
        self.result: PlanResult | None = None
        self.drawn_generation = 0
        self.drawn_at: dict[int, float] = {}  # generation -> perf_counter() when drawn
        #: generation -> perf_counter() when its exact check was shown (the status line,
        #: the clearance chart unless a chart update is due within its 4 Hz throttle)
        self.verified_at: dict[int, float] = {}
        self.unreachable: dict[int, str] = {}
        self._shown_at = 0.0
        self._closed = False
        scene = session.scene
        self._configure(server)
        self.compiles = watch_compiles()
        self.work = WorkStatus(server.gui, self._work)  # first: seen from the first frame
        self.messages = Messages(server.gui)
        self.view = SceneView(server)
        self.drawing = PlanDrawing(server)
        self.drawing.ensure_robot(scene)
        self.reach_view = ReachView(server, ReachCheck())
        self.stations_view = StationsView(server)
        self.cameras = camera.Cameras(server)
        self.wire = Wiring(self.messages, self.redraw)
        self.playback = Playback(self._on_frame)
        self.actions = Actions(
            session, self.view, self.drawing, self.playback, self.wire, self.redraw,
            cameras=self.cameras, reach=self.reach_view.check, on_layer=self._on_layer,
            scans=scans,
        )  # fmt: skip
        self.actions.layers["reach"] = self.reach_view.layer
        self.actions.layers["stations"] = self.stations_view.layer
        self.reach_view.layer.visible = kind("reach").shown
        self.controls = build_controls(server, self.actions, scene, self.stations_view)
        # a file past the scan store's cap is refused by its size, before it is sent
        self.upload_caps = UploadCaps(server, self._upload_refused)
        cap = (scans.limits if scans is not None else ScanLimits()).max_bytes
        self.upload_caps.cap(self.controls.scene.add_mesh, cap)
        self.charts = plots.build(server)
        self.cameras.show(lambda aspect: camera.frame(scene, aspect=aspect))
        self._listen()
        self.redraw()
        if (latest := session.latest) is not None:  # a plan that finished before we listened
            for what in ("plan", "compare", "verify", "compare_verify"):
                self._on_result(latest, what)
        if start:
            session.start()
        self.work.refresh()
        self.messages.notify(WELCOME)

    def _upload_refused(
        self, client: viser.ClientHandle | None, name: str, size: int, cap: int
    ) -> None:
        self.messages.notify(
            f"Add {name!r}: the file is {size:,} bytes; meshes and scans of at most {cap:,} "
            "bytes are taken (it was not read: thin or crop the scan first)",
            error=True, client=client,
        )  # fmt: skip

    @staticmethod
    def _configure(server: viser.ViserServer) -> None:
        server.gui.configure_theme(show_share_button=False, control_width="medium")
        server.gui.set_panel_label("ff3d · 3D-F² spray planner")
        server.gui.main_panel.dock_right()
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/grid", width=6.0, height=6.0, cell_size=0.25)

    def _listen(self) -> None:
        self.session.on_scene_change(lambda _scene, gen: self._edited(gen))
        self.session.subscribe(self._on_result)
        self.session.on_stage(self.work.update_soon)  # never holds the planner up
        self.session.on_task(self.work.update)
        self.kernels.listeners.append(self.work.update)
        self.compiles.listeners.append(self.work.update)

    def _work(self) -> Work:
        """What the work line shows now."""
        compiling = self.kernels.compiling_for_s()
        if compiling is None and self.compiles.running and self.compiles.since is not None:
            compiling = time.monotonic() - self.compiles.since  # in this process
        # Read without the app's lock: this runs on the planner's and the checker's
        # threads (their stage listeners), which must never wait for a redraw to end.
        # Each attribute is replaced whole, never changed in place; a line drawn from a
        # result and the reach of the edit after it is put right by the next refresh.
        result, unreachable = self.result, self.unreachable
        n = 0 if result is None else len(status.plan_warnings(result, unreachable))
        return work_state(compiling, self.session.generation, result, n, self.session.task)

    def _edited(self, generation: int) -> None:
        """An edit: draw the scene, say "planning", and dim the plan drawn if the new one
        takes longer than :data:`~app.viewer.progress.DIM_AFTER_S`."""
        self.redraw()
        self.work.refresh()
        timer = threading.Timer(DIM_AFTER_S, self._dim_if_still, args=(generation,))
        timer.daemon = True
        timer.start()

    def _dim_if_still(self, generation: int) -> None:
        with self._lock:
            if not self._closed and self.drawn_generation < generation and self.result is not None:
                self.drawing.set_dimmed(True)

    def redraw(self) -> None:
        """Draw the session's newest scene and show it in the controls."""
        with self._lock:
            scene = self.session.scene  # the newest, whichever edit called
            obstacle, waypoint = self.actions.selection(scene)
            try:
                geometry = self.actions.geometry.get(scene)
                self.unreachable = self.actions.reach.unreachable(scene, geometry)
            except InputError:  # a scene the planner refuses (the plan says why): drawn
                self.unreachable = {}
            self.view.update(scene, obstacle, waypoint, self.wire.dragging, self.unreachable)
            self.reach_view.update(scene)
            self.controls.sync(scene)
            if self.result is not None:
                planning = self.result.generation < self.session.generation
                self.controls.status.show(self.result, planning, self.unreachable)

    def _on_layer(self, key: str, shown: bool) -> None:
        self.controls.view.show_kind(key, shown)
        if key == "ghost":
            self.controls.compare.sync_shown(shown)

    def _on_result(self, result: PlanResult, what: str) -> None:
        with self._lock:
            current = self.result
            if self._closed or (current is not None and result.generation < current.generation):
                return  # an older generation finished late: never drawn over a newer one
            self.result = result
            if what == "plan":
                self._draw_plan(result)
            elif what in ("compare", "compare_verify"):
                self.drawing.set_compare(result.compare)
            elif what == "verify" and result.traj is not None:
                self.charts.set_verification(
                    result.traj, result.verify_state, result.verify_message
                )
            planning = result.generation < self.session.generation
            self.controls.status.show(result, planning, self.unreachable)
            self.controls.compare.show_result(result)
            if what == "plan":
                self.drawn_generation = result.generation
                self.drawn_at[result.generation] = time.perf_counter()
                self._drawn_cond.notify_all()
        self.work.refresh()
        if what == "verify":  # shown: the charts, the status and the work line
            with self._lock:
                self.verified_at[result.generation] = time.perf_counter()
                for g in [g for g in self.verified_at if g < result.generation - 64]:
                    del self.verified_at[g]
                self._drawn_cond.notify_all()

    def _draw_plan(self, result: PlanResult) -> None:
        traj = result.traj
        self.drawing.set_plan(traj)
        self.drawing.set_compare(None)
        self.actions.highlight(None, None)
        if traj is not None and traj.n_steps:
            self.playback.set_duration(float(traj.time[-1]))
            self.controls.playback.set_duration(float(traj.time[-1]), traj.scene.planner.dt_s)
            self.drawing.show_step(step_at(self.playback.time, traj))
        self.charts.set_plan(traj)
        self.show_time(self.playback.time)

    def _on_frame(self, t: float, playing: bool) -> None:
        with self._lock:
            traj = self.drawing.traj
            if traj is not None and traj.n_steps:
                self.drawing.show_step(step_at(t, traj))
        now = time.monotonic()
        if not playing or now - self._shown_at >= 1.0 / DISPLAY_HZ:
            self._shown_at = now
            self.show_time(t)
        self.controls.playback.show_playing(playing)

    def show_time(self, t: float) -> None:
        """The time field and the charts' cursor at ``t`` (s), together: one source."""
        with self.server.atomic():
            self.controls.playback.show_time(t)
            self.charts.set_cursor(t)

    # -- tests and measurements ----------------------------------------------------------
    def select_obstacle(self, name: str | None) -> None:
        self.actions.select_obstacle(name)

    def wait_gizmo_events(self, timeout: float = 10.0) -> None:
        """Block until the gizmo events received so far are applied."""
        self.wire.wait_drags(timeout)

    def wait_drawn(self, generation: int | None = None, timeout: float = 30.0) -> PlanResult:
        """Block until the plan of ``generation`` (default: the session's current one)
        or a newer one is drawn."""
        g = self.session.generation if generation is None else generation
        deadline = time.monotonic() + timeout
        with self._drawn_cond:
            while self.drawn_generation < g:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"plan of generation {g} not drawn in {timeout} s")
                self._drawn_cond.wait(left)
            assert self.result is not None
            return self.result

    def wait_verified_shown(self, generation: int, timeout: float = 30.0) -> float:
        """Block until the exact check of ``generation`` is shown; when it was
        (``perf_counter()``)."""
        deadline = time.monotonic() + timeout
        with self._drawn_cond:
            while generation not in self.verified_at:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"check of generation {generation} not shown in {timeout} s")
                self._drawn_cond.wait(left)
            return self.verified_at[generation]

    def close(self) -> None:
        with self._lock:
            self._closed = True
        self.work.close()
        self.playback.close()
        self.wire.close()
        self.session.close()
        self.charts.close()
        self.reach_view.close()
        self.kernels.close()
