"""aphi_ros.conversions: round trips and rejections (NaN, inf, wrong lengths, empty frames)."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.rotation import euler_to_quat  # noqa: E402
from aphi_base.trajectory import ReferenceHorizon  # noqa: E402

BAD = [math.nan, math.inf, -math.inf]
T = 1_234_000_000


def q_rand(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def test_time_round_trip_and_rejections():
    for ns in (0, 1, 999_999_999, 4_000_000, 12_345_678_901):
        assert cv.stamp_to_ns(cv.ns_to_stamp(ns)) == ns
    assert cv.sec_to_ns(0.004) == 4_000_000
    assert cv.clock_from_msg(cv.clock_to_msg(T)) == T
    for bad in (-1, 1.5, True, None):
        with pytest.raises(cv.ConversionError, match="stamp"):
            cv.ns_to_stamp(bad)
    for bad in BAD + [-1.0]:
        with pytest.raises(cv.ConversionError, match="stamp"):
            cv.sec_to_ns(bad)
    with pytest.raises(cv.ConversionError, match="frame_id"):
        cv.header(T, "")


def test_imu_round_trip_and_rejections(rng):
    f, w = rng.normal(size=3), rng.normal(size=3)
    m = cv.imu_to_msg(T, f, w, accel_std=0.05, gyro_std=0.005)
    assert m.orientation_covariance[0] == -1.0
    t, f2, w2 = cv.imu_from_msg(m)
    assert t == T and np.array_equal(f, f2) and np.array_equal(w, w2)
    for bad in BAD:
        with pytest.raises(cv.ConversionError, match="linear_acceleration"):
            cv.imu_to_msg(T, [0.0, bad, 0.0], w)
        m = cv.imu_to_msg(T, f, w)
        m.angular_velocity.y = bad
        with pytest.raises(cv.ConversionError, match="imu.angular_velocity"):
            cv.imu_from_msg(m)
    with pytest.raises(cv.ConversionError, match="linear_acceleration"):
        cv.imu_to_msg(T, [0.0, 1.0], w)
    m = cv.imu_to_msg(T, f, w)
    m.header.frame_id = ""
    with pytest.raises(cv.ConversionError, match="frame_id"):
        cv.imu_from_msg(m)
    m.header.frame_id = "world"
    with pytest.raises(cv.ConversionError, match="expected 'body'"):
        cv.imu_from_msg(m)


def test_pose_round_trip_and_rejections(rng):
    p, q = rng.normal(size=3), q_rand(rng)
    t, p2, q2 = cv.pose_from_msg(cv.pose_to_msg(T, p, q))
    assert t == T and np.allclose(p, p2, atol=0) and np.allclose(q, q2, atol=1e-15)
    with pytest.raises(cv.ConversionError, match="zero quaternion"):
        cv.pose_to_msg(T, p, [0, 0, 0, 0])
    with pytest.raises(cv.ConversionError, match="pose.orientation"):
        cv.pose_to_msg(T, p, [1.0, 0.0, 0.0])
    for bad in BAD:
        with pytest.raises(cv.ConversionError, match="pose.position"):
            cv.pose_to_msg(T, [bad, 0, 0], q)
        m = cv.pose_to_msg(T, p, q)
        m.pose.orientation.z = bad
        with pytest.raises(cv.ConversionError, match="pose.orientation"):
            cv.pose_from_msg(m)
    with pytest.raises(cv.ConversionError, match="frame_id"):
        cv.pose_to_msg(T, p, q, frame_id="")


def test_wrench_round_trip_and_rejections(rng):
    f, tq = rng.normal(size=3), rng.normal(size=3)
    t, f2, tq2 = cv.wrench_from_msg(cv.wrench_to_msg(T, f, tq, "ee"), "ee")
    assert t == T and np.array_equal(f, f2) and np.array_equal(tq, tq2)
    for bad in BAD:
        with pytest.raises(cv.ConversionError, match="wrench.force"):
            cv.wrench_to_msg(T, [0, 0, bad])
        m = cv.wrench_to_msg(T, f, tq)
        m.wrench.torque.x = bad
        with pytest.raises(cv.ConversionError, match="wrench.torque"):
            cv.wrench_from_msg(m)
    with pytest.raises(cv.ConversionError, match="wrench.torque"):
        cv.wrench_to_msg(T, f, [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(cv.ConversionError, match="expected 'surface'"):
        cv.wrench_from_msg(cv.wrench_to_msg(T, f, tq, "ee"), "surface")
    m = cv.wrench_to_msg(T, f, tq)
    m.header.frame_id = ""
    with pytest.raises(cv.ConversionError, match="empty frame_id"):
        cv.wrench_from_msg(m)


def test_odometry_round_trip_twist_in_body_frame(rng):
    p, q, v, w = rng.normal(size=3), q_rand(rng), rng.normal(size=3), rng.normal(size=3)
    A = rng.normal(size=(6, 6))
    pose_cov = A @ A.T
    tw = A.T @ A
    m = cv.odometry_to_msg(T, p, q, v, w, pose_cov.reshape(-1), tw.reshape(-1))
    assert m.header.frame_id == "world" and m.child_frame_id == "body"
    t, p2, q2, v2, w2 = cv.odometry_from_msg(m)
    assert t == T
    assert np.allclose(p, p2, atol=0) and np.allclose(q, q2, atol=1e-15)
    assert np.allclose(v, v2, atol=1e-14) and np.array_equal(w, w2)
    from aphi_base.rotation import quat_to_matrix

    R = quat_to_matrix(q)
    lin = m.twist.twist.linear
    assert np.allclose([lin.x, lin.y, lin.z], R.T @ v, atol=1e-14)  # REP 105: twist in the child frame
    Pc, Tc = cv.odometry_covariances(m)
    assert np.allclose(Pc, pose_cov)
    assert np.allclose(Tc[:3, :3], R.T @ tw[:3, :3] @ R)
    for bad in BAD:
        with pytest.raises(cv.ConversionError, match="odometry.twist.linear"):
            cv.odometry_to_msg(T, p, q, [bad, 0, 0], w)
        with pytest.raises(cv.ConversionError, match="odometry.pose.covariance"):
            cv.odometry_to_msg(T, p, q, v, w, pose_cov=[bad] * 36)
        m = cv.odometry_to_msg(T, p, q, v, w)
        m.pose.pose.position.z = bad
        with pytest.raises(cv.ConversionError, match="odometry.pose.position"):
            cv.odometry_from_msg(m)
    with pytest.raises(cv.ConversionError, match="odometry.pose.covariance"):
        cv.odometry_to_msg(T, p, q, v, w, pose_cov=np.eye(3))
    with pytest.raises(cv.ConversionError, match="child_frame_id"):
        cv.odometry_to_msg(T, p, q, v, w, child_frame_id="")
    m = cv.odometry_to_msg(T, p, q, v, w)
    m.child_frame_id = ""
    with pytest.raises(cv.ConversionError, match="child_frame_id"):
        cv.odometry_from_msg(m)


def test_accel_round_trip_and_rejections(rng):
    a = rng.normal(size=3)
    t, a2, aa = cv.accel_from_msg(cv.accel_to_msg(T, a))
    assert t == T and np.array_equal(a, a2) and not aa.any()
    for bad in BAD:
        with pytest.raises(cv.ConversionError, match="accel.linear"):
            cv.accel_to_msg(T, [bad, 0, 0])
    with pytest.raises(cv.ConversionError, match="accel.linear"):
        cv.accel_to_msg(T, [0.0])


def test_rotor_speeds_round_trip_any_order_and_rejections(rng):
    w = rng.uniform(16, 100, size=6)
    m = cv.rotor_speeds_to_msg(T, w)
    assert list(m.name) == [f"rotor{i}" for i in range(1, 7)] and not m.position and not m.effort
    t, w2 = cv.rotor_speeds_from_msg(m, 6)
    assert t == T and np.array_equal(w, w2)
    m.name = list(reversed(m.name))
    assert np.array_equal(cv.rotor_speeds_from_msg(m, 6)[1], w[::-1])
    for bad in BAD:
        w_bad = w.copy()
        w_bad[2] = bad
        with pytest.raises(cv.ConversionError, match="joint_state.velocity"):
            cv.rotor_speeds_to_msg(T, w_bad)  # a non-finite command is never published
        m = cv.rotor_speeds_to_msg(T, w)
        m.velocity = w_bad.tolist()
        with pytest.raises(cv.ConversionError, match="joint_state.velocity"):
            cv.rotor_speeds_from_msg(m, 6)
    with pytest.raises(cv.ConversionError, match="joint_state.name"):
        cv.rotor_speeds_from_msg(cv.rotor_speeds_to_msg(T, w[:5]), 6)
    m = cv.rotor_speeds_to_msg(T, w)
    m.velocity = w[:5].tolist()
    with pytest.raises(cv.ConversionError, match="joint_state.velocity"):
        cv.rotor_speeds_from_msg(m, 6)
    m = cv.rotor_speeds_to_msg(T, w)
    m.name[0] = "rotor9"
    with pytest.raises(cv.ConversionError, match="missing 'rotor1'"):
        cv.rotor_speeds_from_msg(m, 6)
    with pytest.raises(cv.ConversionError, match="frame_id"):
        cv.rotor_speeds_to_msg(T, w, frame_id="")


def _horizon(rng, N=10, T_st=0.1):
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, N, T_st, t0=1.234, f_ref=(0.0, -4.0, 0.0))
    ref.p_world_ee += rng.normal(size=ref.p_world_ee.shape)
    ref.v_world_ee[:] = rng.normal(size=ref.v_world_ee.shape)
    ref.a_world_ee[:] = rng.normal(size=ref.a_world_ee.shape)
    ref.eta[:, 2] = rng.uniform(-3, 3, size=N + 1)
    ref.f_contact_surface[5:, 1] = -2.0
    return ref


def test_horizon_round_trip_and_rejections(rng):
    ref = _horizon(rng)
    m = cv.horizon_to_msg(T, ref)
    assert list(m.joint_names) == ["end_effector", "contact_force"] and len(m.points) == 11
    assert m.points[3].time_from_start.nanosec == 300_000_000
    t, r2 = cv.horizon_from_msg(m)
    assert t == T and r2.N == 10 and abs(r2.T_st - 0.1) < 1e-12 and abs(r2.t0 - 1.234) < 1e-12
    for a, b in ((ref.p_world_ee, r2.p_world_ee), (ref.v_world_ee, r2.v_world_ee), (ref.a_world_ee, r2.a_world_ee),
                 (ref.f_contact_surface, r2.f_contact_surface), (ref.omega_body, r2.omega_body)):
        assert np.array_equal(a, b)
    assert np.allclose(ref.eta, r2.eta, atol=1e-12)
    for bad in BAD:
        r = _horizon(rng)
        r.f_contact_surface[4, 1] = bad
        with pytest.raises(cv.ConversionError, match="horizon"):
            cv.horizon_to_msg(T, r)
        m = cv.horizon_to_msg(T, _horizon(rng))
        m.points[7].velocities[0].linear.y = bad
        with pytest.raises(cv.ConversionError, match=r"points\[7\].velocities\[0\].linear"):
            cv.horizon_from_msg(m)
        m = cv.horizon_to_msg(T, _horizon(rng))
        m.points[2].transforms[1].translation.x = bad
        with pytest.raises(cv.ConversionError, match=r"points\[2\].transforms\[1\]"):
            cv.horizon_from_msg(m)
    m = cv.horizon_to_msg(T, _horizon(rng))
    m.points[4].transforms = m.points[4].transforms[:1]
    with pytest.raises(cv.ConversionError, match=r"points\[4\]"):
        cv.horizon_from_msg(m)
    m = cv.horizon_to_msg(T, _horizon(rng))
    m.points = m.points[:1]
    with pytest.raises(cv.ConversionError, match="at least 2"):
        cv.horizon_from_msg(m)
    m = cv.horizon_to_msg(T, _horizon(rng))
    m.points[3].time_from_start.nanosec = 350_000_000
    with pytest.raises(cv.ConversionError, match="time_from_start"):
        cv.horizon_from_msg(m)
    m = cv.horizon_to_msg(T, _horizon(rng))
    m.joint_names = ["end_effector"]
    with pytest.raises(cv.ConversionError, match="joint_names"):
        cv.horizon_from_msg(m)
    m.header.frame_id = ""
    with pytest.raises(cv.ConversionError, match="empty frame_id"):
        cv.horizon_from_msg(m)


def test_path_round_trip_and_rejections(rng):
    P = rng.normal(size=(11, 3))
    E = np.zeros((11, 3))
    E[:, 2] = rng.uniform(-1, 1, size=11)
    m = cv.path_to_msg(T, 0.1, P, E)
    stamps, P2, Q2 = cv.path_from_msg(m)
    assert list(stamps) == [T + k * 100_000_000 for k in range(11)]
    assert np.array_equal(P, P2)
    assert np.allclose([euler_to_quat(e) for e in E], Q2, atol=1e-12)
    with pytest.raises(cv.ConversionError, match="path.poses"):
        cv.path_to_msg(T, 0.1, P[:, :2], E[:, :2])
    with pytest.raises(cv.ConversionError, match="path.poses"):
        cv.path_to_msg(T, 0.1, np.zeros((0, 3)), np.zeros((0, 3)))
    P[3, 1] = math.nan
    with pytest.raises(cv.ConversionError, match="pose.position"):
        cv.path_to_msg(T, 0.1, P, E)
    m.poses = []
    with pytest.raises(cv.ConversionError, match="empty path"):
        cv.path_from_msg(m)


def test_diagnostics_round_trip_and_rejections():
    m = cv.diagnostics_to_msg(T, [("nmpc: hybrid", "OK", "ok", {"t_solve_ms": 0.5, "kappa": 1}),
                                  ("rotorcraft: esc", "ERROR", "input watchdog", {})])
    d = cv.diagnostics_from_msg(m)
    assert d["nmpc: hybrid"] == ("OK", "ok", {"t_solve_ms": "0.5", "kappa": "1"})
    assert d["rotorcraft: esc"][0] == "ERROR"
    with pytest.raises(cv.ConversionError, match="level"):
        cv.diagnostics_to_msg(T, [("x", "FATAL", "", {})])
    with pytest.raises(cv.ConversionError, match="name"):
        cv.diagnostics_to_msg(T, [("", "OK", "", {})])
