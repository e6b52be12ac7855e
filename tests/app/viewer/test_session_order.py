"""The session's listeners hear a generation's plan before its exact check: the planner
and the checker publish on two threads, and a plan heard after its own check would be
drawn over it (the check lost, its chart blank, the status "checking" for good)."""

from __future__ import annotations

import threading
import time

import pytest

from app.viewer.session import PlanResult, Session
from ff3d.data import scene_file
from ff3d.scene import load_scene


@pytest.mark.slow
def test_a_plan_is_heard_before_its_check_even_when_its_listener_is_slow() -> None:
    heard: list[tuple[int, str]] = []
    checked = threading.Event()

    def listener(result: PlanResult, what: str) -> None:
        if what == "plan":
            time.sleep(0.5)  # the check (tens of ms) is done long before this returns
        heard.append((result.generation, what))
        if what == "verify":
            checked.set()

    session = Session(load_scene(scene_file("case1_ceiling")), compare=False, start=False)
    session.subscribe(listener)
    session.start()
    try:
        assert checked.wait(120), "no check was heard"
    finally:
        session.close()
    gen = heard[0][0]
    assert [w for g, w in heard if g == gen][:2] == ["plan", "verify"], heard
