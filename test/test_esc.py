"""EscModel: first-order speed loop with the SPEC acceleration bounds and speed limits."""
import math

import numpy as np
import pytest

from aphi_control.core.esc import EscModel
from aphi_base.params import load_robot
from aphi_base.rotor_limits import speed_accel_bounds

DT = 0.001


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_rate_bounds_hold_at_every_step_for_random_step_commands(robot):
    rng = np.random.default_rng(1)
    esc = EscModel(robot)
    esc.reset(60.0)
    w_min, w_max = robot.rotors.speed_min_hz, robot.rotors.speed_max_hz
    cmd = np.full(6, 60.0)
    w = esc.speed_hz
    for k in range(3000):
        if k % 150 == 0:  # a new random step command, sometimes outside the limits
            cmd = rng.uniform(0.0, 130.0, size=6)
        w_new = esc.step(cmd, DT)
        lo, hi = speed_accel_bounds(robot, w)
        rate = (w_new - w) / DT
        assert np.all(rate >= lo - 1e-6) and np.all(rate <= hi + 1e-6)
        assert np.all(w_new >= w_min - 1e-12) and np.all(w_new <= w_max + 1e-12)
        w = w_new
    assert esc.rejected_commands == 0


def test_first_order_response_with_time_constant_tau(robot):
    esc = EscModel(robot)
    esc.reset(60.0)
    tau = robot.esc.time_constant_s
    n = int(round(tau / DT))
    for _ in range(n):  # a 1 Hz step: 50 Hz/s initial rate, well inside the bounds
        w = esc.step(np.full(6, 61.0), DT)
    assert w == pytest.approx(np.full(6, 61.0 - math.exp(-1.0)), abs=1e-9)
    for _ in range(10 * n):
        w = esc.step(np.full(6, 61.0), DT)
    assert w == pytest.approx(np.full(6, 61.0), abs=1e-3)


def test_large_step_is_acceleration_limited(robot):
    esc = EscModel(robot)
    esc.reset(40.0)
    w0 = esc.speed_hz
    w1 = esc.step(np.full(6, 100.0), DT)
    _, hi = speed_accel_bounds(robot, w0)
    assert w1 == pytest.approx(w0 + hi * DT)  # the bound, not (cmd - w) / tau = 3000 Hz/s
    w2 = esc.step(np.full(6, 20.0), DT)
    lo, _ = speed_accel_bounds(robot, w1)
    assert w2 == pytest.approx(w1 + lo * DT)


def test_speed_clipped_at_the_limits_while_armed(robot):
    esc = EscModel(robot)
    esc.reset(60.0)
    for _ in range(3000):
        w = esc.step(np.full(6, 500.0), DT)
    assert w == pytest.approx(np.full(6, robot.rotors.speed_max_hz))
    for _ in range(3000):
        w = esc.step(np.full(6, -50.0), DT)
    assert w == pytest.approx(np.full(6, robot.rotors.speed_min_hz))
    assert np.all(esc.command_hz == robot.rotors.speed_min_hz)


def test_non_finite_commands_hold_the_previous_command_and_are_counted(robot):
    esc = EscModel(robot)
    esc.reset(60.0)
    esc.step(np.full(6, 70.0), DT)
    cmd = np.array([np.nan, 50.0, np.inf, 50.0, -np.inf, 50.0])
    for _ in range(2000):
        w = esc.step(cmd, DT)
    assert esc.rejected_commands == 3 * 2000
    assert np.all(np.isfinite(w))
    assert w[[0, 2, 4]] == pytest.approx(np.full(3, 70.0), abs=1e-3)
    assert w[[1, 3, 5]] == pytest.approx(np.full(3, 50.0), abs=1e-3)


def test_disarm_coasts_to_zero_within_the_deceleration_bound_and_arm_spins_up(robot):
    esc = EscModel(robot)
    esc.reset(80.0)
    esc.disarm()
    w = esc.speed_hz
    for _ in range(3000):
        w_new = esc.step(np.full(6, 80.0), DT)  # ignored while disarmed
        lo, _ = speed_accel_bounds(robot, w)
        assert np.all((w_new - w) / DT >= lo - 1e-6) and np.all(w_new <= w + 1e-12)
        w = w_new
    assert np.all(w == 0.0)
    esc.arm()
    for _ in range(2000):
        w_new = esc.step(np.full(6, 30.0), DT)
        _, hi = speed_accel_bounds(robot, w)
        assert np.all((w_new - w) / DT <= hi + 1e-6)
        w = w_new
    assert w == pytest.approx(np.full(6, 30.0), abs=1e-3)
