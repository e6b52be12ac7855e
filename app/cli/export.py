"""``ff3d export PLAN.json [--format F] --out PATH [--force] [--speed-scale S]``: a timed
plan file (``ff3d plan --timed``) as a controller program (docs/export.md).

It prints what was written (the files, the targets kept of the timed samples, the cycle
time and any warning) and exits 2, with a message naming what is wrong, for a bad input:
an unknown format (the known ones listed), a plan without a verified timed trajectory
(make it with ``ff3d plan --timed``), a robot that cannot be found or changed, a plan
that failed its checks (without ``--force``), a setting the controller refuses.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.cli.common import EXIT_OK, CLIError, Command, written
from app.cli.plan import speed_scale

#: The shipped formats, as ``--help`` lists them (without importing the writers: every
#: ``ff3d`` command builds this parser; a test holds it to ff3d.export.writers.formats).
FORMATS = ("rapid", "krl", "urscript", "fanuc", "pac", "ros2", "rosbag2", "csv")


def _station(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a station index: {text!r}") from None
    if k < 0:
        raise argparse.ArgumentTypeError(f"a station index is 0 or more, got {k}")
    return k


def export_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan", metavar="PLAN.json", help="a timed plan file (`ff3d plan SCENE --timed --out PLAN.json`), or a job's (`ff3d cover SCENE --timed --out COVER.json`) with --station")  # fmt: skip
    p.add_argument("--station", metavar="K", type=_station, help="in a job's file: the station whose plan to write (0, 1, ...: the file's stations[].index)")  # fmt: skip
    p.add_argument(
        "--format", metavar="F",
        help=f"the controller format: {', '.join(FORMATS)} (docs/export.md); default the "
        "scene's export.format, else the robot profile's controller, else ros2",
    )  # fmt: skip
    p.add_argument("--out", metavar="PATH", required=True, help="the program's file (a KRL pair: PATH's stem with .src and .dat; a ROS 2 bag: a new folder)")  # fmt: skip
    p.add_argument("--force", action="store_true", help="export a plan that failed its checks, with a warning at the top of the program")  # fmt: skip
    p.add_argument(
        "--speed-scale", metavar="S", type=speed_scale,
        help="scale every limit of the time law (0 < S <= 1; another than the plan's re-times it on the same checked path)",
    )  # fmt: skip
    p.add_argument(
        "--robot-dir", metavar="DIR", action="append", default=[],
        help="another folder to look for the plan's URDF in (one the scene named beside itself)",
    )  # fmt: skip


def cmd_export(args: argparse.Namespace) -> int:
    from app.service.programs import timed_problem
    from ff3d.export.controllers import export_plan, load_plan

    doc, folder = load_plan(args.plan, station=args.station)
    problem = timed_problem(doc)
    if problem is not None and not args.force:
        how = "cover SCENE --timed" if args.station is not None else "plan SCENE --timed"
        what = f"station {args.station}'s plan" if args.station is not None else args.plan
        raise CLIError(
            f"{what}: {problem}: make it with `ff3d {how} --out {args.plan}`"
            " (or export with --force, with a warning at the top of the program)"
        )
    search = tuple(p for p in (folder, *map(Path, args.robot_dir)) if p is not None)
    try:
        r = export_plan(doc, args.format, args.out, force=args.force, speed_scale=args.speed_scale, robot_search=search)  # fmt: skip
    except OSError as e:
        raise written(e, args.out) from None
    size = sum(len(b) for b in r.files.values())
    where = r.written[0].parent if len(r.written) > 1 and r.format == "rosbag2" else None
    files = f"{where}/ ({', '.join(p.name for p in r.written)})" if where else ", ".join(map(str, r.written))  # fmt: skip
    print(f"wrote {r.format} program: {files} ({size / 1024:.1f} KiB)")
    if r.targets == r.samples:
        print(f"targets: every one of the {r.samples} timed samples")
    else:
        print(f"targets: {r.targets} of {r.samples} timed samples kept (joint-linear between them within {r.max_deviation_m * 1e3:.3f} mm of the verified path)")  # fmt: skip
    scale = (
        doc.get("export", {}).get("speed_scale") if args.speed_scale is None else args.speed_scale
    )
    print(f"cycle time: {r.duration_s:.2f} s" + (f" (re-timed at speed scale {scale:g})" if r.retimed else ""))  # fmt: skip
    print(f"in {r.compute_time_s:.2f} s")
    for problem in r.forced:
        print(f"warning: exported anyway (--force): {problem}", file=sys.stderr)
    return EXIT_OK


COMMANDS = (
    Command(
        name="export", help="write a timed plan as a controller program (RAPID, KRL, URScript, Fanuc, PacScript, ROS 2, CSV)",
        arguments=export_arguments, run=cmd_export, one_shot=True,
    ),
)  # fmt: skip
