"""The ESC speed loop of the rotors (SPEC section 2, decision "rotor rate limits"; simulation only).

Per rotor, with w in Hz (revolutions per second):

    w_dot = (w_cmd - w) / tau,   clipped to [dw_min(w), dw_max(w)]   (speed_accel_bounds)

discretised exactly over a step dt (so the speed never overshoots the command), then the
acceleration of the step, (w_new - w) / dt, is clipped to the bounds evaluated at the speed of the
start of the step.  While armed the command is clipped to [w_min, w_max] and the speed never
exceeds w_max; the lower clip to w_min applies once the rotor has spun up to it (a spin-up from
rest respects the acceleration bound instead of jumping to w_min).  Disarmed, the rotors coast
down towards 0 along the same first-order law, never faster than the deceleration bound.

A non-finite command element is never propagated: that rotor keeps its previous command and the
element is counted in :attr:`EscModel.rejected_commands`.
"""
from __future__ import annotations

import math

import numpy as np

from aphi_base.cbuild import PointerCache
from aphi_base.errors import ConfigError
from aphi_base.params import RobotParams

#: Below this speed (Hz) a disarmed rotor is considered stopped.
STOP_SPEED_HZ = 0.05


class EscModel(PointerCache):
    """First-order, rate-limited rotor speed loop for the n rotors of ``robot``.

    Parameters
    ----------
    robot : RobotParams
        Provides tau (``robot.esc.time_constant_s``), the speed limits and the acceleration bounds.
    """

    _CTYPES = {"_kc_cp": "_kc"}  # the armed step's constants for the rotorcraft's C kernel

    def __init__(self, robot: RobotParams) -> None:
        self._robot = robot
        self._n = robot.rotors.count
        self._tau = robot.esc.time_constant_s
        self._w_min = robot.rotors.speed_min_hz
        self._w_max = robot.rotors.speed_max_hz
        self._speed = [0.0] * self._n  # plain floats (see advance)
        self._cmd = [0.0] * self._n
        self._armed = False
        self._last_dt = -1.0
        self._decay = 0.0
        self.rejected_commands = 0
        """Number of non-finite command elements replaced by the previous command."""

    # ------------------------------------------------------------------ state
    @property
    def speed_hz(self) -> np.ndarray:
        """Current rotor speeds w (n,) in Hz (a copy)."""
        return np.array(self._speed)

    @property
    def command_hz(self) -> np.ndarray:
        """Command currently held (n,) in Hz, after the non-finite filter and the clip (a copy)."""
        return np.array(self._cmd)

    @property
    def armed(self) -> bool:
        """True while the speed loop tracks commands."""
        return self._armed

    def kernel_ready(self, dt: float) -> bool:
        """Armed and the coefficients set up for steps of ``dt`` (s): the C kernel of the
        rotorcraft's period may step this model (:meth:`kernel_coefficients`)."""
        return self._armed and dt == self._last_dt

    def kernel_coefficients_ptr(self):
        """A ctypes pointer to the armed step's constants for the C kernel (decay, d0, d1, a0, a1, w_min,
        w_max; set up with the coefficients of the step, see :meth:`kernel_ready`)."""
        return self._kc_cp

    def reset(self, speed_hz=0.0, armed: bool | None = None) -> None:
        """Set the speeds (scalar or (n,), Hz), hold them as the command, zero the counters.

        ``armed`` defaults to True when every speed is > 0.
        """
        w = np.broadcast_to(np.asarray(speed_hz, dtype=float), (self._n,)).copy()
        if not np.all(np.isfinite(w)) or np.any(w < 0.0):
            raise ConfigError("EscModel.reset", "speed_hz", w.tolist(), "finite speeds >= 0 Hz")
        self._speed = np.minimum(w, self._w_max).tolist()
        self._cmd = list(self._speed)
        self._armed = bool(np.all(w > 0.0)) if armed is None else bool(armed)
        self.rejected_commands = 0

    def arm(self) -> None:
        """Start tracking commands (the rotorcraft node does the soft-start ramp)."""
        self._armed = True

    def disarm(self) -> None:
        """Stop tracking commands: the rotors coast down to 0 within the deceleration bound."""
        self._armed = False
        self._cmd = [0.0] * self._n

    # ------------------------------------------------------------------ dynamics
    def _coefficients(self, dt: float) -> None:
        """Precompute the per-step constants of the first-order law and the bounds for ``dt``."""
        q = self._robot.rotor_rate
        self._last_dt = dt
        self._decay = math.exp(-dt / self._tau)
        # w + dw_min(w) dt = w (1 - d1) - d0 ;  w + dw_max(w) dt = w (1 - a1) + a0
        self._d0 = q.decel_max_at_zero * dt
        self._d1 = 1.0 - q.decel_max_slope * dt / q.speed_ref_hz
        self._a0 = q.accel_max_at_zero * dt
        self._a1 = 1.0 - q.accel_max_slope * dt / q.speed_ref_hz
        self._kc = np.array([self._decay, self._d0, self._d1, self._a0, self._a1, self._w_min, self._w_max])
        self._cache_pointers()

    def step(self, cmd_hz, dt: float) -> np.ndarray:
        """Advance by ``dt`` (s) with the command ``cmd_hz`` (n,) in Hz; return the new speeds (a copy).

        Ignored (but still filtered) while disarmed.
        """
        cmd = np.asarray(cmd_hz, dtype=float)
        if cmd.shape != (self._n,):
            raise ConfigError("EscModel.step", "cmd_hz", cmd.shape, f"shape ({self._n},)")
        return np.array(self.advance(cmd.tolist(), dt))

    def advance(self, cmd_hz: list, dt: float) -> list:
        """:meth:`step` on plain floats: ``cmd_hz`` a list of n floats (Hz), the new speeds as a
        new list.  The same arithmetic element by element as the vector form it replaced (six
        rotors are too few for numpy's per-call cost): ``w dec + c (1 - dec)``, then the two
        bounds ``max(., w d1 - d0)``, ``min(., w a1 + a0)``."""
        if dt != self._last_dt:
            if not dt > 0.0:
                raise ConfigError("EscModel.step", "dt", dt, "a time step > 0 s")
            self._coefficients(dt)
        if not all(map(math.isfinite, cmd_hz)):
            held = self._cmd
            self.rejected_commands += sum(1 for c in cmd_hz if not math.isfinite(c))
            cmd_hz = [c if math.isfinite(c) else h for c, h in zip(cmd_hz, held)]
        dec, d0, d1, a0, a1 = self._decay, self._d0, self._d1, self._a0, self._a1
        out = []
        if self._armed:
            lo, hi, rest = self._w_min, self._w_max, 1.0 - dec
            held = []
            for w, c in zip(self._speed, cmd_hz):
                c = c if c >= lo else lo
                c = c if c <= hi else hi
                held.append(c)
                v = w * dec + c * rest  # exact first-order response over dt: never overshoots
                b = w * d1 - d0  # acceleration bounds at the speed of the start of the step
                v = v if v >= b else b
                b = w * a1 + a0
                out.append(v if v <= b else b)
            self._cmd = held
        else:
            for w in self._speed:
                v = w * dec
                b = w * d1 - d0
                v = v if v >= b else b
                b = w * a1 + a0
                v = v if v <= b else b
                out.append(0.0 if v < STOP_SPEED_HZ else v)  # >= 0, stopped below STOP_SPEED_HZ
        # While armed with w and the command in [w_min, w_max] the result stays in that range
        # (a convex combination, then a clip towards w); a spin-up from below w_min is rate-limited.
        self._speed = out
        return list(out)
