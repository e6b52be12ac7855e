"""A process that multiprocessing started (a server's stations job) and that ran a study
on two processes ends when its work does: the study's pool, which stays up between
studies, is shut down by multiprocessing's exit (which runs no ``atexit`` hook but joins
every child), so neither that process nor whoever joins it waits forever. And when that
process is killed (a job cancelled, a server killed), its study's processes end too."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from pathlib import Path

import pytest

from ff3d.scene import scene_from_dict
from ff3d.stations.place import place

from .test_reach_place_cover import wall_doc


def _study_on_two_processes(out: multiprocessing.Queue, linger: bool = False) -> None:  # type: ignore[type-arg]
    from ff3d.stations import study

    placed = place(scene_from_dict(wall_doc(grid_m=0.05)), workers=2)  # 40 bases
    out.put(placed.workers)
    if linger:  # the pool's processes up between studies: their pids, then wait
        assert study._POOL.executor is not None
        out.put(sorted(study._POOL.executor._processes))
        time.sleep(600)


def _alive(pid: int) -> bool:
    """``pid`` runs (not gone, not a zombie nobody reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


@pytest.mark.slow
def test_a_job_process_that_studied_on_two_processes_exits() -> None:
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    proc = ctx.Process(target=_study_on_two_processes, args=(out,), daemon=False)
    proc.start()
    try:
        assert out.get(timeout=300) == 2  # the study ran on two processes
        proc.join(timeout=60)
        assert proc.exitcode == 0, "the job's process did not end after its study"
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join()


@pytest.mark.slow
def test_a_killed_job_process_takes_its_studys_processes_along() -> None:
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    proc = ctx.Process(target=_study_on_two_processes, args=(out, True), daemon=False)
    proc.start()
    try:
        assert out.get(timeout=300) == 2
        pids = out.get(timeout=60)
        assert pids and all(_alive(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)  # as a cancelled job's or a killed server's
        proc.join(timeout=30)
        deadline = time.monotonic() + 30
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids), f"the study's processes {pids} outlived it"
    finally:
        if proc.is_alive():
            proc.kill()
            proc.join()
