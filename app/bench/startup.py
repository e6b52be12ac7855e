"""What a user of the command line waits for, for ``ff3d bench``: the wall-clock of
``ff3d plan case1_ceiling`` (start-up, imports, loading the compiled kernels from their
cache, preparing, planning, the exact check, the summary), of ``ff3d --help`` and
``ff3d scenes``, and of the first plan after an install (an empty numba cache in a
temporary folder: every kernel compiled).

Each is a fresh process, timed from outside like a user's shell (hyperfine-style: a
warm-up run, then repeats; the median and the fastest are kept, the fastest being the
best estimate of the command's own time on a machine that others share). The CPU time
of the child (user + system) is kept beside, as a figure that the load on the machine
changes less.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

#: The command line, as its console script runs it.
FF3D = [sys.executable, "-m", "app.cli"]


def _timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall-clock and child CPU time (s) of one run of ``cmd`` (its output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, env=env, timeout=900, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        tail = (p.stderr.decode(errors="replace").strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{' '.join(cmd[2:])}: exit {p.returncode}: {tail}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def wall_times(args: list[str], repeats: int) -> dict[str, float]:
    """``ff3d ARGS`` timed ``repeats`` times after one warm-up: median and fastest wall
    (s), median CPU (s)."""
    _timed([*FF3D, *args])
    runs = [_timed([*FF3D, *args]) for _ in range(repeats)]
    walls = [w for w, _ in runs]
    return {
        "median_s": statistics.median(walls),
        "min_s": min(walls),
        "cpu_s": statistics.median(c for _, c in runs),
    }


def first_plan(scene: str = "case1_ceiling") -> dict[str, float]:
    """``ff3d plan SCENE`` with an empty numba cache (a new temporary folder, as after a
    fresh install): wall and CPU (s)."""
    with tempfile.TemporaryDirectory(prefix="ff3d-bench-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        wall, cpu = _timed([*FF3D, "plan", scene], env=env)
    return {"wall_s": wall, "cpu_s": cpu}


def bench_startup(quick: bool) -> dict[str, Any]:
    """The command line's numbers (see the module docstring)."""
    repeats = 3 if quick else 7
    plan = wall_times(["plan", "case1_ceiling"], repeats)
    help_ = wall_times(["--help"], repeats)
    scenes = wall_times(["scenes"], repeats)
    first = first_plan()
    return {
        "cli_plan": plan,
        "cli_help": help_,
        "cli_scenes": scenes,
        "first_plan": first,
        "load_average": os.getloadavg()[0],
    }


def lines(r: dict[str, Any]) -> list[str]:
    """The table's rows for :func:`bench_startup`'s numbers."""
    if "error" in r:
        return ["command line: " + r["error"]]

    def row(label: str, t: dict[str, float], target: str) -> str:
        return (
            f"  {label:30s} {t['median_s']:6.2f} s median, {t['min_s']:5.2f} s fastest,"
            f" CPU {t['cpu_s']:5.2f} s   (target {target})"
        )

    f = r["first_plan"]
    return [
        f"command line (wall-clock of a fresh process; load average {r['load_average']:.1f}):",
        row("ff3d plan case1_ceiling", r["cli_plan"], "<= 1.5 s"),
        row("ff3d --help", r["cli_help"], "<= 0.5 s"),
        row("ff3d scenes", r["cli_scenes"], "<= 0.5 s"),
        f"  {'first plan, empty numba cache':30s} {f['wall_s']:6.2f} s wall, CPU {f['cpu_s']:.2f} s"
        "   (target <= 5 s)",
    ]


__all__ = ["bench_startup", "first_plan", "lines", "wall_times"]
