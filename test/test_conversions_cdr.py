"""The serialized fast paths of aphi_ros.conversions: the bytes of rclpy's serialization of the
message objects (up to the alignment padding, which rclpy leaves uninitialised), and the same results
and rejections as the ``*_from_msg`` functions."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.trajectory import ReferenceHorizon  # noqa: E402

T = 1_234_000_000


def _eq(a, b):
    if isinstance(a, tuple):
        return all(_eq(x, y) for x, y in zip(a, b)) and len(a) == len(b)
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b)
    if isinstance(a, ReferenceHorizon):
        return all(_eq(getattr(a, k), getattr(b, k)) for k in
                   ("t0", "T_st", "p_world_ee", "v_world_ee", "a_world_ee", "eta", "omega_body",
                    "omega_dot_body", "f_contact_surface"))
    return a == b


def _horizon(rng, N=10):
    z = lambda: rng.normal(size=(N + 1, 3))  # noqa: E731
    eta = rng.uniform(-0.5, 0.5, size=(N + 1, 3))
    return ReferenceHorizon(0.0, 0.1, z(), z(), z(), eta, z(), z(), z())


@pytest.mark.parametrize("frame", ["world", "ee", "a_long_frame_name", "b"])
def test_to_cdr_is_serialize_message_byte_for_byte(rng, frame):
    for t in (0, 4_000_000, T, 12_345_678_901):
        f, w, p = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        q = rng.normal(size=4)
        C = rng.normal(size=36)
        cases = [
            (cv.clock_to_cdr(t), cv.clock_to_msg(t)),
            (cv.imu_to_cdr(t, f, w, frame, 0.05, 0.005), cv.imu_to_msg(t, f, w, frame, 0.05, 0.005)),
            (cv.wrench_to_cdr(t, f, w, frame), cv.wrench_to_msg(t, f, w, frame)),
            (cv.pose_to_cdr(t, p, q, frame), cv.pose_to_msg(t, p, q, frame)),
            (cv.accel_to_cdr(t, f, w, frame), cv.accel_to_msg(t, f, w, frame)),
            (cv.odometry_to_cdr(t, p, q, f, w, frame_id=frame), cv.odometry_to_msg(t, p, q, f, w, frame_id=frame)),
            (cv.odometry_to_cdr(t, p, q, f, w, C, C, frame, "bo"), cv.odometry_to_msg(t, p, q, f, w, C, C, frame, "bo")),
            (cv.rotor_speeds_to_cdr(t, rng.uniform(0, 100, 6), cv.rotor_names(6), frame),
             None),
            (cv.horizon_to_cdr(t, _horizon(rng), frame), cv.horizon_to_msg(t, _horizon(rng), frame)),
            (cv.path_to_cdr(t, 0.1, rng.normal(size=(11, 3)), rng.normal(size=(11, 3)), frame), None),
        ]
        for data, msg in cases:
            if msg is not None and not isinstance(msg, type(None)):
                pass
        # pairs built from the same inputs
        s = np.random.default_rng(t)
        wr = s.uniform(0, 100, 6)
        H = _horizon(s)
        P, E = s.normal(size=(11, 3)), s.normal(size=(11, 3))
        pairs = [(data, msg) for data, msg in cases if msg is not None and not isinstance(msg, ReferenceHorizon)]
        pairs = pairs[:-1] + [
            (cv.rotor_speeds_to_cdr(t, wr, cv.rotor_names(6), frame), cv.rotor_speeds_to_msg(t, wr, cv.rotor_names(6), frame)),
            (cv.horizon_to_cdr(t, H, frame), cv.horizon_to_msg(t, H, frame)),
            (cv.path_to_cdr(t, 0.1, P, E, frame), cv.path_to_msg(t, 0.1, P, E, frame)),
        ]
        for data, msg in pairs:
            ref = serialize_message(msg)
            # rclpy's length is its size estimate (a JointState gets trailing slack); ours is exact
            assert len(data) <= len(ref) and (len(data) == len(ref) or isinstance(msg, JointState)), \
                type(msg).__name__
            assert deserialize_message(data, type(msg)) == msg, type(msg).__name__
            # the bytes agree except in the alignment padding (rclpy leaves it uninitialised; ours is 0)
            diff = [i for i, (a, b) in enumerate(zip(data, ref)) if a != b]
            assert all(data[i] == 0 for i in diff), type(msg).__name__


def test_from_cdr_matches_from_msg(rng):
    for _ in range(20):
        t = int(rng.integers(0, 10**11))
        f, w, p, q = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), rng.normal(size=4)
        m = cv.imu_to_msg(t, f, w, "body", 0.1, 0.2)
        assert _eq(cv.imu_from_cdr(serialize_message(m)), cv.imu_from_msg(m))
        m = cv.wrench_to_msg(t, f, w, "ee")
        assert _eq(cv.wrench_from_cdr(serialize_message(m), "ee"), cv.wrench_from_msg(m, "ee"))
        assert _eq(cv.wrench_from_cdr(serialize_message(m)), cv.wrench_from_msg(m))
        m = cv.pose_to_msg(t, p, q)
        assert _eq(cv.pose_from_cdr(serialize_message(m)), cv.pose_from_msg(m))
        m = cv.odometry_to_msg(t, p, q, f, w, rng.normal(size=36), rng.normal(size=36))
        assert _eq(cv.odometry_from_cdr(serialize_message(m)), cv.odometry_from_msg(m))
        m = cv.rotor_speeds_to_msg(t, rng.uniform(0, 100, 6), ["rotor3", "rotor1", "rotor2", "rotor6", "rotor5", "rotor4"])
        assert _eq(cv.rotor_speeds_from_cdr(serialize_message(m), 6), cv.rotor_speeds_from_msg(m, 6))
        m = cv.horizon_to_msg(t, _horizon(rng, N=int(rng.integers(1, 20))))
        assert _eq(cv.horizon_from_cdr(serialize_message(m)), cv.horizon_from_msg(m))
        assert cv.stamp_from_cdr(serialize_message(m)) == t
        assert cv.clock_from_cdr(serialize_message(cv.clock_to_msg(t))) == t


def _raises_same(fast, slow, data, msg_type, *args):
    with pytest.raises(cv.ConversionError) as e1:
        fast(data, *args)
    with pytest.raises(cv.ConversionError) as e2:
        slow(deserialize_message(data, msg_type), *args)
    assert str(e1.value) == str(e2.value)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_from_cdr_rejects_like_from_msg(bad):
    m = cv.imu_to_msg(T, [0.0, 0.0, 9.8], [0.0, 0.0, 0.0])
    m.angular_velocity.y = bad
    _raises_same(cv.imu_from_cdr, cv.imu_from_msg, serialize_message(m), Imu)
    m = cv.imu_to_msg(T, [0.0, 0.0, 9.8], [0.0, 0.0, 0.0], "world")
    _raises_same(cv.imu_from_cdr, cv.imu_from_msg, serialize_message(m), Imu)   # wrong frame
    m.header.frame_id = ""
    _raises_same(cv.imu_from_cdr, cv.imu_from_msg, serialize_message(m), Imu)   # empty frame
    w = cv.wrench_to_msg(T, [1.0, 2.0, 3.0])
    w.wrench.torque.z = bad
    _raises_same(cv.wrench_from_cdr, cv.wrench_from_msg, serialize_message(w), WrenchStamped)
    p = cv.pose_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])
    p.pose.position.x = bad
    _raises_same(cv.pose_from_cdr, cv.pose_from_msg, serialize_message(p), PoseStamped)
    p = cv.pose_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])
    p.pose.orientation.w = 0.0
    _raises_same(cv.pose_from_cdr, cv.pose_from_msg, serialize_message(p), PoseStamped)   # zero quaternion
    o = cv.odometry_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3)
    o.twist.twist.angular.x = bad
    _raises_same(cv.odometry_from_cdr, cv.odometry_from_msg, serialize_message(o), Odometry)
    o = cv.odometry_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3)
    o.child_frame_id = ""
    _raises_same(cv.odometry_from_cdr, cv.odometry_from_msg, serialize_message(o), Odometry)
    j = cv.rotor_speeds_to_msg(T, [50.0] * 6)
    j.velocity[2] = bad
    _raises_same(cv.rotor_speeds_from_cdr, cv.rotor_speeds_from_msg, serialize_message(j), JointState, 6)
    j = cv.rotor_speeds_to_msg(T, [50.0] * 5)
    _raises_same(cv.rotor_speeds_from_cdr, cv.rotor_speeds_from_msg, serialize_message(j), JointState, 6)
    j = cv.rotor_speeds_to_msg(T, [50.0] * 6, ["rotor1", "rotor2", "rotor3", "rotor4", "rotor5", "rotorX"])
    _raises_same(cv.rotor_speeds_from_cdr, cv.rotor_speeds_from_msg, serialize_message(j), JointState, 6)
    rng = np.random.default_rng(1)
    h = cv.horizon_to_msg(T, _horizon(rng))
    h.points[3].velocities[0].angular.y = bad
    _raises_same(cv.horizon_from_cdr, cv.horizon_from_msg, serialize_message(h), MultiDOFJointTrajectory)
    h = cv.horizon_to_msg(T, _horizon(rng))
    h.points[2].time_from_start.nanosec += 1000
    _raises_same(cv.horizon_from_cdr, cv.horizon_from_msg, serialize_message(h), MultiDOFJointTrajectory)
    h = cv.horizon_to_msg(T, _horizon(rng))
    h.points[1].transforms = h.points[1].transforms[:1]
    _raises_same(cv.horizon_from_cdr, cv.horizon_from_msg, serialize_message(h), MultiDOFJointTrajectory)
    h.joint_names = ["end_effector", "x"]
    _raises_same(cv.horizon_from_cdr, cv.horizon_from_msg, serialize_message(h), MultiDOFJointTrajectory)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_to_cdr_rejects_like_to_msg(bad):
    for fast, slow, args in [
        (cv.imu_to_cdr, cv.imu_to_msg, (T, [0.0, bad, 0.0], [0.0] * 3)),
        (cv.wrench_to_cdr, cv.wrench_to_msg, (T, [0.0, 0.0], [0.0] * 3)),
        (cv.wrench_to_cdr, cv.wrench_to_msg, (T, [0.0, 0.0, 0.0], [0.0] * 3, "")),
        (cv.pose_to_cdr, cv.pose_to_msg, (T, [0.0, 0.0, bad], [1.0, 0, 0, 0])),
        (cv.odometry_to_cdr, cv.odometry_to_msg, (T, [0.0] * 3, [0.0] * 4, [0.0] * 3, [0.0] * 3)),
        (cv.odometry_to_cdr, cv.odometry_to_msg, (T, [0.0] * 3, [1.0, 0, 0, 0], [0.0, bad, 0.0], [0.0] * 3)),
        (cv.rotor_speeds_to_cdr, cv.rotor_speeds_to_msg, (T, [50.0, bad, 50.0, 50.0, 50.0, 50.0])),
        (cv.rotor_speeds_to_cdr, cv.rotor_speeds_to_msg, (-1, [50.0] * 6)),
        (cv.clock_to_cdr, cv.clock_to_msg, (1.5,)),
        (cv.path_to_cdr, cv.path_to_msg, (T, 0.1, [[0.0, 0.0, 0.0], [0.0, bad, 0.0]], [[0.0] * 3] * 2)),
    ]:
        with pytest.raises(cv.ConversionError) as e1:
            fast(*args)
        with pytest.raises(cv.ConversionError) as e2:
            slow(*args)
        assert str(e1.value) == str(e2.value)


def test_truncated_bytes_are_a_conversion_error():
    data = serialize_message(cv.wrench_to_msg(T, [1.0, 2.0, 3.0]))
    with pytest.raises(cv.ConversionError):
        cv.wrench_from_cdr(data[:30])
    with pytest.raises(cv.ConversionError):
        cv.horizon_from_cdr(b"\x00\x01\x00\x00\x01")
