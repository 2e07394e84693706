"""The lockstep protocol of the node graph (aphi_msgs_doc/README.md), one module for every node.

Pure bookkeeping: no rclpy, wall times are passed in.  Stamps are integer nanoseconds.

- :class:`PeriodJoin`: a node waits for the messages of its input streams stamped t_k, with a
  bounded wall wait after which the missing streams are marked *down* (not waited for until they
  deliver again), and takes the newest message of each stream.
- :class:`Replay`: the lockstep heal.  A node records the serialized outputs of the period it
  processed last; when an input of that period arrives again (the simulator re-sent its batch),
  it drops the duplicate and re-publishes the recorded bytes, so the period completes with the
  same data and the run stays deterministic.
"""
from __future__ import annotations

import time


def wall_now() -> float:
    """The wall clock lockstep timeouts are measured on (s, monotonic)."""
    return time.monotonic()


class PeriodJoin:
    """The join of a node's input streams per period, with a bounded wall wait.

    A period opens on :meth:`open` (its ``/clock``) or on the first input stamped after the last
    period taken; a newer period opening while one is still open abandons the older one
    (``skipped_periods``).  :meth:`ready`: every stream that is up has its message of the open
    period.  :meth:`expire`: after the wait (``first_timeout_s`` before the first period is taken,
    ``timeout_s`` after), the streams still missing go down.  :meth:`take` closes the period and
    returns the newest message of every stream (None if it never delivered).
    """

    def __init__(self, streams, timeout_s: float, first_timeout_s: float | None = None) -> None:
        first = timeout_s if first_timeout_s is None else first_timeout_s
        if not (timeout_s > 0 and first > 0):
            raise ValueError(f"PeriodJoin: timeouts must be > 0 s, got {timeout_s}, {first}")
        self.timeout_s, self.first_timeout_s = float(timeout_s), float(first)
        self.streams = tuple(streams)
        self.pending: dict[str, dict[int, object]] = {s: {} for s in self.streams}
        self.latest: dict[str, tuple[int, object] | None] = {s: None for s in self.streams}
        self.up = {s: True for s in self.streams}
        self.down_events = {s: 0 for s in self.streams}
        self.last_ns = -1
        """The last period taken (ns)."""
        self.open_ns: int | None = None
        self.open_wall = 0.0
        self.skipped_periods = 0

    def open(self, t_ns: int, wall: float) -> None:
        """Period ``t_ns`` has begun (its ``/clock``, or an input of it)."""
        if t_ns <= self.last_ns or (self.open_ns is not None and t_ns <= self.open_ns):
            return
        if self.open_ns is not None:
            self.skipped_periods += 1
        self.open_ns, self.open_wall = t_ns, wall

    def add(self, stream: str, t_ns: int, value, wall: float, open_period: bool = True) -> bool:
        """Take a message of ``stream`` stamped ``t_ns`` (and open its period unless told not to);
        True if the stream was down and is back."""
        back = not self.up[stream]
        self.up[stream] = True
        latest = self.latest[stream]
        if latest is None or t_ns >= latest[0]:
            self.latest[stream] = (t_ns, value)
        if t_ns > self.last_ns:
            self.pending[stream][t_ns] = value
            if open_period:
                self.open(t_ns, wall)
        return back

    def has(self, stream: str, t_ns: int) -> bool:
        """Whether ``stream`` delivered its message stamped ``t_ns`` (not yet taken)."""
        return t_ns in self.pending[stream]

    def ready(self) -> bool:
        t = self.open_ns
        return t is not None and all(t in self.pending[s] for s in self.streams if self.up[s])

    def waited(self, wall: float) -> float:
        """Wall seconds the open period has waited (0 without one)."""
        return 0.0 if self.open_ns is None else wall - self.open_wall

    def expire(self, wall: float) -> list[str]:
        """The streams marked down because the open period waited longer than the timeout."""
        t = self.open_ns
        limit = self.first_timeout_s if self.last_ns < 0 else self.timeout_s
        if t is None or wall - self.open_wall <= limit:
            return []
        down = [s for s in self.streams if self.up[s] and t not in self.pending[s]]
        for s in down:
            self.up[s] = False
            self.down_events[s] += 1
        return down

    def mark_down(self, stream: str) -> None:
        """Stop waiting for ``stream`` (counted) until it delivers again."""
        if self.up[stream]:
            self.up[stream] = False
            self.down_events[stream] += 1

    def take(self) -> tuple[int, dict[str, tuple[int, object] | None]]:
        """Close the open period: (t_k ns, {stream: (stamp ns, value) of its message of t_k, else
        of its newest message, or None if it never delivered})."""
        t = self.open_ns
        if t is None:
            raise RuntimeError("PeriodJoin.take: no open period")
        got = {}
        for s in self.streams:
            msg = self.pending[s].get(t)
            got[s] = (t, msg) if msg is not None else self.latest[s]
            for k in [k for k in self.pending[s] if k <= t]:
                del self.pending[s][k]
        self.last_ns, self.open_ns = t, None
        return t, got

    def newest_at(self, stream: str, t_ns: int) -> tuple[int, object] | None:
        """(stamp, value) of the newest pending message of ``stream`` stamped at or before ``t_ns``."""
        stamps = [k for k in self.pending[stream] if k <= t_ns]
        return (max(stamps), self.pending[stream][max(stamps)]) if stamps else None

    def drop_through(self, t_ns: int) -> None:
        """Forget the pending messages stamped at or before ``t_ns`` and count ``t_ns`` as taken."""
        for s in self.streams:
            for k in [k for k in self.pending[s] if k <= t_ns]:
                del self.pending[s][k]
        self.last_ns = max(self.last_ns, t_ns)
        if self.open_ns is not None and self.open_ns <= t_ns:
            self.open_ns = None

    def down(self) -> list[str]:
        return [s for s in self.streams if not self.up[s]]


class Replay:
    """The serialized outputs of the last lockstep period a node processed, re-sent on request."""

    def __init__(self) -> None:
        self.t_ns: int | None = None
        self._msgs: list = []
        self.replays = 0
        """Times a recorded period was re-sent."""

    def publish(self, t_ns: int, pub, data) -> None:
        """Publish ``data`` (serialized bytes) on ``pub`` and record it as an output of period ``t_ns``."""
        if t_ns != self.t_ns:
            self.t_ns, self._msgs = t_ns, []
        self._msgs.append((pub, data))
        pub.publish(data)

    def replay(self, t_ns: int | None = None) -> bool:
        """Re-publish the outputs recorded for ``t_ns`` (default: the last period); False if the
        last recorded period is another or nothing was recorded."""
        if (t_ns is not None and t_ns != self.t_ns) or not self._msgs:
            return False
        for pub, data in self._msgs:
            pub.publish(data)
        self.replays += 1
        return True

