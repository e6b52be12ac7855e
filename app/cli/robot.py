"""``ff3d robot URDF_OR_NAME [--tip LINK] [--package NAME=FOLDER ...]``: what ff3d makes
of a URDF: chain, limits, speeds, IK (OPW or numeric), derived fields, reach."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from app.cli.common import EXIT_OK, CLIError, Command

if TYPE_CHECKING:
    from ff3d.kinematics.robot import Robot


def _robot_source(arg: str, packages: Sequence[str]) -> tuple[Path, object]:
    """The URDF ``ff3d robot`` describes (a file named on the command line, or a robot
    folder in ``robots/``) and where its meshes may be looked up."""
    from ff3d.data import MeshSearch, list_robots, robot_urdf
    from ff3d.errors import NotFound

    p = Path(arg)
    if not (p.is_file() or p.suffix.lower() == ".urdf" or "/" in arg):
        if packages:
            raise CLIError("--package: only for a URDF file named by its path")
        try:
            return robot_urdf(arg), None
        except NotFound as e:
            raise CLIError(f"{e} (robots: {', '.join(list_robots())})") from None
    if not p.is_file():
        raise CLIError(f"no such URDF file: {arg}")
    folders = []
    for item in packages:
        name, eq, folder = item.partition("=")
        if not eq or not name or not folder:
            raise CLIError(f"--package {item!r}: expected NAME=FOLDER")
        folders.append((name, Path(folder).resolve()))
    p = p.resolve()
    return p, MeshSearch(p.parent, Path(p.anchor), tuple(folders))


def robot_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("robot", metavar="URDF_OR_NAME", help="a .urdf file, or a robot in robots/")
    p.add_argument(
        "--tip", metavar="LINK", help="the flange link (default: tool0, else the chain's end)"
    )
    p.add_argument(
        "--package", metavar="NAME=FOLDER", action="append", default=[],
        help="where package://NAME/... points (default: looked up from the URDF's folder up)",
    )  # fmt: skip


def cmd_robot(args: argparse.Namespace) -> int:
    """What ff3d makes of a URDF: chain, limits, speeds, IK, derived fields, reach."""
    from app.service.robot_info import robot_text
    from ff3d.kinematics.arm import robot_report
    from ff3d.kinematics.robot import load_robot

    path, search = _robot_source(args.robot, args.package)
    robot = load_robot(path, tip_link=args.tip, search=search)  # type: ignore[arg-type]
    print(robot_text(robot_report(robot), path))
    print("\n".join(time_law_lines(robot, path)))
    return EXIT_OK


def time_law_lines(robot: Robot, urdf: Path) -> list[str]:
    """The time law's limits for the arm (the URDF's velocities, the profile's
    accelerations and jerks, or the documented defaults, and which), or why it has none."""
    from ff3d.errors import ProfileError
    from ff3d.kinematics.profile import joint_limits, limits_lines, load_profile

    try:
        limits = joint_limits(robot.velocity_limits, load_profile(urdf), names=robot.joint_names)
    except ProfileError as e:
        return [f"time law: no limits ({e})"]
    return [
        "time law (ff3d plan --timed, ff3d export):",
        *(f"  {line}" for line in limits_lines(limits)),
    ]


COMMANDS = (
    Command(
        name="robot", help="what ff3d makes of a URDF: chain, limits, IK (OPW or numeric), fields",
        arguments=robot_arguments, run=cmd_robot, one_shot=True, kernels=True,
    ),
)  # fmt: skip
