"""``aphi launch``: start the node graph of a scenario, one OS process per node.

    aphi launch SCENARIO [--out DIR] [--mode lockstep|realtime] [--seed S] [--domain-id N]
                         [--no-record] [--nodes a,b,...] [--duration S] [-p NAME:=VALUE ...]
                         [--fault NAME@T[:DURATION] ...] [--kill-node NAME] [--compose]
                         [--namespace NS] [--foxglove [PORT]]

Each node is started the way ``ros2 run aphi NODE`` would find it: ``<prefix>/lib/aphi/NODE`` of
the first AMENT_PREFIX_PATH prefix that registers the package (a colcon install), else the
console script next to the running Python (the venv).  Every node gets every file of config/
and the scenario file as ``--params-file``, its name by remapping, ``use_sim_time:=true`` and
the mode / seed overrides.  All processes share one private ROS domain (claimed from 1..101
unless ``--domain-id`` is given) with loopback-only discovery.

Output: each child's stdout / stderr line goes to the launcher's stdout / stderr prefixed with
``[name] `` and to DIR/log/NAME.log; the launcher's own lines start with ``aphi: ``.
DIR/launch.json holds the domain, the commands and, at the end, the status.  With recording on,
``python -m aphi.tools.recorder`` writes DIR/run.mcap.

The run ends at the scenario's duration in sim time (the launcher watches /clock; in realtime
mode the simulator gets it as ``sim.duration`` and ends its run itself), on Ctrl-C, or when a
node exits.  Stopping sends SIGINT to the nodes, then SIGTERM, then SIGKILL after
timeouts, and stops the recorder last so that it flushes everything.  Exit status: 0 when the
scenario completed, 130 after Ctrl-C, 1 when a node exited early or the clock stalled
(``aphi: node 'pom' exited with code -9``), 2 for usage errors.

Faults (``--fault NAME@T[:DURATION]``, repeatable, the grammar of aphi_faults/) go to the
node that injects them (:func:`fault_parameters`): the sensor faults (mocap_dropout, mocap_jump,
imu_nan, ft_spike, ft_nan) to the simulator's ``sim.faults``, rotor_loss to ``rotorcraft.faults``,
qp_fail and command_stall to ``nmpc_node.faults``; with command_stall ``rotorcraft.command_timeout``
becomes :data:`STALL_COMMAND_TIMEOUT_S` unless ``-p`` sets it.  ``node_kill@T`` is the launcher's
own: it SIGKILLs ``--kill-node`` (default :data:`DEFAULT_KILL_NODE`; never the simulator) once
/clock has reached T and says so on stderr.  A planned kill is not a failure: the run goes on to
its end, the summary and DIR/launch.json name the node and the kill time (``killed``), and the exit
status is that of the rest of the run.  Why these choices: docs/LAUNCHER.md.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from aphi.tools import ros_env
from aphi.tools.compose import COMPOSED, composed_command
from aphi_msgs_doc.contract import (NODES as CONTRACT_NODES, RECORDER_NODE, TOPICS, in_namespace,
                                    normalize_namespace)
from aphi_sim.core.truth_log import TRUTH_LOG_FILE
from aphi_base.config_reader import CONFIG_FILES

PACKAGE = "aphi"
NODES = CONTRACT_NODES
MODES = ("lockstep", "realtime")
#: The overrides on the command line: the time mode goes to every node (those that do not
#: declare it ignore it), the noise seed to the simulator, and use_sim_time:=true to every node
#: but the simulator (it is the clock).
MODE_PARAM = "sim.mode"
SEED_PARAM = "sim.seed"
CLOCK_OWNER = "simulator"
RECORDER = RECORDER_NODE
LIVE_VIEW = "live_view"
DEFAULT_FOXGLOVE_PORT = 8765  # aphi.tools.live_view.DEFAULT_PORT (not imported: it would load the recorder)
NEAR_END_WALL_S = 0.2
"""The clock watch polls /clock every NEAR_END_POLL_S once the end is this close in wall time."""
NEAR_END_POLL_S = 0.001
END_TOLERANCE_S = 0.1  # s of sim time: a simulator exiting 0 this close to the end completed
CLOCK_DRAIN_S = 2.0  # wall s the launcher keeps taking /clock after the simulator exited 0
SCENARIO_PARAMS_FILE = "scenario_params.yaml"
TRUTH_LOG_PARAM = "sim.truth_log"
DURATION_PARAM = "sim.duration"
WAIT_FOR_RECORDER_PARAM = "sim.wait_for_recorder"

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

ERR_NO_EXECUTABLE = ("no executable {name!r} of package {package!r}: not in <prefix>/lib/{package} "
                     "of AMENT_PREFIX_PATH ({prefixes}) nor in {fallback}")
ERR_NODE_EXIT = "node '{name}' exited with code {code}"
ERR_NO_CLOCK = "no /clock after {wait:g} s: is the simulator running?"
ERR_STALLED = "/clock stalled at t = {t:.3f} s for {wait:g} s"
ERR_UNKNOWN_NODE = "unknown node {name!r}: the graph has {nodes}"
ERR_KILL_NODE = ("--kill-node {name!r}: expected one of {nodes} (the simulator is the clock and "
                 "cannot be killed; the node must be in the graph)")
MSG_KILLED = "fault {spec}: killed node '{name}' at t = {t:.3f} s (planned: the run goes on)"

DEFAULT_KILL_NODE = "maneuver"
#: Nodes node_kill may kill: all but the clock owner.
KILLABLE = tuple(n for n in NODES if n != CLOCK_OWNER)
STALL_TIMEOUT_PARAM = "rotorcraft.command_timeout"
STALL_COMMAND_TIMEOUT_S = 0.1
"""``rotorcraft.command_timeout`` (wall s) of a run with command_stall (why: docs/LAUNCHER.md)."""


class LaunchError(RuntimeError):
    """A graph that cannot be started (missing executable, bad arguments)."""


# --------------------------------------------------------------------------- commands

def resolve_executable(name: str, package: str = PACKAGE, env: dict[str, str] | None = None,
                       fallback_dir: str | Path | None = None) -> Path:
    """The executable ``ros2 run package name`` would start, else the venv's console script.

    ament: the first prefix of AMENT_PREFIX_PATH that registers ``package`` in its resource
    index and has an executable ``<prefix>/lib/<package>/<name>``.  Fallback: ``name`` in
    ``fallback_dir`` (default: the directory of ``sys.executable``, the venv's bin/).
    """
    env = os.environ if env is None else env
    prefixes = [Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        candidate = prefix / "lib" / package / name
        if marker.is_file() and candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    bin_dir = Path(sys.executable).parent if fallback_dir is None else Path(fallback_dir)
    candidate = bin_dir / name
    if candidate.is_file() and os.access(candidate, os.X_OK):
        return candidate
    raise LaunchError(ERR_NO_EXECUTABLE.format(
        name=name, package=package, prefixes=os.pathsep.join(map(str, prefixes)) or "empty",
        fallback=bin_dir))


def format_param(value: object) -> str:
    """A Python value as a ``-p name:=value`` string (YAML as rcl parses it)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_quoted(v) if isinstance(v, str) else format_param(v) for v in value) + "]"
    return str(value)


def _quoted(text: str) -> str:
    """A YAML single-quoted string (``NAME@T:D`` inside a flow list must not be read as a mapping)."""
    return "'" + text.replace("'", "''") + "'"


@dataclass(frozen=True)
class FaultPlan:
    """Where the faults of a graph run go (see :func:`fault_parameters`)."""

    node_params: dict
    """{node: {parameter: value}} to add to that node's ``-p`` overrides."""
    kills: tuple
    """((node, T (s), spec text), ...) for the launcher to kill."""
    specs: tuple
    """Every fault as its spec text, in the given order."""


def fault_parameters(faults, kill_node: str = DEFAULT_KILL_NODE,
                     extra_params: dict[str, object] | None = None) -> FaultPlan:
    """Route ``faults`` (spec strings or FaultSpecs) to the nodes that inject them (module doc).

    Raises ConfigError for a bad spec and LaunchError for a node that cannot be killed.
    """
    from aphi_faults import ROUTES, parse_faults

    specs = parse_faults(faults)
    if kill_node not in KILLABLE:
        raise LaunchError(ERR_KILL_NODE.format(name=kill_node, nodes=", ".join(KILLABLE)))
    per_node: dict[str, dict[str, list[str]]] = {}
    kills = []
    for f in specs:
        if f.name == "node_kill":
            kills.append((kill_node, f.t_start_s, str(f)))
            continue
        route = ROUTES[f.name]
        node, param = route.node, route.parameter
        per_node.setdefault(node, {}).setdefault(param, []).append(str(f))
    params: dict[str, dict[str, object]] = {n: dict(p) for n, p in per_node.items()}
    if any(f.name == "command_stall" for f in specs) and STALL_TIMEOUT_PARAM not in (extra_params or {}):
        params.setdefault("rotorcraft", {})[STALL_TIMEOUT_PARAM] = STALL_COMMAND_TIMEOUT_S
    return FaultPlan(params, tuple(kills), tuple(str(f) for f in specs))


def node_command(name: str, executable: str | Path, param_files: list[Path],
                 params: dict[str, object], namespace: str = "") -> list[str]:
    """``executable --ros-args -r __node:=name [-r __ns:=/NS -r /clock:=/NS/clock]
    --params-file F ... -p k:=v ...`` (the clock remap moves the nodes' sim time, which rclpy
    takes from the absolute /clock, to the graph's own)."""
    cmd = [str(executable), "--ros-args", "-r", f"__node:={name}"]
    ns = normalize_namespace(namespace)
    if ns:
        cmd += ["-r", f"__ns:={ns}", "-r", f"{TOPICS.clock}:={in_namespace(TOPICS.clock, ns)}"]
    for path in param_files:
        cmd += ["--params-file", str(path)]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={format_param(value)}"]
    return cmd


def config_files() -> list[Path]:
    """The parameter files of config/ every node takes, in a fixed order."""
    from aphi_base.config_reader import config_dir

    directory = config_dir()
    return [directory / f for f in CONFIG_FILES if (directory / f).is_file()]


def scenario_parameters(sc) -> dict:
    """The node parameters a scenario sets, as a ``/**: ros__parameters`` document.

    The nodes read their own sections, not ``scenario``: the maneuver takes flat waypoint
    arrays (yaw in rad), the NMPC its controller and the scenario's overrides, the simulator
    the wall (and, for a surface-frame task, the start pose).  The waypoints are resolved against
    the scenario's surface first (F_W, forces in F_S: :meth:`~aphi.scenario.Scenario.in_world`).
    Every number is written as a float (rcl rejects mixed int/float lists).
    """
    from aphi.scenario import scenario_world

    world_of_run = scenario_world(sc)
    sc = sc.in_world(world_of_run.wall)
    world = {"wall": sc.wall}
    if sc.start_pose is not None:
        world.update(start_position=[float(x) for x in world_of_run.start_position_m],
                     start_yaw_deg=float(world_of_run.start_yaw_deg))
    maneuver = {
        "times": [float(t) for t in sc.waypoint_times_s],
        "positions": [float(x) for p in sc.waypoint_positions_m for x in p],
        "yaws": [float(math.radians(y)) for y in sc.waypoint_yaws_deg],
        "force_times": [float(t) for t, _ in sc.force_steps],
        "forces": [float(x) for _, f in sc.force_steps for x in f],
        "phase_times": [float(t) for t, _ in sc.phases],
        "phase_names": [str(n) for _, n in sc.phases],
    }
    nmpc = sc.nmpc_parameters()  # the controller and every override (N, T_st, thrust_max, weights)
    out = {"maneuver": maneuver, "nmpc": nmpc, "world": world}
    if sc.sim_blocks:  # the scenario's plant / disturbances (the simulator's, the rotorcraft's ESC)
        out.update(_floats(sc.sim_parameters()))
    return {"/**": {"ros__parameters": out}}


def _floats(d):
    """Every number of a nested mapping as a float (rcl rejects mixed int/float lists), strings kept."""
    if isinstance(d, dict):
        return {k: _floats(v) for k, v in d.items()}
    if isinstance(d, (list, tuple)):
        return [_floats(v) for v in d]
    return float(d) if isinstance(d, (int, float)) and not isinstance(d, bool) else d


def node_params(name: str, *, mode: str, seed: int | None,
                extra_params: dict[str, object] | None,
                own_params: dict[str, object] | None = None) -> dict[str, object]:
    """The ``-p`` overrides of node ``name``; ``own_params``: this node's only (its faults)."""
    params: dict[str, object] = {}
    if name != CLOCK_OWNER:
        params["use_sim_time"] = True
    params[MODE_PARAM] = mode
    if seed is not None and name == CLOCK_OWNER:
        params[SEED_PARAM] = int(seed)
    params.update(own_params or {})
    params.update(extra_params or {})
    return params


@dataclass
class ChildSpec:
    """One process of the graph."""

    name: str
    cmd: list[str]
    ready_marker: str | None = None
    """A line fragment that says the process is ready (waited for before the next starts)."""


def graph_specs(scenario_files: list[Path], *, mode: str, seed: int | None, nodes: list[str],
                extra_params: dict[str, object] | None, mcap_path: Path | None,
                node_extra: dict[str, dict[str, object]] | None = None, compose: bool = False,
                namespace: str = "", foxglove_port: int | None = None) -> list[ChildSpec]:
    """The recorder (if ``mcap_path``), the Foxglove live view (if ``foxglove_port``), then the
    nodes, as commands, in ``namespace``.

    Parameter files: config/*.yaml, then ``scenario_files`` (later files win); ``node_extra``:
    per-node overrides (the faults of :func:`fault_parameters`).  ``compose``: the nodes as one
    process (aphi/tools/compose.py), each with the ROS arguments of its own command.
    """
    files = config_files() + [Path(f) for f in scenario_files]
    specs = []
    if mcap_path is not None:
        from aphi_msgs_doc.contract import TOPICS_FILE

        scene_args = [a for f in files for a in ("--params-file", str(f))]  # /tf + markers
        specs.append(ChildSpec(RECORDER, [sys.executable, "-m", "aphi.tools.recorder",
                                          "--out", str(mcap_path), "--use-sim-time",
                                          "--expect", str(TOPICS_FILE)] + scene_args
                               + (["--namespace", namespace] if namespace else []),
                               ready_marker="recorder: recording to"))
    if foxglove_port is not None:
        from aphi_msgs_doc.contract import TOPICS_FILE

        specs.append(ChildSpec(LIVE_VIEW, [sys.executable, "-m", "aphi.tools.live_view",
                                           "--port", str(foxglove_port), "--use-sim-time",
                                           "--expect", str(TOPICS_FILE)]
                               + [a for f in files for a in ("--params-file", str(f))]
                               + (["--namespace", namespace] if namespace else []),
                               ready_marker="live view: serving"))
    node_specs = []
    for name in nodes:
        own = dict((node_extra or {}).get(name, {}))
        if mcap_path is not None:  # t = 0 (the simulator), each first message (every node):
            own.setdefault(WAIT_FOR_RECORDER_PARAM, True)  # once the recorder's readers are matched
        params = node_params(name, mode=mode, seed=seed, extra_params=extra_params, own_params=own)
        node_specs.append(ChildSpec(name, node_command(name, resolve_executable(name), files, params,
                                                       namespace)))
    if compose:
        node_specs = [ChildSpec(COMPOSED, composed_command({s.name: s.cmd[1:] for s in node_specs}))]
    return specs + node_specs


# --------------------------------------------------------------------------- processes

def _set_parent_death_signal() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class _Output:
    """Serialised, prefixed writing of child lines to the launcher's streams."""

    def __init__(self, stdout, stderr, echo: bool) -> None:
        self._streams = {"stdout": stdout, "stderr": stderr}
        self._echo = echo
        self._lock = threading.Lock()

    def line(self, which: str, text: str) -> None:
        if not self._echo:
            return
        with self._lock:
            stream = self._streams[which]
            stream.write(text if text.endswith("\n") else text + "\n")
            stream.flush()

    def say(self, text: str) -> None:
        self.line("stderr", f"aphi: {text}")


class Child:
    """A started process with a reader thread on each of its output streams."""

    def __init__(self, spec: ChildSpec, env: dict[str, str], log_dir: Path | None,
                 output: _Output) -> None:
        self.spec = spec
        self.name = spec.name
        self.ready = threading.Event()
        self._log = open(log_dir / f"{spec.name}.log", "a", encoding="utf-8") if log_dir else None
        self._log_lock = threading.Lock()
        self._output = output
        self.proc = subprocess.Popen(
            spec.cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, process_group=0, preexec_fn=_set_parent_death_signal)
        self._threads = [threading.Thread(target=self._read, args=(s, w), daemon=True)
                         for s, w in ((self.proc.stdout, "stdout"), (self.proc.stderr, "stderr"))]
        for t in self._threads:
            t.start()

    def _read(self, stream, which: str) -> None:
        for raw in iter(stream.readline, b""):
            text = raw.decode("utf-8", "replace").rstrip("\n")
            if self.spec.ready_marker and self.spec.ready_marker in text:
                self.ready.set()
            line = f"[{self.name}] {text}"
            if self._log is not None:
                with self._log_lock:
                    self._log.write(line + "\n")
                    self._log.flush()
            self._output.line(which, line)
        stream.close()

    def poll(self) -> int | None:
        return self.proc.poll()

    def cpu_seconds(self) -> float | None:
        """User + system CPU time so far (Linux /proc), None once the process is gone."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def send(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def finish(self) -> None:
        """Join the readers (after the process ended) and close the log."""
        for t in self._threads:
            t.join(timeout=2.0)
        if self._log is not None:
            self._log.close()
            self._log = None


def stop_children(children: list[Child], output: _Output, *, sigint_timeout: float = 5.0,
                  sigterm_timeout: float = 3.0) -> None:
    """SIGINT, wait, SIGTERM, wait, SIGKILL: the escalation of ``ros2 launch``."""
    for sig, timeout in ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout),
                         (signal.SIGKILL, 5.0)):
        alive = [c for c in children if c.poll() is None]
        if not alive:
            return
        if sig != signal.SIGINT:
            output.say(f"{', '.join(repr(c.name) for c in alive)} still running: "
                       f"sending {signal.Signals(sig).name}")
        for c in alive:
            c.send(sig)
        end = time.monotonic() + timeout
        while time.monotonic() < end and any(c.poll() is None for c in alive):
            time.sleep(0.02)


# --------------------------------------------------------------------------- the clock

class _ClockWatch:
    """A minimal rclpy node in the launcher that follows /clock.

    Its subscription is a polled reader (aphi_ros/polled.py): the launcher's 50 ms tick takes what
    has arrived and keeps the newest, instead of an executor waking the launcher for each of the
    250 messages per simulated second (measured: 0.09-0.12 CPU-s per simulated second of the
    two cores the graph runs on, against ~0.02 polled)."""

    def __init__(self, domain_id: int, namespace: str = "") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from aphi_ros.polled import PolledReader

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("aphi_launch", context=self._context,
                                       enable_rosout=False, start_parameter_services=False)
        self.sim_time: float | None = None
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._reader = PolledReader(self._node, Clock, in_namespace(TOPICS.clock, namespace), qos)
        self._t_take = time.monotonic()
        self._rate: float | None = None
        """The fastest the clock advanced between two takes (simulated s per wall s)."""

    def _take(self) -> None:
        from aphi_ros.conversions import stamp_from_cdr  # Clock's CDR is a header's stamp: no message object

        taken = self._reader.take()
        if taken:
            sec, nanosec = divmod(stamp_from_cdr(taken[-1]), 1_000_000_000)
            self.sim_time = sec + 1e-9 * nanosec

    def spin(self, timeout: float, until_sim_time: float | None = None) -> None:
        """Wait, then take the /clock messages that have arrived: ``timeout`` s, or
        :data:`NEAR_END_POLL_S` once the clock is within :data:`NEAR_END_WALL_S` of wall time of
        ``until_sim_time`` at the rate it advanced since the last take (so that the launcher sees
        the end within a period or so, as a reader woken by every message did)."""
        if until_sim_time is not None and self.sim_time is not None and self._rate is not None:
            if until_sim_time - self.sim_time <= self._rate * NEAR_END_WALL_S:
                timeout = min(timeout, NEAR_END_POLL_S)
        time.sleep(timeout)
        before, t_before = self.sim_time, self._t_take
        self._take()
        self._t_take = time.monotonic()
        if before is not None and self.sim_time is not None and self._t_take > t_before:
            self._rate = max((self.sim_time - before) / (self._t_take - t_before), self._rate or 0.0)

    def close(self) -> None:
        self._reader.destroy()
        self._node.destroy_node()
        self._context.try_shutdown()


# --------------------------------------------------------------------------- supervision

@dataclass
class LaunchResult:
    status: str
    """'completed', 'interrupted' or 'failed'."""
    exit_code: int
    message: str = ""
    failed_node: str | None = None
    sim_time_s: float | None = None
    wall_time_s: float = 0.0
    """Wall time from the first process start to the end of the run (s)."""
    clock_wall_time_s: float | None = None
    """Wall time from the first /clock to the end of the run (s): the real-time factor's base."""
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    cpu_s: dict[str, float | None] = field(default_factory=dict)
    """CPU seconds of each process, sampled when the run ended (before stopping)."""
    killed: dict[str, float] = field(default_factory=dict)
    """{node: sim time (s) of its planned kill (node_kill)}."""


def supervise(specs: list[ChildSpec], env: dict[str, str], *, until_sim_time: float | None,
              domain_id: int, log_dir: Path | None = None, echo: bool = True,
              stdout=None, stderr=None, startup_timeout: float = 600.0,
              stall_timeout: float = 60.0, ready_timeout: float = 15.0,
              on_started=None, on_first_clock=None, kills=(), namespace: str = "") -> LaunchResult:
    """Start ``specs`` in order, watch them, stop them; see the module docstring.

    ``namespace``: the graph's (its clock is ``/NS/clock``).  ``on_started(children)``: called once
    every process is started; ``on_first_clock(children)``: called when the clock watch (a reader
    since before the first process started) first sees /clock.

    ``kills``: ((node, T (s), spec text), ...): planned kills once /clock has reached T (needs
    ``until_sim_time``, i.e. a clock watch).
    """
    output = _Output(stdout or sys.stdout, stderr or sys.stderr, echo)
    pending_kills = sorted(kills, key=lambda k: k[1])
    killed: dict[str, float] = {}
    children: list[Child] = []
    interrupts = _Interrupts(children)
    interrupts.install()
    clock = _ClockWatch(domain_id, namespace) if until_sim_time is not None else None
    t0 = time.monotonic()
    result = LaunchResult("completed", EXIT_OK)
    try:
        _start_in_order(specs, env, log_dir, output, ready_timeout, interrupts, children)
        if on_started is not None:
            on_started(children)
        names = [c.name for c in children]
        output.say(f"started {', '.join(names)} (ROS_DOMAIN_ID={domain_id})")
        result = _watch(children, clock, interrupts, output, until_sim_time=until_sim_time, t0=t0,
                        startup_timeout=startup_timeout, stall_timeout=stall_timeout,
                        pending_kills=pending_kills, killed=killed, on_first_clock=on_first_clock)
        output.say(result.message + ": stopping")
    finally:
        cpu = {c.name: c.cpu_seconds() for c in children}
        nodes = [c for c in children if c.name != RECORDER]
        stop_children(nodes, output)
        stop_children([c for c in children if c.name == RECORDER], output, sigint_timeout=20.0)
        for c in children:
            c.finish()
        if clock is not None:
            result.sim_time_s = clock.sim_time
            clock.close()
        interrupts.restore()
    result.wall_time_s = time.monotonic() - t0
    result.exit_codes = {c.name: c.poll() for c in children}
    result.cpu_s = cpu
    result.killed = dict(killed)
    unclean = {n: rc for n, rc in result.exit_codes.items()
               if rc not in (0, -signal.SIGINT, 128 + signal.SIGINT) and n != result.failed_node
               and n not in killed}
    if unclean:
        output.say("while stopping: " + ", ".join(
            ERR_NODE_EXIT.format(name=n, code=rc) for n, rc in unclean.items()))
    if result.status == "failed":
        output.say(result.message)
    return result


class _Interrupts:
    """SIGINT / SIGTERM while supervising (handlers only in the main thread): the first ends the
    run, a second SIGKILLs every child; repeats within a second are one (a terminal, or a
    wrapper like timeout(1), may deliver the same interrupt twice)."""

    def __init__(self, children: list[Child]) -> None:
        self.count = 0
        """Interrupts so far (0: none)."""
        self._first = 0.0
        self._children = children
        self._previous: dict = {}

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._on_signal)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        now = time.monotonic()
        if self.count == 0:
            self._first = now
        elif now - self._first < 1.0:
            return
        self.count += 1
        if self.count > 1:
            for c in self._children:
                c.send(signal.SIGKILL)


def _start_in_order(specs: list[ChildSpec], env: dict[str, str], log_dir: Path | None, output: _Output,
                    ready_timeout: float, interrupts: _Interrupts, children: list[Child]) -> None:
    """Start ``specs`` one after the other, appending each to ``children``; one with a ready
    marker is waited for (until it is ready or exits, ``ready_timeout`` s or an interrupt)
    before the next starts.  An interrupt stops the starting."""
    for spec in specs:
        if interrupts.count:
            break
        child = Child(spec, env, log_dir, output)
        children.append(child)
        if spec.ready_marker:
            end = time.monotonic() + ready_timeout
            while not child.ready.wait(0.05) and child.poll() is None:
                if time.monotonic() > end or interrupts.count:
                    break


def _watch(children: list[Child], clock: _ClockWatch | None, interrupts: _Interrupts, output: _Output, *,
           until_sim_time: float | None, t0: float, startup_timeout: float, stall_timeout: float,
           pending_kills: list, killed: dict, on_first_clock=None) -> LaunchResult:
    """Every 50 ms until the run ends: follow /clock, carry out the planned kills that are due,
    and end on an interrupt, a node's exit (:func:`_exit_result`) or the clock
    (:func:`_clock_result`); the result carries the wall time since the first /clock, at which
    ``on_first_clock(children)`` is called."""
    t_clock_change, last_clock, t_first_clock = time.monotonic(), None, None
    while True:
        if clock is not None:
            clock.spin(0.05, until_sim_time)
        else:
            time.sleep(0.05)
        if interrupts.count:
            result = LaunchResult("interrupted", EXIT_INTERRUPTED, "interrupted")
            break
        if pending_kills and clock is not None and clock.sim_time is not None:
            _kill_due(pending_kills, killed, children, clock.sim_time, output)
        result = _exit_result(children, killed, clock, until_sim_time)
        if result is not None:
            break
        if clock is None:
            continue
        now = time.monotonic()
        if clock.sim_time != last_clock:
            last_clock, t_clock_change = clock.sim_time, now
            if t_first_clock is None:
                t_first_clock = now
                if on_first_clock is not None:
                    on_first_clock(children)
        result = _clock_result(clock.sim_time, now - t0, now - t_clock_change, until_sim_time,
                               startup_timeout, stall_timeout, killed)
        if result is not None:
            break
    if clock is not None and t_first_clock is not None:
        result.clock_wall_time_s = time.monotonic() - t_first_clock
    return result


def _exit_result(children: list[Child], killed: dict, clock: _ClockWatch | None,
                 until_sim_time: float | None) -> LaunchResult | None:
    """The end of the run if a child has exited (a planned kill does not count): completed when
    it is the simulator exiting 0 at the scenario's end (its own sim.duration), else failed."""
    dead = next((c for c in children if c.poll() is not None and c.name not in killed), None)
    if dead is None:
        return None
    if dead.name in (CLOCK_OWNER, COMPOSED) and dead.poll() == 0 and clock is not None:
        _drain_clock(clock, until_sim_time)  # the last /clock may still be on its way to this (busy) process
    if (dead.name in (CLOCK_OWNER, COMPOSED) and dead.poll() == 0
            and clock is not None and clock.sim_time is not None
            and clock.sim_time >= until_sim_time - END_TOLERANCE_S):
        return _completed(clock.sim_time, killed)
    return LaunchResult("failed", EXIT_FAILED, ERR_NODE_EXIT.format(name=dead.name, code=dead.poll()),
                        failed_node=dead.name)


def _drain_clock(clock: _ClockWatch, until_sim_time: float | None, wait_s: float = CLOCK_DRAIN_S) -> None:
    """Take the /clock messages still arriving, for at most ``wait_s`` wall seconds or until the
    clock is within END_TOLERANCE_S of ``until_sim_time`` (a real-time simulator ends its run
    itself, and the launcher's watch may be behind on a busy machine)."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end and (clock.sim_time is None or until_sim_time is None
                                      or clock.sim_time < until_sim_time - END_TOLERANCE_S):
        clock.spin(0.05, until_sim_time)


def _clock_result(sim_time: float | None, since_start_s: float, since_change_s: float,
                  until_sim_time: float, startup_timeout: float, stall_timeout: float,
                  killed: dict) -> LaunchResult | None:
    """The end of the run by the clock: the scenario's end reached, no /clock within
    ``startup_timeout`` of the start, or /clock unchanged for ``stall_timeout`` (wall s)."""
    if sim_time is not None and sim_time >= until_sim_time:
        return _completed(sim_time, killed)
    if sim_time is None and since_start_s > startup_timeout:
        return LaunchResult("failed", EXIT_FAILED, ERR_NO_CLOCK.format(wait=startup_timeout))
    if sim_time is not None and since_change_s > stall_timeout:
        return LaunchResult("failed", EXIT_FAILED,
                            ERR_STALLED.format(t=sim_time, wait=stall_timeout) + _killed_note(killed))
    return None


def _completed(sim_time: float, killed: dict) -> LaunchResult:
    return LaunchResult("completed", EXIT_OK, f"scenario completed at t = {sim_time:.3f} s" + _killed_note(killed))


def _kill_due(pending: list, killed: dict, children: list, sim_time: float, output: _Output) -> None:
    """SIGKILL every planned kill whose time has come (removed from ``pending``, added to ``killed``)."""
    while pending and sim_time >= pending[0][1] - 1e-9:
        name, _t, spec = pending.pop(0)
        child = next((c for c in children if c.name == name), None)
        if child is None or name in killed:
            continue
        child.send(signal.SIGKILL)
        killed[name] = sim_time
        output.say(MSG_KILLED.format(spec=spec, name=name, t=sim_time))


def _killed_note(killed: dict) -> str:
    return "".join(f"; node '{n}' killed at t = {t:.3f} s (node_kill)" for n, t in killed.items())


# --------------------------------------------------------------------------- entry points

def _parse_nodes(text: str | None) -> list[str]:
    if not text:
        return list(NODES)
    names = [n.strip() for n in text.split(",") if n.strip()]
    for n in names:
        if n not in NODES:
            raise LaunchError(ERR_UNKNOWN_NODE.format(name=n, nodes=", ".join(NODES)))
    return names


def run_graph(scenario: str, out_dir: str | Path, seed: int | None = None, *,
              mode: str = "lockstep", record: bool = True,
              extra_params: dict[str, object] | None = None, nodes: list[str] | None = None,
              domain_id: int | None = None, duration: float | None = None, echo: bool = True,
              stall_timeout: float = 60.0, startup_timeout: float = 600.0, on_started=None,
              on_first_clock=None, faults=(), kill_node: str = DEFAULT_KILL_NODE, compose: bool = False,
              namespace: str = "", foxglove_port: int | None = None) -> dict:
    """Run ``scenario`` through the multi-process graph until its end; return what happened.

    ``faults``: ``NAME@T[:DURATION]`` specs, routed by :func:`fault_parameters`; ``kill_node``:
    the node of node_kill; ``compose``: every node in one process (aphi/tools/compose.py);
    ``namespace``: the graph's (topics, services and nodes under /NS, so that graphs of several
    namespaces share a ROS domain); ``foxglove_port``: serve the graph live to Foxglove on
    ws://127.0.0.1:PORT (aphi/tools/live_view.py); ``on_started``, ``on_first_clock``: hooks called
    with the child processes, as :func:`supervise` says.  Returns a dict: ``status`` ('completed' | 'interrupted' | 'failed'),
    ``exit_code``, ``message``, ``failed_node``, ``out_dir``, ``mcap`` (DIR/run.mcap or None),
    ``log_dir``, ``launch_json``, ``domain_id``, ``mode``, ``seed``, ``scenario`` (file),
    ``sim_time_s``, ``wall_time_s`` (from the first start), ``clock_wall_time_s`` (from the first
    /clock), ``real_time_factor`` (sim time / clock_wall_time_s), ``exit_codes`` and ``cpu_s`` (per
    process), ``faults`` (the specs) and ``killed`` ({node: sim time of its planned kill, s}).
    """
    from aphi.scenario import load_scenario

    if mode not in MODES:
        raise LaunchError(f"mode must be one of {MODES}, got {mode!r}")
    from aphi import overrides

    sc = load_scenario(scenario)  # with the installed -p scenario.* overrides
    namespace = normalize_namespace(namespace)
    extra_params = {**overrides.node_parameters(overrides.active()), **(extra_params or {})}
    names = list(nodes) if nodes is not None else list(NODES)
    plan = fault_parameters(faults, kill_node, extra_params)  # bad faults: an error before anything is written
    _check_kills(plan, names)
    if compose and plan.kills:
        raise LaunchError("node_kill needs one process per node (not --compose)")
    out = Path(out_dir)
    log_dir = out / "log"
    log_dir.mkdir(parents=True, exist_ok=True)
    mcap_path = out / "run.mcap" if record else None
    if mcap_path is not None and mcap_path.exists():
        mcap_path.unlink()
    seed = sc.seed if seed is None else int(seed)
    truth_path = out / TRUTH_LOG_FILE  # the simulator's lossless ground truth (the recording's is best effort)
    truth_path.unlink(missing_ok=True)
    if CLOCK_OWNER in names:
        plan.node_params.setdefault(CLOCK_OWNER, {})[TRUTH_LOG_PARAM] = str(truth_path)
        if mode == "realtime":  # real time: the simulator ends its run on time (no periods while the others stop)
            plan.node_params[CLOCK_OWNER].setdefault(DURATION_PARAM, _run_end_s(sc, duration))
    scenario_params = _write_scenario_parameters(sc, out / SCENARIO_PARAMS_FILE)
    specs = graph_specs([Path(sc.source), scenario_params], mode=mode, seed=seed, nodes=names,
                        extra_params=extra_params, mcap_path=mcap_path, node_extra=plan.node_params,
                        compose=compose, namespace=namespace, foxglove_port=foxglove_port)
    until = None
    if "simulator" in names:
        until = _run_end_s(sc, duration)
    launch_json = out / "launch.json"
    with ros_env.claim_domain_id(domain_id) as claim:
        env = ros_env.ros_env(claim.domain_id)
        info = {"scenario": sc.name, "scenario_file": sc.source, "mode": mode, "seed": seed,
                "namespace": namespace,
                "domain_id": claim.domain_id, "until_sim_time_s": until, "faults": list(plan.specs),
                "kills": [{"node": n, "t_s": t, "spec": sp} for n, t, sp in plan.kills],
                "processes": {s.name: s.cmd for s in specs}, "status": "running"}
        _write_info(launch_json, info)

        def started(children: list[Child]) -> None:
            info["pids"] = {c.name: c.proc.pid for c in children}
            _write_info(launch_json, info)
            if on_started is not None:
                on_started(children)

        res = supervise(specs, env, until_sim_time=until, domain_id=claim.domain_id,
                        log_dir=log_dir, echo=echo, stall_timeout=stall_timeout,
                        startup_timeout=startup_timeout, on_started=started,
                        on_first_clock=on_first_clock, kills=plan.kills,
                        namespace=namespace)
    rtf = (res.sim_time_s / res.clock_wall_time_s) if res.sim_time_s and res.clock_wall_time_s \
        else None
    summary = {
        "status": res.status, "exit_code": res.exit_code, "message": res.message,
        "failed_node": res.failed_node, "out_dir": str(out),
        "mcap": str(mcap_path) if mcap_path is not None and mcap_path.exists() else None,
        "truth_log": str(truth_path) if truth_path.exists() else None,
        "log_dir": str(log_dir), "launch_json": str(launch_json), "domain_id": info["domain_id"],
        "mode": mode, "seed": seed, "namespace": namespace, "scenario": sc.source,
        "sim_time_s": res.sim_time_s,
        "wall_time_s": res.wall_time_s, "clock_wall_time_s": res.clock_wall_time_s,
        "real_time_factor": rtf, "exit_codes": res.exit_codes,
        "cpu_s": res.cpu_s, "faults": list(plan.specs), "killed": res.killed,
    }
    info.update({k: summary[k] for k in _END_KEYS})
    _write_info(launch_json, info)
    return summary


_END_KEYS = ("status", "exit_code", "message", "failed_node", "sim_time_s", "wall_time_s",
             "clock_wall_time_s", "real_time_factor", "exit_codes", "cpu_s", "killed")
"""The keys of run_graph's summary that DIR/launch.json gets at the end of the run."""


def _run_end_s(sc, duration: float | None) -> float:
    """The simulated time the run ends at (s): the scenario's duration, or ``duration`` if shorter."""
    return sc.duration_s if duration is None else min(float(duration), sc.duration_s)


def _check_kills(plan: FaultPlan, names: list[str]) -> None:
    """LaunchError unless every planned kill names a killable node of the graph and the
    simulator (whose /clock times the kill) is in it."""
    for node, _t, _spec in plan.kills:
        if node not in names:
            raise LaunchError(ERR_KILL_NODE.format(name=node, nodes=", ".join(n for n in names if n in KILLABLE)))
    if plan.kills and CLOCK_OWNER not in names:
        raise LaunchError("node_kill needs the simulator in the graph (the kill time is its /clock)")


def _write_scenario_parameters(sc, path: Path) -> Path:
    """Write :func:`scenario_parameters` of ``sc`` to ``path`` (a ``--params-file``)."""
    import yaml

    path.write_text(
        f"# Node parameters of scenario {sc.name} (written by aphi launch from {sc.source})\n"
        + yaml.safe_dump(scenario_parameters(sc), sort_keys=False, default_flow_style=None))
    return path


def _write_info(path: Path, info: dict) -> None:
    path.write_text(json.dumps(info, indent=2) + "\n")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aphi launch",
                                description="start the node graph of a scenario, one process "
                                            "per node")
    p.add_argument("scenario", help="scenario name (config/scenarios/NAME.yaml) or YAML path")
    p.add_argument("--out", default=None, help="output directory (default: out/launch/SCENARIO)")
    p.add_argument("--mode", choices=MODES, default="lockstep")
    p.add_argument("--seed", type=int, default=None, help="default: the scenario's seed")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS domain (default: a free one in 1..101)")
    p.add_argument("--no-record", action="store_true", help="do not write DIR/run.mcap")
    p.add_argument("--nodes", default=None, help=f"comma-separated subset of {','.join(NODES)}")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after S seconds of sim time (default: the scenario's duration)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                   help="override a parameter of config/ or of the scenario by its dotted name (repeatable; "
                        "checked like the files; config ones go to every node as -p)")
    p.add_argument("--stall-timeout", type=float, default=60.0,
                   help="fail when /clock stops advancing for S wall seconds")
    p.add_argument("--startup-timeout", type=float, default=600.0,
                   help="fail when /clock has not started after S wall seconds")
    p.add_argument("--fault", action="append", default=[], metavar="NAME@T[:DURATION]",
                   help="inject a fault (repeatable): sensor faults -> sim.faults, rotor_loss -> "
                        "rotorcraft.faults, qp_fail/command_stall -> nmpc_node.faults, node_kill -> "
                        "the launcher kills --kill-node at T (the run goes on)")
    p.add_argument("--compose", action="store_true",
                   help="all nodes in one process on one executor (default: one process per node)")
    p.add_argument("--namespace", default="", metavar="NS",
                   help="run the graph under namespace NS (topics /NS/aphi/..., services "
                        "/NS/rotorcraft/start, ...): several graphs can share one ROS domain")
    p.add_argument("--foxglove", nargs="?", type=int, const=DEFAULT_FOXGLOVE_PORT, default=None,
                   metavar="PORT", help=f"serve the graph live to Foxglove on ws://127.0.0.1:PORT "
                                        f"(default {DEFAULT_FOXGLOVE_PORT})")
    p.add_argument("--kill-node", default=DEFAULT_KILL_NODE, choices=KILLABLE,
                   help=f"the node node_kill kills (default {DEFAULT_KILL_NODE}: the stack must retract)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from aphi_base.errors import ConfigError

    try:
        nodes = _parse_nodes(args.nodes)
        from aphi import overrides

        overrides.from_args(args.param, [args.scenario])  # checked like the files; run_graph passes them on
        extra: dict = {}
        out = args.out or str(Path("out") / "launch" / Path(args.scenario).stem)
        summary = run_graph(args.scenario, out, args.seed, mode=args.mode,
                            record=not args.no_record, extra_params=extra, nodes=nodes,
                            domain_id=args.domain_id, duration=args.duration,
                            stall_timeout=args.stall_timeout,
                            startup_timeout=args.startup_timeout, faults=args.fault,
                            kill_node=args.kill_node, compose=args.compose,
                            namespace=args.namespace, foxglove_port=args.foxglove)
    except (LaunchError, ConfigError, ValueError) as exc:
        print(f"aphi: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if summary["real_time_factor"]:
        print(f"aphi: {summary['sim_time_s']:.3f} s of sim time in "
              f"{summary['clock_wall_time_s']:.1f} s (real-time factor "
              f"{summary['real_time_factor']:.2f})", file=sys.stderr)
    if summary["mcap"]:
        print(f"aphi: recording in {summary['mcap']}", file=sys.stderr)
    return summary["exit_code"]


if __name__ == "__main__":
    sys.exit(main())
