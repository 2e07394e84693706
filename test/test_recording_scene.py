"""A short graph run's recording against the MCAP ros2 profile and what rosbag2_storage_mcap
reads (channel metadata, the rosbag2 record, statistics), its log times, and the scene: every
frame id any message uses connects to the world frame through /tf and /tf_static."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from aphi.tools import ros_env, rosbag2_meta
from aphi.tools.type_hash import type_hash
from aphi_msgs_doc.contract import CONTRACT, TOPICS

SCENARIO = "hybrid_push_low"
DURATION_S = 1.5
WAIT_S = 120.0  # bound on waits for processes (not a timing assert)
_CLAIMS: list = []


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from aphi.tools.launcher import run_graph

    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    out = tmp_path_factory.mktemp("scene") / "run"
    res = run_graph(SCENARIO, out, seed=0, duration=DURATION_S, echo=False,
                    domain_id=claim.domain_id, stall_timeout=WAIT_S)
    assert res["status"] == "completed", res["message"]
    return Path(res["mcap"])


def _summary(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        return reader.get_header(), reader.get_summary(), list(reader.iter_metadata())


def _decoded(path: Path, topics=None):
    from mcap_ros2.reader import read_ros2_messages

    return list(read_ros2_messages(str(path), topics=topics))


def test_channels_follow_the_ros2_profile_and_carry_rosbag2_metadata(recording):
    header, summary, metadata = _summary(recording)
    assert header.profile == "ros2"
    assert [(m.name, m.metadata) for m in metadata if m.name == "rosbag2"] == [
        ("rosbag2", {"ROS_DISTRO": "jazzy"})]
    assert [(m.name, m.metadata) for m in metadata if m.name == "aphi"] == [("aphi", {"namespace": ""})]
    assert summary.statistics is not None and summary.statistics.message_count > 0
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(CONTRACT.visualization) <= set(topics)
    assert set(CONTRACT.expected({"nmpc.controller": "hybrid"})) <= set(topics)
    share = Path(sys.prefix) / "share"
    for topic, ch in topics.items():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg", topic
        pkg, kind, name = schema.name.split("/")
        assert kind == "msg", topic
        assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}, topic
        profiles = rosbag2_meta.parse_qos_yaml(ch.metadata["offered_qos_profiles"])
        assert profiles, topic
        if topic in CONTRACT.topic_names or topic in CONTRACT.visualization:
            reliability, _, durability = CONTRACT.qos(topic)
            assert {p["reliability"] for p in profiles} == {reliability}, topic
            assert {p["durability"] for p in profiles} == {durability}, topic
        json_file = share / pkg / "msg" / f"{name}.json"
        if json_file.is_file():  # rosidl's own hash, where the package is installed
            expected = json.loads(json_file.read_text())["type_hashes"][0]["hash_string"]
            assert ch.metadata["topic_type_hash"] == expected, topic
        else:
            assert pkg == "tf2_msgs", topic
            assert ch.metadata["topic_type_hash"] == type_hash(
                schema.name, lambda p, n: ros_env.interface_file(p, "msg", n).read_text())


def test_stamped_messages_are_logged_at_their_header_stamp(recording):
    n_stamped = 0
    for m in _decoded(recording):
        msg = m.ros_msg
        stamp = getattr(getattr(msg, "header", None), "stamp", None)
        if m.channel.topic == TOPICS.clock:
            stamp = msg.clock
        if stamp is None:
            continue
        assert m.log_time_ns == stamp.sec * 1_000_000_000 + stamp.nanosec, m.channel.topic
        n_stamped += 1
    imu = [m.log_time_ns for m in _decoded(recording, [TOPICS.imu])]
    # 1 kHz, one log time per sample: the stamps, not the last /clock (before: 218 distinct log times
    # for 996 IMU messages); a sample the lockstep heal re-sent is recorded twice at its own stamp
    assert len(set(imu)) >= 1000 * DURATION_S and all(t % 1_000_000 == 0 for t in imu)
    assert n_stamped > 5000


def _frames_used(recording: Path) -> set[str]:
    frames = set()
    for m in _decoded(recording):
        msg = m.ros_msg
        header = getattr(msg, "header", None)
        if header is not None and header.frame_id:
            frames.add(header.frame_id)
        if getattr(msg, "child_frame_id", ""):
            frames.add(msg.child_frame_id)
        for part in list(getattr(msg, "markers", [])) + list(getattr(msg, "transforms", [])):
            frames.add(part.header.frame_id)
            if getattr(part, "child_frame_id", ""):
                frames.add(part.child_frame_id)
        for pose in getattr(msg, "poses", []) or []:
            if getattr(pose, "header", None) is not None and pose.header.frame_id:
                frames.add(pose.header.frame_id)
    return frames


def test_every_frame_id_connects_to_the_world_frame(recording):
    parent: dict[str, str] = {}
    for m in _decoded(recording, [TOPICS.tf, TOPICS.tf_static]):
        for t in m.ros_msg.transforms:
            assert parent.setdefault(t.child_frame_id, t.header.frame_id) == t.header.frame_id
    used = _frames_used(recording)
    assert {"world", "body", "ee", "surface", "pom/body", "ft_sensor", "rotor6"} <= used | set(parent)
    for frame in used | set(parent):
        seen, f = [], frame
        while f != "world":
            assert f in parent, f"frame {frame!r}: no transform to {f!r}'s parent (chain {seen})"
            assert f not in seen, f"frame {frame!r}: a loop {seen}"
            seen.append(f)
            f = parent[f]


def test_markers_draw_the_robot_the_wall_the_forces_and_the_prediction(recording):
    arrays = [m.ros_msg for m in _decoded(recording, [TOPICS.markers])]
    assert len(arrays) >= DURATION_S / 0.1  # one per 0.1 s of sim time
    last = {mk.id: mk for mk in arrays[-1].markers}
    by_frame = {mk.header.frame_id for mk in last.values()}
    assert {"body", "ee", "surface", "world"} <= by_frame
    assert sum(1 for mk in last.values() if mk.header.frame_id.startswith("rotor")) == 6
    arrows = [mk for mk in last.values() if mk.type == 0]
    assert len(arrows) == 2 and all(len(a.points) == 2 for a in arrows)  # measured + reference
    lines = [mk for mk in last.values() if mk.type == 4 and mk.header.frame_id == "world"]
    assert lines and len(lines[0].points) >= 2  # the NMPC's predicted path
