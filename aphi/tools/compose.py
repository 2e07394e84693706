"""``aphi launch --compose``: every node of the graph in one process, on one executor.

The ROS 2 component-container pattern for rclpy: the launcher starts one process,

    python -m aphi.tools.compose '{"simulator": ["--ros-args", "-r", "__node:=simulator", ...], ...}'

which constructs each node class (:func:`node_class`: the AphiNode subclass of the node's module
in the topic contract) with the ROS arguments its own process would get (``cli_args``: its name,
the parameter files, its ``-p`` overrides), adds them all to one executor
(:func:`aphi_ros.node.make_executor`) and spins it until the simulator has finished the run or a
signal comes.  The nodes are the same ROS 2 nodes on the same topics and messages (the DDS
participant is shared, so the data between them still goes through the middleware); only the
process and the executor are shared.  Each node's ``on_exit`` runs at the end, as in its own
process.  Exit status: 0 at the end of the run or on a signal, 1 if a node could not be built.
One process per node stays the default (docs/ARCHITECTURE.md); this is the measured alternative
(``aphi bench --graph --compose``).
"""
from __future__ import annotations

import importlib
import json
import os
import signal
import sys
import time

COMPOSED = "composed"
"""The name of the composed process in the launcher (its log, its exit)."""


def node_class(name: str):
    """The AphiNode subclass that node ``name`` of the topic contract runs."""
    from aphi_msgs_doc.contract import CONTRACT
    from aphi_ros.node import AphiNode

    module = importlib.import_module(CONTRACT.node_modules[name])
    for value in vars(module).values():
        if isinstance(value, type) and issubclass(value, AphiNode) and value.NAME == name:
            return value
    raise LookupError(f"{CONTRACT.node_modules[name]}: no AphiNode subclass with NAME = {name!r}")


def composed_command(node_args: dict[str, list[str]]) -> list[str]:
    """The launcher's command of the composed process: {node: its ROS arguments (from --ros-args)}."""
    return [sys.executable, "-m", "aphi.tools.compose", json.dumps(node_args)]


def _build(node_args: dict[str, list[str]]) -> list:
    nodes = []
    for name, args in node_args.items():
        nodes.append(node_class(name)(cli_args=list(args)))
    return nodes


def run_composed(node_args: dict[str, list[str]]) -> int:
    """Build every node, spin them on one executor until the simulator finishes (or a signal),
    then each node's on_exit (and its statistics with :data:`aphi_ros.node.STATS_ENV`)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from aphi_base.errors import AphiError, ConfigError
    from aphi_ros import node as base

    stop = []

    def on_signal(signum, frame):  # noqa: ARG001
        if stop:
            raise KeyboardInterrupt
        stop.append(signum)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes = []
    try:
        try:
            nodes = _build(node_args)
        except (ConfigError, AphiError, ValueError, TypeError) as e:
            print(f"[{COMPOSED}] error: invalid parameters: {e}", file=sys.stderr, flush=True)
            return 1
        _spin(nodes, stop, base)
    except KeyboardInterrupt:
        pass
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    return max((n.exit_code for n in nodes), default=0)


def _spin(nodes: list, stop: list, base) -> None:
    import rclpy

    from aphi_ros import rt_setup

    executor = base.make_executor()
    for n in nodes:
        executor.add_node(n)
    clock_owner = next((n for n in nodes if not n.USE_SIM_TIME), nodes[0])  # the simulator ends the run
    rt_setup.for_node(clock_owner)  # realtime mode: the process's SCHED_FIFO etc. (realtime.*, the simulator's)
    cpu0 = time.process_time()
    base.spin_until_finished(executor, clock_owner, stop)
    if rclpy.ok():
        for n in nodes:
            n.on_exit()
        executor.spin_once(timeout_sec=0.05)  # let the last messages go out
    if os.environ.get(base.STATS_ENV):
        for n in nodes:
            base.write_stats(n, None)
        base.write_process_stats(COMPOSED, time.process_time() - cpu0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 1:
        print("usage: python -m aphi.tools.compose '{\"NODE\": [ROS ARGS...], ...}'", file=sys.stderr)
        return 2
    try:
        node_args = json.loads(argv[0])
    except json.JSONDecodeError as e:
        print(f"[{COMPOSED}] error: the node arguments are not JSON: {e}", file=sys.stderr)
        return 2
    return run_composed(node_args)


if __name__ == "__main__":
    sys.exit(main())
