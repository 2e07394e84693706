"""The ESKF's covariance arithmetic in numpy (aphi_control/core/estimator.py uses it; the C
kernel of :mod:`~aphi_control.core.eskf_kernel` stands for it and checks itself against it):
the propagation of a chunk of stored IMU samples and the motion-capture gain and correction, and
the re-integration of the nominal state over stored samples after a correction.

The covariance is that of the error state [dp, dv, dtheta, dba, dbg] (15), the attitude error
about the F_W axes; the history rows have the estimator's 31 columns (t, dt, f, w, p, v, q, the
mean F_W specific force a, the mean rotation, 1)."""
from __future__ import annotations

import math

import numpy as np

ACCEPTED, SINGULAR, NONFINITE_D2, GATED, NONFINITE_POST, UNDECIDED = range(6)
"""The outcome of a motion-capture gain (:func:`gain_numpy`, aphi_eskf_gain): fused; S singular
(np.linalg.solve's LinAlgError); d^2 not finite; gated (d^2 > the chi-square bound); dx or the
posterior not finite; (the kernel only) undecided, the numpy code decides."""

MEAS_IDX = np.array([0, 1, 2, 6, 7, 8])  # H selects dp and dtheta


def _phi_flat() -> np.ndarray:
    """Flat indices into the (15, 15) transition matrix of the entries :meth:`Eskf._propagate`
    writes: dp <- dv (diagonal), dp <- dtheta, dp <- dba, dv <- dtheta, dv <- dba, dtheta <- dbg."""
    idx = [i * 15 + i + 3 for i in range(3)]
    for r0, c0 in ((0, 6), (0, 9), (3, 6), (3, 9), (6, 12)):
        idx += [(r0 + i) * 15 + c0 + j for i in range(3) for j in range(3)]
    return np.array(idx)


_PHI_FLAT = _phi_flat()
#: Flat indices of Q's non-zero entries: 15 diagonal, then the p-v blocks (both triangles).
_Q_IDX = np.array([i * 15 + i for i in range(15)] + [i * 15 + i + 3 for i in range(3)]
                  + [(i + 3) * 15 + i for i in range(3)])


def _skew(v) -> np.ndarray:
    x, y, z = v
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def propagate_numpy(H: np.ndarray, P: np.ndarray, var_a: float, var_g: float, var_ba: float,
                     var_bg: float) -> np.ndarray:
    """Covariance after the stored samples ``H`` (n >= 1 history rows) from ``P`` (15, 15).

    One transition matrix for the whole chunk, built from the single and double integrals of
    the F_W specific force (dv, W) and of the rotation (B, E) over the stored samples:
    ``dp <- dv: T``, ``dp <- dtheta: -[W]x``, ``dp <- dba: -E``, ``dv <- dtheta: -[dv]x``,
    ``dv <- dba: -B``, ``dtheta <- dbg: -B``.  The gyro-bias -> velocity/position terms inside
    one chunk are of second order in its length (about 5e-4 of the dtheta <- dbg term over
    10 ms) and are left out, as a first-order discretisation at the chunk length does.
    """
    # the chunk's weights in Python floats (the elementwise operations of the vector form, so
    # the same floats): dt, dt lever, dt^2, dt^2 lever, dt^2 lever^2 per stored sample
    rows = H[:, 0:2].tolist()
    t_end = rows[-1][0]
    w_dt, w_dl, w_d2, w_s2l, w_s2ll = [], [], [], [], []
    for t_i, dt in rows:
        lever = (t_end - t_i) + 0.5 * dt  # from the middle of each step to the chunk end
        dt2 = dt * dt
        s2l = dt2 * lever
        w_dt.append(dt)
        w_dl.append(dt * lever)
        w_d2.append(dt2)
        w_s2l.append(s2l)
        w_s2ll.append(s2l * lever)
    M0, M1, M2, M3, M4 = (np.array((w_dt, w_dl, w_d2, w_s2l, w_s2ll)) @ H[:, 18:31]).tolist()
    tc, s2, s2l, s2ll = M0[12], M2[12], M3[12], M4[12]
    dvx, dvy, dvz = M0[0:3]
    wx, wy, wz = M1[0:3]
    nB = [-x for x in M0[3:12]]
    phi = np.eye(15)  # tc at dp <- dv, -[W]x, -E, -[dv]x, -B, -B (the order of _PHI_FLAT)
    phi.flat[_PHI_FLAT] = ([tc, tc, tc, 0.0, wz, -wy, -wz, 0.0, wx, wy, -wx, 0.0] + [-x for x in M1[3:12]]
                           + [0.0, dvz, -dvy, -dvz, 0.0, dvx, dvy, -dvx, 0.0] + nB + nB)
    Pn = phi @ P @ phi.T
    qpp, qvv, qpv = var_a * s2ll, var_a * s2, var_a * s2l
    qtt, qba, qbg = var_g * s2, var_ba * tc, var_bg * tc
    Pn.flat[_Q_IDX] += np.array([qpp] * 3 + [qvv] * 3 + [qtt] * 3 + [qba] * 3 + [qbg] * 3 + [qpv] * 6)
    return Pn


def gain_numpy(P: np.ndarray, y: np.ndarray, R_meas: np.ndarray, gate: float) -> tuple:
    """(code, d2, dx, P_post) of a motion-capture innovation ``y`` (6,) at the covariance ``P``:
    S = H P H^T + R, X = S^-1 [y, H P], the Mahalanobis d2 = y^T S^-1 y, the correction and the
    posterior (:func:`_corrected`); the codes of this module (dx and
    P_post None unless ACCEPTED)."""
    PHt = P.take(MEAS_IDX, axis=1)
    S = PHt.take(MEAS_IDX, axis=0) + R_meas
    rhs = np.empty((6, 16))  # np.column_stack((y, PHt.T)), the same values
    rhs[:, 0] = y
    rhs[:, 1:] = PHt.T
    try:
        X = np.linalg.solve(S, rhs)
    except np.linalg.LinAlgError:
        return SINGULAR, math.nan, None, None
    d2 = float(y @ X[:, 0])
    if not math.isfinite(d2):
        return NONFINITE_D2, d2, None, None
    if d2 > gate:
        return GATED, d2, None, None
    dx, P_post = _corrected(P, PHt, X)
    if not (math.isfinite(float(dx.sum())) and math.isfinite(float(P_post.sum()))):
        return NONFINITE_POST, d2, None, None
    return ACCEPTED, d2, dx, P_post


def _corrected(P: np.ndarray, PHt: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman correction dx (15,) and the posterior covariance from ``X = S^-1 [y, H P]``."""
    dx = PHt @ X[:, 0]
    P_post = P - PHt @ X[:, 1:]
    dth = dx[6:9].tolist()
    if dth[0] * dth[0] + dth[1] * dth[1] + dth[2] * dth[2] > 1e-6:
        # reset Jacobian of the global attitude error, G = I + [dtheta / 2]x on the attitude
        # block, skipped below 1 mrad (docs/ESTIMATOR.md)
        G = np.eye(15)
        G[6:9, 6:9] += 0.5 * _skew(dth)
        P_post = G @ P_post @ G.T
    return dx, 0.5 * (P_post + P_post.T)


def _qq_to_r() -> np.ndarray:
    """(16, 9): row-major R of a unit quaternion as a linear map of its outer product q q^T."""
    C = np.zeros((16, 9))
    w, x, y, z = range(4)

    def put(entry, terms):
        for coef, i, k in terms:
            C[4 * i + k, entry] += coef

    put(0, [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)])
    put(1, [(2, x, y), (-2, w, z)])
    put(2, [(2, x, z), (2, w, y)])
    put(3, [(2, x, y), (2, w, z)])
    put(4, [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)])
    put(5, [(2, y, z), (-2, w, x)])
    put(6, [(2, x, z), (-2, w, y)])
    put(7, [(2, y, z), (2, w, x)])
    put(8, [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)])
    return C


QQ_TO_R = _qq_to_r()
"""(16, 9): the row-major rotation matrix of a unit quaternion q as a linear map of q q^T."""


def qmul(a, b) -> list:
    """Hamilton product of two quaternions [w, x, y, z] given as sequences of floats."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def qmul_unit(a, b) -> list:
    """``qmul(a, b)`` renormalised to unit length (one step of the attitude integration)."""
    w, x, y, z = qmul(a, b)
    k = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return [w * k, x * k, y * k, z * k]


def rewrite_numpy(H: np.ndarray, p, v, q, ba, bg, g: float) -> tuple:
    """Re-integrate the n >= 1 history rows ``H`` in place after a row set to p, v (3,) and q
    (4 floats) with the biases ``ba``, ``bg`` (3 floats) and gravity ``g``: the rotation
    increments, the attitudes, mean rotations, F_W specific forces, velocities and positions of
    the IMU integration (:meth:`~aphi_control.core.estimator.Eskf.predict`) in vector form.
    Returns the rotation of the last attitude (9 floats, row-major)."""
    n = len(H)
    dt = H[:, 1]
    rot = (H[:, 5:8] - np.array(bg)) * dt[:, None]
    th = np.sqrt(np.einsum("ij,ij->i", rot, rot))
    inc = np.empty((n, 4))
    inc[:, 0] = np.cos(0.5 * th)
    th = np.maximum(th, 1e-30)  # sin(th / 2) / th -> 1/2 at th = 0
    np.multiply(rot, (np.sin(0.5 * th) / th)[:, None], out=inc[:, 1:])
    qs = np.empty((n + 1, 4))
    q_k = [float(x) for x in q]
    qs[0] = q_k
    for k, b in enumerate(inc.tolist(), start=1):
        q_k = qmul_unit(q_k, b)
        qs[k] = q_k
    Rs = (qs[:, :, None] * qs[:, None, :]).reshape(n + 1, 16) @ QQ_TO_R
    Rb = 0.5 * (Rs[:-1] + Rs[1:])
    u = H[:, 2:5] - np.array(ba)
    a = np.matmul(Rb.reshape(n, 3, 3), u[:, :, None])[:, :, 0]
    acc = a.copy()
    acc[:, 2] -= g
    dv = acc * dt[:, None]
    vel = np.asarray(v, dtype=float) + np.cumsum(dv, axis=0)
    # p_k = p_{k-1} + v_{k-1} dt + acc dt^2 / 2 = p_{k-1} + (v_k - dv / 2) dt
    pos = np.asarray(p, dtype=float) + np.cumsum((vel - 0.5 * dv) * dt[:, None], axis=0)
    H[:, 8:11] = pos
    H[:, 11:14] = vel
    H[:, 14:18] = qs[1:]
    H[:, 18:21] = a
    H[:, 21:30] = Rb
    return tuple(Rs[-1].tolist())


def qconj(q) -> list:
    """The conjugate [w, -x, -y, -z] (the inverse of a unit quaternion)."""
    return [q[0], -q[1], -q[2], -q[3]]


def qlog(q) -> list:
    """Rotation vector (rad) of a unit quaternion; the sign ambiguity is resolved (angle <= pi)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-12:
        return [2.0 * x, 2.0 * y, 2.0 * z]
    k = 2.0 * math.atan2(n, w) / n
    return [k * x, k * y, k * z]


def qexp(r) -> list:
    """Unit quaternion [w, x, y, z] of a rotation vector (rad)."""
    x, y, z = r
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-12:
        return [1.0, 0.5 * x, 0.5 * y, 0.5 * z]
    s = math.sin(0.5 * th) / th
    return [math.cos(0.5 * th), s * x, s * y, s * z]
