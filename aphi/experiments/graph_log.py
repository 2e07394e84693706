"""A graph run's MCAP recording -> the :class:`~aphi.harness.ClosedLoopLog` of the harness.

``log_from_mcap(path, robot, nmpc_T_s)`` samples the recorded topics on the control grid
t_k = k T_s (integer nanoseconds, the stamps the lockstep handshake joins on), so
:func:`~aphi.experiments.metrics.compute_metrics` and the figures work on a graph run
exactly as on an in-process one.  Field by field (topics of aphi_msgs_doc/topics.yaml, decoded
with :mod:`aphi_ros.conversions`):

==================  ==========================================================================
field               source (message stamped t_k unless said otherwise)
==================  ==========================================================================
p_world_ee,         the simulator's truth log (DIR/truth.npz, every period, lossless; without it
v_world_ee, eta,    /aphi/sim/truth/odometry, best effort): body pose and twist -> tip with o_BE
omega_body          (:func:`~aphi_control.core.state.ee_from_body`), ZYX angles, omega in F_B;
                    a state gone non-finite stays NaN (a diverged run is never cut short)
f_contact_truth     the truth log (else /aphi/sim/truth/contact_wrench), F_S
f_contact_meas      /aphi/ft_bridge/contact_wrench (F_S, what the nmpc node joined for t_k)
p_des, eta_ref,     first point of /aphi/maneuver/desired (joint end_effector; joint
f_ref               contact_force for f_ref)
p_ref, v_ref        first point of /aphi/admittance/reference for ``cascaded``, else of desired
gamma_cmd           /aphi/rotorcraft/command: gamma = c_f w^2 (w in Hz)
gamma_prev          the previous recorded command; before the first one the controller's
                    initial command, the hover thrusts (NmpcController starts from them)
u, u_lo, u_hi       (gamma_cmd - gamma_prev) / T_s; thrust_rate_bounds(gamma_prev)
thrust_applied      /aphi/rotorcraft/measured: c_f w^2 of the speed stamped t_k (the speed over
                    the physics step ending at t_k, as the harness's truth.thrust_n)
t_solve_ms, t_lin,  /aphi/nmpc/steps: the nmpc node's record of every step (layout in
t_qp, kappa,        aphi_msgs_doc/topics.yaml, :mod:`aphi_ros.step_records`)
qp_iterations,
status, u_solver
phase               /diagnostics ``maneuver: phase``: the latest phase stamped <= t_k
body_collision      the truth log (a main-body contact in the period); without it /diagnostics
                    ``simulator: <mode>`` body_collision_steps (a cumulative count at 10 Hz:
                    the step of the diagnostic where it grew is marked)
estimate_valid      /aphi/pom/odometry stamped t_k exists (the graph's nmpc does not use a
                    validity flag; pom's own ``valid`` is on its 10 Hz diagnostics)
wall_time_s         t / real_time_factor of the simulator's last diagnostic (the caller may
                    replace it with the launcher's clock_wall_time_s)
counters            the controller counters of the last ``nmpc: <controller>`` diagnostic
==================  ==========================================================================

Missing data is NaN (arrays), ``"unreported"`` (status) or ``"unknown"`` (phase), counted in
``GraphRecording.missing``; nothing is invented except the documented gamma_prev and, on request
(``scenario=``), the desired point and phase of the first steps the recorder missed (pure
functions of the scenario).  The rules in full: docs/RECORDING.md.
"""
from __future__ import annotations

import importlib
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aphi_msgs_doc.contract import TOPICS as T
from aphi_ros import conversions as cv
from aphi_ros import step_records
from aphi_sim.core.truth_log import TRUTH_LOG_FILE, load_truth_log
from aphi_base.rotation import quat_to_euler, quat_to_matrix
from aphi_base.rotor_limits import thrust_rate_bounds
from aphi_control.core.state import ee_from_body
from aphi.harness import ClosedLoopLog

TRUTH_ODOM = T.truth_odometry
TRUTH_WRENCH = T.truth_contact_wrench
CONTACT = T.contact_wrench
POM_ODOM = T.pom_odometry
DESIRED = T.desired
REFERENCE = T.reference
ROTOR_CMD = T.rotor_command
ROTOR_MEAS = T.rotor_measured
STEPS = T.nmpc_steps
DIAGNOSTICS = T.diagnostics
TOPICS = (TRUTH_ODOM, TRUTH_WRENCH, CONTACT, POM_ODOM, DESIRED, REFERENCE, ROTOR_CMD, ROTOR_MEAS, STEPS, DIAGNOSTICS)
UNREPORTED = "unreported"
HOLD_PREFIX = "hold_"
"""Status prefix of the safety supervisor's held steps (aphi_control.core.safety STATUS_HOLD_*)."""
UNKNOWN_PHASE = "unknown"


class GraphLogError(RuntimeError):
    """The recording cannot give a log (missing file, no ground truth)."""


@dataclass
class GraphRecording:
    """What :func:`read_mcap` returns."""

    log: ClosedLoopLog
    diagnostics: dict = field(default_factory=dict)
    """{status name: {key: value}} of the last diagnostic of every status name."""
    counts: dict = field(default_factory=dict)
    """{topic: messages read}."""
    missing: dict = field(default_factory=dict)
    """{field: number of control steps without data}."""
    history: dict = field(default_factory=dict)
    """{status name: [(stamp ns, {key: value, 'level': ..., 'message': ...}), ...]} in stamp order."""
    nonfinite_commands: int = 0
    """Recorded /aphi/rotorcraft/command messages with a non-finite speed."""
    truth_from_log: bool = False
    """Ground truth came from the simulator's truth log (lossless), not from the recording."""


def _msg_class(schema_name: str):
    pkg, _, name = schema_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _iter_raw(path: Path, topics):
    """(topic, schema name, stamp ns or None, CDR bytes) in log order for ``topics``.

    The stamp is read from the serialized header without deserialising: every stamped message
    starts with std_msgs/Header, whose builtin_interfaces/Time (int32 sec, uint32 nanosec) are
    the first 8 bytes after the 4-byte CDR encapsulation header (little-endian: 00 01).
    """
    from mcap.reader import make_reader

    from aphi.tools.recorder import recorded_namespace

    with open(path, "rb") as f:
        reader = make_reader(f)
        ns = recorded_namespace(reader)  # a namespaced graph's topics are /NS/aphi/...
        for schema, channel, message in reader.iter_messages(topics=[ns + t for t in topics],
                                                             log_time_order=False):
            data = message.data
            stamp = None
            if len(data) >= 12 and data[0] == 0 and data[1] == 1:
                sec, nsec = _STAMP.unpack_from(data, 4)
                stamp = sec * cv.NS_PER_S + nsec
            yield channel.topic[len(ns):], schema.name, stamp, data


_STAMP = struct.Struct("<iI")


class _Lazy:
    """CDR bytes deserialised on first use (most recorded samples are never needed)."""

    __slots__ = ("cls", "data", "_msg")

    def __init__(self, cls, data) -> None:
        self.cls, self.data, self._msg = cls, data, None

    def get(self):
        if self._msg is None:
            from rclpy.serialization import deserialize_message

            self._msg = deserialize_message(self.data, self.cls)
            self.data = None
        return self._msg


def _first_point(msg):
    """(p, v, eta, f) of the first point of a reference horizon (validated by horizon_from_msg)."""
    _, ref = cv.horizon_from_msg(msg)
    return ref.p_world_ee[0], ref.v_world_ee[0], ref.eta[0], ref.f_contact_surface[0]


class _Horizons:
    """Point 0 of the horizons of one topic: from the serialized bytes when they are at hand."""

    def __call__(self, lazy: "_Lazy"):
        if lazy.data is not None:
            return cv.horizon_first_point_from_cdr(lazy.data)
        return _first_point(lazy.get())


@dataclass
class _Messages:
    """What one pass over the recording gathers (see :func:`_read_messages`)."""

    per: dict = field(default_factory=dict)
    """{topic: {stamp ns: _Lazy}}: the first message of each control-grid stamp."""
    counts: dict = field(default_factory=dict)
    diag_last: dict = field(default_factory=dict)
    history: dict = field(default_factory=dict)
    phases: list = field(default_factory=list)
    collisions: list = field(default_factory=list)
    rtf: tuple | None = None
    steps: dict = field(default_factory=dict)
    """{stamp ns: decoded step record} from /aphi/nmpc/steps."""
    nmpc_name: str | None = None


def _read_messages(path: Path, period: int) -> _Messages:
    """One pass over the recording: the grid samples of every topic, the diagnostics and the steps."""
    m = _Messages(per={t: {} for t in TOPICS if t not in (DIAGNOSTICS, STEPS)}, counts={t: 0 for t in TOPICS})
    classes: dict[str, type] = {}
    for topic, schema_name, stamp, data in _iter_raw(path, TOPICS):
        m.counts[topic] += 1
        cls = classes.get(schema_name)
        if cls is None:
            cls = classes[schema_name] = _msg_class(schema_name)
        if topic == DIAGNOSTICS:
            _take_diagnostics(m, _Lazy(cls, data).get())
        elif topic == STEPS:
            _take_steps(m, _Lazy(cls, data).get())
        else:
            msg = _Lazy(cls, data)
            if stamp is None:  # not little-endian CDR: decode to read the stamp
                stamp = cv.stamp_to_ns(msg.get().header.stamp)
            if stamp % period == 0:  # only the samples on the control grid (rotor speeds come at 1 kHz)
                m.per[topic].setdefault(stamp, msg)  # the first message of a stamp (none are expected twice)
    m.phases.sort(key=lambda x: x[0])  # read in file order, not log-time order
    m.collisions.sort(key=lambda x: x[0])
    for series in m.history.values():
        series.sort(key=lambda x: x[0])
    return m


def _take_diagnostics(m: _Messages, msg) -> None:
    t_ns = cv.stamp_to_ns(msg.header.stamp)
    for name, (level, message, values) in cv.diagnostics_from_msg(msg).items():
        m.diag_last[name] = dict(values, level=level, message=message, stamp_ns=t_ns)
        m.history.setdefault(name, []).append((t_ns, m.diag_last[name]))
        if name == "maneuver: phase":
            m.phases.append((t_ns, values.get("phase", message)))
        elif name.startswith("simulator: "):
            if "body_collision_steps" in values:
                m.collisions.append((t_ns, int(values["body_collision_steps"])))
            try:
                m.rtf = (t_ns, float(values.get("real_time_factor", "nan")))
            except ValueError:
                pass
        elif name.startswith("nmpc: "):
            m.nmpc_name = name


def _take_steps(m: _Messages, msg) -> None:
    cols = step_records.decode(cv.rows_from_msg(msg, step_records.FIELDS))
    for i, t_s in enumerate(cols["t_s"]):
        m.steps[cv.sec_to_ns(float(t_s))] = {k: v[i] for k, v in cols.items()}


def _grid_length(m: _Messages, truth: dict | None, period: int, duration_s: float | None, T_s: float,
                 path: Path) -> int:
    """The number of control steps: the periods of the truth log (else the last recorded ground
    truth), at most ``duration_s / T_s``."""
    if truth is not None:
        K = len(truth["t_ns"])
    else:
        grid = sorted(m.per[TRUTH_ODOM])
        if not grid:
            raise GraphLogError(f"{path}: no {TRUTH_ODOM} messages and no truth log (was the simulator recorded?)")
        K = grid[-1] // period + 1
    if duration_s is not None:
        K = min(K, int(round(duration_s / T_s)))
    return K


def _fill_truth(log: ClosedLoopLog, m: _Messages, truth: dict | None, period: int, o_be, missing: dict) -> None:
    """Ground truth: from the truth log when there is one (every period; NaN kept), else the recording."""
    K = len(log.t)
    if truth is not None:
        if not np.array_equal(truth["t_ns"][:K], np.arange(K, dtype=np.int64) * period):
            raise GraphLogError("truth log: its periods are not t_k = k T_s")
        for k in range(K):
            p, q, v, w = (truth[f][k] for f in ("p_world_body", "q_world_body", "v_world_body", "omega_body"))
            _set_state(log, k, p, q, v, w, o_be)
        log.f_contact_truth[:] = truth["f_contact_surface"][:K]
        log.body_collision[:] = truth["body_collision"][:K]
        return
    for k in range(K):
        msg = _get(m.per[TRUTH_ODOM].get(k * period))
        if msg is None:
            missing["truth"] += 1
        else:
            _, p, q, v, w = cv.odometry_from_msg(msg)
            _set_state(log, k, p, q, v, w, o_be)
        msg = _get(m.per[TRUTH_WRENCH].get(k * period))
        if msg is None:
            missing["contact_truth"] += 1
        else:
            log.f_contact_truth[k] = cv.wrench_from_msg(msg, cv.FRAME_SURFACE)[1]
    _fill_collisions_from_diagnostics(log, m, period)


def _set_state(log: ClosedLoopLog, k: int, p, q, v, w, o_be) -> None:
    q = np.asarray(q, dtype=float)
    if np.isfinite(q).all() and np.linalg.norm(q) > 0:
        R = quat_to_matrix(q / np.linalg.norm(q))
        log.p_world_ee[k], log.v_world_ee[k] = ee_from_body(p, v, R, w, o_be)
        log.eta[k] = quat_to_euler(q / np.linalg.norm(q))
    log.omega_body[k] = w  # a non-finite state stays NaN (the allocation's fill)


def _fill_collisions_from_diagnostics(log: ClosedLoopLog, m: _Messages, period: int) -> None:
    i, prev = 0, 0
    for k in range(len(log.t)):
        while i < len(m.collisions) and m.collisions[i][0] <= k * period:
            if m.collisions[i][1] > prev:
                log.body_collision[k] = True
            prev = max(prev, m.collisions[i][1])
            i += 1


def _fill_references(log: ClosedLoopLog, m: _Messages, period: int, ref_topic: str, traj, T_s: float,
                     missing: dict) -> None:
    """The desired (maneuver) and used (admittance for cascaded) first points and the measured force."""
    first_desired, first_reference = _Horizons(), _Horizons()
    nan3 = np.full(3, np.nan)
    for k in range(len(log.t)):
        t_ns = k * period
        msg = _get(m.per[CONTACT].get(t_ns))
        if msg is not None:
            log.f_contact_meas[k] = cv.wrench_from_msg(msg, cv.FRAME_SURFACE)[1]
        else:
            missing["contact_meas"] += 1
        lazy = m.per[DESIRED].get(t_ns)
        if lazy is not None:
            p_d, v_d, eta_d, f_d = first_desired(lazy)
            log.p_des[k], log.eta_ref[k], log.f_ref[k] = p_d, eta_d, f_d
        else:
            missing["desired"] += 1
            p_d = v_d = nan3
            if traj is not None:
                h = traj.horizon(t_ns * 1e-9, 1, T_s, None)
                p_d, v_d = h.p_world_ee[0], h.v_world_ee[0]
                log.p_des[k], log.eta_ref[k], log.f_ref[k] = p_d, h.eta[0], h.f_contact_surface[0]
                missing["desired_from_scenario"] += 1
        if ref_topic == DESIRED:
            log.p_ref[k], log.v_ref[k] = p_d, v_d
            continue
        lazy = m.per[REFERENCE].get(t_ns)
        if lazy is not None:
            p_r, v_r, _, _ = first_reference(lazy)
            log.p_ref[k], log.v_ref[k] = p_r, v_r
        else:
            missing["reference"] += 1


def _fill_commands(log: ClosedLoopLog, m: _Messages, period: int, robot, T_s: float, missing: dict) -> int:
    """Commands, their rates and bounds, the applied thrusts; returns the non-finite commands seen."""
    n_rot, cf = robot.rotors.count, robot.rotors.thrust_coefficient
    gamma_prev = np.asarray(_hover_thrusts(robot), dtype=float)
    nonfinite = 0
    for k in range(len(log.t)):
        t_ns = k * period
        log.gamma_prev[k] = gamma_prev
        log.u_lo[k], log.u_hi[k] = thrust_rate_bounds(robot, gamma_prev)
        msg = _get(m.per[ROTOR_CMD].get(t_ns))
        if msg is not None and not np.isfinite(np.asarray(msg.velocity, dtype=float)).all():
            nonfinite += 1
            msg = None
        if msg is not None:
            _, speed = cv.rotor_speeds_from_msg(msg, n_rot)
            g = cf * speed * speed
            log.gamma_cmd[k] = g
            log.u[k] = (g - gamma_prev) / T_s
            gamma_prev = g
        else:
            missing["command"] += 1
        msg = _get(m.per[ROTOR_MEAS].get(t_ns))
        if msg is not None:
            _, speed = cv.rotor_speeds_from_msg(msg, n_rot)
            log.thrust_applied[k] = cf * speed * speed
        else:
            missing["measured"] += 1
        log.estimate_valid[k] = t_ns in m.per[POM_ODOM]
    return nonfinite


def _fill_steps_and_phases(log: ClosedLoopLog, m: _Messages, period: int, traj, missing: dict) -> None:
    phase_i, phase = 0, UNKNOWN_PHASE
    for k in range(len(log.t)):
        t_ns = k * period
        rec = m.steps.get(t_ns)
        if rec is not None:
            for name in ("t_solve_ms", "t_lin_ms", "t_qp_ms", "kappa", "qp_iterations"):
                getattr(log, name)[k] = rec[name]
            log.u_solver[k] = rec["u_solver"]
            log.status.append(rec["status"])
        else:
            missing["nmpc_record"] += 1
            log.status.append(UNREPORTED)
        while phase_i < len(m.phases) and m.phases[phase_i][0] <= t_ns:
            phase = m.phases[phase_i][1]
            phase_i += 1
        if phase_i == 0:  # no phase diagnostic stamped <= t_k in the recording
            missing["phase"] += 1
            if traj is not None:
                missing["phase_from_scenario"] += 1
                log.phase.append(traj.phase(t_ns * 1e-9))
                continue
            log.phase.append(UNKNOWN_PHASE)
        else:
            log.phase.append(phase)


def _scenario_trajectory(scenario):
    """The scenario's maneuver in F_W (resolved against its surface, as the launcher gave it)."""
    from aphi.experiments.loop import scenario_world

    return scenario.in_world(scenario_world(scenario).wall).trajectory()


def read_mcap(path: str | Path, robot, nmpc_T_s: float, *, duration_s: float | None = None,
              controller: str | None = None, scenario=None, truth_log: str | Path | None = None) -> GraphRecording:
    """Read a graph run's run.mcap (and the simulator's truth log) into a :class:`GraphRecording`.

    ``controller``: the controller of the run (``cascaded`` takes p_ref / v_ref from the
    admittance reference); default: from the nmpc node's diagnostics name.  ``scenario``: the
    run's :class:`~aphi.scenario.Scenario`; if given, desired-horizon points and phases the
    recording lacks are taken from its trajectory (counted in ``missing['desired_from_scenario']``
    / ``missing['phase_from_scenario']``).  ``truth_log``: the simulator's ground truth (default
    DIR/truth.npz beside the recording, if it exists; see the module doc).
    """
    path = Path(path)
    if not path.is_file():
        raise GraphLogError(f"no recording at {path}")
    truth_path = Path(truth_log) if truth_log is not None else path.with_name(TRUTH_LOG_FILE)
    truth = load_truth_log(truth_path) if truth_path.is_file() else None
    if truth_log is not None and truth is None:
        raise GraphLogError(f"no truth log at {truth_path}")
    period = cv.sec_to_ns(nmpc_T_s)
    m = _read_messages(path, period)
    K = _grid_length(m, truth, period, duration_s, nmpc_T_s, path)
    if controller is None and m.nmpc_name is not None:
        controller = m.nmpc_name.split(": ", 1)[1]
    ref_topic = REFERENCE if controller == "cascaded" else DESIRED
    log = ClosedLoopLog.allocate(K)
    log.kappa = np.full(K, np.nan)
    log.qp_iterations = np.full(K, np.nan)
    log.estimate_valid = np.zeros(K, dtype=bool)
    log.t = np.arange(K) * nmpc_T_s
    missing = {k: 0 for k in ("truth", "contact_truth", "contact_meas", "desired", "reference", "command",
                              "measured", "nmpc_record", "phase", "desired_from_scenario", "phase_from_scenario")}
    traj = _scenario_trajectory(scenario) if scenario is not None else None
    _fill_truth(log, m, truth, period, robot.o_body_ee_array, missing)
    _fill_references(log, m, period, ref_topic, traj, nmpc_T_s, missing)
    nonfinite = _fill_commands(log, m, period, robot, nmpc_T_s, missing)
    _fill_steps_and_phases(log, m, period, traj, missing)
    rtf = m.rtf
    log.wall_time_s = rtf[0] * 1e-9 / rtf[1] if rtf is not None and rtf[1] > 0 and math.isfinite(rtf[1]) else math.nan
    if m.nmpc_name is not None:
        from aphi_control.core.controllers import ControllerCounters

        last = m.diag_last[m.nmpc_name]
        log.counters = {k: int(last[k]) for k in ControllerCounters().as_dict() if k in last}
    if ref_topic == DESIRED:
        missing.pop("reference")
    return GraphRecording(log=log, diagnostics=m.diag_last, counts=m.counts, missing=missing, history=m.history,
                          nonfinite_commands=nonfinite, truth_from_log=truth is not None)


def _get(lazy):
    return None if lazy is None else lazy.get()


def _hover_thrusts(robot):
    from aphi_base.allocation import hover_thrusts

    return hover_thrusts(robot)


def log_from_mcap(path: str | Path, robot, nmpc_T_s: float, *, duration_s: float | None = None,
                  controller: str | None = None) -> ClosedLoopLog:
    """The :class:`ClosedLoopLog` of a graph recording (see :func:`read_mcap`)."""
    return read_mcap(path, robot, nmpc_T_s, duration_s=duration_s, controller=controller).log


def graph_metrics(rec: GraphRecording, scenario, *, nmpc, robot, seed: int, launch: dict | None = None) -> dict:
    """compute_metrics(mode="graph") of a recording, with the graph's own counts beside.

    solver_failures counts the reported non-ok statuses only (the steps after the nmpc node's
    last diagnostics have no status; they are ``graph.unreported_steps``), and not the safety
    supervisor's held steps (``hold_*``: the controller was not called; ``graph.supervisor_holds``).  ``launch``: the
    run_graph summary (its clock_wall_time_s replaces the log's wall time).
    """
    from aphi.experiments.metrics import compute_metrics

    log = rec.log
    if launch and launch.get("clock_wall_time_s"):
        log.wall_time_s = float(launch["clock_wall_time_s"])
    m = compute_metrics(log, scenario, nmpc=nmpc, robot=robot, mode="graph", feedback="estimated", seed=seed)
    holds = int(sum(1 for s in log.status if s.startswith(HOLD_PREFIX)))
    m["solver_failures"] = int(sum(1 for s in log.status if s not in ("ok", UNREPORTED)
                                   and not s.startswith(HOLD_PREFIX)))
    sim = next((v for k, v in rec.diagnostics.items() if k.startswith("simulator: ")), {})
    rc = rec.diagnostics.get("rotorcraft: esc", {})

    def count(d, key):
        try:
            return int(d[key])
        except (KeyError, ValueError):
            return None

    m["graph"] = {
        "unreported_steps": int(sum(1 for s in log.status if s == UNREPORTED)),
        "supervisor_holds": holds,
        "missing_steps": dict(rec.missing),
        "lockstep_timeouts": count(sim, "lockstep_timeouts"),
        "held_steps": count(sim, "held_steps"),
        "sim_deadline_misses": count(sim, "deadline_misses"),
        "held_commands": count(rc, "held_commands"),
        "late_commands": count(rc, "late_commands"),
        "watchdog_trips": count(rc, "watchdog_trips"),
        "messages": dict(rec.counts),
    }
    if launch:
        m["graph"].update({k: launch.get(k) for k in ("domain_id", "real_time_factor", "clock_wall_time_s",
                                                       "wall_time_s", "exit_codes", "cpu_s")})
        m["graph"]["launch_wall_time_s"] = m["graph"].pop("wall_time_s")
    return m
