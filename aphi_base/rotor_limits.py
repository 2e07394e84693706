"""Rotor speed / thrust conversion and the actuator limits (SPEC section 2, decision "rotor rate limits").

Speeds w in Hz (revolutions per second); thrust gamma = c_f w^2.  The thrust-rate bounds follow
from the rotor acceleration bounds by dgamma/dt = 2 c_f w dw/dt, with w = sqrt(gamma / c_f):

    upper(gamma) = 2 sqrt(c_f gamma) A0 - 2 A1 gamma / w_ref
    lower(gamma) = -(2 sqrt(c_f gamma) D0 + 2 D1 gamma / w_ref)

Every function works elementwise on numpy arrays and on CasADi symbols (``sqrt`` dispatch).
"""
from __future__ import annotations

import numpy as np

from aphi_base.params import RobotParams


def _sqrt(x):
    return x ** 0.5 if not isinstance(x, (float, int, np.ndarray, np.generic)) else np.sqrt(x)


def thrust_from_speed(robot: RobotParams, speed_hz):
    """gamma = c_f w^2 (N) from w (Hz)."""
    return robot.rotors.thrust_coefficient * speed_hz * speed_hz


def speed_from_thrust(robot: RobotParams, thrust_n):
    """w = sqrt(gamma / c_f) (Hz) from gamma (N); gamma must be >= 0."""
    return _sqrt(thrust_n / robot.rotors.thrust_coefficient)


def speed_accel_bounds(robot: RobotParams, speed_hz):
    """(dw_min, dw_max) in Hz/s at rotor speed w (Hz)."""
    q = robot.rotor_rate
    ratio = speed_hz / q.speed_ref_hz
    return -(q.decel_max_at_zero + q.decel_max_slope * ratio), q.accel_max_at_zero - q.accel_max_slope * ratio


def thrust_rate_coefficients(robot: RobotParams) -> tuple[float, float, float, float]:
    """(a, b, c, d) of the closed form upper = a sqrt(gamma) - b gamma, lower = -(c sqrt(gamma) + d gamma).

    The one definition of the bounds' arithmetic: :func:`thrust_rate_bounds`, the RTI's QP
    bounds and the controller's output guard all evaluate it.
    """
    root_cf = float(np.sqrt(robot.rotors.thrust_coefficient))
    q = robot.rotor_rate
    return (2.0 * root_cf * q.accel_max_at_zero, 2.0 * q.accel_max_slope / q.speed_ref_hz,
            2.0 * root_cf * q.decel_max_at_zero, 2.0 * q.decel_max_slope / q.speed_ref_hz)


def thrust_rate_bounds(robot: RobotParams, thrust_n):
    """(dgamma_min, dgamma_max) in N/s at thrust gamma (N): Eq. (2.36)'s time-varying limits."""
    a, b, c, d = thrust_rate_coefficients(robot)
    root = _sqrt(thrust_n)  # c_f w = sqrt(c_f gamma), folded into a and c
    return -(c * root + d * thrust_n), a * root - b * thrust_n


def thrust_rate_bounds_jacobian(robot: RobotParams, thrust_n: np.ndarray):
    """d(lower)/dgamma and d(upper)/dgamma (1/s) at gamma (N), elementwise (numpy)."""
    cf = robot.rotors.thrust_coefficient
    q = robot.rotor_rate
    droot = 0.5 * np.sqrt(cf / np.asarray(thrust_n, dtype=float))
    d_upper = 2.0 * droot * q.accel_max_at_zero - 2.0 * q.accel_max_slope / q.speed_ref_hz
    d_lower = -(2.0 * droot * q.decel_max_at_zero + 2.0 * q.decel_max_slope / q.speed_ref_hz)
    return d_lower, d_upper


def thrust_bounds(robot: RobotParams, thrust_max_n: float | None = None) -> tuple[float, float]:
    """(gamma_min, gamma_max) in N; ``thrust_max_n`` overrides the upper bound (e.g. 6.1 N)."""
    upper = robot.rotors.thrust_max_n if thrust_max_n is None else float(thrust_max_n)
    return robot.rotors.thrust_min_n, upper
