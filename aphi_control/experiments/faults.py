"""``aphi faults [--out DIR] [--scenario NAME] [--only NAME ...]``: the in-process fault campaign.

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
safe mode), the :class:`~aphi_control.core.safety.RotorFailureDetector` (measured versus
commanded rotor speeds, per physics step; a detection sends the supervisor to safe_retract) and
the rotorcraft's :class:`~aphi_control.core.safety.InputWatchdog` (between the command stream and
the ESC).  ``time_to_detect_s`` = detection time - T.

Outcome: ``lost`` if the body collided, the tilt exceeded :data:`LOST_TILT_DEG`, or contact was
lost for more than :data:`CONTACT_LOSS_TOLERANCE_S` without a safe retract, or a safe retract did
not end hovering out of contact; ``safe_retract`` if the supervisor retracted and the robot ended
hovering (out of contact, |v| < :data:`HOVER_SPEED_MPS`); ``contact_kept`` otherwise.

``node_kill`` is graph-only (a node process is killed): in-process it is reported with
``detected = false``, ``outcome = null`` and ``applicable = false``.

:func:`run_with_faults` is the in-process ``aphi run SCENARIO --fault NAME@T[:DURATION]``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aphi_control.core.errors import ConfigError
from aphi_control.core.rotation import quat_to_matrix
from aphi_control.core.safety import InputWatchdog, RotorFailureDetector, SafetyParams, SafetySupervisor
from aphi_control.core.state import controller_input_from_body
from aphi_control.experiments.run import build_closed_loop, write_json
from aphi_control.experiments.scenario import Scenario, load_scenario
from aphi_control.faults import FaultSpec, FaultyController, FaultySimulator, GRAPH_ONLY_FAULTS, parse_fault, \
    parse_faults
from aphi_control.harness import ClosedLoop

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
    "node_kill@22",           # graph only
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


class MonitoredLoop(ClosedLoop):
    """The harness's loop with the estimate time stamped as the estimator's (not the simulator's),
    detectors sampled each control step, and the rotor-failure detector fed each physics step."""

    def attach(self, supervisor: SafetySupervisor, rotor_detector: RotorFailureDetector | None,
               watchdog: InputWatchdog | None, monitors: list[DetectorMonitor]) -> None:
        self.supervisor = supervisor
        self.rotor_detector = rotor_detector
        self.watchdog = watchdog
        self.monitors = {m.t_fault: m for m in monitors}

    def monitor_for(self, t_fault: float) -> DetectorMonitor:
        return self.monitors[t_fault]

    def _detector_values(self, s) -> dict:
        ft = self.ft_filter
        nc = self.supervisor.controller.counters.as_dict()
        sc = self.supervisor.safety_counters
        det = self.rotor_detector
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
            "input_watchdog.trips": self.watchdog.trips if self.watchdog is not None else 0,
            "rotor_failure_detector": int(det is not None and det.failed),
        }

    def _input_estimated(self, out):
        s = self.estimator.state()
        self._R_est = quat_to_matrix(s.q_world_body)
        f = self._ft_last.f_contact_surface if self._ft_last is not None else np.zeros(3)
        values = self._detector_values(s)
        for m in self.monitors.values():
            m.sample(out.t, values)
        return controller_input_from_body(s.t, s.p_world_body, s.v_world_body, s.q_world_body, s.omega_body,
                                          f, self.o_be, valid=bool(s.valid))

    def _feed_estimator(self, out) -> None:
        super()._feed_estimator(out)
        det = self.rotor_detector
        if det is not None and not det.failed:
            if det.update(out.t, self.sim.last_command_hz, out.rotor_speed_hz, self.sim.dt) is not None:
                for m in self.monitors.values():
                    m.set_time("rotor_failure_detector", det.t_detect)
                self.supervisor.notify_rotor_failure(det.t_detect, det.failed_rotor)


@dataclass
class FaultRun:
    """Everything one fault run produced."""

    loop: MonitoredLoop
    log: object
    robot: object
    nmpc: object
    faults: list
    sim: FaultySimulator
    controller: FaultyController
    supervisor: SafetySupervisor


def build_fault_loop(scenario: Scenario, faults, seed: int, safety: SafetyParams | None = None,
                     t_watch: float | None = None):
    """(MonitoredLoop, robot, nmpc) for ``scenario`` with ``faults`` injected and the supervisor on.

    One detector monitor per distinct fault start (or at ``t_watch`` only) compares with the
    values just before that time; with several faults, a reaction is attributed by time."""
    faults = parse_faults(faults)
    base, robot, nmpc = build_closed_loop(scenario, seed, truth=False)
    watchdog = InputWatchdog()
    sim = FaultySimulator(base.sim, faults, watchdog=watchdog)
    ctl = FaultyController(base.controller, faults)
    starts = sorted({f.t_start_s for f in faults}) if t_watch is None else [float(t_watch)]
    supervisor = SafetySupervisor(ctl, safety if safety is not None else SafetyParams(control_period_s=nmpc.T_s),
                                  clock=lambda: sim.t)
    watchdog.reset(sim.last_output.rotor_speed_hz, t0=sim.t)
    loop = MonitoredLoop(robot, None, None, supervisor, base.trajectory, T_s=nmpc.T_s, N=nmpc.N, T_st=nmpc.T_st,
                         feedback="estimated", seed=seed, simulator=sim, estimator=base.estimator,
                         ft_filter=base.ft_filter)
    loop.attach(supervisor, RotorFailureDetector(robot), watchdog, [DetectorMonitor(t) for t in starts])
    return loop, robot, nmpc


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
    loop, robot, nmpc = build_fault_loop(scenario, faults, seed, t_watch=t_watch)
    duration = scenario.duration_s if end_s is None else float(end_s)
    log = loop.run(duration, progress=progress)
    return FaultRun(loop, log, robot, nmpc, faults, loop.sim, loop.supervisor.controller, loop.supervisor)


def fault_end_time(spec: FaultSpec, post_s: float = POST_FAULT_S) -> float:
    d = spec.duration_s if math.isfinite(spec.duration_s) else 0.0
    return spec.t_start_s + d + post_s


def not_applicable_row(spec: FaultSpec) -> dict:
    return {"fault": str(spec), "detected": False, "time_to_detect_s": None, "outcome": None,
            "nonfinite_commands": 0, "collision": False, "applicable": False,
            "note": "graph only: a node process is killed; the in-process loop has no processes. "
                    "The graph campaign (launcher + watchdogs) reports it."}


def fault_row(spec: FaultSpec, run: FaultRun) -> dict:
    """The summary object of one fault run."""
    sup = run.supervisor
    sc = sup.safety_counters
    order = run.loop.monitor_for(spec.t_start_s).ordered()
    detector, t_det = order[0] if order else (None, None)
    t_safe = sup.t_safe_entry
    safe_after = t_safe is not None and t_safe >= spec.t_start_s - 1e-9
    cls = classify(run.log, spec.t_start_s, run.nmpc.T_s, safe_after, t_end=fault_end_time(spec))
    injected_at = (run.controller.first_injection_s() if spec.name == "qp_fail"
                   else run.sim.first_injection_s(spec.name))
    det = run.loop.rotor_detector
    return {
        "fault": str(spec),
        "detected": detector is not None,
        "time_to_detect_s": None if t_det is None else round(t_det - spec.t_start_s, 6),
        "outcome": cls["outcome"],
        "nonfinite_commands": int(run.sim.nonfinite_commands),
        "collision": cls["collision"],
        "applicable": True,
        "detector": detector,
        "detectors": {k: round(v - spec.t_start_s, 6) for k, v in order},
        "first_injection_s": injected_at,
        "safe_retract_at_s": round(t_safe - spec.t_start_s, 6) if safe_after else None,
        "final_mode": sup.mode,
        "failed_rotor": None if det is None or det.failed_rotor is None else det.failed_rotor + 1,
        "supervisor": sc.as_dict(),
        "nmpc": {k: int(v) for k, v in run.supervisor.controller.counters.as_dict().items()},
        "injected_samples": dict(run.sim.injected, **({"qp_fail": run.controller.injected_qp_failures}
                                                      if spec.name == "qp_fail" else {})),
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
    from aphi_control.experiments.metrics import compute_metrics
    from aphi_control.experiments.run import ProgressBar, write_outputs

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
    lines = [f"# Fault campaign: {scenario}, in-process, estimated feedback, seed {seed}", "",
             "Each fault starts at T (the spec's time); the run ends "
             f"{POST_FAULT_S:g} s after the fault ends.  time_to_detect = first detector reaction - T.", "",
             "| fault | detected | time to detect (s) | detector | outcome | non-finite commands | collision |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['fault']}` | {_fmt(r['detected'])} | {_fmt(r['time_to_detect_s'])} | "
                     f"{r.get('detector') or 'n/a'} | {r['outcome'] or 'n/a (graph only)'} | "
                     f"{r['nonfinite_commands']} | {_fmt(r['collision'])} |")
    lines += ["", "Details (supervisor: safe retract entered after T; rotor: failed rotor, 1-based):", ""]
    for r in rows:
        if not r.get("applicable", True):
            lines.append(f"- `{r['fault']}`: {r['note']}")
            continue
        run = r["run"]
        lines.append(f"- `{r['fault']}`: detectors {r['detectors']}; safe retract at "
                     f"{_fmt(r['safe_retract_at_s'])} s; final mode {r['final_mode']}; longest contact loss "
                     f"{run['longest_contact_loss_s']:.3f} s; max tilt {run['tilt_max_deg']:.1f} deg; "
                     f"end speed {run['end_speed_mps']:.3f} m/s; max normal force {run['max_normal_force_N']:.1f} N"
                     + (f"; failed rotor {r['failed_rotor']}" if r.get("failed_rotor") else ""))
    if baseline is not None:
        lines += ["", f"Baseline (no fault, same window): detectors that reacted on their own: "
                      f"{baseline.get('detectors') or 'none'}; outcome {baseline.get('outcome')}."]
    return "\n".join(lines) + "\n"


def parse_args(argv):
    p = argparse.ArgumentParser(prog="aphi faults", description="In-process fault-injection campaign.")
    p.add_argument("--out", default="out/faults", help="output folder (default out/faults)")
    p.add_argument("--scenario", default=SCENARIO, help=f"scenario (default {SCENARIO})")
    p.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    p.add_argument("--only", nargs="+", metavar="FAULT", help="run only these faults (names or full specs)")
    p.add_argument("--no-baseline", action="store_true", help="skip the run without fault")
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
        row = run_fault(scenario, spec, seed)
        rows.append(row)
        print(f"{row['fault']:<24} detected={_fmt(row['detected']):<3} t_detect={_fmt(row['time_to_detect_s']):>7} s "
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
