"""aphi_ros.cdr, the layouts the codec is built on: for random messages of many types (every field
kind rosidl has but wstrings) the bytes are serialize_message's, every ``at`` path addresses its
field, and buffers that are not rmw's usual layout are read exactly as rclpy reads them."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

import rclpy  # noqa: E402,F401  (the venv has it: a missing rclpy is a failure, not a skip)

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import CameraInfo, Imu, JointState, PointCloud2  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402
from geometry_msgs.msg import AccelStamped, PoseStamped, WrenchStamped  # noqa: E402

from aphi_ros import cdr  # noqa: E402
from aphi_ros import conversions as cv  # noqa: E402

TYPES = [Clock, Imu, WrenchStamped, PoseStamped, AccelStamped, Odometry, JointState, MultiDOFJointTrajectory,
         Path, DiagnosticArray, CameraInfo, PointCloud2]
INTS = {"int8": (-128, 127), "uint8": (0, 255), "int16": (-2 ** 15, 2 ** 15 - 1), "uint16": (0, 2 ** 16 - 1),
        "int32": (-2 ** 31, 2 ** 31 - 1), "uint32": (0, 2 ** 32 - 1), "int64": (-2 ** 63, 2 ** 63 - 1),
        "uint64": (0, 2 ** 64 - 1)}


def _value(slot, rng):
    kind = type(slot).__name__
    if kind == "BasicType":
        t = slot.typename
        if t in ("double", "float"):
            return float(np.float32(rng.normal() * 10.0 ** rng.integers(-3, 4))) if t == "float" else float(
                rng.normal() * 10.0 ** rng.integers(-300, 300))
        if t == "boolean":
            return bool(rng.integers(2))
        if t == "octet":
            return bytes([int(rng.integers(256))])
        lo, hi = INTS[t]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if lo < 0 else np.uint64))
    if kind == "UnboundedString":
        return "".join(rng.choice(list("abcxyz_/é0"), size=int(rng.integers(0, 9))))
    if kind == "NamespacedType":
        return random_msg(cdr._message_class(slot), rng)
    n = slot.size if kind == "Array" else int(rng.integers(0, 4))
    return [_value(slot.value_type, rng) for _ in range(n)]


def random_msg(msg_type, rng):
    """A message with every field random (sequences of 0-3 elements, floats over the whole range)."""
    msg = msg_type()
    for name, slot in zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES):
        setattr(msg, name, _value(slot, rng))
    return msg


def same_bytes(data: bytes, ref: bytes) -> None:
    """Equal but in the alignment padding (0 here, uninitialised in rclpy) and rclpy's slack."""
    assert len(data) <= len(ref)
    assert all(a == b or a == 0 for a, b in zip(data, ref))


@pytest.mark.parametrize("msg_type", TYPES, ids=[t.__name__ for t in TYPES])
def test_random_messages_pack_to_serialize_message(msg_type):
    rng = np.random.default_rng(7)
    lay = cdr.layout(msg_type)
    for _ in range(30):
        msg = random_msg(msg_type, rng)
        ref = serialize_message(msg)
        record = lay.unpack(ref)
        data = lay.pack(record)
        same_bytes(data, ref)
        assert deserialize_message(data, msg_type) == msg
        assert lay.unpack(data) == record
    assert deserialize_message(lay.pack(lay.default()), msg_type) == msg_type()


def _get(msg, path):
    for part in path.replace("[", ".").replace("]", "").split("."):
        msg = msg[int(part)] if part.isdigit() else getattr(msg, part)
    return msg


def _leaves(value) -> list:
    """The record items of a message field (message objects and arrays flattened)."""
    if hasattr(type(value), "get_fields_and_field_types"):
        return [x for name in type(value).get_fields_and_field_types() for x in _leaves(getattr(value, name))]
    if isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, str):
        return [x for v in value for x in _leaves(v)]
    return [value]


@pytest.mark.parametrize("msg_type", [Imu, Odometry, CameraInfo, PointCloud2], ids=lambda t: t.__name__)
def test_every_path_addresses_its_field(msg_type):
    rng = np.random.default_rng(3)
    lay = cdr.layout(msg_type)
    msg = random_msg(msg_type, rng)
    record = lay.unpack(serialize_message(msg))
    assert len(record) == lay.size and set(lay.at) >= set(msg_type.get_fields_and_field_types())
    for path, where in lay.at.items():
        value = _get(msg, path)
        if isinstance(where, slice):
            assert record[where] == _leaves(value), path
        elif isinstance(record[where], list):  # a sequence
            assert [x for e in record[where] for x in _leaves(e)] == _leaves(list(value)), path
        else:
            assert record[where] == (value[0] if isinstance(value, bytes) else value), path


def _outcome(call):
    try:
        return "value", call()
    except cdr.Malformed:
        return "rejected", None


def _rclpy_reading(lay, data):
    """What ROS makes of the bytes, as a record (or rejected)."""
    try:
        msg = deserialize_message(data, lay.msg_type)
    except Exception:  # noqa: BLE001 - rclpy raises several types for a bad buffer
        return "rejected", None
    return "value", lay.unpack(serialize_message(msg))


def _frame_edit(data: bytes, frame: bytes, new: bytes) -> bytes:
    at = data.index(frame)
    return data[:at] + new + data[at + len(new):]


_JS = serialize_message(cv.rotor_speeds_to_msg(1234, [50.0, 60.0], frame_id="base"))
_IMU = serialize_message(cv.imu_to_msg(1234, [0.0, 0.0, 9.8], [0.1, 0.2, 0.3]))
_CLOCK_BE = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 345)
IRREGULAR = {
    "big endian": (Clock, _CLOCK_BE),
    "big endian imu": (Imu, b"\x00\x00" + _IMU[2:]),
    "other encapsulation": (Clock, b"\x00\x02" + _CLOCK_BE[2:]),
    "inner NUL": (JointState, _frame_edit(_JS, b"base\x00", b"ba\x00e")),
    "no NUL": (JointState, _frame_edit(_JS, b"base\x00", b"based")),
    "invalid UTF-8": (JointState, _frame_edit(_JS, b"base\x00", b"\xff\xfe")),
    "name invalid UTF-8": (JointState, _frame_edit(_JS, b"rotor2\x00", b"\xc3")),
    "zero-length string": (JointState, _JS[:12] + b"\x00" * 4 + _JS[24:]),  # frame_id "" without its NUL
    "trailing junk": (JointState, _JS + b"\x01\x02\x03"),
    "truncated": (JointState, _JS[:-20]),
    "truncated string": (Imu, _IMU[:18]),
    "huge count": (JointState, _JS[:24] + struct.pack("<I", 2 ** 32 - 1) + _JS[28:]),
    "empty": (Clock, b""),
}


@pytest.mark.parametrize("case", sorted(IRREGULAR))
def test_irregular_buffers_read_as_rclpy_reads_them(case):
    msg_type, data = IRREGULAR[case]
    lay = cdr.layout(msg_type)
    got, ref = _outcome(lambda: lay.unpack(data)), _rclpy_reading(lay, data)
    assert got[0] == ref[0] and got[1] == ref[1], (got, ref)


def test_the_usual_layout_is_read_without_rclpy(monkeypatch):
    rec = cdr.layout(JointState).unpack(_JS)
    monkeypatch.setattr(cdr, "deserialize_message", None)  # any fallback would fail
    assert cdr.layout(JointState).unpack(_JS) == rec
    assert cdr.layout(JointState).unpack(_JS + b"\x01\x02\x03") == rec  # rmw ignores trailing bytes too


def test_nonfinite_samples_only_when_asked():
    nan, inf = math.nan, math.inf
    for bad in ([nan, 0.0, 9.8], [0.0, inf, 0.0]):
        with pytest.raises(cv.ConversionError):
            cv.imu_to_cdr(1, bad, [0.0] * 3)
        with pytest.raises(cv.ConversionError):
            cv.wrench_to_cdr(1, [0.0] * 3, bad)
        m = deserialize_message(cv.imu_to_cdr(1, bad, bad, allow_nonfinite=True), Imu)
        a = m.linear_acceleration
        assert np.array_equal([a.x, a.y, a.z], bad, equal_nan=True)
        w = deserialize_message(cv.wrench_to_cdr(1, bad, [1.0, 2.0, 3.0], "ee", allow_nonfinite=True), WrenchStamped)
        assert np.array_equal([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z], bad, equal_nan=True)
        with pytest.raises(cv.ConversionError, match="imu.linear_acceleration"):  # and the receivers refuse them
            cv.imu_from_cdr(cv.imu_to_cdr(1, bad, [0.0] * 3, allow_nonfinite=True))
    with pytest.raises(cv.ConversionError, match="linear_acceleration: expected 3"):  # lengths still checked
        cv.imu_to_cdr(1, [nan], [0.0] * 3, allow_nonfinite=True)
