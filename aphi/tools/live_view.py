"""Serve the running graph to Foxglove over its WebSocket protocol (foxglove-sdk).

    python -m aphi.tools.live_view --port PORT [--params-file F ...] [--namespace NS]
                                   [--expect TOPICS_YAML] [--use-sim-time]

The recorder's taking loop (aphi/tools/recorder.py: raw CDR, no decoding) with a Foxglove
server as its sink instead of a file: every topic of the graph is a channel with its ros2msg
schema and CDR messages, logged at their header stamp, and with ``--params-file`` also /tf,
/tf_static and the scene markers (aphi/tools/scene_writer.py), so Foxglove's 3D panel and plots
(docs/foxglove/aphi_layout.json) show the run live.  Open ``ws://localhost:PORT`` in Foxglove.
``aphi launch ... --foxglove [PORT]`` and ``aphi run --graph --foxglove`` start it next to the
nodes.  The server listens on 127.0.0.1 only.

Channels before clients: every topic of the contract (with its documented type and QoS) and the
scene's topics have their channel before the server listens, so a client gets them all in the
advertisement it receives on connecting.  A channel created while a client is connected can
lose that client's subscription: foxglove-sdk (0.30) sends the advertisement before it enters the
channel in the client's table, and a client that subscribes at once (as the Foxglove app and the
test client do) is answered "Unknown channel ID" and gets nothing on it.  That is how
/aphi/nmpc/steps, whose channel used to be created with its first message (0.1 s into the run,
after every other), reached no client in about 1 of 3 runs.  Topics outside the contract (found by
discovery) still get their channel with their first message and can meet that race.
"""
from __future__ import annotations

import argparse
import sys

from aphi.tools import ros_env, rosbag2_meta
from aphi.tools.recorder import BATCH_S, is_stamped, message_definition, serve
from aphi.tools.stamps import header_stamp_ns
from aphi.tools.type_hash import type_hash

NODE_NAME = "live_view"
DEFAULT_PORT = 8765
HOST = "127.0.0.1"


BACKLOG_MESSAGES = 20_000
"""Messages queued per client before the server drops the oldest (the SDK's default is far
smaller): the graph sends about 3,000 a simulated second, so this is some 7 s of it for a client
that falls behind."""


class FoxgloveSink:
    """The sink of :func:`aphi.tools.recorder.serve` that logs to a Foxglove WebSocket server."""

    REPEATS_LATCHED = True
    """The server keeps no latched message for a client that connects later: the derived
    /tf_static is sent again with every MarkerArray (aphi/tools/scene_writer.py)."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = HOST) -> None:
        import foxglove

        self._foxglove = foxglove
        self._host = host
        self.server = None
        self.port = port
        self.path = f"ws://{host}:{port}"
        self._channels: list = []
        self._by_topic: dict[str, int] = {}
        self._stamped: list[bool] = []
        self.definitions: dict[str, str] = {}
        self.message_count = 0

    def channel(self, topic: str, type_name: str, qos_profiles: list[dict] | None = None) -> int:
        if topic in self._by_topic:
            return self._by_topic[topic]
        pkg, _, name = ros_env.split_type_name(type_name)
        full = f"{pkg}/msg/{name}"
        self.definitions.setdefault(full, message_definition(full))
        schema = self._foxglove.Schema(name=full, encoding="ros2msg",
                                       data=self.definitions[full].encode("utf-8"))
        metadata = {rosbag2_meta.QOS_KEY: rosbag2_meta.qos_yaml(qos_profiles or []),
                    rosbag2_meta.TYPE_HASH_KEY: type_hash(full, lambda p, n: ros_env.interface_file(
                        p, "msg", n).read_text(encoding="utf-8"))}
        self._channels.append(self._foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                     metadata=metadata))
        self._stamped.append(is_stamped(full))
        self._by_topic[topic] = len(self._channels) - 1
        return self._by_topic[topic]

    def has_channel(self, topic: str) -> bool:
        return topic in self._by_topic

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:  # noqa: ARG002 - the sink interface
        self._channels[channel_id].log(bytes(data), log_time=int(log_time_ns))
        self.message_count += 1

    def record(self, channel_id: int, data: bytes, receive_time_ns: int) -> None:
        stamp = header_stamp_ns(data) if self._stamped[channel_id] else None
        self.write(channel_id, data, receive_time_ns if stamp is None else stamp)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:  # noqa: ARG002
        """Nothing: a live view has no file to note it in."""

    def start(self) -> None:
        """Listen (once the up-front channels exist: see the module docstring)."""
        self.server = self._foxglove.start_server(name="aphi", host=self._host, port=self.port,
                                                  message_backlog_size=BACKLOG_MESSAGES)
        self.port = self.server.port
        self.path = f"ws://{self._host}:{self.port}"

    @property
    def topics(self) -> list[str]:
        return sorted(self._by_topic)

    def close(self) -> None:
        for ch in self._channels:
            ch.close()
        if self.server is not None:
            self.server.stop()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="aphi-live-view", description=__doc__.split("\n")[0])
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port on 127.0.0.1")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: ROS_DOMAIN_ID)")
    p.add_argument("--use-sim-time", action="store_true", help="unstamped messages at /clock time")
    p.add_argument("--expect", default=None, metavar="TOPICS_YAML",
                   help="subscribe to the topics of this contract from the start")
    p.add_argument("--params-file", action="append", default=[], metavar="YAML",
                   help="the graph's parameter files: derive /tf, /tf_static and the markers")
    p.add_argument("--namespace", default="", metavar="NS", help="the graph's namespace")
    args = p.parse_args(argv)
    if not 0 < args.port < 65536:
        p.error(f"--port must be in 1..65535 (got {args.port})")
    ros_env.apply_ros_env(args.domain_id)
    sink = FoxgloveSink(args.port)
    serve(sink, ready=f"live view: serving {sink.path}", node_name=NODE_NAME,
          use_sim_time=args.use_sim_time, expect=args.expect, params_files=args.params_file,
          namespace=args.namespace, batch_s=BATCH_S, channels_up_front=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
