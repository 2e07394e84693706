"""Attitude helpers: ZYX (yaw-pitch-roll) Euler angles, Eq. (2.4)-(2.5), and quaternions.

eta = [phi, theta, psi] (roll, pitch, yaw, rad); R_world_body = Rz(psi) Ry(theta) Rx(phi);
omega (body frame) = T(eta) eta_dot.  Quaternions are [w, x, y, z] (Hamilton, MuJoCo order).
Functions named ``*_ca`` take CasADi symbols.
"""
from __future__ import annotations

import math

import numpy as np


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def euler_to_matrix(eta) -> np.ndarray:
    """R_world_body (3, 3) from ZYX Euler angles eta = [roll, pitch, yaw] (rad)."""
    phi, theta, psi = (float(v) for v in eta)
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def matrix_to_euler(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles [roll, pitch, yaw] (rad) of R_world_body; pitch in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=float)
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    phi = math.atan2(R[2, 1], R[2, 2])
    psi = math.atan2(R[1, 0], R[0, 0])
    return np.array([phi, theta, psi])


def euler_rate_matrix(eta) -> np.ndarray:
    """T(eta) of Eq. (2.5): omega_body = T eta_dot."""
    phi, theta = float(eta[0]), float(eta[1])
    sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cp, sp * ct], [0.0, -sp, cp * ct]])


def euler_rates(eta, omega_body) -> np.ndarray:
    """eta_dot = T(eta)^-1 omega (closed form; singular at pitch = +-pi/2)."""
    phi, theta = float(eta[0]), float(eta[1])
    sp, cp, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    Tinv = np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])
    return Tinv @ np.asarray(omega_body, dtype=float)


def wrap_angle(a):
    """Wrapped difference atan2(sin a, cos a) in (-pi, pi] (SPEC decision "attitude error")."""
    return np.arctan2(np.sin(a), np.cos(a))


def quat_to_matrix(q) -> np.ndarray:
    """R (3, 3) from a unit quaternion [w, x, y, z]."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quat_to_euler(q) -> np.ndarray:
    """ZYX Euler angles [roll, pitch, yaw] (rad) of a quaternion [w, x, y, z]:
    ``matrix_to_euler(quat_to_matrix(q))`` on the five entries of R it reads, in Python floats
    (the same expressions, so the same floats, without the 3x3 array)."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    r10, r00 = 2 * (x * y + w * z), 1 - 2 * (y * y + z * z)
    return np.array([math.atan2(r21, r22), -math.asin(max(-1.0, min(1.0, r20))), math.atan2(r10, r00)])


def euler_to_quat(eta) -> np.ndarray:
    """Quaternion [w, x, y, z] of ZYX Euler angles."""
    return matrix_to_quat(euler_to_matrix(eta))


_FACTORS: dict = {}  # K -> (3, K, 9) zeros with the ones of Rx, Ry, Rz (flattened 3x3)
_FACTOR_AT = (np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2]), np.array([4, 5, 7, 8, 0, 2, 6, 8, 0, 1, 3, 4]))
_FACTOR_OF = np.array([0, 6, 3, 0, 1, 4, 7, 1, 2, 8, 5, 2])
"""Entries of Rx (c, -s, s, c at (1,1) (1,2) (2,1) (2,2)), Ry (c, s, -s, c at (0,0) (0,2) (2,0) (2,2)),
Rz (c, -s, s, c at (0,0) (0,1) (1,0) (1,1)), as rows of [cos phi, theta, psi; sin ...; -sin ...]."""


def euler_to_quat_rows(eta_rows) -> np.ndarray:
    """Quaternions [w, x, y, z] (K, 4) of K rows of ZYX Euler angles (K, 3): :func:`euler_to_quat`
    of every row, vectorised with the same operations in the same order (math.cos / math.sin,
    the three factors of :func:`euler_to_matrix` multiplied by np.matmul, one BLAS product per
    row as there; :func:`matrix_to_quat`'s trace branch for the rows with trace > 0, the norm as
    the four squares summed in order, as numpy's dot of four floats sums them; matrix_to_quat
    itself for the other rows).  Bit-equal to euler_to_quat row by row on this project's numpy
    and OpenBLAS (test/test_fixed_shapes.py compares 12000 rows); a BLAS that sums a 3x3
    product or a 4-dot in another order would differ by rounding (a few 1e-16)."""
    E = np.asarray(eta_rows, dtype=float).reshape(-1, 3)
    K = len(E)
    angles = E.T.ravel().tolist()  # phi of every row, then theta, then psi
    sines = list(map(math.sin, angles))
    V = np.array(list(map(math.cos, angles)) + sines + [-x for x in sines]).reshape(9, K)
    F = _FACTORS.get(K)
    if F is None:
        F = _FACTORS[K] = np.zeros((3, K, 9))
        F[0, :, 0] = F[1, :, 4] = F[2, :, 8] = 1.0
    F = F.copy()
    F[_FACTOR_AT[0], :, _FACTOR_AT[1]] = V[_FACTOR_OF]
    R = F[2].reshape(K, 3, 3) @ F[1].reshape(K, 3, 3) @ F[0].reshape(K, 3, 3)
    Rf = R.reshape(K, 9)
    tr = Rf[:, 0] + Rf[:, 4] + Rf[:, 8]
    sq = np.sqrt(np.maximum(tr + 1.0, 1.0)) * 2.0  # (rows with trace <= 0: replaced below)
    Q = np.concatenate([0.25 * sq[:, None], (Rf[:, [7, 2, 3]] - Rf[:, [5, 6, 1]]) / sq[:, None]], axis=1)
    Q2 = Q * Q
    Q /= np.sqrt(((Q2[:, 0] + Q2[:, 1]) + Q2[:, 2]) + Q2[:, 3])[:, None]
    for k in np.flatnonzero(~(tr > 0.0)):
        Q[k] = matrix_to_quat(R[k])
    return Q  # (w = sq / 4 > 0 on the trace branch: no sign flip)


def skew(v) -> np.ndarray:
    """[v]x such that skew(v) @ u = v x u."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


# ----------------------------------------------------------------------------- CasADi


def euler_to_matrix_ca(eta):
    """CasADi version of :func:`euler_to_matrix` (eta a 3-vector SX/MX)."""
    import casadi as ca

    phi, theta, psi = eta[0], eta[1], eta[2]
    cf, sf, ct, st, cs, ss = ca.cos(phi), ca.sin(phi), ca.cos(theta), ca.sin(theta), ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf),
        ca.horzcat(ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


def euler_rates_ca(eta, omega):
    """CasADi version of :func:`euler_rates`."""
    import casadi as ca

    phi, theta = eta[0], eta[1]
    sp, cp, tt, ct = ca.sin(phi), ca.cos(phi), ca.tan(theta), ca.cos(theta)
    return ca.vertcat(
        omega[0] + sp * tt * omega[1] + cp * tt * omega[2],
        cp * omega[1] - sp * omega[2],
        (sp * omega[1] + cp * omega[2]) / ct,
    )
