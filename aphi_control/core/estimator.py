"""Error-state Kalman filter fusing a 1 kHz IMU with 100 Hz (possibly delayed) motion capture.

The core of the ``pom`` node (pom-genom3).  Pure numpy, no rclpy.  In: IMU samples
(:meth:`Eskf.predict`: specific force in F_B, m/s^2; angular rate in F_B, rad/s) and motion-capture
poses stamped with their capture time (:meth:`Eskf.update_mocap`: position in F_W, m; attitude
[w, x, y, z]).  Out: :meth:`Eskf.state`, an :class:`EstimatorState` at the latest IMU time.

Nominal state: ``p_world_body`` (m, F_W), ``v_world_body`` (m/s, F_W), ``q_world_body``
([w, x, y, z]), accelerometer bias ``ba`` (m/s^2, F_B) and gyro bias ``bg`` (rad/s, F_B).
Error state (15): ``[dp, dv, dtheta, dba, dbg]`` with a *global* attitude error,
``R_true = Exp(dtheta) R_world_body``, so ``dtheta`` and the attitude covariance are in F_W.

Timing.  A capture newer than the latest IMU sample is applied at the latest IMU time; an older
one at the stored state of its time, re-integrating the later IMU samples; one older than the
last applied capture or than ``history_length_s`` is rejected as stale.

Validity (``EstimatorState.valid``): initialised, all finite, motion capture not older than
``max_mocap_age_s`` and every position standard deviation below ``max_position_std_m``.

The error dynamics, the integration of a sample, how the filter is made fast and the
measurements behind the validity defaults: docs/ESTIMATOR.md.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from aphi_base.cbuild import data_address
from aphi_base.config_reader import load_config
from aphi_base.errors import SensorDataError, sample_values
from aphi_base.schema import section_values
from aphi_control.core import eskf_kernel, rate_kernel
from aphi_control.core.eskf_covariance import ACCEPTED, GATED, UNDECIDED, QQ_TO_R as _QQ_TO_R, gain_numpy
from aphi_control.core.eskf_covariance import propagate_numpy, qconj as _qconj, qexp as _qexp  # noqa: F401
from aphi_control.core.eskf_covariance import qlog as _qlog  # noqa: F401
from aphi_control.core.eskf_covariance import qmul as _qmul, qmul_unit as _qmul_unit, rewrite_numpy  # noqa: F401

NODE_NAME = "pom"
SECTION = "estimator"

# Columns of the history buffer (one row per accepted IMU sample; row 0 after a reset holds the
# initial state).  p, v, q are the nominal state *after* the sample.
_T, _DT = 0, 1
_F = slice(2, 5)  # specific force, F_B (m/s^2)
_W = slice(5, 8)  # angular rate, F_B (rad/s)
_P = slice(8, 11)
_V = slice(11, 14)
_Q = slice(14, 18)
_A = slice(18, 21)  # mean specific force in F_W over the step, bias removed (m/s^2)
_RB = slice(21, 30)  # mean rotation over the step, row-major (used for the bias Jacobians)
_ONE = 30  # constant 1 (sums of the chunk weights come out of the same matrix product)
_NCOL = 31




# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class EstimatorParams:
    """Noise model, gating and validity bounds of the error-state Kalman filter."""

    imu_rate_hz: float
    """Nominal IMU sample rate (Hz); sizes the history buffer and converts the noise below."""
    accel_noise_mps2: float
    """Specific-force white noise, standard deviation per sample at ``imu_rate_hz`` (m/s^2)."""
    gyro_noise_radps: float
    """Angular-rate white noise, standard deviation per sample at ``imu_rate_hz`` (rad/s)."""
    accel_bias_walk: float
    """Accelerometer bias random walk (m/s^2 per sqrt(s), i.e. m/s^3/sqrt(Hz))."""
    gyro_bias_walk: float
    """Gyro bias random walk (rad/s per sqrt(s), i.e. rad/s^2/sqrt(Hz))."""
    mocap_position_noise_m: float
    """Motion-capture position noise, standard deviation per axis (m)."""
    mocap_attitude_noise_deg: float
    """Motion-capture attitude noise, standard deviation per axis of a small rotation (deg)."""
    initial_position_std_m: float
    """Initial position standard deviation per axis (m)."""
    initial_velocity_std_mps: float
    """Initial velocity standard deviation per axis (m/s)."""
    initial_attitude_std_deg: float
    """Initial attitude standard deviation per axis (deg)."""
    initial_accel_bias_std_mps2: float
    """Initial accelerometer-bias standard deviation per axis (m/s^2)."""
    initial_gyro_bias_std_radps: float
    """Initial gyro-bias standard deviation per axis (rad/s)."""
    history_length_s: float
    """Length of the stored state/IMU history; older motion capture is rejected as stale (s)."""
    covariance_step_s: float
    """Longest chunk over which the covariance is propagated with one transition matrix (s)."""
    gate_chi2: float
    """Mahalanobis gate on the 6-dof innovation (chi-square value; 22.458 = 0.999 quantile)."""
    gate_reset_count: int
    """Consecutive gated samples after which the filter re-initialises on motion capture (0: never)."""
    max_mocap_age_s: float
    """The estimate is flagged invalid when the last accepted motion capture is older than this (s)."""
    max_position_std_m: float
    """The estimate is flagged invalid when a position standard deviation exceeds this (m)."""
    max_specific_force_mps2: float
    """IMU samples with a larger specific-force norm are rejected as absurd (m/s^2)."""
    max_angular_rate_radps: float
    """IMU samples with a larger angular-rate norm are rejected as absurd (rad/s)."""
    gravity_mps2: float
    """Gravitational acceleration g along -z_W (m/s^2); keep equal to ``robot.gravity``."""
    source: str = field(default="<dict>", compare=False)
    """File the parameters were read from (for error messages)."""

    @property
    def accel_noise_density(self) -> float:
        """Specific-force noise density (m/s^2/sqrt(Hz)) = per-sample std * sqrt(1 / rate)."""
        return self.accel_noise_mps2 / math.sqrt(self.imu_rate_hz)

    @property
    def gyro_noise_density(self) -> float:
        """Angular-rate noise density (rad/s/sqrt(Hz))."""
        return self.gyro_noise_radps / math.sqrt(self.imu_rate_hz)


def estimator_params_from(params: Mapping, source: str = "<dict>") -> EstimatorParams:
    """Build :class:`EstimatorParams` from a ``ros__parameters`` mapping holding ``estimator``
    (types, bounds and rules: config/schema/estimator.yaml)."""
    v = section_values(params, SECTION, source)
    return EstimatorParams(**{field: v[f"{SECTION}.{key}"] for field, key in _FIELD_KEYS.items()}, source=source)


_FIELD_KEYS = {  # EstimatorParams field -> its parameter under estimator.
    "imu_rate_hz": "imu_rate", "accel_noise_mps2": "accel_noise", "gyro_noise_radps": "gyro_noise",
    "accel_bias_walk": "accel_bias_walk", "gyro_bias_walk": "gyro_bias_walk",
    "mocap_position_noise_m": "mocap_position_noise", "mocap_attitude_noise_deg": "mocap_attitude_noise_deg",
    "initial_position_std_m": "initial_position_std", "initial_velocity_std_mps": "initial_velocity_std",
    "initial_attitude_std_deg": "initial_attitude_std_deg", "initial_accel_bias_std_mps2": "initial_accel_bias_std",
    "initial_gyro_bias_std_radps": "initial_gyro_bias_std", "history_length_s": "history_length",
    "covariance_step_s": "covariance_step", "gate_chi2": "gate_chi2", "gate_reset_count": "gate_reset_count",
    "max_mocap_age_s": "max_mocap_age", "max_position_std_m": "max_position_std",
    "max_specific_force_mps2": "max_specific_force", "max_angular_rate_radps": "max_angular_rate",
    "gravity_mps2": "gravity",
}


def load_estimator_params(path: str | os.PathLike | None = None) -> EstimatorParams:
    """Load the ``pom`` section of ``config/estimator.yaml`` (or ``path``); ConfigError on bad values."""
    return load_config(estimator_params_from, "estimator.yaml", path, NODE_NAME)


# --------------------------------------------------------------------------- state


@dataclass(frozen=True)
class EstimatorState:
    """One estimate.  Arrays are fresh copies; covariances of the error state (F_W attitude error)."""

    t: float
    """Time of the estimate: the latest accepted IMU sample (s)."""
    p_world_body: np.ndarray
    """Body (CoM) position in F_W (m), (3,)."""
    q_world_body: np.ndarray
    """Attitude quaternion [w, x, y, z] (w >= 0), F_B -> F_W, (4,)."""
    v_world_body: np.ndarray
    """Body velocity in F_W (m/s), (3,)."""
    omega_body: np.ndarray
    """Angular velocity in F_B: latest gyro sample minus the bias estimate (rad/s), (3,)."""
    accel_world: np.ndarray
    """Linear acceleration in F_W, gravity removed, from the latest IMU sample (m/s^2), (3,)."""
    accel_bias: np.ndarray
    """Accelerometer bias estimate in F_B (m/s^2), (3,)."""
    gyro_bias: np.ndarray
    """Gyro bias estimate in F_B (rad/s), (3,)."""
    position_cov: np.ndarray
    """Position covariance in F_W (m^2), (3, 3)."""
    velocity_cov: np.ndarray
    """Velocity covariance in F_W (m^2/s^2), (3, 3)."""
    attitude_cov: np.ndarray
    """Covariance of the small attitude error about the F_W axes (rad^2), (3, 3)."""
    covariance: np.ndarray
    """Full error-state covariance [dp, dv, dtheta, dba, dbg], (15, 15)."""
    valid: bool
    """Initialised, motion capture recent enough and position uncertainty within bounds."""
    mocap_age_s: float
    """``t`` minus the capture time of the last accepted motion capture (s); inf if none."""
    imu_rejected: int
    """IMU samples dropped: non-finite, absurd magnitude or non-increasing time."""
    mocap_rejected_nonfinite: int
    """Motion-capture samples dropped as non-finite (or a zero quaternion)."""
    mocap_rejected_gate: int
    """Motion-capture samples dropped by the Mahalanobis gate."""
    mocap_rejected_stale: int
    """Motion-capture samples dropped as older than the history or the last applied update."""
    mocap_accepted: int
    """Motion-capture samples fused."""
    reinitializations: int
    """Resets on motion capture after ``gate_reset_count`` consecutive gated samples."""


# --------------------------------------------------------------------------- filter


def _quat_to_tuple9(w, x, y, z):
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )


class Eskf(rate_kernel.PointerCache):
    """Error-state Kalman filter: IMU propagation, delayed motion-capture updates, validity.

    ``predict`` at the IMU rate, ``update_mocap`` at the motion-capture rate (any latency up to
    ``history_length_s``), ``state()`` whenever an estimate is needed (it does not change the
    filter).  Before :meth:`initialize` the first motion-capture sample initialises the filter.
    """

    _POINTERS = {"_h_ptr": "_h", "_kvar_ptr": "_kvar", "_kwb_ptr": "_kwb", "_kfb_ptr": "_kfb",  # the C kernels' arrays
                 "_kbias_ptr": "_kbias"}
    _CTYPES = {"_h_cp": "_h", "_kst_cp": "_kst", "_kpar_cp": "_kpar"}
    _DERIVED = ("_var_P", "_var_P_addr", "_ek", "_o_arr", "_o_addr", "_position_within")
    """The last snapshot the position-variance kernel read, its address; the covariance kernel; the
    tip offset :meth:`feedback_input` read last, its address."""

    def _cache_pointers(self) -> None:
        super()._cache_pointers()
        self._var_P = self._var_P_addr = self._o_arr = self._o_addr = None
        self._ek = eskf_kernel.enabled_kernel()
        self._position_within = None  # rate_kernel's aphi_eskf_position_within, found at the first use

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        pr = params
        self._g = pr.gravity_mps2
        self._max_f2 = pr.max_specific_force_mps2 ** 2
        self._max_w2 = pr.max_angular_rate_radps ** 2
        dt_nom = 1.0 / pr.imu_rate_hz
        self._cov_rows = max(1, int(round(pr.covariance_step_s / dt_nom)))
        self._hist_rows = int(math.ceil(pr.history_length_s * pr.imu_rate_hz * 1.5)) + 2 * self._cov_rows + 4
        self._h = np.zeros((2 * self._hist_rows, _NCOL))
        self._kst, self._kbuf = np.zeros(29), rate_kernel.SampleBuffer()  # predict_block's state and samples
        self._k_state = None  # the state objects the kernel left in _kst (_kernel_state)
        self._kvar = np.zeros(6)  # feedback()'s position variances and their absolute sums
        self._kwb, self._kfb = np.zeros(6), np.zeros(25)  # feedback_input's w_last and bg, its output
        self._krw = (np.zeros(10), np.zeros(6), np.zeros(9))  # the re-integration kernel's p v q, biases, last R
        self._kbias = np.zeros(6)  # update_latest's ba, bg
        self._kpar = np.array([0.0, 0.0, 0.0, 0.0, self._g, self._max_f2, self._max_w2])  # predict_block's scalars
        self._cache_pointers()
        rate_kernel.preload()
        # Noise: per-sample variances (a sample held for dt carries sigma^2 dt^2 of velocity noise).
        self._var_a = pr.accel_noise_mps2 ** 2
        self._var_g = pr.gyro_noise_radps ** 2
        self._var_ba = pr.accel_bias_walk ** 2
        self._var_bg = pr.gyro_bias_walk ** 2
        sp, sa = pr.mocap_position_noise_m, math.radians(pr.mocap_attitude_noise_deg)
        self._R_meas = np.diag([sp * sp] * 3 + [sa * sa] * 3)
        self._P0 = np.diag(np.repeat(np.array([
            pr.initial_position_std_m, pr.initial_velocity_std_mps, math.radians(pr.initial_attitude_std_deg),
            pr.initial_accel_bias_std_mps2, pr.initial_gyro_bias_std_radps]) ** 2, 3))
        self._epar = np.array([self._var_a, self._var_g, self._var_ba, self._var_bg])  # the covariance kernel's
        self._initialized = False
        self.imu_rejected = 0
        self.mocap_rejected_nonfinite = 0
        self.mocap_rejected_gate = 0
        self.mocap_rejected_stale = 0
        self.mocap_accepted = 0
        self.reinitializations = 0
        self._gate_run = 0
        self._t_mocap = -math.inf

    # ------------------------------------------------------------------ setup

    @property
    def initialized(self) -> bool:
        """Whether a state exists (after :meth:`initialize` or the first motion capture)."""
        return self._initialized

    def initialize(self, t: float, p_world_body, q_world_body, v_world_body=None) -> None:
        """Start (or restart) at time ``t`` (s) from a pose in F_W; biases zero, initial covariance.

        Raises SensorDataError on a non-finite or malformed pose.
        """
        p = np.asarray(p_world_body, dtype=float).reshape(-1)
        q = np.asarray(q_world_body, dtype=float).reshape(-1)
        v = np.zeros(3) if v_world_body is None else np.asarray(v_world_body, dtype=float).reshape(-1)
        if p.shape != (3,) or v.shape != (3,) or q.shape != (4,):
            raise SensorDataError("initialize: expected p (3,), q (4,) and v (3,)")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and math.isfinite(t)):
            raise SensorDataError("initialize: non-finite time or pose")
        nq = float(np.linalg.norm(q))
        if nq < 1e-6:
            raise SensorDataError("initialize: zero quaternion")
        q = q / nq
        self._base = 0
        self._m = 0
        row = self._h[0]
        row[:] = 0.0
        row[_T] = t
        row[_P], row[_V], row[_Q] = p, v, q
        R = _quat_to_tuple9(*q.tolist())
        row[_RB] = R
        row[_ONE] = 1.0
        self._R = R
        self._t = float(t)
        self._p = p.tolist()
        self._v = v.tolist()
        self._q = q.tolist()
        self._ba = [0.0, 0.0, 0.0]
        self._bg = [0.0, 0.0, 0.0]
        self._w_last = [0.0, 0.0, 0.0]
        self._snaps = [(0, self._P0.copy())]
        self._cache = None
        self._gate_run = 0
        self._t_mocap = -math.inf
        self._initialized = True

    # ------------------------------------------------------------------ IMU

    def predict(self, t: float, specific_force_body, angular_rate_body) -> bool:
        """Propagate with one IMU sample at time ``t`` (s).

        ``specific_force_body`` = R^T (a - g) in F_B (m/s^2; +g on z_B in level hover),
        ``angular_rate_body`` in F_B (rad/s).  Returns False (and counts it) for a non-finite or
        absurd sample or a time not after the previous one; False without counting before
        initialisation.  Raises SensorDataError if a vector does not have 3 entries.
        """
        fx, fy, fz = sample_values("specific_force_body", specific_force_body, 3)
        wx, wy, wz = sample_values("angular_rate_body", angular_rate_body, 3)
        if not self._initialized:
            return False
        t = float(t)
        # NaN fails every comparison, inf fails the bound: one test each rejects both.
        if not (t > self._t
                and fx * fx + fy * fy + fz * fz <= self._max_f2
                and wx * wx + wy * wy + wz * wz <= self._max_w2):
            self.imu_rejected += 1
            self._cache = None
            return False
        dt = t - self._t
        self._w_last = [wx, wy, wz]
        bg = self._bg
        ba = self._ba
        # attitude: q <- q (x) Exp((w - bg) dt)
        ax, ay, az = (wx - bg[0]) * dt, (wy - bg[1]) * dt, (wz - bg[2]) * dt
        th2 = ax * ax + ay * ay + az * az
        if th2 > 1e-12:
            th = math.sqrt(th2)
            s = math.sin(0.5 * th) / th
            c = math.cos(0.5 * th)
        else:
            s = 0.5 - th2 / 48.0
            c = 1.0 - th2 / 8.0
        bx, by, bz = s * ax, s * ay, s * az
        nw, nx, ny, nz = _qmul_unit(self._q, (c, bx, by, bz))
        R1 = _quat_to_tuple9(nw, nx, ny, nz)
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._R
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = R1
        r00, r01, r02 = 0.5 * (a00 + b00), 0.5 * (a01 + b01), 0.5 * (a02 + b02)
        r10, r11, r12 = 0.5 * (a10 + b10), 0.5 * (a11 + b11), 0.5 * (a12 + b12)
        r20, r21, r22 = 0.5 * (a20 + b20), 0.5 * (a21 + b21), 0.5 * (a22 + b22)
        ux, uy, uz = fx - ba[0], fy - ba[1], fz - ba[2]
        sx = r00 * ux + r01 * uy + r02 * uz
        sy = r10 * ux + r11 * uy + r12 * uz
        sz = r20 * ux + r21 * uy + r22 * uz
        gz = sz - self._g
        p, v = self._p, self._v
        h2 = 0.5 * dt * dt
        px, py, pz = p[0] + v[0] * dt + sx * h2, p[1] + v[1] * dt + sy * h2, p[2] + v[2] * dt + gz * h2
        vx, vy, vz = v[0] + sx * dt, v[1] + sy * dt, v[2] + gz * dt
        self._p = [px, py, pz]
        self._v = [vx, vy, vz]
        self._q = [nw, nx, ny, nz]
        self._R = R1
        self._t = t
        m = self._m + 1
        i = m - self._base
        if i >= self._h.shape[0]:
            self._compact()
            i = m - self._base
        self._h[i] = (t, dt, fx, fy, fz, wx, wy, wz, px, py, pz, vx, vy, vz, nw, nx, ny, nz, sx, sy, sz,
                      r00, r01, r02, r10, r11, r12, r20, r21, r22, 1.0)
        self._m = m
        self._cache = None
        snap_idx, snap_P = self._snaps[-1]
        if m - snap_idx >= self._cov_rows:
            self._push_snapshot(m, self._propagate(snap_P, snap_idx, m))
        return True

    def predict_block(self, t, specific_force_body, angular_rate_body) -> None:
        """:meth:`predict` for each of S samples in time order: ``t`` (S,) s, the specific forces
        and angular rates (S, 3), float arrays.  The same state and counters as S calls; the
        accepted samples between covariance snapshots go through the C kernel in one call
        (:mod:`aphi_control.core.rate_kernel`), every other sample through :meth:`predict`."""
        S = len(t)
        if not (self._initialized and rate_kernel.enabled()):
            for s in range(S):
                self.predict(t[s], specific_force_body[s], angular_rate_body[s])
            return
        buf = self._kbuf
        rows = buf.fill(t, specific_force_body, angular_rate_body)
        st = self._kernel_state()
        kernel = rate_kernel.load().aphi_eskf_predict
        par = self._kpar
        s = 0
        while s < S:
            snap_idx, snap_P = self._snaps[-1]
            par[0:4] = (self._m + 1 - self._base, self._h.shape[0], max(1, self._cov_rows - (self._m - snap_idx)), S - s)
            n = kernel(self._kst_cp, self._h_cp, buf.row_ptrs[s], self._kpar_cp)
            if n:
                s += n
                self._m += n
                self._from_kernel_state(st)
                if self._m - snap_idx >= self._cov_rows:
                    self._push_snapshot(self._m, self._propagate(snap_P, snap_idx, self._m))
            else:  # rejected, or the buffer is full: the Python path counts / compacts
                self.predict(rows[s, 0], rows[s, 1:4], rows[s, 4:7])
                s += 1
                st = self._kernel_state()

    def _kernel_state(self) -> np.ndarray:
        """The nominal state in the kernel's layout (29): t, p, v, q, R, ba, bg, w_last (written
        unless it holds them already: the objects the kernel's last run left, every Python change
        assigns new ones)."""
        st = self._kst
        kept = self._k_state
        if kept is None or kept[0] != self._t or kept[1] is not self._p or kept[2] is not self._v \
                or kept[3] is not self._q or kept[4] is not self._R or kept[5] is not self._ba \
                or kept[6] is not self._bg or kept[7] is not self._w_last:
            st[:] = [self._t, *self._p, *self._v, *self._q, *self._R, *self._ba, *self._bg, *self._w_last]
        return st

    def _from_kernel_state(self, st: np.ndarray) -> None:
        x = st.tolist()
        self._t = x[0]
        self._p, self._v, self._q, self._R, self._w_last = x[1:4], x[4:7], x[7:11], tuple(x[11:20]), x[26:29]
        self._k_state = (self._t, self._p, self._v, self._q, self._R, self._ba, self._bg, self._w_last)
        self._cache = None

    # ------------------------------------------------------------------ motion capture

    def update_mocap(self, t_capture: float, p_world_body, q_world_body) -> bool:
        """Fuse one motion-capture pose captured at ``t_capture`` (s): position in F_W (m), attitude
        [w, x, y, z] (either sign).

        A capture older than the latest IMU sample is applied at the stored state of that time and
        the later IMU samples are re-integrated; one newer than the latest IMU sample is applied
        now.  Returns False (and counts it) if rejected: non-finite, stale (before the history or
        the last applied update) or gated.  Raises SensorDataError on a wrong shape.
        """
        self._cache = None  # counters change whatever happens
        pose = _finite_pose(t_capture, p_world_body, q_world_body)
        if pose is None:
            self.mocap_rejected_nonfinite += 1
            return False
        t_c, p_m, q_m = pose
        if not self._initialized:
            self.initialize(t_c, p_m, q_m)
            self._t_mocap = t_c
            self.mocap_accepted += 1
            return True

        j = self._row_at(t_c)
        if j is None or j < self._snaps[0][0]:
            self.mocap_rejected_stale += 1
            return False
        if j == self._m and self._ek is not None:
            done = self._update_latest(j, t_c, p_m, q_m)
            if done is not None:
                return done
        P = self._covariance_at(j)
        row = self._h[j - self._base]
        # innovation: position, and the F_W rotation from the estimate to the measurement
        y = np.empty(6)
        y[:3] = p_m - row[_P]
        y[3:] = _qlog(_qmul(q_m.tolist(), _qconj(row[_Q].tolist())))
        code, d2, dx, P_post = self._gain(P, y)
        if self._counted_rejection(code, j, p_m, q_m, t_c):
            return False
        self._apply_correction(j, dx, P_post)
        self._count_acceptance(t_c)
        return True

    def _counted_rejection(self, code: int, j: int, p_m: np.ndarray, q_m: np.ndarray, t_c: float) -> bool:
        """Whether the gain's ``code`` rejects the capture at row ``j``, counted: gated (and after
        ``gate_reset_count`` gated captures in a row the pose re-initialised to it) or non-finite."""
        if code == GATED:
            self.mocap_rejected_gate += 1
            self._gate_run += 1
            if 0 < self.params.gate_reset_count <= self._gate_run:
                self._reinitialize(j, p_m, q_m, t_c)
            return True
        if code != ACCEPTED:
            self.mocap_rejected_nonfinite += 1
            return True
        return False

    def _count_acceptance(self, t_c: float) -> None:
        """A capture taken at ``t_c`` (s) corrected the estimate."""
        self._t_mocap = max(self._t_mocap, t_c)
        self._gate_run = 0
        self.mocap_accepted += 1

    def _update_latest(self, j: int, t_c: float, p_m: np.ndarray, q_m: np.ndarray) -> bool | None:
        """The rest of :meth:`update_mocap` for a capture at the latest row ``j`` in one kernel call
        (:meth:`~aphi_control.core.eskf_kernel.EskfKernel.update_latest`: the covariance, the
        innovation, the gain and the correction, the same values); None (nothing done) when the
        kernel does not decide it (the Python code then runs)."""
        s_idx, s_P = self._snaps[-1]
        if not s_P.flags.c_contiguous:
            return None
        stride, b = self._h.strides[0], self._base
        out, bias = np.empty(241), self._kbias
        bias[0:3], bias[3:6] = self._ba, self._bg
        code = self._ek.update_latest(self._h_ptr + stride * (s_idx + 1 - b), j - s_idx, data_address(s_P),
                                      self._h_ptr + stride * (j - b), data_address(p_m), data_address(q_m),
                                      data_address(self._R_meas), self.params.gate_chi2, data_address(self._epar),
                                      self._kbias_ptr, data_address(out))
        if code == UNDECIDED or code == eskf_kernel.NOT_COVERED:
            return None
        if self._counted_rejection(code, j, p_m, q_m, t_c):
            return False
        row = self._h[j - b]  # p, v, q corrected (the rows after it: none)
        self._ba, self._bg = bias[0:3].tolist(), bias[3:6].tolist()
        self._p, self._v, self._q = row[_P].tolist(), row[_V].tolist(), row[_Q].tolist()
        self._R = _quat_to_tuple9(*self._q)
        self._snaps = [(j, out[16:].reshape(15, 15))]
        self._cache = None
        self._count_acceptance(t_c)
        return True

    def _gain(self, P: np.ndarray, y: np.ndarray) -> tuple:
        """:func:`~aphi_control.core.eskf_covariance.gain_numpy` (in the C kernel when it is loaded and decides it, the same values)."""
        k = self._ek
        if k is not None and P.flags.c_contiguous:
            out = np.empty(241)
            code = k.gain(P, y, self._R_meas, self.params.gate_chi2, out)
            if code == ACCEPTED:
                return code, float(out[0]), out[1:16], out[16:].reshape(15, 15)
            if code != UNDECIDED:
                return code, float(out[0]), None, None
        return gain_numpy(P, y, self._R_meas, self.params.gate_chi2)

    def _covariance_at(self, j: int) -> np.ndarray:
        """The covariance at row ``j``: the newest snapshot at or before it, propagated to ``j``."""
        snaps = self._snaps
        k = len(snaps) - 1
        while snaps[k][0] > j:
            k -= 1
        s_idx, s_P = snaps[k]
        return self._propagate(s_P, s_idx, j) if j > s_idx else s_P

    def _apply_correction(self, j: int, dx: np.ndarray, P_post: np.ndarray) -> None:
        """Add the error-state correction ``dx`` to the state at row ``j`` (attitude error on the
        left, in F_W) and to the biases, then re-integrate from there with ``P_post``."""
        row = self._h[j - self._base]
        p_new = row[_P] + dx[0:3]
        v_new = row[_V] + dx[3:6]
        q_new = _qmul_unit(_qexp(dx[6:9].tolist()), row[_Q].tolist())
        ba, bg = self._ba, self._bg
        dbx, dby, dbz, dgx, dgy, dgz = dx[9:15].tolist()
        self._ba = [ba[0] + dbx, ba[1] + dby, ba[2] + dbz]
        self._bg = [bg[0] + dgx, bg[1] + dgy, bg[2] + dgz]
        self._rewrite_from(j, p_new, v_new, q_new, P_post)

    # ------------------------------------------------------------------ output

    def state(self) -> EstimatorState:
        """The estimate at the latest IMU time (does not change the filter).

        Raises SensorDataError before initialisation.
        """
        if not self._initialized:
            raise SensorDataError("estimator not initialised: no pose yet")
        if self._cache is not None:
            return self._cache
        s_idx, s_P = self._snaps[-1]
        P = self._propagate(s_P, s_idx, self._m) if self._m > s_idx else s_P.copy()
        row = self._h[self._m - self._base]
        q, omega = self._attitude_and_rate(row)
        if self._m > 0:
            accel = row[_A].copy()
            accel[2] -= self._g
        else:
            accel = np.zeros(3)
        age = self._t - self._t_mocap
        valid = self._valid(row, P)
        st = EstimatorState(
            t=self._t,
            p_world_body=row[_P].copy(),
            q_world_body=q,
            v_world_body=row[_V].copy(),
            omega_body=omega,
            accel_world=accel,
            accel_bias=np.array(self._ba),
            gyro_bias=np.array(self._bg),
            position_cov=P[0:3, 0:3].copy(),
            velocity_cov=P[3:6, 3:6].copy(),
            attitude_cov=P[6:9, 6:9].copy(),
            covariance=P,
            valid=valid,
            mocap_age_s=float(age),
            imu_rejected=self.imu_rejected,
            mocap_rejected_nonfinite=self.mocap_rejected_nonfinite,
            mocap_rejected_gate=self.mocap_rejected_gate,
            mocap_rejected_stale=self.mocap_rejected_stale,
            mocap_accepted=self.mocap_accepted,
            reinitializations=self.reinitializations,
        )
        self._cache = st
        return st

    def _valid(self, row: np.ndarray, P: np.ndarray | None = None) -> bool:
        """:attr:`EstimatorState.valid` of the latest history ``row`` with ``P`` the covariance
        propagated to it (None: propagated here): everything finite, motion capture recent
        enough, every position standard deviation within the bound."""
        if P is None:
            s_idx, s_P = self._snaps[-1]
            P = self._propagate(s_P, s_idx, self._m) if self._m > s_idx else s_P
        std_max = math.sqrt(max(P[0, 0], P[1, 1], P[2, 2]))
        finite = math.isfinite(float(row.sum()) + float(P.sum()))
        return finite and self._t - self._t_mocap <= self.params.max_mocap_age_s \
            and std_max <= self.params.max_position_std_m

    def _attitude_and_rate(self, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q_world_body of the history ``row`` in the hemisphere q_w >= 0 (4,) and the
        bias-corrected angular rate omega_body (3,) rad/s of the latest IMU sample."""
        q = row[_Q].copy()
        if q[0] < 0.0:
            q = -q
        return q, np.array([w - b for w, b in zip(self._w_last, self._bg)])

    def feedback(self) -> tuple:
        """(t, p_world_body, v_world_body, q_world_body, omega_body, valid) of :meth:`state`, the
        same values, without building the covariance when its validity test is decided anyway.

        ``valid`` needs only whether the position variances of the covariance propagated to now
        are below ``max_position_std_m ** 2`` (and that it is finite): the C kernel computes them
        with the sum of the absolute values of their terms, and when each one is farther from
        the bound than 1e-9 of that sum (rounding is below 1e-14 of it) the comparison is the
        one :meth:`state` makes; otherwise (and before the kernel may run) :meth:`_valid` decides on
        the covariance propagated to now, as :meth:`state` does (without building the state)."""
        if not self._initialized:
            raise SensorDataError("estimator not initialised: no pose yet")
        m = self._m
        row = self._h[m - self._base]
        q, omega = self._attitude_and_rate(row)
        return self._t, row[_P].copy(), row[_V].copy(), q, omega, self._feedback_valid(row)

    def _feedback_valid(self, row: np.ndarray) -> bool:
        """:meth:`feedback`'s ``valid`` of the latest history ``row``."""
        within = self._position_std_within()
        if within is None:
            return self._cache.valid if self._cache is not None else self._valid(row)
        return within and self._t - self._t_mocap <= self.params.max_mocap_age_s

    def feedback_input(self, o_body_ee: np.ndarray) -> tuple | None:
        """:meth:`feedback` converted as ``state.controller_input_with_attitude`` does it, in one
        call of the covariance kernel (:meth:`~aphi_control.core.eskf_kernel.EskfKernel.feedback_input`):
        (t, out (25,) = R_world_body (9, row-major), p_world_ee, v_world_ee, eta, the unit q (4),
        omega_body (3), valid), the same values; ``o_body_ee`` (3,) float64 contiguous, the tip
        offset in F_B (m).  None without the kernel, before initialisation or for a non-finite
        state (the caller then converts :meth:`feedback`'s values)."""
        k = self._ek
        if k is None or not self._initialized:
            return None
        if o_body_ee is not self._o_arr:
            self._o_arr, self._o_addr = o_body_ee, rate_kernel.address(o_body_ee)
        self._kwb[:] = (*self._w_last, *self._bg)
        m = self._m
        if not k.feedback_input(self._h_ptr + self._h.strides[0] * (m - self._base), self._kwb_ptr, self._o_addr,
                                self._kfb_ptr):
            return None
        return self._t, self._kfb.copy(), self._feedback_valid(self._h[m - self._base])

    def _position_std_within(self) -> bool | None:
        """Whether the position standard deviations of the covariance at the latest row are all
        within ``max_position_std_m`` with everything finite, when the kernel decides it for
        sure; None otherwise."""
        s_idx, s_P = self._snaps[-1]
        n = self._m - s_idx
        if n <= 0 or not rate_kernel.enabled() or not s_P.flags.c_contiguous:
            return None
        if s_P is not self._var_P:  # the snapshot's address, looked up once per snapshot
            self._var_P, self._var_P_addr = s_P, rate_kernel.address(s_P)
        if self._position_within is None:
            self._position_within = rate_kernel.load().aphi_eskf_position_within
        code = self._position_within(self._h_ptr + self._h.strides[0] * (s_idx + 1 - self._base), n, self._var_P_addr,
                                     self._var_a, self.params.max_position_std_m ** 2, self._kvar_ptr)
        return None if code < 0 else code == 1

    # ------------------------------------------------------------------ internals

    def _row_at(self, t_c: float) -> int | None:
        """Global index of the stored state nearest to ``t_c`` (the latest if ``t_c`` is newer)."""
        if t_c >= self._t:
            return self._m
        if t_c < self._t - self.params.history_length_s:
            return None
        lo = self._base
        times = self._h[: self._m - lo + 1, _T]
        i = int(np.searchsorted(times, t_c, side="right")) - 1
        if i < 0:
            return None
        if i + 1 < times.shape[0] and times[i + 1] - t_c < t_c - times[i]:
            i += 1
        return i + lo

    def _propagate(self, P: np.ndarray, g0: int, g1: int) -> np.ndarray:
        """Covariance at row ``g1`` from ``P`` at row ``g0`` over the stored samples between
        (:func:`~aphi_control.core.eskf_covariance.propagate_numpy`; in the C kernel when it is loaded, the same values)."""
        H = self._h[g0 + 1 - self._base: g1 + 1 - self._base]
        k = self._ek
        if k is not None and P.flags.c_contiguous:
            Pn = k.propagate(H, P, self._epar)
            if Pn is not None:
                return Pn
        return propagate_numpy(H, P, self._var_a, self._var_g, self._var_ba, self._var_bg)

    def _push_snapshot(self, g: int, P: np.ndarray) -> None:
        snaps = self._snaps
        snaps.append((g, P))
        # keep the newest snapshot at or before the history horizon, drop older ones
        horizon = self._m - int(self.params.history_length_s * self.params.imu_rate_hz) - 1
        while len(snaps) > 2 and snaps[1][0] <= horizon:
            snaps.pop(0)

    def _compact(self) -> None:
        """Move the newest rows to the front of the buffer (amortised, once per buffer length)."""
        keep = self._hist_rows
        n = self._m - self._base + 1
        new_base = self._m + 1 - keep
        if self._snaps[0][0] < new_base:
            # Unreachable by construction (the buffer outlasts the history plus one chunk); kept so
            # that a snapshot never refers to a dropped row.
            g, P = self._snaps[-1]
            self._snaps = [(self._m, self._propagate(P, g, self._m) if self._m > g else P)]
        self._h[:keep] = self._h[n - keep: n]
        self._base = new_base

    def _rewrite_from(self, j: int, p, v, q, P_j: np.ndarray) -> None:
        """Set the state at row ``j``, re-integrate the later stored IMU samples, reset snapshots."""
        b = self._base
        h = self._h
        row = h[j - b]
        row[_P], row[_V], row[_Q] = p, v, q
        n = self._m - j
        if n > 0:
            H = h[j + 1 - b: self._m + 1 - b]
            R_last = self._rewrite_rows(H, p, v, q)
            last = H[-1]
            self._p = last[_P].tolist()
            self._v = last[_V].tolist()
            self._q = last[_Q].tolist()
            self._R = R_last
        else:
            self._p = list(map(float, p))
            self._v = list(map(float, v))
            self._q = list(map(float, q))
            self._R = _quat_to_tuple9(*self._q)
        self._snaps = [(j, P_j)]
        self._cache = None

    def _rewrite_rows(self, H: np.ndarray, p, v, q) -> tuple:
        """The re-integration of :meth:`_rewrite_from` (:func:`rewrite_numpy`; in the C kernel when
        it is loaded, the same values): the rows ``H`` in place, the last rotation (9 floats)."""
        k = self._ek
        if k is not None:
            x, bias, R_last = self._krw
            x[0:3], x[3:6], x[6:10] = p, v, q
            bias[0:3], bias[3:6] = self._ba, self._bg
            if k.rewrite(H, x, bias, self._g, _QQ_TO_R, R_last):
                return tuple(R_last.tolist())
        return rewrite_numpy(H, p, v, q, self._ba, self._bg, self._g)

    def _reinitialize(self, j: int, p_m: np.ndarray, q_m: np.ndarray, t_c: float) -> None:
        """Reset the pose at row ``j`` to the measurement with the initial covariance."""
        row = self._h[j - self._base]
        P = self._P0.copy()
        self._rewrite_from(j, p_m, row[_V].copy(), q_m, P)
        self._t_mocap = t_c
        self._gate_run = 0
        self.reinitializations += 1


def _finite_pose(t_capture, p_world_body, q_world_body):
    """(t (s), p (3,), unit q (4,)) of a motion-capture sample, or None if it is non-finite (or a
    zero quaternion).  Raises SensorDataError on a wrong number of entries."""
    p_m = sample_values("p_world_body", p_world_body, 3)
    qv = sample_values("q_world_body", q_world_body, 4)
    try:
        t_c = float(t_capture)
        vals = [float(x) for x in p_m + qv]
    except (TypeError, ValueError):
        return None
    nq = math.sqrt(sum(x * x for x in vals[3:]))
    if not (math.isfinite(t_c) and all(math.isfinite(x) for x in vals) and 1e-6 < nq < 1e150):
        return None
    return t_c, np.array(vals[:3]), np.array(vals[3:]) / nq


# --------------------------------------------------------------------------- quaternions


__all__: Sequence[str] = (
    "EstimatorParams",
    "EstimatorState",
    "Eskf",
    "estimator_params_from",
    "load_estimator_params",
)
