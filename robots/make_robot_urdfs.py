"""Generate the URDFs of the ABB IRB 4600-60/2.05, the KUKA KR 6 R700 sixx and the UR10e,
and two robot fixtures for the tests.

Each arm is authored from its manufacturer's published data, not copied from any model:

* ABB IRB 4600-60/2.05, an OPW arm: OPW parameters a1 0.175, a2 -0.175, b 0, c1 0.495,
  c2 0.900, c3 0.960, c4 0.135 m (the convention of Brandstötter, Angerer and Hofbaur 2014);
  every axis positive as in ABB's product specification (axis 2 forward, axis 3 and 5
  down); joint limits and maximum speeds from the product specification. Zero pose: upper
  arm vertical, forearm horizontal (in OPW terms an offset of -pi/2 on J3).
* KUKA KR 6 R700 sixx (KR AGILUS), an OPW arm with negative axes and a zero offset: OPW a1
  0.025, a2 -0.035, b 0, c1 0.400, c2 0.315, c3 0.365, c4 0.080 m, offsets
  [0, -pi/2, 0, 0, 0, 0], signs [-1, 1, 1, -1, 1, -1]; KUKA's axis directions (A1, A4 and A6
  turn about -z, -x, -x) and ROS-Industrial's frame layout (J1's frame at the height of J2,
  upper arm and forearm both horizontal at zero); limits and speeds from KUKA's data sheet.
* Universal Robots UR10e, not OPW (offset wrist): UR's DH parameters d1 0.1807, a2 -0.6127,
  a3 -0.57155, d4 0.17415, d5 0.11985, d6 0.11655 m, written as a chain the way UR's own
  description does (base_link, base_link_inertia turned by pi about z: UR's base frame has
  x backwards, then shoulder_link ... wrist_3_link, flange, tool0); every joint +-360 deg,
  speeds 120/120/180/180/180/180 deg/s (UR's user manual).

Every URDF has a ``tool0`` link (the flange frame, z out of the flange), limits on every
joint, and visual and collision geometry as primitives (cylinders and boxes) sized to the
real link proportions: joint housings are cylinders coaxial with their joint, arms are
boxes or tubes. The inertias are those of each link's main primitive with plausible masses
(the planner is kinematic and does not use them).

The fixtures (``tests/data/robots/``): ``kr6r700sixx_support/`` is the KUKA laid out as a
ROS package (``urdf/kr6r700sixx.urdf`` and STL meshes in ``meshes/``, referenced as
``package://kr6r700sixx_support/meshes/...``, made from the same primitives with trimesh);
``abb_irb4600_j6_offset/`` is the ABB with J6's axis moved 5 mm sideways off the wrist
centre, an almost-OPW arm that must be recognised as not OPW; ``abb_irb4600_j6_offset_20mm/``
the same with 20 mm (an arm the numeric IK plans for, whose wrist and flange need fields of
their own).

The data types and the URDF writer are those of ``robots/urdf_writer.py`` (shared with
``make_denso_urdf.py``); this script describes the arms and meshes the fixture.

Run ``python robots/make_robot_urdfs.py`` (from a checkout) to rewrite every file; the test
suite checks that the committed files equal this script's output.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # loaded by file path (the tests), not run as a script
    sys.path.append(str(HERE))

from urdf_writer import (  # noqa: E402 - found through the path set just above
    MM,
    NX,
    NZ,
    PI,
    X_CYL,
    Y_CYL,
    Arm,
    Link,
    Shape,
    Style,
    X,
    Y,
    Z,
    fixed,
    render_urdf,
    rev,
)

FIXTURES = HERE.parent / "tests" / "data" / "robots"
STYLE = Style("robots/make_robot_urdfs.py")


# ---------------------------------------------------------------------------------------
# ABB IRB 4600-60/2.05
# ---------------------------------------------------------------------------------------

ABB_OPW = {"a1": 0.175, "a2": -0.175, "b": 0.0, "c1": 0.495, "c2": 0.900, "c3": 0.960, "c4": 0.135}


def abb_irb4600(j6_lateral_offset: float = 0.0) -> Arm:
    """The IRB 4600-60/2.05; ``j6_lateral_offset`` (m, along y) makes the non-OPW fixture."""
    p = ABB_OPW
    a1, a2, c1, c2, c3, c4 = p["a1"], p["a2"], p["c1"], p["c2"], p["c3"], p["c4"]
    links = (
        Link(
            "base_link",
            120.0,
            (
                Shape("cylinder", (0.28, 0.22), (0.0, 0.0, 0.11)),
                Shape("box", (0.70, 0.60, 0.05), (0.0, 0.0, 0.025), material="dark"),
            ),
        ),
        Link(
            "link_1",
            110.0,
            (
                Shape("cylinder", (0.27, 0.12), (0.0, 0.0, 0.28)),
                Shape("box", (0.44, 0.50, 0.26), (0.10, 0.0, 0.45)),
            ),
        ),
        Link(
            "link_2",
            70.0,
            (
                Shape("box", (0.24, 0.20, c2), (0.0, 0.0, c2 / 2)),
                Shape("cylinder", (0.18, 0.40), (0.0, 0.0, 0.0), Y_CYL, "dark"),
                Shape("cylinder", (0.15, 0.34), (0.0, 0.0, c2), Y_CYL, "dark"),
            ),
        ),
        Link(
            "link_3",
            70.0,
            # the housing over J3 with the axis 4 motor behind it
            (Shape("box", (0.65, 0.34, 0.42), (-0.075, 0.0, 0.09)),),
        ),
        Link(
            "link_4",
            35.0,
            (
                Shape("cylinder", (0.11, 0.57), (0.535, 0.0, 0.0), X_CYL),
                Shape("box", (0.28, 0.30, 0.22), (0.92, 0.0, 0.0)),  # the wrist fork
            ),
        ),
        Link(
            "link_5",
            15.0,
            (
                Shape("cylinder", (0.10, 0.24), (0.0, 0.0, 0.0), Y_CYL, "dark"),
                Shape("cylinder", (0.09, 0.115), (0.0575, 0.0, 0.0), X_CYL),
            ),
        ),
        Link("link_6", 2.0, (Shape("cylinder", (0.08, 0.02), (-0.01, 0.0, 0.0), X_CYL, "dark"),)),
        Link("tool0"),
    )
    joints = (
        rev("joint_1", "base_link", "link_1", (0.0, 0.0, 0.0), Z, -180, 180, 175, 4500),
        rev("joint_2", "link_1", "link_2", (a1, 0.0, c1), Y, -90, 150, 175, 6000),
        rev("joint_3", "link_2", "link_3", (0.0, 0.0, c2), Y, -180, 75, 175, 3000),
        rev("joint_4", "link_3", "link_4", (0.0, 0.0, -a2), X, -400, 400, 250, 500),
        rev("joint_5", "link_4", "link_5", (c3, 0.0, 0.0), Y, -125, 120, 250, 500),
        rev("joint_6", "link_5", "link_6", (c4, j6_lateral_offset, 0.0), X, -400, 400, 360, 300),
        fixed("joint_6-tool0", "link_6", "tool0", rpy=(0.0, PI / 2, 0.0)),
    )
    about = (
        "ABB IRB 4600-60/2.05 (60 kg, 2.05 m reach), authored from ABB's published data:",
        "  OPW parameters a1 0.175, a2 -0.175, b 0, c1 0.495, c2 0.900, c3 0.960, c4 0.135 m",
        "  (Brandstoetter, Angerer, Hofbaur 2014); OPW signs all +1, offsets [0, 0, -pi/2, 0, 0, 0].",
        "  Zero pose: upper arm vertical, forearm horizontal along +x. Joint points at zero (mm):",
        "  J1 (0,0,0) axis z; J2 (175,0,495) y; J3 (175,0,1395) y; J4 (175,0,1570) x;",
        "  J5 (1135,0,1570) y; J6 (1270,0,1570) x. Every axis positive as ABB defines it",
        "  (axis 2 tilts forward, axes 3 and 5 tilt down).",
        "  Limits and maximum speeds: ABB product specification IRB 4600 (axis 1 +-180 175 deg/s,",
        "  2 -90..150 175, 3 -180..75 175, 4 +-400 250, 5 -125..120 250, 6 +-400 360).",
        "  Efforts are nominal; geometry: primitives sized to the real links; masses plausible.",
    )
    if j6_lateral_offset:
        about = (
            f"TEST FIXTURE, not a real arm: J6's axis is moved {j6_lateral_offset * 1e3:g} mm "
            "along y,",
            "off the wrist centre (J4, J5 and J6 no longer meet in one point): an almost-OPW",
            "arm that must be recognised as not OPW. Everything else is the arm below.",
            *about,
        )
    return Arm(
        fixture_name(j6_lateral_offset),
        about,
        links,
        joints,
        {"body": "0.93 0.93 0.91 1", "dark": "0.3 0.31 0.33 1"},
    )


def fixture_name(j6_lateral_offset: float) -> str:
    """The ABB's name, or its fixture's: ``abb_irb4600_j6_offset`` (5 mm) and
    ``abb_irb4600_j6_offset_20mm``."""
    if not j6_lateral_offset:
        return "abb_irb4600_60_205"
    mm = round(j6_lateral_offset * 1e3)
    return "abb_irb4600_j6_offset" + ("" if mm == 5 else f"_{mm}mm")


# ---------------------------------------------------------------------------------------
# KUKA KR 6 R700 sixx
# ---------------------------------------------------------------------------------------

KUKA_OPW = {"a1": 0.025, "a2": -0.035, "b": 0.0, "c1": 0.400, "c2": 0.315, "c3": 0.365, "c4": 0.080}
KUKA_OPW_OFFSETS = (0.0, -PI / 2, 0.0, 0.0, 0.0, 0.0)
KUKA_OPW_SIGNS = (-1, 1, 1, -1, 1, -1)


def kuka_kr6r700sixx() -> Arm:
    p = KUKA_OPW
    a1, a2, c1, c2, c3, c4 = p["a1"], p["a2"], p["c1"], p["c2"], p["c3"], p["c4"]
    links = (
        Link(
            "base_link",
            12.0,
            (
                Shape("cylinder", (0.095, 0.20), (0.0, 0.0, 0.10), material="dark"),
                Shape("box", (0.22, 0.22, 0.03), (0.0, 0.0, 0.015), material="dark"),
            ),
        ),
        Link(
            "link_1",
            12.0,
            (
                # the rotating column (link_1's frame is at the height of J2)
                Shape("cylinder", (0.09, 0.15), (0.0, 0.0, -0.125)),
                Shape("box", (0.18, 0.20, 0.14), (0.01, 0.0, -0.02)),
            ),
        ),
        Link(
            "link_2",
            10.0,
            (
                Shape("box", (c2, 0.10, 0.09), (c2 / 2, 0.0, 0.0)),
                Shape("cylinder", (0.07, 0.16), (0.0, 0.0, 0.0), Y_CYL),
                Shape("cylinder", (0.06, 0.14), (c2, 0.0, 0.0), Y_CYL),
            ),
        ),
        Link("link_3", 7.0, (Shape("box", (0.20, 0.13, 0.15), (0.0, 0.0, 0.015)),)),
        Link(
            "link_4",
            4.0,
            (
                Shape("cylinder", (0.045, 0.20), (0.20, 0.0, 0.0), X_CYL),
                Shape("box", (0.10, 0.11, 0.08), (0.33, 0.0, 0.0)),  # the wrist fork
            ),
        ),
        Link(
            "link_5",
            2.5,
            (
                Shape("cylinder", (0.04, 0.09), (0.0, 0.0, 0.0), Y_CYL),
                Shape("cylinder", (0.035, 0.07), (0.035, 0.0, 0.0), X_CYL),
            ),
        ),
        Link("link_6", 0.5, (Shape("cylinder", (0.02, 0.01), (-0.005, 0.0, 0.0), X_CYL, "dark"),)),
        Link("tool0"),
    )
    joints = (
        rev("joint_a1", "base_link", "link_1", (0.0, 0.0, c1), NZ, -170, 170, 360, 150),
        rev("joint_a2", "link_1", "link_2", (a1, 0.0, 0.0), Y, -190, 45, 300, 150),
        rev("joint_a3", "link_2", "link_3", (c2, 0.0, 0.0), Y, -120, 156, 360, 70),
        rev("joint_a4", "link_3", "link_4", (0.0, 0.0, -a2), NX, -185, 185, 381, 25),
        rev("joint_a5", "link_4", "link_5", (c3, 0.0, 0.0), Y, -120, 120, 388, 25),
        rev("joint_a6", "link_5", "link_6", (c4, 0.0, 0.0), NX, -350, 350, 615, 15),
        fixed("joint_a6-tool0", "link_6", "tool0", rpy=(0.0, PI / 2, 0.0)),
    )
    about = (
        "KUKA KR 6 R700 sixx (KR AGILUS, 706.7 mm reach), authored from KUKA's data:",
        "  OPW parameters a1 0.025, a2 -0.035, b 0, c1 0.400, c2 0.315, c3 0.365, c4 0.080 m,",
        "  OPW offsets [0, -pi/2, 0, 0, 0, 0], signs [-1, 1, 1, -1, 1, -1]. Frames as ROS-Industrial",
        "  lays out the KR AGILUS: J1's frame at the height of J2; zero pose with the upper arm and",
        "  the forearm horizontal along +x; A1, A4 and A6 turn about -z, -x and -x (KUKA's",
        "  directions). Joint points at zero (mm): J1 (0,0,400) axis -z; J2 (25,0,400) y;",
        "  J3 (340,0,400) y; J4 (340,0,435) -x; J5 (705,0,435) y; J6 (785,0,435) -x.",
        "  Limits and speeds: KUKA KR AGILUS sixx data sheet (A1 +-170 360 deg/s, A2 -190..45 300,",
        "  A3 -120..156 360, A4 +-185 381, A5 +-120 388, A6 +-350 615).",
        "  Efforts are nominal; geometry: primitives sized to the real links; masses plausible.",
    )
    return Arm(
        "kuka_kr6r700sixx",
        about,
        links,
        joints,
        {"body": "0.97 0.45 0 1", "dark": "0.2 0.2 0.2 1"},
    )


# ---------------------------------------------------------------------------------------
# Universal Robots UR10e
# ---------------------------------------------------------------------------------------

UR10E_DH = {
    "d1": 0.1807,
    "a2": -0.6127,
    "a3": -0.57155,
    "d4": 0.17415,
    "d5": 0.11985,
    "d6": 0.11655,
}
#: where the tubes run along their joint axes (UR's own description: upper arm and forearm)
UR10E_SHOULDER_OFFSET = 0.176
UR10E_ELBOW_OFFSET = 0.0393


def ur10e() -> Arm:
    p = UR10E_DH
    d1, a2, a3, d4, d5, d6 = p["d1"], p["a2"], p["a3"], p["d4"], p["d5"], p["d6"]
    so, eo = UR10E_SHOULDER_OFFSET, UR10E_ELBOW_OFFSET
    r_big, r_elbow, r_wrist = 0.0755, 0.0625, 0.047
    j4_lo, j4_hi = eo - 0.05 - d4, 0.048  # J4's housing, from the forearm tube past J5's axis
    links = (
        Link("base_link"),
        Link("base_link_inertia", 4.0, (Shape("cylinder", (0.095, 0.09), (0.0, 0.0, 0.045)),)),
        Link(
            "shoulder_link",
            7.369,
            # J1's housing (J2's axis is -y of this frame)
            (Shape("cylinder", (r_big, 0.17), (0.0, 0.0, -0.01)),),
        ),
        Link(
            "upper_arm_link",
            13.051,
            (
                Shape("cylinder", (0.06, -a2), (a2 / 2, 0.0, so), X_CYL),
                # J2's housing beside J1's, coaxial with J2 (this frame's z)
                Shape("cylinder", (r_big, 0.175), (0.0, 0.0, 0.1475), material="dark"),
                # the elbow housing, coaxial with J3, spanning both tubes
                Shape("cylinder", (r_elbow, 0.261), (a2, 0.0, 0.1055), material="dark"),
            ),
        ),
        Link(
            "forearm_link",
            3.989,
            (
                Shape("cylinder", (0.045, -a3), (a3 / 2, 0.0, eo), X_CYL),
                # J4's housing, coaxial with J4
                Shape(
                    "cylinder",
                    (r_wrist, j4_hi - j4_lo),
                    (a3, 0.0, d4 + (j4_lo + j4_hi) / 2),
                    material="dark",
                ),
            ),
        ),
        Link(
            "wrist_1_link",
            2.1,
            # J5's housing along J5's axis (-y of this frame), past J6's axis
            (Shape("cylinder", (r_wrist, 0.137), (0.0, -0.0985, 0.0), Y_CYL, "dark"),),
        ),
        Link(
            "wrist_2_link",
            1.98,
            # J6's housing along J6's axis (+y of this frame) up to the flange
            (Shape("cylinder", (r_wrist, 0.1465), (0.0, 0.02825, 0.0), Y_CYL, "dark"),),
        ),
        Link("wrist_3_link", 0.615, (Shape("cylinder", (0.045, 0.015), (0.0, 0.0, -0.0075)),)),
        Link("flange"),
        Link("tool0"),
    )
    joints = (
        fixed("base_link-base_link_inertia", "base_link", "base_link_inertia", rpy=(0, 0, PI)),
        rev(
            "shoulder_pan_joint",
            "base_link_inertia",
            "shoulder_link",
            (0, 0, d1),
            Z,
            -360,
            360,
            120,
            330,
        ),
        rev(
            "shoulder_lift_joint",
            "shoulder_link",
            "upper_arm_link",
            (0.0, 0.0, 0.0),
            Z,
            -360,
            360,
            120,
            330,
            rpy=(PI / 2, 0.0, 0.0),
        ),
        rev("elbow_joint", "upper_arm_link", "forearm_link", (a2, 0, 0), Z, -360, 360, 180, 150),
        rev("wrist_1_joint", "forearm_link", "wrist_1_link", (a3, 0, d4), Z, -360, 360, 180, 56),
        rev(
            "wrist_2_joint",
            "wrist_1_link",
            "wrist_2_link",
            (0.0, -d5, 0.0),
            Z,
            -360,
            360,
            180,
            56,
            rpy=(PI / 2, 0.0, 0.0),
        ),
        rev(
            "wrist_3_joint",
            "wrist_2_link",
            "wrist_3_link",
            (0.0, d6, 0.0),
            Z,
            -360,
            360,
            180,
            56,
            rpy=(-PI / 2, 0.0, 0.0),
        ),
        fixed("wrist_3-flange", "wrist_3_link", "flange", rpy=(0.0, -PI / 2, -PI / 2)),
        fixed("flange-tool0", "flange", "tool0", rpy=(PI / 2, 0.0, PI / 2)),
    )
    about = (
        "Universal Robots UR10e (1300 mm reach), authored from UR's published data:",
        "  DH (UR's convention, alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]): d1 0.1807, a2 -0.6127,",
        "  a3 -0.57155, d4 0.17415, d5 0.11985, d6 0.11655 m. Not OPW (offset wrist).",
        "  The chain as UR's own description writes it: base_link (x forward), base_link_inertia",
        "  (UR's base frame: base_link turned by pi about z), one link per DH joint with z along",
        "  its axis, flange (x out of the flange) and tool0 (z out of the flange, = DH frame 6).",
        "  Limits: +-360 deg on every joint (UR's user manual; ROS descriptions halve the elbow's",
        "  to +-180 for sampling planners). Speeds 120/120/180/180/180/180 deg/s; efforts UR's",
        "  maximum joint torques 330/330/150/56/56/56 N m; masses UR's. Geometry: cylinders",
        "  (housings coaxial with their joints, the tubes where UR's description puts them:",
        "  upper arm 176 mm and forearm 39.3 mm along the joint axes from the DH plane).",
    )
    return Arm(
        "ur10e",
        about,
        links,
        joints,
        {"body": "0.78 0.8 0.82 1", "dark": "0.33 0.52 0.68 1"},
    )


# ---------------------------------------------------------------------------------------
# meshes (the ROS-package fixture)
# ---------------------------------------------------------------------------------------

MESH_SECTIONS = 24  # cylinder facets: 4 * 24 = 96 triangles per cylinder


def _pose(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> np.ndarray:
    """The 4x4 transform of a URDF origin (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = xyz
    return T


def link_mesh_stl(link: Link) -> bytes:
    """One binary STL of a link's primitives, in the link frame (vertices rounded to 1 um)."""
    import trimesh

    parts = []
    for s in link.shapes:
        T = _pose(s.xyz, s.rpy)
        if s.kind == "cylinder":
            m = trimesh.creation.cylinder(
                radius=s.size[0], height=s.size[1], sections=MESH_SECTIONS, transform=T
            )
        else:
            m = trimesh.creation.box(extents=s.size, transform=T)
        parts.append(m)
    mesh = trimesh.util.concatenate(parts)
    mesh = trimesh.Trimesh(np.round(mesh.vertices, 6), mesh.faces, process=False)
    return mesh.export(file_type="stl")


ROS_PACKAGE = "kr6r700sixx_support"


def ros_package_fixture() -> dict[str, bytes]:
    """The KUKA laid out as a ROS package: files relative to the fixtures folder."""
    arm = replace(kuka_kr6r700sixx(), name="kr6r700sixx")
    files: dict[str, bytes] = {}

    def uri(link: str) -> str:
        return f"package://{ROS_PACKAGE}/meshes/{link}.stl"

    about = (
        f"TEST FIXTURE: the KUKA arm below laid out as the ROS package {ROS_PACKAGE}, its",
        "geometry as one STL mesh per link (the same primitives, meshed with trimesh).",
    )
    files[f"{ROS_PACKAGE}/urdf/kr6r700sixx.urdf"] = render_urdf(arm, STYLE, uri, about).encode()
    for link in arm.links:
        if link.shapes:
            files[f"{ROS_PACKAGE}/meshes/{link.name}.stl"] = link_mesh_stl(link)
    files[f"{ROS_PACKAGE}/package.xml"] = "\n".join(
        [
            '<?xml version="1.0"?>',
            '<package format="2">',
            f"  <name>{ROS_PACKAGE}</name>",
            "  <version>0.0.0</version>",
            "  <description>Test fixture of ff3d: a KUKA KR 6 R700 sixx as a ROS package "
            "(generated by robots/make_robot_urdfs.py).</description>",
            '  <maintainer email="ff3d@example.invalid">ff3d</maintainer>',
            "  <license>MIT</license>",
            "</package>",
            "",
        ]
    ).encode()
    return files


# ---------------------------------------------------------------------------------------
# outputs
# ---------------------------------------------------------------------------------------

ROBOTS: dict[str, Callable[[], Arm]] = {
    "abb_irb4600_60_205": abb_irb4600,
    "kuka_kr6r700sixx": kuka_kr6r700sixx,
    "ur10e": ur10e,
}


def robot_files() -> dict[str, bytes]:
    """The shipped robots: file contents by path relative to ``robots/``."""
    return {
        f"{name}/{name}.urdf": render_urdf(make(), STYLE).encode() for name, make in ROBOTS.items()
    }


def fixture_files() -> dict[str, bytes]:
    """The test fixtures: file contents by path relative to ``tests/data/robots/``."""
    files = {}
    for mm in (5, 20):
        offset = abb_irb4600(j6_lateral_offset=mm * MM)
        files[f"{offset.name}/{offset.name}.urdf"] = render_urdf(offset, STYLE).encode()
    files.update(ros_package_fixture())
    return files


def main() -> None:
    outputs = [(HERE, robot_files())]
    if (HERE.parent / "tests").is_dir():  # a checkout (an installed copy has no tests/)
        outputs.append((FIXTURES, fixture_files()))
    for root, files in outputs:
        for rel, content in files.items():
            path = root / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(content)
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
