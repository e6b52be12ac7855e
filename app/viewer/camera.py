"""Where the camera looks from: each scene framed on the robot and its path.

A view is a look-at point and a camera position. :func:`frame` chooses it from what must
be seen (the robot's links at the step drawn and the path on its work surface): among
directions around the target (every 15 degrees of azimuth, a few elevations, each at
the distance that fits the points into the field of view, or nearer where an obstacle is
in the way) it takes the one that sees most of the points unhidden by the scene's
obstacles (ray casts), preferring a three-quarter view from slightly above: over the
arm's shoulder towards the path, a little to the side. The camera never goes below the
floor (:data:`FLOOR_Z`), neither when framed nor when a user orbits
(:func:`above_floor`).

The named views: ``scene`` (robot and path), ``robot``, ``path``, ``top`` (from above,
under any ceiling above the target) and ``side`` (level, across the arm's reach).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from app.viewer.clouds import ray_mesh
from ff3d.data import robot_urdf
from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.kinematics.robot import Robot, load_robot
from ff3d.scene import Scene, SceneGeometry

#: The floor (the grid), m: the camera stays :data:`MIN_HEIGHT_M` above it.
FLOOR_Z = 0.0
MIN_HEIGHT_M = 0.15
#: The app's vertical field of view (rad), the least horizontal one a narrow view is
#: widened to, the widest vertical one, and the part of it the framed points fill.
FOV_Y = math.radians(55.0)
MIN_FOV_X = math.radians(52.0)
MAX_FOV_Y = math.radians(80.0)
FILL = 0.65
#: The view's width over its height when a tab has not said (the canvas between the
#: docked panels of a 1920 x 1080 window); a tab's own aspect is used when it is known.
ASPECT = 1.05
#: The elevation (deg) a view prefers, and the ones tried.
PREFERRED_ELEVATION = 25.0
ELEVATIONS = (35.0, 25.0, 15.0, 5.0, -5.0, -15.0)
#: The camera's direction over the arm's shoulder, relative to the direction from the
#: base to the path (deg): a three-quarter view from behind and to the side (at 90 deg
#: the first view of the paper's case 1 was a flat side shot).
PREFERRED_AZIMUTH = 135.0
VIEWS = ("scene", "robot", "path", "top", "side")


@dataclass(frozen=True)
class View:
    """A camera: where it looks (``look_at``) and where it is (``position``), world m."""

    look_at: FloatArray
    position: FloatArray


def robot_points(scene: Scene, joints: FloatArray | None, robot: Robot | None = None) -> FloatArray:
    """Points that must be seen of the robot ``(n, 3)``: its link origins at ``joints``
    (default: the scene's home configuration), the midpoints between them and the nozzle."""
    r = robot or load_robot(robot_urdf(scene.robot.urdf), T_world_base=scene.robot.T_world_base)
    q = np.asarray(scene.robot.home if joints is None else joints, dtype=np.float64)
    Ts = r.fk(q)
    origins = Ts[:, :3, 3]
    nozzle = (Ts[-1] @ np.asarray(scene.robot.T_flange_nozzle))[:3, 3]
    mids = 0.5 * (origins[1:] + origins[:-1])
    return np.vstack([origins, mids, nozzle])


def path_points(scene: Scene, at_most: int = 40) -> FloatArray:
    """Points of the path that must be seen ``(n, 3)``: its waypoints and points along
    the straight segments between them (none without a path)."""
    if scene.path is None or not scene.path.waypoints:
        return np.zeros((0, 3))
    P = np.array([w.point for w in scene.path.waypoints], dtype=np.float64)
    if len(P) < 2:
        return P
    per = max(1, at_most // (len(P) - 1))
    t = np.linspace(0.0, 1.0, per, endpoint=False)
    along = (P[:-1, None, :] + t[None, :, None] * (P[1:] - P[:-1])[:, None, :]).reshape(-1, 3)
    return np.vstack([along, P[-1:]])


def path_sight(scene: Scene) -> Sight:
    """The path's points and its work surface's normals there (none without a path)."""
    pts = path_points(scene)
    if scene.path is None or not len(pts):
        return Sight(pts, behind_robot=True)
    geometry = SceneGeometry(scene)
    try:
        normals = np.array([geometry.normal_at(scene.path.surface, p) for p in pts])
    except Exception:  # a surface the path no longer names: points only
        return Sight(pts, behind_robot=True)
    return Sight(pts, normals, behind_robot=True)


def _directions(elevation_deg: float, azimuths_deg: FloatArray) -> FloatArray:
    e = math.radians(elevation_deg)
    a = np.radians(azimuths_deg)
    return np.stack(
        [np.cos(a) * math.cos(e), np.sin(a) * math.cos(e), np.full_like(a, math.sin(e))], 1
    )


def fit_distance(
    points: FloatArray, target: FloatArray, d: FloatArray, aspect: float = ASPECT
) -> float:
    """The distance along ``d`` (unit, target to camera) from which every point is in
    the view's :data:`FILL` of its field of view (and at least 0.8 m)."""
    z = -d
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rel = points - target
    fov = fov_for(aspect)
    tan_y = math.tan(FILL * fov / 2)
    tan_x = math.tan(FILL * 2 * math.atan(math.tan(fov / 2) * aspect) / 2)
    depth = rel @ z
    need = np.maximum(np.abs(rel @ x) / tan_x, np.abs(rel @ y) / tan_y) - depth
    return float(max(0.8, need.max(initial=0.0)))


#: The robot as an occluder: a sphere of this radius (m) at each of its framed points.
ROBOT_RADIUS_M = 0.07


class _Occluders:
    """The scene's obstacles for ray casts: the distance along each ray to the first
    surface it meets (embree through trimesh, each mesh in its own frame; a scan's fitted
    surface or the stand-in of its points, :func:`app.viewer.clouds.ray_mesh`); and the
    robot, as spheres about ``robot`` (n, 3), which can hide the path from a camera
    behind it."""

    def __init__(self, scene: Scene, robot: FloatArray | None = None):
        self.items = []
        for i, spec in enumerate(scene.obstacles):
            self.items.append((ray_mesh(scene, i), np.asarray(spec.T_world_obstacle)))
        self.robot = np.zeros((0, 3)) if robot is None else np.asarray(robot).reshape(-1, 3)

    def robot_hit(self, origins: FloatArray, dirs: FloatArray) -> FloatArray:
        """``(n,)`` distance along each unit ray to the first robot sphere (inf: none)."""
        if len(self.robot) == 0 or len(origins) == 0:
            return np.full(len(origins), np.inf)
        rel = self.robot[None, :, :] - origins[:, None, :]  # (n, S, 3)
        b = np.einsum("nsk,nk->ns", rel, dirs)
        d2 = np.einsum("nsk,nsk->ns", rel, rel) - b * b
        r2 = ROBOT_RADIUS_M**2
        t = b - np.sqrt(np.maximum(r2 - d2, 0.0))
        t = np.where((d2 < r2) & (t > 1e-9), t, np.inf)
        return np.asarray(t.min(axis=1))

    def first_hit(self, origins: FloatArray, dirs: FloatArray) -> FloatArray:
        """``(n,)`` distance along each unit ray to the first obstacle surface (inf: none)."""
        out = np.full(len(origins), np.inf)
        if len(origins) == 0:
            return out
        for mesh, T in self.items:
            T_inv = tf.invert(T)
            o = origins @ T_inv[:3, :3].T + T_inv[:3, 3]
            d = dirs @ T_inv[:3, :3].T
            locs, ray, _ = mesh.ray.intersects_location(o, d, multiple_hits=False)
            if len(ray):
                dist = np.einsum("ij,ij->i", locs - o[ray], d[ray])
                np.minimum.at(out, ray, np.where(dist > 1e-9, dist, np.inf))
        return out


@dataclass(frozen=True)
class Sight:
    """Points that must be seen ``(n, 3)``, and the outward normals ``(n, 3)`` of the
    surface they lie on (None: points in the open, such as the robot's)."""

    points: FloatArray
    normals: FloatArray | None = None
    #: the robot can stand in front of these (a path; not the robot's own points)
    behind_robot: bool = False


def _visible(occ: _Occluders, cams: FloatArray, sight: Sight) -> FloatArray:
    """``(C,)`` how well each camera sees ``sight``: the mean over its points of unhidden
    (a point on a surface counts as unhidden when the first hit is within 3 cm of it)
    times, for a point on a surface, how squarely it is seen (a grazing view of a path on
    a ceiling shows no path)."""
    points = sight.points
    if len(points) == 0:
        return np.ones(len(cams))
    C, P = len(cams), len(points)
    o = np.repeat(cams, P, axis=0)
    v = np.tile(points, (C, 1)) - o
    dist = np.linalg.norm(v, axis=1)
    u = v / np.maximum(dist, 1e-9)[:, None]
    hit = occ.first_hit(o, u)
    if sight.behind_robot:
        hit = np.minimum(hit, occ.robot_hit(o, u))
    seen = (hit >= dist - 0.03).astype(np.float64)
    if sight.normals is not None:
        facing = -np.einsum("ij,ij->i", u, np.tile(sight.normals, (C, 1)))
        seen *= np.clip(facing, 0.0, 1.0) ** 0.5
    return np.asarray(seen.reshape(C, P).mean(axis=1))


def _in_view(cams: FloatArray, target: FloatArray, points: FloatArray, aspect: float) -> FloatArray:
    """``(C,)`` the fraction of ``points`` inside each camera's field of view (looking at
    ``target``)."""
    fov = fov_for(aspect)
    tan_y = math.tan(fov / 2)
    tan_x = tan_y * aspect
    z = target - cams
    z /= np.maximum(np.linalg.norm(z, axis=1, keepdims=True), 1e-9)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-9)
    y = np.cross(z, x)
    rel = points[None, :, :] - cams[:, None, :]  # (C, P, 3)
    depth = np.einsum("cpk,ck->cp", rel, z)
    inside = (
        (depth > 0.05)
        & (np.abs(np.einsum("cpk,ck->cp", rel, x)) <= tan_x * np.maximum(depth, 1e-9))
        & (np.abs(np.einsum("cpk,ck->cp", rel, y)) <= tan_y * np.maximum(depth, 1e-9))
    )
    return np.asarray(inside.mean(axis=1))


def _facing(scene: Scene, path: FloatArray) -> float:
    """The azimuth (deg) from the robot's base towards the path's centre (or the base's
    own x axis where the path is straight above or below it)."""
    T = np.asarray(scene.robot.T_world_base)
    h = (path.mean(axis=0) - T[:3, 3]) if len(path) else T[:3, 0]
    if math.hypot(h[0], h[1]) < 0.1:
        h = T[:3, 0]
    return math.degrees(math.atan2(h[1], h[0]))


def _candidates(
    target: FloatArray, points: FloatArray, facing: float, elevations, aspect: float
) -> tuple:
    az = np.arange(0.0, 360.0, 15.0)
    dirs, prefs = [], []
    for e in elevations:
        for a, d in zip(az, _directions(e, az)):
            off = abs((a - facing + 180.0) % 360.0 - 180.0)
            away = min(abs(off - PREFERRED_AZIMUTH), abs(off - (360 - PREFERRED_AZIMUTH)))
            prefs.append(0.25 * abs(e - PREFERRED_ELEVATION) / 60.0 + 0.15 * away / 180.0)
            dirs.append(d)
    D = np.array(dirs)
    dist = np.array([fit_distance(points, target, d, aspect) for d in D])
    return D, dist, np.array(prefs)


def best_view(
    scene: Scene,
    target: FloatArray,
    must_see: list[Sight],
    aspect: float = ASPECT,
    elevations: tuple[float, ...] = ELEVATIONS,
    robot: FloatArray | None = None,
) -> View:
    """The view of ``target`` that sees most of each point set in ``must_see`` (each
    weighs the same; ``robot``, its points, may hide the path), from above the floor,
    preferring a three-quarter view."""
    occ = _Occluders(scene, robot)
    points = np.vstack([m.points for m in must_see if len(m.points)] or [target[None]])
    facing = _facing(scene, must_see[-1].points if len(must_see) > 1 else points)
    D, dist, prefs = _candidates(target, points, facing, elevations, aspect)
    best: tuple[float, FloatArray] | None = None
    for shrink in (1.0, 0.7, 0.5):
        cams = target + (shrink * dist)[:, None] * D
        ok = cams[:, 2] >= FLOOR_Z + MIN_HEIGHT_M
        to_cam = occ.first_hit(np.repeat(target[None], len(D), 0), D)
        ok &= to_cam >= shrink * dist  # nothing between the target and the camera
        seen = np.mean([_visible(occ, cams, m) for m in must_see], axis=0)
        seen *= _in_view(cams, target, points, aspect)
        score = np.where(ok, seen - prefs - 0.2 * (1.0 - shrink), -np.inf)
        i = int(np.argmax(score))
        if np.isfinite(score[i]) and (best is None or score[i] > best[0]):
            best = (float(score[i]), cams[i])
    if best is None:  # nowhere clear: from above the target, under whatever is above it
        return top_view(scene, target, points, aspect)
    return View(np.asarray(target, dtype=np.float64), best[1])


def top_view(scene: Scene, target: FloatArray, points: FloatArray, aspect: float = ASPECT) -> View:
    """From above the target (under the first obstacle above it), looking down."""
    d = _directions(89.0, np.array([_facing(scene, points) + 180.0]))[0]
    dist = fit_distance(points, target, d, aspect)
    hit = float(_Occluders(scene).first_hit(target[None], d[None])[0])
    dist = min(dist, hit - 0.05) if math.isfinite(hit) else dist
    return View(np.asarray(target, dtype=np.float64), target + max(dist, 0.3) * d)


def side_view(
    scene: Scene,
    target: FloatArray,
    must_see: list[Sight],
    aspect: float = ASPECT,
    robot: FloatArray | None = None,
) -> View:
    """Level with the target, across the arm's reach (whichever side sees more)."""
    facing = _facing(scene, must_see[-1].points)
    occ = _Occluders(scene, robot)
    points = np.vstack([m.points for m in must_see])
    best: tuple[float, View] | None = None
    for side in (90.0, -90.0):
        d = _directions(2.0, np.array([facing + side]))[0]
        dist = fit_distance(points, target, d, aspect)
        hit = float(occ.first_hit(target[None], d[None])[0])
        dist = min(dist, hit - 0.05) if math.isfinite(hit) else dist
        cam = target + dist * d
        seen = float(np.mean([_visible(occ, cam[None], m)[0] for m in must_see]))
        seen *= float(_in_view(cam[None], target, points, aspect)[0])
        if best is None or seen > best[0]:
            best = (seen, View(np.asarray(target, dtype=np.float64), cam))
    assert best is not None
    return best[1]


def frame(
    scene: Scene,
    which: str = "scene",
    joints: FloatArray | None = None,
    robot: Robot | None = None,
    aspect: float = ASPECT,
) -> View:
    """The named view (:data:`VIEWS`) of ``scene`` with the robot at ``joints``, for a
    view ``aspect`` times as wide as it is high."""
    if which not in VIEWS:
        raise ValueError(f"unknown view {which!r}; views: {', '.join(VIEWS)}")
    rob = Sight(robot_points(scene, joints, robot))
    path = path_sight(scene)
    both = [rob, path] if len(path.points) else [rob]
    if which == "robot":
        parts = [rob]
    elif which == "path" and len(path.points):
        parts = [path]
    else:
        parts = both
    pts = np.vstack([m.points for m in parts])
    target = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    if which == "top":
        return top_view(scene, target, pts, aspect)
    if which == "side":
        return side_view(scene, target, both, aspect, rob.points)
    return best_view(scene, target, parts, aspect, robot=rob.points)


def above_floor(look_at: FloatArray, position: FloatArray) -> FloatArray | None:
    """A camera position moved up to :data:`MIN_HEIGHT_M` above the floor, keeping its
    distance to ``look_at``; None if it is above already."""
    p = np.asarray(position, dtype=np.float64)
    floor = FLOOR_Z + MIN_HEIGHT_M
    if p[2] >= floor:
        return None
    t = np.asarray(look_at, dtype=np.float64)
    r = float(np.linalg.norm(p - t))
    dz = floor - t[2]
    if r <= abs(dz) or t[2] < floor:  # the look-at itself is under the floor: lift it
        return np.array([p[0], p[1], floor])
    h = p[:2] - t[:2]
    n = float(np.linalg.norm(h))
    h = h / n if n > 1e-9 else np.array([1.0, 0.0])
    horizontal = math.sqrt(r * r - dz * dz)
    return np.array([t[0] + horizontal * h[0], t[1] + horizontal * h[1], floor])


#: Where viser's client puts its camera before the server's initial camera applies.
VISER_START_POSITION = (3.0, 3.0, 3.0)
#: How long a new tab is framed again as it starts up (s).
SETTLE_S = 8.0


def fov_for(aspect: float) -> float:
    """The vertical field of view (rad) for a view ``aspect`` times as wide as high: at
    least :data:`FOV_Y`, and wider for a narrow view so that it still spans
    :data:`MIN_FOV_X` across (at most :data:`MAX_FOV_Y`)."""
    want = 2.0 * math.atan(math.tan(MIN_FOV_X / 2) / max(aspect, 0.2))
    return float(min(max(FOV_Y, want), MAX_FOV_Y))


class Cameras:
    """The cameras of every tab of one server: framed views sent to them, and the floor
    kept under each while its user orbits.

    The server's initial camera (what a new tab opens with) follows the last framed view
    of the scene; once a new tab is there and has said its own aspect, it is framed for
    that. A view asked for by one tab (a button) moves that tab's camera only.
    """

    def __init__(self, server: viser.ViserServer):
        self.server = server
        self.view: View | None = None
        self._make: Callable[[float], View] | None = None
        self._armed: set[int] = set()  # tabs whose camera is kept above the floor
        server.initial_camera.fov = FOV_Y
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.on_client_connect(self._connected)
        for client in server.get_clients().values():
            self._connected(client)

    def _connected(self, client: viser.ClientHandle) -> None:
        client.camera.on_update(self._keep_above_floor)
        threading.Thread(
            target=self._settle, args=(client,), name="ff3d-camera", daemon=True
        ).start()

    def _settle(self, client: viser.ClientHandle) -> None:
        """Frame a new tab for its own aspect, and again whenever that changes while the
        tab starts up (its canvas takes its size; it may also apply the initial camera
        late, or fall back to viser's own start-up camera), for :data:`SETTLE_S`; then
        keep its camera above the floor (not before: a tab starting up reports cameras
        of its own)."""
        deadline = time.monotonic() + SETTLE_S
        framed: float | None = None  # the aspect last framed for
        try:
            while time.monotonic() < deadline and client.client_id in self.server.get_clients():
                time.sleep(0.25)
                if client.camera.update_timestamp == 0.0 or self._make is None:
                    continue
                aspect = round(float(client.camera.aspect), 2)
                at = np.asarray(client.camera.position)
                lost = np.linalg.norm(at - np.asarray(VISER_START_POSITION)) < 0.01
                if aspect != framed or lost:
                    self.show(self._make, client, default=False)
                    framed = aspect
        except Exception:  # the tab went meanwhile
            return
        finally:
            self._armed.add(client.client_id)

    def _keep_above_floor(self, cam: viser.CameraHandle) -> None:
        if cam.client.client_id not in self._armed:
            return
        p = above_floor(cam.look_at, cam.position)
        if p is not None:
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                cam.position = p

    def show(
        self,
        make: Callable[[float], View],
        client: viser.ClientHandle | None = None,
        *,
        default: bool = True,
    ) -> View:
        """Move ``client``'s camera, or every tab's and the initial one, to the view
        ``make(aspect)`` makes for each tab's own aspect; returns the view sent (for
        ``client``) or the default-aspect one. ``default=False`` computes only the
        client's."""
        view = make(ASPECT) if default or client is None else None
        if client is None:
            assert view is not None
            self.view, self._make = view, make
            cam = self.server.initial_camera
            cam.position = np.asarray(view.position, dtype=np.float64)
            cam.look_at = np.asarray(view.look_at, dtype=np.float64)
            clients = list(self.server.get_clients().values())
        else:
            clients = [client]
        views: dict[float, View] = {} if view is None else {ASPECT: view}
        for c in clients:
            with contextlib.suppress(Exception):  # the tab may have gone meanwhile
                aspect = round(float(c.camera.aspect), 2)
                if aspect not in views:
                    views[aspect] = make(aspect)
                v = views[aspect]
                with c.atomic():  # the position first: the other order loses the look-at
                    c.camera.fov = fov_for(aspect)
                    c.camera.position = v.position
                    c.camera.look_at = v.look_at
                if client is not None:
                    return v
        assert view is not None or views
        return view if view is not None else next(iter(views.values()))
