"""What rosbag2 (rosbag2_storage_mcap, Jazzy) writes into an MCAP file besides the messages.

* Channel metadata ``offered_qos_profiles``: the QoS of every publisher of the topic as rosbag2's
  YAML (a sequence of maps, metadata version 9: policies as rmw's strings such as ``keep_last``,
  ``reliable``, ``transient_local``, ``automatic``; durations as ``{sec, nsec}``, infinity
  ``{sec: 9223372036, nsec: 854775807}``); ``ros2 bag play`` offers the same QoS from it.
* Channel metadata ``topic_type_hash``: the type's RIHS01 hash (aphi.tools.type_hash).
* A metadata record ``rosbag2`` with ``ROS_DISTRO``.

No rclpy here: :func:`profile_of` reads any object with rclpy.qos.QoSProfile's attributes.
"""
from __future__ import annotations

from typing import Iterable, Mapping

import yaml

ROS_DISTRO = "jazzy"
METADATA_NAME = "rosbag2"
QOS_KEY, TYPE_HASH_KEY = "offered_qos_profiles", "topic_type_hash"
INFINITE_NS = 2 ** 63 - 1  # RMW_DURATION_INFINITE
POLICY_KEYS = ("history", "reliability", "durability", "liveliness")
POLICY_VALUES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_topic", "unknown", "best_available"),
}
DURATION_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")


def _policy(value: object) -> str:
    """An rclpy policy enum (``ReliabilityPolicy.BEST_EFFORT``) or string -> rmw's string."""
    name = getattr(value, "name", value)
    return str(name).lower()


def _duration(value: object) -> dict:
    ns = int(getattr(value, "nanoseconds", value))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def profile_of(qos) -> dict:
    """rosbag2's map of one QoS profile (an rclpy QoSProfile or an object with its attributes)."""
    out = {"history": _policy(qos.history), "depth": int(qos.depth),
           "reliability": _policy(qos.reliability), "durability": _policy(qos.durability),
           "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
           "liveliness": _policy(qos.liveliness),
           "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
           "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}
    for key in POLICY_KEYS:
        if out[key] not in POLICY_VALUES[key]:
            raise ValueError(f"QoS {key} {out[key]!r} is not one of {POLICY_VALUES[key]}")
    return out


def contract_profile(reliability: str, depth: int, durability: str) -> dict:
    """The profile of a publisher as the topic contract documents it (other policies default)."""
    infinite = {"sec": INFINITE_NS // 1_000_000_000, "nsec": INFINITE_NS % 1_000_000_000}
    return {"history": "keep_last", "depth": int(depth), "reliability": reliability,
            "durability": durability, "deadline": dict(infinite), "lifespan": dict(infinite),
            "liveliness": "automatic", "liveliness_lease_duration": dict(infinite),
            "avoid_ros_namespace_conventions": False}


def qos_yaml(profiles: Iterable[Mapping]) -> str:
    """The ``offered_qos_profiles`` string of a list of profile maps ('' for none)."""
    profiles = [dict(p) for p in profiles]
    if not profiles:
        return ""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


def parse_qos_yaml(text: str) -> list[dict]:
    """Read ``offered_qos_profiles`` back as rosbag2's reader does (checks every key)."""
    if text == "":
        return []
    profiles = yaml.safe_load(text)
    if not isinstance(profiles, list):
        raise ValueError(f"offered_qos_profiles is not a sequence: {text!r}")
    for p in profiles:
        for key in POLICY_KEYS:
            if p[key] not in POLICY_VALUES[key]:
                raise ValueError(f"offered_qos_profiles: {key} {p[key]!r}")
        for key in DURATION_KEYS:
            if set(p[key]) != {"sec", "nsec"}:
                raise ValueError(f"offered_qos_profiles: {key} {p[key]!r}")
        int(p["depth"])
        if not isinstance(p["avoid_ros_namespace_conventions"], bool):
            raise ValueError("offered_qos_profiles: avoid_ros_namespace_conventions not a bool")
    return profiles
