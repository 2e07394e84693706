"""The graph side of the watchdogs (issue 6): faults injected through ``sim.faults`` and
``rotorcraft.faults``, seen on the nodes' outputs and /diagnostics.  Same harness as
test_graph_nodes.py (every node in this process, one MultiThreadedExecutor); behaviour only, no
timing asserts, generous wall timeouts (the harness runs the lockstep graph at 0.04-0.4x real time).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import rclpy  # noqa: E402  (a missing rclpy fails the run, never skips it)

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from aphi_ros import conversions as cv  # noqa: E402
from test_graph_nodes import graph_factory  # noqa: E402,F401  (the fixture)

WALL_TIMEOUT_S = 400.0
"""Wall seconds a run of at most 1.2 s of simulated time may take (the harness is slow and erratic)."""
HOVER = {"rotor_input": "hover", "seed": 4}


def _params(tmp_path: Path, name: str, everyone: dict, **per_node: dict) -> Path:
    """A parameter file with a '/**' section and node-keyed sections (those beat '/**')."""
    doc = {"/**": {"ros__parameters": everyone}}
    doc.update({node: {"ros__parameters": p} for node, p in per_node.items()})
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


class Diagnostics:
    """Every DiagnosticStatus seen on /diagnostics with its array's stamp, in arrival order."""

    def __init__(self, node) -> None:
        self.rows: list[tuple[int, str, str, str, dict]] = []
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on, 500)

    def _on(self, msg) -> None:
        t_ns = cv.stamp_to_ns(msg.header.stamp)
        for name, (level, text, values) in cv.diagnostics_from_msg(msg).items():
            self.rows.append((t_ns, name, level, text, values))

    def of(self, name: str) -> list[tuple[int, str, str, dict]]:
        """(stamp ns, level, message, values) of the statuses named ``name``, ordered by stamp."""
        return sorted(((t, lv, tx, v) for t, n, lv, tx, v in self.rows if n == name), key=lambda r: r[0])


def _hover_commander(g, hover_hz: np.ndarray) -> None:
    """A controller on the observer node: the hover speeds for every period the clock opens."""
    pub = g.obs.create_publisher(JointState, "/aphi/rotorcraft/command", 10)
    g.obs.create_subscription(Clock, "/clock", lambda m: pub.publish(cv.rotor_speeds_to_msg(cv.clock_from_msg(m),
                                                                                            hover_hz)), 100)


def _run(g, what: str) -> None:
    """Spin until the simulator has published its last period and pom (if there) has answered it."""
    sim = g.nodes["simulator"]
    assert g.spin_until(lambda: sim.finished, WALL_TIMEOUT_S), f"{what}: graph stalled at t = {sim.t_ns * 1e-9} s"
    if "pom" in g.nodes:
        pom = g.nodes["pom"]
        assert g.spin_until(lambda: pom.last_pub_ns >= sim.t_ns, 60.0), f"{what}: no odometry for the last period"


def _odometry(msgs) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """[(stamp ns, p_world_body (m), position covariance (3, 3))] of pom's odometry, by stamp."""
    out = []
    for m in msgs:
        t, p, _, _, _ = cv.odometry_from_msg(m)
        pose_cov, _ = cv.odometry_covariances(m)
        out.append((t, p, np.asarray(pose_cov)[:3, :3]))
    return sorted(out, key=lambda r: r[0])


def _first_valid(est) -> int:
    """Stamp (ns) of the first valid ``pom: estimate`` status: the estimate starts invalid (initial
    covariance) and converges within a few motion-capture samples."""
    t = min(t for t, _, _, v in est if v["valid"] == "True")
    assert t < 100_000_000, f"pom took {t * 1e-9:.3f} s to converge"
    return t


def _raw_odometry_finite(msgs) -> bool:
    """Every number of every odometry message is finite (read from the fields, not converted)."""
    for m in msgs:
        pp, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        vals = [pp.x, pp.y, pp.z, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.linear.z,
                tw.angular.x, tw.angular.y, tw.angular.z, *m.pose.covariance, *m.twist.covariance]
        if not all(math.isfinite(v) for v in vals):
            return False
    return True


# --------------------------------------------------------------------------- rotorcraft


def _rotorcraft_graph(tmp_path, make, name: str, rotorcraft: dict, simulator: dict | None = None):
    """simulator + rotorcraft + a hover commander on the observer, 0.4 s; (graph, Diagnostics)."""
    everyone = {"sim": {"duration": 0.4, "seed": 2, "graph_nodes": ["simulator", "rotorcraft"],
                        "lockstep_timeout": 60.0},
                "rotorcraft": dict({"diagnostics_every": 5, "command_timeout": 30.0}, **rotorcraft)}
    per_node = {"simulator": simulator} if simulator else {}
    g = make(["simulator", "rotorcraft"], _params(tmp_path, name, everyone, **per_node))
    diag = Diagnostics(g.obs)
    _hover_commander(g, g.nodes["simulator"].hover_speed)
    return g, diag


def test_rotorcraft_rate_watchdog_names_a_half_rate_imu_and_is_ok_at_full_rate(tmp_path, graph_factory):  # noqa: F811
    # the simulator's IMU at 500 Hz (a simulator-keyed section: the rotorcraft keeps the nominal 1 kHz)
    g, diag = _rotorcraft_graph(tmp_path, graph_factory, "half.yaml", {},
                                simulator={"sensors": {"imu": {"rate": 500.0}}})
    _run(g, "half-rate IMU")
    rc = g.nodes["rotorcraft"]
    esc = diag.of("rotorcraft: esc")
    t, level, text, values = esc[-1]
    print(f"\nhalf-rate IMU, last status at t = {t * 1e-9:.3f} s: {level} {text!r}")
    assert level == "ERROR"
    assert "imu" in text and "500 Hz" in text and "1000 Hz" in text
    assert int(values["imu_rate_trips"]) >= 1 and rc.counters["imu_rate_trips"] >= 1
    # (500 Hz unless a sample of the window was still on its way when the period was judged)
    assert float(values["imu_rate_hz"]) == pytest.approx(500.0, abs=20.0)
    assert float(values["imu_rate_nominal_hz"]) == 1000.0
    assert rc.core.imu_rate.low and rc.core.imu_rate.rate_hz == pytest.approx(500.0, abs=20.0)
    g.close()

    g, diag = _rotorcraft_graph(tmp_path, graph_factory, "full.yaml", {})
    _run(g, "full-rate IMU")
    rc = g.nodes["rotorcraft"]
    esc = diag.of("rotorcraft: esc")
    judged = [float(v["imu_rate_hz"]) for t, _, _, v in esc if t >= 100_000_000]
    print(f"full-rate IMU: measured {min(judged):g}..{max(judged):g} Hz after the first window; "
          f"last status {esc[-1][1]} {esc[-1][2]!r}")
    assert esc[-1][1] == "OK" and "imu" not in esc[-1][2]
    assert rc.counters["imu_rate_trips"] == 0 and rc.counters["command_rate_trips"] == 0
    assert all(int(v["imu_rate_trips"]) == 0 for _, _, _, v in esc)
    assert not diag.of("rotorcraft: rotor failure"), "a healthy run reported a rotor failure"


def test_rotor_loss_injected_in_the_rotorcraft_is_detected_with_its_index(tmp_path, graph_factory):  # noqa: F811
    t_fault_ns = 200_000_000
    g, diag = _rotorcraft_graph(tmp_path, graph_factory, "loss.yaml",
                                {"faults": ["rotor_loss@0.2"], "fault_rotor": 2, "fault_rotor_mode": "off"})
    meas: list = []
    g.obs.create_subscription(JointState, "/aphi/rotorcraft/measured", meas.append, 1000)
    _run(g, "rotor loss")
    rc = g.nodes["rotorcraft"]
    failures = diag.of("rotorcraft: rotor failure")
    assert failures, "no rotor failure status"
    t_first, level, text, values = failures[0]
    assert level == "ERROR" and values["failed_rotor"] == "2"
    t_detect_s = float(values["t_detect_s"])
    print(f"\nrotor 2 off at 0.200 s, detected at {t_detect_s:.3f} s: {text!r}")
    assert 0.2 < t_detect_s <= 0.25, "not detected within 50 ms of simulated time"
    assert rc.failure[0] == 2 and rc.counters["rotor_failures"] == 1
    # published at once: the status of the period in which the detection happened
    assert t_first <= t_detect_s * 1e9 < t_first + rc.period_ns + 1
    # and with every diagnostics publication from then on (the same array as rotorcraft: esc), unchanged
    later = {t for t, _, _, _ in diag.of("rotorcraft: esc") if t > t_first}
    assert len(later) >= 5 and later <= {f[0] for f in failures}
    assert all(f[3] == values for f in failures)
    # the measured speed of rotor 2 (what the simulator applied) is 0 from the fault on, the others not
    speeds = {cv.stamp_to_ns(m.header.stamp): cv.rotor_speeds_from_msg(m, 6)[1] for m in meas}
    after = [w for t, w in speeds.items() if t > t_fault_ns]
    before = [w for t, w in speeds.items() if t <= t_fault_ns]
    assert after and all(w[2] == 0.0 for w in after) and all(np.all(np.delete(w, 2) > 10.0) for w in after)
    assert before and all(w[2] > 10.0 for w in before)


# --------------------------------------------------------------------------- pom


def _pom_graph(tmp_path, make, name: str, faults: list[str], duration: float, nodes=("simulator", "pom"),
               extra: dict | None = None):
    """simulator (hover, ``sim.faults`` = ``faults``) + pom (+ ``nodes``); (graph, Diagnostics, odometry)."""
    everyone = {"sim": dict(HOVER, duration=duration, graph_nodes=list(nodes), faults=faults,
                            lockstep_timeout=60.0),
                "pom": {"diagnostics_every": 25}}
    everyone.update(extra or {})
    g = make(list(nodes), _params(tmp_path, name, everyone))
    diag = Diagnostics(g.obs)
    odom: list = []
    g.obs.create_subscription(Odometry, "/aphi/pom/odometry", odom.append, 1000)
    return g, diag, odom


def test_pom_bridges_a_mocap_dropout_flags_it_invalid_and_recovers(tmp_path, graph_factory):  # noqa: F811
    # a 0.5 s dropout from 1 s (once the filter has converged: the SPEC's steady-state case);
    # pom.diagnostics_every = 250 periods (1 s): the validity changes can only show in between if
    # they are published at once
    g, diag, odom = _pom_graph(tmp_path, graph_factory, "dropout.yaml", ["mocap_dropout@1.0:0.5"], 1.8,
                               extra={"pom": {"diagnostics_every": 250}})
    _run(g, "mocap dropout")
    sim, pom = g.nodes["simulator"], g.nodes["pom"]
    assert sim.faults.injected["mocap_dropout"] == 50  # the 100 Hz poses of [1.0, 1.5) s not delivered
    est = diag.of("pom: estimate")
    valid = [(t, v["valid"]) for t, _, _, v in est]
    print(f"\npom validity (stamp s, valid): {[(round(t * 1e-9, 3), v) for t, v in valid]}")
    # (invalid at the start, until the initial covariance has converged below estimator.max_position_std)
    t_valid = _first_valid(est)
    # invalid from the first period the last pose (0.99 s) is older than estimator.max_mocap_age (0.2 s)
    invalid = [t for t, v in valid if v == "False" and t > t_valid]
    assert invalid and min(invalid) == 1_192_000_000 and max(invalid) <= 1_500_000_000
    assert all(lv == "WARN" for t, lv, _, _ in est if t in invalid)
    # valid again with the first pose after the dropout (fused after the odometry of 1.5 s)
    back = [t for t, v in valid if v == "True" and t > min(invalid)]
    assert back and 1_500_000_000 < back[0] <= 1_550_000_000 and valid[-1][1] == "True" and est[-1][1] == "OK"
    assert pom.validity_changes == 3 and int(est[-1][3]["validity_changes"]) == 3  # with the start
    # bridged by the IMU: odometry every period (pom's own count: a non-finite estimate is never
    # published and would stall the hover barrier), finite, its position covariance grew, then shrank
    assert pom.periods == sim.counters["periods"] + 1 and _raw_odometry_finite(odom)
    rows = _odometry(odom)
    var = [(t, float(np.max(np.diag(P)))) for t, _, P in rows]

    def at(t_ns: int) -> float:
        return [v for t, v in var if t <= t_ns][-1]

    before, during, after = at(996_000_000), at(1_496_000_000), at(1_800_000_000)
    print(f"position variance before / end of dropout / after: {before:.3g} / {during:.3g} / {after:.3g} m^2")
    assert during > 4.0 * before and after < 0.5 * during
    truth = {cv.stamp_to_ns(m.header.stamp): cv.odometry_from_msg(m)[1] for m in g.truth}
    err = max(float(np.linalg.norm(p - truth[t])) for t, p, _ in rows if t in truth and t >= 1.0e9)
    print(f"largest position error from the dropout on: {err * 1e3:.2f} mm")
    assert err < 0.005, f"bridged estimate off by {err * 1e3:.2f} mm"


def test_pom_gates_a_mocap_jump(tmp_path, graph_factory):  # noqa: F811
    g, diag, odom = _pom_graph(tmp_path, graph_factory, "jump.yaml", ["mocap_jump@0.3:0.1"], 0.6)
    _run(g, "mocap jump")
    sim, pom = g.nodes["simulator"], g.nodes["pom"]
    jumped = sim.faults.injected["mocap_jump"]
    assert jumped == 10  # 0.1 s of 100 Hz poses, each 0.5 m off along +y_W
    est = diag.of("pom: estimate")
    gated = [int(v["mocap_rejected_gate"]) for _, _, _, v in est]
    print(f"\nmocap_rejected_gate on /diagnostics: {gated}")
    assert gated[0] == 0 and gated[-1] >= jumped and pom.eskf.mocap_rejected_gate >= jumped
    t_valid = _first_valid(est)
    assert all(v["valid"] == "True" for t, _, _, v in est if t >= t_valid)  # a 0.1 s gap: within max_mocap_age
    rows = _odometry(odom)
    assert pom.periods == sim.counters["periods"] + 1 and rows and _raw_odometry_finite(odom)
    truth = {cv.stamp_to_ns(m.header.stamp): cv.odometry_from_msg(m)[1] for m in g.truth}
    err = max(float(np.linalg.norm(p - truth[t])) for t, p, _ in rows if t in truth)
    assert err < 0.005, f"the estimate followed the jump: {err * 1e3:.1f} mm off"


def test_imu_nan_is_dropped_and_counted_and_no_nonfinite_odometry_is_published(tmp_path, graph_factory):  # noqa: F811
    g, diag, odom = _pom_graph(tmp_path, graph_factory, "imu_nan.yaml", ["imu_nan@0.2:0.02"], 0.5)
    _run(g, "imu nan")
    sim, pom = g.nodes["simulator"], g.nodes["pom"]
    assert sim.faults.injected["imu_nan"] == 20
    assert pom.imu_rejected_msgs == 20
    est = diag.of("pom: estimate")
    assert int(est[0][3]["imu_rejected_msgs"]) == 0 and int(est[-1][3]["imu_rejected_msgs"]) == 20
    t_valid = _first_valid(est)
    assert all(v["valid"] == "True" for t, _, _, v in est if t >= t_valid)
    rows = _odometry(odom)
    assert pom.periods == sim.counters["periods"] + 1, "a period without odometry"
    assert rows and _raw_odometry_finite(odom)
    truth = {cv.stamp_to_ns(m.header.stamp): cv.odometry_from_msg(m)[1] for m in g.truth}
    assert max(float(np.linalg.norm(p - truth[t])) for t, p, _ in rows if t in truth) < 0.005


# --------------------------------------------------------------------------- ft_bridge


def test_ft_spike_and_nan_are_rejected_counted_and_the_force_stays_finite(tmp_path, graph_factory):  # noqa: F811
    nodes = ("simulator", "pom", "ft_bridge")
    g, diag, _ = _pom_graph(tmp_path, graph_factory, "ft.yaml", ["ft_spike@0.2", "ft_nan@0.3:0.01"], 0.5, nodes,
                            extra={"ft_bridge": {"diagnostics_every": 25}})
    force: list = []
    g.obs.create_subscription(WrenchStamped, "/aphi/ft_bridge/contact_wrench", force.append, 1000)
    sim, ft = g.nodes["simulator"], g.nodes["ft_bridge"]
    _run(g, "ft faults")
    # ft_bridge is off the hover barrier: let it take the last samples
    assert g.spin_until(lambda: ft.last_raw_ns >= sim.t_ns and ft.published > sim.counters["periods"], 60.0)
    assert sim.faults.injected == {"ft_spike": 1, "ft_nan": 10}
    f = ft.filter
    assert f.rejected_spikes == 1 and f.saturated_samples == 1      # -200 N on y_E: beyond the 150 N range
    assert f.rejected_nonfinite == 10 and ft.rejected_msgs == 10
    st = diag.of("ft_bridge: contact force")
    t, level, text, values = st[-1]
    print(f"\nft_bridge at t = {t * 1e-9:.3f} s: {level} {text!r}")
    assert level == "WARN" and int(values["rejected_spikes"]) == 1 and int(values["rejected_nonfinite"]) == 10
    assert int(values["saturated_samples"]) == 1 and int(st[0][3]["rejected_spikes"]) == 0
    # the published contact force: finite, and neither the spike nor the NaN went through
    f_surface = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in force])
    assert np.isfinite(f_surface).all()
    assert np.max(np.abs(f_surface)) < 1.0, f"largest published force {np.max(np.abs(f_surface)):.2f} N"


# --------------------------------------------------------------------------- the fault parameters


@pytest.mark.parametrize("mode", ["off", "stuck"])
def test_rotor_loss_changes_one_rotor_while_it_lasts(mode):
    from aphi_faults import RotorLoss, parse_fault

    loss = RotorLoss(parse_fault("rotor_loss@0.01:0.005"), rotor_index=4, mode=mode)
    out = [(k * 1e-3, loss.apply(k * 1e-3, np.full(6, 60.0 + k))) for k in range(20)]
    hit = [(t, w) for t, w in out if 0.01 - 1e-9 <= t < 0.015 - 1e-9]
    assert len(hit) == 5 and loss.steps_affected == 5
    assert all(w[4] == (0.0 if mode == "off" else 70.0) for _, w in hit)
    assert all(np.all(np.delete(w, 4) == 60.0 + round(t * 1e3)) for t, w in hit)
    assert all(w[4] == 60.0 + round(t * 1e3) for t, w in out if not 0.01 - 1e-9 <= t < 0.015 - 1e-9)


BAD_FAULTS = {
    "qp_fail in sim.faults": ("simulator", {"sim": {"faults": ["qp_fail@1"]}}, ["sim.faults", "qp_fail@1", "ft_nan"]),
    "bad time in sim.faults": ("simulator", {"sim": {"faults": ["imu_nan@soon"]}}, ["sim.faults", "imu_nan@soon"]),
    "a string, not a list": ("simulator", {"sim": {"faults": "ft_nan@1"}}, ["sim.faults", "a list"]),
    "mocap_jump in rotorcraft.faults": ("rotorcraft", {"rotorcraft": {"faults": ["mocap_jump@1"]}},
                                        ["rotorcraft.faults", "mocap_jump@1", "rotor_loss"]),
    "two rotor losses": ("rotorcraft", {"rotorcraft": {"faults": ["rotor_loss@1", "rotor_loss@2"]}},
                         ["rotorcraft.faults", "at most one"]),
    "rotor index": ("rotorcraft", {"rotorcraft": {"faults": ["rotor_loss@1"], "fault_rotor": 6}},
                    ["rotorcraft.fault_rotor", "6"]),
    "rotor mode": ("rotorcraft", {"rotorcraft": {"fault_rotor_mode": "gone"}},
                   ["rotorcraft.fault_rotor_mode", "stuck"]),
    "rate fraction": ("rotorcraft", {"rotorcraft": {"rate_min_fraction": 1.5}}, ["rotorcraft.rate_min_fraction"]),
}


@pytest.mark.parametrize("case", list(BAD_FAULTS))
def test_bad_fault_and_watchdog_parameters_exit_naming_them(case, tmp_path, capsys):
    import importlib

    from conftest import NODE_MODULES
    from test_graph_nodes import _args

    node, params, words = BAD_FAULTS[case]
    main = importlib.import_module(NODE_MODULES[node]).main
    with pytest.raises(SystemExit) as exc:
        main(_args(_params(tmp_path, "bad.yaml", params)))
    assert exc.value.code not in (0, None)
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
