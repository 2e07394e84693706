"""Error-state Kalman filter (aphi_control.core.estimator) against synthetic truth.

The truth is a hover with small sinusoidal translation (<= 3 cm) and rotation (<= 5 deg) with
closed-form kinematics at 1 kHz; the IMU reads R^T (a - g) and the body rate with the SPEC noise
(0.05 m/s^2, 0.005 rad/s); motion capture at 100 Hz with 0.5 mm / 0.1 deg noise.  Seeded.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.stats import chi2

from aphi_base.config_reader import config_dir, load_ros_parameters
from aphi_base.errors import ConfigError, SensorDataError
from aphi_control.core.estimator import Eskf, estimator_params_from, load_estimator_params
from aphi_base.rotation import euler_to_quat, matrix_to_quat

G = 9.81
IMU_RATE = 1000.0
MOCAP_EVERY = 10  # IMU samples per motion-capture sample (100 Hz)
POS_TOL_M = 0.005
ATT_TOL_DEG = 1.0


# --------------------------------------------------------------------------- truth and sensors


def _rot_zyx(eta: np.ndarray) -> np.ndarray:
    r, p, y = eta[:, 0], eta[:, 1], eta[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty((len(r), 3, 3))
    R[:, 0] = np.column_stack((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr))
    R[:, 1] = np.column_stack((sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr))
    R[:, 2] = np.column_stack((-sp, cp * sr, cp * cr))
    return R


class Truth:
    """Closed-form hover trajectory sampled at the IMU rate, t_k = k / rate, k = 1..n."""

    def __init__(self, duration_s: float) -> None:
        n = int(round(duration_s * IMU_RATE))
        self.t = np.arange(1, n + 1) / IMU_RATE
        amp, freq, phase = np.array([0.03, 0.02, 0.01]), np.array([0.5, 0.7, 0.3]), np.array([0.0, 1.0, 2.0])
        w = 2.0 * np.pi * freq
        arg = np.outer(self.t, w) + phase
        self.p = np.array([0.0, 0.0, 1.5]) + amp * np.sin(arg)
        self.v = amp * w * np.cos(arg)
        self.a = -amp * w * w * np.sin(arg)
        e_amp, e_freq, e_phase = np.radians([3.0, 2.0, 5.0]), np.array([0.4, 0.6, 0.25]), np.array([0.5, 0.0, 1.5])
        we = 2.0 * np.pi * e_freq
        arge = np.outer(self.t, we) + e_phase
        eta = e_amp * np.sin(arge)
        deta = e_amp * we * np.cos(arge)
        self.R = _rot_zyx(eta)
        self.q = np.array([matrix_to_quat(r) for r in self.R])
        roll, pitch = eta[:, 0], eta[:, 1]
        self.omega = np.column_stack((  # omega_body = T(eta) eta_dot, Eq. (2.5)
            deta[:, 0] - np.sin(pitch) * deta[:, 2],
            np.cos(roll) * deta[:, 1] + np.sin(roll) * np.cos(pitch) * deta[:, 2],
            -np.sin(roll) * deta[:, 1] + np.cos(roll) * np.cos(pitch) * deta[:, 2],
        ))
        self.f = np.einsum("nji,nj->ni", self.R, self.a + np.array([0.0, 0.0, G]))


def _qmul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _qexp(r) -> np.ndarray:
    th = float(np.linalg.norm(r))
    if th < 1e-12:
        return np.array([1.0, *(0.5 * np.asarray(r))])
    return np.array([math.cos(th / 2), *(math.sin(th / 2) / th * np.asarray(r))])


def _angle_deg(q1, q2) -> float:
    d = _qmul(q1, [q2[0], -q2[1], -q2[2], -q2[3]])
    return math.degrees(2.0 * math.atan2(float(np.linalg.norm(d[1:])), abs(float(d[0]))))


class Sensors:
    """Seeded IMU and motion-capture samples for a :class:`Truth`."""

    def __init__(self, truth: Truth, seed: int) -> None:
        rng = np.random.default_rng(seed)
        n = len(truth.t)
        self.imu_f = truth.f + rng.normal(0.0, 0.05, (n, 3))
        self.imu_w = truth.omega + rng.normal(0.0, 0.005, (n, 3))
        self.mocap_p = truth.p + rng.normal(0.0, 0.0005, (n, 3))
        noise = rng.normal(0.0, math.radians(0.1), (n, 3))
        self.mocap_q = np.array([_qmul(q, _qexp(e)) for q, e in zip(truth.q, noise)])


def run(est: Eskf, truth: Truth, sensors: Sensors, *, latency_samples: int = 0, gap=None,
        mocap_hook=None, imu_hook=None, record_every: int = 1):
    """Feed the filter; returns per-record arrays (t, pos err m, att err deg, vel err, omega err,
    valid, mocap_age, position std, all-finite) and the final state.

    A motion-capture sample captured at step k is delivered after IMU step k + latency_samples.
    ``gap = (t0, t1)`` drops captures in [t0, t1).  ``mocap_hook(k, p, q)`` and
    ``imu_hook(k, f, w)`` may replace the samples.
    """
    rows = []
    queue = []
    for k in range(len(truth.t)):
        f, w = sensors.imu_f[k], sensors.imu_w[k]
        if imu_hook is not None:
            f, w = imu_hook(k, f, w)
        est.predict(truth.t[k], f, w)
        if (k + 1) % MOCAP_EVERY == 0 and not (gap and gap[0] <= truth.t[k] < gap[1]):
            p, q = sensors.mocap_p[k], sensors.mocap_q[k]
            if mocap_hook is not None:
                p, q = mocap_hook(k, p, q)
            queue.append((k + latency_samples, truth.t[k], p, q))
        while queue and queue[0][0] <= k:
            _, t_c, p, q = queue.pop(0)
            est.update_mocap(t_c, p, q)
        if k % record_every == 0 and est.initialized:
            s = est.state()
            rows.append((
                truth.t[k],
                float(np.linalg.norm(s.p_world_body - truth.p[k])),
                _angle_deg(s.q_world_body, truth.q[k]),
                float(np.linalg.norm(s.v_world_body - truth.v[k])),
                float(np.linalg.norm(s.omega_body - truth.omega[k])),
                float(s.valid),
                s.mocap_age_s,
                math.sqrt(float(np.max(np.diag(s.position_cov)))),
                float(all(np.all(np.isfinite(x)) for x in (s.p_world_body, s.q_world_body, s.v_world_body,
                                                           s.omega_body, s.accel_world, s.covariance))),
            ))
    return np.array(rows), est.state()


@pytest.fixture(scope="module")
def params():
    return load_estimator_params()


@pytest.fixture(scope="module")
def truth():
    return Truth(8.0)


@pytest.fixture(scope="module")
def sensors(truth):
    return Sensors(truth, seed=7)


def _started_off(params, truth) -> Eskf:
    """A filter initialised 10 cm and 10 deg away from the truth."""
    est = Eskf(params)
    p0 = truth.p[0] - truth.v[0] / IMU_RATE + np.array([0.06, -0.06, 0.05]) * (0.1 / np.linalg.norm([0.06, 0.06, 0.05]))
    axis = np.array([1.0, 1.0, 0.5]) / np.linalg.norm([1.0, 1.0, 0.5])
    q0 = _qmul(_qexp(math.radians(10.0) * axis), truth.q[0])
    est.initialize(0.0, p0, q0)
    return est


def _after(rows, t0):
    return rows[rows[:, 0] >= t0]


# --------------------------------------------------------------------------- accuracy


def test_converges_from_10cm_10deg_and_tracks_hover(params, truth, sensors):
    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors)
    first = rows[0]
    assert first[1] > 0.09 and first[2] > 9.0  # really started off
    late = _after(rows, 1.0)
    assert late[:, 1].max() < POS_TOL_M
    assert late[:, 2].max() < ATT_TOL_DEG
    # tighter, what the filter actually reaches with these sensors
    assert late[:, 1].max() < 0.002 and late[:, 2].max() < 0.2
    # velocity (truth up to 0.1 m/s) and body rate (gyro noise 0.005 rad/s per axis)
    assert math.sqrt(np.mean(late[:, 3] ** 2)) < 0.005 and late[:, 3].max() < 0.02
    assert math.sqrt(np.mean(late[:, 4] ** 2)) < 0.012 and late[:, 4].max() < 0.04
    assert late[:, 5].all()  # valid throughout
    assert final.mocap_rejected_gate <= 5  # 0.1 % false-alarm gate, 800 samples
    assert final.mocap_accepted >= 790
    assert final.imu_rejected == 0


def test_accel_world_and_bias_are_sensible(params, truth, sensors):
    est = _started_off(params, truth)
    run(est, truth, sensors, record_every=1000)
    s = est.state()
    k = len(truth.t) - 1
    assert np.linalg.norm(s.accel_world - truth.a[k]) < 0.25  # one noisy 0.05 m/s^2 sample
    assert np.linalg.norm(s.accel_bias) < 0.02  # the truth has no bias
    assert np.linalg.norm(s.gyro_bias) < 0.002
    assert abs(np.linalg.norm(s.q_world_body) - 1.0) < 1e-12 and s.q_world_body[0] >= 0.0
    for block in (s.position_cov, s.velocity_cov, s.attitude_cov, s.covariance):
        assert np.allclose(block, block.T) and np.all(np.linalg.eigvalsh(block) > 0.0)


def test_mocap_latency_20ms_is_handled(params, truth, sensors):
    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors, latency_samples=20)
    late = _after(rows, 1.0)
    assert late[:, 1].max() < POS_TOL_M and late[:, 2].max() < ATT_TOL_DEG
    assert late[:, 1].max() < 0.002 and late[:, 2].max() < 0.2
    assert math.sqrt(np.mean(late[:, 3] ** 2)) < 0.005
    assert final.mocap_rejected_stale == 0 and final.mocap_accepted >= 790


def test_delayed_update_equals_on_time_update(params, truth, sensors):
    """Rewind + re-integration gives the estimate that on-time updates with the same captures give."""
    short = Truth(1.0)
    sens = Sensors(short, seed=3)
    on_time = Eskf(params)
    delayed = Eskf(params)
    for est in (on_time, delayed):
        est.initialize(0.0, short.p[0], short.q[0], short.v[0])
    run(on_time, short, sens, gap=(0.985, 2.0))  # the captures the delayed one has by the end
    run(delayed, short, sens, latency_samples=20)
    a, b = on_time.state(), delayed.state()
    assert delayed.mocap_accepted == on_time.mocap_accepted == 98
    assert np.linalg.norm(a.p_world_body - b.p_world_body) < 1e-9
    assert np.linalg.norm(a.v_world_body - b.v_world_body) < 1e-8
    assert _angle_deg(a.q_world_body, b.q_world_body) < 1e-7
    # covariance chunk boundaries differ after the replay: equal to 1e-3 of its largest entry
    assert np.abs(a.covariance - b.covariance).max() < 1e-3 * np.abs(a.covariance).max()


def test_late_capture_then_on_time_replays_exactly(params):
    """With a zero correction the re-integration reproduces the stored trajectory bit-for-bit-ish."""
    short = Truth(0.2)
    sens = Sensors(short, seed=5)
    est = Eskf(params)
    est.initialize(0.0, short.p[0], short.q[0], short.v[0])
    for k in range(100):
        est.predict(short.t[k], sens.imu_f[k], sens.imu_w[k])
    before = est.state()
    # a capture exactly at the stored state 50 ms ago: a tiny correction, then 50 samples replayed
    s_then = est._h[50 - est._base]
    assert est.update_mocap(short.t[49], s_then[8:11], s_then[14:18])
    after = est.state()
    assert np.linalg.norm(after.p_world_body - before.p_world_body) < 1e-9
    assert _angle_deg(after.q_world_body, before.q_world_body) < 1e-6


# --------------------------------------------------------------------------- faults


def test_dropout_of_half_a_second_is_bridged(params, truth, sensors):
    gap = (4.0, 4.5)
    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors, gap=gap)
    assert _after(rows, 1.0)[:, 1].max() < POS_TOL_M
    assert _after(rows, 1.0)[:, 2].max() < ATT_TOL_DEG
    # the last capture before the gap is at t = 3.99 s; the first after it at 4.50 s
    inside = rows[(rows[:, 0] >= 3.995) & (rows[:, 0] < 4.5)]
    std = inside[:, 7]
    assert np.all(np.diff(std) > 0.0)  # position uncertainty grows monotonically
    assert std[-1] > 3.0 * std[0]
    age = inside[:, 6]
    bound = params.max_mocap_age_s
    assert np.all(inside[age <= bound - 1e-9, 5] == 1.0)
    assert np.all(inside[age > bound + 1e-9, 5] == 0.0)
    assert (inside[:, 5] == 0.0).any()
    resumed = rows[(rows[:, 0] >= 4.5) & (rows[:, 0] < 4.6)]
    assert resumed[0, 5] == 1.0 and resumed[:, 5].all()  # valid again with the first capture
    assert resumed[:, 7].max() < std[-1]


def test_position_std_bound_flags_invalid(params, truth, sensors):
    loose_age = replace(params, max_mocap_age_s=10.0, max_position_std_m=0.0003)
    est = _started_off(loose_age, truth)
    rows, _ = run(est, truth, sensors, gap=(4.0, 4.5))
    inside = rows[(rows[:, 0] >= 4.0) & (rows[:, 0] < 4.5)]
    assert (inside[:, 5] == 0.0).any() and np.all(inside[inside[:, 7] > 0.0003, 5] == 0.0)
    assert _after(rows, 5.0)[:, 5].all()


def test_nonfinite_samples_are_dropped_and_counted(params, truth, sensors):
    rng = np.random.default_rng(11)
    bad_imu = set(rng.choice(np.arange(1000, len(truth.t)), 40, replace=False).tolist())
    captures = rng.choice(np.arange(100, len(truth.t) // MOCAP_EVERY), 12, replace=False)
    bad_mocap = set((captures * MOCAP_EVERY - 1).tolist())
    poison = [math.nan, math.inf, -math.inf]

    def imu_hook(k, f, w):
        if k in bad_imu:
            f, w = f.copy(), w.copy()
            (f if k % 2 else w)[k % 3] = poison[k % 3]
        return f, w

    def mocap_hook(k, p, q):
        if k in bad_mocap:
            p, q = p.copy(), q.copy()
            choice = (k // MOCAP_EVERY) % 3
            if choice == 0:
                p[1] = math.nan
            elif choice == 1:
                q[2] = math.inf
            else:
                q = np.zeros(4) if k % 20 else np.full(4, 1e200)
        return p, q

    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors, imu_hook=imu_hook, mocap_hook=mocap_hook)
    assert final.imu_rejected == len(bad_imu)
    assert final.mocap_rejected_nonfinite == len(bad_mocap)
    assert rows[:, 8].all()  # never a non-finite output
    late = _after(rows, 1.0)
    assert late[:, 1].max() < POS_TOL_M and late[:, 2].max() < ATT_TOL_DEG


def test_absurd_and_out_of_order_imu_samples_are_rejected(params, truth):
    est = Eskf(params)
    assert not est.predict(0.001, [0.0, 0.0, G], [0.0, 0.0, 0.0])  # before initialisation
    assert est.imu_rejected == 0
    est.initialize(0.0, [0.0, 0.0, 1.5], [1.0, 0.0, 0.0, 0.0])
    assert est.predict(0.001, [0.0, 0.0, G], [0.0, 0.0, 0.0])
    assert est.state().imu_rejected == 0
    assert not est.predict(0.001, [0.0, 0.0, G], [0.0, 0.0, 0.0])  # same time
    assert not est.predict(0.0005, [0.0, 0.0, G], [0.0, 0.0, 0.0])  # back in time
    assert not est.predict(math.nan, [0.0, 0.0, G], [0.0, 0.0, 0.0])
    assert not est.predict(0.002, [0.0, 0.0, 1e4], [0.0, 0.0, 0.0])  # 1000 g
    assert not est.predict(0.002, [0.0, 0.0, G], [100.0, 0.0, 0.0])  # 5700 deg/s
    assert est.imu_rejected == est.state().imu_rejected == 5
    assert est.predict(0.002, [0.0, 0.0, G], [0.0, 0.0, 0.0])
    s = est.state()
    assert np.allclose(s.p_world_body, [0.0, 0.0, 1.5], atol=1e-12)  # level hover reads +g
    assert np.allclose(s.v_world_body, 0.0, atol=1e-12)
    with pytest.raises(SensorDataError):
        est.predict(0.003, [0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(SensorDataError):
        est.update_mocap(0.003, [0.0, 0.0, 1.5], [1.0, 0.0, 0.0])


def test_mocap_jump_is_gated_and_counted(params, truth, sensors):
    jumped = set(range(3999, 4100, MOCAP_EVERY))  # 0.1 s of captures, 0.5 m away

    def mocap_hook(k, p, q):
        return (p + np.array([0.5, 0.0, 0.0]), q) if k in jumped else (p, q)

    clean = _started_off(params, truth)
    _, ref = run(clean, truth, sensors, record_every=1000)
    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors, mocap_hook=mocap_hook)
    assert final.mocap_rejected_gate - ref.mocap_rejected_gate == len(jumped)
    assert final.reinitializations == 0
    assert _after(rows, 1.0)[:, 1].max() < POS_TOL_M


def test_persistent_jump_reinitialises_after_the_configured_count(params):
    short = Truth(2.0)
    sens = Sensors(short, seed=2)
    cfg = replace(params, gate_reset_count=20)

    def mocap_hook(k, p, q):
        return (p + np.array([0.0, 0.5, 0.0]), q) if k >= 999 else (p, q)

    est = Eskf(cfg)
    est.initialize(0.0, short.p[0], short.q[0], short.v[0])
    run(est, short, sens, mocap_hook=mocap_hook, record_every=1000)
    s = est.state()
    assert s.reinitializations == 1
    assert s.mocap_rejected_gate >= 20
    assert np.linalg.norm(s.p_world_body - (short.p[-1] + [0.0, 0.5, 0.0])) < 0.005  # follows the new frame


def test_quaternion_sign_is_irrelevant(params, truth, sensors):
    est = _started_off(params, truth)
    rows, final = run(est, truth, sensors, mocap_hook=lambda k, p, q: (p, -q if (k // MOCAP_EVERY) % 2 else q))
    assert _after(rows, 1.0)[:, 2].max() < ATT_TOL_DEG
    assert final.mocap_rejected_gate <= 5


def test_auto_initialisation_and_stale_capture(params):
    est = Eskf(params)
    with pytest.raises(SensorDataError):
        est.state()
    q = euler_to_quat([0.0, 0.0, 0.3])
    assert est.update_mocap(1.0, [0.1, 0.2, 1.5], q)
    s = est.state()
    assert s.t == 1.0 and np.allclose(s.p_world_body, [0.1, 0.2, 1.5]) and np.allclose(s.q_world_body, q)
    assert s.mocap_accepted == 1 and s.mocap_age_s == 0.0
    assert not s.valid  # the initial covariance is far above max_position_std
    for k in range(1, 801):
        est.predict(1.0 + k / IMU_RATE, [0.0, 0.0, G], [0.0, 0.0, 0.0])
    assert not est.update_mocap(1.0 + 0.2, [0.1, 0.2, 1.5], q)  # 0.6 s old > history 0.5 s
    assert est.mocap_rejected_stale == 1
    assert est.update_mocap(1.0 + 0.79, [0.1, 0.2, 1.5], q)
    assert not est.update_mocap(1.0 + 0.7, [0.1, 0.2, 1.5], q)  # older than the last update
    assert est.mocap_rejected_stale == 2


# --------------------------------------------------------------------------- parameters


def _estimator_section() -> dict:
    return load_ros_parameters(config_dir() / "estimator.yaml", "pom")


def test_default_file_loads_and_gate_is_the_0999_quantile(params):
    assert params.gate_chi2 == pytest.approx(chi2.ppf(0.999, 6), abs=1e-3)
    assert params.accel_noise_mps2 == 0.05 and params.gyro_noise_radps == 0.005
    assert params.accel_noise_density == pytest.approx(0.05 / math.sqrt(1000.0))


@pytest.mark.parametrize("key, value", [
    ("accel_noise", -0.05),
    ("gyro_noise", "0.005"),
    ("mocap_position_noise", math.nan),
    ("history_length", 0.0),
    ("covariance_step", 1.0),  # longer than the history
    ("gate_chi2", 0),
    ("gate_reset_count", 2.5),
    ("max_mocap_age", -1.0),
    ("max_specific_force", 5.0),  # below g
    ("initial_attitude_std_deg", [10.0]),
    ("max_position_std", True),
])
def test_bad_values_raise_config_error_naming_the_key(key, value):
    params = _estimator_section()
    params["estimator"][key] = value
    with pytest.raises(ConfigError) as err:
        estimator_params_from(params, "estimator.yaml")
    assert f"estimator.{key}" in str(err.value)
    assert err.value.key == f"estimator.{key}"


def test_missing_key_and_bad_file(tmp_path):
    params = _estimator_section()
    del params["estimator"]["gyro_bias_walk"]
    with pytest.raises(ConfigError, match="estimator.gyro_bias_walk"):
        estimator_params_from(params, "estimator.yaml")
    path = tmp_path / "estimator.yaml"
    path.write_text(yaml.safe_dump({"pom": {"ros__parameters": {"estimator": {"imu_rate": "fast"}}}}))
    with pytest.raises(ConfigError, match="estimator.imu_rate"):
        load_estimator_params(path)
