"""Sweeps on Ray: 256 plans of case 2 (32 with ``--quick``) on a local Ray against the
same plans one after another, Ray's cost per task, and a labelled projection to N
machines (:mod:`app.bench.sweep`). Run::

    .venv/bin/python benchmarks/bench_sweep.py [--quick] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from app.bench.sweep import measure_sweep, report_lines


def main() -> None:
    parser = argparse.ArgumentParser(description="A sweep on a local Ray against sequential.")
    parser.add_argument("--quick", action="store_true", help="32 plans instead of 256")
    parser.add_argument("--json", metavar="OUT.json", help="also write the numbers as JSON")
    args = parser.parse_args()
    r = measure_sweep(quick=args.quick)
    print("\n".join(report_lines(r)))
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")


if __name__ == "__main__":
    main()
