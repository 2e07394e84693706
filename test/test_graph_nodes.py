"""The node graph through real rclpy executors: every node in this one process, one
MultiThreadedExecutor, a private ROS context and the test process's own ROS_DOMAIN_ID (conftest).
Behaviour only: no timing asserts (wall-clock numbers are printed, not checked)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import rclpy  # noqa: E402  (a missing rclpy fails the run, never skips it)

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from aphi_base.config_reader import CONFIG_FILES
from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.rotation import quat_to_matrix  # noqa: E402
from aphi_msgs_doc.contract import load_contract  # noqa: E402
from conftest import CONFIG, NODE_MODULES, REPO  # noqa: E402

OBSERVER = "graph_test_observer"


def _node_classes():
    from aphi_control.nodes.admittance_node import AdmittanceNode
    from aphi_control.nodes.ft_bridge_node import FtBridgeNode
    from aphi_control.nodes.maneuver_node import ManeuverNode
    from aphi_control.nodes.nmpc_node import NmpcNode
    from aphi_control.nodes.pom_node import PomNode
    from aphi_control.nodes.rotorcraft_node import RotorcraftNode
    from aphi_sim.nodes.simulator_node import SimulatorNode

    return {"simulator": SimulatorNode, "rotorcraft": RotorcraftNode, "pom": PomNode, "ft_bridge": FtBridgeNode,
            "maneuver": ManeuverNode, "admittance": AdmittanceNode, "nmpc": NmpcNode}


def _write_params(tmp_path: Path, params: dict, name: str = "scenario.yaml", node: str = "/**") -> Path:
    """A parameter file; keyed by ``node`` (a node-keyed section of config/estimator.yaml beats '/**')."""
    p = tmp_path / name
    p.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
    return p


def _args(*extra: Path) -> list[str]:
    a = ["--ros-args"]
    for f in CONFIG_FILES:
        a += ["--params-file", str(CONFIG / f)]
    for f in extra:
        a += ["--params-file", str(f)]
    return a


PUSH = {  # start 10 cm from the wall, approach, push -4 N (the end-effector tip reaches y = 2.5)
    "world": {"start_position": [0.0, 2.4, 1.5]},
    "sim": {"seed": 3, "duration": 4.0},
    "maneuver": {
        "times": [0.0, 0.3, 1.8, 4.0],
        "positions": [0.0, 2.4, 1.5, 0.0, 2.4, 1.5, 0.0, 2.53, 1.5, 0.0, 2.53, 1.5],
        "yaws": [0.0, 0.0, 0.0, 0.0],
        "force_times": [0.0, 1.5],
        "forces": [0.0, 0.0, 0.0, 0.0, -4.0, 0.0],
        "phase_times": [0.0, 1.5],
        "phase_names": ["approach", "push"],
    },
}


class Graph:
    """Nodes + an observer node in one MultiThreadedExecutor on a private context."""

    def __init__(self, names, param_file: Path) -> None:
        self.closed = False
        self.ctx = rclpy.Context()
        rclpy.init(args=_args(param_file), context=self.ctx)
        classes = _node_classes()
        self.nodes = {n: classes[n](context=self.ctx) for n in names}
        self.obs = rclpy.create_node(OBSERVER, context=self.ctx)
        self.ex = MultiThreadedExecutor(num_threads=2, context=self.ctx)
        for n in list(self.nodes.values()) + [self.obs]:
            self.ex.add_node(n)
        self.truth: list = []
        self.contact_truth: list = []
        self.diag: dict = {}
        be = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.obs.create_subscription(Odometry, "/aphi/sim/truth/odometry", self.truth.append, be)
        self.obs.create_subscription(WrenchStamped, "/aphi/sim/truth/contact_wrench", self.contact_truth.append, be)
        self.obs.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 50)

    def _on_diag(self, msg) -> None:
        for name, v in cv.diagnostics_from_msg(msg).items():
            self.diag.setdefault(name, []).append(v)

    def spin_until(self, cond, wall_timeout: float) -> bool:
        """Spin until ``cond()``; False once ``wall_timeout`` s of wall time pass in which the
        simulated time did not advance (the graph stalled: a slow graph on a loaded machine is
        not a stalled one).  Without a simulator node, a plain wall timeout."""
        sim = self.nodes.get("simulator")
        progress = (lambda: sim.t_ns) if sim is not None else (lambda: None)
        t0, seen = time.monotonic(), progress()
        while time.monotonic() - t0 < wall_timeout:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.05)
            if (now := progress()) != seen:
                t0, seen = time.monotonic(), now
        return cond()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.ex.shutdown()
        for n in list(self.nodes.values()) + [self.obs]:
            n.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def graph_factory():
    made = []

    def make(names, param_file):
        g = Graph(names, param_file)
        made.append(g)
        return g

    yield make
    for g in made:
        g.close()


# --------------------------------------------------------------------------- the push


def test_hybrid_push_lockstep_holds_force(tmp_path, graph_factory):
    g = graph_factory(list(_node_classes()), _write_params(tmp_path, PUSH))
    sim = g.nodes["simulator"]
    wall0 = time.monotonic()
    assert g.spin_until(lambda: sim.finished, 150.0), f"graph stalled at t = {sim.t_ns * 1e-9} s"
    wall = time.monotonic() - wall0
    print(f"\nlockstep hybrid push: {sim.t_ns * 1e-9:.2f} s simulated in {wall:.1f} s wall "
          f"(real-time factor {sim.real_time_factor():.3f}); counters {sim.counters}")
    assert sim.counters["lockstep_timeouts"] == 0 and sim.counters["held_steps"] == 0
    rc = g.nodes["rotorcraft"].counters
    assert rc["held_commands"] == 0 and rc["watchdog_trips"] == 0
    assert g.nodes["nmpc"].controller.counters.fallbacks == 0
    # contact is reached and the force (truth, F_S) holds -4 N over the last second
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in g.contact_truth
                  if cv.stamp_to_ns(m.header.stamp) >= 3.0e9])
    assert len(f) > 100
    assert np.all(f[:, 1] < -0.5), "lost contact during the hold"
    assert abs(f[:, 1].mean() + 4.0) < 0.3, f"mean normal force {f[:, 1].mean():.3f} N"
    assert np.max(np.abs(f[:, 1] + 4.0)) < 1.0
    assert g.nodes["nmpc"].last_result.kappa == 1
    # the force measured by ft_bridge agrees with the truth
    assert abs(g.nodes["ft_bridge"].last[1] - f[-1, 1]) < 0.3
    phases = {v[1] for v in g.diag.get("maneuver: phase", [])}
    assert {"approach", "push"} <= phases


# --------------------------------------------------------------------------- the contract


def test_topic_contract_matches_running_graph(tmp_path, graph_factory):
    import ast

    contract = load_contract()
    # the nodes name every topic by its contract id (c.T.<id>), and every documented topic is used
    used = set()
    for path in list((REPO / "aphi_control" / "nodes").glob("*_node.py")) + [REPO / "aphi_sim" / "nodes" /
                                                                             "simulator_node.py"]:
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Attribute) and n.value.attr == "T":
                used.add(n.attr)
    assert used <= set(vars(contract.ids)) - {"_source"}, used - set(vars(contract.ids))
    assert {getattr(contract.ids, i) for i in used} == set(contract.topic_names)
    for controller in ("hybrid", "cascaded", "admittance"):  # admittance: the predictive one takes the desired horizon
        params = dict(PUSH, sim={"duration": 0.2, "seed": 1}, nmpc={"controller": controller})
        g = graph_factory(list(_node_classes()), _write_params(tmp_path, params, f"{controller}.yaml"))
        sim = g.nodes["simulator"]
        assert g.spin_until(lambda: sim.finished, 60.0), f"{controller}: graph stalled"
        expected = contract.expected({"nmpc.controller": controller})
        node = g.obs
        seen = {}
        for name, types in node.get_topic_names_and_types():
            if name in contract.ignored:
                continue
            pubs = {i.node_name for i in node.get_publishers_info_by_topic(name)} - {OBSERVER}
            subs = {i.node_name for i in node.get_subscriptions_info_by_topic(name)} - {OBSERVER}
            if pubs or subs:
                seen[name] = (set(types), pubs, subs)
        undocumented = set(seen) - set(expected)
        assert not undocumented, f"{controller}: undocumented topics {undocumented}"
        for name, spec in expected.items():
            assert name in seen, f"{controller}: documented topic {name} does not exist"
            types, pubs, subs = seen[name]
            assert types == {spec.type}, f"{name}: types {types} != {spec.type}"
            assert pubs == set(spec.publishers), f"{controller}: {name} publishers {pubs} != {set(spec.publishers)}"
            assert subs == set(spec.subscribers), f"{controller}: {name} subscribers {subs} != {set(spec.subscribers)}"
            for info in node.get_publishers_info_by_topic(name):
                if info.node_name == OBSERVER:
                    continue
                want = ReliabilityPolicy.RELIABLE if spec.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
                assert info.qos_profile.reliability == want, f"{name}: {info.node_name} publishes with another QoS"
        g.close()


# --------------------------------------------------------------------------- pom


def _angle(q1, q2) -> float:
    R = quat_to_matrix(q1).T @ quat_to_matrix(q2)
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))


def test_pom_converges_from_initial_error_and_tracks_hover(tmp_path, graph_factory):
    # truth body pose at the start: tip at world.start_position, level -> body = tip - o_BE
    start = np.array([0.0, 0.0, 1.5])
    body0 = start - np.array([0.0, 0.695, 0.0])
    params = {"sim": {"rotor_input": "hover", "duration": 3.0, "seed": 5, "graph_nodes": ["simulator", "pom"]},
              "pom": {"init": "given", "initial_position": (body0 + [0.06, -0.06, 0.06]).tolist(),
                      "initial_rpy_deg": [6.0, -6.0, 6.0]}}
    g = graph_factory(["simulator", "pom"], _write_params(tmp_path, params))
    est: list = []
    g.obs.create_subscription(Odometry, "/aphi/pom/odometry", est.append, 500)
    sim = g.nodes["simulator"]
    # generous: rclpy's MultiThreadedExecutor runs this two-node lockstep pair at 0.1-0.4x real
    # time, erratically (3 s of simulation in 6-37 s wall, with 1, 2 or 4 threads), where a
    # SingleThreadedExecutor takes 3 s; each callback costs it extra wait-set rebuilds
    assert g.spin_until(lambda: sim.finished, 400.0), "stalled"
    truth = {cv.stamp_to_ns(m.header.stamp): cv.odometry_from_msg(m) for m in g.truth}
    e0 = cv.odometry_from_msg(est[0])
    assert np.linalg.norm(e0[1] - truth[e0[0]][1]) > 0.09 and _angle(e0[2], truth[e0[0]][2]) > 9.0
    errs_p, errs_a = [], []
    for m in est:
        t, p, q, _, _ = cv.odometry_from_msg(m)
        if t >= 1.0e9 and t in truth:
            errs_p.append(np.linalg.norm(p - truth[t][1]))
            errs_a.append(_angle(q, truth[t][2]))
    assert len(errs_p) > 200
    print(f"\npom after 1 s: max position error {max(errs_p) * 1e3:.2f} mm, max attitude error {max(errs_a):.3f} deg")
    assert max(errs_p) < 0.005 and max(errs_a) < 1.0


# --------------------------------------------------------------------------- rotorcraft watchdog


def test_rotorcraft_watchdog_ramps_down_and_reports_error(tmp_path, graph_factory):
    params = {"sim": {"duration": 1.2, "graph_nodes": ["simulator", "rotorcraft"], "lockstep_timeout": 5.0},
              "rotorcraft": {"command_timeout": 0.01, "diagnostics_every": 5, "ramp_down_duration": 0.3}}
    g = graph_factory(["simulator", "rotorcraft"], _write_params(tmp_path, params))
    meas: list = []
    g.obs.create_subscription(JointState, "/aphi/rotorcraft/measured", meas.append, 1000)
    pub = g.obs.create_publisher(JointState, "/aphi/rotorcraft/command", 10)
    rc = g.nodes["rotorcraft"]
    sim = g.nodes["simulator"]
    hover = sim.hover_speed
    sent = []

    def on_clock(msg):  # a controller that sends hover commands for 0.2 s and then dies
        t = cv.clock_from_msg(msg)
        if t <= 200_000_000:
            pub.publish(cv.rotor_speeds_to_msg(t, hover))
            sent.append(t)

    from rosgraph_msgs.msg import Clock
    g.obs.create_subscription(Clock, "/clock", on_clock, 100)
    assert g.spin_until(lambda: sim.finished, 120.0), "stalled"
    assert sent and rc.counters["commands"] > 0
    # the lockstep wait for a command is a wall-clock timeout: on a loaded machine a slow
    # observer can trip the watchdog early too, so at least one trip, ending tripped
    assert rc.state == "watchdog" and rc.counters["watchdog_trips"] >= 1
    speeds = {cv.stamp_to_ns(m.header.stamp): cv.rotor_speeds_from_msg(m, 6)[1] for m in meas}
    late = [w for t, w in speeds.items() if t > 1.1e9]
    assert late and max(np.max(w) for w in late) < 0.9 * float(np.min(hover)), "rotors not ramped down"
    errors = [v for v in g.diag.get("rotorcraft: esc", []) if v[0] == "ERROR"]
    assert errors and "watchdog" in errors[-1][1]


def test_a_lost_first_message_is_healed_by_one_resend(tmp_path, graph_factory):
    """The t = 0 clock never reaches the controller (as when its reader had not matched the writer
    yet): the simulator re-sends the period, the controller answers the re-sent clock, the
    rotorcraft (still waiting for that command: a re-sent clock does not restart its timeout)
    takes it, and the run completes with nothing held.  (In this harness's MultiThreadedExecutor
    later periods can stall past resend_after too; those re-sends are answered by the nodes'
    recorded outputs, see the Replay test.)"""
    params = {"sim": {"duration": 0.2, "graph_nodes": ["simulator", "rotorcraft"], "resend_after": 0.3},
              "rotorcraft": {"start_armed": True}}
    g = graph_factory(["simulator", "rotorcraft"], _write_params(tmp_path, params))
    meas: list = []
    g.obs.create_subscription(JointState, "/aphi/rotorcraft/measured", meas.append, 1000)
    pub = g.obs.create_publisher(JointState, "/aphi/rotorcraft/command", 10)
    rc, sim = g.nodes["rotorcraft"], g.nodes["simulator"]
    hover = sim.hover_speed
    clocks: list = []

    def on_clock(msg):  # a controller whose first input was lost
        t = cv.clock_from_msg(msg)
        clocks.append(t)
        if len(clocks) > 1:
            pub.publish(cv.rotor_speeds_to_msg(t, hover))

    from rosgraph_msgs.msg import Clock
    g.obs.create_subscription(Clock, "/clock", on_clock, 100)
    assert g.spin_until(lambda: sim.finished, 60.0), "stalled"
    assert clocks[:2] == [0, 0], "the t = 0 period was not re-sent"
    assert sim.counters["resends"] >= 1 and sim.counters["lockstep_timeouts"] == 0
    assert sim.counters["held_steps"] == 0 and rc.counters["held_commands"] == 0
    assert rc.counters["commands"] >= sim.counters["periods"]
    # the rotorcraft processed t = 0 once: its four speeds, no others before the second period
    stamps = [cv.stamp_to_ns(m.header.stamp) for m in meas if cv.stamp_to_ns(m.header.stamp) <= 4_000_000]
    assert sorted(set(stamps)) == [1_000_000, 2_000_000, 3_000_000, 4_000_000]


# --------------------------------------------------------------------------- malformed parameters


BAD = {
    "simulator": ({"robot": {"mass": -3.0}}, "robot.mass"),
    "rotorcraft": ({"rotorcraft": {"watchdog_timeout": "soon"}}, "rotorcraft.watchdog_timeout"),
    "pom": ({"estimator": {"accel_noise": -0.1}}, "estimator.accel_noise"),
    "ft_bridge": ({"ft_filter": {"cutoff": "high"}}, "ft_filter.cutoff"),
    "maneuver": ({"maneuver": {"positions": [0.0, 0.0]}}, "maneuver.positions"),
    "admittance": ({"admittance": {"mass": [1.0, 1.0]}}, "admittance.mass"),
    "nmpc": ({"nmpc": {"controller": "pid"}}, "nmpc.controller"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_malformed_parameter_file_exits_naming_the_parameter(name, tmp_path, capsys):
    import importlib

    params, key = BAD[name]
    bad = _write_params(tmp_path, params, "bad.yaml", node=name)
    main = importlib.import_module(NODE_MODULES[name]).main
    with pytest.raises(SystemExit) as exc:
        main(_args(bad))
    assert exc.value.code not in (0, None)
    err = capsys.readouterr().err
    assert key in err, err


def test_unknown_parameter_is_an_error(tmp_path, capsys):
    from aphi_control.nodes.rotorcraft_node import main

    bad = _write_params(tmp_path, {"rotorcraft": {"watchdog_timout": 0.5}}, "typo.yaml")
    with pytest.raises(SystemExit):
        main(_args(bad))
    assert "rotorcraft.watchdog_timout" in capsys.readouterr().err


def test_console_script_exits_nonzero_on_bad_file(tmp_path):
    exe = Path(sys.executable).with_name("maneuver")
    assert exe.exists(), f"console script {exe} not installed (make venv installs it)"
    bad = _write_params(tmp_path, {"maneuver": {"times": [0.0, -1.0], "yaws": [0.0, 0.0],
                                                "positions": [0.0] * 6}}, "bad.yaml")
    r = subprocess.run([str(exe)] + _args(bad), capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert r.returncode != 0
    assert "maneuver.times" in r.stderr, r.stderr


def test_runtime_parameter_change_is_validated(tmp_path, graph_factory):
    from rclpy.parameter import Parameter

    g = graph_factory(["maneuver", "rotorcraft"], _write_params(tmp_path, {"sim": {"graph_nodes": ["maneuver", "rotorcraft"]}}))
    m = g.nodes["maneuver"]
    r = m.set_parameters([Parameter("maneuver.yaws", value=[0.0, 1.0])])[0]
    assert not r.successful and "maneuver.yaws" in r.reason
    r = m.set_parameters([Parameter("nmpc.N", value=5)])[0]
    assert not r.successful and "read-only" in r.reason
    r = m.set_parameters_atomically([Parameter("maneuver.times", value=[0.0, 1.0]),
                                     Parameter("maneuver.yaws", value=[0.0, 0.5]),
                                     Parameter("maneuver.positions", value=[0.0, 0.0, 1.0, 0.0, 1.0, 1.0])])
    assert r.successful, r.reason
    assert m.config["trajectory"].end_time == 1.0
    rc = g.nodes["rotorcraft"]
    assert not rc.set_parameters([Parameter("rotorcraft.watchdog_timeout", value=-1.0)])[0].successful
    assert rc.set_parameters([Parameter("rotorcraft.watchdog_timeout", value=0.3)])[0].successful
    assert rc.core.params.watchdog_timeout_s == 0.3  # the rule itself takes the new value


def test_lockstep_is_deterministic_for_a_seed(tmp_path, graph_factory):
    params = dict(PUSH, sim={"seed": 11, "duration": 0.6})
    runs = []
    for i in range(2):
        g = graph_factory(list(_node_classes()), _write_params(tmp_path, params, f"det{i}.yaml"))
        sim = g.nodes["simulator"]
        assert g.spin_until(lambda: sim.finished, 60.0), "stalled"
        assert sim.counters["held_steps"] == 0 and g.nodes["rotorcraft"].counters["held_commands"] == 0
        runs.append(sim.sim.last_output.truth)
        g.close()
    a, b = runs
    assert np.array_equal(a.p_world_body, b.p_world_body) and np.array_equal(a.q_world_body, b.q_world_body)
    assert np.array_equal(a.thrust_n, b.thrust_n)
