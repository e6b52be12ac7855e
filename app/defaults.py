"""Where the servers listen unless told otherwise (the command line and the API share
it)."""

from __future__ import annotations

#: Loopback: nothing is reachable from another machine unless a host is given.
DEFAULT_HOST = "127.0.0.1"
