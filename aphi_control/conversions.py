"""The one place where ROS messages become numpy arrays and back (pure functions, no node state).

Conventions (aphi_msgs_doc/README.md):

- Time: ``builtin_interfaces/Time`` <-> integer nanoseconds (the lockstep handshake joins messages
  on exact stamps) and float seconds for the core.
- Quaternions: the core uses [w, x, y, z]; ``geometry_msgs/Quaternion`` has x, y, z, w fields.
- Frames: ``world`` (F_W, z up), ``body`` (F_B at the CoM), ``ee`` (F_E: F_B axes at the tip),
  ``surface`` (F_S: F_W axes at the wall).
- Rotor speeds: ``sensor_msgs/JointState``, one joint per rotor named ``rotor1``..``rotorN``,
  ``velocity`` in Hz (revolutions per second, NOT rad/s); ``position`` and ``effort`` empty.
- Odometry: pose in ``header.frame_id`` (world), twist in ``child_frame_id`` (body), as REP 105
  says: ``twist.linear`` = R^T v_world_body, ``twist.angular`` = omega_body.
- Reference horizon: ``trajectory_msgs/MultiDOFJointTrajectory`` with two joints per point,
  ``end_effector`` (transform = p_world_ee + the ZYX attitude reference, velocity = v / omega,
  acceleration = a / omega_dot) and ``contact_force`` (transform.translation = f_r in F_S (N),
  rotation identity, velocity and acceleration zero); ``time_from_start`` = k T_st;
  ``header.stamp`` = t0 of the horizon.

Every ``*_from_msg`` validates what it reads and raises :class:`ConversionError` (a ValueError)
naming the field for non-finite values, wrong lengths and empty frame ids; every ``*_to_msg``
validates its inputs the same way, so a non-finite value is never published.
"""
from __future__ import annotations

import math
from typing import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (AccelStamped, PoseStamped, Quaternion, Transform, Twist, Vector3,
                               WrenchStamped)
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from aphi_control.core.rotation import euler_to_quat, quat_to_euler, quat_to_matrix
from aphi_control.core.trajectory import ReferenceHorizon

FRAME_WORLD = "world"
FRAME_BODY = "body"
FRAME_EE = "ee"
FRAME_SURFACE = "surface"
JOINT_EE = "end_effector"
JOINT_FORCE = "contact_force"
NS_PER_S = 1_000_000_000

LEVELS = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}
"""Diagnostic level names -> DiagnosticStatus level values (the message stores them as one byte)."""


class ConversionError(ValueError):
    """A message (or the data for one) is malformed; the text names the field."""


# --------------------------------------------------------------------------- checks


_isfinite = math.isfinite


def _f3(field: str, x, y, z) -> list:
    """Three floats, checked finite (the fast path for message fields)."""
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
        raise ConversionError(f"{field}: non-finite value {[x, y, z]}")
    return [x, y, z]


def _vec(field: str, value, n: int) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConversionError(f"{field}: expected {n} numbers, got {value!r}") from None
    if a.shape != (n,):
        raise ConversionError(f"{field}: expected {n} numbers, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ConversionError(f"{field}: non-finite value {a.tolist()}")
    return a


def _frame(field: str, frame_id: str, expected: str | None = None) -> str:
    if not isinstance(frame_id, str) or not frame_id:
        raise ConversionError(f"{field}: empty frame_id")
    if expected is not None and frame_id != expected:
        raise ConversionError(f"{field}: frame_id {frame_id!r}, expected {expected!r}")
    return frame_id


def _unit_quat(field: str, q) -> np.ndarray:
    q = _vec(field, q, 4)
    n = float(np.linalg.norm(q))
    if n < 1e-6:
        raise ConversionError(f"{field}: zero quaternion")
    return q / n


# --------------------------------------------------------------------------- time


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)) or t_ns < 0:
        raise ConversionError(f"stamp: expected integer nanoseconds >= 0, got {t_ns!r}")
    t_ns = int(t_ns)
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def sec_to_ns(t: float) -> int:
    """Seconds (finite, >= 0) -> integer nanoseconds, rounded."""
    if not isinstance(t, (int, float, np.floating)) or not math.isfinite(float(t)) or t < 0:
        raise ConversionError(f"stamp: expected a finite time >= 0 s, got {t!r}")
    return int(round(float(t) * NS_PER_S))


def ns_to_sec(t_ns: int) -> float:
    return t_ns * 1e-9


def header(t_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_stamp(t_ns), frame_id=_frame("header.frame_id", frame_id))


def clock_to_msg(t_ns: int) -> Clock:
    return Clock(clock=ns_to_stamp(t_ns))


def clock_from_msg(msg: Clock) -> int:
    return stamp_to_ns(msg.clock)


def _xyz(v: Vector3) -> list:
    return [v.x, v.y, v.z]


def _v3(field: str, a) -> Vector3:
    try:
        x, y, z = (float(v) for v in a)
    except (TypeError, ValueError):
        raise ConversionError(f"{field}: expected 3 numbers, got {a!r}") from None
    _f3(field, x, y, z)
    return Vector3(x=x, y=y, z=z)


def _q_to_msg(field: str, q_wxyz) -> Quaternion:
    q = _unit_quat(field, q_wxyz)
    return Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))


def _q_from_msg(field: str, q: Quaternion) -> np.ndarray:
    return _unit_quat(field, [q.w, q.x, q.y, q.z])


# --------------------------------------------------------------------------- IMU


def imu_to_msg(t_ns: int, specific_force_body, angular_rate_body, frame_id: str = FRAME_BODY,
               accel_std: float = 0.0, gyro_std: float = 0.0) -> Imu:
    """IMU sample -> sensor_msgs/Imu (no orientation: orientation_covariance[0] = -1)."""
    m = Imu(header=header(t_ns, frame_id))
    m.linear_acceleration = _v3("linear_acceleration", specific_force_body)
    m.angular_velocity = _v3("angular_velocity", angular_rate_body)
    m.orientation_covariance[0] = -1.0
    for i in (0, 4, 8):
        m.linear_acceleration_covariance[i] = accel_std ** 2
        m.angular_velocity_covariance[i] = gyro_std ** 2
    return m


def imu_from_msg(msg: Imu, frame_id: str | None = FRAME_BODY) -> tuple[int, np.ndarray, np.ndarray]:
    """sensor_msgs/Imu -> (t_ns, specific force in F_B (m/s^2), angular rate in F_B (rad/s))."""
    _frame("imu.header.frame_id", msg.header.frame_id, frame_id)
    f = _vec("imu.linear_acceleration", _xyz(msg.linear_acceleration), 3)
    w = _vec("imu.angular_velocity", _xyz(msg.angular_velocity), 3)
    return stamp_to_ns(msg.header.stamp), f, w


# --------------------------------------------------------------------------- pose / wrench


def pose_to_msg(t_ns: int, p, q_wxyz, frame_id: str = FRAME_WORLD) -> PoseStamped:
    m = PoseStamped(header=header(t_ns, frame_id))
    p = _vec("pose.position", p, 3)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in p)
    m.pose.orientation = _q_to_msg("pose.orientation", q_wxyz)
    return m


def pose_from_msg(msg: PoseStamped, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    """geometry_msgs/PoseStamped -> (t_ns, p (3,), q [w, x, y, z] normalised)."""
    _frame("pose.header.frame_id", msg.header.frame_id, frame_id)
    pp = msg.pose.position
    p = _vec("pose.position", [pp.x, pp.y, pp.z], 3)
    return stamp_to_ns(msg.header.stamp), p, _q_from_msg("pose.orientation", msg.pose.orientation)


def wrench_to_msg(t_ns: int, force, torque=(0.0, 0.0, 0.0), frame_id: str = FRAME_SURFACE) -> WrenchStamped:
    m = WrenchStamped(header=header(t_ns, frame_id))
    m.wrench.force = _v3("wrench.force", force)
    m.wrench.torque = _v3("wrench.torque", torque)
    return m


def wrench_from_msg(msg: WrenchStamped, frame_id: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    """geometry_msgs/WrenchStamped -> (t_ns, force (N), torque (N m)) in ``header.frame_id``."""
    _frame("wrench.header.frame_id", msg.header.frame_id, frame_id)
    f = _vec("wrench.force", _xyz(msg.wrench.force), 3)
    tq = _vec("wrench.torque", _xyz(msg.wrench.torque), 3)
    return stamp_to_ns(msg.header.stamp), f, tq


# --------------------------------------------------------------------------- odometry / accel


def odometry_to_msg(t_ns: int, p_world_body, q_world_body, v_world_body, omega_body,
                    pose_cov=None, twist_cov_world=None, frame_id: str = FRAME_WORLD,
                    child_frame_id: str = FRAME_BODY) -> Odometry:
    """Body state -> nav_msgs/Odometry (twist in the body frame, REP 105).

    ``pose_cov``: 6x6 over [position in F_W, rotation about the F_W axes]; ``twist_cov_world``:
    6x6 over [v in F_W, omega in F_B]; the velocity block is rotated into F_B.
    """
    m = Odometry(header=header(t_ns, frame_id), child_frame_id=_frame("odometry.child_frame_id", child_frame_id))
    p = _vec("odometry.pose.position", p_world_body, 3)
    q = _unit_quat("odometry.pose.orientation", q_world_body)
    v = _vec("odometry.twist.linear", v_world_body, 3)
    w = _vec("odometry.twist.angular", omega_body, 3)
    R = quat_to_matrix(q)
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(x) for x in p)
    m.pose.pose.orientation = _q_to_msg("odometry.pose.orientation", q)
    m.twist.twist.linear = _v3("odometry.twist.linear", R.T @ v)
    m.twist.twist.angular = _v3("odometry.twist.angular", w)
    if pose_cov is not None:
        C = _vec("odometry.pose.covariance", pose_cov, 36)
        m.pose.covariance = C.tolist()
    if twist_cov_world is not None:
        C = _vec("odometry.twist.covariance", twist_cov_world, 36).reshape(6, 6)
        T = np.eye(6)
        T[:3, :3] = R.T
        m.twist.covariance = (T @ C @ T.T).reshape(-1).tolist()
    return m


def odometry_from_msg(msg: Odometry, frame_id: str | None = FRAME_WORLD, child_frame_id: str | None = FRAME_BODY):
    """nav_msgs/Odometry -> (t_ns, p_world_body, q_world_body [w,x,y,z], v_world_body, omega_body)."""
    _frame("odometry.header.frame_id", msg.header.frame_id, frame_id)
    _frame("odometry.child_frame_id", msg.child_frame_id, child_frame_id)
    pp = msg.pose.pose.position
    p = _vec("odometry.pose.position", [pp.x, pp.y, pp.z], 3)
    q = _q_from_msg("odometry.pose.orientation", msg.pose.pose.orientation)
    v_body = _vec("odometry.twist.linear", _xyz(msg.twist.twist.linear), 3)
    w = _vec("odometry.twist.angular", _xyz(msg.twist.twist.angular), 3)
    return stamp_to_ns(msg.header.stamp), p, q, quat_to_matrix(q) @ v_body, w


def odometry_covariances(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """(pose covariance 6x6, twist covariance 6x6 in the child frame) of an Odometry."""
    return (_vec("odometry.pose.covariance", msg.pose.covariance, 36).reshape(6, 6),
            _vec("odometry.twist.covariance", msg.twist.covariance, 36).reshape(6, 6))


def accel_to_msg(t_ns: int, accel_world, angular_accel=(0.0, 0.0, 0.0), frame_id: str = FRAME_WORLD) -> AccelStamped:
    m = AccelStamped(header=header(t_ns, frame_id))
    m.accel.linear = _v3("accel.linear", accel_world)
    m.accel.angular = _v3("accel.angular", angular_accel)
    return m


def accel_from_msg(msg: AccelStamped, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    _frame("accel.header.frame_id", msg.header.frame_id, frame_id)
    return (stamp_to_ns(msg.header.stamp), _vec("accel.linear", _xyz(msg.accel.linear), 3),
            _vec("accel.angular", _xyz(msg.accel.angular), 3))


# --------------------------------------------------------------------------- rotors


def rotor_names(n: int) -> list[str]:
    """['rotor1', ..., 'rotorN']."""
    return [f"rotor{i + 1}" for i in range(n)]


def rotor_speeds_to_msg(t_ns: int, speeds_hz, names: Sequence[str] | None = None, frame_id: str = FRAME_BODY) -> JointState:
    """Rotor speeds (Hz) -> sensor_msgs/JointState (velocity in Hz; position/effort empty)."""
    w = np.asarray(speeds_hz, dtype=float).reshape(-1)
    names = list(names) if names is not None else rotor_names(w.size)
    w = _vec("joint_state.velocity", w, len(names))
    if len(set(names)) != len(names) or not all(names):
        raise ConversionError(f"joint_state.name: expected distinct non-empty names, got {names}")
    return JointState(header=header(t_ns, frame_id), name=names, velocity=w.tolist())


def rotor_speeds_from_msg(msg: JointState, n: int, frame_id: str | None = None) -> tuple[int, np.ndarray]:
    """sensor_msgs/JointState -> (t_ns, speeds (n,) Hz ordered rotor1..rotorN, whatever the msg order)."""
    _frame("joint_state.header.frame_id", msg.header.frame_id, frame_id)
    names = list(msg.name)
    if len(names) != n:
        raise ConversionError(f"joint_state.name: expected {n} rotors, got {len(names)}")
    v = _vec("joint_state.velocity", list(msg.velocity), n)
    index = {name: i for i, name in enumerate(names)}
    try:
        order = [index[name] for name in rotor_names(n)]
    except KeyError as e:
        raise ConversionError(f"joint_state.name: missing {e.args[0]!r} (got {names})") from None
    return stamp_to_ns(msg.header.stamp), v[order]


# --------------------------------------------------------------------------- reference horizon


def _dur(t: float) -> Duration:
    ns = sec_to_ns(t)
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def horizon_to_msg(t0_ns: int, ref: ReferenceHorizon, frame_id: str = FRAME_WORLD) -> MultiDOFJointTrajectory:
    """ReferenceHorizon -> MultiDOFJointTrajectory (joints end_effector and contact_force)."""
    if not ref.is_finite():
        raise ConversionError("horizon: non-finite reference")
    if not (math.isfinite(ref.T_st) and ref.T_st > 0):
        raise ConversionError(f"horizon.T_st: expected > 0, got {ref.T_st}")
    m = MultiDOFJointTrajectory(header=header(t0_ns, frame_id), joint_names=[JOINT_EE, JOINT_FORCE])
    ident = Quaternion(w=1.0)
    zero = Twist()
    P, F, V, A = ref.p_world_ee.tolist(), ref.f_contact_surface.tolist(), ref.v_world_ee.tolist(), ref.a_world_ee.tolist()
    W, WD = ref.omega_body.tolist(), ref.omega_dot_body.tolist()
    Q = [euler_to_quat(e).tolist() for e in ref.eta]
    step = sec_to_ns(ref.T_st)
    pts = []
    for k in range(ref.N + 1):
        p, f, v, a, w, wd, q = P[k], F[k], V[k], A[k], W[k], WD[k], Q[k]
        tr = Transform(translation=Vector3(x=p[0], y=p[1], z=p[2]), rotation=Quaternion(w=q[0], x=q[1], y=q[2], z=q[3]))
        tf = Transform(translation=Vector3(x=f[0], y=f[1], z=f[2]), rotation=ident)
        vel = Twist(linear=Vector3(x=v[0], y=v[1], z=v[2]), angular=Vector3(x=w[0], y=w[1], z=w[2]))
        acc = Twist(linear=Vector3(x=a[0], y=a[1], z=a[2]), angular=Vector3(x=wd[0], y=wd[1], z=wd[2]))
        ns = k * step
        pts.append(MultiDOFJointTrajectoryPoint(transforms=[tr, tf], velocities=[vel, zero], accelerations=[acc, zero],
                                                time_from_start=Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)))
    m.points = pts
    return m


def horizon_from_msg(msg: MultiDOFJointTrajectory, frame_id: str | None = FRAME_WORLD) -> tuple[int, ReferenceHorizon]:
    """MultiDOFJointTrajectory -> (t0_ns, ReferenceHorizon); T_st from the points' time_from_start."""
    _frame("horizon.header.frame_id", msg.header.frame_id, frame_id)
    names = list(msg.joint_names)
    if names != [JOINT_EE, JOINT_FORCE]:
        raise ConversionError(f"horizon.joint_names: expected {[JOINT_EE, JOINT_FORCE]}, got {names}")
    n = len(msg.points)
    if n < 2:
        raise ConversionError(f"horizon.points: expected at least 2 points, got {n}")
    rows = {k: [] for k in ("p", "v", "a", "q", "w", "wd", "f")}
    times = np.zeros(n)
    for k, pt in enumerate(msg.points):
        if len(pt.transforms) != 2 or len(pt.velocities) != 2 or len(pt.accelerations) != 2:
            raise ConversionError(f"horizon.points[{k}]: expected 2 transforms, velocities and accelerations")
        tr, tf = pt.transforms
        vel, acc = pt.velocities[0], pt.accelerations[0]
        rows["p"].append(_xyz(tr.translation))
        r = tr.rotation
        rows["q"].append([r.w, r.x, r.y, r.z])
        rows["f"].append(_xyz(tf.translation))
        rows["v"].append(_xyz(vel.linear))
        rows["w"].append(_xyz(vel.angular))
        rows["a"].append(_xyz(acc.linear))
        rows["wd"].append(_xyz(acc.angular))
        times[k] = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
    names = {"p": "transforms[0].translation", "q": "transforms[0].rotation", "f": "transforms[1].translation",
             "v": "velocities[0].linear", "w": "velocities[0].angular", "a": "accelerations[0].linear",
             "wd": "accelerations[0].angular"}
    arrays = {}
    for key, rws in rows.items():
        a = np.array(rws, dtype=float)
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ConversionError(f"horizon.points[{int(np.argmax(bad))}].{names[key]}: non-finite value")
        arrays[key] = a
    qn = np.linalg.norm(arrays["q"], axis=1)
    if np.any(qn < 1e-6):
        raise ConversionError(f"horizon.points[{int(np.argmin(qn))}].transforms[0].rotation: zero quaternion")
    arrays["eta"] = np.array([quat_to_euler(q / nq) for q, nq in zip(arrays["q"], qn)])
    steps = np.diff(times)
    if times[0] != 0.0 or not np.all(steps > 0) or np.ptp(steps) > 1e-6:
        raise ConversionError(f"horizon.points.time_from_start: expected k T_st, got {times.tolist()}")
    t0 = stamp_to_ns(msg.header.stamp)
    ref = ReferenceHorizon(t0 * 1e-9, float(steps.mean()), arrays["p"], arrays["v"], arrays["a"], arrays["eta"],
                           arrays["w"], arrays["wd"], arrays["f"])
    return t0, ref


# --------------------------------------------------------------------------- prediction / diagnostics


def path_to_msg(t0_ns: int, T_st: float, p_world_ee, eta, frame_id: str = FRAME_WORLD) -> Path:
    """Predicted end-effector poses (K, 3) + ZYX angles (K, 3) -> nav_msgs/Path at t0 + k T_st."""
    P = np.asarray(p_world_ee, dtype=float)
    E = np.asarray(eta, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] == 0 or E.shape != P.shape:
        raise ConversionError(f"path.poses: expected (K, 3) positions and angles, got {P.shape}, {E.shape}")
    step = sec_to_ns(T_st)
    m = Path(header=header(t0_ns, frame_id))
    for k in range(P.shape[0]):
        m.poses.append(pose_to_msg(t0_ns + k * step, P[k], euler_to_quat(E[k]), frame_id))
    return m


def path_from_msg(msg: Path, frame_id: str | None = FRAME_WORLD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """nav_msgs/Path -> (stamps ns (K,), positions (K, 3), quaternions (K, 4))."""
    _frame("path.header.frame_id", msg.header.frame_id, frame_id)
    if not msg.poses:
        raise ConversionError("path.poses: empty path")
    rows = [pose_from_msg(p, frame_id) for p in msg.poses]
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))


def diagnostics_to_msg(t_ns: int, statuses: Iterable[tuple[str, str, str, Mapping[str, object]]],
                       hardware_id: str = "aphi") -> DiagnosticArray:
    """[(name, level 'OK'|'WARN'|'ERROR'|'STALE', message, {key: value})] -> DiagnosticArray."""
    m = DiagnosticArray(header=Header(stamp=ns_to_stamp(t_ns), frame_id=""))
    for name, level, message, values in statuses:
        if not name:
            raise ConversionError("diagnostics.status.name: empty name")
        if level not in LEVELS:
            raise ConversionError(f"diagnostics.status.level: {level!r} not in {sorted(LEVELS)}")
        st = DiagnosticStatus(level=bytes([LEVELS[level]]), name=name, message=str(message), hardware_id=hardware_id)
        st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
        m.status.append(st)
    return m


def diagnostics_from_msg(msg: DiagnosticArray) -> dict[str, tuple[str, str, dict[str, str]]]:
    """DiagnosticArray -> {name: (level name, message, {key: value})}."""
    names = {v: k for k, v in LEVELS.items()}
    out = {}
    for st in msg.status:
        level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
        if level not in names:
            raise ConversionError(f"diagnostics.status.level: unknown level {level}")
        out[st.name] = (names[level], st.message, {kv.key: kv.value for kv in st.values})
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


__all__ = [n for n in dir() if n.endswith(("_to_msg", "_from_msg")) or n in (
    "ConversionError", "rotor_names", "stamp_to_ns", "ns_to_stamp", "sec_to_ns", "ns_to_sec", "header",
    "odometry_covariances")]
