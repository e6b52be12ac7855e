""" "Download program" in a real browser (Debian's Chromium driven by Playwright): the
click in the Export tab reaches the app, the program is timed, checked and exported on
the session's task worker, and the file arrives in the tab as a download (viser's
``send_file_download``): the RAPID module read back with the strict parser."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.bench.chromium import CHROMIUM, chromium
from app.viewer import AppHandle
from tests.app.test_browser import PAGE_TIMEOUT_MS, open_page
from tests.ff3d.export.parsers import parse_rapid

pytestmark = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="no /usr/bin/chromium: install Debian's chromium: apt-get install -y chromium",
    ),
]


@pytest.fixture
def browser() -> Iterator[Any]:
    pytest.importorskip("playwright.sync_api")
    with chromium() as ctx:
        yield ctx


def test_the_program_arrives_in_the_tab_as_a_download(browser: Any, app: AppHandle) -> None:
    r = app.session.wait(what="verify", timeout=PAGE_TIMEOUT_MS / 1e3)
    assert r.traj is not None
    page = open_page(browser, app, 1)
    page.get_by_role("tab", name="Export").click()
    with page.expect_download(timeout=PAGE_TIMEOUT_MS) as info:
        page.get_by_role("button", name="Download program").click()
    download = info.value
    assert download.suggested_filename == "ff3d_case1_ceiling.mod"
    text = Path(download.path()).read_text()
    parsed = parse_rapid(text)
    assert app.app.actions.last_program is not None
    d, _ = app.app.actions.last_program
    assert text.encode() == d.data and len(parsed.targets) == d.summary["targets"]
    np.testing.assert_allclose(np.deg2rad(parsed.targets[[0, -1]]), r.traj.joints[[0, -1]], atol=2e-6)  # fmt: skip
