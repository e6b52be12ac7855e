"""App speed (:mod:`app.bench.viewer`): obstacle drag to the re-planned plan drawn, one at a
time and as a continuous 20 Hz drag, and with Debian's Chromium the bytes per second per
tab and the server's memory with three tabs. Run::

    .venv/bin/python benchmarks/bench_app.py [--quick] [--no-browser] [--json]
"""

from __future__ import annotations

from app.bench.viewer import main

if __name__ == "__main__":
    raise SystemExit(main())
