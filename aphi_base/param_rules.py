"""The named custom validators of the parameter schema: rules a single bound cannot say.

A schema entry lists its rules by name (``validation.custom``); :meth:`aphi_base.schema.Schema.validate`
runs each rule once every key it reads is among the values validated (a node that declares only
``nmpc.T_s`` does not run the rules that also need ``contact.timestep``).  Each rule is written
here once; ``check`` gets the normalised flat values and raises ConfigError naming the key.
A rule with ``check = None`` is documented here and checked where its value is parsed (named in
its text).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from aphi_base.errors import ConfigError

Values = Mapping[str, Any]


@dataclass(frozen=True)
class Rule:
    """One cross-field (or structural) rule."""

    name: str
    keys: tuple[str, ...]
    """Every dotted key the rule reads; it runs only when all are present."""
    text: str
    """One line for the descriptors' additional_constraints and the reference."""
    check: Callable[[Values, str], None] | None
    """Raises ConfigError; None: checked where the value is parsed (see ``text``)."""


RULES: dict[str, Rule] = {}


def _rule(name: str, keys: tuple[str, ...], text: str):
    def register(fn):
        RULES[name] = Rule(name, keys, text, fn)
        return fn
    return register


def _documented(name: str, keys: tuple[str, ...], text: str) -> None:
    RULES[name] = Rule(name, keys, text, None)


# --------------------------------------------------------------------------- robot


@_rule("inertia_spd", ("robot.inertia",), "a symmetric positive definite 3x3 matrix, row-major")
def _inertia(v: Values, source: str) -> None:
    inertia = v["robot.inertia"]
    J = np.array(inertia, dtype=float).reshape(3, 3)
    if not np.allclose(J, J.T, atol=1e-12):
        raise ConfigError(source, "robot.inertia", inertia, "a symmetric 3x3 matrix (row-major, 9 numbers)")
    if np.min(np.linalg.eigvalsh(J)) <= 0.0:
        raise ConfigError(source, "robot.inertia", inertia, "a positive definite matrix (all eigenvalues > 0)")


@_rule("thrust_limits", ("robot.rotors.thrust_min", "robot.rotors.thrust_max"), "thrust_min < thrust_max")
def _thrust_limits(v: Values, source: str) -> None:
    tmin, tmax = v["robot.rotors.thrust_min"], v["robot.rotors.thrust_max"]
    if not tmin < tmax:
        raise ConfigError(source, "robot.rotors.thrust_max", tmax, f"a number > thrust_min = {tmin} (limits reversed)")


_RATE_KEYS = ("robot.rotor_rate.speed_ref", "robot.rotor_rate.accel_max_at_zero", "robot.rotor_rate.accel_max_slope",
              "robot.rotor_rate.decel_max_at_zero", "robot.rotor_rate.decel_max_slope",
              "robot.rotors.thrust_min", "robot.rotors.thrust_max", "robot.rotors.thrust_coefficient")


@_rule("rotor_rate_bounds", _RATE_KEYS,
       "leaves a positive acceleration bound at the maximum speed and a positive deceleration bound at the minimum")
def _rotor_rate(v: Values, source: str) -> None:
    cf = v["robot.rotors.thrust_coefficient"]
    w_max = math.sqrt(v["robot.rotors.thrust_max"] / cf)
    w_min = math.sqrt(max(v["robot.rotors.thrust_min"], 0.0) / cf)
    ref = v["robot.rotor_rate.speed_ref"]
    slope = v["robot.rotor_rate.accel_max_slope"]
    if v["robot.rotor_rate.accel_max_at_zero"] - slope * w_max / ref <= 0.0:
        raise ConfigError(source, "robot.rotor_rate.accel_max_slope", slope,
                          "a slope leaving a positive acceleration bound at the maximum speed")
    slope = v["robot.rotor_rate.decel_max_slope"]
    if v["robot.rotor_rate.decel_max_at_zero"] + slope * w_min / ref <= 0.0:
        raise ConfigError(source, "robot.rotor_rate.decel_max_slope", slope,
                          "a slope leaving a positive deceleration bound at the minimum speed")


@_rule("tip_mass", ("robot.end_effector.tip_mass", "robot.mass"), "< 10 % of robot.mass")
def _tip_mass(v: Values, source: str) -> None:
    m, mass = v["robot.end_effector.tip_mass"], v["robot.mass"]
    if m >= 0.1 * mass:
        raise ConfigError(source, "robot.end_effector.tip_mass", m, f"a mass < 10 % of robot.mass = {mass}")


# --------------------------------------------------------------------------- controllers


@_rule("shooting_interval", ("nmpc.T_st", "nmpc.T_s"), ">= nmpc.T_s (Eq. 4.12)")
def _shooting(v: Values, source: str) -> None:
    T_st, T_s = v["nmpc.T_st"], v["nmpc.T_s"]
    if T_st < T_s:
        raise ConfigError(source, "nmpc.T_st", T_st, f"a shooting interval >= T_s = {T_s} (Eq. 4.12)")


@_rule("switch_hysteresis", ("nmpc.contact_switch.hysteresis", "nmpc.contact_switch.force_threshold"),
       "< nmpc.contact_switch.force_threshold")
def _hysteresis(v: Values, source: str) -> None:
    h, a = v["nmpc.contact_switch.hysteresis"], v["nmpc.contact_switch.force_threshold"]
    if h >= a:
        raise ConfigError(source, "nmpc.contact_switch.hysteresis", h, f"a value < force_threshold = {a}")


@_rule("attitude_reference_intent", ("nmpc.friction_attitude_reference", "nmpc.friction_direction"),
       "needs nmpc.friction_direction: intent")
def _attitude_reference_intent(v: Values, source: str) -> None:
    if v["nmpc.friction_attitude_reference"] and v["nmpc.friction_direction"] != "intent":
        raise ConfigError(source, "nmpc.friction_attitude_reference", True,
                          f"false with nmpc.friction_direction = {v['nmpc.friction_direction']!r} (the attitude "
                          "reference balances the intent friction: friction_direction intent)")


def check_thrust_bound(source: str, thrust_max_n: float, thrust_min_n: float, robot_thrust_max_n: float) -> None:
    """ConfigError unless thrust_min < nmpc.thrust_max <= the robot's upper bound."""
    if not thrust_min_n < thrust_max_n <= robot_thrust_max_n:
        raise ConfigError(source, "nmpc.thrust_max", thrust_max_n,
                          f"a bound in ({thrust_min_n}, {robot_thrust_max_n}] N")


@_rule("thrust_within_robot", ("nmpc.thrust_max", "robot.rotors.thrust_min", "robot.rotors.thrust_max"),
       "in (robot.rotors.thrust_min, robot.rotors.thrust_max]")
def _thrust_within_robot(v: Values, source: str) -> None:
    check_thrust_bound(source, v["nmpc.thrust_max"], v["robot.rotors.thrust_min"], v["robot.rotors.thrust_max"])


@_rule("period_multiple_of_timestep", ("nmpc.T_s", "contact.timestep"), "a multiple of contact.timestep")
def _period(v: Values, source: str) -> None:
    T_s, dt = v["nmpc.T_s"], v["contact.timestep"]
    ratio = T_s / dt  # inf for a denormal timestep (> 0, so the schema passes it): not a multiple
    if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(source, "nmpc.T_s", T_s, f"a multiple of contact.timestep = {dt}")


@_rule("observer_gain_period", ("nmpc.disturbance_observer_gain", "nmpc.T_s"), "below 1 / nmpc.T_s")
def _observer_gain(v: Values, source: str) -> None:
    K, T_s = v["nmpc.disturbance_observer_gain"], v["nmpc.T_s"]
    if K * T_s >= 1.0:  # the discrete observer's pole 1 - K T_s must stay in (0, 1)
        raise ConfigError(source, "nmpc.disturbance_observer_gain", K, f"below 1 / nmpc.T_s = {1.0 / T_s} 1/s")


# --------------------------------------------------------------------------- estimator, F/T filter


@_rule("history_two_samples", ("estimator.history_length", "estimator.imu_rate"), ">= 2 / estimator.imu_rate")
def _history(v: Values, source: str) -> None:
    history, rate = v["estimator.history_length"], v["estimator.imu_rate"]
    if history * rate < 2.0:
        raise ConfigError(source, "estimator.history_length", history,
                          f"at least two IMU periods (>= {2.0 / rate} s)")


@_rule("covariance_step_range", ("estimator.covariance_step", "estimator.imu_rate", "estimator.history_length"),
       "in [1 / estimator.imu_rate, estimator.history_length)")
def _covariance_step(v: Values, source: str) -> None:
    step, rate, history = v["estimator.covariance_step"], v["estimator.imu_rate"], v["estimator.history_length"]
    if not (1.0 / rate <= step < history):
        raise ConfigError(source, "estimator.covariance_step", step,
                          f"a number in [1 / imu_rate, history_length) = [{1.0 / rate}, {history})")


@_rule("above_gravity", ("estimator.max_specific_force", "estimator.gravity"), "> estimator.gravity (hover reads g)")
def _above_gravity(v: Values, source: str) -> None:
    f, g = v["estimator.max_specific_force"], v["estimator.gravity"]
    if f <= g:
        raise ConfigError(source, "estimator.max_specific_force", f, f"a number > gravity = {g} (hover reads g)")


@_rule("below_nyquist", ("ft_filter.cutoff", "ft_filter.sample_rate"), "< ft_filter.sample_rate / 2 (Nyquist)")
def _nyquist(v: Values, source: str) -> None:
    cutoff, rate = v["ft_filter.cutoff"], v["ft_filter.sample_rate"]
    if not cutoff < 0.5 * rate:
        raise ConfigError(source, "ft_filter.cutoff", cutoff, f"a number < sample_rate / 2 = {0.5 * rate} Hz (Nyquist)")


# --------------------------------------------------------------------------- maneuver


_MANEUVER = ("maneuver.times", "maneuver.positions", "maneuver.yaws", "maneuver.force_times", "maneuver.forces",
             "maneuver.phase_times", "maneuver.phase_names")


@_rule("maneuver_lengths", _MANEUVER,
       "positions: 3 per times entry, yaws: 1 per times entry, forces: 3 per force_times entry, "
       "phase_names: 1 per phase_times entry")
def _maneuver(v: Values, source: str) -> None:
    n, nf, npt = len(v["maneuver.times"]), len(v["maneuver.force_times"]), len(v["maneuver.phase_times"])
    for key, want in (("maneuver.positions", 3 * n), ("maneuver.yaws", n), ("maneuver.forces", 3 * nf)):
        if len(v[key]) != want:
            raise ConfigError(source, key, v[key], f"a list of exactly {want} numbers (got {len(v[key])})")
    names = v["maneuver.phase_names"]
    if len(names) != npt:
        raise ConfigError(source, "maneuver.phase_names", names,
                          f"a list of {npt} non-empty names (one per phase_times entry)")


# --------------------------------------------------------------------------- rotorcraft, faults


@_rule("rotor_index", ("rotorcraft.fault_rotor", "robot.rotors.count"), "< robot.rotors.count")
def _rotor_index(v: Values, source: str) -> None:
    i, n = v["rotorcraft.fault_rotor"], v["robot.rotors.count"]
    if not 0 <= i <= n - 1:
        raise ConfigError(source, "rotorcraft.fault_rotor", i, f"an integer in [0, {n - 1}]")


@_rule("cpu_list", ("realtime.cpu_affinity",), "distinct CPU numbers >= 0 (each one this machine offers the "
                                              "process: checked by aphi_ros.rt_setup when applied)")
def _cpu_list(v: Values, source: str) -> None:
    cpus = list(v["realtime.cpu_affinity"])
    if any(c < 0 for c in cpus) or len(set(cpus)) != len(cpus):
        raise ConfigError(source, "realtime.cpu_affinity", cpus, "distinct CPU numbers >= 0")


_documented("fault_specs", (), "each NAME@T[:DURATION] of a fault this node injects (grammar and names: aphi_faults, "
                               "checked when the node parses them)")
_documented("rate_window", (), "holds at least one sample of the monitored streams (checked by RateWatchdogParams)")
_documented("output_file", (), "empty (none) or a file the node writes when it stops (its folder is created; a "
                               "file that cannot be written is an error then)")
_documented("contract_nodes", (), "node names of the topic contract, aphi_msgs_doc/topics.yaml (checked by the "
                                  "simulator)")
_documented("wall_is_surface", (), "a key of world.surfaces (checked by aphi_base.params.world_from_params)")
_documented("surface_frame", (), "normal of unit length (within 1e-6), at most 20 deg from horizontal; tangent not "
                                 "parallel to it (checked by aphi_base.surface.surface_from_values)")


_DIST = ("disturbances.kinds", "disturbances.start_s", "disturbances.duration_s", "disturbances.forces_N")


@_rule("disturbance_lengths", _DIST, "start_s, duration_s: 1 per kinds entry; forces_N: 3 per kinds entry, >= 0 "
                                     "for turbulence")
def _disturbances(v: Values, source: str) -> None:
    n = len(v["disturbances.kinds"])
    for key, want in (("disturbances.start_s", n), ("disturbances.duration_s", n), ("disturbances.forces_N", 3 * n)):
        if len(v[key]) != want:
            raise ConfigError(source, key, v[key], f"a list of exactly {want} numbers (got {len(v[key])})")
    f = v["disturbances.forces_N"]
    for i, kind in enumerate(v["disturbances.kinds"]):
        if kind == "turbulence" and min(f[3 * i:3 * i + 3]) < 0.0:
            raise ConfigError(source, "disturbances.forces_N", f, f"standard deviations >= 0 for turbulence {i}")
