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
[thrust_min + margin, thrust_max - margin]: Levenberg-Marquardt steps on

    |delta|^2 + rho sum_i (max(0, lo - gamma_i)^2 + max(0, gamma_i - hi)^2),

one per control step, each warm-started at the previous delta (its Jacobian in closed form; a few
tens of microseconds a step: `python -m aphi.cli bench --options all` times it in the step).
The NMPC's attitude reference (its stage parameters ETA_R) is eta_r + delta; the task's reference,
and every metric, stay as they are.
"""
from __future__ import annotations

import math

import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams
from aphi_control.core import friction_model as fm
from aphi_control.core.ocp import ETA_R, P_R, V_R

if P_R.stop != V_R.start:
    raise RuntimeError("friction_attitude: IntentFriction.fill_intent reads ocp.P_R and ocp.V_R as one block")
_P_V_R = slice(P_R.start, V_R.stop)
"""The stage parameters [p_r, v_r] (F_W; m, m/s), adjacent in ocp's layout."""

#: Thrust margin (N) inside the rotor bounds the balance must keep.
MARGIN_N = 0.5
#: Penalty (N^-2) of a thrust outside [lo, hi].
RHO = 100.0
#: Levenberg-Marquardt's initial damping and its range.
LM_DAMPING = 1e-3
LM_DAMPING_MIN = 1e-6
LM_DAMPING_MAX = 1e3
_EYE3 = np.eye(3)


class FrictionAttitude:
    """``delta(eta_r (3,) rad, f_contact_world (3,) N) -> (3,) rad`` (module doc).

    :meth:`update` is ONE Levenberg-Marquardt step (called every control step, warm-started at the
    last delta) in plain floats (numpy's per-call cost on (6,) arrays is larger than the arithmetic),
    with the Jacobian in closed form: the balance's thrusts are linear in z = [R^T w ; R^T f_W] (6,),
    gamma = C^T z, and z and its three derivatives in the ZYX angles are a few products of their sines
    and cosines (:meth:`_z_rows`)."""

    def __init__(self, robot: RobotParams, thrust_max_n: float) -> None:
        G_inv = np.linalg.inv(wrench_map(robot))
        ox, oy, oz = robot.o_body_ee_array
        o_cross = np.array([[0.0, -oz, oy], [oz, 0.0, -ox], [-oy, ox, 0.0]])  # o x v = o_cross v
        A = G_inv[:, :3]                            # gamma of a body force
        B = G_inv[:, :3] + G_inv[:, 3:] @ o_cross   # of the tool force f_b (its force and moment)
        self._C_rows = np.hstack([A, -B]).tolist()  # gamma_i = C_i . z, z = [R^T w, R^T f_w]
        self._mg = robot.mass_kg * robot.gravity_mps2
        self._lo = robot.rotors.thrust_min_n + MARGIN_N
        self._hi = thrust_max_n - MARGIN_N
        self.delta = np.zeros(3)
        self._lam = LM_DAMPING

    def reset(self) -> None:
        self.delta = np.zeros(3)
        self._lam = LM_DAMPING

    def thrusts(self, eta, f_contact_world) -> np.ndarray:
        """gamma (6,) N of the static balance at attitude ``eta`` with the tool force ``f_contact_world``:
        G^-1 [R^T w - f_b; -o x f_b], f_b = R^T f_w."""
        e, f = np.asarray(eta, dtype=float).tolist(), np.asarray(f_contact_world, dtype=float).tolist()
        return np.array(self._gamma(self._z_rows(e, f, False)[0]))

    def _gamma(self, z: list) -> list:
        """The 6 thrusts (N) C^T z of z (6,) (or their derivatives, of z's)."""
        z0, z1, z2, z3, z4, z5 = z
        return [z0 * c0 + z1 * c1 + z2 * c2 + z3 * c3 + z4 * c4 + z5 * c5 for c0, c1, c2, c3, c4, c5 in self._C_rows]

    def _z_rows(self, eta: list, f: list, jacobian: bool) -> list:
        """z = [R^T w ; R^T f] (6,) of R = R_z(psi) R_y(theta) R_x(phi) (ZYX ``eta``, rad; w = m g e_z,
        f (3,) F_W N) and, with ``jacobian``, dz / dphi, dz / dtheta, dz / dpsi: a list of 1 or 4 rows.
        With a = c_psi f_x + s_psi f_y, b = -s_psi f_x + c_psi f_y, h = s_theta a + c_theta f_z:
        R^T f = (c_theta a - s_theta f_z, s_phi h + c_phi b, c_phi h - s_phi b), R^T e_z = R's last row."""
        cf, sf = math.cos(eta[0]), math.sin(eta[0])
        ct, st = math.cos(eta[1]), math.sin(eta[1])
        cp, sp = math.cos(eta[2]), math.sin(eta[2])
        mg = self._mg
        a, b, fz = cp * f[0] + sp * f[1], cp * f[1] - sp * f[0], f[2]
        h = st * a + ct * fz
        v0, v1, v2 = ct * a - st * fz, sf * h + cf * b, cf * h - sf * b
        z = [-mg * st, mg * ct * sf, mg * ct * cf, v0, v1, v2]
        if not jacobian:
            return [z]
        return [z,
                [0.0, mg * ct * cf, -mg * ct * sf, 0.0, v2, -v1],                       # d / dphi
                [-mg * ct, -mg * st * sf, -mg * st * cf, -h, sf * v0, cf * v0],         # d / dtheta
                [0.0, 0.0, 0.0, ct * b, sf * st * b - cf * a, cf * st * b + sf * a]]    # d / dpsi

    def _violation(self, g: list) -> list:
        """How far each thrust (N) is outside [lo, hi] (signed; 0 inside)."""
        lo, hi = self._lo, self._hi
        return [x - lo if x < lo else (x - hi if x > hi else 0.0) for x in g]

    def update(self, eta_r, f_contact_world) -> np.ndarray:
        """One Levenberg-Marquardt step on |delta|^2 + rho |violation(gamma(eta_r + delta))|^2 from the
        last delta: kept unless it raises the cost (the penalty is piecewise quadratic), the damping
        carried over to the next call.  Returns the delta (3,) rad (also ``self.delta``).  Only the
        thrusts outside their bounds enter the Jacobian; none outside at delta = 0 is the minimum."""
        d = self.delta.tolist()
        f = np.asarray(f_contact_world, dtype=float).tolist()
        e0, e1, e2 = np.asarray(eta_r, dtype=float).tolist()
        rows = self._z_rows([e0 + d[0], e1 + d[1], e2 + d[2]], f, True)
        c = self._violation(self._gamma(rows[0]))
        lam = self._lam
        active = [i for i in range(6) if c[i]]
        if not active and not any(d):  # cost 0: the step would be 0 (and kept)
            self._lam = max(lam * 0.3, LM_DAMPING_MIN)
            return self.delta
        H = [[1.0 + lam, 0.0, 0.0], [0.0, 1.0 + lam, 0.0], [0.0, 0.0, 1.0 + lam]]  # Gauss-Newton + damping
        grad = list(d)
        for i in active:  # the row i of the violation: rho J_i J_i^T, rho J_i c_i (J_i = d gamma_i / d eta)
            Ci = self._C_rows[i]
            Ji = [sum(ck * zk for ck, zk in zip(Ci, rows[j + 1])) for j in range(3)]
            for j in range(3):
                grad[j] += RHO * Ji[j] * c[i]
                for k in range(3):
                    H[j][k] += RHO * Ji[j] * Ji[k]
        step = _solve_spd3(H, grad)
        trial = [d[0] - step[0], d[1] - step[1], d[2] - step[2]]
        c_trial = self._violation(self._gamma(self._z_rows([e0 + trial[0], e1 + trial[1], e2 + trial[2]], f, False)[0]))
        cost = sum(x * x for x in d) + RHO * sum(x * x for x in c)
        cost_trial = sum(x * x for x in trial) + RHO * sum(x * x for x in c_trial)
        if cost_trial <= cost and all(math.isfinite(x) for x in trial):
            self.delta, self._lam = np.array(trial), max(lam * 0.3, LM_DAMPING_MIN)
        else:
            self._lam = min(lam * 10.0, LM_DAMPING_MAX)
        return self.delta


def _solve_spd3(H: list, r: list) -> list:
    """x (3,) of H x = r for a symmetric positive definite 3x3 H (nested lists): its adjugate / det."""
    (h00, h01, h02), (_, h11, h12), (_, _, h22) = H
    a00, a01, a02 = h11 * h22 - h12 * h12, h02 * h12 - h01 * h22, h01 * h12 - h02 * h11
    a11, a12, a22 = h00 * h22 - h02 * h02, h01 * h02 - h00 * h12, h00 * h11 - h01 * h01
    det = h00 * a00 + h01 * a01 + h02 * a02
    r0, r1, r2 = r
    return [(a00 * r0 + a01 * r1 + a02 * r2) / det, (a01 * r0 + a11 * r1 + a12 * r2) / det,
            (a02 * r0 + a12 * r1 + a22 * r2) / det]


class IntentFriction:
    """Per-step work of ``nmpc.friction_direction: intent`` (after the stage parameters are filled):
    the stages' intended tangential velocity into ``friction_model.P_INTENT`` and, with
    ``nmpc.friction_attitude_reference``, the attitude delta (module doc) added to the stages' ETA_R.

    The delta is the balance of the model's normal force and its kinetic friction against the intent
    (not the held measured tangential force: at rest that is whatever the tool pushes, and a delta
    from it would hold the push it came from), one warm-started Levenberg-Marquardt step per control
    step (:meth:`FrictionAttitude.update`), so no step pays more than one."""

    def __init__(self, robot: RobotParams, nmpc, R_S: np.ndarray, spec) -> None:
        self.spec = spec
        self.R_S = np.asarray(R_S, dtype=float)
        n = self.R_S[:, 1]
        P_t = np.eye(3) - np.outer(n, n)            # the tangential projection (symmetric)
        self._K = np.vstack([P_t / float(nmpc.friction_intent_tau_s), P_t])
        self._n = n.tolist()
        self.attitude = FrictionAttitude(robot, nmpc.thrust_max_n) if nmpc.friction_attitude_reference else None

    @staticmethod
    def build(robot: RobotParams, nmpc, R_S, spec) -> "IntentFriction | None":
        return IntentFriction(robot, nmpc, R_S, spec) if spec is not None and spec.uses_intent else None

    def reset(self) -> None:
        if self.attitude is not None:
            self.attitude.reset()

    def fill_intent(self, P: np.ndarray, p_world_ee) -> None:
        """P[:, P_INTENT] = P_t (v_r + (p_r - p) / tau) in place (:func:`friction_model.intent_world`)
        as [p_r, v_r] K - P_t p / tau, K = [P_t / tau; P_t] (6, 3): three numpy calls."""
        out = P[:, fm.P_INTENT]
        np.matmul(P[:, _P_V_R], self._K, out=out)     # P_t (p_r / tau + v_r)
        out -= np.dot(p_world_ee, self._K[:3])         # - P_t p / tau

    def balance_force_world(self, i_world, f_n: float, mu: float) -> list:
        """The force (3,) F_W (N) the attitude balances: the model's normal force f_n n and its kinetic
        friction against the (tangential) intent ``i_world`` (:func:`friction_model.intent_contact_force_np`
        with no held tangential force, in plain floats)."""
        i0, i1, i2 = i_world
        s2 = i0 * i0 + i1 * i1 + i2 * i2
        eps = self.spec.eps_intent_mps
        k = -mu * abs(f_n) * math.sqrt(s2) / (s2 + eps * eps)
        n = self._n
        return [f_n * n[0] + k * i0, f_n * n[1] + k * i1, f_n * n[2] + k * i2]

    def before_solve(self, P: np.ndarray, p_world_ee, f_c_surface, kappa, mu: float) -> None:
        """Fill P (N+1, n_params) in place: P_INTENT always, ETA_R += delta in contact mode (the
        friction opposes the intent, not the velocity: no velocity here)."""
        self.fill_intent(P, p_world_ee)
        if self.attitude is None:
            return
        if not kappa:
            self.reset()
            return
        f_w = self.balance_force_world(P[0, fm.P_INTENT].tolist(), float(f_c_surface[1]), mu)
        P[:, ETA_R] += self.attitude.update(P[0, ETA_R], f_w)
