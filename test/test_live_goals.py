"""The live goals of the maneuver (aphi_control/core/live_goals.py), pure."""
from __future__ import annotations

import math

import numpy as np
import pytest

from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi_control.core import live_goals


def _script():
    return WaypointTrajectory(
        [Waypoint(0.0, (0.0, 0.0, 1.5)), Waypoint(6.0, (0.0, 2.3, 1.5)), Waypoint(14.0, (0.0, 2.55, 1.5)),
         Waypoint(24.0, (0.0, 2.55, 1.5)), Waypoint(27.0, (0.0, 2.3, 1.5))],
        [(0.0, (0.0, -4.0, 0.0)), (24.0, (0.0, 0.0, 0.0))],
        [(0.0, "approach"), (11.0, "push"), (24.0, "retract")])


def test_goal_pose_starts_at_the_reference_and_rests_at_the_goal():
    active = _script()
    t = 3.0
    p_now = active.sample(t)[0]
    goal = live_goals.goal_pose(active, t, (0.5, 1.0, 2.0), 0.3, speed_mps=0.1, min_duration_s=2.0)
    np.testing.assert_allclose(goal.sample(t)[0], p_now)
    dist = float(np.linalg.norm(np.subtract((0.5, 1.0, 2.0), p_now)))
    end = t + max(2.0, dist / 0.1)
    assert goal.end_time == pytest.approx(end)
    p, v, a, yaw = goal.sample(end + 1.0)
    np.testing.assert_allclose(p, (0.5, 1.0, 2.0))
    assert np.allclose(v, 0) and yaw == pytest.approx(0.3)
    np.testing.assert_allclose(goal.force(t + 1.0), active.force(t))  # the force reference stays
    assert goal.phase(t) == live_goals.GOAL_PHASE


def test_force_reference_replaces_only_the_force_from_now():
    active = _script()
    f = live_goals.force_reference(active, 15.0, (0.0, -6.0, 0.0))
    np.testing.assert_allclose(f.force(14.9), (0.0, -4.0, 0.0))
    np.testing.assert_allclose(f.force(15.0), (0.0, -6.0, 0.0))
    np.testing.assert_allclose(f.force(30.0), (0.0, -6.0, 0.0))  # later scenario steps replaced
    for t in (0.0, 7.0, 15.0, 26.0):
        np.testing.assert_allclose(f.sample(t)[0], active.sample(t)[0])


def test_phase_replays_the_script_from_its_start_shifted_to_now():
    script = _script()
    t = 2.0
    r = live_goals.phase(script, script, t, "retract")
    np.testing.assert_allclose(r.sample(t)[0], script.sample(t)[0])
    np.testing.assert_allclose(r.sample(t + 3.0)[0], (0.0, 2.3, 1.5))  # retract took 3 s in the script
    assert r.phase(t) == "retract" and r.end_time == pytest.approx(t + 3.0)
    np.testing.assert_allclose(r.force(t), script.force(24.0))
    with pytest.raises(live_goals.GoalError, match="slide"):
        live_goals.phase(script, script, t, "slide")


def test_surface_goals_and_bad_goals():
    p, yaw = live_goals.surface_to_world((0.1, -0.05, 1.5), 0.2, (0.0, 2.5, 0.0), np.eye(3))
    np.testing.assert_allclose(p, (0.1, 2.45, 1.5))
    assert yaw == pytest.approx(0.2)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # F_S yawed by 90 deg
    assert live_goals.surface_to_world((0, 0, 0), 0.0, (0, 0, 0), R)[1] == pytest.approx(math.pi / 2)
    with pytest.raises(live_goals.GoalError, match="not finite"):
        live_goals.goal_pose(_script(), 1.0, (0.0, math.nan, 1.0), 0.0, speed_mps=0.1, min_duration_s=1.0)
    with pytest.raises(live_goals.GoalError, match="not finite"):
        live_goals.force_reference(_script(), 1.0, (0.0, math.inf, 0.0))
