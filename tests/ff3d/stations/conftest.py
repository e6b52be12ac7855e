"""The stations' tests: the reach study's spawned processes (they stay up between
studies of one model, by design) shut down after each module, so that no test leaves
them to the run's exit."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from ff3d.stations.study import close_pool


@pytest.fixture(scope="module", autouse=True)
def _study_processes_closed() -> Iterator[None]:
    yield
    close_pool()
