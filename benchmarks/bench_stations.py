"""Base placement and multi-station coverage: ``python benchmarks/bench_stations.py``.

Rows (one run; the machine's load average printed beside them, the machine is shared):

- the closed-form IK per call (every solution of one flange pose, ``ik_all_nb``), the
  reference figure for the rest;
- the reach study of ``scenes/girder_bay.yaml`` (its candidate bases against its target
  points): candidate-target checks per second on one process and on two (``workers``:
  this one and a spawned one; once with the pool's process started within the study,
  once with the pool kept from the run before), each with the CPU time its processes
  got (CPU s over wall s: the cores the study had; on a loaded machine two processes
  get less than two) and the checks per CPU second (what the kernel does per core), the
  IK calls and exact-check queries per check, the kernels compiled beforehand; the IK
  reference measured before and after the study rows;
- ``ff3d cover`` of the girder: wall time, stations against the LP bound, the union
  coat's share within tolerance, collisions, the job's time.

``--quick`` skips the cover; ``--json OUT`` writes the numbers too.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from ff3d.data import robot_urdf, scene_file
from ff3d.kinematics.ik import IKSolver, ik_all_nb
from ff3d.kinematics.robot import load_robot
from ff3d.scene import load_scene
from ff3d.stations.cover import cover
from ff3d.stations.place import place

GIRDER = "girder_bay"


def ik_us(robot_name: str, n: int = 20_000) -> float:
    """Microseconds per ``ik_all_nb`` call on random in-limit flange poses (median of 5)."""
    robot = load_robot(robot_urdf(robot_name)).with_base_pose(np.eye(4))
    ik = IKSolver(robot)
    T = np.ascontiguousarray(
        robot.fk(robot.random_configurations(n, np.random.default_rng(0)))[:, -1]
    )
    out, valid, info, near = np.empty((8, 6)), np.empty(8, np.bool_), np.zeros(3), np.zeros(6)
    args = ik.kernel_args()
    ik_all_nb(args, T[0], near, False, out, valid, info)  # compiled (or loaded) first
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for k in range(n):
            ik_all_nb(args, T[k], near, False, out, valid, info)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    return float(np.median(runs))


#: Warm two-process studies the "pool reused" row is the median of.
RUNS_WARM = 5


def study_rows() -> dict[str, float]:
    scene = load_scene(scene_file(GIRDER))
    place(scene)  # compiles the kernels (or loads them) before anything is timed
    out: dict[str, float] = {}
    # 2: the pool's process started within the study (cold); 2w: the pool reused (warm),
    # the median of RUNS_WARM studies (two processes on two cores vary run to run)
    for name, workers, runs in (("1", 1, 1), ("2", 2, 1), ("2w", 2, RUNS_WARM)):
        rs = sorted((place(scene, workers=workers) for _ in range(runs)), key=lambda r: r.checks_per_s)  # fmt: skip
        r = rs[len(rs) // 2]
        if runs > 1:
            out[f"checks_per_s_{name}_runs"] = ", ".join(f"{x.checks_per_s:,.0f}" for x in rs)  # type: ignore[assignment]
        out[f"checks_per_s_{name}"] = r.checks_per_s
        out[f"study_s_{name}"] = r.study_time_s
        out[f"study_cpu_s_{name}"] = r.study_cpu_s
        out[f"checks_per_cpu_s_{name}"] = r.checks / r.study_cpu_s if r.study_cpu_s > 0 else 0.0
        out["checks"] = float(r.checks)
        out["ik_per_check"] = float(r.study.counts[0]) / r.checks
        out["exact_per_check"] = float(r.study.counts[1]) / r.checks
        out["in_reach_share"] = float(r.study.counts[2]) / r.checks
    return out


def cover_rows(workers: int) -> dict[str, float]:
    scene = load_scene(scene_file(GIRDER))
    t0 = time.perf_counter()
    r = cover(scene, workers=workers)
    wall = time.perf_counter() - t0
    st = r.coat.statistics
    return {
        "cover_wall_s": wall,
        "stations": float(r.station_count),
        "lp_bound": r.set_cover.lp_bound,
        "lower_bound": float(r.set_cover.lower_bound),
        "within_tolerance_frac": st["within_tolerance_frac"],
        "mean_um": st["mean_um"],
        "cv": st["cv"] or 0.0,
        "collisions": float(r.collisions),
        "job_h": r.job["total_time_s"] / 3600,
        "m2_per_h": r.job["m2_per_h"] or 0.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip ff3d cover")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    a = ap.parse_args()
    load = os.getloadavg()[0]
    rows: dict[str, float] = {"load_average_1min": load, "cores": float(os.cpu_count() or 1)}
    rows["ik_us_abb"] = ik_us("abb_irb4600_60_205")
    print(f"machine: {os.cpu_count()} cores, load average {load:.1f}")
    print(f"IK, every solution of one pose (ABB IRB 4600)  : {rows['ik_us_abb']:.2f} us per call")
    rows.update(study_rows())
    rows["ik_us_abb_after"] = ik_us("abb_irb4600_60_205")
    rows["load_average_1min_after"] = os.getloadavg()[0]
    print(
        f"reach study of {GIRDER}: {rows['checks']:.0f} candidate-target checks "
        f"({100 * rows['in_reach_share']:.0f} % past the sphere test; "
        f"{rows['ik_per_check']:.2f} IK calls and {rows['exact_per_check']:.2f} exact checks each)"
    )
    for w, what in (("1", "1 process"), ("2", "2 processes, the pool started in the study"),
                    ("2w", "2 processes, the pool reused")):  # fmt: skip
        per = 1e6 / rows[f"checks_per_s_{w}"]
        cores = rows[f"study_cpu_s_{w}"] / rows[f"study_s_{w}"]
        print(
            f"  {what}: {rows[f'checks_per_s_{w}']:,.0f} checks/s "
            f"({per:.1f} us per check = {per / rows['ik_us_abb']:.1f} IK calls; target >= 100,000/s on 2 cores); "
            f"{rows[f'study_cpu_s_{w}']:.2f} CPU s in {rows[f'study_s_{w}']:.2f} s wall = {cores:.2f} cores, "
            f"{rows[f'checks_per_cpu_s_{w}']:,.0f} checks per CPU second"
            + (f" (median of {RUNS_WARM}: {rows[f'checks_per_s_{w}_runs']} checks/s)" if f"checks_per_s_{w}_runs" in rows else "")
        )  # fmt: skip
    print(
        f"IK reference after the study rows: {rows['ik_us_abb_after']:.2f} us per call; "
        f"load average {rows['load_average_1min_after']:.1f}"
    )
    if not a.quick:
        rows.update(cover_rows(workers=2))
        print(
            f"ff3d cover {GIRDER}: {rows['cover_wall_s']:.0f} s wall; {rows['stations']:.0f} stations, "
            f"LP bound {rows['lp_bound']:.2f} (count/bound {rows['stations'] / rows['lp_bound']:.2f}, target <= 1.25); "
            f"union coat {100 * rows['within_tolerance_frac']:.1f} % within tolerance (target >= 95), "
            f"mean {rows['mean_um']:.1f} um, CV {100 * rows['cv']:.1f} %; {rows['collisions']:.0f} collisions; "
            f"job {rows['job_h']:.2f} h, {rows['m2_per_h']:.1f} m2/h"
        )
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
