"""Planned spot paths on work surfaces, sampled at constant speed (paper eqs 15-17).

A path is a polyline through the waypoints (straight segments, or, on curved surfaces,
a dense polyline of chord points projected onto the surface) with a planned stream
orientation at every vertex. The spot advances ``v_p dt`` of arc length per step, the
remainder carried around corners, so it moves at constant speed exactly on the path; it
stops at the last full step (within ``v_p dt`` of the last waypoint).

The planned orientation's z axis is the stream direction (nozzle towards spot): into the
surface along its normal unless the waypoint overrides it; its x axis is the path's
``roll_reference`` made perpendicular (the roll about the stream only moves J6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d import transforms as tf
from ff3d.errors import SceneError
from ff3d.scene import WAYPOINT_SNAP_M, PathSpec, SceneGeometry
from ff3d.transforms import FloatArray


def frame_from_direction(
    direction: ArrayLike, roll_reference: ArrayLike = (1.0, 0.0, 0.0)
) -> FloatArray:
    """A rotation whose z axis is ``direction`` and whose x axis is as close as possible
    to ``roll_reference`` (another axis when they are nearly parallel)."""
    z = np.asarray(direction, dtype=np.float64)
    z = z / np.linalg.norm(z)
    for ref in (
        np.asarray(roll_reference, dtype=np.float64),
        np.array([0.0, 1.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
    ):
        x = ref - np.dot(ref, z) * z
        n = np.linalg.norm(x)
        if n > 0.1:
            x /= n
            return np.stack([x, np.cross(z, x), z], axis=1)
    raise AssertionError("unreachable: two fallback references cannot both be parallel to z")


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """A polyline with planned orientations.

    Attributes:
        points: ``(M, 3)`` vertices (world, m).
        s: ``(M,)`` arc length at each vertex, ``s[0] = 0``.
        quats: ``(M, 4)`` planned stream orientation at each vertex (wxyz; z = stream).
        waypoint_vertex: ``(N,)`` the vertex of each waypoint.
    """

    points: FloatArray
    s: FloatArray
    quats: FloatArray
    waypoint_vertex: NDArray[np.int64]

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    @property
    def waypoints(self) -> FloatArray:
        return self.points[self.waypoint_vertex]

    def n_steps(self, speed: float, dt: float) -> int:
        """Steps (including the start) the spot takes at ``speed``: floor(L / (v dt)) + 1."""
        return math.floor(self.length_m / (speed * dt) + 1e-9) + 1

    def sample(self, s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Spot positions ``(..., 3)`` and planned rotations ``(..., 3, 3)`` at arc lengths."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        seg = self.s[i + 1] - self.s[i]
        f = np.where(seg > 0, (s - self.s[i]) / np.where(seg > 0, seg, 1.0), 0.0)
        p = self.points[i] + f[..., None] * (self.points[i + 1] - self.points[i])
        q = quat_slerp(self.quats[i], self.quats[i + 1], f)
        return p, tf.matrix_from_quat(q)

    def steps(self, speed: float, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(s (T,), spots (T, 3), R_planned (T, 3, 3))`` for every step at constant speed."""
        n = self.n_steps(speed, dt)
        s = np.arange(n) * (speed * dt)
        p, R = self.sample(s)
        return s, p, R

    def project(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Arc length of the nearest path point and the distance to it, for points ``(n, 3)``.

        An independent measurement of where a trajectory's spots are on the path.
        """
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        L2 = np.einsum("ij,ij->i", ab, ab)
        inv = 1.0 / np.where(L2 > 0, L2, 1.0)
        out_s = np.empty(len(P))
        out_d = np.empty(len(P))
        # blocks of points against every segment: about 2**20 pairs at a time
        block = max(1, (1 << 20) // max(len(a), 1))
        rows = np.arange(min(block, len(P)))
        for k0 in range(0, len(P), block):
            p = P[k0 : k0 + block]
            ap = p[:, None, :] - a[None, :, :]  # (n, m, 3)
            t = np.clip(np.einsum("nmj,mj->nm", ap, ab) * inv, 0.0, 1.0)
            off = ap - t[..., None] * ab  # from the nearest point of each segment
            d2 = np.einsum("nmj,nmj->nm", off, off)
            j = np.argmin(d2, axis=1)
            r = rows[: len(p)]
            out_s[k0 : k0 + len(p)] = self.s[j] + t[r, j] * np.sqrt(L2[j])
            out_d[k0 : k0 + len(p)] = np.sqrt(d2[r, j])
        return out_s, out_d

    def nearest_waypoint(self, s: float) -> int:
        """Index of the waypoint whose arc length is nearest to ``s``."""
        return int(np.argmin(np.abs(self.s[self.waypoint_vertex] - s)))


def quat_slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Vectorised shortest-path slerp of wxyz quaternions."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    th = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(th)
    small = sin < 1e-9
    w0 = np.where(small, 1 - t, np.sin((1 - t) * th) / np.where(small, 1.0, sin))
    w1 = np.where(small, t, np.sin(t * th) / np.where(small, 1.0, sin))
    q = w0 * q0 + w1 * q1
    return np.asarray(q / np.linalg.norm(q, axis=-1, keepdims=True))


def build_path(spec: PathSpec, geometry: SceneGeometry) -> PlannedPath:
    """The polyline and planned orientations of a path on its work surface.

    Waypoints within :data:`WAYPOINT_SNAP_M` of the surface are projected onto it;
    farther ones are an error naming the waypoint.
    """
    surface = spec.surface
    pts = []
    for i, w in enumerate(spec.waypoints):
        q, d = geometry.closest_on(surface, np.array(w.point))
        if d > WAYPOINT_SNAP_M:
            raise SceneError(
                f"path.waypoints[{i}]",
                f"{d:.4f} m from work surface {surface!r} (a waypoint must be on it, within {WAYPOINT_SNAP_M * 1000:.0f} mm)",
            )
        pts.append(q)
    ref = np.asarray(spec.roll_reference)

    def direction(point: FloatArray, override: tuple[float, ...] | None) -> FloatArray:
        if override is not None:
            return np.asarray(override, dtype=np.float64)
        return -geometry.normal_at(surface, point)

    wp_dir = [direction(p, w.direction) for p, w in zip(pts, spec.waypoints)]
    vertices: list[FloatArray] = [pts[0]]
    directions: list[FloatArray] = [wp_dir[0]]
    wp_vertex = [0]
    for k in range(len(pts) - 1):
        a, b = pts[k], pts[k + 1]
        if spec.follow_surface:
            n = max(1, math.ceil(np.linalg.norm(b - a) / spec.spacing_m))
            inner = [geometry.project_onto(surface, a + (b - a) * j / n) for j in range(1, n)]
            # the surface normal at every vertex, turned by the waypoints' overrides
            # (the rotation from normal to override, slerped between the two ends)
            Ca = tf.rotation_between(direction(a, None), wp_dir[k])
            Cb = tf.rotation_between(direction(b, None), wp_dir[k + 1])
            Cs = tf.slerp(Ca, Cb, np.arange(1, n) / n)  # one batched slerp per segment
            for C, p in zip(Cs, inner):
                vertices.append(p)
                directions.append(C @ direction(p, None))
        vertices.append(b)
        directions.append(wp_dir[k + 1])
        wp_vertex.append(len(vertices) - 1)
    # The roll about the stream: the reference at the start, then carried along the path
    # (each vertex's x axis is the previous one made perpendicular to the new direction),
    # so the planned frames turn smoothly; a fixed reference would flip by 90 degrees
    # wherever the stream passes near it.
    rotations = [frame_from_direction(directions[0], ref)]
    for d in directions[1:]:
        rotations.append(frame_from_direction(d, rotations[-1][:, 0]))
    P = np.array(vertices)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if np.any(seg < 1e-9):
        i = int(np.argmax(seg < 1e-9))
        raise SceneError("path.waypoints", f"the path has a zero-length segment near vertex {i}")
    s = np.concatenate([[0.0], np.cumsum(seg)])
    quats = tf.quat_from_matrix(np.array(rotations))
    # keep neighbouring quaternions in one hemisphere so slerp takes the short way
    for i in range(1, len(quats)):
        if np.dot(quats[i], quats[i - 1]) < 0:
            quats[i] = -quats[i]
    return PlannedPath(
        points=P, s=s, quats=quats, waypoint_vertex=np.array(wp_vertex, dtype=np.int64)
    )
