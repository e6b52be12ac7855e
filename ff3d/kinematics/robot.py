"""Kinematic model of a serial arm read from a URDF, and fast forward kinematics.

The URDF is parsed once (after a safe XML parse: no DTD, no entities; its links and joints
read as yourdfpy reads them, :mod:`ff3d.kinematics.urdf_tree`) into plain numpy arrays;
forward kinematics is a compiled loop over the chain. Any serial chain of 6 revolute
joints from the URDF's root to the tip (the flange) works, with fixed joints anywhere;
anything else is refused naming the joint. Mesh URIs (``package://``,
``file://``, relative names) resolve by :func:`ff3d.data.resolve_mesh_uri`; a robot that
is not in ``robots/`` is *staged* (:func:`stage_urdf_file`, :func:`stage_inline_robot`):
copied into the robot cache with every mesh URI resolved, so that any URDF reader finds
its meshes. Frames: ``T_world_base`` is where the arm stands (on its lift platform); FK
returns ``Ts_world_link``, every link frame of the chain in the world, shape ``(...,
n_links, 4, 4)``, root link first.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ff3d._compile import key_on_sources
from ff3d.data import (
    MeshSearch,
    checked_relative,
    resolve_mesh_uri,
    stage_files,
    stage_robot,
)
from ff3d.errors import DataPathError, RobotModelError
from ff3d.geometry.transforms import FloatArray, is_rotation
from ff3d.kinematics.urdf_tree import parse_urdf_xml, read_urdf
from ff3d.kinematics.visuals import fall_back_to_collision, visual_warnings

key_on_sources(__file__)  # this module's kernels are keyed on every kernel source (ff3d._compile)

#: The number of actuated joints every arm must have.
N_JOINTS = 6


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
        home: ``(n_joints,)`` the joints a plan starts nearest to, in the scene this arm
            was prepared for (:func:`ff3d.planning.planner.prepare`), or None.
        warnings: what the loader let pass: visual meshes missing, drawn with the
            collision geometry instead.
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
    home: FloatArray | None = None
    warnings: tuple[str, ...] = ()  # visual meshes missing (ff3d.kinematics.visuals)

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

    def with_home(self, q: ArrayLike) -> Robot:
        """The same arm, starting its plans nearest to the joints ``q`` (n_joints,)."""
        home = np.array(q, dtype=np.float64)
        if home.shape != (self.n_joints,) or not np.all(np.isfinite(home)):
            raise ValueError(f"home: expected {self.n_joints} finite joint angles, got {home}")
        return dataclasses.replace(self, home=home)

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


@nb.njit(cache=True, inline="always")
def joint_rotation_nb(x, y, z, angle, Rj):  # pragma: no cover - compiled
    """The rotation by ``angle`` about the unit axis (x, y, z) into ``Rj``'s upper
    (3, 3) (Rodrigues' formula)."""
    c, s = math.cos(angle), math.sin(angle)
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
            joint_rotation_nb(axes[i, 0], axes[i, 1], axes[i, 2], q[j], Rj)
            _mul_into(tmp, Rj, T)
        else:
            T[:, :] = tmp
        out[i, :, :] = T


@nb.njit(cache=True)
def fk_batch_nb(kin, qs, out):  # pragma: no cover - compiled
    """FK of ``(N, n_joints)`` configurations into ``out`` (N, n_links, 4, 4)."""
    for k in range(qs.shape[0]):
        fk_chain_nb(kin, qs[k], out[k])


# ---------------------------------------------------------------------------------------
# reading a URDF


def _link_children(urdf) -> dict[str, list]:
    children: dict[str, list] = {}
    for j in urdf.robot.joints:
        children.setdefault(j.parent, []).append(j)
    return children


def _actuated_below(link: str, children: dict[str, list]) -> int:
    """Revolute joints on the longest path below ``link``."""
    best = 0
    stack = [(link, 0)]
    while stack:
        name, n = stack.pop()
        best = max(best, n)
        for j in children.get(name, []):
            stack.append((j.child, n + (j.type != "fixed")))
    return best


def default_tip(urdf, source: str = "URDF") -> str:
    """The flange link: ``tool0`` where it exists, else the end of the chain: followed
    from the root through the joints that lead to more revolute joints, then down a
    single line of fixed joints (``flange``, ``ee_link``); where fixed frames branch after
    the last joint, the link they branch from."""
    links = {link.name for link in urdf.robot.links}
    if "tool0" in links:
        return "tool0"
    children = _link_children(urdf)
    roots = sorted(links - {j.child for j in urdf.robot.joints})
    link = roots[0] if roots else ""
    while children.get(link):
        nexts = children[link]
        onward = [j for j in nexts if j.type != "fixed" or _actuated_below(j.child, children) > 0]
        if len(onward) > 1:
            raise RobotModelError(
                f"{source}: the chain branches at link {link!r} (joints "
                f"{', '.join(j.name for j in onward)}); name the flange with robot.tip"
            )
        if onward:
            link = onward[0].child
        elif len(nexts) == 1:
            link = nexts[0].child
        else:
            break
    return link


def _chain(urdf, tip: str, source: str) -> list:
    """The joints from the root to ``tip``, in order, checked: a tree, 6 revolute joints,
    no mimic, prismatic, continuous or floating joint, no actuated branch before the tip."""
    by_child: dict[str, Any] = {}
    for j in urdf.robot.joints:
        if j.child in by_child:
            raise RobotModelError(
                f"{source}: link {j.child!r} has two parent joints ({by_child[j.child].name!r}, "
                f"{j.name!r}): not a tree"
            )
        by_child[j.child] = j
    chain = []
    link = tip
    while link in by_child:
        j = by_child[link]
        chain.append(j)
        link = j.parent
        if len(chain) > len(by_child):
            raise RobotModelError(f"{source}: the joints form a loop at link {link!r}")
    chain = chain[::-1]
    if not chain:
        raise RobotModelError(f"{source}: link {tip!r} has no parent joint")
    on_chain = {chain[0].parent} | {j.child for j in chain}
    for j in chain:
        if j.type in ("prismatic", "continuous", "floating", "planar"):
            hint = " (give it limits and type revolute)" if j.type == "continuous" else ""
            raise RobotModelError(
                f"{source}: joint {j.name!r} is {j.type}; an arm has revolute and fixed "
                f"joints only{hint}"
            )
        if j.type not in ("revolute", "fixed"):
            raise RobotModelError(f"{source}: joint {j.name!r} has unknown type {j.type!r}")
        if j.mimic is not None:
            raise RobotModelError(
                f"{source}: joint {j.name!r} mimics {j.mimic.joint!r}; mimic joints are not supported"
            )
    chain_ids = {id(j) for j in chain}
    for j in urdf.robot.joints:
        if (
            id(j) not in chain_ids
            and j.type != "fixed"
            and j.parent in on_chain
            and j.parent != tip
        ):
            raise RobotModelError(
                f"{source}: joint {j.name!r} branches off the chain at link {j.parent!r} "
                f"before the flange {tip!r}: a serial arm is needed (name the flange with robot.tip)"
            )
    moving = [j.name for j in chain if j.type == "revolute"]
    if len(moving) != N_JOINTS:
        raise RobotModelError(
            f"{source}: {len(moving)} revolute joints from {chain[0].parent!r} to {tip!r} "
            f"({', '.join(moving) or 'none'}); an arm needs {N_JOINTS}"
        )
    return chain


def _mesh_uri_error(link: str, uri: str, e: DataPathError, source: str) -> RobotModelError:
    return RobotModelError(f"{source}: link {link!r}: {e}")


@lru_cache(maxsize=256)
def mesh_vertices(path: Path, scale: tuple[float, ...]) -> FloatArray:
    """A collision mesh's vertices ``(N, 3)``, scaled (the mesh's frame, m)."""
    import trimesh

    m = trimesh.load(str(path), force="mesh")
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise ValueError("no triangles")
    v = np.asarray(m.vertices, dtype=np.float64) * np.asarray(scale)
    if not np.all(np.isfinite(v)):
        raise ValueError("non-finite vertices")
    return v


def _collision_shapes(
    link_obj, index: int, search: MeshSearch, source: str
) -> list[CollisionShape]:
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
            scale = tuple(
                float(s)
                for s in np.broadcast_to(
                    np.asarray(1.0 if g.mesh.scale is None else g.mesh.scale, dtype=float), (3,)
                )
            )
            uri = g.mesh.filename or ""
            try:
                path = resolve_mesh_uri(uri, search)
            except DataPathError as e:
                raise _mesh_uri_error(link_obj.name, uri, e, source) from None
            try:
                mesh_vertices(path, scale)
            except Exception as e:  # trimesh raises many kinds for a bad file
                raise RobotModelError(
                    f"{source}: link {link_obj.name!r}: collision mesh {uri!r} cannot be read: {e}"
                ) from None
            shapes.append(CollisionShape(index, "mesh", scale, T, path))
    return shapes


def _joint_arrays(chain: list, source: str) -> dict[str, Any]:
    n = len(chain) + 1
    Ts = np.tile(np.eye(4), (n, 1, 1))
    axes = np.zeros((n, 3))
    joint_of_link = np.full(n, -1, dtype=np.int64)
    names: list[str] = []
    lower: list[float] = []
    upper: list[float] = []
    vel: list[float] = []
    for i, j in enumerate(chain, start=1):
        Ts[i] = np.eye(4) if j.origin is None else j.origin
        if j.type != "revolute":
            continue
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
        if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-12:
            raise RobotModelError(
                f"{source}: joint {j.name!r}: axis {axis.tolist()} is not a direction"
            )
        axes[i] = axis / np.linalg.norm(axis)
        joint_of_link[i] = len(names)
        names.append(j.name)
        lim = j.limit
        if lim is None or lim.lower is None or lim.upper is None:
            raise RobotModelError(f"{source}: joint {j.name!r} has no lower and upper limits")
        lo, hi = float(lim.lower), float(lim.upper)
        if not lo < hi:
            raise RobotModelError(
                f"{source}: joint {j.name!r}: lower limit {lo} not below upper {hi}"
            )
        lower.append(lo)
        upper.append(hi)
        vel.append(float(lim.velocity) if lim.velocity else math.inf)
    return dict(
        Ts_parent_joint=Ts,
        axes=axes,
        joint_of_link=joint_of_link,
        joint_names=tuple(names),
        lower=np.array(lower),
        upper=np.array(upper),
        velocity_limits=np.array(vel),
    )


@lru_cache(maxsize=32)
def _load(path: str, stamp: tuple[int, int], tip: str | None, search: MeshSearch | None) -> Robot:
    """The robot of one version of a URDF file (``stamp``: its mtime and size)."""
    p = Path(path)
    urdf = read_urdf(p)
    source = str(p)
    links = {link.name: link for link in urdf.robot.links}
    tip = tip if tip is not None else default_tip(urdf, source)
    if tip not in links:
        raise RobotModelError(
            f"{p}: no link {tip!r} (the tool flange frame); links: {', '.join(links)}"
        )
    chain = _chain(urdf, tip, source)
    link_names = [chain[0].parent] + [j.child for j in chain]
    search = search if search is not None else MeshSearch(p.parent, Path(p.anchor))
    collision: list[CollisionShape] = []
    for i, name in enumerate(link_names):
        collision += _collision_shapes(links[name], i, search, source)
    return Robot(
        name=urdf.robot.name,
        urdf_path=p,
        link_names=tuple(link_names),
        T_world_base=np.eye(4),
        collision=tuple(collision),
        warnings=tuple(visual_warnings(urdf.xml_root, search)),
        **_joint_arrays(chain, source),
    )


def load_robot(
    urdf_path: str | Path,
    *,
    tip_link: str | None = None,
    T_world_base: ArrayLike | None = None,
    search: MeshSearch | None = None,
) -> Robot:
    """Read a serial-chain URDF from its root link to ``tip_link``.

    Args:
        urdf_path: the URDF file.
        tip_link: the flange frame the tool is mounted on (default: ``tool0`` where it
            exists, else the end of the chain).
        T_world_base: where the root link stands in the world (default: the origin).
        search: where its mesh URIs may point (default: from the URDF's folder, anywhere
            on this machine: a file named by the caller, not by a request).

    Raises:
        RobotModelError: naming the joint, link or mesh that cannot serve.
    """
    p = Path(urdf_path).resolve()
    try:
        st = p.stat()
    except OSError as e:
        raise RobotModelError(f"{p}: cannot read: {e.strerror or e}") from None
    robot = _load(str(p), (st.st_mtime_ns, st.st_size), tip_link, search)
    return robot if T_world_base is None else robot.with_base_pose(T_world_base)


# ---------------------------------------------------------------------------------------
# staging: a robot from a scene's folder or from a request, copied into the robot cache


def _mesh_elements(root) -> list[tuple[str, Any]]:
    """``(link name, <mesh> element)`` of every visual and collision mesh."""
    out = []
    for link in root.iter("link"):
        for mesh in link.iter("mesh"):
            out.append((link.get("name", "?"), mesh))
    return out


def _staged_urdf(root, search: MeshSearch, source: str) -> bytes:
    """The URDF with every mesh URI replaced by the absolute path it resolves to (a
    missing visual mesh by the link's collision geometry: :mod:`ff3d.kinematics.visuals`)."""
    from lxml import etree

    fall_back_to_collision(root, search)
    for link, mesh in _mesh_elements(root):
        uri = mesh.get("filename") or ""
        try:
            mesh.set("filename", str(resolve_mesh_uri(uri, search)))
        except DataPathError as e:
            raise _mesh_uri_error(link, uri, e, source) from None
    return bytes(etree.tostring(root, xml_declaration=True, encoding="utf-8"))


def stage_urdf_file(path: Path, search: MeshSearch) -> str:
    """Stage the URDF file ``path`` (its meshes resolved by ``search``, which keeps them
    inside the allowed folders) and return its reference (``@<digest>``)."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise RobotModelError(f"{path}: cannot read: {e.strerror or e}") from None
    root = parse_urdf_xml(data, str(path))
    return stage_robot(_staged_urdf(root, search, str(path)))


#: The name of the URDF written beside an inline robot's files to check it.
STAGED_CHECK = "ff3d-check"
#: Limits of a robot sent inline (the URDF and its files, decoded).
MAX_INLINE_FILES = 256
MAX_INLINE_BYTES = 64 * 2**20


def stage_inline_robot(
    urdf_text: str, urdf_path: str, files: Mapping[str, bytes], source: str
) -> str:
    """Stage a robot sent as data: the URDF's text, where it sits among ``files``
    (relative names -> bytes: its meshes), read nowhere but there. Returns its reference.

    Raises:
        RobotModelError: too many or too large files, a bad name, a bad URDF, a mesh URI
            that names no file of the upload.
    """
    if len(files) > MAX_INLINE_FILES:
        raise RobotModelError(f"{source}: {len(files)} files; at most {MAX_INLINE_FILES}")
    total = len(urdf_text.encode()) + sum(len(v) for v in files.values())
    if total > MAX_INLINE_BYTES:
        raise RobotModelError(
            f"{source}: the robot's files hold {total / 2**20:.1f} MiB; at most {MAX_INLINE_BYTES // 2**20} MiB"
        )
    root = parse_urdf_xml(urdf_text.encode(), source)
    try:
        where = checked_relative(urdf_path)
        _check_inline_robot(root, where, {checked_relative(n): v for n, v in files.items()}, source)
        folder = stage_files(files)
    except DataPathError as e:
        raise RobotModelError(f"{source}: {e}") from None
    search = MeshSearch((folder / where).parent, folder)
    return stage_robot(_staged_urdf(root, search, source))


def _check_inline_robot(root: Any, where: str, files: Mapping[str, bytes], source: str) -> None:
    """The inline robot loaded from a temporary copy of its files, before anything is
    staged: a robot refused (a mesh it does not send, a mesh that is no mesh, no 6-axis
    arm) leaves nothing in the robot cache, and its message shows no server folder."""
    import copy
    import tempfile

    with tempfile.TemporaryDirectory(prefix="ff3d-robot-") as tmp:
        folder = Path(tmp).resolve()
        for name, data in files.items():
            try:
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(data)
            except OSError:  # "a" and "a/b": a name that is a file and a folder
                raise RobotModelError(
                    f"{source}: file {name!r}: its name clashes with another's"
                ) from None
        try:
            search = MeshSearch((folder / where).parent, folder)
            urdf = folder / f".{STAGED_CHECK}.urdf"
            urdf.write_bytes(_staged_urdf(copy.deepcopy(root), search, source))
            load_robot(urdf)
        except RobotModelError as e:
            said = str(e).replace(f"{urdf}: ", "").replace(str(folder), "the robot's files")
            raise RobotModelError(
                said if said.startswith(source) else f"{source}: {said}"
            ) from None


# ---------------------------------------------------------------------------------------
# an upload: a .zip of a package, or a .urdf and its mesh files


@dataclass(frozen=True)
class UploadedRobot:
    """A robot put together from uploaded files.

    Attributes:
        name: the URDF's robot name.
        urdf_text: the URDF.
        urdf_path: where it sits among ``files``.
        files: its mesh files by their path in the package.
        missing: the collision mesh URIs no uploaded file provides yet (file names to
            upload: planning needs them).
        missing_visuals: the visual mesh URIs no uploaded file provides (a trimmed
            package: those links are drawn with their collision geometry).
    """

    name: str
    urdf_text: str
    urdf_path: str
    files: dict[str, bytes]
    missing: tuple[str, ...]
    missing_visuals: tuple[str, ...] = ()


def _unzip(name: str, data: bytes, budget: list[int]) -> dict[str, bytes]:
    """A zip's files (no folders, no ``__MACOSX``), each name checked, within the byte
    and file budget ``[files, bytes]`` (a zip bomb stops at the budget)."""
    import zipfile

    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise RobotModelError(f"{name}: not a zip file") from None
    out: dict[str, bytes] = {}
    for info in archive.infolist():
        if info.is_dir() or info.filename.startswith("__MACOSX/"):
            continue
        try:
            path = checked_relative(info.filename)
        except DataPathError as e:
            raise RobotModelError(f"{name}: {e}") from None
        budget[0] -= 1
        if budget[0] < 0:
            raise RobotModelError(f"{name}: more than {MAX_INLINE_FILES} files")
        with archive.open(info) as f:
            content = f.read(budget[1] + 1)
        budget[1] -= len(content)
        if budget[1] < 0:
            raise RobotModelError(f"{name}: more than {MAX_INLINE_BYTES // 2**20} MiB unpacked")
        out[path] = content
    return out


def _placed(uri: str, urdf_path: str, loose: dict[str, bytes], files: dict[str, bytes]) -> bool:
    """Whether ``uri`` names a file of the package; a loose upload of that file name is
    put where the URI looks for it (``package://NAME/REST`` at REST, a relative name
    beside the URDF)."""
    top = Path(urdf_path).parent
    if uri.startswith("package://"):
        rest = uri.removeprefix("package://").partition("/")[2]
        candidates = [(d / rest).as_posix() for d in [top, *top.parents]]
        target = rest
    else:
        target = os.path.normpath((top / uri.removeprefix("file://")).as_posix())
        candidates = [target]
    if any(c in files for c in candidates):
        return True
    base = uri.rsplit("/", 1)[-1]
    if base in loose and not target.startswith(".."):
        files[target] = loose[base]
        return True
    return False


def robot_from_upload(uploaded: Mapping[str, bytes]) -> UploadedRobot:
    """The robot in uploaded files (name -> bytes): a ``.zip`` of the package folder, or
    the ``.urdf`` and its mesh files uploaded one by one (then each mesh goes where the
    URDF looks for it). ``missing`` says which collision meshes are still to come; a
    visual mesh is never waited for (``missing_visuals``: drawn with the collision geometry).

    Raises:
        RobotModelError: no URDF or several, a bad zip, too many or too large files.
    """
    budget = [MAX_INLINE_FILES, MAX_INLINE_BYTES]
    packaged: dict[str, bytes] = {}
    loose: dict[str, bytes] = {}
    for name, data in uploaded.items():
        if name.lower().endswith(".zip"):
            packaged.update(_unzip(name, data, budget))
        else:
            loose[Path(name).name] = data
    urdfs = sorted(n for n in [*packaged, *loose] if n.lower().endswith(".urdf"))
    if not urdfs:
        xacro = [n for n in [*packaged, *loose] if n.lower().endswith(".xacro")]
        hint = " (convert the .xacro first: xacro robot.urdf.xacro > robot.urdf)" if xacro else ""
        raise RobotModelError(f"no .urdf file in the upload{hint}")
    if len(urdfs) > 1:
        raise RobotModelError(
            f"several .urdf files in the upload ({', '.join(urdfs)}); one robot at a time"
        )
    where = urdfs[0]
    text_bytes = packaged.pop(where) if where in packaged else loose.pop(where)
    try:
        text = text_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise RobotModelError(f"{where}: not a text file (UTF-8)") from None
    root = parse_urdf_xml(text_bytes, where)
    uris = sorted({m.get("filename") or "" for _, m in _mesh_elements(root)})
    if where in loose or not packaged:  # loose: below as many folders as "../" climbs
        depth = max([u.count("../") for u in uris if not u.startswith("package://")] + [0])
        where = "/".join(["urdf"] * depth + [where])
    files = dict(packaged)
    absent = [u for u in uris if not _placed(u, where, loose, files)]
    needed = {m.get("filename") or "" for m in root.iter("mesh") if _in_collision(m)}
    missing = tuple(u for u in absent if u in needed)
    visuals = tuple(u for u in absent if u not in needed)
    return UploadedRobot(root.get("name", "robot"), text, where, files, missing, visuals)


def _in_collision(element: Any) -> bool:
    """Whether an XML element lies inside a ``<collision>``."""
    return any(a.tag == "collision" for a in element.iterancestors())
