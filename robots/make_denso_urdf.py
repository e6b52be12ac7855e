"""Generate the URDFs of the Denso VS-6556 (the paper's robot) and its sibling VS-6577.

No public URDF of either arm exists; these are authored from the published dimensions
(DENSO's data sheet and four independent public models that agree on the lengths: base to
J2 335 mm, shoulder offset 75 mm, upper arm 270 mm, elbow offset 90 mm, forearm 295 mm,
wrist centre to flange 80 mm; joint limits and nominal speeds from the data sheet). Visual and collision
geometry are primitives (cylinders and boxes) sized to the real link proportions; the
inertias are those of the same primitives with plausible masses (the planner is
kinematic and does not use them).

The data types and the URDF writer are those of ``robots/urdf_writer.py`` (shared with
``make_robot_urdfs.py``); this script describes the arms and keeps its files' style.

Run ``python robots/make_denso_urdf.py`` to rewrite both files; the test suite checks
that the committed files equal this script's output.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # loaded by file path (the tests), not run as a script
    sys.path.append(str(HERE))

from urdf_writer import MM, Y_CYL, Arm, Joint, Link, Shape, Style, Y, Z, fixed, rev  # noqa: E402
from urdf_writer import render_urdf as render_arm  # noqa: E402

STYLE = Style("robots/make_denso_urdf.py", decimals=9, short_empty_links=False)
MATERIALS = {"ivory": "0.92 0.91 0.85 1", "grey": "0.35 0.37 0.40 1"}


def denso_links(upper_arm: float, forearm: float) -> tuple[Link, ...]:
    """Link geometry of the VS-65xx family for the given upper arm (c2) and forearm (c3)."""
    tube = forearm - 85 * MM  # the forearm tube stops short of the wrist housing
    return (
        Link(
            "base_link",
            8.0,
            (
                Shape("box", (0.26, 0.26, 0.02), (0.0, 0.0, 0.01), material="grey"),
                Shape("cylinder", (0.095, 0.16), (0.0, 0.0, 0.08), material="ivory"),
            ),
        ),
        Link(
            "link1",
            7.0,
            (
                Shape("cylinder", (0.085, 0.14), (0.0, 0.0, 0.23), material="ivory"),
                Shape("cylinder", (0.075, 0.19), (0.075, 0.0, 0.335), Y_CYL, "grey"),
            ),
        ),
        Link(
            "link2",
            6.0,
            (
                Shape("box", (0.10, 0.10, upper_arm), (0.0, 0.0, upper_arm / 2), material="ivory"),
                Shape("cylinder", (0.065, 0.14), (0.0, 0.0, upper_arm), Y_CYL, "grey"),
            ),
        ),
        Link(
            "link3",
            4.0,
            (Shape("box", (0.15, 0.12, 0.12), (-0.045, 0.0, 0.03), material="ivory"),),
        ),
        Link(
            "link4",
            3.0,
            (
                Shape(
                    "cylinder",
                    (0.045, tube - 0.06),
                    (0.0, 0.0, 0.06 + (tube - 0.06) / 2),
                    material="ivory",
                ),
            ),
        ),
        Link(
            "link5",
            1.5,
            (
                Shape("cylinder", (0.042, 0.105), (0.0, 0.0, 0.0), Y_CYL, "grey"),
                Shape("cylinder", (0.034, 0.06), (0.0, 0.0, 0.04), material="ivory"),
            ),
        ),
        Link(
            "link6",
            0.3,
            (Shape("cylinder", (0.032, 0.01), (0.0, 0.0, -0.005), material="grey"),),
        ),
        Link("tool0"),
    )


def denso_joints(upper_arm: float, forearm: float) -> tuple[Joint, ...]:
    """The published chain; zero pose = arm straight up (DENSO convention)."""
    return (
        rev("joint_1", "base_link", "link1", (0.0, 0.0, 0.0), Z, -170, 170, 262.5, 200),
        rev("joint_2", "link1", "link2", (75 * MM, 0.0, 335 * MM), Y, -100, 135, 240, 200),
        rev("joint_3", "link2", "link3", (0.0, 0.0, upper_arm), Y, -119, 166, 300, 100),
        rev("joint_4", "link3", "link4", (-90 * MM, 0.0, 0.0), Z, -190, 190, 300, 30),
        rev("joint_5", "link4", "link5", (0.0, 0.0, forearm), Y, -120, 120, 300, 30),
        rev("joint_6", "link5", "link6", (0.0, 0.0, 80 * MM), Z, -360, 360, 480, 20),
    )


def denso_arm(name: str, upper_arm: float, forearm: float) -> Arm:
    """One VS-65xx arm: the flange's frame is tool0."""
    joints = (*denso_joints(upper_arm, forearm), fixed("flange_tool0", "link6", "tool0"))
    return Arm(name, (), denso_links(upper_arm, forearm), joints, MATERIALS)


def render_urdf(name: str, upper_arm: float, forearm: float) -> str:
    """The URDF text of one VS-65xx arm."""
    return render_arm(denso_arm(name, upper_arm, forearm), STYLE)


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
