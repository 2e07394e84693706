"""In-process hover-and-push check: a simple wrench controller on ground truth (no NMPC, no ROS).

The controller (:class:`EePdController`) is a PD on the end-effector position and on the attitude
(rotation-matrix error) with gravity feed-forward, a feed-forward contact force along chosen axes
and, optionally, a feed-forward of the moment the measured contact force makes about the CoM.  The
body wrench is allocated with ``allocate`` (G is square) and clipped to the thrust limits.

``run_hover_push`` flies the SPEC section 6 "push" task at the configured wall: hover 2 s,
approach along +y (slowly, 0.02 m/s, over the last 3 cm), push with a contact-force reference of
-4 N (F_S) for 5 s, retract; rotor speeds go through the ESC.  It writes ``hover_push.png`` and
returns metrics.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aphi_base.allocation import wrench_map
from aphi_base.params import RobotParams, load_robot, load_sensors, load_world
from aphi_base.rotation import matrix_to_euler, quat_to_matrix, wrap_angle
from aphi_sim.core.sensors import GroundTruth


@dataclass(frozen=True)
class PdGains:
    """Gains of :class:`EePdController` as natural frequencies and damping ratios."""

    position_wn_radps: float = 3.0
    """Translational natural frequency (rad/s)."""
    position_zeta: float = 1.0
    """Translational damping ratio."""
    attitude_wn_radps: float = 10.0
    """Rotational natural frequency (rad/s)."""
    attitude_zeta: float = 1.0
    """Rotational damping ratio."""


class EePdController:
    """PD on the end-effector position and attitude + gravity and contact-force feed-forward.

    Parameters
    ----------
    robot : RobotParams
        Mass, inertia, o_BE and the thrust limits.
    gains : PdGains
        Loop gains.
    """

    def __init__(self, robot: RobotParams, gains: PdGains | None = None) -> None:
        g = gains or PdGains()
        self.robot = robot
        m = robot.mass_kg
        J = np.diag(robot.inertia_array)
        self.kp = m * g.position_wn_radps ** 2
        self.kd = 2.0 * g.position_zeta * m * g.position_wn_radps
        self.kr = J * g.attitude_wn_radps ** 2
        self.kw = 2.0 * g.attitude_zeta * J * g.attitude_wn_radps
        self.mg = np.array([0.0, 0.0, m * robot.gravity_mps2])
        self.o_be = robot.o_body_ee_array
        self.G_inv = np.linalg.inv(wrench_map(robot))
        self.tmin = robot.rotors.thrust_min_n
        self.tmax = robot.rotors.thrust_max_n
        self.saturated_steps = 0
        """Calls whose allocated thrusts had to be clipped to the limits."""

    def wrench_body(self, truth: GroundTruth, p_ref_ee, v_ref_ee=(0.0, 0.0, 0.0), yaw_ref: float = 0.0,
                    f_ref_surface=(0.0, 0.0, 0.0), position_axes=(1.0, 1.0, 1.0),
                    moment_feedforward: bool = False) -> np.ndarray:
        """Body wrench [f; tau] in F_B (N, N m).

        ``f_ref_surface`` is the desired contact force ON the robot in F_S (e.g. [0, -4, 0]); the
        robot applies its opposite.  ``position_axes`` (0/1 per world axis) turns the position
        (not the velocity damping) term off along force-controlled axes.
        """
        R = quat_to_matrix(truth.q_world_body)
        e_p = (np.asarray(p_ref_ee, dtype=float) - truth.p_world_ee) * np.asarray(position_axes, dtype=float)
        e_v = np.asarray(v_ref_ee, dtype=float) - truth.v_world_ee
        f_world = self.kp * e_p + self.kd * e_v + self.mg - np.asarray(f_ref_surface, dtype=float)
        c, s = math.cos(yaw_ref), math.sin(yaw_ref)
        Rd = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        E = Rd.T @ R - R.T @ Rd
        e_r = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        w = truth.omega_body
        J = self.robot.inertia_array
        tau = -self.kr * e_r - self.kw * w + np.cross(w, J @ w)
        if moment_feedforward and truth.f_normal_n > 0.0:
            tau -= np.cross(self.o_be, R.T @ truth.f_contact_surface)
        return np.concatenate([R.T @ f_world, tau])

    def thrusts(self, wrench_body: np.ndarray) -> np.ndarray:
        """Allocated thrusts (n,) clipped to [gamma_min, gamma_max] (N); counts saturation."""
        g = self.G_inv @ wrench_body
        if g.min() < self.tmin or g.max() > self.tmax:
            self.saturated_steps += 1
            g = np.clip(g, self.tmin, self.tmax)
        return g


def _min_jerk(s: float) -> tuple[float, float]:
    """Position fraction and its derivative (per unit s) of the minimum-jerk profile, s in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, 30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4


def run_hover_push(out_dir, seed: int = 0, *, wall: str | None = None, push_force_n: float = 4.0,
                   push_duration_s: float = 5.0, contact_speed_mps: float = 0.02,
                   plot: bool = True) -> dict:
    """Hover, approach, push the wall with -``push_force_n`` (F_S) for ``push_duration_s``, retract.

    Returns ``{"mean_normal_force_N", "force_error_N" (RMS over the hold, after a 1 s settle),
    "contact_losses" (after the 0.5 s engagement ramp), "engagement_losses" (the bounce of the
    first touch: with the SPEC contact, critically damped and unilateral, the tip rebounds at
    about 15 % of the approach speed), "max_attitude_deg" (largest |roll|, |pitch|, |yaw error|),
    "figure", ...}``.
    """
    from aphi_control.core.esc import EscModel
    from aphi_sim.core.simulator import Simulator

    robot = load_robot()
    world = load_world(wall=wall)
    sim = Simulator(robot, world, load_sensors(), seed=seed)
    esc = EscModel(robot)  # the rotorcraft's speed loop between the commands and the rotors
    esc.reset(sim.hover_speed_hz, armed=True)
    ctl = EePdController(robot)
    cf = robot.rotors.thrust_coefficient
    y_wall = world.wall.point_m[1]
    p0 = np.array(world.start_position_m, dtype=float)
    yaw0 = math.radians(world.start_yaw_deg)
    dt = sim.dt

    hover_s, approach_v, slow_v, slow_gap = 2.0, 0.5, contact_speed_mps, 0.03
    y_slow = y_wall - slow_gap
    t_fast = 1.875 * (y_slow - p0[1]) / approach_v
    ramp_s, settle_s, retract_dist, retract_s, final_s = 0.5, 1.0, 0.3, 3.0, 1.0

    log = {k: [] for k in ("t", "p", "p_ref", "eta", "thrust", "fn", "fc", "phase")}
    phase, t_phase, y_phase = "hover", 0.0, p0[1]
    f_start = 0.0
    out = sim.last_output
    contact_losses, engagement_losses, was_in_contact = 0, 0, False
    t_end = None
    while True:
        tr = out.truth
        t = tr.t
        p_ref, v_ref = p0.copy(), np.zeros(3)
        axes = (1.0, 1.0, 1.0)
        f_ref = np.zeros(3)
        if phase == "hover" and t >= hover_s:
            phase, t_phase = "approach", t
        if phase == "approach":
            s, ds = _min_jerk((t - t_phase) / t_fast)
            p_ref[1] = p0[1] + (y_slow - p0[1]) * s
            v_ref[1] = (y_slow - p0[1]) * ds / t_fast
            if t - t_phase >= t_fast:
                phase, t_phase = "slow", t
        if phase == "slow":
            p_ref[1] = y_slow + slow_v * (t - t_phase)
            v_ref[1] = slow_v
            if tr.in_contact:
                phase, t_phase = "push", t
                f_start = float(ctl.kd * (slow_v - tr.v_world_ee[1]) + ctl.kp * (p_ref[1] - tr.p_world_ee[1]))
        if phase == "push":
            a = min((t - t_phase) / ramp_s, 1.0)
            f_ref[1] = -((1.0 - a) * f_start + a * push_force_n)
            axes = (1.0, 0.0, 1.0)
            p_ref[1] = tr.p_world_ee[1]
            if was_in_contact and not tr.in_contact:
                # the first touch bounces (unilateral, critically damped contact): count it apart
                if t - t_phase < ramp_s:
                    engagement_losses += 1
                else:
                    contact_losses += 1
            if t - t_phase >= push_duration_s:
                phase, t_phase, y_phase = "retract", t, tr.p_world_ee[1]
        if phase == "retract":
            s, ds = _min_jerk((t - t_phase) / retract_s)
            p_ref[1] = y_phase - retract_dist * s
            v_ref[1] = -retract_dist * ds / retract_s
            if t - t_phase >= retract_s + final_s:
                t_end = t
        was_in_contact = tr.in_contact
        R = quat_to_matrix(tr.q_world_body)
        log["t"].append(t)
        log["p"].append(tr.p_world_ee)
        log["p_ref"].append(p_ref.copy())
        eta = matrix_to_euler(R)
        eta[2] = wrap_angle(eta[2] - yaw0)
        log["eta"].append(eta)
        log["thrust"].append(tr.thrust_n)
        log["fn"].append(tr.f_normal_n)
        log["fc"].append(tr.f_contact_surface)
        log["phase"].append(phase)
        if t_end is not None:
            break
        wrench = ctl.wrench_body(tr, p_ref, v_ref, yaw0, f_ref, axes)
        gamma = ctl.thrusts(wrench)
        out = sim.step(esc.step(np.sqrt(gamma / cf), dt))

    t_arr = np.array(log["t"])
    phases = np.array(log["phase"])
    fn = np.array(log["fn"])
    push_idx = np.flatnonzero(phases == "push")
    t_push0 = t_arr[push_idx[0]] if push_idx.size else float("nan")
    hold = (phases == "push") & (t_arr >= t_push0 + settle_s)
    mean_fn = float(fn[hold].mean()) if hold.any() else 0.0
    rms = float(np.sqrt(np.mean((fn[hold] - push_force_n) ** 2))) if hold.any() else float("nan")
    eta = np.array(log["eta"])
    metrics = {
        "mean_normal_force_N": mean_fn,
        "force_error_N": rms,
        "contact_losses": int(contact_losses),
        "engagement_losses": int(engagement_losses),
        "max_attitude_deg": float(np.degrees(np.abs(eta).max())),
        "max_normal_force_N": float(fn.max()),
        "body_collision_steps": int(sim.body_collision_steps),
        "thrust_violations": int(sim.thrust_violations),
        "saturated_steps": int(ctl.saturated_steps),
        "duration_s": float(t_arr[-1]),
        "wall": world.wall.name,
        "figure": None,
    }
    if plot:
        metrics["figure"] = _plot(Path(out_dir), log, robot, push_force_n)
    return metrics


def _plot(out_dir: Path, log: dict, robot: RobotParams, push_force_n: float) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    t = np.array(log["t"])
    p = np.array(log["p"])
    pr = np.array(log["p_ref"])
    eta = np.degrees(np.array(log["eta"]))
    th = np.array(log["thrust"])
    fc = np.array(log["fc"])
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    for i, name in enumerate("xyz"):
        ax[0].plot(t, p[:, i], label=f"{name}_E")
        ax[0].plot(t, pr[:, i], "--", color=f"C{i}", alpha=0.7, label=f"{name}_ref")
    ax[0].set_ylabel("end-effector position (m)")
    ax[0].legend(ncol=3, fontsize=8)
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax[1].plot(t, eta[:, i], label=name)
    ax[1].set_ylabel("attitude (deg)")
    ax[1].legend(ncol=3, fontsize=8)
    for i in range(th.shape[1]):
        ax[2].plot(t, th[:, i], label=f"gamma_{i + 1}")
    ax[2].axhline(robot.rotors.thrust_min_n, color="k", ls=":")
    ax[2].axhline(robot.rotors.thrust_max_n, color="k", ls=":")
    ax[2].set_ylabel("thrust (N)")
    ax[2].legend(ncol=6, fontsize=7)
    for i, name in enumerate("xyz"):
        ax[3].plot(t, fc[:, i], label=f"f_c,{name} (F_S)")
    ax[3].axhline(-push_force_n, color="k", ls="--", label="f_r,y")
    ax[3].set_ylabel("contact force on robot (N)")
    ax[3].set_xlabel("t (s)")
    ax[3].legend(ncol=4, fontsize=8)
    fig.suptitle("hover and push (PD wrench controller on ground truth, ESC in the loop)")
    fig.tight_layout()
    path = out_dir / "hover_push.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return os.fspath(path)


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(run_hover_push(sys.argv[1] if len(sys.argv) > 1 else "out/hover_push"), indent=2))
