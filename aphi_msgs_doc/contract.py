"""The topic contract (``topics.yaml``) as Python data: what the running graph must look like.

>>> from aphi_msgs_doc.contract import load_contract
>>> c = load_contract()
>>> c.expected({"nmpc.controller": "hybrid"})["/aphi/pom/odometry"].subscribers
frozenset({'ft_bridge', 'nmpc'})

No rclpy here: the launcher, the inspector and the tests share it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

import yaml

TOPICS_FILE = Path(__file__).with_name("topics.yaml")


@dataclass(frozen=True)
class TopicSpec:
    """One documented topic."""

    name: str
    type: str
    """ROS interface type as the graph API reports it ('pkg/msg/Name')."""
    frame: str
    rate: object
    """Nominal rate (Hz) in simulated time, or 'event'."""
    reliability: str
    """'reliable' or 'best_effort' (publisher side)."""
    depth: int
    """keep_last history depth."""
    publishers: frozenset
    subscribers: frozenset
    lockstep: bool
    """On the lockstep path: the simulator waits for these endpoints before t = 0."""
    units: Mapping


class Contract:
    """The parsed ``topics.yaml``."""

    def __init__(self, doc: Mapping, source: str = str(TOPICS_FILE)) -> None:
        self.source = source
        self.ignored = frozenset(doc.get("ignored", ()))
        self.nodes = tuple(doc["nodes"])
        self._raw = doc["topics"]
        for name, t in self._raw.items():
            for key in ("type", "frame", "rate", "qos", "publisher", "subscribers", "lockstep", "units"):
                if key not in t:
                    raise ValueError(f"{source}: topic {name}: missing '{key}'")

    @property
    def topic_names(self) -> list[str]:
        return list(self._raw)

    def qos(self, topic: str) -> tuple[str, int]:
        """(reliability, depth) of a topic's publisher."""
        q = self._raw[topic]["qos"]
        return str(q["reliability"]), int(q["depth"])

    def expected(self, params: Mapping | None = None, nodes: Iterable[str] | None = None) -> dict[str, TopicSpec]:
        """The topics with their endpoints for a graph with parameters ``params`` (dotted names,
        e.g. ``{'nmpc.controller': 'cascaded'}``), restricted to ``nodes`` (default: all seven).

        A topic none of whose publishers and subscribers is in ``nodes`` is left out.
        """
        params = dict(params or {})
        keep = set(self.nodes if nodes is None else nodes)
        out = {}
        for name, t in self._raw.items():
            pubs = frozenset(n for n in t["publisher"] if n in keep)
            subs = set()
            for s in t["subscribers"]:
                if isinstance(s, str):
                    node, when = s, {}
                else:
                    node, when = s["node"], s.get("when", {})
                if node not in keep:
                    continue
                if all(str(params.get(k, "")) in [str(v) for v in vals] for k, vals in when.items()):
                    subs.add(node)
            if not pubs and not subs:
                continue
            q = t["qos"]
            out[name] = TopicSpec(name=name, type=t["type"], frame=t["frame"], rate=t["rate"],
                                  reliability=str(q["reliability"]), depth=int(q["depth"]), publishers=pubs,
                                  subscribers=frozenset(subs), lockstep=bool(t["lockstep"]), units=t["units"])
        return out


def load_contract(path: str | Path | None = None) -> Contract:
    """Load ``topics.yaml`` (or ``path``)."""
    p = Path(path) if path is not None else TOPICS_FILE
    with open(p) as f:
        return Contract(yaml.safe_load(f), str(p))
