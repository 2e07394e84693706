"""The progress line of a run on stderr: simulated time against the duration, and the real-time factor."""
from __future__ import annotations

import sys

BAR_WIDTH = 28


class ProgressBar:
    """A one-line stderr bar: simulated time against the duration, and the real-time factor."""

    def __init__(self, label: str, duration_s: float, stream=None, enabled: bool = True) -> None:
        self.label = label
        self.duration = duration_s
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self._last_len = 0

    def __call__(self, t_sim: float, wall_s: float) -> None:
        if not self.enabled:
            return
        frac = min(max(t_sim / self.duration, 0.0), 1.0)
        n = int(round(frac * BAR_WIDTH))
        rtf = t_sim / wall_s if wall_s > 0 else float("nan")
        line = (f"\r{self.label} [{'#' * n}{'.' * (BAR_WIDTH - n)}] {t_sim:6.1f}/{self.duration:.1f} s sim"
                f"  {rtf:5.1f}x real time")
        self.stream.write(line.ljust(self._last_len))
        self._last_len = len(line)
        self.stream.flush()

    def close(self, t_sim: float, wall_s: float) -> None:
        if self.enabled:
            self(t_sim, wall_s)
            self.stream.write("\n")
            self.stream.flush()
