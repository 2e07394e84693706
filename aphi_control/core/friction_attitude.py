"""The intent friction's per-step work and the attitude its friction needs (issue 13 item 3;
``nmpc.friction_direction: intent``, ``nmpc.friction_attitude_reference``).

Sliding on the mu = 1 wall at 4 N needs a tilt: level, the 4 N friction and its moment about the CoM
(o_BE x R^T f_c) ask rotor 3 for -4 N and rotor 4 for 13.2 N, outside [0.32, 13] N.  With the
attitude reference at the task's (level) the NMPC pays Q_eta |eta|^2 for the tilt the slide needs, and
over its 1 s horizon it prefers to lag (Table 5.3: Q_eta = 1 against Q_p = 0.1).  This module gives
the smallest change delta of the task's attitude reference eta_r (ZYX, rad) at which the rotor thrusts
of the static balance

    G gamma = [R^T (m g e_z - f_c,W) ; -o_BE x R^T f_c,W],   R = R(eta_r + delta),

(G the 6x6 wrench map, f_c,W = R_S f_model the model's contact force at the tool, F_W) lie inside
[thrust_min + margin, thrust_max - margin]: a few Levenberg-Marquardt steps on

    |delta|^2 + rho sum_i (max(0, lo - gamma_i)^2 + max(0, gamma_i - hi)^2),

warm-started at the previous delta.  The NMPC's attitude reference (its stage parameters ETA_R) is
eta_r + delta; the task's reference, and every metric, stay as they are.
"""
from __future__ import annotations

import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams
from aphi_control.core import friction_model as fm
from aphi_control.core.ocp import ETA_R, P_R, V_R

#: Thrust margin (N) inside the rotor bounds the balance must keep.
MARGIN_N = 0.5
#: Penalty (N^-2) of a thrust outside [lo, hi].
RHO = 100.0
#: Levenberg-Marquardt steps per call.
ITERATIONS = 2
#: Period (s) of the delta's update (ITERATIONS steps each, warm-started).
UPDATE_PERIOD_S = 0.1
#: The finite-difference step (rad) of the Jacobian.
FD_STEP_RAD = 1e-5
#: Levenberg-Marquardt's initial damping and its range.
LM_DAMPING = 1e-3
LM_DAMPING_MIN = 1e-6
LM_DAMPING_MAX = 1e3
_EYE3 = np.eye(3)
_FD_POINTS = np.vstack([np.zeros(3), FD_STEP_RAD * _EYE3])
"""The point and its three finite-difference neighbours (offsets, rad)."""


class FrictionAttitude:
    """``delta(eta_r (3,) rad, f_contact_world (3,) N) -> (3,) rad`` (module doc)."""

    def __init__(self, robot: RobotParams, thrust_max_n: float) -> None:
        G_inv = np.linalg.inv(wrench_map(robot))
        ox, oy, oz = robot.o_body_ee_array
        o_cross = np.array([[0.0, -oz, oy], [oz, 0.0, -ox], [-oy, ox, 0.0]])  # o x v = o_cross v
        self._A = G_inv[:, :3]                            # gamma of a body force
        self._B = G_inv[:, :3] + G_inv[:, 3:] @ o_cross   # of the tool force f_b (its force and moment)
        self._weight = np.array([0.0, 0.0, robot.mass_kg * robot.gravity_mps2])
        self._lo = robot.rotors.thrust_min_n + MARGIN_N
        self._hi = thrust_max_n - MARGIN_N
        self.delta = np.zeros(3)
        self._lam = LM_DAMPING

    def reset(self) -> None:
        self.delta = np.zeros(3)
        self._lam = LM_DAMPING

    def thrusts(self, eta, f_contact_world) -> np.ndarray:
        """gamma (6,) N of the static balance at attitude ``eta`` with the tool force ``f_contact_world``."""
        return self._thrusts_batch(np.asarray(eta, dtype=float)[None, :], np.asarray(f_contact_world, dtype=float))[0]

    def _thrusts_batch(self, etas: np.ndarray, f_w: np.ndarray) -> np.ndarray:
        """(K, 6) thrusts of the static balance at the K attitudes ``etas`` (K, 3) (ZYX, rad):
        G^-1 [R^T w - f_b; -o x f_b] = A R^T w - B R^T f_w, f_b = R^T f_w (A, B from the constructor)."""
        R = _euler_matrices(etas)                          # (K, 3, 3); R^T v = v @ R
        return (self._weight @ R) @ self._A.T - (f_w @ R) @ self._B.T

    def _residuals(self, eta_r, deltas: np.ndarray, f_w) -> np.ndarray:
        """(K, 15) residuals [delta, sqrt(rho) under lo, sqrt(rho) over hi] of the K ``deltas``."""
        g = self._thrusts_batch(eta_r + deltas, f_w)
        s = np.sqrt(RHO)
        return np.concatenate([deltas, s * np.maximum(0.0, self._lo - g), s * np.maximum(0.0, g - self._hi)], axis=1)

    def update(self, eta_r, f_contact_world) -> np.ndarray:
        """The new delta (3,) rad (also kept as ``self.delta``, the next call's start): Levenberg-
        Marquardt steps, each kept unless it raises the cost (the penalty is piecewise quadratic); the
        damping carries over to the next call."""
        eta_r = np.asarray(eta_r, dtype=float)
        f_w = np.asarray(f_contact_world, dtype=float)
        d = self.delta.copy()
        lam = self._lam
        steps, eye = _FD_POINTS, _EYE3
        for _ in range(ITERATIONS):
            res = self._residuals(eta_r, d + steps, f_w)   # the point and its 3 finite differences
            r = res[0]
            J = (res[1:] - r).T / FD_STEP_RAD
            trial = d - np.linalg.solve(J.T @ J + lam * eye, J.T @ r)
            r_trial = self._residuals(eta_r, trial[None, :], f_w)[0]
            if r_trial @ r_trial <= r @ r:
                d, lam = trial, max(lam * 0.3, LM_DAMPING_MIN)
            else:
                lam = min(lam * 10.0, LM_DAMPING_MAX)
        self._lam = lam
        if np.isfinite(d).all():
            self.delta = d
        return self.delta


def _euler_matrices(etas: np.ndarray) -> np.ndarray:
    """(K, 3, 3) R_world_body = R_z(psi) R_y(theta) R_x(phi) of the K ZYX angles ``etas`` (K, 3) rad
    (aphi_base.rotation.euler_to_matrix, batched)."""
    c, s = np.cos(etas), np.sin(etas)
    cf, ct, cp = c[:, 0], c[:, 1], c[:, 2]
    sf, st, sp = s[:, 0], s[:, 1], s[:, 2]
    R = np.empty((etas.shape[0], 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -st, ct * sf, ct * cf
    return R


class IntentFriction:
    """Per-step work of ``nmpc.friction_direction: intent`` (after the stage parameters are filled):
    the stages' intended tangential velocity into ``friction_model.P_INTENT`` and, with
    ``nmpc.friction_attitude_reference``, the attitude delta (module doc) added to the stages' ETA_R.

    The delta is the balance of the model's normal force and its kinetic friction against the intent
    (not the held measured tangential force: at rest that is whatever the tool pushes, and a delta
    from it would hold the push it came from), updated every ``period`` steps (warm-started)."""

    def __init__(self, robot: RobotParams, nmpc, R_S: np.ndarray, spec) -> None:
        self.spec = spec
        self.R_S = np.asarray(R_S, dtype=float)
        self.tau_s = float(nmpc.friction_intent_tau_s)
        self.attitude = FrictionAttitude(robot, nmpc.thrust_max_n) if nmpc.friction_attitude_reference else None
        self.period = max(1, int(round(UPDATE_PERIOD_S / nmpc.T_s)))
        self._count = 0

    @staticmethod
    def build(robot: RobotParams, nmpc, R_S, spec) -> "IntentFriction | None":
        return IntentFriction(robot, nmpc, R_S, spec) if spec is not None and spec.uses_intent else None

    def reset(self) -> None:
        self._count = 0
        if self.attitude is not None:
            self.attitude.reset()

    def before_solve(self, P: np.ndarray, p_world_ee, v_world_ee, f_c_surface, kappa, mu: float) -> None:
        """Fill P (N+1, n_params) in place: P_INTENT always, ETA_R += delta in contact mode."""
        P[:, fm.P_INTENT] = fm.intent_world(P[:, P_R], P[:, V_R], p_world_ee, self.R_S, self.tau_s)
        if self.attitude is None:
            return
        if not kappa:
            self.reset()
            return
        if self._count % self.period == 0:
            f = np.array([0.0, f_c_surface[1], 0.0])  # the normal part; the kinetic friction below
            f = fm.contact_force_np(self.spec, v_world_ee, P[0, fm.P_INTENT], f, 1.0, mu, self.R_S)
            self.attitude.update(P[0, ETA_R], self.R_S @ f)
        self._count += 1
        P[:, ETA_R] += self.attitude.delta
