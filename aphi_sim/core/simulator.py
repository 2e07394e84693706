"""The MuJoCo simulator of the FiberThex at the wall (no rclpy): rotor speeds in, sensor samples out.

Time convention.  ``step(cmd)`` holds ``cmd`` over [t, t + dt), advances the physics to t + dt
and returns every sample at the new time t + dt: positions, velocities and contacts of the new
state, and the acceleration-dependent quantities (accelerometer, F/T sensor, contact forces)
evaluated at t + dt with the command still applied (zero-order hold).  Internally: set ctrl,
recompute only the acceleration stage for it (``mj_forwardSkip(mjSTAGE_VEL)``), integrate
(``mj_Euler``), then ``mj_forward`` at t + dt.  So no returned quantity lags the returned time
(after a plain ``mj_step`` qpos/qvel are at t + dt but kinematics, sensors and contacts are not).
``reset()`` returns the samples of t = 0 with the hover command applied.  ``step(..., truth=False)``
leaves the ground truth out of its output (the intermediate physics steps of a control period).

Rotors.  ``step(w)`` takes the actual rotor speeds w (Hz) over the step: the ESC speed loop is
the rotorcraft's (:mod:`aphi_control.core.rotorcraft`, the rotorcraft node in the graph), whose
measured speeds the simulator applies.  A non-finite speed keeps that rotor's previous one
(counted in ``rejected_speeds``); speeds are clipped to [0, w_max] (a stopped or failed rotor
gives no thrust).  The thrust is gamma = c_f w^2 and enters MuJoCo as the motor ctrl.
``step(thrust_n=...)`` sets the thrusts directly (tests), clipped to [gamma_min, gamma_max].
Every rotor-step whose thrust leaves [gamma_min, gamma_max] is counted in ``thrust_violations``.

Sensors (see :mod:`aphi_sim.core.sensors`).  IMU at the CoM and F/T at the tip every step
(their configured rates), motion capture at 100 Hz with noise and latency.  The F/T reading is
the tared external wrench ON the tip in F_E (a push on the +y wall reads about [0, -N, 0]).
Ground truth contact comes from the contacts themselves (a MuJoCo ``contact`` sensor on the
tip-wall pair, net force in F_W; another one counts main-body contacts = ``body_collision``),
never from the F/T sensor.

Randomness: one ``np.random.default_rng(seed)`` feeds all sensor noise, drawn in a fixed order
(every step 12 normals for IMU and F/T, every mocap capture 6 more), so a seed fixes the run.
The normals are drawn from the generator in blocks of :data:`NORMALS_BLOCK` and handed out in
that order (``Generator.standard_normal`` keeps no state between calls: the same numbers as a
draw per period).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from aphi_base.allocation import hover_thrusts
from aphi_base.errors import ConfigError
from aphi_base.params import RobotParams, SensorParams, WorldParams
from aphi_sim.core import mjcf, period_kernel
from aphi_sim.core.plant import DisturbanceParams, Disturbances
from aphi_sim.core.sensors import (CONTACT_THRESHOLD_N, FtModel, GroundTruth, ImuModel, MocapModel, PeriodSamples,
                                   SimOutput)

_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_OBJ_SITE = int(mujoco.mjtObj.mjOBJ_SITE)
_ERR_EXACTLY_ONE = "step() takes exactly one of rotor_speed_hz and thrust_n"
NORMALS_BLOCK = 4096
"""Standard normals drawn from the generator at a time (about 80 control periods of noise)."""


class Simulator:
    """FiberThex + wall in MuJoCo at 1 kHz with the simulated sensors.

    Parameters
    ----------
    robot, world, sensors : RobotParams, WorldParams, SensorParams
        Platform, world (selected wall, contact settings) and sensor models.
    seed : int
        Seed of the one noise generator.
    """

    def __init__(self, robot: RobotParams, world: WorldParams, sensors: SensorParams, seed: int = 0, *,
                 com_offset_m=None, disturbances: DisturbanceParams | None = None) -> None:
        self.robot = robot
        self.world = world
        self.sensors = sensors
        self._model = mjcf.load_model(robot, world, com_offset_m)
        self._data = mujoco.MjData(self._model)
        m = self._model
        self.dt = float(m.opt.timestep)
        self.n_rotors = robot.rotors.count
        self._cf = robot.rotors.thrust_coefficient
        self._tmin = robot.rotors.thrust_min_n
        self._tmax = robot.rotors.thrust_max_n
        self._wmax = robot.rotors.speed_max_hz
        self.hover_thrust_n = hover_thrusts(robot)
        self.hover_speed_hz = np.sqrt(self.hover_thrust_n / self._cf)

        # named indices, resolved once
        self._body = m.body(mjcf.BODY).id
        self._ee_site = m.site("ee").id
        self._sensor_slices = {}
        for name in ("accelerometer", "gyro", "ft_force", "ft_torque", "body_pos", "body_quat",
                     mjcf.CONTACT_SENSOR, mjcf.CRASH_SENSOR):
            s = m.sensor(name)
            self._sensor_slices[name] = slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))
        self._sl_acc = self._sensor_slices["accelerometer"]
        self._sl_gyro = self._sensor_slices["gyro"]
        self._sl_ftf = self._sensor_slices["ft_force"]
        self._sl_ftt = self._sensor_slices["ft_torque"]
        self._key = m.key(mjcf.KEYFRAME).id

        # views into MjData (its arrays never move), resolved once
        d = self._data
        self._v_p_body = d.xpos[self._body]
        self._v_q_body = d.xquat[self._body]
        self._v_vel = d.qvel[0:3]
        self._v_omega = d.qvel[3:6]
        self._v_p_ee = d.site_xpos[self._ee_site]
        self._v_acc = d.sensordata[self._sl_acc]
        self._v_gyro = d.sensordata[self._sl_gyro]
        self._v_ftf = d.sensordata[self._sl_ftf]
        self._v_ftt = d.sensordata[self._sl_ftt]
        self._v_ctrl = d.ctrl
        sc = m.sensor(mjcf.CONTACT_SENSOR)
        self._v_contact_force = d.sensordata[int(sc.adr[0]) + 1:int(sc.adr[0]) + 4]  # after "found"
        self._v_crash = d.sensordata[int(m.sensor(mjcf.CRASH_SENSOR).adr[0]):][:1]

        # preallocated buffers
        self._thrust = self.hover_thrust_n.copy()
        self._speed = self.hover_speed_hz.copy()
        self._vel6 = np.zeros(6)

        # sensor models; F/T tare = raw reading in level static hover without contact
        self._imu = ImuModel(sensors, self.dt)
        self._mocap = MocapModel(sensors, self.dt)
        d0 = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d0, self._key)
        mujoco.mj_forward(m, d0)
        self._ft = FtModel(sensors, self.dt, d0.sensordata[self._sl_ftf], d0.sensordata[self._sl_ftt])
        # the vector form of ImuModel.sample and FtModel.sample (same arithmetic, one pass)
        if not (self._sl_acc.start == 0 and self._sl_gyro.start == 3 and self._sl_ftf.start == 6
                and self._sl_ftt.start == 9):
            raise ConfigError("mjcf", "sensor order", list(self._sensor_slices), "accelerometer, gyro, force, torque first")
        self._v_sd12 = d.sensordata[0:12]
        self._sens_sign = np.r_[np.ones(6), -np.ones(6)]
        self._sens_bias = np.r_[np.zeros(6), self._ft.bias_force, self._ft.bias_torque]
        self._sens_sigma = np.r_[np.full(3, sensors.imu.accel_noise_mps2), np.full(3, sensors.imu.gyro_noise_radps),
                                 np.full(3, sensors.ft.force_noise_n), np.full(3, sensors.ft.torque_noise_nm)]

        self._seed = seed
        self._dist_params = None if disturbances is None or disturbances.empty else disturbances
        """The external forces on the body (None: none, nothing is applied)."""
        self._dist = None
        self._f_dist = np.zeros(3)
        self._R_S = None if world.wall.is_identity else world.wall.R_world_surface
        """R_world_surface of the wall, None when it is I (the contact force needs no rotation)."""
        self._rng = np.random.default_rng(seed)
        self._normals_buf, self._normals_at = np.empty(0), 0
        self._kernel = self._period_kernel(sc) if period_kernel.enabled() else None
        """The C kernel of a period's physics steps (period_kernel; None: the Python loop only)."""
        self.reset(seed)

    def _period_kernel(self, contact_sensor) -> period_kernel.PeriodKernel:
        """The period kernel bound to this simulator's model and data (compiled on first use)."""
        m = self._model
        return period_kernel.PeriodKernel(
            m, self._data, n_rotors=self.n_rotors, mocap_period=self._mocap.period, c_f=self._cf, w_max=self._wmax,
            gamma_min=self._tmin, gamma_max=self._tmax, threshold_n=CONTACT_THRESHOLD_N, body=self._body,
            contact_adr=int(contact_sensor.adr[0]) + 1, crash_adr=int(m.sensor(mjcf.CRASH_SENSOR).adr[0]),
            count_contacts=self._R_S is None, sign=self._sens_sign, bias=self._sens_bias, sigma=self._sens_sigma,
            site=self._ee_site, mocap=self._mocap)

    # ------------------------------------------------------------------ accessors (dm_control style)
    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data (read it, do not step it behind the simulator's back)."""
        return self._data

    @property
    def t(self) -> float:
        """Simulation time (s)."""
        return self._k * self.dt

    def sensor(self, name: str) -> np.ndarray:
        """Raw MuJoCo reading of the named sensor (a copy; no noise, no tare)."""
        return self._data.sensordata[self._sensor_slices[name]].copy()

    @property
    def ft_bias(self) -> tuple[np.ndarray, np.ndarray]:
        """The F/T tare (raw force, raw torque) subtracted from the readings."""
        return self._ft.bias_force.copy(), self._ft.bias_torque.copy()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warning counters that are non-zero, by name."""
        out = {}
        for i, w in enumerate(self._data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out

    @property
    def last_output(self) -> SimOutput:
        """The output of the last ``step()`` (or of ``reset()``)."""
        if self._last is None:  # built on demand after a block (step_period_block)
            self._last = self._last_block.output(len(self._last_block.t) - 1)
        return self._last

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, *, p_world_ee=None, yaw=None) -> SimOutput:
        """Hover at rest at the start pose (or tip at ``p_world_ee``, level, yaw ``yaw`` rad).

        Rotors at the hover speed, ctrl = hover thrusts, t = 0.  ``seed`` re-seeds the noise
        generator; None continues its stream.  Returns the samples at t = 0.
        """
        m, d = self._model, self._data
        if seed is not None:
            self._seed = seed
            self._rng = np.random.default_rng(seed)
            self._normals_buf, self._normals_at = np.empty(0), 0
        mujoco.mj_resetDataKeyframe(m, d, self._key)
        if p_world_ee is not None or yaw is not None:
            p = self.world.start_position_m if p_world_ee is None else p_world_ee
            y = math.radians(self.world.start_yaw_deg) if yaw is None else float(yaw)
            pb, qb = mjcf.start_body_pose(self.robot, p, y)
            d.qpos[0:3] = pb
            d.qpos[3:7] = qb
        self._k = 0
        d.time = 0.0
        self._thrust[:] = self.hover_thrust_n
        self._speed[:] = self.hover_speed_hz
        d.ctrl[:] = self._thrust
        self.thrust_violations = 0
        """Rotor-steps whose thrust (applied, or requested on the bypass) left [gamma_min, gamma_max]."""
        self.rejected_thrust_commands = 0
        """Non-finite elements of ``thrust_n`` replaced by the previous thrust."""
        self.rejected_speeds = 0
        """Non-finite elements of the rotor speeds replaced by the previous speed."""
        self.contact_steps = 0
        self.body_collision_steps = 0
        if self._dist_params is not None:  # restarts with the noise seed: the same run, the same gusts
            self._dist = Disturbances(self._dist_params, self.dt, self._seed)
            self._f_dist = np.zeros(3)
            d.xfrc_applied[self._body, :3] = 0.0
        self._mocap.reset()
        mujoco.mj_forward(m, d)
        captures = [(0, self._v_p_body.copy(), self._v_q_body.copy())] if self._k % self._mocap.period == 0 else []
        truth = self._truth(self._contact())
        self._last = self._samples(0, self._v_sd12[None, :].copy(), self._speed[None, :].copy(), captures,
                                   truth).output(0)
        return self._last

    def step(self, rotor_speed_hz=None, *, thrust_n=None, truth: bool = True) -> SimOutput:
        """Advance one physics step with the rotor speeds (Hz, (n,)) or the thrusts (N, (n,)).

        ``truth=False`` leaves the ground truth out of the output (``truth`` None; the contact and
        body-collision counters still count the step).  The samples, the noise draws and the
        state are the same either way."""
        if (rotor_speed_hz is None) == (thrust_n is None):
            raise ConfigError("Simulator.step", "rotor_speed_hz/thrust_n", None, _ERR_EXACTLY_ONE)
        if thrust_n is None:
            w = np.asarray(rotor_speed_hz, dtype=float)
            if w.shape != (self.n_rotors,):
                raise ConfigError("Simulator.step", "rotor_speed_hz", w.shape, f"shape ({self.n_rotors},)")
            return self._advance(*self._speed_rows(w[None, :]), truth)[0]
        self._apply_thrusts(thrust_n)
        return self._advance(self._thrust[None, :].copy(), self._speed[None, :].copy(), truth)[0]

    def step_period(self, rotor_speed_hz) -> list[SimOutput]:
        """``step(w)`` for each row w of ``rotor_speed_hz`` ((S, n) Hz, in time order), the ground
        truth in the last output only (the in-process loop and the simulator node read the truth
        of a control period's last physics step): the same physics, samples, noise draws and
        counters as S calls of :meth:`step`, the speed and sensor arithmetic of the S steps in
        one vector pass each."""
        w = np.asarray(rotor_speed_hz, dtype=float)
        if w.ndim != 2 or len(w) == 0 or w.shape[1] != self.n_rotors:
            raise ConfigError("Simulator.step_period", "rotor_speed_hz", w.shape, f"shape (S >= 1, {self.n_rotors})")
        return self._advance(*self._speed_rows(w), True)

    def step_period_block(self, rotor_speed_hz) -> PeriodSamples:
        """:meth:`step_period` with the samples as arrays (:class:`PeriodSamples`) instead of one
        :class:`SimOutput` per step: the same physics, samples, noise draws and counters (the
        in-process loop feeds the estimator and the F/T filter whole blocks)."""
        w = np.asarray(rotor_speed_hz, dtype=float)
        if w.ndim != 2 or len(w) == 0 or w.shape[1] != self.n_rotors:
            raise ConfigError("Simulator.step_period", "rotor_speed_hz", w.shape, f"shape (S >= 1, {self.n_rotors})")
        if self._kernel is not None and self._dist is None:
            samples = self._advance_kernel(w)
            if samples is not None:
                return samples
        return self._advance(*self._speed_rows(w), True, block=True)

    def _advance_kernel(self, w: np.ndarray) -> PeriodSamples | None:
        """:meth:`_advance` (block) of finite speeds without disturbances in the C kernel: the
        same MuJoCo calls, speed rows, noise draw, readings and counters.  None (nothing done,
        the noise stream where it was) when a speed is not finite."""
        S, k0, period = len(w), self._k + 1, self._mocap.period
        cap = list(range((-k0) % period, S, period))  # the steps k0 + j with (k0 + j) % period == 0
        n_normals = 12 * S + 6 * len(cap)
        z = self._normals(n_normals)
        out = self._kernel.run(w, self._k, z)
        if out is None:  # the Python path (_speed_rows) draws the same normals again
            self._normals_at -= n_normals
            return None
        th, sp, y, pose, fc, truth = out
        self._k += S
        bad, contacts, collisions = self._kernel.par[period_kernel.PAR_BAD:period_kernel.PAR_COLLISIONS + 1].tolist()
        if bad:
            self.thrust_violations += int(bad)
        self.body_collision_steps += int(collisions)
        if self._R_S is None:
            self.contact_steps += int(contacts)
        else:  # the rotated force through numpy's product, as _contact
            for j in range(S):
                if fc[j, 0]:
                    fn = -float((fc[j, 1:4].copy() @ self._R_S)[1])
                    self.contact_steps += max(fn, 0.0) > CONTACT_THRESHOLD_N
        self._thrust[:] = th[-1]
        self._speed[:] = sp[-1]
        if not cap:
            captures, poses = [], None
        elif self._kernel.noisy_poses:  # with their noise: views of one copy of each row
            captures, poses = [(j, x[0:3], x[3:7]) for j in cap for x in (pose[j].copy(),)], None
        else:
            captures = [(j, pose[j, 0:3].copy(), pose[j, 3:7].copy()) for j in cap]
            poses = [z[12 * (j + 1) + 6 * c:12 * (j + 1) + 6 * c + 6] for c, j in enumerate(cap)]
        samples = self._period_samples(k0, y.copy(), sp.copy(), captures, poses,
                                       self._truth_of(truth.copy(), self._contact_state()))
        self._last, self._last_block = None, samples
        return samples

    def _advance(self, thrusts: np.ndarray, speeds: np.ndarray, truth: bool, block: bool = False):
        """Integrate one physics step per row of ``thrusts`` ((S, n) N, into ctrl; ``speeds`` the
        rotor speeds behind them); then the S steps' samples: the noise of all of them in one draw
        (the per-step order: 12 normals, then 6 more at a motion-capture step) and IMU / F/T in
        one vector pass."""
        S = len(thrusts)
        sd, captures = np.empty((S, 12)), []
        m, d = self._model, self._data
        k0 = self._k + 1
        for j in range(S):
            self._v_ctrl[:] = thrusts[j]
            if self._dist is not None:  # at the CoM (xfrc_applied acts at the body's CoM), F_W
                self._f_dist = self._dist.force(self._k * self.dt)
                d.xfrc_applied[self._body, :3] = self._f_dist
            mujoco.mj_forwardSkip(m, d, _STAGE_VEL, 0)
            mujoco.mj_checkAcc(m, d)
            mujoco.mj_Euler(m, d)
            self._k += 1
            mujoco.mj_forward(m, d)
            sd[j] = self._v_sd12
            if self._k % self._mocap.period == 0:
                captures.append((j, self._v_p_body.copy(), self._v_q_body.copy()))
            contact = self._contact()
        self._thrust[:] = thrusts[-1]
        self._speed[:] = speeds[-1]
        samples = self._samples(k0, sd, speeds, captures, self._truth(contact) if truth else None)
        self._last = samples.output(len(sd) - 1)
        return samples if block else [samples.output(j) for j in range(len(sd) - 1)] + [self._last]

    def _normals(self, n: int) -> np.ndarray:
        """The next ``n`` standard normals of the noise stream (a view of the current block)."""
        buf, i = self._normals_buf, self._normals_at
        if i + n > len(buf):
            buf = self._normals_buf = np.concatenate((buf[i:], self._rng.standard_normal(max(NORMALS_BLOCK, n))))
            i = 0
        self._normals_at = i + n
        return buf[i:i + n]

    def _speed_rows(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thrusts c_f w^2, speeds) of the rows of ``w`` ((S, n) Hz): a non-finite speed keeps
        the rotor's previous one (counted), then the clip to [0, w_max]; every thrust outside
        [gamma_min, gamma_max] is counted."""
        if not np.isfinite(w).all():  # the previous speed of each row is the clipped row before it
            w = w.copy()
            prev = self._speed
            for j in range(len(w)):
                finite = np.isfinite(w[j])
                if not finite.all():
                    self.rejected_speeds += int(np.count_nonzero(~finite))
                    w[j] = np.where(finite, w[j], prev)
                prev = np.clip(w[j], 0.0, self._wmax)
        w = np.clip(w, 0.0, self._wmax)
        th = w * w
        th *= self._cf
        bad = int(np.count_nonzero((th < self._tmin - 1e-9) | (th > self._tmax + 1e-9)))
        if bad:
            self.thrust_violations += bad
        return th, w

    def _apply_thrusts(self, thrust_n) -> None:
        """The thrusts (non-finite: the previous thrust; clipped to [gamma_min, gamma_max]) into ctrl."""
        th = self._thrust
        g = np.asarray(thrust_n, dtype=float)
        finite = np.isfinite(g)
        if not finite.all():
            self.rejected_thrust_commands += int(np.count_nonzero(~finite))
            g = np.where(finite, g, th)
        bad = (g < self._tmin - 1e-9) | (g > self._tmax + 1e-9)
        if bad.any():
            self.thrust_violations += int(np.count_nonzero(bad))
        np.clip(g, self._tmin, self._tmax, out=th)
        np.sqrt(th / self._cf, out=self._speed)

    # ------------------------------------------------------------------ samples
    def _contact(self) -> tuple:
        """(f_contact_surface or None, f_normal, body collision, in contact) of the current state;
        counts the contact and body-collision steps."""
        contact = self._contact_state()
        self.contact_steps += contact[3]
        self.body_collision_steps += contact[2]
        return contact

    def _contact_state(self) -> tuple:
        """:meth:`_contact` without counting."""
        if not self._data.ncon:
            return None, 0.0, False, False
        # contact sensors (acceleration stage, after the solver and noslip): net force ON the
        # tip from the wall in F_W, rotated into F_S (y_S into the wall; no rotation when R_S = I)
        f_c = self._v_contact_force.copy()
        if self._R_S is not None:
            f_c = f_c @ self._R_S
        fn = -float(f_c[1])
        if fn < 0.0:
            fn = 0.0
        coll = bool(self._v_crash[0] > 0.0)
        in_contact = fn > CONTACT_THRESHOLD_N
        return f_c, fn, coll, in_contact

    def _samples(self, k0: int, sd: np.ndarray, speeds: np.ndarray, captures: list,
                 truth: GroundTruth | None) -> PeriodSamples:
        """The samples of the steps k0 .. k0 + S - 1 from their raw readings ``sd`` ((S, 12):
        accelerometer, gyro, force, torque), speeds and motion-capture poses; ``truth`` (of the
        last step, or None) in the last output."""
        S = len(sd)
        z = self._normals(12 * S + 6 * len(captures))
        poses = []
        if captures:  # 12 per step, 6 more after the 12 of a capture step
            noise, off, c = np.empty((S, 12)), 0, 0
            for j in range(S):
                noise[j] = z[off:off + 12]
                off += 12
                if c < len(captures) and captures[c][0] == j:
                    poses.append(z[off:off + 6])
                    off += 6
                    c += 1
        else:
            noise = z.reshape(S, 12)
        y = sd * self._sens_sign
        y += self._sens_bias
        y += self._sens_sigma * noise
        return self._period_samples(k0, y, speeds, captures, poses, truth)

    def _period_samples(self, k0: int, y: np.ndarray, speeds: np.ndarray, captures: list, poses: list | None,
                        truth: GroundTruth | None) -> PeriodSamples:
        """The :class:`PeriodSamples` of the steps k0 .. k0 + S - 1 from their readings ``y``
        ((S, 12)), the captured poses and their 6 standard normals each (``poses``): the
        motion-capture captures and deliveries in step order."""
        S, dt = len(y), self.dt
        ts = [(k0 + j) * dt for j in range(S)]
        mocap = self._mocap.run_steps(ts, captures, poses)
        imu, ft = self._imu.period, self._ft.period
        every = list(range(S))
        return PeriodSamples(ts, y, every if imu == 1 else [j for j in every if (k0 + j) % imu == 0],
                             every[:] if ft == 1 else [j for j in every if (k0 + j) % ft == 0], mocap, speeds, truth)

    def _truth_of(self, x: np.ndarray, contact: tuple) -> GroundTruth:
        """:meth:`_truth` of the period kernel's ground truth ``x`` (period_kernel.TRUTH_SIZE, its
        own array: the vectors are views of it) with its ``contact`` (no disturbances)."""
        f_c, fn, coll, in_contact = contact
        return GroundTruth(self._k * self.dt, x[0:3], x[3:7], x[7:10], x[10:13], x[13:16], x[16:19],
                           np.zeros(3) if f_c is None else f_c, fn, bool(in_contact), coll, self._thrust.copy(), None)

    def _truth(self, contact: tuple) -> GroundTruth:
        """The ground truth of the current state with its ``contact`` (:meth:`_contact`)."""
        t = self._k * self.dt
        f_c, fn, coll, in_contact = contact
        mujoco.mj_objectVelocity(self._model, self._data, _OBJ_SITE, self._ee_site, self._vel6, 0)
        return GroundTruth(t, self._v_p_body.copy(), self._v_q_body.copy(), self._v_vel.copy(), self._v_omega.copy(),
                           self._v_p_ee.copy(), self._vel6[3:].copy(), np.zeros(3) if f_c is None else f_c, fn,
                           bool(in_contact), coll, self._thrust.copy(),
                           self._f_dist.copy() if self._dist is not None else None)
