"""Fixtures for the sweep tests: a short scene (the API's warm-up scene: 67 steps) in a
folder, and sweep files beside it."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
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
