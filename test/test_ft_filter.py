"""F/T bridge processing (aphi_control.core.ft_filter): frames, low-pass, tare, rejection."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy import signal

from aphi_base.config_reader import config_dir, load_ros_parameters
from aphi_base.errors import ConfigError, SensorDataError
from aphi_control.core.ft_filter import FtFilter, ft_filter_params_from, load_ft_filter_params
from aphi_base.rotation import euler_to_matrix

I3 = np.eye(3)
ZERO = np.zeros(3)
FS = 1000.0


@pytest.fixture(scope="module")
def params():
    return load_ft_filter_params()


def _feed(flt, forces, torques=None, R=I3, R_s=None, t0=0.0):
    outs = []
    for k, f in enumerate(forces):
        tq = ZERO if torques is None else torques[k]
        outs.append(flt.process(t0 + k / FS, f, tq, R, R_s))
    return outs


def test_frame_transform_with_tilted_attitude(params):
    R_world_body = euler_to_matrix(np.radians([8.0, -6.0, 30.0]))
    R_world_surface = euler_to_matrix(np.radians([0.0, 0.0, 90.0]))  # a wall facing another way
    f_ee = np.array([0.3, -4.0, 0.5])
    flt = FtFilter(params)
    out = _feed(flt, [f_ee] * 50, R=R_world_body, R_s=R_world_surface)[-1]
    expected = R_world_surface.T @ R_world_body @ f_ee
    assert np.allclose(out.f_contact_surface_raw, expected, atol=1e-12)
    assert np.allclose(out.f_contact_surface, expected, atol=1e-9)  # starts at steady state
    # R_S = I by default: f_S = R_world_body f_E; a push along +y_B seen along -y_S
    out = FtFilter(params).process(0.0, f_ee, ZERO, R_world_body)
    assert np.allclose(out.f_contact_surface_raw, R_world_body @ f_ee, atol=1e-12)
    # the torque stays in F_E
    out = FtFilter(params).process(0.0, f_ee, [0.1, 0.2, 0.3], R_world_body)
    assert np.allclose(out.torque_ee, [0.1, 0.2, 0.3])


def test_streaming_filter_equals_scipy_sosfilt(params):
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 1.0, (2000, 3))
    flt = FtFilter(params)
    y = np.array([o.f_contact_surface for o in _feed(flt, x)])
    zi = signal.sosfilt_zi(flt.sos)[:, :, None] * x[0][None, None, :]
    ref, _ = signal.sosfilt(flt.sos, x, axis=0, zi=zi)
    assert np.max(np.abs(y - ref)) < 1e-12


def test_dc_gain_is_one_and_200hz_is_attenuated(params):
    flt = FtFilter(params)
    # step from 0 to -4 N: the output settles to the input
    forces = [ZERO] * 10 + [np.array([0.0, -4.0, 0.0])] * 490
    y = np.array([o.f_contact_surface for o in _feed(flt, forces)])
    assert np.allclose(y[-1], [0.0, -4.0, 0.0], atol=1e-9)
    # a 1 N, 200 Hz sinusoid on x: amplitude after the transient
    t = np.arange(1000) / FS
    sine = np.column_stack((np.sin(2 * np.pi * 200.0 * t), np.zeros(1000), np.zeros(1000)))
    y = np.array([o.f_contact_surface for o in _feed(FtFilter(params), sine)])
    amplitude = np.abs(y[500:, 0]).max()
    _, h = signal.sosfreqz(FtFilter(params).sos, [200.0], fs=FS)
    assert amplitude < 0.03  # 2nd order, 30 Hz: |H(200 Hz)| = 0.017 (-35 dB)
    assert amplitude == pytest.approx(abs(h[0]), rel=0.05)
    # and a 2 Hz signal (the contact-force band) passes
    slow = np.column_stack((np.sin(2 * np.pi * 2.0 * t), np.zeros(1000), np.zeros(1000)))
    y = np.array([o.f_contact_surface for o in _feed(FtFilter(params), slow)])
    assert np.abs(y[500:, 0]).max() > 0.99


def test_tare_removes_the_bias(params):
    rng = np.random.default_rng(2)
    bias_f, bias_t = np.array([0.4, -0.7, 2.1]), np.array([0.02, -0.01, 0.005])
    flt = FtFilter(params)
    flt.tare(200)
    assert flt.is_taring
    n = 200
    noisy_f = bias_f + rng.normal(0.0, 0.05, (n, 3))
    noisy_t = bias_t + rng.normal(0.0, 0.005, (n, 3))
    _feed(flt, noisy_f, noisy_t)
    assert not flt.is_taring
    f_b, t_b = flt.bias
    assert np.allclose(f_b, bias_f, atol=4 * 0.05 / math.sqrt(n))
    assert np.allclose(t_b, bias_t, atol=4 * 0.005 / math.sqrt(n))
    contact = np.array([0.0, -4.0, 0.0])
    out = _feed(flt, [bias_f + contact] * 100, [bias_t] * 100)[-1]
    assert np.allclose(out.f_contact_surface, contact, atol=0.02)
    assert np.allclose(out.torque_ee, 0.0, atol=0.002)
    # explicit bias, and the default sample count
    flt.tare_now([1.0, 1.0, 1.0])
    out = flt.process(1.0, [1.0, 1.0, 1.0], ZERO, I3)
    assert np.allclose(out.f_contact_surface, 0.0, atol=1e-12)
    flt.tare()
    assert flt.is_taring
    _feed(flt, [np.array([0.5, 0.0, 0.0])] * params.tare_samples)
    assert not flt.is_taring and np.allclose(flt.bias[0], [0.5, 0.0, 0.0])
    with pytest.raises(ValueError):
        flt.tare(0)
    with pytest.raises(SensorDataError):
        flt.tare_now([math.nan, 0.0, 0.0])


def test_spikes_and_nonfinite_are_rejected_counted_and_held(params):
    rng = np.random.default_rng(3)
    n = 1000
    truth = np.column_stack((np.zeros(n), -4.0 + 0.5 * np.sin(np.arange(n) / 100.0), np.zeros(n)))
    forces = truth + rng.normal(0.0, 0.05, (n, 3))
    torques = rng.normal(0.0, 0.005, (n, 3))
    spikes = rng.choice(np.arange(10, n), 25, replace=False)
    for k in spikes:
        forces[k, k % 3] += 80.0 if k % 2 else -120.0  # single-sample spikes
    bad = rng.choice(np.setdiff1d(np.arange(10, n), np.concatenate((spikes, spikes + 1))), 20, replace=False)
    poison = [math.nan, math.inf, -math.inf]
    for i, k in enumerate(bad):
        (forces if i % 2 else torques)[k, i % 3] = poison[i % 3]
    flt = FtFilter(params)
    outs = _feed(flt, forces, torques)
    last = outs[-1]
    assert last.rejected_spikes == len(spikes)
    assert last.rejected_nonfinite == len(bad)
    assert last.samples == n
    assert sum(o.held for o in outs) == len(spikes) + len(bad)
    for o in outs:
        assert all(np.all(np.isfinite(a)) for a in (o.f_contact_surface, o.f_contact_surface_raw, o.torque_ee))
        assert math.isfinite(o.t)
    y = np.array([o.f_contact_surface for o in outs])
    assert np.max(np.abs(y[20:] - truth[20:])) < 0.1  # no spike leaks through
    # a sample with non-finite time is held too, output time stays finite
    o = flt.process(math.nan, [0.0, -4.0, 0.0], ZERO, I3)
    assert math.isfinite(o.t)
    # a non-finite attitude holds the last surface-frame force
    o = flt.process(2.0, [0.0, -4.0, 0.0], ZERO, np.full((3, 3), math.nan))
    assert o.held and np.all(np.isfinite(o.f_contact_surface))
    assert o.rejected_nonfinite == len(bad) + 1


def test_a_lasting_step_is_accepted_not_held_forever(params):
    flt = FtFilter(params)
    forces = [ZERO] * 50 + [np.array([0.0, -60.0, 0.0])] * 100  # an impact-like real step
    outs = _feed(flt, forces)
    assert outs[-1].rejected_spikes == params.spike_max_samples
    assert np.allclose(outs[-1].f_contact_surface, [0.0, -60.0, 0.0], atol=1e-3)


def test_nothing_to_hold_returns_none(params):
    flt = FtFilter(params)
    assert flt.process(0.0, [math.nan, 0.0, 0.0], ZERO, I3) is None
    assert flt.rejected_nonfinite == 1
    assert flt.process(0.001, [0.0, 0.0, 1.0], ZERO, I3) is not None
    with pytest.raises(SensorDataError):
        flt.process(0.002, [0.0, 0.0], ZERO, I3)
    with pytest.raises(SensorDataError):
        flt.process(0.002, ZERO, ZERO, np.eye(2))


def test_saturation_is_flagged(params):
    flt = FtFilter(params)
    sat = params.saturation_force_n
    outs = _feed(flt, [ZERO] * 5 + [np.array([0.0, -sat, 0.0])] * 10 + [ZERO] * 5)
    flags = [o.saturated for o in outs]
    assert flags == [False] * 5 + [True] * 10 + [False] * 5
    assert outs[-1].saturated_samples == 10
    o = flt.process(1.0, ZERO, [0.0, params.saturation_torque_nm * 1.01, 0.0], I3)
    assert o.saturated and o.saturated_samples == 11


# --------------------------------------------------------------------------- parameters


def _section() -> dict:
    return load_ros_parameters(config_dir() / "estimator.yaml", "ft_bridge")


def test_default_parameters(params):
    assert params.sample_rate_hz == 1000.0 and params.cutoff_hz == 30.0 and params.order == 2


@pytest.mark.parametrize("key, value", [
    ("cutoff", 600.0),  # above Nyquist
    ("cutoff", -1.0),
    ("sample_rate", "1k"),
    ("order", 0),
    ("order", 2.0),
    ("spike_threshold", math.inf),
    ("spike_max_samples", 0),
    ("saturation_force", 0.0),
    ("tare_samples", None),
])
def test_bad_values_raise_config_error_naming_the_key(key, value):
    params = _section()
    params["ft_filter"][key] = value
    with pytest.raises(ConfigError) as err:
        ft_filter_params_from(params, "estimator.yaml")
    assert err.value.key == f"ft_filter.{key}"
    assert f"ft_filter.{key}" in str(err.value)


def test_missing_section_in_file(tmp_path):
    path = tmp_path / "estimator.yaml"
    path.write_text(yaml.safe_dump({"ft_bridge": {"ros__parameters": {"other": {}}}}))
    with pytest.raises(ConfigError, match="ft_filter"):
        load_ft_filter_params(path)
