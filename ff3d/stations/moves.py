"""Collision-free moves of the joints between two configurations of a station: straight
where the exact check finds the straight move clear, else a path found by RRT-Connect
(two trees grown from both ends towards random configurations within the limits until
they meet, Kuffner and LaValle 2000), shortened by cutting corners wherever a straight
move between two of its configurations is clear.

Every configuration checked is a static one for :func:`ff3d.stations.reach.collides_nb`
(the robot's links and the gun ``clearance`` from every obstacle, nothing inside one;
the spray is off: no stream), and every straight move is checked every
:data:`CHECK_STEP_RAD` of its largest joint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ff3d.geometry.transforms import FloatArray
from ff3d.stations.reach import collides_nb, new_state
from ff3d.stations.study import ReachModel

#: A straight move is checked at configurations this far apart in its largest joint (rad).
CHECK_STEP_RAD = 0.03
#: RRT-Connect's step (rad, the largest joint) and its budget of extensions.
RRT_STEP_RAD = 0.25
RRT_ITERATIONS = 3000
#: Corner cuts tried on a path found.
SHORTCUTS = 60


@dataclass(eq=False)
class JointSpace:
    """A station's arm for the moves: its limits and the exact check of its static
    configurations (``kin``: the FK at the station's base)."""

    model: ReachModel
    kin: tuple[Any, ...]
    lower: FloatArray
    upper: FloatArray
    state: Any = None

    def clear(self, q: FloatArray) -> bool:
        """Whether configuration ``q`` (6,) collides with nothing."""
        return not self._collides(q, self.model.margin)

    def touching(self, q: FloatArray) -> bool:
        """Whether configuration ``q`` (6,) touches or enters an obstacle (no clearance
        asked)."""
        return self._collides(q, 0.0)

    def _collides(self, q: FloatArray, margin: float) -> bool:
        """The arm (not the stream) at ``q`` within ``margin`` (m) of an obstacle."""
        m = self.model
        if self.state is None:
            self.state = new_state(len(m.hs), len(m.obstacle_args[0]), len(m.Ts_parent_joint))
        z = np.zeros(3)
        no_stream = m.moving.copy()
        no_stream[-1] = False
        return bool(collides_nb(self.kin, m.body_args, m.hs, no_stream, np.ascontiguousarray(q), z, z, 0.0, m.obstacle_args, margin, self.state))  # fmt: skip

    def stream_touches(self, q: FloatArray, nozzle: FloatArray, spot: FloatArray) -> bool:
        """Whether the stream from ``nozzle`` towards ``spot`` (world, m; its body
        stopping the model's ``stop`` short of the spot, as the exact check's) touches an
        obstacle, the arm at ``q`` (6,)."""
        m = self.model
        if self.state is None:
            self.state = new_state(len(m.hs), len(m.obstacle_args[0]), len(m.Ts_parent_joint))
        only = np.zeros_like(m.moving)
        only[-1] = True
        return bool(collides_nb(self.kin, m.body_args, m.hs, only, np.ascontiguousarray(q), np.ascontiguousarray(nozzle), np.ascontiguousarray(spot), m.stop, m.obstacle_args, m.margin, self.state))  # fmt: skip

    def clear_line(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether the straight move from ``a`` to ``b`` is clear (``a`` not checked)."""
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / CHECK_STEP_RAD))
        return all(self.clear(a + (b - a) * (k / n)) for k in range(1, n + 1))


def _steer(a: FloatArray, b: FloatArray) -> FloatArray:
    d = float(np.max(np.abs(b - a)))
    return b if d <= RRT_STEP_RAD else a + (b - a) * (RRT_STEP_RAD / d)


def _extend(space: JointSpace, tree: list[FloatArray], parent: list[int], target: FloatArray) -> tuple[int, bool]:  # fmt: skip
    """Grow ``tree`` one step from its node nearest ``target``: the new node (-1: blocked)
    and whether it reached the target."""
    nodes = np.array(tree)
    i = int(np.argmin(np.max(np.abs(nodes - target), axis=1)))
    new = _steer(tree[i], target)
    if not space.clear_line(tree[i], new):
        return -1, False
    tree.append(new)
    parent.append(i)
    return len(tree) - 1, bool(np.allclose(new, target))


def _connect(space: JointSpace, tree: list[FloatArray], parent: list[int], target: FloatArray) -> int:  # fmt: skip
    """Grow ``tree`` towards ``target`` until blocked or there: the last node, or -1."""
    last = -1
    while True:
        k, reached = _extend(space, tree, parent, target)
        if k < 0:
            return -1
        last = k
        if reached:
            return last


def _branch(tree: list[FloatArray], parent: list[int], k: int) -> list[FloatArray]:
    out = []
    while k >= 0:
        out.append(tree[k])
        k = parent[k]
    return out[::-1]


def rrt_connect(space: JointSpace, q0: FloatArray, q1: FloatArray, rng: np.random.Generator) -> list[FloatArray] | None:  # fmt: skip
    """Configurations from ``q0`` to ``q1`` whose straight moves are clear, or None (the
    budget spent)."""
    A, pa = [q0], [-1]
    B, pb = [q1], [-1]
    forward = True
    for _ in range(RRT_ITERATIONS):
        sample = rng.uniform(space.lower, space.upper)
        k, _ = _extend(space, A, pa, sample)
        if k >= 0:
            m = _connect(space, B, pb, A[k])
            if m >= 0:
                a, b = _branch(A, pa, k), _branch(B, pb, m)
                path = a + b[::-1][1:]
                return path if forward else path[::-1]
        A, pa, B, pb = B, pb, A, pa
        forward = not forward
    return None


def shortcut(space: JointSpace, path: list[FloatArray], rng: np.random.Generator) -> list[FloatArray]:  # fmt: skip
    """The path with corners cut where a straight move between two of its configurations
    is clear."""
    path = list(path)
    for _ in range(SHORTCUTS):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i >= 2 and space.clear_line(path[i], path[j]):
            path = path[: i + 1] + path[j:]
    return path


def joint_move(space: JointSpace, q0: FloatArray, q1: FloatArray, seed: int = 0) -> tuple[list[FloatArray], bool]:  # fmt: skip
    """The configurations a move from ``q0`` to ``q1`` passes (both ends included) and
    whether it is clear: straight if that is, else RRT-Connect's path shortened (seeded:
    the same move every time); the straight move, not clear, where none was found."""
    if space.clear_line(q0, q1):
        return [q0, q1], True
    rng = np.random.default_rng(seed)
    found = rrt_connect(space, q0, q1, rng)
    if found is None:
        return [q0, q1], False
    return shortcut(space, found, rng), True


__all__ = [
    "CHECK_STEP_RAD",
    "RRT_ITERATIONS",
    "RRT_STEP_RAD",
    "JointSpace",
    "joint_move",
    "rrt_connect",
    "shortcut",
]
