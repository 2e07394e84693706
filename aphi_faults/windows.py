"""When a fault acts: its window [T, T + D) or, for D = 0, the first sample at or after T."""
from __future__ import annotations

from typing import Iterable

from aphi_faults.spec import FaultSpec

_TIME_TOL_S = 1e-9


class Trigger:
    """One fault's window: a windowed fault covers [T, T + D); a one-shot fault fires once."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.fired = 0
        """Samples (or steps) it affected."""
        self.t_first: float | None = None
        """Time of the first one (s)."""

    def hit(self, t: float) -> bool:
        """Whether the fault acts on the sample (or step) at ``t`` (s); counts it."""
        s = self.spec
        ok = (self.fired == 0 and t >= s.t_start_s - _TIME_TOL_S) if s.one_shot else s.covers(t)
        if ok:
            self.fired += 1
            if self.t_first is None:
                self.t_first = float(t)
        return ok


class FaultWindows:
    """The windows of several faults, by name, with what each affected (samples and first time)."""

    def __init__(self, faults: Iterable[FaultSpec]) -> None:
        self.faults = list(faults)
        self._triggers: dict[str, list[Trigger]] = {}
        for f in self.faults:
            self._triggers.setdefault(f.name, []).append(Trigger(f))
        self.injected = {f.name: 0 for f in self.faults}
        """Samples (or steps) affected so far, per fault name."""

    def __bool__(self) -> bool:
        return bool(self.faults)

    def hit(self, name: str, t: float) -> bool:
        """Whether any fault ``name`` acts at ``t`` (s); counts the sample once."""
        hit = False
        for tr in self._triggers.get(name, ()):
            hit |= tr.hit(t)
        if hit:
            self.injected[name] += 1
        return hit

    def first_injection_s(self, name: str) -> float | None:
        """Time of the first sample (or step) fault ``name`` affected, None if none yet."""
        times = [tr.t_first for tr in self._triggers.get(name, ()) if tr.t_first is not None]
        return min(times) if times else None
