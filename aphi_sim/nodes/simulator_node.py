"""The simulator node: the MuJoCo core at 1 kHz, owner of /clock (see aphi_msgs_doc/README.md).

Per control period T_s (n = T_s / dt physics steps) the node publishes, for the period just
simulated, every IMU and F/T sample, any motion capture delivered, the ground truth of the last
step and then ``/clock`` = t_k.  Rotor speeds come from the rotorcraft node as one JointState per
physics step, stamped with the end of the step; the speed stamped t_k + j dt is applied over
[t_k + (j-1) dt, t_k + j dt) (the rotorcraft node is the ESC).

Modes (``sim.mode``):
- lockstep: period k+1 is simulated as soon as the speed stamped t_k + T_s has arrived (messages of
  one writer arrive in order, so all n speeds of the period are there).  After
  ``sim.lockstep_timeout`` wall seconds without it the missing speeds are held (the last one
  applied) and the timeout is counted.
- realtime: a wall timer steps every T_s / ``sim.real_time_factor``; speeds missing at the tick
  are held and counted as deadline misses.  The first ``sim.realtime_warmup`` periods are stepped
  as the chain completes each, at most one per tick, before the wall clock anchors
  (:mod:`aphi_ros.rt_start`: the rotorcraft's speeds and the nmpc's command, read through a polled
  reader during the warm-up; a period overdue stops the node with an error); every period on the
  wall clock is accounted in :mod:`aphi_ros.deadlines` (tick lateness, round trip, misses).

``sim.rotor_input = hover`` applies the hover speeds open loop (no rotorcraft; estimator tests);
the lockstep barrier is then pom's odometry stamped t_k.

The node starts (publishes t = 0) once every lockstep topic of the contract has its documented
endpoints among ``sim.graph_nodes`` (``sim.wait_for_graph``; with ``sim.wait_for_recorder`` also
the recorder's subscription of every published topic), and this node's own writers and reader
are matched to those peers (not only listed in the graph: aphi_ros/matching.py), plus
``sim.start_delay`` seconds.

Sensor faults (``sim.faults``, ``NAME@T[:DURATION]``; the simulator's faults in aphi_faults'
routing table): applied to each physics step's samples by :class:`aphi_faults.SensorFaults`, the
object the in-process loop uses, so deterministic in lockstep.  A dropped pose is not published;
a NaN sample is, encoded with ``allow_nonfinite=True`` (the encoders refuse non-finite values
otherwise), so the receivers' rejection sees it.
The ground truth of every period is kept and written to ``sim.truth_log`` when the node stops
(aphi_sim/core/truth_log.py): the lossless record graph runs are judged on.
"""
from __future__ import annotations

import time

import numpy as np
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from geometry_msgs.msg import PoseStamped, WrenchStamped
from diagnostic_msgs.msg import DiagnosticArray

from aphi_ros import conversions as cv
import aphi_faults as fl
from aphi_base.params import robot_from_params, sensors_from_params, world_from_params
from aphi_ros import node as c
from aphi_base.errors import ConfigError
from aphi_msgs_doc.contract import NODES, RECORDER_NODE, load_contract, node_fqn, relative_name
from aphi_ros.deadlines import DeadlineLog
from aphi_ros.matching import unmatched
from aphi_ros.rt_start import RealtimeStart
from aphi_ros.tf_live import LiveTf
from aphi_base.scene_frames import static_transforms
from aphi_sim.core.plant import disturbances_from_params, plant_from_params, plant_robot
from aphi_sim.core.truth_log import TruthLog

FIRST_PERIOD_TIMEOUT_S = 30.0
"""Lockstep timeout of the first period (wall s): the controller's first step is slow once."""
GATE_REPORT_S = 30.0
"""Wall s between two start-gate reports of the endpoints it still waits for."""
TICK_PHASE_TOLERANCE = 0.1
"""Real-time mode: the fraction of a wall period a tick may come before the schedule's time for it
(the error of the phase estimate: a timer tick is never early).  A tick later than its time by
less than a period is still that period's; later than that, the timer skipped one: catch-up."""
MAX_CATCH_UP_PERIODS = 25
"""Real-time mode: most periods stepped in one timer tick (0.1 s of simulated time at T_s = 4 ms)."""


class SimulatorNode(c.AphiNode):
    NAME = "simulator"
    SECTIONS = ("robot", "sensors", "world", "contact", "sim", "nmpc.T_s", "nmpc.controller", "plant", "disturbances")
    USE_SIM_TIME = False  # the simulator is the clock; its stamps are the simulated time itself

    def build(self, params):
        src = c.source(self.NAME)
        sensors = sensors_from_params(params, src)
        s = params["sim"]
        return dict(
            robot=robot_from_params(params, src), sensors=sensors.noiseless() if s["noiseless"] else sensors,
            world=world_from_params(params, src), T_s=params["nmpc"]["T_s"], controller=params["nmpc"]["controller"],
            mode=s["mode"], seed=s["seed"], duration=s["duration"], rotor_input=s["rotor_input"],
            lockstep_timeout=s["lockstep_timeout"], resend_after=s["resend_after"], rtf=s["real_time_factor"],
            start_delay=s["start_delay"], wait_for_graph=s["wait_for_graph"], wait_for_recorder=s["wait_for_recorder"], graph_nodes=_graph_nodes(s["graph_nodes"], src),
            diagnostics_every=s["diagnostics_every"], realtime_warmup=s["realtime_warmup"],
            faults=fl.parse_fault_parameter(s["faults"], self.NAME, src), truth_log=s["truth_log"],
            plant=plant_from_params(params, src), disturbances=disturbances_from_params(params, src),
        )

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        from aphi_sim.core.simulator import Simulator

        cfg = self.config
        self.robot = cfg["robot"]
        plant = cfg["plant"]  # the simulated robot (the model's unless the scenario's plant departs)
        self.sim = Simulator(plant_robot(self.robot, plant), cfg["world"], cfg["sensors"], seed=cfg["seed"],
                             com_offset_m=plant.com_offset_m, disturbances=cfg["disturbances"])
        self.sim.reset(cfg["seed"])
        self.dt_ns = cv.sec_to_ns(self.sim.dt)
        self.n_sub = int(round(cfg["T_s"] / self.sim.dt))
        self.period_ns = self.n_sub * self.dt_ns
        self.n_rotors = self.robot.rotors.count
        self.hover_speed = self.sim.hover_speed_hz.copy()
        self.last_speed = self.hover_speed.copy()
        self.mode = cfg["mode"]
        s_imu, s_ft = cfg["sensors"].imu, cfg["sensors"].ft
        self._imu_std = (s_imu.accel_noise_mps2, s_imu.gyro_noise_radps)
        self._imu_cdr = cv.ImuCdr(cv.FRAME_BODY, *self._imu_std).cdr  # 4 samples per period: laid out once
        self._ft_cdr = cv.WrenchCdr(cv.FRAME_EE).cdr
        self._read_speeds = cv.RotorSpeedsCdr(cv.rotor_names(self.n_rotors)).read  # 4 per period
        del s_ft
        self.faults = fl.SensorFaults(cfg["faults"])
        self._nan_faults = any(f.name in ("imu_nan", "ft_nan") for f in cfg["faults"])
        if cfg["faults"]:
            self.get_logger().warning(f"fault injection: {', '.join(str(f) for f in cfg['faults'])}")
        self.t_ns = 0                 # time of the state the last batch described
        self.started = False
        self.waiting_since = None     # wall time the last batch was published (lockstep)
        self.speeds: dict[int, np.ndarray] = {}
        self.counters = dict(periods=0, lockstep_timeouts=0, deadline_misses=0, held_steps=0,
                             resends=0, catch_up_periods=0, nonfinite_truth=0)
        self._batch: list = []        # (publisher, bytes) of the last batch, re-sent by the lockstep heal
        self._sent_at = 0.0           # wall time the last batch was (re-)sent
        self._wall0 = None
        self._tick0 = None            # real time: wall time of the tick before the first one
        self._periods0 = 0            # real time: periods stepped before the wall clock anchored (warm-up)
        self._tick_phase = None       # real time: the wall timer's phase, from the warm-up's ticks (s)
        self.truth_log = TruthLog() if cfg["truth_log"] else None
        self.deadlines = DeadlineLog(self.period_ns, cfg["T_s"] / cfg["rtf"]) if self.mode == "realtime" else None

        self.pub_clock = self.publisher(Clock, c.T.clock)
        self.pub_imu = self.publisher(Imu, c.T.imu)
        self.pub_mocap = self.publisher(PoseStamped, c.T.mocap)
        self.pub_ft = self.publisher(WrenchStamped, c.T.ft_raw)
        self.pub_truth = self.publisher(Odometry, c.T.truth_odometry)
        self.pub_truth_w = self.publisher(WrenchStamped, c.T.truth_contact_wrench)
        self.pub_truth_d = self.publisher(WrenchStamped, c.T.truth_disturbance)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self._own = {relative_name(t): ("pub", p) for t, p in (
            (c.T.clock, self.pub_clock), (c.T.imu, self.pub_imu), (c.T.mocap, self.pub_mocap),
            (c.T.ft_raw, self.pub_ft), (c.T.truth_odometry, self.pub_truth),
            (c.T.truth_contact_wrench, self.pub_truth_w), (c.T.diagnostics, self.pub_diag))}
        """{topic: ('pub' | 'sub', endpoint)}: the endpoints whose matching the start gate checks."""
        if cfg["rotor_input"] == "measured":
            sub = self.subscription(JointState, c.T.rotor_measured, self._on_speed, raw=True)
            self._own[relative_name(c.T.rotor_measured)] = ("sub", sub)
        elif self.mode == "lockstep":
            sub = self.subscription(Odometry, c.T.pom_odometry, self._on_barrier_odom, raw=True)
            self._own[relative_name(c.T.pom_odometry)] = ("sub", sub)
        self.rt_start, self._command_reader = self._realtime_start()
        self._expected = self._expected_endpoints()
        self.tf = LiveTf.create(self)  # None without tf2_ros (the venv): the recorder derives /tf
        if self.tf is not None:
            self.tf.send_static(static_transforms(self.robot, cfg["world"]))
        self._ready_at = None
        self._gate_report_at = time.monotonic() + GATE_REPORT_S
        self.create_timer(0.1, self._on_wall_timer)  # start gate and lockstep timeout (wall clock)
        if self.mode == "realtime":
            self.create_timer(cfg["T_s"] / cfg["rtf"], self._on_realtime_tick)
        self.get_logger().info(f"MuJoCo at {1 / self.sim.dt:.0f} Hz, {self.n_sub} steps per period, mode {self.mode}, "
                               f"rotor input {cfg['rotor_input']}, seed {cfg['seed']}")

    # ------------------------------------------------------------------ real-time start
    def _realtime_start(self):
        """Real time: the warm-up (:class:`aphi_ros.rt_start.RealtimeStart`) and, with the rotorcraft
        in the loop, a polled reader of the nmpc's commands it waits for (checked by the start gate,
        destroyed after the warm-up); (None, None) in lockstep."""
        cfg = self.config
        if self.mode != "realtime":
            return None, None
        measured = cfg["rotor_input"] == "measured"
        start = RealtimeStart(cfg["realtime_warmup"], self.period_ns, cfg["lockstep_timeout"], FIRST_PERIOD_TIMEOUT_S,
                              need_command=measured)
        if not (measured and cfg["realtime_warmup"] > 0):
            return start, None
        reader = self.polled(JointState, c.T.rotor_command)
        self._own[relative_name(c.T.rotor_command)] = ("sub", reader)
        return start, reader

    def _warmup_tick(self, now: float) -> None:
        """A wall tick of the warm-up: step the next period if the chain has completed the last
        one (at most one per tick); re-send the last batch every ``sim.resend_after`` while it waits
        (the lockstep heal, :meth:`_resend`: a reader matched late gets the period, and a node whose
        inputs all came late steps on the re-sent ones); stop with an error past the bound."""
        st = self.rt_start
        if st.wall_start is None:
            st.begin(self._wall0)
        self._note_tick_phase(now)
        if self._command_reader is not None:
            for msg in self._command_reader.take():
                try:
                    st.note_command(cv.stamp_from_cdr(msg))
                except ValueError:
                    pass
        complete = self.config["rotor_input"] == "hover" or (self.t_ns + self.period_ns) in self.speeds
        if st.missing(self.t_ns, complete):
            error = st.overdue(self.t_ns, complete, now)
            if error is not None:
                self.get_logger().error(error)
                self.exit_code, self.finished = 1, True
            elif now - self._sent_at > self.config["resend_after"]:
                self._resend()  # the lockstep heal: a reader that lost the period's first messages
            return
        self._advance()
        if st.step(time.monotonic()):
            self.get_logger().info(f"real-time start: {st.stepped} warm-up periods in "
                                   f"{st.wall_end - st.wall_start:.2f} s; the wall clock anchors at "
                                   f"t = {self.t_ns * 1e-9:.3f} s")
            if self._command_reader is not None:
                self._command_reader.destroy()

    def _note_tick_phase(self, now: float) -> None:
        """The wall timer's phase (s): the earliest of its ticks on the lattice of wall periods (a
        tick is never early, only late), so that a late anchor tick does not shift the schedule
        (every later tick would look early against the schedule, and a jittered one could be taken
        for the next period's: a double step and a miss)."""
        period_wall = self.config["T_s"] / self.config["rtf"]
        if self._tick_phase is None:
            self._tick_phase = now
        else:
            k = round((now - self._tick_phase) / period_wall)
            self._tick_phase = min(self._tick_phase, now - k * period_wall)

    # ------------------------------------------------------------------ start gate
    def _expected_endpoints(self):
        """{topic relative to the namespace: (publishers, subscribers)} the gate waits for, nodes
        fully qualified in this node's namespace (a graph of another namespace never completes
        this one's gate): every lockstep topic's endpoints, and with the recorder its
        subscription of every published topic (:func:`aphi_ros.matching.expected_peers`)."""
        if not self.config["wait_for_graph"]:
            return {}
        peers = self.expected_peers()
        exp = load_contract().expected({"nmpc.controller": self.config["controller"]},
                                       nodes=set(self.config["graph_nodes"]) | {self.NAME})
        recorder = frozenset({node_fqn(RECORDER_NODE, self.get_namespace())}) if self.config["wait_for_recorder"] else frozenset()
        out = {}
        for name, spec in exp.items():
            if self.config["rotor_input"] == "hover" and name == c.T.rotor_measured:
                continue
            if spec.lockstep and spec.publishers and spec.subscribers:
                out[relative_name(name)] = peers[relative_name(name)]
            elif recorder and spec.publishers:
                out[relative_name(name)] = (frozenset(), recorder)  # observers' topics: only the recorder's
        return out

    def _graph_complete(self) -> bool:
        return not self._missing_endpoints(first_only=True)

    def _missing_endpoints(self, first_only: bool = False) -> list[str]:
        """The expected endpoints the graph does not show yet ('topic: pub|sub /ns/node'), and
        those of this node's own endpoints not matched yet to the peers the contract expects
        (:func:`aphi_ros.matching.unmatched`: a reader the graph lists may not be matched)."""
        missing = []
        for topic, (pubs, subs) in self._expected.items():
            have_p = {node_fqn(i.node_name, i.node_namespace) for i in self.get_publishers_info_by_topic(topic)}
            have_s = {node_fqn(i.node_name, i.node_namespace) for i in self.get_subscriptions_info_by_topic(topic)}
            missing += [f"{topic}: pub {n}" for n in sorted(pubs - have_p)]
            missing += [f"{topic}: sub {n}" for n in sorted(subs - have_s)]
            role, endpoint = self._own.get(topic, (None, None))
            # every endpoint the graph lists is a peer to match: DDS counts the matched ones, and an
            # observer's (the launcher's /clock watch) would otherwise stand in for a node not matched yet
            if role == "pub":
                text = unmatched(topic, role, endpoint.get_subscription_count(), subs | have_s, have_s)
            elif role == "sub":
                text = unmatched(topic, role, endpoint.get_publisher_count(), pubs | have_p, have_p)
            missing += [text] if role is not None and text is not None else []
            if missing and first_only:
                break
        return missing

    def _on_wall_timer(self) -> None:
        now = time.monotonic()
        if not self.started:
            if self._ready_at is None:
                if self._graph_complete():
                    self._ready_at = now + self.config["start_delay"]
                elif now >= self._gate_report_at:  # say what the start gate still waits for
                    self._gate_report_at = now + GATE_REPORT_S
                    missing = self._missing_endpoints()
                    self.get_logger().info(f"start gate: waiting for {len(missing)} endpoints: "
                                           f"{', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}")
                return
            if now >= self._ready_at:
                self.started = True
                self._wall0 = now
                self.get_logger().info("graph complete: publishing t = 0")
                first = self.faults.apply(self.sim.last_output)
                self._publish_batch([first], first.truth.body_collision)
            return
        timeout = self.config["lockstep_timeout"]
        if self.counters["periods"] == 0:
            timeout = max(timeout, FIRST_PERIOD_TIMEOUT_S)
        if self.mode != "lockstep" or self.waiting_since is None or self.finished:
            return
        if now - self.waiting_since > timeout:
            self.counters["lockstep_timeouts"] += 1
            self._advance()
        elif now - self._sent_at > self.config["resend_after"]:
            self._resend()

    def _resend(self) -> None:
        """The lockstep heal: publish the last batch again (see :class:`aphi_ros.node.Replay`).

        A message lost between two nodes (in practice only at t = 0, when a reader may not have
        matched its writer yet although the graph API already lists both) stalls the loop; the
        nodes that processed the batch drop the duplicates and re-send their recorded outputs, so
        the period completes with the same data and the run stays deterministic."""
        self.counters["resends"] += 1
        self._sent_at = time.monotonic()
        self.get_logger().warning(f"no rotor speeds for t = {self.t_ns * 1e-9:.3f} s after "
                                  f"{self._sent_at - self.waiting_since:.1f} s: re-sending the period",
                                  throttle_duration_sec=5.0)
        for pub, data in self._batch:
            pub.publish(data)

    # ------------------------------------------------------------------ inputs
    def _on_speed(self, msg: bytes) -> None:
        got = self.decode("rotor speeds", self._read_speeds, msg)
        if got is None:
            return
        t_ns, w = got
        if self.deadlines is not None:  # real time: the round trip of the chain (aphi_ros/deadlines.py)
            self.deadlines.speed_arrived(t_ns, time.monotonic())
        if t_ns <= self.t_ns:
            return  # late: that period was already simulated with held speeds
        self.speeds[t_ns] = w
        if self.mode == "lockstep" and self.started and t_ns == self.t_ns + self.period_ns:
            self._advance()

    def _on_barrier_odom(self, msg: bytes) -> None:
        try:
            t_ns = cv.stamp_from_cdr(msg)
        except ValueError:
            return
        if self.started and t_ns == self.t_ns:
            self._advance()

    def _on_realtime_tick(self) -> None:
        """Keep simulated time on the wall clock: step every period that is due by now.

        A timer tick can come late (a busy core); the periods it missed are stepped at once, and
        each of them whose speeds are not there yet counts as a deadline miss (``catch_up_periods``
        counts the extra periods), so simulated time never drifts behind the wall clock.  Before
        that, the warm-up's ticks (:meth:`_warmup_tick`); the schedule anchors at its end."""
        if not self.started or self.finished or not self.context.ok():
            return
        now = time.monotonic()
        if not self.rt_start.done:
            self._warmup_tick(now)
            return
        period_wall = self.config["T_s"] / self.config["rtf"]
        if self._tick0 is None:  # the schedule is anchored on the timer's own ticks, so a tick a
            nominal = now  # little early or late is still the period it is for (the phase: warm-up's ticks)
            if self._tick_phase is not None:
                nominal = self._tick_phase + round((now - self._tick_phase) / period_wall) * period_wall
            self._tick0 = nominal - period_wall
            self._periods0 = self.counters["periods"]  # (after the warm-up's)
        due = int((now - self._tick0) / period_wall + TICK_PHASE_TOLERANCE)  # a tick late by less than a
        behind = due - (self.counters["periods"] - self._periods0)  # period is still its own period's
        for i in range(min(behind, MAX_CATCH_UP_PERIODS)):
            if i:
                self.counters["catch_up_periods"] += 1
            self._advance()
            due_wall = self._tick0 + (self.counters["periods"] - self._periods0) * period_wall
            self.deadlines.stepped(self.t_ns, due_wall, time.monotonic())
            if self.finished:
                return

    # ------------------------------------------------------------------ stepping
    def _advance(self) -> None:
        if self.finished:
            return
        missing = 0
        hover = self.config["rotor_input"] == "hover"
        collisions = self.sim.body_collision_steps
        rows = []
        for j in range(1, self.n_sub + 1):
            if hover:
                w = self.hover_speed
            else:
                w = self.speeds.pop(self.t_ns + j * self.dt_ns, None)
                if w is None:
                    missing += 1
                    w = self.last_speed
            self.last_speed = w
            rows.append(w)
        outs = [self.faults.apply(out) for out in self.sim.step_period(rows)]  # the last step's truth
        if missing:
            self.counters["held_steps"] += missing
            if self.mode == "realtime":
                self.counters["deadline_misses"] += 1
                self.deadlines.missed(self.t_ns)  # (the period's start: t_ns advances below)
        self.t_ns += self.period_ns
        for k in [k for k in self.speeds if k <= self.t_ns]:
            del self.speeds[k]
        self.counters["periods"] += 1
        self._publish_batch(outs, self.sim.body_collision_steps > collisions)

    def _publish_batch(self, outs, collided: bool) -> None:
        # Messages go out serialized (conversions.*_to_cdr: the same bytes as the message objects,
        # without building them).  Ground truth is for observers only: it is built and published
        # every period while someone subscribes (a recorder, a test) and skipped otherwise; it is not
        # part of the loop, so the lockstep heal does not re-send it.
        batch = self._batch = []

        def send(pub, data) -> None:
            batch.append((pub, data))
            pub.publish(data)

        nan = self._nan_faults  # (the finiteness check only when a fault can make a sample NaN)
        for out in outs:
            if out.imu is not None:
                t, f, w = cv.sec_to_ns(out.imu.t), out.imu.specific_force_body, out.imu.angular_rate_body
                send(self.pub_imu, _nonfinite_imu_cdr(t, f, w, *self._imu_std) if nan and not _finite(f, w)
                     else self._imu_cdr(t, f, w))
            if out.mocap is not None:
                send(self.pub_mocap, cv.pose_to_cdr(cv.sec_to_ns(out.mocap.t_capture), out.mocap.p_world_body,
                                                    out.mocap.q_world_body, cv.FRAME_WORLD))
            if out.ft is not None:
                t, f, tq = cv.sec_to_ns(out.ft.t), out.ft.force_ee, out.ft.torque_ee
                send(self.pub_ft, _nonfinite_wrench_cdr(t, f, tq) if nan and not _finite(f, tq)
                     else self._ft_cdr(t, f, tq))
        tr = outs[-1].truth
        if self.truth_log is not None:
            self.truth_log.append(self.t_ns, tr, collided)
        self.waiting_since = self._sent_at = time.monotonic()
        send(self.pub_clock, cv.clock_to_cdr(self.t_ns))
        # the observers' messages after /clock: the chain's period starts while they are built
        self._publish_truth(tr)
        if self.counters["periods"] % self.config["diagnostics_every"] == 0:
            self._publish_diagnostics()
        dur = self.config["duration"]
        if dur > 0 and self.t_ns >= cv.sec_to_ns(dur):
            self.finished = True
            self.get_logger().info(f"scenario complete at t = {self.t_ns * 1e-9:.3f} s: {self.counters}, "
                                   f"real-time factor {self.real_time_factor():.2f}")

    def _publish_truth(self, tr) -> None:
        """The ground truth of t_k for observers (best effort); a state gone non-finite (a diverged
        run) cannot be a message: it is in the truth log only, and counted."""
        try:
            if self.pub_truth.get_subscription_count():
                self.pub_truth.publish(cv.odometry_to_cdr(self.t_ns, tr.p_world_body, tr.q_world_body,
                                                          tr.v_world_body, tr.omega_body))
            if self.tf is not None and _finite(tr.p_world_body, tr.q_world_body):
                self.tf.send_odometry(self.t_ns, tr.p_world_body, tr.q_world_body, estimate=False)
            if self.pub_truth_w.get_subscription_count():
                self.pub_truth_w.publish(cv.wrench_to_cdr(self.t_ns, tr.f_contact_surface, (0.0, 0.0, 0.0),
                                                          cv.FRAME_SURFACE))
            if tr.f_disturbance_world is not None and self.pub_truth_d.get_subscription_count():
                self.pub_truth_d.publish(cv.wrench_to_cdr(self.t_ns, tr.f_disturbance_world, (0.0, 0.0, 0.0),
                                                          cv.FRAME_WORLD))
        except ValueError as e:
            self.counters["nonfinite_truth"] += 1
            self.get_logger().error(f"ground truth at t = {self.t_ns * 1e-9:.3f} s not published: {e}",
                                    throttle_duration_sec=1.0)

    def on_exit(self) -> None:
        """Write the truth log (``sim.truth_log``) when the run ends."""
        if self.truth_log is not None and len(self.truth_log):
            path = self.truth_log.save(self.config["truth_log"])
            self.get_logger().info(f"ground truth of {len(self.truth_log)} periods written to {path}")

    def run_stats(self) -> dict:
        """The counters at exit (``aphi bench --graph``); in real time also the per-period
        accounting (:meth:`aphi_ros.deadlines.DeadlineLog.summary`)."""
        out = {"counters": dict(self.counters)}
        if self.deadlines is not None:
            out["realtime"] = {**self.deadlines.summary(), **self.rt_start.summary(),
                               "scheduler": getattr(self, "rt_applied", None)}
        return out

    def real_time_factor(self) -> float:
        if self._wall0 is None:
            return 0.0
        wall = time.monotonic() - self._wall0
        return self.t_ns * 1e-9 / wall if wall > 0 else 0.0

    def _publish_diagnostics(self) -> None:
        k = self.counters
        level = "OK" if k["lockstep_timeouts"] == 0 and k["deadline_misses"] == 0 else "WARN"
        values = dict(k, rejected_speeds=self.rejected["rotor speeds"], t=self.t_ns * 1e-9,
                      real_time_factor=self.real_time_factor(),
                      thrust_violations=self.sim.thrust_violations, contact_steps=self.sim.contact_steps,
                      body_collision_steps=self.sim.body_collision_steps,
                      **{f"injected_{name}": n for name, n in self.faults.injected.items()})
        self.pub_diag.publish(cv.diagnostics_to_msg(self.t_ns, [(f"{self.NAME}: {self.mode}", level,
                                                                 f"t = {self.t_ns * 1e-9:.3f} s", values)]))


def _graph_nodes(names, source: str) -> list[str]:
    """``sim.graph_nodes``: nodes of the topic contract; empty = all of them."""
    unknown = [n for n in names if n not in NODES]
    if unknown:
        raise ConfigError(source, "sim.graph_nodes", list(names), f"node names of the topic contract, {list(NODES)}")
    return list(names) if names else list(NODES)


def _finite(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.isfinite(a).all() and np.isfinite(b).all())


def _nonfinite_imu_cdr(t_ns: int, specific_force_body, angular_rate_body, accel_std: float, gyro_std: float) -> bytes:
    """A fault-injected IMU sample with non-finite values (F_B: m/s^2, rad/s), serialized as it is."""
    return cv.imu_to_cdr(t_ns, specific_force_body, angular_rate_body, cv.FRAME_BODY, accel_std, gyro_std,
                         allow_nonfinite=True)


def _nonfinite_wrench_cdr(t_ns: int, force_ee, torque_ee) -> bytes:
    """A fault-injected F/T sample with non-finite values (N, N m in F_E), serialized as it is."""
    return cv.wrench_to_cdr(t_ns, force_ee, torque_ee, cv.FRAME_EE, allow_nonfinite=True)


def main(args=None):
    return c.run_node(SimulatorNode, args)


if __name__ == "__main__":
    main()
