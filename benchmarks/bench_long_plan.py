"""Jobs a hundred times bigger: ``python benchmarks/bench_long_plan.py [--quick]``.

Case 1's path forth and back, from 1,149 to about 100,000 steps, planned and exactly
checked in a process per size: wall and CPU time, time per step, peak memory.
"""

from __future__ import annotations

import sys

from app.bench.scale import bench_long_plan, lines


def main() -> None:
    print("\n".join(lines(bench_long_plan(quick="--quick" in sys.argv))))


if __name__ == "__main__":
    main()
