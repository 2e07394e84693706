"""``aphi launch``: executable resolution, process supervision with dummy nodes, the real graph."""
from __future__ import annotations

import importlib.util
import json
import math
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aphi.tools import ros_env
from conftest import NODE_MODULES, short_push_yaml
from aphi.tools.launcher import (NODES, LaunchError, node_command, node_params,
                                         resolve_executable, scenario_parameters)

WAIT_S = 120.0  # bound on waits for processes (not a timing assert)
SCENARIO = "hybrid_push_low"
_CLAIMS: list = []


def _domain() -> int:
    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)  # held until the test process exits: one domain per test
    return claim.domain_id


def _executable(path: Path, text: str = "#!/bin/sh\nexit 0\n") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return path


def _register(prefix: Path, package: str = "aphi") -> None:
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")


# --------------------------------------------------------------------------- (a) resolution

def test_resolve_prefers_the_ament_prefix(tmp_path):
    prefix, venv_bin = tmp_path / "install", tmp_path / "venv" / "bin"
    _register(prefix)
    expected = _executable(prefix / "lib" / "aphi" / "nmpc")
    _executable(venv_bin / "nmpc")
    env = {"AMENT_PREFIX_PATH": os.pathsep.join([str(tmp_path / "other"), str(prefix)])}
    assert resolve_executable("nmpc", env=env, fallback_dir=venv_bin) == expected


def test_resolve_falls_back_to_the_venv_console_script(tmp_path):
    prefix, venv_bin = tmp_path / "install", tmp_path / "venv" / "bin"
    _executable(prefix / "lib" / "aphi" / "nmpc")  # not registered in the ament index
    (prefix / "lib" / "aphi" / "pom").parent.mkdir(parents=True, exist_ok=True)
    expected = _executable(venv_bin / "nmpc")
    env = {"AMENT_PREFIX_PATH": str(prefix)}
    assert resolve_executable("nmpc", env=env, fallback_dir=venv_bin) == expected
    assert resolve_executable("nmpc", env={}, fallback_dir=venv_bin) == expected


def test_resolve_ignores_files_that_are_not_executable(tmp_path):
    prefix, venv_bin = tmp_path / "install", tmp_path / "venv" / "bin"
    _register(prefix)
    (prefix / "lib" / "aphi").mkdir(parents=True)
    (prefix / "lib" / "aphi" / "pom").write_text("not executable")
    expected = _executable(venv_bin / "pom")
    assert resolve_executable("pom", env={"AMENT_PREFIX_PATH": str(prefix)},
                              fallback_dir=venv_bin) == expected


def test_resolve_names_a_missing_executable(tmp_path):
    with pytest.raises(LaunchError, match="no executable 'nmpc' of package 'aphi'"):
        resolve_executable("nmpc", env={}, fallback_dir=tmp_path)


def test_default_fallback_is_the_running_interpreters_directory():
    # the venv's console scripts (setup.py entry points) live next to sys.executable
    assert resolve_executable("pom", env={}) == Path(sys.executable).parent / "pom"


def test_node_command_and_overrides():
    files = [Path("/c/robot.yaml"), Path("/c/scenario.yaml")]
    sim = node_params("simulator", mode="lockstep", seed=7, extra_params=None)
    nmpc = node_params("nmpc", mode="realtime", seed=7, extra_params={"nmpc.qp_tol": 1e-6})
    assert sim == {"sim.mode": "lockstep", "sim.seed": 7}  # the simulator is the clock
    assert nmpc == {"use_sim_time": True, "sim.mode": "realtime", "nmpc.qp_tol": 1e-6}
    cmd = node_command("nmpc", "/bin/nmpc", files, nmpc)
    assert cmd == ["/bin/nmpc", "--ros-args", "-r", "__node:=nmpc",
                   "--params-file", "/c/robot.yaml", "--params-file", "/c/scenario.yaml",
                   "-p", "use_sim_time:=true", "-p", "sim.mode:=realtime",
                   "-p", "nmpc.qp_tol:=1e-06"]


def test_scenario_parameters_are_what_the_nodes_read():
    from aphi.scenario import load_scenario

    sc = load_scenario(SCENARIO)
    p = scenario_parameters(sc)["/**"]["ros__parameters"]
    m = p["maneuver"]
    assert m["times"] == list(sc.waypoint_times_s)
    assert len(m["positions"]) == 3 * len(m["times"])
    assert m["yaws"] == [math.radians(y) for y in sc.waypoint_yaws_deg]
    assert m["phase_names"] == [n for _, n in sc.phases]
    assert all(isinstance(x, float) for k in ("times", "positions", "yaws", "force_times",
                                              "forces", "phase_times") for x in m[k])
    assert p["nmpc"]["controller"] == sc.controller and p["world"]["wall"] == sc.wall


def test_scenario_overrides_reach_the_nmpc_node():
    """thrust_max and the weight override of the constrained case are what the nmpc node builds."""
    from aphi_control.core.nmpc_config import nmpc_from_params
    from aphi.scenario import load_scenario
    from aphi_ros.node import _merge, packaged_defaults

    sc = load_scenario("hybrid_slide_high_constrained")
    params = packaged_defaults("nmpc")
    _merge(params, scenario_parameters(sc)["/**"]["ros__parameters"])
    nmpc = nmpc_from_params(params, "test")
    assert nmpc.controller == "hybrid" and nmpc.thrust_max_n == 6.1
    assert nmpc.weights[-3:] == (1e-4, 1e-4, 1e-4)  # the force group comes last (Table 5.3 order)


def test_claimed_domains_are_distinct_and_in_range():
    a, b = ros_env.claim_domain_id(), ros_env.claim_domain_id()
    try:
        assert a.domain_id != b.domain_id
        assert all(1 <= d.domain_id <= 101 for d in (a, b))
    finally:
        a.release()
        b.release()


# --------------------------------------------------------------------------- (b) dummy nodes

DUMMY_NODE = '''#!{python}
"""A stand-in node: greets on stdout and stderr, stops on SIGINT; 'simulator' publishes /clock
once the launcher and the recorder subscribe (the real simulator's start gate, in short)."""
import signal, sys, time
name = sys.argv[sys.argv.index("-r") + 1].split(":=")[1]
print(f"hello from {{name}}", flush=True)
print(f"note from {{name}}", file=sys.stderr, flush=True)
stop = []
signal.signal(signal.SIGINT, lambda s, f: stop.append(s))
if name == "simulator":
    import rclpy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node(name)
    pub = node.create_publisher(Clock, "/clock", 10)
    while pub.get_subscription_count() < 2 and not stop:  # the launcher and the recorder
        time.sleep(0.01)
    t = 0
    while not stop:
        t += 4_000_000
        pub.publish(Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9)))
        time.sleep(0.004)
    node.destroy_node()
    rclpy.try_shutdown()
else:
    while not stop:
        time.sleep(0.02)
print(f"{{name}} stopping", flush=True)
'''


@pytest.fixture
def dummy_prefix(tmp_path):
    """An ament prefix whose lib/aphi holds a dummy script for every node."""
    prefix = tmp_path / "install"
    _register(prefix)
    for name in NODES:
        _executable(prefix / "lib" / "aphi" / name, DUMMY_NODE.format(python=sys.executable))
    return prefix


_LAUNCHED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_launcher_outlives_its_test():
    """A launcher a failed test left running (and its nodes: SIGTERM ends them) is stopped."""
    yield
    while _LAUNCHED:
        proc = _LAUNCHED.pop()
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


def _launch(prefix: Path, out: Path, *args: str) -> subprocess.Popen:
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    proc = subprocess.Popen(
        [sys.executable, "-m", "aphi.cli", "launch", SCENARIO, "--out", str(out),
         "--domain-id", str(_domain()), *args],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _LAUNCHED.append(proc)
    return proc


def _wait_for(predicate, what: str, proc: subprocess.Popen | None = None,
              timeout: float = WAIT_S) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"launcher exited ({proc.returncode}) before {what}:\n{out}\n{err}")
        if time.monotonic() > end:
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.05)


def _greeted(out: Path, names) -> bool:
    logs = [out / "log" / f"{n}.log" for n in names]
    return all(p.is_file() and f"hello from {p.stem}" in p.read_text() for p in logs)


def _pids(out: Path) -> dict:
    path = out / "launch.json"
    try:
        return json.loads(path.read_text()).get("pids", {})
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def test_launch_prefixes_lines_and_stops_at_the_scenario_end(dummy_prefix, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "run"
    proc = _launch(dummy_prefix, out, "--duration", "0.5")
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 0, stderr
    for name in NODES:
        assert f"[{name}] hello from {name}" in stdout.splitlines()
        assert f"[{name}] note from {name}" in stderr.splitlines()
        assert f"[{name}] {name} stopping" in stdout.splitlines()  # stopped by SIGINT, cleanly
        assert f"[{name}] hello from {name}" in (out / "log" / f"{name}.log").read_text()
    assert "aphi: scenario completed at t = " in stderr
    info = json.loads((out / "launch.json").read_text())
    assert info["status"] == "completed" and info["exit_code"] == 0
    pom = info["processes"]["pom"]
    assert pom[0] == str(dummy_prefix / "lib" / "aphi" / "pom") and "__node:=pom" in pom
    assert str(out / "scenario_params.yaml") in pom
    with open(out / "run.mcap", "rb") as f:
        topics = {c.topic for _, c, _ in make_reader(f).iter_messages()}
    assert "/clock" in topics


def test_ctrl_c_stops_every_node(dummy_prefix, tmp_path):
    out = tmp_path / "run"
    proc = _launch(dummy_prefix, out, "--nodes", "pom,nmpc", "--no-record")
    _wait_for(lambda: _greeted(out, ["pom", "nmpc"]) and _pids(out), "the nodes", proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, stderr
    assert "[pom] pom stopping" in stdout and "[nmpc] nmpc stopping" in stdout
    assert "while stopping" not in stderr  # every node exited 0 on SIGINT
    for pid in _pids(out).values():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_a_killed_node_is_reported_by_name(dummy_prefix, tmp_path):
    out = tmp_path / "run"
    proc = _launch(dummy_prefix, out, "--nodes", "pom,nmpc,maneuver", "--no-record")
    _wait_for(lambda: _greeted(out, ["pom", "nmpc", "maneuver"]) and _pids(out), "the nodes", proc)
    os.kill(_pids(out)["pom"], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 1
    assert "aphi: node 'pom' exited with code -9" in stderr.splitlines()
    assert "[nmpc] nmpc stopping" in stdout and "[maneuver] maneuver stopping" in stdout
    assert json.loads((out / "launch.json").read_text())["failed_node"] == "pom"


# --------------------------------------------------------------------------- (c) the real graph


def _require_real_nodes() -> None:
    missing = [m for m in NODE_MODULES.values() if importlib.util.find_spec(m) is None]
    assert not missing, f"the graph's nodes are not installed: {', '.join(missing)}"


def _series(mcap_path: Path, topic: str):
    """(stamp s, message) of every message on ``topic`` in the recording."""
    from mcap_ros2.reader import read_ros2_messages

    out = []
    for m in read_ros2_messages(str(mcap_path), topics=[topic]):
        stamp = m.ros_msg.header.stamp
        out.append((stamp.sec + 1e-9 * stamp.nanosec, m.ros_msg))
    return out


SHORT_PUSH_YAML = short_push_yaml(
    "hybrid_push_short", description="hybrid -4 N push from 0.1 m in front of the low wall (the launcher's real-graph test)",
    duration=5.0, touch_times=(0.0, 3.0, 5.0), push_from_s=1.5)


def test_real_graph_hybrid_push_reaches_contact_and_holds_the_force(tmp_path):
    """A short hybrid push (from 0.1 m in front of the low wall) through the multi-process launcher.

    The tip meets the wall at about 1.8 s and the reference is f_r,y = -4 N from contact on; over
    the last 2 s the 0.1 s moving mean of the true contact force stays within 0.3 N of it.  (It
    flew hybrid_push_low's 18 s before, 11.4 s of them the approach: 69 s of the suite's time; the
    thesis approach through the graph is the main job's, ``make demo``.)
    """
    _require_real_nodes()
    from aphi.scenario import load_scenario
    from aphi.tools.launcher import run_graph

    path = tmp_path / "hybrid_push_short.yaml"
    path.write_text(SHORT_PUSH_YAML)
    sc = load_scenario(str(path))
    f_ref = sc.force_reference_y_n
    res = run_graph(str(path), tmp_path / "run", seed=0, duration=5.0, echo=False,
                    domain_id=_domain(), stall_timeout=WAIT_S)  # a loaded machine is slow
    assert res["status"] == "completed", res["message"] + "\n" + _tails(res["log_dir"])
    truth = _series(Path(res["mcap"]), "/aphi/sim/truth/contact_wrench")
    assert truth, "no ground-truth contact wrench recorded"
    t = [s for s, _ in truth]
    f_y = [m.wrench.force.y for _, m in truth]
    assert any(f < -0.05 for f in f_y), "never reached contact"
    window = [(s, f) for s, f in zip(t, f_y) if 3.0 <= s <= 5.0]
    assert len(window) > 100
    assert all(f < -0.05 for _, f in window), "lost contact in the hold window"
    k = 25  # 0.1 s at 250 Hz
    means = [sum(f for _, f in window[i:i + k]) / k for i in range(len(window) - k + 1)]
    worst = max(abs(m - f_ref) for m in means)
    assert worst <= 0.3, f"force off the reference by {worst:.3f} N (f_r,y = {f_ref} N)"


def test_real_graph_killed_node_is_reported(tmp_path):
    _require_real_nodes()
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "aphi.cli", "launch", SCENARIO, "--out", str(out),
         "--no-record", "--domain-id", str(_domain())],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: "phase 'approach'" in _text(out / "log" / "maneuver.log")
                  and _pids(out), "the graph to run", proc)
        os.kill(_pids(out)["pom"], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 1, stderr
    assert "aphi: node 'pom' exited with code -9" in stderr.splitlines()


def _text(path: Path) -> str:
    return path.read_text() if path.is_file() else ""


def _tails(log_dir: str, n: int = 15) -> str:
    parts = []
    for p in sorted(Path(log_dir).glob("*.log")):
        parts.append("\n".join(p.read_text().splitlines()[-n:]))
    return "\n".join(parts)


# --------------------------------------------------------------------------- (d) faults


def test_faults_go_to_the_node_that_injects_them():
    from aphi.tools.launcher import DEFAULT_KILL_NODE, fault_parameters, graph_specs

    plan = fault_parameters(["mocap_dropout@22:0.5", "ft_nan@22", "rotor_loss@22", "qp_fail@22:0.02",
                             "command_stall@22", "node_kill@22"])
    assert plan.node_params == {
        "simulator": {"sim.faults": ["mocap_dropout@22:0.5", "ft_nan@22"]},
        "rotorcraft": {"rotorcraft.faults": ["rotor_loss@22"], "rotorcraft.command_timeout": 0.1},
        "nmpc": {"nmpc_node.faults": ["qp_fail@22:0.02", "command_stall@22:0.6"]}}
    assert plan.kills == ((DEFAULT_KILL_NODE, 22.0, "node_kill@22"),) and DEFAULT_KILL_NODE == "maneuver"
    # a -p override of the stall's command timeout wins
    own = fault_parameters(["command_stall@1"], extra_params={"rotorcraft.command_timeout": 0.5})
    assert "rotorcraft.command_timeout" not in own.node_params.get("rotorcraft", {})
    specs = {s.name: s.cmd for s in graph_specs([], mode="lockstep", seed=0, nodes=list(NODES), extra_params=None,
                                                mcap_path=None, node_extra=plan.node_params)}
    assert "sim.faults:=['mocap_dropout@22:0.5', 'ft_nan@22']" in specs["simulator"]
    assert "nmpc_node.faults:=['qp_fail@22:0.02', 'command_stall@22:0.6']" in specs["nmpc"]
    assert not any("faults" in a for a in specs["pom"]) and not any("sim.faults" in a for a in specs["nmpc"])


def test_fault_routing_rejects_what_cannot_run(tmp_path):
    from aphi_base.errors import ConfigError
    from aphi.tools.launcher import fault_parameters, run_graph

    with pytest.raises(LaunchError, match="cannot be killed"):
        fault_parameters(["node_kill@1"], kill_node="simulator")
    with pytest.raises(ConfigError, match="--fault"):
        fault_parameters(["gps_loss@1"])
    with pytest.raises(LaunchError, match="'pom'"):
        run_graph(SCENARIO, tmp_path / "run", nodes=["simulator", "nmpc"], faults=["node_kill@1"], kill_node="pom")
    assert not (tmp_path / "run").exists()  # refused before anything was written


def test_a_planned_kill_is_reported_and_the_run_goes_on(dummy_prefix, tmp_path):
    out = tmp_path / "run"
    proc = _launch(dummy_prefix, out, "--duration", "0.6", "--fault", "node_kill@0.2")
    stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 0, stderr
    killed = [ln for ln in stderr.splitlines() if ln.startswith("aphi: fault node_kill@0.2: killed node 'maneuver'")]
    assert killed and "(planned: the run goes on)" in killed[0]
    assert "aphi: scenario completed at t = " in stderr and "node 'maneuver' killed at t = " in stderr
    assert "[maneuver] maneuver stopping" not in stdout            # SIGKILL: no clean exit
    assert "[nmpc] nmpc stopping" in stdout and "while stopping" not in stderr
    info = json.loads((out / "launch.json").read_text())
    assert info["status"] == "completed" and info["failed_node"] is None
    assert set(info["killed"]) == {"maneuver"} and 0.2 <= info["killed"]["maneuver"] < 0.6
    assert info["exit_codes"]["maneuver"] == -signal.SIGKILL
    assert info["kills"] == [{"node": "maneuver", "t_s": 0.2, "spec": "node_kill@0.2"}]


def test_real_graph_node_kill_fault_kills_by_name_and_the_nmpc_retracts(tmp_path):
    """``aphi launch --fault node_kill@0.8``: 2 s of hover 20 cm from the wall; the launcher kills the
    maneuver node at 0.8 s, says so, and the run goes on to its end; the nmpc node stops waiting for
    the reference, finds it stale and retracts (read back from the recording)."""
    _require_real_nodes()
    from aphi_base.params import load_robot
    from aphi.experiments.faults import graph_fault_row
    from aphi.experiments.graph_log import read_mcap
    from aphi_faults import parse_fault

    scenario = tmp_path / "kill_hover.yaml"
    scenario.write_text(short_push_yaml("kill_hover", description="hover 0.2 m in front of the low wall (node_kill test)",
                                        duration=2.0, touch_times=(0.0, 2.0), push_from_s=1.9, start_y=2.3,
                                        touch_y=2.3, force_y_n=0.0))
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "aphi.cli", "launch", str(scenario), "--out", str(out),
         "--domain-id", str(_domain()), "--fault", "node_kill@0.8", "--stall-timeout", str(WAIT_S)],
        capture_output=True, text=True, timeout=10 * WAIT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert any(ln.startswith("aphi: fault node_kill@0.8: killed node 'maneuver' at t = ")
               for ln in proc.stderr.splitlines()), proc.stderr[-3000:]
    info = json.loads((out / "launch.json").read_text())
    assert info["status"] == "completed" and set(info["killed"]) == {"maneuver"}
    assert info["sim_time_s"] >= 2.0 - 0.1
    rec = read_mcap(out / "run.mcap", load_robot(), 0.004)
    nmpc = rec.history["nmpc: hybrid"]
    last = nmpc[-1][1]
    assert last["mode"] == "safe_retract" and last["safe_reason"] == "stale_reference", last
    assert last["inputs_down"] == "reference" and last["level"] == "ERROR"
    row = graph_fault_row(parse_fault("node_kill@0.8"), info | {"mcap": str(out / "run.mcap")}, rec, 0.004)
    # no baseline run here: the expected detector's reaction is measured, not judged (aphi faults judges)
    assert row["detected"] is None and row["reason"] == "no baseline" and row["detector"] == "nmpc.reference_down"
    assert row["killed_node"] == "maneuver" and row["final_mode"] == "safe_retract"
    assert 0.0 <= row["safe_retract_at_s"] < 0.2 and row["nonfinite_commands"] == 0 and row["collision"] is False


def test_children_get_the_graphs_fast_dds_profile_unless_one_is_given():
    import xml.etree.ElementTree as ET

    base = {k: v for k, v in os.environ.items() if k not in ros_env.FASTDDS_PROFILE_VARS}
    env = ros_env.ros_env(7, base)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(ros_env.FASTDDS_PROFILE)
    ns = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
    root = ET.parse(ros_env.FASTDDS_PROFILE).getroot()  # well-formed, and no QoS policy in it
    writer = root.find(f"{ns}data_writer")
    assert writer.get("is_default_profile") == "true" and writer.find(f"{ns}qos") is None
    nack = writer.find(f"{ns}times/{ns}nackSupressionDuration")
    assert (int(nack.find(f"{ns}sec").text), int(nack.find(f"{ns}nanosec").text)) == (0, 20_000_000)
    for var in ros_env.FASTDDS_PROFILE_VARS:  # a profile of the user's is kept
        env = ros_env.ros_env(7, {**base, var: "/x/mine.xml"})
        assert env[var] == "/x/mine.xml" and all(env.get(v) in (None, "/x/mine.xml") for v in ros_env.FASTDDS_PROFILE_VARS)
