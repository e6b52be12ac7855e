"""Fixtures for the sweep tests: a short scene (the API's warm-up scene: 67 steps) in a
folder, sweep files beside it, and the REST API on a real uvicorn."""

from __future__ import annotations

import contextlib
import copy
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
import yaml

from app.api.pool import WARM_UP_SCENE


def short_scene() -> dict[str, Any]:
    """The arm under a ceiling with a duct beside 0.2 m of path (a copy)."""
    return copy.deepcopy(WARM_UP_SCENE)


def write_sweep(folder: Path, doc: dict[str, Any], name: str = "sweep.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    """A folder holding ``short.yaml`` (the short scene)."""
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(short_scene(), sort_keys=False))
    return tmp_path


@contextlib.contextmanager
def api_server(workers: int = 2) -> Iterator[str]:
    """The REST API on a real uvicorn on 127.0.0.1 (a free port); its base URL."""
    from app.api import ApiSettings, create_api

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(create_api(ApiSettings(workers=workers)), log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        while not server.started:  # startup includes warming the workers
            assert thread.is_alive(), "uvicorn did not start"
            time.sleep(0.05)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=60)
        sock.close()


def wait_sweep(http: httpx.Client, sweep_id: str, timeout: float = 120.0) -> dict[str, Any]:
    """Poll ``GET /sweeps/{id}`` until it has finished (a guard, not a speed check)."""
    deadline = time.monotonic() + timeout
    while True:
        status = http.get(f"/sweeps/{sweep_id}").json()
        if status["state"] in ("done", "cancelled"):
            return status
        assert time.monotonic() < deadline, status
        time.sleep(0.1)
