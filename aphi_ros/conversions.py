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

One codec per message type: ``*_to_cdr`` / ``*_from_cdr`` map arrays to the serialized standard
message and back (the bytes of ``rclpy.serialization.serialize_message``, XCDR1 little endian, up
to the alignment padding), laid out from the type's own definition by :mod:`aphi_ros.cdr`.  The
message-object functions are that codec through rclpy: ``*_to_msg`` = ``deserialize_message`` of
``*_to_cdr``, ``*_from_msg(msg)`` = ``*_from_cdr(serialize_message(msg))``.  Diagnostics (10 Hz,
text) are the exception: built and read as message objects.  Costs and reasons: docs/CODEC.md.

Every decoder validates what it reads and raises :class:`ConversionError` (a ValueError) naming
the field for non-finite values, wrong lengths, empty or unexpected frame ids, zero quaternions and
malformed bytes; every encoder validates its inputs the same way, so a non-finite value is never
published -- unless asked with ``allow_nonfinite=True`` (imu / wrench: fault injection).
"""
from __future__ import annotations

import math
import struct
from typing import Iterable, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_base.rotation import euler_to_quat, euler_to_quat_rows, quat_to_euler, quat_to_matrix
from aphi_base.trajectory import ReferenceHorizon
from aphi_ros import cdr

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


# --------------------------------------------------------------------------- checks (inputs and decoded values)


_isfinite = math.isfinite


def _v3vals(field: str, a, finite: bool = True) -> tuple:
    """Three floats from a 3-sequence (the checks of every Vector3 input), finite unless told."""
    try:
        x, y, z = a
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError, OverflowError):
        raise ConversionError(f"{field}: expected 3 numbers, got {a!r}") from None
    if finite and not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
        raise ConversionError(f"{field}: non-finite value {[x, y, z]}")
    return x, y, z


_F8 = np.dtype(float)
_all_true = np.logical_and.reduce


def _vec(field: str, value, n: int) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == _F8 and value.shape == (n,):
        a = value.view()  # (what asarray + reshape give for it, without the two calls)
    else:
        try:
            a = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            raise ConversionError(f"{field}: expected {n} numbers, got {value!r:.200}") from None
    if a.shape != (n,):
        raise ConversionError(f"{field}: expected {n} numbers, got {a.size}")
    if not _all_true(np.isfinite(a)):
        raise ConversionError(f"{field}: non-finite value {a.tolist()}")
    return a


def _finite(field: str, vals: list, n: int | None = None) -> np.ndarray:
    """Decoded floats as an array, checked: ``n`` of them if given, all finite."""
    if n is not None and len(vals) != n:
        raise ConversionError(f"{field}: expected {n} numbers, got {len(vals)}")
    if not all(map(_isfinite, vals)):
        raise ConversionError(f"{field}: non-finite value {list(vals)}")
    return np.array(vals, dtype=float)


def _frame(field: str, frame_id: str, expected: str | None = None) -> str:
    if not isinstance(frame_id, str) or not frame_id:
        raise ConversionError(f"{field}: empty frame_id")
    if expected is not None and frame_id != expected:
        raise ConversionError(f"{field}: frame_id {frame_id!r}, expected {expected!r}")
    return frame_id


def _unit_quat(field: str, q) -> np.ndarray:
    return _normalised(field, _vec(field, q, 4))


def _normalised(field: str, q: np.ndarray) -> np.ndarray:
    """A finite float quaternion (4,) divided by its norm (ConversionError if it is ~0)."""
    n = math.sqrt(q.dot(q))  # np.linalg.norm of a float vector: sqrt of its dot with itself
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


def _xyzw(q_wxyz) -> list:
    return [float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])]


def _wxyz(q_xyzw) -> list:
    return [q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]]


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


_MAX_S = MAX_NS / NS_PER_S


def sec_to_ns(t: float) -> int:
    """Seconds (finite, >= 0) -> integer nanoseconds, rounded."""
    if type(t) is float and 0.0 <= t <= _MAX_S:  # the usual case, checked as below (NaN fails both)
        ns = int(round(t * NS_PER_S))
        if ns <= MAX_NS:
            return ns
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


# --------------------------------------------------------------------------- records (aphi_ros.cdr)


def _head(t_ns: int, frame_id: str) -> list:
    """The std_msgs/Header part of a record, [sec, nanosec, frame_id], checked."""
    sec, nanosec = _sec_nanosec(t_ns)
    return [sec, nanosec, _frame("header.frame_id", frame_id)]


def _ns(record: list) -> int:
    """The stamp (integer ns) of a record that starts with a std_msgs/Header (or is a Time)."""
    return record[0] * NS_PER_S + record[1]


def _read(layout: cdr.Layout, data) -> list:
    try:
        return layout.unpack(data)
    except cdr.Malformed as e:
        raise ConversionError(str(e)) from None


_STAMP = struct.Struct("<iI")


def stamp_from_cdr(data) -> int:
    """The header stamp (integer ns) of a serialized message that starts with a std_msgs/Header."""
    if data[:2] != b"\x00\x01" or len(data) < 12:
        raise ConversionError("header.stamp: malformed serialized message")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * NS_PER_S + nanosec


_CLOCK = cdr.layout(Clock)


def clock_to_cdr(t_ns: int) -> bytes:
    return _CLOCK.pack(list(_sec_nanosec(t_ns)))


def clock_from_cdr(data) -> int:
    return _ns(_read(_CLOCK, data))


def clock_to_msg(t_ns: int) -> Clock:
    return deserialize_message(clock_to_cdr(t_ns), Clock)


def clock_from_msg(msg: Clock) -> int:
    return stamp_to_ns(msg.clock)


# --------------------------------------------------------------------------- fixed shapes (aphi_ros.cdr.Fixed)


def _runs(fixed: cdr.Fixed, layout: cdr.Layout, paths) -> list[tuple[int, int]]:
    """(byte offset, doubles) of each field at ``paths`` (``layout.at`` names of runs of
    doubles), checked contiguous and in increasing order."""
    runs = []
    for path in paths:
        sl = layout.at[path]
        offsets = [fixed.offset((i,)) for i in range(sl.start, sl.stop)]
        after = runs[-1][0] + 8 * runs[-1][1] if runs else 0
        if offsets != list(range(offsets[0], offsets[0] + 8 * len(offsets), 8)) or offsets[0] < after:
            raise ValueError(f"{layout.msg_type.__name__}.{path}: not a run of doubles after the previous one")
        runs.append((offsets[0], len(offsets)))
    return runs


class _Template:
    """One message type with its strings and sequences of fixed lengths (a fixed frame id): the
    bytes of the record of the constant fields (``fields``) cut around the stamp and the runs of
    doubles at ``variable``; :meth:`pack` joins the constant pieces with the stamp and the runs
    given (the bytes ``Layout.encode`` writes for the same fields)."""

    def __init__(self, layout: cdr.Layout, fields: dict, variable: tuple) -> None:
        record = layout.default()
        for path, value in fields.items():
            record[layout.at[path]] = value
        fixed = cdr.Fixed(layout, record)
        if (fixed.offset((0,)), fixed.offset((1,))) != (4, 8):
            raise ValueError(f"{layout.msg_type.__name__}: no header stamp first")
        runs = _runs(fixed, layout, variable)
        cuts = [12] + [x for off, n in runs for x in (off, off + 8 * n)] + [len(fixed.data)]
        self._pieces = [fixed.data[cuts[i]:cuts[i + 1]] for i in range(0, len(cuts), 2)]
        self._runs = [struct.Struct(f"<{n}d") for _, n in runs]

    def pack(self, t_ns: int, *runs) -> bytes:
        parts = [cdr.ENCAPSULATION, _STAMP.pack(*_sec_nanosec(t_ns))]
        for piece, st, values in zip(self._pieces, self._runs, runs):
            parts += (piece, st.pack(*values))
        parts.append(self._pieces[-1])
        return b"".join(parts)


class _Reader:
    """Reading one message type of fixed shape whose strings are those of ``record`` (a frame
    id): the stamp and the doubles of the runs at ``paths``, in one unpack at fixed offsets, from
    a buffer with the record's structure (:meth:`aphi_ros.cdr.Fixed.same_structure`)."""

    def __init__(self, layout: cdr.Layout, record: list, paths: tuple) -> None:
        self.fixed = cdr.Fixed(layout, record)
        runs = _runs(self.fixed, layout, paths)
        fmt, end = ["<"], runs[0][0]
        for off, n in runs:
            fmt.append(f"{off - end}x{n}d")
            end = off + 8 * n
        self._start, self._values = runs[0][0], struct.Struct("".join(fmt))

    def read(self, data) -> tuple[int, tuple] | None:
        """(t_ns, the doubles of the runs in order), or None for a buffer of another structure."""
        if not self.fixed.same_structure(data):
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec * NS_PER_S + nanosec, self._values.unpack_from(data, self._start)


def _memo(cache: dict, limit: int, key, build, *args):
    """``cache[key]``, or ``build(*args)`` stored under ``key`` (the cache emptied first once it
    holds ``limit`` entries): the codec's memos of shapes, readers and converted blocks."""
    value = cache.get(key)
    if value is None:
        if len(cache) >= limit:
            cache.clear()
        value = cache[key] = build(*args)
    return value


_READERS: dict = {}  # (layout, frame id, paths) -> _Reader (a record of the default message with that frame)


def _reader(layout: cdr.Layout, frame_id: str, paths: tuple) -> _Reader:
    return _memo(_READERS, 64, (layout.msg_type, frame_id, paths), _new_reader, layout, frame_id, paths)


def _new_reader(layout: cdr.Layout, frame_id: str, paths: tuple) -> _Reader:
    record = layout.default()
    record[2] = frame_id
    return _Reader(layout, record, paths)


# --------------------------------------------------------------------------- IMU


_IMU = cdr.layout(Imu)
_ORIENTATION_UNKNOWN = [-1.0] + [0.0] * 8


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


def _diag3(v: float) -> list:
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def imu_to_cdr(t_ns: int, specific_force_body, angular_rate_body, frame_id: str = FRAME_BODY,
               accel_std: float = 0.0, gyro_std: float = 0.0, *, allow_nonfinite: bool = False) -> bytes:
    """IMU sample -> sensor_msgs/Imu (no orientation: orientation_covariance[0] = -1).

    ``allow_nonfinite``: a NaN / inf sample is encoded as it is (fault injection), not refused."""
    head = _head(t_ns, frame_id)
    f = _v3vals("linear_acceleration", specific_force_body, not allow_nonfinite)
    w = _v3vals("angular_velocity", angular_rate_body, not allow_nonfinite)
    va, vg = _variance("accel_std", accel_std), _variance("gyro_std", gyro_std)
    return _IMU.encode({"header": head, "orientation_covariance": _ORIENTATION_UNKNOWN,
                        "angular_velocity": w, "angular_velocity_covariance": _diag3(vg),
                        "linear_acceleration": f, "linear_acceleration_covariance": _diag3(va)})


_IMU_RUNS = ("angular_velocity", "linear_acceleration")


def imu_from_cdr(data, frame_id: str | None = FRAME_BODY) -> tuple[int, np.ndarray, np.ndarray]:
    """sensor_msgs/Imu -> (t_ns, specific force in F_B (m/s^2), angular rate in F_B (rad/s)).

    A buffer in the frame asked for is read at fixed offsets (:class:`_Reader`); one that is not,
    or has a non-finite value, through the record (its error)."""
    got = _reader(_IMU, frame_id, _IMU_RUNS).read(data) if frame_id else None
    if got is not None and all(map(_isfinite, got[1])):
        v = got[1]
        return got[0], np.array(v[3:]), np.array(v[:3])
    r = _read(_IMU, data)
    _frame("imu.header.frame_id", r[2], frame_id)
    f = _finite("imu.linear_acceleration", r[_IMU.at["linear_acceleration"]])
    w = _finite("imu.angular_velocity", r[_IMU.at["angular_velocity"]])
    return _ns(r), f, w


def imu_to_msg(t_ns: int, specific_force_body, angular_rate_body, frame_id: str = FRAME_BODY,
               accel_std: float = 0.0, gyro_std: float = 0.0) -> Imu:
    return deserialize_message(imu_to_cdr(t_ns, specific_force_body, angular_rate_body, frame_id,
                                          accel_std, gyro_std), Imu)


def imu_from_msg(msg: Imu, frame_id: str | None = FRAME_BODY) -> tuple[int, np.ndarray, np.ndarray]:
    return imu_from_cdr(serialize_message(msg), frame_id)


# --------------------------------------------------------------------------- pose / wrench / accel


_POSE = cdr.layout(PoseStamped)
_WRENCH = cdr.layout(WrenchStamped)
_ACCEL = cdr.layout(AccelStamped)


def _pose_record(t_ns: int, p, q_wxyz, frame_id: str) -> list:
    head = _head(t_ns, frame_id)
    p = _vec("pose.position", p, 3)
    return head + p.tolist() + _xyzw(_unit_quat("pose.orientation", q_wxyz))


_POSE_RUNS = ("pose.position", "pose.orientation")


def _pose_values(r: list, frame_id: str | None) -> tuple[int, np.ndarray, np.ndarray]:
    _frame("pose.header.frame_id", r[2], frame_id)
    p = _finite("pose.position", r[_POSE.at["pose.position"]])
    return _ns(r), p, _unit_quat("pose.orientation", _wxyz(r[_POSE.at["pose.orientation"]]))


def pose_to_cdr(t_ns: int, p, q_wxyz, frame_id: str = FRAME_WORLD) -> bytes:
    return _POSE.pack(_pose_record(t_ns, p, q_wxyz, frame_id))


def pose_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    """geometry_msgs/PoseStamped -> (t_ns, p (3,), q [w, x, y, z] normalised); a buffer in the
    frame asked for read at fixed offsets (:class:`_Reader`), the same checks."""
    got = _reader(_POSE, frame_id, _POSE_RUNS).read(data) if frame_id else None
    if got is not None and all(map(_isfinite, got[1])):
        v = got[1]
        return got[0], np.array(v[:3]), _normalised("pose.orientation", np.array(_wxyz(v[3:])))
    return _pose_values(_read(_POSE, data), frame_id)


def pose_to_msg(t_ns: int, p, q_wxyz, frame_id: str = FRAME_WORLD) -> PoseStamped:
    return deserialize_message(pose_to_cdr(t_ns, p, q_wxyz, frame_id), PoseStamped)


def pose_from_msg(msg: PoseStamped, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    return pose_from_cdr(serialize_message(msg), frame_id)


def wrench_to_cdr(t_ns: int, force, torque=(0.0, 0.0, 0.0), frame_id: str = FRAME_SURFACE, *,
                  allow_nonfinite: bool = False) -> bytes:
    """Force (N), torque (N m) -> geometry_msgs/WrenchStamped; ``allow_nonfinite`` as imu_to_cdr."""
    head = _head(t_ns, frame_id)
    f = _v3vals("wrench.force", force, not allow_nonfinite)
    tq = _v3vals("wrench.torque", torque, not allow_nonfinite)
    return _WRENCH.encode({"header": head, "wrench.force": f, "wrench.torque": tq})


_WRENCH_RUNS = ("wrench.force", "wrench.torque")


def wrench_from_cdr(data, frame_id: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    """geometry_msgs/WrenchStamped -> (t_ns, force (N), torque (N m)) in ``header.frame_id``; a
    buffer in the frame asked for read at fixed offsets (:class:`_Reader`), the same checks."""
    got = _reader(_WRENCH, frame_id, _WRENCH_RUNS).read(data) if frame_id else None
    if got is not None and all(map(_isfinite, got[1])):
        v = got[1]
        return got[0], np.array(v[:3]), np.array(v[3:])
    r = _read(_WRENCH, data)
    _frame("wrench.header.frame_id", r[2], frame_id)
    return (_ns(r), _finite("wrench.force", r[_WRENCH.at["wrench.force"]]),
            _finite("wrench.torque", r[_WRENCH.at["wrench.torque"]]))


def wrench_to_msg(t_ns: int, force, torque=(0.0, 0.0, 0.0), frame_id: str = FRAME_SURFACE) -> WrenchStamped:
    return deserialize_message(wrench_to_cdr(t_ns, force, torque, frame_id), WrenchStamped)


def wrench_from_msg(msg: WrenchStamped, frame_id: str | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    return wrench_from_cdr(serialize_message(msg), frame_id)


def accel_to_cdr(t_ns: int, accel_world, angular_accel=(0.0, 0.0, 0.0), frame_id: str = FRAME_WORLD) -> bytes:
    head = _head(t_ns, frame_id)
    a, b = _v3vals("accel.linear", accel_world), _v3vals("accel.angular", angular_accel)
    return _ACCEL.encode({"header": head, "accel.linear": a, "accel.angular": b})


def accel_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    r = _read(_ACCEL, data)
    _frame("accel.header.frame_id", r[2], frame_id)
    return (_ns(r), _finite("accel.linear", r[_ACCEL.at["accel.linear"]]),
            _finite("accel.angular", r[_ACCEL.at["accel.angular"]]))


def accel_to_msg(t_ns: int, accel_world, angular_accel=(0.0, 0.0, 0.0), frame_id: str = FRAME_WORLD) -> AccelStamped:
    return deserialize_message(accel_to_cdr(t_ns, accel_world, angular_accel, frame_id), AccelStamped)


def accel_from_msg(msg: AccelStamped, frame_id: str | None = FRAME_WORLD) -> tuple[int, np.ndarray, np.ndarray]:
    return accel_from_cdr(serialize_message(msg), frame_id)


# --------------------------------------------------------------------------- odometry


_ODOM = cdr.layout(Odometry)
_ZERO36 = [0.0] * 36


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


_EYE6 = np.eye(6)


class _OdometryShape:
    """The odometries of one (frame, child frame): the constant fields laid out once
    (:class:`_Template`, the bytes of ``Layout.encode``) and a :class:`_Reader` of the stamp and
    the 13 numbers of the pose and twist of a buffer with these frames."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        self.template = _Template(_ODOM, {"header.frame_id": frame_id, "child_frame_id": child_frame_id},
                                  ("pose.pose.position", "pose.pose.orientation", "pose.covariance",
                                   "twist.twist.linear", "twist.twist.angular", "twist.covariance"))
        record = _ODOM.default()
        record[2], record[_ODOM.at["child_frame_id"]] = frame_id, child_frame_id
        self.reader = _Reader(_ODOM, record, ("pose.pose.position", "pose.pose.orientation",
                                              "twist.twist.linear", "twist.twist.angular"))


_ODOM_SHAPES: dict = {}  # (frame, child frame) -> _OdometryShape


def _odometry_shape(frame_id: str, child_frame_id: str) -> _OdometryShape:
    return _memo(_ODOM_SHAPES, 64, (frame_id, child_frame_id), _OdometryShape, frame_id, child_frame_id)


def odometry_to_cdr(t_ns: int, p_world_body, q_world_body, v_world_body, omega_body,
                    pose_cov=None, twist_cov_world=None, frame_id: str = FRAME_WORLD,
                    child_frame_id: str = FRAME_BODY) -> bytes:
    """Body state -> nav_msgs/Odometry (twist in the body frame, REP 105).

    ``pose_cov``: 6x6 over [position in F_W, rotation about the F_W axes]; ``twist_cov_world``:
    6x6 over [v in F_W, omega in F_B]; the velocity block is rotated into F_B.
    """
    _head(t_ns, frame_id)
    child = _frame("odometry.child_frame_id", child_frame_id)
    p = _vec("odometry.pose.position", p_world_body, 3)
    q = _unit_quat("odometry.pose.orientation", q_world_body)
    v = _vec("odometry.twist.linear", v_world_body, 3)
    w = _vec("odometry.twist.angular", omega_body, 3)
    R = quat_to_matrix(q)
    q_unit = q / math.sqrt(q.dot(q))  # _unit_quat of the unit q (as it was written: the same floats)
    v_body = (R.T @ v).tolist()
    if not all(map(_isfinite, v_body)):
        raise ConversionError(f"odometry.twist.linear: non-finite value {v_body}")
    pc = _ZERO36 if pose_cov is None else _vec("odometry.pose.covariance", pose_cov, 36).tolist()
    tc = _ZERO36
    if twist_cov_world is not None:
        C = _vec("odometry.twist.covariance", twist_cov_world, 36).reshape(6, 6)
        T = _EYE6.copy()
        T[:3, :3] = R.T
        tc = _rotated_twist_cov(T, C)
    return _odometry_shape(frame_id, child).template.pack(t_ns, p.tolist(), _xyzw(q_unit), pc, v_body,
                                                          w.tolist(), tc)


def odometry_from_cdr(data, frame_id: str | None = FRAME_WORLD, child_frame_id: str | None = FRAME_BODY):
    """nav_msgs/Odometry -> (t_ns, p_world_body, q_world_body [w,x,y,z], v_world_body, omega_body).

    A buffer with the frames asked for is read at the fixed offsets of its :class:`_OdometryShape`;
    any other as a record; the same checks either way."""
    shape = _ODOM_SHAPES.get((frame_id, child_frame_id)) if frame_id and child_frame_id else None
    got = shape.reader.read(data) if shape is not None else None
    if got is not None:
        t_ns, v = got
        p, q_xyzw, v_body, w = v[:3], v[3:7], v[7:10], v[10:]
    else:
        r, at = _read(_ODOM, data), _ODOM.at
        _frame("odometry.header.frame_id", r[2], frame_id)
        _frame("odometry.child_frame_id", r[at["child_frame_id"]], child_frame_id)
        if frame_id and child_frame_id:
            _odometry_shape(frame_id, child_frame_id)  # the next one of these frames: read directly
        t_ns, p, q_xyzw = _ns(r), r[at["pose.pose.position"]], r[at["pose.pose.orientation"]]
        v_body, w = r[at["twist.twist.linear"]], r[at["twist.twist.angular"]]
    p = _finite("odometry.pose.position", p)
    q_wxyz = _wxyz(q_xyzw)
    q = (_normalised("odometry.pose.orientation", np.array(q_wxyz)) if all(map(_isfinite, q_wxyz))
         else _unit_quat("odometry.pose.orientation", q_wxyz))
    v_body = _finite("odometry.twist.linear", v_body)
    w = _finite("odometry.twist.angular", w)
    return t_ns, p, q, _world_velocity(quat_to_matrix(q), v_body), w


def odometry_covariances(msg: Odometry) -> tuple[np.ndarray, np.ndarray]:
    """(pose covariance 6x6, twist covariance 6x6 in the child frame) of an Odometry."""
    r = _read(_ODOM, serialize_message(msg))
    return (_finite("odometry.pose.covariance", r[_ODOM.at["pose.covariance"]]).reshape(6, 6),
            _finite("odometry.twist.covariance", r[_ODOM.at["twist.covariance"]]).reshape(6, 6))


def odometry_to_msg(t_ns: int, p_world_body, q_world_body, v_world_body, omega_body,
                    pose_cov=None, twist_cov_world=None, frame_id: str = FRAME_WORLD,
                    child_frame_id: str = FRAME_BODY) -> Odometry:
    return deserialize_message(odometry_to_cdr(t_ns, p_world_body, q_world_body, v_world_body, omega_body,
                                               pose_cov, twist_cov_world, frame_id, child_frame_id), Odometry)


def odometry_from_msg(msg: Odometry, frame_id: str | None = FRAME_WORLD, child_frame_id: str | None = FRAME_BODY):
    return odometry_from_cdr(serialize_message(msg), frame_id, child_frame_id)


# --------------------------------------------------------------------------- rotors


_JOINTS = cdr.layout(JointState)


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


def rotor_speeds_to_cdr(t_ns: int, speeds_hz, names: Sequence[str] | None = None, frame_id: str = FRAME_BODY) -> bytes:
    """Rotor speeds (Hz) -> sensor_msgs/JointState (velocity in Hz; position/effort empty)."""
    w, names = _rotor_inputs(speeds_hz, names)
    return _JOINTS.encode({"header": _head(t_ns, frame_id), "name": names, "velocity": w.tolist()})


class RotorSpeedsCdr:
    """:func:`rotor_speeds_to_cdr` for fixed rotor names and frame, several times cheaper: the same
    bytes, the names and frame checked and laid out once (the rotorcraft publishes T_s / dt
    JointStates per period).  ``cdr(t_ns, speeds_hz)``: the speeds (n,) checked as there
    (n numbers, finite; ConversionError otherwise)."""

    def __init__(self, names: Sequence[str], frame_id: str = FRAME_BODY) -> None:
        n = len(names)
        ref = rotor_speeds_to_cdr(0, np.zeros(n), names, frame_id)  # checks the names and frame
        # JointState: header (stamp, frame_id), name, position (empty), velocity (n doubles, the
        # last 8 n bytes before effort's empty length), effort (empty): all but the stamp and the
        # speeds is fixed for fixed names
        self.n = n
        self._middle = ref[12:len(ref) - 4 - 8 * n]
        self._tail = ref[len(ref) - 4:]
        self._speeds = struct.Struct(f"<{n}d")

    def cdr(self, t_ns: int, speeds_hz) -> bytes:
        sec, nanosec = _sec_nanosec(t_ns)
        try:
            w = [float(v) for v in speeds_hz]
        except (TypeError, ValueError, OverflowError):
            raise ConversionError(f"joint_state.velocity: expected numbers, got {speeds_hz!r:.200}") from None
        if len(w) != self.n:
            raise ConversionError(f"joint_state.velocity: expected {self.n} numbers, got {len(w)}")
        if not all(map(_isfinite, w)):
            raise ConversionError(f"joint_state.velocity: non-finite value {w}")
        return b"".join((cdr.ENCAPSULATION, _STAMP.pack(sec, nanosec), self._middle, self._speeds.pack(*w),
                         self._tail))

    def read(self, data) -> tuple[int, np.ndarray]:
        """:func:`rotor_speeds_from_cdr` (any frame): (t_ns, speeds (n,) Hz); a message laid out as
        this writer writes it (the same names in the same order, the same frame) is read directly,
        any other through the general reader (same result, same errors)."""
        middle, n = self._middle, self.n
        if (len(data) == 16 + len(middle) + 8 * n and data[:4] == cdr.ENCAPSULATION
                and data[12:12 + len(middle)] == middle and data[-4:] == self._tail):
            sec, nanosec = _STAMP.unpack_from(data, 4)
            w = self._speeds.unpack_from(data, 12 + len(middle))
            if all(map(_isfinite, w)):
                return sec * NS_PER_S + nanosec, np.array(w)
        return rotor_speeds_from_cdr(data, n)


class ImuCdr:
    """:func:`imu_to_cdr` of a fixed frame and noise (the simulator's 1 kHz samples): same bytes,
    same checks of the sample, the constant fields laid out once."""

    def __init__(self, frame_id: str = FRAME_BODY, accel_std: float = 0.0, gyro_std: float = 0.0) -> None:
        va, vg = _variance("accel_std", accel_std), _variance("gyro_std", gyro_std)
        self._t = _Template(_IMU, {"header.frame_id": _frame("header.frame_id", frame_id),
                                   "orientation_covariance": _ORIENTATION_UNKNOWN,
                                   "angular_velocity_covariance": _diag3(vg),
                                   "linear_acceleration_covariance": _diag3(va)},
                            ("angular_velocity", "linear_acceleration"))

    def cdr(self, t_ns: int, specific_force_body, angular_rate_body) -> bytes:
        return self._t.pack(t_ns, _v3vals("angular_velocity", angular_rate_body),
                            _v3vals("linear_acceleration", specific_force_body))


class WrenchCdr:
    """:func:`wrench_to_cdr` of a fixed frame: same bytes, same checks, laid out once."""

    def __init__(self, frame_id: str) -> None:
        self._t = _Template(_WRENCH, {"header.frame_id": _frame("header.frame_id", frame_id)},
                            ("wrench.force", "wrench.torque"))

    def cdr(self, t_ns: int, force, torque=(0.0, 0.0, 0.0)) -> bytes:
        return self._t.pack(t_ns, _v3vals("wrench.force", force), _v3vals("wrench.torque", torque))


def rotor_speeds_from_cdr(data, n: int, frame_id: str | None = None) -> tuple[int, np.ndarray]:
    """sensor_msgs/JointState -> (t_ns, speeds (n,) Hz ordered rotor1..rotorN, whatever the msg order)."""
    r = _read(_JOINTS, data)
    _frame("joint_state.header.frame_id", r[2], frame_id)
    names = r[_JOINTS.at["name"]]
    if len(names) != n:
        raise ConversionError(f"joint_state.name: expected {n} rotors, got {len(names)}")
    v = _finite("joint_state.velocity", r[_JOINTS.at["velocity"]], n)
    index = {name: i for i, name in enumerate(names)}
    try:
        order = [index[name] for name in rotor_names(n)]
    except KeyError as e:
        raise ConversionError(f"joint_state.name: missing {e.args[0]!r} (got {names})") from None
    return _ns(r), v[order]


def rotor_speeds_to_msg(t_ns: int, speeds_hz, names: Sequence[str] | None = None, frame_id: str = FRAME_BODY) -> JointState:
    return deserialize_message(rotor_speeds_to_cdr(t_ns, speeds_hz, names, frame_id), JointState)


def rotor_speeds_from_msg(msg: JointState, n: int, frame_id: str | None = None) -> tuple[int, np.ndarray]:
    return rotor_speeds_from_cdr(serialize_message(msg), n, frame_id)


# --------------------------------------------------------------------------- reference horizon


_HORIZON = cdr.layout(MultiDOFJointTrajectory)
_HORIZON_ARRAYS = ("p_world_ee", "v_world_ee", "a_world_ee", "eta", "omega_body", "omega_dot_body",
                   "f_contact_surface")
_ZERO6 = [0.0] * 6
_IDENTITY_XYZW = [0.0, 0.0, 0.0, 1.0]
_HORIZON_COLUMNS = (  # columns of horizon_from_cdr's per-point rows, in the order they are checked
    ("transforms[0].translation", slice(0, 3)), ("velocities[0].linear", slice(10, 13)),
    ("accelerations[0].linear", slice(16, 19)), ("transforms[0].rotation", slice(3, 7)),
    ("velocities[0].angular", slice(13, 16)), ("accelerations[0].angular", slice(19, 22)),
    ("transforms[1].translation", slice(7, 10)))
_Q_CACHE: dict = {}
_E_CACHE: dict = {}


def _euler_to_quat_list(eta_row) -> list:
    """euler_to_quat(eta).tolist(), memoised (a reference horizon repeats the same few attitudes)."""
    return _memo(_Q_CACHE, 4097, tuple(eta_row), _quat_list_of, eta_row)


def _quat_list_of(eta_row) -> list:
    return euler_to_quat(eta_row).tolist()


def _quat_to_euler_cached(q: np.ndarray) -> np.ndarray:
    return _memo(_E_CACHE, 4097, tuple(q.tolist()), quat_to_euler, q)


def _horizon_inputs(ref: ReferenceHorizon) -> tuple[int, int, list]:
    """(points N+1, step ns, the arrays of _HORIZON_ARRAYS, float64 (N+1, 3)), checked: every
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
    return n, step, arrays


def _horizon_record(head: list, P, Q, F, V, W, A, WD, times) -> list:
    """The MultiDOFJointTrajectory record of a horizon: rows (lists) of positions, quaternions
    [w, x, y, z], forces, velocities, rates, accelerations, angular accelerations and the points'
    (sec, nanosec); records in .msg field order (transforms, velocities, accelerations, time)."""
    points = [[[P[k] + [q[1], q[2], q[3], q[0]], F[k] + _IDENTITY_XYZW], [V[k] + W[k], _ZERO6],
               [A[k] + WD[k], _ZERO6], *times[k]] for k, q in enumerate(Q)]
    return head + [[JOINT_EE, JOINT_FORCE], points]


class _HorizonShape:
    """The horizons of n points in one frame (joints end_effector and contact_force) as a
    :class:`aphi_ros.cdr.Fixed` template: the 22 numbers of a point that the codec writes and
    reads (columns as horizon_from_cdr's rows: transforms[0] translation and rotation x, y, z, w,
    transforms[1].translation, velocities[0], accelerations[0]) at fixed places; joint 1's
    rotation (identity), velocity and acceleration (zero) are the template's."""

    def __init__(self, n: int, frame_id: str) -> None:
        zeros = [[0.0] * 3] * n
        record = _horizon_record([0, 0, frame_id], zeros, [[1.0, 0.0, 0.0, 0.0]] * n, zeros, zeros, zeros,
                                 zeros, zeros, [(0, 0)] * n)
        self.fixed = cdr.Fixed(_HORIZON, record)
        pt = _HORIZON.at["points"]
        cols = [(0, 0, m) for m in range(7)] + [(0, 1, m) for m in range(3)] + [
            (1, 0, m) for m in range(6)] + [(2, 0, m) for m in range(6)]
        self.values = self.fixed.index([[(pt, k) + c for c in cols] for k in range(n)], 8)
        self.times = self.fixed.index([[(pt, k, 3), (pt, k, 4)] for k in range(n)], 4)
        self._count64 = (len(self.fixed.data) - 4) // 8
        self._time_rows: dict = {}  # step ns -> the template's bytes with those times

    def pack(self, t0_ns: int, step: int, M: np.ndarray) -> bytes:
        """The bytes of a horizon of rows M (n, 22) at t0 with points k step ns apart (checked)."""
        buf = bytearray(_memo(self._time_rows, 16, step, self._with_times, step, len(M)))
        _STAMP.pack_into(buf, 4, *_sec_nanosec(t0_ns))
        np.frombuffer(buf, dtype="<f8", offset=4, count=self._count64)[self.values] = M
        return bytes(buf)

    def _with_times(self, step: int, n: int) -> bytes:
        """The template with the time_from_start of its n points k step ns apart."""
        buf = bytearray(self.fixed.data)
        ns = np.arange(n, dtype=np.int64) * step
        np.frombuffer(buf, dtype="<u4", offset=4, count=(len(buf) - 4) // 4)[self.times] = np.stack(
            [ns // NS_PER_S, ns % NS_PER_S], axis=1)
        return bytes(buf)

    def read(self, data) -> tuple[int, np.ndarray, np.ndarray]:
        """(t0_ns, rows (n, 22), time_from_start (n,) s) of a buffer of this shape."""
        sec, nanosec = _STAMP.unpack_from(data, 4)
        a = np.frombuffer(data, dtype="<f8", offset=4, count=self._count64)[self.values]
        words = (len(data) - 4) // 4
        secs = np.frombuffer(data, dtype="<i4", offset=4, count=words)[self.times[:, 0]]
        nanos = np.frombuffer(data, dtype="<u4", offset=4, count=words)[self.times[:, 1]]
        return sec * NS_PER_S + nanosec, a, secs + nanos * 1e-9


_HORIZON_SHAPES: dict = {}   # (points, frame id) -> _HorizonShape
_HORIZON_READS: dict = {}    # (bytes, frame id asked) -> _HorizonShape of buffers of that length


def _horizon_shape(n: int, frame_id: str) -> _HorizonShape:
    shape = _HORIZON_SHAPES.get((n, frame_id))
    if shape is None:
        if len(_HORIZON_SHAPES) >= 64:
            _HORIZON_SHAPES.clear()
            _HORIZON_READS.clear()
        shape = _HORIZON_SHAPES[(n, frame_id)] = _HorizonShape(n, frame_id)
    return shape


def horizon_to_cdr(t0_ns: int, ref: ReferenceHorizon, frame_id: str = FRAME_WORLD) -> bytes:
    """ReferenceHorizon -> MultiDOFJointTrajectory (joints end_effector and contact_force).

    The numbers go into the :class:`_HorizonShape` template of (N+1, frame) (the bytes of the
    general record encoder, :func:`_horizon_record`, for the same horizon)."""
    n, step, (P, V, A, ETA, W, WD, F) = _horizon_inputs(ref)
    _head(t0_ns, frame_id)
    Q = np.array([_euler_to_quat_list(row) for row in ETA.tolist()])
    M = np.concatenate([P, Q[:, 1:], Q[:, :1], F, V, W, A, WD], axis=1)
    return _horizon_shape(n, frame_id).pack(t0_ns, step, M)


def _horizon_rows(data, frame_id: str | None) -> tuple[int, np.ndarray, np.ndarray]:
    """(t0_ns, rows (n, 22), time_from_start (n,) s) of a serialized horizon read as a record,
    its frame, joint names and points checked (the general reader, for any shape)."""
    r = _read(_HORIZON, data)
    _frame("horizon.header.frame_id", r[2], frame_id)
    names = r[_HORIZON.at["joint_names"]]
    if names != [JOINT_EE, JOINT_FORCE]:
        raise ConversionError(f"horizon.joint_names: expected {[JOINT_EE, JOINT_FORCE]}, got {names}")
    points = r[_HORIZON.at["points"]]
    if len(points) < 2:
        raise ConversionError(f"horizon.points: expected at least 2 points, got {len(points)}")
    rows, times = [], []
    for k, (tfs, vels, accs, sec, nanosec) in enumerate(points):
        if len(tfs) != 2 or len(vels) != 2 or len(accs) != 2:
            raise ConversionError(f"horizon.points[{k}]: expected 2 transforms, velocities and accelerations")
        rows.append(tfs[0] + tfs[1][:3] + vels[0] + accs[0])
        times.append(sec + nanosec * 1e-9)
    key = (len(data), frame_id)
    if key not in _HORIZON_READS and len(data) == len(_horizon_shape(len(points), r[2]).fixed.data):
        _HORIZON_READS[key] = _horizon_shape(len(points), r[2])  # the next buffer of this length: read directly
    return _ns(r), np.array(rows, dtype=float), np.array(times)


def horizon_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[int, ReferenceHorizon]:
    """MultiDOFJointTrajectory -> (t0_ns, ReferenceHorizon); T_st from the points' time_from_start.

    A buffer of a shape read before (the same length, frame, joint names and point structure) is
    read directly from its :class:`_HorizonShape`; any other as a record; the same checks follow."""
    shape = _HORIZON_READS.get((len(data), frame_id))
    if shape is not None and shape.fixed.same_structure(data):
        t0, a, times = shape.read(data)
    else:
        t0, a, times = _horizon_rows(data, frame_id)
    return t0, _horizon_of_rows(t0, a, times)


_ETA_OF_ROTATIONS: dict = {}  # bytes of a horizon's rotations (n, 4) [w, x, y, z] -> its eta (n, 3)
_STEP_OF_TIMES: dict = {}     # bytes of a horizon's time_from_start (n,) -> its T_st


def _eta_of_rotations(Q: np.ndarray) -> np.ndarray:
    """The ZYX angles (n, 3) of a horizon's rotations Q (n, 4) [w, x, y, z]; a zero quaternion is an error."""
    qn = np.linalg.norm(Q, axis=1)
    if np.any(qn < 1e-6):
        raise ConversionError(f"horizon.points[{int(np.argmin(qn))}].transforms[0].rotation: zero quaternion")
    return np.array([_quat_to_euler_cached(q) for q in _unit_rows(Q, qn)])


def _step_of_times(times: np.ndarray) -> float:
    """T_st (s) of a horizon's time_from_start (n,) s, which must be k T_st."""
    steps = np.diff(times)
    if times[0] != 0.0 or not np.all(steps > 0) or np.ptp(steps) > 1e-6:
        raise ConversionError(f"horizon.points.time_from_start: expected k T_st, got {times.tolist()}")
    return float(steps.mean())


def _horizon_of_rows(t0: int, a: np.ndarray, times: np.ndarray) -> ReferenceHorizon:
    """The ReferenceHorizon of a horizon's rows (n, 22) and time_from_start (n,) s, checked:
    finite, no zero quaternion, times k T_st.  A block of rotations or of times seen before (a
    sliding horizon repeats them) is not converted or checked again: its result is remembered."""
    ok = np.isfinite(a)
    if not ok.all():
        for name, cols in _HORIZON_COLUMNS:
            bad = ~ok[:, cols].all(axis=1)
            if bad.any():
                raise ConversionError(f"horizon.points[{int(np.argmax(bad))}].{name}: non-finite value")
    Q = a[:, [6, 3, 4, 5]]
    eta = _memo(_ETA_OF_ROTATIONS, 256, Q.tobytes(), _eta_of_rotations, Q)
    T_st = _memo(_STEP_OF_TIMES, 256, times.tobytes(), _step_of_times, times)
    return ReferenceHorizon(t0 * 1e-9, T_st, a[:, 0:3].copy(), a[:, 10:13].copy(), a[:, 16:19].copy(),
                            eta.copy(), a[:, 13:16].copy(), a[:, 19:22].copy(), a[:, 7:10].copy())


def horizon_first_point_from_cdr(data, frame_id: str | None = FRAME_WORLD):
    """(p, v, eta, f) of point 0 of a serialized horizon (validated as by horizon_from_cdr)."""
    _, ref = horizon_from_cdr(data, frame_id)
    return ref.p_world_ee[0], ref.v_world_ee[0], ref.eta[0], ref.f_contact_surface[0]


def horizon_to_msg(t0_ns: int, ref: ReferenceHorizon, frame_id: str = FRAME_WORLD) -> MultiDOFJointTrajectory:
    return deserialize_message(horizon_to_cdr(t0_ns, ref, frame_id), MultiDOFJointTrajectory)


def horizon_from_msg(msg: MultiDOFJointTrajectory, frame_id: str | None = FRAME_WORLD) -> tuple[int, ReferenceHorizon]:
    return horizon_from_cdr(serialize_message(msg), frame_id)


# --------------------------------------------------------------------------- prediction


_PATH = cdr.layout(Path)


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


class _PathShape:
    """The paths of K poses in one frame as a :class:`aphi_ros.cdr.Fixed` template: each pose's
    stamp (sec, nanosec) and its seven numbers (position, orientation x, y, z, w) at fixed places."""

    def __init__(self, k: int, frame_id: str) -> None:
        pose = [0, 0, frame_id] + [0.0] * 6 + [1.0]
        self.fixed = cdr.Fixed(_PATH, [0, 0, frame_id, [pose] * k])
        i = _PATH.at["poses"]
        self.values = self.fixed.index([[(i, j, m) for m in range(3, 10)] for j in range(k)], 8)
        self.stamps = self.fixed.index([[(i, j, 0), (i, j, 1)] for j in range(k)], 4)

    def pack(self, t0_ns: int, step: int, M: np.ndarray) -> bytes:
        """The bytes of a path of rows M (K, 7) stamped t0 + k step (checked by the caller)."""
        buf = bytearray(self.fixed.data)
        _STAMP.pack_into(buf, 4, *_sec_nanosec(t0_ns))
        np.frombuffer(buf, dtype="<f8", offset=4, count=(len(buf) - 4) // 8)[self.values] = M
        ns = t0_ns + np.arange(len(M), dtype=np.int64) * step
        stamps = np.stack([ns // NS_PER_S, ns % NS_PER_S], axis=1)
        np.frombuffer(buf, dtype="<u4", offset=4, count=(len(buf) - 4) // 4)[self.stamps] = stamps
        return bytes(buf)


_PATH_SHAPES: dict = {}  # (poses, frame id) -> _PathShape


def path_to_cdr(t0_ns: int, T_st: float, p_world_ee, eta, frame_id: str = FRAME_WORLD) -> bytes:
    """Predicted end-effector poses (K, 3) + ZYX angles (K, 3) -> nav_msgs/Path at t0 + k T_st.

    The quaternions are euler_to_quat_rows of the angles (euler_to_quat per row, vectorised),
    normalised as _unit_quat does; the numbers go into the :class:`_PathShape` template of
    (K, frame) (the bytes of the general record encoder, :func:`_path_record`).  Positions that
    are not finite or stamps beyond the int32 seconds: the record encoder's error."""
    P, E = _path_arrays(p_world_ee, eta)
    step = sec_to_ns(T_st)
    _head(t0_ns, frame_id)
    if not np.isfinite(P).all() or t0_ns + (len(P) - 1) * step > MAX_NS:
        _path_record(t0_ns, step, P, E, frame_id)  # raises the error naming the pose and field
    Q = euler_to_quat_rows(E)
    Q = Q / np.sqrt(((Q[:, 0] * Q[:, 0] + Q[:, 1] * Q[:, 1]) + Q[:, 2] * Q[:, 2]) + Q[:, 3] * Q[:, 3])[:, None]
    shape = _memo(_PATH_SHAPES, 64, (len(P), frame_id), _PathShape, len(P), frame_id)
    return shape.pack(t0_ns, step, np.concatenate([P, Q[:, 1:], Q[:, :1]], axis=1))


def _path_record(t0_ns: int, step: int, P: np.ndarray, E: np.ndarray, frame_id: str) -> list:
    """The nav_msgs/Path record of poses P and angles E (K, 3), stamped t0 + k step, every pose
    checked (the general encoder: the reference of path_to_cdr's template)."""
    poses = [_pose_record(t0_ns + k * step, P[k], euler_to_quat(E[k]), frame_id) for k in range(len(P))]
    return _head(t0_ns, frame_id) + [poses]


def path_from_cdr(data, frame_id: str | None = FRAME_WORLD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """nav_msgs/Path -> (stamps ns (K,), positions (K, 3), quaternions (K, 4))."""
    r = _read(_PATH, data)
    _frame("path.header.frame_id", r[2], frame_id)
    poses = r[_PATH.at["poses"]]
    if not poses:
        raise ConversionError("path.poses: empty path")
    rows = [_pose_values(p, frame_id) for p in poses]
    return (np.array([x[0] for x in rows]), np.array([x[1] for x in rows]), np.array([x[2] for x in rows]))


def path_to_msg(t0_ns: int, T_st: float, p_world_ee, eta, frame_id: str = FRAME_WORLD) -> Path:
    return deserialize_message(path_to_cdr(t0_ns, T_st, p_world_ee, eta, frame_id), Path)


def path_from_msg(msg: Path, frame_id: str | None = FRAME_WORLD) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return path_from_cdr(serialize_message(msg), frame_id)


# --------------------------------------------------------------------------- diagnostics (message objects)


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


__all__ = [n for n in dir() if n.endswith(("_to_msg", "_from_msg", "_to_cdr", "_from_cdr")) or n in (
    "ConversionError", "rotor_names", "stamp_to_ns", "ns_to_stamp", "sec_to_ns", "ns_to_sec", "header",
    "odometry_covariances")]
