"""The rotorcraft rule (rotorcraft-genom3 and the simulated ESCs): rotor commands in, rotor speeds out.

One object for the rotorcraft node and the in-process loop.  Per control period t_k (s),
:meth:`Rotorcraft.period` takes the command of the period (rotor speeds w, Hz, (n,)) or None and
returns the measured speeds after each of the T_s / dt physics steps, ((T_s / dt, n) Hz, row j
is the speed over [t_k + j dt, t_k + (j + 1) dt)), which the simulator applies.

States: ``stopped`` (disarmed, coasting), ``starting`` (soft start: the speeds ramp from 0 to the
idle speed w_min over ``robot.esc.soft_start_duration``; commands ignored), ``running`` (tracking
commands), ``watchdog`` (the last command is older than ``watchdog_timeout_s``: the speeds ramp
from the last command to w_min over ``ramp_down_s``, then the ESC disarms; a fresh command while
still armed ends the ramp; once disarmed, latched until :meth:`Rotorcraft.start`).
Watchdogs judged every period: the input watchdog above, the IMU and command rates
(:class:`~aphi_control.core.rate_watchdog.RateWatchdog`, the IMU over the window ending at
t_{k-1}, the commands over the window ending at t_k) and the rotor-failure detector (measured
against commanded speed, every physics step while armed).  What changed is in :attr:`events`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from aphi_base.allocation import hover_thrusts
from aphi_base.config_reader import config_dir, packaged_parameters
from aphi_base.errors import ConfigError
from aphi_base.schema import section_values
from aphi_base.params import RobotParams
from aphi_control.core import rate_kernel
from aphi_control.core.esc import EscModel
from aphi_control.core.rate_watchdog import RateWatchdog, RateWatchdogParams, rate_watchdog_params_from
from aphi_control.core.rotor_failure import RotorFailureDetector, RotorFailureParams

STOPPED = "stopped"
STARTING = "starting"
RUNNING = "running"
WATCHDOG = "watchdog"
STATES = (STOPPED, STARTING, RUNNING, WATCHDOG)

_TIME_TOL_S = 1e-9


@dataclass(frozen=True)
class RotorcraftParams:
    """Timing of the rotorcraft rule (validated on construction)."""

    control_period_s: float
    """T_s: one :meth:`Rotorcraft.period` call covers this much time (s)."""
    physics_step_s: float
    """dt: the ESC and the detector run at this step (s); T_s must be a multiple of it."""
    start_armed: bool
    """Start running at the hover speeds (the simulation starts in hover); else stopped."""
    watchdog_timeout_s: float
    """A command older than this (simulated time) trips the input watchdog (s)."""
    ramp_down_s: float
    """Input watchdog: ramp from the last command to w_min over this, then disarm (s)."""
    imu_rate: RateWatchdogParams
    """The IMU rate watchdog (nominal rate, window, threshold fraction)."""
    command_rate: RateWatchdogParams
    """The command rate watchdog (nominal 1 / T_s)."""
    failure: RotorFailureParams
    """Thresholds of the rotor-failure detector."""
    source: str = field(default="RotorcraftParams", compare=False)
    """Where the values came from (for error messages)."""

    def __post_init__(self) -> None:
        for key in ("control_period_s", "physics_step_s", "watchdog_timeout_s", "ramp_down_s"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ConfigError(self.source, key, v, "a finite number > 0")
        steps = self.control_period_s / self.physics_step_s
        if abs(steps - round(steps)) > 1e-9:
            raise ConfigError(self.source, "control_period_s", self.control_period_s,
                              f"a multiple of the physics step {self.physics_step_s} s")

    @property
    def steps_per_period(self) -> int:
        return int(round(self.control_period_s / self.physics_step_s))


def rotorcraft_params_from(params: Mapping, source: str, *, control_period_s: float | None = None,
                           physics_step_s: float | None = None, imu_rate_hz: float | None = None) -> RotorcraftParams:
    """The rule's parameters from a ``ros__parameters`` mapping (validated by the schema,
    config/schema/rotorcraft.yaml): the ``rotorcraft`` section, ``nmpc.T_s``, ``contact.timestep``
    and ``sensors.imu.rate``; the keyword arguments replace the last three (the in-process loop
    passes its own period, physics step and IMU rate)."""
    v = section_values(params, ("rotorcraft", "nmpc.T_s", "contact.timestep", "sensors.imu.rate"), source)
    q = "rotorcraft."
    T_s = v["nmpc.T_s"] if control_period_s is None else control_period_s
    imu = v["sensors.imu.rate"] if imu_rate_hz is None else imu_rate_hz
    rates = {}
    for stream, nominal in (("imu", imu), ("command", 1.0 / T_s)):
        try:
            rates[stream] = rate_watchdog_params_from(params, nominal, source)
        except ConfigError as e:
            raise ConfigError(source, q + "rate_window", v[q + "rate_window"],
                              f"{e.expected} (the {stream} stream)") from None
    return RotorcraftParams(
        control_period_s=T_s, physics_step_s=v["contact.timestep"] if physics_step_s is None else physics_step_s,
        start_armed=v[q + "start_armed"], watchdog_timeout_s=v[q + "watchdog_timeout"],
        ramp_down_s=v[q + "ramp_down_duration"], imu_rate=rates["imu"], command_rate=rates["command"],
        failure=RotorFailureParams(residual_threshold_hz=v[q + "failure_residual_threshold"],
                                   persistence_s=v[q + "failure_persistence"], source=source),
        source=source)


def load_rotorcraft_params(**overrides) -> RotorcraftParams:
    """The packaged parameters of the rotorcraft node (config/nodes.yaml and the sections it reads);
    ``overrides`` as in :func:`rotorcraft_params_from`."""
    return rotorcraft_params_from(packaged_parameters("rotorcraft"), str(config_dir()), **overrides)


@dataclass(frozen=True)
class RotorcraftEvent:
    """A change the node logs and publishes at once (trip, recovery, failure, rate change)."""

    t: float
    """Time of the period it happened in (s)."""
    kind: str
    """``watchdog_trip``, ``watchdog_recovery``, ``disarmed``, ``rotor_failure``, ``rate_low``, ``rate_ok``."""
    level: str
    """``ERROR``, ``WARN`` or ``INFO``."""
    text: str


class Rotorcraft(rate_kernel.PointerCache):
    """The rotorcraft's ESCs, soft start, input watchdog, rate watchdogs and rotor-failure detector.

    Parameters
    ----------
    robot : RobotParams
        Rotor count, limits, ESC model and soft-start duration.
    params : RotorcraftParams
        Timing and watchdog thresholds.
    rotor_loss : optional
        An injected actuator fault with ``apply(t, speeds_hz) -> speeds_hz`` (``aphi_faults.RotorLoss``):
        applied to the measured speeds of every physics step starting at t.
    """

    _CTYPES = {"_kst_cp": "_kst", "_krotor_cp": "_krotor", "_kout_cp": "_kout", "_kpar_cp": "_kpar"}  # its kernel's

    def __init__(self, robot: RobotParams, params: RotorcraftParams, rotor_loss=None) -> None:
        self.robot = robot
        self.params = params
        self.n = robot.rotors.count
        self.w_min = robot.rotors.speed_min_hz
        self.hover_hz = np.sqrt(hover_thrusts(robot) / robot.rotors.thrust_coefficient)
        self.esc = EscModel(robot)
        self.detector = RotorFailureDetector(robot, params.failure)
        self.rotor_loss = rotor_loss
        self.imu_rate = RateWatchdog(params.imu_rate, "imu")
        self.command_rate = RateWatchdog(params.command_rate, "command")
        self._kst, self._krotor = np.zeros((7, self.n)), np.zeros(1, dtype=np.intc)  # the C kernel's state
        self._kout, self._kpar = np.empty((params.steps_per_period, self.n)), np.zeros(6)  # its speeds, scalars
        self._k_consts = None
        """(S, dt, detector params) behind _kpar's constants."""
        self._cache_pointers()
        rate_kernel.preload()
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the initial state: running at hover (``start_armed``) or stopped at rest."""
        if self.params.start_armed:
            self.esc.reset(self.hover_hz, armed=True)
            self.state = RUNNING
            self.cmd_hz = self.hover_hz.copy()
        else:
            self.esc.reset(0.0, armed=False)
            self.state = STOPPED
            self.cmd_hz = np.zeros(self.n)
        self.t_last_command: float | None = None
        """Time of the last command taken (s); None before the first."""
        self.t_start: float | None = None
        """Time of the first period (s): the input watchdog's reference before the first command."""
        self._ramp_t0 = 0.0
        self._ramp_from = self.cmd_hz.copy()
        self._detector_live = False
        self.failure: tuple[int, float] | None = None
        """(failed rotor 0-based, detection time s): latched until :meth:`reset`."""
        self.events: list[RotorcraftEvent] = []
        """Changes since the caller last cleared the list."""
        self.counters = dict(periods=0, commands=0, rejected_commands=0, watchdog_trips=0, watchdog_recoveries=0,
                             imu_rate_trips=0, command_rate_trips=0, rotor_failures=0)
        self.imu_rate.reset()
        self.command_rate.reset()
        self.detector.reset()

    @property
    def armed(self) -> bool:
        return self.esc.armed

    def takes_commands(self) -> bool:
        """Running, or in the watchdog's ramp while armed (a fresh command ends it)."""
        return self.state == RUNNING or (self.state == WATCHDOG and self.esc.armed)

    def command_age_s(self, t: float) -> float:
        """Age of the last command at ``t`` (s), from the first period if none came yet."""
        ref = self.t_last_command if self.t_last_command is not None else self.t_start
        return 0.0 if ref is None else float(t) - ref

    def stale(self, t: float) -> bool:
        """Running and the last command is older than the watchdog timeout at ``t``: the
        watchdog trips in this period whether a command comes or not."""
        return (self.state == RUNNING and self.t_start is not None
                and self.command_age_s(t) > self.params.watchdog_timeout_s + _TIME_TOL_S)

    # ------------------------------------------------------------------ services and inputs
    def start(self, t: float) -> str:
        """Arm and soft-start from ``t`` (s); returns what happened (for the service reply)."""
        if self.state == RUNNING:
            return "already running"
        self.esc.arm()
        self.state = STARTING
        self._ramp_t0 = float(t)
        return f"soft start over {self.robot.esc.soft_start_duration_s} s"

    def stop(self) -> str:
        """Disarm: the rotors coast down."""
        self.esc.disarm()
        self.state = STOPPED
        return "disarmed: rotors coasting down"

    def note_command(self, t: float) -> None:
        """A command stamped ``t`` (s) arrived (the command rate watchdog counts it once)."""
        self.command_rate.sample(t)

    def note_imu(self, t: float) -> None:
        """An IMU sample stamped ``t`` (s) arrived (the IMU rate watchdog counts it once)."""
        self.imu_rate.sample(t)

    def note_imu_block(self, stamps: list) -> None:
        """:meth:`note_imu` of each stamp (s) in order."""
        self.imu_rate.sample_block(stamps)

    # ------------------------------------------------------------------ the period
    def period(self, t: float, command_hz=None) -> np.ndarray:
        """Process period ``t`` (s) with its command (Hz, (n,)) or None; the speeds of its physics steps.

        A command with a non-finite element or the wrong shape is refused (counted in
        ``rejected_commands``) and the period runs as without one."""
        t = float(t)
        if self.t_start is None:
            self.t_start = t
        cmd = self._checked(command_hz)
        self._take(t, cmd)
        p = self.params
        dt = p.physics_step_s
        cmd = self.cmd_hz.tolist()  # held over the period (plain floats: EscModel.advance)
        out = self._kernel_steps(t, cmd) if self._kernel_covers(cmd) else None
        if out is None:
            out = []
            for j in range(p.steps_per_period):
                w = self.esc.advance(cmd, dt)
                if self.rotor_loss is not None:  # the step covers [t + j dt, t + (j + 1) dt)
                    w = self.rotor_loss.apply(t + j * dt, np.array(w)).tolist()
                self._detect(t + (j + 1) * dt, cmd, w)
                out.append(w)
            out = np.array(out)
        self.counters["periods"] += 1
        self._judge_rates(t)
        return out

    def _kernel_covers(self, cmd: list) -> bool:
        """Whether the period's steps can go through the C kernel: armed, the detector running
        (its model started) and nothing declared, no injected rotor loss, a finite command, both
        ESC models set up for this step (:mod:`aphi_control.core.rate_kernel`)."""
        det = self.detector
        dt = self.params.physics_step_s
        return (self.esc.armed and self.failure is None and self.rotor_loss is None and self._detector_live
                and det.kernel_ready(dt) and self.esc.kernel_ready(dt) and all(map(math.isfinite, cmd))
                and rate_kernel.enabled())

    def _kernel_steps(self, t: float, cmd: list) -> np.ndarray:
        """The period's physics steps in C: the ESC and the detector as the Python loop runs them;
        the measured speeds (steps, n)."""
        p, n, det = self.params, self.n, self.detector
        S, dt = p.steps_per_period, p.physics_step_s
        esc, desc = self.esc, det.model
        c = self._kst
        c.reshape(-1)[:] = [*cmd, *esc._speed, *esc._cmd, *desc._speed, *desc._cmd, *det._suspect_since,
                            *det._residual]  # the rows in one flat write (a nested list converts at half the speed)
        if len(self._kout) != S:
            self._kout = np.empty((S, n))
            self._cache_pointers()
        par = self._kpar
        if self._k_consts != (S, dt, det.params):
            par[:] = (S, n, t, dt, det.params.residual_threshold_hz, det.persistence_limit_s)
            self._k_consts = (S, dt, det.params)
        else:
            par[2] = t
        failed = rate_kernel.load().aphi_esc_period(self._kst_cp, esc.kernel_coefficients_ptr(),
                                                    desc.kernel_coefficients_ptr(), self._kout_cp, self._krotor_cp,
                                                    self._kpar_cp)
        x = c.tolist()
        esc._speed, esc._cmd, desc._speed, desc._cmd, det._suspect_since, det._residual = x[1:]
        if failed >= 0:
            t_end = t + (failed + 1) * dt
            rotor = int(self._krotor[0])
            det.failed_rotor, det.t_detect = rotor, t_end
            self._declare_failure(t_end, rotor)
        return self._kout.copy()

    def _checked(self, command_hz):
        if command_hz is None:
            return None
        cmd = np.asarray(command_hz, dtype=float)
        if cmd.shape != (self.n,) or not all(map(math.isfinite, cmd.tolist())):
            self.counters["rejected_commands"] += 1
            return None
        return cmd

    def _take(self, t: float, cmd) -> None:
        """The command state machine: which speeds the ESC tracks over this period."""
        if self.state == WATCHDOG and cmd is not None and self.esc.armed:
            self.state = RUNNING
            self.counters["watchdog_recoveries"] += 1
            self._event(t, "watchdog_recovery", "WARN", f"input watchdog: commands resumed at t = {t:.3f} s "
                                                         f"during the ramp-down: tracking them again")
        if self.state == RUNNING:
            if cmd is not None:
                self.cmd_hz = cmd.copy()
                self.t_last_command = t
                self.counters["commands"] += 1
            elif self.stale(t):
                self.state = WATCHDOG
                self.counters["watchdog_trips"] += 1
                self._ramp_t0, self._ramp_from = t, self.cmd_hz.copy()
                self._event(t, "watchdog_trip", "ERROR",
                            f"input watchdog: last command {self.command_age_s(t):.3f} s old; ramping down")
        if self.state == WATCHDOG:
            s = min(1.0, (t - self._ramp_t0) / self.params.ramp_down_s)
            self.cmd_hz = self._ramp_from + s * (np.full(self.n, self.w_min) - self._ramp_from)
            if s >= 1.0 and self.esc.armed:
                self.esc.disarm()
                self._event(t, "disarmed", "ERROR", "input watchdog: ramp-down complete, rotors disarmed")
        elif self.state == STARTING:
            s = min(1.0, (t - self._ramp_t0) / self.robot.esc.soft_start_duration_s)
            self.cmd_hz = np.full(self.n, s * self.w_min)
            if s >= 1.0:
                self.state = RUNNING
                self.t_last_command = t

    def _detect(self, t_end: float, cmd_hz: list, measured_hz: list) -> None:
        """Feed one physics step (the command held over it, the measured speeds at its end; lists
        of n floats) to the rotor-failure detector."""
        if self.failure is not None:
            return
        if not self.esc.armed:  # disarmed rotors coast: nothing to compare with a command
            self._detector_live = False
            return
        if not self._detector_live:
            self.detector.reset()  # restarts its ESC model at the next measurement
            self._detector_live = True
        rotor = self.detector.update_values(t_end, cmd_hz, measured_hz, self.params.physics_step_s)
        if rotor is None:
            return
        self._declare_failure(t_end, rotor)

    def _declare_failure(self, t_end: float, rotor: int) -> None:
        """The detector declared ``rotor`` failed at the step ending at ``t_end``: latch, count, log."""
        self.failure = (int(rotor), float(self.detector.t_detect))
        self.counters["rotor_failures"] += 1
        self._event(t_end, "rotor_failure", "ERROR",
                    f"rotor failure: rotor {rotor} (0-based) at t = {self.failure[1]:.3f} s, residual "
                    f"{self.detector.residual_hz[rotor]:.1f} Hz between measured and commanded speed")

    def _judge_rates(self, t: float) -> None:
        """The IMU over the window ending at t_{k-1} (the samples of (t_{k-1}, t_k] may still be on
        their way in the graph), the commands over the window ending at t_k."""
        for wd, key, now in ((self.imu_rate, "imu_rate_trips", t - self.params.control_period_s),
                             (self.command_rate, "command_rate_trips", t)):
            if now < -_TIME_TOL_S or not wd.update(now):
                continue
            if wd.low:
                self.counters[key] += 1
                self._event(t, "rate_low", "ERROR", f"rate watchdog: {wd.describe()}")
            else:
                self._event(t, "rate_ok", "INFO", f"rate watchdog: {wd.describe()} again")

    def _event(self, t: float, kind: str, level: str, text: str) -> None:
        self.events.append(RotorcraftEvent(float(t), kind, level, text))
