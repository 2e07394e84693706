"""The rotorcraft node (rotorcraft-genom3 + the simulated ESCs): rotor commands in, measured speeds out.

The rule is :class:`~aphi_control.core.rotorcraft.Rotorcraft` (ESC speed loop, soft start, input
watchdog, IMU and command rate watchdogs, rotor-failure detector; the in-process loop runs the
same object).  This node adds the lockstep wait and the messages:

- in: ``/aphi/rotorcraft/command`` (JointState, rotor speeds in Hz, stamped t_k), ``/clock``,
  ``/aphi/sim/imu`` (stamps only, for the IMU rate watchdog: a polled reader, taken once per
  period, :mod:`aphi_ros.polled`); private services ``~/start`` and
  ``~/stop`` (std_srvs/Trigger; ``/rotorcraft/start`` without a namespace).
- out: ``/aphi/rotorcraft/measured`` (JointState, the speed after each physics step, stamped
  t_k + j dt, j = 1..T_s/dt, which the simulator applies); ``/aphi/rotorcraft/rotor_failure``
  (JointState, latched: the detection time, the failed rotor and its measured speed; the nmpc's
  supervisor retracts on it); ``/diagnostics`` (monitoring: ``rotorcraft: esc`` every
  ``rotorcraft.diagnostics_every`` periods and at once on every event of the rule;
  ``rotorcraft: rotor failure`` once a failure is detected).
- lockstep: period t_k opens with ``/clock`` = t_k and is processed when its command arrives;
  after ``rotorcraft.command_timeout`` wall seconds (``first_command_timeout`` for the first
  period) the last command is held (``held_commands``) and the command stream is not waited for
  until a command comes again.  A period the rule does not take a command for (stopped,
  starting, a watchdog trip due anyway) is processed at once.  Real time: each period on its
  clock with the newest command that has arrived.
- faults: ``rotorcraft.faults`` (``rotor_loss@T[:DURATION]``) on rotor ``rotorcraft.fault_rotor``
  (0-based), ``rotorcraft.fault_rotor_mode`` off | stuck (:class:`aphi_faults.RotorLoss`).
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as Clock_, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from aphi_ros import conversions as cv
import dataclasses
import aphi_faults as fl
from aphi_base.params import robot_from_params
from aphi_control.core.rotorcraft import RUNNING, WATCHDOG, Rotorcraft, rotorcraft_params_from
from aphi_base.errors import ConfigError
from aphi_ros import node as c
from aphi_ros.lockstep import PeriodJoin, Replay, wall_now

ROTOR_FAILURE_STATUS = "rotorcraft: rotor failure"
"""Name of the DiagnosticStatus of a detected rotor failure (values ``failed_rotor``, ``t_detect_s``)."""


class RotorcraftNode(c.AphiNode):
    NAME = "rotorcraft"
    SECTIONS = ("robot", "rotorcraft", "nmpc.T_s", "contact.timestep", "sensors.imu.rate", "sim.mode",
                "plant.esc_time_constant_s")

    def build(self, params):
        src = c.source(self.NAME)
        q = params["rotorcraft"]
        faults = fl.parse_fault_parameter(q["faults"], self.NAME, src)
        if len(faults) > 1:
            raise ConfigError(src, "rotorcraft.faults", q["faults"], "at most one rotor_loss spec (one failed rotor)")
        robot = robot_from_params(params, src)
        esc_tc = params["plant"]["esc_time_constant_s"]  # the simulated ESC (0: the model's)
        if esc_tc != 0.0:
            robot = dataclasses.replace(robot, esc=dataclasses.replace(robot.esc, time_constant_s=esc_tc))
        return dict(robot=robot, core=rotorcraft_params_from(params, src),
                    T_s=params["nmpc"]["T_s"], dt=params["contact"]["timestep"],
                    command_timeout=q["command_timeout"], first_command_timeout=q["first_command_timeout"],
                    diagnostics_every=q["diagnostics_every"], mode=self.sim_mode(params),
                    rotor_loss=(faults[0], q["fault_rotor"], q["fault_rotor_mode"]) if faults else None)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.robot = cfg["robot"]
        self.n = self.robot.rotors.count
        self.names = cv.rotor_names(self.n)
        codec = cv.RotorSpeedsCdr(self.names)
        self._speeds_cdr, self._read_command = codec.cdr, codec.read
        self.dt_ns = cv.sec_to_ns(cfg["dt"])
        self.period_ns = int(round(cfg["T_s"] / cfg["dt"])) * self.dt_ns
        self.lockstep = cfg["mode"] == "lockstep"
        loss = None
        if cfg["rotor_loss"] is not None:
            spec, rotor, mode = cfg["rotor_loss"]
            loss = fl.RotorLoss(spec, rotor, mode, self.n, source=c.source(self.NAME))
            self.get_logger().warning(f"fault injection: {spec} on rotor {rotor} ({mode})")
        self.core = Rotorcraft(self.robot, cfg["core"], rotor_loss=loss)
        self.join = PeriodJoin(("command",), cfg["command_timeout"], cfg["first_command_timeout"])
        self.node_counters = dict(held_commands=0, late_commands=0, duplicate_commands=0, rejected_imu=0)
        self._rt_command_ns = -1  # real time: the stamp of the newest command a period has taken
        self.replay = Replay()
        self.pub = self.publisher(JointState, c.T.rotor_measured)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self.pub_failure = self.publisher(JointState, c.T.rotor_failure)
        self.subscription(JointState, c.T.rotor_command, self._on_command, raw=True)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)
        self.imu = self.polled(Imu, c.T.imu)  # the stamps, taken once per period (_process)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        # wall-clock timeout of an open period: a free-running timer at half the timeout that checks
        # the open period's age (never cancelled: cancelling a timer from another callback races
        # with an executor that already picked it -- rclpy raises "timer is canceled")
        self._timeout = self.create_timer(0.5 * cfg["command_timeout"], self._on_wall_timer,
                                          clock=Clock_(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------------ the rule's state, for tests and diagnostics
    @property
    def state(self) -> str:
        return self.core.state

    @property
    def esc(self):
        return self.core.esc

    @property
    def failure(self):
        return self.core.failure

    @property
    def counters(self) -> dict:
        """The rule's counters and the node's (lockstep) counters."""
        return {**self.core.counters, **self.node_counters,
                "rejected_command_msgs": self.rejected["rotor command"]}

    def apply_live(self, config) -> None:
        self.config = config
        self.core.params = config["core"]

    # ------------------------------------------------------------------ services
    def _next_ns(self) -> int:
        return self.join.last_ns + self.period_ns if self.join.last_ns >= 0 else 0

    def _srv_start(self, request, response):
        response.success, response.message = True, self.core.start(self._next_ns() * 1e-9)
        self.get_logger().info(response.message)
        return response

    def _srv_stop(self, request, response):
        response.success, response.message = True, self.core.stop()
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ inputs
    def _on_command(self, msg: bytes) -> None:
        got = self.decode("rotor command", self._read_command, msg)
        if got is None:
            return
        t_ns, w = got
        self.core.note_command(t_ns * 1e-9)  # a repeated stamp is not counted twice
        if self.join.add("command", t_ns, w, wall_now(), open_period=False):
            self.get_logger().info(f"commands are back (t = {t_ns * 1e-9:.3f} s): waited for again")
        if t_ns <= self.join.last_ns:
            # a re-sent command of the period just processed (lockstep heal) or a late one
            key = "duplicate_commands" if t_ns == self.join.last_ns else "late_commands"
            self.node_counters[key] += 1
            return
        if self.lockstep and self.join.open_ns == t_ns:
            self._process(t_ns)

    def _take_imu(self) -> None:
        """The IMU samples that have arrived, to the rate watchdog (the rule judges it one period
        late, at t_k - T_s, so the samples of period k need only be there by period k + 1)."""
        for msg in self.imu.take():
            self._on_imu(msg)

    def _on_imu(self, msg: bytes) -> None:
        # the stamp only: 4 samples per period
        try:
            t_ns = cv.stamp_from_cdr(msg)
        except ValueError:
            self.node_counters["rejected_imu"] += 1
            return
        self.core.note_imu(t_ns * 1e-9)

    def _on_clock(self, msg: bytes) -> None:
        t_ns = cv.clock_from_cdr(msg)
        if t_ns <= self.join.last_ns:
            # already processed (a command came before the clock), or the simulator re-sent the
            # period (lockstep heal): send that period's speeds again
            self.replay.replay(t_ns)
            return
        self.join.open(t_ns, wall_now())
        t = t_ns * 1e-9
        if (not self.lockstep or not self.join.up["command"] or self.join.has("command", t_ns)
                or self.core.stale(t) or not self.core.takes_commands()):
            self._process(t_ns)

    def _on_wall_timer(self) -> None:
        t_ns = self.join.open_ns
        if t_ns is None or not self.join.expire(wall_now()):
            return  # no period waiting for its command, or not for long enough
        self.node_counters["held_commands"] += 1
        self.get_logger().warning(f"no command for t = {t_ns * 1e-9:.3f} s within "
                                  f"{self.join.waited(wall_now()):.3f} s: holding the last one; "
                                  f"not waiting for commands until one comes", throttle_duration_sec=1.0)
        self._process(t_ns)

    # ------------------------------------------------------------------ the period
    def _process(self, t_ns: int) -> None:
        self._take_imu()
        if self.lockstep:
            got = self.join.newest_at("command", t_ns)
            cmd = got[1] if got is not None and got[0] == t_ns else None
        else:  # real time: the newest command that has arrived (usually the one of t_{k-1}), taken once
            got = self.join.latest["command"]  # (the join's pending ones: only those stamped after t_k)
            cmd = got[1] if got is not None and self._rt_command_ns < got[0] <= t_ns else None
            self._rt_command_ns = got[0] if cmd is not None else self._rt_command_ns
        self.join.drop_through(t_ns)
        speeds = self.core.period(t_ns * 1e-9, cmd)
        for j, w in enumerate(speeds, start=1):
            self.replay.publish(t_ns, self.pub, self._speeds_cdr(t_ns + j * self.dt_ns, w))
        events, self.core.events = self.core.events, []
        for ev in events:
            if ev.kind == "rotor_failure":  # the control report (latched) for the nmpc's supervisor
                rotor, t_detect = self.core.failure
                self.pub_failure.publish(cv.rotor_failure_to_msg(cv.sec_to_ns(t_detect), rotor,
                                                                 speeds[-1, rotor], self.names))
        for ev in events:  # (one call site per severity: rclpy's logger requires it)
            if ev.level == "ERROR":
                self.get_logger().error(ev.text)
            elif ev.level == "WARN":
                self.get_logger().warning(ev.text)
            else:
                self.get_logger().info(ev.text)
        if events or self.core.counters["periods"] % self.config["diagnostics_every"] == 0:
            self._publish_diagnostics(t_ns)

    def _publish_diagnostics(self, t_ns: int) -> None:
        core = self.core
        if core.state == WATCHDOG:
            level = "ERROR"
            text = f"input watchdog: no command for {core.command_age_s(t_ns * 1e-9):.3f} s, rotors ramped down"
        elif core.state == RUNNING:
            level, text = "OK", "running"
        else:
            level, text = "WARN", core.state
        low = [wd for wd in (core.imu_rate, core.command_rate) if wd.low]
        if low:
            level = "ERROR"
            text = "; ".join([text] + [f"rate watchdog: {wd.describe()}" for wd in low])
        esc = core.esc
        values = dict(self.counters, replays=self.replay.replays, state=core.state, armed=esc.armed,
                      speed_min_hz=float(esc.speed_hz.min()), speed_max_hz=float(esc.speed_hz.max()),
                      esc_rejected=esc.rejected_commands,
                      imu_rate_hz=core.imu_rate.rate_hz, imu_rate_nominal_hz=core.imu_rate.params.nominal_rate_hz,
                      command_rate_hz=core.command_rate.rate_hz,
                      command_rate_nominal_hz=core.command_rate.params.nominal_rate_hz)
        if core.rotor_loss is not None:
            values["fault_steps"] = core.rotor_loss.steps_affected
        statuses = [(f"{self.NAME}: esc", level, text, values)]
        if core.failure is not None:
            rotor, t_detect = core.failure
            statuses.append((ROTOR_FAILURE_STATUS, "ERROR",
                             f"rotor {rotor} (0-based, {self.names[rotor]}) failed: measured speed off the "
                             f"commanded one", {"failed_rotor": rotor, "t_detect_s": t_detect}))
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, statuses))


def main(args=None):
    return c.run_node(RotorcraftNode, args)


if __name__ == "__main__":
    main()
