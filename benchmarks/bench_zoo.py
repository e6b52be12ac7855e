"""The robot zoo (tests/data/zoo/): ``python benchmarks/bench_zoo.py [--write-docs]``.

Every robot of the zoo on its wall serpentine and its ceiling raster, planned with the
remedies and exactly checked (``plan(scene, verify=True, remedies=True)``, what ``ff3d
plan`` does): the IK kind, the steps, the smallest exact clearance, the remedy used and
the time to plan and check (every remedy tried included). The rows print as they come;
the table follows. ``--write-docs`` writes the table into
docs/robots.md between its ``zoo-table`` markers.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

from ff3d.kinematics.ik import KIND_OPW
from ff3d.pipeline.plan import plan
from ff3d.planning.planner import prepare
from ff3d.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
ZOO = ROOT / "tests" / "data" / "zoo"
DOCS = ROOT / "docs" / "robots.md"
BEGIN, END = "<!-- zoo-table begin -->", "<!-- zoo-table end -->"


def zoo_rows() -> list[dict]:
    """One row per robot and job, printed as it comes."""
    rows = []
    for name in json.loads((ZOO / "zoo.json").read_text()):
        for job in ("wall", "ceiling"):
            scene = load_scene(ZOO / f"{name}_{job}.yaml")
            t0, c0 = time.perf_counter(), time.process_time()
            traj = plan(scene, verify=True, remedies=True)
            elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
            s = traj.summary()
            rem = s["remedies"] or {}
            kind = "OPW" if prepare(scene).ik.kind == KIND_OPW else "numeric"
            rows.append({
                "robot": name, "job": job, "ik": kind, "steps": s["steps"],
                "planned": s["planned_steps"], "colliding": len(s["collisions"] or []),
                "clearance_mm": None if s["min_clearance_m"] is None else s["min_clearance_m"] * 1e3,
                "remedy": rem.get("chosen") or ("none needed" if not rem.get("needed") else "NONE SAFE"),
                "tried": max(0, len(rem.get("tried", [])) - 1),
                "safe": bool(rem.get("safe")) and s["completed"],
                "time_s": elapsed, "cpu_s": cpu,
            })  # fmt: skip
            print(_row(rows[-1]), flush=True)
    return rows


HEADER = (
    "| robot | job | IK | steps | min clearance (mm) | remedy (remedies tried) | safe | plan + check (s) | CPU (s) |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def _row(r: dict) -> str:
    steps = f"{r['steps']}" + ("" if r["steps"] == r["planned"] else f" of {r['planned']}")
    clr = "-" if r["clearance_mm"] is None else f"{r['clearance_mm']:.1f}"
    return (
        f"| {r['robot']} | {r['job']} | {r['ik']} | {steps} | {clr} | {r['remedy']} "
        f"({r['tried']}) | {'yes' if r['safe'] else '**no**'} | {r['time_s']:.2f} | {r['cpu_s']:.2f} |"
    )


def table(rows: list[dict], load: tuple[float, float]) -> str:
    """The rows as markdown, after a line naming the machine and how busy it was."""
    machine = f"{platform.machine()}, {platform.processor() or platform.system()}, {os.cpu_count()} cores shared, Python {platform.python_version()}"
    safe = sum(r["safe"] for r in rows)
    wall, cpu = sum(r["time_s"] for r in rows), sum(r["cpu_s"] for r in rows)
    return "\n".join([
        f"One run of `python benchmarks/bench_zoo.py` on {machine} (load average "
        f"{load[0]:.1f} at the start, {load[1]:.1f} at the end: the wall times are "
        f"inflated, CPU is this process's): {safe} of {len(rows)} plans safe and complete "
        f"by the exact check, {wall:.0f} s wall, {cpu:.0f} s CPU in all.", "", HEADER,
        *(_row(r) for r in rows),
    ])  # fmt: skip


def main() -> None:
    print(HEADER)
    start = os.getloadavg()[0]
    rows = zoo_rows()
    text = table(rows, (start, os.getloadavg()[0]))
    print()
    print(text)
    if "--write-docs" in sys.argv[1:]:
        doc = DOCS.read_text()
        head, _, rest = doc.partition(BEGIN)
        _, _, tail = rest.partition(END)
        DOCS.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
        print(f"wrote {DOCS}")


if __name__ == "__main__":
    main()
