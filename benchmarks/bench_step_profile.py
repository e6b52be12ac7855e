"""Case 1's step taken apart: ``python benchmarks/bench_step_profile.py``.

CPU µs per step of the stream's turn, the IK, FK, the fields, the loop's bookkeeping and
the Python around the loop; the exact check of the plan; IK from Python as the machine's
reference figure; each against its target (medians of 15 runs).
"""

from __future__ import annotations

import os

from app.bench.step_profile import bench_step_loop, lines


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs")
    for line in lines(bench_step_loop(repeats=15)):
        print(line)
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
