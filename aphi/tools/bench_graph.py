"""``aphi bench --graph``: what the node graph costs per simulated second.

    aphi bench --graph [--json FILE] [--scenario NAME] [--duration S] [--record]
                       [--mode lockstep|realtime] [--compose] [--out DIR] [-p NAME:=VALUE ...]

Runs ``NAME`` (default hybrid_push_low) through the launcher and prints, per node, the CPU
seconds spent per simulated second, the message deliveries per control period and the whole
graph's real-time factor (simulated time / wall time from the first /clock).

How it is measured.  CPU: each process's user + system time (Linux /proc) when the bench first
sees /clock, subtracted from the node's own ``time.process_time()`` at its exit (the nodes write
it with :data:`aphi_ros.node.STATS_ENV` set) or, for the recorder, the launcher's sample at
the end of the run; start-up (imports, parameters, solver build) is left out.  A node's CPU runs to
its exit, past the end the launcher's /clock watch saw, while the stop reaches it: it is divided
by the simulated time the simulator stepped (its count of periods x T_s); the recorder's, sampled
at the watch's end, by the watch's simulated time.  Deliveries: every subscription callback of
every node is counted by topic (the time source's /clock too) while
:data:`~aphi_ros.node.STATS_ENV` is set, divided by the periods the simulator stepped; the
recorder's are not counted.  With ``--mode realtime`` the table gives the simulator's deadline
misses (periods whose rotor speeds were not all there at the tick), held steps, catch-up periods
and whether the supervisor retracted, instead of the real-time factor.

JSON: ``{scenario, duration_s, record, realtime_factor, cpu_s_per_sim_s: {node: value, ...,
total}, deliveries_per_period: {node: value, ..., total}}`` (+ ``polled_per_period``: the
messages taken from polled readers (:mod:`aphi_ros.polled`, no executor delivery), ``mode``, ``compose``,
``sim_time_s`` (the end the launcher's /clock watch saw), ``periods_stepped`` (the simulator's count, the
base of every per-second and per-period rate: the nodes run on past the watch's end until the stop
reaches them), ``nodes_total``: the total without the recorder, ``launcher_cpu_s_per_sim_s``: this
process (the launcher's /clock watch, its supervision and the stopping), ``startup_cpu_s``: {process:
CPU-s before the first /clock (imports, parameters, solver build, discovery), ..., total}, and with ``--mode realtime``
``periods`` (all, the warm-up's included), ``deadline_misses``, ``deadline_miss_fraction``, ``holds``,
``catch_ups``, ``retract``, and the simulator's per-period accounting (aphi_ros/deadlines.py):
``tick_lateness_ms`` and ``round_trip_ms`` ({p50, p99, max, n}: the wall tick's lateness, and the
time from a period's /clock to the last rotor speed of the next period), ``round_trips_over_period``,
``miss_times_s`` (the simulated times of the first 200 misses), ``warmup_periods`` and
``warmup_wall_s`` (the real-time start, aphi_ros/rt_start.py), ``scheduler`` (the simulator
process's, aphi_ros/rt_setup.py) and ``late_commands`` (the rotorcraft's: nmpc commands of t_k that
came after its /clock of t_k + T_s, i.e. the whole chain did not make its period)).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_SCENARIO = "hybrid_push_low"


class FirstClockCpu:
    """The CPU seconds of every child process, and of this one, at the graph's first /clock.

    Called by the launcher's clock watch (``run_graph(on_first_clock=...)``), a reader of /clock
    since before the first process started, so that a run of any length is sampled: a reader of
    its own, started with the children, could still be in discovery when a short run ended.
    """

    def __init__(self) -> None:
        self.cpu_at_start: dict[str, float | None] | None = None
        self.wall_at_start: float | None = None
        self.own_cpu_at_start: float | None = None
        """This process's CPU seconds (the launcher's, the benchmark's) at the first /clock."""

    def __call__(self, children) -> None:
        self.cpu_at_start = {c.name: c.cpu_seconds() for c in children}
        self.wall_at_start = time.monotonic()
        self.own_cpu_at_start = time.process_time()


def read_node_stats(stats_dir: Path) -> dict[str, dict]:
    """{node: the DIR/NAME.json its process wrote at exit}."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(stats_dir.glob("*.json"))}


def cpu_per_node(summary: dict, stats: dict[str, dict], cpu_at_start: dict) -> dict[str, float]:
    """{process: CPU seconds from the first /clock to its end} (see the module doc)."""
    out = {}
    for name, start in cpu_at_start.items():
        end = stats[name]["cpu_s"] if name in stats else summary["cpu_s"].get(name)
        if start is None or end is None:
            raise RuntimeError(f"aphi bench --graph: no CPU time of '{name}' (start {start}, end {end})")
        out[name] = end - start
    return out


def realtime_report(stats: dict[str, dict]) -> dict:
    """Deadline misses, holds, catch-ups and the supervisor's retract of a real-time run."""
    sim = stats.get("simulator", {}).get("counters", {})
    nmpc = stats.get("nmpc", {})
    periods = int(sim.get("periods", 0))
    misses = int(sim.get("deadline_misses", 0))
    holds = {"simulator_held_steps": int(sim.get("held_steps", 0)),
             "rotorcraft_held_commands": int(stats.get("rotorcraft", {}).get("counters", {}).get("held_commands", 0)),
             "supervisor_held_commands": int(nmpc.get("counters", {}).get("held_commands", 0))}
    rt = stats.get("simulator", {}).get("realtime", {})
    return {"periods": periods, "deadline_misses": misses,
            "deadline_miss_fraction": misses / periods if periods else None, "holds": holds,
            "catch_ups": int(sim.get("catch_up_periods", 0)),
            "retract": {"entries": int(nmpc.get("counters", {}).get("safe_mode_entries", 0)),
                        "t_s": nmpc.get("t_safe_entry_s"), "reason": nmpc.get("safe_reason")},
            "tick_lateness_ms": rt.get("tick_lateness_ms"), "round_trip_ms": rt.get("round_trip_ms"),
            "round_trips_over_period": rt.get("round_trips_over_period"),
            "miss_times_s": rt.get("miss_times_s"), "warmup_periods": rt.get("warmup_periods"),
            "warmup_wall_s": rt.get("warmup_wall_s"), "scheduler": rt.get("scheduler"),
            "late_commands": int(stats.get("rotorcraft", {}).get("counters", {}).get("late_commands", 0))}


def bench_graph(scenario: str = DEFAULT_SCENARIO, duration: float | None = None, record: bool = False,
                mode: str = "lockstep", compose: bool = False, out: str | Path | None = None,
                echo: bool = False) -> dict:
    """One measured graph run; returns the JSON document of the module doc."""
    from aphi.scenario import load_scenario
    from aphi.tools.launcher import run_graph
    from aphi_control.core.nmpc_config import load_nmpc
    from aphi_ros.node import STATS_ENV

    sc = load_scenario(scenario)
    T_s = sc.apply_overrides(load_nmpc(controller=sc.controller)).T_s
    temporary = out is None  # a folder of our own: removed after a completed run, kept for a failed one's logs
    out = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="aphi_bench_graph_"))
    stats_dir = out / "node_stats"
    for stale in stats_dir.glob("*.json"):
        stale.unlink()
    sampler = FirstClockCpu()
    previous = os.environ.get(STATS_ENV)
    os.environ[STATS_ENV] = str(stats_dir)
    try:
        kwargs = {"compose": True} if compose else {}
        summary = run_graph(sc.source, out, mode=mode, record=record, duration=duration, echo=echo,
                            on_first_clock=sampler, **kwargs)
        summary["launcher_cpu_s"] = time.process_time() - (sampler.own_cpu_at_start or 0.0)
    finally:
        if previous is None:
            os.environ.pop(STATS_ENV, None)
        else:
            os.environ[STATS_ENV] = previous
    if summary["status"] != "completed" or sampler.cpu_at_start is None:
        raise RuntimeError(f"aphi bench --graph: the run {summary['status']}: {summary['message']} "
                           f"(logs in {summary['log_dir']})")
    doc = _document(sc.name, summary, read_node_stats(stats_dir), sampler.cpu_at_start, T_s,
                    record=record, mode=mode, compose=compose)
    if temporary:
        shutil.rmtree(out, ignore_errors=True)
    return doc


def _document(name: str, summary: dict, stats: dict, cpu_at_start: dict, T_s: float, *,
              record: bool, mode: str, compose: bool) -> dict:
    sim_s = float(summary["sim_time_s"])
    stepped = stats.get("simulator", {}).get("counters", {}).get("periods")
    # the rates' base: the periods the simulator stepped (the nodes' CPU and deliveries run to their
    # exit, past the end the launcher's watch saw while the stop reached them); the watch's if unknown
    periods = int(stepped) if stepped else sim_s / T_s
    base_s = periods * T_s
    cpu = cpu_per_node(summary, stats, cpu_at_start)
    cpu_rate = {n: v / (base_s if n in stats else sim_s) for n, v in cpu.items()}
    deliveries = {n: s["deliveries"] / periods for n, s in stats.items() if "deliveries" in s}
    polled = {n: s.get("polled", 0) / periods for n, s in stats.items() if "deliveries" in s}
    doc = {"scenario": name, "duration_s": sim_s, "record": record,
           "realtime_factor": summary["real_time_factor"],
           "cpu_s_per_sim_s": {**cpu_rate, "total": math.fsum(cpu_rate.values())},
           "deliveries_per_period": {**deliveries, "total": math.fsum(deliveries.values())},
           "polled_per_period": {**polled, "total": math.fsum(polled.values())},
           "mode": mode, "compose": compose, "sim_time_s": sim_s, "periods_stepped": stepped,
           "nodes_total": math.fsum(v for n, v in cpu_rate.items() if n != "recorder"),
           "launcher_cpu_s_per_sim_s": summary["launcher_cpu_s"] / base_s,
           "startup_cpu_s": {**cpu_at_start, "total": math.fsum(cpu_at_start.values())}}
    if mode == "realtime":
        doc.update(realtime_report(stats))
    return doc


def table(doc: dict) -> str:
    """The report printed by ``aphi bench --graph``."""
    cpu, dl, pl = doc["cpu_s_per_sim_s"], doc["deliveries_per_period"], doc.get("polled_per_period", {})
    lines = [f"{'node':<12} {'CPU-s/sim-s':>12} {'deliveries/period':>18} {'polled/period':>14}", "-" * 59]
    names = [n for n in cpu if n != "total"] + [n for n in dl if n not in cpu]
    for name in names + ["total"]:
        c, d, q = cpu.get(name), dl.get(name), pl.get(name)
        lines.append(f"{name:<12} {'-' if c is None else format(c, '.3f'):>12} "
                     f"{'-' if d is None else format(d, '.2f'):>18} {'-' if q is None else format(q, '.2f'):>14}")
    lines.append(f"nodes without the recorder: {doc['nodes_total']:.3f} CPU-s per simulated second; the launcher "
                 f"(not in the total, its /clock watch and the stopping): {doc['launcher_cpu_s_per_sim_s']:.3f}")
    if "startup_cpu_s" in doc:
        start = doc["startup_cpu_s"]
        lines.append(f"start-up (CPU-s of each process before the first /clock, not in the rates): {start['total']:.2f}: "
                     + ", ".join(f"{n} {v:.2f}" for n, v in start.items() if n != "total"))
    head = (f"{doc['scenario']}, {doc['sim_time_s']:.2f} s simulated, mode {doc['mode']}, "
            f"record {doc['record']}, compose {doc['compose']}")
    if doc["mode"] == "realtime":
        r = doc["retract"]
        lines.append(f"deadline misses: {doc['deadline_misses']} of {doc['periods']} periods "
                     f"({100 * (doc['deadline_miss_fraction'] or 0):.2f} %), catch-ups {doc['catch_ups']}, holds "
                     + ", ".join(f"{k} {v}" for k, v in doc["holds"].items())
                     + f"; supervisor retract: {r['entries']} (t = {r['t_s']}, {r['reason']})")
        lines += _realtime_lines(doc)
    else:
        lines.append(f"real-time factor: {doc['realtime_factor']:.2f}")
    return "\n".join([head] + lines)


def _realtime_lines(doc: dict) -> list[str]:
    """The warm-up, the scheduler and the per-period distributions of a real-time run."""
    def dist(d) -> str:
        if not d or not d.get("n"):
            return "none"
        return f"p50 {d['p50']:.2f}, p99 {d['p99']:.2f}, max {d['max']:.2f} ms ({d['n']} periods)"

    sched = doc.get("scheduler") or {}
    sched_text = (f"{sched['scheduler']}" + (f" {sched['priority']}" if sched.get("priority") else "")
                  if sched else "default (realtime.* not set)")
    lines = [f"start: {doc.get('warmup_periods')} warm-up periods in "
             + ("-" if doc.get("warmup_wall_s") is None else f"{doc['warmup_wall_s']:.2f} s")
             + f" before the wall clock anchored; the simulator's scheduler: {sched_text}",
             f"tick lateness: {dist(doc.get('tick_lateness_ms'))}",
             f"round trip simulator -> rotorcraft -> simulator: {dist(doc.get('round_trip_ms'))}; "
             f"longer than a period: {doc.get('round_trips_over_period')}",
             f"chain simulator -> pom -> nmpc -> rotorcraft: {doc.get('late_commands')} commands came after the "
             f"next period's /clock (the rotorcraft held the previous one)"]
    misses = doc.get("miss_times_s") or []
    if misses:
        lines.append(f"first misses at t = {', '.join(f'{t:.3f}' for t in misses[:10])}"
                     + (" ... s" if len(misses) > 10 else " s"))
    return lines


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="aphi bench --graph", description=__doc__.splitlines()[0])
    ap.add_argument("--graph", action="store_true", help="(this benchmark)")
    ap.add_argument("--json", metavar="FILE", help="write the result document to FILE")
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help=f"scenario name (default {DEFAULT_SCENARIO})")
    ap.add_argument("--duration", type=float, default=None, metavar="S",
                    help="simulated seconds (default: the scenario's duration)")
    ap.add_argument("--record", action="store_true", help="run the recorder too (DIR/run.mcap: give --out to keep it)")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument("--compose", action="store_true", help="all nodes in one process (aphi launch --compose)")
    ap.add_argument("--out", default=None,
                    help="the run's directory, kept (default: a new temporary one, removed after a completed run, "
                         "kept with its logs after a failed one)")
    ap.add_argument("--echo", action="store_true", help="show the nodes' log lines")
    from aphi import overrides

    overrides.add_argument(ap)  # -p NAME:=VALUE: e.g. -p realtime.priority:=0 for the A/B of a setting
    return ap


def main(argv: list[str] | None = None) -> int:
    from aphi_base.errors import AphiError

    args = build_parser().parse_args(argv)
    if args.duration is not None and not args.duration > 0:
        print(f"aphi bench --graph: --duration must be > 0 s, got {args.duration}", file=sys.stderr)
        return 2
    try:
        from aphi import overrides

        overrides.from_args(args.param, [args.scenario])  # run_graph passes them to every node
        doc = bench_graph(args.scenario, args.duration, args.record, args.mode, args.compose, args.out, args.echo)
    except (RuntimeError, ValueError, AphiError) as exc:
        print(str(exc), file=sys.stderr)
        return 1
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=2) + "\n")
        print(f"aphi bench: wrote {args.json}", file=sys.stderr)
    print(table(doc))
    return 0
