"""Shared fixtures: the kernels compiled once for the whole run, a seeded generator and
the paper's robot."""

from __future__ import annotations

import faulthandler
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ff3d.data import robot_urdf
from ff3d.kinematics.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "artifacts"

# The tests send SIGINT (Ctrl-C) to the servers and sweeps they start. A pytest run in the
# background of a shell without job control (`nohup ... &`) inherits SIGINT ignored, and
# its children would too (an ignored signal stays ignored across exec): Ctrl-C restored.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# A crash of the run itself (a fault or an abort in a library's C code, in any thread)
# leaves every thread's stack in this file: pytest's own fault handler writes to the
# standard error it captures around each test, which the crash then loses (.ci/run
# prints the file when the run fails). Not in a pytest-xdist worker: its controller
# reports a crashed worker.
FATAL_LOG = ARTIFACTS / "fatal-signal.txt"
if "PYTEST_XDIST_WORKER" not in os.environ:
    ARTIFACTS.mkdir(exist_ok=True)
    _fatal = open(FATAL_LOG, "w")  # open until the process ends
    faulthandler.enable(file=_fatal, all_threads=True)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    """Every kernel compiled into numba's cache before the first test, as the install's
    ``ff3d compile`` does (the README runs it before the tests: then this only loads
    them): each process the tests start (command lines, API workers, apps) loads them
    instead of compiling its own."""
    subprocess.run(
        [sys.executable, "-m", "app.main", "compile"], cwd=ROOT, check=True, timeout=900,
        stdout=subprocess.DEVNULL,
    )  # fmt: skip


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot(robot_urdf("denso_vs6556"))


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


#: How long the run may take to exit after its summary, s, before the guard below ends it.
EXIT_GRACE_S = 120.0


def _leftovers() -> list[str]:
    """What this run still has going that would keep it from exiting: child processes
    and non-daemon threads (besides the main one)."""
    import multiprocessing
    import threading

    rows = [f"child process {p.pid} ({p.name})" for p in multiprocessing.active_children()]
    rows += [
        f"thread {t.name!r}"
        for t in threading.enumerate()
        if t is not threading.main_thread() and not t.daemon and t.is_alive()
    ]
    return rows


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    """Say what the tests left running, and make sure the run ends: a test that leaves
    a thread or a pool blocked would otherwise hold the interpreter's exit (which joins
    them) forever, after a summary that says every test passed. Past ``EXIT_GRACE_S`` the
    guard prints every thread's stack and exits with the run's own status."""
    import threading

    if hasattr(config, "workerinput"):  # a pytest-xdist worker: its controller ends it
        return
    left = _leftovers()
    if left:
        sys.stderr.write("tests left running at exit: " + "; ".join(left) + "\n")
    status = int(getattr(config, "_ff3d_exitstatus", 0))

    def guard() -> None:
        time.sleep(EXIT_GRACE_S)
        sys.stderr.write(
            f"the run did not exit {EXIT_GRACE_S:.0f} s after its summary (its status"
            f" stands: {status}); what held it:\n"
        )
        faulthandler.dump_traceback(all_threads=True)
        sys.stderr.flush()
        os._exit(status)

    threading.Thread(target=guard, name="ff3d-exit-guard", daemon=True).start()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    session.config._ff3d_exitstatus = int(exitstatus)  # type: ignore[attr-defined]
