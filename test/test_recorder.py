"""The MCAP recorder: schema text, and a real recording read back with the mcap-ros2 reader."""
from __future__ import annotations

import importlib
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from aphi.tools import ros_env
from aphi.tools.inspect import to_plain
from aphi.tools.recorder import McapFile, message_definition

WAIT_S = 60.0  # generous bound on waits for discovery / process exit (not a timing assert)


def _domain() -> int:
    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)  # held until the test process exits: one domain per test
    return claim.domain_id


_CLAIMS: list = []


# --------------------------------------------------------------------------- schema text

def test_definition_lists_every_dependency_once_in_ros2msg_form():
    text = message_definition("geometry_msgs/msg/WrenchStamped")
    blocks = text.split("=" * 80 + "\n")
    assert "std_msgs/Header header" in blocks[0]
    headers = [b.splitlines()[0] for b in blocks[1:]]
    assert headers == ["MSG: std_msgs/msg/Header", "MSG: builtin_interfaces/msg/Time",
                       "MSG: geometry_msgs/msg/Wrench", "MSG: geometry_msgs/msg/Vector3"]


def _graph_types() -> list[str]:
    from aphi_msgs_doc.contract import TOPICS_FILE
    import yaml

    doc = yaml.safe_load(Path(TOPICS_FILE).read_text())
    return sorted({t["type"] for t in doc["topics"].values()}
                  | {"rcl_interfaces/msg/Log", "rcl_interfaces/msg/ParameterEvent"})


@pytest.mark.parametrize("package", ["std_msgs", "geometry_msgs", "sensor_msgs", "nav_msgs",
                                     "diagnostic_msgs", "trajectory_msgs", "rosgraph_msgs",
                                     "rcl_interfaces", "builtin_interfaces"])
def test_every_installed_message_decodes_with_its_schema(package):
    from mcap_ros2._dynamic import generate_dynamic
    from rclpy.serialization import serialize_message

    msg_dir = None
    for prefix in ros_env.ament_prefixes():
        if (prefix / "share" / package / "msg").is_dir():
            msg_dir = prefix / "share" / package / "msg"
            break
    assert msg_dir is not None, f"no share/{package}/msg"
    module = importlib.import_module(f"{package}.msg")
    for path in sorted(msg_dir.glob("*.msg")):
        type_name = f"{package}/msg/{path.stem}"
        decode = generate_dynamic(type_name, message_definition(type_name))[type_name]
        msg = getattr(module, path.stem)()
        _assert_same(decode(serialize_message(msg)), msg, type_name)


def test_graph_message_types_have_schemas():
    for type_name in _graph_types():
        assert message_definition(type_name).strip()


# --------------------------------------------------------------------------- helpers

def _assert_same(decoded, msg, where: str) -> None:
    """Field-by-field: the decoded MCAP message equals the rclpy message."""
    fields = getattr(type(msg), "get_fields_and_field_types", None)
    if fields is not None:
        for name in fields():
            _assert_same(getattr(decoded, name), getattr(msg, name), f"{where}.{name}")
        return
    if isinstance(msg, bytes) and len(msg) == 1 and isinstance(decoded, int):
        assert decoded == msg[0], where  # a single `byte` field
        return
    plain = to_plain(msg)
    if isinstance(plain, list):
        got = list(decoded)
        assert len(got) == len(plain), where
        for i, (g, m) in enumerate(zip(got, plain if isinstance(msg, bytes) else msg)):
            _assert_same(g, m, f"{where}[{i}]")
        return
    if isinstance(plain, float):
        assert decoded == pytest.approx(plain, rel=1e-6, abs=0.0), where
    else:
        assert decoded == plain, where


def _wrench(i: int):
    from geometry_msgs.msg import WrenchStamped

    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = 10 + i, 1000 * i
    m.header.frame_id = "surface"
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = 0.5 * i, -4.0 - i, 1e-3
    m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = -0.25, 0.125 * i, 3.0
    return m


def _joints(i: int):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec = i
    m.header.frame_id = "body"
    m.name = [f"rotor{k}" for k in range(1, 7)]
    m.velocity = [50.0 + k + 0.1 * i for k in range(6)]
    m.position = []
    m.effort = [0.0] * 6
    return m


def test_mcap_file_writes_what_the_reader_decodes(tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from rclpy.serialization import serialize_message

    path = tmp_path / "unit.mcap"
    f = McapFile(path)
    ch = f.channel("/w", "geometry_msgs/msg/WrenchStamped")
    sent = [_wrench(i) for i in range(3)]
    for i, m in enumerate(sent):
        f.write(ch, serialize_message(m), log_time_ns=1000 + i)
    f.close()
    got = list(read_ros2_messages(str(path)))
    assert [g.log_time_ns for g in got] == [1000, 1001, 1002]
    for g, m in zip(got, sent):
        _assert_same(g.ros_msg, m, "WrenchStamped")


# --------------------------------------------------------------------------- a recording

@pytest.fixture
def ros_context(monkeypatch):
    import rclpy
    from rclpy.context import Context

    domain_id = _domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context, domain_id
    context.try_shutdown()


def _wait(predicate, what: str, timeout: float = WAIT_S) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.05)


def test_recorder_process_records_published_messages(tmp_path, ros_context):
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    context, domain_id = ros_context
    node = rclpy.create_node("recorder_test_pub", context=context)
    qos = QoSProfile(depth=50)
    pub_w = node.create_publisher(WrenchStamped, "/test/wrench", qos)
    pub_j = node.create_publisher(JointState, "/test/joints", qos)
    out = tmp_path / "rec" / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "aphi.tools.recorder", "--out", str(out),
         "--domain-id", str(domain_id), "--include", "^/test/", "--discovery-period", "0.1"],
        env=ros_env.ros_env(domain_id), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(
        raw.decode() for raw in iter(proc.stderr.readline, b"")), daemon=True)
    reader.start()
    try:
        _wait(lambda: pub_w.get_subscription_count() > 0 and pub_j.get_subscription_count() > 0,
              "the recorder's subscriptions")
        wrenches = [_wrench(i) for i in range(5)]
        joints = [_joints(i) for i in range(4)]
        for w in wrenches:
            pub_w.publish(w)
        for j in joints:
            pub_j.publish(j)
        assert pub_w.wait_for_all_acked(Duration(seconds=WAIT_S))
        assert pub_j.wait_for_all_acked(Duration(seconds=WAIT_S))
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=WAIT_S)
        reader.join(timeout=5)
        node.destroy_node()
    assert rc == 0, "".join(lines)
    assert any("wrote 9 messages on 2 topics" in line for line in lines), "".join(lines)

    with open(out, "rb") as f:
        mcap_reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = mcap_reader.get_header()
        summary = mcap_reader.get_summary()
        decoded = list(mcap_reader.iter_decoded_messages())
    assert header.profile == "ros2"
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {"geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/JointState"}
    assert all(s.encoding == "ros2msg" for s in schemas.values())
    assert {c.topic: c.message_encoding for c in summary.channels.values()} == {
        "/test/wrench": "cdr", "/test/joints": "cdr"}

    by_topic: dict[str, list] = {}
    for schema, channel, message, ros_msg in decoded:
        by_topic.setdefault(channel.topic, []).append((message, ros_msg))
    got_w = sorted(by_topic["/test/wrench"], key=lambda mm: mm[0].sequence)
    got_j = sorted(by_topic["/test/joints"], key=lambda mm: mm[0].sequence)
    assert len(got_w) == len(wrenches) and len(got_j) == len(joints)
    for (message, ros_msg), sent in zip(got_w, wrenches):
        # the recorded CDR bytes are the message (padding bytes may differ from rclpy's)
        assert deserialize_message(message.data, WrenchStamped) == sent
        _assert_same(ros_msg, sent, "WrenchStamped")
    for (message, ros_msg), sent in zip(got_j, joints):
        assert deserialize_message(message.data, JointState) == sent
        _assert_same(ros_msg, sent, "JointState")
    assert list(got_j[2][1].name) == ["rotor1", "rotor2", "rotor3", "rotor4", "rotor5", "rotor6"]
    assert got_w[3][1].wrench.force.y == -7.0
