"""``aphi faults [--out DIR] [--scenario NAME] [--only NAME ...] [--graph]``: the fault campaign.

Each fault of :data:`CAMPAIGN` is injected into ``hybrid_slide_low`` at t = 22 s (in-process
through :class:`~aphi.harness.ClosedLoop`, or through the node graph: node_kill always, every
fault with ``--graph``), the run ends :data:`POST_FAULT_S` after the fault, and a run without
fault of the same scenario and seed is the baseline.  Writes ``DIR/summary.json`` (one object per
fault: ``fault``, ``detected``, ``time_to_detect_s``, ``outcome``, ``nonfinite_commands``,
``collision``, ``expected_detectors``, ``detector``, ``detectors``, ``in_contact_at_fault`` and
extras), ``DIR/summary.md`` and ``DIR/baseline.json``.

``detected``: an expected detector of the fault (:func:`aphi_faults.expected_detectors`) reacted
at or after the fault first acted and not in the baseline over the same window (:func:`judge`).
``outcome`` (:func:`classify`): ``diverged``, ``lost``, ``safe_retract``, ``contact_kept`` or
``free_flight_kept``.  The definitions in full: docs/FAULTS.md.
:func:`run_with_faults` is ``aphi run SCENARIO --fault ...`` in-process; :func:`graph_fault_rows`
gives the rows of ``aphi run SCENARIO --graph --fault ...``.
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
from aphi import overrides
from aphi.scenario import Scenario, load_scenario
from aphi_faults import GRAPH_ONLY_FAULTS, FaultSpec, expected_detectors, parse_fault, parse_faults
from aphi.harness import ClosedLoop

MODE_INPROCESS = "inprocess"
MODE_GRAPH = "graph"

SCENARIO = "hybrid_slide_low"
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
INPROCESS_DETECTORS = _COUNTER_DETECTORS + _FLAG_DETECTORS
"""The names of the in-process detectors (:meth:`DetectorObserver.values`)."""


@dataclass
class DetectorMonitor:
    """Every reaction at or after ``t_fault`` of every detector: a counter that increases or a flag
    that rises, compared with the sample before (the first one with the last sample before
    ``t_fault``)."""

    t_fault: float
    previous: dict | None = None
    events: dict = field(default_factory=dict)
    """{detector: [times (s) it reacted, ascending]}."""

    def sample(self, t: float, values: dict) -> None:
        if t >= self.t_fault - 1e-9:
            before = self.previous if self.previous is not None else {}
            for k, v in values.items():
                if v > before.get(k, 0):
                    self.events.setdefault(k, []).append(float(t))
        self.previous = values

    def set_time(self, name: str, t: float) -> None:
        """A reaction of a detector with its own time stamp (finer than the control step)."""
        if t >= self.t_fault - 1e-9:
            times = self.events.setdefault(name, [])
            times.append(float(t))
            times.sort()

    @property
    def first(self) -> dict[str, float]:
        """{detector: its first reaction (s)}."""
        return {k: v[0] for k, v in self.events.items() if v}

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
        del values["rotor_failure_detector"]   # latched; reported once below, at its own time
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


# --------------------------------------------------------------------------- judging


BASELINE_END_SLACK_S = 0.02
"""A baseline that ends this much before a judged window still judges it (s): a graph recording
ends with its last ground-truth sample, which can come a step or two early."""


@dataclass(frozen=True)
class Baseline:
    """What the detectors did in the run without fault (same scenario, seed and detectors): the
    reference a detection is judged against."""

    mode: str
    """``inprocess`` or ``graph``: the rows it judges."""
    t_from: float
    """Start of the watch (s)."""
    t_to: float
    """End of the run (s)."""
    events: dict
    """{detector: [times (s) it reacted]} in [t_from, t_to)."""

    def covers(self, t0: float, t1: float) -> bool:
        """Whether [t0, t1) (s) lies inside the watched window (up to :data:`BASELINE_END_SLACK_S`
        at its end)."""
        return t0 >= self.t_from - 1e-9 and t1 <= self.t_to + BASELINE_END_SLACK_S + 1e-9

    def fired(self, name: str, t0: float, t1: float) -> bool:
        """Whether detector ``name`` reacted in [t0, t1) (s)."""
        return _first_in(self.events.get(name, ()), t0, t1) is not None


REASON_NOT_APPLICABLE = "not applicable in-process (graph only)"
REASON_NOT_INJECTED = "the fault never acted"
REASON_NO_RECORDING = "no recording"
REASON_NO_BASELINE = "no baseline"
REASON_BASELINE_SHORT = "the baseline does not cover [{t0:.3f}, {t1:.3f}) s"
REASON_NONE_FIRED = "no expected detector ({expected}) fired in [{t0:.3f}, {t1:.3f}) s"
REASON_FALSE_POSITIVE = "expected detector {names} also fired in the baseline"


def _first_in(times, t0: float, t1: float) -> float | None:
    """The first of ``times`` in [t0, t1) (s), None if none."""
    return next((t for t in sorted(times) if t0 - 1e-9 <= t < t1 - 1e-9), None)


def judge(expected, events: dict, t_injection: float | None, t_end: float, baseline: Baseline | None) -> dict:
    """Whether one fault was detected (see the module doc).

    ``expected``: the fault's expected detectors (:func:`aphi_faults.expected_detectors`);
    ``events``: {detector: [reaction times (s)]} of the fault run; ``t_injection``: when the fault
    first acted (s, None: never); ``t_end``: end of the judged window (s); ``baseline``: the run
    without fault (None: not run).  Returns ``detected`` (True, False, or None when it cannot be
    judged), ``detector`` and ``t_detect_s`` (the first expected detector that reacted in
    [t_injection, t_end) and not in the baseline's same window; without a baseline the first that
    reacted, unjudged), ``baseline_false_positive`` (the expected detectors that reacted in the
    baseline's window; None without a baseline) and ``reason`` (why detected is not True)."""
    out = {"detected": None, "detector": None, "t_detect_s": None, "baseline_false_positive": None, "reason": None}
    if t_injection is None:
        out["reason"] = REASON_NOT_INJECTED
        return out
    window = {"t0": t_injection, "t1": t_end}
    fired = {}
    for d in expected:
        t = _first_in(events.get(d, ()), t_injection, t_end)
        if t is not None:
            fired[d] = t
    if baseline is None or not baseline.covers(t_injection, t_end):
        out["reason"] = REASON_NO_BASELINE if baseline is None else REASON_BASELINE_SHORT.format(**window)
    else:
        fp = [d for d in expected if baseline.fired(d, t_injection, t_end)]
        out["baseline_false_positive"] = fp
        fired = {d: t for d, t in fired.items() if d not in fp}
        out["detected"] = bool(fired)
        if not fired:
            out["reason"] = (REASON_FALSE_POSITIVE.format(names=", ".join(fp)) if fp else
                             REASON_NONE_FIRED.format(expected=", ".join(expected) or "none", **window))
    if fired:
        out["detector"], out["t_detect_s"] = min(fired.items(), key=lambda kv: (kv[1], kv[0]))
    return out


def detection_fields(spec: FaultSpec, expected, events: dict, t_injection: float | None, t_end: float,
                     baseline: Baseline | None) -> dict:
    """The detection keys of a row: the verdict of :func:`judge`, its times from the first
    injection and from T, the expected detectors and every detector's first reaction after T."""
    v = judge(expected, events, t_injection, t_end, baseline)
    t = v["t_detect_s"]
    first = sorted(((k, min(ts)) for k, ts in events.items() if ts and min(ts) >= spec.t_start_s - 1e-9),
                   key=lambda kv: (kv[1], kv[0]))
    return {
        "detected": v["detected"],
        "time_to_detect_s": None if t is None else round(t - t_injection, 6),
        "detector": v["detector"],
        "expected_detectors": list(expected),
        "time_to_detect_from_T_s": None if t is None else round(t - spec.t_start_s, 6),
        "baseline_false_positive": v["baseline_false_positive"],
        "reason": v["reason"],
        "judged_window_s": None if t_injection is None else [t_injection, t_end],
        "detectors": {k: round(t0 - spec.t_start_s, 6) for k, t0 in first},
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
    contact phases (push, slide).  A ground-truth sample (``p_world_ee``, ``v_world_ee``, ``eta``,
    ``f_contact_truth``) that is not finite in the window is a divergence: the outcome is
    ``diverged`` at its time (``diverged_at_s``) and the other numbers cover the samples before it."""
    k_end = len(log.t) if t_end is None else int(np.searchsorted(np.asarray(log.t), t_end - 1e-9))
    log = log.trim(max(k_end, 1))
    t = np.asarray(log.t)
    k0 = int(np.searchsorted(t, t_fault - 1e-9))
    truth_finite = np.ones(len(t), dtype=bool)
    for name in ("p_world_ee", "v_world_ee", "eta", "f_contact_truth"):
        truth_finite &= np.isfinite(np.asarray(getattr(log, name), dtype=float)).all(axis=1)
    bad = np.flatnonzero(~truth_finite[k0:])
    diverged_at = float(t[k0 + bad[0]]) if bad.size else None
    k_stop = k0 + int(bad[0]) if bad.size else len(t)   # the finite part of the window
    fn = -np.asarray(log.f_contact_truth)[:, 1]
    contact = fn > CONTACT_THRESHOLD_N
    collision = bool(np.asarray(log.body_collision).any())
    after = slice(k0, k_stop)
    tilt = _tilt_deg(np.asarray(log.eta)[after])
    longest, run = 0, 0
    contact_phase = np.array([p in ("push", "slide") for p in log.phase], dtype=bool)
    for c, phase_ok in zip(contact[after], contact_phase[after]):
        run = 0 if (c or not phase_ok) else run + 1
        longest = max(longest, run)
    in_contact_at_fault = bool(contact[k0 - 1]) if 0 < k0 <= len(t) else False
    n_end = max(1, int(round(HOVER_WINDOW_S / T_s)))
    kept = k_stop > k0
    end_speed = float(np.linalg.norm(np.asarray(log.v_world_ee)[k_stop - 1])) if kept else math.nan
    end_out_of_contact = bool(not contact[max(k0, k_stop - n_end):k_stop].any()) if kept else False
    tilt_max = float(tilt.max()) if tilt.size else 0.0
    if diverged_at is not None:
        outcome = "diverged"
    elif collision or tilt_max > LOST_TILT_DEG:
        outcome = "lost"
    elif safe_entered:
        outcome = "safe_retract" if end_out_of_contact and end_speed < HOVER_SPEED_MPS else "lost"
    elif in_contact_at_fault and (longest * T_s > CONTACT_LOSS_TOLERANCE_S + 1e-9
                                  or (contact_phase[-1] and not contact[-1])):
        outcome = "lost"
    else:
        outcome = "contact_kept" if in_contact_at_fault else "free_flight_kept"
    return {"outcome": outcome, "collision": collision, "in_contact_at_fault": in_contact_at_fault,
            "diverged_at_s": diverged_at, "nonfinite_truth_steps": int(bad.size),
            "longest_contact_loss_s": longest * T_s, "tilt_max_deg": tilt_max, "end_speed_mps": end_speed,
            "end_out_of_contact": end_out_of_contact,
            "max_normal_force_N": float(fn[after].max()) if kept else 0.0}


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
    return {"fault": str(spec), "detected": None, "time_to_detect_s": None, "outcome": None,
            "nonfinite_commands": 0, "collision": False, "applicable": False, "mode": MODE_INPROCESS,
            "expected_detectors": [], "reason": REASON_NOT_APPLICABLE,
            "note": "graph only: a node process is killed; the in-process loop has no processes. "
                    "aphi faults runs it through the node graph."}


def fault_row(spec: FaultSpec, run: FaultRun, baseline: Baseline | None = None) -> dict:
    """The summary object of one fault run, judged against ``baseline`` (the in-process run
    without fault; None: not judged, ``detected`` is None)."""
    sup = run.supervisor
    sc = sup.safety_counters
    T_s = run.nmpc.T_s
    t_end = min(fault_end_time(spec), len(run.log.t) * T_s)
    t_safe = sup.t_safe_entry
    safe_after = t_safe is not None and t_safe >= spec.t_start_s - 1e-9
    cls = classify(run.log, spec.t_start_s, T_s, safe_after, t_end=t_end)
    injected_at = run.first_injection_s(spec.name)
    detection = detection_fields(spec, expected_detectors(spec.name), run.observer.monitor_for(spec.t_start_s).events,
                                 injected_at, t_end, baseline)
    failure = run.loop.rotorcraft.failure
    return {
        "fault": str(spec),
        "detected": detection.pop("detected"),
        "time_to_detect_s": detection.pop("time_to_detect_s"),
        "outcome": cls["outcome"],
        "nonfinite_commands": int(run.loop.nonfinite_commands),
        "collision": cls["collision"],
        "applicable": True,
        "mode": MODE_INPROCESS,
        "in_contact_at_fault": cls["in_contact_at_fault"],
        "diverged_at_s": cls["diverged_at_s"],
        **detection,
        "first_injection_s": injected_at,
        "safe_retract_at_s": round(t_safe - spec.t_start_s, 6) if safe_after else None,
        "final_mode": sup.mode,
        "failed_rotor": None if failure is None else failure[0] + 1,
        "supervisor": sc.as_dict(),
        "nmpc": {k: int(v) for k, v in run.loop.faulty.counters.as_dict().items()},
        "injected_samples": run.injected(),
        "run": {k: v for k, v in cls.items() if k not in ("outcome", "collision")},
        "sim_end_s": float(len(run.log.t) * T_s),
        "wall_time_s": round(float(run.log.wall_time_s), 2),
    }


def run_fault(scenario: Scenario, spec, seed: int, end_s: float | None = None,
              baseline: Baseline | None = None) -> dict:
    """One fault on ``scenario``, judged against ``baseline`` (:func:`run_baseline`); its summary object."""
    spec = spec if isinstance(spec, FaultSpec) else parse_fault(spec)
    if spec.name in GRAPH_ONLY_FAULTS:
        return not_applicable_row(spec)
    run = run_faults(scenario, [spec], seed, end_s=fault_end_time(spec) if end_s is None else end_s)
    return fault_row(spec, run, baseline)


def baseline_row(baseline: Baseline, cls: dict | None, **extra) -> dict:
    """baseline.json's object for one baseline: its window, every detector that reacted (first
    time, number of reactions) and the run's outcome."""
    return {"mode": baseline.mode, "fault": f"none (watched from {baseline.t_from:g} s)",
            "window_s": [baseline.t_from, baseline.t_to],
            "detectors": {k: {"first_s": round(v[0], 6), "reactions": len(v)}
                          for k, v in sorted(baseline.events.items(), key=lambda kv: (kv[1][0], kv[0])) if v},
            "outcome": None if cls is None else cls["outcome"],
            "run": None if cls is None else {k: v for k, v in cls.items() if k != "outcome"}, **extra}


def run_baseline(scenario: Scenario, seed: int, t_from: float, t_to: float) -> tuple[Baseline, dict]:
    """The in-process run of ``scenario`` without fault until ``t_to``, its detectors watched from
    ``t_from`` (s): (the Baseline, its baseline.json object)."""
    run = run_faults(scenario, [], seed, end_s=t_to, t_watch=t_from)
    T_s = run.nmpc.T_s
    t_run = len(run.log.t) * T_s
    baseline = Baseline(MODE_INPROCESS, float(t_from), float(t_run),
                        {k: list(v) for k, v in run.observer.monitor_for(float(t_from)).events.items()})
    safe = run.supervisor.t_safe_entry is not None and run.supervisor.t_safe_entry >= t_from - 1e-9
    return baseline, baseline_row(baseline, classify(run.log, t_from, T_s, safe), final_mode=run.supervisor.mode,
                                  wall_time_s=round(float(run.log.wall_time_s), 2))


def run_with_faults(scenario: Scenario, faults, out_dir, seed: int | None = None, progress: bool = True,
                    figures: bool = True) -> dict:
    """``aphi run SCENARIO --fault ...`` in-process: the whole scenario with the faults and the supervisor.

    Writes ``metrics.json`` (the run metrics plus ``faults``: one summary object per fault, as in
    ``aphi faults`` but not judged: no baseline), ``faults.json``, ``series.npz`` and ``figures/``;
    returns the metrics.
    Bad specs and graph-only faults (node_kill) raise ConfigError before anything runs.
    """
    from aphi.experiments.metrics import compute_metrics
    from aphi.experiments.progress import ProgressBar
    from aphi.experiments.results import write_outputs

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
    ("simulator: ", "lockstep_timeouts", "simulator.lockstep_timeouts"),
)
"""(status name, or a prefix ending in ': ', value key, detector name) of the graph's counters."""
GRAPH_DETECTORS = tuple(d for _s, _k, d in GRAPH_COUNTER_DETECTORS) + _FLAG_DETECTORS
"""The names of the graph's detectors (:func:`graph_events`): the counters and the same flags."""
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


def graph_events(history: dict, t_from: float) -> dict[str, list[float]]:
    """{detector: [reaction times (s) at or after ``t_from``]} from a recording's diagnostics
    (``GraphRecording.history``, {status name: [(stamp ns, values)]}; see the module doc): a
    counter that grew since the diagnostic before, a flag that rose."""
    t_from_ns = int(round(t_from * 1e9))
    events: dict[str, list[float]] = {}

    def note(name: str, t: float) -> None:
        if t >= t_from - 1e-9:
            events.setdefault(name, []).append(float(t))

    for status, key, det in GRAPH_COUNTER_DETECTORS:
        before = 0.0
        for t_ns, values in _series(history, status):
            v = _number(values.get(key))
            if v is None:
                continue
            if t_ns >= t_from_ns and v > before:
                exact = _number(values.get("t_safe_entry_s")) if key == "safe_mode_entries" else None
                note(det, exact if exact is not None else t_ns * 1e-9)
            before = v
    before_invalid = before_old = False
    for t_ns, values in _series(history, POM_STATUS):
        invalid = values.get("level") != "OK"
        age = _number(values.get("mocap_age_s"))
        old = age is not None and age > MOCAP_AGE_ALERT_S
        if t_ns >= t_from_ns:
            if invalid and not before_invalid:
                note("estimator.invalid", t_ns * 1e-9)
            if old and not before_old:
                note("estimator.mocap_age", t_ns * 1e-9)
        before_invalid, before_old = invalid, old
    reported = set()
    for t_ns, values in _series(history, ROTOR_FAILURE_STATUS):
        if values.get("level") == "ERROR":
            t = _number(values.get("t_detect_s"))
            t = t if t is not None else t_ns * 1e-9
            if t not in reported:
                reported.add(t)
                note("rotor_failure_detector", t)
    return {k: sorted(v) for k, v in events.items()}


def graph_detections(history: dict, t_fault: float) -> dict[str, float]:
    """{detector: first reaction time (s) at or after ``t_fault``} (:func:`graph_events`)."""
    return {k: v[0] for k, v in graph_events(history, t_fault).items()}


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


def _ints(values: dict, keys) -> dict[str, int]:
    return {k: int(v) for k, v in ((k, _number(values.get(k))) for k in keys) if v is not None}


def graph_fault_row(spec: FaultSpec, summary: dict, rec, T_s: float, t_end: float | None = None,
                    baseline: Baseline | None = None) -> dict:
    """The summary object of one fault of a graph run.

    ``summary``: run_graph's; ``rec``: the GraphRecording of its run.mcap (None if there is
    none); ``T_s``: control period (s); ``t_end``: end of the classified and judged window (s,
    default the end of the recording); ``baseline``: the graph run without fault
    (:func:`run_graph_baseline`; None: not judged, ``detected`` is None)."""
    killed = summary.get("killed") or {}
    kill = spec.name == "node_kill"
    killed_node = next(iter(killed), None) if kill else None
    t_injection = next(iter(killed.values()), None) if kill else spec.t_start_s
    row = {"fault": str(spec), "detected": None, "time_to_detect_s": None, "outcome": None,
           "nonfinite_commands": None if rec is None else int(rec.nonfinite_commands),
           "collision": False, "applicable": True, "mode": MODE_GRAPH, "in_contact_at_fault": None,
           "diverged_at_s": None, "detector": None,
           "expected_detectors": list(expected_detectors(spec.name, graph=True, killed_node=killed_node)),
           "killed_node": killed_node, "first_injection_s": t_injection,
           "graph": {k: summary.get(k) for k in ("status", "message", "out_dir", "mcap", "exit_code",
                                                  "sim_time_s", "real_time_factor")}}
    completed = summary.get("status") == "completed"
    if not completed:
        row["error"] = f"graph run {summary.get('status')}: {summary.get('message')}"
    if rec is None:
        row.setdefault("error", REASON_NO_RECORDING)
        row["reason"] = REASON_NO_RECORDING
        return row
    t_rec = len(rec.log.t) * T_s
    t_end = t_rec if t_end is None else min(float(t_end), t_rec)
    detection = detection_fields(spec, row["expected_detectors"], graph_events(rec.history, spec.t_start_s),
                                 t_injection, t_end, baseline)
    t_safe, nmpc = _nmpc_safe_entry(rec.history, spec.t_start_s)
    cls = classify(rec.log, spec.t_start_s, T_s, t_safe is not None, t_end=t_end)
    failed = _number(nmpc.get("failed_rotor"))
    row.update(detection)
    row.update({
        "outcome": cls["outcome"] if completed else None,
        "collision": cls["collision"],
        "in_contact_at_fault": cls["in_contact_at_fault"],
        "diverged_at_s": cls["diverged_at_s"],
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
        "sim_end_s": float(t_rec),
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
    classified from its T to the end of the recording, not judged (no baseline)."""
    return [graph_fault_row(f, summary, rec, T_s) for f in parse_faults(faults)]


def run_graph_fault(scenario: Scenario, spec, seed: int, out_dir, *, kill_node: str | None = None,
                    echo: bool = False, end_s: float | None = None,
                    stall_timeout: float = GRAPH_STALL_TIMEOUT_S, baseline: Baseline | None = None) -> dict:
    """One fault on ``scenario`` through the node graph (recorded in ``out_dir``); its summary
    object, judged against ``baseline`` (:func:`run_graph_baseline`).

    The run lasts until :func:`fault_end_time` (or ``end_s``); ``kill_node`` is the node of
    node_kill (default: the launcher's, the maneuver node)."""
    spec = spec if isinstance(spec, FaultSpec) else parse_fault(spec)
    end = fault_end_time(spec) if end_s is None else float(end_s)
    summary = _run_graph(scenario, seed, out_dir, end, [spec], kill_node, echo, stall_timeout)
    rec, _robot, nmpc = read_graph_recording(summary, scenario)
    return graph_fault_row(spec, summary, rec, nmpc.T_s, t_end=end, baseline=baseline)


def run_graph_baseline(scenario: Scenario, seed: int, out_dir, t_from: float, t_to: float, *, echo: bool = False,
                       stall_timeout: float = GRAPH_STALL_TIMEOUT_S) -> tuple[Baseline | None, dict]:
    """The graph run of ``scenario`` without fault until ``t_to`` (recorded in ``out_dir``), its
    detectors watched from ``t_from`` (s): (the Baseline, or None if the run did not complete or
    left no recording; its baseline.json object)."""
    summary = _run_graph(scenario, seed, out_dir, t_to, [], None, echo, stall_timeout)
    rec, _robot, nmpc = read_graph_recording(summary, scenario)
    graph = {k: summary.get(k) for k in ("status", "message", "mcap", "wall_time_s")}
    if summary.get("status") != "completed" or rec is None:
        error = f"graph baseline run {summary.get('status')}: {summary.get('message')}" + \
            ("" if rec is not None else f"; {REASON_NO_RECORDING}")
        return None, {"mode": MODE_GRAPH, "fault": f"none (watched from {t_from:g} s)", "error": error,
                      "graph": graph}
    baseline = Baseline(MODE_GRAPH, float(t_from), float(len(rec.log.t) * nmpc.T_s),
                        graph_events(rec.history, t_from))
    t_safe, _last = _nmpc_safe_entry(rec.history, t_from)
    return baseline, baseline_row(baseline, classify(rec.log, t_from, nmpc.T_s, t_safe is not None, t_end=t_to),
                                  graph=graph)


def _run_graph(scenario: Scenario, seed: int, out_dir, end: float, faults, kill_node, echo: bool,
               stall_timeout: float) -> dict:
    """run_graph's summary (a failed launch as a summary with status ``failed``)."""
    from aphi.tools.launcher import DEFAULT_KILL_NODE, LaunchError, run_graph

    try:
        return run_graph(scenario.source, out_dir, seed, duration=end, echo=echo, stall_timeout=stall_timeout,
                         faults=faults, kill_node=kill_node or DEFAULT_KILL_NODE)
    except LaunchError as exc:
        return {"status": "failed", "message": str(exc), "out_dir": str(out_dir)}


# --------------------------------------------------------------------------- summary


def _fmt(x, fmt="{:.3f}") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return fmt.format(x)
    return str(x)


def _flags(r: dict) -> str:
    """The summary table's flags of row ``r``: a baseline false positive, why it is not detected,
    a divergence."""
    out = []
    if r.get("baseline_false_positive"):
        out.append("baseline false positive: " + ", ".join(r["baseline_false_positive"]))
    if r.get("detected") is not True and r.get("reason") and not r.get("baseline_false_positive"):
        out.append(r["reason"])
    if r.get("diverged_at_s") is not None:
        out.append(f"diverged at t = {r['diverged_at_s']:.3f} s")
    return "; ".join(out)


def summary_markdown(rows: list[dict], scenario: str, seed: int, baselines: dict | None) -> str:
    """summary.md: the table, one line of details per fault and the baselines (``baselines``:
    {mode: baseline.json object}; None or empty: no baseline was run)."""
    lines = [f"# Fault campaign: {scenario}, estimated feedback, seed {seed}", "",
             "Each fault starts at T (the spec's time); the run ends "
             f"{POST_FAULT_S:g} s after the fault ends.  detected: one of the fault's expected detectors reacted "
             "at or after the fault first acted and before the run's end, and did not react over the same window "
             "in the run without fault (same scenario, seed; n/a: not judged, see flags).  time to detect = that "
             "reaction - the fault's first injection.  Outcome: diverged (non-finite ground truth), lost, "
             "safe_retract, contact_kept (in contact at the fault, kept) or free_flight_kept (in free flight at "
             "the fault, flight went on).  mode: inprocess (the harness loop) or graph (the multi-process node "
             "graph in lockstep, classified from its recording).", "",
             "| fault | mode | detected | expected detector | time to detect (s) | detector | outcome | "
             "in contact at fault | non-finite commands | collision | flags |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        outcome = r["outcome"] or ("n/a (graph only)" if not r.get("applicable", True) else "n/a")
        expected = ", ".join(r.get("expected_detectors") or ()) or "n/a"
        lines.append(f"| `{r['fault']}` | {r.get('mode', MODE_INPROCESS)} | {_fmt(r['detected'])} | {expected} | "
                     f"{_fmt(r['time_to_detect_s'])} | {r.get('detector') or 'n/a'} | {outcome} | "
                     f"{_fmt(r.get('in_contact_at_fault'))} | {_fmt(r['nonfinite_commands'])} | "
                     f"{_fmt(r['collision'])} | {_flags(r)} |")
    lines += ["", "Details (detectors: every reaction, s after T; supervisor: safe retract entered after T; "
                  "rotor: failed rotor, 1-based):", ""]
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
        lines.append(f"- `{r['fault']}` ({mode}): first injection at t = {_fmt(r.get('first_injection_s'))} s; "
                     f"detectors {r['detectors']}; safe retract at "
                     f"{_fmt(r['safe_retract_at_s'])} s; final mode {r['final_mode']}; longest contact loss "
                     f"{run['longest_contact_loss_s']:.3f} s; max tilt {run['tilt_max_deg']:.1f} deg; "
                     f"end speed {_fmt(run['end_speed_mps'])} m/s; max normal force {run['max_normal_force_N']:.1f} N"
                     + (f"; failed rotor {r['failed_rotor']}" if r.get("failed_rotor") else "") + extra)
    lines.append("")
    if not baselines:
        lines.append("No baseline run (--no-baseline): no detection is judged (detected n/a).")
    for mode, b in (baselines or {}).items():
        if b.get("error"):
            lines.append(f"Baseline ({mode}): {b['error']}: the {mode} rows are not judged (detected n/a).")
            continue
        t0, t1 = b["window_s"]
        reacted = {k: v["first_s"] for k, v in b["detectors"].items()}
        lines.append(f"Baseline (no fault, {mode}, watched in [{t0:g}, {t1:g}) s): detectors that reacted on their "
                     f"own (first time, s): {reacted or 'none'}; outcome {b.get('outcome')}.")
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
    p.add_argument("--no-baseline", action="store_true",
                   help="skip the runs without fault: no detection is judged (detected null, reason 'no baseline')")
    p.add_argument("--graph", action="store_true",
                   help="run every fault through the node graph (DIR/graph/NAME/; several minutes each)")
    p.add_argument("--kill-node", default=DEFAULT_KILL_NODE, choices=KILLABLE,
                   help=f"the node node_kill kills (default {DEFAULT_KILL_NODE})")
    p.add_argument("--echo", action="store_true", help="graph runs: show the nodes' log lines")
    overrides.add_argument(p)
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
        overrides.from_args(args.param, [args.scenario])
        scenario = load_scenario(args.scenario)
        specs = [parse_fault(s) for s in _select(args.only)]
    except ConfigError as exc:
        print(f"aphi faults: {exc}", file=sys.stderr)
        return 2
    seed = scenario.seed if args.seed is None else args.seed
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    graph_specs = [s for s in specs if args.graph or s.name in GRAPH_ONLY_FAULTS]
    inproc_specs = [s for s in specs if s not in graph_specs]
    baselines: dict[str, Baseline | None] = {}
    baseline_rows: dict[str, dict] = {}
    if not args.no_baseline:
        for mode, chosen in ((MODE_INPROCESS, inproc_specs), (MODE_GRAPH, graph_specs)):
            if not chosen:
                continue
            t_from = min(s.t_start_s for s in chosen)
            t_to = max(fault_end_time(s) for s in chosen)
            if mode == MODE_INPROCESS:
                baselines[mode], baseline_rows[mode] = run_baseline(scenario, seed, t_from, t_to)
            else:
                baselines[mode], baseline_rows[mode] = run_graph_baseline(
                    scenario, seed, out / "graph" / "baseline", t_from, t_to, echo=args.echo)
            print(f"baseline ({mode}, no fault, [{t_from:g}, {t_to:g}) s): "
                  f"{baseline_rows[mode].get('error') or list(baseline_rows[mode]['detectors']) or 'no detector'}",
                  flush=True)
        write_json(baseline_rows, out / "baseline.json")
    rows = []
    for spec in specs:
        if spec in graph_specs:
            row = run_graph_fault(scenario, spec, seed, out / "graph" / spec.name, kill_node=args.kill_node,
                                  echo=args.echo, baseline=baselines.get(MODE_GRAPH))
        else:
            row = run_fault(scenario, spec, seed, baseline=baselines.get(MODE_INPROCESS))
        rows.append(row)
        print(f"{row['fault']:<24} {row['mode']:<9} detected={_fmt(row['detected']):<3} "
              f"t_detect={_fmt(row['time_to_detect_s']):>7} s "
              f"by {row.get('detector') or 'n/a':<32} outcome={row['outcome'] or 'n/a':<16} "
              f"in_contact={_fmt(row.get('in_contact_at_fault'))} "
              f"nonfinite={row['nonfinite_commands']} collision={_fmt(row['collision'])}"
              + (f" [{_flags(row)}]" if _flags(row) else ""), flush=True)
    write_json(rows, out / "summary.json")
    (out / "summary.md").write_text(summary_markdown(rows, scenario.name, seed, baseline_rows))
    print(f"wrote {out / 'summary.json'} and {out / 'summary.md'} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
