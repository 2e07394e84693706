"""The tqdm progress lines: a run's simulated time and real-time factor, a campaign's runs."""
from __future__ import annotations

import io

from aphi.experiments.progress import CampaignProgress, ProgressBar


def test_run_bar_shows_sim_time_duration_and_real_time_factor():
    out = io.StringIO()
    bar = ProgressBar("hybrid_push_low", 28.0, stream=out)
    bar(7.0, 14.0)
    bar.close(28.0, 40.0)
    text = out.getvalue()
    assert "hybrid_push_low" in text and "7.0/28.0 s sim" in text and "0.50x real time" in text
    assert text.rstrip().endswith("0.70x real time") and "28.0/28.0 s sim" in text


def test_disabled_bars_write_nothing():
    out = io.StringIO()
    bar = ProgressBar("x", 1.0, stream=out, enabled=False)
    bar(0.5, 1.0)
    bar.close(1.0, 1.0)
    c = CampaignProgress(3, stream=out, enabled=False)
    c.done("a 1.0x")
    c.close()
    assert out.getvalue() == ""


def test_campaign_bar_counts_runs_and_names_the_last():
    out = io.StringIO()
    c = CampaignProgress(2, stream=out)
    c.done("hybrid_push_low 1.8x")
    c.done("cascaded_push_low FAILED")
    c.close()
    text = out.getvalue()
    assert "1/2 runs" in text and "2/2 runs" in text and "cascaded_push_low FAILED" in text
