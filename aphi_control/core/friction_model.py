"""Coulomb friction in the prediction models (issue 13 item 3; ``nmpc.friction_prediction``).

The tool slides on the surface with the tangential velocity (F_W, m/s)

    v_t = v - (n . v) n,          n = y_S = R_S e_y (the surface normal, into the surface),

and the surface acts on it, at the tool (so with its moment o_BE x R^T f_fric about the CoM,
through the same path as the contact force), with the smoothed Coulomb force (F_W, N)

    f_fric = -kappa mu |f_n| v_t / sqrt(|v_t|^2 + eps^2),     f_n = e_y . f_c  (F_S, N),

``eps`` (:data:`~FrictionSpec.eps_mps`, config ``nmpc.friction_smoothing``) the velocity below which
the force fades linearly to zero (|f_fric| = mu |f_n| / sqrt(2) at |v_t| = eps; 0.99 mu |f_n| at
|v_t| = 7 eps), so the model stays smooth for the Gauss-Newton linearisation.  eps is bounded below by the
integrator: near rest the term is a viscous damping mu |f_n| / eps, whose rate mu |f_n| / (eps m)
RK4 at T_st = 0.1 s integrates stably only below 2.78 / T_st, i.e. eps >= 0.06 m/s at 5 N on the
3.06 kg robot (0.01 m/s froze the slide: hybrid_slide_high_predictive stuck at x = 0 for the whole
slide, measured); config/controllers.yaml uses 0.2 m/s (0.1 ended 0.16 m short with truth feedback,
0.2 reached 0.021 m).  kappa (the contact
mode) gates it: no friction in free flight.

Near zero sliding speed the Coulomb term fades and the friction is the STATIC one, which no
velocity model gives: the contact-force state's tangential part (``contact_force_state: full``:
the measured friction, held over the horizon) takes over there, blended smoothly,

    f_t = (1 - w) f_fric + w R_S P_t f_c,     w = eps^2 / (|v_t|^2 + eps^2)   (1 at rest, 1/2 at eps),

so the model applies at the tool (F_S) f_model = [0, f_c,y, 0] + R_S^T f_t: the measured force while
the tool sticks (the thesis model's behaviour), mu |f_n| against the motion while it slides.  With
``contact_force_state: normal`` the state has no tangential part and f_t is the Coulomb term alone.

mu is either compiled in per surface (``SurfaceParams.friction``, like R_S: part of the code key)
or, with ``nmpc.friction_estimation``, a stage parameter (:data:`P_MU`, a block appended after the
22 of :mod:`~aphi_control.core.ocp`) filled by :class:`MuEstimator` from the measured
tangential / normal force ratio while sliding.

``nmpc.friction_direction: intent`` (hybrid_slide_high_predictive) replaces the velocity by the motion
the reference asks for from the measured tool position p, per stage k (:func:`intent_world`)

    i_k = P_t (v_r,k + (p_r,k - p) / tau),        P_t = I - n n^T,

a stage parameter (the block :data:`P_INTENT`), so the friction has no derivative in the state (no
stiffness near rest, none of the damping that held eps >= 0.06 m/s) and a tool that sticks while the
reference leaves is predicted to need mu |f_n| and more to follow (the velocity model predicts it
free to move at the held force, or, smoothed, nearly viscous):

    f_t = -mu |f_n| i_t |i_t| / (|i_t|^2 + eps_i^2) + w_i R_S P_t f_c,   w_i = eps_i^2 / (|i_t|^2 + eps_i^2),

eps_i = ``nmpc.friction_intent_smoothing`` (0.02 m/s): with no intended motion the held measured
force, as in the velocity model at rest.  :mod:`~aphi_control.core.friction_attitude` fills the block
each step and, with ``nmpc.friction_attitude_reference``, tilts the attitude reference as this
friction needs.

Both a CasADi and a numpy form; ``test_friction_model.py`` compares them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

NP_BASE = 28
"""The stage parameters this block comes after: :mod:`~aphi_control.core.ocp`'s NP = 22 and the
disturbance observer's block ``ocp.P_DIST`` (22:28; present, unused and zero, when the observer is
off: the blocks keep one fixed order, ocp.OcpDefinition.n_params)."""
P_MU = slice(NP_BASE, NP_BASE + 1)
"""The estimated friction coefficient's stage parameter (only with ``friction_estimation``)."""
N_MU = P_MU.stop - P_MU.start
N_INTENT = 3
P_INTENT = slice(P_MU.stop, P_MU.stop + N_INTENT)
"""'intent' direction: the stage parameters' block (after P_MU, present and unused when mu is
compiled in) of the intended tangential velocity (F_W, m/s), :func:`intent_world`."""

#: MuEstimator: the tool slides when |v_t| exceeds this (m/s) ...
SLIDE_SPEED_MIN_MPS = 0.02
#: ... and pushes with more than this normal force (N).
NORMAL_FORCE_MIN_N = 1.0
#: The estimate is kept in [0, MU_MAX] (a ratio beyond it is a transient, not a surface).
MU_MAX = 2.0


@dataclass(frozen=True)
class FrictionSpec:
    """Friction of the prediction model."""

    mu: float | None
    """Coulomb coefficient compiled into the model; None: a model parameter (estimated online)."""
    eps_mps: float
    """Smoothing velocity eps (m/s) of v_t / sqrt(|v_t|^2 + eps^2)."""
    direction: str = "velocity"
    """What the friction opposes: 'velocity' (the predicted tangential tool velocity, module doc) or
    'intent' (the motion the reference asks for from the measured position, :func:`intent_contact_force_ca`)."""
    eps_intent_mps: float = 0.02
    """'intent': the intended speed (m/s) below which the kinetic part fades into the held one."""

    @property
    def estimated(self) -> bool:
        return self.mu is None

    @property
    def uses_intent(self) -> bool:
        return self.direction == "intent"

    def as_tuple(self) -> tuple:
        """OcpDefinition.friction: (mu, eps), then (direction, eps_intent) only for 'intent' (so the
        'velocity' key and code stay as before the option)."""
        base = (self.mu, self.eps_mps)
        return base + (self.direction, self.eps_intent_mps) if self.uses_intent else base


def _normal_world(R_S) -> np.ndarray:
    return np.asarray(R_S, dtype=float)[:, 1]


def friction_force_ca(v_world, f_c_surface, kappa, mu, R_S: np.ndarray, eps_mps: float):
    """CasADi f_fric (3,) in F_W (N) for the tool velocity ``v_world`` (3,) and the contact-force
    state ``f_c_surface`` (3,) in F_S; ``mu`` a number or a symbol."""
    n = ca.DM(_normal_world(R_S))
    v_t = v_world - n * ca.dot(n, v_world)
    f_n = ca.fabs(f_c_surface[1])
    return -kappa * mu * f_n * v_t / ca.sqrt(ca.dot(v_t, v_t) + eps_mps ** 2)


def friction_force_np(v_world, f_c_surface, kappa: float, mu: float, R_S: np.ndarray, eps_mps: float) -> np.ndarray:
    """numpy twin of :func:`friction_force_ca`, (3,) in F_W (N)."""
    n = _normal_world(R_S)
    v = np.asarray(v_world, dtype=float)
    v_t = v - n * float(n @ v)
    f_n = abs(float(np.asarray(f_c_surface, dtype=float)[1]))
    return -kappa * mu * f_n * v_t / math.sqrt(float(v_t @ v_t) + eps_mps ** 2)


def _static_weight_ca(v_world, R_S, eps_mps: float):
    n = ca.DM(_normal_world(R_S))
    v_t = v_world - n * ca.dot(n, v_world)
    return eps_mps ** 2 / (ca.dot(v_t, v_t) + eps_mps ** 2)


def _static_weight_np(v_world, R_S, eps_mps: float) -> float:
    n = _normal_world(R_S)
    v = np.asarray(v_world, dtype=float)
    v_t = v - n * float(n @ v)
    return eps_mps ** 2 / (float(v_t @ v_t) + eps_mps ** 2)


def model_contact_force_ca(v_world, f_c_surface, kappa, mu, R_S: np.ndarray, eps_mps: float):
    """The force (3,) in F_S (N) the model applies at the tool (module doc): the normal part of the
    state f_c, plus the Coulomb friction blended with the state's tangential (static) part."""
    w = _static_weight_ca(v_world, R_S, eps_mps)
    tangential = ca.vertcat(f_c_surface[0], 0.0, f_c_surface[2])
    coulomb = ca.mtimes(ca.DM(np.asarray(R_S, dtype=float).T),
                        friction_force_ca(v_world, f_c_surface, kappa, mu, R_S, eps_mps))
    return ca.vertcat(0.0, f_c_surface[1], 0.0) + (1.0 - w) * coulomb + w * tangential


def model_contact_force_np(v_world, f_c_surface, kappa: float, mu: float, R_S: np.ndarray,
                           eps_mps: float) -> np.ndarray:
    """numpy twin of :func:`model_contact_force_ca`, (3,) in F_S (N)."""
    f = np.asarray(f_c_surface, dtype=float)
    R_S = np.asarray(R_S, dtype=float)
    w = _static_weight_np(v_world, R_S, eps_mps)
    coulomb = R_S.T @ friction_force_np(v_world, f, kappa, mu, R_S, eps_mps)
    return np.array([0.0, f[1], 0.0]) + (1.0 - w) * coulomb + w * np.array([f[0], 0.0, f[2]])


class MuEstimator:
    """mu from the measured force while sliding: a first-order filter of |f_t| / |f_n|.

    ``update(f_contact_surface (3,) F_S N, v_world_ee (3,) F_W m/s, kappa, dt s)``: when in contact
    (kappa = 1), |f_n| > :data:`NORMAL_FORCE_MIN_N` and |v_t| > :data:`SLIDE_SPEED_MIN_MPS`, the
    estimate moves towards the ratio with time constant ``tau_s``; otherwise it is held.  It starts
    at ``mu0`` (the surface's coefficient: the prior) and stays in [0, :data:`MU_MAX`].
    """

    def __init__(self, mu0: float, tau_s: float, R_S: np.ndarray) -> None:
        self.mu0 = float(mu0)
        self.tau_s = float(tau_s)
        self._n = _normal_world(R_S)
        self._R_S = np.asarray(R_S, dtype=float)
        self.mu = self.mu0
        self.updates = 0

    def reset(self) -> None:
        self.mu = self.mu0
        self.updates = 0

    def update(self, f_contact_surface, v_world_ee, kappa: float, dt: float) -> float:
        f = np.asarray(f_contact_surface, dtype=float)
        v = np.asarray(v_world_ee, dtype=float)
        v_t = v - self._n * float(self._n @ v)
        f_n = abs(float(f[1]))
        if kappa < 0.5 or f_n <= NORMAL_FORCE_MIN_N or float(np.sqrt(v_t @ v_t)) <= SLIDE_SPEED_MIN_MPS:
            return self.mu
        if not (np.isfinite(f).all() and np.isfinite(v).all()):
            return self.mu
        ratio = math.hypot(float(f[0]), float(f[2])) / f_n
        a = dt / (self.tau_s + dt)
        self.mu = min(max(self.mu + a * (ratio - self.mu), 0.0), MU_MAX)
        self.updates += 1
        return self.mu


def intent_contact_force_ca(i_world, f_c_surface, kappa, mu, R_S: np.ndarray, eps_mps: float):
    """'intent' direction: (3,) F_S (N), the normal state force plus the kinetic friction mu |f_n|
    against the stage's intended tangential velocity i_t (a parameter, :func:`intent_world`: no
    stiffness in the state), faded with w_i = eps^2 / (|i_t|^2 + eps^2) into the held (measured)
    tangential force: (1 - w_i) mu |f_n| i_t / |i_t| = mu |f_n| i_t |i_t| / (|i_t|^2 + eps^2)."""
    n = ca.DM(_normal_world(R_S))
    v_t = i_world - n * ca.dot(n, i_world)
    s2 = ca.dot(v_t, v_t)
    w = eps_mps ** 2 / (s2 + eps_mps ** 2)
    f_n = ca.fabs(f_c_surface[1])
    kinetic = -kappa * mu * f_n * v_t * ca.sqrt(s2) / (s2 + eps_mps ** 2)
    kinetic_s = ca.mtimes(ca.DM(np.asarray(R_S, dtype=float).T), kinetic)
    tangential = ca.vertcat(f_c_surface[0], 0.0, f_c_surface[2])
    return ca.vertcat(0.0, f_c_surface[1], 0.0) + kinetic_s + w * tangential


def intent_contact_force_np(i_world, f_c_surface, kappa: float, mu: float, R_S: np.ndarray,
                            eps_mps: float) -> np.ndarray:
    """numpy twin of :func:`intent_contact_force_ca`, (3,) in F_S (N)."""
    R_S = np.asarray(R_S, dtype=float)
    n = _normal_world(R_S)
    v = np.asarray(i_world, dtype=float)
    v_t = v - n * float(n @ v)
    s2 = float(v_t @ v_t)
    w = eps_mps ** 2 / (s2 + eps_mps ** 2)
    f = np.asarray(f_c_surface, dtype=float)
    kinetic = -kappa * mu * abs(float(f[1])) * v_t * math.sqrt(s2) / (s2 + eps_mps ** 2)
    return np.array([0.0, f[1], 0.0]) + R_S.T @ kinetic + w * np.array([f[0], 0.0, f[2]])


def contact_force_ca(spec: FrictionSpec, v_world, i_world, f_c_surface, kappa, mu, R_S: np.ndarray):
    """The model's contact force (3,) F_S of ``spec`` (its direction; ``i_world`` only for 'intent')."""
    if spec.uses_intent:
        return intent_contact_force_ca(i_world, f_c_surface, kappa, mu, R_S, spec.eps_intent_mps)
    return model_contact_force_ca(v_world, f_c_surface, kappa, mu, R_S, spec.eps_mps)


def contact_force_np(spec: FrictionSpec, v_world, i_world, f_c_surface, kappa: float, mu: float,
                     R_S: np.ndarray) -> np.ndarray:
    """numpy twin of :func:`contact_force_ca`."""
    if spec.uses_intent:
        return intent_contact_force_np(i_world, f_c_surface, kappa, mu, R_S, spec.eps_intent_mps)
    return model_contact_force_np(v_world, f_c_surface, kappa, mu, R_S, spec.eps_mps)


def n_model_params(spec: "FrictionSpec | None") -> int:
    """Model parameters the friction adds after kappa: mu (estimated), then i (3, 'intent')."""
    if spec is None:
        return 0
    return (N_MU if spec.estimated else 0) + (N_INTENT if spec.uses_intent else 0)


def model_force_of_params_ca(spec: FrictionSpec, v_world, f_c_surface, kappa, p_friction, R_S: np.ndarray):
    """:func:`contact_force_ca` with mu and i read from ``p_friction`` (the model parameters
    after kappa, in the order of :func:`n_model_params`)."""
    k = 0
    mu = spec.mu
    if spec.estimated:
        mu, k = p_friction[0], N_MU
    i_world = p_friction[k:k + N_INTENT] if spec.uses_intent else None
    return contact_force_ca(spec, v_world, i_world, f_c_surface, kappa, mu, R_S)


def intent_world(p_ref_world, v_ref_world, p_world_ee, R_S: np.ndarray, tau_s: float) -> np.ndarray:
    """'intent': (N+1, 3) F_W (m/s), per stage k the tangential part of v_r,k + (p_r,k - p) / tau, p the
    measured tool position (3,) F_W (m), ``p_ref_world`` / ``v_ref_world`` (N+1, 3) the stages'
    references: the motion the reference asks for from where the tool is (the stage parameters
    :data:`P_INTENT`)."""
    n = _normal_world(R_S)
    i = np.asarray(v_ref_world, dtype=float) + (np.asarray(p_ref_world, dtype=float)
                                                 - np.asarray(p_world_ee, dtype=float)) / tau_s
    return i - np.outer(i @ n, n)

