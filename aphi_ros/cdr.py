"""Serialized ROS 2 messages (XCDR1, little endian) <-> records, laid out from the message type itself.

A :class:`Layout` is built once per message type from its rosidl introspection
(``SLOT_TYPES``: the .msg definition, so field order, types and array sizes are never written by
hand).  It packs a *record* into the bytes ``rclpy.serialization.serialize_message`` writes for the
same message (up to the alignment padding, which rclpy leaves uninitialised and we write as 0)
and unpacks such bytes into a record.  A record is a flat list of the message's fields in
definition order: one number per primitive (nested messages and fixed arrays inlined), one
``str`` per string, one list per sequence (of numbers, of strings, or of element records).
``Layout.at`` maps a field path (``"pose.pose.orientation"``) to its index or slice.

A ``struct`` format (CDR alignment relative to the end of the 4-byte encapsulation header) is
built and cached per *shape*, the lengths of the strings and sequences in the buffer.
:meth:`Layout.unpack` reads directly only what it reads exactly as rmw does (the little-endian
encapsulation, strings NUL-terminated with no inner NUL and valid UTF-8, everything inside the
buffer); any other buffer is handed once to ``deserialize_message``, which decides what ROS
makes of it (:class:`Malformed` if nothing), and read again from ``serialize_message`` of that.
"""
from __future__ import annotations

import importlib
import struct
from operator import itemgetter

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR, little endian, no options: what rmw_fastrtps writes."""
_U32 = struct.Struct("<I")
_CODES = {"double": "d", "float": "f", "int8": "b", "uint8": "B", "char": "B", "octet": "B",
          "boolean": "?", "int16": "h", "uint16": "H", "int32": "i", "uint32": "I", "int64": "q",
          "uint64": "Q"}
_RUN, _STR, _SEQ, _SEQ_STR, _SEQ_MSG = range(5)  # op kinds
_CACHE_MAX = 256


class Malformed(ValueError):
    """Bytes that are not a serialized message of the layout's type."""


class _Irregular(Exception):
    """Not read directly: the buffer goes through rclpy once."""


def _align(off: int, size: int) -> int:
    return (-off) % min(size, 8)


class _Shape:
    """The struct of one shape, and the positions of its length fields among the unpacked values."""

    __slots__ = ("struct", "lengths")

    def __init__(self, fmt: str, length_positions: list) -> None:
        self.struct = struct.Struct(fmt)
        if not length_positions:
            self.lengths = lambda vals: ()
        elif len(length_positions) == 1:
            p = length_positions[0]
            self.lengths = lambda vals: (vals[p],)
        else:
            self.lengths = itemgetter(*length_positions)


class Layout:
    """The CDR layout of one message type (see the module docstring)."""

    def __init__(self, msg_type) -> None:
        self.msg_type = msg_type
        self.ops: list = []
        self.at: dict = {}
        self.size = 0              # items in a record
        self.min_bytes = 0         # a lower bound of the serialized size (no padding, empty strings)
        self._fields(msg_type, "")
        self.fixed = all(op[0] == _RUN for op in self.ops)
        self._shapes: dict = {}
        self._last = None
        self._default = None

    # ------------------------------------------------------------------ building from rosidl

    def _fields(self, msg_type, prefix: str) -> None:
        for name, slot in zip(msg_type.get_fields_and_field_types(), msg_type.SLOT_TYPES):
            start = self.size
            self._field(slot, prefix + name)
            self.at[prefix + name] = slice(start, self.size) if _is_struct(slot) else start

    def _field(self, slot, path: str) -> None:
        kind = type(slot).__name__
        if kind == "BasicType":
            self._prim(_CODES[slot.typename], 1)
        elif kind in ("UnboundedString", "BoundedString"):
            self._op((_STR,), 4)
        elif kind == "NamespacedType":
            self._fields(_message_class(slot), path + ".")
        elif kind == "Array":
            vt = slot.value_type
            if type(vt).__name__ == "BasicType":
                self._prim(_CODES[vt.typename], slot.size)
            else:
                for i in range(slot.size):
                    self._field(vt, f"{path}[{i}]")
        elif kind in ("UnboundedSequence", "BoundedSequence"):
            vt, vk = slot.value_type, type(slot.value_type).__name__
            if vk == "BasicType":
                self._op((_SEQ, _CODES[vt.typename], struct.calcsize(_CODES[vt.typename])), 4)
            elif vk in ("UnboundedString", "BoundedString"):
                self._op((_SEQ_STR,), 4)
            else:
                self._op((_SEQ_MSG, layout(_message_class(vt))), 4)
        else:
            raise TypeError(f"{self.msg_type.__name__}.{path}: {kind} is not supported")

    def _prim(self, code: str, count: int) -> None:
        self.min_bytes += struct.calcsize(code) * count
        self.size += count
        if self.ops and self.ops[-1][0] == _RUN:
            pieces = self.ops[-1][1]
            if pieces[-1][0] == code:
                pieces[-1] = (code, pieces[-1][1] + count)
            else:
                pieces.append((code, count))
            self.ops[-1] = (_RUN, pieces, self.ops[-1][2] + count)
        else:
            self.ops.append((_RUN, [(code, count)], count))

    def _op(self, op: tuple, nbytes: int) -> None:
        self.ops.append(op)
        self.size += 1
        self.min_bytes += nbytes

    # ------------------------------------------------------------------ records <-> bytes

    def default(self) -> list:
        """The record of a default-constructed message (the .msg defaults, e.g. a unit quaternion)."""
        if self._default is None:
            from rclpy.serialization import serialize_message

            self._default = self.unpack(serialize_message(self.msg_type()))
        return list(self._default)

    def encode(self, fields: dict) -> bytes:
        """The bytes of the default message with ``fields`` (path -> value, see ``at``) set."""
        rec = self.default()
        at = self.at
        for path, value in fields.items():
            rec[at[path]] = value
        return self.pack(rec)

    def pack(self, record: list) -> bytes:
        values, shape = [], []
        self._flatten(record, values, shape)
        return ENCAPSULATION + self._shape(tuple(shape)).struct.pack(*values)

    def unpack(self, data) -> list:
        """The record of serialized bytes; :class:`Malformed` if ROS cannot read them either."""
        try:
            return self._read(data)
        except _Irregular:
            pass
        from rclpy.serialization import deserialize_message, serialize_message

        try:
            msg = deserialize_message(bytes(data), self.msg_type)
        except Exception as e:  # noqa: BLE001 - rclpy raises several types for a bad buffer
            raise Malformed(f"{self.msg_type.__name__}: malformed serialized message ({e})") from None
        try:
            return self._read(serialize_message(msg))
        except _Irregular:  # cannot happen for rclpy's own bytes; named, not hidden, if it does
            raise Malformed(f"{self.msg_type.__name__}: serialized message not readable") from None

    def _read(self, data) -> list:
        if data[:2] != b"\x00\x01":
            raise _Irregular
        shape = self._last
        if shape is not None:  # the shape of the previous buffer: most topics never change it
            entry = self._shapes[shape]
            if entry.struct.size <= len(data) - 4:
                vals = entry.struct.unpack_from(data, 4)
                if entry.lengths(vals) == shape:
                    return self._nest(vals)
        shape = []
        try:
            end = self._scan(data, 0, shape)
        except struct.error:
            raise _Irregular from None
        if end > len(data) - 4:
            raise _Irregular
        shape = tuple(shape)
        vals = self._shape(shape).struct.unpack_from(data, 4)
        self._last = shape
        return self._nest(vals)

    def _shape(self, shape: tuple) -> _Shape:
        entry = self._shapes.get(shape)
        if entry is None:
            if len(self._shapes) >= _CACHE_MAX:
                self._shapes.clear()
                self._last = None
            fmt, lengths = ["<"], []
            self._format(iter(shape), fmt, lengths, [0, 0])
            entry = self._shapes[shape] = _Shape("".join(fmt), lengths)
        return entry

    # ------------------------------------------------------------------ the walks over the ops

    def _format(self, shape, fmt: list, lengths: list, pos: list) -> None:
        """Append the struct format of this layout for ``shape`` (pos = [byte offset, value index])."""
        def emit(code: str, count: int) -> None:
            size = struct.calcsize(code)
            pad = _align(pos[0], size)
            if pad:
                fmt.append(f"{pad}x")
            fmt.append(f"{count}{code}" if count != 1 else code)
            pos[0] += pad + size * count
            pos[1] += count

        def count() -> int:
            emit("I", 1)
            lengths.append(pos[1] - 1)
            return next(shape)

        for op in self.ops:
            kind = op[0]
            if kind == _RUN:
                for code, n in op[1]:
                    emit(code, n)
            elif kind == _STR:
                n = count()
                fmt.append(f"{n}s")
                pos[0] += n
                pos[1] += 1
            elif kind == _SEQ:
                n = count()
                if n:
                    emit(op[1], n)
            elif kind == _SEQ_STR:
                for _ in range(count()):
                    n = count()
                    fmt.append(f"{n}s")
                    pos[0] += n
                    pos[1] += 1
            else:
                for _ in range(count()):
                    op[1]._format(shape, fmt, lengths, pos)

    def _scan(self, data, off: int, shape: list) -> int:
        """The shape of the buffer (lengths appended to ``shape``); the offset after this layout."""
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
                if n == 0:
                    raise _Irregular  # rmw reads "" without the NUL: rare, left to rclpy
                off += n
            elif kind == _SEQ:
                if n:
                    off += _align(off, op[2]) + op[2] * n
            elif kind == _SEQ_STR:
                if 4 * n > limit - off:
                    raise _Irregular
                for _ in range(n):
                    off += (-off) % 4
                    (m,) = _U32.unpack_from(data, 4 + off)
                    if m == 0:
                        raise _Irregular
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

    def _flatten(self, record, values: list, shape: list) -> None:
        i = 0
        for op in self.ops:
            kind = op[0]
            if kind == _RUN:
                values += record[i:i + op[2]]
                i += op[2]
                continue
            item = record[i]
            i += 1
            if kind == _STR:
                b = item.encode() + b"\x00"
                values += (len(b), b)
                shape.append(len(b))
            elif kind == _SEQ:
                values.append(len(item))
                values += item
                shape.append(len(item))
            elif kind == _SEQ_STR:
                values.append(len(item))
                shape.append(len(item))
                for s in item:
                    b = s.encode() + b"\x00"
                    values += (len(b), b)
                    shape.append(len(b))
            else:
                values.append(len(item))
                shape.append(len(item))
                sub = op[1]
                if sub.fixed:
                    for e in item:
                        values += e
                else:
                    for e in item:
                        sub._flatten(e, values, shape)

    def _nest(self, vals: tuple) -> list:
        record: list = []
        self._nest_into(vals, 0, record)
        return record

    def _nest_into(self, vals: tuple, j: int, record: list) -> int:
        for op in self.ops:
            kind = op[0]
            if kind == _RUN:
                record += vals[j:j + op[2]]
                j += op[2]
            elif kind == _STR:
                record.append(_text(vals[j + 1]))
                j += 2
            elif kind == _SEQ:
                n = vals[j]
                record.append(list(vals[j + 1:j + 1 + n]))
                j += 1 + n
            elif kind == _SEQ_STR:
                n = vals[j]
                record.append([_text(vals[j + 2 + 2 * k]) for k in range(n)])
                j += 1 + 2 * n
            else:
                n, sub = vals[j], op[1]
                j += 1
                if sub.fixed:
                    m = sub.size
                    record.append([list(vals[j + m * k:j + m * (k + 1)]) for k in range(n)])
                    j += m * n
                else:
                    items = []
                    for _ in range(n):
                        e: list = []
                        j = sub._nest_into(vals, j, e)
                        items.append(e)
                    record.append(items)
        return j


def _text(b: bytes) -> str:
    """A CDR string's bytes (with the NUL) as rmw reads them; _Irregular where rmw would differ."""
    if b.find(b"\x00") != len(b) - 1:
        raise _Irregular
    try:
        return b[:-1].decode()
    except UnicodeDecodeError:
        raise _Irregular from None


def _is_struct(slot) -> bool:
    return type(slot).__name__ in ("NamespacedType", "Array")


def _message_class(t):
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


_LAYOUTS: dict = {}


def layout(msg_type) -> Layout:
    """The (shared) layout of a message type."""
    lay = _LAYOUTS.get(msg_type)
    if lay is None:
        lay = _LAYOUTS[msg_type] = Layout(msg_type)
    return lay
