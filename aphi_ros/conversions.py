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

from aphi_base.rotation import euler_to_quat, quat_to_euler, quat_to_matrix
from aphi_base.trajectory import ReferenceHorizon

FRAME_WORLD = "world"
FRAME_BODY = "body"
FRAME_EE = "ee"
FRAME_SURFACE = "surface"
JOINT_EE = "end_effector"
JOINT_FORCE = "contact_force"
NS_PER_S = 1_000_000_000
MAX_NS = 2 ** 31 * NS_PER_S - 1
"""The last instant builtin_interfaces/Time and Duration (int32 sec) can carry."""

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
    except (TypeError, ValueError, OverflowError):
        raise ConversionError(f"{field}: expected {n} numbers, got {value!r:.200}") from None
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
    if n == math.inf:  # the squares overflow (components beyond ~1.3e154): scale by max|q| first
        q = q / float(np.max(np.abs(q)))
        n = float(np.linalg.norm(q))
    return q / n


def _unit_rows(Q: np.ndarray, qn: np.ndarray) -> np.ndarray:
    """Quaternion rows Q (norms qn = np.linalg.norm(Q, axis=1), none zero) made unit; rows whose
    squares overflow (components beyond ~1.3e154) are rescaled by max|q| before normalising."""
    U = Q / qn[:, None]
    if not np.isfinite(qn).all():
        big = ~np.isfinite(qn)
        S = Q[big] / np.max(np.abs(Q[big]), axis=1)[:, None]
        U[big] = S / np.linalg.norm(S, axis=1)[:, None]
    return U


# --------------------------------------------------------------------------- time


def _sec_nanosec(t_ns: int) -> tuple[int, int]:
    if isinstance(t_ns, bool) or not isinstance(t_ns, (int, np.integer)) or t_ns < 0:
        raise ConversionError(f"stamp: expected integer nanoseconds >= 0, got {t_ns!r}")
    t_ns = int(t_ns)
    if t_ns > MAX_NS:
        raise ConversionError(f"stamp: {t_ns} ns is beyond the int32 seconds of builtin_interfaces/Time")
    return t_ns // NS_PER_S, t_ns % NS_PER_S


def ns_to_stamp(t_ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    sec, nanosec = _sec_nanosec(t_ns)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def sec_to_ns(t: float) -> int:
    """Seconds (finite, >= 0) -> integer nanoseconds, rounded."""
    try:
        ok = isinstance(t, (int, float, np.floating)) and math.isfinite(float(t)) and t >= 0
    except OverflowError:
        ok = False
    if not ok:
        raise ConversionError(f"stamp: expected a finite time >= 0 s, got {t!r}")
    if float(t) > MAX_NS / NS_PER_S:
        raise ConversionError(f"stamp: {t!r} s is beyond the int32 seconds of builtin_interfaces/Time")
    ns = int(round(float(t) * NS_PER_S))
    if ns > MAX_NS:
        raise ConversionError(f"stamp: {t!r} s is beyond the int32 seconds of builtin_interfaces/Time")
    return ns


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


def _v3vals(field: str, a) -> tuple:
    """Three finite floats from a 3-sequence (the checks of every 3-vector field)."""
    try:
        x, y, z = (float(v) for v in a)
    except (TypeError, ValueError, OverflowError):
        raise ConversionError(f"{field}: expected 3 numbers, got {a!r}") from None
    _f3(field, x, y, z)
    return x, y, z


def _v3(field: str, a) -> Vector3:
    x, y, z = _v3vals(field, a)
    return Vector3(x=x, y=y, z=z)


def _q_to_msg(field: str, q_wxyz) -> Quaternion:
    q = _unit_quat(field, q_wxyz)
    return Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))


def _q_from_msg(field: str, q: Quaternion) -> np.ndarray:
    return _unit_quat(field, [q.w, q.x, q.y, q.z])


# --------------------------------------------------------------------------- IMU


def _variance(field: str, std) -> float:
    """std ** 2 of a finite standard deviation >= 0 (a real number), checked finite."""
    if isinstance(std, bool) or not isinstance(std, (int, float, np.integer, np.floating)):
        raise ConversionError(f"{field}: expected a standard deviation (a number), got {std!r:.100}")
    try:
        v = float(std ** 2)
    except OverflowError:
        v = math.inf
    if not (std >= 0 and _isfinite(v)):
        raise ConversionError(f"{field}: expected a finite standard deviation >= 0, got {std!r}")
    return v


def imu_to_msg(t_ns: int, specific_force_body, angular_rate_body, frame_id: str = FRAME_BODY,
               accel_std: float = 0.0, gyro_std: float = 0.0) -> Imu:
    """IMU sample -> sensor_msgs/Imu (no orientation: orientation_covariance[0] = -1)."""
    m = Imu(header=header(t_ns, frame_id))
    m.linear_acceleration = _v3("linear_acceleration", specific_force_body)
    m.angular_velocity = _v3("angular_velocity", angular_rate_body)
    va, vg = _variance("accel_std", accel_std), _variance("gyro_std", gyro_std)
    m.orientation_covariance[0] = -1.0
    for i in (0, 4, 8):
        m.linear_acceleration_covariance[i] = va
        m.angular_velocity_covariance[i] = vg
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
        m.twist.covariance = _rotated_twist_cov(T, C)
    return m


def _rotated_twist_cov(T: np.ndarray, C: np.ndarray) -> list:
    """T C T^T as a list, checked finite (finite entries near the float range can overflow)."""
    R = T @ C @ T.T
    if not np.isfinite(R).all():
        raise ConversionError("odometry.twist.covariance: non-finite value after the rotation into the body frame")
    return R.reshape(-1).tolist()


def _world_velocity(R: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """R v_body, checked finite (a finite body velocity near the float range can overflow)."""
    v = R @ v_body
    if not np.isfinite(v).all():
        raise ConversionError(f"odometry.twist.linear: the world velocity of {v_body.tolist()} overflows")
    return v


def odometry_from_msg(msg: Odometry, frame_id: str | None = FRAME_WORLD, child_frame_id: str | None = FRAME_BODY):
    """nav_msgs/Odometry -> (t_ns, p_world_body, q_world_body [w,x,y,z], v_world_body, omega_body)."""
    _frame("odometry.header.frame_id", msg.header.frame_id, frame_id)
    _frame("odometry.child_frame_id", msg.child_frame_id, child_frame_id)
    pp = msg.pose.pose.position
    p = _vec("odometry.pose.position", [pp.x, pp.y, pp.z], 3)
    q = _q_from_msg("odometry.pose.orientation", msg.pose.pose.orientation)
    v_body = _vec("odometry.twist.linear", _xyz(msg.twist.twist.linear), 3)
    w = _vec("odometry.twist.angular", _xyz(msg.twist.twist.angular), 3)
    return stamp_to_ns(msg.header.stamp), p, q, _world_velocity(quat_to_matrix(q), v_body), w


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


def _rotor_inputs(speeds_hz, names) -> tuple[np.ndarray, list]:
    """(speeds (n,) float, names) checked: numbers, one per name, distinct non-empty string names."""
    if names is not None:
        if isinstance(names, (str, bytes, Mapping)):
            raise ConversionError(f"joint_state.name: expected a sequence of names, got {names!r:.200}")
        try:
            names = list(names)
        except TypeError:
            raise ConversionError(f"joint_state.name: expected a sequence of names, got {names!r:.200}") from None
        if not all(isinstance(nm, str) and nm and "\x00" not in nm for nm in names) or len(set(names)) != len(names):
            raise ConversionError(f"joint_state.name: expected distinct non-empty names, got {names!r:.200}")
    if isinstance(speeds_hz, (str, bytes, Mapping)):
        raise ConversionError(f"joint_state.velocity: expected numbers, got {speeds_hz!r:.200}")
    try:
        w = np.asarray(speeds_hz, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ConversionError(f"joint_state.velocity: expected numbers, got {speeds_hz!r:.200}") from None
    if names is None:
        names = rotor_names(w.size)
    return _vec("joint_state.velocity", w, len(names)), names


def rotor_speeds_to_msg(t_ns: int, speeds_hz, names: Sequence[str] | None = None, frame_id: str = FRAME_BODY) -> JointState:
    """Rotor speeds (Hz) -> sensor_msgs/JointState (velocity in Hz; position/effort empty)."""
    w, names = _rotor_inputs(speeds_hz, names)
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


_HORIZON_ARRAYS = ("p_world_ee", "v_world_ee", "a_world_ee", "eta", "omega_body", "omega_dot_body",
                   "f_contact_surface")


def _horizon_inputs(ref: ReferenceHorizon) -> tuple[int, int, list]:
    """(points N+1, step ns, the arrays of _HORIZON_ARRAYS as lists of float rows), checked: every
    array (N+1, 3) numbers, all finite, T_st a number > 0 of at least 1 ns, N T_st a Duration."""
    arrays = []
    for name in _HORIZON_ARRAYS:
        a = getattr(ref, name, None)
        if type(a) is not np.ndarray or a.dtype != np.float64:
            try:
                a = np.asarray(a, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise ConversionError(f"horizon.{name}: expected (N+1, 3) numbers, got {a!r:.100}") from None
        arrays.append(a)
    shape = arrays[0].shape
    if len(shape) != 2 or shape[0] == 0 or shape[1] != 3 or any(a.shape != shape for a in arrays):
        raise ConversionError(f"horizon: expected (N+1, 3) arrays, got shapes "
                              f"{dict(zip(_HORIZON_ARRAYS, (a.shape for a in arrays)))}")
    if not np.isfinite(arrays).all():
        raise ConversionError("horizon: non-finite reference")
    T = ref.T_st
    try:
        ok = not isinstance(T, bool) and isinstance(T, (int, float, np.integer, np.floating)) and (
            math.isfinite(T) and T > 0)
    except OverflowError:  # an int beyond the float range
        ok = False
    if not ok:
        raise ConversionError(f"horizon.T_st: expected a finite number > 0, got {T!r:.100}")
    n = shape[0]
    try:
        step = sec_to_ns(T)
    except ConversionError:
        raise ConversionError(f"horizon.T_st: {T!r} s is beyond the int32 seconds of a Duration") from None
    if step < 1:
        raise ConversionError(f"horizon.T_st: {T!r} s rounds to 0 ns")
    if (n - 1) * step > MAX_NS:
        raise ConversionError(f"horizon.T_st: N T_st = {n - 1} x {T!r} s is beyond the int32 seconds of a Duration")
    return n, step, [a.tolist() for a in arrays]


def horizon_to_msg(t0_ns: int, ref: ReferenceHorizon, frame_id: str = FRAME_WORLD) -> MultiDOFJointTrajectory:
    """ReferenceHorizon -> MultiDOFJointTrajectory (joints end_effector and contact_force)."""
    n, step, (P, V, A, ETA, W, WD, F) = _horizon_inputs(ref)
    m = MultiDOFJointTrajectory(header=header(t0_ns, frame_id), joint_names=[JOINT_EE, JOINT_FORCE])
    ident = Quaternion(w=1.0)
    zero = Twist()
    Q = [_euler_to_quat_list(e) for e in ETA]
    pts = []
    for k in range(n):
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
    arrays["eta"] = np.array([_quat_to_euler_cached(q) for q in _unit_rows(arrays["q"], qn)])
    steps = np.diff(times)
    if times[0] != 0.0 or not np.all(steps > 0) or np.ptp(steps) > 1e-6:
        raise ConversionError(f"horizon.points.time_from_start: expected k T_st, got {times.tolist()}")
    t0 = stamp_to_ns(msg.header.stamp)
    ref = ReferenceHorizon(t0 * 1e-9, float(steps.mean()), arrays["p"], arrays["v"], arrays["a"], arrays["eta"],
                           arrays["w"], arrays["wd"], arrays["f"])
    return t0, ref


# --------------------------------------------------------------------------- prediction / diagnostics


def _path_arrays(p_world_ee, eta) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) positions and ZYX angles, as float arrays; the angles checked finite."""
    try:
        P = np.asarray(p_world_ee, dtype=float)
        E = np.asarray(eta, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConversionError(f"path.poses: expected (K, 3) positions and angles, got {p_world_ee!r:.100}, "
                              f"{eta!r:.100}") from None
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] == 0 or E.shape != P.shape:
        raise ConversionError(f"path.poses: expected (K, 3) positions and angles, got {P.shape}, {E.shape}")
    if not np.isfinite(E).all():
        raise ConversionError(f"pose.orientation: non-finite angle in {E.tolist()}")
    return P, E


def path_to_msg(t0_ns: int, T_st: float, p_world_ee, eta, frame_id: str = FRAME_WORLD) -> Path:
    """Predicted end-effector poses (K, 3) + ZYX angles (K, 3) -> nav_msgs/Path at t0 + k T_st."""
    P, E = _path_arrays(p_world_ee, eta)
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
    if not isinstance(hardware_id, str):
        raise ConversionError(f"diagnostics.status.hardware_id: expected a string, got {hardware_id!r:.100}")
    if isinstance(statuses, (str, bytes, Mapping)):
        raise ConversionError(f"diagnostics: expected a sequence of (name, level, message, values), got {statuses!r:.100}")
    try:
        statuses = list(statuses)
    except TypeError:
        raise ConversionError(f"diagnostics: expected a sequence of (name, level, message, values), "
                              f"got {statuses!r:.100}") from None
    for status in statuses:
        if not isinstance(status, (tuple, list)) or len(status) != 4:
            raise ConversionError(f"diagnostics.status: expected (name, level, message, values), got {status!r:.100}")
        name, level, message, values = status
        if not isinstance(name, str):
            raise ConversionError(f"diagnostics.status.name: expected a string, got {name!r:.100}")
        if not name:
            raise ConversionError("diagnostics.status.name: empty name")
        if not isinstance(level, str) or level not in LEVELS:
            raise ConversionError(f"diagnostics.status.level: {level!r:.100} not in {sorted(LEVELS)}")
        if not isinstance(values, Mapping):
            raise ConversionError(f"diagnostics.status.values: expected a mapping, got {values!r:.100}")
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



# --------------------------------------------------------------------------- wire fast paths (CDR)
#
# The nodes of the graph publish and take the hot messages as serialized bytes (rclpy
# ``publish(bytes)`` / ``create_subscription(..., raw=True)``): building and walking rclpy message
# objects costs far more than the data (a 11-point reference horizon: ~0.6 ms to build and publish,
# ~0.7 ms to take and convert).  ``*_to_cdr`` return exactly the bytes ``rclpy.serialization.
# serialize_message(*_to_msg(...))`` returns (XCDR1 little endian, the rmw_fastrtps wire format;
# test/test_conversions_cdr.py checks that byte for byte), after the same checks as ``*_to_msg``.
# ``*_from_cdr`` parse the common well-formed layout directly and return what ``*_from_msg`` of the
# deserialized message returns; anything unusual (another layout, a non-finite value, a wrong
# frame, truncated bytes) goes through ``deserialize_message`` + ``*_from_msg``, which raises the
# same ConversionError as for a message object.  So the topics carry the standard messages and
# their meaning is unchanged; only the Python cost of producing and reading them is gone.

import struct as _struct

_ENCAPS = b"\x00\x01\x00\x00"          # CDR, little endian, no options
_U32 = _struct.Struct("<I")
_HEAD = _struct.Struct("<iII")         # stamp sec, nanosec, frame_id length (incl. NUL)
_STAMP = _struct.Struct("<iI")


class _Layout:
    """A struct format with the CDR alignment made explicit (offsets after the encapsulation)."""

    __slots__ = ("fmt", "off")

    def __init__(self, off: int = 0) -> None:
        self.fmt, self.off = ["<"], off

    def align(self, a: int) -> "_Layout":
        pad = (-self.off) % a
        if pad:
            self.fmt.append(f"{pad}x")
            self.off += pad
        return self

    def u32(self, n: int = 1) -> "_Layout":
        self.align(4).fmt.append(f"{n}I")
        self.off += 4 * n
        return self

    def stamp(self) -> "_Layout":
        self.align(4).fmt.append("iI")
        self.off += 8
        return self

    def string(self, nbytes: int) -> "_Layout":
        """A string of ``nbytes`` bytes including the NUL (packed as length + 's')."""
        self.u32().fmt.append(f"{nbytes}s")
        self.off += nbytes
        return self

    def doubles(self, n: int) -> "_Layout":
        if n:
            self.align(8).fmt.append(f"{n}d")
            self.off += 8 * n
        return self

    def build(self) -> _struct.Struct:
        return _struct.Struct("".join(self.fmt))


_LAYOUTS: dict = {}


def _layout(key, make) -> _struct.Struct:
    st = _LAYOUTS.get(key)
    if st is None:
        st = _LAYOUTS[key] = make()
    return st


def _cstr(field: str, text: str) -> bytes:
    return _frame(field, text).encode() + b"\x00"


def _hdr_layout(frame: bytes) -> _Layout:
    return _Layout().stamp().string(len(frame))


_Q_CACHE: dict = {}
_E_CACHE: dict = {}


def _euler_to_quat_list(eta_row) -> list:
    """euler_to_quat(eta).tolist(), memoised (a reference horizon repeats the same few attitudes)."""
    key = tuple(eta_row)
    q = _Q_CACHE.get(key)
    if q is None:
        if len(_Q_CACHE) > 4096:
            _Q_CACHE.clear()
        q = _Q_CACHE[key] = euler_to_quat(eta_row).tolist()
    return q


def _quat_to_euler_cached(q: np.ndarray) -> np.ndarray:
    key = tuple(q.tolist())
    e = _E_CACHE.get(key)
    if e is None:
        if len(_E_CACHE) > 4096:
            _E_CACHE.clear()
        e = _E_CACHE[key] = quat_to_euler(q)
    return e


class _Slow(Exception):
    """The fast parser does not handle this buffer: use deserialize_message + *_from_msg."""


def _deserialize(data, msg_type):
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(bytes(data), msg_type)
    except Exception as e:  # noqa: BLE001 - rclpy raises several types for a bad buffer
        raise ConversionError(f"{msg_type.__name__}: malformed serialized message ({e})") from None


def _parse_header(data, frame_id: str | None) -> tuple[int, int]:
    """(t_ns, offset after the header) of a buffer starting with a std_msgs/Header; _Slow if odd."""
    if data[:2] != b"\x00\x01":
        raise _Slow
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    if n < 2 or data[15 + n] != 0 or b"\x00" in data[16:15 + n]:
        raise _Slow  # empty frame_id (ROS reads a string up to its first NUL) or not a string: the slow path names it
    if frame_id is not None:
        if data[16:15 + n] != frame_id.encode():
            raise _Slow
    return int(sec) * NS_PER_S + int(nanosec), 12 + n


def _doubles_at(data, off: int, n: int) -> tuple:
    off += (-off) % 8
    return _struct.unpack_from(f"<{n}d", data, 4 + off)


def _all_finite(vals) -> bool:
    return all(map(_isfinite, vals))


def stamp_from_cdr(data) -> int:
    """The header stamp (integer ns) of a serialized message that starts with a std_msgs/Header."""
    try:
        if data[:2] != b"\x00\x01":
            raise _Slow
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return int(sec) * NS_PER_S + int(nanosec)
    except (_Slow, _struct.error, IndexError):
        raise ConversionError("header.stamp: malformed serialized message") from None


# ---- time


def clock_to_cdr(t_ns: int) -> bytes:
    sec, nanosec = _sec_nanosec(t_ns)
    return _ENCAPS + _STAMP.pack(sec, nanosec)


def clock_from_cdr(data) -> int:
    try:
        if data[:2] != b"\x00\x01" or len(data) < 12:
            raise _Slow
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return int(sec) * NS_PER_S + int(nanosec)
    except (_Slow, _struct.error):
        return clock_from_msg(_deserialize(data, Clock))


# ---- IMU / wrench / pose / accel (header + fixed doubles)


def _fixed_layout(kind: str, frame: bytes, n: int) -> _struct.Struct:
    return _layout((kind, frame), lambda: _hdr_layout(frame).doubles(n).build())


def imu_to_cdr(t_ns: int, specific_force_body, angular_rate_body, frame_id: str = FRAME_BODY,
               accel_std: float = 0.0, gyro_std: float = 0.0) -> bytes:
    """The serialized :func:`imu_to_msg`."""
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    f = _v3vals("linear_acceleration", specific_force_body)
    w = _v3vals("angular_velocity", angular_rate_body)
    va, vg = _variance("accel_std", accel_std), _variance("gyro_std", gyro_std)
    return _ENCAPS + _fixed_layout("imu", fr, 37).pack(
        sec, nanosec, len(fr), fr, 0.0, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        *w, vg, 0.0, 0.0, 0.0, vg, 0.0, 0.0, 0.0, vg, *f, va, 0.0, 0.0, 0.0, va, 0.0, 0.0, 0.0, va)


def imu_from_cdr(data, frame_id: str | None = FRAME_BODY) -> tuple[int, np.ndarray, np.ndarray]:
    """:func:`imu_from_msg` of serialized bytes."""
    try:
        t_ns, off = _parse_header(data, frame_id)
        v = _doubles_at(data, off, 37)
        w, f = v[13:16], v[25:28]
        if not (_all_finite(w) and _all_finite(f)):
            raise _Slow
        return t_ns, np.array(f, dtype=float), np.array(w, dtype=float)
    except (_Slow, _struct.error, IndexError):
        return imu_from_msg(_deserialize(data, Imu), frame_id)


def wrench_to_cdr(t_ns: int, force, torque=(0.0, 0.0, 0.0), frame_id: str = FRAME_SURFACE) -> bytes:
    """The serialized :func:`wrench_to_msg`."""
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    f = _v3vals("wrench.force", force)
    tq = _v3vals("wrench.torque", torque)
    return _ENCAPS + _fixed_layout("wrench", fr, 6).pack(sec, nanosec, len(fr), fr, *f, *tq)


def wrench_from_cdr(data, frame_id: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    """:func:`wrench_from_msg` of serialized bytes."""
    try:
        t_ns, off = _parse_header(data, frame_id)
        v = _doubles_at(data, off, 6)
        if not _all_finite(v):
            raise _Slow
        return t_ns, np.array(v[:3], dtype=float), np.array(v[3:], dtype=float)
    except (_Slow, _struct.error, IndexError):
        return wrench_from_msg(_deserialize(data, WrenchStamped), frame_id)


def pose_to_cdr(t_ns: int, p, q_wxyz, frame_id: str = FRAME_WORLD) -> bytes:
    """The serialized :func:`pose_to_msg`."""
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    p = _vec("pose.position", p, 3)
    q = _unit_quat("pose.orientation", q_wxyz)
    return _ENCAPS + _fixed_layout("pose", fr, 7).pack(
        sec, nanosec, len(fr), fr, float(p[0]), float(p[1]), float(p[2]),
        float(q[1]), float(q[2]), float(q[3]), float(q[0]))


def pose_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    """:func:`pose_from_msg` of serialized bytes."""
    try:
        t_ns, off = _parse_header(data, frame_id)
        v = _doubles_at(data, off, 7)
        if not _all_finite(v):
            raise _Slow
        q = np.array([v[6], v[3], v[4], v[5]], dtype=float)
        if float(np.linalg.norm(q)) < 1e-6:
            raise _Slow
        return t_ns, np.array(v[:3], dtype=float), _unit_quat("pose.orientation", q)
    except (_Slow, _struct.error, IndexError):
        return pose_from_msg(_deserialize(data, PoseStamped), frame_id)


def accel_to_cdr(t_ns: int, accel_world, angular_accel=(0.0, 0.0, 0.0), frame_id: str = FRAME_WORLD) -> bytes:
    """The serialized :func:`accel_to_msg`."""
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    a = _v3vals("accel.linear", accel_world)
    b = _v3vals("accel.angular", angular_accel)
    return _ENCAPS + _fixed_layout("accel", fr, 6).pack(sec, nanosec, len(fr), fr, *a, *b)


# ---- odometry


def _odom_layout(fr: bytes, child: bytes) -> _struct.Struct:
    return _layout(("odom", fr, child), lambda: _hdr_layout(fr).string(len(child)).doubles(85).build())


def odometry_to_cdr(t_ns: int, p_world_body, q_world_body, v_world_body, omega_body,
                    pose_cov=None, twist_cov_world=None, frame_id: str = FRAME_WORLD,
                    child_frame_id: str = FRAME_BODY) -> bytes:
    """The serialized :func:`odometry_to_msg` (same checks, same arithmetic)."""
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    child = _cstr("odometry.child_frame_id", child_frame_id)
    p = _vec("odometry.pose.position", p_world_body, 3)
    q = _unit_quat("odometry.pose.orientation", q_world_body)
    v = _vec("odometry.twist.linear", v_world_body, 3)
    w = _vec("odometry.twist.angular", omega_body, 3)
    R = quat_to_matrix(q)
    qm = _unit_quat("odometry.pose.orientation", q)
    lin = _v3vals("odometry.twist.linear", R.T @ v)
    ang = _v3vals("odometry.twist.angular", w)
    pc = _vec("odometry.pose.covariance", pose_cov, 36).tolist() if pose_cov is not None else _ZERO36
    if twist_cov_world is not None:
        C = _vec("odometry.twist.covariance", twist_cov_world, 36).reshape(6, 6)
        T = np.eye(6)
        T[:3, :3] = R.T
        tc = _rotated_twist_cov(T, C)
    else:
        tc = _ZERO36
    return _ENCAPS + _odom_layout(fr, child).pack(
        sec, nanosec, len(fr), fr, len(child), child, float(p[0]), float(p[1]), float(p[2]),
        float(qm[1]), float(qm[2]), float(qm[3]), float(qm[0]), *pc, *lin, *ang, *tc)


_ZERO36 = [0.0] * 36


def odometry_from_cdr(data, frame_id: str | None = FRAME_WORLD, child_frame_id: str | None = FRAME_BODY):
    """:func:`odometry_from_msg` of serialized bytes."""
    try:
        t_ns, off = _parse_header(data, frame_id)
        off += (-off) % 4
        (n,) = _U32.unpack_from(data, 4 + off)
        if n < 2 or data[4 + off + 3 + n] != 0 or b"\x00" in data[8 + off:7 + off + n]:
            raise _Slow
        if child_frame_id is not None and data[8 + off:7 + off + n] != child_frame_id.encode():
            raise _Slow
        v = _doubles_at(data, off + 4 + n, 85)
        pose, tw = v[:7], v[43:49]
        if not (_all_finite(pose) and _all_finite(tw)):
            raise _Slow
        q = np.array([pose[6], pose[3], pose[4], pose[5]], dtype=float)
        if float(np.linalg.norm(q)) < 1e-6:
            raise _Slow
        q = _unit_quat("odometry.pose.orientation", q)
        v_world = quat_to_matrix(q) @ np.array(tw[:3], dtype=float)
        if not _all_finite(v_world.tolist()):
            raise _Slow  # R v_body overflows: the slow path names the field
        return (t_ns, np.array(pose[:3], dtype=float), q, v_world,
                np.array(tw[3:], dtype=float))
    except (_Slow, _struct.error, IndexError):
        return odometry_from_msg(_deserialize(data, Odometry), frame_id, child_frame_id)


# ---- rotors


def _names_blob(names: Sequence[str]) -> tuple:
    return tuple(nm.encode() + b"\x00" for nm in names)


def _joint_layout(fr: bytes, blobs: tuple) -> _struct.Struct:
    def make():
        lay = _hdr_layout(fr).u32()
        for b in blobs:
            lay.string(len(b))
        return lay.u32().u32().doubles(len(blobs)).u32().build()
    return _layout(("joint", fr, blobs), make)


def rotor_speeds_to_cdr(t_ns: int, speeds_hz, names: Sequence[str] | None = None, frame_id: str = FRAME_BODY) -> bytes:
    """The serialized :func:`rotor_speeds_to_msg`."""
    w, names = _rotor_inputs(speeds_hz, names)
    sec, nanosec = _sec_nanosec(t_ns)
    fr = _cstr("header.frame_id", frame_id)
    blobs = _names_blob(names)
    vals = [sec, nanosec, len(fr), fr, len(blobs)]
    for b in blobs:
        vals += (len(b), b)
    vals += (0, len(blobs))
    vals += w.tolist()
    vals.append(0)
    return _ENCAPS + _joint_layout(fr, blobs).pack(*vals)


def rotor_speeds_from_cdr(data, n: int, frame_id: str | None = None) -> tuple[int, np.ndarray]:
    """:func:`rotor_speeds_from_msg` of serialized bytes."""
    try:
        t_ns, off = _parse_header(data, frame_id)
        off += (-off) % 4
        (count,) = _U32.unpack_from(data, 4 + off)
        if count != n:
            raise _Slow
        off += 4
        index = {}
        for i in range(count):
            off += (-off) % 4
            (ln,) = _U32.unpack_from(data, 4 + off)
            if ln < 2 or data[4 + off + 3 + ln] != 0:
                raise _Slow
            index[bytes(data[8 + off:7 + off + ln]).decode()] = i
            off += 4 + ln
        off += (-off) % 4
        npos, nvel = _struct.unpack_from("<II", data, 4 + off)
        if npos != 0 or nvel != n:
            raise _Slow
        off += 8
        if n:
            off += (-off) % 8
            v = _struct.unpack_from(f"<{n}d", data, 4 + off)
            off += 8 * n
        else:
            v = ()
        (neffort,) = _U32.unpack_from(data, 4 + off)  # the effort sequence: expected empty
        if neffort != 0 or not _all_finite(v):
            raise _Slow
        order = [index[name] for name in rotor_names(n)]
        return t_ns, np.array(v, dtype=float)[order]
    except (_Slow, _struct.error, IndexError, KeyError, UnicodeDecodeError):
        return rotor_speeds_from_msg(_deserialize(data, JointState), n, frame_id)


# ---- reference horizon

_JOINTS = (JOINT_EE.encode() + b"\x00", JOINT_FORCE.encode() + b"\x00")
_POINT_VALUES = 43   # per point: 2, 14 d, 2, 12 d, 2, 12 d, sec, nanosec


def _points_layout(off: int, n: int) -> _Layout:
    lay = _Layout(off)
    for _ in range(n):
        lay.u32().doubles(14).u32().doubles(12).u32().doubles(12).stamp()
    return lay


def _horizon_layout(fr: bytes, n: int) -> _struct.Struct:
    def make():
        lay = _hdr_layout(fr).u32()
        for b in _JOINTS:
            lay.string(len(b))
        lay.u32()
        tail = _points_layout(lay.off, n)
        lay.fmt += tail.fmt[1:]
        return lay.build()
    return _layout(("horizon", fr, n), make)


def horizon_to_cdr(t0_ns: int, ref: ReferenceHorizon, frame_id: str = FRAME_WORLD) -> bytes:
    """The serialized :func:`horizon_to_msg`."""
    n, step, (P, V, A, ETA, W, WD, F) = _horizon_inputs(ref)
    sec, nanosec = _sec_nanosec(t0_ns)
    fr = _cstr("header.frame_id", frame_id)
    vals = [sec, nanosec, len(fr), fr, 2, len(_JOINTS[0]), _JOINTS[0], len(_JOINTS[1]), _JOINTS[1], n]
    zero6 = (0.0,) * 6
    for k, e in enumerate(ETA):
        q = _euler_to_quat_list(e)
        ns = k * step
        vals += (2, *P[k], q[1], q[2], q[3], q[0], *F[k], 0.0, 0.0, 0.0, 1.0,
                 2, *V[k], *W[k], *zero6, 2, *A[k], *WD[k], *zero6, ns // NS_PER_S, ns % NS_PER_S)
    return _ENCAPS + _horizon_layout(fr, n).pack(*vals)


def horizon_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[int, ReferenceHorizon]:
    """:func:`horizon_from_msg` of serialized bytes."""
    try:
        t0, off = _parse_header(data, frame_id)
        off += (-off) % 4
        (nj,) = _U32.unpack_from(data, 4 + off)
        off += 4
        if nj != 2:
            raise _Slow
        for b in _JOINTS:
            off += (-off) % 4
            (ln,) = _U32.unpack_from(data, 4 + off)
            if ln != len(b) or data[8 + off:8 + off + ln] != b:
                raise _Slow
            off += 4 + ln
        off += (-off) % 4
        (n,) = _U32.unpack_from(data, 4 + off)
        off += 4
        if n < 2:
            raise _Slow
        st = _layout(("points", off % 8, n), lambda: _points_layout(off % 8, n).build())
        if len(data) != 4 + off + st.size:
            raise _Slow
        a = np.array(st.unpack_from(data, 4 + off), dtype=float).reshape(n, _POINT_VALUES)
        if not (np.all(a[:, 0] == 2) and np.all(a[:, 15] == 2) and np.all(a[:, 28] == 2)):
            raise _Slow
        vals = a[:, [1, 2, 3, 7, 4, 5, 6, 8, 9, 10, 16, 17, 18, 19, 20, 21, 29, 30, 31, 32, 33, 34]]
        if not np.isfinite(vals).all():
            raise _Slow
        p, qwxyz, f = vals[:, 0:3].copy(), vals[:, 3:7].copy(), vals[:, 7:10].copy()
        v, w = vals[:, 10:13].copy(), vals[:, 13:16].copy()
        acc, wd = vals[:, 16:19].copy(), vals[:, 19:22].copy()
        qn = np.linalg.norm(qwxyz, axis=1)
        if np.any(qn < 1e-6):
            raise _Slow
        times = a[:, 41] + a[:, 42] * 1e-9
        steps = np.diff(times)
        if times[0] != 0.0 or not np.all(steps > 0) or np.ptp(steps) > 1e-6:
            raise _Slow
        eta = np.array([_quat_to_euler_cached(q) for q in _unit_rows(qwxyz, qn)])
        return t0, ReferenceHorizon(t0 * 1e-9, float(steps.mean()), p, v, acc, eta, w, wd, f)
    except (_Slow, _struct.error, IndexError):
        return horizon_from_msg(_deserialize(data, MultiDOFJointTrajectory), frame_id)


# ---- prediction


def path_to_cdr(t0_ns: int, T_st: float, p_world_ee, eta, frame_id: str = FRAME_WORLD) -> bytes:
    """The serialized :func:`path_to_msg`."""
    P, E = _path_arrays(p_world_ee, eta)
    step = sec_to_ns(T_st)
    sec, nanosec = _sec_nanosec(t0_ns)
    fr = _cstr("header.frame_id", frame_id)
    K = P.shape[0]

    def make():
        lay = _hdr_layout(fr).u32()
        for _ in range(K):
            lay.stamp().string(len(fr)).doubles(7)
        return lay.build()

    vals = [sec, nanosec, len(fr), fr, K]
    for k, (p, e) in enumerate(zip(P.tolist(), E.tolist())):
        if not _all_finite(p):
            _vec("pose.position", p, 3)  # raises, naming the field
        q = _unit_quat("pose.orientation", euler_to_quat(e))
        s, ns = _sec_nanosec(t0_ns + k * step)
        vals += (s, ns, len(fr), fr, *p, float(q[1]), float(q[2]), float(q[3]), float(q[0]))
    return _ENCAPS + _layout(("path", fr, K), make).pack(*vals)

__all__ = [n for n in dir() if n.endswith(("_to_msg", "_from_msg")) or n in (
    "ConversionError", "rotor_names", "stamp_to_ns", "ns_to_stamp", "sec_to_ns", "ns_to_sec", "header",
    "odometry_covariances", "stamp_from_cdr")] + [n for n in dir() if n.endswith(("_to_cdr", "_from_cdr"))]


# --------------------------------------------------------------------------- control data (aphi_msgs_doc/topics.yaml)


def rows_to_msg(rows, fields: Sequence[str]):
    """A (n, F) array of per-step rows -> std_msgs/Float64MultiArray with layout dims ``step`` and
    the comma-joined ``fields`` (so a recording names its columns); NaN is allowed (not solved)."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    a = np.asarray(rows, dtype=float).reshape(-1, len(fields))
    n, f = a.shape
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label="step", size=n, stride=n * f),
                                   MultiArrayDimension(label=",".join(fields), size=f, stride=f)], data_offset=0)
    return Float64MultiArray(layout=layout, data=a.ravel().tolist())


def rows_from_msg(msg, fields: Sequence[str]) -> np.ndarray:
    """The (n, F) rows of a :func:`rows_to_msg` message; ConversionError if its layout is not ``fields``."""
    dims = list(msg.layout.dim)
    if len(dims) != 2 or dims[0].label != "step" or dims[1].label != ",".join(fields):
        raise ConversionError(f"layout: expected dims [step, {','.join(fields)}], got "
                              f"{[d.label for d in dims]}")
    n, f = int(dims[0].size), int(dims[1].size)
    data = np.asarray(msg.data, dtype=float)
    if f != len(fields) or data.size != n * f or msg.layout.data_offset != 0:
        raise ConversionError(f"data: expected {n} x {len(fields)} values, got {data.size}")
    return data.reshape(n, f)


def rotor_failure_to_msg(t_detect_ns: int, rotor: int, measured_hz: float, names: Sequence[str]) -> JointState:
    """The rotor-failure report: JointState stamped with the detection time, the failed rotor's name
    and its measured speed (Hz) at detection."""
    if not 0 <= int(rotor) < len(names):
        raise ConversionError(f"rotor: expected an index in [0, {len(names) - 1}], got {rotor}")
    speed = float(measured_hz)
    if not math.isfinite(speed):
        raise ConversionError(f"velocity: expected a finite speed, got {speed}")
    return JointState(header=header(t_detect_ns, FRAME_BODY), name=[names[int(rotor)]], velocity=[speed])


def rotor_failure_from_msg(msg: JointState, names: Sequence[str]) -> tuple[int, int, float]:
    """(detection time ns, failed rotor 0-based, measured speed Hz) of a rotor-failure report."""
    if len(msg.name) != 1 or msg.name[0] not in names:
        raise ConversionError(f"name: expected one rotor of {list(names)}, got {list(msg.name)}")
    speed = float(msg.velocity[0]) if len(msg.velocity) == 1 else math.nan
    return stamp_to_ns(msg.header.stamp), list(names).index(msg.name[0]), speed
