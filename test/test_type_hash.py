"""RIHS01 type hashes computed from .msg files equal rosidl's (the installed .json files, and
rosidl's own generator run on the shipped tf2_msgs/msg/TFMessage.msg)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from aphi.tools import ros_env
from aphi.tools.type_hash import type_hash


def _text_of(pkg: str, name: str) -> str:
    return ros_env.interface_file(pkg, "msg", name).read_text(encoding="utf-8")


def _installed_json() -> list[Path]:
    return sorted((Path(sys.prefix) / "share").glob("*/msg/*.json"))


def test_every_installed_message_hash_equals_rosidls():
    files = _installed_json()
    assert len(files) > 100  # the venv's wheels ship one .json per message type
    wrong = []
    for path in files:
        hashes = json.loads(path.read_text())["type_hashes"]
        for entry in hashes:  # the type itself and every type it references
            if type_hash(entry["type_name"], _text_of) != entry["hash_string"]:
                wrong.append(entry["type_name"])
    assert wrong == []


def test_tfmessage_hash_equals_rosidl_generator_output(tmp_path):
    """rosidl's pipeline (msg -> idl -> type description -> hash) on the shipped definition."""
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_generator_type_description import generate_type_hash

    msg = ros_env.interface_file("tf2_msgs", "msg", "TFMessage")
    pkg_dir = msg.parent.parent
    idl_dir = tmp_path / "idl" / "msg"
    idl_dir.mkdir(parents=True)
    idl = convert_msg_to_idl(pkg_dir, "tf2_msgs", Path("msg/TFMessage.msg"), idl_dir)
    includes = [f"{pkg}:{ros_env.interface_file(pkg, 'msg', n).parent.parent}"
                for pkg, n in (("geometry_msgs", "Transform"), ("std_msgs", "Header"),
                               ("builtin_interfaces", "Time"))]
    args = tmp_path / "args.json"
    args.write_text(json.dumps({"package_name": "tf2_msgs", "output_dir": str(tmp_path / "out"),
                                "idl_tuples": [f"{idl.parent.parent}:msg/TFMessage.idl"],
                                "include_paths": includes}))
    out, = generate_type_hash(str(args))
    expected = json.loads(Path(out).read_text())["type_hashes"][0]
    assert expected["type_name"] == "tf2_msgs/msg/TFMessage"
    assert type_hash("tf2_msgs/msg/TFMessage", _text_of) == expected["hash_string"]


@pytest.mark.parametrize("line, type_id, capacity, string_capacity", [
    ("float64[9] covariance", 11 + 48, 9, 0),
    ("string<=8 name", 21, 0, 8),
    ("string<=8[<=3] names", 21 + 96, 3, 8),
    ("char c", 3, 0, 0),
    ("byte[] data", 16 + 144, 0, 0),
])
def test_field_type_ids_follow_fieldtype_msg(line, type_id, capacity, string_capacity):
    from aphi.tools.type_hash import individual_description

    field, = individual_description("p/msg/T", line + "\nint32 CONST=3\n")["fields"]
    assert field["type"] == {"type_id": type_id, "capacity": capacity,
                             "string_capacity": string_capacity, "nested_type_name": ""}
