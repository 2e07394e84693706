"""The stamp of a serialized stamped message, read from its CDR bytes without decoding it."""
from __future__ import annotations

import struct

_STAMP = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}


def header_stamp_ns(data: bytes) -> int | None:
    """The stamp (ns) of a serialized message whose first field is a Header or a Time, read
    from the CDR bytes (after the 4-byte encapsulation); None if it does not fit or is negative."""
    if len(data) < 12:
        return None
    sec, nanosec = _STAMP[data[1] == 1].unpack_from(data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec
