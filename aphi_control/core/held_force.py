"""The contact force the robot holds against the surface: the measured force without the collision
impulse (``nmpc.admittance_contact_force: held``, the predictive admittance, issue 14).

Along the surface normal y_S the robot's momentum balance is

    m a_n = f_push + f_n,        f_push = y_S . (R G_1 gamma - m g e_3)    (N, F_W)

f_push the push of its non-contact forces (the thrusts gamma it commands and gravity) into the
surface and f_n = y_S . R_S f_c <= 0 the contact force on it.  At rest on the surface -f_n = f_push.
In a collision the surface also absorbs the tool's momentum, -f_n = f_push - m a_n >> f_push for a
few milliseconds (measured: 17.6 N against a push of about 0 N at a 0.044 m/s touch), which the F/T
filter spreads over some 25 ms.  The held force is the measured one with its normal push limited
to f_push (>= 0):

    f_held = f_c,  its normal component  -min(-f_c,y, max(f_push, 0))  when -f_c,y > 0     (N, F_S)

so the predictive admittance (its f_c state, which the rigid-contact model then holds against the
actuators, and the admittance's own state) sees what the actuators hold, not the collision; at
rest both are the measured force.  The tangential components (friction) pass unchanged.  The
price: while an external agent pushes the tool away (a_n < 0 in contact) the admittance sees the
actuators' share m a_n less, as if its mass were M + m along the normal.
"""
from __future__ import annotations

import math

import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams

MODES = ("measured", "held")
"""Values of ``nmpc.admittance_contact_force``."""


def _euler_matrix_row_dot(eta, v_world) -> tuple[float, float, float]:
    """R(eta)' v (3,) for ZYX Euler angles eta = [roll, pitch, yaw] (rad): the world vector in F_B."""
    cr, sr = math.cos(eta[0]), math.sin(eta[0])
    cp, sp = math.cos(eta[1]), math.sin(eta[1])
    cy, sy = math.cos(eta[2]), math.sin(eta[2])
    x, y, z = v_world
    a = cy * x + sy * y
    return (cp * a - sp * z, sr * sp * a + cr * (cy * y - sy * x) + sr * cp * z,
            cr * sp * a - sr * (cy * y - sy * x) + cr * cp * z)


def _quat_matrix_row_dot(q, v_world) -> tuple[float, float, float]:
    """R(q)' v (3,) for a unit quaternion q = [w, x, y, z] of R_world_body."""
    w, x, y, z = q
    vx, vy, vz = v_world
    return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz,
            2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz,
            2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz)


class HeldForce:
    """``held(f_c_surface (3,) F_S, attitude (3,) Euler or (4,) q, gamma (6,) N) -> f_held (3,) F_S``."""

    def __init__(self, robot: RobotParams, R_S: np.ndarray, quaternion: bool) -> None:
        R_S = np.asarray(R_S, dtype=float)
        self.normal_world = tuple(float(v) for v in R_S[:, 1])
        self._gravity_push = -robot.mass_kg * robot.gravity_mps2 * self.normal_world[2]
        self._G1 = np.ascontiguousarray(wrench_map(robot)[:3, :])
        self._in_body = _quat_matrix_row_dot if quaternion else _euler_matrix_row_dot
        self.out = np.zeros(3)

    def kernel_constants(self) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """(G_1 (3, 6) C-contiguous, (normal_world (3,), gravity push (N))): what the fused RTI step
        needs to compute the held force itself (rti_kernel.c, held_force, the same arithmetic)."""
        return self._G1, (*self.normal_world, self._gravity_push)

    def push_n(self, attitude, gamma) -> float:
        """f_push (N): the normal push of the thrusts ``gamma`` at ``attitude`` and of gravity."""
        n_body = self._in_body(attitude, self.normal_world)
        fx, fy, fz = (self._G1 @ gamma).tolist()
        return n_body[0] * fx + n_body[1] * fy + n_body[2] * fz + self._gravity_push

    def __call__(self, f_contact_surface, attitude, gamma) -> np.ndarray:
        out = self.out
        out[:] = f_contact_surface
        pushed = -float(out[1])
        if pushed > 0.0:
            out[1] = -min(pushed, max(self.push_n(attitude, gamma), 0.0))
        return out
