"""``aphi run SCENARIO --video`` on a short scenario: the mp4 read back has one frame per 1/25 s
of the run and lasts as long as the run; DIR/video.json reports the render time per frame."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from conftest import short_push_yaml

WAIT_S = 900.0  # bound on a loaded machine's software rendering (not a timing assert)
DURATION_S = 1.0


def test_video_frames_and_duration_match_the_run(tmp_path):
    import imageio_ffmpeg

    scenario = tmp_path / "hybrid_push_video.yaml"
    scenario.write_text(short_push_yaml("hybrid_push_video", description="1 s hybrid approach to the low wall (video test)",
                                        duration=DURATION_S, touch_times=(0.0, 1.0), push_from_s=0.5, start_y=2.45))
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "aphi.cli", "run", str(scenario), "--video", "--out", str(out),
                          "--no-progress"], capture_output=True, text=True, timeout=WAIT_S,
                         env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    assert res.returncode == 0, res.stderr[-3000:]
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out / "run.mp4"))
    assert frames == round(DURATION_S * 25) and abs(secs - DURATION_S) < 1e-6, (frames, secs)
    stats = json.loads((out / "video.json").read_text())
    assert stats["frames"] == frames and stats["fps"] == 25 and stats["render_ms_per_frame"] > 0
    assert "render per frame" in res.stderr
    reader = imageio_ffmpeg.read_frames(str(out / "run.mp4"))
    meta = reader.__next__()
    w, h = meta["size"]
    last = None
    for raw in reader:
        last = np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)
    assert last is not None and last.std() > 10  # a rendered scene, not a blank frame
    assert last[:20].mean() < last[40:].mean()  # the dark text band on top


def test_video_is_for_inprocess_runs():
    res = subprocess.run([sys.executable, "-m", "aphi.cli", "run", "hybrid_push_low", "--graph", "--video"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--video renders an in-process run" in res.stderr
