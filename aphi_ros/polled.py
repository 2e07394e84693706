"""Polled readers: a subscription a node takes from once per period instead of once per message.

Measured on the 2-core machine (docs/GRAPH_COST.md): an executor delivery costs the receiving
process some 60-150 us of CPU (the middleware's listener thread, the EventsExecutor's queue, its
thread's wake-up and the callback's dispatch), most of it for the wake-up, whatever the message.
A stream whose messages a node needs only when its period is processed (the IMU stamps for the
rotorcraft's rate watchdog, /clock for the sim-time source of a node driven by its data) need
not wake the node for every message: a :class:`PolledReader` is an ordinary ROS 2 subscription of
the node (an rcl subscription on the node's handle, with the topic's contract QoS: the graph
lists it, the publishers match it, ``ros2 topic info`` shows it), which no executor serves; the
node takes what has arrived with :meth:`PolledReader.take` where its period needs it.  The
messages are the same standard messages, taken serialized.
"""
from __future__ import annotations

from collections import Counter


class PolledReader:
    """A subscription of ``node`` on ``topic`` (the name as the node would pass it to
    ``create_subscription``: resolved with the node's namespace and remappings) read by
    :meth:`take` only.  ``counts``: a Counter the messages taken are added to, by ``topic``
    (the bench's deliveries, :data:`aphi_ros.node.STATS_ENV`).  Destroy it (:meth:`destroy`)
    before its node."""

    def __init__(self, node, msg_type, topic: str, qos_profile, counts: Counter | None = None) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type

        check_is_valid_msg_type(msg_type)  # imports the type support
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_type, topic, qos_profile.get_c_qos_profile())
        self.msg_type = msg_type
        self.topic = topic
        self._counts = counts
        self.taken = 0
        """Messages taken so far."""

    def take(self) -> list:
        """The serialized messages that have arrived since the last take, oldest first."""
        out = []
        take = self._handle.take_message
        msg_type = self.msg_type
        while True:
            got = take(msg_type, True)
            if got is None:
                break
            out.append(got[0])
        if out:
            self.taken += len(out)
            if self._counts is not None:
                self._counts[self.topic] += len(out)
        return out

    def get_publisher_count(self) -> int:
        """The writers matched to this reader (as rclpy's Subscription; 0 once destroyed)."""
        return 0 if self._handle is None else self._handle.get_publisher_count()

    def destroy(self) -> None:
        if self._handle is not None:
            self._handle.destroy_when_not_in_use()
            self._handle = None


class PeriodInputs:
    """The take of a period's polled samples when its /clock arrives, with a wall-clock retry.

    The simulator publishes /clock = t_k after the period's samples, and Fast DDS hands one
    process's messages to another in order; should the sample of t_k still not be there when
    its /clock is (another path of the middleware), the period waits: ``take`` is called again
    every :attr:`RETRY_S` wall seconds until ``last_ns()`` reaches t_k (the result is the same,
    only later), and the period is counted in :attr:`late_periods`.  ``take()`` takes and
    handles what has arrived; ``last_ns()`` is the stamp of the newest sample handled (ns);
    ``started()`` says whether a missing sample means a late one (False before the stream has
    begun)."""

    RETRY_S = 0.05
    """Wall period of the retry (s)."""

    def __init__(self, node, take, last_ns, started) -> None:
        from rclpy.clock import Clock as RosClock, ClockType

        self._take, self._last_ns, self._started = take, last_ns, started
        self.late_periods = 0
        """Periods whose sample of t_k had not arrived when their /clock did (taken later)."""
        self._waiting_ns: int | None = None
        node.create_timer(self.RETRY_S, self._retry, clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def on_clock(self, t_ns: int | None, expected: bool = True) -> None:
        """Period t_k (ns; None: a /clock that did not convert, the arrivals are taken all the same).
        ``expected`` False: the period's inputs are known not to be all there at its /clock (a
        node's first period waiting for an output of t_0): waited for by the retry, not counted."""
        self._take()
        if t_ns is not None and t_ns > self._last_ns() and self._started():
            self.late_periods += 1 if expected else 0
            self._waiting_ns = t_ns

    def _retry(self) -> None:
        if self._waiting_ns is not None:
            self._take()
            if self._last_ns() >= self._waiting_ns:
                self._waiting_ns = None
