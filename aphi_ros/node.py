"""What every aphi node shares: parameters from the schema and the config YAML, topic names and QoS, main().

Parameters.  Each node declares the parameters of the schema (``config/schema/``,
:mod:`aphi_base.schema`) named by its ``SECTIONS`` (dotted prefixes: ``robot``, ``nmpc.T_s``, ...),
each with a typed ``ParameterDescriptor`` built from its entry (description with the unit, range,
additional constraints, read_only); the packaged ``config/*.yaml`` values are the defaults, so
``--ros-args --params-file FILE`` and ``-p`` override them.  The values given are validated by the
schema (ConfigError naming the key) and then by :meth:`AphiNode.build`, which hands the nested
``ros__parameters`` mapping to the core's ``*_from_params``.  An override inside a section the node
reads that is no parameter of the schema is an error too (a typo must not be ignored silently).
At runtime (the ros2/demos set_parameters_callback pattern) the on-set callback only validates
(read-only parameters are refused with the reason, a new value must pass the schema and ``build``
on the would-be set) and the post-set callback applies (:meth:`AphiNode.apply_live`).
``use_sim_time`` is the node's ``USE_SIM_TIME``: set when not given, an error when given otherwise.
"""
from __future__ import annotations

import array
from collections import Counter
import os
import signal
import sys
import time
from pathlib import Path
from typing import Mapping

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.clock import ClockType
from rclpy.time import Time as RosTime
from rclpy.time_source import TimeSource
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from aphi_base.config_reader import config_dir, flatten, packaged_parameters, unflatten
from aphi_base.errors import AphiError, ConfigError
from aphi_base.schema import Entry, Schema, load_schema
from aphi_msgs_doc.contract import CONTRACT, TOPICS, node_fqn, relative_name
from aphi_ros import rt_setup
from aphi_ros.matching import GATE_KEYS, MatchedPublisher, expected_peers


T = TOPICS
"""The topic names by id (aphi_msgs_doc/topics.yaml is their one source)."""
RT_KEYS = ("sim.mode", "realtime")
"""Declared by every node: its process's real-time settings in realtime mode (aphi_ros/rt_setup.py)."""

MODES = ("lockstep", "realtime")

def qos(topic: str) -> QoSProfile:
    """The publisher QoS of ``topic`` from topics.yaml."""
    reliability, depth, durability = CONTRACT.qos(topic)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if durability == "transient_local"
                      else DurabilityPolicy.VOLATILE,
                      reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT)


def sub_qos(topic: str) -> QoSProfile:
    """Subscriber QoS: the publisher's reliability and depth; transient local only on the latched
    state topics (rate ``event``: the newest value on joining), volatile on streams, so that any
    publisher (``ros2 topic pub``, a test) matches the nodes' readers."""
    p = qos(topic)
    if CONTRACT.rate(topic) != "event":
        p.durability = DurabilityPolicy.VOLATILE
    return p


def packaged_defaults(node_name: str) -> dict:
    """The merged ``ros__parameters`` of the packaged config files for ``node_name`` ('/**' + node)."""
    return packaged_parameters(node_name)


def _merge(dst: dict, src: Mapping) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping):
            _merge(dst.setdefault(k, {}), v)
        else:
            dst[k] = v


def _plain(value):
    if isinstance(value, (array.array, tuple)):
        return list(value)
    if isinstance(value, list):
        return list(value)
    return value


ROS_TYPES = {"bool": Parameter.Type.BOOL, "integer": Parameter.Type.INTEGER, "double": Parameter.Type.DOUBLE,
             "string": Parameter.Type.STRING, "integer_array": Parameter.Type.INTEGER_ARRAY,
             "double_array": Parameter.Type.DOUBLE_ARRAY, "string_array": Parameter.Type.STRING_ARRAY}
"""Schema type -> ROS parameter type."""


def descriptor(entry: Entry, keys=None) -> ParameterDescriptor:
    """The ROS descriptor of a schema entry: type, description with the unit, the inclusive range of a
    scalar with two bounds, every other validation as text (the custom rules that run on ``keys``,
    the node's parameters), read_only.  (ROS ranges are inclusive: a strict bound is given as the
    inclusive range and enforced by the node, its text says so.)"""
    d = ParameterDescriptor(name=entry.name, type=ROS_TYPES[entry.type].value,
                            description=f"{entry.description.rstrip('.')} [{entry.unit}]",
                            additional_constraints=entry.constraints(keys), read_only=entry.read_only)
    r = entry.range()
    if r is not None and entry.type == "double":
        d.floating_point_range = [FloatingPointRange(from_value=r[0], to_value=r[1], step=0.0)]
    elif r is not None:
        d.integer_range = [IntegerRange(from_value=r[0], to_value=r[1], step=1)]
    return d


def _given(p: Parameter, entry: Entry):
    """The value of an override for ``entry`` as plain Python (an empty YAML list arrives NOT_SET)."""
    if p.type_ == Parameter.Type.NOT_SET:
        return [] if entry.is_array else None
    return _plain(p.value)


class AphiNode(Node):
    """Base class: parameter declaration from the schema, validation and the live-change callbacks.

    Subclasses set ``NAME``, ``SECTIONS`` (dotted prefixes of the schema: the node declares every
    parameter under them; those whose entry says ``read_only: false`` may change at runtime),
    ``USE_SIM_TIME`` and implement :meth:`build` (nested params -> config, pure, raises
    ConfigError) and optionally :meth:`apply_live`.
    """

    NAME = ""
    SECTIONS: tuple = ()
    USE_SIM_TIME = True
    """True: the node runs on the simulator's /clock; False: the node is the clock (the simulator)."""
    CLOCK_POLLED = False
    """True: no period of the node waits for /clock (it is driven by its data), so its sim-time
    source reads /clock from a :class:`aphi_ros.polled.PolledReader` that the node takes from once
    per period (:meth:`poll_clock`) instead of an executor delivery of every /clock."""

    def __init__(self, **kwargs) -> None:
        super().__init__(self.NAME, **kwargs)
        self.finished = False
        self.rejected: Counter = Counter()
        """Messages that did not convert, by what they are (:meth:`decode`)."""
        self.exit_code = 0
        src = source(self.NAME)
        self._use_sim_time(src)
        full = load_schema()
        self.schema: Schema = full.select(self.declared_sections())
        overrides = dict(getattr(self, "_parameter_overrides", {}))
        read = {p.split(".")[0] for p in self.SECTIONS}
        for name, p in overrides.items():
            if name not in full and name.split(".")[0] in read:
                raise ConfigError(src, name, _plain(p.value),
                                  f"a known parameter (no such key in the '{name.split('.')[0]}' section)")
        packaged = flatten(packaged_parameters(self.NAME))
        self.schema = self.schema.instantiate([*packaged, *overrides])  # named maps: the NAMEs given
        given: dict = {}
        for entry in self.schema:
            if entry.name in overrides:
                given[entry.name] = _given(overrides[entry.name], entry)
            elif entry.name in packaged:
                given[entry.name] = packaged[entry.name]
            elif entry.optional:
                continue
            else:
                raise ConfigError(str(config_dir()), entry.name, "<missing>", f"a packaged value for node '{self.NAME}'")
        self._flat = self.schema.validate(given, src)
        self._declare(self._flat)
        self.params = unflatten(self._flat)
        self.config = self.build(self.params)
        self._pending = None
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

    @classmethod
    def declared_sections(cls) -> tuple:
        """The schema prefixes the node declares: its ``SECTIONS``, the matching rule's
        :data:`aphi_ros.matching.GATE_KEYS` (read by :meth:`publisher`) and :data:`RT_KEYS`."""
        return tuple(cls.SECTIONS) + tuple(k for k in GATE_KEYS + RT_KEYS if k not in cls.SECTIONS)

    def _declare(self, values: Mapping) -> None:
        """Declare every parameter typed as its schema entry says.  (rclpy's declare_parameter infers
        the type from the value, and an empty list is a BYTE_ARRAY to it: an empty string array such
        as ``faults: []`` could not be declared statically typed; hence the typed Parameter objects.)"""
        params = [Parameter(n, ROS_TYPES[self.schema[n].type], v) for n, v in values.items()]
        self._declare_parameter_common(params, {n: descriptor(self.schema[n], values) for n in values})

    def _use_sim_time(self, src: str) -> None:
        given = getattr(self, "_parameter_overrides", {}).get("use_sim_time")
        if given is not None and given.type_ != Parameter.Type.NOT_SET:
            if given.value is not self.USE_SIM_TIME:
                raise ConfigError(src, "use_sim_time", given.value, self._sim_time_expected())
        elif self.get_parameter("use_sim_time").value is not self.USE_SIM_TIME:
            self.set_parameters([Parameter("use_sim_time", value=self.USE_SIM_TIME)])

    def _sim_time_expected(self) -> str:
        if self.USE_SIM_TIME:
            return f"true ({self.NAME} runs on the simulator's /clock: use_sim_time must be true)"
        return f"false (the {self.NAME} is the clock, it publishes /clock: use_sim_time must be false)"

    # ------------------------------------------------------------------ to override
    def build(self, params: Mapping):
        """Nested parameters -> the node's configuration (pure; raises ConfigError)."""
        raise NotImplementedError

    def on_exit(self) -> None:
        """Called once when the spin loop ends normally (end of run, SIGINT, SIGTERM), before the
        node is destroyed; publish what must not be lost here."""

    def apply_live(self, config) -> None:
        """Take a validated configuration with changed live parameters into use (post-set)."""
        self.config = config

    # ------------------------------------------------------------------ helpers
    def publisher(self, msg_type, topic: str):
        """A publisher with the contract's QoS, on the topic's name relative to the node's namespace
        (``/aphi/sim/imu`` -> ``aphi/sim/imu``), and no QoS-event handlers (each handler is one more
        entity in every executor wait, which is what bounds the lockstep rate of an rclpy graph).
        Its first message waits until the topic's contract peers that the graph lists are matched
        (:class:`aphi_ros.matching.MatchedPublisher`)."""
        pub = self.create_publisher(msg_type, relative_name(topic), qos(topic),
                                    event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        if not self._flat["sim.wait_for_graph"]:
            return pub
        return MatchedPublisher(pub, relative_name(topic), lambda: self._peers(topic),
                                lambda text: self.get_logger().error(text))

    def expected_peers(self) -> dict[str, tuple[frozenset, frozenset]]:
        """{topic: (publishers, subscribers)} the contract expects in this node's graph
        (:func:`aphi_ros.matching.expected_peers` of its ``sim.*`` and ``nmpc.controller``)."""
        f = self._flat
        return expected_peers(CONTRACT, controller=f["nmpc.controller"], graph_nodes=f["sim.graph_nodes"],
                              recorder=f["sim.wait_for_recorder"], namespace=self.get_namespace(), node=self.NAME)

    def _peers(self, topic: str) -> tuple[frozenset, frozenset]:
        """(the subscribers the contract expects on ``topic``, those the graph lists now)."""
        listed = frozenset(node_fqn(i.node_name, i.node_namespace)
                           for i in self.get_subscriptions_info_by_topic(relative_name(topic)))
        return self.expected_peers().get(relative_name(topic), (frozenset(), frozenset()))[1], listed

    def subscription(self, msg_type, topic: str, callback, raw: bool = False):
        """A subscription with the contract's QoS (see :meth:`publisher`).

        ``raw``: the callback gets the serialized bytes (parsed with the ``*_from_cdr`` fast paths of
        aphi_ros.conversions) instead of an rclpy message object, which is several times cheaper
        to take than to deserialize into Python objects."""
        return self.create_subscription(msg_type, relative_name(topic), callback, sub_qos(topic), raw=raw,
                                        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """rclpy's, with each delivery counted by topic while :data:`STATS_ENV` is set.

        /clock (a node on sim time): one raw subscription per node however many callbacks take
        it (:meth:`_shared_clock`): the time source's (``use_sim_time``) and the node's own, which
        were two deliveries of every period before."""
        if self.USE_SIM_TIME and topic.lstrip("/") == T.clock.lstrip("/"):
            return self._shared_clock(msg_type, callback, kwargs.get("raw", False))
        if os.environ.get(STATS_ENV):
            callback = _counting(callback, topic, self._delivery_counts())
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)

    def polled(self, msg_type, topic: str, name: str | None = None):
        """A :class:`aphi_ros.polled.PolledReader` on ``topic`` (contract QoS, as :meth:`subscription`;
        ``name``: the name to subscribe, default the topic's name relative to the namespace); its
        messages taken are counted apart from the executor's deliveries (``polled_by_topic``)."""
        from aphi_ros.polled import PolledReader

        counts = self._counter("_polled") if os.environ.get(STATS_ENV) else None
        reader = PolledReader(self, msg_type, relative_name(topic) if name is None else name, sub_qos(topic), counts)
        self.__dict__.setdefault("_polled_readers", []).append(reader)
        return reader

    def poll_clock(self) -> None:
        """With :attr:`CLOCK_POLLED`: take the /clock messages that have arrived and hand the
        newest to the sim-time source (and any other /clock handler); nothing otherwise."""
        reader = self.__dict__.get("_clock_reader")
        if reader is not None:
            taken = reader.take()
            if taken:
                for handler in self._clock_handlers:
                    handler(taken[-1])

    def destroy_node(self):
        """rclpy's, after the node's polled readers (they live on its handle)."""
        for reader in self.__dict__.pop("_polled_readers", []):
            reader.destroy()
        self.__dict__.pop("_clock_reader", None)
        return super().destroy_node()

    def _shared_clock(self, msg_type, callback, raw: bool):
        """The node's one /clock subscription (raw, the contract's QoS), created on the first call;
        ``callback`` is called on every delivery after the earlier ones (the time source first: it
        is attached in Node.__init__), with the bytes if ``raw``, else the message.  The same
        Subscription is returned to every caller."""
        state = self.__dict__
        handlers = state.setdefault("_clock_handlers", [])
        handlers.append(callback if raw else _deserializing(callback, msg_type))
        if self.CLOCK_POLLED:
            if state.get("_clock_reader") is None:
                state["_clock_reader"] = self.polled(msg_type, T.clock, name=T.clock)
            return state["_clock_reader"]
        if state.get("_clock_sub") is None:
            def on_clock(data) -> None:
                for handler in handlers:
                    handler(data)

            if os.environ.get(STATS_ENV):
                on_clock = _counting(on_clock, T.clock, self._delivery_counts())
            state["_clock_sub"] = super().create_subscription(
                msg_type, T.clock, on_clock, sub_qos(T.clock), raw=True,
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        return state["_clock_sub"]

    def _delivery_counts(self) -> Counter:
        return self._counter("_deliveries")

    def _counter(self, key: str) -> Counter:
        counts = self.__dict__.get(key)
        if counts is None:
            counts = self.__dict__[key] = Counter()
        return counts

    def run_stats(self) -> dict:
        """What the node reports at exit with :data:`STATS_ENV` set, beside its CPU and deliveries:
        its ``counters`` (a dict, or a property giving one), if it has them."""
        counters = getattr(self, "counters", None)
        return {"counters": dict(counters)} if isinstance(counters, dict) else {}

    def param(self, dotted: str):
        return self._flat[dotted]

    def decode(self, what: str, decoder, data, *args):
        """``decoder(data, *args)``, or None for a message that does not convert (non-finite values,
        wrong frame or length): counted in ``rejected[what]`` and logged (throttled) with the reason."""
        try:
            return decoder(data, *args)
        except ValueError as e:
            self.rejected[what] += 1
            self.get_logger().warning(f"rejected {what}: {e}", throttle_duration_sec=1.0)
            return None

    def _coerce_parameters(self, params: list) -> list:
        """Pre-set: an integer given for a double (``ros2 param set ... 1``) becomes that double, an
        empty list the schema's array type; everything else is left to the checks that follow."""
        out = []
        for p in params:
            entry = self.schema.entries.get(p.name)
            if entry is not None and p.type_ != Parameter.Type.NOT_SET:
                value = _plain(p.value)
                if entry.type == "double" and p.type_ == Parameter.Type.INTEGER:
                    p = Parameter(p.name, Parameter.Type.DOUBLE, float(value))
                elif entry.type == "double_array" and p.type_ == Parameter.Type.INTEGER_ARRAY:
                    p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in value])
                elif entry.is_array and isinstance(value, (list, bytes)) and len(value) == 0:
                    p = Parameter(p.name, ROS_TYPES[entry.type], [])
            out.append(p)
        return out

    def _on_set_parameters(self, params) -> SetParametersResult:
        """On-set: validate only (read-only, the schema, then build() on the would-be set)."""
        would = dict(self._flat)
        changed = False
        for p in params:
            if p.name == "use_sim_time":
                if p.value is not self.USE_SIM_TIME:
                    return SetParametersResult(successful=False, reason=f"use_sim_time = {p.value!r}: expected "
                                                                        f"{self._sim_time_expected()}")
                continue
            entry = self.schema.entries.get(p.name)
            if entry is None:
                return SetParametersResult(successful=False, reason=f"unknown parameter '{p.name}'")
            if entry.read_only:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}' is read-only while {self.NAME} runs: "
                                                  f"set it at start (--params-file or -p)")
            would[p.name] = _plain(p.value)
            changed = True
        if not changed:
            return SetParametersResult(successful=True)
        try:
            flat = self.schema.validate(would, source(self.NAME))
            config = self.build(unflatten(flat))
        except (ConfigError, ValueError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        self._pending = (params, flat, config)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params) -> None:
        """Post-set: take the set validated by the on-set callback into use."""
        pending, self._pending = self._pending, None
        if pending is not None and pending[0] is params:
            _, flat, config = pending
        else:  # not validated by our on-set callback (none of our parameters, or another caller)
            mine = {p.name: _plain(p.value) for p in params if p.name in self.schema.entries}
            if not mine:
                return
            flat = self.schema.validate({**self._flat, **mine}, source(self.NAME))
            config = self.build(unflatten(flat))
        self._flat = flat
        self.params = unflatten(flat)
        self.apply_live(config)

    def sim_mode(self, params: Mapping) -> str:
        """``sim.mode`` (validated by the schema)."""
        return params["sim"]["mode"]


def source(node_name: str) -> str:
    return f"parameters of node '{node_name}'"


EXECUTORS = ("events", "single")


def make_executor():
    """rclpy's EventsExecutor (experimental in Jazzy; about 3x less CPU per delivered message than
    the SingleThreadedExecutor: 57 vs 166 us for a WrenchStamped here), or the SingleThreadedExecutor
    with ``APHI_EXECUTOR=single``."""
    choice = os.environ.get("APHI_EXECUTOR", "") or "events"
    if choice not in EXECUTORS:
        raise ValueError(f"APHI_EXECUTOR={choice!r}: expected one of {EXECUTORS}")
    if choice == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


PROFILE_ENV = "APHI_PROFILE_DIR"
"""If set, every node profiles its spin loop with cProfile (CPU time) and writes DIR/NAME.prof at exit."""


STATS_ENV = "APHI_STATS_DIR"
"""If set, every node counts its message deliveries by topic and writes DIR/NAME.json at exit
(:func:`write_stats`: CPU seconds, deliveries, :meth:`AphiNode.run_stats`); ``aphi bench --graph``."""


def _counting(callback, topic: str, counts: Counter):
    """``callback`` counting its calls in ``counts[topic]``."""
    def counted(msg):
        counts[topic] += 1
        return callback(msg)

    return counted


def _deserializing(callback, msg_type):
    """``callback`` taking the serialized bytes of a ``msg_type`` message (deserialized for it;
    a Clock is built from its stamp, several times cheaper than rclpy's deserialization)."""
    from rosgraph_msgs.msg import Clock

    if msg_type is Clock:
        from builtin_interfaces.msg import Time as TimeMsg

        from aphi_ros.conversions import stamp_from_cdr  # Clock's CDR is a header's stamp

        source = getattr(callback, "__self__", None)
        if type(source) is TimeSource and hasattr(source, "_associated_clocks"):
            return _sim_time_setter(source, stamp_from_cdr)

        def from_stamp(data):
            sec, nanosec = divmod(stamp_from_cdr(data), 1_000_000_000)
            return callback(Clock(clock=TimeMsg(sec=sec, nanosec=nanosec)))

        return from_stamp
    from rclpy.serialization import deserialize_message

    def deserialized(data):
        return callback(deserialize_message(data, msg_type))

    return deserialized


def _sim_time_setter(source, stamp_from_cdr):
    """The sim-time source's handler of /clock bytes: what ``TimeSource.clock_callback`` does
    with the message (the time of every associated clock set to the stamp), from the stamp
    itself, without building the Clock message and its Time for it (rclpy 4, Jazzy)."""
    def set_time(data):
        t = RosTime(nanoseconds=stamp_from_cdr(data), clock_type=ClockType.ROS_TIME)
        source._last_time_set = t
        for clock in source._associated_clocks:
            clock.set_ros_time_override(t)

    return set_time


def write_stats(node: "AphiNode", cpu_spin_s: float | None) -> None:
    """DIR/NAME.json (DIR: :data:`STATS_ENV`): process CPU seconds (all, and of the spin loop;
    None for a node sharing its process, ``cpu_spin_s`` None: :func:`write_process_stats`), the
    deliveries by topic and the node's :meth:`~AphiNode.run_stats`."""
    counts, polled = node._delivery_counts(), node._counter("_polled")
    _write_json(node.NAME, {"node": node.NAME, "cpu_s": None if cpu_spin_s is None else time.process_time(),
                            "cpu_spin_s": cpu_spin_s, "deliveries": sum(counts.values()),
                            "deliveries_by_topic": dict(counts), "polled": sum(polled.values()),
                            "polled_by_topic": dict(polled), **node.run_stats()})


def write_process_stats(name: str, cpu_spin_s: float) -> None:
    """DIR/NAME.json of a process running several nodes: its CPU seconds (all, and of the spin loop)."""
    _write_json(name, {"node": name, "cpu_s": time.process_time(), "cpu_spin_s": cpu_spin_s})


def _write_json(name: str, stats: dict) -> None:
    import json

    directory = Path(os.environ[STATS_ENV])
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{name}.json").write_text(json.dumps(stats, indent=1, default=str) + "\n")


def _profiler():
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    Path(os.environ[PROFILE_ENV]).mkdir(parents=True, exist_ok=True)
    prof = cProfile.Profile(time.process_time)  # CPU time: wall time here is mostly waiting
    prof.enable()
    return prof


SPIN_CHECK_S = 0.1
"""Wall period (s, steady clock) of the spin loop's check for the end: ``node.finished``, a signal."""


def spin_until_finished(executor, node: AphiNode, stop: list) -> None:
    """Spin until ``node`` is finished, a signal has been noted in ``stop`` or the context ends.

    The executor's own loop (``spin_until_future_complete``: the EventsExecutor dispatches in
    C++, some 15 us of CPU less per delivery than a Python loop of ``spin_once``,
    docs/GRAPH_COST.md) runs until a future completes; a steady timer of the node checks every
    :data:`SPIN_CHECK_S` whether the loop must end and completes it.  (A signal's Python handler
    runs in this thread between callbacks: it completes the future at once, as the loop of
    ``spin_once`` stopped after the callback a signal came in; the timer bounds how long a signal
    waits when no message comes.)"""
    from rclpy.clock import Clock as RosClock, ClockType
    from rclpy.task import Future

    done = Future()

    def check() -> None:
        if (node.finished or stop or not rclpy.ok()) and not done.done():
            done.set_result(True)

    timer = node.create_timer(SPIN_CHECK_S, check, clock=RosClock(clock_type=ClockType.STEADY_TIME))
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def on_signal(signum, frame) -> None:  # the caller's handler, then the loop ends after this callback
        handler = previous[signum]
        if callable(handler):
            handler(signum, frame)
        check()

    for sig in previous:
        signal.signal(sig, on_signal)
    try:
        while rclpy.ok() and not node.finished and not stop:
            executor.spin_until_future_complete(done, timeout_sec=1.0)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        node.destroy_timer(timer)


def run_node(cls, args=None) -> int:
    """The Jazzy main(): init, construct, spin until done, clean up; exit 1 on bad parameters.

    SIGINT and SIGTERM end the spin loop between two callbacks (the node's own handler, not
    rclpy's: rclpy's shuts the context down under a running callback, whose next publish then
    fails with "publisher's context is invalid"); a second signal interrupts at once."""
    rc = 0
    node = None
    stop = []

    def on_signal(signum, frame):  # noqa: ARG001
        if stop:
            raise KeyboardInterrupt
        stop.append(signum)

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        node = cls()
        rt_setup.for_node(node)  # realtime mode: SCHED_FIFO, affinity, memory locking (realtime.*)
        executor = make_executor()
        executor.add_node(node)
        profile = _profiler()
        cpu0 = time.process_time()
        spin_until_finished(executor, node, stop)
        if rclpy.ok():
            node.on_exit()
            executor.spin_once(timeout_sec=0.05)  # let the last messages go out
        if os.environ.get(STATS_ENV):
            write_stats(node, time.process_time() - cpu0)
        if profile is not None:
            profile.disable()
            profile.dump_stats(str(Path(os.environ[PROFILE_ENV]) / f"{cls.NAME}.prof"))
        rc = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, AphiError, ValueError, TypeError) as e:
        print(f"[{cls.NAME}] error: invalid parameters: {e}", file=sys.stderr, flush=True)
        rc = 1
    except Exception as e:  # rcl errors (unparsable parameter file, ...)
        print(f"[{cls.NAME}] error: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
        rc = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if rc:
        sys.exit(rc)
    return 0
