"""A URDF's links and joints read from its XML as yourdfpy reads them, without yourdfpy.

yourdfpy imports trimesh (with networkx and scipy's sparse matrices: a third of a second
of a command's start) although ff3d asks it for no mesh. What ff3d uses of its model
(the robot's name; each link's name and collision geometry; each joint's name, type,
parent, child, origin, axis, limits and mimic) is read here with yourdfpy's own
conversions, the origins made by the same matrix arithmetic as trimesh's
``compose_matrix`` (so equal to its bit for bit: the tests compare every shipped robot).
Everything else yourdfpy converts (inertias, masses, colours, calibrations, safety
limits) is converted too and thrown away, so a URDF it cannot read fails here as well:
:func:`read_tree` then raises and the caller lets yourdfpy say why.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ff3d.errors import RobotModelError
from ff3d.geometry.transforms import FloatArray

#: A URDF larger than this is refused (a real one is well under 1 MiB without meshes).
MAX_URDF_BYTES = 8 * 2**20


@dataclass
class Shape:
    """``<box size>``, ``<cylinder radius length>``, ``<sphere radius>``, ``<mesh filename
    scale>``: the attributes yourdfpy's ``Box``, ``Cylinder``, ``Sphere`` and ``Mesh``
    hold (sizes in m)."""

    size: Any = None
    radius: float | None = None
    length: float | None = None
    filename: str | None = None
    scale: Any = None


@dataclass
class Geometry:
    """One of ``box``, ``cylinder``, ``sphere``, ``mesh`` is set (yourdfpy's ``Geometry``)."""

    box: Shape | None = None
    cylinder: Shape | None = None
    sphere: Shape | None = None
    mesh: Shape | None = None


@dataclass
class Collision:
    geometry: Geometry
    origin: FloatArray | None  # (4, 4) in the link's frame, or None


@dataclass
class Link:
    name: str
    collisions: list[Collision] = field(default_factory=list)


@dataclass
class Limit:
    effort: float | None
    velocity: float | None
    lower: float | None
    upper: float | None


@dataclass
class Mimic:
    joint: str | None
    multiplier: float | None
    offset: float | None


@dataclass
class Joint:
    name: str
    type: str | None
    parent: str
    child: str
    origin: FloatArray | None  # (4, 4) in the parent link's frame, or None
    axis: FloatArray  # (3,)
    limit: Limit | None
    mimic: Mimic | None


@dataclass
class RobotTree:
    """yourdfpy's ``URDF.robot`` as ff3d reads it."""

    name: str
    links: list[Link]
    joints: list[Joint]


@dataclass
class UrdfTree:
    """What :func:`ff3d.kinematics.robot.load_robot` reads of yourdfpy's ``URDF``: its
    ``robot`` and the XML root."""

    robot: RobotTree
    xml_root: Any


def _float(s: Any) -> float | None:
    return float(s) if s is not None else None


def _euler_sxyz(ai: Any, aj: Any, ak: Any) -> FloatArray:
    """trimesh's ``euler_matrix(ai, aj, ak, "sxyz")``: static axes x, y, z (rad)."""
    si, sj, sk = np.sin(ai), np.sin(aj), np.sin(ak)
    ci, cj, ck = np.cos(ai), np.cos(aj), np.cos(ak)
    cc, cs = ci * ck, ci * sk
    sc, ss = si * ck, si * sk
    M = np.eye(4)
    M[0, 0] = cj * ck
    M[0, 1] = sj * sc - cs
    M[0, 2] = sj * cc + ss
    M[1, 0] = cj * sk
    M[1, 1] = sj * ss + cc
    M[1, 2] = sj * cs - sc
    M[2, 0] = -sj
    M[2, 1] = cj * si
    M[2, 2] = cj * ci
    return M


def _origin(el: Any) -> FloatArray | None:
    """yourdfpy's origin: trimesh's ``compose_matrix(translate=xyz, angles=rpy)``."""
    if el is None:
        return None
    translate = np.array(list(map(float, el.get("xyz", default="0 0 0").split())))
    angles = np.array(list(map(float, el.get("rpy", default="0 0 0").split())))
    M = np.identity(4)
    T = np.identity(4)
    T[:3, 3] = translate[:3]
    M = np.dot(M, T)
    M = np.dot(M, _euler_sxyz(angles[0], angles[1], angles[2]))
    M /= M[3, 3]
    return M


def _children(el: Any) -> list[Any]:
    """The child elements yourdfpy sees (it strips comments first)."""
    from lxml import etree

    return [c for c in el if c.tag is not etree.Comment]


def _scale(el: Any) -> Any:
    if "scale" not in el.attrib:
        return None
    s = el.get("scale").replace(",", " ").split()
    if len(s) == 0:
        return None
    return float(s[0]) if len(s) == 1 else np.array(list(map(float, s)))


def _geometry(el: Any) -> Geometry:
    shape = _children(el)[0]  # a <geometry> without a shape raises, as in yourdfpy
    g = Geometry()
    if shape.tag == "box":
        g.box = Shape(
            size=np.array(shape.attrib["size"].replace(",", " ").split(), dtype=np.float64)
        )
    elif shape.tag == "cylinder":
        g.cylinder = Shape(
            radius=float(shape.attrib["radius"]), length=float(shape.attrib["length"])
        )
    elif shape.tag == "sphere":
        g.sphere = Shape(radius=float(shape.attrib["radius"]))
    elif shape.tag == "mesh":
        g.mesh = Shape(filename=shape.get("filename"), scale=_scale(shape))
    else:
        raise ValueError(f"Unknown tag: {shape.tag}")
    return g


def _material(el: Any) -> None:
    if el is not None and el.find("color") is not None:
        np.array(list(map(float, el.find("color").get("rgba", default="1 1 1 1").split())))


def _link(el: Any) -> Link:
    link = Link(name=el.attrib["name"])
    inertial = el.find("inertial")
    if inertial is not None:  # converted as yourdfpy does, then dropped
        _origin(inertial.find("origin"))
        x = inertial.find("inertia")
        if x is not None:
            keys = ("ixx", "ixy", "ixz", "ixy", "iyy", "iyz", "ixz", "iyz", "izz")
            np.array(
                [x.get(k, default=1.0 if k[1] == k[2] else 0.0) for k in keys], dtype=np.float64
            )
        if inertial.find("mass") is not None:
            _float(inertial.find("mass").get("value", default=0.0))
    for v in el.findall("visual"):
        _geometry(v.find("geometry"))
        _origin(v.find("origin"))
        _material(v.find("material"))
    for c in el.findall("collision"):
        link.collisions.append(Collision(_geometry(c.find("geometry")), _origin(c.find("origin"))))
    return link


def _joint(el: Any) -> Joint:
    name = el.attrib["name"]
    kind = el.get("type", default=None)
    parent = el.find("parent").get("link")
    child = el.find("child").get("link")
    origin = _origin(el.find("origin"))
    a = el.find("axis")
    axis = (
        np.array([1.0, 0, 0])
        if a is None
        else np.array(list(map(float, a.get("xyz", "1 0 0").split())))
    )
    lim = el.find("limit")
    limit = None if lim is None else Limit(
        *(_float(lim.get(k, default=None)) for k in ("effort", "velocity", "lower", "upper"))
    )  # fmt: skip
    m = el.find("mimic")
    mimic = None if m is None else Mimic(
        m.get("joint"), _float(m.get("multiplier", 1.0)), _float(m.get("offset", 0.0))
    )  # fmt: skip
    for tag, keys in (
        ("calibration", ("rising", "falling")),
        ("safety_controller", ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity")),
    ):
        found = el.find(tag)
        if found is not None:
            for k in keys:
                _float(found.get(k))
    return Joint(name, kind, parent, child, origin, axis, limit, mimic)


def read_tree(root: Any) -> UrdfTree:
    """The links and joints of a URDF's XML root (``<robot>``, parsed safely) as yourdfpy
    reads them.

    Raises:
        Exception: whatever yourdfpy would raise (a missing attribute, a number that is
            none), or that this reading cannot follow: the caller asks yourdfpy then.
    """
    robot = RobotTree(name=root.attrib["name"], links=[], joints=[])
    for el in root.findall("link"):
        robot.links.append(_link(el))
    for el in root.findall("joint"):
        robot.joints.append(_joint(el))
    for el in root.findall("material"):
        _material(el)
    return UrdfTree(robot=robot, xml_root=root)


def parse_urdf_xml(data: bytes, source: str) -> Any:
    """The URDF's XML root element, parsed safely: no DTD or entity (no XML entity
    expansion, no external entity can read a file), no network, bounded size.

    Raises:
        RobotModelError: not a URDF, too large, or a DTD/entity in it.
    """
    from lxml import etree

    if len(data) > MAX_URDF_BYTES:
        raise RobotModelError(
            f"{source}: the URDF is {len(data) / 2**20:.1f} MiB; at most {MAX_URDF_BYTES // 2**20} MiB"
        )
    if re.search(rb"<!(DOCTYPE|ENTITY)", data, re.IGNORECASE):
        raise RobotModelError(f"{source}: a URDF with a DTD or entities is refused")
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        root = etree.fromstring(data, parser=parser)
    except etree.XMLSyntaxError as e:
        raise RobotModelError(f"{source}: not valid XML: {e}") from None
    tree = root.getroottree()
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None or b"<!ENTITY" in data:
        raise RobotModelError(f"{source}: a URDF with a DTD or entities is refused")
    if root.tag != "robot":
        raise RobotModelError(f"{source}: not a URDF (the root element is <{root.tag}>)")
    return root


def read_urdf(path: Path) -> Any:
    """The model of a URDF file (parsed safely): its links and joints (:func:`read_tree`;
    yourdfpy's own model where that fails, to say why, or to read what this cannot) and
    its XML root (the model's ``xml_root``).

    Raises:
        RobotModelError: the file cannot be read, is no URDF, or yourdfpy refuses it.
    """
    try:
        data = path.read_bytes()
    except OSError as e:
        raise RobotModelError(f"{path}: cannot read: {e.strerror or e}") from None
    root = parse_urdf_xml(data, str(path))
    try:
        return read_tree(root)
    except Exception:  # yourdfpy reads it, or says why it cannot
        pass
    import yourdfpy
    from lxml import etree

    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(etree.tostring(root)), load_meshes=False, build_scene_graph=False
        )
    except Exception as e:  # yourdfpy raises a variety of parse errors
        raise RobotModelError(f"{path}: cannot read URDF: {e}") from None
    urdf.xml_root = root
    return urdf
