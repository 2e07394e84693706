"""``aphi topics``: a small stand-in for ``ros2 topic list / echo / hz``.

    aphi topics list [-t] [--wait S]                 topics of the graph (with their types)
    aphi topics echo TOPIC [--once | --count N]      messages as YAML, separated by ---
    aphi topics hz TOPIC [--window N] [--count K]    receive-rate statistics, once a second

Every subcommand takes ``--domain-id N`` (default: ROS_DOMAIN_ID; ``aphi launch`` prints the
domain of its graph and writes it to DIR/launch.json).  Discovery is loopback only
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), like the launcher's graph.
"""
from __future__ import annotations

import argparse
import array
import math
import os
import signal
import sys
import time

from aphi.tools import ros_env

ERR_NO_TOPIC = "aphi topics: no publisher of {topic} after {wait:g} s"
ERR_TYPES = "aphi topics: {topic} has more than one type: {types}"


# --------------------------------------------------------------------------- messages as data

def to_plain(value):
    """A message as nested dicts / lists / Python scalars, walking get_fields_and_field_types."""
    fields = getattr(type(value), "get_fields_and_field_types", None)
    if fields is not None:
        out = {}
        for name, type_name in fields().items():
            v = getattr(value, name)
            # a single `byte` field is a one-byte bytes object in rclpy: show it as a number
            out[name] = v[0] if type_name == "octet" and isinstance(v, bytes) else to_plain(v)
        return out
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple, array.array)):
        return [to_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return to_plain(value.tolist())
    return value


def to_yaml(msg) -> str:
    """The message as block YAML (the layout ``ros2 topic echo`` prints)."""
    import yaml

    return yaml.safe_dump(to_plain(msg), default_flow_style=False, sort_keys=False,
                          width=1 << 16).rstrip("\n")


# --------------------------------------------------------------------------- graph helpers

class _Session:
    """rclpy context + one node + executor for the duration of a subcommand."""

    def __init__(self, domain_id: int | None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        ros_env.apply_ros_env(domain_id)
        self._rclpy = rclpy
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # main() turns signals into KeyboardInterrupt
        self.node = rclpy.create_node(f"aphi_topics_{id(self) % 100000}")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def topics(self) -> dict[str, list[str]]:
        return {name: list(types) for name, types in self.node.get_topic_names_and_types()}

    def wait_for_publisher(self, topic: str, wait: float) -> str:
        """The type of ``topic`` once it has a publisher; SystemExit after ``wait`` seconds."""
        end = time.monotonic() + wait
        while True:
            types = self.topics().get(topic)
            if types and self.node.get_publishers_info_by_topic(topic):
                if len(types) != 1:
                    raise SystemExit(ERR_TYPES.format(topic=topic, types=types))
                return types[0]
            if time.monotonic() >= end:
                raise SystemExit(ERR_NO_TOPIC.format(topic=topic, wait=wait))
            self.spin_for(0.1)

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown()


# --------------------------------------------------------------------------- subcommands

def cmd_list(session: _Session, args) -> int:
    seen: dict[str, set[str]] = {}
    end = time.monotonic() + args.wait
    while True:
        for name, types in session.topics().items():
            seen.setdefault(name, set()).update(types)
        if time.monotonic() >= end:
            break
        session.spin_for(0.1)
    for name in sorted(seen):
        print(f"{name} [{', '.join(sorted(seen[name]))}]" if args.show_types else name)
    return 0


def cmd_echo(session: _Session, args) -> int:
    type_name = args.type or session.wait_for_publisher(args.topic, args.wait)
    msg_type = ros_env.import_message_type(type_name)
    limit = 1 if args.once else args.count
    received = {"n": 0}

    def on_message(msg) -> None:
        if limit and received["n"] >= limit:
            return
        received["n"] += 1
        print(to_yaml(msg))
        print("---", flush=True)

    qos = ros_env.subscription_qos(session.node, args.topic, depth=100)
    session.node.create_subscription(msg_type, args.topic, on_message, qos)
    while not limit or received["n"] < limit:
        session.executor.spin_once(timeout_sec=0.1)
    return 0


def rate_statistics(stamps: list[float]) -> dict[str, float] | None:
    """Rate (Hz) and the min / max / std of the intervals (s) of receive times ``stamps``."""
    if len(stamps) < 2:
        return None
    deltas = [b - a for a, b in zip(stamps, stamps[1:])]
    mean = sum(deltas) / len(deltas)
    std = math.sqrt(sum((d - mean) ** 2 for d in deltas) / len(deltas))
    rate = 1.0 / mean if mean > 0 else math.inf
    return {"rate": rate, "min": min(deltas), "max": max(deltas), "std": std,
            "window": len(stamps)}


def cmd_hz(session: _Session, args) -> int:
    type_name = args.type or session.wait_for_publisher(args.topic, args.wait)
    msg_type = ros_env.import_message_type(type_name)
    stamps: list[float] = []

    def on_message(_data: bytes) -> None:
        stamps.append(time.monotonic())
        if len(stamps) > args.window:
            del stamps[: len(stamps) - args.window]

    qos = ros_env.subscription_qos(session.node, args.topic, depth=1000)
    session.node.create_subscription(msg_type, args.topic, on_message, qos, raw=True)
    reports = 0
    next_report = time.monotonic() + 1.0
    while not args.count or reports < args.count:
        session.executor.spin_once(timeout_sec=0.05)
        if time.monotonic() < next_report:
            continue
        next_report += 1.0
        stats = rate_statistics(stamps)
        if stats is None:
            print(f"no new messages on {args.topic}", flush=True)
        else:
            print(f"average rate: {stats['rate']:.3f}\n"
                  f"\tmin: {stats['min']:.6f}s max: {stats['max']:.6f}s "
                  f"std dev: {stats['std']:.6f}s window: {stats['window']}", flush=True)
            reports += 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain of the graph (default: ROS_DOMAIN_ID)")
    parser = argparse.ArgumentParser(prog="aphi topics", parents=[common],
                                     description="list / echo / hz topics without the ros2 CLI")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", parents=[common], help="list the topics of the graph")
    p.add_argument("-t", "--show-types", action="store_true", help="print each topic's type")
    p.add_argument("--wait", type=float, default=1.0, help="discovery time in seconds")
    p.set_defaults(run=cmd_list)

    p = sub.add_parser("echo", parents=[common], help="print the messages of a topic")
    p.add_argument("topic")
    p.add_argument("--type", help="message type (default: the one the graph reports)")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--count", type=int, default=0, help="print N messages and exit (0: forever)")
    p.add_argument("--wait", type=float, default=5.0, help="seconds to wait for a publisher")
    p.set_defaults(run=cmd_echo)

    p = sub.add_parser("hz", parents=[common], help="print the receive rate of a topic")
    p.add_argument("topic")
    p.add_argument("--type", help="message type (default: the one the graph reports)")
    p.add_argument("--window", type=int, default=10000, help="messages in the statistics window")
    p.add_argument("--count", type=int, default=0, help="print K reports and exit (0: forever)")
    p.add_argument("--wait", type=float, default=5.0, help="seconds to wait for a publisher")
    p.set_defaults(run=cmd_hz)
    return parser


def _interrupt(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt


def _stdout_for_messages_only() -> None:
    """Keep standard output for what the command prints: the middleware's C++ logging (Fast DDS
    writes its errors, e.g. a shared-memory port it could not open, to file descriptor 1) goes to
    standard error instead, so ``aphi topics echo TOPIC > file`` holds YAML and nothing else.
    Done only when sys.stdout is file descriptor 1 (not under a capturing caller)."""
    try:
        if sys.stdout.fileno() != 1:
            return
    except (AttributeError, OSError, ValueError):
        return
    sys.stdout.flush()
    ours = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = os.fdopen(ours, "w", buffering=1)


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; SIGINT and SIGTERM both end it the same way: exit status 0, no traceback
    (rclpy's own handlers would shut the context down under the executor instead)."""
    args = build_parser().parse_args(argv)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)
    if getattr(args, "window", 2) < 2:
        raise SystemExit("aphi topics: --window must be at least 2")
    _stdout_for_messages_only()
    session = _Session(args.domain_id)
    try:
        return args.run(session, args)
    except KeyboardInterrupt:
        return 0
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
