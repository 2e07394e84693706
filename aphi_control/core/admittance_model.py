"""The predictive-admittance prediction model: the hybrid model (3.18) plus the admittance (3.1).

State layout (nx = 27; the first 21 as :mod:`aphi_control.core.dynamics`'s hybrid model):

    x = [p(3), p_dot(3), eta(3), omega(3), gamma(6), f_c(3), dp(3), dp_dot(3)]

p, p_dot the end-effector position and velocity in F_W (m, m/s); f_c the contact force on the
robot in F_S (N); dp, dp_dot the admittance's modification of the reference in F_W (m, m/s),

    M dp_ddot + D dp_dot + K dp = R_S f_c          (M, D, K diagonal, per world axis)

driven by the PREDICTED contact force, so the NMPC plans the compliant reference with the
motion (the cascaded controller's admittance, :mod:`aphi_control.core.admittance`, runs ahead
of its NMPC on the measured force instead).  The rigid body, the contact-mode selection
S_kappa and the contact-force dynamics are those of the hybrid model: in contact (kappa = 1)
the normal motion is constrained and f_c follows the actuator force, so the predicted
equilibrium is K dp = R_S f_c with p_r = p_d + dp at the wall (the admittance equilibrium).
Model parameter: [kappa].  Input u = gamma_dot (N/s).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from aphi_base.params import RobotParams
from aphi_control.core import dynamics as dyn
from aphi_control.core.state_layout import StateLayout

DP = slice(21, 24)
"""dp in the Euler layout (StateLayout("admittance", attitude).DP in general)."""
DV = slice(24, 27)
NX = 27


@dataclass(frozen=True)
class AdmittanceMDK:
    """Diagonal M (kg), D (N s/m), K (N/m) per world axis, as arrays (3,)."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray

    @staticmethod
    def from_tuples(mass, damping, stiffness) -> "AdmittanceMDK":
        return AdmittanceMDK(np.asarray(mass, dtype=float), np.asarray(damping, dtype=float),
                             np.asarray(stiffness, dtype=float))

    def acceleration(self, f_world, dp, dv):
        """dp_ddot = M^-1 (f_world - D dp_dot - K dp) (m/s^2, F_W); numpy or CasADi (3,)."""
        if isinstance(dp, (ca.SX, ca.MX)):
            return (f_world - ca.DM(self.D) * dv - ca.DM(self.K) * dp) / ca.DM(self.M)
        return (np.asarray(f_world) - self.D * dv - self.K * dp) / self.M


def prediction_model(robot: RobotParams, mdk: AdmittanceMDK, R_S: np.ndarray | None = None,
                     attitude: str = "euler", contact=None) -> ca.Function:
    """``f(x, u, p) -> (x_dot, p_ddot, omega_dot, dp_ddot)``: x (27,) (28, quaternion attitude:
    :class:`~aphi_control.core.state_layout.StateLayout`), u (6,), p = [kappa].

    p_ddot (F_W), omega_dot (F_B) and dp_ddot (F_W) are returned for the cost outputs.
    ``contact`` (a :class:`~aphi_control.core.contact_prediction.ContactPrediction`, issue 13's
    option, None: off): the hybrid part's contact mode per stage from the predicted position."""
    hybrid = dyn.prediction_model(robot, dyn.Variant.HYBRID, R_S, attitude, contact=contact)
    L = StateLayout("admittance", attitude)
    n_h = StateLayout("hybrid", attitude).nx
    RS = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
    x = ca.SX.sym("x", L.nx)
    u = ca.SX.sym("u", dyn.NU)
    p = ca.SX.sym("p", 1)
    xdot_h, p_ddot, omega_dot = hybrid(x[:n_h], u, p)
    f_world = ca.mtimes(ca.DM(RS), x[L.FC])
    dp_ddot = mdk.acceleration(f_world, x[L.DP], x[L.DV])
    xdot = ca.vertcat(xdot_h, x[L.DV], dp_ddot)
    return ca.Function("f_admittance", [x, u, p], [xdot, p_ddot, omega_dot, dp_ddot],
                       ["x", "u", "p"], ["xdot", "p_ddot", "omega_dot", "dp_ddot"])


def prediction_model_np(c: dyn.ModelConstants, mdk: AdmittanceMDK, x, u, kappa: float,
                        attitude: str = "euler") -> np.ndarray:
    """numpy evaluation of :func:`prediction_model` (x_dot only)."""
    L = StateLayout("admittance", attitude)
    n_h = StateLayout("hybrid", attitude).nx
    x = np.asarray(x, dtype=float)
    xdot_h = dyn.prediction_model_np(c, dyn.Variant.HYBRID, x[:n_h], u, kappa, attitude)
    dp_ddot = mdk.acceleration(c.R_S @ x[L.FC], x[L.DP], x[L.DV])
    return np.concatenate([xdot_h, x[L.DV], dp_ddot])


def equilibrium_force(mdk: AdmittanceMDK, p_des_world, p_wall_world, R_S: np.ndarray | None = None) -> np.ndarray:
    """The contact force (N, F_S) at the admittance equilibrium with the tip held at ``p_wall_world``:
    K dp = R_S f_c and p_d + dp = p_wall, i.e. f_c = R_S' K (p_wall - p_d)."""
    RS = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
    return RS.T @ (mdk.K * (np.asarray(p_wall_world, dtype=float) - np.asarray(p_des_world, dtype=float)))
