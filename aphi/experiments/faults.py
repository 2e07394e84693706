"""``aphi faults [--out DIR] [--scenario NAME] [--only NAME ...] [--graph]``: the fault campaign.

Each fault of :data:`CAMPAIGN` is injected into ``hybrid_slide_low`` (at t = 22 s, in the middle
of the slide along the wall) in-process, with estimated feedback (pom's estimator, the F/T
bridge's filter) and the :class:`~aphi_control.core.safety.SafetySupervisor` around the NMPC;
the run ends :data:`POST_FAULT_S` after the fault (or its end).  Writes ``DIR/summary.json`` (a
list, one object per fault, with the keys ``fault``, ``detected``, ``time_to_detect_s``,
``outcome``, ``nonfinite_commands``, ``collision`` and extras), ``DIR/summary.md`` and
``DIR/baseline.json`` (the same detectors on a run without fault: what reacts on its own).

Detection: the first detector that reacts after the fault start T (a counter that increases or a
flag that rises, compared with its value just before T), sampled every control step:
estimator counters (IMU rejected, motion capture gated / non-finite), the motion-capture age
(> :data:`MOCAP_AGE_ALERT_S`), the estimate's validity flag, the F/T filter counters (spikes,
non-finite, saturation), the NMPC's QP failures, the supervisor (stale / invalid estimates,
safe mode) and the rotorcraft rule (:class:`~aphi_control.core.rotorcraft.Rotorcraft`: its input
watchdog trips, and its rotor-failure detector, measured versus commanded speeds per physics step;
a detection sends the supervisor to safe_retract).  ``time_to_detect_s`` = detection time - T.

Outcome: ``lost`` if the body collided, the tilt exceeded :data:`LOST_TILT_DEG`, or contact was
lost for more than :data:`CONTACT_LOSS_TOLERANCE_S` without a safe retract, or a safe retract did
not end hovering out of contact; ``safe_retract`` if the supervisor retracted and the robot ended
hovering (out of contact, |v| < :data:`HOVER_SPEED_MPS`); ``contact_kept`` otherwise.

``node_kill`` is graph-only (a node process is killed): it runs through the node graph
(:func:`run_graph_fault`: the multi-process launcher, lockstep, recorded; the launcher kills
``--kill-node``, default the maneuver node, at T and the run goes on until
:data:`POST_FAULT_S` after it).  ``--graph`` runs every fault that way (the sensor faults through
the simulator's ``sim.faults``, rotor_loss through ``rotorcraft.faults``, qp_fail and command_stall
through ``nmpc_node.faults``; see aphi/tools/launcher.py).  A graph row has
``mode = "graph"`` (in-process rows ``"inprocess"``) and is classified by the same
:func:`classify` on the log read back from DIR/graph/NAME/run.mcap
(:mod:`~aphi.experiments.graph_log`); its detectors are the recorded diagnostics
(:data:`GRAPH_COUNTER_DETECTORS`, :func:`graph_detections`): a counter that grows or a flag that
rises after T, at the stamp of the diagnostic that shows it (the nmpc node publishes at once on
every safety event, the other nodes at their own diagnostics rate), or at the time the value
itself carries (``t_safe_entry_s``, ``t_detect_s``).  ``nonfinite_commands`` of a graph row counts
the recorded rotor commands with a non-finite speed.  A graph run that does not complete gives a
row with ``outcome = null`` and the launcher's message in ``error``.

:func:`run_with_faults` is the in-process ``aphi run SCENARIO --fault NAME@T[:DURATION]``;
:func:`graph_fault_rows` gives the rows of ``aphi run SCENARIO --graph --fault ...``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aphi_base.errors import ConfigError
from aphi_control.core.safety import SafetyParams, SafetySupervisor
from aphi.experiments.loop import build_closed_loop
from aphi.experiments.results import write_json
from aphi.scenario import Scenario, load_scenario
from aphi_faults import GRAPH_ONLY_FAULTS, FaultSpec, parse_fault, parse_faults
from aphi.harness import ClosedLoop

MODE_INPROCESS = "inprocess"
MODE_GRAPH = "graph"

SCENARIO = "hybrid_slide_low"
FAULT_TIME_S = 22.0
CAMPAIGN = (
    "mocap_dropout@22:0.5",   # the longest bridged dropout: invalid after 0.2 s, hold 0.1 s, retract
    "mocap_jump@22",          # one 0.5 m jump: gated
    "imu_nan@22:0.05",        # 50 ms of NaN IMU: stale estimate, hold, resume
    "ft_spike@22",            # one 200 N spike: rejected
    "ft_nan@22:0.01",         # 10 ms of NaN F/T: rejected, last good sample held
    "qp_fail@22:0.02",        # 5 failed QPs: the hold fallback
    "command_stall@22:0.6",   # commands stop for 0.6 s: the input watchdog trips at 0.5 s
    "rotor_loss@22",          # rotor 1 off for good
    "node_kill@22",           # through the graph: the maneuver node is killed, the nmpc must retract
)
POST_FAULT_S = 4.0
"""Simulated time after the fault (or its end) (s): covers the 2 s retract and settling."""
MOCAP_AGE_ALERT_S = 0.035
"""Motion capture older than 3.5 frames (100 Hz) counts as missing (s)."""
CONTACT_THRESHOLD_N = 0.05
CONTACT_LOSS_TOLERANCE_S = 0.1
LOST_TILT_DEG = 45.0
HOVER_SPEED_MPS = 0.1
HOVER_WINDOW_S = 0.5

_COUNTER_DETECTORS = (
    "estimator.imu_rejected", "estimator.mocap_rejected_gate", "estimator.mocap_rejected_nonfinite",
    "estimator.mocap_rejected_stale", "ft_filter.rejected_spikes", "ft_filter.rejected_nonfinite",
    "ft_filter.saturated_samples", "nmpc.qp_failures", "nmpc.nonfinite_inputs", "supervisor.stale_estimates",
    "supervisor.invalid_estimates", "supervisor.safe_mode_entries", "input_watchdog.trips",
)
_FLAG_DETECTORS = ("estimator.mocap_age", "estimator.invalid", "rotor_failure_detector")


@dataclass
class DetectorMonitor:
    """First reaction after ``t_fault`` of every detector (counters increase, flags rise)."""

    t_fault: float
    baseline: dict | None = None
    previous: dict | None = None
    first: dict = field(default_factory=dict)

    def sample(self, t: float, values: dict) -> None:
        if t < self.t_fault - 1e-9:
            self.previous = values
            return
        if self.baseline is None:
            self.baseline = self.previous if self.previous is not None else {k: 0 for k in values}
        for k, v in values.items():
            if k in self.first:
                continue
            b = self.baseline.get(k, 0)
            if v > b:
                self.first[k] = float(t)

    def set_time(self, name: str, t: float) -> None:
        """A detector with its own time stamp (finer than the control step)."""
        if t >= self.t_fault - 1e-9 and (name not in self.first or t < self.first[name]):
            self.first[name] = float(t)

    def ordered(self) -> list[tuple[str, float]]:
        return sorted(self.first.items(), key=lambda kv: (kv[1], kv[0]))


class DetectorObserver:
    """The in-process detectors, sampled every control step (a :class:`~aphi.harness.ClosedLoop`
    observer): the counters and flags of the estimator, the F/T filter, the NMPC, the supervisor
    and the rotorcraft (input watchdog, rotor-failure detector), fed to one
    :class:`DetectorMonitor` per fault start."""

    def __init__(self, monitors: list[DetectorMonitor]) -> None:
        self.monitors = {m.t_fault: m for m in monitors}
        self._failure_seen = False

    def monitor_for(self, t_fault: float) -> DetectorMonitor:
        return self.monitors[t_fault]

    def __call__(self, loop, t: float, inp) -> None:
        values = self.values(loop)
        for m in self.monitors.values():
            m.sample(t, values)
        failure = loop.rotorcraft.failure
        if failure is not None and not self._failure_seen:
            self._failure_seen = True
            for m in self.monitors.values():
                m.set_time("rotor_failure_detector", failure[1])

    @staticmethod
    def values(loop) -> dict:
        s = loop.estimator.state()
        ft = loop.ft_filter
        nc = loop.faulty.counters.as_dict()
        sc = loop.supervisor.safety_counters
        return {
            "estimator.imu_rejected": s.imu_rejected,
            "estimator.mocap_rejected_gate": s.mocap_rejected_gate,
            "estimator.mocap_rejected_nonfinite": s.mocap_rejected_nonfinite,
            "estimator.mocap_rejected_stale": s.mocap_rejected_stale,
            "estimator.mocap_age": int(s.mocap_age_s > MOCAP_AGE_ALERT_S),
            "estimator.invalid": int(not s.valid),
            "ft_filter.rejected_spikes": ft.rejected_spikes,
            "ft_filter.rejected_nonfinite": ft.rejected_nonfinite,
            "ft_filter.saturated_samples": ft.saturated_samples,
            "nmpc.qp_failures": nc.get("qp_failures", 0),
            "nmpc.nonfinite_inputs": nc.get("nonfinite_inputs", 0),
            "supervisor.stale_estimates": sc.stale_estimates,
            "supervisor.invalid_estimates": sc.invalid_estimates,
            "supervisor.safe_mode_entries": sc.safe_mode_entries,
            "input_watchdog.trips": loop.rotorcraft.counters["watchdog_trips"],
            "rotor_failure_detector": int(loop.rotorcraft.failure is not None),
        }


@dataclass
class FaultRun:
    """Everything one fault run produced."""

    loop: ClosedLoop
    observer: DetectorObserver
    log: object
    robot: object
    nmpc: object
    faults: list

    @property
    def supervisor(self) -> SafetySupervisor:
        return self.loop.supervisor

    def first_injection_s(self, name: str) -> float | None:
        """Time the fault ``name`` first acted on a sample or step (None if never)."""
        loop = self.loop
        if name == "qp_fail":
            return loop.faulty.first_injection_s()
        if name == "command_stall":
            return loop.command_stall.first_injection_s(name)
        if name == "rotor_loss":
            loss = loop.rotorcraft.rotor_loss
            return None if loss is None else loss.trigger.t_first
        return loop.sensor_faults.first_injection_s(name)

    def injected(self) -> dict:
        """Samples (or steps) each fault affected."""
        loop = self.loop
        out = dict(loop.sensor_faults.injected)
        out.update(loop.command_stall.injected)
        if loop.rotorcraft.rotor_loss is not None:
            out["rotor_loss"] = loop.rotorcraft.rotor_loss.steps_affected
        if loop.faulty.faults:
            out["qp_fail"] = loop.faulty.injected_qp_failures
        return out


def build_fault_loop(scenario: Scenario, faults, seed: int, safety: SafetyParams | None = None,
                     t_watch: float | None = None) -> tuple[ClosedLoop, DetectorObserver, object, object]:
    """(loop, detector observer, robot, nmpc) for ``scenario`` with ``faults`` injected.

    One detector monitor per distinct fault start (or at ``t_watch`` only) compares with the
    values just before that time; with several faults, a reaction is attributed by time."""
    faults = parse_faults(faults)
    starts = sorted({f.t_start_s for f in faults}) if t_watch is None else [float(t_watch)]
    observer = DetectorObserver([DetectorMonitor(t) for t in starts])
    loop, robot, nmpc = build_closed_loop(scenario, seed, truth=False, faults=faults, observers=[observer],
                                          safety=safety)
    return loop, observer, robot, nmpc


def _tilt_deg(eta: np.ndarray) -> np.ndarray:
    return np.degrees(np.maximum(np.abs(eta[:, 0]), np.abs(eta[:, 1])))


def classify(log, t_fault: float, T_s: float, safe_entered: bool, t_end: float | None = None) -> dict:
    """Outcome of a run in [t_fault, t_end) (see the module doc) with the numbers behind it.

    ``t_end`` defaults to the end of the log; contact losses count only inside the scenario's
    contact phases (push, slide)."""
    k_end = len(log.t) if t_end is None else int(np.searchsorted(np.asarray(log.t), t_end - 1e-9))
    log = log.trim(max(k_end, 1))
    t = np.asarray(log.t)
    k0 = int(np.searchsorted(t, t_fault - 1e-9))
    fn = -np.asarray(log.f_contact_truth)[:, 1]
    contact = fn > CONTACT_THRESHOLD_N
    collision = bool(np.asarray(log.body_collision).any())
    after = slice(k0, len(t))
    tilt = _tilt_deg(np.asarray(log.eta)[after]) if k0 < len(t) else np.zeros(0)
    finite = bool(np.isfinite(np.asarray(log.p_world_ee)[after]).all())
    longest, run = 0, 0
    contact_phase = np.array([p in ("push", "slide") for p in log.phase], dtype=bool)
    for c, phase_ok in zip(contact[after], contact_phase[after]):
        run = 0 if (c or not phase_ok) else run + 1
        longest = max(longest, run)
    in_contact_at_fault = bool(contact[k0 - 1]) if k0 > 0 else False
    n_end = max(1, int(round(HOVER_WINDOW_S / T_s)))
    end_speed = float(np.linalg.norm(np.asarray(log.v_world_ee)[-1])) if len(t) else math.nan
    end_out_of_contact = bool(not contact[-n_end:].any()) if len(t) else False
    tilt_max = float(tilt.max()) if tilt.size else 0.0
    if collision or not finite or tilt_max > LOST_TILT_DEG:
        outcome = "lost"
    elif safe_entered:
        outcome = "safe_retract" if end_out_of_contact and end_speed < HOVER_SPEED_MPS else "lost"
    elif in_contact_at_fault and (longest * T_s > CONTACT_LOSS_TOLERANCE_S + 1e-9
                                  or (contact_phase[-1] and not contact[-1])):
        outcome = "lost"
    else:
        outcome = "contact_kept"
    return {"outcome": outcome, "collision": collision, "in_contact_at_fault": in_contact_at_fault,
            "longest_contact_loss_s": longest * T_s, "tilt_max_deg": tilt_max, "end_speed_mps": end_speed,
            "end_out_of_contact": end_out_of_contact,
            "max_normal_force_N": float(fn[after].max()) if k0 < len(t) else 0.0}


def run_faults(scenario: Scenario, faults, seed: int, end_s: float | None = None, progress=None,
               t_watch: float | None = None) -> FaultRun:
    """Run ``scenario`` with ``faults`` until ``end_s`` (default the scenario's duration)."""
    faults = parse_faults(faults)
    loop, observer, robot, nmpc = build_fault_loop(scenario, faults, seed, t_watch=t_watch)
    duration = scenario.duration_s if end_s is None else float(end_s)
    log = loop.run(duration, progress=progress)
    return FaultRun(loop, observer, log, robot, nmpc, faults)


def fault_end_time(spec: FaultSpec, post_s: float = POST_FAULT_S) -> float:
    d = spec.duration_s if math.isfinite(spec.duration_s) else 0.0
    return spec.t_start_s + d + post_s


def not_applicable_row(spec: FaultSpec) -> dict:
    return {"fault": str(spec), "detected": False, "time_to_detect_s": None, "outcome": None,
            "nonfinite_commands": 0, "collision": False, "applicable": False, "mode": MODE_INPROCESS,
            "note": "graph only: a node process is killed; the in-process loop has no processes. "
                    "aphi faults runs it through the node graph."}


def fault_row(spec: FaultSpec, run: FaultRun) -> dict:
    """The summary object of one fault run."""
    sup = run.supervisor
    sc = sup.safety_counters
    order = run.observer.monitor_for(spec.t_start_s).ordered()
    detector, t_det = order[0] if order else (None, None)
    t_safe = sup.t_safe_entry
    safe_after = t_safe is not None and t_safe >= spec.t_start_s - 1e-9
    cls = classify(run.log, spec.t_start_s, run.nmpc.T_s, safe_after, t_end=fault_end_time(spec))
    injected_at = run.first_injection_s(spec.name)
    failure = run.loop.rotorcraft.failure
    return {
        "fault": str(spec),
        "detected": detector is not None,
        "time_to_detect_s": None if t_det is None else round(t_det - spec.t_start_s, 6),
        "outcome": cls["outcome"],
        "nonfinite_commands": int(run.loop.nonfinite_commands),
        "collision": cls["collision"],
        "applicable": True,
        "mode": MODE_INPROCESS,
        "detector": detector,
        "detectors": {k: round(v - spec.t_start_s, 6) for k, v in order},
        "first_injection_s": injected_at,
        "safe_retract_at_s": round(t_safe - spec.t_start_s, 6) if safe_after else None,
        "final_mode": sup.mode,
        "failed_rotor": None if failure is None else failure[0] + 1,
        "supervisor": sc.as_dict(),
        "nmpc": {k: int(v) for k, v in run.loop.faulty.counters.as_dict().items()},
        "injected_samples": run.injected(),
        "run": {k: v for k, v in cls.items() if k not in ("outcome", "collision")},
        "sim_end_s": float(len(run.log.t) * run.nmpc.T_s),
        "wall_time_s": round(float(run.log.wall_time_s), 2),
    }


def run_fault(scenario: Scenario, spec, seed: int, end_s: float | None = None) -> dict:
    """One fault on ``scenario``; returns its summary object."""
    spec = spec if isinstance(spec, FaultSpec) else parse_fault(spec)
    if spec.name in GRAPH_ONLY_FAULTS:
        return not_applicable_row(spec)
    run = run_faults(scenario, [spec], seed, end_s=fault_end_time(spec) if end_s is None else end_s)
    return fault_row(spec, run)


def run_with_faults(scenario: Scenario, faults, out_dir, seed: int | None = None, progress: bool = True,
                    figures: bool = True) -> dict:
    """``aphi run SCENARIO --fault ...`` in-process: the whole scenario with the faults and the supervisor.

    Writes ``metrics.json`` (the run metrics plus ``faults``: one summary object per fault, as in
    ``aphi faults``), ``faults.json``, ``series.npz`` and ``figures/``; returns the metrics.
    Bad specs and graph-only faults (node_kill) raise ConfigError before anything runs.
    """
    from aphi.experiments.metrics import compute_metrics
    from aphi.experiments.run import ProgressBar, write_outputs

    faults = parse_faults(faults)
    for f in faults:
        if f.name in GRAPH_ONLY_FAULTS:
            raise ConfigError("--fault", "name", str(f), "an in-process fault (node_kill needs --graph)")
    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bar = ProgressBar(scenario.name, scenario.duration_s, enabled=progress)
    run = run_faults(scenario, faults, seed, progress=bar)
    bar.close(len(run.log.t) * run.nmpc.T_s, run.log.wall_time_s)
    metrics = compute_metrics(run.log, scenario, nmpc=run.nmpc, robot=run.robot, mode="inprocess",
                              feedback="estimated", seed=seed)
    rows = [fault_row(f, run) for f in faults]
    metrics["faults"] = rows
    write_json(rows, out / "faults.json")
    write_outputs(metrics, run.log, out, scenario, run.robot, run.nmpc, figures)
    return metrics


# --------------------------------------------------------------------------- through the graph

GRAPH_COUNTER_DETECTORS = (
    ("nmpc: ", "qp_failures", "nmpc.qp_failures"),
    ("nmpc: ", "nonfinite_inputs", "nmpc.nonfinite_inputs"),
    ("nmpc: ", "odometry_down_events", "nmpc.odometry_down"),
    ("nmpc: ", "force_down_events", "nmpc.force_down"),
    ("nmpc: ", "reference_down_events", "nmpc.reference_down"),
    ("nmpc: ", "stale_estimates", "supervisor.stale_estimates"),
    ("nmpc: ", "invalid_estimates", "supervisor.invalid_estimates"),
    ("nmpc: ", "stale_references", "supervisor.stale_references"),
    ("nmpc: ", "stale_forces", "supervisor.stale_forces"),
    ("nmpc: ", "safe_mode_entries", "supervisor.safe_mode_entries"),
    ("nmpc: ", "nonfinite_commands_blocked", "supervisor.nonfinite_commands_blocked"),
    ("pom: estimate", "imu_rejected", "estimator.imu_rejected"),
    ("pom: estimate", "imu_rejected_msgs", "estimator.imu_rejected_msgs"),
    ("pom: estimate", "mocap_rejected_gate", "estimator.mocap_rejected_gate"),
    ("pom: estimate", "mocap_rejected_nonfinite", "estimator.mocap_rejected_nonfinite"),
    ("pom: estimate", "mocap_rejected_stale", "estimator.mocap_rejected_stale"),
    ("pom: estimate", "mocap_rejected_msgs", "estimator.mocap_rejected_msgs"),
    ("ft_bridge: contact force", "rejected_spikes", "ft_filter.rejected_spikes"),
    ("ft_bridge: contact force", "rejected_nonfinite", "ft_filter.rejected_nonfinite"),
    ("ft_bridge: contact force", "saturated_samples", "ft_filter.saturated_samples"),
    ("rotorcraft: esc", "watchdog_trips", "input_watchdog.trips"),
    ("rotorcraft: esc", "imu_rate_trips", "rotorcraft.imu_rate_trips"),
    ("rotorcraft: esc", "command_rate_trips", "rotorcraft.command_rate_trips"),
)
"""(status name, or a prefix ending in ': ', value key, detector name) of the graph's counters."""
ROTOR_FAILURE_STATUS = "rotorcraft: rotor failure"
POM_STATUS = "pom: estimate"
GRAPH_STALL_TIMEOUT_S = 120.0
"""Wall seconds without /clock progress after which a campaign graph run fails (a loaded machine)."""


def _number(value) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _series(history: dict, name: str) -> list[tuple[int, dict]]:
    """The diagnostics of status ``name`` (of every status starting with it if it ends in ': ')."""
    if name.endswith(": "):
        return sorted((e for n, s in history.items() if n.startswith(name) for e in s), key=lambda e: e[0])
    return list(history.get(name, ()))


def graph_detections(history: dict, t_fault: float) -> dict[str, float]:
    """{detector: first reaction time (s) at or after ``t_fault``} from a recording's diagnostics
    (``GraphRecording.history``, {status name: [(stamp ns, values)]}); see the module doc."""
    t_fault_ns = int(round(t_fault * 1e9))
    first: dict[str, float] = {}

    def note(name: str, t: float) -> None:
        if t >= t_fault - 1e-9 and (name not in first or t < first[name]):
            first[name] = float(t)

    for status, key, det in GRAPH_COUNTER_DETECTORS:
        baseline = 0.0
        for t_ns, values in _series(history, status):
            v = _number(values.get(key))
            if v is None:
                continue
            if t_ns < t_fault_ns:
                baseline = v
            elif v > baseline:
                exact = _number(values.get("t_safe_entry_s")) if key == "safe_mode_entries" else None
                note(det, exact if exact is not None else t_ns * 1e-9)
                break
    before_invalid = before_old = False
    for t_ns, values in _series(history, POM_STATUS):
        invalid = values.get("level") != "OK"
        age = _number(values.get("mocap_age_s"))
        old = age is not None and age > MOCAP_AGE_ALERT_S
        if t_ns < t_fault_ns:
            before_invalid, before_old = invalid, old
            continue
        if invalid and not before_invalid:
            note("estimator.invalid", t_ns * 1e-9)
        if old and not before_old:
            note("estimator.mocap_age", t_ns * 1e-9)
    for t_ns, values in _series(history, ROTOR_FAILURE_STATUS):
        if values.get("level") == "ERROR":
            t = _number(values.get("t_detect_s"))
            note("rotor_failure_detector", t if t is not None else t_ns * 1e-9)
            break
    return first


def _nmpc_safe_entry(history: dict, t_fault: float) -> tuple[float | None, dict]:
    """(time (s) of the supervisor's safe_retract entry at or after ``t_fault``, or None; the
    values of the last nmpc diagnostic)."""
    t_safe = None
    last: dict = {}
    for _t_ns, values in _series(history, "nmpc: "):
        last = values
        t = _number(values.get("t_safe_entry_s"))
        if t_safe is None and t is not None and t >= t_fault - 1e-9:
            t_safe = t
    return t_safe, last


def recorded_rows(log):
    """(the log without its control steps that lack ground truth, number dropped).

    The recorder takes the ground truth best effort, so under load a graph log can miss a sample:
    its row is NaN (graph_log invents nothing), which :func:`classify` would read as a blown-up
    state.  Those rows are left out (the state is not known there, so nothing is concluded from it)."""
    from aphi.harness import ClosedLoopLog

    have = np.isfinite(np.asarray(log.p_world_ee)).all(axis=1) & np.isfinite(np.asarray(log.eta)).all(axis=1) \
        & np.isfinite(np.asarray(log.f_contact_truth)).all(axis=1)
    if have.all():
        return log, 0
    K = len(have)
    fields = {}
    for name, value in log.__dict__.items():
        if isinstance(value, np.ndarray) and value.shape[:1] == (K,):
            fields[name] = value[have]
        elif isinstance(value, list) and len(value) == K:
            fields[name] = [v for v, h in zip(value, have) if h]
        else:
            fields[name] = value
    return ClosedLoopLog(**fields), int(K - have.sum())


def _ints(values: dict, keys) -> dict[str, int]:
    return {k: int(v) for k, v in ((k, _number(values.get(k))) for k in keys) if v is not None}


def graph_fault_row(spec: FaultSpec, summary: dict, rec, T_s: float, t_end: float | None = None) -> dict:
    """The summary object of one fault of a graph run.

    ``summary``: run_graph's; ``rec``: the GraphRecording of its run.mcap (None if there is
    none); ``T_s``: control period (s); ``t_end``: end of the classified window (s)."""
    killed = summary.get("killed") or {}
    kill = spec.name == "node_kill"
    row = {"fault": str(spec), "detected": False, "time_to_detect_s": None, "outcome": None,
           "nonfinite_commands": None if rec is None else int(rec.nonfinite_commands),
           "collision": False, "applicable": True, "mode": MODE_GRAPH,
           "killed_node": next(iter(killed), None) if kill else None,
           "first_injection_s": next(iter(killed.values()), None) if kill else None,
           "graph": {k: summary.get(k) for k in ("status", "message", "out_dir", "mcap", "exit_code",
                                                  "sim_time_s", "real_time_factor")}}
    completed = summary.get("status") == "completed"
    if not completed:
        row["error"] = f"graph run {summary.get('status')}: {summary.get('message')}"
    if rec is None:
        row.setdefault("error", "no recording")
        return row
    order = sorted(graph_detections(rec.history, spec.t_start_s).items(), key=lambda kv: (kv[1], kv[0]))
    t_safe, nmpc = _nmpc_safe_entry(rec.history, spec.t_start_s)
    log, dropped = recorded_rows(rec.log)
    cls = classify(log, spec.t_start_s, T_s, t_safe is not None, t_end=t_end)
    cls["steps_without_truth"] = dropped
    detector, t_det = order[0] if order else (None, None)
    failed = _number(nmpc.get("failed_rotor"))
    row.update({
        "detected": detector is not None,
        "time_to_detect_s": None if t_det is None else round(t_det - spec.t_start_s, 6),
        "outcome": cls["outcome"] if completed else None,
        "collision": cls["collision"],
        "detector": detector,
        "detectors": {k: round(v - spec.t_start_s, 6) for k, v in order},
        "safe_retract_at_s": None if t_safe is None else round(t_safe - spec.t_start_s, 6),
        "final_mode": nmpc.get("mode"),
        "safe_reason": nmpc.get("safe_reason"),
        "failed_rotor": None if failed is None else int(failed) + 1,
        "supervisor": _ints(nmpc, ("stale_estimates", "invalid_estimates", "stale_references", "stale_forces",
                                   "held_commands", "safe_mode_entries", "rotor_failures",
                                   "nonfinite_commands_blocked")),
        "nmpc": _ints(nmpc, ("steps", "qp_failures", "fallbacks", "nonfinite_inputs", "unpublished_commands",
                             "stalled_commands", "injected_qp_failures", "skipped_periods")),
        "run": {k: v for k, v in cls.items() if k not in ("outcome", "collision")},
        "sim_end_s": float(len(rec.log.t) * T_s),
        "wall_time_s": round(float(summary.get("wall_time_s") or math.nan), 2),
    })
    return row


def read_graph_recording(summary: dict, scenario: Scenario):
    """(GraphRecording or None, robot, nmpc) of a graph run's run.mcap."""
    from aphi_control.core.nmpc_config import load_nmpc
    from aphi_base.params import load_robot
    from aphi.experiments.graph_log import GraphLogError, read_mcap

    robot = load_robot()
    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    if not summary.get("mcap"):
        return None, robot, nmpc
    try:
        rec = read_mcap(summary["mcap"], robot, nmpc.T_s, controller=scenario.controller, scenario=scenario)
    except GraphLogError:
        return None, robot, nmpc
    return rec, robot, nmpc


def graph_fault_rows(faults, summary: dict, rec, T_s: float) -> list[dict]:
    """The rows of the faults of one graph run (``aphi run SCENARIO --graph --fault ...``), each
    classified from its T to the end of the recording."""
    return [graph_fault_row(f, summary, rec, T_s) for f in parse_faults(faults)]


def run_graph_fault(scenario: Scenario, spec, seed: int, out_dir, *, kill_node: str | None = None,
                    echo: bool = False, end_s: float | None = None,
                    stall_timeout: float = GRAPH_STALL_TIMEOUT_S) -> dict:
    """One fault on ``scenario`` through the node graph (recorded in ``out_dir``); its summary object.

    The run lasts until :func:`fault_end_time` (or ``end_s``); ``kill_node`` is the node of
    node_kill (default: the launcher's, the maneuver node)."""
    from aphi.tools.launcher import DEFAULT_KILL_NODE, LaunchError, run_graph

    spec = spec if isinstance(spec, FaultSpec) else parse_fault(spec)
    end = fault_end_time(spec) if end_s is None else float(end_s)
    try:
        summary = run_graph(scenario.source, out_dir, seed, duration=end, echo=echo, stall_timeout=stall_timeout,
                            faults=[spec], kill_node=kill_node or DEFAULT_KILL_NODE)
    except LaunchError as exc:
        summary = {"status": "failed", "message": str(exc), "out_dir": str(out_dir)}
    rec, _robot, nmpc = read_graph_recording(summary, scenario)
    return graph_fault_row(spec, summary, rec, nmpc.T_s, t_end=end)


# --------------------------------------------------------------------------- summary


def _fmt(x, fmt="{:.3f}") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return fmt.format(x)
    return str(x)


def summary_markdown(rows: list[dict], scenario: str, seed: int, baseline: dict | None) -> str:
    lines = [f"# Fault campaign: {scenario}, estimated feedback, seed {seed}", "",
             "Each fault starts at T (the spec's time); the run ends "
             f"{POST_FAULT_S:g} s after the fault ends.  time_to_detect = first detector reaction - T.  "
             "mode: inprocess (the harness loop) or graph (the multi-process node graph in lockstep, "
             "classified from its recording).", "",
             "| fault | mode | detected | time to detect (s) | detector | outcome | non-finite commands | collision |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        outcome = r["outcome"] or ("n/a (graph only)" if not r.get("applicable", True) else "n/a")
        lines.append(f"| `{r['fault']}` | {r.get('mode', MODE_INPROCESS)} | {_fmt(r['detected'])} | "
                     f"{_fmt(r['time_to_detect_s'])} | {r.get('detector') or 'n/a'} | {outcome} | "
                     f"{_fmt(r['nonfinite_commands'])} | {_fmt(r['collision'])} |")
    lines += ["", "Details (supervisor: safe retract entered after T; rotor: failed rotor, 1-based):", ""]
    for r in rows:
        mode = r.get("mode", MODE_INPROCESS)
        if not r.get("applicable", True):
            lines.append(f"- `{r['fault']}`: {r['note']}")
            continue
        if "run" not in r:
            lines.append(f"- `{r['fault']}` ({mode}): {r.get('error', 'no result')}")
            continue
        run = r["run"]
        extra = ""
        if mode == MODE_GRAPH:
            extra = (f"; graph run: {r['graph'].get('message')}"
                     + (f"; killed node {r['killed_node']} at t = {_fmt(r['first_injection_s'])} s"
                        if r.get("killed_node") else "")
                     + (f"; safe reason {r['safe_reason']}" if r.get("safe_reason") not in (None, "none") else "")
                     + (f"; error: {r['error']}" if r.get("error") else ""))
        lines.append(f"- `{r['fault']}` ({mode}): detectors {r['detectors']}; safe retract at "
                     f"{_fmt(r['safe_retract_at_s'])} s; final mode {r['final_mode']}; longest contact loss "
                     f"{run['longest_contact_loss_s']:.3f} s; max tilt {run['tilt_max_deg']:.1f} deg; "
                     f"end speed {run['end_speed_mps']:.3f} m/s; max normal force {run['max_normal_force_N']:.1f} N"
                     + (f"; failed rotor {r['failed_rotor']}" if r.get("failed_rotor") else "") + extra)
    if baseline is not None:
        lines += ["", f"Baseline (no fault, same window, in-process): detectors that reacted on their own: "
                      f"{baseline.get('detectors') or 'none'}; outcome {baseline.get('outcome')}."]
    return "\n".join(lines) + "\n"


def parse_args(argv):
    from aphi.tools.launcher import DEFAULT_KILL_NODE, KILLABLE

    p = argparse.ArgumentParser(prog="aphi faults",
                                description="Fault-injection campaign: in-process, node_kill (or with --graph "
                                            "every fault) through the node graph.")
    p.add_argument("--out", default="out/faults", help="output folder (default out/faults)")
    p.add_argument("--scenario", default=SCENARIO, help=f"scenario (default {SCENARIO})")
    p.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    p.add_argument("--only", nargs="+", metavar="FAULT", help="run only these faults (names or full specs)")
    p.add_argument("--no-baseline", action="store_true", help="skip the run without fault")
    p.add_argument("--graph", action="store_true",
                   help="run every fault through the node graph (DIR/graph/NAME/; several minutes each)")
    p.add_argument("--kill-node", default=DEFAULT_KILL_NODE, choices=KILLABLE,
                   help=f"the node node_kill kills (default {DEFAULT_KILL_NODE})")
    p.add_argument("--echo", action="store_true", help="graph runs: show the nodes' log lines")
    return p.parse_args(argv)


def _select(only) -> list[str]:
    if not only:
        return list(CAMPAIGN)
    chosen = []
    for item in only:
        if "@" in item:
            chosen.append(item)
            continue
        match = [c for c in CAMPAIGN if c.split("@")[0] == item]
        if not match:
            raise ConfigError("--only", "fault", item, f"a campaign fault ({[c.split('@')[0] for c in CAMPAIGN]}) "
                                                       "or a NAME@T[:DURATION] spec")
        chosen += match
    return chosen


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        scenario = load_scenario(args.scenario)
        specs = [parse_fault(s) for s in _select(args.only)]
    except ConfigError as exc:
        print(f"aphi faults: {exc}", file=sys.stderr)
        return 2
    seed = scenario.seed if args.seed is None else args.seed
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    for spec in specs:
        if args.graph or spec.name in GRAPH_ONLY_FAULTS:
            row = run_graph_fault(scenario, spec, seed, out / "graph" / spec.name, kill_node=args.kill_node,
                                  echo=args.echo)
        else:
            row = run_fault(scenario, spec, seed)
        rows.append(row)
        print(f"{row['fault']:<24} {row['mode']:<9} detected={_fmt(row['detected']):<3} "
              f"t_detect={_fmt(row['time_to_detect_s']):>7} s "
              f"by {row.get('detector') or 'n/a':<32} outcome={row['outcome'] or 'n/a':<13} "
              f"nonfinite={row['nonfinite_commands']} collision={_fmt(row['collision'])}", flush=True)
    baseline = None
    if not args.no_baseline:
        t_f = min(s.t_start_s for s in specs) if specs else FAULT_TIME_S
        run = run_faults(scenario, [], seed, end_s=t_f + POST_FAULT_S + 0.5, t_watch=t_f)
        baseline = fault_row(FaultSpec("none", t_f, 0.0), run)
        baseline["fault"] = f"none (watched from {t_f:g} s)"
        write_json(baseline, out / "baseline.json")
    write_json(rows, out / "summary.json")
    (out / "summary.md").write_text(summary_markdown(rows, scenario.name, seed, baseline))
    print(f"wrote {out / 'summary.json'} and {out / 'summary.md'} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
