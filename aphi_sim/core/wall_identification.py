"""Identify the simulated wall as a spring-damper: f_n = k pen + d pen_dot (issue 13, item 2).

The tool is pushed into the MuJoCo wall of the scene (config/world.yaml's contact solref/solimp)
with gravity and the rotors off: impacts at a few normal speeds (the collision of the first
touch) and steady pushes with a constant force at the CoM along the normal (the static
stiffness).  Every sample in contact gives the penetration pen = y_S . (p_ee - point) (m, > 0
beyond the face), its rate pen_dot (m/s) and the normal force on the tip f_n (N, > 0 when the
wall pushes the tool back); k (N/m) and d (N s/m) are their least-squares fit.

``aphi identify-wall`` prints the fit (aphi/tools/identify_wall.py); the values in
config/controllers.yaml ``nmpc.contact_model`` came from it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from aphi_base.params import RobotParams, WorldParams
from aphi_sim.core import mjcf

IMPACT_SPEEDS_MPS = (0.02, 0.047, 0.1, 0.17)
"""Normal speeds of the impacts (the thesis approach is 0.047 m/s, the fast one 0.17 m/s)."""
PUSH_FORCES_N = (2.0, 4.0, 8.0)
"""Constant normal pushes at the CoM for the static part."""
IMPACT_DURATION_S = 0.05
PUSH_DURATION_S = 0.3
START_GAP_M = 0.0005
"""Tip distance before the face at the start of each run (m)."""
IN_CONTACT_N = 0.05
"""Samples with f_n above this (N) and pen > 0 enter the fit."""


@dataclass(frozen=True)
class WallFit:
    """The identified wall and the data behind it."""

    stiffness_npm: float
    """k (N/m)."""
    damping_nspm: float
    """d (N s/m)."""
    rms_residual_n: float
    """RMS of f_n - (k pen + d pen_dot) over the fitted samples (N)."""
    samples: int
    impact_peaks: tuple[tuple[float, float], ...]
    """(normal speed at the touch (m/s), peak f_n (N)) of each impact run."""


def fit_spring_damper(pen_m: np.ndarray, pen_rate_mps: np.ndarray, f_n: np.ndarray) -> tuple[float, float, float]:
    """Least squares f_n = k pen + d pen_dot over (K,) arrays: (k (N/m), d (N s/m), RMS residual (N))."""
    A = np.column_stack((np.asarray(pen_m, dtype=float), np.asarray(pen_rate_mps, dtype=float)))
    f = np.asarray(f_n, dtype=float)
    if A.shape[0] < 2:
        raise ValueError(f"fit_spring_damper: needs at least 2 samples in contact, got {A.shape[0]}")
    (k, d), *_ = np.linalg.lstsq(A, f, rcond=None)
    res = f - A @ np.array([k, d])
    return float(k), float(d), float(math.sqrt(float(res @ res) / res.size))


class _WallRig:
    """The scene with gravity off and the rotors idle, the tool placed just before the face."""

    def __init__(self, robot: RobotParams, world: WorldParams) -> None:
        self.robot, self.world = robot, world
        self.model = mjcf.load_model(robot, world)
        self.model.opt.gravity[:] = 0.0
        self.data = mujoco.MjData(self.model)
        self.n = world.wall.normal_world
        self.point = np.asarray(world.wall.point_m, dtype=float)
        self.site = self.model.site("ee").id
        self.body = self.model.body(mjcf.BODY).id
        sc = self.model.sensor(mjcf.CONTACT_SENSOR)
        self.f_adr = int(sc.adr[0]) + 1  # after "found"
        self._vel = np.zeros(6)

    def start(self, v_normal_mps: float) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        p_tip = self.point - START_GAP_M * self.n
        pos, quat = mjcf.start_body_pose(self.robot, p_tip, self.world.wall.heading_rad)
        d.qpos[:3], d.qpos[3:7] = pos, quat
        d.qvel[:] = 0.0
        d.qvel[:3] = v_normal_mps * self.n
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)

    def sample(self) -> tuple[float, float, float]:
        """(pen (m), pen_dot (m/s), f_n (N)) now."""
        m, d = self.model, self.data
        p = d.site_xpos[self.site]
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self.site, self._vel, 0)  # world frame
        f_on_tip = d.sensordata[self.f_adr:self.f_adr + 3]
        return (float(self.n @ (p - self.point)), float(self.n @ self._vel[3:]), abs(float(self.n @ f_on_tip)))

    def run(self, v_normal_mps: float, push_n: float, duration_s: float) -> np.ndarray:
        """(K, 3) samples [pen, pen_dot, f_n] of one run (a push of ``push_n`` N at the CoM along y_S)."""
        self.start(v_normal_mps)
        self.data.xfrc_applied[self.body, :3] = push_n * self.n
        out = []
        for _ in range(int(round(duration_s / self.model.opt.timestep))):
            mujoco.mj_step(self.model, self.data)
            out.append(self.sample())
        return np.array(out)


def identify_wall(robot: RobotParams, world: WorldParams) -> WallFit:
    """Push the simulated tool into ``world.wall`` (impacts and steady pushes) and fit k, d."""
    rig = _WallRig(robot, world)
    rows, peaks = [], []
    for v in IMPACT_SPEEDS_MPS:
        s = rig.run(v, 0.0, IMPACT_DURATION_S)
        peaks.append((v, float(s[:, 2].max())))
        rows.append(s)
    for f in PUSH_FORCES_N:
        rows.append(rig.run(0.0, f, PUSH_DURATION_S))
    data = np.vstack(rows)
    use = (data[:, 2] > IN_CONTACT_N) & (data[:, 0] > 0.0)
    k, d, rms = fit_spring_damper(data[use, 0], data[use, 1], data[use, 2])
    return WallFit(k, d, rms, int(use.sum()), tuple(peaks))
