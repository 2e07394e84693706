"""``aphi demo [--out DIR]`` (``make demo``): hybrid_slide_high through the node graph.

Runs the scenario through the ROS 2 node graph (``aphi_control.tools.launcher.run_graph``,
which also records run.mcap) when it is available, otherwise in-process with a clear note,
then prints the paths of the figures, the metrics (and the MCAP file) and a three-line summary.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aphi_control.experiments.run import run_graph_mode, run_inprocess, summary_lines
from aphi_control.experiments.scenario import load_scenario

DEMO_SCENARIO = "hybrid_slide_high"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="aphi demo", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--inprocess", action="store_true", help="skip the node graph")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    scenario = load_scenario(DEMO_SCENARIO)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    note = None
    metrics = None
    if not args.inprocess:
        try:
            result = run_graph_mode(scenario, out, scenario.seed)
        except Exception as exc:  # noqa: BLE001 - the demo falls back and says so
            result = None
            note = f"the node graph failed ({type(exc).__name__}: {exc}); ran in-process instead"
        if result is not None:
            summary, metrics = result
            if summary.get("status") != "completed":
                note = (f"the node graph run ended {summary.get('status')!r} ({summary.get('message')}); "
                        "ran in-process instead")
                metrics = None
            elif metrics is None:
                mcap_note = summary.get("mcap")
                note = (f"the node graph ran (MCAP {mcap_note}) but wrote no metrics.json (no MCAP -> metrics "
                        "step yet); metrics and figures below are from an in-process run of the same scenario")
        elif note is None:
            note = ("the node graph is not available yet (aphi_control.tools.launcher.run_graph missing); "
                    "ran in-process instead (same core objects, no ROS, no MCAP)")
    if metrics is None:
        if note:
            print(f"aphi demo: NOTE: {note}", file=sys.stderr)
        mcap = out / "run.mcap"
        keep = mcap.exists()
        metrics = run_inprocess(scenario, out, scenario.seed)
        if keep:
            metrics["mode"] = "graph (MCAP) + inprocess (metrics)"
    figs = sorted((out / "figures").glob("*.png"))
    print("")
    print(f"aphi demo: {scenario.name} ({metrics['mode']})")
    for f in figs:
        print(f"  figure:  {f}")
    print(f"  metrics: {out / 'metrics.json'}")
    mcap = out / "run.mcap"
    print(f"  mcap:    {mcap}" if mcap.exists() else "  mcap:    (none: in-process run)")
    if note:
        print(f"  note:    {note}")
    print("")
    for line in summary_lines(metrics):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
