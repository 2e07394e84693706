"""The wrench map G of Eq. (2.19): rotor thrusts -> body force and torque.

Frames: F_B at the CoM (principal axes).  Rotor i sits at o_BAi = L a_i with
a_i = [cos psi_i, sin psi_i, 0]; its thrust axis is d_i = cos(s_i alpha) e3 + sin(s_i alpha) (a_i x e3).
"""
from __future__ import annotations

import numpy as np

from aphi_base.params import RobotParams

E3 = np.array([0.0, 0.0, 1.0])


def arm_directions(robot: RobotParams) -> np.ndarray:
    """a_i, shape (n, 3) in F_B."""
    psi = np.deg2rad(np.asarray(robot.rotors.arm_angles_deg))
    return np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=1)


def rotor_positions(robot: RobotParams) -> np.ndarray:
    """o_BAi, shape (n, 3) in F_B (m)."""
    return robot.rotors.arm_length_m * arm_directions(robot)


def thrust_axes(robot: RobotParams) -> np.ndarray:
    """Unit thrust directions d_i = R_Ai^B e3, shape (n, 3) in F_B."""
    alpha = np.deg2rad(robot.rotors.tilt_deg)
    s = np.asarray(robot.rotors.tilt_signs, dtype=float)
    a = arm_directions(robot)
    tangential = np.cross(a, E3)
    return np.cos(s * alpha)[:, None] * E3[None, :] + np.sin(s * alpha)[:, None] * tangential


def wrench_map(robot: RobotParams, thrust_to_drag_m: float | None = None) -> np.ndarray:
    """G, shape (6, n): [f_a; tau_a] = G gamma, f_a and tau_a in F_B (N, N m).

    Column i is [d_i; (o_BAi x d_i) + beta_i c_t d_i] (Eq. 2.19).  ``thrust_to_drag_m``
    overrides c_t (e.g. with the literal Table 4.1 number, for comparison).
    """
    ct = robot.rotors.thrust_to_drag_m if thrust_to_drag_m is None else thrust_to_drag_m
    d = thrust_axes(robot)
    o = rotor_positions(robot)
    beta = np.asarray(robot.rotors.spin_signs, dtype=float)
    torque = np.cross(o, d) + (beta * ct)[:, None] * d
    return np.vstack([d.T, torque.T])


def hover_thrusts(robot: RobotParams) -> np.ndarray:
    """Thrusts (n,) that hold the level robot still: G gamma = [0, 0, m g, 0, 0, 0] (N)."""
    return allocate(robot, np.array([0.0, 0.0, robot.hover_thrust_total_n, 0.0, 0.0, 0.0]))


def allocate(robot: RobotParams, wrench_body: np.ndarray) -> np.ndarray:
    """Thrusts gamma (n,) producing the body wrench [f; tau] in F_B (exact: G is square, rank 6)."""
    return np.linalg.solve(wrench_map(robot), np.asarray(wrench_body, dtype=float))
