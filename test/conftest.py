"""Shared fixtures.  Every test process gets its own ROS domain and a private compiled-code cache
location is NOT used (the cache is content-addressed, sharing it is safe and saves compiles)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
_worker_index = int(_worker[2:]) if _worker.startswith("gw") and _worker[2:].isdigit() else 0
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + (os.getpid() % 50) * 2 + _worker_index % 2))
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def robot():
    from aphi_control.core.params import load_robot

    return load_robot(CONFIG / "robot.yaml")


@pytest.fixture(scope="session")
def sensors():
    from aphi_control.core.params import load_sensors

    return load_sensors(CONFIG / "sensors.yaml")


@pytest.fixture(scope="session")
def world():
    from aphi_control.core.params import load_world

    return load_world(CONFIG / "world.yaml")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
