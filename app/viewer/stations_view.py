"""Whole structures in the 3D view: the reach study's heat map on the floor, the stations
of a job as ghost robots, and the job's union coat.

- The **heat map** (:meth:`StationsView.set_heat`): one floor tile per grid cell of the
  study's base area that holds a candidate, coloured by the best ``reach_frac`` of the
  cell's candidates (over their turns and heights) on :data:`palette.REACH_SCALE` (red
  none, yellow half, green all); :meth:`StationsView.tile_at` turns a click ray into the
  cell's best candidate.
- A **job** (:class:`CoverFile`, read from an ``ff3d-cover/1`` file by
  :func:`read_cover`): each station as a translucent robot at its base pose in its plan's
  first joints, and the union coat's map as points coloured by the film on the coat's
  scale (:func:`app.viewer.coat.coat_rgb`). :meth:`StationsView.highlight` marks one
  station (its robot opaque orange, the other stations' share of the map pale).

Everything hangs from one frame, the legend's ``stations`` layer.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import viser

from app.viewer import palette
from app.viewer.coat import coat_rgb
from app.viewer.robot_view import RobotView
from ff3d.errors import InputError
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.stations.place import PlaceResult

#: The cover file's format name.
COVER_FORMAT = "ff3d-cover/1"
#: The tiles lie this far above the floor (m), and fill this share of their cell (the gap
#: between them shows the grid).
TILE_Z = 0.004
TILE_FILL = 0.9
#: The stations' ghosts: their opacity, and the highlighted one's.
GHOST_OPACITY = 0.3
#: The union coat's points (m); the other stations' points while one is highlighted.
POINT_SIZE = 0.02
OTHERS: palette.RGB = palette.mix(palette.COAT_BARE, (255, 255, 255), 0.4)


def reach_rgb(frac: FloatArray) -> np.ndarray:
    """uint8 RGB ``(n, 3)`` for reach fractions 0-1 on :data:`palette.REACH_SCALE`."""
    x = np.clip(np.asarray(frac, dtype=np.float64), 0.0, 1.0)
    stops = np.array(palette.REACH_SCALE, dtype=np.float64)
    at = np.linspace(0.0, 1.0, len(stops))
    rgb = np.stack([np.interp(x, at, stops[:, c]) for c in range(3)], axis=-1)
    return np.asarray(rgb.round().astype(np.uint8)).reshape(-1, 3)


@dataclass(frozen=True)
class Tiles:
    """The heat map's T tiles: ``centre`` ``(T, 2)`` m, ``frac`` ``(T,)``, ``candidate``
    ``(T,)`` (the cell's best base in the study), ``cell`` ``(T, 2)`` grid indices;
    ``origin`` ``(2,)`` the grid's corner and ``cell_m`` its spacing (m)."""

    centre: FloatArray
    frac: FloatArray
    candidate: np.ndarray
    cell: np.ndarray
    origin: FloatArray
    cell_m: float

    def __len__(self) -> int:
        return len(self.frac)


def heat_tiles(place: PlaceResult) -> Tiles:
    """The tiles of a study's heat map (:meth:`PlaceResult.heat_map`): one per cell with
    a candidate."""
    hm = place.heat_map()
    origin, g = np.asarray(hm["origin"], dtype=np.float64), float(hm["cell_m"])
    rows = [
        (i, j, float(f), int(c))
        for j, (fr, cr) in enumerate(zip(hm["reach_frac"], hm["candidate"]))
        for i, (f, c) in enumerate(zip(fr, cr))
        if c is not None
    ]
    cell = np.array([(i, j) for i, j, _, _ in rows], dtype=np.int64).reshape(-1, 2)
    return Tiles(
        centre=origin + (cell + 0.5) * g, frac=np.array([r[2] for r in rows]),
        candidate=np.array([r[3] for r in rows], dtype=np.int64), cell=cell,
        origin=origin, cell_m=g,
    )  # fmt: skip


def tiles_mesh(tiles: Tiles) -> trimesh.Trimesh:
    """The tiles as one mesh: two triangles each, in its colour (:func:`reach_rgb`)."""
    h = 0.5 * TILE_FILL * tiles.cell_m
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    xy = (tiles.centre[:, None, :] + corners[None]).reshape(-1, 2)
    v = np.column_stack([xy, np.full(len(xy), TILE_Z)])
    base = 4 * np.arange(len(tiles))[:, None]
    faces = (base[:, None, :] + np.array([[0, 1, 2], [0, 2, 3]])[None]).reshape(-1, 3)
    colors = np.repeat(reach_rgb(tiles.frac), 4, axis=0)
    return trimesh.Trimesh(v, faces, vertex_colors=colors, process=False)


@dataclass(frozen=True)
class Station:
    """One station of a job: ``index`` (its number), ``T_world_base`` (4, 4), ``q0``
    (6,) its plan's first joints (rad), ``targets`` (the target points its passes paint),
    ``area_m2``, ``cycle_time_s`` (its plan's duration), ``within_tolerance_frac`` (the
    union coat over its share, None if not given), ``collisions``."""

    index: int
    T_world_base: FloatArray
    q0: FloatArray
    targets: int
    area_m2: float
    cycle_time_s: float
    within_tolerance_frac: float | None
    collisions: int


@dataclass(frozen=True)
class CoverFile:
    """What the app draws of an ``ff3d-cover/1`` file: the scene's and robot's names, the
    stations, the visiting ``order``, the targets of the study, the union coat's
    statistics and its map (``points`` (M, 3), ``thickness_um`` (M,), ``station`` (M,))."""

    name: str
    scene: str
    robot: str
    stations: tuple[Station, ...]
    order: tuple[int, ...]
    lower_bound: int
    total_targets: int
    coat: dict[str, Any]
    points: FloatArray
    thickness_um: FloatArray
    station_of_point: np.ndarray
    total_time_s: float | None


def _bad(name: str, field: str, message: str) -> InputError:
    return InputError(message, field=field, source=name)


def _station(name: str, k: int, s: Any) -> Station:
    where = f"stations[{k}]"
    try:
        T = np.asarray(s["base_pose"], dtype=np.float64)
        plan = s["plan"]
        q = np.asarray(plan["joints"], dtype=np.float64)
        t = np.asarray(plan["time"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as e:
        raise _bad(name, where, f"expected base_pose and a plan with joints and time ({e})") from None  # fmt: skip
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not tf.is_rotation(T[:3, :3]):
        raise _bad(name, f"{where}.base_pose", "expected a finite rigid 4x4 pose")
    if q.ndim != 2 or q.shape[1] != 6 or len(q) == 0 or len(t) != len(q):
        raise _bad(name, f"{where}.plan.joints", "expected T x 6 joints and T times, T >= 1")
    coat = s.get("coat") or {}
    wt = coat.get("within_tolerance_frac")
    return Station(
        index=int(s.get("index", k)), T_world_base=T, q0=q[0], targets=int(s.get("targets", 0)),
        area_m2=float(s.get("area_m2", 0.0)), cycle_time_s=float(t[-1] - t[0]),
        within_tolerance_frac=None if wt is None else float(wt),
        collisions=int(s.get("collisions", 0)),
    )  # fmt: skip


def read_cover(data: bytes, name: str = "cover file") -> CoverFile:
    """An ``ff3d-cover/1`` file (docs/plan-format.md) as what the app draws.

    Raises:
        InputError: not JSON, another format, or a field missing or malformed (named).
    """
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise _bad(name, "", f"not a JSON file ({e})") from None
    if not isinstance(doc, dict) or doc.get("format") != COVER_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise _bad(name, "format", f"expected {COVER_FORMAT!r}, got {got!r}")
    stations = doc.get("stations")
    if not isinstance(stations, list) or not stations:
        raise _bad(name, "stations", "expected a list of at least one station")
    coat: dict[str, Any] = doc.get("coat") or {}
    try:
        m = coat["map"]
        P = np.asarray(m["points"], dtype=np.float64).reshape(-1, 3)
        th = np.asarray(m["thickness_um"], dtype=np.float64).reshape(-1)
        who = np.asarray(m.get("station", [-1] * len(th)), dtype=np.int64).reshape(-1)
        target, tol = float(coat["target_dry_um"]), float(coat["tolerance"])
    except (KeyError, TypeError, ValueError) as e:
        raise _bad(name, "coat.map", f"expected points, thickness_um and the coat's target_dry_um and tolerance ({e})") from None  # fmt: skip
    if not (len(P) == len(th) == len(who)):
        raise _bad(name, "coat.map", "points, thickness_um and station differ in length")
    if not (target > 0 and 0 < tol < 1):
        raise _bad(name, "coat", f"expected target_dry_um > 0 and 0 < tolerance < 1, got {target}, {tol}")  # fmt: skip
    rows = tuple(_station(name, k, s) for k, s in enumerate(stations))
    order = tuple(int(i) for i in doc.get("order", range(len(rows))))
    if sorted(order) != list(range(len(rows))):
        raise _bad(name, "order", f"expected each of the {len(rows)} stations once, got {list(order)}")  # fmt: skip
    total = doc.get("total_time_s")
    return CoverFile(
        name=name, scene=str(doc.get("scene", "")), robot=str(doc.get("robot", "")),
        stations=rows, order=order, lower_bound=int(doc.get("lower_bound_stations", 0)),
        total_targets=int((doc.get("set_cover") or {}).get("targets", 0)),
        coat={k: v for k, v in coat.items() if k not in ("map", "stations")},
        points=P, thickness_um=th, station_of_point=who,
        total_time_s=None if total is None else float(total),
    )  # fmt: skip


class StationsView:
    """The stations' part of the 3D view (thread-safe: studies arrive on a worker).

    Attributes (live viser handles, read by the tests): ``layer`` (the legend's frame),
    ``heat`` (the tiles' mesh) and ``tiles``, ``ghosts`` (one robot per station),
    ``coat`` (the union coat's points), ``selected`` (the highlighted station or None).
    """

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self._lock = threading.RLock()
        self.layer = server.scene.add_frame("/stations", show_axes=False)
        self.heat: viser.MeshHandle | viser.GlbHandle | None = None
        self.tiles: Tiles | None = None
        self.ghosts: list[RobotView] = []
        self._ghost_roots: list[viser.FrameHandle] = []
        self.coat: viser.PointCloudHandle | None = None
        self.coat_colors: np.ndarray | None = None
        self.cover: CoverFile | None = None
        self.selected: int | None = None

    def set_heat(self, tiles: Tiles | None) -> None:
        """Draw the heat map's tiles (None: none)."""
        with self._lock:
            if self.heat is not None:
                self.heat.remove()
                self.heat = None
            self.tiles = tiles
            if tiles is None or not len(tiles):
                return
            mesh = tiles_mesh(tiles)
            self.heat = self.server.scene.add_mesh_trimesh(
                "/stations/heat", mesh, cast_shadow=False, receive_shadow=False
            )

    def tile_at(self, origin: Any, direction: Any) -> int | None:
        """The tile a click ray meets (its index in :attr:`tiles`), or None."""
        with self._lock:
            tiles = self.tiles
        o, d = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
        if tiles is None or abs(d[2]) < 1e-9:
            return None
        s = (TILE_Z - o[2]) / d[2]
        if s <= 0:
            return None
        xy = (o + s * d)[:2]
        ij = np.floor((xy - tiles.origin) / tiles.cell_m).astype(np.int64)
        hit = np.nonzero(np.all(tiles.cell == ij, axis=1))[0]
        return int(hit[0]) if len(hit) else None

    def set_cover(self, cover: CoverFile | None, urdf: Path | None) -> None:
        """Draw a job's stations (``urdf``: the robot's) and its union coat (None: none)."""
        with self._lock:
            self._clear_cover()
            self.cover = cover
            if cover is None:
                return
            target, tol = float(cover.coat["target_dry_um"]), float(cover.coat["tolerance"])
            self.coat_colors = coat_rgb(cover.thickness_um, target, tol)
            self.coat = self.server.scene.add_point_cloud(
                "/stations/coat", cover.points, self.coat_colors, point_size=POINT_SIZE,
                point_shape="circle",
            )  # fmt: skip
            if urdf is None:
                return
            for s in cover.stations:
                root = self.server.scene.add_frame(
                    f"/stations/ghost{s.index}", show_axes=False,
                    position=s.T_world_base[:3, 3], wxyz=tf.quat_from_matrix(s.T_world_base[:3, :3]),
                )  # fmt: skip
                ghost = RobotView(
                    self.server, urdf, root.name, color=palette.GHOST, opacity=GHOST_OPACITY
                )
                ghost.update_cfg(s.q0)
                self._ghost_roots.append(root)
                self.ghosts.append(ghost)

    def highlight(self, k: int | None) -> None:
        """Mark station ``k`` (its position in the file; None: none): its ghost opaque in
        the selection's colour, the others' points of the coat pale."""
        with self._lock:
            self.selected = k
            for i, g in enumerate(self.ghosts):
                on = i == k
                g.opacity = None if on else GHOST_OPACITY
                g.paint(g.links if on else frozenset(), palette.SELECTED_WAYPOINT)
            if self.coat is None or self.cover is None or self.coat_colors is None:
                return
            rgb = self.coat_colors
            if k is not None:  # the others' points pale: its share stands out
                rgb = rgb.copy()
                rgb[self.cover.station_of_point != self.cover.stations[k].index] = OTHERS
            self.coat.colors = rgb

    def _clear_cover(self) -> None:
        for g in self.ghosts:
            g.remove()
        for r in self._ghost_roots:
            r.remove()
        self.ghosts, self._ghost_roots, self.selected = [], [], None
        if self.coat is not None:
            self.coat.remove()
            self.coat = None
        self.coat_colors = None


__all__ = [
    "COVER_FORMAT",
    "CoverFile",
    "Station",
    "StationsView",
    "Tiles",
    "heat_tiles",
    "reach_rgb",
    "read_cover",
    "tiles_mesh",
]
