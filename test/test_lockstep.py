"""The lockstep protocol (aphi_ros/lockstep.py) on its own: the period join with its bounded wait,
the helpers the rotorcraft uses, and the replay of a period's outputs (the lockstep heal)."""
from __future__ import annotations

import pytest

from aphi_ros.lockstep import PeriodJoin, Replay

ODOMETRY, FORCE, REFERENCE = "odometry", "force", "reference"
STREAMS = (ODOMETRY, FORCE, REFERENCE)


def test_period_join_waits_for_live_streams_and_not_for_down_ones():
    j = PeriodJoin(STREAMS, timeout_s=1.5, first_timeout_s=15.0)
    j.open(0, wall=0.0)
    j.add(ODOMETRY, 0, "o0", 0.1)
    j.add(FORCE, 0, "f0", 0.1)
    assert not j.ready() and j.expire(10.0) == []  # the first period waits up to 15 s
    j.add(REFERENCE, 0, "r0", 0.2)
    assert j.ready()
    t, got = j.take()
    assert t == 0 and got == {ODOMETRY: (0, "o0"), FORCE: (0, "f0"), REFERENCE: (0, "r0")}
    # period 4 ms: the reference never comes; after 1.5 s wall it goes down, the newest one is used
    j.open(4_000_000, wall=1.0)
    j.add(ODOMETRY, 4_000_000, "o1", 1.0)
    j.add(FORCE, 4_000_000, "f1", 1.0)
    assert not j.ready() and j.expire(2.4) == []
    assert j.expire(2.6) == [REFERENCE] and j.down() == [REFERENCE]
    t, got = j.take()
    assert t == 4_000_000 and got[REFERENCE] == (0, "r0") and got[ODOMETRY] == (4_000_000, "o1")
    # period 8 ms: ready without the down stream, no wait
    j.open(8_000_000, wall=3.0)
    j.add(ODOMETRY, 8_000_000, "o2", 3.0)
    j.add(FORCE, 8_000_000, "f2", 3.0)
    assert j.ready()
    j.take()
    # the stream comes back (a late message counts): waited for again
    assert j.add(REFERENCE, 8_000_000, "r2", 3.1) is True
    assert j.up[REFERENCE] and j.down_events[REFERENCE] == 1 and j.latest[REFERENCE] == (8_000_000, "r2")
    j.add(ODOMETRY, 12_000_000, "o3", 3.2)  # an input opens its period too
    j.add(FORCE, 12_000_000, "f3", 3.2)
    assert j.open_ns == 12_000_000 and not j.ready()
    # a newer period abandons the open one
    j.open(16_000_000, wall=3.3)
    assert j.skipped_periods == 1 and j.open_ns == 16_000_000
    with pytest.raises(ValueError):
        PeriodJoin(STREAMS, 0.0, 1.0)


def test_period_join_without_any_message_gives_none():
    j = PeriodJoin(STREAMS, 1.0, 1.0)
    j.open(0, 0.0)
    assert j.expire(1.5) == [ODOMETRY, FORCE, REFERENCE]
    assert j.ready()  # nothing is up: nothing to wait for
    _, got = j.take()
    assert got == {ODOMETRY: None, FORCE: None, REFERENCE: None}
    with pytest.raises(RuntimeError):
        j.take()


def test_newest_at_and_drop_through_serve_a_single_command_stream():
    j = PeriodJoin(("command",), timeout_s=2.0, first_timeout_s=20.0)
    j.add("command", 4_000_000, "c1", 0.0, open_period=False)
    j.add("command", 8_000_000, "c2", 0.0, open_period=False)
    assert j.open_ns is None and j.has("command", 4_000_000)
    assert j.newest_at("command", 6_000_000) == (4_000_000, "c1")
    assert j.newest_at("command", 8_000_000) == (8_000_000, "c2") and j.newest_at("command", 0) is None
    j.open(4_000_000, wall=1.0)
    assert j.waited(1.5) == pytest.approx(0.5)
    j.drop_through(4_000_000)
    assert j.last_ns == 4_000_000 and j.open_ns is None and not j.has("command", 4_000_000)
    assert j.has("command", 8_000_000)  # a later period's command stays for its period
    assert j.expire(100.0) == []  # nothing open: nothing to expire
    j.open(12_000_000, wall=2.0)
    assert j.expire(3.9) == [] and j.expire(4.1) == ["command"]  # after the first period: the 2 s timeout
    assert j.add("command", 12_000_000, "c3", 4.2) is True  # back


class _Pub:
    def __init__(self):
        self.sent = []

    def publish(self, data):
        self.sent.append(data)


def test_replay_resends_the_recorded_outputs_of_the_last_period_only():
    a, b = _Pub(), _Pub()
    r = Replay()
    assert not r.replay(0)  # nothing recorded yet
    r.publish(0, a, b"a0")
    r.publish(4, a, b"a1")
    r.publish(4, b, b"b1")
    assert a.sent == [b"a0", b"a1"] and b.sent == [b"b1"]
    assert not r.replay(0)  # only the last period is kept
    assert r.replay(4) and a.sent[-1] == b"a1" and b.sent == [b"b1", b"b1"]
    assert r.replay() and r.replays == 2  # default: the last period
