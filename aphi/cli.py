"""``aphi``: the command line of the project (subcommands dispatch to their modules).

    aphi run SCENARIO [--graph | --inprocess] [--out DIR] [--seed S]
    aphi campaign [--jobs N] [--out DIR] [--no-fail]
    aphi golden [--update] [--runs A,B]
    aphi bench [--json FILE] [...]
    aphi bench --graph [--json FILE] [--scenario NAME] [--duration S] [--record] [--mode M] [--compose]
    aphi launch SCENARIO [...]
    aphi topics list | echo TOPIC | hz TOPIC
    aphi faults [--out DIR]
    aphi demo [--out DIR]
    aphi params [--node NAME] [--markdown]
    aphi identify-wall [--wall NAME] [--json FILE]
"""
from __future__ import annotations

import importlib
import os
import sys

SUBCOMMANDS = {
    "run": ("aphi.experiments.run", "run one scenario, write metrics, figures (and run.mcap in graph mode)"),
    "campaign": ("aphi.experiments.campaign", "run every scenario in-process and summarise"),
    "golden": ("aphi.experiments.golden", "golden regression runs: check (or --update) the stored numbers"),
    "bench": ("aphi.bench", "NMPC step-time benchmark (direct HPIPM vs casadi.conic)"),
    "launch": ("aphi.tools.launcher", "start the node graph for a scenario, one process per node"),
    "topics": ("aphi.tools.inspect", "list / echo / hz topics (stand-in for `ros2 topic`)"),
    "faults": ("aphi.experiments.faults", "fault-injection campaign"),
    "demo": ("aphi.experiments.demo", "the make-demo job"),
    "params": ("aphi.tools.params", "the parameter reference of the nodes (docs/PARAMETERS.md)"),
    "identify-wall": ("aphi.tools.identify_wall", "identify the simulated wall as a spring-damper (k, d)"),
}


ROUTES = {("bench", "--graph"): "aphi.tools.bench_graph"}
"""(command, flag) -> the module that runs the command when the flag is given (``aphi bench
--graph``: the node graph's benchmark, beside the launcher it drives)."""


def _usage() -> str:
    lines = ["usage: aphi COMMAND [ARGS]", "", "commands:"]
    lines += [f"  {name:<9} {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"aphi: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    if not os.environ.get("DISPLAY"):
        # MuJoCo picks its OpenGL platform when it is first imported: without a display, offscreen
        # rendering (aphi run --video) needs EGL; nothing else renders.
        os.environ.setdefault("MUJOCO_GL", "egl")
    target = next((m for (cmd, flag), m in ROUTES.items() if cmd == name and flag in rest), SUBCOMMANDS[name][0])
    module = importlib.import_module(target)
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
