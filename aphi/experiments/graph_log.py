"""A graph run's MCAP recording -> the :class:`~aphi.harness.ClosedLoopLog` of the harness.

``log_from_mcap(path, robot, nmpc_T_s)`` samples the recorded topics on the control grid
t_k = k T_s (integer nanoseconds, the stamps the lockstep handshake joins on), so
:func:`~aphi.experiments.metrics.compute_metrics` and the figures work on a graph run
exactly as on an in-process one.  Field by field (topics of aphi_msgs_doc/topics.yaml, decoded
with :mod:`aphi_ros.conversions`):

==================  ==========================================================================
field               source (message stamped t_k unless said otherwise)
==================  ==========================================================================
p_world_ee,         /aphi/sim/truth/odometry: body pose and twist -> tip with o_BE
v_world_ee, eta,    (:func:`~aphi_control.core.state.ee_from_body`), ZYX angles of R_world_body,
omega_body          omega in F_B
f_contact_truth     /aphi/sim/truth/contact_wrench (F_S)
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
t_solve_ms, t_lin,  the per-step records the nmpc node adds to its /diagnostics (keys
t_qp, kappa,        ``steps_*``, see aphi_control/nodes/nmpc_node.py)
qp_iterations,
status
phase               /diagnostics ``maneuver: phase``: the latest phase stamped <= t_k
body_collision      /diagnostics ``simulator: <mode>``: body_collision_steps is a cumulative
                    count at 10 Hz; the step of the diagnostic where it grew is marked (so
                    ``any()`` is exact up to the last diagnostic, the per-step count is a
                    lower bound)
estimate_valid      /aphi/pom/odometry stamped t_k exists (the graph's nmpc does not use a
                    validity flag; pom's own ``valid`` is on its 10 Hz diagnostics)
wall_time_s         t / real_time_factor of the simulator's last diagnostic (the caller may
                    replace it with the launcher's clock_wall_time_s)
counters            the controller counters of the last ``nmpc: <controller>`` diagnostic
==================  ==========================================================================

Unavailable, filled honestly: anything missing at a t_k (e.g. the control steps after the
nmpc node's last diagnostics publication carry no solve time / kappa / status; a command the
recording lacks) is NaN (arrays), ``"unreported"`` (status) or ``"unknown"`` (phase); kappa and
qp_iterations are float arrays for that reason (the harness uses int).  Nothing is invented:
no value of one instant is copied to another except the documented gamma_prev and phase.
One exception, on request (``scenario=``): the recorder is not part of the simulator's start
gate, so on a loaded machine it may miss the first ~0.1 s of some topics (seen: the first 26
desired horizons and the t = 0 phase diagnostic, whose next repetition is 1 s later).  The
desired point and the phase are pure functions of the scenario (the maneuver node publishes
``trajectory.horizon(t)`` and ``trajectory.phase(t)``), so they are then recomputed from it and
counted in ``missing``; measured quantities are never recomputed.
:func:`graph_metrics` counts solver failures over the reported statuses only and reports the
unreported steps beside them.

The log ends with the last t_k that has ground-truth odometry (the run's length), at most
``duration_s / T_s`` steps when given.  :func:`read_mcap` also returns the last diagnostics of
every node, every diagnostic in stamp order (``history``: what the fault campaign reads its
detectors from), per-topic message counts (lockstep timeouts, held commands, ...) and the number
of recorded rotor commands with a non-finite speed (``nonfinite_commands``; such a command is
never published, so this must be 0; it is left out of the log as missing).
"""
from __future__ import annotations

import importlib
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aphi_ros import conversions as cv
from aphi_base.rotation import quat_to_euler, quat_to_matrix
from aphi_base.rotor_limits import thrust_rate_bounds
from aphi_control.core.state import ee_from_body
from aphi.harness import ClosedLoopLog

TRUTH_ODOM = "/aphi/sim/truth/odometry"
TRUTH_WRENCH = "/aphi/sim/truth/contact_wrench"
CONTACT = "/aphi/ft_bridge/contact_wrench"
POM_ODOM = "/aphi/pom/odometry"
DESIRED = "/aphi/maneuver/desired"
REFERENCE = "/aphi/admittance/reference"
ROTOR_CMD = "/aphi/rotorcraft/command"
ROTOR_MEAS = "/aphi/rotorcraft/measured"
DIAGNOSTICS = "/diagnostics"
TOPICS = (TRUTH_ODOM, TRUTH_WRENCH, CONTACT, POM_ODOM, DESIRED, REFERENCE, ROTOR_CMD, ROTOR_MEAS, DIAGNOSTICS)

STEP_KEYS = ("steps_t_ns", "steps_t_solve_ms", "steps_t_lin_ms", "steps_t_qp_ms", "steps_kappa",
             "steps_qp_iterations", "steps_status")
"""The nmpc node's per-step diagnostic keys (aphi_control.nodes.nmpc_node.STEP_KEYS)."""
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

    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=list(topics), log_time_order=False):
            data = message.data
            stamp = None
            if len(data) >= 12 and data[0] == 0 and data[1] == 1:
                sec, nsec = _STAMP.unpack_from(data, 4)
                stamp = sec * cv.NS_PER_S + nsec
            yield channel.topic, schema.name, stamp, data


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


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")] if text else []


def read_mcap(path: str | Path, robot, nmpc_T_s: float, *, duration_s: float | None = None,
              controller: str | None = None, scenario=None) -> GraphRecording:
    """Read a graph run's run.mcap into a :class:`GraphRecording` (see the module docstring).

    ``controller``: the controller of the run (``cascaded`` takes p_ref / v_ref from the
    admittance reference); default: from the nmpc node's diagnostics name.  ``scenario``: the
    run's :class:`~aphi.scenario.Scenario`; if given, desired-horizon points
    and phases the recording lacks are taken from its trajectory (what the maneuver node
    publishes: ``trajectory.horizon(t)[0]`` and ``trajectory.phase(t)``), counted in
    ``missing['desired_from_scenario']`` / ``missing['phase_from_scenario']``.
    """
    path = Path(path)
    if not path.is_file():
        raise GraphLogError(f"no recording at {path}")
    period = cv.sec_to_ns(nmpc_T_s)
    n_rot = robot.rotors.count
    cf = robot.rotors.thrust_coefficient
    o_be = robot.o_body_ee_array

    per: dict[str, dict[int, object]] = {t: {} for t in TOPICS if t != DIAGNOSTICS}
    counts = {t: 0 for t in TOPICS}
    diag_last: dict[str, dict] = {}
    history: dict[str, list[tuple[int, dict]]] = {}
    phases: list[tuple[int, str]] = []
    collisions: list[tuple[int, int]] = []
    rtf: tuple[int, float] | None = None
    steps: dict[int, tuple] = {}
    nmpc_name = None

    classes: dict[str, type] = {}
    for topic, schema_name, stamp, data in _iter_raw(path, TOPICS):
        counts[topic] += 1
        cls = classes.get(schema_name)
        if cls is None:
            cls = classes[schema_name] = _msg_class(schema_name)
        if topic != DIAGNOSTICS:
            if stamp is None:  # not little-endian CDR: decode to read the stamp
                msg = _Lazy(cls, data)
                stamp = cv.stamp_to_ns(msg.get().header.stamp)
            elif stamp % period:
                continue  # only the samples on the control grid are used (rotor speeds at 1 kHz)
            else:
                msg = _Lazy(cls, data)
            per[topic].setdefault(stamp, msg)  # the first message of a stamp (none are expected twice)
            continue
        msg = _Lazy(cls, data).get()
        t_ns = cv.stamp_to_ns(msg.header.stamp)
        for name, (_level, message, values) in cv.diagnostics_from_msg(msg).items():
            diag_last[name] = dict(values, level=_level, message=message, stamp_ns=t_ns)
            history.setdefault(name, []).append((t_ns, diag_last[name]))
            if name == "maneuver: phase":
                phases.append((t_ns, values.get("phase", message)))
            elif name.startswith("simulator: "):
                if "body_collision_steps" in values:
                    collisions.append((t_ns, int(values["body_collision_steps"])))
                try:
                    rtf = (t_ns, float(values.get("real_time_factor", "nan")))
                except ValueError:
                    pass
            elif name.startswith("nmpc: "):
                nmpc_name = name
                if values.get(STEP_KEYS[0]):
                    cols = [values.get(k, "").split(",") for k in STEP_KEYS]
                    for row in zip(*cols):
                        steps[int(row[0])] = (float(row[1]), float(row[2]), float(row[3]), float(row[4]),
                                              float(row[5]), row[6])

    phases.sort(key=lambda x: x[0])  # read in file order, not log-time order
    for series in history.values():
        series.sort(key=lambda x: x[0])
    nonfinite_commands = 0
    collisions.sort(key=lambda x: x[0])
    truth = per[TRUTH_ODOM]
    if not truth:
        raise GraphLogError(f"{path}: no {TRUTH_ODOM} messages (was the simulator recorded?)")
    grid = sorted(t for t in truth if t % period == 0)
    K = grid[-1] // period + 1
    if duration_s is not None:
        K = min(K, int(round(duration_s / nmpc_T_s)))
    if controller is None and nmpc_name is not None:
        controller = nmpc_name.split(": ", 1)[1]
    ref_topic = REFERENCE if controller == "cascaded" else DESIRED

    log = ClosedLoopLog.allocate(K)
    first_desired, first_reference = _Horizons(), _Horizons()
    traj = scenario.trajectory() if scenario is not None else None
    log.kappa = np.full(K, np.nan)
    log.qp_iterations = np.full(K, np.nan)
    log.estimate_valid = np.zeros(K, dtype=bool)
    log.t = np.arange(K) * nmpc_T_s
    missing = {k: 0 for k in ("truth", "contact_truth", "contact_meas", "desired", "reference", "command",
                              "measured", "nmpc_record", "phase", "desired_from_scenario", "phase_from_scenario")}
    gamma_prev = np.asarray(_hover_thrusts(robot), dtype=float)
    phase_i, phase = 0, UNKNOWN_PHASE
    coll_i, coll_prev = 0, 0
    nan3 = np.full(3, np.nan)
    for k in range(K):
        t_ns = k * period
        m = _get(truth.get(t_ns))
        if m is not None:
            _, p, q, v, w = cv.odometry_from_msg(m)
            R = quat_to_matrix(q)
            log.p_world_ee[k], log.v_world_ee[k] = ee_from_body(p, v, R, w, o_be)
            log.eta[k] = quat_to_euler(q)
            log.omega_body[k] = w
        else:
            missing["truth"] += 1
        m = _get(per[TRUTH_WRENCH].get(t_ns))
        if m is not None:
            log.f_contact_truth[k] = cv.wrench_from_msg(m, cv.FRAME_SURFACE)[1]
        else:
            missing["contact_truth"] += 1
        m = _get(per[CONTACT].get(t_ns))
        if m is not None:
            log.f_contact_meas[k] = cv.wrench_from_msg(m, cv.FRAME_SURFACE)[1]
        else:
            missing["contact_meas"] += 1
        m = per[DESIRED].get(t_ns)
        if m is not None:
            p_d, v_d, eta_d, f_d = first_desired(m)
            log.p_des[k], log.eta_ref[k], log.f_ref[k] = p_d, eta_d, f_d
        else:
            missing["desired"] += 1
            p_d = v_d = nan3
            if traj is not None:
                h = traj.horizon(t_ns * 1e-9, 1, nmpc_T_s, None)
                p_d, v_d = h.p_world_ee[0], h.v_world_ee[0]
                log.p_des[k], log.eta_ref[k], log.f_ref[k] = p_d, h.eta[0], h.f_contact_surface[0]
                missing["desired_from_scenario"] += 1
        if ref_topic == DESIRED:
            log.p_ref[k], log.v_ref[k] = p_d, v_d
        else:
            m = per[REFERENCE].get(t_ns)
            if m is not None:
                p_r, v_r, _, _ = first_reference(m)
                log.p_ref[k], log.v_ref[k] = p_r, v_r
            else:
                missing["reference"] += 1
        log.gamma_prev[k] = gamma_prev
        log.u_lo[k], log.u_hi[k] = thrust_rate_bounds(robot, gamma_prev)
        m = _get(per[ROTOR_CMD].get(t_ns))
        if m is not None and not np.isfinite(np.asarray(m.velocity, dtype=float)).all():
            nonfinite_commands += 1
            m = None
        if m is not None:
            _, speed = cv.rotor_speeds_from_msg(m, n_rot)
            g = cf * speed * speed
            log.gamma_cmd[k] = g
            log.u[k] = (g - gamma_prev) / nmpc_T_s
            gamma_prev = g
        else:
            missing["command"] += 1
        m = _get(per[ROTOR_MEAS].get(t_ns))
        if m is not None:
            _, speed = cv.rotor_speeds_from_msg(m, n_rot)
            log.thrust_applied[k] = cf * speed * speed
        else:
            missing["measured"] += 1
        rec = steps.get(t_ns)
        if rec is not None:
            (log.t_solve_ms[k], log.t_lin_ms[k], log.t_qp_ms[k], log.kappa[k], log.qp_iterations[k],
             status) = rec
        else:
            missing["nmpc_record"] += 1
            status = UNREPORTED
        log.status.append(status)
        while phase_i < len(phases) and phases[phase_i][0] <= t_ns:
            phase = phases[phase_i][1]
            phase_i += 1
        if phase_i == 0:  # no phase diagnostic stamped <= t_k in the recording
            missing["phase"] += 1
            if traj is not None:
                missing["phase_from_scenario"] += 1
                log.phase.append(traj.phase(t_ns * 1e-9))
            else:
                log.phase.append(UNKNOWN_PHASE)
        else:
            log.phase.append(phase)
        while coll_i < len(collisions) and collisions[coll_i][0] <= t_ns:
            if collisions[coll_i][1] > coll_prev:
                log.body_collision[k] = True
            coll_prev = max(coll_prev, collisions[coll_i][1])
            coll_i += 1
        log.estimate_valid[k] = t_ns in per[POM_ODOM]
    if rtf is not None and rtf[1] > 0 and math.isfinite(rtf[1]):
        log.wall_time_s = rtf[0] * 1e-9 / rtf[1]
    else:
        log.wall_time_s = math.nan
    if nmpc_name is not None:
        from aphi_control.core.controllers import ControllerCounters

        last = diag_last[nmpc_name]
        log.counters = {k: int(last[k]) for k in ControllerCounters().as_dict() if k in last}
    if ref_topic == DESIRED:
        missing.pop("reference")
    return GraphRecording(log=log, diagnostics=diag_last, counts=counts, missing=missing, history=history,
                          nonfinite_commands=nonfinite_commands)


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
