"""aphi_ros/matching.py: the start gate's and the first publication's rule counts matched peers,
not the graph's listing, and names the topic and the peer it still waits for."""
from __future__ import annotations

from aphi_ros.matching import MatchedPublisher, unmatched

POM, REC, NMPC = "/pom", "/recorder", "/nmpc"


def test_complete_when_as_many_are_matched_as_expected():
    assert unmatched("aphi/sim/imu", "pub", 2, {POM, REC}, {POM, REC}) is None
    assert unmatched("aphi/sim/imu", "pub", 0, set(), set()) is None


def test_a_listed_but_unmatched_reader_keeps_the_gate_closed():
    text = unmatched("aphi/sim/imu", "pub", 1, {POM, REC}, {POM, REC})
    assert text == "aphi/sim/imu: pub matched 1 of 2 (in the graph, not matched: /pom, /recorder)"


def test_a_peer_absent_from_the_graph_is_named_as_such():
    text = unmatched("aphi/rotorcraft/rotor_speeds", "sub", 0, {"/rotorcraft"}, set())
    assert text == "aphi/rotorcraft/rotor_speeds: sub matched 0 of 1 (not in the graph: /rotorcraft)"


class _FakePublisher:
    """A Publisher whose matched count grows by one every ``every`` looks."""

    def __init__(self, target: int, every: int = 3) -> None:
        self.looks, self.target, self.every, self.sent = 0, target, every, []

    def get_subscription_count(self) -> int:
        self.looks += 1
        return min(self.target, self.looks // self.every)

    def publish(self, msg) -> None:
        self.sent.append(msg)


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def test_first_publication_waits_for_matching_then_costs_nothing():
    fake, clock, errors = _FakePublisher(target=2), _Clock(), []
    peers = {POM, REC}
    pub = MatchedPublisher(fake, "aphi/sim/imu", lambda: (peers, peers), errors.append,
                           timeout_s=1.0, clock=clock, sleep=clock.sleep)
    pub.publish("first")
    assert fake.sent == ["first"] and fake.looks == 6 and not errors
    assert pub.waited_s > 0
    pub.publish("second")  # the Publisher's own publish now: no more looks
    assert fake.sent == ["first", "second"] and fake.looks == 6
    assert pub.get_subscription_count() == 2  # the rest is delegated


def test_first_publication_times_out_with_an_error_naming_the_missing_peer():
    fake, clock, errors = _FakePublisher(target=1), _Clock(), []
    pub = MatchedPublisher(fake, "aphi/nmpc/rotor_command", lambda: ({NMPC, REC}, {NMPC, REC}),
                           errors.append, timeout_s=0.05, clock=clock, sleep=clock.sleep)
    pub.publish("m")
    assert fake.sent == ["m"]  # sent anyway: the lockstep heal re-sends what a late reader lost
    assert len(errors) == 1 and "aphi/nmpc/rotor_command: pub matched 1 of 2" in errors[0]
    assert "/nmpc, /recorder" in errors[0]
