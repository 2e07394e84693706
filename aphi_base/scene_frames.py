"""The frames of a 3D view of the run and their transforms, as message dicts (pure: no rclpy).

Frames (REP-103 axes: x forward, y left, z up; the mapping to REP-105):

==============  ===================================================  =================
frame id        what                                                 REP-105
==============  ===================================================  =================
``world``       F_W, fixed, z up (gravity along -z)                  ``map``
``body``        F_B of the ground truth (the simulator), CoM origin  ``base_link``
``ee``          the tool tip (o_BE in F_B, axes of F_B)              (tool frame)
``ft_sensor``   the F/T sensor (at the tip, axes of F_E)             (sensor frame)
``rotor<i>``    rotor i, z along its thrust axis d_i                 (static link)
``pom/body``    F_B as pom estimates it (a second child of world)    ``base_link`` of
                                                                     the estimate
``pom/ee``      the tip as pom's estimate places it
``surface``     F_S of the wall: origin on the face (0, y_wall, 0),  (fixed)
                axes of F_W (y_S = +y_W points into the wall)
==============  ===================================================  =================

``static_transforms`` is /tf_static, ``odometry_transform`` a /tf entry of a ground-truth or
estimate odometry.  One rule for both places that send them: the recorder and the live view
derive them from the graph's messages (aphi/tools/scene_writer.py), and on a full ROS install
the simulator and pom broadcast them through tf2_ros (aphi_ros/tf_live.py).  A transform is a
geometry_msgs/TransformStamped as a dict in the field layout of the ROS type.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aphi_base.allocation import rotor_positions, thrust_axes
from aphi_base.params import RobotParams, WorldParams
from aphi_base.rotation import matrix_to_quat

WORLD, BODY, EE, FT_SENSOR, SURFACE = "world", "body", "ee", "ft_sensor", "surface"
ESTIMATE_PREFIX = "pom/"
WALL_THICKNESS_M = 0.1


@dataclass(frozen=True)
class Surface:
    """One contact surface: its frame in F_W and the box that draws it (in its own frame)."""

    frame_id: str
    p_world_origin: tuple[float, float, float]
    R_world_surface: np.ndarray
    box_center_surface: tuple[float, float, float]
    box_size: tuple[float, float, float]


def surfaces(world: WorldParams) -> list[Surface]:
    """The surface of the run (world.wall, the one in the MuJoCo scene): frame ``surface`` at its
    point with R_S, the box behind its face (y_S >= 0) of its extent along x_S and z_S."""
    w = world.wall
    return [Surface(SURFACE, tuple(w.point_m), w.R_world_surface, (0.0, 0.5 * WALL_THICKNESS_M, 0.0),
                    (w.extent_m[0], WALL_THICKNESS_M, w.extent_m[1]))]


def stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nanosec": int(t_ns % 1_000_000_000)}


def transform(t_ns: int, parent: str, child: str, p, q_wxyz) -> dict:
    """A geometry_msgs/TransformStamped dict (p in m in the parent frame, q = R_parent_child)."""
    return {"header": {"stamp": stamp(t_ns), "frame_id": parent}, "child_frame_id": child,
            "transform": {"translation": xyz(p), "rotation": quat(q_wxyz)}}


def xyz(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def quat(q_wxyz) -> dict:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]), "w": float(q_wxyz[0])}


def _z_to(axis) -> np.ndarray:
    """Quaternion [w, x, y, z] of a rotation taking e_z to the unit vector ``axis``."""
    z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    return matrix_to_quat(np.column_stack([x, np.cross(z, x), z]))


def static_transforms(robot: RobotParams, world: WorldParams, t_ns: int = 0) -> list[dict]:
    """The fixed transforms: body -> ee -> ft_sensor, body -> rotor<i>, the estimate's
    pom/body -> pom/ee, world -> every surface."""
    one = (1.0, 0.0, 0.0, 0.0)
    o_be = robot.o_body_ee_array
    out = [transform(t_ns, BODY, EE, o_be, one), transform(t_ns, EE, FT_SENSOR, (0, 0, 0), one),
           transform(t_ns, ESTIMATE_PREFIX + BODY, ESTIMATE_PREFIX + EE, o_be, one)]
    for i, (p, d) in enumerate(zip(rotor_positions(robot), thrust_axes(robot)), start=1):
        out.append(transform(t_ns, BODY, f"rotor{i}", p, _z_to(d)))
    for s in surfaces(world):
        out.append(transform(t_ns, WORLD, s.frame_id, s.p_world_origin,
                             matrix_to_quat(s.R_world_surface)))
    return out


def odometry_transform(t_ns: int, p_world_body, q_world_body_wxyz, estimate: bool) -> dict:
    """world -> body (ground truth) or world -> pom/body (the estimate)."""
    child = ESTIMATE_PREFIX + BODY if estimate else BODY
    return transform(t_ns, WORLD, child, p_world_body, q_world_body_wxyz)
