"""The safety supervisor of the control stack: stale or invalid estimates, dead references, rotor failures.

Pure numpy, no rclpy: the same object runs in the in-process loop and inside the nmpc node.

:class:`SafetySupervisor` wraps any controller with the ``step(inp, ref)`` / ``counters`` /
``reset`` interface of :class:`~aphi_control.core.controllers.NmpcController` (issue 6, item 4):

- *fresh* estimate: ``now - inp.t <= max_estimate_age_s`` (20 ms); *good*: fresh, flagged valid
  (the flag counts from ``validity_settle_s`` after the first step on) and finite.  ``now`` is the time the step is computed for: the ``now`` argument, else the
  ``clock`` callable, else the supervisor's own clock (the previous ``now`` plus
  ``control_period_s``; the first step starts it at ``inp.t``).
- mode ``nominal``: good estimates go to the wrapped controller unchanged.
- mode ``hold``: a stale, invalid or non-finite estimate: the last command is repeated
  (zero-order hold, u = 0, the wrapped controller is not called).  A good estimate within
  ``hold_time_s`` returns to ``nominal``.
- mode ``safe_retract`` (latched until :meth:`SafetySupervisor.reset`, like a flight stack's
  failsafe): entered when the estimate stayed bad for ``hold_time_s``; at once on
  :meth:`SafetySupervisor.notify_rotor_failure`; with a good estimate, at once on a *stale
  reference* (``now - ref.t0 > max_reference_age_s``: the task's reference source is dead, the
  last horizon no longer describes the task) or a *stale force* (``now - force_t >
  max_force_age_s`` when :meth:`SafetySupervisor.step` is given the force's time ``force_t``: the
  F/T source is dead, contact control is blind).  (With a bad estimate the estimate's hold comes
  first: when the estimator stalls, everything downstream of it goes stale with it, and an
  estimate back within ``hold_time_s`` must not find the mode latched.)  A stale force is
  replaced by 0 (out of contact: the retract leaves the wall, and a frozen push force would keep
  a contact-mode controller pushing).  ``safe_reason`` names the cause
  (:data:`SAFE_REASONS`).  The reference is replaced by a retract-and-hover
  horizon: from the last good end-effector position, a rest-to-rest quintic over
  ``retract_time_s`` to ``retract_distance_m`` along -y_S (away from the wall), then hover there;
  force reference 0, yaw held.  The controller is fed the current estimate when it is fresh and
  finite, even if flagged invalid (an IMU-bridged estimate during a motion-capture dropout drifts
  by < 1 mm in 0.5 s, see :mod:`~aphi_control.core.estimator`).  When the estimate is stale (no
  IMU: the estimate is frozen) or non-finite, the last command is held instead: a retract run
  open-loop on a frozen state would accelerate away without bound.  Leaving a dead estimator is
  the graph's job (pom's rate watchdog, rotorcraft's input watchdog).
- every command: a non-finite (or wrongly shaped) rotor-speed command is replaced by the last
  finite one and counted; the wrapped controller's thrust state is set back to the last finite
  thrust command so the next step starts from a finite state.  A non-finite command never leaves
  the supervisor.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from aphi_base.config_reader import config_dir, packaged_parameters
from aphi_base.errors import ConfigError
from aphi_base.schema import section_values
from aphi_control.core.state import ControllerInput, all_finite
from aphi_base.trajectory import ReferenceHorizon, Waypoint, WaypointTrajectory

MODE_NOMINAL = "nominal"
MODE_HOLD = "hold"
MODE_SAFE_RETRACT = "safe_retract"
MODES = (MODE_NOMINAL, MODE_HOLD, MODE_SAFE_RETRACT)

STATUS_HOLD_STALE = "hold_stale_estimate"
STATUS_HOLD_INVALID = "hold_invalid_estimate"
STATUS_HOLD_NONFINITE = "hold_nonfinite_estimate"
STATUS_COMMAND_BLOCKED = "nonfinite_command_blocked"

REASON_STALE_ESTIMATE = "stale_estimate"
REASON_INVALID_ESTIMATE = "invalid_estimate"
REASON_NONFINITE_ESTIMATE = "nonfinite_estimate"
REASON_STALE_REFERENCE = "stale_reference"
REASON_STALE_FORCE = "stale_force"
REASON_ROTOR_FAILURE = "rotor_failure"
SAFE_REASONS = (REASON_STALE_ESTIMATE, REASON_INVALID_ESTIMATE, REASON_NONFINITE_ESTIMATE, REASON_STALE_REFERENCE,
                REASON_STALE_FORCE, REASON_ROTOR_FAILURE)
"""Why ``safe_retract`` was entered (``SafetySupervisor.safe_reason``)."""
_HOLD_REASON = {STATUS_HOLD_STALE: REASON_STALE_ESTIMATE, STATUS_HOLD_INVALID: REASON_INVALID_ESTIMATE,
                STATUS_HOLD_NONFINITE: REASON_NONFINITE_ESTIMATE}

_TIME_TOL = 1e-9


def _check(source: str, key: str, value, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(source, key, value, expected)


def _finite_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


# --------------------------------------------------------------------------- supervisor


@dataclass(frozen=True)
class SafetyParams:
    """Thresholds and the safe behaviour of :class:`SafetySupervisor` (validated on construction)."""

    max_estimate_age_s: float
    """An estimate older than this (``now - inp.t``) is stale (s); issue 6: 20 ms."""
    hold_time_s: float
    """How long the last command is held on bad estimates before the safe retract (s)."""
    max_reference_age_s: float
    """A reference horizon whose start ``ref.t0`` is older than this is stale: safe retract at once (s).
    12 control periods: one lost or late horizon is tolerated, a dead reference source is not."""
    max_force_age_s: float
    """A contact force older than this (``now - force_t``) is stale: safe retract at once, force
    treated as 0 (s)."""
    retract_distance_m: float
    """Distance of the retract along -y_S from the last good end-effector position (m)."""
    retract_time_s: float
    """Duration of the rest-to-rest retract (s); 0.3 m in 2 s peaks at 0.28 m/s."""
    surface_normal_world: tuple[float, float, float]
    """y_S in F_W, pointing into the wall (unit length after normalisation); the retract goes along -y_S."""
    control_period_s: float
    """Step period of the supervisor's own clock, used when neither ``now`` nor a clock is given (s)."""
    validity_settle_s: float
    """For this long after the first step an estimate flagged invalid (but fresh and finite) counts
    as valid: pom's estimate converges from its initialisation first (seen: invalid from 4 to 16 ms
    while the initial velocity covariance inflates the position std past its bound), which is not a
    loss of the estimate (s; 0 = judge the flag from the first step)."""
    source: str = field(default="SafetyParams", compare=False)
    """Where the values came from (for error messages)."""

    def __post_init__(self) -> None:
        s = self.source
        for key in ("max_estimate_age_s", "hold_time_s", "max_reference_age_s", "max_force_age_s",
                    "retract_distance_m", "retract_time_s", "control_period_s"):
            v = getattr(self, key)
            _check(s, key, v, _finite_number(v) and v > 0.0, "a finite number > 0")
        v = self.validity_settle_s
        _check(s, "validity_settle_s", v, _finite_number(v) and 0.0 <= v <= 10.0, "a number in [0, 10] s")
        _check(s, "retract_distance_m", self.retract_distance_m, self.retract_distance_m <= 5.0,
               "a distance <= 5 m")
        n = self.surface_normal_world
        ok = (isinstance(n, (tuple, list)) and len(n) == 3 and all(_finite_number(x) for x in n)
              and math.sqrt(sum(float(x) ** 2 for x in n)) > 1e-6)
        _check(s, "surface_normal_world", n, ok, "3 finite numbers, not all zero")

    @property
    def retract_direction_world(self) -> np.ndarray:
        """-y_S in F_W, unit (3,)."""
        n = np.asarray(self.surface_normal_world, dtype=float)
        return -n / np.linalg.norm(n)


SURFACE_NORMAL_WORLD = (0.0, 1.0, 0.0)
"""y_S in F_W of the thesis wall (R_S = I); the nmpc node and the in-process loop replace it by the
normal of the run's surface (world.surfaces.<world.wall>)."""


def safety_params_from(params: Mapping, source: str = "<dict>") -> SafetyParams:
    """:class:`SafetyParams` from the ``nmpc_node`` thresholds and ``nmpc.T_s`` (the step of the
    supervisor's own clock) of a ``ros__parameters`` mapping (schema: config/schema/nmpc_node.yaml)."""
    v = section_values(params, ("nmpc_node", "nmpc.T_s"), source)
    q = "nmpc_node."
    return SafetyParams(max_estimate_age_s=v[q + "max_estimate_age"], hold_time_s=v[q + "hold_time"],
                        max_reference_age_s=v[q + "max_reference_age"], max_force_age_s=v[q + "max_force_age"],
                        retract_distance_m=v[q + "retract_distance"], retract_time_s=v[q + "retract_time"],
                        surface_normal_world=SURFACE_NORMAL_WORLD, control_period_s=v["nmpc.T_s"],
                        validity_settle_s=v[q + "validity_settle"], source=source)


def load_safety_params() -> SafetyParams:
    """The packaged :class:`SafetyParams` (the nmpc node's parameters in config/)."""
    return safety_params_from(packaged_parameters("nmpc"), str(config_dir()))


@dataclass
class SafetyCounters:
    """Supervisor events since construction / reset (control steps unless stated)."""

    stale_estimates: int = 0
    """Steps with an estimate older than ``max_estimate_age_s``."""
    invalid_estimates: int = 0
    """Steps with an estimate flagged invalid or non-finite."""
    stale_references: int = 0
    """Steps with a reference horizon older than ``max_reference_age_s``."""
    stale_forces: int = 0
    """Steps with a contact force older than ``max_force_age_s``."""
    held_commands: int = 0
    """Steps that repeated the last command instead of calling the controller."""
    safe_mode_entries: int = 0
    """Entries into ``safe_retract``."""
    rotor_failures: int = 0
    """Rotor failures reported through :meth:`SafetySupervisor.notify_rotor_failure`."""
    nonfinite_commands_blocked: int = 0
    """Non-finite commands replaced by the last finite one."""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class SupervisedCounters:
    """The wrapped controller's counters and the supervisor's, read as one object."""

    def __init__(self, own: SafetyCounters, inner) -> None:
        self._own = own
        self._inner = inner

    def __getattr__(self, name):
        own = self.__dict__.get("_own")
        if own is not None and hasattr(own, name):
            return getattr(own, name)
        return getattr(self.__dict__["_inner"], name)

    def as_dict(self) -> dict:
        inner = self._inner.as_dict() if self._inner is not None else {}
        return {**inner, **self._own.as_dict()}


def innermost(controller):
    """Follow ``.inner`` down to the last object that has none (the NMPC, owner of ``gamma_cmd``).

    Wrappers (cascaded controller, fault injector, this supervisor) all expose ``.inner``."""
    c = controller
    for _ in range(16):
        nxt = c.__dict__.get("inner") if "inner" in getattr(c, "__dict__", {}) else None
        if nxt is None and isinstance(getattr(type(c), "inner", None), property):
            nxt = getattr(c, "inner")
        if nxt is None or nxt is c:
            return c
        c = nxt
    return c


class SafetySupervisor:
    """Estimate supervisor and command guard around a controller (see the module doc).

    Parameters
    ----------
    controller
        Any object with ``step(inp, ref) -> StepResult``, ``counters`` and ``reset``.
    params : SafetyParams, optional
        Thresholds and the retract (defaults: 20 ms, 0.1 s hold, 0.3 m in 2 s along -y_W).
    clock : callable, optional
        ``clock() -> now`` (s), used when :meth:`step` gets no ``now``.
    initial_command_hz : array (n,), optional
        Command held before the first finite command; default the wrapped NMPC's initial thrust
        command converted to speed (hover).
    """

    def __init__(self, controller, params: SafetyParams | None = None, *,
                 clock: Callable[[], float] | None = None, initial_command_hz=None) -> None:
        self.controller = controller
        self.params = params if params is not None else load_safety_params()
        self.clock = clock
        self.safety_counters = SafetyCounters()
        self._initial_command_arg = initial_command_hz
        self._initial_command = self._initial_speed(initial_command_hz)
        self._clear_state()

    # ------------------------------------------------------------------ interface

    @property
    def inner(self):
        """The wrapped NMPC (owner of ``gamma_cmd``): what the harness reads the command from."""
        return innermost(self.controller)

    @property
    def gamma_cmd(self) -> np.ndarray:
        return self.inner.gamma_cmd

    @property
    def counters(self) -> SupervisedCounters:
        return SupervisedCounters(self.safety_counters, getattr(self.controller, "counters", None))

    @property
    def _ref(self) -> ReferenceHorizon | None:
        """The reference the controller actually used (the harness logs it)."""
        inner_ref = getattr(self.controller, "_ref", None)
        return inner_ref if inner_ref is not None else self._used_ref

    @property
    def bad_since(self) -> float | None:
        """Start (s) of the current run of bad estimates (kept once ``safe_retract`` is latched);
        None while the estimate is good."""
        return self._t_bad

    @property
    def retract_horizon_source(self) -> WaypointTrajectory | None:
        """The retract trajectory of the current safe mode (None outside it)."""
        return self._retract

    def reset(self, gamma_n=None) -> None:
        """Reset the wrapped controller, the counters and the mode (leaves ``safe_retract``)."""
        self.controller.reset(gamma_n)
        self.safety_counters = SafetyCounters()
        self._initial_command = self._initial_speed(self._initial_command_arg if gamma_n is None else None)
        self._clear_state()

    def notify_rotor_failure(self, t: float, rotor: int | None = None) -> None:
        """A rotor failure was detected at ``t`` (s): go to ``safe_retract`` now."""
        self.safety_counters.rotor_failures += 1
        self.failed_rotor = rotor
        if self.mode != MODE_SAFE_RETRACT:
            self._enter_safe(float(t), None, REASON_ROTOR_FAILURE)

    # ------------------------------------------------------------------ the step

    def step(self, inp: ControllerInput, ref: ReferenceHorizon, now: float | None = None,
             force_t: float | None = None):
        """One supervised control step; returns the (possibly replaced) StepResult.

        Parameters
        ----------
        inp : ControllerInput
            The estimate (stamped ``inp.t``, s) and the measured contact force (F_S, N).
        ref : ReferenceHorizon
            The task's reference horizon, starting at ``ref.t0`` (s).
        now : float, optional
            The time the step is computed for (s); see the module doc for the default.
        force_t : float, optional
            The time of ``inp.f_contact_surface`` (s) if it can differ from the estimate's (the
            graph joins two streams); None: the force is as fresh as the estimate.
        """
        now = self._now(inp, now)
        age = now - float(inp.t)
        fresh = math.isfinite(age) and age <= self.params.max_estimate_age_s + _TIME_TOL
        c = self.safety_counters
        ref_age = now - float(ref.t0)
        ref_stale = not (math.isfinite(ref_age) and ref_age <= self.params.max_reference_age_s + _TIME_TOL)
        force_age = 0.0 if force_t is None else now - float(force_t)
        force_stale = not (math.isfinite(force_age) and force_age <= self.params.max_force_age_s + _TIME_TOL)
        self.last_reference_age_s, self.last_force_age_s = ref_age, force_age
        if ref_stale:
            c.stale_references += 1
        if force_stale:
            c.stale_forces += 1
            inp = dataclasses.replace(inp, f_contact_surface=np.zeros(3))  # out of contact (module doc)
        finite = inp.is_finite()
        if self._t_first_step is None:
            self._t_first_step = now
        settling = now - self._t_first_step < self.params.validity_settle_s - _TIME_TOL
        valid = (bool(inp.valid) or settling) and finite
        if not fresh:
            c.stale_estimates += 1
        if not valid:
            c.invalid_estimates += 1
        self.last_estimate_age_s = age
        good = fresh and valid
        if good:
            self._last_good = inp
        status = STATUS_HOLD_STALE if not fresh else (STATUS_HOLD_INVALID if finite else STATUS_HOLD_NONFINITE)
        if self.mode != MODE_SAFE_RETRACT and good and (ref_stale or force_stale):
            self._enter_safe(now, inp, REASON_STALE_REFERENCE if ref_stale else REASON_STALE_FORCE)

        if self.mode == MODE_SAFE_RETRACT:
            if fresh and finite:
                return self._run(inp, self._retract_horizon(now, ref))
            return self._hold(inp, status)
        if good:
            self.mode = MODE_NOMINAL
            self._t_bad = None
            self._used_ref = None
            return self._run(inp, ref)
        if self._t_bad is None:
            self._t_bad = now
            self.t_first_bad = now if self.t_first_bad is None else self.t_first_bad
        if now - self._t_bad >= self.params.hold_time_s - _TIME_TOL:
            self._enter_safe(now, inp, _HOLD_REASON[status])
            if fresh and finite:
                return self._run(inp, self._retract_horizon(now, ref))
            return self._hold(inp, status)
        self.mode = MODE_HOLD
        return self._hold(inp, status)

    # ------------------------------------------------------------------ internals

    def _clear_state(self) -> None:
        self.mode = MODE_NOMINAL
        self._t_bad: float | None = None
        self._now_prev: float | None = None
        self._t_first_step: float | None = None
        self._last_good: ControllerInput | None = None
        self._last_result = None
        self._last_command = self._initial_command.copy()
        inner = self.inner
        g = getattr(inner, "gamma_cmd", None)
        self._last_gamma = np.array(g, dtype=float) if g is not None else np.full(self._initial_command.shape, np.nan)
        self._retract: WaypointTrajectory | None = None
        self._retract_ref: ReferenceHorizon | None = None
        self._used_ref: ReferenceHorizon | None = None
        self.t_safe_entry: float | None = None
        self.t_first_bad: float | None = None
        self.failed_rotor: int | None = None
        self.safe_reason: str | None = None
        """Why ``safe_retract`` was entered, one of :data:`SAFE_REASONS` (None outside it)."""
        self.last_estimate_age_s = 0.0
        self.last_reference_age_s = 0.0
        self.last_force_age_s = 0.0

    def _initial_speed(self, initial_command_hz) -> np.ndarray:
        if initial_command_hz is not None:
            w = np.asarray(initial_command_hz, dtype=float).reshape(-1)
        else:
            inner = innermost(self.controller)
            g, robot = getattr(inner, "gamma_cmd", None), getattr(inner, "robot", None)
            if g is None or robot is None:
                raise ConfigError("SafetySupervisor", "initial_command_hz", None,
                                  "a command (the wrapped controller has no gamma_cmd / robot to derive it)")
            w = np.sqrt(np.maximum(np.asarray(g, dtype=float), 0.0) / robot.rotors.thrust_coefficient)
        if w.size == 0 or not np.isfinite(w).all() or (w < 0.0).any():
            raise ConfigError("SafetySupervisor", "initial_command_hz", w.tolist(), "finite speeds >= 0 Hz")
        return w

    def _now(self, inp: ControllerInput, now: float | None) -> float:
        if now is None and self.clock is not None:
            now = self.clock()
        if now is None:
            now = float(inp.t) if self._now_prev is None else self._now_prev + self.params.control_period_s
        now = float(now)
        if not math.isfinite(now):  # a broken clock: keep counting on our own
            now = (self._now_prev + self.params.control_period_s) if self._now_prev is not None else 0.0
        self._now_prev = now
        return now

    def _enter_safe(self, now: float, inp: ControllerInput | None, reason: str) -> None:
        self.mode = MODE_SAFE_RETRACT
        self.safety_counters.safe_mode_entries += 1
        self.t_safe_entry = now
        self.safe_reason = reason
        src = self._last_good if self._last_good is not None else inp
        if src is not None and np.isfinite(src.p_world_ee).all():
            p0 = np.array(src.p_world_ee, dtype=float)
            yaw = float(src.eta[2]) if np.isfinite(src.eta[2]) else 0.0
        else:  # nothing finite was ever seen: retract from the first point of the last reference
            p0, yaw = None, 0.0
        self._retract_p0, self._retract_yaw = p0, yaw
        self._retract = None

    def _retract_horizon(self, now: float, ref: ReferenceHorizon) -> ReferenceHorizon:
        if self._retract is None:
            p0 = self._retract_p0 if self._retract_p0 is not None else np.array(ref.p_world_ee[0], dtype=float)
            if not np.isfinite(p0).all():
                p0 = np.zeros(3)
            t0 = self.t_safe_entry if self.t_safe_entry is not None else now
            target = p0 + self.params.retract_distance_m * self.params.retract_direction_world
            self._retract = WaypointTrajectory(
                [Waypoint(t0, tuple(p0.tolist()), self._retract_yaw),
                 Waypoint(t0 + self.params.retract_time_s, tuple(target.tolist()), self._retract_yaw)],
                force_steps=[(t0, (0.0, 0.0, 0.0))], phases=[(t0, "retract")], source="safe_retract")
        self._retract_ref = self._retract.horizon(now, ref.N, ref.T_st, self._retract_ref)
        self._used_ref = self._retract_ref
        return self._retract_ref

    def _run(self, inp: ControllerInput, ref: ReferenceHorizon):
        res = self.controller.step(inp, ref)
        w = np.asarray(res.rotor_speed_cmd_hz, dtype=float)
        g = np.asarray(res.gamma_cmd_n, dtype=float)
        if w.shape != self._last_command.shape or not all_finite(w) or not all_finite(g):
            self.safety_counters.nonfinite_commands_blocked += 1
            inner = self.inner
            if hasattr(inner, "gamma_cmd") and np.isfinite(self._last_gamma).all():
                inner.gamma_cmd = self._last_gamma.copy()
            res = dataclasses.replace(res, rotor_speed_cmd_hz=self._last_command.copy(),
                                      gamma_cmd_n=self._last_gamma.copy(), u=np.zeros_like(self._last_command),
                                      status=STATUS_COMMAND_BLOCKED, fallback="hold")
        else:
            self._last_command = w.copy()
            self._last_gamma = g.copy()
        self._last_result = res
        return res

    def _hold(self, inp: ControllerInput, status: str):
        self.safety_counters.held_commands += 1
        last = self._last_result
        n = self._last_command.shape[0]
        if last is not None:
            res = dataclasses.replace(last, t=float(inp.t) if math.isfinite(float(inp.t)) else last.t,
                                      u=np.zeros(n), gamma_cmd_n=self._last_gamma.copy(),
                                      rotor_speed_cmd_hz=self._last_command.copy(), status=status, qp_status=-1,
                                      qp_iterations=0, fallback="hold", t_solve_ms=0.0, t_lin_ms=0.0, t_qp_ms=0.0,
                                      t_other_ms=0.0, cost=math.nan, counters=self.counters.as_dict(),
                                      u_solver=None)  # the controller was not called
        else:
            from aphi_control.core.controllers import StepResult

            t = float(inp.t) if math.isfinite(float(inp.t)) else 0.0
            res = StepResult(t=t, u=np.zeros(n), gamma_cmd_n=self._last_gamma.copy(),
                             rotor_speed_cmd_hz=self._last_command.copy(), status=status, qp_status=-1,
                             qp_iterations=0, kappa=0, fallback="hold", t_solve_ms=0.0, t_lin_ms=0.0, t_qp_ms=0.0,
                             t_other_ms=0.0, cost=math.nan, X_pred=np.zeros((0, 0)), U_pred=np.zeros((0, 0)),
                             counters=self.counters.as_dict())
        return res
