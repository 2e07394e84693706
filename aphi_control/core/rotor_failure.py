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
        self._suspect_since = np.full(self._n, np.nan)  # s; NaN = not suspect
        self.failed_rotor: int | None = None
        self.t_detect: float | None = None
        self.residual_hz = np.zeros(self._n)
        self.rejected_samples = 0

    @property
    def failed(self) -> bool:
        return self.failed_rotor is not None

    def update(self, t: float, command_hz, measured_hz, dt: float) -> int | None:
        """Feed one ESC period: the command held over the last ``dt`` (s) and the speeds measured
        at its end (Hz, (n,)).  Returns the failed rotor's index (0-based) or None."""
        cmd = np.asarray(command_hz, dtype=float).reshape(-1)
        meas = np.asarray(measured_hz, dtype=float).reshape(-1)
        if cmd.shape != (self._n,) or meas.shape != (self._n,) or not (np.isfinite(cmd).all()
                                                                      and np.isfinite(meas).all()
                                                                      and math.isfinite(t) and dt > 0.0):
            self.rejected_samples += 1
            return self.failed_rotor
        if not self._started:
            self._esc.reset(meas, armed=True)
            self._started = True
            return self.failed_rotor
        expected = self._esc.step(cmd, dt)
        self.residual_hz = np.abs(meas - expected)
        suspect = self.residual_hz > self.params.residual_threshold_hz
        since = self._suspect_since
        since[~suspect] = np.nan
        since[suspect & np.isnan(since)] = t
        if self.failed_rotor is None and suspect.any():
            failed = np.flatnonzero(suspect & (t - since >= self.params.persistence_s - _TIME_TOL))
            if failed.size:  # the lowest index first, as a scan of the rotors would find it
                self.failed_rotor = int(failed[0])
                self.t_detect = t
        return self.failed_rotor
