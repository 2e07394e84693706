"""The topic contract (``topics.yaml``) as Python data: what the running graph must look like.

>>> from aphi_msgs_doc.contract import load_contract
>>> c = load_contract()
>>> c.expected({"nmpc.controller": "hybrid"})["/aphi/pom/odometry"].subscribers
frozenset({'ft_bridge', 'nmpc'})
>>> TOPICS.pom_odometry
'/aphi/pom/odometry'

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
    durability: str
    """'volatile' or 'transient_local' (the last message is kept for late joiners)."""
    publishers: frozenset
    subscribers: frozenset
    lockstep: bool
    """On the lockstep path: the simulator waits for these endpoints before t = 0."""
    units: Mapping


class TopicNames:
    """The topic names by their ``id`` (``TOPICS.pom_odometry == "/aphi/pom/odometry"``)."""

    def __init__(self, ids: Mapping[str, str], source: str) -> None:
        self.__dict__.update(ids)
        self._source = source

    def __getattr__(self, name: str):
        raise AttributeError(f"{self._source}: no topic with id {name!r}")


class Contract:
    """The parsed ``topics.yaml``."""

    def __init__(self, doc: Mapping, source: str = str(TOPICS_FILE)) -> None:
        self.source = source
        self.ignored = frozenset(doc.get("ignored", ()))
        self.node_modules: dict[str, str] = dict(doc["nodes"])
        """{node name: module of its main()}."""
        self.nodes = tuple(self.node_modules)
        # topics.yaml writes the names relative to the namespace; held as in the root namespace
        self._raw = {root_name(k): v for k, v in doc["topics"].items()}
        ids = {}
        for name, t in self._raw.items():
            for key in ("id", "type", "frame", "rate", "qos", "publisher", "subscribers", "lockstep", "units"):
                if key not in t:
                    raise ValueError(f"{source}: topic {name}: missing '{key}'")
            if t["id"] in ids:
                raise ValueError(f"{source}: topic {name}: id {t['id']!r} is {ids[t['id']]}'s already")
            ids[t["id"]] = name
            unknown = set(t["publisher"]) - set(self.nodes)
            if unknown:
                raise ValueError(f"{source}: topic {name}: publisher(s) {sorted(unknown)} not among the nodes")
        self.visualization: dict[str, Mapping] = {root_name(k): v for k, v in
                                                  (doc.get("visualization") or {}).items()}
        """The derived topics a 3D view needs (``/tf``, ``/tf_static``, the markers): written by
        the recorder, not part of the node graph (so not in :meth:`expected`)."""
        for name, t in self.visualization.items():
            if t["id"] in ids:
                raise ValueError(f"{source}: visualization topic {name}: id {t['id']!r} is {ids[t['id']]}'s already")
            ids[t["id"]] = name
        self.ids = TopicNames(ids, source)
        """The topic names by id."""

    @property
    def topic_names(self) -> list[str]:
        return list(self._raw)

    def qos(self, topic: str) -> tuple[str, int, str]:
        """(reliability, depth, durability) of a topic's publisher."""
        q = (self._raw.get(topic) or self.visualization[topic])["qos"]
        return str(q["reliability"]), int(q["depth"]), str(q.get("durability", "volatile"))

    def rate(self, topic: str):
        """A topic's nominal rate (Hz) or ``'event'``."""
        return self._raw[topic]["rate"]

    def layout(self, topic: str) -> Mapping:
        """The documented ``layout`` of an array topic (``fields``, ``units``, ``codes``)."""
        try:
            return self._raw[topic]["layout"]
        except KeyError:
            raise KeyError(f"{self.source}: topic {topic} has no layout") from None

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
                                  reliability=str(q["reliability"]), depth=int(q["depth"]),
                                  durability=str(q.get("durability", "volatile")), publishers=pubs,
                                  subscribers=frozenset(subs), lockstep=bool(t["lockstep"]), units=t["units"])
        return out


def root_name(name: str) -> str:
    """A contract name (relative to the graph's namespace) as in the root namespace: '/' + name."""
    return "/" + str(name).lstrip("/")


def relative_name(name: str) -> str:
    """A contract name relative to the node's namespace (what a node creates its endpoints with)."""
    return str(name).lstrip("/")


def normalize_namespace(namespace: str | None) -> str:
    """``''`` / ``'/'`` / None -> ``''``; ``'robot1'`` or ``'/robot1'`` -> ``'/robot1'``.

    ValueError unless every token is a ROS name token (a letter, then letters, digits, '_').
    """
    ns = (namespace or "").strip("/")
    if not ns:
        return ""
    for token in ns.split("/"):
        if not (token[:1].isalpha() and token.replace("_", "a").isalnum() and token.isascii()):
            raise ValueError(f"namespace {namespace!r}: each token must be a letter followed by "
                             f"letters, digits or '_' (got {token!r})")
    return "/" + ns


def in_namespace(name: str, namespace: str | None) -> str:
    """The fully qualified name of contract name ``name`` in ``namespace``
    (``in_namespace('/aphi/sim/imu', 'robot1') == '/robot1/aphi/sim/imu'``)."""
    return normalize_namespace(namespace) + root_name(name)


def node_fqn(node: str, namespace: str | None) -> str:
    """The fully qualified node name (``'/robot1/simulator'``; ``'/simulator'`` in the root).

    Not validated: the graph API reports endpoints of nodes it has not resolved yet under a
    placeholder namespace, which must compare unequal, not fail."""
    ns = (namespace or "").strip("/")
    return ("/" + ns if ns else "") + "/" + node


def load_contract(path: str | Path | None = None) -> Contract:
    """Load ``topics.yaml`` (or ``path``)."""
    p = Path(path) if path is not None else TOPICS_FILE
    with open(p) as f:
        return Contract(yaml.load(f, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)), str(p))  # noqa: S506


CONTRACT = load_contract()
"""The packaged contract."""
TOPICS = CONTRACT.ids
"""The packaged topic names by id."""
NODES = CONTRACT.nodes
"""The nodes of the graph, in launch order."""
RECORDER_NODE = "recorder"
"""The node name of the graph's recorder (aphi/tools/recorder.py): the simulator's start gate can
wait for its subscriptions (``sim.wait_for_recorder``)."""
