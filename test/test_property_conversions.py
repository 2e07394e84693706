"""Property-based tests of every message conversion in aphi_ros.conversions (issue 6, item 6).

Each builder (``*_to_msg``, ``ns_to_stamp``, ``header``, ``sec_to_ns``) and each parser
(``*_from_msg``, ``stamp_to_ns``, ``odometry_covariances``) gets at least 1,000 malformed inputs:
a valid input with one to three parts corrupted (NaN, inf, +-1e308 and the largest / smallest
floats, wrong types, wrong lengths (rotor count, horizon and path sizes), zero or unnormalised
quaternions, empty / None / unexpected frame ids, wrong joint names or order, negative or
non-integer stamps, broken time_from_start sequences, unknown diagnostic levels).  Parsers get
messages exactly as a subscriber would (serialised and deserialised after the corruption).

The contract checked for every input (the module docstring of conversions.py):

- either a :class:`ConversionError` (a ValueError) whose text names one of the corrupted fields,
  and it MUST be raised when a corruption is one the contract says is rejected (non-finite value,
  wrong length, empty frame id, zero quaternion, negative stamp, unknown level ...);
- or a result that is entirely finite; a message must also survive the wire unchanged
  (serialise -> deserialise -> equal), quaternions the functions call normalised must be unit.

Any other exception fails.  Each message type has one codec (``*_to_cdr`` / ``*_from_cdr``; the
message-object functions are it through rclpy.serialization), and that is what is tested: a builder's
bytes must be rclpy's own bytes of the message they carry (up to the alignment padding), all finite,
with the inputs in their fields; a parser reads the corrupted message's bytes and must return its
fields.  test_from_cdr_parsers_on_corrupted_bytes feeds every ``*_from_cdr`` corrupted buffers
(truncated, overwritten bytes / doubles / length fields, junk appended, another type's bytes): its
direct reading must be what rclpy reads (deserialize_message, then the same parser).  A last group
checks round trips on valid random inputs (array -> bytes -> array equal within float tolerance).

Bugs found by these properties (see the report of issue 6; BUGS at the end says what each was)
are fixed: the strategies no longer exclude their inputs, and ``test_bug_*`` at the end keeps
the cases that first showed each one as regression tests.  A bug found later: pin it with a
strict xfail and a commented exclusion (naming its BUG id) in the strategy until it is fixed.
"""
from __future__ import annotations

import math
import sys
from typing import NamedTuple

import numpy as np
import pytest

import rclpy  # noqa: E402,F401  (the venv has it: a missing rclpy is a failure, not a skip)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import AccelStamped, PoseStamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from aphi_ros import cdr  # noqa: E402
from aphi_ros import conversions as cv  # noqa: E402
from aphi_base.rotation import euler_to_matrix, euler_to_quat, quat_to_matrix  # noqa: E402
from aphi_base.trajectory import ReferenceHorizon  # noqa: E402

EXAMPLES = 1000
MALFORMED = settings(max_examples=EXAMPLES, deadline=None,
                     suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
ROUND_TRIP = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

NAN, INF = math.nan, math.inf
FMAX = sys.float_info.max
T0 = 1_234_000_000
MAX_NS = 2 ** 31 * cv.NS_PER_S - 1
"""The last instant builtin_interfaces/Time (int32 sec) can carry; beyond it: rejected."""

# --------------------------------------------------------------------------- value strategies

TEXT = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=10)
NAME = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), min_size=1, max_size=10)
MODERATE = st.floats(-1e6, 1e6)
SEED = st.integers(0, 2 ** 32 - 1)
FINITE = st.floats(allow_nan=False, allow_infinity=False)
NONFINITE = st.sampled_from([NAN, INF, -INF])
HUGE = st.sampled_from([1e308, -1e308, FMAX, -FMAX, 5e-324, -5e-324, 2.2250738585072014e-308, -0.0])

_OBJ = object()
JUNK = st.sampled_from([None, "", "abc", "1.5", "123", b"xyz", {}, {"x": 1.0}, [], [[1.0, 2.0], [3.0]], 1j,
                        _OBJ, True, 7, 2.5, set(), [1j, 0, 0], ["a", "b", "c"], [None, None, None],
                        np.zeros((2, 2)), np.array(["1", "x"]), 10 ** 400, [10 ** 400, 0, 0]])
"""Wrong-typed whole values (Python ints beyond the float range included)."""
JUNK_ELEM = st.sampled_from([None, "", "a", "1", "nan", "inf", b"1", [], [1.0], {}, 1j, _OBJ, True, 3,
                             np.float32(2.0), np.int64(-4), 10 ** 400, -10 ** 400])
"""Wrong-typed elements of a vector (Python ints beyond the float range included)."""
JUNK_NP = st.sampled_from([None, True, 7, 2.5, [], [[1.0, 2.0], [3.0, 4.0]], np.zeros((2, 2)), [None, None]])
JUNK_NP_ELEM = st.sampled_from([None, True, 3, "1.5", "nan", "inf", np.float32(2.0), np.int64(-4)])
"""What np.asarray(..., dtype=float) can convert (elements of path arrays)."""


class Bad(NamedTuple):
    """A corrupted value; ``invalid``: the contract says it must be rejected."""

    why: str
    value: object
    invalid: bool


class Slot(NamedTuple):
    """What was corrupted, and the names a ConversionError may give it."""

    labels: tuple
    bad: Bad


def _unit4(v):
    q = np.asarray(v, float)
    n = np.linalg.norm(q)
    return (q / n).tolist() if n > 0.1 else [1.0, 0.0, 0.0, 0.0]


UNIT_Q = SEED.map(lambda seed: _unit4(np.random.default_rng(seed).normal(size=4)))


def pick(draw, items):
    """draw(st.sampled_from(items)) without building a new strategy per call (hypothesis caches
    st.integers but not st.sampled_from, and validates every new strategy: the hot path here)."""
    items = items if isinstance(items, (list, tuple, str)) else list(items)
    return items[draw(st.integers(0, len(items) - 1))]


def either(draw, *strategies):
    """draw(a | b | ...) for already-built strategies, without building the union per call."""
    return draw(strategies[draw(st.integers(0, len(strategies) - 1))])


_PERMS: dict = {}


def perm(draw, n):
    """A permutation of range(n)."""
    if n not in _PERMS:
        _PERMS[n] = st.permutations(range(n))
    return draw(_PERMS[n])


_OPS: dict = {}


def ops_list(draw, ops, most=3):
    """1..most operations (repeats allowed)."""
    key = (tuple(ops), most)
    if key not in _OPS:
        _OPS[key] = st.lists(st.sampled_from(list(ops)), min_size=1, max_size=most)
    return draw(_OPS[key])


def some(draw, items, most=3):
    """1..most distinct items (a permutation prefix: no rejection sampling)."""
    items = list(items)
    return [items[i] for i in perm(draw, len(items))][:draw(st.integers(1, min(most, len(items))))]


def vec(n, elems=None, lo=-10.0, hi=10.0):
    """n floats: drawn element by element from ``elems``, or (valid base values, cheaper) seeded uniform in [lo, hi]."""
    if elems is not None:
        return st.lists(elems, min_size=n, max_size=n)
    return SEED.map(lambda seed: np.random.default_rng(seed).uniform(lo, hi, size=n).tolist())


@st.composite
def bad_vec(draw, n, huge=HUGE, junk=JUNK, junk_elem=JUNK_ELEM):
    """A corrupted n-vector."""
    kind = pick(draw, ["nonfinite", "huge", "anyfloat", "length", "numeric", "elem_junk", "junk", "shape"])
    v = draw(vec(n))
    idx = some(draw, range(n), n) if n else []
    if kind == "nonfinite" and n:
        for i in idx:
            v[i] = draw(NONFINITE)
        return Bad(kind, v, True)
    if kind == "huge" and n:
        for i in idx:
            v[i] = draw(huge)
        return Bad(kind, v, False)
    if kind == "anyfloat":
        v = draw(vec(n, st.floats()))
        return Bad(kind, v, not all(math.isfinite(x) for x in v))
    if kind == "numeric":  # other number types / containers of the right size: valid
        conv = pick(draw, ["tuple", "array", "float32", "int", "np_scalars", "row", "column"])
        a = np.asarray(v)
        value = {"tuple": tuple(v), "array": a, "float32": a.astype(np.float32), "int": [int(x) for x in v],
                 "np_scalars": [np.float64(x) for x in v], "row": a.reshape(1, -1), "column": a.reshape(-1, 1)}[conv]
        return Bad(f"numeric:{conv}", value, False)
    if kind == "elem_junk" and n:
        v[idx[0]] = draw(junk_elem)
        return Bad(kind, v, False)
    if kind == "junk":
        return Bad(kind, draw(junk), False)
    if kind == "shape":  # (n+1, n+1): the wrong number of elements however it is flattened
        return Bad(kind, np.resize(np.asarray(v + [0.0]), (n + 1, n + 1)), True)
    m = draw(st.integers(0, n + 4).filter(lambda m: m != n))  # "length" (and the empty-vector fallbacks)
    return Bad("length", draw(vec(m)), True)


@st.composite
def bad_quat(draw):
    """A corrupted [w, x, y, z]."""
    kind = pick(draw, ["zero", "tiny", "scaled", "vec"])
    q = draw(UNIT_Q)
    if kind == "zero":
        return Bad(kind, [0.0, 0.0, 0.0, 0.0], True)
    if kind == "tiny":
        return Bad(kind, (np.asarray(q) * draw(st.floats(0.0, 9e-7))).tolist(), True)
    if kind == "scaled":
        return Bad(kind, (np.asarray(q) * draw(st.floats(1e-5, FMAX))).tolist(), False)
    return draw(bad_vec(4))


BAD_STAMP = st.one_of(
    st.integers(max_value=-1).map(lambda t: Bad("negative", t, True)),
    st.floats().map(lambda t: Bad("float", t, True)),
    st.sampled_from([True, False, None, "1", [1], b"1", np.float64(1e9), 1.0, 1e18]).map(
        lambda t: Bad("type", t, True)),
    st.sampled_from([0, MAX_NS, np.int64(5), np.uint32(7), np.int8(0)]).map(lambda t: Bad("edge", t, False)),
    st.integers(min_value=MAX_NS + 1).map(lambda t: Bad("beyond int32 seconds", t, True)),
    st.sampled_from([MAX_NS + 1, np.int64(MAX_NS + 1), np.uint64(2 ** 64 - 1), 10 ** 400]).map(
        lambda t: Bad("beyond int32 seconds", t, True)),
)
"""Corrupted integer-nanosecond stamps."""
STAMP = st.integers(0, MAX_NS)
BAD_FRAME = st.one_of(st.sampled_from(["", None, 0, b"world", ["world"], 1.5]).map(lambda f: Bad("frame", f, True)),
                      NAME.map(lambda f: Bad("any-frame", f, False)))


# --------------------------------------------------------------------------- checks


def expect(call, slots, must_reject=None):
    """Run ``call``; a ConversionError must name a corrupted field, a result must not ignore one
    the contract rejects (``must_reject``; by default: any slot marked invalid).  Any other
    exception propagates (the property fails)."""
    labels = [label for s in slots for label in s.labels] + [r for r in must_reject or () if isinstance(r, str)]
    try:
        out = call()
    except cv.ConversionError as exc:
        assert any(label in str(exc) for label in labels), f"ConversionError {exc!s:.300} names none of {labels}"
        return None
    if must_reject is None:
        must_reject = [s.bad for s in slots if s.bad.invalid]
    assert not must_reject, f"accepted although the contract rejects it: {must_reject}"
    return out


def assert_finite(obj, where="result"):
    """Every number in a record or a parser's result (lists, tuples, arrays, dicts, horizons) is finite."""
    if isinstance(obj, ReferenceHorizon):
        for k, v in vars(obj).items():
            assert_finite(v, f"{where}.{k}")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            assert_finite(v, f"{where}[{k!r}]")
    elif isinstance(obj, (list, tuple)):
        for i, x in enumerate(obj):
            assert_finite(x, f"{where}[{i}]")
    elif isinstance(obj, np.ndarray):
        assert obj.dtype.kind not in "fc" or np.isfinite(obj).all(), f"{where} has a non-finite value: {obj}"
    elif isinstance(obj, float):
        assert math.isfinite(obj), f"{where} = {obj!r}"


def check_cdr(data: bytes, msg_type):
    """Bytes of a builder: rclpy's own bytes of the message they carry (but the padding: rclpy's is
    uninitialised, ours 0; a JointState gets trailing slack), every number finite; that message."""
    m = deserialize_message(data, msg_type)
    ref = serialize_message(m)
    assert len(data) <= len(ref) and all(a == b or a == 0 for a, b in zip(data, ref)), \
        f"not the bytes rclpy writes for {msg_type.__name__}"
    assert_finite(cdr.layout(msg_type).unpack(data), msg_type.__name__)
    return m


def check_msg(m):
    """A message object that is all finite and survives the wire unchanged (types, ranges)."""
    data = serialize_message(m)
    assert_finite(cdr.layout(type(m)).unpack(data), type(m).__name__)
    back = deserialize_message(data, type(m))
    assert back == m, f"changes on the wire:\n{m}\n->\n{back}"
    return m


def assert_unit(q, where="quaternion"):
    if hasattr(q, "w"):
        q = [q.w, q.x, q.y, q.z]
    n = math.sqrt(sum(float(c) ** 2 for c in q))
    assert abs(n - 1.0) < 1e-9, f"{where} {list(q)} is not a unit quaternion (norm {n})"


def _xyz(v) -> list:
    return [v.x, v.y, v.z]


def wire(m):
    """The message as a subscriber receives it."""
    return deserialize_message(serialize_message(m), type(m))


def set_path(obj, path, value):
    """obj.a.0.b = value (digits index sequences)."""
    *parents, leaf = path.split(".")
    for p in parents:
        obj = obj[int(p)] if p.isdigit() else getattr(obj, p)
    if leaf.isdigit():
        obj[int(leaf)] = value
    else:
        setattr(obj, leaf, value)


def get_path(obj, path):
    for p in path.split("."):
        obj = obj[int(p)] if p.isdigit() else getattr(obj, p)
    return obj


def build(encode, msg_type, args, kwargs, slots, must_reject=None):
    """``encode(*args, **kwargs)`` (a ``*_to_cdr``) under the contract: a ConversionError naming a
    corrupted field, or bytes that :func:`check_cdr` accepts; returns their message (or None)."""
    data = expect(lambda: encode(*args, **kwargs), slots, must_reject)
    return None if data is None else check_cdr(data, msg_type)


def same_values(got, value) -> bool:
    """The message's numbers are the input's (as floats, flattened)."""
    return [float(x) for x in got] == np.asarray(value, dtype=float).reshape(-1).tolist()


def same_v3(got, value) -> bool:
    """The message's Vector3 is the input's three numbers (as a Vector3 input is read: one by one)."""
    return [float(x) for x in got] == [float(x) for x in value]


def same(a, b) -> bool:
    """Exactly the same result (NaN equal to NaN)."""
    if isinstance(a, ReferenceHorizon) or isinstance(b, ReferenceHorizon):
        return type(a) is type(b) and all(same(v, getattr(b, k)) for k, v in vars(a).items())
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def parse_call(decode, msg, args, kwargs, slots, must_reject):
    """``decode`` (a ``*_from_cdr``) of the message's bytes under the contract; a result is all finite."""
    data = serialize_message(msg)
    out = expect(lambda: decode(data, *args, **kwargs), slots, must_reject)
    if out is not None:
        assert_finite(out)
    return out


# --------------------------------------------------------------------------- builders: generic case


class Param(NamedTuple):
    name: str
    valid: st.SearchStrategy
    bad: st.SearchStrategy | None
    labels: tuple
    keyword: bool = False


@st.composite
def malformed_call(draw, params):
    """Valid arguments, then 1-3 of them corrupted: (args, kwargs, slots)."""
    values = {p.name: draw(p.valid) for p in params}
    chosen = some(draw, [p for p in params if p.bad is not None])
    slots = []
    for p in chosen:
        b = draw(p.bad)
        values[p.name] = b.value
        slots.append(Slot(p.labels, b))
    return ([values[p.name] for p in params if not p.keyword],
            {p.name: values[p.name] for p in params if p.keyword}, slots)


STAMP_P = Param("t_ns", STAMP, BAD_STAMP, ("stamp",))
FRAME_P = Param("frame_id", NAME, BAD_FRAME, ("frame_id",), keyword=True)
STD = st.one_of(  # a standard deviation: a finite real number >= 0 (whose square is finite)
    st.floats().map(lambda s: Bad("std", s, not (math.isfinite(s) and s >= 0))),
    st.sampled_from([1e200, FMAX, 10 ** 400, 3, np.float32(0.1), np.int64(2)]).map(lambda s: Bad("std", s, False)),
    st.sampled_from(["0.05", None, True, [0.1], 1j, b"1", _OBJ]).map(lambda s: Bad("std type", s, True)),
)


# --------------------------------------------------------------------------- builders: time


@MALFORMED
@given(malformed_call([STAMP_P, FRAME_P]))
def test_stamp_builders_malformed(case):
    """ns_to_stamp, clock_to_cdr, header: ConversionError naming stamp / frame_id, or a wire-exact message."""
    (t_ns,), kw, slots = case
    stamp_slots = [s for s in slots if "stamp" in s.labels] or [Slot(("stamp",), Bad("valid", t_ns, False))]
    out = expect(lambda: cv.ns_to_stamp(t_ns), stamp_slots)
    if out is not None:
        assert cv.stamp_to_ns(check_msg(out)) == int(t_ns)
    out = build(cv.clock_to_cdr, Clock, (t_ns,), {}, stamp_slots)
    if out is not None:
        assert cv.stamp_to_ns(out.clock) == int(t_ns)
    out = expect(lambda: cv.header(t_ns, kw["frame_id"]), slots)
    if out is not None:
        check_msg(out)
        assert cv.stamp_to_ns(out.stamp) == int(t_ns) and out.frame_id == kw["frame_id"]


@MALFORMED
@given(st.one_of(
    (st.floats() | NONFINITE).map(lambda t: Bad("float", t, not (math.isfinite(t) and t >= 0))),
    st.floats(0, FMAX).map(lambda t: Bad("big", t, False)),
    st.sampled_from([MAX_NS / cv.NS_PER_S, 2.0 ** 31, 1e300, FMAX, 10 ** 400, 2 ** 31]).map(
        lambda t: Bad("beyond int32 seconds", t, t >= 2 ** 31)),
    st.integers(-10 ** 12, 10 ** 12).map(lambda t: Bad("int", t, t < 0)),
    st.sampled_from([None, "1", [1.0], b"1", 1j, np.float32(0.5), np.float16(2.0), np.int64(3), True]).map(
        lambda t: Bad("type", t, False)),
))
def test_sec_to_ns_malformed(bad):
    out = expect(lambda: cv.sec_to_ns(bad.value), [Slot(("stamp",), bad)])
    if out is not None:
        assert isinstance(out, int) and out >= 0


@MALFORMED
@given(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))
def test_stamp_parsers_any_time_message(sec, nanosec):
    """stamp_to_ns / clock_from_* / stamp_from_cdr on any Time the wire can carry (negative seconds and
    nanosec >= 1e9 included: not checked, not documented as checked): an exact integer."""
    t = wire(Time(sec=sec, nanosec=nanosec))
    assert cv.stamp_to_ns(t) == sec * cv.NS_PER_S + nanosec
    assert cv.clock_from_msg(wire(Clock(clock=t))) == sec * cv.NS_PER_S + nanosec
    assert cv.clock_from_cdr(serialize_message(Clock(clock=t))) == sec * cv.NS_PER_S + nanosec
    assert cv.stamp_from_cdr(serialize_message(Header(stamp=t, frame_id="world"))) == sec * cv.NS_PER_S + nanosec


# --------------------------------------------------------------------------- builders: vectors


@MALFORMED
@given(malformed_call([STAMP_P, Param("f", vec(3), bad_vec(3), ("linear_acceleration",)),
                       Param("w", vec(3), bad_vec(3), ("angular_velocity",)), FRAME_P,
                       Param("accel_std", st.floats(0, 1), STD,
                             ("accel_std", "covariance"), keyword=True),
                       Param("gyro_std", st.floats(0, 1), STD,
                             ("gyro_std", "covariance"), keyword=True)]))
def test_imu_to_cdr_malformed(case):
    args, kw, slots = case
    m = build(cv.imu_to_cdr, Imu, args, kw, slots)
    if m is not None:
        assert m.orientation_covariance[0] == -1.0 and m.header.frame_id == kw["frame_id"]
        assert same_v3(_xyz(m.linear_acceleration), args[1]) and same_v3(_xyz(m.angular_velocity), args[2])


@MALFORMED
@given(malformed_call([STAMP_P, Param("p", vec(3), bad_vec(3), ("pose.position",)),
                       Param("q", UNIT_Q, bad_quat(), ("pose.orientation",)), FRAME_P]))
def test_pose_to_cdr_malformed(case):
    args, kw, slots = case
    m = build(cv.pose_to_cdr, PoseStamped, args, kw, slots)
    if m is not None:
        assert_unit(m.pose.orientation, "pose.orientation")
        assert same_values(_xyz(m.pose.position), args[1])


@MALFORMED
@given(malformed_call([STAMP_P, Param("force", vec(3), bad_vec(3), ("wrench.force",)),
                       Param("torque", vec(3), bad_vec(3), ("wrench.torque",)), FRAME_P]))
def test_wrench_to_cdr_malformed(case):
    args, kw, slots = case
    m = build(cv.wrench_to_cdr, WrenchStamped, args, kw, slots)
    if m is not None:
        assert same_v3(_xyz(m.wrench.force), args[1]) and same_v3(_xyz(m.wrench.torque), args[2])


@MALFORMED
@given(malformed_call([STAMP_P, Param("a", vec(3), bad_vec(3), ("accel.linear",)),
                       Param("alpha", vec(3), bad_vec(3), ("accel.angular",)), FRAME_P]))
def test_accel_to_cdr_malformed(case):
    args, kw, slots = case
    m = build(cv.accel_to_cdr, AccelStamped, args, kw, slots)
    if m is not None:
        assert same_v3(_xyz(m.accel.linear), args[1]) and same_v3(_xyz(m.accel.angular), args[2])


COV = st.sampled_from([None, "eye", "rand"])


def _cov(kind, seed=0):
    if kind is None:
        return None
    A = np.random.default_rng(seed).normal(size=(6, 6))
    return np.eye(6).reshape(-1) if kind == "eye" else (A @ A.T).reshape(-1)


@MALFORMED
@given(malformed_call([
    STAMP_P,
    Param("p", vec(3), bad_vec(3), ("odometry.pose.position",)),
    Param("q", UNIT_Q, bad_quat(), ("odometry.pose.orientation",)),
    Param("v", vec(3), bad_vec(3), ("odometry.twist.linear",)),  # |R^T v| may overflow: must be rejected
    Param("w", vec(3), bad_vec(3), ("odometry.twist.angular",)),
    Param("pose_cov", COV.map(_cov), bad_vec(36), ("odometry.pose.covariance",), keyword=True),
    Param("twist_cov_world", COV.map(_cov), bad_vec(36), ("odometry.twist.covariance",), keyword=True),
    FRAME_P,
    Param("child_frame_id", NAME, BAD_FRAME, ("child_frame_id",), keyword=True),
]))
def test_odometry_to_cdr_malformed(case):
    args, kw, slots = case
    m = build(cv.odometry_to_cdr, Odometry, args, kw, slots)
    if m is not None:
        assert_unit(m.pose.pose.orientation, "odometry.pose.orientation")
        assert same_values(_xyz(m.pose.pose.position), args[1]) and same_values(_xyz(m.twist.twist.angular), args[4])
        assert m.header.frame_id == kw["frame_id"] and m.child_frame_id == kw["child_frame_id"]


# --------------------------------------------------------------------------- builders: rotors


def _custom_names(draw, n):
    """n distinct non-empty joint names (not rotor1..N)."""
    prefix = draw(NAME)
    return [f"{prefix}{i}" for i in perm(draw, n)] if n else []


@st.composite
def rotor_call(draw):
    n = draw(st.integers(0, 12))
    speeds = draw(vec(n, lo=0.0, hi=200.0))
    names = pick(draw, [None, "rotor", "shuffled", "custom"])
    names = {None: None, "rotor": cv.rotor_names(n), "shuffled": [cv.rotor_names(n)[i] for i in perm(draw, n)],
             "custom": _custom_names(draw, n)}[names]
    t_ns, frame = draw(STAMP), draw(NAME)
    slots = []
    for what in some(draw, ["speeds", "names", "stamp", "frame"]):
        if what == "speeds":
            b = draw(bad_vec(n))
            speeds = b.value
            slots.append(Slot(("joint_state.velocity",), b))
        elif what == "names":
            k = len(names) if names is not None else n
            kind = pick(draw, ["count", "duplicate", "empty", "custom", "nonstring"] if k >= 2 else
                        ["count", "empty", "custom", "nonstring"])
            if kind == "nonstring":
                new = list(names or cv.rotor_names(k)) or ["rotor1"]
                new[draw(st.integers(0, len(new) - 1))] = pick(draw, [1, None, b"rotor1", 2.5, ["rotor1"], True])
            elif kind == "count":
                m = draw(st.integers(0, k + 3).filter(lambda m: m != k))
                new = cv.rotor_names(m)
            elif kind == "duplicate":
                new = list(names or cv.rotor_names(k))
                i, j = perm(draw, k)[:2]
                new[j] = new[i]
            elif kind == "empty":
                new = list(names or cv.rotor_names(k)) or ["rotor1"]
                new[draw(st.integers(0, len(new) - 1))] = ""
            else:
                new = _custom_names(draw, k)
            names = new
            slots.append(Slot(("joint_state.name", "joint_state.velocity"), Bad(kind, new, kind != "custom")))
        elif what == "stamp":
            b = draw(BAD_STAMP)
            t_ns = b.value
            slots.append(Slot(("stamp",), b))
        else:
            b = draw(BAD_FRAME)
            frame = b.value
            slots.append(Slot(("frame_id",), b))
    # judged on the final arguments: the speeds fix the rotor count unless names are given
    reject = [s.bad for s in slots if s.labels == ("stamp",) or s.labels == ("frame_id",) if s.bad.invalid]
    try:
        flat = np.asarray(speeds, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):  # not numbers
        flat = None
        reject.append("joint_state.velocity")
    if names is not None and not all(isinstance(nm, str) for nm in names):
        reject.append("joint_state.name")
    elif names is not None and (flat is None or len(names) != flat.size or len(set(names)) != len(names)
                                or not all(names)):
        reject.append("joint_state.name")
        reject.append("joint_state.velocity")
    if flat is not None and not np.isfinite(flat).all():
        reject.append("joint_state.velocity")
    return (t_ns, speeds, names, frame), slots, reject


@MALFORMED
@given(rotor_call())
def test_rotor_speeds_to_cdr_malformed(case):
    (t_ns, speeds, names, frame), slots, reject = case
    m = build(cv.rotor_speeds_to_cdr, JointState, (t_ns, speeds, names), {"frame_id": frame}, slots, reject)
    if m is not None:
        assert len(m.name) == len(m.velocity) and not m.position and not m.effort
        assert same_values(m.velocity, speeds) and cv.stamp_to_ns(m.header.stamp) == int(t_ns)
        if names is not None:
            assert list(m.name) == list(names)


# --------------------------------------------------------------------------- builders: horizon, path


HORIZON_ARRAYS = ("p_world_ee", "v_world_ee", "a_world_ee", "eta", "omega_body", "omega_dot_body", "f_contact_surface")


def _ref(seed, N, T_st, scale=1.0):
    rng = np.random.default_rng(seed)
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, N, T_st, t0=1.0)
    for name in HORIZON_ARRAYS:
        setattr(ref, name, getattr(ref, name) + scale * rng.normal(size=(N + 1, 3)))
    return ref


HORIZON_BAD_T_ST = st.one_of(
    st.sampled_from([0.0, -0.0, NAN, INF, -INF, "0.1", None, [0.1], True, 1j]).map(lambda t: Bad("T_st", t, True)),
    st.floats(max_value=-1e-300).map(lambda t: Bad("T_st<0", t, True)),
    st.floats(5e-324, 4.9e-10).map(lambda t: Bad("T_st rounds to 0 ns", t, True)),
    st.floats(1e-9, FMAX).map(lambda t: Bad("T_st valid", t, False)),  # N T_st beyond int32 seconds: rejected
    st.sampled_from([1, np.float32(0.01), np.float64(0.02), 1e300, 2.0 ** 31, 10 ** 400]).map(
        lambda t: Bad("T_st type", t, False)),
)


def _bad_horizon_array(draw, ref):
    """One array of ``ref`` of the wrong shape or type (rejected), or of another numeric dtype (valid)."""
    name = pick(draw, HORIZON_ARRAYS)
    a = getattr(ref, name)
    kind = pick(draw, ["short", "long", "columns", "flat", "list", "int", "float32", "junk"])
    value = {"short": a[:-1], "long": np.vstack([a, a[:1]]), "columns": a[:, :2], "flat": a.reshape(-1),
             "list": a.tolist(), "int": np.round(np.clip(np.nan_to_num(a), -1e9, 1e9)).astype(int), "float32": a.astype(np.float32)}.get(kind)
    if kind == "junk":
        value = draw(JUNK)
    setattr(ref, name, value)
    return Slot(("horizon",), Bad(f"{kind} {name}", value, kind in ("short", "long", "columns", "flat")))


@st.composite
def horizon_call(draw):
    N = either(draw, st.integers(0, 4), st.integers(0, 20))
    ref = _ref(draw(SEED), N, draw(st.floats(1e-3, 1.0)))
    t_ns, frame = draw(STAMP), draw(NAME)
    slots = []
    for what in some(draw, ["nonfinite", "huge", "T_st", "stamp", "frame", "array"]):
        if what in ("nonfinite", "huge"):
            name = pick(draw, HORIZON_ARRAYS)
            a = getattr(ref, name)
            if not (isinstance(a, np.ndarray) and a.dtype == float and a.shape == (N + 1, 3)):
                continue
            k, i = draw(st.integers(0, N)), draw(st.integers(0, 2))
            a[k, i] = draw(NONFINITE if what == "nonfinite" else HUGE)
            slots.append(Slot(("horizon",), Bad(f"{what} {name}[{k},{i}]", a[k, i], what == "nonfinite")))
        elif what == "array":
            slots.append(_bad_horizon_array(draw, ref))
        elif what == "T_st":
            b = draw(HORIZON_BAD_T_ST)
            ref.T_st = b.value
            slots.append(Slot(("horizon.T_st", "stamp"), b))
        elif what == "stamp":
            b = draw(BAD_STAMP)
            t_ns = b.value
            slots.append(Slot(("stamp",), b))
        else:
            b = draw(BAD_FRAME)
            frame = b.value
            slots.append(Slot(("frame_id",), b))
    reject = [s.bad for s in slots if s.labels in (("stamp",), ("frame_id",)) and s.bad.invalid]
    try:
        arrays = [np.asarray(getattr(ref, a), dtype=float) for a in HORIZON_ARRAYS]
    except (TypeError, ValueError, OverflowError):
        arrays = None
    if arrays is None or arrays[0].ndim != 2 or any(a.shape != (N + 1, 3) for a in arrays):
        reject.append("horizon")
    elif not all(np.isfinite(a).all() for a in arrays):
        reject.append("horizon")
    T = ref.T_st
    if isinstance(T, bool) or not isinstance(T, (int, float, np.integer, np.floating)):
        reject.append("horizon.T_st")
    elif isinstance(T, int) and T > 2 ** 31:  # beyond the float range (10**400) or a Duration
        pass
    elif not (math.isfinite(T) and T > 0) or round(min(float(T), 1.0) * cv.NS_PER_S) < 1:
        reject.append("horizon.T_st")
    return (t_ns, ref, frame), slots, reject


@MALFORMED
@given(horizon_call())
def test_horizon_to_cdr_malformed(case):
    (t_ns, ref, frame), slots, reject = case
    m = build(cv.horizon_to_cdr, MultiDOFJointTrajectory, (t_ns, ref), {"frame_id": frame}, slots, reject)
    if m is not None:
        assert list(m.joint_names) == [cv.JOINT_EE, cv.JOINT_FORCE] and len(m.points) == len(ref.p_world_ee)
        for k, pt in enumerate(m.points):
            tfs = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
            assert abs(tfs - k * float(ref.T_st)) <= k * (0.5e-9 + 1e-15 * float(ref.T_st)) + 1e-12
            assert_unit(pt.transforms[0].rotation, f"points[{k}].transforms[0].rotation")
            for path, name in (("transforms.0.translation", "p_world_ee"), ("transforms.1.translation", "f_contact_surface"),
                               ("velocities.0.linear", "v_world_ee"), ("accelerations.0.angular", "omega_dot_body")):
                assert same_values(_xyz(get_path(pt, path)), np.asarray(getattr(ref, name), dtype=float)[k]), path


PATH_BAD_T_ST = st.one_of(  # beyond int32 seconds (of T_st or of the stamps): rejected naming the stamp
    st.sampled_from([NAN, INF, -INF, -1e-9, -1.0, None, "0.1", [0.1], 1e300, FMAX, 2.0 ** 31]).map(
        lambda t: Bad("T_st", t, True)),
    st.floats(0, FMAX).map(lambda t: Bad("T_st valid", t, False)),
)
PATH_BAD_STAMP = st.one_of(BAD_STAMP.filter(lambda b: b.invalid), st.just(Bad("edge", 10 ** 18, False)))


@st.composite
def path_call(draw):
    K = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    P, E = rng.normal(size=(K, 3)), rng.uniform(-3, 3, size=(K, 3))
    t_ns, T_st, frame = draw(st.integers(0, 10 ** 18)), draw(st.floats(0, 1)), draw(NAME)
    slots = []
    for what in some(draw, ["P", "E", "T_st", "stamp", "frame"]):
        if what in ("P", "E"):
            a = P if what == "P" else E
            label = ("pose.position",) if what == "P" else ("pose.orientation",)
            kind = pick(draw, ["nonfinite", "huge", "shape", "junk", "elem_junk"])
            if kind == "nonfinite":
                a = a.copy()
                a[draw(st.integers(0, K - 1)), draw(st.integers(0, 2))] = draw(NONFINITE)
                b = Bad(kind, a, True)
            elif kind == "huge":
                a = a.copy()
                a[draw(st.integers(0, K - 1)), draw(st.integers(0, 2))] = draw(HUGE)
                b = Bad(kind, a, False)
            elif kind == "shape":
                shape = pick(draw, [(K, 2), (K, 4), (K,), (0, 3), (K + 1, 3), (K, 3, 1), (3 * K,)])
                b = Bad(f"shape {shape}", np.resize(a, shape), True)
                label = ("path.poses",)
            elif kind == "junk":
                b = Bad(kind, either(draw, JUNK_NP, JUNK), False)
                label = ("path.poses",) + label
            else:
                rows = a.tolist()
                elem = either(draw, JUNK_NP_ELEM, JUNK_ELEM)
                rows[draw(st.integers(0, K - 1))][draw(st.integers(0, 2))] = elem
                b = Bad(kind, rows, False)
            if what == "P":
                P = b.value
            else:
                E = b.value
            slots.append(Slot(label, b))
        elif what == "T_st":
            b = draw(PATH_BAD_T_ST)
            T_st = b.value
            slots.append(Slot(("stamp", "T_st"), b))
        elif what == "stamp":
            b = draw(PATH_BAD_STAMP)
            t_ns = b.value
            slots.append(Slot(("stamp",), b))
        else:
            b = draw(BAD_FRAME)
            frame = b.value
            slots.append(Slot(("frame_id",), b))
    reject = [s.bad for s in slots if s.labels in (("stamp",), ("stamp", "T_st"), ("frame_id",)) and s.bad.invalid]
    try:
        Pa, Ea = np.asarray(P, dtype=float), np.asarray(E, dtype=float)
    except (TypeError, ValueError, OverflowError):  # not numbers
        Pa = Ea = np.zeros(0)
    if Pa.ndim != 2 or Pa.shape[1:] != (3,) or Pa.shape[0] == 0 or Ea.shape != Pa.shape:
        reject.append("path.poses")
    elif not np.isfinite(Pa).all():
        reject.append("pose.position")
    elif not np.isfinite(Ea).all():
        reject.append("pose.orientation")
    return (t_ns, T_st, P, E, frame), slots, reject


@MALFORMED
@given(path_call())
def test_path_to_cdr_malformed(case):
    (t_ns, T_st, P, E, frame), slots, reject = case
    m = build(cv.path_to_cdr, Path, (t_ns, T_st, P, E), {"frame_id": frame}, slots, reject)
    if m is not None:
        assert same_values([x for p in m.poses for x in _xyz(p.pose.position)], P)
        stamps = [cv.stamp_to_ns(p.header.stamp) for p in m.poses]
        assert len(m.poses) == len(P) and stamps[0] == t_ns and all(b >= a for a, b in zip(stamps, stamps[1:]))
        for k, p in enumerate(m.poses):
            assert_unit(p.pose.orientation, f"poses[{k}].orientation")


# --------------------------------------------------------------------------- builders: diagnostics


STATUS = st.tuples(st.sampled_from(["nmpc: hybrid", "pom", "rotorcraft: esc"]) | NAME,
                   st.sampled_from(sorted(cv.LEVELS)),
                   st.sampled_from(["ok", "input watchdog"]) | TEXT,
                   st.dictionaries(st.sampled_from(["t_solve_ms", "kappa"]) | TEXT,
                                   st.one_of(TEXT, st.integers(), FINITE), max_size=2))


DIAG_BAD_LEVEL = st.one_of(TEXT, st.sampled_from(["ok", "Ok", "FATAL", " OK", 0, 1, 2, 3, True, None, b"OK", 1.5,
                                                  (0,), ["OK"], {"OK": 0}, {"OK"}]))
DIAG_MESSAGE = st.one_of(FINITE, NONFINITE, st.none(), st.integers(), st.just(_OBJ), st.lists(st.floats(), max_size=3))
DIAG_VALUES = st.dictionaries(st.one_of(TEXT, st.integers(), st.floats()),
                              st.one_of(st.floats(), st.none(), st.integers(), TEXT, st.just([1.0, NAN])),
                              min_size=1, max_size=4)
DIAG_BAD_VALUES = st.sampled_from([None, [("k", 1)], "k=1", 5, [], ("k", "v")])
"""Not a mapping: rejected."""
DIAG_BAD_STATUS = st.sampled_from([None, (), ("nmpc", "OK"), ("nmpc", "OK", ""), ("nmpc", "OK", "", {}, "x"), "nmpc",
                                   (5, "OK", "", {}), (None, "OK", "", {}), (b"nmpc", "OK", "", {}), {"nmpc": "OK"}])
"""Not a (name: str, level, message, values) status: rejected."""


@st.composite
def diagnostics_call(draw):
    statuses = [list(s) for s in draw(st.lists(STATUS, max_size=4))]
    t_ns, hw = draw(STAMP), draw(TEXT)
    slots = []
    for what in some(draw, ["name", "level", "message", "values", "stamp", "many", "status", "statuses", "hw"]):
        if what == "status":
            b = Bad("status", draw(DIAG_BAD_STATUS), True)
            statuses.insert(draw(st.integers(0, len(statuses))), b.value)
            slots.append(Slot(("diagnostics",), b))
            continue
        if what == "statuses":
            b = Bad("statuses", pick(draw, [None, 5, "nmpc", b"x", {"nmpc": ("OK", "", {})}, _OBJ]), True)
            slots.append(Slot(("diagnostics",), b))
            return (t_ns, b.value, hw), slots
        if what == "hw":
            b = Bad("hardware_id", pick(draw, [None, 5, b"aphi", ["aphi"], 1.5]), True)
            hw = b.value
            slots.append(Slot(("diagnostics",), b))
            continue
        if what == "stamp":
            b = draw(BAD_STAMP)
            t_ns = b.value
            slots.append(Slot(("stamp",), b))
            continue
        if what == "many":
            name, level, message, values = draw(STATUS)
            statuses += [[f"{name} {i}", level, message, values] for i in range(draw(st.integers(5, 40)))]
            slots.append(Slot(("diagnostics",), Bad("many", len(statuses), False)))
            continue
        lists = [x for x in statuses if isinstance(x, list)]
        if not lists:
            lists = [list(draw(STATUS))]
            statuses.append(lists[0])
        s = lists[draw(st.integers(0, len(lists) - 1))]
        if what == "name":
            b = Bad("empty name", "", True)
            s[0] = b.value
            slots.append(Slot(("diagnostics.status.name",), b))
        elif what == "level":
            lvl = draw(DIAG_BAD_LEVEL)
            b = Bad("level", lvl, not (isinstance(lvl, str) and lvl in cv.LEVELS))
            s[1] = lvl
            slots.append(Slot(("diagnostics.status.level",), b))
        elif what == "message":  # any object: str() of it
            s[2] = draw(DIAG_MESSAGE)
            slots.append(Slot(("diagnostics.status.message",), Bad("message", s[2], False)))
        elif draw(st.booleans()):  # values of any type (formatted as text)
            s[3] = draw(DIAG_VALUES)
            slots.append(Slot(("diagnostics.status.values",), Bad("values", s[3], False)))
        else:
            s[3] = draw(DIAG_BAD_VALUES)
            slots.append(Slot(("diagnostics.status.values",), Bad("values", s[3], True)))
    return (t_ns, [tuple(s) if isinstance(s, list) else s for s in statuses], hw), slots


@MALFORMED
@given(diagnostics_call())
def test_diagnostics_to_msg_malformed(case):
    (t_ns, statuses, hw), slots = case
    m = expect(lambda: cv.diagnostics_to_msg(t_ns, statuses, hardware_id=hw), slots)
    if m is not None:
        check_msg(m)
        assert len(m.status) == len(statuses)
        assert all(int.from_bytes(s.level, "little") in cv.LEVELS.values() for s in m.status)


# --------------------------------------------------------------------------- parsers: generic message corruption


class MsgField(NamedTuple):
    path: str
    label: str
    read: bool = True  # False: the parser ignores it (corrupting it must not matter)
    huge: st.SearchStrategy = HUGE


class MsgFrame(NamedTuple):
    path: str
    label: str
    arg: str  # the parser's keyword for the expected frame
    expected: str | None  # its default


def _scale(draw, q):
    """A factor for a quaternion message: 0, 1e-7 (must be rejected) or up to components of FMAX."""
    big = max([abs(c) for c in (q.w, q.x, q.y, q.z) if math.isfinite(c)] + [1.0])
    return min((pick(draw, [0.0, 1e-7]) if draw(st.booleans()) else draw(st.floats(1e-5, FMAX))), FMAX / big)


def _qnorm(q):
    return math.sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z)


@st.composite
def corrupted_msg(draw, base, fields, frames, quats=()):
    """A valid message (``base``), 1-3 corruptions, then the wire: (msg, frame kwargs, slots,
    must_reject).  What must be rejected is judged on the final message: a non-finite value in a
    read field, an empty or (when checked) unexpected frame id, a (near) zero quaternion."""
    msg = draw(base)
    kwargs = {f.arg: pick(draw, [f.expected, None, get_path(msg, f.path)]) for f in frames}
    ops = ["float"] * 3 + ["frame"] * bool(frames) + ["quat"] * bool(quats) + ["stamp"]
    slots = []
    for op in ops_list(draw, ops):
        if op == "float":
            f = pick(draw, fields)
            kind = pick(draw, ["nonfinite", "huge", "any"])
            x = draw(NONFINITE if kind == "nonfinite" else f.huge if kind == "huge" else
                     st.floats())
            set_path(msg, f.path, float(x))
            slots.append(Slot((f.label,), Bad(f"{kind} {f.path}", x, False)))
        elif op == "frame":
            f = pick(draw, frames)
            value = (pick(draw, ["", "world ", "World", "body", "world", "ee", "surface"]) if draw(st.booleans())
                     else draw(NAME))
            set_path(msg, f.path, value)
            slots.append(Slot((f.label,), Bad(f"frame {f.path}", value, False)))
        elif op == "quat":
            path, label = pick(draw, quats)
            q = get_path(msg, path)
            s = _scale(draw, q)
            for c in "wxyz":
                setattr(q, c, float(getattr(q, c) * s))
            slots.append(Slot((label,), Bad(f"scaled quaternion {path}", s, False)))
        else:
            sec, ns = draw(st.integers(-2 ** 31, 2 ** 31 - 1)), draw(st.integers(0, 2 ** 32 - 1))
            set_path(msg, "header.stamp.sec", sec)
            set_path(msg, "header.stamp.nanosec", ns)
            slots.append(Slot(("stamp",), Bad("any stamp", (sec, ns), False)))
    reject = [f.label for f in fields if f.read and not math.isfinite(get_path(msg, f.path))]
    for f in frames:
        value, checked = get_path(msg, f.path), kwargs[f.arg]
        if value == "" or (checked is not None and value != checked):
            reject.append(f.label)
    for path, label in quats:
        q = get_path(msg, path)
        if all(map(math.isfinite, (q.w, q.x, q.y, q.z))) and _qnorm(q) < 5e-7:
            reject.append(label)
    return wire(msg), kwargs, slots, reject


def _xyz_fields(prefix, label, read=True, huge=HUGE):
    return [MsgField(f"{prefix}.{c}", label, read, huge) for c in "xyz"]


def _wxyz_fields(prefix, label, read=True):
    return [MsgField(f"{prefix}.{c}", label, read) for c in "wxyz"]


def parse(decode, case):
    """``decode`` (a ``*_from_cdr``) of the corrupted message; (message, result or None)."""
    msg, kwargs, slots, reject = case
    out = parse_call(decode, msg, (), kwargs, slots, reject)
    if out is not None:
        assert out[0] == cv.stamp_to_ns(msg.header.stamp)
    return msg, out


def _unit_of(q):
    """A Quaternion message as a unit [w, x, y, z] (components up to the float range)."""
    q = np.array([q.w, q.x, q.y, q.z])
    q = q / np.max(np.abs(q))
    return q / np.linalg.norm(q)


IMU_BASE = st.builds(lambda f, w, s: cv.imu_to_msg(T0, f, w, accel_std=s, gyro_std=s), vec(3), vec(3), st.floats(0, 1))
IMU_FIELDS = (_xyz_fields("linear_acceleration", "imu.linear_acceleration")
              + _xyz_fields("angular_velocity", "imu.angular_velocity")
              + _wxyz_fields("orientation", "imu.orientation", read=False)
              + [MsgField(f"{c}.{i}", c, False) for c in ("linear_acceleration_covariance",
                                                          "angular_velocity_covariance") for i in (0, 4)])
IMU_FRAMES = [MsgFrame("header.frame_id", "imu.header.frame_id", "frame_id", cv.FRAME_BODY)]


@MALFORMED
@given(corrupted_msg(IMU_BASE, IMU_FIELDS, IMU_FRAMES))
def test_imu_from_cdr_malformed(case):
    m, out = parse(cv.imu_from_cdr, case)
    if out is not None:
        assert out[1].tolist() == _xyz(m.linear_acceleration) and out[2].tolist() == _xyz(m.angular_velocity)


POSE_BASE = st.builds(lambda p, q, f: cv.pose_to_msg(T0, p, q, f), vec(3), UNIT_Q, st.sampled_from(["world", "ee"]))
POSE_FIELDS = _xyz_fields("pose.position", "pose.position") + _wxyz_fields("pose.orientation", "pose.orientation")
POSE_FRAMES = [MsgFrame("header.frame_id", "pose.header.frame_id", "frame_id", cv.FRAME_WORLD)]


@MALFORMED
@given(corrupted_msg(POSE_BASE, POSE_FIELDS, POSE_FRAMES, quats=[("pose.orientation", "pose.orientation")]))
def test_pose_from_cdr_malformed(case):
    m, out = parse(cv.pose_from_cdr, case)
    if out is not None:
        assert out[1].tolist() == _xyz(m.pose.position)
        assert_unit(out[2], "pose_from_cdr q")
        assert np.allclose(out[2], _unit_of(m.pose.orientation), rtol=0, atol=1e-12)


WRENCH_BASE = st.builds(lambda f, t, fr: cv.wrench_to_msg(T0, f, t, fr), vec(3), vec(3),
                        st.sampled_from(["surface", "ee"]))


@MALFORMED
@given(corrupted_msg(WRENCH_BASE,
                     _xyz_fields("wrench.force", "wrench.force") + _xyz_fields("wrench.torque", "wrench.torque"),
                     [MsgFrame("header.frame_id", "wrench.header.frame_id", "frame_id", None)]))
def test_wrench_from_cdr_malformed(case):
    m, out = parse(cv.wrench_from_cdr, case)
    if out is not None:
        assert out[1].tolist() == _xyz(m.wrench.force) and out[2].tolist() == _xyz(m.wrench.torque)


ACCEL_BASE = st.builds(lambda a, b: cv.accel_to_msg(T0, a, b), vec(3), vec(3))


@MALFORMED
@given(corrupted_msg(ACCEL_BASE,
                     _xyz_fields("accel.linear", "accel.linear") + _xyz_fields("accel.angular", "accel.angular"),
                     [MsgFrame("header.frame_id", "accel.header.frame_id", "frame_id", cv.FRAME_WORLD)]))
def test_accel_from_cdr_malformed(case):
    m, out = parse(cv.accel_from_cdr, case)
    if out is not None:
        assert out[1].tolist() == _xyz(m.accel.linear) and out[2].tolist() == _xyz(m.accel.angular)


ODOM_BASE = st.builds(lambda p, q, v, w, c: cv.odometry_to_msg(T0, p, q, v, w, _cov(c, 1), _cov(c, 2)),
                      vec(3), UNIT_Q, vec(3), vec(3), COV)
ODOM_FIELDS = (_xyz_fields("pose.pose.position", "odometry.pose.position")
               + _wxyz_fields("pose.pose.orientation", "odometry.pose.orientation")
               + _xyz_fields("twist.twist.linear", "odometry.twist.linear")
               + _xyz_fields("twist.twist.angular", "odometry.twist.angular")
               + [MsgField(f"{c}.{i}", f"odometry.{c.split('.')[0]}.covariance", False)
                  for c in ("pose.covariance", "twist.covariance") for i in (0, 7, 35)])
ODOM_FRAMES = [MsgFrame("header.frame_id", "odometry.header.frame_id", "frame_id", cv.FRAME_WORLD),
               MsgFrame("child_frame_id", "odometry.child_frame_id", "child_frame_id", cv.FRAME_BODY)]


@MALFORMED
@given(corrupted_msg(ODOM_BASE, ODOM_FIELDS, ODOM_FRAMES,
                     quats=[("pose.pose.orientation", "odometry.pose.orientation")]))
def test_odometry_from_cdr_malformed(case):
    m, out = parse(cv.odometry_from_cdr, case)
    if out is not None:
        _, p, q, v, w = out
        assert p.tolist() == _xyz(m.pose.pose.position) and w.tolist() == _xyz(m.twist.twist.angular)
        assert_unit(q, "odometry_from_cdr q")
        assert np.allclose(q, _unit_of(m.pose.pose.orientation), rtol=0, atol=1e-12)
        v_body = np.array(_xyz(m.twist.twist.linear))
        s = max(float(np.abs(v).max()), 1e-300)  # scaled: near the float range R^T v overflows
        assert np.allclose(quat_to_matrix(q).T @ (v / s), v_body / s, rtol=0, atol=1e-9)


@MALFORMED
@given(corrupted_msg(ODOM_BASE, [MsgField(f"{c}.{i}", f"odometry.{c.split('.')[0]}.covariance")
                                 for c in ("pose.covariance", "twist.covariance") for i in range(36)], []))
def test_odometry_covariances_malformed(case):
    m, kwargs, slots, reject = case
    out = parse_call(lambda data: cv.odometry_covariances(deserialize_message(data, Odometry)), m, (), kwargs,
                     slots, reject)
    if out is not None:
        assert out[0].reshape(-1).tolist() == list(m.pose.covariance)
        assert out[1].reshape(-1).tolist() == list(m.twist.covariance)


# --------------------------------------------------------------------------- parsers: rotors


@st.composite
def rotor_msg(draw):
    n = draw(st.integers(0, 12))
    speeds = draw(vec(n, lo=0.0, hi=200.0))
    m = cv.rotor_speeds_to_msg(T0, speeds, frame_id=pick(draw, ["body", "base_link"]))
    frame_arg = pick(draw, [None, m.header.frame_id, "body"])
    n_arg = n
    slots = []
    for op in ops_list(draw, ["shuffle", "rename", "drop", "add", "duplicate", "nonfinite", "huge",
                                             "velocity_length", "position_effort", "frame", "n", "stamp"]):
        names, vel = list(m.name), list(m.velocity)
        if op == "shuffle":
            perm_ = perm(draw, len(names))
            m.name = [names[i] for i in perm_]
            if len(vel) == len(names):
                m.velocity = [vel[i] for i in perm_]
            slots.append(Slot(("joint_state.name",), Bad(op, perm_, False)))
        elif op == "rename" and names:
            names[draw(st.integers(0, len(names) - 1))] = (
                pick(draw, ["rotor0", "rotor13", "Rotor1", "rotor 1", ""]) if draw(st.booleans()) else draw(TEXT))
            m.name = names
            slots.append(Slot(("joint_state.name",), Bad(op, names, sorted(names) != sorted(cv.rotor_names(n_arg)))))
        elif op == "drop" and names:
            i = draw(st.integers(0, len(names) - 1))
            m.name = names[:i] + names[i + 1:]
            slots.append(Slot(("joint_state.name",), Bad(op, i, True)))
        elif op == "add":
            m.name = names + [pick(draw, ["rotor1", f"rotor{len(names) + 1}", "extra"])]
            slots.append(Slot(("joint_state.name",), Bad(op, list(m.name), True)))
        elif op == "duplicate" and len(names) >= 2:
            i, j = perm(draw, len(names))[:2]
            names[j] = names[i]
            m.name = names
            slots.append(Slot(("joint_state.name",), Bad(op, names, True)))
        elif op in ("nonfinite", "huge") and vel:
            i = draw(st.integers(0, len(vel) - 1))
            vel[i] = draw(NONFINITE if op == "nonfinite" else HUGE)
            m.velocity = vel
            slots.append(Slot(("joint_state.velocity",), Bad(op, vel[i], op == "nonfinite")))
        elif op == "velocity_length":
            k = draw(st.integers(0, len(vel) + 3).filter(lambda k: k != len(vel)))
            m.velocity = (vel + [50.0] * 4)[:k]
            slots.append(Slot(("joint_state.velocity",), Bad(op, k, True)))
        elif op == "position_effort":  # documented empty, not read
            m.position = draw(st.lists(st.floats(), max_size=4))
            m.effort = draw(st.lists(st.floats(), max_size=4))
            slots.append(Slot(("joint_state.position", "joint_state.effort"), Bad(op, None, False)))
        elif op == "frame":
            f = (pick(draw, ["", "world", "body"]) if draw(st.booleans()) else draw(NAME))
            m.header.frame_id = f
            slots.append(Slot(("joint_state.header.frame_id",), Bad(op, f, f == "" or (frame_arg not in (None, f)))))
        elif op == "n":
            n_arg = draw(st.integers(-1, 14).filter(lambda k: k != n))
            slots.append(Slot(("joint_state.name", "joint_state.velocity"), Bad(op, n_arg, True)))
        else:
            m.header.stamp.sec = draw(st.integers(-2 ** 31, 2 ** 31 - 1))
            slots.append(Slot(("stamp",), Bad(op, m.header.stamp.sec, False)))
    reject = []  # judged on the final message
    if m.header.frame_id == "" or frame_arg not in (None, m.header.frame_id):
        reject.append("joint_state.header.frame_id")
    if len(m.name) != n_arg or set(m.name) != set(cv.rotor_names(max(n_arg, 0))):
        reject.append("joint_state.name")
    if len(m.velocity) != n_arg or not all(map(math.isfinite, m.velocity)):
        reject.append("joint_state.velocity")
    return wire(m), n_arg, frame_arg, slots, reject


@MALFORMED
@given(rotor_msg())
def test_rotor_speeds_from_cdr_malformed(case):
    m, n, frame, slots, reject = case
    out = parse_call(cv.rotor_speeds_from_cdr, m, (n,), {"frame_id": frame}, slots, reject)
    if out is not None:
        speeds = out[1]
        assert speeds.shape == (n,)
        index = {name: i for i, name in enumerate(m.name)}
        assert speeds.tolist() == [m.velocity[index[name]] for name in cv.rotor_names(n)]  # rotor1..N order


# --------------------------------------------------------------------------- parsers: horizon, path, diagnostics


HORIZON_FIELDS = {  # read fields of each point -> the name a ConversionError gives them
    "transforms.0.translation": "transforms[0].translation", "transforms.1.translation": "transforms[1].translation",
    "velocities.0.linear": "velocities[0].linear", "velocities.0.angular": "velocities[0].angular",
    "accelerations.0.linear": "accelerations[0].linear", "accelerations.0.angular": "accelerations[0].angular",
}
HORIZON_IGNORED = ("transforms.1.rotation", "velocities.1.linear", "velocities.1.angular", "accelerations.1.linear")


@st.composite
def horizon_msg(draw):
    N = either(draw, st.integers(1, 4), st.integers(1, 20))
    ref = _ref(draw(SEED), N, draw(st.floats(1e-3, 1.0)))
    m = cv.horizon_to_msg(draw(st.integers(0, 10 ** 18)), ref, frame_id=pick(draw, ["world", "map"]))
    frame_arg = pick(draw, [None, m.header.frame_id, "world"])
    slots = []
    ops = ["nonfinite", "huge", "ignored", "quat", "joint_names", "truncate", "structure", "time", "frame", "stamp"]
    for op in ops_list(draw, ops):
        pts = m.points
        k = draw(st.integers(0, len(pts) - 1)) if pts else None
        whole = k is not None and len(pts[k].transforms) == len(pts[k].velocities) == len(pts[k].accelerations) == 2
        if op in ("nonfinite", "huge") and whole:
            path, name = pick(draw, sorted(HORIZON_FIELDS.items()))
            x = draw(NONFINITE if op == "nonfinite" else HUGE)
            set_path(pts[k], f"{path}.{pick(draw, 'xyz')}", x)
            slots.append(Slot((f"points[{k}].{name}",), Bad(op, x, op == "nonfinite")))
        elif op == "ignored" and whole:
            path = pick(draw, HORIZON_IGNORED)
            leaf = pick(draw, "wxyz" if path.endswith("rotation") else "xyz")
            x = either(draw, NONFINITE, HUGE)
            set_path(pts[k], f"{path}.{leaf}", x)
            slots.append(Slot((f"points[{k}]",), Bad(f"ignored {path}", x, False)))
        elif op == "quat" and k is not None and pts[k].transforms:
            q = pts[k].transforms[0].rotation
            s = _scale(draw, q)
            q.w, q.x, q.y, q.z = q.w * s, q.x * s, q.y * s, q.z * s
            slots.append(Slot((f"points[{k}].transforms[0].rotation",), Bad("scaled rotation", s, s < 1e-6)))
        elif op == "joint_names":
            names = pick(draw, [[cv.JOINT_FORCE, cv.JOINT_EE], [cv.JOINT_EE], [], [cv.JOINT_EE, cv.JOINT_FORCE, "x"],
                                          ["end_effector ", cv.JOINT_FORCE], ["ee", "force"]])
            m.joint_names = names
            slots.append(Slot(("horizon.joint_names",), Bad(op, names, True)))
        elif op == "truncate" and pts:
            keep = draw(st.integers(0, len(pts) - 1))
            m.points = pts[:keep]
            slots.append(Slot(("horizon.points",), Bad(f"{keep} points", keep, keep < 2)))
        elif op == "structure" and k is not None:
            what = pick(draw, ["transforms", "velocities", "accelerations"])
            seq = list(getattr(pts[k], what))
            setattr(pts[k], what, pick(draw, [seq[:1], [], seq + seq[:1]]))
            slots.append(Slot((f"horizon.points[{k}]",), Bad(f"{what} count", len(getattr(pts[k], what)), True)))
        elif op == "time" and k is not None:
            kind = pick(draw, ["start", "swap", "rescale", "any"])
            d = pts[k].time_from_start
            if kind == "start":
                d0 = pts[0].time_from_start
                d0.sec, d0.nanosec = pick(draw, [(0, 1000), (0, 999_999_999), (-1, 0), (1, 0)])
                invalid = True
            elif kind == "swap" and len(pts) >= 3 and k >= 1:
                j = 1 if k != 1 else 2
                a, b = pts[k].time_from_start, pts[j].time_from_start
                (a.sec, a.nanosec), (b.sec, b.nanosec) = (b.sec, b.nanosec), (a.sec, a.nanosec)
                invalid = True
            elif kind == "rescale":
                step = draw(st.integers(1, 10 ** 9))
                for i, pt in enumerate(pts):
                    pt.time_from_start.sec, pt.time_from_start.nanosec = divmod(i * step, cv.NS_PER_S)
                invalid = False
            else:
                d.sec, d.nanosec = draw(st.integers(-2 ** 31, 2 ** 31 - 1)), draw(st.integers(0, 2 ** 32 - 1))
                invalid = k == 0 and (d.sec, d.nanosec) != (0, 0)
            slots.append(Slot(("time_from_start",), Bad(f"time {kind}", k, invalid)))
        elif op == "frame":
            f = (pick(draw, ["", "map", "world"]) if draw(st.booleans()) else draw(NAME))
            m.header.frame_id = f
            slots.append(Slot(("horizon.header.frame_id",), Bad(op, f, f == "" or frame_arg not in (None, f))))
        elif op == "stamp":
            m.header.stamp.sec = draw(st.integers(-2 ** 31, 2 ** 31 - 1))
            slots.append(Slot(("stamp",), Bad(op, m.header.stamp.sec, False)))
    return wire(m), frame_arg, slots, _horizon_must_reject(m, frame_arg)


def _horizon_must_reject(m, frame_arg):
    """What the documented format rules out, judged on the final message."""
    reject = []
    if m.header.frame_id == "" or frame_arg not in (None, m.header.frame_id):
        reject.append("horizon.header.frame_id")
    if list(m.joint_names) != [cv.JOINT_EE, cv.JOINT_FORCE]:
        reject.append("horizon.joint_names")
    if len(m.points) < 2:
        reject.append("horizon.points")
    times = []
    for k, pt in enumerate(m.points):
        if not (len(pt.transforms) == len(pt.velocities) == len(pt.accelerations) == 2):
            reject.append(f"horizon.points[{k}]")
            continue
        for path, name in HORIZON_FIELDS.items():
            if not all(math.isfinite(getattr(get_path(pt, path), c)) for c in "xyz"):
                reject.append(f"points[{k}].{name}")
        q = pt.transforms[0].rotation
        if not all(map(math.isfinite, (q.w, q.x, q.y, q.z))) or _qnorm(q) < 5e-7:
            reject.append(f"points[{k}].transforms[0].rotation")
        times.append(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
    steps = np.diff(times)
    if times and (times[0] != 0.0 or (steps <= 0).any() or (steps.size and np.ptp(steps) > 1e-3)):
        reject.append("time_from_start")
    return reject


@MALFORMED
@given(horizon_msg())
def test_horizon_from_cdr_malformed(case):
    m, frame, slots, reject = case
    out = parse_call(cv.horizon_from_cdr, m, (), {"frame_id": frame}, slots, reject)
    if out is not None:
        t0, ref = out
        assert ref.N >= 1 and ref.T_st > 0 and ref.N + 1 == len(m.points) and t0 == cv.stamp_to_ns(m.header.stamp)
        assert all(getattr(ref, a).shape == (ref.N + 1, 3) for a in HORIZON_ARRAYS)
        for k, pt in enumerate(m.points):
            for path, name in (("transforms.0.translation", "p_world_ee"), ("transforms.1.translation", "f_contact_surface"),
                               ("velocities.0.linear", "v_world_ee"), ("velocities.0.angular", "omega_body"),
                               ("accelerations.0.linear", "a_world_ee"), ("accelerations.0.angular", "omega_dot_body")):
                assert getattr(ref, name)[k].tolist() == _xyz(get_path(pt, path)), (k, path)
            R = quat_to_matrix(_unit_of(pt.transforms[0].rotation))
            assert np.allclose(euler_to_matrix(ref.eta[k]), R, rtol=0, atol=1e-9), k


PATH_BASE = st.builds(lambda K, seed, f: cv.path_to_msg(T0, 0.1, np.random.default_rng(seed).normal(size=(K, 3)),
                                                        np.random.default_rng(seed + 1).uniform(-3, 3, size=(K, 3)), f),
                      st.integers(1, 10), st.integers(0, 2 ** 31), st.sampled_from(["world", "map"]))


@st.composite
def path_msg(draw):
    m = draw(PATH_BASE)
    frame_arg = pick(draw, [None, m.header.frame_id, "world"])
    slots = []
    for op in ops_list(draw, ["nonfinite", "huge", "quat", "pose_frame", "frame", "empty", "truncate"]):
        K = len(m.poses)
        k = draw(st.integers(0, K - 1)) if K else None
        if op in ("nonfinite", "huge") and k is not None:
            field = pick(draw, ["position", "orientation"])
            leaf = pick(draw, "xyz" if field == "position" else "wxyz")
            x = draw(NONFINITE if op == "nonfinite" else HUGE)
            set_path(m.poses[k], f"pose.{field}.{leaf}", x)
            slots.append(Slot((f"pose.{field}",), Bad(op, x, op == "nonfinite")))
        elif op == "quat" and k is not None:
            q = m.poses[k].pose.orientation
            s = _scale(draw, q)
            q.w, q.x, q.y, q.z = q.w * s, q.x * s, q.y * s, q.z * s
            slots.append(Slot(("pose.orientation",), Bad("scaled", s, s < 1e-6)))
        elif op == "pose_frame" and k is not None:
            f = (pick(draw, ["", "map", "world"]) if draw(st.booleans()) else draw(NAME))
            m.poses[k].header.frame_id = f
            slots.append(Slot(("pose.header.frame_id",), Bad(op, f, f == "" or frame_arg not in (None, f))))
        elif op == "frame":
            f = (pick(draw, ["", "map", "world"]) if draw(st.booleans()) else draw(NAME))
            m.header.frame_id = f
            slots.append(Slot(("path.header.frame_id",), Bad(op, f, f == "" or frame_arg not in (None, f))))
        elif op == "empty":
            m.poses = []
            slots.append(Slot(("path.poses",), Bad(op, 0, True)))
        elif op == "truncate" and K:
            m.poses = m.poses[:draw(st.integers(1, K))]
            slots.append(Slot(("path.poses",), Bad(op, len(m.poses), False)))
    reject = []  # judged on the final message
    if m.header.frame_id == "" or frame_arg not in (None, m.header.frame_id):
        reject.append("path.header.frame_id")
    if not m.poses:
        reject.append("path.poses")
    for k, ps in enumerate(m.poses):
        p, q = ps.pose.position, ps.pose.orientation
        if ps.header.frame_id == "" or frame_arg not in (None, ps.header.frame_id):
            reject.append("pose.header.frame_id")
        if not all(map(math.isfinite, (p.x, p.y, p.z))):
            reject.append("pose.position")
        if not all(map(math.isfinite, (q.w, q.x, q.y, q.z))) or _qnorm(q) < 5e-7:
            reject.append("pose.orientation")
    return wire(m), frame_arg, slots, reject


@MALFORMED
@given(path_msg())
def test_path_from_cdr_malformed(case):
    m, frame, slots, reject = case
    out = parse_call(cv.path_from_cdr, m, (), {"frame_id": frame}, slots, reject)
    if out is not None:
        stamps, P, Q = out
        K = len(m.poses)
        assert stamps.shape == (K,) and P.shape == (K, 3) and Q.shape == (K, 4)
        assert stamps.tolist() == [cv.stamp_to_ns(p.header.stamp) for p in m.poses]
        assert P.tolist() == [_xyz(p.pose.position) for p in m.poses]
        for k in range(K):
            assert_unit(Q[k], f"path_from_msg q[{k}]")


WORDS = st.sampled_from(["", "nmpc: hybrid", "pom", "rotorcraft: esc", "nan", "inf", "1e308"]) | TEXT
WORD_PAIRS = st.lists(st.tuples(WORDS, WORDS), max_size=2)


@st.composite
def diagnostics_msg(draw):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    statuses, slots = [], []
    for _ in range(draw(st.integers(1, 5))):
        level = either(draw, st.integers(0, 3), st.integers(0, 255))
        values = [KeyValue(key=k, value=v) for k, v in draw(WORD_PAIRS)]
        statuses.append(DiagnosticStatus(level=bytes([level]), name=draw(WORDS), message=draw(WORDS),
                                         hardware_id="aphi", values=values))
        slots.append(Slot(("diagnostics.status.level",), Bad("level", level, level > 3)))
    return wire(DiagnosticArray(status=statuses)), slots


@MALFORMED
@given(diagnostics_msg())
def test_diagnostics_from_msg_malformed(case):
    m, slots = case
    out = parse_call(lambda data: cv.diagnostics_from_msg(deserialize_message(data, DiagnosticArray)), m, (), {},
                     slots, None)
    if out is not None:
        assert set(out) == {s.name for s in m.status}
        for level, message, values in out.values():
            assert level in cv.LEVELS and isinstance(message, str) and all(isinstance(v, str) for v in values.values())


# --------------------------------------------------------------------------- parsers: corrupted serialized bytes


def _cdr_bases():
    """A few valid serialized messages per type a *_from_cdr parses: (type name, msg type, bytes, extra args)."""
    rng = np.random.default_rng(7)
    out = []
    for k in range(3):
        speeds = rng.uniform(16, 100, size=6).tolist()
        msgs = [
            ("imu", Imu, cv.imu_to_msg(T0 + k, rng.normal(size=3), rng.normal(size=3), accel_std=0.05), ()),
            ("wrench", WrenchStamped, cv.wrench_to_msg(T0 + k, rng.normal(size=3), rng.normal(size=3), "ee"), ()),
            ("pose", PoseStamped, cv.pose_to_msg(T0 + k, rng.normal(size=3), _unit4(rng.normal(size=4))), ()),
            ("accel", AccelStamped, cv.accel_to_msg(T0 + k, rng.normal(size=3), rng.normal(size=3)), ()),
            ("odometry", Odometry, cv.odometry_to_msg(T0 + k, rng.normal(size=3), _unit4(rng.normal(size=4)),
                                                      rng.normal(size=3), rng.normal(size=3), _cov("rand", k)), ()),
            ("rotor_speeds", JointState, cv.rotor_speeds_to_msg(T0 + k, speeds, frame_id="body"), (6,)),
            ("horizon", MultiDOFJointTrajectory, cv.horizon_to_msg(T0 + k, _ref(k, 2 + 3 * k, 0.1)), ()),
            ("clock", Clock, cv.clock_to_msg(T0 + k), ()),
            ("path", Path, cv.path_to_msg(T0 + k, 0.1, rng.normal(size=(k + 1, 3)), rng.normal(size=(k + 1, 3))), ()),
        ]
        out += [(name, msg_type, serialize_message(msg), extra) for name, msg_type, msg, extra in msgs]
    return out


CDR_BASES = _cdr_bases()
CDR_NAMES = sorted({b[0] for b in CDR_BASES})
SPECIAL_DOUBLES = st.sampled_from([NAN, INF, -INF, 1e308, -1e308, 1e200, 0.0, 5e-324])
SPECIAL_U32 = st.sampled_from([0, 1, 2, 7, 255, 2 ** 31, 2 ** 32 - 1])


@st.composite
def corrupted_bytes(draw):
    """A recipe of 1-3 byte-level corruptions (positions as fractions of the buffer length, so one
    recipe corrupts a buffer of any type): truncation, byte overwrites, a special double or u32
    (length field) written over an aligned slot, junk appended, another message's bytes."""
    ops = []
    for op in ops_list(draw, ["truncate", "byte", "double", "u32", "append", "encapsulation", "other_type"]):
        if op == "truncate":
            ops.append((op, draw(st.floats(0, 1, exclude_max=True))))
        elif op == "byte":
            ops.append((op, draw(st.floats(0, 1, exclude_max=True)), draw(st.integers(0, 255))))
        elif op == "double":
            ops.append((op, draw(st.floats(0, 1, exclude_max=True)), draw(SPECIAL_DOUBLES)))
        elif op == "u32":
            ops.append((op, draw(st.floats(0, 1, exclude_max=True)), draw(SPECIAL_U32)))
        elif op == "append":
            ops.append((op, draw(st.binary(min_size=1, max_size=16))))
        elif op == "encapsulation":
            ops.append((op, pick(draw, [b"\x00\x00", b"\x00\x02", b"\x01\x01", b"\xff\xff"])))
        else:
            ops.append((op, draw(st.integers(0, len(CDR_BASES) - 1))))
    return draw(st.integers(0, 2)), ops


def _apply(ops, data):
    """The corrupted buffer."""
    import struct

    b = bytearray(data)
    for op, *a in ops:
        if op == "other_type":
            b = bytearray(CDR_BASES[a[0]][2])
            continue
        n = len(b)
        at = int(a[0] * n) if op in ("truncate", "byte", "double", "u32") else None
        if op in ("double", "u32"):
            size = 8 if op == "double" else 4
            at = 4 + ((at - 4) // size) * size if at >= 4 else 4  # aligned after the encapsulation
            if at + size > n:
                continue
        if op == "truncate":
            del b[at:]
        elif op == "byte" and n:
            b[at] = a[1]
        elif op == "double":
            b[at:at + 8] = struct.pack("<d", a[1])
        elif op == "u32":
            b[at:at + 4] = struct.pack("<I", a[1])
        elif op == "append":
            b += a[0]
        elif op == "encapsulation" and n >= 2:
            b[:2] = a[0]
    return bytes(b)


def _outcome(call):
    try:
        return "value", call()
    except cv.ConversionError as exc:
        assert str(exc), "empty ConversionError"
        return "rejected", None


@MALFORMED
@given(corrupted_bytes())
def test_from_cdr_parsers_on_corrupted_bytes(recipe):
    """Every *_from_cdr on a corrupted buffer of its own type (or another's): a ConversionError
    or exactly what it gives on rclpy's reading of the buffer (deserialize_message, then
    serialize_message: rmw's usual layout), which is itself a ConversionError or a finite result."""
    variant, ops = recipe
    for name in CDR_NAMES:
        _, msg_type, data, extra = [b for b in CDR_BASES if b[0] == name][variant]
        data = _apply(ops, data)
        parse = getattr(cv, f"{name}_from_cdr")
        try:
            msg = deserialize_message(data, msg_type)
        except Exception:  # noqa: BLE001 - rclpy raises several types for a bad buffer
            msg = None
        if msg is None:
            ref = ("rejected", None)
        else:
            ref = _outcome(lambda: parse(serialize_message(msg), *extra))
            if ref[0] == "value":
                assert_finite(ref[1], f"{name}_from_cdr")
        got = _outcome(lambda: parse(data, *extra))
        assert got[0] == ref[0] and same(got[1], ref[1]), \
            f"{name}_from_cdr: {got!r:.300}; of rclpy's reading: {ref!r:.300}"


# --------------------------------------------------------------------------- round trips on valid inputs


VEC_ANY = vec(3, FINITE)
Q_ANY = st.lists(st.floats(-1e100, 1e100), min_size=4, max_size=4).filter(lambda q: 1e-3 < np.linalg.norm(q))


@ROUND_TRIP
@given(STAMP, NAME, st.floats(0, 1e6))
def test_round_trip_time(t_ns, frame, t):
    assert cv.stamp_to_ns(wire(cv.ns_to_stamp(t_ns))) == t_ns
    assert cv.clock_from_cdr(valid(cv.clock_to_cdr(t_ns), Clock)) == t_ns
    h = wire(cv.header(t_ns, frame))
    assert cv.stamp_to_ns(h.stamp) == t_ns and h.frame_id == frame
    assert abs(cv.ns_to_sec(cv.sec_to_ns(t)) - t) <= 0.5e-9 + 1e-15 * t


@ROUND_TRIP
@given(STAMP, VEC_ANY, VEC_ANY, VEC_ANY, VEC_ANY, VEC_ANY, VEC_ANY)
def test_round_trip_imu_wrench_accel(t_ns, f, w, force, torque, a, alpha):
    t, f2, w2 = cv.imu_from_cdr(valid(cv.imu_to_cdr(t_ns, f, w), Imu))
    assert t == t_ns and f2.tolist() == f and w2.tolist() == w
    t, force2, torque2 = cv.wrench_from_cdr(valid(cv.wrench_to_cdr(t_ns, force, torque), WrenchStamped), "surface")
    assert t == t_ns and force2.tolist() == force and torque2.tolist() == torque
    t, a2, alpha2 = cv.accel_from_cdr(valid(cv.accel_to_cdr(t_ns, a, alpha), AccelStamped))
    assert t == t_ns and a2.tolist() == a and alpha2.tolist() == alpha


def valid(data: bytes, msg_type) -> bytes:
    """The bytes, after :func:`check_cdr`."""
    check_cdr(data, msg_type)
    return data


def _close_q(q, q_expected):
    q_expected = np.asarray(q_expected, float) / np.linalg.norm(q_expected)
    assert np.allclose(q, q_expected, rtol=0, atol=1e-12), (q, q_expected)


@ROUND_TRIP
@given(STAMP, VEC_ANY, Q_ANY)
def test_round_trip_pose(t_ns, p, q):
    t, p2, q2 = cv.pose_from_cdr(valid(cv.pose_to_cdr(t_ns, p, q), PoseStamped))
    assert t == t_ns and p2.tolist() == p
    _close_q(q2, q)


@ROUND_TRIP
@given(STAMP, VEC_ANY, Q_ANY, vec(3, st.floats(-1e150, 1e150)), VEC_ANY, st.integers(0, 2 ** 32 - 1))
def test_round_trip_odometry(t_ns, p, q, v, w, seed):
    A = np.random.default_rng(seed).normal(size=(6, 6))
    pose_cov, twist_cov = A @ A.T, A.T @ A
    data = cv.odometry_to_cdr(t_ns, p, q, v, w, pose_cov.reshape(-1), twist_cov.reshape(-1))
    m = check_cdr(data, Odometry)
    t, p2, q2, v2, w2 = cv.odometry_from_cdr(data)
    assert t == t_ns and p2.tolist() == p and w2.tolist() == w
    _close_q(q2, q)
    tol = 1e-12 * np.abs(v).max() + 1e-300
    assert np.allclose(v2, v, rtol=0, atol=tol)
    R = quat_to_matrix(q2)
    lin = m.twist.twist.linear
    assert np.allclose([lin.x, lin.y, lin.z], R.T @ np.asarray(v), rtol=0, atol=tol)
    Pc, Tc = cv.odometry_covariances(m)
    assert np.array_equal(Pc, pose_cov)
    Tm = np.eye(6)
    Tm[:3, :3] = R  # back from the body frame to the world frame
    assert np.allclose(Tm @ Tc @ Tm.T, twist_cov, rtol=0, atol=1e-9 * np.abs(twist_cov).max())


@ROUND_TRIP
@given(st.integers(0, 12).flatmap(lambda n: st.tuples(vec(n, FINITE), st.permutations(range(n)))), STAMP)
def test_round_trip_rotor_speeds_any_order(speeds_perm, t_ns):
    speeds, perm = speeds_perm
    m = check_cdr(cv.rotor_speeds_to_cdr(t_ns, speeds), JointState)
    assert list(m.name) == cv.rotor_names(len(speeds))
    m.name, m.velocity = [m.name[i] for i in perm], [m.velocity[i] for i in perm]
    t, speeds2 = cv.rotor_speeds_from_cdr(serialize_message(m), len(speeds))
    assert t == t_ns and speeds2.tolist() == speeds


@ROUND_TRIP
@given(st.integers(1, 25), st.integers(0, 2 ** 32 - 1), st.floats(1e-3, 1.0), st.integers(0, 10 ** 18),
       st.floats(0.0, 1e6))
def test_round_trip_horizon(N, seed, T_st, t0_ns, scale):
    ref = _ref(seed, N, T_st, scale)
    ref.eta = np.random.default_rng(seed + 1).uniform(-10, 10, size=(N + 1, 3))
    t0, r2 = cv.horizon_from_cdr(valid(cv.horizon_to_cdr(t0_ns, ref), MultiDOFJointTrajectory))
    assert t0 == t0_ns and r2.N == N and abs(r2.t0 - t0_ns * 1e-9) <= 1e-9 * max(1.0, r2.t0)
    assert abs(r2.T_st - T_st) <= 0.5e-9 + 1e-12
    for name in HORIZON_ARRAYS:
        if name != "eta":
            assert np.array_equal(getattr(r2, name), getattr(ref, name)), name
    for e, e2 in zip(ref.eta, r2.eta):  # ZYX angles are not unique: compare the rotations
        assert np.allclose(euler_to_matrix(e), euler_to_matrix(e2), rtol=0, atol=1e-9)


@ROUND_TRIP
@given(st.integers(1, 15), st.integers(0, 2 ** 32 - 1), st.floats(0, 10.0), st.integers(0, 10 ** 18))
def test_round_trip_path(K, seed, T_st, t0_ns):
    rng = np.random.default_rng(seed)
    P, E = rng.normal(size=(K, 3)) * 10.0 ** rng.uniform(-300, 300), rng.uniform(-10, 10, size=(K, 3))
    stamps, P2, Q2 = cv.path_from_cdr(valid(cv.path_to_cdr(t0_ns, T_st, P, E), Path))
    assert stamps.tolist() == [t0_ns + k * cv.sec_to_ns(T_st) for k in range(K)]
    assert np.array_equal(P2, P)
    for e, q in zip(E, Q2):
        assert np.allclose(quat_to_matrix(q), euler_to_matrix(e), rtol=0, atol=1e-9)
        _close_q(q, euler_to_quat(e))


@ROUND_TRIP
@given(STAMP, st.dictionaries(NAME, st.tuples(st.sampled_from(sorted(cv.LEVELS)), TEXT,
                                              st.dictionaries(TEXT, st.one_of(TEXT, st.integers(), FINITE),
                                                              max_size=3)),
                              max_size=5))
def test_round_trip_diagnostics(t_ns, statuses):
    m = check_msg(cv.diagnostics_to_msg(t_ns, [(n, lvl, msg, vals) for n, (lvl, msg, vals) in statuses.items()]))
    d = cv.diagnostics_from_msg(wire(m))
    assert set(d) == set(statuses) and cv.stamp_to_ns(m.header.stamp) == t_ns
    for name, (lvl, msg, vals) in statuses.items():
        lvl2, msg2, vals2 = d[name]
        assert (lvl2, msg2, set(vals2)) == (lvl, msg, {str(k) for k in vals})
        for k, v in vals.items():
            if isinstance(v, float):
                assert math.isclose(float(vals2[k]), v, rel_tol=1e-5, abs_tol=0.0) or \
                    (v == 0.0 and float(vals2[k]) == 0.0)
            else:
                assert vals2[k] == str(v)


# --------------------------------------------------------------------------- fixed bugs: one regression case each


def _contract(call, labels):
    """The same contract as the properties: ConversionError naming one of ``labels``, or a
    finite, wire-exact result (quaternions unit)."""
    out = expect(call, [Slot(tuple(labels), Bad("bug case", None, False))])
    if out is None:
        return
    items = out if isinstance(out, tuple) else (out,)
    for x in items:
        if hasattr(type(x), "get_fields_and_field_types"):
            check_msg(x)
        else:
            assert_finite(x)
    return out


def _pose_msg_with_q(*q):
    m = cv.pose_to_msg(T0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
    m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z = q
    return wire(m)


def _odom_msg(q=(1.0, 0.0, 0.0, 0.0), v_body=(0.0, 0.0, 0.0)):
    m = cv.odometry_to_msg(T0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    o = m.pose.pose.orientation
    o.w, o.x, o.y, o.z = q
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = v_body
    return wire(m)


def _horizon_msg_with_q0(w):
    m = cv.horizon_to_msg(T0, ReferenceHorizon.hold([0.0, 0.0, 1.0], 0.0, 3, 0.1))
    m.points[1].transforms[0].rotation.w = w
    return wire(m)


def _path_msg_with_q0(w):
    m = cv.path_to_msg(T0, 0.1, np.zeros((2, 3)), np.zeros((2, 3)))
    m.poses[1].pose.orientation.w = w
    return wire(m)


def _fixed(bug, *args, id):
    """One case of a fixed bug (BUGS says what it was): it must now meet the contract."""
    return pytest.param(*args, id=f"{bug}-{id}")


BUGS = {
    "BUG-1": "_unit_quat normalises with np.linalg.norm, which overflows to inf for components beyond ~1.3e154: "
             "q / inf = [0, 0, 0, 0] is returned / published as 'normalised' and quat_to_matrix then divides by zero",
    "BUG-2": "odometry_to_msg rotates twist_cov_world (T C T^T) without checking the result: finite entries of "
             "1e308 overflow to inf in the published twist.covariance",
    "BUG-3": "imu_to_msg squares accel_std / gyro_std into the covariances without validating them",
    "BUG-4": "_v3 / _vec / np.asarray catch TypeError and ValueError but not OverflowError: a Python int beyond "
             "the float range (10**400) escapes as OverflowError",
    "BUG-5": "sec_to_ns checks isfinite(t) but not isfinite(t * 1e9): round(inf) raises OverflowError for "
             "t >= ~1.8e299 s",
    "BUG-6": "no upper bound on stamps / durations: sec >= 2**31 is stored in the int32 Time.sec / Duration.sec "
             "and silently wraps to a negative value on the wire",
    "BUG-7": "rotor_speeds_to_msg runs np.asarray(speeds, float) before _vec (TypeError / plain ValueError "
             "without the field name) and never checks that names are strings (serialisation fails)",
    "BUG-8": "path_to_msg converts P / E with np.asarray outside the checks and feeds unchecked angles to "
             "euler_to_quat (math.cos(inf)): plain ValueError without the field name",
    "BUG-9": "diagnostics_to_msg validates only empty names and unknown level strings, not the structure or "
             "types of statuses / hardware_id",
    "BUG-10": "horizon_to_msg checks only is_finite() and T_st > 0: not the arrays' shapes (N+1, 3) or dtype "
              "(Python ints reach float64 fields and serialise as garbage), nor that T_st rounds to >= 1 ns",
    "BUG-11": "odometry_from_msg returns R @ v_body unchecked: a finite body velocity (1.5e308, 1.5e308, 0) "
              "rotated by -45 deg about z overflows to inf",
    "BUG-12": "rotor_speeds_from_cdr never reads the effort sequence after the velocities: a buffer whose effort "
              "length is corrupt or missing is accepted, though deserialize_message (and so the documented slow "
              "path) rejects it",
    "BUG-13": "the *_from_cdr header fast path (_parse_header) takes a frame_id of NUL bytes (length 3, b'\\0\\0\\0') "
              "for a non-empty frame when no frame is expected; ROS reads it as '' and *_from_msg rejects it",
}


@pytest.mark.parametrize("call, labels", [
    _fixed("BUG-1", lambda: assert_unit(cv.pose_to_msg(T0, [0, 0, 0], [1e308, 1e308, 0.0, 0.0]).pose.orientation),
         ["pose.orientation"], id="pose_to_msg-publishes-zero-quaternion"),
    _fixed("BUG-1", lambda: assert_unit(cv.pose_from_msg(_pose_msg_with_q(1e200, 1e200, 0.0, 0.0))[2]),
         ["pose.orientation"], id="pose_from_msg-returns-zero-quaternion"),
    _fixed("BUG-1", lambda: cv.odometry_to_msg(T0, [0, 0, 0], [1e200, 0.0, 0.0, 0.0], [0, 0, 0], [0, 0, 0]),
         ["odometry.pose.orientation"], id="odometry_to_msg-ZeroDivisionError"),
    _fixed("BUG-1", lambda: cv.odometry_from_msg(_odom_msg(q=(1e200, 0.0, 0.0, 0.0))),
         ["odometry.pose.orientation"], id="odometry_from_msg-ZeroDivisionError"),
    _fixed("BUG-1", lambda: cv.horizon_from_msg(_horizon_msg_with_q0(1e200)),
         ["transforms[0].rotation"], id="horizon_from_msg-ZeroDivisionError"),
    _fixed("BUG-1", lambda: assert_unit(cv.path_from_msg(_path_msg_with_q0(1e200))[2][1]),
         ["pose.orientation"], id="path_from_msg-returns-zero-quaternion"),
])
def test_bug_1_huge_quaternion(call, labels):
    _contract(call, labels)


def _q_axis_to_x():
    """A rotation whose R^T maps (1, 1, 1)/sqrt(3) onto the x axis."""
    from aphi_base.rotation import matrix_to_quat

    x = np.ones(3) / math.sqrt(3)
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    return matrix_to_quat(np.column_stack([x, y, np.cross(x, y)]))


@pytest.mark.parametrize("call", [
    _fixed("BUG-2", lambda: cv.odometry_to_msg(T0, [0, 0, 0], _q_axis_to_x(), [0, 0, 0], [0, 0, 0],
                                                              twist_cov_world=np.full(36, 1e308)), id="inf-covariance"),
])
def test_bug_2_odometry_twist_covariance_overflow(call):
    _contract(call, ["odometry.twist.covariance"])


@pytest.mark.parametrize("kw", [
    _fixed("BUG-3", {"accel_std": NAN}, id="nan-std-publishes-nan-covariance"),
    _fixed("BUG-3", {"gyro_std": 1e200}, id="huge-std-OverflowError"),
    _fixed("BUG-3", {"accel_std": "0.05"}, id="str-std-TypeError"),
])
def test_bug_3_imu_std_not_validated(kw):
    _contract(lambda: cv.imu_to_msg(T0, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0], **kw),
              ["accel_std", "gyro_std", "covariance"])


@pytest.mark.parametrize("call, labels", [
    _fixed("BUG-4", lambda: cv.imu_to_msg(T0, [10 ** 400, 0, 0], [0, 0, 0]), ["linear_acceleration"],
         id="_v3-imu_to_msg"),
    _fixed("BUG-4", lambda: cv.pose_to_msg(T0, [10 ** 400, 0, 0], [1, 0, 0, 0]), ["pose.position"],
         id="_vec-pose_to_msg"),
    _fixed("BUG-4", lambda: cv.rotor_speeds_to_msg(T0, [10 ** 400, 50.0]), ["joint_state.velocity"],
         id="rotor_speeds_to_msg"),
])
def test_bug_4_huge_python_int(call, labels):
    _contract(call, labels)


@pytest.mark.parametrize("call", [
    _fixed("BUG-5", lambda: cv.sec_to_ns(1e300), id="sec_to_ns"),
    _fixed("BUG-5", lambda: cv.path_to_msg(T0, 1e300, np.zeros((2, 3)), np.zeros((2, 3))),
         id="path_to_msg"),
    _fixed("BUG-5", lambda: cv.horizon_to_msg(T0, ReferenceHorizon.hold([0, 0, 1.0], 0.0, 3, 1e300)),
         id="horizon_to_msg"),
])
def test_bug_5_sec_to_ns_overflow(call):
    _contract(call, ["stamp", "T_st"])


@pytest.mark.parametrize("call", [
    _fixed("BUG-6", lambda: cv.ns_to_stamp(2 ** 31 * cv.NS_PER_S), id="ns_to_stamp"),
    _fixed("BUG-6", lambda: cv.path_to_msg(T0, 1e10, np.zeros((2, 3)), np.zeros((2, 3))),
         id="path_to_msg"),
    _fixed("BUG-6", lambda: cv.horizon_to_msg(T0, ReferenceHorizon.hold([0, 0, 1.0], 0.0, 3, 1e9)),
         id="horizon_to_msg"),
])
def test_bug_6_stamp_beyond_int32_seconds(call):
    _contract(call, ["stamp", "T_st"])


@pytest.mark.parametrize("speeds, names", [
    _fixed("BUG-7", {"rotor1": 50.0}, None, id="dict-TypeError"),
    _fixed("BUG-7", "fast", None, id="str-plain-ValueError"),
    _fixed("BUG-7", [[50.0, 50.0], [50.0]], None, id="ragged-plain-ValueError"),
    _fixed("BUG-7", [50.0, 50.0], [1, 2], id="int-names-unpublishable"),
])
def test_bug_7_rotor_speeds_to_msg_types(speeds, names):
    _contract(lambda: cv.rotor_speeds_to_msg(T0, speeds, names), ["joint_state.velocity", "joint_state.name"])


@pytest.mark.parametrize("P, E", [
    _fixed("BUG-8", np.zeros((1, 3)), [[0.0, 0.0, INF]], id="inf-angle-math-domain-error"),
    _fixed("BUG-8", "abc", np.zeros((1, 3)), id="str-positions-plain-ValueError"),
])
def test_bug_8_path_to_msg_unchecked_arrays(P, E):
    _contract(lambda: cv.path_to_msg(T0, 0.1, P, E), ["path.poses", "pose.position", "pose.orientation"])


@pytest.mark.parametrize("statuses, hw", [
    _fixed("BUG-9", None, "aphi", id="None-TypeError"),
    _fixed("BUG-9", [("nmpc", "OK")], "aphi", id="short-tuple-unpack-ValueError"),
    _fixed("BUG-9", [("nmpc", "OK", "", [("k", 1)])], "aphi", id="values-list-AttributeError"),
    _fixed("BUG-9", [("nmpc", ["OK"], "", {})], "aphi", id="unhashable-level-TypeError"),
    _fixed("BUG-9", [(5, "OK", "", {})], "aphi", id="int-name-unpublishable"),
    _fixed("BUG-9", [("nmpc", "OK", "", {})], 5, id="int-hardware_id-unpublishable"),
])
def test_bug_9_diagnostics_to_msg_structure(statuses, hw):
    _contract(lambda: cv.diagnostics_to_msg(T0, statuses, hardware_id=hw), ["diagnostics"])


def _ref_with(**changes):
    ref = ReferenceHorizon.hold([0.0, 2.4, 1.5], 0.3, 3, 0.1)
    for k, v in changes.items():
        setattr(ref, k, v(ref) if callable(v) else v)
    return ref


@pytest.mark.parametrize("ref", [
    _fixed("BUG-10", _ref_with(p_world_ee=np.array([[1, 2, 3]] * 4)), id="int-array-corrupted-on-wire"),
    _fixed("BUG-10", _ref_with(v_world_ee=lambda r: r.v_world_ee[:2]), id="short-v-IndexError"),
    _fixed("BUG-10", _ref_with(p_world_ee=lambda r: r.p_world_ee[:, :2]), id="2-column-p-IndexError"),
    _fixed("BUG-10", _ref_with(T_st="0.1"), id="str-T_st-TypeError"),
    _fixed("BUG-10", _ref_with(T_st=1e-10), id="T_st-below-half-ns-unparseable"),
])
def test_bug_10_horizon_to_msg_unchecked_shapes(ref):
    m = _contract(lambda: cv.horizon_to_msg(T0, ref), ["horizon"])
    if m is not None:  # what it publishes must parse back
        cv.horizon_from_msg(wire(m))


@pytest.mark.parametrize("q, v_body", [
    _fixed("BUG-11", (math.cos(-math.pi / 8), 0.0, 0.0, math.sin(-math.pi / 8)), (1.5e308, 1.5e308, 0.0),
         id="inf-world-velocity"),
])
def test_bug_11_odometry_from_msg_velocity_overflow(q, v_body):
    _contract(lambda: cv.odometry_from_msg(_odom_msg(q=q, v_body=v_body)), ["odometry.twist.linear"])


def _rotor_buffer_with_effort_length(length):
    import struct

    speeds = [50.0, 51.0, 52.0, 53.0, 54.0, 55.0]
    data = serialize_message(cv.rotor_speeds_to_msg(T0, speeds))
    end = data.find(struct.pack("<6d", *speeds)) + 48  # the effort length follows the velocities
    return data[:end] + (struct.pack("<I", length) if length is not None else b"")


@pytest.mark.parametrize("data", [
    _fixed("BUG-12", _rotor_buffer_with_effort_length(2 ** 32 - 1), id="effort-length-0xffffffff"),
    _fixed("BUG-12", _rotor_buffer_with_effort_length(None), id="effort-length-missing"),
])
def test_bug_12_rotor_speeds_from_cdr_ignores_effort(data):
    with pytest.raises(Exception):  # noqa: B017 - what ROS makes of the buffer: not a JointState
        deserialize_message(data, JointState)
    expect(lambda: cv.rotor_speeds_from_cdr(data, 6),
           [Slot(("malformed", "JointState", "joint_state"), Bad("bug", None, True))])


def _nul_frame(data, frame):
    """The serialized message with its header frame_id bytes replaced by NULs (same length)."""
    at = data.index(frame.encode() + b"\x00")
    return data[:at] + bytes(len(frame)) + data[at + len(frame):]


@pytest.mark.parametrize("name, data, kwargs", [
    _fixed("BUG-13", "wrench",
         _nul_frame(serialize_message(cv.wrench_to_msg(T0, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0], "ee")), "ee"),
         {}, id="wrench_from_cdr"),
    _fixed("BUG-13", "imu",
         _nul_frame(serialize_message(cv.imu_to_msg(T0, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])), "body"),
         {"frame_id": None}, id="imu_from_cdr-no-expected-frame"),
])
def test_bug_13_from_cdr_nul_frame_id(name, data, kwargs):
    fast = getattr(cv, f"{name}_from_cdr")
    msg = deserialize_message(data, {"wrench": WrenchStamped, "imu": Imu}[name])
    assert msg.header.frame_id == ""  # what every ROS reader sees
    with pytest.raises(cv.ConversionError, match="empty frame_id"):
        getattr(cv, f"{name}_from_msg")(msg, **kwargs)
    expect(lambda: fast(data, **kwargs), [Slot(("frame_id",), Bad("bug", None, True))])
