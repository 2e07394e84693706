"""The disturbance observer (thesis Section 6.2, ``nmpc.disturbance_observer``) and the disturbance
it adds to the NMPC's prediction model.

The observer estimates the external wrench on the body that is NOT the measured contact wrench
(wind, model error: mass, CoM, thrust coefficient) from the state estimate, the thrusts the rotors
apply and the F/T measurement.  It is the first-order momentum observer (De Luca's generalized
momentum observer, for the rigid body of Eq. 2.20):

    translational momentum  p_m = m v_CoM (F_W),  dp_m/dt = R G1 gamma + R_S f_c - m g e_z + d_f
    angular momentum        L = J omega (F_B),    dL/dt  = -omega x J omega + G2 gamma
                                                           + o_BE x (R^T R_S f_c) + d_tau

    r_k = r_{k-1} + K (M_k - M_{k-1} - T_s (F_known + r_{k-1}))          (per momentum, K in 1/s)

so r follows the true d through the first-order lag K / (s + K) (time constant 1 / K) without
differentiating the velocity.  F_known is the trapezoid of the known wrench over the period;
gamma is the controller's own thrust command passed through the ESC's first-order speed model
(time constant ``robot.esc.time_constant``): what the rotors apply if the model is right.
Everything the model gets wrong (m, J, c_f, the CoM) lands in r as a disturbance, as intended.

The estimate d = [d_force_world (3, N, F_W, at the CoM), d_torque_body (3, N m, F_B)] is carried
over the horizon as a constant: the stage-parameter block ``ocp.P_DIST`` (appended after the
NP = 22 thesis parameters, only when the option is on), added to the model's accelerations by
:func:`disturbed_model`.

Guards: a non-finite or invalid input never updates the observer (the estimate is held, the
momentum re-anchored at the next good sample, counted in ``rejected``); the estimate is bounded by
``nmpc.disturbance_observer_force_limit`` / ``_torque_limit`` (a physical limit: beyond it the
rotors could not hold the robot anyway), each time it had to be counted in ``clamped``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from operator import mul

import casadi as ca
import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams
from aphi_base.rotation import euler_to_matrix_ca
from aphi_control.core import quaternion as qk
from aphi_control.core.state_layout import StateLayout

#: Size of the disturbance block: d_force_world (3) then d_torque_body (3).
N_DIST = 6
D_FORCE = slice(0, 3)
D_TORQUE = slice(3, 6)
#: A sample later than this many periods after the previous one re-anchors the momenta.
MAX_STEP_PERIODS = 2.5


@dataclass(frozen=True)
class DisturbanceObserverParams:
    """``nmpc.disturbance_observer_*`` (config/schema/nmpc.yaml)."""

    gain_per_s: float
    """K (1/s): the estimate's time constant is 1 / K."""
    force_limit_n: float
    """Bound on |d_force| (N); reaching it is counted."""
    torque_limit_nm: float
    """Bound on |d_torque| (N m); reaching it is counted."""


@dataclass
class ObserverCounters:
    updates: int = 0
    rejected: int = 0
    """Steps whose input was non-finite or flagged invalid (estimate held)."""
    clamped: int = 0
    """Steps whose estimate reached the force or torque limit."""
    gaps: int = 0
    """Samples more than MAX_STEP_PERIODS T_s (or not at all) after the previous one (re-anchored)."""


class MomentumObserver:
    """First-order momentum observer of the external wrench (module doc); one per controller.

    ``update(inp, gamma_applied_n)`` once per control period T_s with the controller's input at
    t_k and the thrust command that was applied over [t_{k-1}, t_k); returns the estimate (6,)."""

    def __init__(self, robot: RobotParams, params: DisturbanceObserverParams, R_S: np.ndarray, T_s: float) -> None:
        self._G = wrench_map(robot).tolist()
        self._m = robot.mass_kg
        self._minus_mg = -robot.mass_kg * robot.gravity_mps2
        self._J = robot.inertia_array.tolist()
        self._o = robot.o_body_ee_array.tolist()
        self._R_S = np.asarray(R_S, dtype=float)
        self._rotate_f = not np.array_equal(self._R_S, np.eye(3))
        self._c_f = robot.rotors.thrust_coefficient
        self._inv_c_f = 1.0 / self._c_f
        self._esc_tau = robot.esc.time_constant_s
        self.T_s = T_s
        self._esc_alpha = self._esc_factor(T_s)
        self.params = params
        self.K = params.gain_per_s
        self.counters = ObserverCounters()
        self.estimate = np.zeros(N_DIST)
        """[d_force_world (N), d_torque_body (N m)] (6,)."""
        self.reset()

    def reset(self) -> None:
        """Forget the estimate and the momentum anchor (the next update only anchors)."""
        self.estimate[:] = 0.0
        self._d = [0.0] * N_DIST
        self._prev: list | None = None  # the last sample: momenta (6) then the known wrench (6)
        self._t_prev: float | None = None
        self._speed: list | None = None

    def _applied_thrust(self, gamma_cmd_n, dt: float) -> list:
        """Thrusts (N) at the end of the ``dt`` (s) the ESC model was driven by the command (the
        start's is the previous sample's: the trapezoid of :meth:`update`)."""
        inv_c, c_f = self._inv_c_f, self._c_f
        alpha = self._esc_alpha if dt == self.T_s else self._esc_factor(dt)
        w_cmd = [math.sqrt(g * inv_c) if g > 0.0 else 0.0 for g in gamma_cmd_n]
        if self._speed is None:
            self._speed = w_cmd
        self._speed = [w + alpha * (wc - w) for w, wc in zip(self._speed, w_cmd)]
        return [c_f * w * w for w in self._speed]

    def _esc_factor(self, dt: float) -> float:
        tau = self._esc_tau
        return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)

    def _sample(self, inp, gamma_applied_n, dt: float) -> list:
        """[momenta: m v_CoM (F_W), J omega (F_B); known wrench: force (F_W), torque (F_B)] (12 floats)
        at one sample.  Written out in floats: this runs every control step and numpy's small-array
        calls (np.cross above all) cost more than the arithmetic."""
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(inp)
        w0, w1, w2 = inp.omega_body.tolist()
        v0, v1, v2 = inp.v_world_ee.tolist()
        c0, c1, c2 = (self._R_S @ inp.f_contact_surface).tolist() if self._rotate_f else inp.f_contact_surface.tolist()
        o0, o1, o2 = self._o
        (J00, J01, J02), (J10, J11, J12), (J20, J21, J22) = self._J
        m = self._m
        x0, x1, x2 = w1 * o2 - w2 * o1, w2 * o0 - w0 * o2, w0 * o1 - w1 * o0  # omega x o_BE
        j0 = J00 * w0 + J01 * w1 + J02 * w2
        j1 = J10 * w0 + J11 * w1 + J12 * w2
        j2 = J20 * w0 + J21 * w1 + J22 * w2
        b0 = r00 * c0 + r10 * c1 + r20 * c2  # R^T f_c: the contact force in F_B
        b1 = r01 * c0 + r11 * c1 + r21 * c2
        b2 = r02 * c0 + r12 * c1 + r22 * c2
        thrust = self._applied_thrust(gamma_applied_n, dt)
        a0, a1, a2, t0, t1, t2 = (sum(map(mul, row, thrust)) for row in self._G)  # actuator wrench, F_B
        return [m * (v0 - (r00 * x0 + r01 * x1 + r02 * x2)), m * (v1 - (r10 * x0 + r11 * x1 + r12 * x2)),
                m * (v2 - (r20 * x0 + r21 * x1 + r22 * x2)), j0, j1, j2,
                r00 * a0 + r01 * a1 + r02 * a2 + c0, r10 * a0 + r11 * a1 + r12 * a2 + c1,
                r20 * a0 + r21 * a1 + r22 * a2 + c2 + self._minus_mg,
                t0 + o1 * b2 - o2 * b1 - (w1 * j2 - w2 * j1),  # + o x f_c,B - omega x J omega
                t1 + o2 * b0 - o0 * b2 - (w2 * j0 - w0 * j2),
                t2 + o0 * b1 - o1 * b0 - (w0 * j1 - w1 * j0)]

    def update(self, inp, gamma_applied_n: np.ndarray) -> np.ndarray:
        """One period: ``inp`` a :class:`~aphi_control.core.state.ControllerInput` at t_k,
        ``gamma_applied_n`` (6,) the command applied over the period before it; the estimate (6,).

        The step is the time since the previous sample, inp.t - t_prev (T_s unless a period was
        skipped, e.g. the safety supervisor held it).  A non-finite or invalid input (or command)
        leaves the estimate as it is, is counted in ``counters.rejected`` and re-anchors the momenta
        at the next good sample; so does a step outside (0, ``MAX_STEP_PERIODS`` T_s] (``gaps``)."""
        t = float(inp.t)
        dt = self.T_s if self._t_prev is None else t - self._t_prev
        if self._prev is not None and not 0.0 < dt <= MAX_STEP_PERIODS * self.T_s:
            self.counters.gaps += 1
            self._prev = None
        sample = self._sample(inp, gamma_applied_n.tolist(), dt) if inp.valid else None
        if sample is None or not all(map(math.isfinite, sample)):  # NaN anywhere in the input shows here
            self.counters.rejected += 1
            self._prev, self._speed, self._t_prev = None, None, None
            return self.estimate
        prev, self._prev, self._t_prev = self._prev, sample, t
        if prev is None:  # the anchor
            return self.estimate
        K, T_s, h = self.K, dt, 0.5 * dt
        # r += K (M_k - M_{k-1} - T_s (trapezoid of W) - T_s r), both momenta at once
        d = [r + K * (sample[i] - prev[i] - h * (prev[i + 6] + sample[i + 6]) - T_s * r)
             for i, r in enumerate(self._d)]
        self._d = self._bound(d)
        self.estimate[:] = self._d
        self.counters.updates += 1
        return self.estimate

    def _bound(self, d: list) -> list:
        """|d_force| <= force limit, |d_torque| <= torque limit (scaled back; counted in ``clamped``)."""
        nf, nt = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2), math.sqrt(d[3] ** 2 + d[4] ** 2 + d[5] ** 2)
        lf, lt = self.params.force_limit_n, self.params.torque_limit_nm
        if nf <= lf and nt <= lt:
            return d
        self.counters.clamped += 1
        sf, st = min(1.0, lf / nf), min(1.0, lt / nt)
        return [d[0] * sf, d[1] * sf, d[2] * sf, d[3] * st, d[4] * st, d[5] * st]


def _rotation(inp) -> tuple:
    """R_world_body row by row (9 floats) of the input's quaternion (or its ZYX angles: R = Rz Ry Rx)."""
    q = inp.q_world_body
    if q is not None:
        w, x, y, z = q.tolist()
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w * n, x * n, y * n, z * n
        return (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    phi, theta, psi = inp.eta.tolist()
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return (cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
            sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
            -st, ct * sf, ct * cf)


# ----------------------------------------------------------------------------- prediction model


def disturbed_model(f: ca.Function, robot: RobotParams, layout: StateLayout, R_S: np.ndarray,
                    selected: bool) -> ca.Function:
    """The prediction model ``f(x, u, p)`` with a constant external wrench: ``f_d(x, u, [p, d])``,
    d = [d_force_world (3, N, at the CoM), d_torque_body (3, N m)].

    omega_dot += J^-1 d_torque; p_ddot (the end effector's) += d_force / m + R (J^-1 d_torque x o_BE),
    selected by S = I - kappa P_n (kappa = p[0]) when ``selected`` (the hybrid model and the predictive
    admittance: in contact the surface takes the normal part).  The outputs p_ddot and omega_dot
    (f's 2nd and 3rd) get the same terms; any further outputs are passed through."""
    n_p = f.size1_in(2)
    x = ca.SX.sym("x", f.size1_in(0))
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", n_p + N_DIST)
    outs = list(f(x, u, p[:n_p]))
    d_force, d_torque = p[n_p:n_p + 3], p[n_p + 3:n_p + 6]
    att = x[layout.ATT]
    R = qk.quat_to_matrix_ca(att) if layout.quaternion else euler_to_matrix_ca(att)
    d_omega_dot = ca.solve(ca.DM(robot.inertia_array), d_torque)
    d_p_ddot = d_force / robot.mass_kg + ca.mtimes(R, ca.cross(d_omega_dot, ca.DM(robot.o_body_ee_array)))
    if selected:
        n = ca.DM(np.asarray(R_S, dtype=float) @ np.array([0.0, 1.0, 0.0]))
        d_p_ddot = d_p_ddot - p[0] * ca.mtimes(n, ca.mtimes(n.T, d_p_ddot))
    add = ca.SX.zeros(x.shape[0])
    add[layout.V] = d_p_ddot
    add[layout.OMEGA] = d_omega_dot
    outs[0] = outs[0] + add
    outs[1] = outs[1] + d_p_ddot
    outs[2] = outs[2] + d_omega_dot
    return ca.Function(f"{f.name()}_dist", [x, u, p], outs, ["x", "u", "p"], f.name_out())


def observer_from_nmpc(robot: RobotParams, nmpc, R_S: np.ndarray) -> MomentumObserver | None:
    """The observer of ``nmpc`` (:class:`~aphi_control.core.nmpc_config.NmpcParams`), None when
    ``nmpc.disturbance_observer`` is off."""
    if not nmpc.disturbance_observer:
        return None
    params = DisturbanceObserverParams(gain_per_s=nmpc.disturbance_observer_gain,
                                       force_limit_n=nmpc.disturbance_observer_force_limit_n,
                                       torque_limit_nm=nmpc.disturbance_observer_torque_limit_nm)
    return MomentumObserver(robot, params, R_S, nmpc.T_s)


def estimate_in_world(estimate: np.ndarray, R_world_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(force (3,) N, torque (3,) N m), both in F_W, of an estimate [d_force_world, d_torque_body]
    (the published WrenchStamped's frame: world)."""
    return np.array(estimate[D_FORCE], dtype=float), np.asarray(R_world_body, dtype=float) @ estimate[D_TORQUE]
