"""What every aphi node shares: parameters from the config YAML, topic names and QoS, main().

Parameters.  Each node declares the dotted names of the config sections it uses (``robot.mass``,
``nmpc.T_s``, ...) with the packaged ``config/*.yaml`` values as defaults, so
``--ros-args --params-file FILE`` overrides them.  The declared values are unflattened into the
nested ``ros__parameters`` mapping and handed to the core's ``*_from_params`` (:meth:`AphiNode.build`),
whose ConfigError names the key.  An override inside a declared section that the node does not know
is an error too (a typo must not be ignored silently).  At runtime only the node's ``LIVE``
prefixes may change; a change is re-validated by :meth:`build` on the would-be set and rejected with
the reason, and every other parameter is rejected as read-only.
"""
from __future__ import annotations

import array
import os
import signal
import sys
import time
from pathlib import Path
from typing import Mapping

import rclpy
import yaml
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from aphi_base.config_reader import CONFIG_FILES, config_dir, flatten, unflatten
from aphi_base.errors import AphiError, ConfigError
from aphi_msgs_doc.contract import load_contract


# Topic names (the contract test checks them against aphi_msgs_doc/topics.yaml).
CLOCK = "/clock"
IMU = "/aphi/sim/imu"
MOCAP = "/aphi/sim/mocap/pose"
FT_RAW = "/aphi/sim/ft/wrench"
TRUTH_ODOM = "/aphi/sim/truth/odometry"
TRUTH_WRENCH = "/aphi/sim/truth/contact_wrench"
ROTOR_CMD = "/aphi/rotorcraft/command"
ROTOR_MEAS = "/aphi/rotorcraft/measured"
POM_ODOM = "/aphi/pom/odometry"
POM_ACCEL = "/aphi/pom/accel"
CONTACT = "/aphi/ft_bridge/contact_wrench"
DESIRED = "/aphi/maneuver/desired"
REFERENCE = "/aphi/admittance/reference"
PREDICTION = "/aphi/nmpc/prediction"
DIAGNOSTICS = "/diagnostics"

MODES = ("lockstep", "realtime")
SIM_DEFAULTS = {"sim": {"mode": "lockstep"}}

_CONTRACT = load_contract()


def qos(topic: str) -> QoSProfile:
    """The publisher QoS of ``topic`` from topics.yaml."""
    reliability, depth = _CONTRACT.qos(topic)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, durability=DurabilityPolicy.VOLATILE,
                      reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT)


def sub_qos(topic: str) -> QoSProfile:
    """Subscriber QoS: reliable on reliable topics (lossless lockstep), best effort otherwise."""
    return qos(topic)


def packaged_defaults(node_name: str) -> dict:
    """The merged ``ros__parameters`` of the packaged config files for ``node_name`` ('/**' + node)."""
    merged: dict = {}
    for fname in CONFIG_FILES:
        p = Path(config_dir()) / fname
        if not p.is_file():
            continue
        with open(p) as f:
            doc = yaml.safe_load(f) or {}
        for key in ("/**", node_name, f"/{node_name}"):
            section = doc.get(key)
            if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
                _merge(merged, section["ros__parameters"])
    return merged


def _merge(dst: dict, src: Mapping) -> None:
    for k, v in src.items():
        if isinstance(v, Mapping):
            _merge(dst.setdefault(k, {}), v)
        else:
            dst[k] = v


def _select(nested: Mapping, prefix: str) -> dict:
    """The flat parameters of ``nested`` under the dotted ``prefix`` (a section or one key)."""
    flat = flatten(nested)
    return {k: v for k, v in flat.items() if k == prefix or k.startswith(prefix + ".")}


def _plain(value):
    if isinstance(value, (array.array, tuple)):
        return list(value)
    if isinstance(value, list):
        return list(value)
    return value


class AphiNode(Node):
    """Base class: parameter declaration, validation and the live-change callback.

    Subclasses set ``NAME``, ``SECTIONS`` (dotted prefixes read from the packaged config),
    ``OWN_DEFAULTS`` (nested defaults of the node's own parameters), ``LIVE`` (prefixes that may
    change at runtime) and implement :meth:`build` (nested params -> config, pure, raises
    ConfigError) and optionally :meth:`apply_live`.
    """

    NAME = ""
    SECTIONS: tuple = ()
    OWN_DEFAULTS: Mapping = {}
    LIVE: tuple = ()
    OWNED: tuple = ()
    """Top-level sections of OWN_DEFAULTS that only this node reads (unknown keys there are errors)."""
    USE_SIM_TIME = True

    def __init__(self, **kwargs) -> None:
        overrides = list(kwargs.pop("parameter_overrides", []))
        overrides.append(Parameter("use_sim_time", value=self.USE_SIM_TIME))
        super().__init__(self.NAME, parameter_overrides=overrides, **kwargs)
        self.finished = False
        self.exit_code = 0
        defaults = packaged_defaults(self.NAME)
        flat: dict = {}
        for prefix in self.SECTIONS:
            sel = _select(defaults, prefix)
            if not sel:
                raise ConfigError(str(config_dir()), prefix, "<missing>", "a packaged default")
            flat.update(sel)
        flat.update(flatten(self.OWN_DEFAULTS))
        owned = {p for p in self.SECTIONS if "." not in p} | set(self.OWNED)
        for name in getattr(self, "_parameter_overrides", {}):
            if name not in flat and name != "use_sim_time" and name.split(".")[0] in owned:
                raise ConfigError(source(self.NAME), name, "<unknown>",
                                  f"a known parameter (no such key in the '{name.split('.')[0]}' section)")
        for name, value in flat.items():
            self.declare_parameter(name, value, ParameterDescriptor(dynamic_typing=True))
        self._flat = {n: _plain(self.get_parameter(n).value) for n in flat}
        self.params = unflatten(self._flat)
        self.config = self.build(self.params)
        self.add_on_set_parameters_callback(self._on_set_parameters)

    # ------------------------------------------------------------------ to override
    def build(self, params: Mapping):
        """Nested parameters -> the node's configuration (pure; raises ConfigError)."""
        raise NotImplementedError

    def on_exit(self) -> None:
        """Called once when the spin loop ends normally (end of run, SIGINT, SIGTERM), before the
        node is destroyed; publish what must not be lost here."""

    def apply_live(self, config) -> None:
        """Take a validated configuration with changed LIVE parameters into use."""
        self.config = config

    # ------------------------------------------------------------------ helpers
    def publisher(self, msg_type, topic: str):
        """A publisher with the contract's QoS and no QoS-event handlers (each handler is one more
        entity in every executor wait, which is what bounds the lockstep rate of an rclpy graph)."""
        return self.create_publisher(msg_type, topic, qos(topic),
                                     event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))

    def subscription(self, msg_type, topic: str, callback, raw: bool = False):
        """A subscription with the contract's QoS (see :meth:`publisher`).

        ``raw``: the callback gets the serialized bytes (parsed with the ``*_from_cdr`` fast paths of
        aphi_ros.conversions) instead of an rclpy message object, which is several times cheaper
        to take than to deserialize into Python objects."""
        return self.create_subscription(msg_type, topic, callback, sub_qos(topic), raw=raw,
                                        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))

    def param(self, dotted: str):
        return self._flat[dotted]

    def _on_set_parameters(self, params) -> SetParametersResult:
        would = dict(self._flat)
        for p in params:
            if p.name == "use_sim_time":
                if bool(p.value) != self.USE_SIM_TIME:
                    return SetParametersResult(successful=False,
                                               reason=f"use_sim_time is fixed to {self.USE_SIM_TIME} for {self.NAME}")
                continue
            if p.name not in would:
                return SetParametersResult(successful=False, reason=f"unknown parameter '{p.name}'")
            if not any(p.name == x or p.name.startswith(x + ".") for x in self.LIVE):
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}' is read-only at runtime; restart {self.NAME}")
            would[p.name] = _plain(p.value)
        try:
            config = self.build(unflatten(would))
        except (ConfigError, ValueError) as e:
            return SetParametersResult(successful=False, reason=str(e))
        self._flat = would
        self.params = unflatten(would)
        self.apply_live(config)
        return SetParametersResult(successful=True)

    def sim_mode(self, params: Mapping) -> str:
        from aphi_base.config_reader import Reader

        return Reader(params, f"parameters of node '{self.NAME}'").section("sim").string("mode", choices=MODES)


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


def _profiler():
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    Path(os.environ[PROFILE_ENV]).mkdir(parents=True, exist_ok=True)
    prof = cProfile.Profile(time.process_time)  # CPU time: wall time here is mostly waiting
    prof.enable()
    return prof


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
        executor = make_executor()
        executor.add_node(node)
        profile = _profiler()
        while rclpy.ok() and not node.finished and not stop:
            executor.spin_once(timeout_sec=0.1)
        if rclpy.ok():
            node.on_exit()
            executor.spin_once(timeout_sec=0.05)  # let the last messages go out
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


class Replay:
    """The serialized outputs of the last lockstep period a node processed, re-sent on request.

    The lockstep heal (aphi_msgs_doc/README.md, "Lost messages"): when the simulator has waited
    ``sim.resend_after`` wall seconds for a period's rotor speeds it re-publishes that period's
    batch; every node that already processed the period's stamp drops the duplicate input and
    re-publishes the outputs it recorded here (the same bytes, nothing recomputed), so a message
    lost on the way (a reader that had not matched its writer yet when t = 0 went out) is delivered
    again and the run stays deterministic.
    """

    def __init__(self) -> None:
        self.t_ns: int | None = None
        self._msgs: list = []
        self.replays = 0
        """Times a recorded period was re-sent."""

    def publish(self, t_ns: int, pub, data) -> None:
        """Publish ``data`` (serialized bytes) on ``pub`` and record it as an output of period ``t_ns``."""
        if t_ns != self.t_ns:
            self.t_ns, self._msgs = t_ns, []
        self._msgs.append((pub, data))
        pub.publish(data)

    def replay(self, t_ns: int) -> bool:
        """Re-publish the outputs recorded for ``t_ns``; False if the last recorded period is another."""
        if t_ns != self.t_ns or not self._msgs:
            return False
        for pub, data in self._msgs:
            pub.publish(data)
        self.replays += 1
        return True


class WallTimer:
    """Wall-clock helper (time.monotonic) for timeouts in lockstep mode."""

    @staticmethod
    def now() -> float:
        return time.monotonic()
