"""Contact predicted along the horizon and the impact force of the touch (issue 13, items 1-2).

With the surface known (its point p_S and frame R_S, compiled into the model as constants, so the
generated code is cached per surface), the prediction decides contact per stage from the
predicted tool position:

    d(p)      = y_S . (p - p_S)                                (m, > 0 beyond the face; p in F_W)
    sigma(d)  = 1 / (1 + exp(-(d + lead) / width))             (smooth switch, in (0, 1))
    kappa_k   = kappa + (1 - kappa) sigma(d_k)                 (the model's contact mode at stage k)

kappa (P[0], 0 or 1) is the measured mode: Section 3.4.3's feedback switch, or the measured
position at the switch's midpoint (:meth:`ContactPrediction.measured_mode`, kept until the tool
is ``release_distance`` before it).  In free flight kappa_k turns the hybrid and impedance models
(S_kappa, S_bar_kappa) to contact at the stages predicted beyond the face, so a predicted touch
keeps its normal speed in the prediction; the outputs keep the measured kappa (switching them per
stage stalled the approach 2 cm short: the force error of a predicted contact without force repels).

Impact model ``spring_damper``: the wall is a Kelvin-Voigt contact f_n = k pen + d pen_dot with k,
d identified from the simulated wall (aphi_sim/core/wall_identification.py, ``aphi identify-wall``).
Touching it at the normal speed v with the effective mass m_eff of the tool along y_S gives the
collision peak f_peak = Z v, Z = :func:`impact_force_per_velocity` (k, d, m_eff) (N s/m; for the
damping-dominated simulated wall Z = d).  The predicted impact force on the robot (F_S) is

    f_imp = [0, -sigma(d) softplus_s(Z v_n - f_allowed), 0],   v_n = y_S . p_dot (m/s), s = IMPACT_SMOOTH_N

the smooth excess of the collision peak over ``impact_force_allowed``: the hybrid adds it to its
force row (before contact that row is f_imp alone), the impedance controller has it in an output
row of its own (:func:`extra_outputs`).  A touch predicted faster than f_allowed / Z costs, so the
NMPC slows the tool before it.  The term is in the outputs only, not in the rigid-body dynamics: a
damper of d / m_eff ~ 280 1/s in the RK4 step of T_st = 0.1 s would be unstable (|lambda T_st| >> 2.8).

Every function exists for CasADi (the generated code) and numpy (the twin the tests compare).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

IMPACT_MODELS = ("none", "spring_damper")
CONTROLLERS = ("hybrid", "impedance", "admittance")
"""The controllers with a contact-force state that can use the contact prediction (the predictive
admittance's model is the hybrid one, :mod:`~aphi_control.core.admittance_model`)."""
HELD_FORCE_CONTROLLERS = ("hybrid", "impedance")
"""The controllers whose f_c state ``nmpc.contact_model.held_force`` applies to."""
IMPACT_SMOOTH_N = 0.1
"""Sharpness s of the softplus s ln(1 + exp(x / s)) of the impact force above its allowance (N)."""
IMPACT_SIM_STEPS = 20000
"""Steps of the numpy Kelvin-Voigt impact simulation of :func:`impact_force_per_velocity`."""


def extra_outputs(controller: str, contact) -> int:
    """Output rows the option adds: 1 for the impedance controller with the impact model (its
    predicted impact force f_imp,y in a row of its own, weight ``impact_weight``: inside the
    impedance error e_z = M e_a + D e_v + K e_p + R_S f_c a predicted impact would cancel the pull of
    a reference beyond the face, so the error would welcome it) and for the predictive admittance
    (no force row), else 0 (the hybrid's force row holds it: before the contact mode the force row
    is the impact alone)."""
    return 1 if (controller in ("impedance", "admittance") and contact is not None and float(contact[8]) > 0.0) else 0


def effective_mass_kg(mass_kg: float, J: np.ndarray, o_be: np.ndarray, normal_body: np.ndarray) -> float:
    """Mass of the tool seen at the tip o_BE along ``normal_body`` (F_B): 1 / (1/m + (o x n)' J^-1 (o x n))."""
    r = np.cross(np.asarray(o_be, dtype=float), np.asarray(normal_body, dtype=float))
    return 1.0 / (1.0 / mass_kg + float(r @ np.linalg.solve(np.asarray(J, dtype=float), r)))


def impact_force_per_velocity(k_npm: float, d_nspm: float, m_eff_kg: float) -> float:
    """Z (N s/m): the peak of f = k x + d x' (x > 0) when m_eff meets the wall at 1 m/s.

    Linear in the speed (the contact is linear), so f_peak = Z v.  Semi-implicit Euler over
    :data:`IMPACT_SIM_STEPS` steps of the first half period (or 10 time constants)."""
    if not (k_npm > 0.0 and d_nspm >= 0.0 and m_eff_kg > 0.0):
        raise ValueError(f"impact_force_per_velocity: needs k > 0, d >= 0, m > 0 (got {k_npm}, {d_nspm}, {m_eff_kg})")
    T = min(math.pi * math.sqrt(m_eff_kg / k_npm), 10.0 * m_eff_kg / max(d_nspm, 1e-12))
    h = T / IMPACT_SIM_STEPS
    x, v, peak = 0.0, 1.0, d_nspm
    for _ in range(IMPACT_SIM_STEPS):
        f = k_npm * x + d_nspm * v
        if f <= 0.0:
            break
        peak = max(peak, f)
        v -= h * f / m_eff_kg
        x += h * v
    return float(peak)


@dataclass(frozen=True)
class ContactModelParams:
    """``nmpc.contact_prediction``, ``nmpc.impact_model`` and ``nmpc.contact_model.*`` (config/controllers.yaml)."""

    prediction: bool
    """Contact per stage from the predicted position (False: the feedback mode of Section 3.4.3)."""
    impact_model: str
    """'none' or 'spring_damper'."""
    switch_width_m: float
    """Width of sigma (m)."""
    switch_lead_m: float
    """sigma = 1/2 this far before the face (m)."""
    stiffness_npm: float
    """k of the identified wall (N/m)."""
    damping_nspm: float
    """d of the identified wall (N s/m)."""
    impact_allowed_n: float
    """Predicted impact peak below which the touch costs nothing (N)."""
    release_m: float
    """Contact mode from the measured position: kept until the tool is this far before the switch (m)."""
    impact_weight: float
    """Weight of the impedance controller's impact row (N^-2)."""
    held_force: bool
    """Impedance and hybrid: the f_c state (and so the impedance error) takes the held contact force
    (:mod:`~aphi_control.core.held_force`: the measured force without the collision impulse) instead
    of the measured one.  False: the measured force (the thesis)."""
    touch_push_n: float
    """Impedance: the least push of its setpoint in contact mode (N, :func:`touch_push_setpoint`); 0: off."""
    impact_onset_m: float
    """Impedance: the impact row weighs only once the measured tool is this close to the face (m,
    :func:`impact_row_weight`); 0: always."""

    @property
    def any_on(self) -> bool:
        return self.prediction or self.impact_model != "none"

    def options(self) -> dict:
        """Which options are on (metrics.json ``options``)."""
        out = {"contact_prediction": self.prediction, "impact_model": self.impact_model}
        if self.held_force:
            out["held_force"] = True
        if self.touch_push_n > 0.0:
            out["touch_push_N"] = self.touch_push_n
        if self.impact_onset_m > 0.0:
            out["impact_onset_distance_m"] = self.impact_onset_m
        return out


FLAT_KEYS = {"prediction": "nmpc.contact_prediction", "impact_model": "nmpc.impact_model",
         "switch_width_m": "nmpc.contact_model.switch_width", "switch_lead_m": "nmpc.contact_model.switch_lead",
         "stiffness_npm": "nmpc.contact_model.stiffness", "damping_nspm": "nmpc.contact_model.damping",
         "impact_allowed_n": "nmpc.contact_model.impact_force_allowed",
         "release_m": "nmpc.contact_model.release_distance",
         "impact_weight": "nmpc.contact_model.impact_weight",
         "held_force": "nmpc.contact_model.held_force",
         "touch_push_n": "nmpc.contact_model.touch_push",
         "impact_onset_m": "nmpc.contact_model.impact_onset_distance"}


def contact_model_from_values(v, controller: str, source: str) -> ContactModelParams:
    """From the validated flat ``nmpc.*`` values; ConfigError for an option the controller cannot
    use (only :data:`CONTROLLERS`) or an impact model without the contact prediction."""
    from aphi_base.errors import ConfigError

    p = ContactModelParams(**{field: v[key] for field, key in FLAT_KEYS.items()})
    if p.impact_model != "none" and not p.prediction:
        raise ConfigError(source, "nmpc.impact_model", p.impact_model,
                          "none unless nmpc.contact_prediction is true (the impact is predicted at the predicted touch)")
    if p.held_force and controller not in HELD_FORCE_CONTROLLERS:
        raise ConfigError(source, "nmpc.contact_model.held_force", p.held_force,
                          f"false for the {controller} controller (held force: {', '.join(HELD_FORCE_CONTROLLERS)}; "
                          "the predictive admittance has nmpc.admittance_contact_force)")
    if p.touch_push_n > 0.0 and (controller != "impedance" or not p.prediction):
        raise ConfigError(source, "nmpc.contact_model.touch_push", p.touch_push_n,
                          "0 unless the controller is impedance with nmpc.contact_prediction: true "
                          f"(got {controller}, contact_prediction {p.prediction})")
    if p.impact_onset_m > 0.0 and (p.impact_model == "none" or controller != "impedance"):
        raise ConfigError(source, "nmpc.contact_model.impact_onset_distance", p.impact_onset_m,
                          "0 unless the controller is impedance with nmpc.impact_model spring_damper "
                          f"(got {controller}, impact_model {p.impact_model})")
    if p.any_on and controller not in CONTROLLERS:
        raise ConfigError(source, "nmpc.contact_prediction", p.prediction,
                          f"false for the {controller} controller (contact prediction: {', '.join(CONTROLLERS)})")
    return p


def contact_model_to_flat(p: ContactModelParams) -> dict:
    """The flat ``nmpc.*`` values of ``p``."""
    return {key: getattr(p, field) for field, key in FLAT_KEYS.items()}


@dataclass(frozen=True)
class ContactPrediction:
    """The compiled-in surface and switch of the prediction (see module doc)."""

    point_m: tuple[float, float, float]
    """p_S, a point on the face (m, F_W)."""
    normal_world: tuple[float, float, float]
    """y_S in F_W (unit)."""
    width_m: float
    """Switch width (m)."""
    lead_m: float
    """Distance before the face where sigma = 1/2 (m)."""
    impact_z_nspm: float
    """Z of the impact model (N s/m); 0 without it."""
    impact_allowed_n: float
    """Impact peak the prediction accepts without cost (N)."""

    # ------------------------------------------------------------- numpy
    def distance_np(self, p_world) -> np.ndarray:
        """d (...,) of points (..., 3) F_W (m)."""
        return (np.asarray(p_world, dtype=float) - np.asarray(self.point_m)) @ np.asarray(self.normal_world)

    def sigma_np(self, p_world) -> np.ndarray:
        """sigma (...,) in (0, 1) of points (..., 3)."""
        z = (self.distance_np(p_world) + self.lead_m) / self.width_m
        return 0.5 * (1.0 + np.tanh(0.5 * z))

    def impact_force_np(self, p_world, v_world) -> np.ndarray:
        """Predicted impact force on the robot beyond the allowance (..., 3) in F_S (N):
        [0, -sigma softplus(Z v_n - f_allowed), 0]."""
        v_n = np.asarray(v_world, dtype=float) @ np.asarray(self.normal_world)
        s = IMPACT_SMOOTH_N
        excess = s * np.logaddexp(0.0, (self.impact_z_nspm * v_n - self.impact_allowed_n) / s)
        f = np.zeros(np.shape(v_world))
        f[..., 1] = -excess * self.sigma_np(p_world)
        return f

    def kappa_np(self, kappa_measured: float, p_world) -> float:
        """The model's contact mode at a stage: kappa + (1 - kappa) sigma(p) (1 in measured contact)."""
        return float(kappa_measured + (1.0 - kappa_measured) * self.sigma_np(p_world))

    def measured_mode(self, p_world, kappa_before: int, release_m: float) -> int:
        """The contact mode (0/1) of a measured tool position (3,) F_W: 1 once sigma >= 1/2 (the tool
        within ``lead`` of the face or beyond it); an active mode is kept while the tool is less than
        ``release_m`` before that point (a hysteresis on the estimate's noise)."""
        d = float(self.distance_np(p_world)) + self.lead_m
        return int(d >= (-release_m if kappa_before else 0.0))

    # ------------------------------------------------------------- CasADi
    def sigma_ca(self, p_world):
        """sigma of an (3,) SX position (F_W)."""
        d = ca.dot(p_world - ca.DM(self.point_m), ca.DM(self.normal_world))
        return 0.5 * (1.0 + ca.tanh(0.5 * (d + self.lead_m) / self.width_m))

    def kappa_ca(self, kappa_measured, p_world):
        """:meth:`kappa_np` in CasADi (kappa_measured the stage parameter P[0])."""
        return kappa_measured + (1.0 - kappa_measured) * self.sigma_ca(p_world)

    def impact_force_ca(self, p_world, v_world):
        """:meth:`impact_force_np` of (3,) SX position and velocity (F_W)."""
        if self.impact_z_nspm == 0.0:
            return ca.SX.zeros(3)
        v_n = ca.dot(v_world, ca.DM(self.normal_world))
        s = IMPACT_SMOOTH_N
        a = (self.impact_z_nspm * v_n - self.impact_allowed_n) / s
        excess = s * (ca.fmax(a, 0.0) + ca.log1p(ca.exp(-ca.fabs(a))))  # softplus without overflow
        return ca.vertcat(0.0, -excess * self.sigma_ca(p_world), 0.0)

    # ------------------------------------------------------------- definition
    def as_tuple(self) -> tuple[float, ...]:
        """The 10 numbers the OCP definition (and its cache key) holds."""
        return (*self.point_m, *self.normal_world, self.width_m, self.lead_m, self.impact_z_nspm,
                self.impact_allowed_n)

    @staticmethod
    def from_tuple(t) -> "ContactPrediction":
        t = tuple(float(v) for v in t)
        if len(t) != 10:
            raise ValueError(f"ContactPrediction.from_tuple: 10 numbers expected, got {len(t)}")
        return ContactPrediction(t[0:3], t[3:6], t[6], t[7], t[8], t[9])


def impact_row_weight(distance_m: float, kappa: int, onset_m: float, weight: float) -> float:
    """The weight of the impedance's impact row this step (``nmpc.contact_model.impact_onset_distance``):
    ``weight`` (``impact_weight``) in contact mode or while the measured tool is at most ``onset_m``
    before the face (``distance_m`` = d of the measured tool position, m, < 0 before the face), 0
    farther out.

    Measured (impedance_push_low_predictive, the row weighing over the whole approach): the plan
    of every step ends its horizon 1-2 mm before the face at 20-40 mm/s, since a stage beyond the
    face at more than f_allowed / Z costs (excess^2 weight, some 100 against the impedance error's
    0.01) and one just before it nothing, so the tool creeps towards a face that stays one horizon
    (1 s) ahead, from 45 mm out (the first touch 0.84 s after the thesis run's).  With the row off
    until ``onset_m`` the approach is the thesis's until then and the NMPC brakes for the touch
    (0.02 m: from 55 to 5 mm/s over the last 10 mm, in 0.3 s; first touch 0.2 s after the thesis's)."""
    return weight if (kappa or distance_m >= -onset_m) else 0.0


TOUCH_PUSH_RAMP_M = 0.005
"""d_0 of :func:`touch_push_setpoint`: the touch push fades in over this depth of the reference (m)."""


def touch_push_setpoint(p_ref_world: np.ndarray, point_m, normal_world, k_normal_npm: float,
                        push_n: float) -> None:
    """Move the impedance setpoints p_r (N+1, 3) F_W (m, in place) into the surface so that their
    equilibrium push is at least ``push_n`` (N) where the reference is beyond the face
    (``nmpc.contact_model.touch_push``, used in contact mode only):

        f_k = k_n d_k,   d_k = y_S . (p_r,k - p_S),   f_k' = max(f_k, push_n min(d_k / d_0, 1))  (d_k > 0; else f_k),
        p_r,k += y_S (f_k' - f_k) / k_n                                   (d_0 = TOUCH_PUSH_RAMP_M)

    k_n = y_S' K y_S the impedance stiffness along the normal (N/m).  At the first touch of the
    thesis push the reference is 20-30 mm beyond the face: with K = 6 N/m the impedance pushes
    with 0.1-0.2 N there (plus D (v_r - v) ~ 0.3 N), which the rebound of the collision (about
    1 mm/s) outlasts for 40-90 ms; the NMPC ramps its push over one shooting interval, so the push
    it aims at sets how fast the tool is back.  Where the task asks for more (K d_k > push_n) the
    setpoint is the thesis's; the fade-in over d_0 lets the retract leave the surface once its
    reference withdraws behind the face."""
    n = np.asarray(normal_world, dtype=float)
    d = (p_ref_world - np.asarray(point_m, dtype=float)) @ n
    f = k_normal_npm * d
    target = np.where(d > 0.0, np.maximum(f, push_n * np.clip(d / TOUCH_PUSH_RAMP_M, 0.0, 1.0)), f)
    p_ref_world += np.outer((target - f) / k_normal_npm, n)


def contact_prediction_for(nmpc, robot, R_S: np.ndarray, surface_point_m) -> ContactPrediction | None:
    """The controller's :class:`ContactPrediction` (None with ``nmpc.contact_model.prediction`` off).

    ``nmpc`` an NmpcParams, ``robot`` the RobotParams (m, J, o_BE give m_eff along y_S at level
    attitude), ``R_S`` (3, 3), ``surface_point_m`` p_S (3,) F_W (required when on)."""
    cm = nmpc.contact_model
    if not cm.prediction:
        return None
    if surface_point_m is None:
        from aphi_base.errors import SolverBuildError

        raise SolverBuildError("nmpc.contact_prediction: true needs the surface's point (surface_point_m)")
    R_S = np.asarray(R_S, dtype=float)
    n_w = R_S[:, 1]
    z = 0.0
    if cm.impact_model == "spring_damper":
        yaw = math.atan2(R_S[1, 0], R_S[0, 0])  # the body faces the surface level, x_B along x_S
        c, s = math.cos(yaw), math.sin(yaw)
        n_body = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ n_w
        m_eff = effective_mass_kg(robot.mass_kg, robot.inertia_array, robot.o_body_ee_array, n_body)
        z = impact_force_per_velocity(cm.stiffness_npm, cm.damping_nspm, m_eff)
    return ContactPrediction(tuple(float(v) for v in surface_point_m), tuple(float(v) for v in n_w),
                             cm.switch_width_m, cm.switch_lead_m, z, cm.impact_allowed_n)
