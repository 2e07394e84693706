"""RIHS01 type hashes (REP-2011) of ROS 2 message types, computed from their .msg definitions.

rosidl computes a type's hash at build time: the type description (the type's fields, then
every type it references, sorted by name; ``type_description_interfaces/msg/TypeDescription``)
as JSON with ``', '`` and ``': '`` separators and without default values, hashed with SHA-256:
``RIHS01_<64 hex digits>``.  This module builds the same description from the .msg text (as
``rosidl_adapter`` maps .msg to IDL: ``char`` is ``uint8``, ``byte`` is ``octet``, a message
without fields gets ``uint8 structure_needs_at_least_one_member``), so a type whose package
is not installed (tf2_msgs in the venv) gets the hash a ROS install would publish.

No rclpy here.  ``text_of(pkg, name)`` supplies the .msg text of ``pkg/msg/name``.
"""
from __future__ import annotations

import hashlib
import json
import re
from typing import Callable

RIHS01_PREFIX = "RIHS01_"

#: .msg primitive -> FieldType id of the scalar (type_description_interfaces/msg/FieldType).
SCALAR_TYPE_IDS = {
    "int8": 2, "uint8": 3, "char": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7,
    "int64": 8, "uint64": 9, "float32": 10, "float64": 11, "bool": 15, "byte": 16,
    "string": 17, "wstring": 18,
}
NESTED_TYPE_ID = 1
BOUNDED_STRING_OFFSET = 4  # string 17 -> bounded string 21, wstring 18 -> 22
ARRAY_OFFSET, BOUNDED_SEQUENCE_OFFSET, UNBOUNDED_SEQUENCE_OFFSET = 48, 96, 144
EMPTY_MEMBER = {"name": "structure_needs_at_least_one_member",
                "type": {"type_id": 3, "capacity": 0, "string_capacity": 0,
                         "nested_type_name": ""}}

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_TYPE = re.compile(r"^(?P<base>[A-Za-z][A-Za-z0-9_/]*)(<=(?P<strcap>\d+))?"
                   r"(?P<array>\[(?P<bounded><=)?(?P<size>\d*)\])?$")

TextOf = Callable[[str, str], str]


def _field_type(type_token: str, package: str) -> dict:
    """The FieldType dict of one .msg type token (``float64[3]``, ``string<=8``, ``Pose[]``)."""
    m = _TYPE.match(type_token)
    if m is None:
        raise ValueError(f"not a .msg field type: {type_token!r}")
    base, strcap = m["base"], m["strcap"]
    if base in SCALAR_TYPE_IDS:
        type_id, nested = SCALAR_TYPE_IDS[base], ""
        if strcap is not None:
            if base not in ("string", "wstring"):
                raise ValueError(f"only strings take a bound: {type_token!r}")
            type_id += BOUNDED_STRING_OFFSET
    else:
        parts = base.split("/")
        pkg, name = (package, parts[0]) if len(parts) == 1 else (parts[0], parts[-1])
        type_id, nested = NESTED_TYPE_ID, f"{pkg}/msg/{name}"
    capacity = 0
    if m["array"] is not None:
        if m["size"] == "":
            type_id += UNBOUNDED_SEQUENCE_OFFSET
        else:
            capacity = int(m["size"])
            type_id += BOUNDED_SEQUENCE_OFFSET if m["bounded"] else ARRAY_OFFSET
    return {"type_id": type_id, "capacity": capacity,
            "string_capacity": int(strcap) if strcap is not None else 0,
            "nested_type_name": nested}


def individual_description(type_name: str, msg_text: str) -> dict:
    """``{'type_name', 'fields': [{'name', 'type'}]}`` of one message (constants left out)."""
    package = type_name.split("/")[0]
    fields = []
    for raw in msg_text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        type_token, _, rest = line.partition(" ")
        rest = rest.strip()
        name = _NAME.match(rest)
        if name is None:
            raise ValueError(f"{type_name}: no field name in {raw!r}")
        if rest[name.end():].lstrip().startswith("="):
            continue  # a constant
        fields.append({"name": name.group(0), "type": _field_type(type_token, package)})
    return {"type_name": type_name, "fields": fields or [EMPTY_MEMBER]}


def type_description(type_name: str, text_of: TextOf) -> dict:
    """The full TypeDescription (without default values) of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    top = individual_description(type_name, text_of(pkg, name))
    referenced: dict[str, dict] = {}
    pending = [f["type"]["nested_type_name"] for f in top["fields"]]
    while pending:
        nested = pending.pop()
        if not nested or nested in referenced:
            continue
        n_pkg, _, n_name = nested.split("/")
        desc = individual_description(nested, text_of(n_pkg, n_name))
        referenced[nested] = desc
        pending.extend(f["type"]["nested_type_name"] for f in desc["fields"])
    return {"type_description": top,
            "referenced_type_descriptions": [referenced[k] for k in sorted(referenced)]}


def rihs01(description: dict) -> str:
    """``RIHS01_<sha256>`` of a TypeDescription dict (default values must be absent)."""
    text = json.dumps(description, ensure_ascii=True, allow_nan=False, indent=None,
                      separators=(", ", ": "), sort_keys=False)
    return RIHS01_PREFIX + hashlib.sha256(text.encode("utf-8")).hexdigest()


def type_hash(type_name: str, text_of: TextOf) -> str:
    """The RIHS01 hash of ``pkg/msg/Type`` from the .msg texts ``text_of`` supplies."""
    return rihs01(type_description(type_name, text_of))
