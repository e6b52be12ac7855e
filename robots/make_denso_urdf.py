"""Generate the URDFs of the Denso VS-6556 (the paper's robot) and its sibling VS-6577.

No public URDF of either arm exists; these are authored from the published dimensions
(DENSO's data sheet and four independent public models that agree on the lengths: base to
J2 335 mm, shoulder offset 75 mm, upper arm 270 mm, elbow offset 90 mm, forearm 295 mm,
wrist centre to flange 80 mm; joint limits and nominal speeds from the data sheet). Visual and collision
geometry are primitives (cylinders and boxes) sized to the real link proportions; the
inertias are those of the same primitives with plausible masses (the planner is
kinematic and does not use them).

Run ``python robots/make_denso_urdf.py`` to rewrite both files; the test suite checks
that the committed files equal this script's output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEG = math.pi / 180.0
MM = 1e-3


@dataclass(frozen=True)
class Shape:
    """One primitive: ``kind`` is "cylinder" (size = radius, length) or "box" (size = x, y, z)."""

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    material: str = "ivory"


@dataclass(frozen=True)
class Link:
    name: str
    mass: float  # kg
    shapes: tuple[Shape, ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower_deg: float
    upper_deg: float
    velocity_deg_s: float
    effort: float  # N m, nominal


Y_CYL = (math.pi / 2, 0.0, 0.0)  # a URDF cylinder is along z: roll it onto y


def denso_links(upper_arm: float, forearm: float) -> tuple[Link, ...]:
    """Link geometry of the VS-65xx family for the given upper arm (c2) and forearm (c3)."""
    tube = forearm - 85 * MM  # the forearm tube stops short of the wrist housing
    return (
        Link(
            "base_link",
            8.0,
            (
                Shape("box", (0.26, 0.26, 0.02), (0.0, 0.0, 0.01), material="grey"),
                Shape("cylinder", (0.095, 0.16), (0.0, 0.0, 0.08)),
            ),
        ),
        Link(
            "link1",
            7.0,
            (
                Shape("cylinder", (0.085, 0.14), (0.0, 0.0, 0.23)),
                Shape("cylinder", (0.075, 0.19), (0.075, 0.0, 0.335), Y_CYL, "grey"),
            ),
        ),
        Link(
            "link2",
            6.0,
            (
                Shape("box", (0.10, 0.10, upper_arm), (0.0, 0.0, upper_arm / 2)),
                Shape("cylinder", (0.065, 0.14), (0.0, 0.0, upper_arm), Y_CYL, "grey"),
            ),
        ),
        Link(
            "link3",
            4.0,
            (Shape("box", (0.15, 0.12, 0.12), (-0.045, 0.0, 0.03)),),
        ),
        Link(
            "link4",
            3.0,
            (Shape("cylinder", (0.045, tube - 0.06), (0.0, 0.0, 0.06 + (tube - 0.06) / 2)),),
        ),
        Link(
            "link5",
            1.5,
            (
                Shape("cylinder", (0.042, 0.105), (0.0, 0.0, 0.0), Y_CYL, "grey"),
                Shape("cylinder", (0.034, 0.06), (0.0, 0.0, 0.04)),
            ),
        ),
        Link(
            "link6",
            0.3,
            (Shape("cylinder", (0.032, 0.01), (0.0, 0.0, -0.005), material="grey"),),
        ),
        Link("tool0", 0.0),
    )


def denso_joints(upper_arm: float, forearm: float) -> tuple[Joint, ...]:
    """The published chain; zero pose = arm straight up (DENSO convention)."""
    z, y = (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
    return (
        Joint("joint_1", "base_link", "link1", (0.0, 0.0, 0.0), z, -170, 170, 262.5, 200),
        Joint("joint_2", "link1", "link2", (75 * MM, 0.0, 335 * MM), y, -100, 135, 240, 200),
        Joint("joint_3", "link2", "link3", (0.0, 0.0, upper_arm), y, -119, 166, 300, 100),
        Joint("joint_4", "link3", "link4", (-90 * MM, 0.0, 0.0), z, -190, 190, 300, 30),
        Joint("joint_5", "link4", "link5", (0.0, 0.0, forearm), y, -120, 120, 300, 30),
        Joint("joint_6", "link5", "link6", (0.0, 0.0, 80 * MM), z, -360, 360, 480, 20),
    )


def _f(x: float) -> str:
    s = f"{x:.9f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _v(xs: tuple[float, ...]) -> str:
    return " ".join(_f(x) for x in xs)


def _inertia(shape: Shape, mass: float) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a solid primitive, in its own frame."""
    if shape.kind == "cylinder":
        r, h = shape.size
        ixx = mass * (3 * r * r + h * h) / 12
        return ixx, ixx, mass * r * r / 2
    x, yy, zz = shape.size
    return (
        mass * (yy * yy + zz * zz) / 12,
        mass * (x * x + zz * zz) / 12,
        mass * (x * x + yy * yy) / 12,
    )


def _geometry(shape: Shape) -> str:
    if shape.kind == "cylinder":
        return f'<cylinder radius="{_f(shape.size[0])}" length="{_f(shape.size[1])}"/>'
    return f'<box size="{_v(shape.size)}"/>'


def render_urdf(name: str, upper_arm: float, forearm: float) -> str:
    """The URDF text of one VS-65xx arm."""
    out = [
        '<?xml version="1.0"?>',
        "<!-- Generated by robots/make_denso_urdf.py: do not edit by hand. -->",
        f'<robot name="{name}">',
        '  <material name="ivory"><color rgba="0.92 0.91 0.85 1"/></material>',
        '  <material name="grey"><color rgba="0.35 0.37 0.40 1"/></material>',
    ]
    for link in denso_links(upper_arm, forearm):
        out.append(f'  <link name="{link.name}">')
        if link.shapes:
            main = link.shapes[0]
            ixx, iyy, izz = _inertia(main, link.mass)
            out += [
                "    <inertial>",
                f'      <origin xyz="{_v(main.xyz)}" rpy="{_v(main.rpy)}"/>',
                f'      <mass value="{_f(link.mass)}"/>',
                f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" '
                f'izz="{izz:.6g}"/>',
                "    </inertial>",
            ]
        for tag in ("visual", "collision"):
            for shape in link.shapes:
                out += [
                    f"    <{tag}>",
                    f'      <origin xyz="{_v(shape.xyz)}" rpy="{_v(shape.rpy)}"/>',
                    f"      <geometry>{_geometry(shape)}</geometry>",
                ]
                if tag == "visual":
                    out.append(f'      <material name="{shape.material}"/>')
                out.append(f"    </{tag}>")
        out.append("  </link>")
    for j in denso_joints(upper_arm, forearm):
        out += [
            f'  <joint name="{j.name}" type="revolute">',
            f'    <parent link="{j.parent}"/>',
            f'    <child link="{j.child}"/>',
            f'    <origin xyz="{_v(j.xyz)}" rpy="0 0 0"/>',
            f'    <axis xyz="{_v(j.axis)}"/>',
            f'    <limit lower="{_f(j.lower_deg * DEG)}" upper="{_f(j.upper_deg * DEG)}" '
            f'velocity="{_f(j.velocity_deg_s * DEG)}" effort="{_f(j.effort)}"/>',
            "  </joint>",
        ]
    out += [
        '  <joint name="flange_tool0" type="fixed">',
        '    <parent link="link6"/>',
        '    <child link="tool0"/>',
        '    <origin xyz="0 0 0" rpy="0 0 0"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(out)


ROBOTS = {
    # name: (upper arm c2, forearm c3); the VS-6577 shares the base, offsets and wrist
    "denso_vs6556": (270 * MM, 295 * MM),
    "denso_vs6577": (365 * MM, 405 * MM),
}


def main() -> None:
    for name, (upper, fore) in ROBOTS.items():
        folder = HERE / name
        folder.mkdir(exist_ok=True)
        (folder / f"{name}.urdf").write_text(render_urdf(name, upper, fore))
        print(f"wrote {folder / (name + '.urdf')}")


if __name__ == "__main__":
    main()
