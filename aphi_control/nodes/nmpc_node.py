"""The nmpc node: one of the controllers (``nmpc.controller``: cascaded, impedance, hybrid, admittance).

Per period t_k it joins pom's odometry, ft_bridge's contact force and the reference horizon
(maneuver's desired horizon, or the admittance node's reference for ``cascaded``; the predictive
``admittance`` controller takes the desired horizon and its ``admittance.*`` M, D, K), all stamped
t_k (:class:`aphi_ros.lockstep.PeriodJoin`), runs one RTI step of
:class:`~aphi_control.core.controllers.NmpcController` inside the
:class:`~aphi_control.core.safety.SafetySupervisor` (the in-process loop runs the same two objects)
with the period's simulated time as its clock, and publishes:

- ``/aphi/rotorcraft/command`` (rotor speeds in Hz, stamped t_k, applied over [t_k, t_k + T_s));
  a non-finite command is never published (``unpublished_commands``; the rotorcraft holds);
- ``/aphi/nmpc/prediction`` (the predicted end-effector path) while someone listens;
- ``/aphi/nmpc/steps``: the solver record of every step (layout in aphi_msgs_doc/topics.yaml,
  :mod:`aphi_ros.step_records`), every ``nmpc_node.diagnostics_every`` steps and when it stops;
- ``/aphi/nmpc/disturbance_estimate`` (with ``nmpc.disturbance_observer`` on: the observer's
  estimate of each step, force and torque in F_W; :mod:`aphi_control.core.disturbance_observer`);
- ``/diagnostics`` (``nmpc: <controller>``, monitoring) on the same schedule and at once on every
  event (a supervisor mode change, a stream going down or back, a change of the step status).

Control inputs besides the joined streams: ``/aphi/pom/estimate_valid`` (pom's validity, the
newest value applies to the next step; the supervisor ignores an invalid flag during its start-up
settle, ``nmpc_node.validity_settle``) and ``/aphi/rotorcraft/rotor_failure`` (the supervisor's
safe retract).  The safety thresholds are ``nmpc_node.*`` (:class:`~aphi_control.core.safety.SafetyParams`).

Lockstep: a period is stepped as soon as every input stream that is up has its message of t_k;
a stream silent for ``nmpc_node.input_timeout`` wall seconds (``first_input_timeout`` for the first
period) is marked down and the period is stepped with its newest message (the supervisor then
judges it stale).  Real time: a step runs when the odometry arrives, with the newest force and
reference, and on ``/clock`` = t_k for the period t_{k-1} if its odometry never came.
Injected faults (``nmpc_node.faults``): ``qp_fail`` and ``command_stall`` (aphi_faults).
The solver (C code, cached in ~/.cache/aphi) is built in the constructor, never in a callback.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Float64MultiArray
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_ros import conversions as cv
from aphi_control.core import disturbance_observer as dob
from aphi_control.core import dynamics as dyn
from aphi_control.core.controllers import NmpcController
from aphi_control.core.nmpc_config import admittance_from_params, nmpc_from_params
from aphi_base.params import robot_from_params, surface_from_params
from aphi_base.rotation import euler_to_matrix, quat_to_matrix
from aphi_control.core.safety import MODE_HOLD, MODE_NOMINAL, MODE_SAFE_RETRACT, SafetySupervisor, safety_params_from
from aphi_control.core.state import ControllerInput, controller_input_from_body
from aphi_base.trajectory import ReferenceHorizon
import aphi_faults as fl
from aphi_ros import node as c
from aphi_ros.lockstep import PeriodJoin, Replay, wall_now
from aphi_ros.step_records import FIELDS as STEP_FIELDS, step_row

ODOMETRY, FORCE, REFERENCE = "odometry", "force", "reference"
STREAMS = (ODOMETRY, FORCE, REFERENCE)


def node_faults_from_params(value, source: str) -> list:
    """``nmpc_node.faults`` -> [FaultSpec] of the faults this node injects (aphi_faults.routing)."""
    return fl.parse_fault_parameter(value, NmpcNode.NAME, source)


class NmpcNode(c.AphiNode):
    NAME = "nmpc"
    SECTIONS = ("robot", "nmpc", "admittance", "nmpc_node", "sim.mode", "world.wall", "world.default_extent",
                "world.surfaces")

    def build(self, params):
        src = c.source(self.NAME)
        q = params["nmpc_node"]
        return dict(robot=robot_from_params(params, src), nmpc=nmpc_from_params(params, src),
                    admittance=admittance_from_params(params, src),
                    diagnostics_every=q["diagnostics_every"], publish_prediction=q["publish_prediction"],
                    mode=self.sim_mode(params), input_timeout=q["input_timeout"],
                    first_input_timeout=q["first_input_timeout"], faults=node_faults_from_params(q["faults"], src),
                    safety=safety_params_from(params, src), surface=surface_from_params(params, src))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.robot, self.nmpc = cfg["robot"], cfg["nmpc"]
        surface = cfg["surface"]  # R_S of the model, the switch; the safe retract along -y_S
        # compiles (or loads the cache); M, D, K are read by the predictive admittance only
        self.controller = NmpcController(self.robot, self.nmpc, surface.R_world_surface,
                                         admittance=cfg["admittance"] if self.nmpc.controller == "admittance"
                                         else None, surface_mu=surface.friction,
                                         surface_point_m=surface.point_m)
        self._layout = self.controller.rti.layout  # the prediction's attitude block (Euler angles or q)
        self._att_end = self._layout.ATT.stop
        self.faulty = fl.FaultyController(self.controller, cfg["faults"])
        self.supervisor = SafetySupervisor(self.faulty, dataclasses.replace(
            cfg["safety"], surface_normal_world=tuple(float(x) for x in surface.normal_world)))
        self.stall = fl.CommandStall(cfg["faults"])
        self.o_be = self.robot.o_body_ee_array
        self.names = cv.rotor_names(self.robot.rotors.count)
        self._command_cdr = cv.RotorSpeedsCdr(self.names).cdr
        self.period_ns = cv.sec_to_ns(self.nmpc.T_s)
        self.lockstep = cfg["mode"] == "lockstep"
        self.join = PeriodJoin(STREAMS, cfg["input_timeout"], cfg["first_input_timeout"])
        self.pom_valid = True        # pom's newest validity (/aphi/pom/estimate_valid)
        self.stats = dict(steps=0, unpublished_commands=0, t_solve_max_ms=0.0, t_solve_sum_ms=0.0,
                          stalled_commands=0, stream_returns=0)
        self.last_result = None
        self.replay = Replay()
        self.step_rows: list[np.ndarray] = []   # the steps since the last /aphi/nmpc/steps message
        self._reported = (MODE_NOMINAL, ())   # (mode, streams down) at the last diagnostics
        self._last_status = "ok"
        self._event = False
        ref_topic = c.T.reference if self.nmpc.controller == "cascaded" else c.T.desired
        self.pub_cmd = self.publisher(JointState, c.T.rotor_command)
        self.pub_path = self.publisher(Path, c.T.prediction)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self.pub_steps = self.publisher(Float64MultiArray, c.T.nmpc_steps)
        self.pub_dist = self.publisher(WrenchStamped, c.T.disturbance_estimate)  # sends with the observer on
        self.subscription(Odometry, c.T.pom_odometry, self._on_odom, raw=True)
        self.subscription(WrenchStamped, c.T.contact_wrench, self._on_force, raw=True)
        self.subscription(MultiDOFJointTrajectory, ref_topic, self._on_ref, raw=True)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)
        self.subscription(Bool, c.T.estimate_valid, self._on_validity)
        self.subscription(JointState, c.T.rotor_failure, self._on_rotor_failure)
        if self.lockstep:
            period = min(0.25, max(0.01, 0.25 * cfg["input_timeout"]))
            self._wall = RosClock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(period, self._on_wall_timer, clock=self._wall)
        qp, blas = self.controller.qp_info
        faults = ", ".join(str(f) for f in cfg["faults"]) or "none"
        self.get_logger().info(f"controller {self.nmpc.controller}, N = {self.nmpc.N}, T_st = {self.nmpc.T_st} s, "
                               f"QP {qp} ({blas}), reference from {ref_topic}, injected faults: {faults}")

    # ------------------------------------------------------------------ inputs
    def _now_wall(self) -> float:
        return wall_now()

    def _add(self, stream: str, t_ns: int, value) -> None:
        if self.join.add(stream, t_ns, value, self._now_wall(), open_period=self.lockstep):
            self.stats["stream_returns"] += 1
            self._event = True
            self.get_logger().info(f"{stream} is back (stamp t = {t_ns * 1e-9:.3f} s): waited for again")

    def _on_odom(self, msg) -> None:
        got = self.decode("odometry", cv.odometry_from_cdr, msg)
        if got is None:
            return
        t_ns, p, q, v, w = got
        if t_ns <= self.join.last_ns:
            if t_ns == self.join.last_ns:  # pom re-sent the odometry of the period just stepped (lockstep heal)
                self.replay.replay(t_ns)
            self._add(ODOMETRY, t_ns, (p, q, v, w))
            return
        self._add(ODOMETRY, t_ns, (p, q, v, w))
        if self.lockstep:
            self._try()
        elif self._realtime_started():
            self.join.open(t_ns, self._now_wall())
            self._step_period(*self.join.take())

    def _realtime_started(self) -> bool:
        """Real time: the first step waits until every stream has delivered once (the odometry
        comes first; a step before the first force or reference would find them 'stale' and
        latch the safe retract at t = 0).  The rotorcraft holds the hover speeds meanwhile."""
        return all(self.join.latest[s] is not None for s in self.join.streams)

    def _on_force(self, msg) -> None:
        self._on_joined(FORCE, self.decode("contact force", cv.wrench_from_cdr, msg, cv.FRAME_SURFACE))

    def _on_ref(self, msg) -> None:
        self._on_joined(REFERENCE, self.decode("reference horizon", self._horizon, msg))

    def _on_joined(self, stream: str, got) -> None:
        """A decoded force or reference (stamp first, value second), or None: joined for its period."""
        if got is None:
            return
        self._add(stream, got[0], got[1])
        if self.lockstep:
            self._try()

    def _on_clock(self, msg) -> None:
        t_ns = self.decode("clock", cv.clock_from_cdr, msg)
        if t_ns is None:
            return
        if not self.lockstep:
            prev = t_ns - self.period_ns
            if prev > self.join.last_ns and prev >= 0 and self._realtime_started():
                # the odometry of t_{k-1} never came
                self.join.open(prev, self._now_wall())
                self._step_period(*self.join.take())
            return
        if t_ns <= self.join.last_ns:
            if t_ns == self.join.last_ns and not self.join.up[ODOMETRY]:
                self.replay.replay(t_ns)  # the lockstep heal without pom: answer the re-sent clock
            return
        self.join.open(t_ns, self._now_wall())
        self._try()

    def _horizon(self, msg) -> tuple:
        """A reference horizon of this controller's length (ValueError otherwise)."""
        t_ns, ref = cv.horizon_from_cdr(msg)
        if ref.N != self.nmpc.N:
            raise ValueError(f"{ref.N + 1} points, the controller needs {self.nmpc.N + 1}")
        return t_ns, ref

    def _on_validity(self, msg: Bool) -> None:
        self.pom_valid = bool(msg.data)

    def _on_rotor_failure(self, msg: JointState) -> None:
        got = self.decode("rotor failure report", cv.rotor_failure_from_msg, msg, self.names)
        if got is None:
            return
        t_ns, rotor, _speed = got
        if self.supervisor.failed_rotor is None and self.supervisor.safety_counters.rotor_failures == 0:
            self.get_logger().error(f"rotor failure reported (rotor {rotor}, t = {t_ns * 1e-9:.3f} s): safe retract")
            self.supervisor.notify_rotor_failure(t_ns * 1e-9, rotor)
            self._event = True

    def _try(self) -> None:
        if self.join.ready():
            self._step_period(*self.join.take())

    def _on_wall_timer(self) -> None:
        down = self.join.expire(self._now_wall())
        if not down:
            return
        t = self.join.open_ns
        self._event = True
        self.get_logger().warning(f"no {', '.join(down)} for t = {t * 1e-9:.3f} s within the input timeout: "
                                  f"marked down (not waited for until it comes back)")
        self._step_period(*self.join.take())

    # ------------------------------------------------------------------ the step
    def _input(self, got, valid: bool) -> tuple[ControllerInput, float, ReferenceHorizon]:
        """(controller input, force time s, reference) from the newest message of every stream."""
        force = got[FORCE]
        f, force_t = (np.asarray(force[1], dtype=float), force[0] * 1e-9) if force else (np.zeros(3), -math.inf)
        odom = got[ODOMETRY]
        if odom is not None:
            p, q, v, w = odom[1]
            inp = controller_input_from_body(odom[0] * 1e-9, p, v, q, w, f, self.o_be, valid=valid)
        else:  # nothing ever estimated: a non-finite input, which the supervisor holds on
            nan3 = np.full(3, np.nan)
            inp = ControllerInput(t=math.nan, p_world_ee=nan3, v_world_ee=nan3.copy(), eta=nan3.copy(),
                                  omega_body=nan3.copy(), f_contact_surface=f, valid=False)
        if got[REFERENCE] is not None:
            ref = got[REFERENCE][1]
        else:  # no reference ever: a stale hover horizon (the supervisor retracts)
            p0 = inp.p_world_ee if np.isfinite(inp.p_world_ee).all() else np.zeros(3)
            ref = ReferenceHorizon.hold(p0, 0.0, self.nmpc.N, self.nmpc.T_st, t0=-math.inf)
        return inp, force_t, ref

    def _step_period(self, t_ns: int, got) -> None:
        inp, force_t, ref = self._input(got, self.pom_valid)
        t = t_ns * 1e-9
        res = self.supervisor.step(inp, ref, now=t, force_t=force_t)
        self.last_result = res
        st = self.stats
        st["steps"] += 1
        st["t_solve_max_ms"] = max(st["t_solve_max_ms"], res.t_solve_ms)
        st["t_solve_sum_ms"] += res.t_solve_ms
        self.step_rows.append(step_row(t_ns, res, self.supervisor.mode))
        if self.stall.blocks(t):
            st["stalled_commands"] += 1  # injected command_stall: stepped, not published
        else:
            try:  # the last guard: the converter refuses a non-finite command
                cmd = self._command_cdr(t_ns, res.rotor_speed_cmd_hz)
            except ValueError as e:
                st["unpublished_commands"] += 1
                self.get_logger().error(f"command not published: {e}", throttle_duration_sec=1.0)
            else:
                self.replay.publish(t_ns, self.pub_cmd, cmd)
        if getattr(res, "disturbance_estimate", None) is not None:
            self._publish_disturbance(t_ns, inp, res.disturbance_estimate)
        X = res.X_pred
        if (self.config["publish_prediction"] and X.shape[0] == self.nmpc.N + 1
                and self.pub_path.get_subscription_count() and np.all(np.isfinite(X[:, :self._att_end]))):
            self.pub_path.publish(cv.path_to_cdr(t_ns, self.nmpc.T_st, X[:, dyn.P], self._layout.euler_angles(X)))
        state = (self.supervisor.mode, tuple(self.join.down()))
        if res.status != self._last_status:  # e.g. a failed QP and the step after it: exact times on record
            self._last_status = res.status
            self._event = True
        if state != self._reported:
            self._event = True
            if state[0] != self._reported[0]:
                self.get_logger().warning(f"t = {t:.3f} s: supervisor {self._reported[0]} -> {state[0]}"
                                          + (f" ({self.supervisor.safe_reason})" if state[0] == MODE_SAFE_RETRACT
                                             else ""))
        if len(self.step_rows) >= self.config["diagnostics_every"]:
            self._publish_steps()
        if self._event or st["steps"] % self.config["diagnostics_every"] == 1:
            self._publish_diagnostics(t_ns, res)

    def _publish_disturbance(self, t_ns: int, inp, estimate) -> None:
        """The observer's estimate of this step, force and torque in F_W (/aphi/nmpc/disturbance_estimate)."""
        R = quat_to_matrix(inp.q_world_body) if inp.q_world_body is not None else euler_to_matrix(inp.eta)
        force, torque = dob.estimate_in_world(estimate, R)
        try:
            self.pub_dist.publish(cv.wrench_to_cdr(t_ns, force, torque, cv.FRAME_WORLD))
        except ValueError as e:  # a non-finite attitude: not a message
            self.get_logger().error(f"disturbance estimate not published: {e}", throttle_duration_sec=1.0)

    def _publish_steps(self) -> None:
        if self.step_rows:
            self.pub_steps.publish(cv.rows_to_msg(np.array(self.step_rows), STEP_FIELDS))
            self.step_rows = []

    def run_stats(self) -> dict:
        """The supervisor's counters and mode at exit (``aphi bench --graph``)."""
        sup = self.supervisor
        return {"counters": {**self.stats, **sup.counters.as_dict()}, "mode": sup.mode,
                "safe_reason": sup.safe_reason, "t_safe_entry_s": sup.t_safe_entry}

    def on_exit(self) -> None:
        """At the end of a run: the step records not yet published, so a recording has every
        step (the launcher stops the recorder after the nodes)."""
        self._publish_steps()

    def _publish_diagnostics(self, t_ns, res) -> None:
        st, sup, join = self.stats, self.supervisor, self.join
        self._event = False
        down = join.down()
        self._reported = (sup.mode, tuple(down))
        if sup.mode == MODE_SAFE_RETRACT:
            level = "ERROR"
        elif sup.mode == MODE_HOLD or down or res.status != "ok" or st["unpublished_commands"]:
            level = "WARN"
        else:
            level = "OK"
        values = dict(status=res.status, qp_status=res.qp_status, qp_iterations=res.qp_iterations, kappa=res.kappa,
                      fallback=res.fallback or "none", t_solve_ms=res.t_solve_ms, t_lin_ms=res.t_lin_ms,
                      t_qp_ms=res.t_qp_ms, t_solve_max_ms=st["t_solve_max_ms"],
                      t_solve_mean_ms=st["t_solve_sum_ms"] / max(1, st["steps"]),
                      unpublished_commands=st["unpublished_commands"], rejected_msgs=sum(self.rejected.values()),
                      replays=self.replay.replays, **sup.counters.as_dict())
        values.update(
            mode=sup.mode, safe_reason=sup.safe_reason or "none",
            t_safe_entry_s=sup.t_safe_entry if sup.t_safe_entry is not None else "none",
            t_bad_since_s=sup.bad_since if sup.bad_since is not None else "none",
            failed_rotor=sup.failed_rotor if sup.failed_rotor is not None else "none",
            pom_valid=self.pom_valid,
            estimate_age_ms=1e3 * sup.last_estimate_age_s,
            reference_age_ms=1e3 * sup.last_reference_age_s, force_age_ms=1e3 * sup.last_force_age_s,
            inputs_down=",".join(down) or "none", skipped_periods=join.skipped_periods,
            stalled_commands=st["stalled_commands"], stream_returns=st["stream_returns"],
            injected_qp_failures=self.faulty.injected_qp_failures,
            **{f"{s}_down_events": n for s, n in join.down_events.items()})
        message = res.status if sup.mode == MODE_NOMINAL else f"{sup.mode}: {sup.safe_reason or res.status}"
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: {self.nmpc.controller}", level,
                                                           message, values)]))


def main(args=None):
    return c.run_node(NmpcNode, args)


if __name__ == "__main__":
    main()
