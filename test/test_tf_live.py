"""aphi_ros/tf_live.py: on a full ROS install the simulator and pom broadcast /tf and /tf_static
through tf2_ros, with the content the recorder derives for the same state.

tf2_ros is not on the package index, so it is not in this venv: the tf2_ros path is tested with
a test double, a module named ``tf2_ros`` put in ``sys.modules`` whose TransformBroadcaster and
StaticTransformBroadcaster record what they are sent.  What this shows: the selection (a module
of that name with both broadcasters is used; none, or one without them, is not) and the content
(the TransformStamped messages equal, byte for byte once encoded, what the recorder writes).  What
it cannot show: that the real tf2_ros delivers them (its own tests do)."""
from __future__ import annotations

import sys
import types

import pytest
import rclpy

from aphi.tools.scene import encode_tf_message
from aphi.tools.scene_writer import SceneWriter
from aphi_base import scene_frames
from aphi_msgs_doc.contract import TOPICS
from aphi_ros import conversions as cv
from aphi_ros import tf_live
from test_graph_nodes import _args, _write_params


def _fake_tf2_ros(calls: list) -> types.ModuleType:
    mod = types.ModuleType("tf2_ros")

    class _Broadcaster:
        kind = ""

        def __init__(self, node) -> None:
            calls.append((self.kind, "created", node.get_name()))

        def sendTransform(self, transforms) -> None:  # noqa: N802 - tf2_ros's name
            calls.append((self.kind, "sent", transforms if isinstance(transforms, list) else [transforms]))

    mod.TransformBroadcaster = type("TransformBroadcaster", (_Broadcaster,), {"kind": "tf"})
    mod.StaticTransformBroadcaster = type("StaticTransformBroadcaster", (_Broadcaster,), {"kind": "static"})
    return mod


def _as_dict(msg) -> dict:
    """A TransformStamped back as the scene_frames dict (what encode_tf_message takes)."""
    t, r = msg.transform.translation, msg.transform.rotation
    return {"header": {"stamp": {"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec},
                       "frame_id": msg.header.frame_id}, "child_frame_id": msg.child_frame_id,
            "transform": {"translation": {"x": t.x, "y": t.y, "z": t.z},
                          "rotation": {"x": r.x, "y": r.y, "z": r.z, "w": r.w}}}


class _Sink:
    """The recorder's sink interface, keeping what the SceneWriter writes per topic."""

    def __init__(self) -> None:
        from aphi.tools.recorder import message_definition

        self.topics: list[str] = []
        self.written: dict[str, list[bytes]] = {}
        self.definitions = {"visualization_msgs/msg/MarkerArray":
                            message_definition("visualization_msgs/msg/MarkerArray")}

    def channel(self, topic, type_name, qos_profiles=None) -> int:  # noqa: ARG002
        self.topics.append(topic)
        return len(self.topics) - 1

    def write(self, channel, data, log_time_ns, publish_time_ns=None) -> None:  # noqa: ARG002
        self.written.setdefault(self.topics[channel], []).append(bytes(data))


def test_selection_needs_a_tf2_ros_with_both_broadcasters(monkeypatch):
    monkeypatch.setitem(sys.modules, "tf2_ros", types.ModuleType("tf2_ros"))  # no broadcasters
    assert tf_live.tf2_module() is None
    monkeypatch.setitem(sys.modules, "tf2_ros", None)  # import fails (as in this venv)
    assert tf_live.tf2_module() is None
    fake = _fake_tf2_ros([])
    monkeypatch.setitem(sys.modules, "tf2_ros", fake)
    assert tf_live.tf2_module() is fake


@pytest.fixture
def nodes_with_fake_tf2(tmp_path, monkeypatch):
    from aphi_control.nodes.pom_node import PomNode
    from aphi_sim.nodes.simulator_node import SimulatorNode

    calls: list = []
    monkeypatch.setitem(sys.modules, "tf2_ros", _fake_tf2_ros(calls))
    ctx = rclpy.Context()
    rclpy.init(args=_args(_write_params(tmp_path, {"sim": {"seed": 2}})), context=ctx)
    made = [SimulatorNode(context=ctx), PomNode(context=ctx)]
    yield made[0], made[1], calls
    for n in made:
        n.destroy_node()
    rclpy.shutdown(context=ctx)


def test_nodes_broadcast_what_the_recorder_derives(nodes_with_fake_tf2):
    sim, pom, calls = nodes_with_fake_tf2
    assert sim.tf is not None and pom.tf is not None  # the tf2_ros path was selected
    assert ("tf", "created", "simulator") in calls and ("tf", "created", "pom") in calls
    (static,) = [c[2] for c in calls if c[:2] == ("static", "sent")]  # latched once, by the simulator
    sink = _Sink()
    recorder_scene = SceneWriter(sink, sim.robot, sim.config["world"])  # the venv path, same state
    assert encode_tf_message([_as_dict(m) for m in static]) == sink.written[TOPICS.tf_static][0]
    assert [_as_dict(m) for m in static] == scene_frames.static_transforms(sim.robot, sim.config["world"])

    truth = sim.sim.last_output.truth  # the ground truth the simulator publishes at t_k
    sim.t_ns = 8_000_000
    sim._publish_truth(truth)
    pom.tf.send_odometry(sim.t_ns, truth.p_world_body, truth.q_world_body, estimate=True)
    sent = [c[2][0] for c in calls if c[:2] == ("tf", "sent")]
    assert [m.child_frame_id for m in sent] == ["body", "pom/body"]
    odom = cv.odometry_to_cdr(sim.t_ns, truth.p_world_body, truth.q_world_body, truth.v_world_body,
                              truth.omega_body)
    recorder_scene.hook(TOPICS.truth_odometry)(odom, sim.t_ns)
    recorder_scene.hook(TOPICS.pom_odometry)(odom, sim.t_ns)
    assert [encode_tf_message([_as_dict(m)]) for m in sent] == sink.written[TOPICS.tf]


def test_without_tf2_ros_the_nodes_send_nothing_and_the_recorder_derives(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "tf2_ros", None)
    from aphi_sim.nodes.simulator_node import SimulatorNode

    ctx = rclpy.Context()
    rclpy.init(args=_args(_write_params(tmp_path, {"sim": {"seed": 2}})), context=ctx)
    try:
        sim = SimulatorNode(context=ctx)
        assert sim.tf is None
        sim.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    sink = _Sink()
    SceneWriter(sink, sim.robot, sim.config["world"], derive_tf=False)
    assert {TOPICS.tf, TOPICS.tf_static} <= set(sink.topics) and TOPICS.tf_static not in sink.written
