"""/tf and /tf_static live through tf2_ros, where tf2_ros is installed (a full ROS 2 install).

The transforms are those of aphi_base/scene_frames.py, the functions the recorder and the live
view derive /tf and /tf_static with (aphi/tools/scene_writer.py), so both paths carry the same
content for the same state.  Who sends what on a full install:

- the simulator: /tf_static with every fixed transform (:func:`static_transforms`: body -> ee ->
  ft_sensor, body -> rotor<i>, world -> surface, and the estimate's pom/body -> pom/ee, the same
  robot geometry), and world -> body from the ground truth of every period;
- pom: world -> pom/body from every estimate it publishes.

The recorder and the live view then record and serve those (they derive only the markers).  In
the venv tf2_ros is not on the package index: :func:`tf2_module` is None, the nodes send nothing
and the recorder and the live view derive /tf and /tf_static themselves.  The choice is
:func:`tf2_module`, in one place: a module named ``tf2_ros`` that provides TransformBroadcaster
and StaticTransformBroadcaster.
"""
from __future__ import annotations

import importlib

from aphi_base import scene_frames

BROADCASTERS = ("TransformBroadcaster", "StaticTransformBroadcaster")


def tf2_module():
    """The tf2_ros module if it is importable and provides both broadcasters, else None."""
    try:
        module = importlib.import_module("tf2_ros")
    except ImportError:
        return None
    return module if all(hasattr(module, name) for name in BROADCASTERS) else None


def transform_stamped(d: dict):
    """A geometry_msgs/msg/TransformStamped from a transform dict of aphi_base/scene_frames.py."""
    from geometry_msgs.msg import TransformStamped

    msg = TransformStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = d["header"]["stamp"]["sec"], d["header"]["stamp"]["nanosec"]
    msg.header.frame_id, msg.child_frame_id = d["header"]["frame_id"], d["child_frame_id"]
    tr, rot = d["transform"]["translation"], d["transform"]["rotation"]
    msg.transform.translation.x, msg.transform.translation.y, msg.transform.translation.z = tr["x"], tr["y"], tr["z"]
    msg.transform.rotation.x, msg.transform.rotation.y = rot["x"], rot["y"]
    msg.transform.rotation.z, msg.transform.rotation.w = rot["z"], rot["w"]
    return msg


class LiveTf:
    """A node's tf2_ros broadcasters (made by :meth:`create`, None without tf2_ros)."""

    def __init__(self, tf2_ros, node) -> None:
        self._dynamic = tf2_ros.TransformBroadcaster(node)
        self._static_broadcaster = None
        self._tf2_ros, self._node = tf2_ros, node
        self.sent = 0
        """Dynamic transforms sent."""

    @classmethod
    def create(cls, node) -> "LiveTf | None":
        tf2_ros = tf2_module()
        return None if tf2_ros is None else cls(tf2_ros, node)

    def send_static(self, transforms: list[dict]) -> None:
        """Latch ``transforms`` on /tf_static (a StaticTransformBroadcaster: transient local)."""
        if self._static_broadcaster is None:
            self._static_broadcaster = self._tf2_ros.StaticTransformBroadcaster(self._node)
        self._static_broadcaster.sendTransform([transform_stamped(d) for d in transforms])

    def send_odometry(self, t_ns: int, p_world_body, q_world_body_wxyz, estimate: bool) -> None:
        """world -> body (ground truth) or world -> pom/body (``estimate``) at ``t_ns``."""
        self._dynamic.sendTransform(transform_stamped(
            scene_frames.odometry_transform(t_ns, p_world_body, q_world_body_wxyz, estimate)))
        self.sent += 1
