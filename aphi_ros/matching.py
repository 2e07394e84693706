"""Endpoint matching: the start gate's rule and the first publication's, at the depth of DDS.

The ROS graph API (``get_subscriptions_info_by_topic``, node names) lists a reader as soon as its
participant announces it, which can be before the writer has matched it: a message published in
that window never reaches it (reliable, volatile), which is how periods went missing from
recordings.  A writer's ``get_subscription_count()`` (a reader's ``get_publisher_count()``) counts
the peers actually matched, so both places that decide "the graph is there" compare those counts
with the peers the contract (aphi_msgs_doc/topics.yaml) expects:

- the simulator's start gate (aphi_sim/nodes/simulator_node.py): every endpoint of its own
  (/clock, the sensor streams, the ground truth, the rotor speeds it reads) is matched to the
  contract's peers among ``sim.graph_nodes`` (conditional subscribers resolved with the
  controller, plus the recorder when recording), beside the graph-API check of the other nodes'
  endpoints;
- every writer (:class:`MatchedPublisher`, made by ``AphiNode.publisher``): with
  ``sim.wait_for_graph``, its first message waits until as many readers are matched as the
  contract expects for its topic (the same peers, :func:`expected_peers`).  That covers the
  other nodes' writers, which the simulator cannot see matched (a writer's own participant
  knows; its graph view may even lag: seen, a first publication whose node listed one reader of
  three, under an unknown node name).

:func:`expected_peers` and :func:`unmatched` are the rule (pure: the contract, the parameters
and counts in, the peers and the report out); the users only gather the counts.  Every node
declares the parameters the rule reads (:data:`GATE_KEYS`).  A wait is bounded (:data:`MATCH_TIMEOUT_S` for a first publication; the
gate reports every 30 s and the launcher's start-up timeout ends a graph that never completes),
and its report names the topic and the peers missing.
"""
from __future__ import annotations

import time
from typing import Iterable

from aphi_msgs_doc.contract import RECORDER_NODE, node_fqn, relative_name

GATE_KEYS = ("sim.wait_for_graph", "sim.wait_for_recorder", "sim.graph_nodes", "nmpc.controller")
"""The parameters of the rule, declared by every node (aphi_ros/node.py)."""

MATCH_TIMEOUT_S = 10.0
"""Wall s a first publication waits for its peers to match (then it is sent with an error logged:
the lockstep heal re-sends what a late reader lost)."""
POLL_S = 0.001
"""Wall s between two looks at a writer's matched count while waiting."""


def expected_peers(contract, *, controller: str, graph_nodes: Iterable[str], recorder: bool,
                   namespace: str, node: str) -> dict[str, tuple[frozenset, frozenset]]:
    """{topic relative to the namespace: (publishers, subscribers)} the contract expects in a graph
    of ``graph_nodes`` (empty: every node of the contract; ``node`` always) whose NMPC runs
    ``controller``: conditional subscribers resolved, plus the recorder as a subscriber of
    every published topic if ``recorder``; nodes fully qualified in ``namespace``."""
    nodes = set(graph_nodes or contract.nodes) | {node}
    rec = frozenset({node_fqn(RECORDER_NODE, namespace)} if recorder else ())

    def fq(names) -> frozenset:
        return frozenset(node_fqn(n, namespace) for n in names)

    return {relative_name(name): (fq(spec.publishers), fq(spec.subscribers) | rec)
            for name, spec in contract.expected({"nmpc.controller": controller}, nodes=nodes).items()
            if spec.publishers}


def unmatched(topic: str, role: str, matched: int, peers: Iterable[str],
              listed: Iterable[str]) -> str | None:
    """What a ``role`` ('pub' | 'sub') endpoint of ``topic`` still lacks, or None if matched.

    ``matched``: the endpoint's matched count (a writer's subscription count, a reader's
    publisher count); ``peers``: the fully qualified nodes expected on the other side;
    ``listed``: those the graph API lists on the other side.  Complete when at least as many
    are matched as peers are expected (DDS counts endpoints, not nodes: one node, one endpoint).
    """
    peers = frozenset(peers)
    if matched >= len(peers):
        return None
    listed = frozenset(listed)
    absent, unmatched_yet = sorted(peers - listed), sorted(peers & listed)
    parts = [f"not in the graph: {', '.join(absent)}"] if absent else []
    if unmatched_yet:
        parts.append(f"in the graph, not matched: {', '.join(unmatched_yet)}")
    return f"{topic}: {role} matched {matched} of {len(peers)} ({'; '.join(parts)})"


class MatchedPublisher:
    """An rclpy Publisher whose first :meth:`publish` waits for the topic's contract peers.

    ``peers_of()``: the fully qualified nodes that must be matched (called once, at the first
    publication, from the graph as it is then); ``log_error``: where a timeout is reported.
    After the first publication :meth:`publish` is the Publisher's own (no cost per message).
    Everything else is delegated to the Publisher.
    """

    def __init__(self, publisher, topic: str, peers_of, log_error,
                 timeout_s: float = MATCH_TIMEOUT_S, clock=time.monotonic, sleep=time.sleep) -> None:
        self._publisher, self._topic, self._peers_of = publisher, topic, peers_of
        self._log_error, self._timeout_s = log_error, float(timeout_s)
        self._clock, self._sleep = clock, sleep
        self.waited_s = 0.0
        """Wall s the first publication waited for its peers."""

    def __getattr__(self, name: str):
        return getattr(self._publisher, name)

    def publish(self, msg) -> None:
        peers, listed = self._peers_of()
        t0 = self._clock()
        while (missing := unmatched(self._topic, "pub", self._publisher.get_subscription_count(),
                                    peers, listed)) is not None:
            if self._clock() - t0 >= self._timeout_s:
                self._log_error(f"first message after {self._timeout_s:.0f} s without its peers: {missing}")
                break
            self._sleep(POLL_S)
        self.waited_s = self._clock() - t0
        self.publish = self._publisher.publish  # from now on, the Publisher's own
        self._publisher.publish(msg)
