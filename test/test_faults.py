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


# --------------------------------------------------------------------------- closed loop


def test_closed_loop_mocap_dropout_is_detected_and_retracts(tmp_path):
    """hybrid_slide_low's hover/approach start, 0.5 s motion-capture dropout at 0.8 s: detected by the
    motion-capture age, the estimate flagged invalid at 0.2 s, hold 0.1 s, safe retract; no
    non-finite command, no collision."""
    from aphi.experiments.faults import run_fault
    from aphi.scenario import load_scenario

    row = run_fault(load_scenario("hybrid_slide_low"), "mocap_dropout@0.8:0.5", seed=0, end_s=2.0)
    json.dumps(row)
    assert row["detected"] is True
    assert row["detector"] == "estimator.mocap_age"
    assert 0.02 <= row["time_to_detect_s"] <= 0.05
    assert row["detectors"]["estimator.invalid"] == pytest.approx(0.2, abs=0.012)
    assert row["safe_retract_at_s"] == pytest.approx(0.3, abs=0.012)
    assert row["nonfinite_commands"] == 0
    assert row["collision"] is False
    assert row["supervisor"]["nonfinite_commands_blocked"] == 0
    assert set(["fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"]) <= set(row)


def test_closed_loop_qp_fail_and_node_kill_rows():
    from aphi.experiments.faults import run_fault
    from aphi.scenario import load_scenario

    sc = load_scenario("hybrid_slide_low")
    row = run_fault(sc, "qp_fail@0.5:0.02", seed=0, end_s=1.0)
    assert row["detected"] and row["detector"] == "nmpc.qp_failures"
    assert row["nmpc"]["qp_failures"] == 5 and row["nonfinite_commands"] == 0
    assert row["outcome"] == "contact_kept" and row["collision"] is False  # free flight, task unaffected
    assert row["mode"] == "inprocess"
    kill = run_fault(sc, "node_kill@1", seed=0)  # the in-process loop has no processes: aphi faults uses the graph
    assert kill["detected"] is False and kill["applicable"] is False and kill["outcome"] is None


# --------------------------------------------------------------------------- graph rows


def _diag(t_s, **values):
    return (int(round(t_s * 1e9)), {k: str(v) for k, v in values.items()})


def test_graph_detections_from_recorded_diagnostics():
    from aphi.experiments.faults import _nmpc_safe_entry, graph_detections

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


def test_summary_markdown_shows_graph_rows_and_failed_runs():
    from aphi.experiments.faults import graph_fault_row, summary_markdown

    failed = graph_fault_row(parse_fault("node_kill@22"), {"status": "failed", "message": "node 'pom' exited"},
                             None, 0.004)
    assert failed["mode"] == "graph" and failed["outcome"] is None and "node 'pom' exited" in failed["error"]
    assert {"fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"} <= set(failed)
    md = summary_markdown([failed], "hybrid_slide_low", 0, None)
    assert "| `node_kill@22` | graph | no |" in md and "node 'pom' exited" in md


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
    maneuver node killed at 0.5 s, the row classified from the recording (mode graph)."""
    pytest.importorskip("rclpy")
    from aphi.experiments.faults import main

    scenario = tmp_path / "kill_hover.yaml"
    scenario.write_text(KILL_SCENARIO)
    out = tmp_path / "faults"
    assert main(["--out", str(out), "--scenario", str(scenario), "--only", "node_kill@0.5", "--no-baseline"]) == 0
    rows = json.loads((out / "summary.json").read_text())
    assert len(rows) == 1
    row = rows[0]
    assert {"fault", "detected", "time_to_detect_s", "outcome", "nonfinite_commands", "collision"} <= set(row)
    assert row["mode"] == "graph" and row["fault"] == "node_kill@0.5" and row["killed_node"] == "maneuver"
    assert row["detected"] is True and row["detector"] == "nmpc.reference_down", row
    assert row["final_mode"] == "safe_retract" and row["safe_reason"] == "stale_reference"
    assert row["nonfinite_commands"] == 0 and row["collision"] is False
    assert (out / "graph" / "node_kill" / "run.mcap").is_file()
    assert "| `node_kill@0.5` | graph | yes |" in (out / "summary.md").read_text()
