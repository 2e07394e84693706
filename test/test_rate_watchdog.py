"""RateWatchdog on synthetic stamp streams (integer nanoseconds, as in the lockstep graph)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from aphi_base.errors import ConfigError
from aphi_control.core.rate_watchdog import (MAX_RATE_FACTOR, RateWatchdog, RateWatchdogParams,
                                             load_rate_watchdog_params)

NS = 1_000_000_000
PERIOD_NS = 4_000_000  # the control period the rotorcraft evaluates at


def _run(wd: RateWatchdog, stamps_ns, t_end_ns: int, t_begin_ns: int = 0) -> list[tuple[float, bool, float]]:
    """Feed ``stamps_ns`` in order and update at every control period; [(now s, low, rate Hz)]."""
    stamps = sorted(stamps_ns)
    i, out = 0, []
    for now_ns in range(t_begin_ns, t_end_ns + 1, PERIOD_NS):
        while i < len(stamps) and stamps[i] <= now_ns:
            wd.sample(stamps[i] * 1e-9)
            i += 1
        wd.update(now_ns * 1e-9)
        out.append((now_ns * 1e-9, wd.low, wd.rate_hz))
    return out


def _imu(rate_hz: float = 1000.0, **kw) -> RateWatchdog:
    return RateWatchdog(dataclasses.replace(load_rate_watchdog_params(rate_hz), **kw), "imu")


def test_a_stream_at_the_nominal_rate_is_never_low():
    wd = _imu()
    trace = _run(wd, range(0, NS + 1, 1_000_000), NS)
    assert not any(low for _, low, _ in trace)
    assert wd.trips == 0
    judged = [rate for t, _, rate in trace if t >= 0.1]
    assert judged and all(rate == pytest.approx(1000.0) for rate in judged)


def test_half_rate_is_low_after_the_first_window_and_named_with_both_rates():
    wd = _imu()
    trace = _run(wd, range(0, NS + 1, 2_000_000), NS)
    assert not any(low for t, low, _ in trace if t < 0.1 - 1e-9), "judged before one window had passed"
    assert all(low for t, low, _ in trace if t >= 0.1 - 1e-9)
    assert wd.trips == 1 and wd.t_trip_s == pytest.approx(0.1)
    assert wd.rate_hz == pytest.approx(500.0)
    text = wd.describe()
    assert "imu" in text and "500 Hz" in text and "1000 Hz" in text and "80 %" in text


def test_recovers_within_one_window_when_the_rate_is_back():
    wd = _imu()
    stamps = list(range(0, 300_000_000, 2_000_000)) + list(range(300_000_000, NS + 1, 1_000_000))
    trace = _run(wd, stamps, NS)
    assert wd.trips == 1 and wd.recoveries == 1 and not wd.low
    t_back = min(t for t, low, _ in trace if t > 0.3 and not low)
    assert 0.3 < t_back <= 0.4 + 1e-9


def test_a_stream_that_stops_trips_within_one_window_and_reads_zero():
    wd = _imu()
    trace = _run(wd, range(0, 500_000_001, 1_000_000), NS)
    t_trip = min(t for t, low, _ in trace if low)
    assert 0.5 < t_trip <= 0.6 + 1e-9
    assert wd.rate_hz == 0.0 and wd.low and wd.trips == 1


def test_a_stream_that_never_delivers_is_low_once_a_window_has_passed():
    wd = _imu()
    trace = _run(wd, [], 200_000_000)
    assert not any(low for t, low, _ in trace if t < 0.1 - 1e-9)
    assert trace[-1][1] and wd.rate_hz == 0.0


def test_the_threshold_is_inclusive_at_exactly_80_percent():
    at_80 = [t for t in range(0, NS + 1, 1_000_000) if (t // 1_000_000) % 5 != 0]   # 4 of 5 samples
    wd = _imu()
    _run(wd, at_80, NS)
    assert wd.rate_hz == pytest.approx(800.0) and wd.trips == 0
    below = [t for t in range(0, NS + 1, 1_000_000) if (t // 1_000_000) % 5 not in (0, 1)]  # 3 of 5
    wd = _imu()
    _run(wd, below, NS)
    assert wd.low and wd.rate_hz == pytest.approx(600.0)


def test_window_and_fraction_are_configurable():
    # 250 Hz commands at 60 %: low at 50 %, not at 70 %, with a 0.2 s window
    half = range(0, NS + 1, 8_000_000)
    wd = RateWatchdog(RateWatchdogParams(250.0, window_s=0.2, min_fraction=0.6), "command")
    trace = _run(wd, half, NS)
    assert wd.low and wd.rate_hz == pytest.approx(125.0)
    assert min(t for t, low, _ in trace if low) == pytest.approx(0.2)
    seventy = [t for t in range(0, NS + 1, 4_000_000) if (t // 4_000_000) % 10 not in (0, 1, 2)]
    wd = RateWatchdog(RateWatchdogParams(250.0, window_s=0.2, min_fraction=0.6), "command")
    _run(wd, seventy, NS)
    assert not wd.low and wd.rate_hz == pytest.approx(175.0)


def test_resent_samples_are_not_counted_twice():
    wd = _imu()
    for now_ns in range(0, 200_000_001, PERIOD_NS):
        batch = range(max(0, now_ns - PERIOD_NS + 1_000_000), now_ns + 1, 1_000_000)
        for _ in range(2):  # every batch delivered twice (the lockstep heal re-sends it)
            for t in batch:
                wd.sample(t * 1e-9)
        wd.update(now_ns * 1e-9)
    assert wd.rate_hz == pytest.approx(1000.0)
    assert wd.duplicates == wd.samples


def test_samples_stamped_after_now_wait_for_their_window():
    wd = _imu()
    for t in range(0, 200_000_001, 1_000_000):
        wd.sample(t * 1e-9)
    wd.update(0.1)
    assert wd.rate_hz == pytest.approx(1000.0)  # (0, 0.1]: 100 samples, the 100 later ones not yet
    wd.update(0.2)
    assert wd.rate_hz == pytest.approx(1000.0)


def test_bad_stamps_and_times_are_counted_and_ignored():
    wd = _imu()
    assert not wd.sample(math.nan) and not wd.sample(math.inf) and not wd.sample("0.1")
    assert wd.rejected == 3 and wd.samples == 0
    wd.sample(0.0)
    assert wd.update(0.2)               # low: one sample in the window
    assert not wd.update(0.1)           # time going backwards is ignored
    assert not wd.update(math.nan)
    assert wd.low and wd.trips == 1


def test_measured_rate_is_capped_at_the_stored_stamps():
    wd = _imu(100.0)
    for i in range(1, 1001):  # 10 kHz for 0.1 s: 100x nominal
        wd.sample(i * 1e-4)
    wd.update(0.1)
    assert not wd.low
    assert wd.rate_hz <= (MAX_RATE_FACTOR * 100.0 * 0.1 + 2) / 0.1


def test_reset_starts_a_new_first_window():
    wd = _imu()
    _run(wd, [], 200_000_000)
    assert wd.low
    wd.reset()
    assert not wd.low and wd.trips == 0
    wd.update(0.25)
    assert not wd.low  # a new start: no judgement before one window


@pytest.mark.parametrize("kwargs, key", [
    (dict(nominal_rate_hz=0.0), "nominal_rate_hz"),
    (dict(nominal_rate_hz=math.nan), "nominal_rate_hz"),
    (dict(nominal_rate_hz=1000.0, window_s=-0.1), "window_s"),
    (dict(nominal_rate_hz=1000.0, min_fraction=0.0), "min_fraction"),
    (dict(nominal_rate_hz=1000.0, min_fraction=1.5), "min_fraction"),
    (dict(nominal_rate_hz=1000.0, min_fraction=True), "min_fraction"),
    (dict(nominal_rate_hz=5.0, window_s=0.1), "window_s"),   # not one sample per window
])
def test_bad_parameters_name_the_key(kwargs, key):
    with pytest.raises(ConfigError) as e:
        dataclasses.replace(load_rate_watchdog_params(1000.0), source="test.yaml", **kwargs)
    assert e.value.key == key and "test.yaml" in str(e.value)


def test_sample_block_counts_as_samples_one_by_one():
    blocks = [[0.001, 0.002, 0.003, 0.004], [0.005, 0.006], [0.006, 0.007], [0.009, math.nan, 0.010],
              [0.011, 0.0105, 0.012], [0.013, math.inf], [True, 0.02], [0.021, 0.022]]
    one, block = _imu(), _imu()
    for b in blocks:
        for t in b:
            one.sample(t)
        block.sample_block(b)
        state = lambda wd: (wd.samples, wd.duplicates, wd.rejected, wd._t_last_sample, wd._t_start,  # noqa: E731
                            list(wd._stamps))
        assert state(block) == state(one)
    assert one.duplicates >= 2 and one.rejected >= 3
