"""aphi_ros.conversions, one codec per message type: for each type the bytes are
``serialize_message`` of the message the contract describes (built here field by field with the
rclpy classes, independently of the codec), both ways, through bytes and through message objects;
and every malformed input is a ConversionError naming its field."""
from __future__ import annotations

import math

import numpy as np
import pytest

import rclpy  # noqa: E402,F401  (the venv has it: a missing rclpy is a failure, not a skip)

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import (AccelStamped, Point, Pose, PoseStamped, Quaternion, Transform,  # noqa: E402
                               Twist, Vector3, WrenchStamped)
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint  # noqa: E402

from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.rotation import euler_to_quat, quat_to_matrix  # noqa: E402
from aphi_base.trajectory import ReferenceHorizon  # noqa: E402

T = 1_234_000_000
BAD = [math.nan, math.inf, -math.inf]


# --------------------------------------------------------------------------- the contract, as rclpy objects


def _hdr(t_ns, frame):
    return Header(stamp=Time(sec=t_ns // cv.NS_PER_S, nanosec=t_ns % cv.NS_PER_S), frame_id=frame)


def _v3(a):
    return Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def _q(q_wxyz):
    return Quaternion(w=float(q_wxyz[0]), x=float(q_wxyz[1]), y=float(q_wxyz[2]), z=float(q_wxyz[3]))


def _unit(q):
    q = np.asarray(q, float)
    return q / np.linalg.norm(q)


def _diag(v):
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def same_bytes(data: bytes, msg) -> None:
    """``data`` is serialize_message(msg): equal bytes but in the alignment padding (rclpy leaves
    it uninitialised; the codec writes 0) and rclpy's trailing slack (its size estimate)."""
    ref = serialize_message(msg)
    assert len(data) <= len(ref) and (len(data) == len(ref) or isinstance(msg, JointState)), type(msg).__name__
    assert all(a == b or a == 0 for a, b in zip(data, ref)), type(msg).__name__
    assert deserialize_message(data, type(msg)) == msg


def equal(got, expected) -> None:
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        if isinstance(e, ReferenceHorizon):
            for k, v in vars(e).items():
                np.testing.assert_allclose(getattr(g, k), v, rtol=0, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_allclose(g, e, rtol=0, atol=1e-15)


def both_ways(data: bytes, msg, to_msg, decode, from_msg, expected) -> None:
    """Encoder bytes = the oracle's; to_msg = the oracle; decoding the oracle's bytes and the
    oracle object gives ``expected``."""
    same_bytes(data, msg)
    assert to_msg == msg
    equal(decode(serialize_message(msg)), expected)
    equal(from_msg(msg), expected)


# --------------------------------------------------------------------------- per type


def test_time_and_clock():
    for ns in (0, 1, 999_999_999, 4_000_000, 12_345_678_901):
        assert cv.stamp_to_ns(cv.ns_to_stamp(ns)) == ns
        both_ways(cv.clock_to_cdr(ns), Clock(clock=Time(sec=ns // cv.NS_PER_S, nanosec=ns % cv.NS_PER_S)),
                  cv.clock_to_msg(ns), lambda d: (cv.clock_from_cdr(d),), lambda m: (cv.clock_from_msg(m),), (ns,))
        assert cv.stamp_from_cdr(serialize_message(_hdr(ns, "world"))) == ns
    assert cv.sec_to_ns(0.004) == 4_000_000
    assert cv.header(T, "ee") == _hdr(T, "ee")


def test_imu(rng):
    f, w = rng.normal(size=3), rng.normal(size=3)
    msg = Imu(header=_hdr(T, "body"), linear_acceleration=_v3(f), angular_velocity=_v3(w),
              orientation_covariance=[-1.0] + [0.0] * 8, linear_acceleration_covariance=_diag(0.05 ** 2),
              angular_velocity_covariance=_diag(0.005 ** 2))
    both_ways(cv.imu_to_cdr(T, f, w, "body", 0.05, 0.005), msg, cv.imu_to_msg(T, f, w, "body", 0.05, 0.005),
              cv.imu_from_cdr, cv.imu_from_msg, (T, f, w))


def test_pose(rng):
    p, q = rng.normal(size=3), rng.normal(size=4) * 3.0
    msg = PoseStamped(header=_hdr(T, "world"), pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=_q(_unit(q))))
    both_ways(cv.pose_to_cdr(T, p, q), msg, cv.pose_to_msg(T, p, q), cv.pose_from_cdr, cv.pose_from_msg,
              (T, p, _unit(q)))


@pytest.mark.parametrize("frame", ["ee", "surface", "a_long_frame_name", "b"])
def test_wrench_and_accel(rng, frame):
    f, tq = rng.normal(size=3), rng.normal(size=3)
    msg = WrenchStamped(header=_hdr(T, frame))
    msg.wrench.force, msg.wrench.torque = _v3(f), _v3(tq)
    both_ways(cv.wrench_to_cdr(T, f, tq, frame), msg, cv.wrench_to_msg(T, f, tq, frame),
              lambda d: cv.wrench_from_cdr(d, frame), lambda m: cv.wrench_from_msg(m, frame), (T, f, tq))
    msg = AccelStamped(header=_hdr(T, frame))
    msg.accel.linear, msg.accel.angular = _v3(f), _v3(tq)
    both_ways(cv.accel_to_cdr(T, f, tq, frame), msg, cv.accel_to_msg(T, f, tq, frame),
              lambda d: cv.accel_from_cdr(d, frame), lambda m: cv.accel_from_msg(m, frame), (T, f, tq))


def test_odometry_twist_in_body_frame(rng):
    p, q, v, w = rng.normal(size=3), _unit(rng.normal(size=4)), rng.normal(size=3), rng.normal(size=3)
    A = rng.normal(size=(6, 6))
    pose_cov, tw = A @ A.T, A.T @ A
    R = quat_to_matrix(q)
    Tm = np.eye(6)
    Tm[:3, :3] = R.T
    msg = Odometry(header=_hdr(T, "world"), child_frame_id="body")
    msg.pose.pose = Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=_q(q))
    msg.twist.twist = Twist(linear=_v3(R.T @ v), angular=_v3(w))  # REP 105: twist in the child frame
    msg.pose.covariance, msg.twist.covariance = pose_cov.reshape(-1), (Tm @ tw @ Tm.T).reshape(-1)
    data = cv.odometry_to_cdr(T, p, q, v, w, pose_cov.reshape(-1), tw.reshape(-1))
    got = deserialize_message(data, Odometry)
    for a, b in ((got.pose.pose.orientation, msg.pose.pose.orientation), (got.twist.twist.linear, msg.twist.twist.linear)):
        assert np.allclose([getattr(a, c) for c in "xyz"], [getattr(b, c) for c in "xyz"], rtol=0, atol=1e-15)
    msg.pose.pose.orientation, msg.twist.twist.linear = got.pose.pose.orientation, got.twist.twist.linear
    np.testing.assert_allclose(got.twist.covariance, msg.twist.covariance, rtol=1e-14, atol=1e-14)
    msg.twist.covariance = got.twist.covariance
    v_back = R @ np.array([msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z])
    both_ways(data, msg, cv.odometry_to_msg(T, p, q, v, w, pose_cov.reshape(-1), tw.reshape(-1)),
              cv.odometry_from_cdr, cv.odometry_from_msg, (T, p, _unit(q), v_back, w))
    Pc, Tc = cv.odometry_covariances(msg)
    assert np.array_equal(Pc, pose_cov) and np.array_equal(Tc.reshape(-1), msg.twist.covariance)
    assert np.allclose(v_back, v, rtol=0, atol=1e-14)


def test_rotor_speeds_any_order(rng):
    w = rng.uniform(16, 100, size=6)
    msg = JointState(header=_hdr(T, "body"), name=cv.rotor_names(6), velocity=w.tolist())
    both_ways(cv.rotor_speeds_to_cdr(T, w), msg, cv.rotor_speeds_to_msg(T, w),
              lambda d: cv.rotor_speeds_from_cdr(d, 6), lambda m: cv.rotor_speeds_from_msg(m, 6), (T, w))
    msg.name, msg.velocity = list(reversed(msg.name)), list(reversed(msg.velocity))
    equal(cv.rotor_speeds_from_msg(msg, 6), (T, w))
    msg.position, msg.effort = [1.0], [math.nan, 2.0]  # documented empty, not read
    equal(cv.rotor_speeds_from_cdr(serialize_message(msg), 6), (T, w))


def _horizon(rng, N=10, T_st=0.1):
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, N, T_st, t0=1.234, f_ref=(0.0, -4.0, 0.0))
    for name in ("p_world_ee", "v_world_ee", "a_world_ee", "omega_body", "omega_dot_body"):
        getattr(ref, name)[:] += rng.normal(size=ref.p_world_ee.shape)
    ref.eta[:, 2] = rng.uniform(-3, 3, size=N + 1)
    ref.f_contact_surface[5:, 1] = -2.0
    return ref


def horizon_msg(t0, ref, frame="world"):
    """The horizon as the contract describes it (module docstring of conversions)."""
    msg = MultiDOFJointTrajectory(header=_hdr(t0, frame), joint_names=["end_effector", "contact_force"])
    step = round(ref.T_st * 1e9)
    for k in range(ref.N + 1):
        ee = Transform(translation=_v3(ref.p_world_ee[k]), rotation=_q(euler_to_quat(ref.eta[k])))
        force = Transform(translation=_v3(ref.f_contact_surface[k]))
        msg.points.append(MultiDOFJointTrajectoryPoint(
            transforms=[ee, force], time_from_start=Duration(sec=k * step // cv.NS_PER_S, nanosec=k * step % cv.NS_PER_S),
            velocities=[Twist(linear=_v3(ref.v_world_ee[k]), angular=_v3(ref.omega_body[k])), Twist()],
            accelerations=[Twist(linear=_v3(ref.a_world_ee[k]), angular=_v3(ref.omega_dot_body[k])), Twist()]))
    return msg


def test_horizon(rng):
    ref = _horizon(rng)
    ref.t0 = T * 1e-9
    msg = horizon_msg(T, ref)
    both_ways(cv.horizon_to_cdr(T, ref), msg, cv.horizon_to_msg(T, ref), cv.horizon_from_cdr, cv.horizon_from_msg,
              (T, ref))
    first = cv.horizon_first_point_from_cdr(serialize_message(msg))
    equal(first, (ref.p_world_ee[0], ref.v_world_ee[0], ref.eta[0], ref.f_contact_surface[0]))


def test_path(rng):
    P, E = rng.normal(size=(11, 3)), rng.uniform(-1, 1, size=(11, 3))
    msg = Path(header=_hdr(T, "world"), poses=[
        PoseStamped(header=_hdr(T + k * 100_000_000, "world"),
                    pose=Pose(position=Point(x=P[k, 0], y=P[k, 1], z=P[k, 2]), orientation=_q(euler_to_quat(E[k]))))
        for k in range(11)])
    stamps = np.array([T + k * 100_000_000 for k in range(11)])
    both_ways(cv.path_to_cdr(T, 0.1, P, E), msg, cv.path_to_msg(T, 0.1, P, E), cv.path_from_cdr, cv.path_from_msg,
              (stamps, P, np.array([euler_to_quat(e) for e in E])))


def test_diagnostics():
    statuses = [("nmpc: hybrid", "OK", "ok", {"t_solve_ms": 0.5, "kappa": 1}), ("rotorcraft: esc", "ERROR", "wd", {})]
    msg = DiagnosticArray(header=_hdr(T, ""), status=[
        DiagnosticStatus(level=b"\x00", name="nmpc: hybrid", message="ok", hardware_id="aphi",
                         values=[KeyValue(key="t_solve_ms", value="0.5"), KeyValue(key="kappa", value="1")]),
        DiagnosticStatus(level=b"\x02", name="rotorcraft: esc", message="wd", hardware_id="aphi")])
    assert cv.diagnostics_to_msg(T, statuses) == msg
    assert cv.diagnostics_from_msg(msg) == {"nmpc: hybrid": ("OK", "ok", {"t_solve_ms": "0.5", "kappa": "1"}),
                                            "rotorcraft: esc": ("ERROR", "wd", {})}


# --------------------------------------------------------------------------- every malformed case names its field


def wire(make, edit) -> bytes:
    """The bytes of the message ``make()`` after ``edit(msg)``."""
    msg = make()
    edit(msg)
    return serialize_message(msg)


IMU = lambda: cv.imu_to_msg(T, [0.0, 0.0, 9.8], [0.0, 0.0, 0.0])  # noqa: E731
WRENCH = lambda: cv.wrench_to_msg(T, [1.0, 2.0, 3.0])  # noqa: E731
POSE = lambda: cv.pose_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0])  # noqa: E731
ODOM = lambda: cv.odometry_to_msg(T, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3)  # noqa: E731
JOINTS = lambda: cv.rotor_speeds_to_msg(T, [50.0] * 6)  # noqa: E731
HORIZON = lambda: cv.horizon_to_msg(T, ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, 10, 0.1))  # noqa: E731
PATH = lambda: cv.path_to_msg(T, 0.1, np.zeros((3, 3)), np.zeros((3, 3)))  # noqa: E731


def _ref(**changes):
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, 3, 0.1)
    for k, v in changes.items():
        setattr(ref, k, v)
    return ref


NONFINITE = [  # (call with the bad value b, the field its ConversionError must name)
    (lambda b: cv.imu_to_cdr(T, [0.0, b, 0.0], [0.0] * 3), "linear_acceleration"),
    (lambda b: cv.imu_to_cdr(T, [0.0] * 3, [b, 0.0, 0.0]), "angular_velocity"),
    (lambda b: cv.imu_to_cdr(T, [0.0] * 3, [0.0] * 3, accel_std=b), "accel_std"),
    (lambda b: cv.wrench_to_cdr(T, [0.0, 0.0, b]), "wrench.force"),
    (lambda b: cv.wrench_to_cdr(T, [0.0] * 3, [b] * 3), "wrench.torque"),
    (lambda b: cv.accel_to_cdr(T, [b, 0.0, 0.0]), "accel.linear"),
    (lambda b: cv.pose_to_cdr(T, [b, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]), "pose.position"),
    (lambda b: cv.pose_to_cdr(T, [0.0] * 3, [1.0, b, 0.0, 0.0]), "pose.orientation"),
    (lambda b: cv.odometry_to_cdr(T, [0.0] * 3, [1.0, 0, 0, 0], [b, 0.0, 0.0], [0.0] * 3), "odometry.twist.linear"),
    (lambda b: cv.odometry_to_cdr(T, [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, twist_cov_world=[b] * 36),
     "odometry.twist.covariance"),
    (lambda b: cv.rotor_speeds_to_cdr(T, [50.0, b, 50.0, 50.0, 50.0, 50.0]), "joint_state.velocity"),
    (lambda b: cv.horizon_to_cdr(T, _ref(f_contact_surface=np.full((4, 3), b))), "horizon"),
    (lambda b: cv.path_to_cdr(T, 0.1, [[0.0] * 3, [0.0, b, 0.0]], [[0.0] * 3] * 2), "pose.position"),
    (lambda b: cv.path_to_cdr(T, 0.1, [[0.0] * 3], [[0.0, 0.0, b]]), "pose.orientation"),
    (lambda b: cv.sec_to_ns(b), "stamp"),
    (lambda b: cv.imu_from_cdr(wire(IMU, lambda m: setattr(m.angular_velocity, "y", b))), "imu.angular_velocity"),
    (lambda b: cv.wrench_from_cdr(wire(WRENCH, lambda m: setattr(m.wrench.torque, "x", b))), "wrench.torque"),
    (lambda b: cv.pose_from_cdr(wire(POSE, lambda m: setattr(m.pose.orientation, "z", b))), "pose.orientation"),
    (lambda b: cv.odometry_from_cdr(wire(ODOM, lambda m: setattr(m.pose.pose.position, "z", b))),
     "odometry.pose.position"),
    (lambda b: cv.odometry_from_cdr(wire(ODOM, lambda m: setattr(m.twist.twist.angular, "x", b))),
     "odometry.twist.angular"),
    (lambda b: cv.rotor_speeds_from_cdr(wire(JOINTS, lambda m: m.velocity.__setitem__(2, b)), 6), "joint_state.velocity"),
    (lambda b: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m.points[7].velocities[0].linear, "y", b))),
     r"points\[7\].velocities\[0\].linear"),
    (lambda b: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m.points[2].transforms[1].translation, "x", b))),
     r"points\[2\].transforms\[1\]"),
    (lambda b: cv.path_from_cdr(wire(PATH, lambda m: setattr(m.poses[1].pose.position, "y", b))), "pose.position"),
]


@pytest.mark.parametrize("bad", BAD)
@pytest.mark.parametrize("call, field", NONFINITE, ids=[f for _, f in NONFINITE])
def test_nonfinite_is_refused_naming_the_field(call, field, bad):
    with pytest.raises(cv.ConversionError, match=field):
        call(bad)


def _drop_transform(m):
    m.points[4].transforms = m.points[4].transforms[:1]


MALFORMED = [  # (call, what its ConversionError must say)
    (lambda: cv.ns_to_stamp(-1), "stamp"), (lambda: cv.ns_to_stamp(1.5), "stamp"),
    (lambda: cv.ns_to_stamp(True), "stamp"), (lambda: cv.clock_to_cdr(2 ** 31 * cv.NS_PER_S), "stamp"),
    (lambda: cv.sec_to_ns(-1.0), "stamp"), (lambda: cv.header(T, ""), "frame_id"),
    (lambda: cv.imu_to_cdr(T, [0.0, 1.0], [0.0] * 3), "linear_acceleration"),
    (lambda: cv.imu_from_cdr(wire(IMU, lambda m: setattr(m.header, "frame_id", ""))), "imu.header.frame_id: empty"),
    (lambda: cv.imu_from_cdr(wire(IMU, lambda m: setattr(m.header, "frame_id", "world"))), "expected 'body'"),
    (lambda: cv.pose_to_cdr(T, [0.0] * 3, [0, 0, 0, 0]), "pose.orientation: zero quaternion"),
    (lambda: cv.pose_to_cdr(T, [0.0] * 3, [1.0, 0.0, 0.0]), "pose.orientation"),
    (lambda: cv.pose_to_cdr(T, [0.0] * 3, [1.0, 0, 0, 0], frame_id=""), "frame_id"),
    (lambda: cv.pose_from_cdr(wire(POSE, lambda m: setattr(m.pose.orientation, "w", 0.0))), "zero quaternion"),
    (lambda: cv.wrench_to_cdr(T, [0.0] * 3, [1.0, 2.0, 3.0, 4.0]), "wrench.torque"),
    (lambda: cv.wrench_from_cdr(cv.wrench_to_cdr(T, [0.0] * 3, frame_id="ee"), "surface"), "expected 'surface'"),
    (lambda: cv.wrench_from_cdr(wire(WRENCH, lambda m: setattr(m.header, "frame_id", ""))), "empty frame_id"),
    (lambda: cv.accel_to_cdr(T, [0.0]), "accel.linear"),
    (lambda: cv.odometry_to_cdr(T, [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, np.eye(3)), "pose.covariance"),
    (lambda: cv.odometry_to_cdr(T, [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, child_frame_id=""), "child_frame_id"),
    (lambda: cv.odometry_from_cdr(wire(ODOM, lambda m: setattr(m, "child_frame_id", ""))), "child_frame_id"),
    (lambda: cv.odometry_from_cdr(wire(ODOM, lambda m: setattr(m, "child_frame_id", "ee"))), "expected 'body'"),
    (lambda: cv.rotor_speeds_from_cdr(cv.rotor_speeds_to_cdr(T, [50.0] * 5), 6), "joint_state.name: expected 6"),
    (lambda: cv.rotor_speeds_from_cdr(wire(JOINTS, lambda m: setattr(m, "velocity", [50.0] * 5)), 6),
     "joint_state.velocity"),
    (lambda: cv.rotor_speeds_from_cdr(wire(JOINTS, lambda m: m.name.__setitem__(0, "rotor9")), 6), "missing 'rotor1'"),
    (lambda: cv.rotor_speeds_to_cdr(T, [50.0] * 6, frame_id=""), "frame_id"),
    (lambda: cv.rotor_speeds_to_cdr(T, [50.0] * 2, ["rotor1", "rotor1"]), "joint_state.name"),
    (lambda: cv.horizon_to_cdr(T, _ref(T_st=0.0)), "horizon.T_st"),
    (lambda: cv.horizon_to_cdr(T, _ref(v_world_ee=np.zeros((3, 3)))), "horizon"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, _drop_transform)), r"points\[4\]"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m, "points", m.points[:1]))), "at least 2"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m.points[3].time_from_start, "nanosec", 350_000_000))),
     "time_from_start"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m, "joint_names", ["end_effector"]))), "joint_names"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m.header, "frame_id", ""))), "empty frame_id"),
    (lambda: cv.horizon_from_cdr(wire(HORIZON, lambda m: setattr(m.points[1].transforms[0], "rotation", Quaternion(w=0.0)))),
     r"points\[1\].transforms\[0\].rotation: zero quaternion"),
    (lambda: cv.path_to_cdr(T, 0.1, np.zeros((2, 2)), np.zeros((2, 2))), "path.poses"),
    (lambda: cv.path_to_cdr(T, 0.1, np.zeros((0, 3)), np.zeros((0, 3))), "path.poses"),
    (lambda: cv.path_from_cdr(wire(PATH, lambda m: setattr(m, "poses", []))), "empty path"),
    (lambda: cv.path_from_cdr(wire(PATH, lambda m: setattr(m.poses[2].header, "frame_id", "map"))),
     "pose.header.frame_id"),
    (lambda: cv.diagnostics_to_msg(T, [("x", "FATAL", "", {})]), "level"),
    (lambda: cv.diagnostics_to_msg(T, [("", "OK", "", {})]), "name"),
    (lambda: cv.wrench_from_cdr(serialize_message(WRENCH())[:30]), "WrenchStamped: malformed"),
    (lambda: cv.horizon_from_cdr(b"\x00\x01\x00\x00\x01"), "MultiDOFJointTrajectory: malformed"),
    (lambda: cv.stamp_from_cdr(b"\x00\x01\x00\x00"), "header.stamp: malformed"),
]


@pytest.mark.parametrize("call, text", MALFORMED, ids=[t for _, t in MALFORMED])
def test_malformed_is_refused_naming_the_field(call, text):
    with pytest.raises(cv.ConversionError, match=text):
        call()
