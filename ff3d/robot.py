"""Kinematic model of a serial arm read from a URDF, and fast forward kinematics.

The URDF is parsed once (through yourdfpy) into plain numpy arrays; forward kinematics
is a compiled loop over the chain. Frames: ``T_world_base`` is where the arm stands (on
its lift platform); FK returns ``Ts_world_link``, every link frame of the chain in the
world, shape ``(..., n_links, 4, 4)``, root link first.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d.errors import RobotModelError
from ff3d.transforms import FloatArray, is_rotation


@dataclass(frozen=True)
class CollisionShape:
    """One collision primitive of a link, in that link's frame.

    Attributes:
        link: index of the link in :attr:`Robot.link_names`.
        kind: ``"box"`` (size = x, y, z), ``"cylinder"`` (radius, length along z),
            ``"sphere"`` (radius,) or ``"mesh"`` (scale x, y, z; ``mesh_path`` set).
        size: the parameters above, m.
        T_link_shape: pose of the shape in the link frame, (4, 4).
        mesh_path: the mesh file for ``"mesh"``.
    """

    link: int
    kind: str
    size: tuple[float, ...]
    T_link_shape: FloatArray
    mesh_path: Path | None = None


@dataclass(frozen=True, eq=False)
class Robot:
    """A serial arm: chain geometry, limits and base pose.

    Attributes:
        name: the URDF's robot name.
        urdf_path: the URDF file.
        link_names: the chain's links, root first, ``n_links`` of them.
        joint_names: the actuated (revolute) joints in chain order, ``n_joints``.
        Ts_parent_joint: ``(n_links, 4, 4)``, the origin of the joint above each link in
            its parent link's frame (identity for the root).
        axes: ``(n_links, 3)`` unit joint axes in the joint frame (zero where fixed).
        joint_of_link: ``(n_links,)`` index into the configuration, -1 for fixed.
        lower, upper: ``(n_joints,)`` joint limits, rad.
        velocity_limits: ``(n_joints,)`` rad/s.
        T_world_base: ``(4, 4)`` pose of the root link in the world.
        collision: the links' collision primitives.
    """

    name: str
    urdf_path: Path
    link_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    Ts_parent_joint: FloatArray
    axes: FloatArray
    joint_of_link: NDArray[np.int64]
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    T_world_base: FloatArray
    collision: tuple[CollisionShape, ...] = ()

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_links(self) -> int:
        return len(self.link_names)

    def link_index(self, name: str) -> int:
        """Index of a link in :attr:`link_names`; a clear error for an unknown name."""
        try:
            return self.link_names.index(name)
        except ValueError:
            raise KeyError(
                f"robot {self.name!r} has no link {name!r}; links: {', '.join(self.link_names)}"
            ) from None

    def with_base_pose(self, T_world_base: ArrayLike) -> Robot:
        """The same arm standing at another base pose (4, 4)."""
        T = np.array(T_world_base, dtype=np.float64)
        if T.shape != (4, 4) or not is_rotation(T[:3, :3]) or not np.all(np.isfinite(T)):
            raise ValueError(f"base pose: expected a finite rigid 4x4 transform, got {T.tolist()}")
        return dataclasses.replace(self, T_world_base=T)

    def random_configurations(self, n: int, rng: np.random.Generator) -> FloatArray:
        """``(n, n_joints)`` configurations uniform within the limits."""
        return rng.uniform(self.lower, self.upper, size=(n, self.n_joints))

    def kernel_args(self) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
        """The chain for the compiled FK (:func:`fk_chain_nb`): ``(T_world_base,
        Ts_parent_joint, axes, joint_of_link)``."""
        return (self.T_world_base, self.Ts_parent_joint, self.axes, self.joint_of_link)

    def fk(self, q: ArrayLike) -> FloatArray:
        """Forward kinematics.

        Args:
            q: joint angles ``(..., n_joints)``, rad.

        Returns:
            ``Ts_world_link``, ``(..., n_links, 4, 4)``: every chain link in the world.
        """
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.n_joints:
            raise ValueError(f"q: expected shape (..., {self.n_joints}), got {q.shape}")
        if q.ndim == 1:
            out = np.empty((self.n_links, 4, 4))
            fk_chain_nb(self.kernel_args(), q, out)
            return out
        flat = np.ascontiguousarray(q.reshape(-1, self.n_joints))
        out = np.empty((flat.shape[0], self.n_links, 4, 4))
        fk_batch_nb(self.kernel_args(), flat, out)
        return out.reshape(*q.shape[:-1], self.n_links, 4, 4)


def _revolute(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation about a unit axis (used by the plain reference FK in tests)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    C = 1 - c
    R = np.eye(4)
    R[:3, :3] = [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]
    return R


def fk_reference(robot: Robot, q: ArrayLike) -> FloatArray:
    """Plain-numpy FK of one configuration, ``(n_links, 4, 4)``: the slow twin of :meth:`Robot.fk`."""
    q = np.asarray(q, dtype=np.float64)
    T = robot.T_world_base.copy()
    out = np.empty((robot.n_links, 4, 4))
    for i in range(robot.n_links):
        T = T @ robot.Ts_parent_joint[i]
        j = robot.joint_of_link[i]
        if j >= 0:
            T = T @ _revolute(robot.axes[i], float(q[j]))
        out[i] = T
    return out


@nb.njit(cache=True)
def _mul_into(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """out = A @ B for rigid 4x4 matrices (last row 0 0 0 1)."""
    for r in range(3):
        a0, a1, a2, a3 = A[r, 0], A[r, 1], A[r, 2], A[r, 3]
        for c in range(3):
            out[r, c] = a0 * B[0, c] + a1 * B[1, c] + a2 * B[2, c]
        out[r, 3] = a0 * B[0, 3] + a1 * B[1, 3] + a2 * B[2, 3] + a3
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@nb.njit(cache=True)
def fk_chain_nb(kin, q, out):  # pragma: no cover - compiled
    """FK of one configuration into ``out`` (n_links, 4, 4); ``kin`` is
    :meth:`Robot.kernel_args`."""
    T_world_base, Ts_parent_joint, axes, joint_of_link = kin
    n = Ts_parent_joint.shape[0]
    T = T_world_base.copy()
    tmp = np.empty((4, 4))
    Rj = np.zeros((4, 4))
    Rj[3, 3] = 1.0
    for i in range(n):
        _mul_into(T, Ts_parent_joint[i], tmp)
        j = joint_of_link[i]
        if j >= 0:
            x, y, z = axes[i, 0], axes[i, 1], axes[i, 2]
            c, s = math.cos(q[j]), math.sin(q[j])
            C = 1.0 - c
            Rj[0, 0] = c + x * x * C
            Rj[0, 1] = x * y * C - z * s
            Rj[0, 2] = x * z * C + y * s
            Rj[1, 0] = y * x * C + z * s
            Rj[1, 1] = c + y * y * C
            Rj[1, 2] = y * z * C - x * s
            Rj[2, 0] = z * x * C - y * s
            Rj[2, 1] = z * y * C + x * s
            Rj[2, 2] = c + z * z * C
            _mul_into(tmp, Rj, T)
        else:
            T[:, :] = tmp
        out[i, :, :] = T


@nb.njit(cache=True)
def fk_batch_nb(kin, qs, out):  # pragma: no cover - compiled
    """FK of ``(N, n_joints)`` configurations into ``out`` (N, n_links, 4, 4)."""
    for k in range(qs.shape[0]):
        fk_chain_nb(kin, qs[k], out[k])


def _chain(urdf, tip: str) -> list:
    """The joints from the root to ``tip``, in order."""
    by_child = {j.child: j for j in urdf.robot.joints}
    chain = []
    link = tip
    while link in by_child:
        j = by_child[link]
        chain.append(j)
        link = j.parent
    return chain[::-1]


def _collision_shapes(link_obj, index: int, urdf_dir: Path) -> list[CollisionShape]:
    shapes = []
    for c in link_obj.collisions:
        T = np.eye(4) if c.origin is None else np.asarray(c.origin, dtype=np.float64)
        g = c.geometry
        if g.box is not None:
            shapes.append(CollisionShape(index, "box", tuple(float(v) for v in g.box.size), T))
        elif g.cylinder is not None:
            shapes.append(
                CollisionShape(
                    index, "cylinder", (float(g.cylinder.radius), float(g.cylinder.length)), T
                )
            )
        elif g.sphere is not None:
            shapes.append(CollisionShape(index, "sphere", (float(g.sphere.radius),), T))
        elif g.mesh is not None:
            scale = np.broadcast_to(
                np.asarray(1.0 if g.mesh.scale is None else g.mesh.scale, dtype=float), (3,)
            )
            fn = g.mesh.filename.removeprefix("file://")
            if fn.startswith("package://"):
                fn = fn.removeprefix("package://").split("/", 1)[-1]
            shapes.append(
                CollisionShape(
                    index, "mesh", tuple(float(s) for s in scale), T, (urdf_dir / fn).resolve()
                )
            )
    return shapes


@lru_cache(maxsize=16)
def _load(path: str, tip: str) -> Robot:
    import yourdfpy  # parsed once per file; the model is plain numpy from here on

    p = Path(path)
    try:
        urdf = yourdfpy.URDF.load(str(p), load_meshes=False, build_scene_graph=False)
    except Exception as e:  # yourdfpy raises a variety of parse errors
        raise RobotModelError(f"{p}: cannot read URDF: {e}") from e
    links = {link.name: link for link in urdf.robot.links}
    if tip not in links:
        raise RobotModelError(
            f"{p}: no link {tip!r} (the tool flange frame); links: {', '.join(links)}"
        )
    chain = _chain(urdf, tip)
    if not chain:
        raise RobotModelError(f"{p}: link {tip!r} has no parent joint")
    link_names = [chain[0].parent] + [j.child for j in chain]
    n = len(link_names)
    Ts = np.tile(np.eye(4), (n, 1, 1))
    axes = np.zeros((n, 3))
    joint_of_link = np.full(n, -1, dtype=np.int64)
    names: list[str] = []
    lower: list[float] = []
    upper: list[float] = []
    vel: list[float] = []
    for i, j in enumerate(chain, start=1):
        Ts[i] = np.eye(4) if j.origin is None else j.origin
        if j.type in ("revolute", "continuous"):
            axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
            axes[i] = axis / np.linalg.norm(axis)
            joint_of_link[i] = len(names)
            names.append(j.name)
            lim = j.limit
            if j.type == "continuous" or lim is None or lim.lower is None or lim.upper is None:
                lo, hi = -2 * math.pi, 2 * math.pi
            else:
                lo, hi = float(lim.lower), float(lim.upper)
            if not lo < hi:
                raise RobotModelError(
                    f"{p}: joint {j.name!r}: lower limit {lo} not below upper {hi}"
                )
            lower.append(lo)
            upper.append(hi)
            v = float(lim.velocity) if lim is not None and lim.velocity else math.inf
            vel.append(v)
        elif j.type != "fixed":
            raise RobotModelError(
                f"{p}: joint {j.name!r} is {j.type}; only revolute and fixed joints are supported"
            )
    collision: list[CollisionShape] = []
    for i, name in enumerate(link_names):
        collision += _collision_shapes(links[name], i, p.parent)
    return Robot(
        name=urdf.robot.name,
        urdf_path=p,
        link_names=tuple(link_names),
        joint_names=tuple(names),
        Ts_parent_joint=Ts,
        axes=axes,
        joint_of_link=joint_of_link,
        lower=np.array(lower),
        upper=np.array(upper),
        velocity_limits=np.array(vel),
        T_world_base=np.eye(4),
        collision=tuple(collision),
    )


def load_robot(
    urdf_path: str | Path, *, tip_link: str = "tool0", T_world_base: ArrayLike | None = None
) -> Robot:
    """Read a serial-chain URDF from its root link to ``tip_link``.

    Args:
        urdf_path: the URDF file.
        tip_link: the flange frame the tool is mounted on.
        T_world_base: where the root link stands in the world (default: the origin).
    """
    robot = _load(str(Path(urdf_path).resolve()), tip_link)
    return robot if T_world_base is None else robot.with_base_pose(T_world_base)
