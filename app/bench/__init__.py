"""``ff3d bench``: measure the planner, the exact check, the kinematics, the scaling with
scene size, the app and the REST API in one run, and print one table.

Every number is a median over repeated runs, and every comparison is measured side by
side in the same run (the machines are noisy; nothing here asserts a time). ``--json``
writes the numbers as JSON (as kept in ``benchmarks/results/``).

- :mod:`.engine`: the paper cases (plan, exact check, field against FCL), the
  kinematics, the scaling with the number of obstacle triangles;
- :mod:`.step_profile`: case 1's step taken apart, its exact check, against the targets;
- :mod:`.coverage`: a coverage raster's generation, its coat, a 10,000-step deposit;
- :mod:`.viewer`: the app (drag to plan drawn, bytes per tab, memory), run in a process
  of its own; :mod:`.driver` delivers its gizmo drags, :mod:`.chromium` opens its tabs;
- :mod:`.rest`: the REST API over loopback HTTP;
- :mod:`.sweep`: a sweep on a local Ray against the same plans one after another, Ray's
  cost per task, and a projection to N machines;
- :mod:`.table`: the printed table.

The scripts in ``benchmarks/`` run one part each. The parts are imported by :func:`run`:
this package is also imported by the app's measuring process and by the app's tests
(for the gizmo driver), which need none of them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any


def bench_app(quick: bool) -> dict[str, Any]:
    """The app's numbers (:mod:`app.bench.viewer`), in a process of their own so that
    its memory is the app's alone."""
    cmd = [sys.executable, "-m", "app.bench.viewer", "--json"] + (["--quick"] if quick else [])
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"app measurement failed (exit {p.returncode}): {tail}"}
    out: dict[str, Any] = json.loads(lines[-1])
    return out


def _startup_rows(startup: dict[str, Any]) -> dict[str, Any]:
    """The start-up section and its headline rows (the command line, the first run)."""
    first = startup["first_run"]
    return {
        "startup": startup,
        "cli_plan_wall_s": startup["cli_plan"]["median_s"],
        "cli_help_wall_s": startup["cli_help"]["median_s"],
        "compile_s": first["compile"]["wall_s"],
        "first_plan_max_s": max(t["wall_s"] for t in first["scenes"].values()),
        "app_first_plan_s": first["app"]["verified_s"],
        "api_first_plan_s": first["api"]["first_plan_s"],
    }


def run(quick: bool = False) -> dict[str, Any]:
    """Every measurement, as one dict (the ``--json`` file)."""
    from app.bench.engine import CASES, bench_case, bench_kinematics, bench_scaling
    from app.bench.rest import measure_api

    repeats = 3 if quick else 9
    result: dict[str, Any] = {"quick": quick, "cases": {}}
    for name in CASES:
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        result["cases"][name] = bench_case(name, repeats)
    print("bench: kinematics ...", file=sys.stderr, flush=True)
    result.update(bench_kinematics(repeats))
    print("bench: the step loop ...", file=sys.stderr, flush=True)
    from app.bench.step_profile import bench_step_loop

    result["step_loop"] = bench_step_loop(repeats)
    print("bench: robots ...", file=sys.stderr, flush=True)
    from app.bench.robots import bench_robots

    result["robots"] = bench_robots(repeats)
    print("bench: scaling ...", file=sys.stderr, flush=True)
    result["scaling"] = bench_scaling(max(3, repeats // 2), quick)
    print("bench: coverage ...", file=sys.stderr, flush=True)
    from app.bench.coverage import bench_coverage

    result["coverage"] = bench_coverage(repeats)
    result["coverage_long_deposit_ms"] = result["coverage"]["long_deposit_ms"]
    print("bench: long plans ...", file=sys.stderr, flush=True)
    from app.bench.scale import bench_long_plan

    result["long_plan"] = bench_long_plan(quick)
    print("bench: command line ...", file=sys.stderr, flush=True)
    from app.bench.startup import bench_startup

    result.update(_startup_rows(bench_startup(quick)))
    print("bench: app ...", file=sys.stderr, flush=True)
    app = bench_app(quick)
    result["app"] = app
    result["app_drag_to_plan_ms"] = app.get("drag_to_plan_ms")
    result["app_drag_to_verified_ms"] = app.get("drag_to_verified_ms")
    print("bench: REST API ...", file=sys.stderr, flush=True)
    rest = measure_api(quick=quick)
    result["rest"] = rest
    plan_ms = rest.get("rest_plan_ms") or {}
    result["rest_plan_ms"] = plan_ms.get("summary", {}).get("median")
    result["rest_plan_full_ms"] = plan_ms.get("full", {}).get("median")
    result["rest_batch_speedup"] = rest.get("rest_batch_speedup")
    print("bench: sweep on Ray ...", file=sys.stderr, flush=True)
    from app.bench.sweep import measure_sweep

    sweep = measure_sweep(quick=quick)
    result["sweep"] = sweep
    result["sweep_ray_speedup"] = sweep.get("sweep_ray_speedup")
    result["ray_task_overhead_ms"] = sweep.get("ray_task_overhead_ms")
    return result


def main(quick: bool = False, json_path: str | None = None) -> int:
    """``ff3d bench``: run, print the table, write the JSON; the exit code."""
    from app.bench.table import table

    r = run(quick=quick)
    print(table(r))
    if json_path:
        Path(json_path).write_text(json.dumps(r, indent=2, default=float))
        print(f"wrote {json_path}")
    return 0


__all__ = ["bench_app", "main", "run"]
