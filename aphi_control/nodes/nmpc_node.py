"""The nmpc node: one of the three controllers (``nmpc.controller``: cascaded, impedance, hybrid).

For every period t_k it joins pom's odometry, ft_bridge's contact force and the reference horizon
(maneuver's desired horizon, or the admittance node's reference for ``cascaded``), all stamped
t_k, runs one RTI step of :class:`~aphi_control.core.controllers.NmpcController` inside the
:class:`~aphi_control.core.safety.SafetySupervisor` and publishes the rotor speed command stamped
t_k (applied by the rotorcraft over [t_k, t_k + T_s)), the predicted end-effector path and, every
``nmpc_node.diagnostics_every`` periods and at once on every event (a supervisor mode change, a
stream going down or coming back, a rotor-failure report, a change of the step status), the
diagnostics.
The diagnostics also carry the per-step record of every step since the previous publication
(keys ``steps_t_ns``, ``steps_t_solve_ms``, ``steps_t_lin_ms``, ``steps_t_qp_ms``, ``steps_kappa``,
``steps_qp_iterations``, ``steps_status``: comma-separated, one entry per step, oldest first), so
a recording has the solve time, kappa and status of every control step at the 10 Hz rate
(:mod:`aphi.experiments.graph_log` reads them back); the steps after the last
publication are sent when the node stops (:meth:`NmpcNode.on_exit`).  The solver (C code, cached in ~/.cache/aphi) is built in
the constructor, never in a callback.

The period and the bounded wait (lockstep).  A period t_k opens with ``/clock`` = t_k (or the first
input stamped t_k).  It is stepped as soon as every input stream that is *up* has its message
stamped t_k, so a normal run is deterministic exactly as before.  A stream that has not delivered
within ``nmpc_node.input_timeout`` wall seconds (``first_input_timeout`` for the very first
period) is marked *down* (WARN, counted) and the period is stepped with the newest message of
that stream; a down stream is not waited for until any message of it arrives again, so an outage
costs one wall timeout, not one per period.  The timeout (1.5 s) is longer than the simulator's
``sim.resend_after`` (1 s: the lockstep heal re-sends a lost message first) and shorter than the
rotorcraft's ``command_timeout`` (2 s: the command still arrives before the rotorcraft holds).
In real-time mode a step runs when the odometry arrives (newest force and reference), and on
``/clock`` = t_k for the period t_{k-1} if its odometry never came.

Safety (issue 6; thresholds ``nmpc_node.*``, see :class:`~aphi_control.core.safety.SafetyParams`):
the supervisor's clock is the period's simulated time t_k.

- estimate older than ``max_estimate_age`` (20 ms; pom dead or late), or flagged invalid: hold the
  last command, after ``hold_time`` (0.1 s) safe_retract (retract 0.3 m from the wall in 2 s and
  hover; latched).  With no fresh estimate the retract holds the last command (see safety.py).
- validity comes from pom's /diagnostics status ``pom: estimate`` (value ``valid``, else the level:
  OK = valid, WARN/ERROR = invalid).  A status stamped t_s applies to the periods after t_s (never
  to t_s itself, whose step may already have run): the arrival order of the status and the
  period's inputs then cannot change a run.  The validity check arms :data:`VALIDITY_SETTLE_S`
  after the first step: pom's estimate converges from its initialisation first (seen: valid at
  t = 0, invalid from 4 to 16 ms while the initial velocity covariance inflates the position std
  past the 2 mm bound, valid again after the next motion-capture pose), which is not a loss of the
  estimate, and the in-process loop flies through it too.  The estimate's age is watched from the
  start.
- reference older than ``max_reference_age`` (50 ms; maneuver or admittance dead): safe_retract
  at once, the controller flies the supervisor's retract horizon on the live estimate.
- contact force older than ``max_force_age`` (20 ms; ft_bridge dead): safe_retract at once and the
  force is taken as 0 (out of contact): without force feedback contact control is blind, and a
  frozen push force would keep a contact-mode controller pushing.  (Both act with a good estimate;
  when pom dies, ft_bridge's force stops with it and the estimate's hold comes first.)
- rotor failure: the status ``rotorcraft: rotor failure`` (level ERROR, values ``failed_rotor``
  0-based and ``t_detect_s``) on /diagnostics calls ``notify_rotor_failure``: safe_retract.
- solver failures fall back inside the controller (``nmpc.fallback``); a non-finite command is
  replaced by the supervisor and, as the last guard, never published (the converter refuses it,
  ``unpublished_commands`` counts it, the rotorcraft holds).

Injected faults (``nmpc_node.faults``, a list of ``NAME@T[:DURATION]``, see aphi_faults/):
``qp_fail`` (the QPs of the covered steps count as failed) and ``command_stall`` (the covered
periods are stepped but their commands are not published: the rotorcraft's input watchdog must
catch it).  Any other fault name is a parameter error.
"""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_ros import conversions as cv
from aphi_control.core import dynamics as dyn
from aphi_control.core.controllers import NmpcController
from aphi_control.core.nmpc_config import nmpc_from_params
from aphi_base.params import robot_from_params
from aphi_control.core.safety import MODE_HOLD, MODE_NOMINAL, MODE_SAFE_RETRACT, SafetySupervisor, safety_params_from
from aphi_control.core.state import ControllerInput, controller_input_from_body
from aphi_base.trajectory import ReferenceHorizon
import aphi_faults as fl
from aphi_ros import node as c

ODOMETRY, FORCE, REFERENCE = "odometry", "force", "reference"
STREAMS = (ODOMETRY, FORCE, REFERENCE)
POM_STATUS = "pom: estimate"
ROTOR_FAILURE_STATUS = "rotorcraft: rotor failure"
_WATCHED = (POM_STATUS.encode(), ROTOR_FAILURE_STATUS.encode())
_TRUE = ("true", "1", "yes")
_FALSE = ("false", "0", "no")


# --------------------------------------------------------------------------- pure helpers (no rclpy)


def estimate_validity(statuses: dict) -> bool | None:
    """pom's validity from ``cv.diagnostics_from_msg`` output; None if it has no ``pom: estimate``.

    The value ``valid`` decides ('True' / 'False'); without it, level OK is valid and WARN /
    ERROR / STALE invalid."""
    st = statuses.get(POM_STATUS)
    if st is None:
        return None
    level, _message, values = st
    v = str(values.get("valid", "")).strip().lower()
    if v in _TRUE:
        return True
    if v in _FALSE:
        return False
    return level == "OK"


def rotor_failure(statuses: dict) -> tuple[int | None, float | None] | None:
    """(failed rotor 0-based or None, t_detect_s or None) of an ERROR ``rotorcraft: rotor failure``
    status, None without one (or at another level)."""
    st = statuses.get(ROTOR_FAILURE_STATUS)
    if st is None or st[0] != "ERROR":
        return None
    values = st[2]
    try:
        rotor = int(values["failed_rotor"])
    except (KeyError, ValueError):
        rotor = None
    try:
        t = float(values["t_detect_s"])
        t = t if math.isfinite(t) else None
    except (KeyError, ValueError):
        t = None
    return rotor, t


def node_faults_from_params(value, source: str) -> list:
    """``nmpc_node.faults`` -> [FaultSpec] of the faults this node injects (aphi_faults.routing)."""
    return fl.parse_fault_parameter(value, NmpcNode.NAME, source)


class PeriodJoin:
    """The lockstep join of the nmpc's input streams per period, with a bounded wall wait.

    Pure bookkeeping (wall times are passed in, no rclpy).  A period opens on :meth:`open`
    (``/clock``) or on the first input stamped after the last stepped period; a newer period
    opening while one is still open abandons the older one (``skipped_periods``: the rotorcraft
    has moved on).  :meth:`ready`: every stream that is up has its message of the open period.
    :meth:`expire`: after the wait, the streams still missing go down.  :meth:`take` closes the
    period and returns the newest message of every stream (None if it never delivered).
    """

    def __init__(self, timeout_s: float, first_timeout_s: float, streams=STREAMS) -> None:
        if not (timeout_s > 0 and first_timeout_s > 0):
            raise ValueError(f"PeriodJoin: timeouts must be > 0 s, got {timeout_s}, {first_timeout_s}")
        self.timeout_s, self.first_timeout_s = float(timeout_s), float(first_timeout_s)
        self.streams = tuple(streams)
        self.pending: dict[str, dict[int, object]] = {s: {} for s in self.streams}
        self.latest: dict[str, tuple[int, object] | None] = {s: None for s in self.streams}
        self.up = {s: True for s in self.streams}
        self.down_events = {s: 0 for s in self.streams}
        self.last_ns = -1
        """The last period taken (ns)."""
        self.open_ns: int | None = None
        self.open_wall = 0.0
        self.skipped_periods = 0

    def open(self, t_ns: int, wall: float) -> None:
        """Period ``t_ns`` has begun (its ``/clock``, or an input of it)."""
        if t_ns <= self.last_ns or (self.open_ns is not None and t_ns <= self.open_ns):
            return
        if self.open_ns is not None:
            self.skipped_periods += 1
        self.open_ns, self.open_wall = t_ns, wall

    def add(self, stream: str, t_ns: int, value, wall: float, open_period: bool = True) -> bool:
        """Take a message of ``stream`` stamped ``t_ns`` (and open its period unless told not to);
        True if the stream was down and is back."""
        back = not self.up[stream]
        self.up[stream] = True
        latest = self.latest[stream]
        if latest is None or t_ns >= latest[0]:
            self.latest[stream] = (t_ns, value)
        if t_ns > self.last_ns:
            self.pending[stream][t_ns] = value
            if open_period:
                self.open(t_ns, wall)
        return back

    def ready(self) -> bool:
        t = self.open_ns
        return t is not None and all(t in self.pending[s] for s in self.streams if self.up[s])

    def expire(self, wall: float) -> list[str]:
        """The streams marked down because the open period waited longer than the timeout."""
        t = self.open_ns
        limit = self.first_timeout_s if self.last_ns < 0 else self.timeout_s
        if t is None or wall - self.open_wall <= limit:
            return []
        down = [s for s in self.streams if self.up[s] and t not in self.pending[s]]
        for s in down:
            self.up[s] = False
            self.down_events[s] += 1
        return down

    def take(self) -> tuple[int, dict[str, tuple[int, object] | None]]:
        """Close the open period: (t_k ns, {stream: (stamp ns, value) of its newest message or None})."""
        t = self.open_ns
        if t is None:
            raise RuntimeError("PeriodJoin.take: no open period")
        got = {}
        for s in self.streams:
            msg = self.pending[s].get(t)
            got[s] = (t, msg) if msg is not None else self.latest[s]
            for k in [k for k in self.pending[s] if k <= t]:
                del self.pending[s][k]
        self.last_ns, self.open_ns = t, None
        return t, got

    def down(self) -> list[str]:
        return [s for s in self.streams if not self.up[s]]


# --------------------------------------------------------------------------- the node


class NmpcNode(c.AphiNode):
    NAME = "nmpc"
    SECTIONS = ("robot", "nmpc", "nmpc_node", "sim.mode")

    def build(self, params):
        src = c.source(self.NAME)
        q = params["nmpc_node"]
        return dict(robot=robot_from_params(params, src), nmpc=nmpc_from_params(params, src),
                    diagnostics_every=q["diagnostics_every"], publish_prediction=q["publish_prediction"],
                    mode=self.sim_mode(params), input_timeout=q["input_timeout"],
                    first_input_timeout=q["first_input_timeout"], faults=node_faults_from_params(q["faults"], src),
                    safety=safety_params_from(params, src))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.robot, self.nmpc = cfg["robot"], cfg["nmpc"]
        self.controller = NmpcController(self.robot, self.nmpc)  # compiles (or loads the cache)
        self.faulty = fl.FaultyController(self.controller, cfg["faults"])
        self.supervisor = SafetySupervisor(self.faulty, cfg["safety"])
        self.stall = fl.CommandStall(cfg["faults"])
        self.o_be = self.robot.o_body_ee_array
        self.names = cv.rotor_names(self.robot.rotors.count)
        self.period_ns = cv.sec_to_ns(self.nmpc.T_s)
        self.lockstep = cfg["mode"] == "lockstep"
        self.join = PeriodJoin(cfg["input_timeout"], cfg["first_input_timeout"])
        self.validity: list[tuple[int, bool]] = []   # (stamp ns, valid) of pom's statuses, by stamp
        self.pom_valid = True        # pom's last applicable status
        self.estimate_valid = True   # what the supervisor is given
        self.stats = dict(steps=0, unpublished_commands=0, rejected_msgs=0, t_solve_max_ms=0.0, t_solve_sum_ms=0.0,
                          stalled_commands=0, stream_returns=0)
        self.last_result = None
        self.replay = c.Replay()
        self.step_records: list[tuple] = []   # (t_ns, t_solve, t_lin, t_qp, kappa, qp_iterations, status)
        self._reported = (MODE_NOMINAL, ())   # (mode, streams down) at the last diagnostics
        self._last_status = "ok"
        self._event = False
        ref_topic = c.REFERENCE if self.nmpc.controller == "cascaded" else c.DESIRED
        self.pub_cmd = self.publisher(JointState, c.ROTOR_CMD)
        self.pub_path = self.publisher(Path, c.PREDICTION)
        self.pub_diag = self.publisher(DiagnosticArray, c.DIAGNOSTICS)
        self.subscription(Odometry, c.POM_ODOM, self._on_odom, raw=True)
        self.subscription(WrenchStamped, c.CONTACT, self._on_force, raw=True)
        self.subscription(MultiDOFJointTrajectory, ref_topic, self._on_ref, raw=True)
        self.subscription(Clock, c.CLOCK, self._on_clock, raw=True)
        self.subscription(DiagnosticArray, c.DIAGNOSTICS, self._on_diagnostics, raw=True)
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
        return c.WallTimer.now()

    def _reject(self, what, e) -> None:
        self.stats["rejected_msgs"] += 1
        self.get_logger().warning(f"rejected {what}: {e}", throttle_duration_sec=1.0)

    def _add(self, stream: str, t_ns: int, value) -> None:
        if self.join.add(stream, t_ns, value, self._now_wall(), open_period=self.lockstep):
            self.stats["stream_returns"] += 1
            self._event = True
            self.get_logger().info(f"{stream} is back (stamp t = {t_ns * 1e-9:.3f} s): waited for again")

    def _on_odom(self, msg) -> None:
        try:
            t_ns, p, q, v, w = cv.odometry_from_cdr(msg)
        except ValueError as e:
            return self._reject("odometry", e)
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
        try:
            t_ns, f, _ = cv.wrench_from_cdr(msg, cv.FRAME_SURFACE)
        except ValueError as e:
            return self._reject("contact force", e)
        self._add(FORCE, t_ns, f)
        if self.lockstep:
            self._try()

    def _on_ref(self, msg) -> None:
        try:
            t_ns, ref = cv.horizon_from_cdr(msg)
        except ValueError as e:
            return self._reject("reference horizon", e)
        if ref.N != self.nmpc.N:
            return self._reject("reference horizon", f"{ref.N + 1} points, the controller needs {self.nmpc.N + 1}")
        self._add(REFERENCE, t_ns, ref)
        if self.lockstep:
            self._try()

    def _on_clock(self, msg) -> None:
        try:
            t_ns = cv.clock_from_cdr(msg)
        except ValueError as e:
            return self._reject("clock", e)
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

    def _on_diagnostics(self, msg: bytes) -> None:
        if not any(name in msg for name in _WATCHED):
            return  # cheap: most diagnostics are other nodes' (and our own)
        try:
            t_ns = cv.stamp_from_cdr(msg)
            statuses = cv.diagnostics_from_msg(deserialize_message(msg, DiagnosticArray))
        except (ValueError, TypeError, RuntimeError) as e:
            return self._reject("diagnostics", e)
        valid = estimate_validity(statuses)
        if valid is not None:
            self.validity.append((t_ns, valid))
            self.validity.sort(key=lambda x: x[0])
        failure = rotor_failure(statuses)
        if failure is not None and self.supervisor.failed_rotor is None \
                and self.supervisor.safety_counters.rotor_failures == 0:
            rotor, t_detect = failure
            t = t_detect if t_detect is not None else t_ns * 1e-9
            self.get_logger().error(f"rotor failure reported (rotor {rotor}, t = {t:.3f} s): safe retract")
            self.supervisor.notify_rotor_failure(t, rotor)
            self._event = True

    def _valid_at(self, t_ns: int) -> bool:
        """The estimate's validity for period t_ns: pom's last status stamped before t_ns, once the
        check is armed (module doc)."""
        valid, keep = self.pom_valid, 0
        for i, (t, v) in enumerate(self.validity):
            if t >= t_ns:
                break
            valid, keep = v, i
        del self.validity[:keep]
        self.pom_valid = valid
        return valid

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
        self.estimate_valid = self._valid_at(t_ns)
        inp, force_t, ref = self._input(got, self.estimate_valid)
        t = t_ns * 1e-9
        res = self.supervisor.step(inp, ref, now=t, force_t=force_t)
        self.last_result = res
        st = self.stats
        st["steps"] += 1
        st["t_solve_max_ms"] = max(st["t_solve_max_ms"], res.t_solve_ms)
        st["t_solve_sum_ms"] += res.t_solve_ms
        self.step_records.append((t_ns, res.t_solve_ms, res.t_lin_ms, res.t_qp_ms, res.kappa, res.qp_iterations,
                                  res.status))
        if self.stall.blocks(t):
            st["stalled_commands"] += 1  # injected command_stall: stepped, not published
        else:
            try:  # the last guard: the converter refuses a non-finite command
                cmd = cv.rotor_speeds_to_cdr(t_ns, res.rotor_speed_cmd_hz, self.names)
            except ValueError as e:
                st["unpublished_commands"] += 1
                self.get_logger().error(f"command not published: {e}", throttle_duration_sec=1.0)
            else:
                self.replay.publish(t_ns, self.pub_cmd, cmd)
        X = res.X_pred
        if (self.config["publish_prediction"] and X.shape[0] == self.nmpc.N + 1
                and self.pub_path.get_subscription_count() and np.all(np.isfinite(X[:, :9]))):
            self.pub_path.publish(cv.path_to_cdr(t_ns, self.nmpc.T_st, X[:, dyn.P], X[:, dyn.ETA]))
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
        if self._event or st["steps"] % self.config["diagnostics_every"] == 1:
            self._publish_diagnostics(t_ns, res)

    def on_exit(self) -> None:
        """At the end of a run: publish the step records since the last diagnostics, so a
        recording has every step (the launcher stops the recorder after the nodes)."""
        if self.step_records and self.last_result is not None:
            self._publish_diagnostics(self.step_records[-1][0], self.last_result)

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
                      unpublished_commands=st["unpublished_commands"], rejected_msgs=st["rejected_msgs"],
                      replays=self.replay.replays, **sup.counters.as_dict())
        values.update(
            mode=sup.mode, safe_reason=sup.safe_reason or "none",
            t_safe_entry_s=sup.t_safe_entry if sup.t_safe_entry is not None else "none",
            t_bad_since_s=sup.bad_since if sup.bad_since is not None else "none",
            failed_rotor=sup.failed_rotor if sup.failed_rotor is not None else "none",
            estimate_valid=self.estimate_valid, pom_valid=self.pom_valid,
            estimate_age_ms=1e3 * sup.last_estimate_age_s,
            reference_age_ms=1e3 * sup.last_reference_age_s, force_age_ms=1e3 * sup.last_force_age_s,
            inputs_down=",".join(down) or "none", skipped_periods=join.skipped_periods,
            stalled_commands=st["stalled_commands"], stream_returns=st["stream_returns"],
            injected_qp_failures=self.faulty.injected_qp_failures,
            **{f"{s}_down_events": n for s, n in join.down_events.items()})
        values.update(step_record_values(self.step_records))
        self.step_records = []
        message = res.status if sup.mode == MODE_NOMINAL else f"{sup.mode}: {sup.safe_reason or res.status}"
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: {self.nmpc.controller}", level,
                                                           message, values)]))


STEP_KEYS = ("steps_t_ns", "steps_t_solve_ms", "steps_t_lin_ms", "steps_t_qp_ms", "steps_kappa",
             "steps_qp_iterations", "steps_status")
"""The per-step diagnostic keys, in the order of a step record."""


def step_record_values(records) -> dict[str, str]:
    """[(t_ns, t_solve_ms, t_lin_ms, t_qp_ms, kappa, qp_iterations, status)] -> {key: 'a,b,...'}."""
    cols = list(zip(*records)) if records else [()] * len(STEP_KEYS)
    fmt = (str, "{:.4f}".format, "{:.4f}".format, "{:.4f}".format, str, str, str)
    return {key: ",".join(f(v) for v in col) for key, f, col in zip(STEP_KEYS, fmt, cols)}


def main(args=None):
    return c.run_node(NmpcNode, args)


if __name__ == "__main__":
    main()
