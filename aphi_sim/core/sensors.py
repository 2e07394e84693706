"""Simulated sensors: sample types, noise, motion-capture latency and the F/T tare.

Every sample is immutable and owns its arrays.  Frames: F_W world (z up), F_B body at the CoM,
F_E end-effector (axes = F_B axes, origin at the tip o_BE), F_S surface (axes = F_W axes).
Quaternions are [w, x, y, z], R_world_body.

All noise is zero-mean Gaussian with the standard deviations of :class:`SensorParams`, drawn from
the one generator the simulator passes in (the draw order is fixed, so a seed fixes a run).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from aphi_base.params import SensorParams


@dataclass(frozen=True)
class ImuSample:
    """IMU at the CoM (site ``imu``)."""

    t: float
    """Sample time (s)."""
    specific_force_body: np.ndarray
    """Accelerometer: specific force a - g in F_B (m/s^2); +9.81 along z_B in level hover."""
    angular_rate_body: np.ndarray
    """Gyro: angular velocity of F_B in F_B (rad/s)."""


@dataclass(frozen=True)
class MocapSample:
    """Motion-capture pose of the body frame."""

    t_capture: float
    """Time the pose was captured (s)."""
    t_delivery: float
    """Time of the step that delivered it (s); t_capture + latency rounded up to a step."""
    p_world_body: np.ndarray
    """Position of the CoM in F_W (m), with noise."""
    q_world_body: np.ndarray
    """Attitude [w, x, y, z] of F_B in F_W, with a small random rotation."""


@dataclass(frozen=True)
class FtSample:
    """Force/torque sensor at the tip (site ``ft_sensor``), tared."""

    t: float
    """Sample time (s)."""
    force_ee: np.ndarray
    """External force acting ON the tip (what the wall does to the robot) in F_E (N)."""
    torque_ee: np.ndarray
    """External torque acting ON the tip about o_BE in F_E (N m)."""


@dataclass(frozen=True)
class GroundTruth:
    """Exact state and contact at the sample time (never from a sensor)."""

    t: float
    """Time (s)."""
    p_world_body: np.ndarray
    """CoM position in F_W (m)."""
    q_world_body: np.ndarray
    """Attitude [w, x, y, z]."""
    v_world_body: np.ndarray
    """CoM velocity in F_W (m/s)."""
    omega_body: np.ndarray
    """Angular velocity in F_B (rad/s)."""
    p_world_ee: np.ndarray
    """End-effector (outermost tip point, o_BE) position in F_W (m)."""
    v_world_ee: np.ndarray
    """End-effector velocity in F_W (m/s)."""
    f_contact_surface: np.ndarray
    """Contact force ON the robot from the wall in F_S (N); y < 0 when pushing."""
    f_normal_n: float
    """Magnitude of its normal part (N), >= 0."""
    in_contact: bool
    """f_normal_n > CONTACT_THRESHOLD_N."""
    body_collision: bool
    """Any robot geom other than the tip touches the floor or the wall."""
    thrust_n: np.ndarray
    """Rotor thrusts applied over the step that led here (n,) (N)."""
    f_disturbance_world: np.ndarray | None = None
    """External force on the body at the CoM applied over the step that led here (3,) N, F_W
    (the scenario's disturbances; None: the simulator has none)."""


@dataclass(frozen=True)
class SimOutput:
    """Everything one simulator step returns, all consistent with the time ``t``."""

    t: float
    """Simulation time (s) of the state the samples describe."""
    imu: ImuSample | None
    """IMU sample of this step (None if the IMU does not sample at this step)."""
    mocap: MocapSample | None
    """Motion-capture sample delivered at this step (possibly captured earlier), else None."""
    ft: FtSample | None
    """F/T sample of this step, else None."""
    rotor_speed_hz: np.ndarray
    """Rotor speeds (n,) (Hz) that produced ``truth.thrust_n``."""
    truth: GroundTruth | None
    """Ground truth at ``t`` (None from ``Simulator.step(..., truth=False)``)."""


@dataclass
class PeriodSamples:
    """The samples of S consecutive physics steps as arrays (:meth:`Simulator.step_period_block`);
    :meth:`output` builds the :class:`SimOutput` of one step from them."""

    t: list
    """Time of each step (s), S floats."""
    readings: np.ndarray
    """(S, 12) the sensor readings with noise and tare: specific force, angular rate (IMU, F_B),
    force, torque (F/T, F_E), whether or not the sensor samples at the step."""
    imu_steps: list
    """The steps at which the IMU samples (indices into ``t``)."""
    ft_steps: list
    """The steps at which the F/T sensor samples."""
    mocap: list
    """(step, MocapSample) of each motion-capture delivery, in time order."""
    rotor_speed_hz: np.ndarray
    """(S, n) rotor speeds of each step (Hz)."""
    truth: GroundTruth | None
    """Ground truth of the last step."""

    def output(self, j: int) -> SimOutput:
        """The :class:`SimOutput` of step ``j`` (its arrays are views of ``readings``)."""
        t, y = self.t[j], self.readings[j]
        imu = ImuSample(t, y[0:3], y[3:6]) if j in self.imu_steps else None
        ft = FtSample(t, y[6:9], y[9:12]) if j in self.ft_steps else None
        mocap = next((m for i, m in self.mocap if i == j), None)
        return SimOutput(t, imu, mocap, ft, self.rotor_speed_hz[j], self.truth if j == len(self.t) - 1 else None)


CONTACT_THRESHOLD_N = 0.05
"""Normal force above which the tip counts as in contact (N)."""


def period_steps(rate_hz: float, dt: float) -> int:
    """Sensor period in simulation steps (>= 1): round(1 / (rate dt))."""
    return max(1, int(round(1.0 / (rate_hz * dt))))


def small_rotation_quat(rotvec) -> np.ndarray:
    """Quaternion [w, x, y, z] of the rotation vector ``rotvec`` (rad)."""
    x, y, z = float(rotvec[0]), float(rotvec[1]), float(rotvec[2])
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        return np.array([1.0, 0.5 * x, 0.5 * y, 0.5 * z])
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * x, s * y, s * z])


def quat_mul(p, q) -> np.ndarray:
    """Hamilton product p q of [w, x, y, z] quaternions."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


class MocapModel:
    """100 Hz (configurable) pose capture with noise and a constant latency.

    A pose captured at ``t_capture`` is delivered by the first step whose time is
    >= t_capture + latency (up to a 1e-9 s tolerance).  Noise: position N(0, sigma_p^2) per axis,
    attitude q_noisy = q ⊗ exp(delta / 2), delta ~ N(0, sigma_a^2) per body axis.
    """

    def __init__(self, sensors: SensorParams, dt: float) -> None:
        self.period = period_steps(sensors.mocap.rate_hz, dt)
        self.latency_s = sensors.mocap.latency_s
        self._sp = sensors.mocap.position_noise_m
        self._sa = math.radians(sensors.mocap.attitude_noise_deg)
        self._queue: deque[tuple[float, np.ndarray, np.ndarray]] = deque()

    def reset(self) -> None:
        self._queue.clear()

    @property
    def noise_std(self) -> tuple[float, float]:
        """(position noise (m), attitude noise (rad)) standard deviations."""
        return self._sp, self._sa

    def noisy_pose(self, p_world_body: np.ndarray, q_world_body: np.ndarray,
                   noise6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The captured pose with its noise (new arrays); ``noise6`` holds 6 standard normals."""
        p = p_world_body + self._sp * noise6[:3]
        q = q_world_body
        if self._sa > 0.0:
            q = quat_mul(q, small_rotation_quat(self._sa * noise6[3:]))
            q /= math.sqrt(float(q @ q))
            if q[0] < 0.0:
                q = -q
        else:
            q = q.copy()
        return p, q

    def capture(self, t: float, p_world_body: np.ndarray, q_world_body: np.ndarray, noise6: np.ndarray) -> None:
        """Store a pose captured at ``t``; ``noise6`` holds 6 standard normals."""
        self._queue.append((t, *self.noisy_pose(p_world_body, q_world_body, noise6)))

    def run_steps(self, ts: list, captures: list, poses: list | None) -> list:
        """The steps at the times ``ts`` in order: at each, the capture of ``captures`` ((step,
        p, q), increasing steps) scheduled there with its 6 normals of ``poses`` (None: the
        poses carry their noise already, :meth:`noisy_pose`'s values), then :meth:`deliver`; the
        (step, MocapSample) of the deliveries."""
        out, c = [], 0
        for j, t in enumerate(ts):
            if c < len(captures) and captures[c][0] == j:
                if poses is None:
                    self._queue.append((t, captures[c][1], captures[c][2]))
                else:
                    self.capture(t, captures[c][1], captures[c][2], poses[c])
                c += 1
            delivered = self.deliver(t)
            if delivered is not None:
                out.append((j, delivered))
        return out

    def deliver(self, t: float) -> MocapSample | None:
        """The newest sample due at ``t`` (older due ones are dropped; at most one is due per step)."""
        out = None
        q = self._queue
        while q and q[0][0] + self.latency_s <= t + 1e-9:
            tc, p, qq = q.popleft()
            out = MocapSample(tc, t, p, qq)
        return out


class FtModel:
    """Raw MuJoCo force/torque sensor -> tared external wrench on the tip in F_E.

    MuJoCo's ``force``/``torque`` sensors report the wrench the parent exerts on the tip body
    (in the site frame): in level static hover that is +m_tip g along z_E (it carries the tip), and
    a push against the +y wall reads +N along y_E.  A real sensor reports the external wrench after
    a tare, so here

        force_ee = bias_f - raw_f,   torque_ee = bias_t - raw_t,

    with the bias the raw reading in level, static hover without contact (the tare).  The tare is
    exact at level attitude; at a tilt theta a residual of m_tip g (1 - cos theta) along z_E (and
    m_tip g sin theta across it) remains, plus m_tip a of the tip's own acceleration -- as on the
    real sensor.
    """

    def __init__(self, sensors: SensorParams, dt: float, bias_force: np.ndarray, bias_torque: np.ndarray) -> None:
        self.period = period_steps(sensors.ft.rate_hz, dt)
        self.bias_force = np.array(bias_force, dtype=float)
        self.bias_torque = np.array(bias_torque, dtype=float)
        self._sf = sensors.ft.force_noise_n
        self._st = sensors.ft.torque_noise_nm

    def sample(self, t: float, raw_force: np.ndarray, raw_torque: np.ndarray, noise6: np.ndarray) -> FtSample:
        """One sample from the raw reading and 6 standard normals (the simulator uses the same
        arithmetic in a single vector pass with the IMU)."""
        return FtSample(t, self.bias_force - raw_force + self._sf * noise6[:3],
                        self.bias_torque - raw_torque + self._st * noise6[3:])


class ImuModel:
    """Accelerometer and gyro at the CoM with white noise."""

    def __init__(self, sensors: SensorParams, dt: float) -> None:
        self.period = period_steps(sensors.imu.rate_hz, dt)
        self._sa = sensors.imu.accel_noise_mps2
        self._sg = sensors.imu.gyro_noise_radps

    def sample(self, t: float, accel: np.ndarray, gyro: np.ndarray, noise6: np.ndarray) -> ImuSample:
        """One sample from the raw readings and 6 standard normals."""
        return ImuSample(t, accel + self._sa * noise6[:3], gyro + self._sg * noise6[3:])
