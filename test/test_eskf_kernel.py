"""The ESKF's covariance kernel (aphi_control/core/eskf_kernel.c: the chunk propagation and the
motion-capture gain through numpy's own BLAS / LAPACK) against the numpy code, bit for bit."""
from __future__ import annotations

import math

import numpy as np
import pytest

from aphi_control.core import eskf_kernel, estimator
from aphi_control.core.estimator import Eskf, load_estimator_params

KERNEL = eskf_kernel.load()


def _filter(enabled: bool, monkeypatch) -> Eskf:
    monkeypatch.setattr(eskf_kernel, "ENABLED", enabled)
    est = Eskf(load_estimator_params())
    assert (est._ek is not None) == enabled
    est.initialize(0.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])
    return est


def _feed(est: Eskf, seed: int = 3, periods: int = 150, delay: float = 0.011) -> list:
    """IMU blocks, captures ``delay`` s old (one far off: the attitude reset; one gated; 0: at the
    latest row, Eskf._update_latest), the results."""
    rng = np.random.default_rng(seed)
    accepted = []
    for k in range(periods):
        ts = 0.001 * (4 * k + np.arange(1, 5))
        est.predict_block(ts, np.array([0.3, -0.2, 9.81]) + 0.05 * rng.standard_normal((4, 3)),
                          0.3 * rng.standard_normal((4, 3)))
        if k % 2 == 0:
            q = [1.0, 0.05 if k == 40 else 2e-4, -1e-4, 0.0]  # k = 40: dtheta > 1 mrad (reset Jacobian)
            p = [1e-4 * k, 5.0 if k == 90 else 0.0, 1.0]  # k = 90: gated
            accepted.append(est.update_mocap(ts[-1] - delay, p, [-x for x in q] if k == 60 else q))
    return accepted


@pytest.mark.skipif(KERNEL is None, reason="hardware: numpy's OpenBLAS functions not found")
def test_filter_with_the_kernel_equals_numpy(monkeypatch):
    calls = []
    original = estimator.gain_numpy
    monkeypatch.setattr(estimator, "gain_numpy", lambda *a: calls.append(1) or original(*a))
    ref = _filter(False, monkeypatch)
    ok_ref = _feed(ref)
    n_numpy = len(calls)
    fast = _filter(True, monkeypatch)
    ok_fast = _feed(fast)
    assert len(calls) == n_numpy  # every gain of the kernel run was the kernel's
    assert ok_fast == ok_ref and not all(ok_ref) and any(ok_ref)
    a, b = ref.state(), fast.state()
    for name in ("p_world_body", "v_world_body", "q_world_body", "accel_bias", "gyro_bias", "covariance"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert (a.mocap_rejected_gate, a.mocap_accepted) == (b.mocap_rejected_gate, b.mocap_accepted)
    assert a.mocap_rejected_gate >= 1


@pytest.mark.skipif(KERNEL is None, reason="hardware: numpy's OpenBLAS functions not found")
def test_captures_at_the_latest_row_with_the_kernel_equal_numpy(monkeypatch):
    calls = []
    monkeypatch.setattr(Eskf, "_gain", lambda self, *a: calls.append(1) or estimator.gain_numpy(*a, self._R_meas,
                                                                                               self.params.gate_chi2))
    ref = _filter(False, monkeypatch)
    ok_ref = _feed(ref, delay=0.0)
    fast = _filter(True, monkeypatch)
    n_numpy = len(calls)
    ok_fast = _feed(fast, delay=0.0)
    assert len(calls) == n_numpy  # every capture of the kernel run went through update_latest
    assert ok_fast == ok_ref and not all(ok_ref) and any(ok_ref)
    a, b = ref.state(), fast.state()
    for name in ("p_world_body", "v_world_body", "q_world_body", "accel_bias", "gyro_bias", "covariance"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert (a.mocap_rejected_gate, a.mocap_accepted) == (b.mocap_rejected_gate, b.mocap_accepted)


@pytest.mark.skipif(KERNEL is None, reason="hardware: numpy's OpenBLAS functions not found")
def test_gain_codes_match_numpy():
    P = np.eye(15) * 1e-4
    R = np.diag([1e-6] * 3 + [3e-6] * 3)
    y = np.full(6, 1e-3)
    out = np.empty(241)
    for P_case, R_case, code in ((P, R, eskf_kernel.ACCEPTED), (P, np.zeros((6, 6)) - np.eye(6) * 1e-4,
                                                                   eskf_kernel.SINGULAR),
                                 (P * math.nan, R, eskf_kernel.NONFINITE_D2)):
        assert KERNEL.gain(P_case, y, R_case, 1e30, out) == code
        assert estimator.gain_numpy(P_case, y, R_case, 1e30)[0] == code
    assert KERNEL.gain(P, y * 1e3, R, 22.458, out) == eskf_kernel.GATED
    assert estimator.gain_numpy(P, y * 1e3, R, 22.458)[0] == eskf_kernel.GATED


@pytest.mark.skipif(KERNEL is None, reason="hardware: numpy's OpenBLAS functions not found")
def test_controller_input_with_the_kernel_equals_numpy():
    from aphi_control.core.state import controller_input_with_attitude

    rng = np.random.default_rng(5)
    o = np.array([0.0, 0.35, -0.02])
    for trial in range(50):
        q = rng.normal(size=4)
        p, v, w = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        if trial == 7:
            w[1] = math.nan  # the numpy path (the kernel refuses non-finite input)
        ref, R_ref = controller_input_with_attitude(0.5, p, v, q, w.copy(), np.ones(3), o, valid=True)
        got, R_got = controller_input_with_attitude(0.5, p, v, q, w.copy(), np.ones(3), o, valid=True, kernel=KERNEL)
        assert R_got.tobytes() == R_ref.tobytes()
        for name in ("p_world_ee", "v_world_ee", "eta", "omega_body", "f_contact_surface", "q_world_body"):
            assert getattr(got, name).tobytes() == getattr(ref, name).tobytes(), (trial, name)
        assert (got.t, got.valid) == (ref.t, ref.valid)
