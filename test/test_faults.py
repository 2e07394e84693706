"""Fault specs, the fault-injection wrappers on synthetic cases, and one short closed-loop fault run."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_control.core.safety import SafetySupervisor
from aphi_faults import (DEFAULT_DURATIONS_S, FAULT_NAMES, GRAPH_ONLY_FAULTS, CommandStall, FaultSpec,
                         FaultyController, RotorLoss, SensorFaults, parse_fault, parse_fault_parameter, parse_faults)
from aphi_sim.core.sensors import FtSample, GroundTruth, ImuSample, MocapSample, SimOutput

DT = 0.001
HOVER_HZ = 65.0


# --------------------------------------------------------------------------- specs


@pytest.mark.parametrize("spec, name, t, d", [
    ("mocap_dropout@22:0.5", "mocap_dropout", 22.0, 0.5),
    ("mocap_dropout@3", "mocap_dropout", 3.0, DEFAULT_DURATIONS_S["mocap_dropout"]),
    ("ft_spike@1.5", "ft_spike", 1.5, 0.0),
    (" qp_fail@0:0.02 ", "qp_fail", 0.0, 0.02),
    ("rotor_loss@10", "rotor_loss", 10.0, math.inf),
    ("rotor_loss@10:1", "rotor_loss", 10.0, 1.0),
    ("node_kill@5", "node_kill", 5.0, math.inf),
    ("imu_nan@1e1:5e-2", "imu_nan", 10.0, 0.05),
])
def test_parse_valid(spec, name, t, d):
    f = parse_fault(spec)
    assert (f.name, f.t_start_s, f.duration_s) == (name, t, d)
    assert parse_fault(str(f)) == f  # str round-trips


def test_every_name_parses():
    assert [parse_fault(f"{n}@1").name for n in FAULT_NAMES] == list(FAULT_NAMES)
    assert parse_faults(["ft_nan@1", FaultSpec("qp_fail", 2.0, 0.0)])[1].name == "qp_fail"


@pytest.mark.parametrize("spec, words", [
    ("", "non-empty"),
    ("   ", "non-empty"),
    ("mocap_dropout", "'@'"),
    ("mocap_dropout@1@2", "'@'"),
    ("gps_loss@1", "one of"),
    ("@1", "one of"),
    ("ft_nan@", "number"),
    ("ft_nan@abc", "number"),
    ("ft_nan@-1", ">= 0"),
    ("ft_nan@nan", "finite"),
    ("ft_nan@inf", "finite"),
    ("ft_nan@1:", "number"),
    ("ft_nan@1:x", "number"),
    ("ft_nan@1:-0.5", ">= 0"),
    ("ft_nan@1:inf", "finite"),
    ("ft_nan@1:2:3", "at most one ':'"),
    ("ft_nan@1e9", "<="),
    (None, "a string"),
    (3, "a string"),
])
def test_parse_errors_name_the_problem(spec, words):
    with pytest.raises(ConfigError) as exc:
        parse_fault(spec)
    assert words in str(exc.value)
    assert "--fault" in str(exc.value)


# --------------------------------------------------------------------------- the routing table


def test_every_fault_has_one_route_and_every_node_parameter_names_its_own():
    from aphi_faults import ROUTES, faults_for

    assert tuple(ROUTES) == FAULT_NAMES
    assert faults_for("simulator") == ("mocap_dropout", "mocap_jump", "imu_nan", "ft_spike", "ft_nan")
    assert faults_for("rotorcraft") == ("rotor_loss",) and faults_for("nmpc") == ("qp_fail", "command_stall")
    assert GRAPH_ONLY_FAULTS == ("node_kill",) and ROUTES["node_kill"].parameter is None
    with pytest.raises(ConfigError) as exc:
        parse_fault_parameter(["rotor_loss@1"], "simulator", "parameters of node 'simulator'")
    assert "sim.faults" in str(exc.value) and "injected by the rotorcraft node" in str(exc.value)


def test_every_fault_names_expected_detectors_that_exist():
    """The expected-detector table: every name is a detector the campaign reads (in-process or in the
    graph), every fault but node_kill has one in both modes, node_kill has one per killable node."""
    from aphi.experiments.faults import GRAPH_DETECTORS, INPROCESS_DETECTORS
    from aphi.tools.launcher import KILLABLE
    from aphi_faults import KILL_DETECTORS, expected_detectors

    for name in FAULT_NAMES:
        if name in GRAPH_ONLY_FAULTS:
            assert expected_detectors(name) == ()
            continue
        assert expected_detectors(name) and set(expected_detectors(name)) <= set(INPROCESS_DETECTORS), name
        assert expected_detectors(name, graph=True) and set(expected_detectors(name, graph=True)) <= \
            set(GRAPH_DETECTORS), name
    assert set(KILL_DETECTORS) == set(KILLABLE)
    for node in KILLABLE:
        got = expected_detectors("node_kill", graph=True, killed_node=node)
        assert got and set(got) <= set(GRAPH_DETECTORS), node
    assert expected_detectors("node_kill", graph=True, killed_node="maneuver") == ("nmpc.reference_down",)
    assert expected_detectors("imu_nan", graph=True) == ("estimator.imu_rejected", "estimator.imu_rejected_msgs")
    assert expected_detectors("rotor_loss") == ("rotor_failure_detector",)


def test_inprocess_detector_names_are_what_the_observer_samples():
    from types import SimpleNamespace

    from aphi.experiments.faults import INPROCESS_DETECTORS, DetectorObserver

    state = SimpleNamespace(imu_rejected=0, mocap_rejected_gate=0, mocap_rejected_nonfinite=0, mocap_rejected_stale=0,
                            mocap_age_s=0.0, valid=True)
    sc = SimpleNamespace(stale_estimates=0, invalid_estimates=0, safe_mode_entries=0)
    loop = SimpleNamespace(estimator=SimpleNamespace(state=lambda: state),
                           ft_filter=SimpleNamespace(rejected_spikes=0, rejected_nonfinite=0, saturated_samples=0),
                           faulty=SimpleNamespace(counters=SimpleNamespace(as_dict=lambda: {"qp_failures": 0})),
                           supervisor=SimpleNamespace(safety_counters=sc),
                           rotorcraft=SimpleNamespace(counters={"watchdog_trips": 0}, failure=None))
    assert sorted(DetectorObserver.values(loop)) == sorted(INPROCESS_DETECTORS)


# --------------------------------------------------------------------------- sensor faults on synthetic samples


class FakeSim:
    """Every step: IMU and F/T samples, motion capture every 10 steps."""

    def __init__(self) -> None:
        self.k = 0

    def step(self) -> SimOutput:
        self.k += 1
        t = self.k * DT
        z = np.zeros(3)
        truth = GroundTruth(t, np.array([0.0, 1.8, 1.5]), np.array([1.0, 0, 0, 0]), z, z, np.array([0, 2.5, 1.5]),
                            z, z, 0.0, False, False, np.full(6, 5.3))
        mocap = MocapSample(t, t, np.array([0.0, 1.8, 1.5]), np.array([1.0, 0, 0, 0])) if self.k % 10 == 0 else None
        return SimOutput(t, ImuSample(t, np.array([0, 0, 9.81]), np.zeros(3)), mocap,
                         FtSample(t, np.array([0.0, -4.0, 0.0]), np.zeros(3)), np.full(6, HOVER_HZ), truth)


def run(faults: SensorFaults, steps: int) -> list:
    sim = FakeSim()
    return [faults.apply(sim.step()) for _ in range(steps)]


def t_of(outs, pred):
    return [round(o.t, 6) for o in outs if pred(o)]


def test_mocap_dropout_window():
    outs = run(SensorFaults(["mocap_dropout@0.1:0.05"]), 300)
    dropped = [o for o in outs if 0.1 - 1e-9 <= o.t < 0.15 - 1e-9 and round(o.t * 1000) % 10 == 0]
    assert dropped and all(o.mocap is None for o in dropped)
    assert all(o.mocap is not None for o in outs if round(o.t * 1000) % 10 == 0 and not 0.1 <= o.t < 0.15)


def test_mocap_jump_one_shot():
    outs = run(SensorFaults(["mocap_jump@0.095"]), 300)
    jumped = t_of(outs, lambda o: o.mocap is not None and o.mocap.p_world_body[1] > 2.0)
    assert jumped == [0.1]
    o = [o for o in outs if round(o.t, 6) == 0.1][0]
    np.testing.assert_allclose(o.mocap.p_world_body, [0.0, 2.3, 1.5])


def test_imu_nan_and_ft_faults():
    faults = SensorFaults(["imu_nan@0.05:0.01", "ft_spike@0.02", "ft_nan@0.1:0.003", "qp_fail@0.1"])
    outs = run(faults, 200)
    assert t_of(outs, lambda o: not np.isfinite(o.imu.specific_force_body).any()) == \
        [round(0.05 + 0.001 * i, 6) for i in range(10)]
    assert all(np.isnan(o.imu.angular_rate_body).all() for o in outs if 0.05 <= o.t < 0.06 - 1e-9)
    spikes = [o for o in outs if o.ft.force_ee[1] < -100.0]
    assert [round(o.t, 6) for o in spikes] == [0.02]
    np.testing.assert_allclose(spikes[0].ft.force_ee, [0.0, -204.0, 0.0])
    assert t_of(outs, lambda o: np.isnan(o.ft.force_ee).all() and np.isnan(o.ft.torque_ee).all()) == \
        [0.1, 0.101, 0.102]
    assert faults.injected == {"imu_nan": 10, "ft_spike": 1, "ft_nan": 3}  # qp_fail is not a sensor fault
    assert faults.first_injection_s("ft_spike") == pytest.approx(0.02)


# --------------------------------------------------------------------------- command stall and rotor loss


def test_command_stall_blocks_the_periods_of_its_window_once_each():
    stall = CommandStall(["command_stall@0.1:0.05", "ft_nan@0.1"])
    blocked = [k for k in range(100) if stall.blocks(k * 0.004)]
    assert blocked == list(range(25, 38))  # [0.1, 0.15): periods 25..37
    assert stall.injected == {"command_stall": 13} and stall.first_injection_s("command_stall") == pytest.approx(0.1)
    one = CommandStall(["command_stall@0.101:0"])
    assert [k for k in range(100) if one.blocks(k * 0.004)] == [26]
    assert not CommandStall([]).blocks(0.1)


@pytest.mark.parametrize("mode", ["off", "stuck"])
def test_rotor_loss_on_the_rotorcraft_speeds(robot, mode):
    from aphi_control.core.rotorcraft import Rotorcraft, load_rotorcraft_params

    params = load_rotorcraft_params(control_period_s=0.004, physics_step_s=DT, imu_rate_hz=1000.0)
    rc = Rotorcraft(robot, params, rotor_loss=RotorLoss(parse_fault("rotor_loss@0.05"), 2, mode))
    hover = rc.hover_hz
    rows = [(k * 0.004 + j * DT, w) for k in range(25) for j, w in enumerate(rc.period(k * 0.004, hover + 0.01 * k))]
    before = [w for t, w in rows if t < 0.05 - 1e-9]
    after = [w for t, w in rows if t >= 0.05 - 1e-9]
    assert all(w[2] > 60.0 for w in before)
    expected = 0.0 if mode == "off" else after[0][2]
    assert all(w[2] == expected for w in after) and (expected == 0.0 or expected > 60.0)
    assert all(w[0] > 60.0 for w in after)  # the others are untouched
    assert rc.rotor_loss.steps_affected == len(after)
    if mode == "off":  # the detector sees it: the rule's own failure report
        assert rc.failure is not None and rc.failure[0] == 2 and rc.counters["rotor_failures"] == 1


def test_rotor_loss_off_gives_no_thrust_on_the_real_simulator(robot, world, sensors):
    from aphi_control.core.rotorcraft import Rotorcraft, load_rotorcraft_params
    from aphi_sim.core.simulator import Simulator

    sim = Simulator(robot, world, sensors.noiseless(), seed=0)
    params = load_rotorcraft_params(control_period_s=0.004, physics_step_s=sim.dt, imu_rate_hz=1000.0)
    rc = Rotorcraft(robot, params, rotor_loss=RotorLoss(parse_fault("rotor_loss@0.01"), 0))
    w_hover = sim.hover_speed_hz
    for k in range(5):
        for w in rc.period(k * 0.004, w_hover):
            out = sim.step(w)
    assert out.rotor_speed_hz[0] == 0.0 and out.truth.thrust_n[0] == 0.0
    np.testing.assert_allclose(out.rotor_speed_hz[1:], w_hover[1:])


def test_injector_argument_checks():
    with pytest.raises(ConfigError):
        RotorLoss(parse_fault("rotor_loss@1"), rotor_index=6)
    with pytest.raises(ConfigError):
        RotorLoss(parse_fault("rotor_loss@1"), 0, "wobbly")
    with pytest.raises(ConfigError):
        RotorLoss(parse_fault("qp_fail@1"))
    with pytest.raises(ConfigError):
        FaultyController(object(), ["qp_fail@1"])
    with pytest.raises(ConfigError):
        SensorFaults(["gps@1"])
    with pytest.raises(ConfigError):
        SensorFaults([], mocap_jump_m=(0.0, 1.0))


class FakeNmpc:
    def __init__(self):
        self.gamma_cmd = np.full(6, 5.3)
        self.fail_next_qp = 0
        self.seen: list[int] = []

    def step(self, inp, ref):
        self.seen.append(self.fail_next_qp)
        self.fail_next_qp = 0
        return "result"


class Inp:
    def __init__(self, t):
        self.t = t


def test_faulty_controller_sets_the_hook_in_the_window_only():
    nmpc = FakeNmpc()
    ctl = FaultyController(nmpc, ["qp_fail@0.1:0.02", "ft_nan@0.0"])
    assert ctl.inner is nmpc
    assert SafetySupervisor(ctl, initial_command_hz=np.full(6, HOVER_HZ)).inner is nmpc  # the harness's gamma_cmd
    for k in range(60):
        assert ctl.step(Inp(k * 0.004), None) == "result"
    assert [k for k, v in enumerate(nmpc.seen) if v] == [25, 26, 27, 28, 29]
    assert ctl.injected_qp_failures == 5
    one = FakeNmpc()
    c1 = FaultyController(one, ["qp_fail@0.1"])
    for k in range(60):
        c1.step(Inp(k * 0.004), None)
    assert sum(one.seen) == 1 and c1.first_injection_s() == pytest.approx(0.1)


# --------------------------------------------------------------------------- judging, on synthetic detector data

T = 22.0
T_END = 26.0


def _baseline(events=None, t_from=T, t_to=T_END + 0.5):
    from aphi.experiments.faults import Baseline

    return Baseline("inprocess", t_from, t_to, events or {})


def test_detector_monitor_records_every_reaction_from_t_fault():
    from aphi.experiments.faults import DetectorMonitor

    m = DetectorMonitor(T)
    series = [(21.992, 3, 1), (21.996, 4, 1),   # before T: no reaction counted, flag already up
              (22.000, 4, 0), (22.004, 5, 0), (22.008, 5, 1), (22.012, 7, 1), (22.016, 7, 0)]
    for t, count, flag in series:
        m.sample(t, {"counter": count, "flag": flag})
    assert m.events == {"counter": [22.004, 22.012], "flag": [22.008]}
    m.set_time("rotor_failure_detector", 22.0105)
    m.set_time("rotor_failure_detector", 21.5)     # before T: ignored
    assert m.ordered() == [("counter", 22.004), ("flag", 22.008), ("rotor_failure_detector", 22.0105)]


def test_judge_expected_detector_after_injection_is_detected_from_the_injection():
    from aphi.experiments.faults import judge

    v = judge(("estimator.mocap_rejected_gate",), {"estimator.mocap_rejected_gate": [22.012],
                                                    "supervisor.stale_estimates": [22.004]}, 22.01, T_END, _baseline())
    assert v == {"detected": True, "detector": "estimator.mocap_rejected_gate", "t_detect_s": 22.012,
                 "baseline_false_positive": [], "reason": None}
    at_injection = judge(("ft_filter.rejected_spikes",), {"ft_filter.rejected_spikes": [22.0]}, 22.0, T_END,
                         _baseline())
    assert at_injection["detected"] is True and at_injection["t_detect_s"] == 22.0  # at the injection counts


def test_judge_a_reaction_before_the_injection_or_after_the_window_is_not_a_detection():
    from aphi.experiments.faults import judge

    events = {"estimator.mocap_rejected_gate": [22.004, T_END]}   # after T but before the fault acted; at the end
    v = judge(("estimator.mocap_rejected_gate",), events, 22.01, T_END, _baseline())
    assert v["detected"] is False and v["detector"] is None and v["t_detect_s"] is None
    assert "no expected detector (estimator.mocap_rejected_gate) fired in [22.010, 26.000) s" == v["reason"]


def test_judge_a_detector_that_also_fires_in_the_baseline_is_flagged_not_detected():
    from aphi.experiments.faults import judge

    base = _baseline({"nmpc.qp_failures": [24.5]})
    v = judge(("nmpc.qp_failures",), {"nmpc.qp_failures": [22.004]}, 22.0, T_END, base)
    assert v["detected"] is False and v["baseline_false_positive"] == ["nmpc.qp_failures"] and v["detector"] is None
    assert "also fired in the baseline" in v["reason"]
    outside = judge(("nmpc.qp_failures",), {"nmpc.qp_failures": [22.004]}, 22.0, T_END,
                    _baseline({"nmpc.qp_failures": [21.0, 26.2]}))   # the baseline's reactions outside the window
    assert outside["detected"] is True and outside["baseline_false_positive"] == []
    two = judge(("estimator.mocap_age", "estimator.invalid"),
                {"estimator.mocap_age": [22.028], "estimator.invalid": [22.192]}, 22.0, T_END,
                _baseline({"estimator.mocap_age": [23.0]}))
    assert two["detected"] is True and two["detector"] == "estimator.invalid"
    assert two["baseline_false_positive"] == ["estimator.mocap_age"]   # still flagged


def test_judge_another_detector_alone_is_not_a_detection():
    from aphi.experiments.faults import judge

    v = judge(("input_watchdog.trips",), {"rotor_failure_detector": [22.566], "supervisor.safe_mode_entries": [22.568]},
              22.0, 26.6, _baseline(t_to=26.6))
    assert v["detected"] is False and v["detector"] is None


def test_judge_without_baseline_or_injection_is_not_judged():
    from aphi.experiments.faults import judge

    events = {"nmpc.qp_failures": [22.004]}
    v = judge(("nmpc.qp_failures",), events, 22.0, T_END, None)
    assert v["detected"] is None and v["reason"] == "no baseline"
    assert v["detector"] == "nmpc.qp_failures" and v["baseline_false_positive"] is None   # measured, unjudged
    short = judge(("nmpc.qp_failures",), events, 22.0, T_END, _baseline(t_to=25.0))
    assert short["detected"] is None and short["reason"] == "the baseline does not cover [22.000, 26.000) s"
    never = judge(("nmpc.qp_failures",), events, None, T_END, _baseline())
    assert never["detected"] is None and never["reason"] == "the fault never acted"


def _log(K=200, T_s=0.004, contact_from=None, phase="slide"):
    """A synthetic ClosedLoopLog: hovering at rest, level, in contact (4 N) from step ``contact_from`` on."""
    from aphi.harness import ClosedLoopLog

    log = ClosedLoopLog.allocate(K)
    log.t = np.arange(K) * T_s
    log.p_world_ee[:] = [0.0, 2.5, 1.5]
    log.v_world_ee[:] = 0.0
    log.eta[:] = 0.0
    log.f_contact_truth[:] = 0.0
    if contact_from is not None:
        log.f_contact_truth[contact_from:, 1] = -4.0
    log.phase = [phase] * K
    return log


def test_classify_non_finite_truth_is_diverged_with_its_time():
    from aphi.experiments.faults import classify

    for name in ("p_world_ee", "eta", "f_contact_truth"):
        log = _log(contact_from=0)
        getattr(log, name)[150:] = np.nan
        c = classify(log, 0.4, 0.004, False)
        assert c["outcome"] == "diverged" and c["diverged_at_s"] == pytest.approx(0.6), name
        assert c["nonfinite_truth_steps"] == 50 and c["in_contact_at_fault"] is True
        assert c["longest_contact_loss_s"] == 0.0 and math.isfinite(c["end_speed_mps"])  # the finite part
    log = _log(contact_from=0)
    log.p_world_ee[50] = np.nan           # before the fault: not the window's
    assert classify(log, 0.4, 0.004, False)["outcome"] == "contact_kept"
    log.body_collision[120] = True        # diverged beats lost
    log.eta[180] = np.inf
    assert classify(log, 0.4, 0.004, False)["outcome"] == "diverged"


def test_classify_names_the_contact_state_at_the_fault():
    from aphi.experiments.faults import classify

    free = classify(_log(contact_from=None, phase="approach"), 0.4, 0.004, False)
    assert free["outcome"] == "free_flight_kept" and free["in_contact_at_fault"] is False
    kept = classify(_log(contact_from=0), 0.4, 0.004, False)
    assert kept["outcome"] == "contact_kept" and kept["in_contact_at_fault"] is True
    touch_after = classify(_log(contact_from=101), 0.4, 0.004, False)   # contact only from the fault's step on
    assert touch_after["in_contact_at_fault"] is False and touch_after["outcome"] == "free_flight_kept"
    lost = _log(contact_from=0)
    lost.f_contact_truth[120:, 1] = 0.0   # contact lost during the slide, no retract
    assert classify(lost, 0.4, 0.004, False)["outcome"] == "lost"
    tilted = _log(contact_from=None, phase="approach")
    tilted.eta[150:, 0] = math.radians(60.0)
    assert classify(tilted, 0.4, 0.004, False)["outcome"] == "lost"


# --------------------------------------------------------------------------- closed loop


@pytest.fixture(scope="module")
def slide_baseline():
    """The no-fault run of hybrid_slide_low watched in [0.5, 2.0) s, and the scenario."""
    from aphi.experiments.faults import run_baseline
    from aphi.scenario import load_scenario

    sc = load_scenario("hybrid_slide_low")
    baseline, row = run_baseline(sc, 0, 0.5, 2.0)
    return sc, baseline, row


def test_closed_loop_mocap_dropout_is_detected_and_retracts(slide_baseline):
    """hybrid_slide_low's hover/approach start, 0.5 s motion-capture dropout at 0.8 s: detected by the
    motion-capture age (its expected detector, silent in the baseline), the estimate flagged invalid
    at 0.2 s, hold 0.1 s, safe retract; no non-finite command, no collision."""
    from aphi.experiments.faults import run_fault

    sc, baseline, base_row = slide_baseline
    assert base_row["window_s"] == [0.5, pytest.approx(2.0)] and "estimator.mocap_age" not in base_row["detectors"]
    row = run_fault(sc, "mocap_dropout@0.8:0.5", seed=0, end_s=2.0, baseline=baseline)
    json.dumps(row)
    assert row["expected_detectors"] == ["estimator.mocap_age", "estimator.invalid"]
    assert row["detected"] is True and row["reason"] is None and row["baseline_false_positive"] == []
    assert row["detector"] == "estimator.mocap_age"
    assert row["first_injection_s"] == pytest.approx(0.8)
    assert 0.02 <= row["time_to_detect_s"] <= 0.05
    assert row["time_to_detect_from_T_s"] == pytest.approx(row["time_to_detect_s"] + row["first_injection_s"] - 0.8)
    assert row["detectors"]["estimator.invalid"] == pytest.approx(0.2, abs=0.012)
    assert row["safe_retract_at_s"] == pytest.approx(0.3, abs=0.012)
    assert row["in_contact_at_fault"] is False   # approach (the 2 s retract does not end within this short run)
    assert row["nonfinite_commands"] == 0
    assert row["collision"] is False
    assert row["supervisor"]["nonfinite_commands_blocked"] == 0
    assert set(["fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"]) <= set(row)


def test_closed_loop_qp_fail_and_node_kill_rows(slide_baseline):
    from aphi.experiments.faults import run_fault

    sc, baseline, _ = slide_baseline
    row = run_fault(sc, "qp_fail@0.5:0.02", seed=0, end_s=1.0, baseline=baseline)
    assert row["detected"] is True and row["detector"] == "nmpc.qp_failures"
    assert row["expected_detectors"] == ["nmpc.qp_failures"]
    assert row["nmpc"]["qp_failures"] == 5 and row["nonfinite_commands"] == 0
    # free flight at the fault, the flight went on: not a kept contact
    assert row["outcome"] == "free_flight_kept" and row["in_contact_at_fault"] is False and row["collision"] is False
    assert row["mode"] == "inprocess"
    unjudged = run_fault(sc, "qp_fail@0.5:0.02", seed=0, end_s=1.0)   # no baseline: measured, not judged
    assert unjudged["detected"] is None and unjudged["reason"] == "no baseline"
    assert unjudged["detector"] == "nmpc.qp_failures"
    kill = run_fault(sc, "node_kill@1", seed=0)  # the in-process loop has no processes: aphi faults uses the graph
    assert kill["detected"] is None and kill["applicable"] is False and kill["outcome"] is None


# --------------------------------------------------------------------------- graph rows


def _diag(t_s, **values):
    return (int(round(t_s * 1e9)), {k: str(v) for k, v in values.items()})


def test_graph_detections_from_recorded_diagnostics():
    from aphi.experiments.faults import _nmpc_safe_entry, graph_detections, graph_events

    history = {
        "nmpc: hybrid": [_diag(21.9, level="OK", qp_failures=0, reference_down_events=0, stale_references=0,
                               safe_mode_entries=0, t_safe_entry_s="none", mode="nominal"),
                         _diag(22.004, level="WARN", qp_failures=0, reference_down_events=1, stale_references=0,
                               safe_mode_entries=0, t_safe_entry_s="none", mode="nominal"),
                         _diag(22.052, level="ERROR", qp_failures=0, reference_down_events=1, stale_references=1,
                               safe_mode_entries=1, t_safe_entry_s=22.052, mode="safe_retract")],
        # a counter that grew before T is no detection; validity lost after T is
        "pom: estimate": [_diag(21.0, level="OK", mocap_rejected_gate=3, mocap_age_s=0.004),
                          _diag(22.5, level="WARN", mocap_rejected_gate=3, mocap_age_s=0.21)],
        "rotorcraft: rotor failure": [_diag(23.0, level="ERROR", failed_rotor=0, t_detect_s=22.991)],
    }
    found = graph_detections(history, 22.0)
    assert found == {"nmpc.reference_down": pytest.approx(22.004), "supervisor.stale_references": pytest.approx(22.052),
                     "supervisor.safe_mode_entries": pytest.approx(22.052), "estimator.invalid": pytest.approx(22.5),
                     "estimator.mocap_age": pytest.approx(22.5), "rotor_failure_detector": pytest.approx(22.991)}
    t_safe, last = _nmpc_safe_entry(history, 22.0)
    assert t_safe == pytest.approx(22.052) and last["mode"] == "safe_retract"
    assert graph_detections(history, 30.0) == {}
    # every reaction, not only the first: a counter that grows again, a flag that rises again
    history["pom: estimate"] += [_diag(22.6, level="OK", mocap_rejected_gate=3, mocap_age_s=0.004),
                                 _diag(22.7, level="WARN", mocap_rejected_gate=4, mocap_age_s=0.004)]
    history["simulator: lockstep"] = [_diag(22.1, lockstep_timeouts=0), _diag(22.2, lockstep_timeouts=2),
                                      _diag(22.3, lockstep_timeouts=2), _diag(22.4, lockstep_timeouts=3)]
    events = graph_events(history, 22.0)
    assert events["estimator.invalid"] == pytest.approx([22.5, 22.7])
    assert events["estimator.mocap_rejected_gate"] == pytest.approx([22.7])
    assert events["simulator.lockstep_timeouts"] == pytest.approx([22.2, 22.4])


def _recording(log, history):
    from types import SimpleNamespace

    return SimpleNamespace(log=log, history=history, nonfinite_commands=0)


KILL_HISTORY = {"nmpc: hybrid": [_diag(0.3, level="OK", reference_down_events=0, mode="nominal"),
                                 _diag(0.404, level="WARN", reference_down_events=1, mode="nominal")]}


def test_graph_row_keeps_non_finite_truth_as_divergence():
    """A graph run whose ground truth goes NaN: every step is classified (none dropped), diverged at
    the first NaN sample, the contact state at the fault named."""
    from aphi.experiments.faults import Baseline, graph_fault_row, summary_markdown

    log = _log(K=250, contact_from=0)
    log.p_world_ee[150:] = np.nan
    log.v_world_ee[150:] = np.nan
    summary = {"status": "completed", "message": "ok", "killed": {"maneuver": 0.4}}
    base = Baseline("graph", 0.4, 1.0, {})
    row = graph_fault_row(parse_fault("node_kill@0.4"), summary, _recording(log, KILL_HISTORY), 0.004, baseline=base)
    assert row["outcome"] == "diverged" and row["diverged_at_s"] == pytest.approx(0.6)
    assert row["run"]["nonfinite_truth_steps"] == 100 and row["sim_end_s"] == pytest.approx(1.0)
    assert row["in_contact_at_fault"] is True
    assert row["detected"] is True and row["detector"] == "nmpc.reference_down"
    assert row["time_to_detect_s"] == pytest.approx(0.004) and row["expected_detectors"] == ["nmpc.reference_down"]
    md = summary_markdown([row], "s", 0, {"graph": {"window_s": [0.4, 1.0], "detectors": {}, "outcome": "x"}})
    assert "| diverged | yes |" in md and "diverged at t = 0.600 s" in md


def test_graph_row_flags_a_baseline_false_positive():
    from aphi.experiments.faults import Baseline, graph_fault_row, summary_markdown

    summary = {"status": "completed", "message": "ok", "killed": {"maneuver": 0.4}}
    base = Baseline("graph", 0.4, 1.0, {"nmpc.reference_down": [0.8]})
    row = graph_fault_row(parse_fault("node_kill@0.4"), summary, _recording(_log(K=250), KILL_HISTORY), 0.004,
                          baseline=base)
    assert row["detected"] is False and row["baseline_false_positive"] == ["nmpc.reference_down"]
    assert row["outcome"] == "free_flight_kept" and row["in_contact_at_fault"] is False
    md = summary_markdown([row], "s", 0, {"graph": {"window_s": [0.4, 1.0],
                                                    "detectors": {"nmpc.reference_down": {"first_s": 0.8,
                                                                                          "reactions": 1}},
                                                    "outcome": "free_flight_kept"}})
    assert "| `node_kill@0.4` | graph | no | nmpc.reference_down |" in md
    assert "baseline false positive: nmpc.reference_down |" in md
    assert "{'nmpc.reference_down': 0.8}" in md


def test_summary_markdown_shows_graph_rows_and_failed_runs():
    from aphi.experiments.faults import graph_fault_row, summary_markdown

    failed = graph_fault_row(parse_fault("node_kill@22"), {"status": "failed", "message": "node 'pom' exited"},
                             None, 0.004)
    assert failed["mode"] == "graph" and failed["outcome"] is None and "node 'pom' exited" in failed["error"]
    assert {"fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"} <= set(failed)
    assert failed["detected"] is None and failed["reason"] == "no recording"   # nothing to judge
    md = summary_markdown([failed], "hybrid_slide_low", 0, None)
    assert "| `node_kill@22` | graph | n/a |" in md and "node 'pom' exited" in md
    assert "No baseline run" in md


KILL_SCENARIO = """/**:
  ros__parameters:
    scenario:
      name: kill_hover
      controller: hybrid
      task: push
      wall: low
      duration: 1.5
      seed: 0
      waypoints:
        times: [0.0, 1.5]
        positions: [0.0, 2.3, 1.5,  0.0, 2.3, 1.5]
        yaws_deg: [0.0, 0.0]
      force_steps:
        times: [0.0]
        forces: [0.0, 0.0, 0.0]
      phases:
        names: [approach, push]
        times: [0.0, 1.4]
    world:
      start_position: [0.0, 2.3, 1.5]
"""


def test_campaign_runs_node_kill_through_the_graph(tmp_path):
    """``aphi faults --only node_kill@0.5`` on a 1.5 s hover: a real multi-process graph run, the
    maneuver node killed at 0.5 s, the row classified from the recording (mode graph) and judged
    against a graph run without fault."""
    from aphi.experiments.faults import main

    scenario = tmp_path / "kill_hover.yaml"
    scenario.write_text(KILL_SCENARIO)
    out = tmp_path / "faults"
    assert main(["--out", str(out), "--scenario", str(scenario), "--only", "node_kill@0.5"]) == 0
    rows = json.loads((out / "summary.json").read_text())
    assert len(rows) == 1
    row = rows[0]
    assert {"fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"} <= set(row)
    assert row["mode"] == "graph" and row["fault"] == "node_kill@0.5" and row["killed_node"] == "maneuver"
    assert row["expected_detectors"] == ["nmpc.reference_down"]
    assert row["detected"] is True and row["detector"] == "nmpc.reference_down", row
    assert row["baseline_false_positive"] == [] and 0.0 <= row["time_to_detect_s"] < 0.1
    assert row["final_mode"] == "safe_retract" and row["safe_reason"] == "stale_reference"
    assert row["in_contact_at_fault"] is False   # 20 cm from the wall
    assert row["nonfinite_commands"] == 0 and row["collision"] is False
    assert (out / "graph" / "node_kill" / "run.mcap").is_file() and (out / "graph" / "baseline" / "run.mcap").is_file()
    base = json.loads((out / "baseline.json").read_text())
    assert set(base) == {"graph"} and "nmpc.reference_down" not in base["graph"]["detectors"]
    assert "| `node_kill@0.5` | graph | yes | nmpc.reference_down |" in (out / "summary.md").read_text()
