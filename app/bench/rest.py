"""The REST API's numbers for ``ff3d bench``: ``POST /plan`` latency for case 1 (summary
only and full), and a batch of 32 plans in parallel (``POST /plans``) against the same 32
one after another.

Everything goes over HTTP to a real uvicorn server on the loopback with its worker pool
warmed up, as a client script would see it.
"""

from __future__ import annotations

import os
import platform
import socket
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import uvicorn

from app.api import ApiSettings, create_api
from app.bench.engine import CASES
from app.service.defaults import DEFAULT_HOST
from app.service.pool import PlanPool

SCENE = CASES[0]
BATCH = 32


@contextmanager
def api_server(
    workers: int,
    settings: ApiSettings | None = None,
    scans_dir: Path | None = None,
    pool: PlanPool | None = None,
) -> Iterator[str]:
    """A uvicorn server on a free loopback port, its pool warm; yields the base URL
    (``settings`` default to ``workers`` workers; ``scans_dir``: its scan store; ``pool``:
    a warm pool it shares, :func:`app.api.main.create_api`)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind((DEFAULT_HOST, 0))
    port = sock.getsockname()[1]
    api = create_api(settings or ApiSettings(workers=workers), scans_dir=scans_dir, pool=pool)
    server = uvicorn.Server(uvicorn.Config(api, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    try:
        yield f"http://{DEFAULT_HOST}:{port}"
    finally:
        server.should_exit = True
        thread.join()
        sock.close()


def _timed(fn: Callable[[], object], reps: int) -> list[float]:
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _stats_ms(samples: list[float]) -> dict[str, float]:
    ms = sorted(1e3 * s for s in samples)
    return {
        "median": statistics.median(ms),
        "p90": ms[min(len(ms) - 1, round(0.9 * (len(ms) - 1)))],
        "min": ms[0],
        "n": len(ms),
    }


def sweep(summary_only: bool) -> list[dict[str, Any]]:
    """32 plans of case 1, a spring-constant sweep (same path, same step count)."""
    return [
        {
            "scene": SCENE,
            "parameters": {"planner": {"ksp": 1.0 + 0.1 * i}},
            "summary_only": summary_only,
        }
        for i in range(BATCH)
    ]


def _post(http: httpx.Client, path: str, body: dict[str, Any]) -> httpx.Response:
    r = http.post(path, json=body)
    if r.status_code != 200:
        raise RuntimeError(f"{path}: {r.status_code} {r.text[:300]}")
    return r


def measure_api(quick: bool = False) -> dict[str, Any]:
    """Latency of ``POST /plan`` (case 1) and the batch speed-up, over loopback HTTP.

    Returns:
        ``rest_plan_ms``: ``{"summary": stats, "full": stats}`` (median/p90/min ms);
        ``rest_batch_s``: ``{"parallel": s, "sequential": s, "parallel_1_worker": s}``
        for 32 summary-only plans; ``rest_batch_speedup``: sequential / parallel time
        (throughput ratio); ``rest_pool_speedup``: one worker / all workers, both as one
        ``POST /plans`` (the pool alone); plus the machine and the plan's size.
    """
    reps = 5 if quick else 20
    batch_reps = 1 if quick else 3
    cores = os.cpu_count() or 1
    out: dict[str, Any] = {
        "machine": f"{platform.machine()}, {cores} cores, Python {platform.python_version()}",
        "scene": SCENE,
        "batch_size": BATCH,
    }
    with api_server(workers=cores) as url, httpx.Client(base_url=url, timeout=600) as http:
        one = {"scene": SCENE, "summary_only": True}
        full = {"scene": SCENE}
        for _ in range(2):  # first requests: the workers' caches
            _post(http, "/plan", one)
            _post(http, "/plan", full)
        summary = _post(http, "/plan", one).json()["summary"]
        out["steps"] = summary["steps"]
        out["verified"] = summary["min_clearance_m"] is not None
        out["full_response_bytes"] = len(_post(http, "/plan", full).content)
        out["rest_plan_ms"] = {
            "summary": _stats_ms(_timed(lambda: _post(http, "/plan", one), reps)),
            "full": _stats_ms(_timed(lambda: _post(http, "/plan", full), reps)),
        }
        items = sweep(summary_only=True)
        _post(http, "/plans", {"items": items[: 2 * cores]})
        par = min(_timed(lambda: _post(http, "/plans", {"items": items}), batch_reps))

        def sequential() -> None:
            for item in items:
                _post(http, "/plan", item)

        seq = min(_timed(sequential, batch_reps))
        out["workers"] = cores
    with api_server(workers=1) as url, httpx.Client(base_url=url, timeout=600) as http:
        _post(http, "/plan", items[0])
        one_worker = min(_timed(lambda: _post(http, "/plans", {"items": items}), batch_reps))
    out["rest_batch_s"] = {"parallel": par, "sequential": seq, "parallel_1_worker": one_worker}
    out["rest_batch_speedup"] = seq / par
    out["rest_pool_speedup"] = one_worker / par
    return out


def report(r: dict[str, Any]) -> str:
    lines = [
        f"REST API ({r['machine']}; {r['workers']} workers; scene {r['scene']}, "
        f"{r['steps']} steps, verified: {r['verified']})",
    ]
    for kind, s in r["rest_plan_ms"].items():
        lines.append(
            f"  POST /plan {kind:<7}  median {s['median']:7.1f} ms  p90 {s['p90']:7.1f} ms"
            f"  min {s['min']:7.1f} ms  (n={s['n']})"
        )
    lines.append(f"  full response: {r['full_response_bytes'] / 1e6:.2f} MB")
    b = r["rest_batch_s"]
    n = r["batch_size"]
    lines += [
        f"  {n} plans (summary only), POST /plans, all workers: {b['parallel']:6.2f} s "
        f"({n / b['parallel']:5.1f} plans/s)",
        f"  {n} plans (summary only), POST /plans, 1 worker:    {b['parallel_1_worker']:6.2f} s "
        f"({n / b['parallel_1_worker']:5.1f} plans/s)",
        f"  {n} plans one after another, POST /plan each:       {b['sequential']:6.2f} s "
        f"({n / b['sequential']:5.1f} plans/s)",
        f"  throughput ratio, batch vs sequential requests: {r['rest_batch_speedup']:.2f}x",
        f"  throughput ratio, all workers vs one (pool):     {r['rest_pool_speedup']:.2f}x",
    ]
    return "\n".join(lines)
