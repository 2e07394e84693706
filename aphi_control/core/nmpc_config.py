"""Typed, validated parameters of the NMPC controllers and the admittance loop (config/controllers.yaml).

Types, units and bounds: config/schema/nmpc.yaml and admittance.yaml (:mod:`aphi_base.schema`)."""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Mapping

from aphi_base.config_reader import load_config
from aphi_base.errors import ConfigError
from aphi_base.param_rules import check_thrust_bound
from aphi_base.schema import load_schema, section_values
from aphi_control.core import interaction_constraints as ic
from aphi_control.core.contact_prediction import ContactModelParams, contact_model_from_values, contact_model_to_flat

CONTROLLERS = ("cascaded", "impedance", "hybrid", "admittance")

#: Weight groups per controller, in output order (each group has 3 entries).
WEIGHT_GROUPS = {
    "cascaded": ("position", "velocity", "acceleration", "attitude", "angular_velocity", "angular_acceleration"),
    "impedance": ("impedance_error", "attitude", "angular_velocity", "angular_acceleration"),
    "hybrid": ("position", "velocity", "acceleration", "attitude", "angular_velocity", "angular_acceleration",
               "force"),
    "admittance": ("position", "velocity", "acceleration", "attitude", "angular_velocity", "angular_acceleration"),
}


@dataclass(frozen=True)
class ImpedanceParams:
    """Diagonal mass, damping and stiffness of a desired impedance (Eq. 3.1 / 3.9)."""

    mass: tuple[float, float, float]
    """M (kg) per world axis."""
    damping: tuple[float, float, float]
    """D (N s/m) per world axis."""
    stiffness: tuple[float, float, float]
    """K (N/m) per world axis."""


@dataclass(frozen=True)
class ContactSwitchParams:
    """Contact-mode switch of Section 3.4.3."""

    force_threshold_n: float
    """a: contact requires |f_c| > a (N)."""
    normal_error_threshold_m: float
    """b: contact requires |e_n| <= b, e_n the normal position error (m)."""
    hysteresis_n: float
    """Release when |f_c| < a - hysteresis (N); 0 reproduces the thesis rule."""


@dataclass(frozen=True)
class NmpcParams:
    """Everything the NMPC needs besides the robot."""

    controller: str
    """'cascaded', 'impedance', 'hybrid' or 'admittance' (predictive admittance)."""
    T_s: float
    """Control period (s)."""
    T_st: float
    """Shooting interval (s)."""
    N: int
    """Number of shooting intervals."""
    rk4_substeps: int
    """RK4 substeps per shooting interval."""
    qp_solver: str
    """'direct' (HPIPM C API) or 'conic' (casadi.conic('hpipm'))."""
    qp_mode: str
    """HPIPM mode."""
    qp_max_iter: int
    """HPIPM iteration cap."""
    qp_tol: float
    """HPIPM tolerance (on the duality measure in speed_abs mode, on all residuals otherwise)."""
    rate_bounds: str
    """'frozen': thrust-rate bounds evaluated at each stage's predicted gamma (box on u)."""
    shift: str
    """Warm start: 'interpolate' (shift the previous solution by T_s / T_st) or 'none'."""
    fallback: str
    """On QP failure or bad input: 'hold' (zero-order hold) or 'second_control'."""
    contact_force_state: str
    """f_c fed to the impedance / hybrid models: 'normal' (its normal component, the part the
    contact model of Section 2.4 describes) or 'full' (the measured 3D force)."""
    restart_on_switch: bool
    """On a contact-mode switch, re-simulate the warm start with the new model (gap-free)."""
    input_regularization: float
    """Weight on u = gamma_dot ((N/s)^-2)."""
    tiny_weight: float
    """Value replacing the zero weights of Tables 5.1-5.3."""
    terminal_weight_scale: float
    """Terminal weights = stage weights times this."""
    thrust_max_n: float
    """Upper thrust bound used by the controller (N); may be lower than the robot's."""
    attitude: str
    """Attitude in the NMPC state: 'euler' (ZYX angles, wrapped error; the thesis) or 'quaternion'
    (unit quaternion, rotation error; :mod:`aphi_control.core.quaternion`)."""
    disturbance_observer: bool
    """Estimate the external wrench and carry it over the horizon (:mod:`~aphi_control.core.disturbance_observer`)."""
    disturbance_observer_gain: float
    """Momentum observer gain K (1/s)."""
    disturbance_observer_force_limit_n: float
    """Bound on |d_force| (N)."""
    disturbance_observer_torque_limit_nm: float
    """Bound on |d_torque| (N m)."""
    disturbance_observer_start_time_s: float
    """Simulated time (s) from which the observer runs."""
    weights: tuple[float, ...]
    """Diagonal output weights of this controller, in output order (Tables 5.1-5.3)."""
    impedance: ImpedanceParams
    """Desired impedance of the impedance controller (Eq. 3.9)."""
    contact_switch: ContactSwitchParams
    """Hybrid contact-mode switch."""
    friction_prediction: bool
    """Coulomb friction of the surface in the impedance / hybrid prediction (issue 13 item 3,
    :mod:`~aphi_control.core.friction_model`)."""
    friction_estimation: bool
    """With ``friction_prediction``: mu estimated online (a stage parameter) instead of the surface's."""
    friction_smoothing_mps: float
    """eps (m/s) of the smooth friction direction v_t / sqrt(|v_t|^2 + eps^2)."""
    friction_estimation_tau_s: float
    """Time constant (s) of the online mu estimate."""
    friction_direction: str
    """What the predicted friction opposes: 'velocity' (the predicted tool velocity) or 'intent' (the
    motion the reference asks for from the measured position, :mod:`~aphi_control.core.friction_model`)."""
    friction_intent_tau_s: float
    """'intent': i = v_r + (p_r - p) / tau, tau (s)."""
    friction_intent_smoothing_mps: float
    """'intent': eps (m/s) below which the kinetic friction fades into the held one."""
    friction_attitude_reference: bool
    """'intent': the NMPC's attitude reference tilted by the attitude the friction needs
    (:mod:`~aphi_control.core.friction_attitude`)."""
    interaction: ic.InteractionConstraintParams
    """Soft interaction constraints (issue 13 item 4, :mod:`~aphi_control.core.interaction_constraints`)."""
    contact_model: ContactModelParams
    """Contact prediction and impact model (issue 13; :mod:`~aphi_control.core.contact_prediction`)."""
    admittance_contact_force: str
    """The predictive admittance's contact force: 'measured' or 'held' (without the collision
    impulse, :mod:`~aphi_control.core.held_force`); the other controllers do not read it."""
    source: str = "<dict>"
    """File the parameters came from."""

    @property
    def ny(self) -> int:
        return len(self.weights)

    def with_overrides(self, **changes) -> "NmpcParams":
        """A copy with fields replaced, validated again like a file (schema and cross-field rules).

        ``source`` among the changes names where the new values come from (a scenario file);
        ConfigError names the ``nmpc.*`` parameter of a bad value."""
        new = replace(self, **changes)
        flat = nmpc_to_flat(new)
        values = load_schema().select(("nmpc",)).validate(flat, new.source, partial=True)
        return _nmpc_from_values(values, new.controller, new.source)


def nmpc_to_flat(p: NmpcParams) -> dict:
    """The flat ``nmpc.*`` parameters that :func:`nmpc_from_params` read to build ``p`` (the weights of
    its own controller only); a weight vector of the wrong length is a ConfigError on ``nmpc.weights``."""
    flat = {f"nmpc.{key}": getattr(p, field) for field, key in _FIELD_KEYS.items()}
    groups = WEIGHT_GROUPS.get(p.controller)
    if groups is None:
        raise ConfigError(p.source, "nmpc.controller", p.controller, f"one of {list(CONTROLLERS)}")
    w = list(p.weights)
    if len(w) != 3 * len(groups):
        raise ConfigError(p.source, f"nmpc.weights.{p.controller}", w,
                          f"{3 * len(groups)} weights ({', '.join(groups)}: 3 each)")
    for i, g in enumerate(groups):
        flat[f"nmpc.weights.{p.controller}.{g}"] = w[3 * i:3 * i + 3]
    for k in ("mass", "damping", "stiffness"):
        flat[f"nmpc.impedance.{k}"] = list(getattr(p.impedance, k))
    cs = p.contact_switch
    flat["nmpc.contact_switch.force_threshold"] = cs.force_threshold_n
    flat["nmpc.contact_switch.normal_error_threshold"] = cs.normal_error_threshold_m
    flat["nmpc.contact_switch.hysteresis"] = cs.hysteresis_n
    flat.update(ic.params_to_flat(p.interaction))
    flat.update(contact_model_to_flat(p.contact_model))  # issue 13: contact prediction
    return flat


_FIELD_KEYS = {  # NmpcParams field -> its parameter under nmpc.
    "controller": "controller", "T_s": "T_s", "T_st": "T_st", "N": "N", "rk4_substeps": "rk4_substeps",
    "qp_solver": "qp_solver", "qp_mode": "qp_mode", "qp_max_iter": "qp_max_iter", "qp_tol": "qp_tol",
    "rate_bounds": "rate_bounds", "shift": "shift", "fallback": "fallback",
    "contact_force_state": "contact_force_state", "restart_on_switch": "restart_on_switch",
    "input_regularization": "input_regularization", "tiny_weight": "tiny_weight",
    "terminal_weight_scale": "terminal_weight_scale", "thrust_max_n": "thrust_max", "attitude": "attitude",
    "friction_prediction": "friction_prediction", "friction_estimation": "friction_estimation",
    "friction_smoothing_mps": "friction_smoothing", "friction_estimation_tau_s": "friction_estimation_time_constant",
    "friction_direction": "friction_direction", "friction_intent_tau_s": "friction_intent_time_constant",
    "friction_intent_smoothing_mps": "friction_intent_smoothing",
    "friction_attitude_reference": "friction_attitude_reference",
    # the disturbance observer (aphi_control.core.disturbance_observer)
    "disturbance_observer": "disturbance_observer", "disturbance_observer_gain": "disturbance_observer_gain",
    "disturbance_observer_force_limit_n": "disturbance_observer_force_limit",
    "disturbance_observer_torque_limit_nm": "disturbance_observer_torque_limit",
    "disturbance_observer_start_time_s": "disturbance_observer_start_time",
    "admittance_contact_force": "admittance_contact_force",  # the predictive admittance (held_force)
}


def nmpc_from_params(params: Mapping, source: str = "<dict>", controller: str | None = None) -> NmpcParams:
    """Build :class:`NmpcParams` from a mapping holding ``nmpc``; ``controller`` overrides nmpc.controller."""
    values = section_values(params, "nmpc", source)
    if controller is not None:
        values["nmpc.controller"] = load_schema().check_value("nmpc.controller", controller, source)
    return _nmpc_from_values(values, values["nmpc.controller"], source)


def _nmpc_from_values(v: Mapping, name: str, source: str) -> NmpcParams:
    weights: list[float] = []
    for group in WEIGHT_GROUPS[name]:
        weights.extend(v[f"nmpc.weights.{name}.{group}"])
    return NmpcParams(
        **{field: v[f"nmpc.{key}"] for field, key in _FIELD_KEYS.items() if field != "controller"},
        controller=name,
        weights=tuple(weights),
        impedance=_impedance(v, "nmpc.impedance"),
        contact_switch=ContactSwitchParams(
            force_threshold_n=v["nmpc.contact_switch.force_threshold"],
            normal_error_threshold_m=v["nmpc.contact_switch.normal_error_threshold"],
            hysteresis_n=v["nmpc.contact_switch.hysteresis"],
        ),
        interaction=ic.params_from_values(v, source),
        contact_model=contact_model_from_values(v, name, source),  # issue 13: contact prediction
        source=source,
    )


def _impedance(v: Mapping, prefix: str) -> ImpedanceParams:
    return ImpedanceParams(
        mass=tuple(v[f"{prefix}.mass"]),  # type: ignore[arg-type]
        damping=tuple(v[f"{prefix}.damping"]),  # type: ignore[arg-type]
        stiffness=tuple(v[f"{prefix}.stiffness"]),  # type: ignore[arg-type]
    )


def admittance_from_params(params: Mapping, source: str = "<dict>") -> ImpedanceParams:
    """The admittance outer loop's M, D, K from a mapping holding ``admittance``."""
    return _impedance(section_values(params, "admittance", source), "admittance")


def load_nmpc(path: str | os.PathLike | None = None, controller: str | None = None) -> NmpcParams:
    """Load config/controllers.yaml (or ``path``)."""
    return load_config(nmpc_from_params, "controllers.yaml", path, controller=controller)


def load_admittance(path: str | os.PathLike | None = None) -> ImpedanceParams:
    """Load the admittance parameters from config/controllers.yaml (or ``path``)."""
    return load_config(admittance_from_params, "controllers.yaml", path)


def check_thrust_max(params: NmpcParams, thrust_min_n: float, robot_thrust_max_n: float) -> None:
    """ConfigError unless thrust_min < nmpc.thrust_max <= the robot's upper bound (the schema rule
    ``thrust_within_robot``, here for a controller built from objects)."""
    check_thrust_bound(params.source, params.thrust_max_n, thrust_min_n, robot_thrust_max_n)
