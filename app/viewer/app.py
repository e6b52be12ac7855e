"""The browser app: set up a spray job and watch the 3D-F² plan react live.

``ff3d app`` runs :func:`run_app`; the combined server calls :func:`start_app`.

**One shared scene.** Every browser tab sees and edits the same :class:`~app.session.Session`:
the same scene, path, parameters, plan, playback time and undo history; only the camera
is per tab. A spray job is one physical set-up, so two tabs (an engineer at the desk and
one at the lift, or a supervisor watching) should never disagree about it; a second tab
costs no extra planning and almost no memory, and viser's server-scoped nodes and
widgets keep every tab in step by themselves. Edits from several tabs at once are
serialised by the session lock (the last one wins, each is one undo step).

Threads: viser runs sync callbacks on its pool; they only edit the session (short, under
its lock) and update handles. Planning runs on the session's worker threads; playback
on its own clock thread. Nothing blocks viser's event loop.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import viser

from app.viewer import editing, palette
from app.viewer.drawing import PlanDrawing
from app.viewer.palette import hex_rgb
from app.viewer.panels import (
    CLICK_MODES,
    EXPORTS,
    MESH_UNITS,
    NONE,
    Panels,
    build_link_controls,
    build_panels,
    case_options,
    set_value,
)
from app.viewer.playback import Playback
from app.viewer.plots import Charts
from app.viewer.scene_view import SceneView
from app.viewer.session import PlanResult, Session, describe_error
from ff3d import transforms as tf
from ff3d.data import list_scenes, scene_file, scenes_dir
from ff3d.errors import NotFound, SceneError
from ff3d.scene import Scene, load_scene, parse_scene_text, save_scene
from ff3d.trajectory import Trajectory

DEFAULT_SCENE = "case1_ceiling"
#: Time-slider updates per second while playing (the slider is a GUI message).
SLIDER_HZ = 8.0
#: Most warnings listed as buttons (the rest are counted).
MAX_WARNING_BUTTONS = 8


def resolve_scene(scene: str | Path | None) -> Scene:
    """A scene name in ``scenes/`` or a scene file path (the operator's command line)."""
    if scene is None:
        return load_scene(scene_file(DEFAULT_SCENE))
    p = Path(scene)
    if p.is_file():
        return load_scene(p)
    if any(sep in str(scene) for sep in ("/", "\\")):
        raise SceneError("", "no such scene file", str(scene))
    return load_scene(scene_file(str(scene)))


@dataclass(frozen=True)
class Warning_:
    """One thing the user should look at: when (s, or None) and what."""

    time_s: float | None
    text: str
    kind: str


def plan_warnings(result: PlanResult) -> list[Warning_]:
    """IK failures, collisions and joint-limit hits of a result, in time order."""
    out: list[Warning_] = []
    if result.error is not None:
        out.append(Warning_(None, f"Cannot plan: {result.error}", "error"))
    traj = result.traj
    if traj is None:
        return out
    if traj.ik_failure is not None:
        f = traj.ik_failure
        out.append(Warning_(f.time_s, f"IK failure ({f.reason}): {f.message}", "ik"))
    if result.verify_state == "done" and traj.verification is not None:
        s = traj.summary()
        dt = traj.scene.planner.dt_s
        for c in s.get("collisions") or []:
            t = c.get("first_time_s", (c.get("first_step") or 0) * dt)
            d = c.get("min_distance_m")
            depth = f", {-1e3 * d:.1f} mm deep" if isinstance(d, (int, float)) and d < 0 else ""
            until = c.get("last_time_s")
            span = f"–{until:.1f} s" if isinstance(until, (int, float)) else ""
            out.append(
                Warning_(
                    float(t),
                    f"Collision: {c.get('body', '?')} with {c.get('obstacle', '?')}, "
                    f"t = {float(t):.1f}{span}{depth}",
                    "collision",
                )
            )
        for key, what in (
            ("joint_limit_violations", "joint limit"),
            ("joint_speed_violations", "joint speed limit"),
        ):
            for v in s.get(key) or []:
                t = (v.get("first_step") or 0) * dt
                out.append(
                    Warning_(
                        float(t),
                        f"{what.capitalize()}: {v.get('joint', '?')} at t = {t:.1f} s",
                        "limit",
                    )
                )
    out.sort(key=lambda w: (w.time_s is not None, w.time_s or 0.0))
    return out


def camera_view(scene: Scene, distance: float = 2.1) -> tuple[np.ndarray, np.ndarray]:
    """A look-at target (between the robot and its path) and a camera position from
    which no obstacle hides it (the first clear one of a few directions around it)."""
    base = np.asarray(scene.robot.T_world_base)[:3, 3]
    target = base + np.array([0.0, 0.0, 0.5])
    if scene.path is not None and scene.path.waypoints:
        c = np.mean([w.point for w in scene.path.waypoints], axis=0)
        target = 0.5 * (target + c)
    candidates = []
    for elev in (-0.15, 0.1, -0.4):
        for az in (-60.0, -120.0, -30.0, -150.0, 60.0, 120.0, 30.0, 150.0, 0.0, 180.0, -90.0, 90.0):
            a = math.radians(az)
            d = np.array([math.cos(a), math.sin(a), elev])
            candidates.append(d / np.linalg.norm(d))
    for d in candidates:
        hit = editing.pick(scene, target, d)
        if hit is None or hit.distance > distance:
            return target, target + distance * d
    return target, target + distance * candidates[0]


def summary_markdown(result: PlanResult | None, planning: bool) -> str:
    if result is None:
        return (
            "Planning… (the first plan after an install also compiles the planner: about "
            "half a minute, once)"
        )
    head = " *(re-planning…)*" if planning else ""
    if result.traj is None:
        return f"**No plan**{head}: {result.error}"
    traj = result.traj
    s = traj.summary()
    lines = [
        f"**{s['steps']} steps**, sim **{s['sim_time_s']:.1f} s**, compute "
        f"**{1e3 * s['compute_time_s']:.0f} ms**{head}",
        f"path {s['path_length_m']:.3f} m at {1e3 * traj.scene.planner.speed_mps:.0f} mm/s; "
        f"{'completed' if s['completed'] else 'stopped early'}"
        f"{'' if traj.scene.planner.fields else '; **fields off**'}",
    ]
    if result.verify_state == "done" and s.get("min_clearance_m") is not None:
        lines.append(f"min clearance **{1e3 * s['min_clearance_m']:.1f} mm** (exact)")
    elif result.verify_state == "pending":
        lines.append("min clearance: verifying…")
    elif result.verify_state == "failed":
        lines.append(f"min clearance: verification failed: {result.verify_message}")
    cx = ", ".join(f"{k} {v:.3f}" for k, v in s["min_cx"].items())
    lines.append(f"min Cx: {cx}")
    return "  \n".join(lines)


class ViewerApp:
    """The app on one viser server: every tab shares one :class:`Session`."""

    def __init__(self, server: viser.ViserServer, session: Session):
        self.server = server
        self.session = session
        self._lock = threading.RLock()  # selection, GUI sync, drawn result
        self._tls = threading.local()
        self._drawn_cond = threading.Condition(self._lock)
        self.geometry = editing.GeometryCache()
        self.selected_obstacle: str | None = None
        self.selected_waypoint: int | None = None
        self.dragging: set[str] = set()
        self._drag_serial = 0
        self.result: PlanResult | None = None
        self.drawn_generation = 0
        self.drawn_at: dict[int, float] = {}
        self.last_export: tuple[str, bytes] | None = None
        self._slider_sent = 0.0
        self._warning_key: tuple[Any, ...] = ()
        self._field_names: tuple[str, ...] = ()
        self._closed = False
        self._gizmo_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ff3d-gizmo")

        server.gui.configure_theme(show_share_button=False, control_width="medium")
        server.gui.set_panel_label("ff3d · 3D-F² spray planner")
        server.scene.set_up_direction("+z")
        scene = session.scene
        self._set_camera(scene)
        self._draw_lift(scene)
        server.scene.add_grid("/grid", width=6.0, height=6.0, cell_size=0.25, position=(0, 0, 0))

        self.view = SceneView(server)
        self.drawing = PlanDrawing(server)
        self.drawing.ensure_robot(scene)
        self.panels: Panels = build_panels(server, scene)
        plots = server.gui.add_panel()
        with plots.add_tab("Plots", viser.Icon.CHART_LINE):
            self.charts = Charts(server.gui)
        plots.dock_left()
        plots.set_width(380)
        self.playback = Playback(self._on_frame)
        self._wire()
        session.on_scene_change(self._on_scene_change)
        session.subscribe(self._on_result)
        self._on_scene_change(scene, session.generation)
        latest = session.latest  # a plan that finished before we listened
        if latest is not None:
            self._on_result(latest, "plan")
            if latest.compare is not None:
                self._on_result(latest, "compare")
            if latest.verify_state != "pending":
                self._on_result(latest, "verify")
        session.start()
        self.notify(
            "Click the ceiling (a work surface) to add waypoints; select an obstacle to drag it."
        )

    # -- small helpers ------------------------------------------------------------------
    @contextlib.contextmanager
    def _quiet(self) -> Iterator[None]:
        """Set widget values from code without their callbacks editing the scene."""
        depth = getattr(self._tls, "quiet", 0)
        self._tls.quiet = depth + 1
        try:
            yield
        finally:
            self._tls.quiet = depth

    def _is_quiet(self) -> bool:
        return getattr(self._tls, "quiet", 0) > 0

    def notify(
        self, text: str, *, error: bool = False, client: viser.ClientHandle | None = None
    ) -> None:
        """Show a message in the panel (and as a toast in the tab that caused it)."""
        self.panels.message.content = (
            f"<span style='color:{hex_rgb(palette.ERROR)}'>⚠ {text}</span>" if error else text
        )
        if client is not None:
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                client.add_notification(
                    "Cannot do that" if error else "ff3d", text,
                    color="red" if error else "blue", auto_close_seconds=8.0,
                )  # fmt: skip

    def _guard(self, what: str, client: viser.ClientHandle | None, fn: Callable[[], Any]) -> Any:
        """Run a user action; a failure becomes a message, never a traceback."""
        try:
            return fn()
        except Exception as e:
            self.notify(f"{what}: {describe_error(e)}", error=True, client=client)
            return None

    def _set_camera(self, scene: Scene) -> None:
        """Aim the initial camera at the robot and the path from a side no obstacle hides."""
        target, position = camera_view(scene)
        cam = self.server.initial_camera
        cam.look_at = tuple(target)
        cam.position = tuple(position)
        cam.up = (0.0, 0.0, 1.0)
        for client in self.server.get_clients().values():
            with contextlib.suppress(Exception):
                client.camera.look_at = tuple(target)
                client.camera.position = tuple(position)

    def _draw_lift(self, scene: Scene) -> None:
        """The lift platform under the robot's base (a picture only, not an obstacle)."""
        base = np.asarray(scene.robot.T_world_base)[:3, 3]
        if base[2] > 0.1:
            self.server.scene.add_box(
                "/lift", color=palette.LIFT, dimensions=(0.45, 0.45, float(base[2])),
                position=(float(base[0]), float(base[1]), float(base[2]) / 2),
            )  # fmt: skip
        else:
            with contextlib.suppress(Exception):
                self.server.scene.remove_by_name("/lift")

    # -- wiring -------------------------------------------------------------------------
    def _wire(self) -> None:
        p = self.panels
        scene = self.server.scene

        @scene.on_click()
        def _(event: viser.SceneClickEvent) -> None:
            self.handle_click(event.ray_origin, event.ray_direction, event.client)

        # Gizmo events are taken in order on viser's event loop (an async callback that
        # only copies the pose) and applied in order on one thread: a drag is one undo
        # step and its last pose always wins, without blocking the event loop.
        @self.view.obstacle_gizmo.on_update
        async def _(event: viser.TransformControlsEvent) -> None:
            pose = (np.array(event.target.wxyz), np.array(event.target.position))
            self._in_order(self._on_obstacle_gizmo, event.phase, pose, event.client)

        @self.view.waypoint_gizmo.on_update
        async def _(event: viser.TransformControlsEvent) -> None:
            pose = (np.array(event.target.wxyz), np.array(event.target.position))
            self._in_order(self._on_waypoint_gizmo, event.phase, pose, event.client)

        # playback
        @p.play.on_click
        def _(event: viser.GuiEvent) -> None:
            if self.playback.playing:
                self.playback.pause()
            else:
                self.playback.play()
            self._sync_play_button()

        @p.time.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                self.playback.seek(float(p.time.value))

        @p.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                self.playback.set_speed(float(p.speed.value.rstrip("×")))

        @p.loop.on_update
        def _(event: viser.GuiEvent) -> None:
            self.playback.loop = bool(p.loop.value)

        @p.compare.on_update
        def _(event: viser.GuiEvent) -> None:
            self.drawing.set_show_compare(bool(p.compare.value))

        # scene
        @p.case.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                self._guard("Open case", event.client, lambda: self.open_case(p.case.value))

        @p.open_scene.on_upload
        def _(event: viser.GuiEvent) -> None:
            f = p.open_scene.value
            self.on_scene_upload(f.name, f.content, event.client)

        @p.add_mesh.on_upload
        def _(event: viser.GuiEvent) -> None:
            f = p.add_mesh.value
            self.on_mesh_upload(f.name, f.content, event.client)

        # path
        @p.waypoint.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                v = p.waypoint.value
                self.select_waypoint(None if v == NONE else int(v) - 1)

        @p.insert.on_click
        def _(event: viser.GuiEvent) -> None:
            self._guard("Insert waypoint", event.client, self.insert_waypoint)

        @p.delete_waypoint.on_click
        def _(event: viser.GuiEvent) -> None:
            self._guard("Delete waypoint", event.client, self.delete_waypoint)

        @p.clear.on_click
        def _(event: viser.GuiEvent) -> None:
            self._guard("Clear path", event.client, self.clear_path)

        @p.follow_surface.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                v = bool(p.follow_surface.value)
                self._guard("Follow surface", event.client, lambda: self._edit_path_flag(v))

        @p.undo.on_click
        def _(event: viser.GuiEvent) -> None:
            if not self.session.undo():
                self.notify("Nothing to undo.", client=event.client)

        @p.redo.on_click
        def _(event: viser.GuiEvent) -> None:
            if not self.session.redo():
                self.notify("Nothing to redo.", client=event.client)

        # obstacles
        @p.obstacle.on_update
        def _(event: viser.GuiEvent) -> None:
            if not self._is_quiet():
                v = p.obstacle.value
                self.select_obstacle(None if v == NONE else v)

        @p.add_shape.on_click
        def _(event: viser.GuiEvent) -> None:
            shape = p.add_shape.value
            self._guard(f"Add {shape}", event.client, lambda: self.add_primitive(shape))

        @p.delete_obstacle.on_click
        def _(event: viser.GuiEvent) -> None:
            self._guard("Delete obstacle", event.client, self.delete_obstacle)

        # parameters
        def planner_param(handle: Any, key: str, label: str, cast: Callable[[Any], Any]) -> None:
            @handle.on_update
            def _(event: viser.GuiEvent) -> None:
                if self._is_quiet():
                    return
                value = cast(handle.value)
                self._guard(
                    label, event.client,
                    lambda: self.set_param(("planner", key), label,
                                           lambda s: editing.set_planner(s, **{key: value})),
                )  # fmt: skip

        planner_param(p.speed_mps, "speed_mps", "v_p", float)
        planner_param(p.dt_s, "dt_s", "dt", float)
        planner_param(p.ksp, "ksp", "Ksp", float)
        planner_param(p.km, "km", "Km", float)
        planner_param(p.fields_on, "fields", "Force fields", bool)
        planner_param(p.moment_mode, "moment_mode", "Moment mode", str)

        @p.stream_m.on_update
        def _(event: viser.GuiEvent) -> None:
            if self._is_quiet():
                return
            v = float(p.stream_m.value)
            self._guard(
                "Stream length", event.client,
                lambda: self.set_param(("stream",), "stream length",
                                       lambda s: editing.set_stream_length(s, v)),
            )  # fmt: skip

        for name in EXPORTS:
            self._wire_export(name)

    def _wire_export(self, name: str) -> None:
        @self.panels.export[name].on_click
        def _(event: viser.GuiEvent) -> None:
            def send() -> None:
                filename, data = self.export_file(name)
                self.last_export = (filename, data)
                if event.client is not None:
                    event.client.send_file_download(filename, data, save_immediately=True)
                self.notify(f"Exported {filename} ({len(data) / 1024:.1f} KiB).")

            self._guard(f"Export {name}", event.client, send)

    def _wire_link_controls(self) -> None:
        for fname, c in self.panels.link_controls.items():
            for key, handle in (("kf", c.kf), ("kp", c.kp), ("er", c.er)):
                self._wire_field_param(fname, key, handle)

    def _wire_field_param(self, fname: str, key: str, handle: Any) -> None:
        @handle.on_update
        def _(event: viser.GuiEvent) -> None:
            if self._is_quiet():
                return
            value = float(handle.value)
            label = f"{fname} {key.capitalize()}"
            self._guard(
                label, event.client,
                lambda: self.set_param(("field", fname, key), label,
                                       lambda s: editing.set_field(s, fname, **{key: value})),
            )  # fmt: skip

    # -- actions (callbacks and tests call these) ---------------------------------------
    def on_scene_upload(
        self, filename: str, content: bytes, client: viser.ClientHandle | None = None
    ) -> None:
        """A scene file came through the upload button (errors become messages)."""
        self._guard(f"Open {filename!r}", client, lambda: self.open_scene_bytes(filename, content))

    def on_mesh_upload(
        self, filename: str, content: bytes, client: viser.ClientHandle | None = None
    ) -> None:
        """A mesh file came through the upload button, in the chosen units."""
        scale = MESH_UNITS[self.panels.mesh_units.value]
        self._guard(
            f"Add mesh {filename!r}", client, lambda: self.add_mesh_bytes(filename, content, scale)
        )

    def set_param(self, key: tuple[str, ...], label: str, change: Callable[[Scene], Scene]) -> int:
        """A parameter edit, validated like a scene file; slider drags coalesce. A refused
        value puts the widgets back to the scene's values (and the error is raised)."""
        try:
            return self.session.edit(
                change, f"set {label}", coalesce=("param", *key), validate=True
            )
        except Exception:
            with self._lock:
                self._sync_widgets(self.session.scene)
            raise

    def handle_click(
        self, origin: Any, direction: Any, client: viser.ClientHandle | None = None
    ) -> None:
        """A click in the 3D view (a ray from the camera): add a waypoint on a work
        surface, select a waypoint or an obstacle, per the click mode."""
        mode = self.panels.click_mode.value
        if mode == CLICK_MODES[2]:
            return
        scene = self.session.scene
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        if mode == CLICK_MODES[0]:
            i = editing.pick_waypoint(scene, o, d)
            if i is not None:
                self.select_waypoint(i)
                return
        hit = self._guard("Pick", client, lambda: editing.pick(scene, o, d))
        if mode == CLICK_MODES[1]:
            self.select_obstacle(None if hit is None else hit.obstacle)
            return
        if hit is None:
            self.notify(
                "The click met nothing; click a work surface to add a waypoint.", client=client
            )
            return
        if not hit.work_surface:
            work = [x.name for x in scene.obstacles if x.work_surface]
            self.notify(
                f"{hit.obstacle!r} is not a work surface; waypoints go on {', '.join(work) or 'a work surface'}.",
                error=True, client=client,
            )  # fmt: skip
            return
        self._guard("Add waypoint", client, lambda: self.add_waypoint(hit.obstacle, hit.point))

    def add_waypoint(self, surface: str, point: Any) -> int:
        """A waypoint on ``surface`` after the selected one (or at the end); selects it."""
        with self._lock:
            after = self.selected_waypoint
            n = 0 if self.session.scene.path is None else len(self.session.scene.path.waypoints)
            if after is not None and after >= n:
                after = None
            new_index = n if after is None else after + 1
            self.selected_waypoint = new_index
        try:
            return self.session.edit(
                lambda s: editing.add_waypoint(s, surface, np.asarray(point), after=after),
                "add waypoint",
            )
        except Exception:
            with self._lock:
                self.selected_waypoint = after
            raise

    def insert_waypoint(self) -> int:
        with self._lock:
            i = self.selected_waypoint
        if i is None:
            raise SceneError(
                "path", "select a waypoint first (click its marker or pick it in the list)"
            )
        gen = self.session.edit(
            lambda s: editing.insert_waypoint(s, self.geometry.get(s), i), "insert waypoint"
        )
        self.select_waypoint(i + 1)
        return gen

    def delete_waypoint(self) -> int:
        with self._lock:
            i = self.selected_waypoint
        if i is None:
            raise SceneError(
                "path", "select a waypoint first (click its marker or pick it in the list)"
            )
        gen = self.session.edit(lambda s: editing.delete_waypoint(s, i), "delete waypoint")
        n = len(self.session.scene.path.waypoints) if self.session.scene.path else 0
        self.select_waypoint(min(i, n - 1) if n else None)
        return gen

    def clear_path(self) -> int:
        with self._lock:
            self.selected_waypoint = None
        return self.session.edit(editing.clear_path, "clear path")

    def _edit_path_flag(self, follow: bool) -> int:
        def change(s: Scene) -> Scene:
            if s.path is None:
                raise SceneError("path", "there is no path yet")
            return s.replace(path=dataclasses.replace(s.path, follow_surface=follow))

        return self.session.edit(change, "follow surface")

    def move_waypoint(self, index: int, position: Any, serial: int = 0) -> int:
        return self.session.edit(
            lambda s: editing.move_waypoint(s, self.geometry.get(s), index, np.asarray(position)),
            f"move waypoint {index + 1}",
            coalesce=("waypoint", index, serial),
        )

    def move_obstacle(self, name: str, T_world_obstacle: Any, serial: int = 0) -> int:
        return self.session.edit(
            lambda s: editing.move_obstacle(s, name, np.asarray(T_world_obstacle)),
            f"move {name}",
            coalesce=("obstacle", name, serial),
        )

    def add_primitive(self, shape: str) -> int:
        gen = self.session.edit(lambda s: editing.add_primitive(s, shape), f"add {shape}")
        self.select_obstacle(self.session.scene.obstacles[-1].name)
        return gen

    def add_mesh_bytes(self, filename: str, data: bytes, scale: float = 1.0) -> int:
        gen = self.session.edit(
            lambda s: editing.add_mesh(s, filename, data, scale), f"add {filename}"
        )
        name = self.session.scene.obstacles[-1].name
        self.select_obstacle(name)
        self.notify(f"Added mesh {name!r}: drag it into place with the gizmo.")
        return gen

    def delete_obstacle(self) -> int:
        with self._lock:
            name = self.selected_obstacle
        if name is None:
            raise SceneError("obstacles", "select an obstacle first")
        gen = self.session.edit(lambda s: editing.delete_obstacle(s, name), f"delete {name}")
        self.select_obstacle(None)
        return gen

    def open_case(self, name: str) -> int:
        if name not in list_scenes():
            raise NotFound(f"no scene {name!r} in scenes/")
        return self.open_scene(load_scene(scene_file(name)))

    def open_scene_bytes(self, filename: str, content: bytes) -> int:
        if not filename.lower().endswith((".yaml", ".yml", ".json")):
            raise SceneError("", f"{filename!r}: a scene file ends in .yaml, .yml or .json")
        try:
            text = content.decode("utf-8")
        except UnicodeDecodeError:
            raise SceneError("", f"{filename!r} is not a text file (UTF-8)") from None
        # mesh files a scene names are looked up in scenes/ and may not leave it
        return self.open_scene(parse_scene_text(text, source=filename, base_dir=scenes_dir()))

    def open_scene(self, scene: Scene) -> int:
        """Replace the scene (undoable); the selection is cleared, playback restarts."""
        with self._lock:
            self.selected_obstacle = None
            self.selected_waypoint = None
        self.playback.pause()
        self.playback.seek(0.0)
        gen = self.session.load(scene, f"open {scene.name}")
        self._set_camera(scene)
        self._draw_lift(scene)
        self.notify(f"Opened {scene.name!r}.")
        return gen

    def select_waypoint(self, index: int | None) -> None:
        with self._lock:
            self.selected_waypoint = index
        self._redraw_scene()

    def select_obstacle(self, name: str | None) -> None:
        with self._lock:
            self.selected_obstacle = name
        self._redraw_scene()

    # -- gizmos -------------------------------------------------------------------------
    def _in_order(self, fn: Callable[..., None], *args: Any) -> None:
        def run() -> None:
            try:
                fn(*args)
            except Exception as e:  # a bug here must not stop later drags
                describe_error(e)

        with contextlib.suppress(RuntimeError):  # shut down: the app is stopping
            self._gizmo_thread.submit(run)

    def wait_gizmo_events(self, timeout: float = 10.0) -> None:
        """Block until the gizmo events received so far are applied (tests)."""
        self._gizmo_thread.submit(lambda: None).result(timeout=timeout)

    def _on_obstacle_gizmo(
        self, phase: str, pose: tuple[np.ndarray, np.ndarray], client: viser.ClientHandle | None
    ) -> None:
        if phase == "start":
            with self._lock:
                self.dragging.add("obstacle")
                self._drag_serial += 1
        name = self.view.gizmo_target
        if name is not None:
            T = tf.make_pose(tf.matrix_from_quat(pose[0]), pose[1])
            serial = self._drag_serial
            self._guard(f"Move {name}", client, lambda: self.move_obstacle(name, T, serial))
        if phase == "end":
            with self._lock:
                self.dragging.discard("obstacle")
            self._redraw_scene()

    def _on_waypoint_gizmo(
        self, phase: str, pose: tuple[np.ndarray, np.ndarray], client: viser.ClientHandle | None
    ) -> None:
        if phase == "start":
            with self._lock:
                self.dragging.add("waypoint")
                self._drag_serial += 1
        i = self.view.gizmo_waypoint
        if i is not None:
            serial = self._drag_serial
            self._guard(
                f"Move waypoint {i + 1}", client, lambda: self.move_waypoint(i, pose[1], serial)
            )
        if phase == "end":
            with self._lock:
                self.dragging.discard("waypoint")
            self._redraw_scene()  # the gizmo snaps onto the surface

    # -- reacting to the session --------------------------------------------------------
    def _redraw_scene(self) -> None:
        scene, gen = self.session.snapshot()
        self._on_scene_change(scene, gen)

    def _on_scene_change(self, _scene: Scene, _gen: int) -> None:
        with self._lock:
            scene = self.session.scene  # the newest, whichever edit called
            names = [o.name for o in scene.obstacles]
            if self.selected_obstacle not in names:
                self.selected_obstacle = None
            n = 0 if scene.path is None else len(scene.path.waypoints)
            if self.selected_waypoint is not None and not 0 <= self.selected_waypoint < n:
                self.selected_waypoint = n - 1 if n else None
            self.view.update(
                scene, self.selected_obstacle, self.selected_waypoint, frozenset(self.dragging)
            )
            self._sync_widgets(scene)

    def _sync_widgets(self, scene: Scene) -> None:
        p = self.panels
        with self._quiet():
            n = 0 if scene.path is None else len(scene.path.waypoints)
            p.waypoint.options = (NONE, *[str(i + 1) for i in range(n)])
            wp = NONE if self.selected_waypoint is None else str(self.selected_waypoint + 1)
            set_value(p.waypoint, wp)
            p.obstacle.options = (NONE, *[o.name for o in scene.obstacles])
            set_value(p.obstacle, self.selected_obstacle or NONE)
            p.case.options = case_options(scene.name)
            set_value(p.case, scene.name)
            p.description.content = scene.description.strip() or ""
            p.undo.disabled = not self.session.can_undo
            p.redo.disabled = not self.session.can_redo
            set_value(p.follow_surface, bool(scene.path is not None and scene.path.follow_surface))
            pl = scene.planner
            set_value(p.speed_mps, pl.speed_mps)
            set_value(p.dt_s, pl.dt_s)
            set_value(p.ksp, pl.ksp)
            set_value(p.km, pl.km)
            set_value(p.fields_on, pl.fields)
            set_value(p.moment_mode, pl.moment_mode)
            set_value(p.stream_m, scene.stream.length_m)
            names = tuple(f.name for f in scene.fields)
            if names != self._field_names:
                build_link_controls(self.server, p, scene)
                self._wire_link_controls()
                self._field_names = names
            for f in scene.fields:
                c = p.link_controls[f.name]
                set_value(c.kf, f.kf)
                set_value(c.kp, f.kp)
                set_value(c.er, f.er)
            if self.selected_obstacle is not None:
                o = scene.obstacle(self.selected_obstacle)
                xyz = ", ".join(f"{x:.3f}" for x in o.T_world_obstacle[:3, 3])
                rpy = ", ".join(
                    f"{math.degrees(a):.1f}" for a in tf.rpy_from_matrix(o.T_world_obstacle[:3, :3])
                )
                kind = "work surface" if o.work_surface else o.shape
                p.pose.content = f"**{o.name}** ({kind})  \nxyz ({xyz}) m  \nrpy ({rpy}) deg"
            else:
                p.pose.content = "Select an obstacle (list or click in view with 'selects an obstacle') to move it."

    def _on_result(self, result: PlanResult, what: str) -> None:
        with self._lock:
            if self._closed:
                return
            current = self.result
            if current is not None and result.generation < current.generation:
                return  # an older generation finished late: never drawn over a newer one
            self.result = result
            traj = result.traj
            if what == "plan":
                self.drawing.set_plan(traj)
                self.drawing.set_compare(None)
                if traj is not None and traj.n_steps:
                    self.playback.set_duration(float(traj.time[-1]))
                    with self._quiet():
                        self.panels.time.max = max(float(traj.time[-1]), traj.scene.planner.dt_s)
                        self.panels.time.step = traj.scene.planner.dt_s
                    self.drawing.show_step(self._step_at(self.playback.time, traj))
                self.charts.set_plan(traj)
                self.charts.set_cursor(self.playback.time, now=True)
            elif what == "compare":
                self.drawing.set_compare(result.compare)
            elif what == "verify" and traj is not None:
                self.charts.set_verification(traj, result.verify_state, result.verify_message)
            self._update_status(result)
            if what == "plan":
                self.drawn_generation = result.generation
                self.drawn_at[result.generation] = time.perf_counter()
                self._drawn_cond.notify_all()

    def _update_status(self, result: PlanResult) -> None:
        planning = result.generation < self.session.generation
        self.panels.summary.content = summary_markdown(result, planning)
        warnings = plan_warnings(result)
        key = tuple((w.time_s, w.text) for w in warnings)
        if key == self._warning_key:
            return
        self._warning_key = key
        for b in self.panels.warning_buttons:
            b.remove()
        self.panels.warning_buttons = []
        gui = self.server.gui
        with self.panels.warnings_folder:
            for w in warnings[:MAX_WARNING_BUTTONS]:
                label = (f"{w.time_s:.1f} s · " if w.time_s is not None else "") + w.text
                b = gui.add_button(label[:90], color="red" if w.kind != "limit" else "orange",
                                   hint=w.text, icon=viser.Icon.ALERT_TRIANGLE)  # fmt: skip
                if w.time_s is not None:
                    self._wire_jump(b, w.time_s)
                self.panels.warning_buttons.append(b)
        extra = len(warnings) - MAX_WARNING_BUTTONS
        self.panels.warnings_note.content = (
            "None." if not warnings else
            ("Click one to jump there." + (f" And {extra} more." if extra > 0 else ""))
        )  # fmt: skip

    def _wire_jump(self, button: viser.GuiButtonHandle, t: float) -> None:
        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            self.jump_to(t)

    def jump_to(self, t: float) -> None:
        """Pause and show time ``t`` (s)."""
        self.playback.pause()
        self.playback.seek(t)
        self._sync_play_button()

    @staticmethod
    def _step_at(t: float, traj: Trajectory) -> int:
        return int(np.clip(round(t / traj.scene.planner.dt_s), 0, max(traj.n_steps - 1, 0)))

    def _on_frame(self, t: float, playing: bool) -> None:
        with self._lock:
            traj = self.drawing.traj
            if traj is None or traj.n_steps == 0:
                return
            self.drawing.show_step(self._step_at(t, traj))
        self.charts.set_cursor(t, now=not playing)
        now = time.monotonic()
        if not playing or now - self._slider_sent >= 1.0 / SLIDER_HZ:
            self._slider_sent = now
            with self._quiet():
                set_value(self.panels.time, round(t, 3))
        if not playing:
            self._sync_play_button()

    def _sync_play_button(self) -> None:
        playing = self.playback.playing
        p = self.panels.play
        p.label = "Pause" if playing else "Play"
        p.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    # -- export ---------------------------------------------------------------------------
    def export_file(self, kind: str) -> tuple[str, bytes]:
        """The bytes of an export: ``Plan JSON``, ``Joints CSV``, ``Scene YAML`` or
        ``Figure PNG`` (the plan ones as the CLI writes them)."""
        scene = self.session.scene
        if kind == "Scene YAML":
            with tempfile.TemporaryDirectory() as d:
                out = Path(d) / f"{scene.name}.yaml"
                save_scene(scene, out)
                return out.name, out.read_bytes()
        with self._lock:
            result = self.result
        if result is None or result.traj is None or result.traj.n_steps == 0:
            why = result.error if result is not None and result.error else "nothing planned yet"
            raise SceneError("", f"there is no plan to export ({why})")
        traj = result.traj
        try:
            from ff3d import export
        except ImportError as e:
            raise SceneError(
                "", f"plan export is not available in this installation ({e})"
            ) from None
        name = traj.scene.name
        if kind == "Figure PNG":
            buf = io.BytesIO()
            export.plan_figure(traj, buf, compare=result.compare)
            return f"{name}_plan.png", buf.getvalue()
        with tempfile.TemporaryDirectory() as d:
            if kind == "Plan JSON":
                out = Path(d) / f"{name}_plan.json"
                export.write_plan_json(traj, out)
            elif kind == "Joints CSV":
                out = Path(d) / f"{name}_joints.csv"
                export.write_joints_csv(traj, out)
            else:
                raise SceneError("", f"unknown export {kind!r}; exports: {', '.join(EXPORTS)}")
            return out.name, out.read_bytes()

    # -- tests and measurements ----------------------------------------------------------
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

    def close(self) -> None:
        with self._lock:
            self._closed = True
        self.playback.close()
        self._gizmo_thread.shutdown(wait=True, cancel_futures=True)
        self.session.close()
        self.charts.close()


@dataclass
class AppHandle:
    """A running app: its viser server, its session, and how to stop it."""

    server: viser.ViserServer
    session: Session
    app: ViewerApp

    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{host}:{self.server.get_port()}"

    def stop(self) -> None:
        self.app.close()
        self.server.stop()


def start_app(
    scene: str | None = None, host: str = "127.0.0.1", port: int = 8080, *, verbose: bool = False
) -> AppHandle:
    """Serve the app (non-blocking) with ``scene`` (a name in ``scenes/`` or a file;
    default ``case1_ceiling``) loaded; ``port=0`` picks a free port."""
    loaded = resolve_scene(scene)
    server = viser.ViserServer(host=host, port=port, verbose=verbose)
    try:
        session = Session(loaded, start=False)  # the app starts it once it listens
        app = ViewerApp(server, session)
    except BaseException:
        server.stop()
        raise
    return AppHandle(server=server, session=session, app=app)


def run_app(scene: str | None = None, host: str = "127.0.0.1", port: int = 8080) -> int:
    """Serve the app until Ctrl-C; prints the URL."""
    handle = start_app(scene, host=host, port=port)
    print(
        f"ff3d app: {handle.url}  (scene {handle.session.scene.name!r}; Ctrl-C stops)", flush=True
    )
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("ff3d app: stopped", flush=True)
    finally:
        handle.stop()
    return 0
