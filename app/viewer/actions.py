"""What a user can do in the app, one method each; the controls' callbacks call these.

An action edits the shared :class:`~app.viewer.session.Session` through a pure scene
edit (:mod:`app.viewer.editing`, :func:`ff3d.scene.params.with_value`), changes the
selection, or moves the playback. It raises an :class:`~ff3d.errors.InputError` when it
cannot be done (the wiring shows the message); it never waits for a plan. The selection
(one obstacle, one waypoint) belongs to the app, not to the scene: it is not undone.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np

from app.service.programs import Download
from app.service.scans import ScanStore
from app.viewer import camera, editing, remedies
from app.viewer.camera import Cameras
from app.viewer.compare_view import first_collision
from app.viewer.drawing import PlanDrawing
from app.viewer.exports import TimedDocs, export_file, program_download
from app.viewer.playback import Playback
from app.viewer.reach import ReachCheck
from app.viewer.scene_view import SceneView
from app.viewer.session import Session
from app.viewer.wiring import Client, Wiring
from ff3d.data import list_scenes, scene_file, scenes_dir
from ff3d.errors import NotFound, SceneError, report
from ff3d.geometry import transforms as tf
from ff3d.scene import Scene, load_scene, parse_scene_text
from ff3d.scene.io import decoded
from ff3d.scene.params import Param, with_value

log = logging.getLogger(__name__)

#: What a click in the 3D view does (the path controls' dropdown).
CLICK_ADDS, CLICK_SELECTS, CLICK_NOTHING = CLICK_MODES = (
    "adds a waypoint",
    "selects an obstacle",
    "does nothing",
)


def _n_waypoints(scene: Scene) -> int:
    return 0 if scene.path is None else len(scene.path.waypoints)


def _mm(point: Any) -> str:
    x, y, z = (1e3 * float(v) for v in np.asarray(point).reshape(3))
    return f"({x:.0f}, {y:.0f}, {z:.0f}) mm"


class Actions:
    """The user's actions on one app (every tab's widgets call the same one).

    Args:
        session: the shared scene, its undo history and its plans.
        view, drawing: the 3D view of the scene and of the plan.
        playback: the playback clock.
        wire: how the controls call these (and where messages go).
        redraw: draws the scene and syncs the widgets; called after a selection
            changes and after a refused edit (the widgets show the scene's values).
        cameras: every tab's camera (framed views).
        reach: the arm's reach of a waypoint.
        on_layer: called ``(key, shown)`` after a kind is shown or hidden (the legend
            and the fields-off folder follow it).
        scans: where uploaded scans are kept (None: scans cannot be uploaded).
    """

    def __init__(
        self,
        session: Session,
        view: SceneView,
        drawing: PlanDrawing,
        playback: Playback,
        wire: Wiring,
        redraw: Callable[[], None],
        *,
        cameras: Cameras,
        reach: ReachCheck,
        on_layer: Callable[[str, bool], None] = lambda key, shown: None,
        scans: ScanStore | None = None,
    ):
        self.session = session
        self.view = view
        self.drawing = drawing
        self.playback = playback
        self.wire = wire
        self._redraw = redraw
        self.cameras = cameras
        self.reach = reach
        self._on_layer = on_layer
        self.scans = scans
        #: frames of kinds drawn outside the plan drawing, by legend key
        self.layers: dict[str, Any] = {
            "waypoint": view.waypoint_layer,
            "scan": view.scan_layer,
            "fitted": view.fitted_layer,
        }
        self.geometry = editing.GeometryCache()
        self._lock = threading.Lock()
        self.selected_obstacle: str | None = None
        self.selected_waypoint: int | None = None
        self.last_export: tuple[str, bytes] | None = None
        #: the last program sent ("Download program") and the plan's generation
        self.last_program: tuple[Download, int] | None = None
        self._timed_docs = TimedDocs()

    def notify(self, text: str, client: Client = None) -> None:
        self.wire.messages.notify(text, client=client)

    def _edit(self, change: Callable[[Scene], Scene], label: str, **kw: Any) -> int:
        """A session edit; a refused one puts the widgets back to the scene's values."""
        try:
            return self.session.edit(change, label, **kw)
        except Exception:
            self._redraw()
            raise

    # -- selection ---------------------------------------------------------------------
    def selection(self, scene: Scene) -> tuple[str | None, int | None]:
        """The selected obstacle and waypoint, dropped or clamped to what ``scene`` has."""
        with self._lock:
            if self.selected_obstacle not in [o.name for o in scene.obstacles]:
                self.selected_obstacle = None
            n = _n_waypoints(scene)
            if self.selected_waypoint is not None and not 0 <= self.selected_waypoint < n:
                self.selected_waypoint = n - 1 if n else None
            return self.selected_obstacle, self.selected_waypoint

    def select_waypoint(self, index: int | None) -> None:
        """Select a waypoint (its gizmo shows; an obstacle's goes)."""
        with self._lock:
            self.selected_waypoint = index
            if index is not None:
                self.selected_obstacle = None
        self._redraw()

    def select_obstacle(self, name: str | None) -> None:
        """Select an obstacle (its gizmo shows; a waypoint's goes)."""
        with self._lock:
            self.selected_obstacle = name
            if name is not None:
                self.selected_waypoint = None
        self._redraw()

    def _selected_waypoint(self) -> int:
        with self._lock:
            i = self.selected_waypoint
        if i is None:
            raise SceneError(
                "path", "select a waypoint first (click its marker or pick it in the list)"
            )
        return i

    # -- the 3D view -------------------------------------------------------------------
    def handle_click(
        self, origin: Any, direction: Any, mode: str = CLICK_ADDS, client: Client = None
    ) -> None:
        """A click in the 3D view (a ray from the camera): per ``mode``, add a waypoint
        on a work surface (or select the waypoint clicked), or select an obstacle."""
        if mode == CLICK_NOTHING:
            return
        scene = self.session.scene
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(direction, dtype=np.float64)
        if mode == CLICK_ADDS and (i := editing.pick_waypoint(scene, o, d)) is not None:
            self.select_waypoint(i)
            return
        hit = editing.pick(scene, o, d)
        if mode == CLICK_SELECTS:
            self.select_obstacle(None if hit is None else hit.obstacle)
        elif hit is None:
            self.notify("The click met nothing; click a work surface to add a waypoint.", client)
        elif not hit.work_surface:
            work = ", ".join(x.name for x in scene.obstacles if x.work_surface)
            raise SceneError(
                "path.surface",
                f"{hit.obstacle!r} is not a work surface; waypoints go on "
                f"{work or 'a work surface'}",
            )
        else:
            self.add_waypoint(hit.obstacle, hit.point)

    # -- the path ----------------------------------------------------------------------
    def add_waypoint(self, surface: str, point: Any) -> int:
        """A waypoint on ``surface`` after the selected one (or at the end); selects it.
        One the arm cannot reach is refused, saying why."""
        scene = self.session.scene
        probe = editing.add_waypoint(scene, surface, np.asarray(point))  # the path on it
        why = self.reach.point(probe, self.geometry.get(scene), np.asarray(point))
        if why is not None:
            raise SceneError(
                "path.waypoints",
                f"the arm cannot reach {_mm(point)} with the stream along the surface "
                f"normal ({why}); the legend's Reachable area shows what it reaches",
            )
        with self._lock:
            self.selected_obstacle = None
            after = self.selected_waypoint
            n = _n_waypoints(self.session.scene)
            if after is not None and after >= n:
                after = None
            self.selected_waypoint = n if after is None else after + 1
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
        """A waypoint halfway to the next one after the selected one; selects it."""
        i = self._selected_waypoint()
        gen = self.session.edit(
            lambda s: editing.insert_waypoint(s, self.geometry.get(s), i), "insert waypoint"
        )
        self.select_waypoint(i + 1)
        return gen

    def delete_waypoint(self) -> int:
        i = self._selected_waypoint()
        gen = self.session.edit(lambda s: editing.delete_waypoint(s, i), "delete waypoint")
        n = _n_waypoints(self.session.scene)
        self.select_waypoint(min(i, n - 1) if n else None)
        return gen

    def clear_path(self) -> int:
        with self._lock:
            self.selected_waypoint = None
        return self.session.edit(editing.clear_path, "clear path")

    def set_follow_surface(self, follow: bool) -> int:
        def change(s: Scene) -> Scene:
            if s.path is None:
                raise SceneError("path", "there is no path yet")
            return s.replace(path=dataclasses.replace(s.path, follow_surface=follow))

        return self._edit(change, "follow surface")

    def move_waypoint(self, index: int, position: Any, serial: int = 0) -> int:
        """Waypoint ``index`` to the surface point nearest ``position``; the events of one
        drag (``serial``) are one undo step."""
        return self.session.edit(
            lambda s: editing.move_waypoint(s, self.geometry.get(s), index, np.asarray(position)),
            f"move waypoint {index + 1}",
            coalesce=("waypoint", index, serial),
        )

    def drag_waypoint(self, pose: tuple[np.ndarray, np.ndarray], serial: int) -> None:
        """A waypoint gizmo event: move the waypoint the gizmo is on."""
        i = self.view.gizmo_waypoint
        if i is not None:
            self.move_waypoint(i, pose[1], serial)

    # -- obstacles ---------------------------------------------------------------------
    def move_obstacle(self, name: str, T_world_obstacle: Any, serial: int = 0) -> int:
        return self.session.edit(
            lambda s: editing.move_obstacle(s, name, np.asarray(T_world_obstacle)),
            f"move {name}",
            coalesce=("obstacle", name, serial),
        )

    def drag_obstacle(self, pose: tuple[np.ndarray, np.ndarray], serial: int) -> None:
        """An obstacle gizmo event: move the obstacle the gizmo is on."""
        name = self.view.gizmo_target
        if name is not None:
            T = tf.make_pose(tf.matrix_from_quat(pose[0]), np.asarray(pose[1], dtype=np.float64))
            T[:3, 3] -= T[:3, :3] @ self.view.gizmo_pivot  # the gizmo sits on the pivot
            self.move_obstacle(name, T, serial)

    def add_primitive(self, shape: str) -> int:
        """A box, cylinder or sphere in free space in front of the robot; selects it."""
        joints = self.drawing.joints_shown()
        gen = self.session.edit(
            lambda s: editing.add_primitive(s, shape, keep_clear=camera.robot_points(s, joints)),
            f"add {shape}",
        )
        self.select_obstacle(self.session.scene.obstacles[-1].name)
        return gen

    def add_mesh(self, filename: str, data: bytes, scale: float = 1.0) -> int:
        """An uploaded mesh (``scale``: its unit in m) beside the path; selects it."""
        gen = self.session.edit(
            lambda s: editing.add_mesh(s, filename, data, scale), f"add {filename}"
        )
        name = self.session.scene.obstacles[-1].name
        self.select_obstacle(name)
        self.notify(f"Added mesh {name!r}: drag it into place with the gizmo.")
        return gen

    def add_upload(self, filename: str, data: bytes, scale: float = 1.0) -> int:
        """An uploaded mesh or scan (``scale``: its unit in m): a scan by its suffix (a
        PLY without faces is one, :func:`app.service.scans.is_scan_upload`), else a mesh."""
        from app.service.scans import is_scan_upload

        if is_scan_upload(filename, data):
            return self.add_scan(filename, data, scale)
        return self.add_mesh(filename, data, scale)

    def add_scan(self, filename: str, data: bytes, scale: float = 1.0) -> int:
        """An uploaded scan, checked and kept in the scan store (``@scans/<sha256>...``),
        as an obstacle where it was scanned (or in front of the robot when its coordinates
        are far from the site's origin); selects it. A refused file leaves nothing."""
        from app.service.scans import ScanUploadError

        if self.scans is None:
            raise SceneError(
                "obstacles", "this app keeps no state folder, so it cannot keep a scan "
                "(ff3d app keeps them in its state folder's scans/)",
            )  # fmt: skip
        try:
            stored = self.scans.add(filename, data, scale)
        except ScanUploadError as e:
            hint = " (choose the file's units above)" if e.field == "scale" else ""
            raise SceneError("obstacles", f"{e.message}{hint}") from None
        r = stored.report
        box = (np.asarray(r.bbox_min), np.asarray(r.bbox_max))
        placed: list[bool] = []

        def change(s: Scene) -> Scene:
            new, in_site = editing.add_scan(s, filename, stored.file, scale, box)
            placed.append(in_site)
            return new

        gen = self._edit(change, f"add {filename}", validate=True)
        name = self.session.scene.obstacles[-1].name
        self.select_obstacle(name)
        where = (
            "where it was scanned (its coordinates are the site's)"
            if placed and placed[-1]
            else "in front of the robot (its coordinates are far from the site's origin): "
            "drag it into place"
        )
        self.notify(
            f"Added scan {name!r}: {r.points_kept:,} points, spacing {r.spacing_m * 1e3:.1f} mm, "
            f"margin {r.margin_m * 1e3:.1f} mm, {where}. Tick Work surface (Obstacles) to "
            "paint on it."
        )
        return gen

    def set_obstacle_pose(self, name: str, xyz_mm: Any = None, rpy_deg: Any = None) -> int:
        """Obstacle ``name`` at a typed position (mm) or roll, pitch, yaw (deg), the
        other kept as it is; a work surface carries its path along."""

        def change(s: Scene) -> Scene:
            T = np.array(editing.obstacle_spec(s, name).T_world_obstacle)
            typed = editing.pose_from_display(
                1e3 * T[:3, 3] if xyz_mm is None else xyz_mm,
                np.zeros(3) if rpy_deg is None else rpy_deg,
            )
            if xyz_mm is not None:
                T[:3, 3] = typed[:3, 3]
            if rpy_deg is not None:
                T[:3, :3] = typed[:3, :3]
            return editing.move_obstacle(s, name, T)

        return self._edit(change, f"move {name}")

    def set_obstacle_size(self, name: str, values_mm: Any) -> int:
        """Obstacle ``name`` resized: its sizes typed in mm (a mesh: its scale)."""
        o = editing.obstacle_spec(self.session.scene, name)
        v = np.asarray(values_mm, dtype=np.float64).reshape(-1)
        size = v if o.shape == "mesh" else v * 1e-3
        return self._edit(lambda s: editing.resize_obstacle(s, name, size), f"resize {name}")

    def set_work_surface(self, name: str, on: bool) -> int:
        """Obstacle ``name`` made a work surface or no longer one (a scan's fit checked)."""
        what = "a work surface" if on else "no work surface"
        return self._edit(
            lambda s: editing.set_work_surface(s, name, on), f"{name}: {what}", validate=True
        )

    def delete_obstacle(self) -> int:
        with self._lock:
            name = self.selected_obstacle
        if name is None:
            raise SceneError("obstacles", "select an obstacle first")
        gen = self.session.edit(lambda s: editing.delete_obstacle(s, name), f"delete {name}")
        self.select_obstacle(None)
        return gen

    # -- the whole scene ---------------------------------------------------------------
    def open_case(self, name: str) -> int:
        if name not in list_scenes():
            raise NotFound(f"no scene {name!r} in scenes/")
        return self.open_scene(load_scene(scene_file(name)))

    def open_scene_file(self, filename: str, content: bytes) -> int:
        """An uploaded scene file (YAML or JSON); the meshes it names are looked up in
        ``scenes/`` and may not leave it."""
        if not filename.lower().endswith((".yaml", ".yml", ".json")):
            raise SceneError("", f"{filename!r}: a scene file ends in .yaml, .yml or .json")
        text = decoded(content, filename)  # refused by the byte, line and column
        return self.open_scene(parse_scene_text(text, source=filename, base_dir=scenes_dir()))

    def open_scene(self, scene: Scene) -> int:
        """Replace the scene (undoable); the selection is cleared, playback restarts."""
        with self._lock:
            self.selected_obstacle = None
            self.selected_waypoint = None
        self.playback.pause()
        self.playback.seek(0.0)
        gen = self.session.load(scene, f"open {scene.name}")
        self.highlight(None, None)
        self.cameras.show(lambda aspect: camera.frame(scene, aspect=aspect))
        self.notify(f"Opened {scene.name!r}.")
        return gen

    def undo(self, client: Client = None) -> None:
        if not self.session.undo():
            self.notify("Nothing to undo.", client)

    def redo(self, client: Client = None) -> None:
        if not self.session.redo():
            self.notify("Nothing to redo.", client)

    # -- parameters --------------------------------------------------------------------
    def set_param(
        self, p: Param, value: Any, link: str | None = None, *, display: bool = False
    ) -> int:
        """Parameter ``p`` (of protected link ``link`` for a field's) set to ``value`` (SI,
        or the row's display unit with ``display``, as its input shows it), checked by its
        row of the table; consecutive edits of one parameter (a slider being moved) are
        one undo step."""
        what = p.label if link is None else f"{link} {p.label}"
        return self._edit(
            lambda s: with_value(s, p, value, link, display=display),
            f"set {what}",
            coalesce=("param", p.path, link),
            validate=True,
        )

    # -- playback and what is shown ----------------------------------------------------
    def play_pause(self) -> bool:
        """Play, or pause if playing; whether it plays now."""
        if self.playback.playing:
            self.playback.pause()
        else:
            self.playback.play()
        return self.playback.playing

    def seek(self, t: float) -> None:
        """Show time ``t`` (s) (the time slider); a collision's highlight goes."""
        self.highlight(None, None)
        self.playback.seek(t)

    def jump_to(self, t: float, *, body: str | None = None, obstacle: str | None = None) -> None:
        """Pause and show time ``t`` (s); paint ``body`` (a body of the exact check: a
        link, ``tool`` or ``stream``) and ``obstacle`` as colliding there."""
        self.playback.pause()
        self.highlight(body, obstacle)
        self.playback.seek(t)

    def highlight(self, body: str | None, obstacle: str | None) -> None:
        """Paint a colliding body and obstacle (None, None: none)."""
        self.drawing.highlight(set() if body is None else {body})
        self.view.highlight(self.session.scene, obstacle)

    def jump_to_compare_collision(self) -> None:
        """Show the fields-off robot at its first collision, the obstacle painted."""
        latest = self.session.latest
        first = first_collision(None if latest is None else latest.compare)
        if first is None:
            raise SceneError("", "the plan with the fields off does not collide")
        self.show_layer("ghost", True)
        self.playback.pause()
        self.drawing.highlight(set())
        self.view.highlight(self.session.scene, str(first["obstacle"]))
        self.playback.seek(float(first["first_time_s"]))

    def show_layer(self, key: str, shown: bool) -> None:
        """Show or hide one kind of thing drawn (a legend key)."""
        if key in self.layers:
            self.layers[key].visible = shown
        else:
            self.drawing.set_layer_visible(key, shown)
        self._on_layer(key, shown)

    def show_compare(self, show: bool) -> None:
        self.show_layer("ghost", show)

    def set_scan_colours(self, colour_by: str) -> None:
        """Colour the scans' points by ``colour_by`` (:data:`app.viewer.clouds.COLOURINGS`)."""
        self.view.set_colour_by(self.session.scene, colour_by)

    def set_field_opacity(self, opacity: float) -> None:
        self.drawing.set_field_opacity(opacity)

    def frame(self, which: str, client: Client = None) -> None:
        """Frame ``which`` (:data:`app.viewer.camera.VIEWS`) in ``client``'s tab."""
        scene = self.session.scene
        robot = None
        latest = self.session.latest
        if latest is not None and latest.prepared is not None and latest.scene is scene:
            robot = latest.prepared.robot
        joints = self.drawing.joints_shown()
        self.cameras.show(lambda aspect: camera.frame(scene, which, joints, robot, aspect), client)

    def show_robot(self, show: bool) -> None:
        self.drawing.set_robot_visible(show)

    # -- the robot ---------------------------------------------------------------------
    def _robot_said(self, scene: Scene, what: str) -> None:
        """Tell the user which arm the scene has now, which IK it gets and what its
        loader let pass (visual meshes missing)."""
        from ff3d.kinematics.ik import IKSolver
        from ff3d.scene.robot_setup import setup_robot

        robot = setup_robot(scene.robot)
        kind = IKSolver(robot).describe().split(":")[0]
        said = "".join(f" Note: {w}." for w in robot.warnings)
        self.notify(
            f"{what} {robot.name!r}: {kind}; its protected links and start are derived.{said}"
        )

    def pick_robot(self, name: str) -> int:
        """The arm in ``robots/`` called ``name``, on the same base and tool; its
        protected links derived (a link of the same name keeps its parameters), its
        start derived at the first waypoint."""
        from ff3d.data import list_robots
        from ff3d.scene.robot_setup import scene_with_robot

        if name not in list_robots():
            raise NotFound(f"no robot {name!r} in robots/ (robots: {', '.join(list_robots())})")
        if self.session.scene.robot.urdf == name:
            return self.session.generation
        gen = self._edit(lambda s: scene_with_robot(s, name), f"robot {name}")
        self._robot_said(self.session.scene, "Robot")
        return gen

    def upload_robot(self, files: Any) -> int | None:
        """An uploaded robot, from the files uploaded so far (name -> bytes): a ``.zip``
        of the package folder, or the ``.urdf`` and its mesh files. None while meshes it
        names are missing (the message says which); else the edit's generation. A bad
        upload is refused with its reason and the scene stays as it was."""
        from app.service.uploads import read_zip
        from ff3d.kinematics.robot import robot_from_upload, stage_inline_robot
        from ff3d.scene.model import InlineRobot
        from ff3d.scene.robot_setup import scene_with_robot

        for name, data in files.items():  # every archive checked whole first: names
            if name.lower().endswith(".zip"):  # inside it, links, encryption, bombs
                read_zip(data, name)
        up = robot_from_upload(files)
        if up.missing:
            names = ", ".join(sorted({u.rsplit("/", 1)[-1] for u in up.missing}))
            self.notify(
                f"Robot {up.name!r}: {len(up.missing)} mesh file(s) still to upload "
                f"({names}), or upload the package folder as one .zip."
            )
            return None
        files_ = tuple(sorted(up.files.items()))
        inline = InlineRobot(urdf_text=up.urdf_text, urdf_path=up.urdf_path, files=files_)
        ref = stage_inline_robot(up.urdf_text, up.urdf_path, up.files, up.urdf_path)
        gen = self._edit(lambda s: scene_with_robot(s, ref, inline), f"upload robot {up.name}")
        self._robot_said(self.session.scene, "Uploaded robot")
        return gen

    def move_base(self, T_world_base: Any, serial: int = 0) -> int:
        """The robot's base (the lift) to ``T_world_base`` (4, 4); the events of one drag
        (``serial``) are one undo step."""
        T = np.array(T_world_base, dtype=np.float64)
        if T.shape != (4, 4) or not tf.is_rotation(T[:3, :3]) or not np.all(np.isfinite(T)):
            raise SceneError("robot.base", "expected a finite rigid pose")
        return self.session.edit(
            lambda s: s.replace(robot=dataclasses.replace(s.robot, T_world_base=T)),
            "move the robot's base",
            coalesce=("base", serial),
        )

    def drag_base(self, pose: tuple[np.ndarray, np.ndarray], serial: int) -> None:
        """A base gizmo event: the base to the gizmo's pose."""
        self.move_base(tf.make_pose(tf.matrix_from_quat(pose[0]), pose[1]), serial)

    # -- export ------------------------------------------------------------------------
    def export(self, kind: str, client: Client = None) -> tuple[str, bytes]:
        """Export ``kind`` (:data:`~app.viewer.exports.EXPORTS`) of the newest plan and
        the current scene, as a download to ``client``'s tab."""
        filename, data = export_file(kind, self.session.scene, self.session.latest)
        self.last_export = (filename, data)
        if client is not None:
            client.send_file_download(filename, data, save_immediately=True)
        self.notify(f"Exported {filename} ({len(data) / 1024:.1f} KiB).")
        return filename, data

    def download_program(self, fmt: str, client: Client = None) -> Future[Download | None]:
        """The newest plan, once exactly checked, as a ``fmt`` controller program sent
        to ``client``'s tab: timed, its path checked between the samples and exported on
        the session's task worker (the work line says so); a refusal (collisions,
        limits...) becomes the message. Returns the task (its result: the download, or
        None when refused)."""
        label = (
            f"Timing the plan and checking its path between the samples for a {fmt} "
            "program (the time law, then the exact check)"
        )
        return self.session.run_task(label, lambda: self._send_program(fmt, client))

    # -- remedies ----------------------------------------------------------------------
    def find_safe_plan(self, client: Client = None) -> Future[str | None]:
        """The remedies on the scene on screen, on the session's task worker
        (:mod:`app.viewer.remedies`); the first safe one applied as one edit (undoable).
        Returns the task (its result: the remedy applied, or None)."""
        return self.session.run_task(remedies.LABEL, lambda: self._safe_plan(client))

    def _safe_plan(self, client: Client) -> str | None:
        scene = self.session.scene
        try:
            found = remedies.search(scene)
        except Exception as e:
            self.wire.messages.notify(f"Find a safe plan: {report(e, log)}", error=True, client=client)  # fmt: skip
            return None
        if found.scene is not None and self.session.scene is not scene:
            self.wire.messages.notify(
                "Find a safe plan: the scene changed while the remedies were tried; "
                "nothing applied (try again).", error=True, client=client,
            )  # fmt: skip
            return None
        if found.scene is not None:
            remedy_scene = found.scene
            self._edit(lambda s: remedy_scene, f"remedy {found.remedy}")
        self.wire.messages.notify(found.message, error=found.error, client=client)
        return found.remedy if found.scene is not None else None

    def _send_program(self, fmt: str, client: Client) -> Download | None:
        try:
            d, result = program_download(self.session, fmt, self._timed_docs)
        except Exception as e:
            self.wire.messages.notify(f"Download program: {report(e, log)}", error=True, client=client)  # fmt: skip
            return None
        self.last_program = (d, result.generation)
        if client is not None:
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                client.send_file_download(d.filename, d.data, save_immediately=True)
        s = d.summary
        kept = f"{s['targets']} of {s['samples']} samples" if s["targets"] < s["samples"] else f"all {s['samples']} samples"  # fmt: skip
        self.notify(
            f"Exported {d.filename} ({len(d.data) / 1024:.1f} KiB): {fmt}, {kept}, cycle "
            f"time {s['duration_s']:.1f} s, checked between the samples.",
            client,
        )
        return d
