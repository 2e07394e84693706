"""Shared fixtures and the rules of the suite.

- Every test process (each xdist worker) claims its own ROS domain, locked so parallel runs on
  the machine never cross-talk.  The compiled-code cache is shared: it is content-addressed and
  written atomically, so sharing is safe and saves compiles.
- No silent skips: a skipped test fails the run, unless its reason starts with ``hardware:``
  (e.g. a CPU without avx2 cannot run the AVX2 solver).  A missing rclpy or a missing node is a
  failure, never a skip.
- Hypothesis is derandomized (profile ``ci``, the default: every run draws the same examples, so
  a property test cannot pass one run and fail the next); ``APHI_HYPOTHESIS_PROFILE=random``
  explores new examples on request.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("random", derandomize=False)
settings.load_profile(os.environ.get("APHI_HYPOTHESIS_PROFILE", "ci"))

HARDWARE_SKIP = "hardware:"
"""The one accepted prefix of a skip reason."""

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


def short_push_yaml(name: str, *, description: str, duration: float, touch_times: tuple, push_from_s: float,
                    start_y: float = 2.4, touch_y: float = 2.55, force_y_n: float = -4.0, extra: str = "") -> str:
    """A short hybrid push (f_r,y = ``force_y_n``, -4 N) on the low wall in F_W, as a scenario
    file's text (the graph, launcher, live-goal and video tests' shared scenario).

    The tip starts at (0, ``start_y``, 1.5) m (``world.start_position``) and follows rest-to-rest
    quintics through y = ``touch_y`` (2.55 m: 5 cm behind the wall face) at each of ``touch_times``
    (s; the first is 0, where it is at the start; more than two hold it there; ``touch_y`` =
    ``start_y`` or one time: a hover); the push phase (the force reference's contact mode) starts
    at ``push_from_s``.  ``extra``: more parameter YAML, indented under ``ros__parameters`` (e.g. a
    ``sim:`` section)."""
    times = [float(t) for t in touch_times]
    ys = [start_y] + [touch_y] * (len(times) - 1)
    positions = ",  ".join(f"0.0, {y}, 1.5" for y in ys)
    return f"""/**:
  ros__parameters:
    scenario:
      name: {name}
      description: "{description}"
      controller: hybrid
      task: push
      wall: low
      duration: {duration}
      seed: 0
      waypoints:
        times: {times}
        positions: [{positions}]
        yaws_deg: {[0.0] * len(times)}
      force_steps:
        times: [0.0]
        forces: [0.0, {force_y_n}, 0.0]
      phases:
        names: [approach, push]
        times: [0.0, {push_from_s}]
    world:
      start_position: [0.0, {start_y}, 1.5]
{extra}"""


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


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skip is a failure unless the reason is the hardware's (see the module doc)."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        if not reason.removeprefix("Skipped: ").startswith(HARDWARE_SKIP):
            report.outcome = "failed"
            report.longrepr = f"skipped tests fail this suite (only '{HARDWARE_SKIP}' skips are allowed): {reason}"
