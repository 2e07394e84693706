"""The simulator's period kernel (aphi_sim/core/period_kernel.c) against the Python loop, bit for bit:
a push into the thesis wall and into a rotated one (contact counted through numpy's product), with a
non-finite speed (the Python path), an over-speed and a thrust below gamma_min, across motion-capture captures and deliveries."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aphi_base.params import load_robot, load_sensors, load_world
from aphi_sim.core import period_kernel
from aphi_sim.core.simulator import Simulator
from hover_push_check import EePdController


def _numbers(blk) -> np.ndarray:
    """Every number of a PeriodSamples (times, readings, steps, deliveries, speeds, truth)."""
    parts = [blk.t, blk.readings.ravel(), blk.imu_steps, blk.ft_steps, blk.rotor_speed_hz.ravel()]
    for j, m in blk.mocap:
        parts += [[j, m.t_capture, m.t_delivery], m.p_world_body, m.q_world_body]
    parts += [np.ravel(v) for v in dataclasses.astuple(blk.truth) if v is not None]
    return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])


def _push(sim: Simulator, ctl: EePdController, wall, periods: int = 70):
    """Periods of 4 steps pushing the tip 2 cm into ``wall``; yields each block."""
    p_in = np.asarray(wall.point_m) + 0.02 * np.asarray(wall.normal_world)
    out = sim.reset(p_world_ee=np.asarray(wall.point_m) - 2e-3 * np.asarray(wall.normal_world))
    truth = out.truth
    for k in range(periods):
        g = np.clip(ctl.thrusts(ctl.wrench_body(truth, p_in)), ctl.tmin, ctl.tmax)
        w = np.tile(np.sqrt(g / sim.robot.rotors.thrust_coefficient), (4, 1))
        if k == 10:
            w[1, 2] = np.nan  # held (the Python path)
        if k == 11:
            w[2, 0], w[3, 1] = 1e4, 1.0  # clipped to w_max; below gamma_min, a thrust violation
        blk = sim.step_period_block(w)
        truth = blk.truth
        yield blk


@pytest.mark.parametrize("wall", ["low", "heading_30"])
def test_period_kernel_equals_the_python_loop(monkeypatch, wall):
    robot, world, sensors = load_robot(), load_world(wall=wall), load_sensors()
    fast = Simulator(robot, world, sensors, seed=2)
    monkeypatch.setattr(period_kernel, "ENABLED", False)
    slow = Simulator(robot, world, sensors, seed=2)
    assert fast._kernel is not None and slow._kernel is None
    ctl_a, ctl_b = EePdController(robot), EePdController(robot)
    for a, b in zip(_push(fast, ctl_a, world.wall), _push(slow, ctl_b, world.wall)):
        assert np.array_equal(_numbers(a), _numbers(b), equal_nan=True)
    counters = ("thrust_violations", "rejected_speeds", "contact_steps", "body_collision_steps")
    assert [getattr(fast, c) for c in counters] == [getattr(slow, c) for c in counters]
    assert fast.contact_steps > 100 and fast.rejected_speeds == 1 and fast.thrust_violations >= 1
    for name in ("qpos", "qvel", "qacc_warmstart", "sensordata"):
        assert np.array_equal(getattr(fast.data, name), getattr(slow.data, name))
    assert np.array_equal(_numbers(fast._last_block), _numbers(b))
    assert fast.last_output.t == slow.last_output.t
    assert np.array_equal(fast.last_output.imu.specific_force_body, slow.last_output.imu.specific_force_body)
