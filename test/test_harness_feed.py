"""ClosedLoop._feed_block's two ways of feeding a period's samples to the estimator and the F/T
filter (every step sampled: sliced rows; otherwise by the step lists) give the same filters."""
from __future__ import annotations

import numpy as np

from aphi.harness import ClosedLoop
from aphi_control.core.estimator import Eskf, load_estimator_params
from aphi_control.core.ft_filter import FtFilter, load_ft_filter_params
from aphi_sim.core.sensors import MocapSample, PeriodSamples


class _Rotorcraft:
    def note_imu_block(self, stamps) -> None:
        pass


def _loop() -> ClosedLoop:
    loop = ClosedLoop.__new__(ClosedLoop)  # the feed's attributes only
    loop.feedback, loop.rotorcraft, loop._R_est, loop._R_S = "estimated", _Rotorcraft(), np.eye(3), None
    loop.estimator = Eskf(load_estimator_params())
    loop.estimator.initialize(0.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])
    loop.ft_filter = FtFilter(load_ft_filter_params())
    loop.ft_filter.tare(8)
    return loop


def _periods(n: int = 60):
    rng = np.random.default_rng(4)
    for k in range(n):
        t = [0.001 * (4 * k + j + 1) for j in range(4)]
        y = np.column_stack((np.array([0.1, 0.0, 9.81]) + 0.05 * rng.standard_normal((4, 3)),
                             0.2 * rng.standard_normal((4, 3)), 0.3 * rng.standard_normal((4, 6))))
        mocap = [(k % 4, MocapSample(t[k % 4] - 0.002 * (k % 4 - 1), t[k % 4], np.array([0.0, 1e-3, 1.0]),
                                     np.array([1.0, 1e-3, 0.0, 0.0])))] if k % 3 else []
        yield PeriodSamples(t, y, [0, 1, 2, 3], [0, 1, 2, 3], mocap, np.zeros((4, 6)), None)


def test_sliced_and_indexed_feeds_give_the_same_filters():
    a, b = _loop(), _loop()
    for samples in _periods():
        a._feed_every_step(samples)
        b._feed_indexed(samples)
    sa, sb = a.estimator.state(), b.estimator.state()
    for name in ("t", "p_world_body", "v_world_body", "q_world_body", "covariance", "mocap_accepted"):
        assert np.array_equal(getattr(sa, name), getattr(sb, name)), name
    assert sa.mocap_accepted > 20
    fa, fb = a.ft_filter.output(), b.ft_filter.output()
    assert fa.t == fb.t and fa.f_contact_surface.tobytes() == fb.f_contact_surface.tobytes()
    assert fa.torque_ee.tobytes() == fb.torque_ee.tobytes() and a.ft_filter.samples == b.ft_filter.samples == 240
