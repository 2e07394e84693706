"""Typed, validated parameters of the NMPC controllers and the admittance loop (config/controllers.yaml)."""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping

from aphi_base.config_reader import Reader, config_dir, load_ros_parameters
from aphi_base.errors import ConfigError

CONTROLLERS = ("cascaded", "impedance", "hybrid")

#: Weight groups per controller, in output order (each group has 3 entries).
WEIGHT_GROUPS = {
    "cascaded": ("position", "velocity", "acceleration", "attitude", "angular_velocity", "angular_acceleration"),
    "impedance": ("impedance_error", "attitude", "angular_velocity", "angular_acceleration"),
    "hybrid": ("position", "velocity", "acceleration", "attitude", "angular_velocity", "angular_acceleration",
               "force"),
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
    """'cascaded', 'impedance' or 'hybrid'."""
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
    weights: tuple[float, ...]
    """Diagonal output weights of this controller, in output order (Tables 5.1-5.3)."""
    impedance: ImpedanceParams
    """Desired impedance of the impedance controller (Eq. 3.9)."""
    contact_switch: ContactSwitchParams
    """Hybrid contact-mode switch."""
    source: str = "<dict>"
    """File the parameters came from."""

    @property
    def ny(self) -> int:
        return len(self.weights)

    def with_overrides(self, **changes) -> "NmpcParams":
        """A copy with fields replaced (no re-validation of the replaced values beyond types)."""
        return replace(self, **changes)


def nmpc_from_params(params: Mapping, source: str = "<dict>", controller: str | None = None) -> NmpcParams:
    """Build :class:`NmpcParams` from a mapping holding ``nmpc``; ``controller`` overrides nmpc.controller."""
    r = Reader(params, source).section("nmpc")
    name = controller if controller is not None else r.string("controller", choices=CONTROLLERS)
    if name not in CONTROLLERS:
        raise r.error("controller", name, f"one of {list(CONTROLLERS)}")
    T_s = r.number("T_s", positive=True, hi=0.1)
    T_st = r.number("T_st", positive=True, hi=1.0)
    if T_st < T_s:
        raise r.error("T_st", T_st, f"a shooting interval >= T_s = {T_s} (Eq. 4.12)")
    wr = r.section("weights").section(name)
    weights: list[float] = []
    for group in WEIGHT_GROUPS[name]:
        weights.extend(wr.vector(group, 3, nonnegative=True))
    imp = r.section("impedance")
    cs = r.section("contact_switch")
    a = cs.number("force_threshold", positive=True)
    hyst = cs.number("hysteresis", nonnegative=True)
    if hyst >= a:
        raise cs.error("hysteresis", hyst, f"a value < force_threshold = {a}")
    return NmpcParams(
        controller=name,
        T_s=T_s,
        T_st=T_st,
        N=r.integer("N", lo=1, hi=200),
        rk4_substeps=r.integer("rk4_substeps", lo=1, hi=20),
        qp_solver=r.string("qp_solver", choices=("direct", "conic")),
        qp_mode=r.string("qp_mode", choices=("speed_abs", "speed", "balance", "robust")),
        qp_max_iter=r.integer("qp_max_iter", lo=1, hi=1000),
        qp_tol=r.number("qp_tol", positive=True, hi=1e-2),
        rate_bounds=r.string("rate_bounds", choices=("frozen",)),
        shift=r.string("shift", choices=("interpolate", "none")),
        fallback=r.string("fallback", choices=("hold", "second_control")),
        contact_force_state=r.string("contact_force_state", choices=("normal", "full")),
        restart_on_switch=r.boolean("restart_on_switch"),
        input_regularization=r.number("input_regularization", positive=True),
        tiny_weight=r.number("tiny_weight", nonnegative=True),
        terminal_weight_scale=r.number("terminal_weight_scale", nonnegative=True),
        thrust_max_n=r.number("thrust_max", positive=True),
        weights=tuple(weights),
        impedance=impedance_from_reader(imp),
        contact_switch=ContactSwitchParams(
            force_threshold_n=a,
            normal_error_threshold_m=cs.number("normal_error_threshold", positive=True),
            hysteresis_n=hyst,
        ),
        source=source,
    )


def impedance_from_reader(r: Reader) -> ImpedanceParams:
    """Read mass/damping/stiffness (3 positive numbers each)."""
    return ImpedanceParams(
        mass=r.vector("mass", 3, positive=True),  # type: ignore[arg-type]
        damping=r.vector("damping", 3, positive=True),  # type: ignore[arg-type]
        stiffness=r.vector("stiffness", 3, nonnegative=True),  # type: ignore[arg-type]
    )


def admittance_from_params(params: Mapping, source: str = "<dict>") -> ImpedanceParams:
    """The admittance outer loop's M, D, K from a mapping holding ``admittance``."""
    return impedance_from_reader(Reader(params, source).section("admittance"))


def load_nmpc(path: str | os.PathLike | None = None, controller: str | None = None) -> NmpcParams:
    """Load config/controllers.yaml (or ``path``)."""
    p = Path(path) if path is not None else config_dir() / "controllers.yaml"
    return nmpc_from_params(load_ros_parameters(p), str(p), controller)


def load_admittance(path: str | os.PathLike | None = None) -> ImpedanceParams:
    """Load the admittance parameters from config/controllers.yaml (or ``path``)."""
    p = Path(path) if path is not None else config_dir() / "controllers.yaml"
    return admittance_from_params(load_ros_parameters(p), str(p))


def check_thrust_max(params: NmpcParams, thrust_min_n: float, robot_thrust_max_n: float) -> None:
    """ConfigError unless thrust_min < nmpc.thrust_max <= the robot's upper bound."""
    if not thrust_min_n < params.thrust_max_n <= robot_thrust_max_n:
        raise ConfigError(params.source, "nmpc.thrust_max", params.thrust_max_n,
                          f"a bound in ({thrust_min_n}, {robot_thrust_max_n}] N")
