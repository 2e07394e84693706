"""``aphi demo [--out DIR]`` (``make demo``): hybrid_slide_high through the node graph.

Runs the scenario through the ROS 2 node graph in lockstep (``run_graph_mode``: the launcher
starts the seven nodes and the recorder as processes; the metrics and figures come from the
recording, :mod:`aphi.experiments.graph_log`), then prints the paths of the figures,
the metrics and the MCAP file and a three-line summary.  There is no silent fallback: if the
graph fails the demo says why (the launcher's message and the failed node's last log lines)
and exits 1.  ``--inprocess`` runs the same scenario without ROS instead, on request only.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aphi_base.errors import AphiError
from aphi.experiments.run import (GraphRunError, failure_tail, run_graph_mode, run_inprocess,
                                          summary_lines)
from aphi.scenario import load_scenario

DEMO_SCENARIO = "hybrid_slide_high"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="aphi demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--inprocess", action="store_true", help="run in-process instead of the node graph (no MCAP)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--echo", action="store_true", help="show the nodes' log lines (always in DIR/log/)")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    scenario = load_scenario(DEMO_SCENARIO)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mcap = None
    if args.inprocess:
        metrics = run_inprocess(scenario, out, scenario.seed, progress=not args.no_progress)
    else:
        print(f"aphi demo: {scenario.name} through the node graph (lockstep, {scenario.duration_s:g} s simulated; "
              f"node logs in {out / 'log'})", file=sys.stderr)
        try:
            summary, metrics = run_graph_mode(scenario, out, scenario.seed, progress=not args.no_progress,
                                              echo=args.echo)
        except GraphRunError as exc:
            print(f"aphi demo: FAILED: {exc}", file=sys.stderr)
            for line in failure_tail(exc.summary):
                print(line, file=sys.stderr)
            print("aphi demo: no fallback; `aphi demo --inprocess` runs the scenario without ROS", file=sys.stderr)
            return 1
        except (AphiError, RuntimeError) as exc:  # launcher usage errors (LaunchError), bad configuration
            print(f"aphi demo: FAILED: {exc}", file=sys.stderr)
            return 1
        mcap = summary["mcap"]
    print("")
    print(f"aphi demo: {scenario.name} ({metrics['mode']})")
    for f in metrics.get("figures", []):
        print(f"  figure:  {f}")
    print(f"  metrics: {out / 'metrics.json'}")
    print(f"  mcap:    {mcap}" if mcap else "  mcap:    (none: in-process run)")
    print("")
    for line in summary_lines(metrics):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
