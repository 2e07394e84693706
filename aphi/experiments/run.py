"""``aphi run SCENARIO [--graph | --inprocess] [--out DIR] [--seed S] [--truth]``.

Runs one scenario and writes ``DIR/metrics.json``, ``DIR/figures/*.png`` and ``DIR/series.npz``
(the time series behind the figures); default DIR is ``out/<scenario>``.  In-process (the
default) the controller runs against the MuJoCo core through the simulated sensors, the pom
estimator and the F/T bridge filter (``--truth``: ground-truth feedback instead).  ``--graph``
runs the node graph (``aphi.tools.launcher.run_graph``, lockstep), which also writes
DIR/run.mcap, DIR/launch.json, DIR/graph_run.json and DIR/log/; the metrics and figures then come
from the recording (:mod:`aphi.experiments.graph_log`), and the exit status is 1 with the
launcher's message if a node died or the clock stalled.  A progress bar on stderr shows the
simulated time and the real-time factor.

``--fault NAME@T[:DURATION]`` (repeatable): in-process through the fault wrappers
(:func:`aphi.experiments.faults.run_with_faults`); with ``--graph`` the launcher routes
each fault to the node that injects it (sensor faults: ``sim.faults``, rotor_loss:
``rotorcraft.faults``, qp_fail / command_stall: ``nmpc_node.faults``) and kills ``--kill-node``
(default maneuver) for node_kill, a planned kill after which the run goes on to its end
(aphi/tools/launcher.py).  The rows of ``aphi faults`` for the run's faults are then in
``metrics.json`` (``faults``) and DIR/faults.json, not judged (``detected`` null: there is no run
without fault to judge against; ``aphi faults`` judges).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path


from aphi_base.errors import AphiError, ConfigError
from aphi_msgs_doc.contract import TOPICS, in_namespace, normalize_namespace
from aphi.tools.live_view import DEFAULT_PORT as FOXGLOVE_PORT
from aphi.experiments.loop import build_closed_loop
from aphi.experiments.progress import ProgressBar
from aphi.experiments.results import write_json, write_outputs
from aphi import overrides
from aphi.scenario import Scenario, load_scenario

def run_inprocess(scenario: Scenario, out_dir: str | Path, seed: int | None = None, truth: bool = False,
                  progress: bool = True, figures: bool = True, video: bool = False) -> dict:
    """Run ``scenario`` in-process; write metrics.json, series.npz and figures; return the metrics.

    ``video``: also render the run to DIR/run.mp4 (aphi/experiments/video.py; DIR/video.json)."""
    from aphi.experiments.metrics import compute_metrics

    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loop, robot, nmpc = build_closed_loop(scenario, seed, truth)
    recorder = None
    if video:
        from aphi.experiments.video import VIDEO_FILE, VideoObserver

        recorder = VideoObserver(out / VIDEO_FILE, nmpc.T_s)
        loop.observers.append(recorder)
    bar = ProgressBar(scenario.name, scenario.duration_s, enabled=progress)
    try:
        log = loop.run(scenario.duration_s, progress=bar)
    finally:
        if recorder is not None:
            stats = recorder.close()
            per_frame = stats["render_ms_per_frame"]
            print(f"aphi run: video {stats['file']}: {stats['frames']} frames, {stats['duration_s']:.2f} s"
                  + (f", {per_frame:.1f} ms render per frame" if per_frame is not None else ""),
                  file=sys.stderr)
    bar.close(len(log.t) * nmpc.T_s, log.wall_time_s)
    metrics = compute_metrics(log, scenario, nmpc=nmpc, robot=robot, mode="inprocess",
                              feedback="truth" if truth else "estimated", seed=seed)
    write_outputs(metrics, log, out, scenario, robot, nmpc, figures)
    return metrics


class GraphRunError(AphiError):
    """The node graph did not complete (the launcher's message), or its recording is unusable."""

    def __init__(self, message: str, summary: dict | None = None) -> None:
        super().__init__(message)
        self.summary = summary


def run_graph_mode(scenario: Scenario, out_dir: str | Path, seed: int | None = None, *, progress: bool = True,
                   figures: bool = True, mode: str = "lockstep", echo: bool = False,
                   extra_params: dict | None = None, stall_timeout: float = 60.0, faults=(),
                   kill_node: str | None = None, namespace: str = "",
                   domain_id: int | None = None, foxglove_port: int | None = None) -> tuple[dict, dict]:
    """Run ``scenario`` through the node graph; write DIR/metrics.json, DIR/figures/, DIR/series.npz.

    run_graph (DIR/run.mcap, DIR/launch.json, DIR/log/) -> graph_log.read_mcap -> compute_metrics
    (mode "graph") -> the in-process figures.  Returns (launch summary, metrics); raises
    :class:`GraphRunError` with the launcher's message (e.g. ``node 'pom' exited with code -9``)
    if the graph did not complete.  ``echo``: pass the nodes' log lines through (they are always
    in DIR/log/NAME.log).  ``faults`` / ``kill_node``: see the module doc; their rows are
    ``metrics["faults"]`` and DIR/faults.json.  ``namespace``: the graph's (see ``aphi launch
    --namespace``); ``domain_id``: the ROS domain (default: a free one is claimed).  The progress
    line follows the graph's /clock; see :class:`_GraphProgress`.
    """
    from aphi_control.core.nmpc_config import load_nmpc
    from aphi_base.params import load_robot
    from aphi.experiments.graph_log import GraphLogError, graph_metrics, read_mcap
    from aphi.tools.launcher import DEFAULT_KILL_NODE, run_graph

    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("metrics.json", "series.npz", "faults.json"):
        (out / stale).unlink(missing_ok=True)
    bar = _GraphProgress(scenario, out, enabled=progress)
    summary = None
    try:
        summary = run_graph(scenario.source, out, seed, mode=mode, echo=echo, extra_params=extra_params,
                            stall_timeout=stall_timeout, on_started=bar.start, faults=faults,
                            kill_node=kill_node or DEFAULT_KILL_NODE, namespace=namespace,
                            domain_id=domain_id, foxglove_port=foxglove_port)
    finally:
        bar.stop(summary)
    write_json(summary, out / "graph_run.json")
    if summary.get("status") != "completed":
        raise GraphRunError(f"the node graph run {summary.get('status')}: {summary.get('message')} "
                            f"(node logs in {summary.get('log_dir')})", summary)
    if not summary.get("mcap"):
        raise GraphRunError(f"the node graph completed but wrote no recording in {out}", summary)
    robot = load_robot()
    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    try:
        rec = read_mcap(summary["mcap"], robot, nmpc.T_s, duration_s=scenario.duration_s,
                        controller=scenario.controller, scenario=scenario)
    except GraphLogError as exc:
        raise GraphRunError(str(exc), summary) from exc
    metrics = graph_metrics(rec, scenario, nmpc=nmpc, robot=robot, seed=seed, launch=summary)
    metrics["mcap"] = summary["mcap"]
    if faults:
        from aphi.experiments.faults import graph_fault_rows

        metrics["faults"] = graph_fault_rows(faults, summary, rec, nmpc.T_s)
        write_json(metrics["faults"], out / "faults.json")
    write_outputs(metrics, rec.log, out, scenario, robot, nmpc, figures)
    return summary, metrics


class _GraphProgress:
    """The progress bar of a graph run: a /clock observer in the graph's domain, in a thread.

    Started by the launcher's ``on_started`` hook (the domain is in DIR/launch.json by then);
    one best-effort /clock subscriber more in the graph (the launcher has one already).  The bar
    shows the simulated time and the real-time factor since the first /clock it saw.
    """

    def __init__(self, scenario: Scenario, out: Path, enabled: bool) -> None:
        self.bar = ProgressBar(f"{scenario.name} (graph)", scenario.duration_s, enabled=enabled)
        self.enabled = enabled
        self.out = out
        self.sim_time = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, children) -> None:  # noqa: ARG002 - the launcher's hook signature
        if not self.enabled:
            return
        try:
            info = json.loads((self.out / "launch.json").read_text())
            domain, namespace = int(info["domain_id"]), str(info.get("namespace", ""))
        except (OSError, ValueError, KeyError):
            return
        self._thread = threading.Thread(target=self._run, args=(domain, namespace), daemon=True)
        self._thread.start()

    def _run(self, domain: int, namespace: str = "") -> None:
        try:
            import rclpy
            from rclpy.context import Context
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import QoSProfile, ReliabilityPolicy
            from rclpy.signals import SignalHandlerOptions
            from rosgraph_msgs.msg import Clock
        except ImportError:
            return
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("aphi_run_progress", context=ctx, enable_rosout=False,
                                 start_parameter_services=False)
        state = {"wall0": None}

        def on_clock(msg) -> None:
            self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec
            if state["wall0"] is None:
                state["wall0"] = time.perf_counter()

        node.create_subscription(Clock, in_namespace(TOPICS.clock, namespace), on_clock,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        last = 0.0
        try:
            while not self._stop.is_set():
                ex.spin_once(timeout_sec=0.1)
                now = time.perf_counter()
                if state["wall0"] is not None and now - last > 1.0:
                    last = now
                    self.bar(self.sim_time, now - state["wall0"])
        finally:
            ex.shutdown()
            node.destroy_node()
            ctx.try_shutdown()

    def stop(self, summary: dict | None = None) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.enabled and summary and summary.get("sim_time_s") and summary.get("clock_wall_time_s"):
            self.bar.close(summary["sim_time_s"], summary["clock_wall_time_s"])
        elif self.enabled and self._thread is not None:
            self.bar.stream.write("\n")


def failure_tail(summary: dict | None, n: int = 12) -> list[str]:
    """The last ``n`` log lines of the node that made a graph run fail (none if unknown)."""
    if not summary or not summary.get("failed_node") or not summary.get("log_dir"):
        return []
    path = Path(summary["log_dir"]) / f"{summary['failed_node']}.log"
    if not path.is_file():
        return []
    lines = path.read_text(errors="replace").splitlines()[-n:]
    if not lines:
        return [f"aphi run: {path} is empty"]
    return [f"aphi run: last lines of {path}:"] + [f"  {ln}" for ln in lines]


def summary_lines(m: dict) -> list[str]:
    """Four lines summarising a metrics object."""
    c, tr, st = m["contact"], m["tracking"], m["solve_time_ms"]

    def f(x, fmt="{:.3f}"):
        return "n/a" if x is None else fmt.format(x)

    cons = m["constraints"]
    return [
        f"{m['scenario']} ({m['mode']}, {m.get('feedback', '?')} feedback): {m['sim_time_s']:.1f} s simulated in "
        f"{m['wall_time_s']:.1f} s ({f(m['realtime_factor'], '{:.1f}')}x real time)",
        f"contact at {f(c['first_contact_s'], '{:.2f}')} s, established at {f(c.get('contact_established_s'), '{:.2f}')} s "
        f"after {f(c.get('touchdown_bounces'), '{}')} bounces ({f(c.get('touchdown_out_of_contact_s'))} s off the wall), "
        f"{f(c['losses'], '{}')} losses since",
        f"mean normal force {f(c['mean_normal_force_N'], '{:.2f}')} N (expected {f(c.get('expected_normal_force_N'), '{:.2f}')} N), "
        f"force RMSE {f(c['force_rmse_N'])} N, ss error {f(c['force_ss_error_N'])} N, overshoot "
        f"{f(c['force_overshoot_N'])} N ({f(c.get('force_overshoot_incl_touchdown_N'))} N incl. touchdown)",
        f"slide final error {f(tr['slide_final_error_m'])} m, attitude max {f(tr['attitude_max_deg'], '{:.2f}')} deg, "
        f"solve {f(st['median'])} ms median / {f(st['max'])} ms max, {m['deadline_misses']} deadline misses, "
        f"{m['solver_failures']} solver failures, before the guard {f(cons.get('thrust_excess_before_guard_max_N'), '{:.2g}')} N / "
        f"{f(cons.get('thrust_rate_excess_before_guard_max_Nps'), '{:.2g}')} N/s beyond the bounds "
        f"({f(cons.get('guard_steps'), '{}')} steps clamped)",
    ]


def parse_args(argv):
    p = argparse.ArgumentParser(prog="aphi run", description="Run one scenario and write metrics and figures.")
    p.add_argument("scenario", help="scenario name (config/scenarios/NAME.yaml) or path to a scenario file")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--graph", action="store_true", help="run through the ROS 2 node graph (writes run.mcap)")
    g.add_argument("--inprocess", action="store_true", help="run in-process (default)")
    p.add_argument("--out", help="output folder (default out/<scenario>)")
    p.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    p.add_argument("--truth", action="store_true", help="feed the controller ground truth instead of pom's estimate")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--echo", action="store_true", help="graph mode: show the nodes' log lines (always in DIR/log/)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME@T[:DURATION]",
                   help="inject a fault (repeatable; see aphi_faults/); node_kill needs --graph")
    p.add_argument("--namespace", default="", metavar="NS",
                   help="graph mode: run the graph under namespace NS (several graphs can share a domain)")
    p.add_argument("--video", action="store_true",
                   help="in-process: render the run to DIR/run.mp4 (MuJoCo offscreen, MUJOCO_GL=egl)")
    p.add_argument("--foxglove", nargs="?", type=int, const=FOXGLOVE_PORT, default=None, metavar="PORT",
                   help=f"graph mode: serve the run live to Foxglove on ws://127.0.0.1:PORT (default {FOXGLOVE_PORT})")
    p.add_argument("--domain-id", type=int, default=None, metavar="N",
                   help="graph mode: the ROS domain (default: a free one)")
    p.add_argument("--kill-node", default=None, metavar="NAME",
                   help="graph mode: the node node_kill kills (default maneuver; not the simulator)")
    overrides.add_argument(p)
    return p.parse_args(argv)


def _print_feasibility(scenario) -> None:
    """The feasibility check of the run (before it starts; metrics.json carries it too)."""
    from aphi_base.params import load_robot
    from aphi_control.core.nmpc_config import load_nmpc
    from aphi import push_limit
    from aphi import feasibility
    from aphi.experiments.metrics import scenario_compliance

    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    report = feasibility.for_scenario(scenario, load_robot(), nmpc, scenario_compliance(scenario, nmpc))
    print(feasibility.text(report), flush=True)
    if push_limit.text(scenario) is not None:
        print(push_limit.text(scenario), flush=True)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        overrides.from_args(args.param, [args.scenario])
        scenario = load_scenario(args.scenario)
        _print_feasibility(scenario)
    except ConfigError as exc:
        print(f"aphi run: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("out") / scenario.name
    seed = scenario.seed if args.seed is None else args.seed
    t0 = time.perf_counter()
    if args.fault and args.truth:
        print("aphi run: --fault runs on the simulated sensors (not with --truth)", file=sys.stderr)
        return 2
    if (args.namespace or args.domain_id is not None or args.foxglove is not None) and not args.graph:
        print("aphi run: --namespace, --domain-id and --foxglove apply to --graph runs", file=sys.stderr)
        return 2
    if args.video and (args.graph or args.fault):
        print("aphi run: --video renders an in-process run (not with --graph or --fault)", file=sys.stderr)
        return 2
    try:
        normalize_namespace(args.namespace)
    except ValueError as exc:
        print(f"aphi run: --namespace: {exc}", file=sys.stderr)
        return 2
    if args.kill_node is not None and not args.graph:
        print("aphi run: --kill-node applies to --graph runs (node_kill kills a node process)", file=sys.stderr)
        return 2
    if args.graph:
        if args.truth:
            print("aphi run: --truth applies to in-process runs only", file=sys.stderr)
            return 2
        try:
            from aphi.tools.launcher import LaunchError
        except ImportError as exc:
            print(f"aphi run: graph mode is not available ({exc}); run in-process with --inprocess", file=sys.stderr)
            return 3
        try:
            from aphi_faults import parse_faults

            parse_faults(args.fault)  # a bad spec is a usage error before anything starts
            summary, metrics = run_graph_mode(scenario, out, seed, progress=not args.no_progress,
                                              echo=args.echo, faults=args.fault, kill_node=args.kill_node,
                                              namespace=args.namespace, domain_id=args.domain_id,
                                              foxglove_port=args.foxglove)
        except GraphRunError as exc:
            print(f"aphi run: {exc}", file=sys.stderr)
            for line in failure_tail(exc.summary):
                print(line, file=sys.stderr)
            return 1
        except (LaunchError, ConfigError) as exc:
            print(f"aphi run: {exc}", file=sys.stderr)
            return 2
        g = metrics.get("graph", {})
        print(f"graph run: {summary.get('message')}; {g.get('lockstep_timeouts')} lockstep timeouts, "
              f"{g.get('held_commands')} held commands, {g.get('unreported_steps')} steps without solver "
              f"diagnostics; mcap: {summary.get('mcap')}")
        for row in metrics.get("faults", []):
            print(f"fault {row['fault']}: detected {row['detected']} ({row.get('reason') or 'judged'}), expected "
                  f"{row.get('expected_detectors')}: {row.get('detector')} after {row['time_to_detect_s']} s, "
                  f"outcome {row['outcome']}, {row['nonfinite_commands']} non-finite commands, "
                  f"collision {row['collision']}")
    elif args.fault:
        from aphi.experiments.faults import run_with_faults

        try:
            metrics = run_with_faults(scenario, args.fault, out, seed, progress=not args.no_progress)
        except ConfigError as exc:
            print(f"aphi run: {exc}", file=sys.stderr)
            return 2
    else:
        metrics = run_inprocess(scenario, out, seed, truth=args.truth, progress=not args.no_progress,
                                video=args.video)
    for line in summary_lines(metrics):
        print(line)
    extra = f" and {out / 'run.mcap'}" if args.graph else ""
    print(f"wrote {out / 'metrics.json'}, {out / 'figures'}/{extra} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
