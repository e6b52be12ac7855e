"""The candidate bases of a reach study: the scene's ``stations.area`` sampled on a square
grid ``grid_m`` apart, at each of the heights and turns ``stations`` allows.

A candidate's pose is ``T_world_base = Trans(x, y, z) · Rz(yaw) · Ry(pitch) · Rx(roll)``:
the station gives the place and the turn about world z; the roll and pitch are the
scene's own base's (a base mounted upside down stays so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ff3d.geometry import transforms as tf
from ff3d.geometry.transforms import FloatArray
from ff3d.scene.stations import StationsSpec


@dataclass(frozen=True, eq=False)
class Candidates:
    """C candidate bases.

    Attributes:
        poses: ``(C, 4, 4)`` T_world_base. xy: ``(C, 2)`` m. z: ``(C,)`` m. yaw: ``(C,)`` rad.
        cell: ``(C, 2)`` the grid cell ``(i, j)`` of each: its centre is ``origin +
            (cell + 0.5) · grid_m``. origin: ``(2,)`` the grid's corner, m. grid_m: m.
        shape: the grid's ``(columns, rows)``.
    """

    poses: FloatArray
    xy: FloatArray
    z: FloatArray
    yaw: FloatArray
    cell: NDArray[np.int64]
    origin: FloatArray
    grid_m: float
    shape: tuple[int, int]

    def __len__(self) -> int:
        return len(self.poses)


def in_polygon(P: FloatArray, pts: FloatArray) -> NDArray[np.bool_]:
    """Which points ``(n, 2)`` are inside the polygon ``(m, 2)`` (crossing number)."""
    a, b = P, np.roll(P, -1, axis=0)
    x, y = pts[:, :1], pts[:, 1:2]
    crosses = (a[:, 1][None] <= y) != (b[:, 1][None] <= y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = (
            a[:, 0][None]
            + (y - a[:, 1][None]) * (b[:, 0] - a[:, 0])[None] / (b[:, 1] - a[:, 1])[None]
        )
    return np.asarray(np.sum(crosses & (x < xc), axis=1) % 2 == 1)


def candidate_bases(spec: StationsSpec, T_world_base: FloatArray) -> Candidates:
    """Every candidate base: the grid's cell centres inside ``spec.area``, each at every
    height and turn (``T_world_base``: the scene's base, whose roll and pitch are kept)."""
    area = np.asarray(spec.area, dtype=np.float64)
    lo, hi = area.min(axis=0), area.max(axis=0)
    g = spec.grid_m
    n = np.maximum(1, np.floor((hi - lo) / g + 1e-9).astype(np.int64))
    origin = lo + 0.5 * ((hi - lo) - n * g)  # the grid centred on the area's box
    i, j = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
    cells = np.stack([i.ravel(), j.ravel()], axis=1)
    xy = origin + (cells + 0.5) * g
    keep = in_polygon(area, xy)
    cells, xy = cells[keep], xy[keep]
    rpy = tf.rpy_from_matrix(np.asarray(T_world_base, dtype=np.float64)[:3, :3])
    tilt = tf.matrix_from_rpy((float(rpy[0]), float(rpy[1]), 0.0))
    poses, XY, Z, YAW, CELL = [], [], [], [], []
    for c, p in zip(cells, xy):
        for z in spec.heights():
            for yaw in spec.yaws():
                Rz = tf.matrix_from_rpy((0.0, 0.0, yaw))
                poses.append(tf.make_pose(Rz @ tilt, (float(p[0]), float(p[1]), z)))
                XY.append(p)
                Z.append(z)
                YAW.append(math.remainder(yaw, 2 * math.pi))
                CELL.append(c)
    return Candidates(
        poses=np.array(poses).reshape(-1, 4, 4), xy=np.array(XY).reshape(-1, 2),
        z=np.array(Z), yaw=np.array(YAW), cell=np.array(CELL, dtype=np.int64).reshape(-1, 2),
        origin=origin, grid_m=g, shape=(int(n[0]), int(n[1])),
    )  # fmt: skip


__all__ = ["Candidates", "candidate_bases", "in_polygon"]
