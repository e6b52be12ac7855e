"""REST API under load: 50 concurrent clients for 3 minutes mixing ``POST /plan``,
``POST /plans``, ``POST /jobs`` (polled to the end, its result fetched) and bad requests
against a real ``ff3d api`` process on loopback (:mod:`app.bench.load`). Prints the
throughput, p50/p99 latency per kind of request, every status code, the server errors
(5xx, expected 0), the back-pressure answers (429, each with ``Retry-After``) and the
server's memory at the start and the end. Stops by itself (time and request bounds).
Run::

    .venv/bin/python benchmarks/bench_load.py [--clients 50] [--duration 180] [--json OUT.json]

The exit code is 1 if any answer was a 5xx or a 429 without ``Retry-After``.
"""

from __future__ import annotations

import sys

from app.bench.load import main

if __name__ == "__main__":  # the API's worker processes are spawned: this guard is required
    sys.exit(main())
