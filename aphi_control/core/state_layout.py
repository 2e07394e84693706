"""Where each block sits in the NMPC state, for both attitude representations (``nmpc.attitude``).

    euler:      x = [p(3), p_dot(3), eta(3),  omega(3), gamma(6), f_c(3), dp(3), dp_dot(3)]
    quaternion: x = [p(3), p_dot(3), q(4),    omega(3), gamma(6), f_c(3), dp(3), dp_dot(3)]

The blocks after the attitude exist per variant (tracking: up to gamma; impedance and hybrid: up
to f_c; admittance: all).  eta = ZYX Euler angles [roll, pitch, yaw] (rad); q = the unit
quaternion [w, x, y, z] of R_world_body (Hamilton, :mod:`aphi_base.rotation`).  The Euler
layout's slices are :mod:`aphi_control.core.dynamics`'s constants (the thesis layout).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from aphi_base.rotation import quat_to_euler

ATTITUDES = ("euler", "quaternion")

#: States after the attitude block per variant: omega, gamma (+ f_c (+ dp, dp_dot)).
_TAIL = {"tracking": 9, "impedance": 12, "hybrid": 12, "admittance": 18}


@dataclass(frozen=True)
class StateLayout:
    """Slices of one variant's state; ``n_att`` = 3 (Euler angles) or 4 (unit quaternion)."""

    variant: str
    attitude: str

    def __post_init__(self) -> None:
        if self.attitude not in ATTITUDES:
            raise ValueError(f"attitude must be one of {ATTITUDES}, got {self.attitude!r}")
        if self.variant not in _TAIL:
            raise ValueError(f"unknown variant {self.variant!r}")

    @cached_property
    def quaternion(self) -> bool:
        return self.attitude == "quaternion"

    @cached_property
    def n_att(self) -> int:
        return 4 if self.quaternion else 3

    @cached_property
    def nx(self) -> int:
        return 6 + self.n_att + _TAIL[self.variant]

    def _block(self, start: int, n: int) -> slice:
        return slice(6 + self.n_att + start, 6 + self.n_att + start + n)

    P = slice(0, 3)
    V = slice(3, 6)

    @cached_property
    def ATT(self) -> slice:
        """The attitude block (eta (3) or q (4))."""
        return slice(6, 6 + self.n_att)

    @cached_property
    def OMEGA(self) -> slice:
        return self._block(0, 3)

    @cached_property
    def GAMMA(self) -> slice:
        return self._block(3, 6)

    @cached_property
    def FC(self) -> slice:
        """The contact force f_c (F_S, N); only in variants with it (KeyError-free: check has_force)."""
        return self._block(9, 3)

    @cached_property
    def DP(self) -> slice:
        return self._block(12, 3)

    @cached_property
    def DV(self) -> slice:
        return self._block(15, 3)

    @cached_property
    def has_force(self) -> bool:
        return _TAIL[self.variant] >= 12

    @cached_property
    def has_admittance(self) -> bool:
        return _TAIL[self.variant] >= 18

    @cached_property
    def gamma_idx(self) -> np.ndarray:
        return np.arange(self.GAMMA.start, self.GAMMA.stop)

    def domain(self, max_speed: float, max_tilt: float, max_rate: float) -> tuple[int, np.ndarray]:
        """(offset, limits) of a plausible iterate's |x| from p_dot to omega: Euler: |roll|, |pitch|
        <= max_tilt (the singularity at pitch = 90 deg), yaw free; quaternion: the same tilt as
        |q_x|, |q_y| <= sin(max_tilt / 2) (a roll or pitch of max_tilt at any yaw: q = q_yaw (x)
        q_tilt has sqrt(q_x^2 + q_y^2) = sin(tilt / 2)), yaw free, |q_w|, |q_z| <= 2 (a runaway norm)."""
        s = float(np.sin(0.5 * max_tilt))
        att = [max_tilt, max_tilt, np.inf] if not self.quaternion else [2.0, s, s, 2.0]
        return self.V.start, np.array([max_speed] * 3 + att + [max_rate] * 3)

    def euler_angles(self, X: np.ndarray) -> np.ndarray:
        """ZYX Euler angles (K, 3) (rad) of the attitude of the states X (K, nx)."""
        att = np.asarray(X)[:, self.ATT]
        if not self.quaternion:
            return att
        return np.array([quat_to_euler(q) for q in att]).reshape(-1, 3)
