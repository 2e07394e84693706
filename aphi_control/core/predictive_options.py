"""The controller side of issue 13 items 3-4: what :class:`~aphi_control.core.controllers.NmpcController`
does per step when friction prediction, friction estimation or the interaction constraints are on.

- friction estimation: :class:`~aphi_control.core.friction_model.MuEstimator` updated on the
  measured force and tool velocity, its mu written into the stage parameters' ``P_MU`` block;
- interaction constraints: the QP's soft bounds at the coming linearisation point
  (:meth:`~aphi_control.core.rti.RtiSolver.fill_constraints`);
- the model's contact force at the first predicted stage (F_S, N; the f_c state plus the predicted
  friction, plus the predicted impact force with the impact model of items 1-2), reported as
  ``StepResult.f_contact_pred_surface`` for the figures (also when only items 1-2 are on).

:func:`options_summary` is the metrics' record of which options were on.
"""
from __future__ import annotations

import numpy as np

from aphi_control.core import contact_prediction as cp
from aphi_control.core import friction_model as fm
from aphi_control.core.friction_attitude import IntentFriction
from aphi_control.core.ocp import P_R

#: Names of the options (metrics.json ``options``).
OPTION_NAMES = ("friction_prediction", "friction_estimation", "interaction_constraints")


def options_summary(nmpc, surface_mu: float | None = None) -> dict:
    """Which issue-13 options (items 3-4) a run used, with their numbers (metrics.json ``options``)."""
    ic = nmpc.interaction
    applies = nmpc.controller in ("impedance", "hybrid")
    out = {"friction_prediction": bool(nmpc.friction_prediction and applies),
           "friction_estimation": bool(nmpc.friction_prediction and nmpc.friction_estimation and applies),
           "interaction_constraints": bool(ic.enabled)}
    if out["friction_prediction"]:
        out["friction_mu"] = None if out["friction_estimation"] else surface_mu
        out["friction_smoothing_mps"] = nmpc.friction_smoothing_mps
        if nmpc.friction_direction == "intent":  # (the velocity model's runs keep their keys)
            out["friction_direction"] = nmpc.friction_direction
            out["friction_intent_time_constant_s"] = nmpc.friction_intent_tau_s
            out["friction_attitude_reference"] = bool(nmpc.friction_attitude_reference)
    out.update(nmpc.contact_model.options() if nmpc.controller in cp.CONTROLLERS
               else {"contact_prediction": False, "impact_model": "none"})
    if nmpc.controller == "admittance":  # issue 14: the contact force of its f_c state and admittance
        out["admittance_contact_force"] = nmpc.admittance_contact_force
    if ic.enabled:
        out["normal_force_min_N"] = ic.normal_force_min_n
        out["normal_force_max_N"] = ic.normal_force_max_n
        out["tilt_max_deg"] = ic.tilt_max_deg
    return out


class PredictiveOptions:
    """Per-step work of the options for one controller (None from :meth:`build` when all are off)."""

    def __init__(self, rti, nmpc, R_S: np.ndarray, surface_mu: float | None) -> None:
        self.rti = rti
        spec = rti.defn.friction_spec
        self.friction = spec
        self.estimator = None
        if spec is not None and spec.estimated:
            mu0 = fm.MU_MAX / 2.0 if surface_mu is None else surface_mu
            self.estimator = fm.MuEstimator(mu0, nmpc.friction_estimation_tau_s, R_S)
            rti.P[:, fm.P_MU] = self.estimator.mu
        self.mu = None if spec is None else spec.mu
        self.intent = IntentFriction.build(rti.robot, nmpc, R_S, spec)  # friction_direction: intent
        self.R_S = np.asarray(R_S, dtype=float)
        L = rti.layout
        self._fc = L.FC if L.has_force else None
        self._v = L.V
        self.T_s = nmpc.T_s
        self.contact = None if rti.defn.contact is None else cp.ContactPrediction.from_tuple(rti.defn.contact)
        #: nmpc.contact_model.touch_push (impedance): (push N, k_n N/m), or None
        self._touch = None
        if nmpc.contact_model.touch_push_n > 0.0 and self.contact is not None:
            n = np.asarray(self.contact.normal_world)
            self._touch = (nmpc.contact_model.touch_push_n, float(n @ (np.asarray(nmpc.impedance.stiffness) * n)))

        #: nmpc.contact_model.impact_onset_distance (impedance): (onset m, weight, impact row), or None
        self._onset = None
        if nmpc.contact_model.impact_onset_m > 0.0 and cp.extra_outputs(nmpc.controller, rti.defn.contact):
            self._onset = (nmpc.contact_model.impact_onset_m, nmpc.contact_model.impact_weight, rti.ny - 1)

    @staticmethod
    def build(rti, nmpc, R_S, surface_mu) -> "PredictiveOptions | None":
        if rti.defn.friction_spec is None and rti.constraints is None and rti.defn.contact is None:
            return None
        return PredictiveOptions(rti, nmpc, R_S, surface_mu)

    def reset(self) -> None:
        if self.estimator is not None:
            self.estimator.reset()
            self.rti.P[:, fm.P_MU] = self.estimator.mu
        if self.intent is not None:
            self.intent.reset()

    def _mu(self) -> float | None:
        """The friction coefficient the model uses now: the online estimate or the compiled-in mu."""
        return self.estimator.mu if self.estimator is not None else self.mu

    def before_solve(self, inp, x_hat: np.ndarray, kappa: int) -> None:
        """After the stage parameters are filled, before the RTI iteration."""
        if self.estimator is not None:
            mu = self.estimator.update(inp.f_contact_surface, inp.v_world_ee, float(kappa), self.T_s)
            self.rti.P[:, fm.P_MU] = mu
        if self._onset is not None:  # the impedance's impact row weighs only close to the face
            onset, w, row = self._onset
            d = float(self.contact.distance_np(inp.p_world_ee))
            self.rti.W[:, row] = cp.impact_row_weight(d, kappa, onset, w)
        if self._touch is not None and kappa:  # contact mode: the impedance setpoint's least push
            c = self.contact
            cp.touch_push_setpoint(self.rti.P[:, P_R], c.point_m, c.normal_world, self._touch[1], self._touch[0])
        if self.intent is not None:  # the friction's direction (and the attitude it needs)
            L = self.rti.layout
            self.intent.before_solve(self.rti.P, x_hat[L.P], x_hat[L.FC], kappa, self._mu())
        self.rti.fill_constraints(x_hat)

    def predicted_force(self, X_pred: np.ndarray, kappa: int) -> np.ndarray | None:
        """The model's contact force (3,) in F_S (N) at stage 1 of X_pred (None: no force state)."""
        if self._fc is None:
            return None
        x = X_pred[1]
        f = x[self._fc].copy()
        if self.friction is not None:
            mu = self._mu()
            i_world = self.rti.P[1, fm.P_INTENT] if self.intent is not None else None
            f = fm.contact_force_np(self.friction, x[self._v], i_world, f, float(kappa), mu, self.R_S)
        if self.contact is not None and self.contact.impact_z_nspm != 0.0:  # items 1-2: the predicted impact
            f = f + self.contact.impact_force_np(x[self.rti.layout.P], x[self._v])
        return f
