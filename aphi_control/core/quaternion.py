"""Unit-quaternion attitude for the NMPC (``nmpc.attitude: quaternion``).

q = [w, x, y, z] of R_world_body (Hamilton, as :mod:`aphi_base.rotation`); omega in F_B (rad/s).

- kinematics: q_dot = 1/2 q (x) [0, omega]  (the norm is kept by re-normalising the iterate at
  every shift, :func:`normalise_rows`);
- attitude error: the ZYX angles [roll, pitch, yaw] (rad, (3,)) of the error rotation
  R_e = R(q_r)' R(q), the body's attitude seen from the reference attitude.  A function of the
  relative rotation only (the same for q and -q, no difference of angles to wrap: a yaw error
  across +-180 deg is the short rotation); for a level reference (roll_r = pitch_r = 0, every
  task here) it equals the wrapped Euler-angle error [roll, pitch, yaw - yaw_r] exactly, so
  Tables 5.1-5.3's attitude weights keep their meaning (docs/QUATERNION.md).  Singular only at
  a pitch ERROR of +-90 deg.

Functions named ``*_ca`` take CasADi symbols; the others numpy arrays.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from aphi_base.rotation import quat_to_matrix


def quat_mul_ca(a, b):
    """Hamilton product a (x) b of two (4,) CasADi quaternions."""
    aw, av = a[0], a[1:4]
    bw, bv = b[0], b[1:4]
    return ca.vertcat(aw * bw - ca.dot(av, bv), aw * bv + bw * av + ca.cross(av, bv))


def quat_to_matrix_ca(q):
    """R_world_body (3, 3) of a unit quaternion q = [w, x, y, z] (CasADi)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_rates_ca(q, omega_body):
    """q_dot = 1/2 q (x) [0, omega] (4,) (CasADi)."""
    return 0.5 * quat_mul_ca(q, ca.vertcat(0.0, omega_body))


def euler_to_quat_ca(eta):
    """q of ZYX Euler angles eta = [roll, pitch, yaw] (rad) (CasADi), w >= 0 for |angles| < pi."""
    cr, sr = ca.cos(eta[0] / 2), ca.sin(eta[0] / 2)
    cp, sp = ca.cos(eta[1] / 2), ca.sin(eta[1] / 2)
    cy, sy = ca.cos(eta[2] / 2), ca.sin(eta[2] / 2)
    return ca.vertcat(cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                      cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _zyx_angles(Re, atan2, asin):
    """[roll, pitch, yaw] (rad) of a rotation matrix (ZYX), with the given atan2 / asin."""
    return atan2(Re[2, 1], Re[2, 2]), -asin(Re[2, 0]), atan2(Re[1, 0], Re[0, 0])


def quat_error_ca(q, q_ref):
    """e = the ZYX angles of R_e = R(q_ref)' R(q) (rad, (3,)) (CasADi)."""
    Re = ca.mtimes(quat_to_matrix_ca(q_ref).T, quat_to_matrix_ca(q))
    return ca.vertcat(*_zyx_angles(Re, ca.atan2, ca.asin))


# ----------------------------------------------------------------------------- numpy


def quat_mul(a, b) -> np.ndarray:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])


def quat_rates(q, omega_body) -> np.ndarray:
    """q_dot = 1/2 q (x) [0, omega] (4,)."""
    return 0.5 * quat_mul(q, np.concatenate([[0.0], np.asarray(omega_body, dtype=float)]))


def quat_error(q, q_ref) -> np.ndarray:
    """numpy :func:`quat_error_ca`."""
    Re = quat_to_matrix(q_ref).T @ quat_to_matrix(q)
    return np.array(_zyx_angles(Re, math.atan2, lambda v: math.asin(max(-1.0, min(1.0, v)))))


def quat_from_euler(eta) -> np.ndarray:
    """q (4,) of ZYX Euler angles [roll, pitch, yaw] (rad), closed form (as :func:`euler_to_quat_ca`)."""
    cr, sr = math.cos(0.5 * eta[0]), math.sin(0.5 * eta[0])
    cp, sp = math.cos(0.5 * eta[1]), math.sin(0.5 * eta[1])
    cy, sy = math.cos(0.5 * eta[2]), math.sin(0.5 * eta[2])
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


class RowNormaliser:
    """Scales the rows of a fixed (n, 4) view to unit norm in place, without allocating."""

    def __init__(self, Q: np.ndarray) -> None:
        self.Q = Q
        self._norm = np.zeros(Q.shape[0])
        self._col = self._norm[:, None]

    def __call__(self) -> None:
        np.einsum("ij,ij->i", self.Q, self.Q, out=self._norm)
        np.sqrt(self._norm, out=self._norm)
        np.divide(self.Q, self._col, out=self.Q)


def normalise_rows(Q: np.ndarray) -> None:
    """Scale every row of Q (n, 4) to unit norm, in place."""
    Q /= np.sqrt(np.einsum("ij,ij->i", Q, Q))[:, None]


def align_sign(q: np.ndarray, q_prev: np.ndarray) -> None:
    """Flip q (4,) in place to the hemisphere of q_prev (q and -q are the same attitude)."""
    if q[0] * q_prev[0] + q[1] * q_prev[1] + q[2] * q_prev[2] + q[3] * q_prev[3] < 0.0:
        np.negative(q, out=q)
