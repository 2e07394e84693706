"""Shared fixtures.  Every test process (each xdist worker) claims its own ROS domain, locked so
parallel runs on the machine never cross-talk.  The compiled-code cache is shared: it is
content-addressed and written atomically, so sharing is safe and saves compiles."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


def _node_modules() -> dict[str, str]:
    """Node name -> module, from the installed console scripts (setup.py is the one source)."""
    import importlib.metadata

    scripts = importlib.metadata.distribution("aphi").entry_points
    return {ep.name: ep.module for ep in scripts if ep.group == "console_scripts" and ep.name != "aphi"}


NODE_MODULES = _node_modules()

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# xdist workers inherit the controller process's environment, so a domain claimed there would be
# shared by every worker (cross-talk between graphs); each process claims its own unless the
# user fixed one explicitly (ROS_DOMAIN_ID set and not by us).
if "ROS_DOMAIN_ID" not in os.environ or os.environ.get("APHI_TEST_DOMAIN_PID") not in (None, str(os.getpid())):
    from aphi.tools.ros_env import claim_domain_id

    _DOMAIN = claim_domain_id()  # held (file lock) for the life of this test process
    os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN.domain_id)
    os.environ["APHI_TEST_DOMAIN_PID"] = str(os.getpid())
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def robot():
    from aphi_base.params import load_robot

    return load_robot(CONFIG / "robot.yaml")


@pytest.fixture(scope="session")
def sensors():
    from aphi_base.params import load_sensors

    return load_sensors(CONFIG / "sensors.yaml")


@pytest.fixture(scope="session")
def world():
    from aphi_base.params import load_world

    return load_world(CONFIG / "world.yaml")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
