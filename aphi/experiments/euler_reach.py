"""``python -m aphi.experiments.euler_reach``: can this platform fly an attitude that ZYX Euler
angles cannot represent cleanly (issue 14 item 3)?  Prints three measured facts:

1. the largest roll and pitch the hexarotor can hold while hovering (a linear feasibility problem
   over its rotor thrusts: G gamma = [m g R' e_3; 0] with thrust_min <= gamma <= nmpc.thrust_max);
2. the Euler-rate map T(eta)^-1 at those tilts (its largest gain 1/cos(pitch) grows without
   bound only at pitch = +-90 deg, the singularity; the NMPC refuses an iterate beyond 60 deg);
3. the attitude each prediction model (``nmpc.attitude: euler`` and ``quaternion``) predicts over
   one horizon (N T_st) from the tilt limit while yawing through +-180 deg at the yaw
   manoeuvre's peak rate, against a fine integration of the rigid body (rotation angle, deg).

Every task's attitude reference is level (roll_r = pitch_r = 0, :mod:`aphi_base.trajectory`), for
which the quaternion controller's error equals the wrapped Euler error exactly (docs/QUATERNION.md),
so the two controllers differ only where the Euler kinematics do.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from scipy.optimize import linprog

from aphi_base.allocation import hover_thrusts, wrench_map
from aphi_base.params import RobotParams, load_robot
from aphi_base.rotation import euler_to_matrix, quat_to_matrix
from aphi_control.core import dynamics as dyn
from aphi_control.core.nmpc_config import load_nmpc
from aphi_control.core.quaternion import quat_from_euler

TILT_STEP_DEG = 0.25
"""Resolution of the tilt search (deg)."""
YAW_RATE_DPS = 66.0
"""Peak yaw rate of the yaw manoeuvre (hybrid_push_low_yaw_*, deg/s)."""
FINE_SUBSTEPS = 200
"""RK4 substeps per shooting interval of the reference integration."""


def can_hover_at(robot: RobotParams, axis: int, tilt_rad: float, thrust_max_n: float) -> bool:
    """Whether thrusts in [thrust_min, thrust_max] hold the body still at ``tilt_rad`` about body
    axis ``axis`` (0 roll, 1 pitch): body force m g R' e_3, zero torque."""
    eta = np.zeros(3)
    eta[axis] = tilt_rad
    f_body = euler_to_matrix(eta).T @ np.array([0.0, 0.0, robot.mass_kg * robot.gravity_mps2])
    res = linprog(np.zeros(robot.rotors.count), A_eq=wrench_map(robot), b_eq=np.concatenate([f_body, np.zeros(3)]),
                  bounds=[(robot.rotors.thrust_min_n, thrust_max_n)] * robot.rotors.count, method="highs")
    return res.status == 0


def max_hover_tilt_deg(robot: RobotParams, axis: int, thrust_max_n: float) -> float:
    """The largest tilt (deg) up to which every tilt about ``axis`` can be held (see :func:`can_hover_at`)."""
    tilt = 0.0
    while tilt < 90.0 and can_hover_at(robot, axis, math.radians(tilt + TILT_STEP_DEG), thrust_max_n):
        tilt += TILT_STEP_DEG
    return tilt


def _rollout(phi, attitude: str, x0: np.ndarray, steps: int) -> np.ndarray:
    """R_world_body (3, 3) after ``steps`` calls of the discrete model ``phi`` (u = 0) from x0."""
    x = x0
    for _ in range(steps):
        x = np.asarray(phi(x, np.zeros(dyn.NU), []), dtype=float).ravel()
    att = x[6:10] if attitude == "quaternion" else x[6:9]
    return quat_to_matrix(att / np.linalg.norm(att)) if attitude == "quaternion" else euler_to_matrix(att)


def _state(attitude: str, eta: np.ndarray, omega: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    att = quat_from_euler(eta) if attitude == "quaternion" else eta
    return np.concatenate([np.zeros(6), att, omega, gamma])


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def prediction_errors_deg(robot: RobotParams, eta0: np.ndarray, omega: np.ndarray, N: int, T_st: float,
                          substeps: int) -> dict:
    """Rotation angle (deg) between each model's predicted attitude after N T_st (its RK4 step,
    ``substeps`` per interval) and a fine integration (quaternion kinematics, RK4 at T_st /
    :data:`FINE_SUBSTEPS`), hover thrusts held."""
    gamma = hover_thrusts(robot)
    model = {att: dyn.prediction_model(robot, dyn.Variant.TRACKING, None, att) for att in ("euler", "quaternion")}
    fine = dyn.rk4_step(model["quaternion"], T_st / FINE_SUBSTEPS, 1)
    R_fine = _rollout(fine, "quaternion", _state("quaternion", eta0, omega, gamma), N * FINE_SUBSTEPS)
    return {att: _angle_deg(R_fine, _rollout(dyn.rk4_step(f, T_st, substeps), att, _state(att, eta0, omega, gamma), N))
            for att, f in model.items()}


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(prog="python -m aphi.experiments.euler_reach", description=__doc__.splitlines()[0]).parse_args(argv)
    robot = load_robot()
    nmpc = load_nmpc(controller="hybrid")
    roll, pitch = (max_hover_tilt_deg(robot, a, nmpc.thrust_max_n) for a in (0, 1))
    print(f"largest tilt held in hover (thrusts {robot.rotors.thrust_min_n:g}..{nmpc.thrust_max_n:g} N, "
          f"m = {robot.mass_kg:g} kg): roll {roll:.2f} deg, pitch {pitch:.2f} deg")
    for name, p_deg in (("at the pitch limit", pitch), ("plausibility gate", 60.0), ("near the singularity", 89.0)):
        print(f"Euler-rate map gain 1/cos(pitch) {name} ({p_deg:g} deg): {1.0 / math.cos(math.radians(p_deg)):.3f}")
    omega = np.radians([0.0, 0.0, YAW_RATE_DPS])
    for label, eta_deg in (("level", (0.0, 0.0, 170.0)), ("at the tilt limits", (roll, pitch, 170.0)),
                           ("pitch 60 deg", (0.0, 60.0, 170.0)), ("pitch 85 deg", (0.0, 85.0, 170.0))):
        e = prediction_errors_deg(robot, np.radians(eta_deg), omega, nmpc.N, nmpc.T_st, nmpc.rk4_substeps)
        print(f"prediction over {nmpc.N} x {nmpc.T_st:g} s from {label} (roll, pitch, yaw = "
              f"{eta_deg[0]:.1f}, {eta_deg[1]:.1f}, {eta_deg[2]:.0f} deg), yaw rate {YAW_RATE_DPS:g} deg/s through "
              f"+-180 deg: attitude error euler {e['euler']:.2e} deg, quaternion {e['quaternion']:.2e} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
