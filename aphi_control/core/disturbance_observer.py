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

Start: the observer runs from ``nmpc.disturbance_observer_start_time`` (0.5 s) of simulated time on.
Before it, pom is converging from its prior (its velocity estimate moves while the robot hovers
still): read as momentum, that is a 2.4 N spurious force at 0.1 s that decays over 0.4 s
(hybrid_push_low, seed 0; none with ground-truth feedback).

Guards: a non-finite or invalid input never updates the observer (the estimate is held, the
momentum re-anchored at the next good sample, counted in ``rejected``); the estimate is bounded by
``nmpc.disturbance_observer_force_limit`` / ``_torque_limit`` (a physical limit: beyond it the
rotors could not hold the robot anyway), each time it had to be counted in ``clamped``.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams
from aphi_base.rotation import euler_to_matrix_ca
from aphi_control.core import quaternion as qk
from aphi_control.core.qp.codegen import compile_shared_library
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
    start_time_s: float
    """Simulated time (s) before which the observer does not run (the estimate stays zero, nothing
    is counted): pom's own start-up convergence would read as a disturbance."""


@dataclass
class ObserverCounters:
    updates: int = 0
    rejected: int = 0
    """Steps whose input was non-finite or flagged invalid (estimate held)."""
    clamped: int = 0
    """Steps whose estimate reached the force or torque limit."""
    gaps: int = 0
    """Samples more than MAX_STEP_PERIODS T_s (or not at all) after the previous one (re-anchored)."""


#: Layout of the observer's state s (24,): the last sample (momenta M (6) then the known wrench W (6)),
#: the estimate d (6), the ESC model's rotor speeds (6, Hz).
S_SAMPLE, S_D, S_SPEED = slice(0, 12), slice(12, 18), slice(18, 24)
N_STATE = 24
_CHECK, _NF2, _NT2 = 0, 1, 2


def update_function(robot: RobotParams, R_S: np.ndarray, attitude: str = "euler") -> ca.Function:
    """The observer's update as one CasADi function (evaluated by CasADi's VM through ``buffer()``:
    no Python arithmetic per step), ``(v, att, omega, gamma, f_c, s, h) -> (s_new, extra)``.

    v (3,) end-effector velocity (m/s, F_W); att (3,) ZYX angles or (4,) unit quaternion; omega (3,)
    rad/s F_B; gamma (6,) the thrust command applied since the last sample (N); f_c (3,) the measured
    contact force on the robot (N, F_S); s (24,) the state (``S_SAMPLE``, ``S_D``, ``S_SPEED``);
    h = [dt (s), K dt, ESC factor 1 - exp(-dt / tau), init (1: start the ESC model at the command)].
    s_new: the new sample, d + K (M - M_prev - dt (W + W_prev) / 2 - dt d) and the ESC speeds;
    extra = [the sum of the sample and the new d (non-finite iff any input was), |d_force|^2, |d_torque|^2]."""
    G = ca.DM(wrench_map(robot))
    J = ca.DM(robot.inertia_array)
    o = ca.DM(robot.o_body_ee_array)
    c_f = robot.rotors.thrust_coefficient
    v, omega, gamma, f_c = (ca.SX.sym(n, k) for n, k in (("v", 3), ("omega", 3), ("gamma", 6), ("f_c", 3)))
    att = ca.SX.sym("att", 4 if attitude == "quaternion" else 3)
    s, h = ca.SX.sym("s", N_STATE), ca.SX.sym("h", 4)
    dt, K_dt, alpha, init = h[0], h[1], h[2], h[3]
    R = qk.quat_to_matrix_ca(att / ca.norm_2(att)) if attitude == "quaternion" else euler_to_matrix_ca(att)
    w_cmd = ca.sqrt(ca.fmax(gamma, 0.0) / c_f)
    speed = init * w_cmd + (1.0 - init) * s[S_SPEED]
    speed = speed + alpha * (w_cmd - speed)
    a = ca.mtimes(G, c_f * speed * speed)  # actuator wrench (F_B) of the thrusts at the sample
    f_c_world = ca.mtimes(ca.DM(np.asarray(R_S, dtype=float)), f_c)
    Jw = ca.mtimes(J, omega)
    M = ca.vertcat(robot.mass_kg * (v - ca.mtimes(R, ca.cross(omega, o))), Jw)
    W = ca.vertcat(ca.mtimes(R, a[:3]) + f_c_world - ca.DM([0.0, 0.0, robot.mass_kg * robot.gravity_mps2]),
                   a[3:] + ca.cross(o, ca.mtimes(R.T, f_c_world)) - ca.cross(omega, Jw))
    d = s[S_D]
    d_new = d + K_dt / dt * (M - s[0:6] - 0.5 * dt * (W + s[6:12])) - K_dt * d
    extra = ca.vertcat(ca.sum1(M) + ca.sum1(W) + ca.sum1(d_new), ca.sumsqr(d_new[:3]), ca.sumsqr(d_new[3:]))
    return ca.Function("dob_update", [v, att, omega, gamma, f_c, s, h], [ca.vertcat(M, W, d_new, speed), extra],
                       ["v", "att", "omega", "gamma", "f_c", "s", "h"], ["s_new", "extra"])


def compiled_update_function(robot: RobotParams, R_S: np.ndarray, attitude: str = "euler") -> ca.Function:
    """:func:`update_function` as generated C, compiled (gcc -O2) and cached by its source's hash
    (the CasADi VM takes ~4 us a step for its ~400 instructions; the compiled code well under 1)."""
    fun = update_function(robot, R_S, attitude)
    gen = ca.CodeGenerator("aphi_dob.c", {"with_header": False, "casadi_real": "double"})
    gen.add(fun)
    source = gen.dump()
    key = hashlib.sha256(source.encode()).hexdigest()[:16]
    path = compile_shared_library({"aphi_dob.c": source}, tag="aphi_dob", extra_hash=key,
                                  cflags=("-O2", "-fPIC", "-shared"))
    return ca.external("dob_update", str(path))


class MomentumObserver:
    """First-order momentum observer of the external wrench (module doc); one per controller.

    :meth:`step` once per control period with the input buffers filled (:meth:`bind` them to the
    controller's state vector: no copies), or :meth:`update` with a ControllerInput; both return the
    estimate (6,) = [d_force_world (N), d_torque_body (N m)]."""

    def __init__(self, robot: RobotParams, params: DisturbanceObserverParams, R_S: np.ndarray, T_s: float,
                 attitude: str = "euler") -> None:
        self._esc_tau = robot.esc.time_constant_s
        self.T_s = T_s
        self.params = params
        self.K = params.gain_per_s
        self.start_time_s = params.start_time_s
        self._lf2, self._lt2 = params.force_limit_n ** 2, params.torque_limit_nm ** 2
        self.counters = ObserverCounters()
        self.attitude = attitude
        self._fun = compiled_update_function(robot, R_S, attitude)
        self._buf, self._eval = self._fun.buffer()
        self._s, self._s_new, self._extra, self._h = np.zeros(N_STATE), np.zeros(N_STATE), np.zeros(3), np.zeros(4)
        self.estimate = self._s[S_D]
        """[d_force_world (N), d_torque_body (N m)] (6,): a view of the state (changes with every step)."""
        self.f_c = np.zeros(3)
        """Input buffer: the measured contact force on the robot (N, F_S)."""
        own = (np.zeros(3), np.zeros(4 if attitude == "quaternion" else 3), np.zeros(3), np.zeros(6))
        self.bind(*own)
        for i, arr in ((4, self.f_c), (5, self._s), (6, self._h)):
            self._buf.set_arg(i, memoryview(arr))
        self._buf.set_res(0, memoryview(self._s_new))
        self._buf.set_res(1, memoryview(self._extra))
        self._h_nominal = (T_s, self.K * T_s, self._esc_factor(T_s))
        self._h[:3] = self._h_nominal
        self.reset()

    def bind(self, v: np.ndarray, att: np.ndarray, omega: np.ndarray, gamma: np.ndarray) -> None:
        """Read v (3,), the attitude, omega (3,) and the applied thrust command gamma (6,) from these
        C-contiguous float64 arrays (views into the controller's state vector) at every :meth:`step`."""
        for i, arr in enumerate((v, att, omega, gamma)):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ValueError("MomentumObserver.bind: C-contiguous float64 arrays only")
            self._buf.set_arg(i, memoryview(arr))
        self._inputs = (v, att, omega, gamma)

    def reset(self) -> None:
        """Forget the estimate and the momentum anchor (the next step only anchors)."""
        self._s[:] = 0.0
        self._anchored = False
        self._t_prev: float | None = None
        self._h_is_nominal = True

    def _esc_factor(self, dt: float) -> float:
        tau = self._esc_tau
        return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)

    def update(self, inp, gamma_applied_n: np.ndarray) -> np.ndarray:
        """:meth:`step` with the input buffers filled from ``inp`` (a
        :class:`~aphi_control.core.state.ControllerInput`) and the applied command (6,) N."""
        v, att, omega, gamma = self._inputs
        v[:] = inp.v_world_ee
        if self.attitude == "quaternion":
            att[:] = inp.q_world_body if inp.q_world_body is not None else _quat_of_euler(inp.eta)
        else:
            att[:] = inp.eta
        omega[:] = inp.omega_body
        gamma[:] = gamma_applied_n
        self.f_c[:] = inp.f_contact_surface
        return self.step(inp.t, inp.valid)

    def step(self, t: float, valid: bool = True) -> np.ndarray:
        """One update with the bound inputs and ``f_c`` at time ``t`` (s): the estimate (6,).

        The step is the time since the previous sample, t - t_prev (T_s unless a period was skipped,
        e.g. the safety supervisor held it).  A non-finite or invalid input leaves the estimate as it
        is, is counted in ``counters.rejected`` and re-anchors the momenta at the next good sample; so
        does a step outside (0, ``MAX_STEP_PERIODS`` T_s] (counted in ``gaps``)."""
        t = float(t)
        if t < self.start_time_s:  # not started: pom is still converging (the estimate stays zero)
            return self.estimate
        dt = self.T_s if self._t_prev is None else t - self._t_prev
        if self._anchored and not 0.0 < dt <= MAX_STEP_PERIODS * self.T_s:
            self.counters.gaps += 1
            self._anchored = False
        h = self._h
        nominal = abs(dt - self.T_s) < 1e-12
        if not (nominal and self._h_is_nominal):
            h[0], h[1], h[2] = self._h_nominal if nominal else (dt, self.K * dt, self._esc_factor(dt))
            self._h_is_nominal = nominal
        if self._anchored != (h[3] == 0.0):
            h[3] = 0.0 if self._anchored else 1.0
        if valid:
            self._eval()
        if not valid or not math.isfinite(self._extra[_CHECK]):  # NaN anywhere in the input shows here
            self.counters.rejected += 1
            self._anchored, self._t_prev = False, None
            return self.estimate
        s, s_new = self._s, self._s_new
        self._t_prev = t
        if not self._anchored:  # the anchor: the sample and the ESC model, the estimate kept
            s[S_SAMPLE], s[S_SPEED] = s_new[S_SAMPLE], s_new[S_SPEED]
            self._anchored = True
            return self.estimate
        s[:] = s_new
        extra = self._extra
        if extra[_NF2] > self._lf2 or extra[_NT2] > self._lt2:
            self._bound(self.estimate)
        self.counters.updates += 1
        return self.estimate

    def _bound(self, d: np.ndarray) -> None:
        """|d_force| <= force limit, |d_torque| <= torque limit (scaled back in place; counted in ``clamped``)."""
        self.counters.clamped += 1
        for block, limit in ((D_FORCE, self.params.force_limit_n), (D_TORQUE, self.params.torque_limit_nm)):
            n = float(np.linalg.norm(d[block]))
            if n > limit:
                d[block] *= limit / n


def _quat_of_euler(eta) -> np.ndarray:
    from aphi_control.core.quaternion import quat_from_euler

    return quat_from_euler(eta)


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
                                       torque_limit_nm=nmpc.disturbance_observer_torque_limit_nm,
                                       start_time_s=nmpc.disturbance_observer_start_time_s)
    return MomentumObserver(robot, params, R_S, nmpc.T_s, nmpc.attitude)


def estimate_in_world(estimate: np.ndarray, R_world_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(force (3,) N, torque (3,) N m), both in F_W, of an estimate [d_force_world, d_torque_body]
    (the published WrenchStamped's frame: world)."""
    return np.array(estimate[D_FORCE], dtype=float), np.asarray(R_world_body, dtype=float) @ estimate[D_TORQUE]
