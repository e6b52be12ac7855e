"""What a user of the command line waits for, for ``ff3d bench``: the wall-clock of
``ff3d plan case1_ceiling`` (start-up, imports, loading the compiled kernels from their
cache, preparing, planning, the exact check, the summary), of ``ff3d --help`` and
``ff3d scenes``, and the first run of every shipped scene after the README's install
(:func:`first_run`: empty caches, the install's ``ff3d compile``, then each scene's
first plan, the app's first start and the REST API's).

Each is a fresh process, timed from outside like a user's shell (hyperfine-style: a
warm-up run, then repeats; the median and the fastest are kept, the fastest being the
best estimate of the command's own time on a machine that others share). The CPU time
of the child (user + system) is kept beside, as a figure that the load on the machine
changes less, and so is a reference: a fresh interpreter importing only the third-party
modules that ``ff3d plan`` of case 1 needs today (numpy, numba with its target and the
scipy.linalg it loads for BLAS, PyYAML, lxml; a scene of boxes and cylinders imports
neither trimesh, yourdfpy nor python-fcl), the part of its time that ff3d's own code does
not decide.

Warm caches are numba's (the warm-up run fills it) and Python's bytecode of ``ff3d`` and
``app``, which an installed package has (pip compiles it at install) but a source
checkout under ``PYTHONDONTWRITEBYTECODE`` never writes: :func:`bytecode` writes it
first (``compileall``; about 0.1 s of each run otherwise).
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: The command line, as its console script runs it.
FF3D = [sys.executable, "-m", "app.main"]
#: The third-party imports of ``ff3d plan`` (the reference beside its time), with the
#: garbage collector as the command sets it (app.main.ONE_SHOT_COMMANDS).
PLAN_IMPORTS = (
    "import gc; gc.set_threshold(10_000, *gc.get_threshold()[1:]);"
    " import numpy, numba, scipy.linalg, yaml, lxml.etree;"
    " from numba.core.registry import cpu_target;"  # numba's target, as the first
    " cpu_target.target_context.refresh(); cpu_target.typing_context.refresh();"  # kernel
    " gc.freeze()"
)


def bytecode() -> None:
    """Python's bytecode of the ``ff3d`` and ``app`` packages, written where it is
    missing or stale (as ``pip install`` leaves an installed package)."""
    import app
    import ff3d

    folders = [str(Path(m.__file__).parent) for m in (ff3d, app) if m.__file__]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", *folders],
        env=env, capture_output=True, timeout=300, check=True,
    )  # fmt: skip


def _timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall-clock and child CPU time (s) of one run of ``cmd`` (its output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, env=env, timeout=900, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        tail = (p.stderr.decode(errors="replace").strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"{' '.join(cmd[2:])}: exit {p.returncode}: {tail}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def wall_times(args: list[str], repeats: int, cmd: list[str] = FF3D) -> dict[str, float]:
    """``ff3d ARGS`` (or ``CMD ARGS``) timed ``repeats`` times after one warm-up: median
    and fastest wall (s), median CPU (s)."""
    _timed([*cmd, *args])
    runs = [_timed([*cmd, *args]) for _ in range(repeats)]
    walls = [w for w, _ in runs]
    return {
        "median_s": statistics.median(walls),
        "min_s": min(walls),
        "cpu_s": statistics.median(c for _, c in runs),
    }


def _fresh_env(cache: str) -> dict[str, str]:
    """The environment of a fresh install: numba's cache in a new folder, and no
    bytecode of ff3d's and app's own modules (:func:`_clear_bytecode`; a fresh clone has
    none), while the third-party packages keep the bytecode pip wrote. (Not
    ``PYTHONPYCACHEPREFIX``: under it Python reads every module's bytecode from the new
    folder, so every third-party module would be compiled from source again.)"""
    _clear_bytecode()
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _clear_bytecode() -> None:
    """Remove the bytecode of the project's own packages (``ff3d``, ``app``): the
    ``.pyc`` files only (numba's kernel cache lives in the same ``__pycache__`` folders)."""
    import app
    import ff3d

    for package in (ff3d, app):
        assert package.__file__ is not None
        for pyc in Path(package.__file__).parent.rglob("__pycache__/*.pyc"):
            pyc.unlink(missing_ok=True)


def first_run(scenes: list[str] | None = None) -> dict[str, Any]:
    """The first run of every shipped scene after the README's install, from empty
    caches (numba's in a new temporary folder, ff3d's and app's bytecode removed): the install's
    ``ff3d compile`` (``compile``: wall and CPU s), then ``ff3d plan SCENE`` of each
    scene in a fresh process (``scenes``: wall and CPU s each), the REST API's first
    start (:func:`api_first_plan`) and the app's (:func:`app_first_plan`) on that cache;
    and, beside, what skipping ``ff3d compile`` costs: ``ff3d plan case1_ceiling`` on an
    empty cache (``uncompiled``)."""
    from ff3d.data import list_scenes

    names = scenes if scenes is not None else list_scenes()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="ff3d-bench-numba-") as cache:
        env = _fresh_env(cache)
        wall, cpu = _timed([*FF3D, "compile"], env=env)
        out["compile"] = {"wall_s": wall, "cpu_s": cpu}
        out["scenes"] = {}
        for name in names:
            wall, cpu = _timed([*FF3D, "plan", name], env=env)
            out["scenes"][name] = {"wall_s": wall, "cpu_s": cpu}
        out["api"] = api_first_plan(env=env)
        out["app"] = app_first_plan(env=env)
    with tempfile.TemporaryDirectory(prefix="ff3d-bench-numba-") as cache:
        wall, cpu = _timed([*FF3D, "plan", "case1_ceiling"], env=_fresh_env(cache))
        out["uncompiled"] = {"wall_s": wall, "cpu_s": cpu}
    return out


def app_first_plan(
    scene: str = "case1_ceiling", env: dict[str, str] | None = None
) -> dict[str, Any]:
    """The app's first start: a fresh process starting the app as ``ff3d app`` does
    (:func:`app.viewer.run.start_app`) in ``env`` (default this one's); the wall-clock
    from its start to the page served (``served_s``), the first plan drawn (``drawn_s``)
    and exactly checked (``verified_s``), and the compiles in the app's own process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "app.bench.startup", "--app-first", scene],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True,
        cwd=tempfile.gettempdir(),
    )  # fmt: skip
    assert p.stdout is not None
    out: dict[str, Any] = {}
    for line in p.stdout:
        if line.startswith("{"):
            msg = json.loads(line)
            out[f"{msg.pop('event')}_s"] = time.perf_counter() - t0
            out.update(msg)
    if p.wait(timeout=120) != 0 or "verified_s" not in out:
        raise RuntimeError(f"the app's first plan: exit {p.returncode}, {out}")
    return out


def api_first_plan(
    scene: str = "case1_ceiling", env: dict[str, str] | None = None
) -> dict[str, Any]:
    """The REST API's first start: ``ff3d api`` in a fresh process in ``env`` (default
    this one's); seconds from its start to ``/health`` answering (``health_s``), to the
    workers ready (``ready_s``) and to the first ``POST /plan`` of ``scene`` answered,
    exactly checked (``first_plan_s``), and one plan's time after that
    (``plan_after_s``)."""
    import socket

    import httpx

    with tempfile.TemporaryDirectory(prefix="ff3d-bench-state-") as state:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        t0 = time.perf_counter()
        p = subprocess.Popen(
            [*FF3D, "api", "--port", str(port), "--state", state], env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir(),
        )  # fmt: skip
        out: dict[str, Any] = {}
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=600) as http:
                while "health_s" not in out:
                    try:
                        out["kernels_at_start"] = http.get("/health").json()["kernels"]
                        out["health_s"] = time.perf_counter() - t0
                    except httpx.TransportError:
                        if p.poll() is not None or time.perf_counter() - t0 > 600:
                            raise RuntimeError("ff3d api did not start") from None
                        time.sleep(0.05)
                while not http.get("/health").json()["pool_ready"]:
                    if time.perf_counter() - t0 > 900:
                        raise RuntimeError("the workers were not ready in 900 s")
                    time.sleep(0.05)
                out["ready_s"] = time.perf_counter() - t0
                request = {"scene": scene, "summary_only": True}
                if http.post("/plan", json=request).status_code != 200:
                    raise RuntimeError("the first POST /plan failed")
                out["first_plan_s"] = time.perf_counter() - t0
                t = time.perf_counter()
                http.post("/plan", json=request)
                out["plan_after_s"] = time.perf_counter() - t
        finally:
            p.terminate()
            p.wait(timeout=60)
    return out


def _app_first_child(scene: str) -> None:
    """:func:`app_first_plan`'s child: say when the page is served and the first plan
    drawn and checked."""
    from app.service.kernels import watch_compiles
    from app.viewer.run import start_app

    compiles = watch_compiles()
    h = start_app(scene, port=0)
    try:
        print(json.dumps({"event": "served"}), flush=True)
        r = h.app.wait_drawn(1, timeout=600)
        print(json.dumps({"event": "drawn", "compiles_here": compiles.total}), flush=True)
        deadline = time.monotonic() + 600
        while (r := h.session.latest) is not None and r.verify_state == "pending":
            if time.monotonic() > deadline:
                break
            time.sleep(0.01)
        state = None if r is None else r.verify_state
        print(json.dumps({"event": "verified", "verify_state": state}), flush=True)
    finally:
        h.stop()


def kernel_compiles(scene: str = "case1_ceiling") -> dict[str, Any]:
    """What compiling takes in the first plan after an install: ``ff3d plan SCENE`` in a
    child with an empty numba cache, each compile timed through numba's
    ``numba:compile`` event (CPU seconds of the child, a kernel's own: less the callees
    compiled inside it). Returns ``{"kernels": [{name, specialisations, cpu_s,
    cpu_incl_s}], "total_cpu_s", "numba_cpu_s"}``, the ff3d kernels by their own time;
    ``numba_cpu_s`` is numba's own helpers (array constructors, sorting) compiled with
    them, ``cpu_incl_s`` the most a kernel's compile took with its callees."""
    with tempfile.TemporaryDirectory(prefix="ff3d-bench-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        p = subprocess.run(
            [sys.executable, "-m", "app.bench.startup", "--kernels", scene],
            capture_output=True, env=env, timeout=1800, cwd=tempfile.gettempdir(), text=True,
        )  # fmt: skip
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"kernel compiles of {scene}: exit {p.returncode}: {tail}")
    rows = json.loads(p.stdout.strip().splitlines()[-1])
    kernels: dict[str, dict[str, Any]] = {}
    numba_own = 0.0
    for name, own, incl in rows:
        if not name.startswith("ff3d."):
            numba_own += own
            continue
        k = kernels.setdefault(
            name, {"name": name, "specialisations": 0, "cpu_s": 0.0, "cpu_incl_s": 0.0}
        )
        k["specialisations"] += 1
        k["cpu_s"] += own
        k["cpu_incl_s"] = max(k["cpu_incl_s"], incl)
    return {
        "kernels": sorted(kernels.values(), key=lambda k: -k["cpu_s"]),
        "total_cpu_s": sum(own for _, own, _ in rows),
        "numba_cpu_s": numba_own,
    }


def _kernel_compiles_child(scene: str) -> None:
    """:func:`kernel_compiles`' child: plan and check ``scene`` as ``ff3d plan`` does,
    print ``[[kernel, own CPU s, with callees CPU s], ...]`` as the last line."""
    import contextlib
    import io
    import runpy

    from numba.core import event

    stack: list[tuple[float, list[float]]] = []
    rows: list[tuple[str, float, float]] = []

    class Timer(event.Listener):  # type: ignore[misc]
        def on_start(self, ev: Any) -> None:
            stack.append((time.process_time(), [0.0]))

        def on_end(self, ev: Any) -> None:
            t0, inner = stack.pop()
            incl = time.process_time() - t0
            if stack:
                stack[-1][1][0] += incl
            f = ev.data["dispatcher"].py_func
            rows.append((f"{f.__module__}.{f.__qualname__}", incl - inner[0], incl))

    event.register("numba:compile", Timer())
    # the command line run as its console script runs it (a program in this child, not
    # an import: app.main imports app.bench for `ff3d bench`)
    sys.argv = ["ff3d", "plan", scene]
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            runpy.run_module("app.main", run_name="__main__", alter_sys=True)
            rc = 0
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
    if rc not in (0, 1):
        raise SystemExit(f"ff3d plan {scene}: exit {rc}")
    print(json.dumps(rows))


def kernel_lines(r: dict[str, Any], top: int = 12) -> list[str]:
    """The table's rows for :func:`kernel_compiles`."""
    out = [
        f"compiling, first plan after an install: {r['total_cpu_s']:.1f} s of CPU"
        f" ({r['numba_cpu_s']:.1f} s of it numba's own helpers); by kernel (own time,"
        " less its callees; with them in brackets):"
    ]
    for k in r["kernels"][:top]:
        n = k["specialisations"]
        out.append(
            f"  {k['name']:42s} {k['cpu_s']:6.2f} s  ({k['cpu_incl_s']:6.2f} s)"
            + (f"  {n} specialisations" if n > 1 else "")
        )
    rest = r["kernels"][top:]
    if rest:
        out.append(f"  {len(rest)} more kernels {sum(k['cpu_s'] for k in rest):6.2f} s")
    return out


def bench_startup(quick: bool) -> dict[str, Any]:
    """The command line's numbers (see the module docstring)."""
    repeats = 3 if quick else 7
    bytecode()
    plan = wall_times(["plan", "case1_ceiling"], repeats)
    imports = wall_times(["-c", PLAN_IMPORTS], repeats, cmd=[sys.executable])
    help_ = wall_times(["--help"], repeats)
    scenes = wall_times(["scenes"], repeats)
    return {
        "cli_plan": plan,
        "plan_imports": imports,
        "cli_help": help_,
        "cli_scenes": scenes,
        "first_run": first_run(["case1_ceiling"] if quick else None),
        "load_average": os.getloadavg()[0],
    }


def _first_run_lines(f: dict[str, Any]) -> list[str]:
    c, u = f["compile"], f["uncompiled"]
    out = [
        "  first run after the README's install (empty caches; the install's"
        f" `ff3d compile` {c['wall_s']:.1f} s wall, CPU {c['cpu_s']:.1f} s):",
    ]
    for name, t in f["scenes"].items():
        out.append(
            f"    ff3d plan {name:26s} {t['wall_s']:5.2f} s wall, CPU {t['cpu_s']:5.2f} s"
            "   (target <= 2 s)"
        )
    a, p = f["app"], f["api"]
    out += [
        f"    {'app, first start':36s} {a['verified_s']:5.2f} s to case 1 drawn and checked"
        f" (page served {a['served_s']:.2f} s, drawn {a['drawn_s']:.2f} s,"
        f" {a.get('compiles_here', 0)} compiles in its process)   (target <= 3 s)",
        f"    {'REST API, first start':36s} /health {p['health_s']:.2f} s, workers ready"
        f" {p['ready_s']:.2f} s, first POST /plan answered {p['first_plan_s']:.2f} s, a plan"
        f" then {p['plan_after_s'] * 1e3:.0f} ms",
        f"    {'without the compile (empty cache)':36s} ff3d plan case1_ceiling"
        f" {u['wall_s']:.1f} s wall, CPU {u['cpu_s']:.1f} s (numba compiles what it runs)",
    ]
    return out


def lines(r: dict[str, Any]) -> list[str]:
    """The table's rows for :func:`bench_startup`'s numbers."""
    if "error" in r:
        return ["command line: " + r["error"]]

    def row(label: str, t: dict[str, float], target: str) -> str:
        return (
            f"  {label:30s} {t['median_s']:6.2f} s median, {t['min_s']:5.2f} s fastest,"
            f" CPU {t['cpu_s']:5.2f} s   (target {target})"
        )

    return [
        f"command line (wall-clock of a fresh process; load average {r['load_average']:.1f}):",
        row("ff3d plan case1_ceiling", r["cli_plan"], "<= 0.8 s"),
        *(
            [row("  reference: its imports alone", r["plan_imports"], "-")]
            if "plan_imports" in r
            else []
        ),
        row("ff3d --help", r["cli_help"], "<= 0.3 s"),
        row("ff3d scenes", r["cli_scenes"], "<= 0.5 s"),
        *(_first_run_lines(r["first_run"]) if "first_run" in r else []),
    ]


__all__ = [
    "api_first_plan",
    "app_first_plan",
    "bench_startup",
    "bytecode",
    "first_run",
    "kernel_compiles",
    "kernel_lines",
    "lines",
    "wall_times",
]


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--kernels":
        _kernel_compiles_child(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "--app-first":
        _app_first_child(sys.argv[2])
    else:
        raise SystemExit("usage: python -m app.bench.startup --kernels|--app-first SCENE")
