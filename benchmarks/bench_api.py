"""REST API speed: ``POST /plan`` latency for case 1 (summary only and full), and a batch
of 32 plans in parallel (``POST /plans``) against the same 32 one after another, over
loopback HTTP to a real uvicorn server (:mod:`app.bench.rest`). Run::

    .venv/bin/python benchmarks/bench_api.py [--quick] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from app.bench.rest import measure_api, report


def main() -> None:
    parser = argparse.ArgumentParser(description="REST API speed over loopback HTTP.")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--json", metavar="OUT.json", help="also write the numbers as JSON")
    args = parser.parse_args()
    r = measure_api(quick=args.quick)
    print(report(r))
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")


if __name__ == "__main__":  # the API's worker processes are spawned: this guard is required
    main()
