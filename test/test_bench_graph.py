"""``aphi bench --graph`` and ``aphi launch --compose`` on one short lockstep run each (issue 16).

- the benchmark's JSON document has the keys of the issue, one CPU figure per process and one
  delivery figure per node, totals that are the sums, and the counts the lockstep protocol
  implies (every node takes /clock once per period: one delivery of it per node and period, or
  one message taken from its polled reader for a node with CLOCK_POLLED, none missing, none
  twice; the rotorcraft takes the IMU samples from its polled reader, none by the executor);
- the composed graph (every node in one process on one executor) runs the same scenario with the
  same seed to the same simulated states as one process per node: the simulator's lossless
  truth logs agree bit for bit over every period both simulated (lockstep is deterministic).
No timing is asserted: the speeds are the benchmark's output, not a test.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aphi.cli import main as aphi_main
from aphi.tools.launcher import run_graph
from aphi.tools.compose import node_class
from aphi_msgs_doc.contract import NODES, TOPICS, relative_name
from aphi_sim.core.truth_log import TRUTH_LOG_FILE, load_truth_log

SCENARIO = "hybrid_push_low"
DURATION_S = 0.6
T_S = 0.004
KEYS = {"scenario", "duration_s", "record", "realtime_factor", "cpu_s_per_sim_s", "deliveries_per_period"}


def test_bench_graph_json_and_compose_reach_the_same_states(tmp_path):
    out = tmp_path / "bench.json"
    assert aphi_main(["bench", "--graph", "--scenario", SCENARIO, "--duration", str(DURATION_S), "--json", str(out),
                       "--out", str(tmp_path / "processes")]) == 0
    doc = json.loads(out.read_text())
    assert KEYS <= set(doc)
    assert doc["scenario"] == SCENARIO and doc["record"] is False and doc["compose"] is False
    assert doc["duration_s"] >= DURATION_S and doc["realtime_factor"] > 0
    cpu, dl = doc["cpu_s_per_sim_s"], doc["deliveries_per_period"]
    assert set(cpu) == set(NODES) | {"total"} and set(dl) == set(NODES) | {"total"}
    assert all(cpu[n] > 0 for n in NODES) and cpu["total"] == math.fsum(cpu[n] for n in NODES)
    assert dl["total"] == math.fsum(dl[n] for n in NODES)  # exactly rounded: any order
    # the periods the simulator stepped (its own count): the launcher's /clock watch stops at the
    # end it saw, while the graph runs on until the nodes take the stop (more periods on a fast run)
    periods = json.loads((tmp_path / "processes" / "node_stats" / "simulator.json").read_text())["counters"]["periods"]
    assert periods >= round(doc["sim_time_s"] / T_S) and doc["periods_stepped"] == periods  # the rates' base
    assert math.isclose(dl["simulator"], json.loads((tmp_path / "processes" / "node_stats" / "simulator.json")
                                                    .read_text())["deliveries"] / periods)
    for name in NODES:
        stats = json.loads((tmp_path / "processes" / "node_stats" / f"{name}.json").read_text())
        clock = stats["deliveries_by_topic"].get(TOPICS.clock, 0)
        polled = stats["polled_by_topic"].get(TOPICS.clock, 0)
        if name == "simulator":
            assert clock == 0 and polled == 0  # the clock's owner does not take it
        else:  # once per period (the node may have seen the first period or two of the stop)
            assert (clock if not node_class(name).CLOCK_POLLED else polled) == clock + polled
            assert periods - 1 <= clock + polled <= periods + 2, (name, clock, polled, periods)
    rotorcraft = json.loads((tmp_path / "processes" / "node_stats" / "rotorcraft.json").read_text())
    imu = relative_name(TOPICS.imu)
    assert imu not in rotorcraft["deliveries_by_topic"]
    assert 4 * periods - 8 <= rotorcraft["polled_by_topic"][imu] <= 4 * periods + 8  # 1 kHz
    assert dl["rotorcraft"] < 2.5 and doc["polled_per_period"]["rotorcraft"] > 3.9

    composed = run_graph(SCENARIO, tmp_path / "composed", seed=None, record=False, duration=DURATION_S,
                         echo=False, compose=True)
    assert composed["status"] == "completed", composed["message"]
    assert set(composed["exit_codes"]) == {"composed"}
    a = load_truth_log(tmp_path / "processes" / TRUTH_LOG_FILE)
    b = load_truth_log(tmp_path / "composed" / TRUTH_LOG_FILE)
    k = min(len(a["t_ns"]), len(b["t_ns"]))
    assert k >= round(DURATION_S / T_S)
    for key in a:
        assert np.array_equal(a[key][:k], b[key][:k], equal_nan=True), key


def test_bench_graph_removes_its_own_folder_after_a_completed_run_and_keeps_a_failed_ones(tmp_path, monkeypatch):
    """Without --out the run's temporary folder goes once the document is built; a failed run's
    stays (the error names its logs); a folder given with --out is never removed."""
    import aphi.tools.launcher as launcher
    from aphi.tools import bench_graph as bg

    class Sampler:
        cpu_at_start, own_cpu_at_start = {}, 0.0

        def __call__(self, children):
            pass

    made = []
    status = {"status": "completed"}

    def mkdtemp(prefix):
        made.append(tmp_path / f"{prefix}{len(made)}")
        made[-1].mkdir()
        return str(made[-1])

    def run_graph(source, out, **kwargs):
        (Path(out) / "log").mkdir(parents=True)
        return {**status, "message": "the simulator exited 1", "log_dir": str(Path(out) / "log")}

    monkeypatch.setattr(bg, "FirstClockCpu", Sampler)
    monkeypatch.setattr(bg, "_document", lambda *a, **k: {"scenario": SCENARIO})
    monkeypatch.setattr(bg.tempfile, "mkdtemp", mkdtemp)
    monkeypatch.setattr(launcher, "run_graph", run_graph)
    assert bg.bench_graph(SCENARIO, duration=DURATION_S) == {"scenario": SCENARIO}
    assert not made[0].exists()
    kept = tmp_path / "given"
    bg.bench_graph(SCENARIO, duration=DURATION_S, out=kept)
    assert (kept / "log").is_dir()
    status["status"] = "failed"
    with pytest.raises(RuntimeError, match="logs in .*aphi_bench_graph_1"):
        bg.bench_graph(SCENARIO, duration=DURATION_S)
    assert (made[1] / "log").is_dir()
