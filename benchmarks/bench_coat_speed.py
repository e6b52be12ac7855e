"""The coat-speed least squares of a girder bay station: the knots and the active-set
solver beside scipy's ``lsq_linear`` as the stations were planned before
(:mod:`app.bench.coat_speed`). Run::

    .venv/bin/python benchmarks/bench_coat_speed.py [--station K]
"""

from __future__ import annotations

import argparse

from app.bench.coat_speed import bench_coat_speed, lines


def main() -> None:
    parser = argparse.ArgumentParser(description="The coat-speed least squares, two solvers.")
    parser.add_argument("--station", type=int, default=0, help="which station (default 0)")
    args = parser.parse_args()
    print("\n".join(lines(bench_coat_speed(args.station))))


if __name__ == "__main__":
    main()
