"""The fixed-shape paths of the codec (aphi_ros.cdr.Fixed; the horizon, the prediction Path, the
Odometry, the Imu / Wrench / Pose readers in aphi_ros.conversions) against the general record
codec they stand in for: the same bytes as the record encoder, the same values and the same
errors (naming the field) as the record decoder, for buffers of our encoder and of rclpy
(uninitialised padding), and euler_to_quat_rows equal to euler_to_quat bit for bit."""
from __future__ import annotations

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_base.rotation import euler_to_quat, euler_to_quat_rows
from aphi_base.trajectory import ReferenceHorizon
from aphi_ros import cdr
from aphi_ros import conversions as cv

FIELDS = ("p_world_ee", "v_world_ee", "a_world_ee", "eta", "omega_body", "omega_dot_body", "f_contact_surface")


def _outcome(call):
    try:
        got = call()
    except cv.ConversionError as e:
        return "error", str(e)
    if isinstance(got, tuple):
        return tuple(vars(x) if isinstance(x, ReferenceHorizon) else x for x in got)
    return got


def _same(a, b) -> bool:
    """Equal outcomes: errors by text, arrays bit for bit."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return a == b


def _general(monkeypatch, call):
    """``call`` with every fixed-shape reader declining (the record decoder reads everything)."""
    with monkeypatch.context() as m:
        m.setattr(cdr.Fixed, "same_structure", lambda self, data: False)
        return _outcome(call)


def _horizon(rng, n: int) -> ReferenceHorizon:
    arrays = [rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-2, 3) for _ in FIELDS]
    arrays[3][: n // 2] = arrays[3][0]  # repeated attitudes, as a reference has
    return ReferenceHorizon(1.0, float(rng.choice([0.02, 0.1])), *arrays)


def test_horizon_template_writes_the_record_encoders_bytes_and_reads_as_the_record_decoder(monkeypatch):
    rng = np.random.default_rng(1)
    for k in range(30):
        n, frame, t0 = int(rng.integers(2, 14)), ("world", "map")[k % 2], int(rng.integers(0, 10 ** 12))
        ref = _horizon(rng, n)
        data = cv.horizon_to_cdr(t0, ref, frame)
        _, step, arrays = cv._horizon_inputs(ref)
        P, V, A, ETA, W, WD, F = (a.tolist() for a in arrays)
        times = [divmod(i * step, cv.NS_PER_S) for i in range(n)]
        record = cv._horizon_record(cv._head(t0, frame), P, [cv._euler_to_quat_list(e) for e in ETA], F, V, W, A, WD,
                                    times)
        assert data == cv._HORIZON.pack(record)
        rclpy_bytes = serialize_message(deserialize_message(data, MultiDOFJointTrajectory))
        for buf in (data, rclpy_bytes, data):  # (the second read of a shape takes the template)
            for asked in (frame, None, "other"):
                assert _same(_outcome(lambda: cv.horizon_from_cdr(buf, asked)),
                             _general(monkeypatch, lambda: cv.horizon_from_cdr(buf, asked)))


def test_horizon_template_refuses_what_the_record_decoder_refuses(monkeypatch):
    rng = np.random.default_rng(2)
    ref = _horizon(rng, 11)
    data = cv.horizon_to_cdr(4_000_000, ref)
    shape = cv._horizon_shape(11, "world")
    cv.horizon_from_cdr(data)
    assert cv._HORIZON_READS[(len(data), "world")] is shape  # the next buffer of this length: the template
    edits = []
    for k, col in ((0, 0), (3, 5), (7, 12), (10, 18), (5, 21), (2, 8)):  # a NaN in every column group
        edits.append((8 * shape.values[k, col], np.float64(np.nan).tobytes()))
    edits.append((8 * shape.values[4, 3], np.zeros(4).tobytes()))  # a zero quaternion (x, y, z, w)
    edits.append((4 * shape.times[3, 1], np.uint32(7).tobytes()))   # time_from_start not k T_st
    edits.append((4 * shape.times[0, 0], np.int32(-1).tobytes()))
    name = data.index(b"end_effector")
    edits.append((name - 4, b"end_effectoR"))                      # another joint name
    for offset, raw in edits:
        bad = bytearray(data)
        bad[4 + offset:4 + offset + len(raw)] = raw
        bad = bytes(bad)
        fast = _outcome(lambda: cv.horizon_from_cdr(bad))
        assert fast[0] == "error" and _same(fast, _general(monkeypatch, lambda: cv.horizon_from_cdr(bad)))


def test_euler_to_quat_rows_is_euler_to_quat_of_every_row():
    rng = np.random.default_rng(3)
    E = rng.normal(size=(12000, 3)) * rng.choice([0.01, 0.5, 3.0], size=(12000, 1))
    E[::97] = 0.0
    E[1::89] = [np.pi, 0.0, np.pi / 2]  # the branches of matrix_to_quat other than the trace's
    E[2::83] = [0.0, np.pi, 0.0]
    rows = euler_to_quat_rows(E)
    ref = np.array([euler_to_quat(e) for e in E[:3000]])
    assert rows[:3000].tobytes() == ref.tobytes()
    tail = np.array([euler_to_quat(e) for e in E[3000::10]])
    assert rows[3000::10].tobytes() == tail.tobytes()


def test_path_template_writes_the_record_encoders_bytes():
    rng = np.random.default_rng(4)
    for k in range(40):
        K, frame, t0 = int(rng.integers(1, 14)), ("world", "odom")[k % 2], int(rng.integers(0, 10 ** 12))
        P, E = rng.normal(size=(K, 3)) * 10, rng.normal(size=(K, 3))
        step = cv.sec_to_ns(0.02)
        assert cv.path_to_cdr(t0, 0.02, P, E, frame) == cv._PATH.pack(cv._path_record(t0, step, P, E, frame))
    P, E = np.zeros((3, 3)), np.zeros((3, 3))
    P[1, 2] = np.inf
    with pytest.raises(cv.ConversionError, match="pose.position: non-finite"):
        cv.path_to_cdr(0, 0.02, P, E)
    with pytest.raises(cv.ConversionError, match="stamp"):
        cv.path_to_cdr(cv.MAX_NS - 10, 0.02, np.zeros((3, 3)), E)


def _odometry_fields(rng, k):
    q = rng.normal(size=4) if k % 9 else np.zeros(4)
    return (int(rng.integers(0, 10 ** 15)), rng.normal(size=3) * 100, q, rng.normal(size=3),
            rng.normal(size=3), rng.normal(size=36) if k % 2 else None, rng.normal(size=36) if k % 3 else None)


def test_odometry_template_and_reader_as_the_record_codec(monkeypatch):
    rng = np.random.default_rng(5)
    for k in range(60):
        t, p, q, v, w, pc, tc = _odometry_fields(rng, k)
        frames = (("world", "body"), ("map", "base"))[k % 2]
        got = _outcome(lambda: cv.odometry_to_cdr(t, p, q, v, w, pc, tc, *frames))
        if k % 9 == 0:
            assert got == ("error", "odometry.pose.orientation: zero quaternion")
            continue
        qu = cv._unit_quat("q", q)
        R = cv.quat_to_matrix(qu)
        fields = {"header": [*divmod(t, cv.NS_PER_S), frames[0]], "child_frame_id": frames[1],
                  "pose.pose.position": p.tolist(), "pose.pose.orientation": cv._xyzw(cv._unit_quat("q", qu)),
                  "twist.twist.linear": list(R.T @ v), "twist.twist.angular": w.tolist()}
        if pc is not None:
            fields["pose.covariance"] = pc.tolist()
        if tc is not None:
            T = np.eye(6)
            T[:3, :3] = R.T
            fields["twist.covariance"] = (T @ tc.reshape(6, 6) @ T.T).reshape(-1).tolist()
        assert got == cv._ODOM.encode(fields)
        bad = bytearray(got)
        bad[-8 * 36 - 8:-8 * 36] = np.float64(np.nan).tobytes()  # twist.angular.z
        rclpy_bytes = serialize_message(deserialize_message(got, Odometry))
        for buf in (got, rclpy_bytes, bytes(bad)):
            for asked in (frames, ("world", "body"), (None, None)):
                assert _same(_outcome(lambda: cv.odometry_from_cdr(buf, *asked)),
                             _general(monkeypatch, lambda: cv.odometry_from_cdr(buf, *asked)))


def test_imu_wrench_pose_readers_as_the_record_decoders(monkeypatch):
    rng = np.random.default_rng(6)
    imu, ft = cv.ImuCdr(cv.FRAME_BODY, 0.05, 0.002), cv.WrenchCdr(cv.FRAME_EE)
    for k in range(40):
        t, a, b = int(rng.integers(0, 10 ** 15)), rng.normal(size=3), rng.normal(size=3)
        if k % 5 == 0:
            a[k % 3] = (np.nan, np.inf, -np.inf)[k % 3]
        q = rng.normal(size=4) if k % 7 else np.zeros(4)
        msgs = [cv.imu_to_cdr(t, a, b, cv.FRAME_BODY, allow_nonfinite=True),
                cv.wrench_to_cdr(t, a, b, cv.FRAME_EE, allow_nonfinite=True)]
        if k % 5:
            assert imu.cdr(t, a, b) == cv.imu_to_cdr(t, a, b, cv.FRAME_BODY, 0.05, 0.002)
            assert ft.cdr(t, a, b) == msgs[1]
            msgs.append(cv._POSE.pack(cv._head(t, cv.FRAME_WORLD) + a.tolist() + q.tolist()))
        for data in msgs:
            for frame in (cv.FRAME_BODY, cv.FRAME_EE, cv.FRAME_WORLD, None):
                for decode in (cv.imu_from_cdr, cv.wrench_from_cdr, cv.pose_from_cdr):
                    assert _same(_outcome(lambda: decode(data, frame)),
                                 _general(monkeypatch, lambda: decode(data, frame)))


def test_fixed_reads_only_buffers_of_its_structure():
    data = cv.wrench_to_cdr(5, (1.0, 2.0, 3.0), frame_id="ee")
    fixed = cv._reader(cv._WRENCH, "ee", cv._WRENCH_RUNS).fixed
    assert fixed.same_structure(data)
    assert not fixed.same_structure(cv.wrench_to_cdr(5, (1.0, 2.0, 3.0), frame_id="eE"))
    assert not fixed.same_structure(data[:-1]) and not fixed.same_structure(b"\x01" + data[1:])
    odom = cv.odometry_to_cdr(5, np.zeros(3), [1.0, 0, 0, 0], np.zeros(3), np.zeros(3))
    ofixed = cv._odometry_shape("world", "body").reader.fixed
    padded = bytearray(odom)
    padded[22:24] = b"\xab\xcd"  # the padding before child_frame_id: rclpy leaves it uninitialised
    assert ofixed.same_structure(odom) and ofixed.same_structure(bytes(padded))
    assert not ofixed.same_structure(odom.replace(b"body", b"bodY"))
    with pytest.raises(ValueError, match="aligned"):
        fixed.index([(cv._WRENCH.at["wrench.torque"].start,)], 16)  # (at 40 from byte 4)
