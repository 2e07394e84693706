"""The C kernels of the 1 kHz path (aphi_control/core/rate_kernel.c) against their Python twins,
bit for bit, and the simulator's block output against its per-step output.

Each twin runs the same inputs through the block method with the kernels on and with them off
(``rate_kernel.ENABLED = False``: the per-sample Python code), and checks that the kernel did the
work (the per-sample Python method was called only for the samples the kernel leaves to it).
"""
from __future__ import annotations

import numpy as np
import pytest

from aphi_control.core import rate_kernel
from aphi_control.core.estimator import Eskf, load_estimator_params
from aphi_control.core.ft_filter import FtFilter, load_ft_filter_params
from aphi_control.core.rotorcraft import Rotorcraft, load_rotorcraft_params


def _counting(monkeypatch, cls, name):
    calls = []
    original = getattr(cls, name)

    def wrapped(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(cls, name, wrapped)
    return calls


def _imu_blocks(seed=0, periods=600):
    rng = np.random.default_rng(seed)
    for k in range(periods):
        ts = 0.001 * (4 * k + np.arange(1, 5))
        f = np.array([0.3, -0.2, 9.81]) + 0.05 * rng.standard_normal((4, 3))
        w = 0.3 * rng.standard_normal((4, 3))
        if k == 100:
            f[2, 0] = np.nan  # rejected: the Python path counts it
        if k == 200:
            ts[1] = ts[0]  # not after the previous sample
        yield k, ts, f, w


def _run_eskf(enabled, monkeypatch):
    monkeypatch.setattr(rate_kernel, "ENABLED", enabled)
    est = Eskf(load_estimator_params())
    est.initialize(0.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])
    for k, ts, f, w in _imu_blocks():
        est.predict_block(ts, f, w)
        if k % 3 == 0:  # a delayed capture re-integrates the stored samples
            est.update_mocap(ts[-1] - 0.012, [1e-4 * k, 0.0, 1.0], [1.0, 2e-4, -1e-4, 0.0])
    return est


def test_eskf_predict_block_matches_the_python_path(monkeypatch):
    ref = _run_eskf(False, monkeypatch)
    calls = _counting(monkeypatch, Eskf, "predict")
    fast = _run_eskf(True, monkeypatch)
    # the two rejected samples and the two that found the history buffer full (it compacts): the
    # 2396 other accepted samples went through C
    assert len(calls) == 4
    assert fast.imu_rejected == ref.imu_rejected == 2 and fast._m == ref._m
    assert np.array_equal(fast._h, ref._h)
    a, b = ref.state(), fast.state()
    for key in ("p_world_body", "v_world_body", "q_world_body", "omega_body", "accel_world", "covariance"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert (a.t, a.valid, a.mocap_accepted) == (b.t, b.valid, b.mocap_accepted)


def _run_ft(enabled, monkeypatch):
    monkeypatch.setattr(rate_kernel, "ENABLED", enabled)
    ft = FtFilter(load_ft_filter_params())
    ft.tare(40)
    rng = np.random.default_rng(1)
    R = np.array([[0.995, -0.0998, 0.0], [0.0998, 0.995, 0.0], [0.0, 0.0, 1.0]])
    R_S = np.array([[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]])
    outs = []
    for k in range(500):
        ts = 0.001 * (4 * k + np.arange(1, 5))
        f = np.array([0.1, -3.0, 1.0]) + 0.5 * rng.standard_normal((4, 3))
        tq = 0.01 * rng.standard_normal((4, 3))
        if k == 100:
            f[1, 1] = 60.0  # a spike
        if k == 150:
            f[2, 0] = np.nan
        if k == 200:
            f[:, 2] = 200.0  # saturated, and a lasting step
        if k == 250:
            ts[3] = np.nan
        ft.update_block(ts, f, tq, R, R_S if k % 2 else None)
        o = ft.output()
        outs.append((o.t, o.f_contact_surface.tolist(), o.f_contact_surface_raw.tolist(), o.torque_ee.tolist(),
                     o.saturated, o.held, o.samples, o.rejected_nonfinite, o.rejected_spikes, o.saturated_samples))
    return outs


def test_ft_update_block_matches_the_python_path(monkeypatch):
    ref = _run_ft(False, monkeypatch)
    calls = _counting(monkeypatch, FtFilter, "update")
    fast = _run_ft(True, monkeypatch)
    assert fast == ref
    assert ref[-1][7:] == (1, 5, 4)  # the non-finite sample, the spikes and the saturated ones were seen
    assert 40 < len(calls) < 80  # the tare, the first sample after it and the rejected ones: the rest in C


def _run_rotorcraft(enabled, monkeypatch, robot):
    monkeypatch.setattr(rate_kernel, "ENABLED", enabled)
    rc = Rotorcraft(robot, load_rotorcraft_params(control_period_s=0.004, physics_step_s=0.001, imu_rate_hz=1000.0))
    rng = np.random.default_rng(2)
    speeds = []
    for k in range(120):
        t = 0.004 * k
        cmd = rc.hover_hz * (1.0 + 0.3 * rng.standard_normal(rc.n)) if k % 7 else None
        if k == 20:
            cmd = np.full(rc.n, np.nan)  # refused
        if k == 100:
            rc.detector.model._speed[2] += 40.0  # the detector's model departs from rotor 2: a failure
        speeds.append(rc.period(t, cmd))
        rc.note_command(t)
    return rc, np.array(speeds)


def test_rotorcraft_period_kernel_matches_the_python_path(monkeypatch, robot):
    ref, w_ref = _run_rotorcraft(False, monkeypatch, robot)
    calls = _counting(monkeypatch, Rotorcraft, "_detect")
    fast, w_fast = _run_rotorcraft(True, monkeypatch, robot)
    assert np.array_equal(w_fast, w_ref)
    assert ref.failure is not None and fast.failure == ref.failure
    assert fast.counters == ref.counters and [e.text for e in fast.events] == [e.text for e in ref.events]
    assert repr(fast.detector._suspect_since) == repr(ref.detector._suspect_since)
    assert fast.esc._speed == ref.esc._speed and fast.esc._cmd == ref.esc._cmd
    after = sum(1 for k in range(120) if 0.004 * k >= fast.failure[1])
    assert len(calls) <= 4 * (2 + after) < 100  # the first period (the detector starts) and those after the failure


def test_simulator_block_matches_step_period(robot, world, sensors):
    from aphi_sim.core.simulator import Simulator

    a, b = Simulator(robot, world, sensors, seed=4), Simulator(robot, world, sensors, seed=4)
    rng = np.random.default_rng(3)
    for _ in range(30):  # 120 steps: 12 motion-capture captures, their deliveries
        w = a.hover_speed_hz * (1.0 + 0.05 * rng.standard_normal((4, a.n_rotors)))
        outs, blk = a.step_period(w), b.step_period_block(w)
        for j, o in enumerate(outs):
            p = blk.output(j)
            assert o.t == p.t and np.array_equal(o.imu.specific_force_body, p.imu.specific_force_body)
            assert np.array_equal(o.ft.torque_ee, p.ft.torque_ee) and (o.mocap is None) == (p.mocap is None)
            if o.mocap is not None:
                assert np.array_equal(o.mocap.q_world_body, p.mocap.q_world_body)
        assert np.array_equal(outs[-1].truth.p_world_ee, b.last_output.truth.p_world_ee)
    assert sum(1 for j, _ in blk.mocap) == 1 and np.array_equal(a.data.qpos, b.data.qpos)


@pytest.mark.parametrize("name", ["aphi_eskf_predict", "aphi_ft_update", "aphi_esc_period"])
def test_the_kernels_compile_and_export(name):
    assert hasattr(rate_kernel.load(), name)


def test_eskf_feedback_matches_state_and_defers_near_the_bound(monkeypatch):
    import dataclasses

    est = Eskf(load_estimator_params())
    est.initialize(0.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])
    decided, valid = 0, set()
    for k, ts, f, w in _imu_blocks(periods=400):
        est.predict_block(ts, f, w)
        if k % 3 == 0 and not 150 < k < 250:  # a gap: the estimate turns invalid, then valid again
            est.update_mocap(ts[-1] - 0.01, [0.0, 0.0, 1.0], [1.0, 1e-3, 0.0, 0.0])
        t, p, v, q, omega, ok = est.feedback()
        s = est.state()
        assert (t, ok) == (s.t, s.valid) and np.array_equal(p, s.p_world_body) and np.array_equal(q, s.q_world_body)
        assert np.array_equal(v, s.v_world_body) and np.array_equal(omega, s.omega_body)
        decided += est._position_std_within() is not None
        valid.add(s.valid)
        if est._position_std_within() is not None:  # the kernel's variances are the covariance's to rounding
            assert np.allclose(est._kvar[:3], np.diag(s.covariance)[:3], rtol=1e-12, atol=0.0)
    assert valid == {True, False} and decided > 300
    # a bound on the variance itself: the kernel cannot decide, state() does
    est.params = dataclasses.replace(est.params, max_position_std_m=float(np.sqrt(est._kvar[:3].max())))
    est._cache = None  # state() recomputes with the new bound
    assert est._position_std_within() is None and est.feedback()[5] == est.state().valid
    monkeypatch.setattr(rate_kernel, "ENABLED", False)
    assert est._position_std_within() is None


def test_copies_compute_their_own_kernel_addresses(robot):
    import copy
    import pickle

    from aphi_base.trajectory import Waypoint, WaypointTrajectory

    est = Eskf(load_estimator_params())
    ft = FtFilter(load_ft_filter_params())
    rc = Rotorcraft(robot, load_rotorcraft_params(control_period_s=0.004, physics_step_s=0.001, imu_rate_hz=1000.0))
    rc.period(0.0, rc.hover_hz)  # sets up the ESC's coefficients
    for obj in (est, ft, rc, rc.esc, est._kbuf):
        pointers = {**obj._POINTERS, **obj._CTYPES}
        assert pointers
        for twin in (copy.deepcopy(obj), pickle.loads(pickle.dumps(obj))):
            for ptr, name in pointers.items():
                mine, theirs = getattr(twin, ptr), getattr(obj, ptr)
                mine, theirs = getattr(mine, "value", mine), getattr(theirs, "value", theirs)
                assert mine == rate_kernel.address(getattr(twin, name)) != theirs, (type(obj).__name__, ptr)
    est.initialize(0.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])
    est.predict_block(np.array([0.001, 0.002]), np.array([[0.0, 0.0, 9.81]] * 2), np.zeros((2, 3)))
    est.feedback()  # the variance kernel keeps the snapshot it read and its address
    twin = copy.deepcopy(est)
    assert twin._var_P is None and est._var_P is not None
    assert twin.feedback()[5] == est.feedback()[5] and twin._var_P_addr == rate_kernel.address(twin._snaps[-1][1])
    traj = WaypointTrajectory([Waypoint(0.0, (0.0, 2.4, 1.5)), Waypoint(3.0, (0.5, 2.5, 1.4))])
    a = traj.horizon(1.0, 10, 0.1)
    b = copy.deepcopy(traj).horizon(1.0, 10, 0.1)
    assert np.array_equal(a.p_world_ee, b.p_world_ee) and copy.deepcopy(traj)._k_args is None
