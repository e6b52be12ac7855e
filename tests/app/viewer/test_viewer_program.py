"""The Export tab's "Download program" (a real ViserServer in process): the plan on
screen timed, its path checked between the samples and exported on the session's task
worker while the work line says so; the program that comes back (a KRL pair in a zip)
read back with the strict parser and held to the plan; a plan that collides, and a
setting the controller refuses, are messages saying why."""

from __future__ import annotations

import dataclasses
import io
import threading
import zipfile
from typing import Any

import numpy as np
import pytest

from app.viewer import AppHandle
from app.viewer.controls.export import PROGRAM_FORMATS
from ff3d.export.writers import formats
from tests.app.conftest import wait_until
from tests.ff3d.export.parsers import parse_krl

#: The time law, the check between the samples and the export of case 1 (a few
#: seconds; more on a busy machine).
EXPORT_S = 300.0


def _click_download(h: AppHandle, fmt: str) -> list[tuple[Any, ...]]:
    """Pick ``fmt`` and click "Download program" (no browser: the bytes are kept); wait
    for the task; what the task listeners saw: (label, thread, work line)."""
    seen: list[tuple[Any, ...]] = []
    h.session.on_task(lambda label: seen.append((label, threading.current_thread().name, h.app.work.work)))  # fmt: skip
    c = h.app.controls.export
    c.program_format.value = fmt
    c.program_button.value = True  # the click, as viser dispatches a browser's
    wait_until(lambda: len(seen) >= 2 and seen[-1][0] is None, timeout=EXPORT_S, what="the export task")  # fmt: skip
    return seen


@pytest.mark.slow
def test_download_program_runs_on_the_task_worker_and_reads_back(app: AppHandle) -> None:
    r = app.session.wait(what="verify", timeout=EXPORT_S)
    app.app.wait_drawn(r.generation)
    traj = app.session.latest.traj
    assert traj is not None
    seen = _click_download(app, "krl")
    label, thread, work = seen[0]
    assert work.text == f"{label}…"
    assert thread.startswith("ff3d-task") and thread != threading.current_thread().name
    assert work.kind == "working" and "Timing the plan" in work.text and "krl" in work.text
    assert app.app.work.refresh().kind == "ready"  # the line goes back when it is done
    assert app.app.actions.last_program is not None
    d, gen = app.app.actions.last_program
    assert gen == r.generation and d.filename == "ff3d_case1_ceiling.zip"
    z = zipfile.ZipFile(io.BytesIO(d.data))
    assert sorted(z.namelist()) == ["ff3d_case1_ceiling.dat", "ff3d_case1_ceiling.src"]
    p = parse_krl(z.read("ff3d_case1_ceiling.src").decode(), z.read("ff3d_case1_ceiling.dat").decode())  # fmt: skip
    q = np.deg2rad(p.targets)
    assert len(q) == d.summary["targets"] and d.summary["samples"] == traj.n_steps
    np.testing.assert_allclose(q[[0, -1]], traj.joints[[0, -1]], atol=2e-6)
    assert d.summary["forced"] == [] and d.summary["duration_s"] > 0
    assert "Exported ff3d_case1_ceiling.zip" in app.app.messages.markdown.content


@pytest.mark.slow
def test_a_refused_program_says_why(app: AppHandle) -> None:
    session = app.session
    # a setting the controller cannot address: URScript's outputs are 0..7
    session.edit(lambda s: s.replace(export=dataclasses.replace(s.export, spray_output=9)), "output 9")  # fmt: skip
    session.wait(what="verify", timeout=EXPORT_S)
    _click_download(app, "urscript")
    text = app.app.messages.markdown.content
    assert "Download program" in text and "export.spray_output" in text and "0..7" in text
    # case 1 without its fields: the stream hits the ceiling's beams
    session.edit(lambda s: s.replace(planner=dataclasses.replace(s.planner, fields=False)), "fields off")  # fmt: skip
    r = session.wait(what="verify", timeout=EXPORT_S)
    assert r.traj is not None and r.traj.summary()["collisions"]
    _click_download(app, "rapid")
    text = app.app.messages.markdown.content
    assert "failed its checks" in text and "collision" in text
    assert app.app.actions.last_program is None


def test_the_dropdown_lists_the_registered_formats() -> None:
    assert PROGRAM_FORMATS == tuple(formats())
