"""Two graphs in one ROS domain under namespaces robot1 and robot2, at the same time, to the end of
a short scenario: each one's metrics equal a single run's in the root namespace (same seed), and
each recording holds its own graph's topics only, with every message of its own."""
from __future__ import annotations

import json
import subprocess
import sys

from aphi.tools import ros_env
from conftest import short_push_yaml
from aphi_msgs_doc.contract import CONTRACT, TOPICS, in_namespace

WAIT_S = 900.0  # bound on the three runs on a loaded 2-core machine (not a timing assert)
_CLAIMS: list = []
SCENARIO_YAML = short_push_yaml(
    "hybrid_push_ns", description="short hybrid -4 N push from 0.1 m in front of the low wall (namespaces)",
    duration=3.0, touch_times=(0.0, 3.0), push_from_s=1.5, extra="    sim:\n      start_delay: 3.0\n")
# sim.start_delay: the start gate sees every endpoint in the graph API before each DDS writer has
# matched the recorder's reader; with two graphs (some 20 participants) in one domain that took
# longer than the default 0.5 s once on a loaded machine, and the recording missed the first
# 20 periods of one topic (the nodes heal such a loss by re-sending, the recorder cannot).
TIMING = {"wall_time_s", "realtime_factor", "real_time_factor", "solve_time_ms", "deadline_misses",
          "figures", "wall_time", "cpu_s", "mcap", "launch_wall_time_s", "clock_wall_time_s",
          "domain_id", "namespace", "messages", "steps", "exit_codes"}
"""Keys whose values depend on the machine's load, the output paths or the domain, not on the run.
``messages`` (recorded messages per topic) and ``counters.steps`` (solver records recorded): the
launcher stops the graph once /clock reaches the end, so whether the last period's messages and
the nmpc's final step record reach the recording is a race of the stop (seen: 750 or 751 periods,
726 or 751 step records), in any namespace; ``exit_codes``: a node that took longer than the
stop's grace period on a loaded machine ends with -15.  Every metric of the run itself is compared."""


def _domain() -> int:
    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    return claim.domain_id


def _run(scenario, out, domain: int, namespace: str = "") -> subprocess.Popen:
    cmd = [sys.executable, "-m", "aphi.cli", "run", str(scenario), "--graph", "--no-progress",
           "--out", str(out), "--seed", "0", "--domain-id", str(domain)]
    if namespace:
        cmd += ["--namespace", namespace]
    return subprocess.Popen(cmd, env=ros_env.ros_env(domain), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _comparable(value, path=""):
    """The metrics without the load- and path-dependent keys (TIMING, t_solve*, t_lin*, t_qp*)."""
    if isinstance(value, dict):
        return {k: _comparable(v, f"{path}.{k}") for k, v in value.items()
                if k not in TIMING and not k.startswith(("t_solve", "t_lin", "t_qp"))}
    if isinstance(value, list):
        return [_comparable(v, path) for v in value]
    return value


def _topic_counts(mcap_path) -> dict[str, int]:
    from mcap.reader import make_reader

    with open(mcap_path, "rb") as f:
        s = make_reader(f).get_summary()
    return {c.topic: s.statistics.channel_message_counts.get(c.id, 0) for c in s.channels.values()}


def test_two_namespaced_graphs_share_a_domain_and_match_a_single_run(tmp_path):
    scenario = tmp_path / "hybrid_push_ns.yaml"
    scenario.write_text(SCENARIO_YAML)
    shared, alone = _domain(), _domain()
    procs = {"robot1": _run(scenario, tmp_path / "robot1", shared, "robot1"),
             "robot2": _run(scenario, tmp_path / "robot2", shared, "robot2"),
             "": _run(scenario, tmp_path / "single", alone)}
    outputs = {ns: p.communicate(timeout=WAIT_S)[0] for ns, p in procs.items()}
    for ns, p in procs.items():
        assert p.returncode == 0, f"{ns or 'root'}:\n{outputs[ns][-3000:]}"
    metrics = {ns: json.loads((tmp_path / (ns or "single") / "metrics.json").read_text())
               for ns in procs}
    reference = _comparable(metrics[""])
    assert reference  # the single run's metrics, without timing keys
    for ns in ("robot1", "robot2"):
        assert _comparable(metrics[ns]) == reference, ns

    expected = CONTRACT.expected({"nmpc.controller": "hybrid"})
    for ns, other in (("robot1", "robot2"), ("robot2", "robot1")):
        counts = _topic_counts(tmp_path / ns / "run.mcap")
        mine = {in_namespace(t, ns) for t in expected}
        assert mine <= set(counts), sorted(mine - set(counts))
        assert not any(t.startswith(f"/{other}/") for t in counts), ns
        assert set(counts) - mine <= set(CONTRACT.visualization), sorted(set(counts) - mine)
        # the periods of this graph's clock, each period once or re-sent (the lockstep heal)
        assert _all_periods(_clock_periods(tmp_path / ns / "run.mcap", in_namespace(TOPICS.clock, ns))), ns
    assert _all_periods(_clock_periods(tmp_path / "single" / "run.mcap", TOPICS.clock))


PERIODS = set(range(round(3.0 / 0.004) + 1))


def _all_periods(got: set[int]) -> bool:
    """Every period of the run, and at most the one after the end: the launcher stops the graph once
    /clock reaches the end, so the next period's clock may be out before the stop (seen)."""
    return PERIODS <= got <= PERIODS | {max(PERIODS) + 1}


def _clock_periods(mcap_path, topic: str) -> set[int]:
    """The distinct periods k (t = k * 4 ms) of the recorded clock messages."""
    from mcap.reader import make_reader

    from aphi.tools.stamps import header_stamp_ns

    with open(mcap_path, "rb") as f:
        stamps = [header_stamp_ns(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]
    assert all(t % 4_000_000 == 0 for t in stamps)
    return {t // 4_000_000 for t in stamps}
