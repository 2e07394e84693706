"""The rotorcraft node (rotorcraft-genom3 + the simulated ESCs): rotor commands in, measured speeds out.

Per control period t_k (opened by ``/clock`` = t_k) the node takes the command stamped t_k, steps
the :class:`~aphi_control.core.esc.EscModel` n = T_s / dt times and publishes the speed after each
physics step as JointState stamped t_k + j dt (j = 1..n), which the simulator applies.  If no
command for t_k arrives within ``rotorcraft.command_timeout`` wall seconds the last command is held
(counted) and the command stream is marked down: later periods are processed on their clock
without waiting until a command arrives again (a dead controller costs one wall timeout, not one
per period).  In real-time mode a period is processed on its clock with the newest command that
has arrived (one period of latency: the command of t_k is computed after t_k's samples).
A non-finite command never reaches the ESC (the core keeps the previous one).

States: ``running`` (tracking commands), ``starting`` (soft start: the command ramps from 0 to the
idle speed w_min over robot.esc.soft_start_duration, commands ignored), ``stopped`` (disarmed,
coasting), ``watchdog`` (the last command is older than ``rotorcraft.watchdog_timeout`` s of
simulated time: the command ramps down to w_min over ``rotorcraft.ramp_down_duration``, then the
rotors are disarmed; ERROR on /diagnostics; a fresh command during the ramp ends it (counted as
``watchdog_recoveries``, the in-process :class:`~aphi_control.core.safety.InputWatchdog` rule);
once disarmed, latched until /rotorcraft/start).
Services: /rotorcraft/start and /rotorcraft/stop (std_srvs/Trigger).

Rate watchdogs (:class:`~aphi_control.core.rate_watchdog.RateWatchdog`, simulated time, judged at
every period t_k): the IMU stream (``/aphi/sim/imu``, taken raw, only its stamp is read; nominal
``sensors.imu.rate``; over the window ending at t_{k-1}: the samples of the period just simulated
may still be on their way) and the rotor commands (nominal 1 / nmpc.T_s; window ending at t_k).
A rate over the last ``rotorcraft.rate_window`` s below ``rotorcraft.rate_min_fraction`` of
nominal puts ``rotorcraft: esc`` at ERROR with the stream, the measured and the nominal rate
(counted as ``imu_rate_trips`` / ``command_rate_trips``), published at once and until the rate is
back.

Rotor failure: a :class:`~aphi_control.core.safety.RotorFailureDetector` compares the measured
speed of every physics step with the ESC model run on the command, while the ESC is armed.  On
detection (latched) the status ``rotorcraft: rotor failure`` (ERROR, values ``failed_rotor``,
0-based, and ``t_detect_s``) is published at once and then with every diagnostics publication.
Fault injection (this node is the graph's ESC): ``rotorcraft.faults`` (``rotor_loss@T[:DURATION]``,
aphi_faults/) makes the measured speed of rotor ``rotorcraft.fault_rotor`` (0-based) 0
(``rotorcraft.fault_rotor_mode`` = off) or held (stuck) while it lasts; the simulator applies the
measured speeds, so the rotor really fails.  A stuck rotor is found only once the command moves
more than the detector's threshold (8 Hz) away from the stuck speed.
"""
from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as Clock_, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from aphi_ros import conversions as cv
import aphi_faults as fl
from aphi_base.allocation import hover_thrusts
from aphi_base.errors import ConfigError
from aphi_control.core.esc import EscModel
from aphi_base.params import robot_from_params
from aphi_control.core.rate_watchdog import RateWatchdog, rate_watchdog_params_from
from aphi_control.core.safety import RotorFailureDetector, rotor_failure_params_from
from aphi_ros import node as c

ROTOR_FAILURE_STATUS = "rotorcraft: rotor failure"
"""Name of the DiagnosticStatus of a detected rotor failure (values ``failed_rotor``, ``t_detect_s``)."""


class RotorcraftNode(c.AphiNode):
    NAME = "rotorcraft"
    SECTIONS = ("robot", "rotorcraft", "nmpc.T_s", "contact.timestep", "sensors.imu.rate", "sim.mode")

    def build(self, params):
        src = c.source(self.NAME)
        q = params["rotorcraft"]
        T_s, dt = params["nmpc"]["T_s"], params["contact"]["timestep"]
        rates = {}
        for stream, nominal in (("imu", params["sensors"]["imu"]["rate"]), ("command", 1.0 / T_s)):
            try:
                rates[stream] = rate_watchdog_params_from(params, nominal, src)
            except ConfigError as e:
                raise ConfigError(src, "rotorcraft.rate_window", q["rate_window"],
                                  f"{e.expected} (the {stream} stream)") from None
        faults = fl.parse_fault_parameter(q["faults"], fl.ACTUATOR_FAULTS, src, "rotorcraft.faults")
        if len(faults) > 1:
            raise ConfigError(src, "rotorcraft.faults", q["faults"], "at most one rotor_loss spec (one failed rotor)")
        loss = (faults[0], q["fault_rotor"], q["fault_rotor_mode"]) if faults else None
        return dict(robot=robot_from_params(params, src), T_s=T_s, dt=dt, start_armed=q["start_armed"],
                    watchdog_timeout=q["watchdog_timeout"], ramp_down=q["ramp_down_duration"],
                    command_timeout=q["command_timeout"], first_command_timeout=q["first_command_timeout"],
                    diagnostics_every=q["diagnostics_every"], mode=self.sim_mode(params),
                    rates=rates, rotor_loss=loss, rotor_failure=rotor_failure_params_from(params, src))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.robot = cfg["robot"]
        self.n = self.robot.rotors.count
        self.names = cv.rotor_names(self.n)
        self.esc = EscModel(self.robot)
        self.w_min = self.robot.rotors.speed_min_hz
        self.dt_ns = cv.sec_to_ns(cfg["dt"])
        self.n_sub = int(round(cfg["T_s"] / cfg["dt"]))
        self.period_ns = self.n_sub * self.dt_ns
        hover = np.sqrt(hover_thrusts(self.robot) / self.robot.rotors.thrust_coefficient)
        if cfg["start_armed"]:
            self.esc.reset(hover, armed=True)
            self.state = "running"
            self.cmd = hover.copy()
        else:
            self.esc.reset(0.0, armed=False)
            self.state = "stopped"
            self.cmd = np.zeros(self.n)
        self.last_cmd_ns = None      # stamp of the last command taken
        self.t_start_ns = None       # first period seen
        self.commands: dict[int, np.ndarray] = {}
        self.open_ns = None          # period waiting for its command
        self.open_wall = 0.0
        self.next_ns = None          # the period to process next
        self.lockstep = cfg["mode"] == "lockstep"
        self.commands_down = False   # a command wait timed out: periods go on at once until one comes
        self.ramp_t0 = 0
        self.ramp_from = self.cmd.copy()
        self.counters = dict(periods=0, commands=0, held_commands=0, rejected_commands=0, late_commands=0,
                             duplicate_commands=0, watchdog_trips=0, watchdog_recoveries=0, rejected_imu=0, imu_rate_trips=0,
                             command_rate_trips=0, rotor_failures=0)
        self.imu_rate = RateWatchdog(cfg["rates"]["imu"], "imu")
        self.command_rate = RateWatchdog(cfg["rates"]["command"], "command")
        self.detector = RotorFailureDetector(self.robot, cfg["rotor_failure"])
        self._detector_live = False   # the detector's ESC model runs (restarted whenever the ESC arms)
        self.failure: tuple[int, float] | None = None
        """(failed rotor, 0-based; detection time, s): latched for the life of the node."""
        self.rotor_loss = None
        if cfg["rotor_loss"] is not None:
            spec, rotor, mode = cfg["rotor_loss"]
            self.rotor_loss = fl.RotorLoss(spec, rotor, mode, self.n, source=c.source(self.NAME))
            self.get_logger().warning(f"fault injection: {spec} on rotor {rotor} ({mode})")
        self.replay = c.Replay()
        self.pub = self.publisher(JointState, c.ROTOR_MEAS)
        self.pub_diag = self.publisher(DiagnosticArray, c.DIAGNOSTICS)
        self.subscription(JointState, c.ROTOR_CMD, self._on_command, raw=True)
        self.subscription(Clock, c.CLOCK, self._on_clock, raw=True)
        self.subscription(Imu, c.IMU, self._on_imu, raw=True)
        self.create_service(Trigger, "/rotorcraft/start", self._srv_start)
        self.create_service(Trigger, "/rotorcraft/stop", self._srv_stop)
        # wall-clock timeout of an open period: a free-running timer at half the timeout that checks
        # the open period's age (never cancelled: cancelling a timer from another callback races
        # with an executor that already picked it -- rclpy raises "timer is canceled")
        self._timeout = self.create_timer(0.5 * cfg["command_timeout"], self._on_wall_timer,
                                          clock=Clock_(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ services
    def _srv_start(self, request, response):
        if self.state == "running":
            response.success, response.message = True, "already running"
            return response
        self.esc.arm()
        self.state = "starting"
        self.ramp_t0 = self.next_ns or 0
        self.counters["commands_ignored_during_start"] = 0
        response.success, response.message = True, f"soft start over {self.robot.esc.soft_start_duration_s} s"
        self.get_logger().info(response.message)
        return response

    def _srv_stop(self, request, response):
        self.esc.disarm()
        self.state = "stopped"
        response.success, response.message = True, "disarmed: rotors coasting down"
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ inputs
    def _on_command(self, msg: bytes) -> None:
        try:
            t_ns, w = cv.rotor_speeds_from_cdr(msg, self.n)
        except ValueError as e:
            self.counters["rejected_commands"] += 1
            self.get_logger().error(f"rejected rotor command: {e}", throttle_duration_sec=1.0)
            return
        self.command_rate.sample(t_ns * 1e-9)  # a repeated stamp is not counted twice
        if self.commands_down:
            self.commands_down = False
            self.get_logger().info(f"commands are back (t = {t_ns * 1e-9:.3f} s): waited for again")
        if self.lockstep and self.next_ns is not None and t_ns < self.next_ns:
            # a re-sent command of the period just processed (lockstep heal) or a late one
            key = "duplicate_commands" if t_ns == self.next_ns - self.period_ns else "late_commands"
            self.counters[key] += 1
            return
        if self.last_cmd_ns is not None and t_ns <= self.last_cmd_ns:
            self.counters["late_commands"] += 1
            return
        self.commands[t_ns] = w
        if self.lockstep and self.open_ns is not None and t_ns == self.open_ns:
            self._process(self.open_ns)

    def _on_imu(self, msg: bytes) -> None:
        # the stamp only: this callback runs at 1 kHz and must stay cheap
        try:
            t_ns = cv.stamp_from_cdr(msg)
        except ValueError:
            self.counters["rejected_imu"] += 1
            return
        self.imu_rate.sample(t_ns * 1e-9)

    def _on_clock(self, msg: bytes) -> None:
        t_ns = cv.clock_from_cdr(msg)
        if self.t_start_ns is None:
            self.t_start_ns = t_ns
        if self.next_ns is not None and t_ns < self.next_ns:
            # already processed (a command came before the clock), or the simulator re-sent the
            # period (lockstep heal): send that period's speeds again
            self.replay.replay(t_ns)
            return
        if t_ns != self.open_ns:  # (a re-sent clock of the open period keeps its start time)
            self.open_ns, self.open_wall = t_ns, time.monotonic()
        if (not self.lockstep or self.commands_down or t_ns in self.commands or self._stale(t_ns)
                or not self._takes_commands()):
            self._process(t_ns)

    def _takes_commands(self) -> bool:
        """Running, or in the input watchdog's ramp (a fresh command ends it, as in
        :class:`~aphi_control.core.safety.InputWatchdog`); not once the rotors are stopped."""
        return self.state == "running" or (self.state == "watchdog" and self.esc.armed)

    def _on_wall_timer(self) -> None:
        if self.open_ns is None or time.monotonic() - self.open_wall < self.config["command_timeout"]:
            return  # no period waiting for its command, or not for long enough
        if (self.last_cmd_ns is None and self.state == "running" and self.open_ns is not None
                and time.monotonic() - self.open_wall < self.config["first_command_timeout"]):
            return  # keep waiting for the controller's first command (start-up is slow once)
        if self.open_ns is not None:
            self.counters["held_commands"] += 1
            self.commands_down = True
            self.get_logger().warning(f"no command for t = {self.open_ns * 1e-9:.3f} s within "
                                      f"{time.monotonic() - self.open_wall:.3f} s: holding the last one; "
                                      f"not waiting for commands until one comes", throttle_duration_sec=1.0)
            self._process(self.open_ns)

    def _stale(self, t_ns: int) -> bool:
        ref = self.last_cmd_ns if self.last_cmd_ns is not None else self.t_start_ns
        return self.state == "running" and (t_ns - ref) * 1e-9 > self.config["watchdog_timeout"]

    # ------------------------------------------------------------------ the period
    def _process(self, t_ns: int) -> None:
        self.open_ns = None
        urgent = False  # publish the diagnostics of this period now (a new error or a recovery)
        if self.lockstep:
            t_cmd = t_ns if t_ns in self.commands else None
        else:  # real time: the newest command that has arrived (usually the one of t_{k-1})
            t_cmd = max((k for k in self.commands if k <= t_ns), default=None)
        cmd = self.commands.pop(t_cmd) if t_cmd is not None else None
        for k in [k for k in self.commands if k < t_ns]:
            del self.commands[k]
        if self.state == "watchdog" and cmd is not None and self.esc.armed:
            self.state = "running"
            self.counters["watchdog_recoveries"] += 1
            self.get_logger().warning(f"input watchdog: commands resumed at t = {t_ns * 1e-9:.3f} s during the "
                                      f"ramp-down: tracking them again")
            urgent = True
        if self.state == "running":
            if cmd is not None:
                self.cmd = cmd
                self.last_cmd_ns = t_cmd
                self.counters["commands"] += 1
            elif self._stale(t_ns):
                self.state = "watchdog"
                self.counters["watchdog_trips"] += 1
                self.ramp_t0, self.ramp_from = t_ns, self.cmd.copy()
                self.get_logger().error(f"input watchdog: last command {self._age(t_ns):.3f} s old; ramping down")
                urgent = True
        if self.state == "watchdog":
            s = min(1.0, (t_ns - self.ramp_t0) * 1e-9 / self.config["ramp_down"])
            self.cmd = self.ramp_from + s * (np.full(self.n, self.w_min) - self.ramp_from)
            if s >= 1.0 and self.esc.armed:
                self.esc.disarm()
        elif self.state == "starting":
            s = min(1.0, (t_ns - self.ramp_t0) * 1e-9 / self.robot.esc.soft_start_duration_s)
            self.cmd = np.full(self.n, s * self.w_min)
            if s >= 1.0:
                self.state = "running"
                self.last_cmd_ns = t_ns
        dt = self.config["dt"]
        for j in range(1, self.n_sub + 1):
            w = self.esc.step(self.cmd, dt)
            if self.rotor_loss is not None:  # the step covers [t_k + (j-1) dt, t_k + j dt)
                w = self.rotor_loss.apply((t_ns + (j - 1) * self.dt_ns) * 1e-9, w)
            urgent |= self._detect(t_ns + j * self.dt_ns, w)
            self.replay.publish(t_ns, self.pub, cv.rotor_speeds_to_cdr(t_ns + j * self.dt_ns, w, self.names))
        self.next_ns = t_ns + self.period_ns
        self.counters["periods"] += 1
        urgent |= self._check_rates(t_ns)
        if urgent or self.counters["periods"] % self.config["diagnostics_every"] == 0:
            self._publish_diagnostics(t_ns)

    def _detect(self, t_end_ns: int, measured_hz: np.ndarray) -> bool:
        """Feed one physics step (measured speeds at its end) to the rotor-failure detector;
        True when a failure is detected now."""
        if self.failure is not None:
            return False
        if not self.esc.armed:  # disarmed rotors coast: nothing to compare with a command
            self._detector_live = False
            return False
        if not self._detector_live:
            self.detector.reset()  # restarts its ESC model at the next measurement
            self._detector_live = True
        rotor = self.detector.update(t_end_ns * 1e-9, self.cmd, measured_hz, self.config["dt"])
        if rotor is None:
            return False
        self.failure = (int(rotor), float(self.detector.t_detect))
        self.counters["rotor_failures"] += 1
        self.get_logger().error(f"rotor failure: rotor {rotor} (0-based) at t = {self.failure[1]:.3f} s, "
                                f"residual {self.detector.residual_hz[rotor]:.1f} Hz between measured and "
                                f"commanded speed")
        return True

    def _check_rates(self, t_ns: int) -> bool:
        """Judge the rates at period t_k; True when either changed (trip or recovery).

        Commands over the window ending at t_k (the command of t_k, if any, has just been taken);
        the IMU over the window ending at t_{k-1}: the samples of (t_{k-1}, t_k] travel on their own
        topic and may still be on their way, those of the period before have been delivered."""
        changed = False
        for wd, key, now_ns in ((self.imu_rate, "imu_rate_trips", t_ns - self.period_ns),
                                (self.command_rate, "command_rate_trips", t_ns)):
            if now_ns < 0 or not wd.update(now_ns * 1e-9):
                continue
            changed = True
            if wd.low:
                self.counters[key] += 1
                self.get_logger().error(f"rate watchdog: {wd.describe()}")
            else:
                self.get_logger().info(f"rate watchdog: {wd.describe()} again")
        return changed

    def _age(self, t_ns: int) -> float:
        ref = self.last_cmd_ns if self.last_cmd_ns is not None else self.t_start_ns
        return (t_ns - ref) * 1e-9

    def _publish_diagnostics(self, t_ns: int) -> None:
        if self.state == "watchdog":
            level, text = "ERROR", f"input watchdog: no command for {self._age(t_ns):.3f} s, rotors ramped down"
        elif self.state == "running":
            level, text = "OK", "running"
        else:
            level, text = "WARN", self.state
        low = [wd for wd in (self.imu_rate, self.command_rate) if wd.low]
        if low:
            level = "ERROR"
            text = "; ".join([text] + [f"rate watchdog: {wd.describe()}" for wd in low])
        values = dict(self.counters, replays=self.replay.replays, state=self.state, armed=self.esc.armed,
                      speed_min_hz=float(self.esc.speed_hz.min()), speed_max_hz=float(self.esc.speed_hz.max()),
                      esc_rejected=self.esc.rejected_commands,
                      imu_rate_hz=self.imu_rate.rate_hz, imu_rate_nominal_hz=self.imu_rate.params.nominal_rate_hz,
                      command_rate_hz=self.command_rate.rate_hz,
                      command_rate_nominal_hz=self.command_rate.params.nominal_rate_hz)
        if self.rotor_loss is not None:
            values["fault_steps"] = self.rotor_loss.steps_affected
        statuses = [(f"{self.NAME}: esc", level, text, values)]
        if self.failure is not None:
            rotor, t_detect = self.failure
            statuses.append((ROTOR_FAILURE_STATUS, "ERROR",
                             f"rotor {rotor} (0-based, {self.names[rotor]}) failed: measured speed off the "
                             f"commanded one", {"failed_rotor": rotor, "t_detect_s": t_detect}))
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, statuses))


def main(args=None):
    return c.run_node(RotorcraftNode, args)


if __name__ == "__main__":
    main()
