"""Fault injection in-process: ``NAME@T[:DURATION]`` specs and wrappers around the simulator and controller.

A spec names the fault, its start time T (s, simulation time) and optionally its duration (s)::

    mocap_dropout@22:0.5   ft_spike@22   rotor_loss@22   qp_fail@22:0.02

The fault acts on the samples (or steps) with time in [T, T + DURATION).  DURATION = 0 (the
default of the sample faults) means one shot: the first affected sample at or after T.  Defaults
when DURATION is omitted: :data:`DEFAULT_DURATIONS_S` (inf = until the end of the run).

=============  ====================================================================  ==============
name           what it does (in-process)                                             wrapper
=============  ====================================================================  ==============
mocap_dropout  motion-capture samples are not delivered                              FaultySimulator
mocap_jump     motion-capture position offset by ``mocap_jump_m`` (0.5 m along +y_W)  FaultySimulator
imu_nan        IMU specific force and angular rate are NaN                           FaultySimulator
ft_spike       F/T force offset by ``ft_spike_n`` (200 N along -y_E)                 FaultySimulator
ft_nan         F/T force and torque are NaN                                          FaultySimulator
qp_fail        the NMPC's QP result counts as failed (``fail_next_qp`` hook)         FaultyController
command_stall  the command stream stops: the rotors keep the last command received   FaultySimulator
rotor_loss     one rotor (``rotor_index``, 0-based) stops (``off``) or is ``stuck``  FaultySimulator
node_kill      graph only: the launcher SIGKILLs a node (default maneuver) at T      launcher
=============  ====================================================================  ==============

Only the first ``rotor_loss`` spec of a list is used (one failed rotor).  The simulator wrapper
can also carry the rotorcraft's :class:`~aphi_control.core.safety.InputWatchdog` between the
(possibly stalled) command stream and the ESC, as the rotorcraft node does.

The node graph injects the same faults with the same sample logic: the simulator node's
``sim.faults`` (:data:`SENSOR_FAULTS`, through :class:`SensorFaults`) and the rotorcraft node's
``rotorcraft.faults`` (``rotor_loss``, through :class:`RotorLoss`), both parsed by
:func:`parse_fault_parameter`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from aphi_base.errors import ConfigError
from aphi_control.core.safety import InputWatchdog, innermost

FAULT_NAMES = ("mocap_dropout", "mocap_jump", "imu_nan", "ft_spike", "ft_nan", "qp_fail", "command_stall",
               "rotor_loss", "node_kill")
SIMULATOR_FAULTS = ("mocap_dropout", "mocap_jump", "imu_nan", "ft_spike", "ft_nan", "command_stall", "rotor_loss")
SENSOR_FAULTS = ("mocap_dropout", "mocap_jump", "imu_nan", "ft_spike", "ft_nan")
"""The faults that act on one sensor sample (:func:`corrupt_output`; the simulator node's ``sim.faults``)."""
ACTUATOR_FAULTS = ("rotor_loss",)
"""The faults of the rotor speed loop (:class:`RotorLoss`; the rotorcraft node's ``rotorcraft.faults``)."""
CONTROLLER_FAULTS = ("qp_fail",)
GRAPH_ONLY_FAULTS = ("node_kill",)

DEFAULT_DURATIONS_S = {
    "mocap_dropout": 0.5,     # the longest dropout pom must bridge (issue 6, item 2)
    "mocap_jump": 0.0,
    "imu_nan": 0.0,
    "ft_spike": 0.0,
    "ft_nan": 0.0,
    "qp_fail": 0.0,
    "command_stall": 0.6,     # past the rotorcraft's 0.5 s input watchdog
    "rotor_loss": math.inf,
    "node_kill": math.inf,
}
"""Duration (s) used when a spec gives none; 0 = one shot, inf = until the end of the run."""

MAX_FAULT_TIME_S = 1.0e6
"""Largest accepted T and DURATION (s)."""

ROTOR_MODES = ("off", "stuck")
DEFAULT_ROTOR_INDEX = 0
"""The rotor of ``rotor_loss`` unless told otherwise (0-based)."""
DEFAULT_ROTOR_MODE = "off"
"""How the rotor of ``rotor_loss`` fails unless told otherwise (one of :data:`ROTOR_MODES`)."""
DEFAULT_MOCAP_JUMP_M = (0.0, 0.5, 0.0)
"""Offset of a jumped motion-capture position (m, F_W)."""
DEFAULT_FT_SPIKE_N = (0.0, -200.0, 0.0)
"""Offset of a spiked F/T force (N, F_E)."""
_SOURCE = "--fault"


@dataclass(frozen=True)
class FaultSpec:
    """One fault: name, start time and duration (s)."""

    name: str
    """One of :data:`FAULT_NAMES`."""
    t_start_s: float
    """Start time T (s, simulation time), >= 0."""
    duration_s: float
    """Duration (s): 0 = one shot, inf = until the end of the run."""

    @property
    def one_shot(self) -> bool:
        return self.duration_s == 0.0

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + self.duration_s

    def covers(self, t: float) -> bool:
        """t in [T, T + DURATION) (for a windowed fault)."""
        return self.t_start_s - 1e-9 <= t < self.t_end_s - 1e-9

    def __str__(self) -> str:
        default = DEFAULT_DURATIONS_S.get(self.name)
        omit = self.duration_s == default and default in (0.0, math.inf)
        d = "" if omit else f":{self.duration_s:g}"
        return f"{self.name}@{self.t_start_s:g}{d}"


def _number(text: str, what: str, spec: str) -> float:
    try:
        x = float(text)
    except (TypeError, ValueError):
        raise ConfigError(_SOURCE, what, spec,
                          f"a number of seconds for {what} in NAME@T[:DURATION], got {text!r}") from None
    if not math.isfinite(x):
        raise ConfigError(_SOURCE, what, spec, f"a finite {what}, got {text!r}")
    if x < 0.0:
        raise ConfigError(_SOURCE, what, spec, f"{what} >= 0 s, got {text!r}")
    if x > MAX_FAULT_TIME_S:
        raise ConfigError(_SOURCE, what, spec, f"{what} <= {MAX_FAULT_TIME_S:g} s, got {text!r}")
    return x


def parse_fault(spec) -> FaultSpec:
    """``NAME@T[:DURATION]`` -> :class:`FaultSpec`; ConfigError naming the problem otherwise."""
    if not isinstance(spec, str):
        raise ConfigError(_SOURCE, "spec", spec, "a string NAME@T[:DURATION]")
    s = spec.strip()
    if not s:
        raise ConfigError(_SOURCE, "spec", spec, "a non-empty NAME@T[:DURATION]")
    if s.count("@") != 1:
        raise ConfigError(_SOURCE, "spec", spec,
                          "exactly one '@' between the fault name and its time: NAME@T[:DURATION]")
    name, _, rest = s.partition("@")
    name = name.strip()
    if name not in FAULT_NAMES:
        raise ConfigError(_SOURCE, "name", spec, f"a fault name, one of {list(FAULT_NAMES)}; got {name!r}")
    parts = rest.split(":")
    if len(parts) > 2:
        raise ConfigError(_SOURCE, "spec", spec, "at most one ':' (NAME@T[:DURATION])")
    t = _number(parts[0].strip(), "time", spec)
    if len(parts) == 2:
        d = _number(parts[1].strip(), "duration", spec)
    else:
        d = DEFAULT_DURATIONS_S[name]
    return FaultSpec(name, t, d)


def parse_faults(specs: Iterable) -> list[FaultSpec]:
    """Parse several specs (FaultSpec objects pass through)."""
    return [s if isinstance(s, FaultSpec) else parse_fault(s) for s in specs]


def parse_fault_parameter(specs, allowed: Sequence[str], source: str, key: str) -> list[FaultSpec]:
    """A node parameter's list of ``NAME@T[:DURATION]`` strings -> FaultSpecs, each of ``allowed``.

    ``None`` (an empty list in a ROS parameter file) is no fault.  Raises ConfigError naming
    ``source``, ``key``, the offending value and the valid names.
    """
    if specs is None:
        return []
    if isinstance(specs, (str, bytes)) or not isinstance(specs, (list, tuple)):
        raise ConfigError(source, key, specs, f"a list of NAME@T[:DURATION] strings, NAME one of {list(allowed)}")
    out = []
    for spec in specs:
        try:
            f = parse_fault(spec)
        except ConfigError as e:
            raise ConfigError(source, key, spec,
                              f"NAME@T[:DURATION] with NAME one of {list(allowed)} ({e.expected})") from None
        if f.name not in allowed:
            raise ConfigError(source, key, spec, f"a fault this node injects, one of {list(allowed)}; got {f.name!r}")
        out.append(f)
    return out


class _Trigger:
    """Per-fault window logic: windowed faults cover [T, T + D); one-shot faults fire once."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.fired = 0
        self.t_first: float | None = None

    def hit(self, t: float) -> bool:
        s = self.spec
        if s.one_shot:
            ok = self.fired == 0 and t >= s.t_start_s - 1e-9
        else:
            ok = s.covers(t)
        if ok:
            self.fired += 1
            if self.t_first is None:
                self.t_first = float(t)
        return ok


class RotorLoss:
    """One ``rotor_loss`` fault on a stream of rotor speeds: while it lasts, the speed of rotor
    ``rotor_index`` (0-based) is 0 (``off``) or held at its value of the first affected step
    (``stuck``).  Used by the in-process ESC wrapper and by the rotorcraft node (the graph's ESC)."""

    def __init__(self, spec: FaultSpec, rotor_index: int = DEFAULT_ROTOR_INDEX, mode: str = DEFAULT_ROTOR_MODE,
                 n_rotors: int = 6, source: str = "RotorLoss") -> None:
        if spec.name != "rotor_loss":
            raise ConfigError(source, "spec", str(spec), "a rotor_loss fault")
        if isinstance(rotor_index, bool) or not isinstance(rotor_index, int) or not 0 <= rotor_index < n_rotors:
            raise ConfigError(source, "rotor_index", rotor_index, f"an integer in [0, {n_rotors - 1}]")
        if mode not in ROTOR_MODES:
            raise ConfigError(source, "rotor_mode", mode, f"one of {list(ROTOR_MODES)}")
        self.spec = spec
        self.rotor_index = rotor_index
        self.mode = mode
        self.trigger = _Trigger(spec)
        self._stuck: float | None = None

    @property
    def steps_affected(self) -> int:
        """Speed samples changed so far."""
        return self.trigger.fired

    def apply(self, t: float, speed_hz: np.ndarray) -> np.ndarray:
        """The speeds (Hz, (n,)) of the step starting at ``t`` (s) with the fault applied (in place)."""
        if self.trigger.hit(t):
            if self.mode == "off":
                speed_hz[self.rotor_index] = 0.0
            else:
                if self._stuck is None:
                    self._stuck = float(speed_hz[self.rotor_index])
                speed_hz[self.rotor_index] = self._stuck
        return speed_hz


class _FaultyEsc:
    """ESC proxy: the real ESC model, with one rotor's speed forced to 0 or held while the fault lasts."""

    def __init__(self, esc, owner: "FaultySimulator", loss: RotorLoss) -> None:
        self._esc = esc
        self._owner = owner
        self._loss = loss

    def __getattr__(self, name):
        return getattr(self.__dict__["_esc"], name)

    def step(self, cmd_hz, dt: float) -> np.ndarray:
        w = self._esc.step(cmd_hz, dt)
        return self._loss.apply(self._owner.t, w)  # the step applies over [t, t + dt)


def corrupt_output(out, hit: Callable[[str, float], bool], mocap_jump_m=DEFAULT_MOCAP_JUMP_M,
                   ft_spike_n=DEFAULT_FT_SPIKE_N):
    """One simulator output (``SimOutput``) with the sensor faults that ``hit(name, out.t)`` says
    are active applied: motion capture dropped (None) or offset by ``mocap_jump_m`` (m, F_W); IMU
    specific force and angular rate NaN; F/T force and torque NaN, or force offset by
    ``ft_spike_n`` (N, F_E).  ``hit`` is asked only for a sample that exists, so a one-shot fault
    takes the first sample of its sensor at or after T."""
    changes = {}
    if out.mocap is not None:
        if hit("mocap_dropout", out.t):
            changes["mocap"] = None
        elif hit("mocap_jump", out.t):
            jumped = out.mocap.p_world_body + np.asarray(mocap_jump_m, dtype=float)
            changes["mocap"] = dataclasses.replace(out.mocap, p_world_body=jumped)
    if out.imu is not None and hit("imu_nan", out.t):
        nan3 = np.full(3, np.nan)
        changes["imu"] = dataclasses.replace(out.imu, specific_force_body=nan3, angular_rate_body=nan3.copy())
    if out.ft is not None:
        if hit("ft_nan", out.t):
            nan3 = np.full(3, np.nan)
            changes["ft"] = dataclasses.replace(out.ft, force_ee=nan3, torque_ee=nan3.copy())
        elif hit("ft_spike", out.t):
            changes["ft"] = dataclasses.replace(out.ft, force_ee=out.ft.force_ee + np.asarray(ft_spike_n, dtype=float))
    return dataclasses.replace(out, **changes) if changes else out


class _FaultWindows:
    """Bookkeeping shared by :class:`SensorFaults` and :class:`FaultySimulator`: the fault
    windows per name, the samples each affected, and the sensor offsets (validated)."""

    def _init_windows(self, faults: list, mocap_jump_m, ft_spike_n, source: str) -> None:
        self.faults = faults
        self._triggers = {f.name: [] for f in faults}
        for f in faults:
            self._triggers[f.name].append(_Trigger(f))
        self.mocap_jump_m = np.asarray(mocap_jump_m, dtype=float)
        self.ft_spike_n = np.asarray(ft_spike_n, dtype=float)
        if self.mocap_jump_m.shape != (3,) or self.ft_spike_n.shape != (3,):
            raise ConfigError(source, "mocap_jump_m/ft_spike_n", None, "3 numbers each")
        self.injected = {f.name: 0 for f in faults}
        """Samples (or steps) affected so far, per fault name."""

    def _hit(self, name: str, t: float) -> bool:
        hit = False
        for tr in self._triggers.get(name, ()):
            hit |= tr.hit(t)
        if hit:
            self.injected[name] += 1
        return hit

    def first_injection_s(self, name: str) -> float | None:
        """Time of the first sample (or step) the named fault affected, None if none yet."""
        times = [tr.t_first for tr in self._triggers.get(name, []) if tr.t_first is not None]
        return min(times) if times else None


class SensorFaults(_FaultWindows):
    """The sensor faults of a spec list applied to simulator outputs one at a time (the
    simulator node's ``sim.faults``): the same windows and sample logic as :class:`FaultySimulator`.

    Parameters
    ----------
    faults : iterable of FaultSpec or str
        Faults; those that are not :data:`SENSOR_FAULTS` are ignored here.
    mocap_jump_m, ft_spike_n : 3 floats
        Offset of a jumped motion-capture position (m, F_W) and of a spiked F/T force (N, F_E).
    """

    def __init__(self, faults: Iterable, *, mocap_jump_m: Sequence[float] = DEFAULT_MOCAP_JUMP_M,
                 ft_spike_n: Sequence[float] = DEFAULT_FT_SPIKE_N) -> None:
        self._init_windows([f for f in parse_faults(faults) if f.name in SENSOR_FAULTS], mocap_jump_m,
                           ft_spike_n, "SensorFaults")

    def apply(self, out):
        """``out`` (SimOutput) with the active sensor faults applied (``out`` itself if none)."""
        if not self.faults:
            return out
        return corrupt_output(out, self._hit, self.mocap_jump_m, self.ft_spike_n)


class FaultySimulator(_FaultWindows):
    """A simulator whose outputs and actuators suffer the given faults (see the module table).

    Parameters
    ----------
    sim : Simulator
        The wrapped simulator (every other attribute passes through).
    faults : iterable of FaultSpec or str
        Faults; those that are not simulator faults are ignored here.
    mocap_jump_m, ft_spike_n : 3 floats
        Offset of a jumped motion-capture position (m, F_W) and of a spiked F/T force (N, F_E).
    rotor_index, rotor_mode
        The rotor of ``rotor_loss`` (0-based) and ``off`` (speed 0) or ``stuck`` (speed held).
    watchdog : InputWatchdog, optional
        The rotorcraft's input watchdog, placed between the command stream and the ESC.
    """

    def __init__(self, sim, faults: Iterable, *, mocap_jump_m: Sequence[float] = DEFAULT_MOCAP_JUMP_M,
                 ft_spike_n: Sequence[float] = DEFAULT_FT_SPIKE_N, rotor_index: int = DEFAULT_ROTOR_INDEX,
                 rotor_mode: str = DEFAULT_ROTOR_MODE, watchdog: InputWatchdog | None = None) -> None:
        self._sim = sim
        self._init_windows([f for f in parse_faults(faults) if f.name in SIMULATOR_FAULTS], mocap_jump_m,
                           ft_spike_n, "FaultySimulator")
        self.watchdog = watchdog
        self.last_command_hz: np.ndarray | None = None
        """What the controller sent last (before any stall or watchdog)."""
        self.applied_command_hz: np.ndarray | None = None
        """What reached the ESC last."""
        self._stall_cmd: np.ndarray | None = None
        self.nonfinite_commands = 0
        """Rotor-speed commands with a non-finite element received from the controller (must stay 0)."""
        if "rotor_loss" in self._triggers:
            n = int(getattr(sim, "n_rotors", 6))
            if not (isinstance(rotor_index, int) and 0 <= rotor_index < n):
                raise ConfigError("FaultySimulator", "rotor_index", rotor_index, f"an integer in [0, {n - 1}]")
            if rotor_mode not in ROTOR_MODES:
                raise ConfigError("FaultySimulator", "rotor_mode", rotor_mode, f"one of {list(ROTOR_MODES)}")
            if not getattr(sim, "use_esc", False):
                raise ConfigError("FaultySimulator", "rotor_loss", None, "a simulator with the ESC model (use_esc)")
            self.rotor_index, self.rotor_mode = rotor_index, rotor_mode
            loss = RotorLoss(self._triggers["rotor_loss"][0].spec, rotor_index, rotor_mode, n, source="FaultySimulator")
            self._triggers["rotor_loss"] = [loss.trigger]  # one failed rotor: the first spec's window
            sim.esc = _FaultyEsc(sim.esc, self, loss)
        self._last = sim.last_output

    def __getattr__(self, name):
        return getattr(self.__dict__["_sim"], name)

    @property
    def t(self) -> float:
        return self._sim.t

    @property
    def last_output(self):
        return self._last

    # ------------------------------------------------------------------ step

    def step(self, rotor_speed_cmd_hz=None, **kwargs):
        t = self._sim.t
        if rotor_speed_cmd_hz is None:  # thrust bypass (tests): no actuator faults
            out = self._sim.step(**kwargs)
        else:
            cmd = np.asarray(rotor_speed_cmd_hz, dtype=float)
            self.last_command_hz = cmd.copy()
            if not np.isfinite(cmd).all():
                self.nonfinite_commands += 1
            stalled = self._hit("command_stall", t)
            if stalled:
                if self._stall_cmd is None:
                    self._stall_cmd = (self.applied_command_hz if self.applied_command_hz is not None else cmd).copy()
                sent = None  # nothing new arrives
            else:
                self._stall_cmd = None
                sent = cmd
            if self.watchdog is not None:
                if sent is not None:
                    self.watchdog.receive(t, sent)
                applied = self.watchdog.output(t)
                if applied is None:
                    applied = cmd
            else:
                applied = sent if sent is not None else self._stall_cmd
            self.applied_command_hz = np.array(applied, dtype=float)
            out = self._sim.step(self.applied_command_hz, **kwargs)
        if "rotor_loss" in self.injected:
            self.injected["rotor_loss"] = self._triggers["rotor_loss"][0].fired
        self._last = self._corrupt(out)
        return self._last

    def _corrupt(self, out):
        return corrupt_output(out, self._hit, self.mocap_jump_m, self.ft_spike_n)


class FaultyController:
    """A controller whose QP fails on the steps covered by ``qp_fail`` faults (``fail_next_qp``).

    The step time is the input's time ``inp.t``.  Every other attribute passes through.
    """

    def __init__(self, controller, faults: Iterable) -> None:
        self.controller = controller
        self.faults = [f for f in parse_faults(faults) if f.name in CONTROLLER_FAULTS]
        self._triggers = [_Trigger(f) for f in self.faults]
        target = innermost(controller)
        if self.faults and not hasattr(target, "fail_next_qp"):
            raise ConfigError("FaultyController", "qp_fail", None, "a controller with the fail_next_qp test hook")
        self._target = target
        self.injected_qp_failures = 0

    def __getattr__(self, name):
        return getattr(self.__dict__["controller"], name)

    @property
    def inner(self):
        return self._target

    @property
    def counters(self):
        return self.controller.counters

    def first_injection_s(self, name: str = "qp_fail") -> float | None:
        times = [tr.t_first for tr in self._triggers if tr.t_first is not None]
        return min(times) if times else None

    def reset(self, gamma_n=None) -> None:
        self.controller.reset(gamma_n)

    def step(self, inp, ref):
        t = float(inp.t)
        if any([tr.hit(t) for tr in self._triggers]):
            self._target.fail_next_qp = max(1, int(self._target.fail_next_qp))
            self.injected_qp_failures += 1
        return self.controller.step(inp, ref)
