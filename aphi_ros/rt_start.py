"""The real-time start: when the graph is ready for the simulator's wall clock to anchor.

Pure bookkeeping (no rclpy; wall times passed in, s; stamps in ns).

Ready, for a real-time run, is decided in two steps:

1. the start gate (every node's endpoints listed and matched: the simulator node, as in
   lockstep) publishes t = 0;
2. the *warm-up*: the first ``periods`` control periods are stepped as the chain completes
   each one, not on the wall clock.  Period k + 1 (from t_k) is stepped once the simulator holds
   the rotorcraft's speeds of all of it (the last one is stamped t_k + T_s: the rotorcraft has
   answered /clock = t_k) and, with ``need_command``, the nmpc's command stamped t_k or later
   (pom's estimate of t_k and the nmpc's step on it are done) -- once the nmpc has commanded at
   all: before its first step (it waits until every input has delivered once) there is no
   command to wait for; the last period of the warm-up waits for its command in any case (a
   graph whose nmpc never commands is not ready).  At most one period per wall tick, so the warm-up never runs ahead of
   real time.  Every node's first-call work (first messages on each path, lazy imports, the
   first solve) happens in periods that wait for it, so none of it shows up as a deadline miss
   or a stale input to the supervisor; then the wall clock anchors and real time begins.

While a period waits, the simulator re-sends its batch every ``sim.resend_after`` (the lockstep
heal: a reader whose first messages were lost, matched late, gets them; the nodes answer a re-sent
period with their recorded outputs).  Bounded: a warm-up period still incomplete ``first_timeout_s`` (the first period) or
``timeout_s`` (any other) wall seconds after it became due is an error naming what did not come
(:meth:`RealtimeStart.overdue`); the simulator stops with it instead of waiting forever.
"""
from __future__ import annotations


class RealtimeStart:
    """The warm-up of a real-time run (module doc)."""

    def __init__(self, periods: int, period_ns: int, timeout_s: float, first_timeout_s: float,
                 need_command: bool) -> None:
        if periods < 0 or period_ns <= 0 or not (timeout_s > 0 and first_timeout_s > 0):
            raise ValueError(f"RealtimeStart: periods >= 0, period > 0 and timeouts > 0, got {periods}, "
                             f"{period_ns} ns, {timeout_s} s, {first_timeout_s} s")
        self.periods = int(periods)
        self.period_ns = int(period_ns)
        self.timeout_s, self.first_timeout_s = float(timeout_s), float(first_timeout_s)
        self.need_command = need_command
        self.stepped = 0
        """Warm-up periods stepped so far."""
        self.newest_command_ns: int | None = None
        """Stamp of the newest nmpc command seen (None: the nmpc has not commanded yet)."""
        self.wall_start: float | None = None
        """Wall time t = 0 was published (s)."""
        self.wall_end: float | None = None
        """Wall time the last warm-up period was stepped (s): the anchor of real time."""
        self._waiting_since: float | None = None

    @property
    def done(self) -> bool:
        return self.stepped >= self.periods

    def begin(self, wall: float) -> None:
        """t = 0 was published at ``wall``."""
        self.wall_start = self._waiting_since = wall
        if self.done:
            self.wall_end = wall

    def note_command(self, t_ns: int) -> None:
        """The nmpc's command stamped ``t_ns`` has arrived."""
        if self.newest_command_ns is None or t_ns > self.newest_command_ns:
            self.newest_command_ns = t_ns

    def missing(self, t_ns: int, speeds_complete: bool) -> list[str]:
        """What period k + 1 (from ``t_ns`` = t_k) still waits for: [] when it may be stepped."""
        out = [] if speeds_complete else [f"the rotor speeds of [{t_ns * 1e-9:.3f}, "
                                          f"{(t_ns + self.period_ns) * 1e-9:.3f}) s (rotorcraft)"]
        last = self.stepped == self.periods - 1  # the warm-up ends only on a period the nmpc commanded
        if (self.need_command and (self.newest_command_ns is not None or last)
                and (self.newest_command_ns is None or self.newest_command_ns < t_ns)):
            out.append(f"the command of t = {t_ns * 1e-9:.3f} s (pom -> nmpc)")
        return out

    def step(self, wall: float) -> bool:
        """A warm-up period was stepped at ``wall``; True when that was the last one."""
        self.stepped += 1
        self._waiting_since = wall
        if self.done:
            self.wall_end = wall
        return self.done

    def overdue(self, t_ns: int, speeds_complete: bool, wall: float) -> str | None:
        """The error if period k + 1 (from ``t_ns``) has waited past its bound, else None."""
        missing = self.missing(t_ns, speeds_complete)
        if not missing or self._waiting_since is None:
            return None
        limit = self.first_timeout_s if self.stepped == 0 else self.timeout_s
        waited = wall - self._waiting_since
        if waited <= limit:
            return None
        return (f"real-time start: warm-up period {self.stepped + 1} of {self.periods} not completed "
                f"after {waited:.2f} s (bound {limit:g} s), still missing {' and '.join(missing)}: the graph "
                f"is not ready (a node stopped, or is still starting)")

    def summary(self) -> dict:
        """``{warmup_periods, warmup_wall_s}`` (the wall time from t = 0 to the anchor; None before)."""
        wall = None if self.wall_end is None or self.wall_start is None else self.wall_end - self.wall_start
        return {"warmup_periods": self.stepped, "warmup_wall_s": wall}
