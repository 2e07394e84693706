"""The admittance outer loop of the cascaded controller, Eqs. (3.1)-(3.2).

    M dp_ddot + D dp_dot + K dp = R_S f_c          (per world axis, M, D, K diagonal)
    p_r = p_d + dp,  p_dot_r = p_dot_d + dp_dot,  p_ddot_r = p_ddot_d + dp_ddot   (Eq. 2.27)

f_c is the contact force on the robot in F_S (N).  Integrated exactly per sample: the
second-order system is linear, so one step of length dt uses the matrix exponential of
(3.2) with f_c held (zero-order hold), computed once per dt.
"""
from __future__ import annotations

import math

import numpy as np

from aphi_control.core.nmpc_config import ImpedanceParams


class Admittance:
    """Stateful outer loop: ``update(f_c_surface, dt)`` then ``modify(p_d, v_d, a_d)``.

    State per axis: [dp, dp_dot] (m, m/s), starting at rest (dp(0) = dp_dot(0) = 0).
    """

    def __init__(self, params: ImpedanceParams, R_S: np.ndarray | None = None) -> None:
        self.params = params
        self.R_S = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
        self.M = np.asarray(params.mass, dtype=float)
        self.D = np.asarray(params.damping, dtype=float)
        self.K = np.asarray(params.stiffness, dtype=float)
        self._cache_dt: float | None = None
        self._Phi = np.zeros((3, 2, 2))
        self._Gam = np.zeros((3, 2))
        self.state = np.zeros((3, 3))
        """[dp, dp_dot, dp_ddot] (3, 3), rows (m, m/s, m/s^2, F_W); ``dp``, ``dv``, ``da`` are its rows,
        written in place (the fused RTI step advances it in C, rti_kernel.KernelAdmittance)."""
        self.dp, self.dv, self.da = self.state

    def reset(self) -> None:
        """Back to rest: dp = dp_dot = 0 (in place: ``state`` may be bound into compiled code)."""
        self.state[:] = 0.0

    def _discretise(self, dt: float) -> None:
        from scipy.linalg import expm  # here, not at the top: the hybrid and impedance nodes never call it (~0.3 s of import)

        for i in range(3):
            Ac = np.array([[0.0, 1.0], [-self.K[i] / self.M[i], -self.D[i] / self.M[i]]])
            Bc = np.array([0.0, 1.0 / self.M[i]])
            big = np.zeros((3, 3))
            big[:2, :2] = Ac * dt
            big[:2, 2] = Bc * dt
            E = expm(big)
            self._Phi[i] = E[:2, :2]
            self._Gam[i] = E[:2, 2]
        # per axis (Phi00, Phi01, Gam0, Phi10, Phi11, Gam1, D, K, M) as floats for update()
        P, G = self._Phi, self._Gam
        self._axes = [tuple(float(v) for v in (P[i, 0, 0], P[i, 0, 1], G[i, 0], P[i, 1, 0], P[i, 1, 1], G[i, 1],
                                               self.D[i], self.K[i], self.M[i])) for i in range(3)]
        self._cache_dt = dt

    def coefficients(self, dt: float) -> tuple[float, ...]:
        """(27,): per axis (Phi00, Phi01, Gam0, Phi10, Phi11, Gam1, D, K, M) of one step of ``dt`` (s)."""
        if self._cache_dt != dt:
            self._discretise(dt)
        return tuple(v for axis in self._axes for v in axis)

    def update(self, f_contact_surface: np.ndarray, dt: float) -> None:
        """Advance (3.2) by ``dt`` (s) with the measured contact force (N, F_S) held."""
        f_world = (self.R_S @ np.asarray(f_contact_surface, dtype=float)).tolist()
        if not all(map(math.isfinite, f_world)):
            return  # a non-finite force never enters the loop; the state holds
        if self._cache_dt != dt:
            self._discretise(dt)
        # per axis in Python floats: the same IEEE operations in the same order as the elementwise
        # numpy expressions (p00 z0 + p01 z1) + g0 f, ((f - D dv) - K dp) / M, a third of the time
        dp, dv, da = [], [], []
        for (p00, p01, g0, p10, p11, g1, D, K, M), z0, z1, f in zip(self._axes, self.dp.tolist(),
                                                                   self.dv.tolist(), f_world):
            p = p00 * z0 + p01 * z1 + g0 * f
            v = p10 * z0 + p11 * z1 + g1 * f
            dp.append(p)
            dv.append(v)
            da.append((f - D * v - K * p) / M)
        self.state[:] = (dp, dv, da)

    def modify(self, p_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray):
        """Reference = desired + modification (Eq. 2.27); arrays (..., 3) broadcast over a horizon."""
        return p_d + self.dp, v_d + self.dv, a_d + self.da
