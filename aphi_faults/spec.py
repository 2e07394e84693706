"""Fault specs ``NAME@T[:DURATION]``: names, defaults and the parser (no rclpy, no numpy)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

from aphi_base.errors import ConfigError
from aphi_faults.routing import ROUTES, faults_for

FAULT_NAMES = tuple(ROUTES)
"""Every fault, in the order of :data:`aphi_faults.routing.ROUTES`."""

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


def parse_fault_parameter(specs, node: str, source: str) -> list[FaultSpec]:
    """Node ``node``'s fault parameter (its list of ``NAME@T[:DURATION]`` strings, the parameter
    of :data:`aphi_faults.routing.ROUTES`) -> FaultSpecs, each a fault that node injects.

    ``None`` (an empty list in a ROS parameter file) is no fault.  Raises ConfigError naming
    ``source``, the parameter, the offending value, the node's faults and who injects the others.
    """
    allowed = list(faults_for(node))
    key = next(r.parameter for r in ROUTES.values() if r.node == node)
    if specs is None:
        return []
    if isinstance(specs, (str, bytes)) or not isinstance(specs, (list, tuple)):
        raise ConfigError(source, key, specs, f"a list of NAME@T[:DURATION] strings, NAME one of {allowed}")
    out = []
    for spec in specs:
        try:
            f = parse_fault(spec)
        except ConfigError as e:
            raise ConfigError(source, key, spec, f"NAME@T[:DURATION] with NAME one of {allowed} ({e.expected})") from None
        if f.name not in allowed:
            owner = ROUTES[f.name].node
            raise ConfigError(source, key, spec, f"a fault the {node} node injects, one of {allowed}; {f.name} is "
                                                 f"injected by the {owner}" + ("" if owner == "launcher" else " node"))
        out.append(f)
    return out
