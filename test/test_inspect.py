"""``aphi topics list | echo | hz`` against a publisher in the test process."""
from __future__ import annotations

import math
import subprocess
import sys
import threading
import time

import pytest
import yaml

from aphi.tools import ros_env
from aphi.tools.inspect import rate_statistics, to_plain, to_yaml

WAIT_S = 60.0  # bound on subprocess runs (not a timing assert)
TOPIC = "/inspect_test/wrench"
_CLAIMS: list = []


def _topics(domain_id: int, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "aphi.cli", "topics", *args, "--domain-id", str(domain_id)],
        env=ros_env.ros_env(domain_id), capture_output=True, text=True, timeout=WAIT_S)


# --------------------------------------------------------------------------- pure parts

def test_to_plain_walks_nested_messages_and_arrays():
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    j = JointState(name=["rotor1", "rotor2"], velocity=[50.0, 51.5])
    j.header.frame_id = "body"
    plain = to_plain(j)
    assert plain["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "body"}
    assert plain["name"] == ["rotor1", "rotor2"] and plain["velocity"] == [50.0, 51.5]
    odom = to_plain(Odometry())
    assert len(odom["pose"]["covariance"]) == 36
    assert all(isinstance(v, float) for v in odom["pose"]["covariance"])


def test_to_yaml_is_block_yaml_that_reads_back():
    from geometry_msgs.msg import WrenchStamped

    m = WrenchStamped()
    m.header.frame_id = "surface"
    m.wrench.force.y = -4.0
    text = to_yaml(m)
    assert text.splitlines()[0] == "header:"
    assert yaml.safe_load(text)["wrench"]["force"] == {"x": 0.0, "y": -4.0, "z": 0.0}


def test_rate_statistics_of_regular_stamps():
    stats = rate_statistics([0.0, 0.1, 0.2, 0.3, 0.4])
    assert stats["rate"] == pytest.approx(10.0)
    assert stats["min"] == pytest.approx(0.1) and stats["max"] == pytest.approx(0.1)
    assert stats["std"] == pytest.approx(0.0, abs=1e-12) and stats["window"] == 5
    assert rate_statistics([1.0]) is None


# --------------------------------------------------------------------------- against a graph

@pytest.fixture
def publisher(monkeypatch):
    """A WrenchStamped publisher at 50 Hz (wall) in its own context and private domain."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(claim.domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=claim.domain_id)
    node = rclpy.create_node("inspect_test_pub", context=context)
    pub = node.create_publisher(WrenchStamped, TOPIC, 10)
    count = {"n": 0}

    def tick():
        m = WrenchStamped()
        m.header.frame_id = "surface"
        m.wrench.force.y = -4.0
        m.wrench.force.x = float(count["n"])
        count["n"] += 1
        pub.publish(m)

    node.create_timer(0.02, tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield claim.domain_id
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()
    thread.join(timeout=5)


def _list_until(domain_id: int, line: str, *args: str) -> subprocess.CompletedProcess:
    """Run ``list`` until ``line`` shows up (discovery is slower on a loaded machine)."""
    end = time.monotonic() + WAIT_S
    while True:
        res = _topics(domain_id, "list", "--wait", "2", *args)
        if res.returncode != 0 or line in res.stdout.splitlines() or time.monotonic() > end:
            return res


def test_list_shows_the_topic_with_its_type(publisher):
    res = _list_until(publisher, f"{TOPIC} [geometry_msgs/msg/WrenchStamped]", "-t")
    assert res.returncode == 0, res.stderr
    assert f"{TOPIC} [geometry_msgs/msg/WrenchStamped]" in res.stdout.splitlines()
    plain = _list_until(publisher, TOPIC)
    assert TOPIC in plain.stdout.splitlines()
    assert all(not line.startswith(" ") for line in plain.stdout.splitlines())


def test_echo_once_prints_one_message_as_yaml(publisher):
    res = _topics(publisher, "echo", TOPIC, "--once", "--wait", "30")
    assert res.returncode == 0, res.stderr
    docs = res.stdout.split("---\n")
    assert len(docs) == 2 and docs[1] == ""
    msg = yaml.safe_load(docs[0])
    assert msg["header"]["frame_id"] == "surface"
    assert msg["wrench"]["force"]["y"] == -4.0
    assert float(msg["wrench"]["force"]["x"]).is_integer()


def test_echo_count_prints_that_many(publisher):
    res = _topics(publisher, "echo", TOPIC, "--count", "3", "--wait", "30")
    assert res.returncode == 0, res.stderr
    msgs = [yaml.safe_load(d) for d in res.stdout.split("---\n") if d.strip()]
    xs = [m["wrench"]["force"]["x"] for m in msgs]
    assert len(xs) == 3 and xs == sorted(xs)


def test_hz_reports_a_rate(publisher):
    res = _topics(publisher, "hz", TOPIC, "--count", "2", "--window", "50", "--wait", "30")
    assert res.returncode == 0, res.stderr
    rates = [float(line.split(":")[1]) for line in res.stdout.splitlines()
             if line.startswith("average rate:")]
    assert len(rates) == 2 and all(r > 0 and math.isfinite(r) for r in rates)
    assert "window:" in res.stdout


def test_echo_of_a_missing_topic_fails_naming_it(publisher):
    res = _topics(publisher, "echo", "/no/such/topic", "--once", "--wait", "1")
    assert res.returncode != 0
    assert "no publisher of /no/such/topic" in res.stderr


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_hz_ends_cleanly_on_sigterm_as_on_ctrl_c(publisher, sig):
    import signal

    proc = subprocess.Popen(
        [sys.executable, "-m", "aphi.cli", "topics", "hz", TOPIC, "--wait", "30",
         "--domain-id", str(publisher)],
        env=ros_env.ros_env(publisher), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    end = time.monotonic() + WAIT_S
    while not any(line.startswith("average rate:") for line in lines):  # spinning, receiving
        assert proc.poll() is None and time.monotonic() < end, "".join(lines)
        time.sleep(0.05)
    proc.send_signal(getattr(signal, sig))
    rc = proc.wait(timeout=WAIT_S)
    err = proc.stderr.read()
    assert rc == 0 and "Traceback" not in err and "Exception" not in err, err


def test_middleware_writes_to_fd_1_go_to_stderr_not_into_the_yaml():
    """Fast DDS prints its errors (a shared-memory port it could not open) on file descriptor 1;
    `aphi topics` keeps standard output for the messages (seen: a Failed init_port line inside the
    echoed YAML while other graphs ran)."""
    code = ("import os; from aphi.tools import inspect as i; i._stdout_for_messages_only(); "
            "os.write(1, b'RTPS_TRANSPORT_SHM Error\\n'); print('header: {}'); print('---')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout == "header: {}\n---\n"
    assert "RTPS_TRANSPORT_SHM Error" in res.stderr
