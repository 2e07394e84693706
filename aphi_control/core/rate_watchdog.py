"""Rate watchdog of a sample stream, in simulated time (issue 6: the graph side of the watchdogs).

Pure Python, no rclpy: a node feeds the stamps of a stream with :meth:`RateWatchdog.sample` and
evaluates it with :meth:`RateWatchdog.update` at its own pace (the rotorcraft at every control
period).  The measured rate is the number of samples stamped in the sliding window
(now - ``window_s``, now] divided by ``window_s``; the stream is *low* when that rate is below
``min_fraction`` x ``nominal_rate_hz`` and recovers as soon as it is back at or above it.  No
judgement is made before one full window has passed since the monitor started (its first sample
or update), so a stream that starts with the run is not flagged while the window fills; a stream
that never delivers anything is flagged once that first window has passed.

Stamps must increase: a stamp not after the previous one (a re-sent sample of the lockstep heal)
or a non-finite one is not counted (``duplicates`` / ``rejected``), so a re-sent batch never
inflates the rate.  At most ``MAX_RATE_FACTOR`` x the nominal rate is measured (the stored
stamps are bounded); only rates below nominal matter here.
"""
from __future__ import annotations

import math
import operator
from collections import deque
from dataclasses import dataclass, field
from typing import Mapping

from aphi_base.config_reader import check_positive, config_dir, is_finite_number, packaged_parameters
from aphi_base.errors import ConfigError
from aphi_base.schema import section_values

MAX_RATE_FACTOR = 4
"""Measured rates are capped at this multiple of the nominal rate (bounds the stored stamps)."""

_TIME_TOL_S = 1e-9
"""Window boundaries are compared with this tolerance (stamps are integer nanoseconds in the graph)."""


@dataclass(frozen=True)
class RateWatchdogParams:
    """Nominal rate and thresholds of one :class:`RateWatchdog` (validated on construction)."""

    nominal_rate_hz: float
    """Rate the stream should have (Hz, in simulated time), e.g. 1000 for the IMU."""
    window_s: float
    """Length of the sliding window the rate is measured over (s, simulated time)."""
    min_fraction: float
    """The stream is low below this fraction of the nominal rate, in (0, 1]."""
    source: str = field(default="RateWatchdogParams", compare=False)
    """Where the values came from (for error messages)."""

    def __post_init__(self) -> None:
        s = self.source
        check_positive(s, self, ("nominal_rate_hz", "window_s"))
        f = self.min_fraction
        if not (is_finite_number(f) and 0.0 < f <= 1.0):
            raise ConfigError(s, "min_fraction", f, "a number in (0, 1]")
        if self.nominal_rate_hz * self.window_s < 1.0 - 1e-9:
            raise ConfigError(s, "window_s", self.window_s,
                              f"a window holding at least one sample at {self.nominal_rate_hz:g} Hz "
                              f"(>= {1.0 / self.nominal_rate_hz:g} s)")

    @property
    def threshold_hz(self) -> float:
        """Rate below which the stream is low (Hz)."""
        return self.min_fraction * self.nominal_rate_hz


def rate_watchdog_params_from(params: Mapping, nominal_rate_hz: float, source: str = "<dict>") -> RateWatchdogParams:
    """:class:`RateWatchdogParams` of a stream of ``nominal_rate_hz`` with the rotorcraft node's window
    and threshold (``rotorcraft.rate_window``, ``rotorcraft.rate_min_fraction``)."""
    v = section_values(params, ("rotorcraft.rate_window", "rotorcraft.rate_min_fraction"), source)
    return RateWatchdogParams(nominal_rate_hz, v["rotorcraft.rate_window"], v["rotorcraft.rate_min_fraction"],
                              source=source)


def load_rate_watchdog_params(nominal_rate_hz: float) -> RateWatchdogParams:
    """The packaged window and threshold (the rotorcraft node's parameters in config/)."""
    return rate_watchdog_params_from(packaged_parameters("rotorcraft"), nominal_rate_hz, str(config_dir()))


class RateWatchdog:
    """Measured rate of one stream over a sliding window of simulated time (see the module doc).

    Parameters
    ----------
    params : RateWatchdogParams
        Nominal rate, window and threshold fraction.
    name : str
        The stream's name, used in :meth:`describe` (e.g. ``"imu"``).
    """

    def __init__(self, params: RateWatchdogParams, name: str = "stream") -> None:
        self.params = params
        self.name = name
        self._maxlen = int(math.ceil(MAX_RATE_FACTOR * params.nominal_rate_hz * params.window_s)) + 2
        self.reset()

    def reset(self) -> None:
        """Forget every sample and counter; the next sample or update starts a new first window."""
        self._stamps: deque[float] = deque(maxlen=self._maxlen)
        self._t_start: float | None = None
        self._t_now: float | None = None
        self._t_last_sample = -math.inf
        self.rate_hz = 0.0
        """Rate measured at the last :meth:`update` (Hz)."""
        self.low = False
        """Whether the stream was below the threshold at the last update."""
        self.trips = 0
        """Transitions from normal to low."""
        self.recoveries = 0
        """Transitions from low back to normal."""
        self.t_trip_s: float | None = None
        """Time of the last transition to low (s)."""
        self.samples = 0
        """Samples counted since the reset."""
        self.duplicates = 0
        """Samples not counted because their stamp was not after the previous one."""
        self.rejected = 0
        """Samples not counted because their stamp was not a finite number."""

    @property
    def judging(self) -> bool:
        """Whether a full window has passed since the start (before that the stream is never low)."""
        return (self._t_start is not None and self._t_now is not None
                and self._t_now - self._t_start >= self.params.window_s - _TIME_TOL_S)

    def sample(self, t_s: float) -> bool:
        """Count one sample stamped ``t_s`` (s); False (not counted) for a repeated, older or
        non-finite stamp."""
        if not is_finite_number(t_s):
            self.rejected += 1
            return False
        t = float(t_s)
        if t <= self._t_last_sample:
            self.duplicates += 1
            return False
        self._t_last_sample = t
        if self._t_start is None:
            self._t_start = t
        self._stamps.append(t)
        self.samples += 1
        return True

    def sample_block(self, stamps: list) -> None:
        """:meth:`sample` of each stamp in order, the same counts; strictly increasing finite
        Python floats after the last counted one are counted in one step."""
        if stamps and all(type(t) is float for t in stamps) and stamps[0] > self._t_last_sample \
                and math.isfinite(stamps[0]) and math.isfinite(stamps[-1]) \
                and all(map(operator.lt, stamps[:-1], stamps[1:])):
            self._t_last_sample = stamps[-1]  # increasing between two finite ends: all finite
            if self._t_start is None:
                self._t_start = stamps[0]
            self._stamps.extend(stamps)
            self.samples += len(stamps)
            return
        for t in stamps:
            self.sample(t)

    def update(self, now_s: float) -> bool:
        """Measure the rate over (now - window, now] at ``now_s`` (s) and judge it.

        Returns True when the judgement changed at this call (normal -> low or low -> normal).
        A ``now_s`` before the previous one, or non-finite, changes nothing (returns False).
        """
        if not is_finite_number(now_s) or (self._t_now is not None and now_s < self._t_now):
            return False
        now = float(now_s)
        self._t_now = now
        if self._t_start is None:
            self._t_start = now
        p = self.params
        d = self._stamps
        lo = now - p.window_s + _TIME_TOL_S
        while d and d[0] <= lo:
            d.popleft()
        ahead = 0  # samples stamped after now (a stream running ahead of the evaluation)
        for t in reversed(d):
            if t <= now + _TIME_TOL_S:
                break
            ahead += 1
        self.rate_hz = (len(d) - ahead) / p.window_s
        low = self.judging and self.rate_hz < p.threshold_hz - 1e-9
        changed = low != self.low
        if changed:
            if low:
                self.trips += 1
                self.t_trip_s = now
            else:
                self.recoveries += 1
        self.low = low
        return changed

    def describe(self) -> str:
        """One line for logs and diagnostics: the stream, its measured and its nominal rate."""
        p = self.params
        state = (f"below {p.min_fraction * 100:g} % of" if self.low else "nominal")
        return (f"{self.name} at {self.rate_hz:g} Hz, {state} {p.nominal_rate_hz:g} Hz "
                f"(over {p.window_s:g} s)")
