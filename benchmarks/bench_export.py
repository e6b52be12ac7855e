"""From plan to robot: ``python benchmarks/bench_export.py [--quick]``.

- the cycle-time gain of the time law over the planner's fixed dt on ``coverage_ceiling``
  (and the other shipped scenes with ``--all``);
- re-timing + export time of the 99,892-step plan (case 1's path forth and back 87
  times, as ``bench_long_plan.py``) for each format: the plan file is timed at speed
  scale 1 and checked once; each export re-times it (speed scale 0.5) and writes the
  program, three times (the median wall time is the figure, beside the range and the
  process's CPU time: on a shared machine the wall time is the CPU time and the wait
  for it); target 1 s each;
- the air moves of ``coverage_ceiling`` timed by TOPP-RA along the planned path against
  Ruckig's jerk-limited point-to-point motion between the same states (the decision of
  docs/method-decisions.md, "The time law").

IK µs (the reference figure of every bench) is printed beside the numbers.
``--quick`` uses 10 passes (11,482 steps) instead of 87.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.bench.engine import bench_kinematics
from app.bench.scale import long_scene
from ff3d.data import scene_file
from ff3d.export.controllers import export_plan
from ff3d.export.plan_file import plan_json_bytes
from ff3d.export.writers import formats
from ff3d.pipeline.timed import TIMED_KEY, plan_timed
from ff3d.planning.trajectory import Trajectory
from ff3d.scene import load_scene


def cycle_gain(name: str) -> dict[str, Any]:
    """The planned (fixed dt) and timed durations of a scene, and the law's numbers."""
    traj = plan_timed(load_scene(scene_file(name)))
    tp = traj.extra[TIMED_KEY]
    td = tp.timed
    spray = td.spray_on[:-1]
    dt = np.diff(td.time)
    dtau = np.diff(td.tau)
    return {
        "scene": name,
        "steps": td.n_steps,
        "planned_s": td.planned_duration_s,
        "timed_s": td.duration_s,
        "gain": 1.0 - td.duration_s / td.planned_duration_s,
        "stroke_planned_s": float(dtau[spray].sum()),
        "stroke_timed_s": float(dt[spray].sum()),
        "air_planned_s": float(dtau[~spray].sum()),
        "air_timed_s": float(dt[~spray].sum()),
        "limited_spans": len(td.limited_spans),
        "law_ms": td.compute_time_s * 1e3,
        "check_ms": tp.path_check.compute_time_s * 1e3,
        "check_samples": tp.path_check.samples,
        "traj": traj,
    }


#: Each format's re-timing + export is run this many times (the median is the figure).
REPEATS = 3


def long_plan_exports(passes: int) -> dict[str, Any]:
    """The long plan timed and checked once (timed), then re-timed and exported per format."""
    scene = long_scene(passes)
    t0 = time.perf_counter()
    traj = plan_timed(scene)
    t1 = time.perf_counter()
    doc = json.loads(plan_json_bytes(traj))
    tp = traj.extra[TIMED_KEY]
    export_plan(doc, "ros2", speed_scale=0.5)  # warm: FK kernels loaded, writers imported
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in formats():
            wall, cpu = [], []
            for rep in range(REPEATS):
                e0, c0 = time.perf_counter(), time.process_time()
                r = export_plan(doc, name, Path(tmp) / f"{name}{rep}", speed_scale=0.5)
                wall.append(time.perf_counter() - e0)
                cpu.append(time.process_time() - c0)
            size = sum(len(b) for b in r.files.values())
            rows.append({"format": name, "s": float(np.median(wall)), "min_s": min(wall),
                         "max_s": max(wall), "cpu_s": float(np.median(cpu)), "targets": r.targets,
                         "bytes": size, "retimed": r.retimed,
                         "deviation_mm": r.max_deviation_m * 1e3})  # fmt: skip
    law0 = time.perf_counter()
    from ff3d.pipeline.timed import time_plan

    time_plan(traj, speed_scale=0.5)
    law = time.perf_counter() - law0
    return {
        "steps": traj.n_steps, "plan_timed_s": t1 - t0, "law_s": law,
        "check_s": tp.path_check.compute_time_s, "check_samples": tp.path_check.samples,
        "rows": rows,
    }  # fmt: skip


def _air_moves(spray: np.ndarray) -> list[tuple[int, int]]:
    """(last stroke sample, first sample of the next stroke) of each air move between strokes."""
    off = ~spray[:-1]
    runs, k = [], 0
    while k < len(off):
        if off[k]:
            a = k
            while k < len(off) and off[k]:
                k += 1
            if a > 0 and k < len(off):
                runs.append((a, k))
        k += 1
    return runs


def air_moves_toppra_vs_ruckig(traj: Trajectory) -> dict[str, Any]:
    """Each air move of a timed plan: TOPP-RA's time along the planned path against
    Ruckig's jerk-limited point-to-point time between the same states (the jerk limit:
    the acceleration reached in 0.1 s), and whether Ruckig's motion leaves the verified
    path (its largest joint-space distance from it)."""
    import ruckig

    td = traj.extra[TIMED_KEY].timed
    lim = td.limits
    jerk = lim.acceleration / 0.1 if lim.jerk is None else lim.jerk
    t_toppra, t_ruckig, off_path = 0.0, 0.0, 0.0
    moves = _air_moves(td.spray_on)
    for a, b in moves:
        t_toppra += float(td.time[b] - td.time[a])
        otg = ruckig.Ruckig(6)
        inp = ruckig.InputParameter(6)
        inp.current_position, inp.current_velocity = (
            td.joints[a].tolist(),
            td.velocities[a].tolist(),
        )
        inp.current_acceleration = td.accelerations[a].tolist()
        inp.target_position, inp.target_velocity = td.joints[b].tolist(), td.velocities[b].tolist()
        inp.target_acceleration = td.accelerations[b].tolist()
        inp.max_velocity, inp.max_acceleration = lim.velocity.tolist(), lim.acceleration.tolist()
        inp.max_jerk = jerk.tolist()
        out = ruckig.Trajectory(6)
        otg.calculate(inp, out)
        t_ruckig += out.duration
        samples = np.array([out.at_time(t)[0] for t in np.linspace(0, out.duration, 200)])
        planned = td.joints[a : b + 1]
        d = np.min(np.linalg.norm(samples[:, None, :] - planned[None, :, :], axis=2), axis=1)
        off_path = max(off_path, float(d.max()))
    return {
        "moves": len(moves),
        "toppra_s": t_toppra,
        "ruckig_s": t_ruckig,
        "ruckig_off_path_rad": off_path,
    }


def lines(quick: bool, all_scenes: bool) -> list[str]:
    k = bench_kinematics(3)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    ref = f"(IK {k['ik_us_median']:.2f} us/call for reference; load average {load:.1f} on {os.cpu_count()} cores)"  # fmt: skip
    out = [f"from plan to robot {ref}"]
    names = ["coverage_ceiling"] + (
        ["case1_ceiling", "case2_corner", "case3_ventilator", "ur10e_wall", "kuka_kr6r700sixx_wall", "abb_irb4600_wall"]
        if all_scenes else []
    )  # fmt: skip
    cov = None
    for name in names:
        g = cycle_gain(name)
        cov = cov or g
        out.append(
            f"  {g['scene']:<22} {g['steps']:>6} steps: planned {g['planned_s']:7.1f} s -> timed {g['timed_s']:7.1f} s"
            f" (gain {100 * g['gain']:5.1f} %; strokes {g['stroke_planned_s']:.1f} -> {g['stroke_timed_s']:.1f} s,"
            f" air {g['air_planned_s']:.1f} -> {g['air_timed_s']:.1f} s; {g['limited_spans']} slow spans);"
            f" law {g['law_ms']:.0f} ms, path check {g['check_ms']:.0f} ms on {g['check_samples']:,} samples"
        )  # fmt: skip
    assert cov is not None
    air = air_moves_toppra_vs_ruckig(cov["traj"])
    out.append(
        f"  air moves of coverage_ceiling ({air['moves']}): TOPP-RA along the path {air['toppra_s']:.2f} s,"
        f" Ruckig point-to-point {air['ruckig_s']:.2f} s, leaving the checked path by up to"
        f" {air['ruckig_off_path_rad']:.3f} rad"
    )  # fmt: skip
    lp = long_plan_exports(10 if quick else 87)
    out.append(
        f"  long plan {lp['steps']:,} steps: plan + time + path check {lp['plan_timed_s']:.1f} s"
        f" (check {lp['check_s']:.1f} s on {lp['check_samples']:,} samples); re-timing alone"
        f" {lp['law_s'] * 1e3:.0f} ms; re-timing + export (target 1 s; median of {REPEATS} runs,"
        " their range, and the CPU time of this process):"
    )  # fmt: skip
    for r in lp["rows"]:
        mark = "ok" if r["s"] <= 1.0 else "OVER"
        out.append(
            f"    {r['format']:<9} {r['s'] * 1e3:7.0f} ms {mark:<4} ({r['min_s'] * 1e3:4.0f}-{r['max_s'] * 1e3:4.0f} ms,"
            f" CPU {r['cpu_s'] * 1e3:4.0f} ms) {r['targets']:>7,} targets,"
            f" {r['bytes'] / 1e6:6.2f} MB, deviation {r['deviation_mm']:.3f} mm"
        )  # fmt: skip
    return out


def main() -> None:
    print("\n".join(lines("--quick" in sys.argv, "--all" in sys.argv)))


if __name__ == "__main__":
    main()
