"""The fault injectors: one object per stage, used by the node that owns the stage and by the
in-process loop alike (see :mod:`aphi_faults.routing`)."""
from __future__ import annotations

import dataclasses
from typing import Callable, Iterable, Sequence

import numpy as np

from aphi_base.errors import ConfigError
from aphi_faults.routing import faults_at
from aphi_faults.spec import (DEFAULT_FT_SPIKE_N, DEFAULT_MOCAP_JUMP_M, DEFAULT_ROTOR_INDEX, DEFAULT_ROTOR_MODE,
                              ROTOR_MODES, FaultSpec, parse_faults)
from aphi_faults.windows import FaultWindows, Trigger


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


class SensorFaults(FaultWindows):
    """The sensor faults of a spec list, applied to simulator outputs one at a time (stage
    ``sensor``: the simulator node's ``sim.faults`` and the in-process loop).

    Parameters
    ----------
    faults : iterable of FaultSpec or str
        Faults; those of another stage are ignored here.
    mocap_jump_m, ft_spike_n : 3 floats
        Offset of a jumped motion-capture position (m, F_W) and of a spiked F/T force (N, F_E).
    """

    def __init__(self, faults: Iterable, *, mocap_jump_m: Sequence[float] = DEFAULT_MOCAP_JUMP_M,
                 ft_spike_n: Sequence[float] = DEFAULT_FT_SPIKE_N) -> None:
        super().__init__(f for f in parse_faults(faults) if f.name in faults_at("sensor"))
        self.mocap_jump_m = np.asarray(mocap_jump_m, dtype=float)
        self.ft_spike_n = np.asarray(ft_spike_n, dtype=float)
        if self.mocap_jump_m.shape != (3,) or self.ft_spike_n.shape != (3,):
            raise ConfigError("SensorFaults", "mocap_jump_m/ft_spike_n", None, "3 numbers each")

    def apply(self, out):
        """``out`` (SimOutput) with the active sensor faults applied (``out`` itself if none)."""
        if not self.faults:
            return out
        return corrupt_output(out, self.hit, self.mocap_jump_m, self.ft_spike_n)


class RotorLoss:
    """One ``rotor_loss`` fault on a stream of measured rotor speeds (stage ``actuator``: the
    rotorcraft's ESC output): while it lasts, the speed of rotor ``rotor_index`` (0-based) is 0
    (``off``) or held at its value of the first affected step (``stuck``)."""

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
        self.trigger = Trigger(spec)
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


def rotor_loss_from(faults: Iterable, rotor_index: int = DEFAULT_ROTOR_INDEX, mode: str = DEFAULT_ROTOR_MODE,
                    n_rotors: int = 6, source: str = "rotor_loss") -> RotorLoss | None:
    """The :class:`RotorLoss` of the first ``rotor_loss`` spec in ``faults`` (one failed rotor), or None."""
    specs = [f for f in parse_faults(faults) if f.name == "rotor_loss"]
    return RotorLoss(specs[0], rotor_index, mode, n_rotors, source=source) if specs else None


class CommandStall(FaultWindows):
    """The ``command_stall`` faults of a spec list (stage ``command``): the control periods they
    cover are stepped but their command is not delivered (the nmpc node does not publish it; the
    in-process loop does not pass it on), so the rotorcraft's input watchdog must catch it."""

    def __init__(self, faults: Iterable) -> None:
        super().__init__(f for f in parse_faults(faults) if f.name == "command_stall")

    def blocks(self, t: float) -> bool:
        """Whether the command of the period at ``t`` (s) is held back (counted)."""
        return bool(self.faults) and self.hit("command_stall", t)


class FaultyController:
    """A controller whose QP fails on the steps covered by ``qp_fail`` faults (stage ``controller``).

    Parameters
    ----------
    controller
        Any object with ``step(inp, ref)``, ``counters`` and ``reset``; every other attribute passes through.
    faults : iterable of FaultSpec or str
        Faults; those of another stage are ignored here.
    target : optional
        The NMPC whose ``fail_next_qp`` hook is set (default ``controller`` itself); needed only
        when there are qp_fail faults.  The step time is the input's time ``inp.t``.
    """

    def __init__(self, controller, faults: Iterable, target=None) -> None:
        self.controller = controller
        self.windows = FaultWindows(f for f in parse_faults(faults) if f.name in faults_at("controller"))
        self.faults = self.windows.faults
        target = controller if target is None else target
        if self.faults and not hasattr(target, "fail_next_qp"):
            raise ConfigError("FaultyController", "qp_fail", None, "a controller with the fail_next_qp test hook")
        self._target = target

    def __getattr__(self, name):
        return getattr(self.__dict__["controller"], name)

    @property
    def inner(self):
        return self._target

    @property
    def counters(self):
        return self.controller.counters

    @property
    def injected_qp_failures(self) -> int:
        return self.windows.injected.get("qp_fail", 0)

    def first_injection_s(self, name: str = "qp_fail") -> float | None:
        return self.windows.first_injection_s(name)

    def reset(self, gamma_n=None) -> None:
        self.controller.reset(gamma_n)

    def step(self, inp, ref):
        if self.faults and self.windows.hit("qp_fail", float(inp.t)):
            self._target.fail_next_qp = max(1, int(self._target.fail_next_qp))
        return self.controller.step(inp, ref)
