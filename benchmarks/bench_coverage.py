"""Coverage speed: ``python benchmarks/bench_coverage.py``.

scenes/coverage_ceiling.yaml: the raster's generation, the coat of its plan (refined
surface, deposit, statistics, nothing cached), and the deposit of the same scene planned
at a finer step (about 10,000 steps), on all threads and on one, side by side.
"""

from __future__ import annotations

from app.bench.coverage import bench_coverage, lines


def main() -> None:
    print("\n".join(lines(bench_coverage(repeats=9))))


if __name__ == "__main__":
    main()
