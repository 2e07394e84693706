"""Record every topic of the graph to an MCAP file (a stand-in for ``ros2 bag record -a -s mcap``).

    python -m aphi.tools.recorder --out DIR/run.mcap [--domain-id N] [--use-sim-time]
                                          [--include REGEX] [--exclude REGEX] [--expect TOPICS]

Topics are discovered through the graph API every ``--discovery-period`` seconds and subscribed
with the type the graph reports (and, with ``--expect aphi_msgs_doc/topics.yaml``, every
documented topic at once, so that the first samples are not lost to discovery), in serialized
form: the middleware hands over the CDR bytes (what ``rclpy.serialization.serialize_message``
produces, up to the content of padding bytes), so nothing is decoded or re-encoded, and
messages are taken in batches without an executor (see :class:`Recorder`).  The file follows the MCAP ``ros2`` profile as rosbag2_storage_mcap writes it:
schema name ``pkg/msg/Type``, schema encoding ``ros2msg`` (the .msg text followed by every
dependency, each after a line of 80 ``=`` and ``MSG: pkg/msg/Type``), message encoding ``cdr``.
The schema text is built from the .msg files installed under ``<prefix>/share``, so
``ros2 bag``, Foxglove and ``mcap_ros2.decoder`` can decode the file without the packages.

rosbag2-grade (what rosbag2_storage_mcap writes, aphi/tools/rosbag2_meta.py): each channel
carries ``offered_qos_profiles`` (the QoS of the topic's publishers, read from the graph when the
first message arrives) and ``topic_type_hash`` (RIHS01, aphi/tools/type_hash.py); a ``rosbag2``
metadata record names the distribution.  Log time: the header stamp for stamped messages (the
first field a std_msgs/Header, or /clock's time), read from the CDR bytes without decoding;
otherwise the recorder's clock (sim time with ``--use-sim-time``, 0 before the first /clock;
wall time otherwise).  Publish time: the recorder's clock at receipt.

With ``--params-file`` (the graph's parameter files; the launcher passes them) the recorder also
writes what a 3D view needs (aphi/tools/scene.py): /tf_static once, /tf from the ground-truth
and the estimated odometry (tf2_msgs/msg/TFMessage, its definition shipped in
aphi/tools/interfaces since tf2_msgs is not on the package index) and the MarkerArray of the
robot, the wall, the forces and the NMPC prediction every ``--marker-period`` simulated seconds.

SIGINT or SIGTERM stop the recording and finish the file.
"""
from __future__ import annotations

import argparse
import re
import signal
import sys
import time
from pathlib import Path

from aphi_msgs_doc.contract import CONTRACT, RECORDER_NODE, TOPICS, in_namespace, normalize_namespace
from aphi.tools import ros_env, rosbag2_meta
from aphi.tools.stamps import header_stamp_ns
from aphi.tools.type_hash import type_description, type_hash

PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
SCHEMA_DELIMITER = "=" * 80
LIBRARY = "aphi recorder (mcap {mcap})"
DEPTH = 1000  # keep-last depth of every recorder subscription
DRAIN_LIMIT_S = 2.0  # wall seconds spent taking queued messages after the stop signal
APHI_METADATA = "aphi"  # metadata record: {"namespace": the graph's namespace}
BATCH_S = 0.005  # wall seconds a wake-up waits for its batch (see Recorder)
STAMP_FIELD_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


# --------------------------------------------------------------------------- schemas

def _field_type_names(msg_text: str, package: str) -> list[str]:
    """The non-primitive field types of a .msg text, as ``pkg/Type``, in order of appearance."""
    names: list[str] = []
    for raw in msg_text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        type_token = line.split()[0]
        base = re.split(r"[\[<]", type_token, maxsplit=1)[0]
        if base in PRIMITIVE_TYPES:
            continue
        parts = base.split("/")
        if len(parts) == 1:
            names.append(f"{package}/{parts[0]}")
        else:
            names.append(f"{parts[0]}/{parts[-1]}")
    return names


def message_definition(type_name: str, env: dict[str, str] | None = None) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` (e.g. ``'geometry_msgs/msg/Pose'``).

    The type's own .msg text comes first; every type it depends on (recursively, each once,
    depth-first) follows after the two-line delimiter rosbag2 uses.
    """
    pkg, kind, name = ros_env.split_type_name(type_name)
    if kind != "msg":
        raise ValueError(f"only message types have a ros2msg definition: {type_name!r}")

    def text_of(p: str, n: str) -> str:
        return ros_env.interface_file(p, "msg", n, env).read_text(encoding="utf-8")

    top = text_of(pkg, name)
    seen: set[str] = {f"{pkg}/{name}"}
    order: list[tuple[str, str]] = []

    def visit(text: str, package: str) -> None:
        for dep in _field_type_names(text, package):
            if dep in seen:
                continue
            seen.add(dep)
            dep_pkg, dep_name = dep.split("/")
            dep_text = text_of(dep_pkg, dep_name)
            order.append((dep, dep_text))
            visit(dep_text, dep_pkg)

    visit(top, pkg)
    pieces = [top.rstrip("\n")]
    for dep, dep_text in order:
        dep_pkg, dep_name = dep.split("/")
        pieces.append(f"{SCHEMA_DELIMITER}\nMSG: {dep_pkg}/msg/{dep_name}\n{dep_text.rstrip()}")
    return "\n".join(pieces) + "\n"


# --------------------------------------------------------------------------- the file

def _msg_text(pkg: str, name: str) -> str:
    return ros_env.interface_file(pkg, "msg", name).read_text(encoding="utf-8")


def is_stamped(type_name: str) -> bool:
    """Whether messages of ``pkg/msg/Type`` start with a std_msgs/Header (or are a Time)."""
    first = type_description(type_name, _msg_text)["type_description"]["fields"][0]
    return first["type"]["nested_type_name"] in STAMP_FIELD_TYPES


class McapFile:
    """An MCAP file in the ros2 profile: one schema per type, one channel per topic, the
    channel metadata and the ``rosbag2`` metadata record rosbag2_storage_mcap writes.

    No rclpy here: it takes CDR bytes, so it is usable (and tested) without a graph.
    """

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20) -> None:
        import mcap
        from mcap.well_known import Profile
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile=Profile.ROS2,
                           library=LIBRARY.format(mcap=getattr(mcap, "__version__", "?")))
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._stamped: dict[int, bool] = {}
        self.definitions: dict[str, str] = {}
        """pkg/msg/Type -> its ros2msg definition (for encoders of derived messages)."""
        self.message_count = 0
        self._closed = False

    def channel(self, topic: str, type_name: str, qos_profiles: list[dict] | None = None) -> int:
        """The channel id for ``topic`` (registering the schema and channel on first use).

        ``qos_profiles``: the publishers' QoS as :func:`rosbag2_meta.profile_of` maps.
        """
        from mcap.well_known import MessageEncoding, SchemaEncoding

        if topic in self._channels:
            return self._channels[topic]
        pkg, _, name = ros_env.split_type_name(type_name)
        full = f"{pkg}/msg/{name}"
        if full not in self._schemas:
            self.definitions[full] = message_definition(full)
            self._schemas[full] = self._writer.register_schema(
                name=full, encoding=SchemaEncoding.ROS2,
                data=self.definitions[full].encode("utf-8"))
        metadata = {rosbag2_meta.QOS_KEY: rosbag2_meta.qos_yaml(qos_profiles or []),
                    rosbag2_meta.TYPE_HASH_KEY: type_hash(full, _msg_text)}
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=self._schemas[full],
            metadata=metadata)
        self._stamped[channel_id] = is_stamped(full)
        self._channels[topic] = channel_id
        self._sequence[channel_id] = 0
        return channel_id

    def has_channel(self, topic: str) -> bool:
        return topic in self._channels

    def start(self) -> None:
        """Nothing: the file is open from construction (the sink interface: a live view starts
        serving here, once its up-front channels exist)."""

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(
            channel_id=channel_id, log_time=log_time_ns, data=bytes(data),
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=seq)
        self.message_count += 1

    def record(self, channel_id: int, data: bytes, receive_time_ns: int) -> None:
        """Write a received message: log time = its header stamp if the type is stamped
        (else the receive time), publish time = the receive time."""
        log_time = header_stamp_ns(data) if self._stamped[channel_id] else None
        self.write(channel_id, data, receive_time_ns if log_time is None else log_time,
                   receive_time_ns)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (e.g. ``aphi``: the graph's namespace)."""
        self._writer.add_metadata(name, dict(data))

    @property
    def topics(self) -> list[str]:
        return sorted(self._channels)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._writer.add_metadata(rosbag2_meta.METADATA_NAME,
                                      {"ROS_DISTRO": rosbag2_meta.ROS_DISTRO})
            self._writer.finish()
            self._stream.close()


# --------------------------------------------------------------------------- the recorder

class _Topic:
    """One subscription of the recorder; its channel is registered with the first message (when
    the publishers' QoS is known)."""

    __slots__ = ("sub", "name", "type_name", "channel", "is_clock", "hook", "documented_qos")

    def __init__(self, sub, name: str, type_name: str, is_clock: bool, hook, documented_qos) -> None:
        self.sub, self.name, self.type_name, self.is_clock = sub, name, type_name, is_clock
        self.channel: int | None = None
        self.hook = hook
        self.documented_qos = documented_qos


class Recorder:
    """One rclpy node whose subscriptions are taken directly, in batches, into an McapFile.

    Messages are not delivered through an executor: after each wait every ready subscription is
    drained with ``take_message(raw=True)``, which costs a fraction of an executor callback
    (the graph publishes some 5,000 messages per simulated second).  With ``use_sim_time``
    the receive time of a message is the last /clock taken before it (0 before the first).
    ``scene``: a :class:`aphi.tools.scene_writer.SceneWriter` fed with the messages it derives
    /tf and the markers from.  ``batch_s`` > 0: after each wake-up wait that long (wall s) before
    taking, so that one wake-up takes a batch (the writers' histories hold 0.1 s of simulated
    time at 1 kHz, far more than a batch); 0 takes at once.  ``namespace``: the graph's; the
    recorder node lives in it, the contract's topics are taken there (recorded under their full
    names), and only topics under it are discovered (another graph may share the domain).
    ``channels_up_front``: the contract's (``expected``) topics get their channels at once, with
    the documented QoS, instead of with their first message and the QoS their publishers offer
    (the live view, aphi/tools/live_view.py: a channel created while a client is connected can
    lose that client's subscription).
    """

    def __init__(self, mcap_file: McapFile, *, include: str | None = None,
                 exclude: str | None = None, use_sim_time: bool = False,
                 expected: dict[str, tuple[str, bool, bool]] | None = None, log=print,
                 scene=None, batch_s: float = 0.0, namespace: str = "",
                 node_name: str = RECORDER_NODE, channels_up_front: bool = False) -> None:
        import rclpy
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self._rclpy = rclpy_implementation
        self.file = mcap_file
        self._log = log
        self._include = re.compile(include) if include else None
        self._exclude = re.compile(exclude) if exclude else None
        self._use_sim_time = use_sim_time
        self._sim_time_ns = 0
        self._scene = scene
        self._ns = normalize_namespace(namespace)
        self._batch_s = float(batch_s)
        self.waits = 0
        """Wake-ups of :meth:`spin_once` so far."""
        self.node = rclpy.create_node(node_name, namespace=self._ns or None, enable_rosout=False,
                                      start_parameter_services=False)
        self._subs: list[_Topic] = []
        self._by_handle: dict[int, _Topic] = {}
        self._topics: set[str] = set()
        self._skipped: set[str] = set()
        self._wait_set = None
        for topic, (type_name, reliable, durable) in (expected or {}).items():
            topic = in_namespace(topic, self._ns)
            if self._wanted(topic):
                entry = self._subscribe(topic, type_name, self._qos(reliable, durable), "expected")
                if channels_up_front and entry is not None:
                    entry.channel = self.file.channel(topic, type_name, [entry.documented_qos])

    def _root_name(self, topic: str) -> str | None:
        """The contract name (root namespace) of a fully qualified topic of this namespace."""
        if not self._ns:
            return topic
        return topic[len(self._ns):] if topic.startswith(self._ns + "/") else None

    def _wanted(self, topic: str) -> bool:
        if self._root_name(topic) is None:
            return False  # another namespace's (or a global) topic
        if self._include and not self._include.search(topic):
            return False
        return not (self._exclude and self._exclude.search(topic))

    @staticmethod
    def _qos(reliable: bool, durable: bool = False):
        """``durable``: transient local, so a late match still delivers the writer's history."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE if reliable
                          else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else DurabilityPolicy.VOLATILE)

    def discover(self) -> None:
        """Subscribe to every new topic that has a publisher (QoS matched to the publishers)."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._topics or topic in self._skipped or not self._wanted(topic):
                continue
            if not self.node.get_publishers_info_by_topic(topic):
                continue  # subscribe once a publisher exists, so its QoS is known
            if len(types) != 1:
                self._log(f"recorder: skipping {topic}: more than one type {types}")
                self._skipped.add(topic)
                continue
            self._subscribe(topic, types[0],
                            ros_env.subscription_qos(self.node, topic, depth=DEPTH), "discovered")

    def _subscribe(self, topic: str, type_name: str, qos, how: str) -> _Topic | None:
        """Subscribe to ``topic``; its entry (None: skipped, the reason logged)."""
        try:
            msg_type = ros_env.import_message_type(type_name)
            message_definition(type_name)
        except (ImportError, ValueError, FileNotFoundError) as exc:
            self._log(f"recorder: skipping {topic} [{type_name}]: {exc}")
            self._skipped.add(topic)
            return None
        sub = self.node.create_subscription(msg_type, topic, lambda _msg: None, qos, raw=True)
        root = self._root_name(topic)
        is_clock = root == TOPICS.clock and type_name.endswith("/Clock")
        documented = (rosbag2_meta.contract_profile(*CONTRACT.qos(root))
                      if root in CONTRACT.topic_names else None)
        hook = self._scene.hook(root) if self._scene is not None else None
        entry = _Topic(sub, topic, type_name, is_clock, hook, documented)
        # /clock first, so that the messages of a batch get the latest sim time
        self._subs.insert(0, entry) if is_clock else self._subs.append(entry)
        self._by_handle[sub.handle.pointer] = entry
        self._topics.add(topic)
        self._wait_set = None
        self._log(f"recorder: + {topic} [{type_name}] ({how})")
        return entry

    def _register(self, entry: _Topic) -> int:
        """The channel of ``entry``, with the QoS its publishers offer (as the graph reports it;
        the contract's documented QoS if no publisher is known)."""
        infos = self.node.get_publishers_info_by_topic(entry.name)
        profiles = [rosbag2_meta.profile_of(i.qos_profile) for i in infos]
        if not profiles and entry.documented_qos is not None:
            profiles = [entry.documented_qos]
        entry.channel = self.file.channel(entry.name, entry.type_name, profiles)
        return entry.channel

    def spin_once(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for data, then take everything available; return the count."""
        if not self._subs:
            time.sleep(timeout_s)
            return 0
        if self._wait_set is None:
            self._wait_set = self._rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0,
                                                 self.node.context.handle)
        ws = self._wait_set
        ws.clear_entities()
        for entry in self._subs:
            ws.add_subscription(entry.sub.handle)
        ws.wait(int(timeout_s * 1e9))
        self.waits += 1
        if self._batch_s > 0:
            time.sleep(self._batch_s)  # let a batch gather: one wake-up per batch, not per message
            return self.take_all()
        ready = set(ws.get_ready_entities("subscription"))
        return self.take_all([e for e in self._subs if e.sub.handle.pointer in ready])

    def _now_ns(self) -> int:
        return self._sim_time_ns if self._use_sim_time else time.time_ns()

    def take_all(self, entries: list[_Topic] | None = None) -> int:
        """Take every queued message of ``entries`` (default: all subscriptions)."""
        n = 0
        record = self.file.record
        for entry in self._subs if entries is None else entries:
            handle, msg_type = entry.sub.handle, entry.sub.msg_type
            channel = entry.channel
            while True:
                taken = handle.take_message(msg_type, True)
                if taken is None:
                    break
                data = taken[0]
                if entry.is_clock and self._use_sim_time:
                    self._sim_time_ns = header_stamp_ns(data) or self._sim_time_ns
                if channel is None:
                    channel = self._register(entry)
                t_ns = self._now_ns()
                record(channel, data, t_ns)
                if entry.hook is not None:
                    entry.hook(data, t_ns)
                n += 1
        return n

    def close(self) -> None:
        """Register the channels of topics that never got a message (so the file lists them)."""
        for entry in self._subs:
            if entry.channel is None:
                self._register(entry)
        self._wait_set = None
        self.node.destroy_node()


def recorded_namespace(reader) -> str:
    """The graph namespace a recording was made in ('' for the root), from an mcap reader."""
    for record in reader.iter_metadata():
        if record.name == APHI_METADATA:
            return normalize_namespace(record.metadata.get("namespace", ""))
    return ""


def expected_topics(contract_file: str | Path) -> dict[str, tuple[str, bool, bool]]:
    """topic -> (type, reliable, transient local) of every topic of a topic contract (aphi_msgs_doc format)."""
    from aphi_msgs_doc.contract import load_contract

    return {name: (spec.type, spec.reliability == "reliable", spec.durability == "transient_local")
            for name, spec in load_contract(contract_file).expected().items()}


def scene_params(params_files: list[str | Path]):
    """(RobotParams, WorldParams) from the graph's parameter files (their ``/**`` sections)."""
    from aphi_base.config_reader import load_merged
    from aphi_base.params import robot_from_params, world_from_params

    shared = [f for f in params_files if "/**" in (_top_keys(f))]
    merged = load_merged(shared)
    return (robot_from_params(merged, "recorder --params-file"),
            world_from_params(merged, "recorder --params-file"))


def _top_keys(path: str | Path) -> set:
    from aphi_base.config_reader import safe_load

    with open(path, encoding="utf-8") as fh:
        doc = safe_load(fh)
    return set(doc) if isinstance(doc, dict) else set()


def record(out: str | Path, *, namespace: str = "", **options) -> int:
    """Record until SIGINT/SIGTERM (or ``duration`` wall seconds) into the MCAP file ``out``;
    return the message count.  ``options``: those of :func:`serve`."""
    mcap_file = McapFile(out)
    mcap_file.add_metadata(APHI_METADATA, {"namespace": normalize_namespace(namespace)})
    n = serve(mcap_file, ready=f"recorder: recording to {mcap_file.path}", node_name=RECORDER_NODE,
              namespace=namespace, **options)
    return n


def serve(sink, *, ready: str, node_name: str = RECORDER_NODE, include: str | None = None,
          exclude: str | None = None, use_sim_time: bool = False, discovery_period: float = 0.2,
          duration: float | None = None, expect: str | Path | None = None,
          params_files: list[str | Path] | None = None, marker_period_s: float = 0.1,
          batch_s: float = BATCH_S, namespace: str = "", channels_up_front: bool = False) -> int:
    """Take the graph's messages into ``sink`` (an :class:`McapFile`, or anything with its
    ``channel`` / ``write`` / ``record`` / ``close``) until SIGINT/SIGTERM or ``duration`` wall
    seconds; log ``ready`` once subscribed; return the message count.

    ``expect``: a topic contract whose topics are subscribed at once, with their documented
    type and reliability, so that nothing published from the first sample on is missed.
    ``params_files``: the graph's parameter files; given, /tf, /tf_static and the markers are
    derived (:class:`aphi.tools.scene_writer.SceneWriter`).  ``channels_up_front``: see
    :class:`Recorder`; ``sink.start()`` is called once the recorder has subscribed (and those
    channels exist), before ``ready`` is logged.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}

    def on_signal(signum, frame):  # noqa: ARG001
        stop["flag"] = True

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    recorder = None
    try:
        scene = None
        if params_files:
            from aphi.tools.scene_writer import SceneWriter
            from aphi_ros.tf_live import tf2_module

            robot, world = scene_params(params_files)
            scene = SceneWriter(sink, robot, world, int(marker_period_s * 1e9),
                                derive_tf=tf2_module() is None)  # else the nodes broadcast /tf
        expected = expected_topics(expect) if expect is not None else None
        recorder = Recorder(sink, include=include, exclude=exclude, use_sim_time=use_sim_time,
                            expected=expected, log=log, scene=scene, batch_s=batch_s,
                            namespace=namespace, node_name=node_name,
                            channels_up_front=channels_up_front)
        recorder.discover()
        sink.start()
        log(ready)
        t_end = None if duration is None else time.monotonic() + duration
        next_discovery = time.monotonic() + discovery_period
        while not stop["flag"] and (t_end is None or time.monotonic() < t_end):
            recorder.spin_once(0.05)
            if time.monotonic() >= next_discovery:
                recorder.discover()
                next_discovery = time.monotonic() + discovery_period
        # Take what the middleware still holds (the launcher stops the nodes first).
        drain_end = time.monotonic() + DRAIN_LIMIT_S
        while time.monotonic() < drain_end and recorder.spin_once(0.1) > 0:
            pass
    finally:
        if recorder is not None:
            recorder.close()
        sink.close()
        rclpy.try_shutdown()
    log(f"{node_name}: wrote {sink.message_count} messages on {len(sink.topics)} "
        f"topics to {getattr(sink, 'path', sink)} ({recorder.waits if recorder else 0} wake-ups)")
    return sink.message_count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="aphi-recorder", description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="the .mcap file to write")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain (default: ROS_DOMAIN_ID)")
    parser.add_argument("--use-sim-time", action="store_true", help="log times from /clock")
    parser.add_argument("--include", help="record only topics matching this regex")
    parser.add_argument("--exclude", help="do not record topics matching this regex")
    parser.add_argument("--discovery-period", type=float, default=0.2, help="seconds")
    parser.add_argument("--duration", type=float, default=None, help="stop after S wall seconds")
    parser.add_argument("--expect", default=None, metavar="TOPICS_YAML",
                        help="subscribe to the topics of this contract from the start")
    parser.add_argument("--params-file", action="append", default=[], metavar="YAML",
                        help="the graph's parameter files: derive /tf, /tf_static and the markers")
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="the graph's namespace: record its topics only")
    parser.add_argument("--batch-period", type=float, default=BATCH_S, metavar="S",
                        help="wall seconds a wake-up waits to take a batch (0: take at once)")
    parser.add_argument("--marker-period", type=float, default=0.1, metavar="S",
                        help="simulated seconds between two MarkerArray messages")
    args = parser.parse_args(argv)
    if args.marker_period <= 0:
        parser.error(f"--marker-period must be > 0 s (got {args.marker_period})")
    if not 0 <= args.batch_period <= 0.05:
        parser.error(f"--batch-period must be in 0..0.05 s (got {args.batch_period})")
    ros_env.apply_ros_env(args.domain_id)
    record(args.out, include=args.include, exclude=args.exclude,
           use_sim_time=args.use_sim_time, discovery_period=args.discovery_period,
           duration=args.duration, expect=args.expect, params_files=args.params_file,
           marker_period_s=args.marker_period, batch_s=args.batch_period,
           namespace=args.namespace)
    return 0


if __name__ == "__main__":
    sys.exit(main())
