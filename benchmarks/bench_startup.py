"""The command line's start-up: ``python benchmarks/bench_startup.py [--quick]``.

``ff3d plan case1_ceiling``, ``ff3d --help`` and ``ff3d scenes`` timed from outside in
fresh processes, and the first plan with an empty numba cache (every kernel compiled).
"""

from __future__ import annotations

import sys

from app.bench.startup import bench_startup, lines


def main() -> None:
    print("\n".join(lines(bench_startup(quick="--quick" in sys.argv))))


if __name__ == "__main__":
    main()
