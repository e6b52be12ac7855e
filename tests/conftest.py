"""Shared fixtures: a seeded generator and the paper's robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ff3d.data import robot_urdf
from ff3d.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "artifacts"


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
