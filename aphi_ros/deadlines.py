"""What a real-time run counts per control period: the simulator's tick and the chain's round trip.

Pure bookkeeping (no rclpy): wall times are passed in (s, one monotonic clock; CLOCK_MONOTONIC is
the same clock in every process of the machine), stamps are integer nanoseconds.

The simulator (``sim.mode = realtime``) steps period k + 1 on its wall tick k + 1, due at
``anchor + (k + 1) T_s / rtf``.  Per period it notes:

- the *tick lateness*: the wall time the period was stepped at minus its due time (a catch-up
  period, stepped at once after a late tick, is as late as that tick);
- the *round trip*: from the publication of the batch of t_k (its /clock) to the arrival of the
  last rotor speed of the next period (stamped t_k + T_s) -- the chain back to the simulator;
  a round trip longer than the time left until the next tick is a deadline miss;
- the deadline misses (a period stepped with held speeds), by simulated time.

:meth:`DeadlineLog.summary` gives the distributions (p50 / p99 / max in ms) and the counts; the
simulator node reports it at exit (``aphi bench --graph --mode realtime``).
"""
from __future__ import annotations

import math

MISS_TIMES_KEPT = 200
"""The simulated times of at most this many deadline misses are kept (the first ones)."""


class DeadlineLog:
    """Tick lateness and round trip of every period of a real-time run (module doc).

    ``period_ns``: T_s (ns); ``period_wall_s``: the wall period T_s / rtf (s).
    """

    def __init__(self, period_ns: int, period_wall_s: float) -> None:
        if not (period_ns > 0 and period_wall_s > 0):
            raise ValueError(f"DeadlineLog: periods must be > 0, got {period_ns} ns, {period_wall_s} s")
        self.period_ns = int(period_ns)
        self.period_wall_s = float(period_wall_s)
        self.lateness_s: list[float] = []
        """Tick lateness of every period stepped on the wall clock (s)."""
        self.round_trip_s: list[float] = []
        """Round trip of every period whose speeds came back (s)."""
        self.over_period = 0
        """Round trips longer than one wall period (they cannot make any tick)."""
        self.miss_times_s: list[float] = []
        self.misses = 0
        self._sent: dict[int, float] = {}   # {t_k ns: wall time its batch went out}

    def stepped(self, t_ns: int, due_wall: float, wall: float) -> None:
        """The period ending at ``t_ns`` was stepped (its batch published) at ``wall``; its tick was
        due at ``due_wall``."""
        self.lateness_s.append(wall - due_wall)
        self._sent[t_ns] = wall
        if len(self._sent) > 64:  # a chain that never answers: forget the oldest (never a round trip)
            del self._sent[min(self._sent)]

    def speed_arrived(self, t_ns: int, wall: float) -> None:
        """A rotor speed stamped ``t_ns`` arrived at ``wall``: the last of its period (stamp t_k + T_s)
        completes the round trip of t_k."""
        sent = self._sent.pop(t_ns - self.period_ns, None)
        if sent is None:
            return
        trip = wall - sent
        self.round_trip_s.append(trip)
        if trip > self.period_wall_s:
            self.over_period += 1

    def missed(self, t_ns: int) -> None:
        """The period starting at ``t_ns`` was stepped with held speeds."""
        self.misses += 1
        if len(self.miss_times_s) < MISS_TIMES_KEPT:
            self.miss_times_s.append(t_ns * 1e-9)

    def summary(self) -> dict:
        """``{tick_lateness_ms: {p50, p99, max, n}, round_trip_ms: {...}, round_trips_over_period,
        deadline_misses, miss_times_s}`` (None percentiles without samples)."""
        return {"tick_lateness_ms": distribution_ms(self.lateness_s),
                "round_trip_ms": distribution_ms(self.round_trip_s),
                "round_trips_over_period": self.over_period, "deadline_misses": self.misses,
                "miss_times_s": list(self.miss_times_s)}


def distribution_ms(values_s) -> dict:
    """``{p50, p99, max, n}`` of ``values_s`` (s) in ms (nearest-rank percentiles; None without values)."""
    v = sorted(values_s)
    n = len(v)
    if not n:
        return {"p50": None, "p99": None, "max": None, "n": 0}

    def rank(p: float) -> float:
        return 1e3 * v[min(n - 1, max(0, math.ceil(p * n) - 1))]

    return {"p50": rank(0.50), "p99": rank(0.99), "max": 1e3 * v[-1], "n": n}
