"""The browser app under a long edit: three Chromium tabs (Playwright) editing one
session for 10 minutes (mouse drags of obstacle gizmos, spot speeds typed into the
Parameters tab, undo and redo, play and pause), the app served as ``ff3d app`` serves
it (:mod:`app.bench.soak`). Prints the actions done, the errors in the server's log and
in the pages, whether the tabs agree with the server at the end and the session on disk
is the server's, and the server's memory after the warm-up and at the end. Run::

    .venv/bin/python benchmarks/bench_soak.py [--minutes 10] [--tabs 3] [--json OUT.json]

The exit code is 1 on an error in the log, a disagreement, or memory growth over 10 %.
"""

from __future__ import annotations

import sys

from app.bench.soak import main

if __name__ == "__main__":
    sys.exit(main())
