"""aphi.experiments.euler_reach (issue 14 item 3): the platform's hover tilt limits and the two
attitude models' predictions there."""
import math

import numpy as np

from aphi.experiments import euler_reach as er
from aphi_control.core.nmpc_config import load_nmpc


def test_hover_tilt_limits_and_the_predictions_there(robot):
    t_max = load_nmpc(controller="hybrid").thrust_max_n
    assert er.can_hover_at(robot, 0, 0.0, t_max) and er.can_hover_at(robot, 1, math.radians(10.0), t_max)
    assert not er.can_hover_at(robot, 0, math.radians(20.0), t_max)
    assert not er.can_hover_at(robot, 1, math.radians(15.0), t_max)
    assert not er.can_hover_at(robot, 1, math.radians(10.0), 6.0)  # a lower thrust bound holds less tilt
    # far from the Euler singularity there, both predictions are the rigid body's to < 1e-3 deg;
    # near it (85 deg pitch) the Euler model's is two orders of magnitude worse
    omega = np.radians([0.0, 0.0, er.YAW_RATE_DPS])
    near = er.prediction_errors_deg(robot, np.radians([15.5, 11.0, 170.0]), omega, 10, 0.1, 1)
    far = er.prediction_errors_deg(robot, np.radians([0.0, 85.0, 170.0]), omega, 10, 0.1, 1)
    assert max(near.values()) < 1e-3 and far["quaternion"] < 1e-3 < 1e-2 < far["euler"]
