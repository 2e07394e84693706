"""The rotor-failure detector: one rotor stuck or off, from measured versus commanded speed (pure numpy)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aphi_base.config_reader import check_positive
from aphi_base.params import RobotParams
from aphi_control.core.esc import EscModel

_TIME_TOL = 1e-9



@dataclass(frozen=True)
class RotorFailureParams:
    """Thresholds of :class:`RotorFailureDetector`."""

    residual_threshold_hz: float
    """|measured - expected| speed above which a rotor is suspect (Hz); hover is about 65 Hz."""
    persistence_s: float
    """A rotor is declared failed after being suspect this long without interruption (s)."""
    source: str = field(default="RotorFailureParams", compare=False)

    def __post_init__(self) -> None:
        check_positive(self.source, self, ("residual_threshold_hz", "persistence_s"))


class RotorFailureDetector:
    """One rotor stuck or off, from measured versus commanded speed.

    The commanded speeds are run through the same ESC model as the rotorcraft (first order,
    rate-limited), so a healthy rotor's residual is the model error only (0 in simulation); a
    residual above ``residual_threshold_hz`` for ``persistence_s`` declares that rotor failed
    (latched until :meth:`reset`).  Non-finite samples are ignored and counted.
    """

    def __init__(self, robot: RobotParams, params: RotorFailureParams) -> None:
        self.params = params
        self._esc = EscModel(robot)
        self._n = robot.rotors.count
        self.reset()

    def reset(self, speed_hz=None) -> None:
        """Restart the model at ``speed_hz`` (scalar or (n,); default: the first measurement)."""
        self._started = False
        if speed_hz is not None:
            self._esc.reset(speed_hz, armed=True)
            self._started = True
        self._suspect_since = [math.nan] * self._n  # s; NaN = not suspect
        self.failed_rotor: int | None = None
        self.t_detect: float | None = None
        self._residual = [0.0] * self._n
        self.rejected_samples = 0

    @property
    def failed(self) -> bool:
        return self.failed_rotor is not None

    @property
    def model(self) -> EscModel:
        """The ESC model the commands run through (the rotorcraft's C kernel steps it)."""
        return self._esc

    @property
    def persistence_limit_s(self) -> float:
        """The suspect time at which a rotor is declared failed (s): the persistence less a tolerance."""
        return self.params.persistence_s - _TIME_TOL

    def kernel_ready(self, dt: float) -> bool:
        """Started, nothing declared and the model set up for steps of ``dt``: the rotorcraft's C
        kernel may run the next steps (:mod:`aphi_control.core.rate_kernel`)."""
        return self._started and self.failed_rotor is None and self._esc.kernel_ready(dt)

    @property
    def residual_hz(self) -> np.ndarray:
        """|measured - expected| speed of each rotor at the last update (Hz, (n,))."""
        return np.array(self._residual)

    def update(self, t: float, command_hz, measured_hz, dt: float) -> int | None:
        """Feed one ESC period: the command held over the last ``dt`` (s) and the speeds measured
        at its end (Hz, (n,)).  Returns the failed rotor's index (0-based) or None."""
        cmd = np.asarray(command_hz, dtype=float).reshape(-1)
        meas = np.asarray(measured_hz, dtype=float).reshape(-1)
        if cmd.shape != (self._n,) or meas.shape != (self._n,):
            self.rejected_samples += 1
            return self.failed_rotor
        return self.update_values(t, cmd.tolist(), meas.tolist(), dt)

    def update_values(self, t: float, command_hz: list, measured_hz: list, dt: float) -> int | None:
        """:meth:`update` on lists of n floats (the rotorcraft's per-step path; plain floats, the
        same arithmetic as the vector form it replaced)."""
        if not (all(map(math.isfinite, command_hz)) and all(map(math.isfinite, measured_hz))
                and math.isfinite(t) and dt > 0.0):
            self.rejected_samples += 1
            return self.failed_rotor
        if not self._started:
            self._esc.reset(measured_hz, armed=True)
            self._started = True
            return self.failed_rotor
        expected = self._esc.advance(command_hz, dt)
        res = self._residual = [abs(m - e) for m, e in zip(measured_hz, expected)]
        thr = self.params.residual_threshold_hz
        since = self._suspect_since
        any_suspect = False
        for i, r in enumerate(res):
            if r > thr:
                any_suspect = True
                if since[i] != since[i]:  # NaN: suspect from now on
                    since[i] = t
            else:
                since[i] = math.nan
        if self.failed_rotor is None and any_suspect:
            limit = self.persistence_limit_s
            for i, r in enumerate(res):  # the lowest index first, as a scan of the rotors would find it
                if r > thr and t - since[i] >= limit:
                    self.failed_rotor = i
                    self.t_detect = t
                    break
        return self.failed_rotor
