"""Rigid-body dynamics (2.20) and the three NMPC prediction models (3.4), (3.11), (3.18).

State layouts (p is the END-EFFECTOR position in F_W, Section 2.1.1):

    tracking  (3.3):  x = [p(3), p_dot(3), eta(3), omega(3), gamma(6)]             nx = 18
    impedance (3.10): x = [p, p_dot, eta, omega, gamma, f_c(3)]                   nx = 21
    hybrid    (3.17): x = [p, p_dot, eta, omega, gamma, f_c(3)]                   nx = 21
    admittance:       x = [p, p_dot, eta, omega, gamma, f_c, dp(3), dp_dot(3)]    nx = 27
                      (the predictive admittance: :mod:`aphi_control.core.admittance_model`)

p, p_dot in F_W (m, m/s); eta ZYX Euler angles (rad); omega in F_B (rad/s); gamma rotor
thrusts (N); f_c the contact force ON the robot in F_S (N).  Input u = gamma_dot (N/s), Eq. (2.37).
Model parameters: ``kappa`` (contact mode, 0 or 1) for impedance and hybrid; none for tracking.
R_S (the surface frame) is a constant of the model (identity for the wall y_W = const).

Each model exists twice: a CasADi ``Function`` (for the NMPC) and a numpy evaluation (for checks);
tests compare the two.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import casadi as ca
import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams
from aphi_base.rotation import euler_rates, euler_rates_ca, euler_to_matrix, euler_to_matrix_ca, quat_to_matrix
from aphi_control.core import friction_model as fm
from aphi_control.core import quaternion as qk
from aphi_control.core.state_layout import StateLayout

# Index slices into the state vector.
P = slice(0, 3)
V = slice(3, 6)
ETA = slice(6, 9)
OMEGA = slice(9, 12)
GAMMA = slice(12, 18)
FC = slice(18, 21)
NU = 6


class Variant(str, Enum):
    """Which prediction model."""

    TRACKING = "tracking"
    IMPEDANCE = "impedance"
    HYBRID = "hybrid"
    ADMITTANCE = "admittance"

    @property
    def nx(self) -> int:
        return {Variant.TRACKING: 18, Variant.ADMITTANCE: 27}.get(self, 21)

    @property
    def np_(self) -> int:
        """Number of model parameters (kappa)."""
        return 0 if self is Variant.TRACKING else 1


@dataclass(frozen=True)
class ModelConstants:
    """Numbers the models need, in arrays (derived once from RobotParams)."""

    mass: float
    gravity: float
    J: np.ndarray
    G1: np.ndarray
    G2: np.ndarray
    o_be: np.ndarray
    R_S: np.ndarray

    @staticmethod
    def from_robot(robot: RobotParams, R_S: np.ndarray | None = None) -> "ModelConstants":
        G = wrench_map(robot)
        return ModelConstants(
            mass=robot.mass_kg,
            gravity=robot.gravity_mps2,
            J=robot.inertia_array,
            G1=G[:3, :],
            G2=G[3:, :],
            o_be=robot.o_body_ee_array,
            R_S=np.eye(3) if R_S is None else np.asarray(R_S, dtype=float),
        )


def selection_matrices(kappa, R_S: np.ndarray):
    """S_kappa (3.15) and S_bar_kappa (3.16); y_S is the constrained (normal) axis."""
    ey = np.array([0.0, 1.0, 0.0])
    P_n = R_S @ np.outer(ey, ey) @ R_S.T  # projector on the surface normal, in F_W
    S = np.eye(3) - kappa * P_n
    S_bar = kappa * P_n
    return S, S_bar


# ----------------------------------------------------------------------------- CasADi


def _accelerations_ca(c: ModelConstants, eta, omega, gamma, f_c, kappa_force, S, R=None):
    """p_ddot (F_W) and omega_dot (F_B) with the contact force scaled by ``kappa_force``;
    ``R`` = R_world_body (default: of the Euler angles ``eta``)."""
    if R is None:
        R = euler_to_matrix_ca(eta)
    J = ca.DM(c.J)
    o = ca.DM(c.o_be)
    f_a = ca.mtimes(ca.DM(c.G1), gamma)
    tau_a = ca.mtimes(ca.DM(c.G2), gamma)
    f_c_world = ca.mtimes(ca.DM(c.R_S), f_c) * kappa_force
    f_c_body = ca.mtimes(R.T, f_c_world)
    omega_dot = ca.solve(J, -ca.cross(omega, ca.mtimes(J, omega)) + tau_a + ca.cross(o, f_c_body))
    lever = ca.cross(omega_dot, o) + ca.cross(omega, ca.cross(omega, o))
    p_ddot = (ca.mtimes(R, f_a) + f_c_world) / c.mass - ca.DM([0.0, 0.0, c.gravity]) + ca.mtimes(R, lever)
    if S is not None:
        p_ddot = ca.mtimes(S, p_ddot)
    return p_ddot, omega_dot, R


def prediction_model(robot: RobotParams, variant: Variant | str, R_S: np.ndarray | None = None,
                     attitude: str = "euler", friction: "fm.FrictionSpec | None" = None,
                     contact=None) -> ca.Function:
    """The continuous-time prediction model as ``f(x, u, p) -> (x_dot, p_ddot, omega_dot)``.

    x: (nx,) in the layout of ``attitude`` (:class:`~aphi_control.core.state_layout.StateLayout`:
    Euler angles, or a unit quaternion with q_dot = 1/2 q (x) [0, omega]), u: (6,) gamma_dot
    (N/s), p: (np,) = [kappa] (empty for tracking), then [mu] if ``friction`` is estimated.
    ``friction`` (impedance, hybrid; None: none, the thesis models): Coulomb friction at the tool
    (:mod:`~aphi_control.core.friction_model`).
    p_ddot (F_W, m/s^2) and omega_dot (F_B, rad/s^2) are returned for the cost outputs.
    ``contact`` (a :class:`~aphi_control.core.contact_prediction.ContactPrediction`, issue 13):
    kappa = p[0] + (1 - p[0]) sigma(p) (the measured mode, else the contact predicted at the stage).
    """
    variant = Variant(variant)
    if variant is Variant.ADMITTANCE:
        raise ValueError("the admittance model needs M, D, K: aphi_control.core.admittance_model.prediction_model")
    c = ModelConstants.from_robot(robot, R_S)
    L = StateLayout(variant.value, attitude)
    x = ca.SX.sym("x", L.nx)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", variant.np_ + fm.n_model_params(friction))
    v, eta, omega, gamma = x[L.V], x[L.ATT], x[L.OMEGA], x[L.GAMMA]
    R_att = qk.quat_to_matrix_ca(eta) if L.quaternion else None
    att_dot = qk.quat_rates_ca(eta, omega) if L.quaternion else euler_rates_ca(eta, omega)
    if variant is Variant.TRACKING:
        p_ddot, omega_dot, _ = _accelerations_ca(c, eta, omega, gamma, ca.DM.zeros(3), 0.0, None, R_att)
        xdot = ca.vertcat(v, p_ddot, att_dot, omega_dot, u)
    else:
        kappa = p[0] if contact is None else contact.kappa_ca(p[0], x[L.P])  # issue 13: predicted contact
        f_c = x[L.FC]
        if friction is not None:  # issue 13 item 3: the normal state force plus predicted friction
            f_c = fm.model_force_of_params_ca(friction, v, f_c, kappa, p[variant.np_:], c.R_S)
        ey = ca.DM([0.0, 1.0, 0.0])
        RS = ca.DM(c.R_S)
        P_n = ca.mtimes([RS, ca.mtimes(ey, ey.T), RS.T])
        S_bar = kappa * ca.mtimes(ey, ey.T)  # on f_c, which is in F_S: R_S^T (kappa P_n) R_S (= in F_W for R_S = I)
        if variant is Variant.HYBRID:
            S = ca.DM.eye(3) - kappa * P_n
            p_ddot, omega_dot, R = _accelerations_ca(c, eta, omega, gamma, f_c, kappa, S, R_att)
        else:  # impedance (3.11): contact force always in the dynamics, f_c gated (SPEC decision)
            p_ddot, omega_dot, R = _accelerations_ca(c, eta, omega, gamma, f_c, 1.0, None, R_att)
        G1 = ca.DM(c.G1)
        f_c_dot = -ca.mtimes(S_bar, ca.mtimes(RS.T, ca.mtimes(R, ca.cross(omega, ca.mtimes(G1, gamma))))
                             + ca.mtimes(RS.T, ca.mtimes(R, ca.mtimes(G1, u))))
        xdot = ca.vertcat(v, p_ddot, att_dot, omega_dot, u, f_c_dot)
    return ca.Function(f"f_{variant.value}", [x, u, p], [xdot, p_ddot, omega_dot],
                       ["x", "u", "p"], ["xdot", "p_ddot", "omega_dot"])


def rigid_body_model(robot: RobotParams, R_S: np.ndarray | None = None) -> ca.Function:
    """Eq. (2.20) without external disturbances: ``(x12, gamma, f_c) -> x12_dot``.

    x12 = [p, p_dot, eta, omega]; f_c the contact force on the robot in F_S (N).
    """
    c = ModelConstants.from_robot(robot, R_S)
    x = ca.SX.sym("x", 12)
    gamma = ca.SX.sym("gamma", NU)
    f_c = ca.SX.sym("f_c", 3)
    p_ddot, omega_dot, _ = _accelerations_ca(c, x[ETA], x[OMEGA], gamma, f_c, 1.0, None)
    xdot = ca.vertcat(x[V], p_ddot, euler_rates_ca(x[ETA], x[OMEGA]), omega_dot)
    return ca.Function("rigid_body", [x, gamma, f_c], [xdot], ["x", "gamma", "f_c"], ["xdot"])


def rk4_step(f: ca.Function, dt: float, substeps: int = 1) -> ca.Function:
    """Explicit RK4 discretisation ``phi(x, u, p) -> x_next`` over ``dt`` with zero-order-held u."""
    x = ca.SX.sym("x", f.size1_in(0))
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u, p)[0]
        k2 = f(xk + 0.5 * h * k1, u, p)[0]
        k3 = f(xk + 0.5 * h * k2, u, p)[0]
        k4 = f(xk + h * k3, u, p)[0]
        xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("phi", [x, u, p], [xk], ["x", "u", "p"], ["x_next"])


# ----------------------------------------------------------------------------- numpy


def accelerations_np(c: ModelConstants, eta, omega, gamma, f_c_surface, kappa_force: float = 1.0, R=None):
    """numpy p_ddot (F_W) and omega_dot (F_B) of Eq. (2.20) (unselected); ``R`` default: of eta."""
    R = euler_to_matrix(eta) if R is None else np.asarray(R, dtype=float)
    omega = np.asarray(omega, dtype=float)
    f_a = c.G1 @ gamma
    tau_a = c.G2 @ gamma
    f_c_world = kappa_force * (c.R_S @ np.asarray(f_c_surface, dtype=float))
    omega_dot = np.linalg.solve(c.J, -np.cross(omega, c.J @ omega) + tau_a + np.cross(c.o_be, R.T @ f_c_world))
    lever = np.cross(omega_dot, c.o_be) + np.cross(omega, np.cross(omega, c.o_be))
    p_ddot = (R @ f_a + f_c_world) / c.mass - np.array([0.0, 0.0, c.gravity]) + R @ lever
    return p_ddot, omega_dot, R


def prediction_model_np(c: ModelConstants, variant: Variant | str, x, u, kappa: float = 0.0,
                        attitude: str = "euler", friction: "fm.FrictionSpec | None" = None,
                        mu: float | None = None, contact=None, intent=None) -> np.ndarray:
    """numpy evaluation of :func:`prediction_model` (x_dot only); ``mu`` for an estimated ``friction``;
    ``contact``: kappa + (1 - kappa) sigma(p); ``intent`` (F_W, m/s) for an 'intent' friction."""
    variant = Variant(variant)
    L = StateLayout(variant.value, attitude)
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    eta, omega, gamma = x[L.ATT], x[L.OMEGA], x[L.GAMMA]
    eta_dot = qk.quat_rates(eta, omega) if L.quaternion else euler_rates(eta, omega)
    R_att = quat_to_matrix(eta) if L.quaternion else None
    if variant is Variant.TRACKING:
        p_ddot, omega_dot, _ = accelerations_np(c, eta, omega, gamma, np.zeros(3), 0.0, R_att)
        return np.concatenate([x[V], p_ddot, eta_dot, omega_dot, u])
    if contact is not None:  # issue 13: predicted contact
        kappa = float(contact.kappa_np(kappa, x[L.P]))
    S, S_bar = selection_matrices(kappa, c.R_S)
    f_c = x[L.FC]
    if friction is not None:
        f_c = fm.contact_force_np(friction, x[V], intent, f_c, kappa, friction.mu if mu is None else mu, c.R_S)
    if variant is Variant.HYBRID:
        p_ddot, omega_dot, R = accelerations_np(c, eta, omega, gamma, f_c, kappa, R_att)
        p_ddot = S @ p_ddot
    else:
        p_ddot, omega_dot, R = accelerations_np(c, eta, omega, gamma, f_c, 1.0, R_att)
    S_bar_surface = c.R_S.T @ S_bar @ c.R_S  # f_c is in F_S
    f_c_dot = -S_bar_surface @ (c.R_S.T @ R @ np.cross(omega, c.G1 @ gamma) + c.R_S.T @ R @ (c.G1 @ u))
    return np.concatenate([x[V], p_ddot, eta_dot, omega_dot, u, f_c_dot])
