"""Progress on stderr with tqdm: a run's simulated time against its duration and the real-time
factor, a campaign's finished runs against its total (with the last run and its factor)."""
from __future__ import annotations

import sys

from tqdm import tqdm

RUN_FORMAT = "{desc} {bar} {n:6.1f}/{total:.1f} s sim{postfix}"  # tqdm puts ", " before a postfix
CAMPAIGN_FORMAT = "{desc} {bar} {n}/{total} runs  {elapsed}{postfix}"
BAR_COLUMNS = 100  # the line's width (tqdm fits the bar to it)


class ProgressBar:
    """A run's bar: ``bar(t_sim, wall_s)`` moves it to ``t_sim`` (s) and shows t_sim / wall_s as
    the real-time factor; ``close`` ends the line.  ``enabled`` False: nothing is written."""

    def __init__(self, label: str, duration_s: float, stream=None, enabled: bool = True) -> None:
        self.label = label
        self.duration = duration_s
        self.enabled = enabled
        self._bar = None
        if enabled:
            self._bar = tqdm(total=float(duration_s), desc=label, file=stream or sys.stderr,
                             bar_format=RUN_FORMAT, ncols=BAR_COLUMNS, leave=True,
                             mininterval=0.2, dynamic_ncols=False)

    def __call__(self, t_sim: float, wall_s: float) -> None:
        if self._bar is None:
            return
        rtf = t_sim / wall_s if wall_s > 0 else float("nan")
        self._bar.n = min(max(float(t_sim), 0.0), float(self.duration))
        self._bar.set_postfix_str(f"{rtf:5.2f}x real time", refresh=False)
        self._bar.refresh()

    def close(self, t_sim: float, wall_s: float) -> None:
        if self._bar is not None:
            self(t_sim, wall_s)
            self._bar.close()
            self._bar = None


class CampaignProgress:
    """A campaign's bar: ``done(text)`` counts one finished run and shows ``text`` (its name and
    real-time factor, or FAILED); ``tick()`` refreshes the elapsed time."""

    def __init__(self, total_runs: int, stream=None, enabled: bool = True) -> None:
        self._bar = tqdm(total=int(total_runs), desc="campaign", file=stream or sys.stderr,
                         bar_format=CAMPAIGN_FORMAT, ncols=BAR_COLUMNS, disable=not enabled,
                         dynamic_ncols=False, mininterval=0, miniters=1)

    def done(self, text: str) -> None:
        self._bar.set_postfix_str(text, refresh=False)
        self._bar.update(1)

    def tick(self) -> None:
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()
