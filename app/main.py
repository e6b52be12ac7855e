"""The ``ff3d`` command: one table of sub-commands, each defined beside the code it runs.

::

    ff3d plan SCENE [--out PLAN.json] [--csv JOINTS.csv] [--plot FIGURE.png]
                    [--no-field | --compare | --compare-modes] [--no-verify]
                    [--timed [--speed-scale S]]
    ff3d export PLAN.json [--format F] --out PATH [--force] [--speed-scale S] [--robot-dir DIR]
    ff3d export-scene SCENE OUT.glb
    ff3d scenes
    ff3d check SCENE
    ff3d robot URDF_OR_NAME [--tip LINK] [--package NAME=FOLDER ...]
    ff3d compile
    ff3d place SCENE --out PLACE.json [--figure PNG] [--workers N]
    ff3d cover SCENE --out COVER.json [--figure PNG] [--workers N]
    ff3d sweep SWEEP.yaml [--out DIR] [--address ADDR] [--local-pool] [--cores N]
    ff3d app [--scene SCENE] [--new] [--host 127.0.0.1] [--port 8080] [--state DIR] [--token T]
    ff3d api [--host 127.0.0.1] [--port 8000] [--state DIR] [--token T]
    ff3d serve [--host 127.0.0.1] [--api-port 8000] [--app-port 8080] [--scene SCENE]
               [--new] [--state DIR] [--token T]
    ff3d bench [--quick] [--json OUT.json]

SCENE is a scene file or the name of one in ``scenes/``. Exit codes: 0 done, 1 a plan
stopped by an IK failure (``check``: a path the arm does not reach everywhere), 2 bad
input (the message names the file and field) or a missing component.

The commands: :mod:`app.cli` (plan, export, check, scenes, export-scene, robot, compile,
sweep, place, cover),
:mod:`app.serve.commands` (app, api, serve), :mod:`app.bench.command` (bench). Imports
are lazy: ``ff3d scenes`` and ``--help`` load no geometry or compiled code, and every
command imports what it runs only when run.
"""

from __future__ import annotations

import argparse
import gc
import sys
from collections.abc import Sequence

from app.bench.command import COMMANDS as BENCH_COMMANDS
from app.cli.common import EXIT_BAD_INPUT, CLIError, Command
from app.cli.export import COMMANDS as EXPORT_COMMANDS
from app.cli.kernels import COMMANDS as KERNEL_COMMANDS
from app.cli.plan import COMMANDS as PLAN_COMMANDS
from app.cli.robot import COMMANDS as ROBOT_COMMANDS
from app.cli.stations import COMMANDS as STATIONS_COMMANDS
from app.cli.sweep import COMMANDS as SWEEP_COMMANDS
from app.serve.commands import COMMANDS as SERVER_COMMANDS
from ff3d.errors import InputError

#: Every sub-command, in the order ``ff3d --help`` lists them.
COMMANDS: tuple[Command, ...] = (
    *PLAN_COMMANDS, *EXPORT_COMMANDS, *ROBOT_COMMANDS, *KERNEL_COMMANDS, *SERVER_COMMANDS, *BENCH_COMMANDS,
    *SWEEP_COMMANDS, *STATIONS_COMMANDS,
)  # fmt: skip

#: The commands that run once and end their process.
ONE_SHOT_COMMANDS = frozenset(c.name for c in COMMANDS if c.one_shot)

#: The youngest generation's collection threshold of a one-shot command (Python's
#: default is 700): there the garbage collector runs less often (the imports of numpy,
#: numba and scipy make hundreds of thousands of objects that live to the end, and
#: Python's default walks them again and again) and does not walk them at exit. At
#: 10,000 a warm ``ff3d plan case1_ceiling`` still collected 21 times, about 0.1 s of its
#: 0.8 s of CPU; at 100,000 three times, 0.03 to 0.05 s, with the same peak memory (198
#: MiB; coverage_ceiling 265 MiB, scanned_soffit 440 MiB: most garbage is freed by its
#: reference count, not by the collector). The servers keep Python's defaults.
ONE_SHOT_GC_THRESHOLD = 100_000


def build_parser() -> argparse.ArgumentParser:
    """The ``ff3d`` parser: one sub-parser per row of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="ff3d",
        description="3D force field (3D-F²) planner for spray-painting robot arms.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for c in COMMANDS:
        p = sub.add_parser(c.name, help=c.help, description=c.description)
        c.arguments(p)
        p.set_defaults(func=c.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ff3d`` command; returns the exit code (see the module docstring).

    Without ``argv`` (the process's own command line: the ``ff3d`` script), a one-shot
    command collects garbage as :data:`ONE_SHOT_GC_THRESHOLD` says; called with ``argv``
    (a test, a script) nothing of the process is changed."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except SystemExit as e:  # argparse: --help (0) or a usage error (2)
        return e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    command = next(c for c in COMMANDS if c.name == args.command)
    whole_process = argv is None and command.one_shot
    if whole_process:
        gc.set_threshold(ONE_SHOT_GC_THRESHOLD, *gc.get_threshold()[1:])
    try:
        if whole_process and command.kernels:
            _say_if_compiling()
        return int(args.func(args))
    except (CLIError, InputError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if whole_process:  # what is left lives to the exit: no collection walks it again
            gc.freeze()


def _say_if_compiling() -> None:
    """A note on stderr when the kernels were not compiled ahead (``ff3d compile``, a
    step of the install): this run compiles what it needs, once."""
    from app.service.kernels import COMPILE_ESTIMATE_S, kernels_ready

    if not kernels_ready():
        print(
            "note: the planner's kernels are not compiled yet (the install's `ff3d compile` "
            f"was not run, or ff3d changed): this run compiles what it needs, about "
            f"{COMPILE_ESTIMATE_S:.0f} s once; later runs load them",
            file=sys.stderr,
        )


if __name__ == "__main__":
    sys.exit(main())
