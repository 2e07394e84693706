"""The nmpc node's watchdogs through real rclpy executors (the Graph harness of test_graph_nodes):
a dead estimator, an estimate flagged invalid, a dead reference source, a reported rotor failure
and an injected command stall.  Free flight 20 cm from the wall, about a second of simulated time
each.  Behaviour only: no timing asserts; simulated times are deterministic, wall waits generous
(rclpy's MultiThreadedExecutor runs this graph at 0.1-0.4x real time, erratically).

The pure pieces of the node (the period join, the diagnostics readers, the fault parameter) are
tested here too, without a graph."""
from __future__ import annotations

import math

import numpy as np
import pytest

from test_graph_nodes import _write_params, graph_factory  # noqa: F401  (graph_factory is a fixture)

from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray  # noqa: E402

from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.errors import ConfigError  # noqa: E402
from aphi_control.core.safety import MODE_HOLD, MODE_NOMINAL, MODE_SAFE_RETRACT  # noqa: E402
from aphi_control.nodes.nmpc_node import FORCE, ODOMETRY, REFERENCE, node_faults_from_params  # noqa: E402
from aphi_msgs_doc.contract import TOPICS as T  # noqa: E402

NAMES = ["simulator", "rotorcraft", "pom", "ft_bridge", "maneuver", "nmpc"]  # hybrid: no admittance
WALL_S = 400.0   # bound on the wall time of one graph (not a timing assert)
T_FAULT_NS = 300_000_000
T_S = 0.004
STATUS = "nmpc: hybrid"


def _params(duration: float, **sections) -> dict:
    """Hover with the tip at y = 2.3 m (the wall face is at 2.5 m) for ``duration`` s."""
    p = {"world": {"start_position": [0.0, 2.3, 1.5]},
         "sim": {"seed": 3, "duration": duration, "graph_nodes": NAMES},
         "maneuver": {"times": [0.0, 5.0], "positions": [0.0, 2.3, 1.5, 0.0, 2.3, 1.5], "yaws": [0.0, 0.0],
                      "force_times": [0.0], "forces": [0.0, 0.0, 0.0], "phase_times": [0.0],
                      "phase_names": ["approach"]}}
    for key, value in sections.items():
        p.setdefault(key, {}).update(value)
    return p


def _record_commands(g) -> list:
    cmds: list = []
    g.obs.create_subscription(JointState, "/aphi/rotorcraft/command", cmds.append, 1000)
    return cmds


def _speeds(cmds) -> list[tuple[int, np.ndarray]]:
    """(stamp ns, speeds Hz) of every received command, velocity read raw (no finiteness check)."""
    return [(cv.stamp_to_ns(m.header.stamp), np.asarray(m.velocity, dtype=float)) for m in cmds]


def _modes(g) -> list[str]:
    return [values["mode"] for _level, _msg, values in g.diag.get(STATUS, [])]


def _stop_node_at(g, name: str, t_ns: int):
    """A spin condition that removes node ``name`` from the executor once the simulator passed t_ns
    (the node then takes no more messages: a dead process, as far as the graph can tell)."""
    sim = g.nodes["simulator"]
    state = {"stopped": None}

    def cond() -> bool:
        if state["stopped"] is None and sim.t_ns >= t_ns:
            g.ex.remove_node(g.nodes[name])
            state["stopped"] = sim.t_ns
        return sim.finished

    return cond, state


def _publish_at(g, t_ns: int, msg_type, topic: str, make) -> dict:
    """The observer publishes ``make(t)`` on ``topic`` (the contract's QoS) at the first /clock t >= t_ns."""
    from aphi_ros.node import qos

    pub = g.obs.create_publisher(msg_type, topic, qos(topic))
    sent: dict = {}

    def on_clock(msg) -> None:
        t = cv.clock_from_msg(msg)
        if "t_ns" not in sent and t >= t_ns:
            pub.publish(make(t))
            sent["t_ns"] = t

    g.obs.create_subscription(Clock, "/clock", on_clock, 100)
    return sent


def _record_steps(g) -> list:
    """Every /aphi/nmpc/steps message, decoded ({column: values})."""
    from aphi_ros import step_records

    got: list = []
    g.obs.create_subscription(Float64MultiArray, T.nmpc_steps,
                              lambda m: got.append(step_records.decode(cv.rows_from_msg(m, step_records.FIELDS))),
                              100)
    return got


def _assert_finite_commands(cmds) -> list:
    speeds = _speeds(cmds)
    assert speeds, "no command received"
    assert all(np.isfinite(w).all() and w.shape == (6,) for _, w in speeds), "a non-finite command was published"
    return speeds


# --------------------------------------------------------------------------- stale estimate


def test_dead_estimator_holds_then_safe_retract_and_never_a_nonfinite_command(tmp_path, graph_factory):
    g = graph_factory(NAMES, _write_params(tmp_path, _params(0.7)))
    cmds = _record_commands(g)
    cond, state = _stop_node_at(g, "pom", T_FAULT_NS)
    assert g.spin_until(cond, WALL_S), f"graph stalled at t = {g.nodes['simulator'].t_ns * 1e-9} s"
    nmpc = g.nodes["nmpc"]
    sup = nmpc.supervisor
    t_stop = state["stopped"] * 1e-9
    print(f"\npom stopped at {t_stop:.3f} s; bad from {sup.bad_since}, safe retract at {sup.t_safe_entry}; "
          f"counters {sup.safety_counters}; streams down {nmpc.join.down()}")
    assert sup.mode == MODE_SAFE_RETRACT and sup.safe_reason == "stale_estimate"
    # the estimate goes stale in the first period more than 20 ms after pom's last odometry, then 0.1 s of hold
    t_odom = nmpc.join.latest[ODOMETRY][0] * 1e-9
    assert t_odom <= t_stop + 1e-9
    assert sup.bad_since == pytest.approx(t_odom + 0.024, abs=1e-6)
    assert sup.t_safe_entry - sup.bad_since == pytest.approx(0.1, abs=1e-6)
    # the diagnostics showed the hold on a stale estimate (published at once on the mode change)
    diag = [v for _level, _msg, v in g.diag.get(STATUS, [])]
    assert any(v["mode"] == MODE_HOLD and float(v["estimate_age_ms"]) > 20.0 for v in diag)
    assert diag[-1]["mode"] == MODE_SAFE_RETRACT and diag[-1]["safe_reason"] == "stale_estimate"
    assert not nmpc.join.up[ODOMETRY] and nmpc.join.down_events[ODOMETRY] == 1  # waited for once, not per period
    speeds = _assert_finite_commands(cmds)
    # from the first bad period on the last good command is held (no estimate to retract on)
    held = [w for t, w in speeds if t * 1e-9 >= sup.bad_since - 1e-9]
    assert len(held) > 50 and all(np.array_equal(w, held[0]) for w in held)
    assert max(t for t, _ in speeds) * 1e-9 > sup.t_safe_entry  # the loop kept running
    assert nmpc.stats["unpublished_commands"] == 0


# --------------------------------------------------------------------------- invalid estimate


def test_invalid_estimate_status_holds_then_retracts_and_qp_fail_falls_back(tmp_path, graph_factory):
    params = _params(0.7, nmpc_node={"faults": ["qp_fail@0.15:0.02"]})
    g = graph_factory(NAMES, _write_params(tmp_path, params))
    cmds = _record_commands(g)
    steps = _record_steps(g)
    sent = _publish_at(g, T_FAULT_NS, Bool, T.estimate_valid, lambda t: Bool(data=False))
    sim, nmpc = g.nodes["simulator"], g.nodes["nmpc"]
    assert g.spin_until(lambda: sim.finished, WALL_S), "graph stalled"
    sup = nmpc.supervisor
    print(f"\ninvalid status at {sent['t_ns'] * 1e-9:.3f} s; bad from {sup.bad_since}, safe at {sup.t_safe_entry}; "
          f"{nmpc.controller.counters}")
    # qp_fail: 5 injected failures, the controller's fallback, back to nominal before the status
    assert nmpc.faulty.injected_qp_failures == 5 and nmpc.controller.counters.qp_failures >= 5
    statuses = [s for rec in steps for s in rec["status"]]
    assert "qp_failed" in statuses and statuses.count("qp_failed") == nmpc.controller.counters.qp_failures
    # the flag published at t_s applies from the next step the node takes after it arrives
    # (a topic of its own: no stamp orders it against the period's inputs); 0.1 s of hold, then the retract
    t_s = sent["t_ns"] * 1e-9
    assert t_s - 1e-9 <= sup.bad_since < t_s + 0.1
    assert sup.mode == MODE_SAFE_RETRACT and sup.safe_reason == "invalid_estimate"
    assert sup.t_safe_entry - sup.bad_since == pytest.approx(0.1, abs=1e-6)
    assert MODE_HOLD in _modes(g)
    speeds = _assert_finite_commands(cmds)
    # a fresh (if invalid) estimate: the retract is flown, the commands move again
    retract = [w for t, w in speeds if t * 1e-9 > sup.t_safe_entry + 1e-9]
    assert len(retract) > 20 and not all(np.array_equal(w, retract[0]) for w in retract)


# --------------------------------------------------------------------------- stale reference


def test_dead_reference_source_retracts_from_the_wall(tmp_path, graph_factory):
    g = graph_factory(NAMES, _write_params(tmp_path, _params(1.2)))
    cmds = _record_commands(g)
    cond, state = _stop_node_at(g, "maneuver", T_FAULT_NS)
    assert g.spin_until(cond, WALL_S), "graph stalled"
    nmpc = g.nodes["nmpc"]
    sup = nmpc.supervisor
    t_stop = state["stopped"] * 1e-9
    print(f"\nmaneuver stopped at {t_stop:.3f} s; safe retract at {sup.t_safe_entry} ({sup.safe_reason})")
    assert sup.mode == MODE_SAFE_RETRACT and sup.safe_reason == "stale_reference"
    # stale in the first period where the newest horizon is older than 50 ms; no hold (the estimate is good)
    t_ref = nmpc.join.latest[REFERENCE][0] * 1e-9
    assert t_ref <= t_stop + 1e-9
    assert sup.t_safe_entry == pytest.approx(t_ref + 0.052, abs=1e-6)
    assert not nmpc.join.up[REFERENCE] and nmpc.join.down_events[REFERENCE] == 1
    assert nmpc.join.up[ODOMETRY] and nmpc.join.up[FORCE]
    _assert_finite_commands(cmds)
    # the robot flies away from the wall (-y_W) on the supervisor's retract horizon
    y = {cv.stamp_to_ns(m.header.stamp) * 1e-9: cv.odometry_from_msg(m)[1][1] for m in g.truth}
    y_entry = min(y.items(), key=lambda kv: abs(kv[0] - sup.t_safe_entry))[1]
    y_end = y[max(y)]
    assert max(y) > sup.t_safe_entry + 0.6
    assert y_end < y_entry - 0.03, f"no retract: y {y_entry:.3f} -> {y_end:.3f} m"


# --------------------------------------------------------------------------- rotor failure


def test_reported_rotor_failure_goes_to_safe_retract(tmp_path, graph_factory):
    g = graph_factory(NAMES, _write_params(tmp_path, _params(0.5)))
    cmds = _record_commands(g)
    names = cv.rotor_names(6)
    sent = _publish_at(g, T_FAULT_NS, JointState, T.rotor_failure,
                       lambda t: cv.rotor_failure_to_msg(300_000_000, 2, 0.0, names))
    sim, nmpc = g.nodes["simulator"], g.nodes["nmpc"]
    assert g.spin_until(lambda: sim.finished, WALL_S), "graph stalled"
    sup = nmpc.supervisor
    assert "t_ns" in sent
    assert sup.mode == MODE_SAFE_RETRACT and sup.safe_reason == "rotor_failure"
    assert sup.failed_rotor == 2 and sup.t_safe_entry == pytest.approx(0.3)
    assert sup.safety_counters.rotor_failures == 1
    last = g.diag[STATUS][-1]
    assert last[0] == "ERROR" and last[2]["mode"] == MODE_SAFE_RETRACT and last[2]["failed_rotor"] == "2"
    _assert_finite_commands(cmds)


# --------------------------------------------------------------------------- command stall


def test_command_stall_trips_the_rotorcraft_input_watchdog(tmp_path, graph_factory):
    # command_timeout: the wall wait before the rotorcraft marks the stalled command stream down
    # 1.6 s: the commands resume at 0.9 s, while the 1 s ramp that began at 0.8 s still has 0.9 s
    # to go; the run must cover the nmpc catching up with the clock (it skipped the periods the
    # rotorcraft ran through without waiting for commands), however loaded the machine.
    params = _params(1.6, nmpc_node={"faults": ["command_stall@0.3:0.6"]},
                     rotorcraft={"command_timeout": 0.1, "diagnostics_every": 5})
    g = graph_factory(NAMES, _write_params(tmp_path, params))
    cmds = _record_commands(g)
    sim, nmpc, rc = g.nodes["simulator"], g.nodes["nmpc"], g.nodes["rotorcraft"]
    assert g.spin_until(lambda: sim.finished, WALL_S), "graph stalled"
    print(f"\nstalled commands {nmpc.stats['stalled_commands']}; rotorcraft {rc.counters}, state {rc.state}")
    # the nmpc kept stepping without publishing (how many of the 150 stalled periods it saw
    # depends on timing: the rotorcraft stops waiting for a dead command stream after one
    # command_timeout, and the nmpc skips the periods that went by meanwhile)
    assert nmpc.stats["stalled_commands"] >= 1
    stamps = [t for t, _ in _assert_finite_commands(cmds)]
    assert not [t for t in stamps if 300_000_000 <= t < 900_000_000], "a command was published during the stall"
    # tripped at 0.8 s (0.5 s after the last command); the commands resumed at 0.9 s, inside the
    # 1 s ramp-down, which ends the ramp (the rotorcraft rule): tracking again, armed
    assert rc.counters["watchdog_trips"] >= 1 and rc.counters["watchdog_recoveries"] >= 1
    assert rc.state == "running" and rc.esc.armed
    errors = [v for v in g.diag.get("rotorcraft: esc", []) if v[0] == "ERROR"]
    assert errors and any("watchdog" in e[1] for e in errors)
    assert nmpc.supervisor.mode == MODE_NOMINAL  # the controller itself saw nothing wrong


# --------------------------------------------------------------------------- pure pieces


def test_rotor_failure_report_round_trip_and_rejection():
    names = cv.rotor_names(6)
    msg = cv.rotor_failure_to_msg(22_011_000_000, 1, 3.5, names)
    assert msg.name == ["rotor2"] and msg.header.frame_id == cv.FRAME_BODY
    assert cv.rotor_failure_from_msg(msg, names) == (22_011_000_000, 1, 3.5)
    msg.name = ["rotor9"]
    with pytest.raises(ValueError, match="name"):
        cv.rotor_failure_from_msg(msg, names)
    with pytest.raises(ValueError, match="rotor"):
        cv.rotor_failure_to_msg(0, 6, 0.0, names)
    with pytest.raises(ValueError, match="velocity"):
        cv.rotor_failure_to_msg(0, 1, math.nan, names)


@pytest.mark.parametrize("value, words", [
    ("qp_fail@1", "a list"),
    (["mocap_dropout@1"], "the nmpc node injects"),
    (["qp_fail@"], "number"),
    ([3], "a string"),
])
def test_node_fault_parameter_errors_name_the_key(value, words):
    with pytest.raises(ConfigError) as exc:
        node_faults_from_params(value, "parameters of node 'nmpc'")
    assert "nmpc_node.faults" in str(exc.value) and words in str(exc.value)


def test_node_fault_parameter_accepts_controller_faults():
    specs = node_faults_from_params(["qp_fail@1:0.02", "command_stall@2"], "x")
    assert [(s.name, s.t_start_s, s.duration_s) for s in specs] == [("qp_fail", 1.0, 0.02),
                                                                     ("command_stall", 2.0, 0.6)]
    assert node_faults_from_params([], "x") == [] and node_faults_from_params(None, "x") == []
    assert math.isfinite(specs[1].t_end_s)
