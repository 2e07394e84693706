"""Derive /tf, /tf_static and the scene markers from the graph's messages into an MCAP file.

Fed by the recorder with the serialized messages it takes (``hook(topic)`` gives the function
for a topic, or None): the ground-truth and estimated odometry become /tf entries (their
stamps), the measured contact wrench, the desired trajectory's force reference and the NMPC's
prediction are kept, and every ``marker_period_ns`` of /clock the MarkerArray is written
(aphi/tools/scene.py has the frames).  TFMessage is written with its own CDR writer (tf2_msgs is
not on the package index; its definition is shipped), MarkerArray with mcap_ros2's encoder.
"""
from __future__ import annotations

import struct

from aphi_msgs_doc.contract import CONTRACT, TOPICS
from aphi.tools import rosbag2_meta, scene
from aphi.tools.stamps import header_stamp_ns

_U32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")
_VEC3 = struct.Struct("<3d")


def _skip_string(data: bytes, off: int) -> int:
    """Offset after a CDR string starting at ``off`` (aligned to 4 relative to byte 4)."""
    off += (-(off - 4)) % 4
    (n,) = _U32.unpack_from(data, off)
    return off + 4 + n


def _align8(off: int) -> int:
    return off + (-(off - 4)) % 8


def odometry_pose(data: bytes) -> tuple[tuple, tuple]:
    """(p_world_body xyz, q_world_body wxyz) of serialized nav_msgs/Odometry (little endian)."""
    off = _skip_string(data, 12)          # header.stamp (8 bytes) then header.frame_id
    off = _align8(_skip_string(data, off))  # child_frame_id
    px, py, pz, qx, qy, qz, qw = _POSE.unpack_from(data, off)
    return (px, py, pz), (qw, qx, qy, qz)


def wrench_force(data: bytes) -> tuple:
    """The force (3,) of serialized geometry_msgs/WrenchStamped (little endian)."""
    return _VEC3.unpack_from(data, _align8(_skip_string(data, 12)))


class SceneWriter:
    """Writes the derived visualization topics of one recording.

    ``derive_tf``: write /tf and /tf_static derived from the odometry; False where the nodes
    broadcast them through tf2_ros (aphi_ros/tf_live.py: the recording then holds theirs, and
    only the markers are derived).  The /tf and /tf_static channels exist either way (a live
    view advertises them before a client connects).  A sink whose ``REPEATS_LATCHED`` is true
    (the live view: a WebSocket server keeps no latched message for a client that connects
    later) gets the derived /tf_static again with every MarkerArray."""

    def __init__(self, mcap_file, robot, world, marker_period_ns: int = 100_000_000,
                 derive_tf: bool = True) -> None:
        from mcap_ros2._dynamic import serialize_dynamic

        self._file, self._robot, self._world = mcap_file, robot, world
        self._period_ns = int(marker_period_ns)
        self._next_marker_ns = 0
        self._tf = self._channel(TOPICS.tf)
        self._static = self._channel(TOPICS.tf_static)
        self._markers = self._channel(TOPICS.markers)
        marker_type = CONTRACT.visualization[TOPICS.markers]["type"]
        self._encode_markers = serialize_dynamic(
            marker_type, mcap_file.definitions[marker_type])[marker_type]
        self._truth = None
        self._force = None
        self._desired = None
        self._prediction = None
        self.count = 0
        self.derive_tf = bool(derive_tf)
        self._static_msg = scene.static_transforms(robot, world) if self.derive_tf else None
        self._repeat_static = bool(getattr(mcap_file, "REPEATS_LATCHED", False))
        if self._static_msg is not None:
            self._write(self._static, self._static_msg, 0)

    def _channel(self, topic: str) -> int:
        spec = CONTRACT.visualization[topic]
        return self._file.channel(topic, spec["type"],
                                  [rosbag2_meta.contract_profile(*CONTRACT.qos(topic))])

    def _write(self, channel: int, transforms: list[dict], t_ns: int) -> None:
        self._file.write(channel, scene.encode_tf_message(transforms), t_ns, t_ns)
        self.count += 1

    def hook(self, topic: str):
        """The function (data, receive_time_ns) that takes ``topic``'s messages, or None."""
        return {TOPICS.truth_odometry: self._on_truth, TOPICS.pom_odometry: self._on_estimate,
                TOPICS.contact_wrench: self._on_wrench, TOPICS.desired: self._on_desired,
                TOPICS.prediction: self._on_prediction, TOPICS.clock: self._on_clock}.get(topic)

    def _on_truth(self, data: bytes, _t: int) -> None:
        self._odometry(data, estimate=False)

    def _on_estimate(self, data: bytes, _t: int) -> None:
        self._odometry(data, estimate=True)

    def _odometry(self, data: bytes, estimate: bool) -> None:
        t_ns = header_stamp_ns(data)
        if t_ns is None or data[1] != 1:
            return
        p, q = odometry_pose(data)
        if not estimate:
            self._truth = (p, q)
        if self.derive_tf:
            self._write(self._tf, [scene.odometry_transform(t_ns, p, q, estimate)], t_ns)

    def _on_wrench(self, data: bytes, _t: int) -> None:
        if data[1] == 1:
            self._force = wrench_force(data)

    def _on_desired(self, data: bytes, _t: int) -> None:
        self._desired = data

    def _on_prediction(self, data: bytes, _t: int) -> None:
        self._prediction = data

    def _on_clock(self, data: bytes, _t: int) -> None:
        t_ns = header_stamp_ns(data)
        if t_ns is None or t_ns < self._next_marker_ns:
            return
        self._next_marker_ns = t_ns + self._period_ns
        p, q = self._truth if self._truth is not None else (None, None)
        msg = scene.markers(self._robot, self._world, t_ns, p_world_body=p, q_world_body=q,
                            f_measured_surface=self._force,
                            f_reference_surface=self._force_reference(),
                            p_world_predicted=self._predicted())
        self._file.write(self._markers, self._encode_markers(msg), t_ns, t_ns)
        self.count += 1
        if self._repeat_static and self._static_msg is not None:
            self._write(self._static, self._static_msg, t_ns)

    def _force_reference(self):
        """f_r (F_S, N) of the latest desired trajectory's first point (joint contact_force), read
        with the codec's horizon reader (aphi_ros/conversions.py: a fraction of deserializing the
        message); None without one or for a horizon the codec refuses."""
        if self._desired is None:
            return None
        from aphi_ros.conversions import ConversionError, horizon_first_point_from_cdr

        try:
            return tuple(float(x) for x in horizon_first_point_from_cdr(self._desired, None)[3])
        except ConversionError:
            return None

    def _predicted(self):
        """The predicted end-effector positions (F_W, m) of the latest NMPC prediction (None
        without one or for a path the codec refuses)."""
        if self._prediction is None:
            return None
        from aphi_ros.conversions import ConversionError, path_from_cdr

        try:
            return [tuple(p) for p in path_from_cdr(self._prediction, None)[1].tolist()]
        except ConversionError:
            return None
