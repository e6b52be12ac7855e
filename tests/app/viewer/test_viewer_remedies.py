"""The Parameters tab's "Find a safe plan" (a real ViserServer in process): on the robot
zoo's Fanuc M-10iA, whose plan touches the ledge above its wall as written, the click
runs the remedies on the session's task worker, applies the first safe one as one edit
(the session's next plan is collision-free by the exact check) and says so; Undo takes
it back. On case 1, safe as it is, the click changes nothing and says so."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from app.viewer import AppHandle
from tests.app.conftest import wait_until

M10IA = Path(__file__).resolve().parents[2] / "data" / "zoo" / "fanuc_m10ia_wall.yaml"
#: Every remedy planned and checked (seconds; more on a busy machine).
SEARCH_S = 300.0


def _click(h: AppHandle) -> list[tuple[str | None, str]]:
    """Click "Find a safe plan" as viser dispatches a browser's; wait for its task."""
    seen: list[tuple[str | None, str]] = []
    h.session.on_task(lambda label: seen.append((label, threading.current_thread().name)))
    h.app.controls.parameters.safe_plan.value = True
    wait_until(lambda: len(seen) >= 2 and seen[-1][0] is None, timeout=SEARCH_S, what="the remedies")  # fmt: skip
    return seen


@pytest.mark.slow
def test_a_safe_plan_needs_no_remedy(app: AppHandle) -> None:
    r = app.session.wait(what="verify", timeout=SEARCH_S)
    before = app.session.scene
    seen = _click(app)
    assert seen[0][0] is not None and "remedies" in seen[0][0]
    assert seen[0][1].startswith("ff3d-task")
    assert "no remedy needed" in app.app.messages.markdown.content
    assert app.session.scene is before and app.session.generation == r.generation


@pytest.mark.slow
def test_a_colliding_plan_gets_the_first_safe_remedy_and_undo_takes_it_back(
    start: Callable[..., AppHandle],
) -> None:
    h = start(str(M10IA))
    r = h.session.wait(what="verify", timeout=SEARCH_S)
    assert r.traj is not None and r.traj.summary()["collisions"]  # as written
    written = h.session.scene
    _click(h)
    text = h.app.messages.markdown.content
    assert "Remedy 'damped_stiffer_spring'" in text and "planner.moment_mode = damped" in text
    scene = h.session.scene
    assert scene is not written and scene.planner.moment_mode == "damped"
    assert scene.planner.ksp > written.planner.ksp
    r = h.session.wait(what="verify", timeout=SEARCH_S)
    assert r.traj is not None and r.traj.scene is scene
    s = r.traj.summary()
    assert s["completed"] and s["collisions"] == []
    h.session.undo()
    assert h.session.scene.planner == written.planner
