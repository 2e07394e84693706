"""Serialized ROS 2 messages (XCDR1, little endian) <-> records, laid out from the message type itself.

A :class:`Layout` is built once per message type from its rosidl introspection (``SLOT_TYPES``,
i.e. the .msg definition: field order, types and array sizes are never written by hand).  It
packs a *record* into the bytes ``rclpy.serialization.serialize_message`` writes for the same
message (up to the alignment padding, which rclpy leaves uninitialised and this writes as 0) and
unpacks such bytes into a record.  A record is a flat list of the message's fields in definition
order: one number per primitive (nested messages and fixed arrays inlined), one ``str`` per
string, one list per sequence (of numbers, of strings, or of element records; elements of a fixed
size are tuples when unpacked).  ``Layout.at`` maps a field path (``"pose.pose.orientation"``) to
its index (a primitive, string or sequence) or slice (a nested message or array) in the record.

Per *shape* (the lengths of the strings and sequences) the layout is compiled once, ~50 us per
value, and cached: a ``struct`` format with the CDR alignment (relative to the end of the 4-byte
encapsulation header), the positions of the length fields, and a generated reader and writer (the
genpy approach of ROS 1, generated from the layout and the shape's integers only).
:meth:`Layout.unpack` reads directly only what it reads exactly as rmw does (the little-endian
encapsulation, strings NUL-terminated (or empty) with no inner NUL and valid UTF-8, all inside the buffer);
any other buffer goes once through ``deserialize_message``, which decides what ROS makes of it
(:class:`Malformed` if nothing), and is read again from ``serialize_message`` of the result.
"""
from __future__ import annotations

import importlib
import struct
from operator import itemgetter

import numpy as np

from rclpy.serialization import deserialize_message, serialize_message

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR, little endian, no options: what rmw_fastrtps writes."""
_U32 = struct.Struct("<I")
_CODES = {"double": "d", "float": "f", "int8": "b", "uint8": "B", "char": "B", "octet": "B",
          "boolean": "?", "int16": "h", "uint16": "H", "int32": "i", "uint32": "I", "int64": "q",
          "uint64": "Q"}
_STRINGS = ("UnboundedString", "BoundedString")
_RUN, _STR, _SEQ, _SEQ_STR, _SEQ_MSG = range(5)
"""Op kinds: a run of primitives (nested messages and fixed arrays inlined), a string, a sequence
of primitives, of strings, of messages."""
_CACHE_MAX = 256


class Malformed(ValueError):
    """Bytes that are not a serialized message of the layout's type."""


class _Irregular(Exception):
    """Not read directly: the buffer goes through rclpy once."""


def _align(off: int, size: int) -> int:
    return (-off) % min(size, 8)


class Layout:
    """The CDR layout of one message type (see the module docstring); get it with :func:`layout`."""

    def __init__(self, msg_type) -> None:
        self.msg_type = msg_type
        self.ops: list = []        # (_RUN, [(code, count), ...], items) | (_STR,) | (_SEQ, code, size) | ...
        self.at: dict = {}
        self.size = 0              # items in a record
        self.min_bytes = 0         # a lower bound of the serialized size
        self._fields(msg_type, "")
        self.fixed = all(op[0] == _RUN for op in self.ops)
        self._index, i = [], 0     # record index of each op
        for op in self.ops:
            self._index.append(i)
            i += op[2] if op[0] == _RUN else 1
        variable = [(op, i) for op, i in zip(self.ops, self._index) if op[0] != _RUN]
        # the shape of a record is the lengths of these items if all are sequences of numbers or of
        # fixed-size elements (a horizon point); None: walk it
        self._lens = [i for op, i in variable] if all(
            op[0] == _SEQ or (op[0] == _SEQ_MSG and op[1].fixed) for op, _ in variable) else None
        self._shapes: dict = {}
        self._last = None          # the shape of the last buffer read: tried first
        self._default = None

    def _fields(self, msg_type, prefix: str) -> None:
        for name, slot in zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES):
            start = self.size
            self._field(slot, prefix + name)
            nested = type(slot).__name__ in ("NamespacedType", "Array")
            self.at[prefix + name] = slice(start, self.size) if nested else start

    def _field(self, slot, path: str) -> None:
        kind = type(slot).__name__
        value = getattr(slot, "value_type", None)
        vkind = type(value).__name__
        if kind == "BasicType":
            self._prim(_CODES[slot.typename], 1)
        elif kind in _STRINGS:
            self._op((_STR,))
        elif kind == "NamespacedType":
            self._fields(_message_class(slot), path + ".")
        elif kind == "Array" and vkind == "BasicType":
            self._prim(_CODES[value.typename], slot.size)
        elif kind == "Array":
            for i in range(slot.size):
                self._field(value, f"{path}[{i}]")
        elif kind in ("UnboundedSequence", "BoundedSequence") and vkind == "BasicType":
            code = _CODES[value.typename]
            self._op((_SEQ, code, struct.calcsize(code)))
        elif kind in ("UnboundedSequence", "BoundedSequence") and vkind in _STRINGS:
            self._op((_SEQ_STR,))
        elif kind in ("UnboundedSequence", "BoundedSequence"):
            self._op((_SEQ_MSG, layout(_message_class(value))))
        else:
            raise TypeError(f"{self.msg_type.__name__}.{path}: {kind} is not supported")

    def _prim(self, code: str, count: int) -> None:
        self.min_bytes += struct.calcsize(code) * count
        self.size += count
        if not self.ops or self.ops[-1][0] != _RUN:
            self.ops.append((_RUN, [], 0))
        _, pieces, n = self.ops[-1]
        if pieces and pieces[-1][0] == code:
            pieces[-1] = (code, pieces[-1][1] + count)
        else:
            pieces.append((code, count))
        self.ops[-1] = (_RUN, pieces, n + count)

    def _op(self, op: tuple) -> None:
        self.ops.append(op)
        self.size += 1
        self.min_bytes += 4

    # ------------------------------------------------------------------ records <-> bytes

    def default(self) -> list:
        """The record of a default-constructed message (the .msg defaults, e.g. a unit quaternion);
        a new list, whose nested lists are shared: replace items, do not mutate them."""
        if self._default is None:
            self._default = self.unpack(serialize_message(self.msg_type()))
        return list(self._default)

    def encode(self, fields: dict) -> bytes:
        """The bytes of the default message with ``fields`` ({path of ``at``: value}) set."""
        record, at = self.default(), self.at
        for path, value in fields.items():
            record[at[path]] = value
        return self.pack(record)

    def pack(self, record) -> bytes:
        shape: list = []
        self._shape_of(record, shape)
        return ENCAPSULATION + self._compiled(tuple(shape)).pack(record)

    def unpack(self, data) -> list:
        """The record of serialized bytes; :class:`Malformed` if ROS cannot read them either."""
        try:
            return self._read(data)
        except _Irregular:
            pass
        try:
            msg = deserialize_message(bytes(data), self.msg_type)
        except Exception as e:  # noqa: BLE001 - rclpy raises several types for a bad buffer
            raise Malformed(f"{self.msg_type.__name__}: malformed serialized message ({e})") from None
        try:
            return self._read(serialize_message(msg))
        except _Irregular:  # never for rclpy's own bytes; named, not hidden, if it happens
            raise Malformed(f"{self.msg_type.__name__}: serialized message not readable") from None

    def _read(self, data) -> list:
        if data[:2] != b"\x00\x01":
            raise _Irregular
        last = self._last  # most topics never change shape: try the last one first
        c = self._shapes.get(last) if last is not None else None
        if c is not None and c.struct.size <= len(data) - 4:
            values = c.struct.unpack_from(data, 4)
            if c.lengths(values) == last:
                return c.record(values)
        shape: list = []
        try:
            end = self._scan(data, 0, shape)
        except struct.error:
            raise _Irregular from None
        if end > len(data) - 4:
            raise _Irregular
        c = self._compiled(tuple(shape))
        self._last = tuple(shape)
        return c.record(c.struct.unpack_from(data, 4))

    def _compiled(self, shape: tuple) -> _Compiled:
        c = self._shapes.get(shape)
        if c is None:
            if len(self._shapes) >= _CACHE_MAX:
                self._shapes.clear()
                self._last = None
            c = self._shapes[shape] = _Compiled(self, shape)
        return c

    # ------------------------------------------------------------------ shapes

    def _scan(self, data, off: int, shape: list) -> int:
        """The shape of a buffer (lengths appended to ``shape``); the offset after this layout."""
        limit = len(data) - 4
        for op in self.ops:
            kind = op[0]
            if kind == _RUN:
                for code, n in op[1]:
                    size = struct.calcsize(code)
                    off += _align(off, size) + size * n
                continue
            off += (-off) % 4
            (n,) = _U32.unpack_from(data, 4 + off)
            off += 4
            shape.append(n)
            if kind == _STR:
                off += n  # n == 0: "" (rmw reads no byte)
            elif kind == _SEQ:
                off += (_align(off, op[2]) + op[2] * n) if n else 0
            elif kind == _SEQ_STR:
                if 4 * n > limit - off:
                    raise _Irregular
                for _ in range(n):
                    off += (-off) % 4
                    (m,) = _U32.unpack_from(data, 4 + off)
                    shape.append(m)
                    off += 4 + m
            else:
                if op[1].min_bytes * n > limit - off:
                    raise _Irregular
                for _ in range(n):
                    off = op[1]._scan(data, off, shape)
            if off > limit:
                raise _Irregular
        return off

    def _shape_of(self, record, shape: list) -> None:
        """The shape of a record (appended to ``shape``)."""
        for op, i in zip(self.ops, self._index):
            kind = op[0]
            if kind == _RUN:
                continue
            item = record[i]
            if kind == _STR:
                shape.append(_cstr(item)[0])
                continue
            shape.append(len(item))
            if kind == _SEQ_STR:
                shape += [_cstr(s)[0] for s in item]
            elif kind == _SEQ_MSG and not op[1].fixed:
                sub = op[1]
                if sub._lens is not None:
                    shape += [len(e[k]) for e in item for k in sub._lens]
                else:
                    for e in item:
                        sub._shape_of(e, shape)

    def _compile(self, shape, c: _Compiler, ref: str, path: tuple = ()) -> list:
        """Compile this layout (record ``ref``, at ``path`` in the outer record) for ``shape``
        into ``c``; returns the writer's argument expressions (the reader's record items go to
        ``c.items``, each number's byte offset by its record path to ``c.offsets``)."""
        args = []
        for op, i in zip(self.ops, self._index):
            kind, item = op[0], f"{ref}[{i}]"
            if kind == _RUN:
                start, m = c.j, i
                for code, n in op[1]:
                    c.emit(code, n, [path + (m + k,) for k in range(n)])
                    m += n
                args.append(f"*{ref}" if self.fixed else f"*{ref}[{i}:{i + op[2]}]")
                c.items.append(f"*v[{start}:{c.j}]")
            elif kind == _STR:
                c.items.append(c.string(shape))
                args.append(f"*c({item})")
            elif kind == _SEQ:
                n = c.count(shape)
                start = c.j
                if n:
                    c.emit(op[1], n, [path + (i, k) for k in range(n)])
                args.append(f"{n}, *{item}")
                c.items.append(f"list(v[{start}:{c.j}])")
            elif kind == _SEQ_STR:
                n = c.count(shape)
                c.items.append(f"[{', '.join(c.string(shape) for _ in range(n))}]")
                args.append(", ".join([str(n)] + [f"*c({item}[{k}])" for k in range(n)]))
            else:
                n = c.count(shape)
                args.append(str(n))
                outer, elements = c.items, []
                for k in range(n):
                    c.items = []
                    args += op[1]._compile(shape, c, f"{item}[{k}]", path + (i, k))
                    # a fixed-size element is one run: its tuple slice of the unpacked values
                    elements.append(c.items[0][1:] if op[1].fixed else f"[{', '.join(c.items)}]")
                c.items = outer
                outer.append(f"[{', '.join(elements)}]")
        return args


class _Compiled:
    """One shape of a layout: its struct, the positions of its length fields among the unpacked
    values, the reader (unpacked values -> record) and the writer (record -> packed bytes); and
    where each number sits (``offsets``: record path -> byte offset after the encapsulation) and
    the byte ranges of the lengths and strings (``structure``)."""

    __slots__ = ("struct", "lengths", "record", "pack", "offsets", "structure")

    def __init__(self, layout: Layout, shape: tuple) -> None:
        c = _Compiler()
        args = layout._compile(iter(shape), c, "r")
        self.offsets, self.structure = c.offsets, c.structure
        self.struct = struct.Struct("".join(c.fmt))
        p = c.lengths
        self.lengths = (lambda v: ()) if not p else (lambda v: (v[p[0]],)) if len(p) == 1 else itemgetter(*p)
        self.record = eval(f"lambda v: [{', '.join(c.items)}]", {"t": _text})  # noqa: S307
        self.pack = eval(f"lambda r: pack({', '.join(args)})", {"pack": self.struct.pack, "c": _cstr})  # noqa: S307


class _Compiler:
    """The state of compiling a shape: struct format, length positions, reader items, byte offset
    and value index."""

    __slots__ = ("fmt", "lengths", "items", "off", "j", "offsets", "structure")

    def __init__(self) -> None:
        self.fmt, self.lengths, self.items, self.off, self.j = ["<"], [], [], 0, 0
        self.offsets: dict = {}     # record path of a number -> its byte offset
        self.structure: list = []   # (offset, bytes) of every length and string

    def emit(self, code: str, count: int, paths=None) -> None:
        size = struct.calcsize(code)
        pad = _align(self.off, size)
        if pad:
            self.fmt.append(f"{pad}x")
        self.fmt.append(f"{count}{code}" if count != 1 else code)
        if paths is not None:
            self.offsets.update(zip(paths, range(self.off + pad, self.off + pad + size * count, size)))
        self.off += pad + size * count
        self.j += count

    def count(self, shape) -> int:
        self.emit("I", 1)
        self.lengths.append(self.j - 1)
        self.structure.append((self.off - 4, 4))
        return next(shape)

    def string(self, shape) -> str:
        """A string's length and bytes (with the NUL); returns the reader's expression of its text."""
        n = self.count(shape)
        self.fmt.append(f"{n}s")
        self.structure.append((self.off, n))
        self.off += n
        self.j += 1
        return f"t(v[{self.j - 1}])"


class Fixed:
    """One shape of a layout as a byte template, for the messages a node writes or reads every
    period in the same shape (a horizon, a path, an odometry): ``data``, the bytes of a record
    (:meth:`Layout.pack`), and where its numbers sit, so that they are written into (or read from)
    a copy with one numpy operation per group of fields instead of a record packed value by value.

    :meth:`index` gives the positions of numbers (by record path, as ``Layout.at`` addresses
    them: a tuple of record indices, through sequence elements) in a view from byte 4 of the
    message; :meth:`same_structure` tells whether a buffer has this shape and the template's
    strings (every length and string byte equal; padding and numbers not compared)."""

    def __init__(self, layout: Layout, record: list) -> None:
        self.data = layout.pack(record)
        shape: list = []
        layout._shape_of(record, shape)
        c = layout._compiled(tuple(shape))
        self._offsets = c.offsets
        positions = [4 + off + b for off, n in c.structure for b in range(n)]
        self._structure = np.array(positions, dtype=np.intp)
        self._expected = np.frombuffer(self.data, dtype=np.uint8)[self._structure].tobytes()
        # the bytes from the first length to the last string byte, padding included: equal in a
        # buffer of this writer (zero padding), tried first where they hold no number
        lo, hi = (min(positions), max(positions) + 1) if positions else (4, 4)
        numbers = any(lo <= 4 + off < hi for off in self._offsets.values())
        self._span = None if numbers else (lo, hi, self.data[lo:hi])

    def offset(self, path: tuple) -> int:
        """The byte offset in the message of the number at record path ``path``."""
        return 4 + self._offsets[path]

    def index(self, paths, itemsize: int) -> np.ndarray:
        """The positions of the numbers at ``paths`` (any nested list of record paths; the
        result has its shape) in an array of ``itemsize``-byte items from byte 4 of the message
        (``np.frombuffer(data, dtype, offset=4)``); ValueError if one is not aligned to it."""
        flat = [self._offsets[p] for p in _leaves(paths)]  # (from byte 4)
        if any(off % itemsize for off in flat):
            raise ValueError(f"{itemsize}-byte items not aligned in this layout")
        return np.array(flat, dtype=np.intp).reshape(_shape_of_paths(paths)) // itemsize

    def same_structure(self, data) -> bool:
        """``data`` has this template's length, encapsulation, lengths and strings."""
        if len(data) != len(self.data) or data[:4] != self.data[:4]:
            return False
        span = self._span
        if span is not None and data[span[0]:span[1]] == span[2]:
            return True
        return np.frombuffer(data, dtype=np.uint8)[self._structure].tobytes() == self._expected


def _leaves(paths):
    """The record paths (tuples of ints) of a nested list of them, in order."""
    if isinstance(paths, tuple):
        yield paths
        return
    for p in paths:
        yield from _leaves(p)


def _shape_of_paths(paths) -> tuple:
    if isinstance(paths, tuple):
        return ()
    return (len(paths),) + (_shape_of_paths(paths[0]) if len(paths) else ())


_TEXT: dict = {}
_CSTR: dict = {}


def _text(b: bytes) -> str:
    """A CDR string's bytes (with the NUL; b"" for length 0) as rmw reads them; _Irregular where
    rmw would read them differently (no NUL at the end, an inner NUL, not UTF-8)."""
    s = _TEXT.get(b)
    if s is None:
        if b.find(b"\x00") != len(b) - 1:
            raise _Irregular
        try:
            s = b[:-1].decode()
        except UnicodeDecodeError:
            raise _Irregular from None
        if len(_TEXT) < _CACHE_MAX:  # frame ids and joint names: a few, in every message
            _TEXT[b] = s
    return s


def _cstr(s: str) -> tuple[int, bytes]:
    """(length with the NUL, bytes with the NUL) of a string."""
    v = _CSTR.get(s)
    if v is None:
        b = s.encode() + b"\x00"
        v = (len(b), b)
        if len(_CSTR) < _CACHE_MAX:
            _CSTR[s] = v
    return v


def _message_class(t):
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


_LAYOUTS: dict = {}


def layout(msg_type) -> Layout:
    """The layout of a message type (one per type, shared)."""
    lay = _LAYOUTS.get(msg_type)
    if lay is None:
        lay = _LAYOUTS[msg_type] = Layout(msg_type)
    return lay
