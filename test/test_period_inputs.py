"""aphi_ros.polled.PeriodInputs: the take of a period's polled samples on its /clock, and the
wall-clock retry of a period whose sample had not arrived yet (pom and ft_bridge use it)."""
from __future__ import annotations

from aphi_ros.polled import PeriodInputs


class _Node:
    """Stands in for the node: keeps the retry timer's callback and period."""

    def create_timer(self, period_s, callback, clock=None):
        self.period_s, self.retry = period_s, callback


class _Stream:
    """Samples 'arrive' in ``inbox``; ``take`` handles them (``last_ns`` the newest handled)."""

    def __init__(self):
        self.inbox, self.handled, self.last_ns = [], [], -1

    def take(self):
        for t_ns in self.inbox:
            self.handled.append(t_ns)
            self.last_ns = t_ns
        self.inbox = []


def _gate(started=lambda: True):
    node, s = _Node(), _Stream()
    return node, s, PeriodInputs(node, s.take, lambda: s.last_ns, started)


def test_a_sample_there_at_its_clock_is_taken_at_once_and_not_late():
    node, s, gate = _gate()
    assert node.period_s == PeriodInputs.RETRY_S
    s.inbox = [1_000_000, 2_000_000, 3_000_000, 4_000_000]
    gate.on_clock(4_000_000)
    assert s.handled == [1_000_000, 2_000_000, 3_000_000, 4_000_000] and gate.late_periods == 0
    node.retry()  # nothing waits: the retry takes nothing new
    assert gate.late_periods == 0 and len(s.handled) == 4


def test_a_late_sample_is_counted_and_taken_by_the_retry_until_it_arrives():
    node, s, gate = _gate()
    s.inbox = [1_000_000, 2_000_000]
    gate.on_clock(4_000_000)  # the samples of 3 and 4 ms took another path
    assert gate.late_periods == 1 and s.handled == [1_000_000, 2_000_000]
    s.inbox = [3_000_000]
    node.retry()  # still waiting for 4 ms
    s.inbox = [4_000_000]
    node.retry()
    s.inbox = [5_000_000]
    node.retry()  # no longer waiting: an arrival after t_k waits for its own /clock
    assert s.handled == [1_000_000, 2_000_000, 3_000_000, 4_000_000] and gate.late_periods == 1
    gate.on_clock(8_000_000)
    assert s.handled[-1] == 5_000_000 and gate.late_periods == 2


def test_no_lateness_before_the_stream_started_and_none_for_an_unconverted_clock():
    started = [False]
    node, s, gate = _gate(lambda: started[0])
    gate.on_clock(4_000_000)
    assert gate.late_periods == 0
    started[0] = True
    s.inbox = [4_000_000]
    gate.on_clock(None)  # a /clock that did not convert: the arrivals are taken all the same
    assert s.handled == [4_000_000] and gate.late_periods == 0


def test_a_first_period_known_to_wait_is_retried_but_not_counted_late():
    node, s, gate = _gate()
    gate.on_clock(0, expected=False)  # ft_bridge's t = 0: pom's odometry of t_0 follows the same /clock
    assert gate.late_periods == 0 and s.handled == []
    s.inbox = [0]
    node.retry()
    assert s.handled == [0]
    gate.on_clock(4_000_000)  # the next period is expected at its /clock again
    assert gate.late_periods == 1
