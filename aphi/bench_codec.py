"""``python -m aphi.bench_codec``: what the message codecs of the hot topics cost, per message.

For each topic of the contract (aphi_msgs_doc/topics.yaml) it measures, on one representative
sample, encode (arrays -> serialized bytes) and decode (bytes -> validated arrays) along two paths:

- ``cdr``: :mod:`aphi_ros.conversions` (``*_to_cdr`` / ``*_from_cdr``; for diagnostics, which
  have no bytes path, ``serialize_message(diagnostics_to_msg(...))`` and
  ``diagnostics_from_msg(deserialize_message(...))``);
- ``rclpy``: the message object built field by field with the rclpy classes, then
  ``rclpy.serialization.serialize_message``; ``deserialize_message``, then the fields read back
  into numpy arrays with a frame and finiteness check (less than the codec checks: this path is
  measured favourably).

Medians over ``--repeats`` runs of ~``--budget`` seconds each, in microseconds per message, and
the cost per simulated second at the topic's rate: rate x (encode + subscribers x decode).
The machine is shared: compare ratios within one run.  ``--conversions FILE`` measures another
version of aphi_ros/conversions.py in its place (e.g. the hand-laid one of issue 10:
``git show dfcc3dc:aphi_ros/conversions.py > /tmp/handlaid.py``).
"""
from __future__ import annotations

import argparse
import importlib.util
import statistics
import time

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (AccelStamped, PoseStamped, Quaternion, Transform, Twist, Vector3,
                               WrenchStamped)
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from aphi_base.rotation import euler_to_quat, quat_to_euler
from aphi_base.trajectory import ReferenceHorizon
from aphi_msgs_doc.contract import TOPICS
from aphi_ros import conversions as cv

T = 1_234_000_000
NS = cv.NS_PER_S


# --------------------------------------------------------------------------- the rclpy object path


def _stamp(m, t_ns: int, frame: str) -> None:
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, NS)
    m.header.frame_id = frame


def _v3(a) -> Vector3:
    return Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def _xyz(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def _checked(frame_got: str, frame: str | None, *arrays) -> None:
    if not frame_got or (frame is not None and frame_got != frame):
        raise ValueError("frame_id")
    for a in arrays:
        if not np.isfinite(a).all():
            raise ValueError("non-finite")


def _rclpy_imu(t, f, w, frame, va, vg) -> bytes:
    m = Imu()
    _stamp(m, t, frame)
    m.linear_acceleration, m.angular_velocity = _v3(f), _v3(w)
    m.orientation_covariance[0] = -1.0
    for i in (0, 4, 8):
        m.linear_acceleration_covariance[i], m.angular_velocity_covariance[i] = va, vg
    return serialize_message(m)


def _rclpy_imu_read(data, frame):
    m = deserialize_message(data, Imu)
    f, w = _xyz(m.linear_acceleration), _xyz(m.angular_velocity)
    _checked(m.header.frame_id, frame, f, w)
    return m.header.stamp.sec * NS + m.header.stamp.nanosec, f, w


def _rclpy_pair(msg_type, group: str, names: tuple[str, str]):
    """The rclpy encoder and reader of a stamped message holding two Vector3 (``group.names``):
    WrenchStamped (wrench: force, torque) and AccelStamped (accel: linear, angular)."""

    def encode(t, a, b, frame) -> bytes:
        m = msg_type()
        _stamp(m, t, frame)
        g = getattr(m, group)
        setattr(g, names[0], _v3(a))
        setattr(g, names[1], _v3(b))
        return serialize_message(m)

    def read(data, frame):
        m = deserialize_message(data, msg_type)
        g = getattr(m, group)
        a, b = _xyz(getattr(g, names[0])), _xyz(getattr(g, names[1]))
        _checked(m.header.frame_id, frame, a, b)
        return m.header.stamp.sec * NS + m.header.stamp.nanosec, a, b

    return encode, read


_rclpy_wrench, _rclpy_wrench_read = _rclpy_pair(WrenchStamped, "wrench", ("force", "torque"))
_rclpy_accel, _rclpy_accel_read = _rclpy_pair(AccelStamped, "accel", ("linear", "angular"))


def _rclpy_pose(t, p, q, frame) -> bytes:
    m = PoseStamped()
    _stamp(m, t, frame)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    m.pose.orientation = Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))
    return serialize_message(m)


def _rclpy_pose_read(data, frame):
    m = deserialize_message(data, PoseStamped)
    p, o = m.pose.position, m.pose.orientation
    p, q = np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])
    _checked(m.header.frame_id, frame, p, q)
    return m.header.stamp.sec * NS + m.header.stamp.nanosec, p, q / np.linalg.norm(q)


def _rclpy_odometry(t, p, q, v_body, w, pose_cov, twist_cov) -> bytes:
    m = Odometry(child_frame_id=cv.FRAME_BODY)
    _stamp(m, t, cv.FRAME_WORLD)
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(x) for x in p)
    m.pose.pose.orientation = Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))
    m.twist.twist.linear, m.twist.twist.angular = _v3(v_body), _v3(w)
    m.pose.covariance, m.twist.covariance = pose_cov, twist_cov
    return serialize_message(m)


def _rclpy_odometry_read(data):
    m = deserialize_message(data, Odometry)
    p, o = m.pose.pose.position, m.pose.pose.orientation
    p, q = np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z])
    v, w = _xyz(m.twist.twist.linear), _xyz(m.twist.twist.angular)
    _checked(m.header.frame_id, cv.FRAME_WORLD, p, q, v, w)
    _checked(m.child_frame_id, cv.FRAME_BODY)
    return m.header.stamp.sec * NS + m.header.stamp.nanosec, p, q / np.linalg.norm(q), v, w


def _rclpy_joints(t, speeds, names) -> bytes:
    m = JointState(name=names, velocity=[float(x) for x in speeds])
    _stamp(m, t, cv.FRAME_BODY)
    return serialize_message(m)


def _rclpy_joints_read(data, n):
    m = deserialize_message(data, JointState)
    v = np.array(m.velocity)
    _checked(m.header.frame_id, None, v)
    index = {name: i for i, name in enumerate(m.name)}
    return m.header.stamp.sec * NS + m.header.stamp.nanosec, v[[index[nm] for nm in cv.rotor_names(n)]]


def _rclpy_clock(t) -> bytes:
    m = Clock()
    m.clock.sec, m.clock.nanosec = divmod(t, NS)
    return serialize_message(m)


def _rclpy_clock_read(data) -> int:
    m = deserialize_message(data, Clock)
    return m.clock.sec * NS + m.clock.nanosec


def _rclpy_horizon(t, ref: ReferenceHorizon) -> bytes:
    m = MultiDOFJointTrajectory(joint_names=[cv.JOINT_EE, cv.JOINT_FORCE])
    _stamp(m, t, cv.FRAME_WORLD)
    step = round(ref.T_st * NS)
    zero = Twist()
    for k in range(len(ref.p_world_ee)):
        q = euler_to_quat(ref.eta[k])
        ee = Transform(translation=_v3(ref.p_world_ee[k]),
                       rotation=Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))
        force = Transform(translation=_v3(ref.f_contact_surface[k]))
        sec, nanosec = divmod(k * step, NS)
        m.points.append(MultiDOFJointTrajectoryPoint(
            transforms=[ee, force], time_from_start=Duration(sec=sec, nanosec=nanosec),
            velocities=[Twist(linear=_v3(ref.v_world_ee[k]), angular=_v3(ref.omega_body[k])), zero],
            accelerations=[Twist(linear=_v3(ref.a_world_ee[k]), angular=_v3(ref.omega_dot_body[k])), zero]))
    return serialize_message(m)


def _rclpy_horizon_read(data):
    m = deserialize_message(data, MultiDOFJointTrajectory)
    _checked(m.header.frame_id, cv.FRAME_WORLD)
    rows = []
    for pt in m.points:
        tr, tf = pt.transforms
        vel, acc = pt.velocities[0], pt.accelerations[0]
        r = tr.rotation
        rows.append([*_xyz(tr.translation), r.w, r.x, r.y, r.z, *_xyz(tf.translation), *_xyz(vel.linear),
                     *_xyz(vel.angular), *_xyz(acc.linear), *_xyz(acc.angular)])
    a = np.array(rows)
    _checked(cv.FRAME_WORLD, None, a)
    q = a[:, 3:7] / np.linalg.norm(a[:, 3:7], axis=1)[:, None]
    t0 = m.header.stamp.sec * NS + m.header.stamp.nanosec
    d = m.points[1].time_from_start
    return t0, ReferenceHorizon(t0 * 1e-9, d.sec + d.nanosec * 1e-9, a[:, 0:3], a[:, 10:13], a[:, 16:19],
                                np.array([quat_to_euler(x) for x in q]), a[:, 13:16], a[:, 19:22], a[:, 7:10])


def _rclpy_path(t, T_st, P, E) -> bytes:
    m = Path()
    _stamp(m, t, cv.FRAME_WORLD)
    step = round(T_st * NS)
    for k in range(len(P)):
        ps = PoseStamped()
        _stamp(ps, t + k * step, cv.FRAME_WORLD)
        q = euler_to_quat(E[k])
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(x) for x in P[k])
        ps.pose.orientation = Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))
        m.poses.append(ps)
    return serialize_message(m)


def _rclpy_path_read(data):
    m = deserialize_message(data, Path)
    _checked(m.header.frame_id, cv.FRAME_WORLD)
    stamps = np.array([p.header.stamp.sec * NS + p.header.stamp.nanosec for p in m.poses])
    P = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in m.poses])
    Q = np.array([[p.pose.orientation.w, p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z]
                  for p in m.poses])
    _checked(cv.FRAME_WORLD, None, P, Q)
    return stamps, P, Q / np.linalg.norm(Q, axis=1)[:, None]


def _rclpy_diagnostics(t, statuses) -> bytes:
    m = DiagnosticArray()
    _stamp(m, t, "")
    for name, level, message, values in statuses:
        m.status.append(DiagnosticStatus(level=bytes([cv.LEVELS[level]]), name=name, message=message,
                                         hardware_id="aphi",
                                         values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
    return serialize_message(m)


def _rclpy_diagnostics_read(data):
    m = deserialize_message(data, DiagnosticArray)
    names = {v: k for k, v in cv.LEVELS.items()}
    return {st.name: (names[st.level[0]], st.message, {kv.key: kv.value for kv in st.values}) for st in m.status}


# --------------------------------------------------------------------------- the topics


def _samples(N: int = 10):
    """Per topic: (topic, rate Hz, decoding subscribers, cdr encode, cdr decode, rclpy encode,
    rclpy decode), each a zero-argument callable on a fixed representative sample."""
    rng = np.random.default_rng(0)
    f, w, p = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    A = rng.normal(size=(6, 6))
    C = (A @ A.T).reshape(-1)
    speeds, names = rng.uniform(40, 90, size=6), cv.rotor_names(6)
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, N, 0.1, t0=T * 1e-9, f_ref=(0.0, -4.0, 0.0))
    ref.v_world_ee[:] = rng.normal(size=ref.v_world_ee.shape)
    P, E = rng.normal(size=(N + 1, 3)), rng.uniform(-0.3, 0.3, size=(N + 1, 3))
    statuses = [("nmpc: hybrid", "OK", "ok", dict(steps=1234, t_solve_max_ms=1.25, t_solve_mean_ms=0.75,
                                                  qp_failures=0, mode="nominal", inputs_down="none"))]
    v_body = f.tolist()

    def codec(topic, rate, subs, enc, dec, r_enc, r_dec):
        data = enc()
        return topic, rate, subs, enc, lambda: dec(data), r_enc, (lambda: r_dec(data))

    return [
        codec(f"{TOPICS.imu} (Imu)", 1000, 1, lambda: cv.imu_to_cdr(T, f, w, cv.FRAME_BODY, 0.05, 0.005),
              lambda d: cv.imu_from_cdr(d, cv.FRAME_BODY), lambda: _rclpy_imu(T, f, w, cv.FRAME_BODY, 0.05, 0.005),
              lambda d: _rclpy_imu_read(d, cv.FRAME_BODY)),
        codec(f"{TOPICS.ft_raw} (WrenchStamped)", 1000, 1, lambda: cv.wrench_to_cdr(T, f, w, cv.FRAME_EE),
              lambda d: cv.wrench_from_cdr(d, cv.FRAME_EE), lambda: _rclpy_wrench(T, f, w, cv.FRAME_EE),
              lambda d: _rclpy_wrench_read(d, cv.FRAME_EE)),
        codec(f"{TOPICS.contact_wrench} (WrenchStamped)", 250, 2,
              lambda: cv.wrench_to_cdr(T, f, w, cv.FRAME_SURFACE), lambda d: cv.wrench_from_cdr(d, cv.FRAME_SURFACE),
              lambda: _rclpy_wrench(T, f, w, cv.FRAME_SURFACE), lambda d: _rclpy_wrench_read(d, cv.FRAME_SURFACE)),
        codec(f"{TOPICS.rotor_measured} (JointState, 6)", 1000, 1,
              lambda: cv.rotor_speeds_to_cdr(T, speeds, names), lambda d: cv.rotor_speeds_from_cdr(d, 6),
              lambda: _rclpy_joints(T, speeds, names), lambda d: _rclpy_joints_read(d, 6)),
        codec(f"{TOPICS.rotor_command} (JointState, 6)", 250, 1,
              lambda: cv.rotor_speeds_to_cdr(T, speeds, names), lambda d: cv.rotor_speeds_from_cdr(d, 6),
              lambda: _rclpy_joints(T, speeds, names), lambda d: _rclpy_joints_read(d, 6)),
        codec(f"{TOPICS.pom_odometry} (Odometry)", 250, 2, lambda: cv.odometry_to_cdr(T, p, q, v_body, w, C, C),
              cv.odometry_from_cdr, lambda: _rclpy_odometry(T, p, q, v_body, w, C, C), _rclpy_odometry_read),
        codec(f"{TOPICS.truth_odometry} (Odometry)", 250, 0, lambda: cv.odometry_to_cdr(T, p, q, v_body, w),
              cv.odometry_from_cdr, lambda: _rclpy_odometry(T, p, q, v_body, w, [0.0] * 36, [0.0] * 36),
              _rclpy_odometry_read),
        codec(f"{TOPICS.mocap} (PoseStamped)", 100, 1, lambda: cv.pose_to_cdr(T, p, q, cv.FRAME_WORLD),
              lambda d: cv.pose_from_cdr(d, cv.FRAME_WORLD), lambda: _rclpy_pose(T, p, q, cv.FRAME_WORLD),
              lambda d: _rclpy_pose_read(d, cv.FRAME_WORLD)),
        codec(f"{TOPICS.pom_accel} (AccelStamped)", 250, 0, lambda: cv.accel_to_cdr(T, f, (0.0, 0.0, 0.0)),
              _accel_from_cdr, lambda: _rclpy_accel(T, f, (0.0, 0.0, 0.0), cv.FRAME_WORLD),
              lambda d: _rclpy_accel_read(d, cv.FRAME_WORLD)),
        codec(f"{TOPICS.clock} (Clock)", 250, 6, lambda: cv.clock_to_cdr(T), cv.clock_from_cdr, lambda: _rclpy_clock(T),
              _rclpy_clock_read),
        codec(f"{TOPICS.desired} (MultiDOFJointTrajectory, {N + 1})", 250, 2, lambda: cv.horizon_to_cdr(T, ref),
              cv.horizon_from_cdr, lambda: _rclpy_horizon(T, ref), _rclpy_horizon_read),
        codec(f"{TOPICS.prediction} (Path, {N + 1})", 250, 0, lambda: cv.path_to_cdr(T, 0.1, P, E),
              _path_from_cdr, lambda: _rclpy_path(T, 0.1, P, E), _rclpy_path_read),
        codec(f"{TOPICS.diagnostics} (DiagnosticArray, nmpc)", 60, 1,
              lambda: serialize_message(cv.diagnostics_to_msg(T, statuses)),
              lambda d: cv.diagnostics_from_msg(deserialize_message(d, DiagnosticArray)),
              lambda: _rclpy_diagnostics(T, statuses), _rclpy_diagnostics_read),
    ]


def _accel_from_cdr(data):
    fn = getattr(cv, "accel_from_cdr", None)
    return fn(data) if fn is not None else cv.accel_from_msg(deserialize_message(data, AccelStamped))


def _path_from_cdr(data):
    fn = getattr(cv, "path_from_cdr", None)
    return fn(data) if fn is not None else cv.path_from_msg(deserialize_message(data, Path))


def median_us(fn, repeats: int, budget_s: float) -> float:
    """Median over ``repeats`` runs of the mean time of one call (us), each run >= ``budget_s``."""
    n = 1
    while True:  # calibrate (and warm up): calls per run
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t0 >= budget_s:
            break
        n *= 2
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(runs)


def run(repeats: int = 7, budget_s: float = 0.02, N: int = 10) -> list[dict]:
    rows = []
    for topic, rate, subs, enc, dec, r_enc, r_dec in _samples(N):
        r = {"topic": topic, "rate_hz": rate, "subscribers": subs}
        for key, fn in (("cdr_encode_us", enc), ("cdr_decode_us", dec), ("rclpy_encode_us", r_enc),
                        ("rclpy_decode_us", r_dec)):
            r[key] = median_us(fn, repeats, budget_s)
        for path in ("cdr", "rclpy"):
            r[f"{path}_ms_per_s"] = rate * (r[f"{path}_encode_us"] + subs * r[f"{path}_decode_us"]) * 1e-3
        rows.append(r)
    return rows


def table(rows: list[dict]) -> str:
    head = (f"{'topic (type)':52s} {'Hz':>5s} {'subs':>4s} | {'cdr enc':>8s} {'dec':>7s} | {'rclpy enc':>9s} "
            f"{'dec':>7s} | {'ms per simulated s':>18s}")
    lines = [head, f"{'':52s} {'':>5s} {'':>4s} | {'us':>8s} {'us':>7s} | {'us':>9s} {'us':>7s} | "
                   f"{'cdr':>8s} {'rclpy':>9s}", "-" * len(head)]
    for r in rows:
        lines.append(f"{r['topic']:52s} {r['rate_hz']:5d} {r['subscribers']:4d} | {r['cdr_encode_us']:8.1f} "
                     f"{r['cdr_decode_us']:7.1f} | {r['rclpy_encode_us']:9.1f} {r['rclpy_decode_us']:7.1f} | "
                     f"{r['cdr_ms_per_s']:8.2f} {r['rclpy_ms_per_s']:9.2f}")
    lines.append("-" * len(head))
    lines.append(f"{'total':52s} {'':>5s} {'':>4s} | {'':>8s} {'':>7s} | {'':>9s} {'':>7s} | "
                 f"{sum(r['cdr_ms_per_s'] for r in rows):8.2f} {sum(r['rclpy_ms_per_s'] for r in rows):9.2f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aphi.bench_codec", description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="runs per measurement (median)")
    ap.add_argument("--budget", type=float, default=0.02, help="seconds per run")
    ap.add_argument("-N", type=int, default=10, help="horizon steps (N+1 points, poses)")
    ap.add_argument("--conversions", metavar="FILE", help="another version of aphi_ros/conversions.py")
    args = ap.parse_args(argv)
    if args.conversions:
        global cv
        spec = importlib.util.spec_from_file_location("conversions_under_test", args.conversions)
        cv = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(cv)
    print(table(run(args.repeats, args.budget, args.N)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
