"""``ff3d place`` (a reach study: where the base may stand) and ``ff3d cover`` (the fewest
stations, each planned, and the union coat) of a scene with a ``stations`` section.

Both print a short table and write the file (``ff3d-place/1``, ``ff3d-cover/1``:
docs/plan-format.md) and, with ``--figure``, its PNG. Exit codes: 0 done (a job with
collisions or targets left unreached too: the table says so), 2 bad input (a scene
without a ``stations`` section or a coverage target, a file that cannot be written).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from app.cli.common import EXIT_OK, SCENE_HELP, CLIError, Command, read_scene, written
from app.cli.plan import speed_scale

if TYPE_CHECKING:
    from app.service.stations import Kind


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of workers: {text!r}") from None
    cores = os.cpu_count() or 1
    if not 1 <= n <= cores:
        raise argparse.ArgumentTypeError(f"workers must be in 1..{cores} (the cores here), got {n}")
    return n


def _arguments(
    what: str, file: str, *, timed: bool = False
) -> Callable[[argparse.ArgumentParser], None]:
    def add(p: argparse.ArgumentParser) -> None:
        p.add_argument("scene", metavar="SCENE", help=SCENE_HELP + "; with a stations section")
        p.add_argument("--out", metavar=file, required=True, help=f"write the {what} (docs/plan-format.md)")  # fmt: skip
        p.add_argument("--figure", metavar="PNG", help="write its figure as a PNG")
        p.add_argument("--workers", metavar="N", type=_workers, default=1,
                       help="processes for the reach study (default 1)")  # fmt: skip
        p.add_argument("--quiet", action="store_true", help="no progress on stderr")
        if timed:
            p.add_argument("--timed", action="store_true",
                           help="time every station's plan for its controller and check its timed path "
                           "(then `ff3d export COVER.json --station K` writes station K's program)")  # fmt: skip
            p.add_argument("--speed-scale", metavar="S", type=speed_scale,
                           help="scale every limit of the time law (0 < S <= 1; with --timed)")  # fmt: skip

    return add


def _progress(quiet: bool) -> Callable[[float, str], None]:
    t0 = time.perf_counter()

    def say(fraction: float, what: str) -> None:
        if not quiet:
            print(f"{time.perf_counter() - t0:7.1f} s {fraction:4.0%}  {what}", file=sys.stderr)

    return say


def _run(kind: Kind, args: argparse.Namespace) -> int:
    from app.service.stations import (
        check_stations_scene,
        result_bytes,
        run_stations,
        summary_rows,
        write_figure,
    )
    from ff3d.data import write_atomic

    timed = getattr(args, "timed", False)
    scale = getattr(args, "speed_scale", None)
    if scale is not None and not timed:
        raise CLIError("--speed-scale scales the time law: give --timed too")
    scene = read_scene(args.scene)
    check_stations_scene(scene)
    result = run_stations(kind, scene, workers=args.workers, progress=_progress(args.quiet),
                          timed=timed, speed_scale=scale)  # fmt: skip
    try:
        write_atomic(args.out, result_bytes(result))
        if args.figure:
            write_figure(result, args.figure)
    except OSError as e:
        raise written(e) from None
    rows = summary_rows(result)
    width = max(len(k) for k, _ in rows)
    print(f"{kind} {scene.name}")
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
    for what, name in (("file", args.out), ("figure", args.figure)):
        if name:
            print(f"wrote {what}: {name}")
    return EXIT_OK


def cmd_place(args: argparse.Namespace) -> int:
    return _run("place", args)


def cmd_cover(args: argparse.Namespace) -> int:
    return _run("cover", args)


COMMANDS = (
    Command(
        name="place",
        help="reach study: which bases in the scene's stations area reach its coverage target",
        arguments=_arguments("reach study", "PLACE.json"),
        run=cmd_place,
        one_shot=True,
        kernels=True,
    ),
    Command(
        name="cover",
        help="the fewest stations that coat the whole target, each planned, and the union coat",
        arguments=_arguments("job", "COVER.json", timed=True),
        run=cmd_cover,
        one_shot=True,
        kernels=True,
    ),
)

__all__ = ["COMMANDS", "cmd_cover", "cmd_place"]
