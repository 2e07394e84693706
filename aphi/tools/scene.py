"""What a 3D view needs to place the robot: transforms and markers, as message dicts.

Frames and transforms: aphi_base/scene_frames.py (pure, shared with the nodes' tf2_ros path),
re-exported here; the frame table (REP-103 axes, the mapping to REP-105) is that module's.

``static_transforms`` go to /tf_static once; ``odometry_transform`` makes a /tf entry of each
ground-truth and estimate odometry; ``markers`` the visualization_msgs/MarkerArray (body hub,
rotors, rod and tip, the surfaces, the measured and the reference contact force as arrows at the
tip, the NMPC's predicted end-effector path).  Messages are plain dicts in the field layout of
the ROS types (for mcap_ros2's encoder); :func:`encode_tf_message` writes a TFMessage's CDR.

No rclpy here.
"""
from __future__ import annotations

import struct

import numpy as np

from aphi_base.params import RobotParams, WorldParams
from aphi_base.rotation import quat_to_matrix
from aphi_base.scene_frames import (BODY, EE, ESTIMATE_PREFIX, FT_SENSOR, SURFACE, WALL_THICKNESS_M,  # noqa: F401
                                    WORLD, Surface, odometry_transform, quat, stamp, static_transforms,
                                    surfaces, transform, xyz)

MARKER_NS = "aphi"
FORCE_SCALE_M_PER_N = 0.05  # arrow length per newton
HUB_RADIUS_M, HUB_HEIGHT_M, ROTOR_RADIUS_M, ROTOR_HEIGHT_M = 0.12, 0.06, 0.12, 0.008
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP = 0, 1, 2, 3, 4  # visualization_msgs/Marker types


def _marker(t_ns: int, frame: str, mid: int, kind: int, rgba, *, p=(0, 0, 0),
            q=(1.0, 0.0, 0.0, 0.0), scale=(1, 1, 1), points=(), locked=False) -> dict:
    return {"header": {"stamp": stamp(t_ns), "frame_id": frame}, "ns": MARKER_NS, "id": mid,
            "type": kind, "action": 0, "pose": {"position": xyz(p), "orientation": quat(q)},
            "scale": xyz(scale),
            "color": {"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3]},
            "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": locked,
            "points": [xyz(x) for x in points]}


def body_markers(robot: RobotParams, world: WorldParams, t_ns: int) -> list[dict]:
    """Hub, rotors, rod and tip (attached to the ground-truth frames) and the surfaces."""
    out = [_marker(t_ns, BODY, 0, CYLINDER, (0.15, 0.15, 0.15, 1.0), locked=True,
                   scale=(2 * HUB_RADIUS_M, 2 * HUB_RADIUS_M, HUB_HEIGHT_M)),
           _marker(t_ns, BODY, 1, LINE_STRIP, (0.15, 0.15, 0.15, 1.0), locked=True,
                   scale=(0.016, 0, 0), points=[(0, 0, 0), robot.o_body_ee_array]),
           _marker(t_ns, EE, 2, SPHERE, (0.9, 0.8, 0.1, 1.0), locked=True,
                   scale=(2 * robot.end_effector.tip_radius_m,) * 3)]
    for i in range(1, robot.rotors.count + 1):
        out.append(_marker(t_ns, f"rotor{i}", 10 + i, CYLINDER, (0.2, 0.4, 0.9, 0.6), locked=True,
                           scale=(2 * ROTOR_RADIUS_M, 2 * ROTOR_RADIUS_M, ROTOR_HEIGHT_M)))
    for k, s in enumerate(surfaces(world)):
        out.append(_marker(t_ns, s.frame_id, 30 + k, CUBE, (0.7, 0.7, 0.65, 0.5),
                           p=s.box_center_surface, scale=s.box_size))
    return out


def force_arrow(t_ns: int, mid: int, p_world_ee, R_world_surface, f_surface, rgba) -> dict:
    """An arrow in F_W from the tip along a force on the robot given in F_S (N)."""
    f_world = np.asarray(R_world_surface, dtype=float) @ np.asarray(f_surface, dtype=float)
    start = np.asarray(p_world_ee, dtype=float)
    return _marker(t_ns, WORLD, mid, ARROW, rgba, scale=(0.02, 0.04, 0.06),
                   points=[start, start + FORCE_SCALE_M_PER_N * f_world])


def markers(robot: RobotParams, world: WorldParams, t_ns: int, *, p_world_body=None,
            q_world_body=None, f_measured_surface=None, f_reference_surface=None,
            p_world_predicted=None) -> dict:
    """The MarkerArray dict: the robot and surfaces, and what is known of the rest."""
    out = body_markers(robot, world, t_ns)
    R_ws = surfaces(world)[0].R_world_surface
    if p_world_body is not None and q_world_body is not None:
        p_ee = np.asarray(p_world_body) + quat_to_matrix(q_world_body) @ robot.o_body_ee_array
        if f_measured_surface is not None:
            out.append(force_arrow(t_ns, 40, p_ee, R_ws, f_measured_surface, (0.9, 0.1, 0.1, 1.0)))
        if f_reference_surface is not None:
            out.append(force_arrow(t_ns, 41, p_ee, R_ws, f_reference_surface, (0.1, 0.8, 0.1, 0.8)))
    if p_world_predicted is not None and len(p_world_predicted) >= 2:
        out.append(_marker(t_ns, WORLD, 50, LINE_STRIP, (0.2, 0.6, 1.0, 1.0), scale=(0.01, 0, 0),
                           points=list(p_world_predicted)))
    return {"markers": out}


# --------------------------------------------------------------------------- CDR of TFMessage

def _cdr_string(buf: bytearray, s: str) -> None:
    raw = s.encode("utf-8") + b"\x00"
    buf += b"\x00" * ((-(len(buf) - 4)) % 4)
    buf += struct.pack("<I", len(raw)) + raw


def encode_tf_message(transforms: list[dict]) -> bytes:
    """tf2_msgs/msg/TFMessage as CDR (little endian, XCDR1, the bytes rmw_fastrtps writes)."""
    buf = bytearray(b"\x00\x01\x00\x00")
    buf += struct.pack("<I", len(transforms))
    for t in transforms:
        buf += b"\x00" * ((-(len(buf) - 4)) % 4)
        st = t["header"]["stamp"]
        buf += struct.pack("<iI", st["sec"], st["nanosec"])
        _cdr_string(buf, t["header"]["frame_id"])
        _cdr_string(buf, t["child_frame_id"])
        buf += b"\x00" * ((-(len(buf) - 4)) % 8)
        tr, r = t["transform"]["translation"], t["transform"]["rotation"]
        buf += struct.pack("<7d", tr["x"], tr["y"], tr["z"], r["x"], r["y"], r["z"], r["w"])
    return bytes(buf)
