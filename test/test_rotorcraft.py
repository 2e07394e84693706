"""The rotorcraft rule (aphi_control/core/rotorcraft.py) on its own: ESC, soft start, input watchdog
(trip, ramp, disarm, recovery), rate watchdogs and rotor-failure detection.  The rotorcraft node and
the in-process loop both run this object; the graph tests check the node's lockstep around it."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_control.core.rotorcraft import (RUNNING, STARTING, STOPPED, WATCHDOG, Rotorcraft, RotorcraftParams,
                                          load_rotorcraft_params)

T_S, DT = 0.004, 0.001


def params(**changes) -> RotorcraftParams:
    p = load_rotorcraft_params(control_period_s=T_S, physics_step_s=DT, imu_rate_hz=1000.0)
    return dataclasses.replace(p, **changes)


def run(rc: Rotorcraft, t0: float, t1: float, cmd=None, imu: bool = True):
    """Periods t0 <= t < t1 with command ``cmd(t)`` (None: no command), IMU samples at 1 kHz."""
    out = []
    for k in range(int(round(t0 / T_S)), int(round(t1 / T_S))):
        t = k * T_S
        if imu:
            for j in range(4):
                rc.note_imu(t - T_S + (j + 1) * DT)
        c = cmd(t) if cmd is not None else None
        if c is not None:
            rc.note_command(t)
        out.append((t, rc.period(t, c)))
    return out


def test_packaged_parameters_and_their_checks():
    p = params()
    assert (p.watchdog_timeout_s, p.ramp_down_s, p.start_armed, p.steps_per_period) == (0.5, 1.0, True, 4)
    with pytest.raises(ConfigError, match="control_period_s"):
        params(control_period_s=0.0045)
    with pytest.raises(ConfigError, match="watchdog_timeout_s"):
        params(watchdog_timeout_s=0.0)
    from aphi_base.config_reader import packaged_parameters
    from aphi_control.core.rotorcraft import rotorcraft_params_from

    cfg = packaged_parameters("rotorcraft")
    cfg["rotorcraft"]["rate_window"] = 0.0005  # shorter than one IMU period: no sample to count
    with pytest.raises(ConfigError, match="rotorcraft.rate_window") as exc:
        rotorcraft_params_from(cfg, "test.yaml")
    assert "imu" in str(exc.value)


def test_running_tracks_the_command_through_the_esc(robot):
    rc = Rotorcraft(robot, params())
    assert rc.state == RUNNING and rc.armed
    np.testing.assert_allclose(rc.esc.speed_hz, rc.hover_hz)
    speeds = rc.period(0.0, rc.hover_hz + 5.0)
    assert speeds.shape == (4, robot.rotors.count)
    assert np.all(np.diff(speeds[:, 0]) > 0) and np.all(speeds[:, 0] < rc.hover_hz[0] + 5.0)  # first order
    assert rc.counters["commands"] == 1 and rc.t_last_command == 0.0


def test_input_watchdog_trips_ramps_to_w_min_then_disarms(robot):
    rc = Rotorcraft(robot, params())
    w0 = rc.hover_hz
    run(rc, 0.0, 0.1, cmd=lambda t: w0)
    last = 0.1 - T_S
    assert not rc.stale(last + 0.5) and rc.stale(last + 0.5 + T_S)
    run(rc, 0.1, last + 0.5 + T_S)  # commands stop: not stale yet
    assert rc.state == RUNNING and rc.counters["watchdog_trips"] == 0
    t_trip = last + 0.5 + T_S
    run(rc, t_trip, t_trip + T_S)
    assert rc.state == WATCHDOG and rc.counters["watchdog_trips"] == 1
    assert any(e.kind == "watchdog_trip" and e.level == "ERROR" for e in rc.events)
    run(rc, t_trip + T_S, t_trip + 0.5)
    np.testing.assert_allclose(rc.cmd_hz, w0 + (0.5 - T_S) / 1.0 * (rc.w_min - w0), rtol=1e-9)  # linear ramp
    assert rc.armed
    run(rc, t_trip + 0.5, t_trip + 1.0 + T_S)
    assert not rc.armed and rc.state == WATCHDOG  # ramp complete: disarmed, latched
    np.testing.assert_allclose(rc.cmd_hz, rc.w_min)
    coast = run(rc, t_trip + 1.0 + T_S, t_trip + 1.5, cmd=lambda t: w0)  # a command no longer revives it
    assert rc.state == WATCHDOG and not rc.armed and coast[-1][1][-1, 0] < rc.w_min
    assert not rc.takes_commands() and rc.counters["watchdog_recoveries"] == 0


def test_a_fresh_command_ends_the_ramp_and_a_nonfinite_one_is_refused(robot):
    rc = Rotorcraft(robot, params())
    run(rc, 0.0, 0.1, cmd=lambda t: rc.hover_hz)
    run(rc, 0.1, 0.7)
    assert rc.state == WATCHDOG
    rc.period(0.7, np.full(robot.rotors.count, math.nan))  # refused: does not end the ramp
    assert rc.state == WATCHDOG and rc.counters["rejected_commands"] == 1
    rc.period(0.704, np.full(robot.rotors.count, 60.0))
    assert rc.state == RUNNING and rc.counters["watchdog_recoveries"] == 1
    np.testing.assert_array_equal(rc.cmd_hz, np.full(robot.rotors.count, 60.0))
    rc.period(0.708, np.zeros(3))  # wrong shape: refused too
    assert rc.counters["rejected_commands"] == 2


def test_soft_start_from_stopped_then_commands(robot):
    rc = Rotorcraft(robot, params(start_armed=False))
    assert rc.state == STOPPED and not rc.armed and not rc.takes_commands()
    assert np.all(rc.period(0.0, rc.hover_hz) == 0.0)  # stopped: the command is not taken
    assert rc.start(0.004).startswith("soft start")
    assert rc.state == STARTING and rc.armed
    run(rc, 0.004, 0.004 + robot.esc.soft_start_duration_s / 2, cmd=lambda t: rc.hover_hz)
    assert rc.state == STARTING and rc.counters["commands"] == 0  # commands ignored while starting
    run(rc, 0.004 + robot.esc.soft_start_duration_s / 2, 0.004 + robot.esc.soft_start_duration_s + T_S)
    assert rc.state == RUNNING
    np.testing.assert_allclose(rc.esc.speed_hz, rc.w_min, atol=0.5)
    assert rc.start(3.0) == "already running"
    assert rc.stop().startswith("disarmed") and rc.state == STOPPED and not rc.armed


def test_rate_watchdogs_judge_imu_and_commands(robot):
    rc = Rotorcraft(robot, params())
    run(rc, 0.0, 0.3, cmd=lambda t: rc.hover_hz)
    assert not rc.imu_rate.low and not rc.command_rate.low and rc.counters["imu_rate_trips"] == 0
    rc.events.clear()
    run(rc, 0.3, 0.6, cmd=lambda t: rc.hover_hz, imu=False)  # the IMU stream dies
    assert rc.imu_rate.low and rc.counters["imu_rate_trips"] == 1 and not rc.command_rate.low
    assert [e.kind for e in rc.events] == ["rate_low"] and "imu" in rc.events[0].text
    run(rc, 0.6, 0.9, cmd=lambda t: rc.hover_hz)
    assert not rc.imu_rate.low and rc.imu_rate.recoveries == 1


def test_a_rotor_off_after_the_esc_is_detected(robot):
    class Off:
        def __init__(self):
            self.steps = 0

        def apply(self, t, w):
            if t >= 0.2 - 1e-9:
                w[4] = 0.0
                self.steps += 1
            return w

    rc = Rotorcraft(robot, params(), rotor_loss=Off())
    run(rc, 0.0, 0.3, cmd=lambda t: rc.hover_hz)
    rotor, t_detect = rc.failure
    assert rotor == 4 and 0.21 - 1e-9 <= t_detect <= 0.213
    assert rc.counters["rotor_failures"] == 1 and any(e.kind == "rotor_failure" for e in rc.events)
    rc.reset()
    assert rc.failure is None and rc.counters["rotor_failures"] == 0 and rc.state == RUNNING
