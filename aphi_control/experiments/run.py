"""``aphi run SCENARIO [--graph | --inprocess] [--out DIR] [--seed S] [--truth]``.

Runs one scenario and writes ``DIR/metrics.json``, ``DIR/figures/*.png`` and ``DIR/series.npz``
(the time series behind the figures); default DIR is ``out/<scenario>``.  In-process (the
default) the controller runs against the MuJoCo core through the simulated sensors, the pom
estimator and the F/T bridge filter (``--truth``: ground-truth feedback instead).  ``--graph``
runs the node graph (``aphi_control.tools.launcher.run_graph``), which also writes run.mcap.
A progress bar on stderr shows the simulated time and the real-time factor.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from aphi_control.core.errors import AphiError, ConfigError
from aphi_control.experiments.scenario import Scenario, load_scenario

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


def _json_default(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def _clean(x):
    """NaN/inf -> None, recursively (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (float, np.floating)) and not math.isfinite(float(x)):
        return None
    return x


def write_json(obj, path: str | Path) -> None:
    Path(path).write_text(json.dumps(_clean(obj), indent=2, default=_json_default) + "\n")


def build_closed_loop(scenario: Scenario, seed: int, truth: bool = False):
    """(ClosedLoop, robot, nmpc) for ``scenario``: its controller, wall, overrides and feedback."""
    from aphi_control.core.controllers import make_controller
    from aphi_control.core.nmpc_config import load_admittance, load_nmpc
    from aphi_control.core.params import load_robot, load_sensors, load_world
    from aphi_control.harness import ClosedLoop

    robot = load_robot()
    world = load_world(wall=scenario.wall)
    sensors = load_sensors()
    nmpc = scenario.apply_overrides(load_nmpc(controller=scenario.controller))
    controller = make_controller(robot, nmpc, load_admittance() if scenario.controller == "cascaded" else None)
    kwargs = {}
    if not truth:
        try:
            from aphi_control.core.estimator import Eskf, load_estimator_params
            from aphi_control.core.ft_filter import FtFilter, load_ft_filter_params
        except ImportError as exc:  # pragma: no cover - only while the estimator is being written
            raise AphiError(f"estimated feedback needs the pom and ft_bridge cores ({exc}); use --truth") from exc
        ft = FtFilter(load_ft_filter_params())
        ft.tare()  # average the first tare_samples raw samples (level hover, no contact) into the bias
        kwargs = {"estimator": Eskf(load_estimator_params()), "ft_filter": ft}
    loop = ClosedLoop(robot, world, sensors, controller, scenario.trajectory(), T_s=nmpc.T_s, N=nmpc.N,
                      T_st=nmpc.T_st, feedback="truth" if truth else "estimated", seed=seed, **kwargs)
    return loop, robot, nmpc


def run_inprocess(scenario: Scenario, out_dir: str | Path, seed: int | None = None, truth: bool = False,
                  progress: bool = True, figures: bool = True) -> dict:
    """Run ``scenario`` in-process; write metrics.json, series.npz and figures; return the metrics."""
    from aphi_control.experiments.figures import RunSeries, run_figures
    from aphi_control.experiments.metrics import compute_metrics

    seed = scenario.seed if seed is None else int(seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    loop, robot, nmpc = build_closed_loop(scenario, seed, truth)
    bar = ProgressBar(scenario.name, scenario.duration_s, enabled=progress)
    log = loop.run(scenario.duration_s, progress=bar)
    bar.close(len(log.t) * nmpc.T_s, log.wall_time_s)
    metrics = compute_metrics(log, scenario, nmpc=nmpc, robot=robot, mode="inprocess",
                              feedback="truth" if truth else "estimated", seed=seed)
    series = RunSeries.from_log(log)
    series.save(out / "series.npz")
    if figures:
        paths = run_figures(series, out / "figures", scenario=scenario, thrust_min_n=robot.rotors.thrust_min_n,
                            thrust_max_n=nmpc.thrust_max_n)
        metrics["figures"] = [str(p) for p in paths]
    write_json(metrics, out / "metrics.json")
    return metrics


def run_graph_mode(scenario: Scenario, out_dir: Path, seed: int):
    """Run through the node graph (``aphi_control.tools.launcher.run_graph``).

    Returns (launch summary dict, metrics dict or None), or None if the launcher is missing.
    The metrics come from DIR/metrics.json if the graph tooling wrote one (the MCAP -> metrics
    step); otherwise None.
    """
    try:
        from aphi_control.tools.launcher import run_graph
    except ImportError:
        return None
    summary = run_graph(scenario.source, out_dir, seed)
    write_json(summary, Path(out_dir) / "graph_run.json")
    mpath = Path(out_dir) / "metrics.json"
    metrics = json.loads(mpath.read_text()) if mpath.is_file() else None
    return summary, metrics


def summary_lines(m: dict) -> list[str]:
    """Three lines summarising a metrics object."""
    c, tr, st = m["contact"], m["tracking"], m["solve_time_ms"]

    def f(x, fmt="{:.3f}"):
        return "n/a" if x is None else fmt.format(x)

    return [
        f"{m['scenario']} ({m['mode']}, {m.get('feedback', '?')} feedback): {m['sim_time_s']:.1f} s simulated in "
        f"{m['wall_time_s']:.1f} s ({f(m['realtime_factor'], '{:.1f}')}x real time)",
        f"contact at {f(c['first_contact_s'], '{:.2f}')} s, {c['losses']} losses, mean normal force "
        f"{f(c['mean_normal_force_N'], '{:.2f}')} N, force RMSE {f(c['force_rmse_N'])} N, "
        f"ss error {f(c['force_ss_error_N'])} N, overshoot {f(c['force_overshoot_N'])} N",
        f"slide final error {f(tr['slide_final_error_m'])} m, attitude max {f(tr['attitude_max_deg'], '{:.2f}')} deg, "
        f"solve {f(st['median'])} ms median / {f(st['max'])} ms max, {m['deadline_misses']} deadline misses, "
        f"{m['solver_failures']} solver failures, violations {m['constraints']['thrust_violation_max_N']:.2g} N / "
        f"{m['constraints']['thrust_rate_violation_max_Nps']:.2g} N/s",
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
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        scenario = load_scenario(args.scenario)
    except ConfigError as exc:
        print(f"aphi run: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("out") / scenario.name
    seed = scenario.seed if args.seed is None else args.seed
    t0 = time.perf_counter()
    if args.graph:
        if args.truth:
            print("aphi run: --truth applies to in-process runs only", file=sys.stderr)
            return 2
        out.mkdir(parents=True, exist_ok=True)
        result = run_graph_mode(scenario, out, seed)
        if result is None:
            print("aphi run: graph mode is not available yet (aphi_control.tools.launcher.run_graph is missing); "
                  "run in-process with --inprocess", file=sys.stderr)
            return 3
        summary, metrics = result
        print(f"graph run: {summary.get('status')} ({summary.get('message') or 'no message'}); "
              f"mcap: {summary.get('mcap')}; launch summary: {out / 'graph_run.json'}")
        if summary.get("status") != "completed":
            return 1
        if metrics is None:
            print("aphi run: the graph run wrote no metrics.json (the MCAP -> metrics step is not available); "
                  "figures and metrics need an in-process run", file=sys.stderr)
            return 4
    else:
        metrics = run_inprocess(scenario, out, seed, truth=args.truth, progress=not args.no_progress)
    for line in summary_lines(metrics):
        print(line)
    print(f"wrote {out / 'metrics.json'} and {out / 'figures'}/ in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
