"""A short graph run's recording against the MCAP ros2 profile and what rosbag2_storage_mcap
reads (channel metadata, the rosbag2 record, statistics), its log times, and the scene: every
frame id any message uses connects to the world frame through /tf and /tf_static.  The run has a
step disturbance and the disturbance observer on, so the recording also holds the observer's
estimate beside the simulator's ground truth (issue 12)."""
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
STEP_T_S, STEP_F_N = 0.8, (0.6, -0.3, 0.0)  # the step disturbance on the body (F_W, at the CoM)
SETTLED_S = 0.6  # the observer's start-up transient (the rotors' soft start) is over by then
WAIT_S = 120.0  # bound on waits for processes (not a timing assert)
_CLAIMS: list = []


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from aphi.tools.launcher import run_graph

    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    out = tmp_path_factory.mktemp("scene") / "run"
    res = run_graph(str(_disturbed_scenario(out.parent)), out, seed=0, duration=DURATION_S, echo=False,
                    domain_id=claim.domain_id, stall_timeout=WAIT_S,
                    extra_params={"nmpc.disturbance_observer": True})
    assert res["status"] == "completed", res["message"]
    return Path(res["mcap"])


def _disturbed_scenario(folder: Path) -> Path:
    """SCENARIO with a step disturbance from STEP_T_S on, as a scenario file in ``folder``."""
    from aphi.scenario import scenario_dir

    name = SCENARIO + "_disturbed"
    text = (scenario_dir() / f"{SCENARIO}.yaml").read_text().replace(f"name: {SCENARIO}\n", f"name: {name}\n")
    assert f"name: {name}" in text
    path = folder / f"{name}.yaml"
    path.write_text(text + "      disturbances:\n        kinds: [step]\n"
                    f"        start_s: [{STEP_T_S}]\n        duration_s: [10.0]\n"
                    f"        forces_N: [{', '.join(str(f) for f in STEP_F_N)}]\n")
    return path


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


def test_the_observer_estimate_is_recorded_beside_the_true_disturbance(recording):
    topics = {TOPICS.truth_disturbance: "truth", TOPICS.disturbance_estimate: "estimate"}
    series: dict[str, list] = {"truth": [], "estimate": []}
    for m in _decoded(recording, topics=list(topics)):
        msg = m.ros_msg
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        series[topics[m.channel.topic]].append((t, msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z))
        assert msg.header.frame_id == "world"  # both in F_W (aphi_msgs_doc/topics.yaml)
    for name, rows in series.items():  # 250 Hz streams (best effort): most of the run's periods
        assert len(rows) > 0.5 * 250 * DURATION_S, (name, len(rows))
    truth = {round(r[0], 3): r[1:] for r in series["truth"]}
    assert all(f == (0.0, 0.0, 0.0) for t, f in truth.items() if t < STEP_T_S - 1e-6)
    assert all(f == pytest.approx(STEP_F_N) for t, f in truth.items() if t >= STEP_T_S + 1e-6)
    before = [r[1:] for r in series["estimate"] if SETTLED_S < r[0] < STEP_T_S - 0.01]
    late = [r[1:] for r in series["estimate"] if r[0] > DURATION_S - 0.2]  # >= 5 time constants after the step
    assert before and late
    assert max(abs(x) for f in before for x in f) < 0.1, before  # nothing to estimate yet
    mean = [sum(f[i] for f in late) / len(late) for i in range(3)]  # sensor noise: ~0.02 N per sample
    assert mean == pytest.approx(STEP_F_N, abs=0.05), mean  # the plant is the model's: the true force (seen: 0.03 N off in z while accelerating)
    assert all(f == pytest.approx(STEP_F_N, abs=0.1) for f in late), late
