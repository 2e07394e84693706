"""The NMPC controllers (the three of SPEC section 4 and the predictive admittance) with their common step logic.

``NmpcController(robot, nmpc)`` runs the controller named by ``nmpc.controller``:

- ``cascaded``: trajectory-tracking NMPC (x in R^18, model 3.4, outputs 3.8); the admittance
  outer loop (:class:`~aphi_control.core.admittance.Admittance`) modifies its reference
  beforehand (:class:`CascadedController` composes the two in-process; in the graph the
  admittance node does it).
- ``impedance``: NMPC impedance (x in R^21, model 3.11 with the contact-force dynamics gated
  by the contact mode, outputs 3.14 with the impedance error 3.9); kappa from |f_c| > a.
- ``hybrid``: NMPC hybrid position/force (x in R^21, model 3.18, outputs 3.22) with the
  contact-mode switch of Section 3.4.3.
- ``admittance``: predictive admittance (x in R^27, :mod:`~aphi_control.core.admittance_model`:
  the hybrid model with the admittance M dp'' + D dp' + K dp = R_S f_c driven by the predicted
  contact force; the tracking outputs 3.8 against p_d + dp); kappa from |f_c| > a; M, D, K the
  ``admittance`` parameters (those of the cascaded controller's outer loop).

The gamma states are the controller's own thrust commands (integrated u), so stage 0's
thrust-rate bounds are exact.  The applied command is gamma <- gamma + T_s u_0 and the rotor
speed command w = sqrt(gamma / c_f) (Hz).  The output guard clamps u_0 to its exact bounds at
the current gamma (and counts ``bound_guard`` when it had to, beyond round-off); the result's
``u`` is the clamped value and ``u_solver`` the one before the guard, so a bound check can read
what the solver asked for (aphi/experiments/metrics.py).

Failures never raise out of ``step``: a non-finite input or reference, or a failed QP, applies
the fallback (``hold``: keep the last command, u = 0; ``second_control``: the previous
solution's second control, inside the exact bounds), is counted and reported.

With the direct QP solver everything after the input checks, the contact-mode switch and the
stage parameters is one C call (``rti.kernel``, :mod:`aphi_control.core.qp.rti_kernel`): the
reference check, the RTI iteration, the output guard, the next command and the shift.
``fused=False`` (and the conic path) keep the numpy code of ``_guard``/``_finish`` and
``RtiSolver.iterate``; both give the same results (``test_nmpc.py``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from aphi_control.core import disturbance_observer as dob
from aphi_control.core import dynamics as dyn
from aphi_control.core import fused_admittance
from aphi_control.core import ocp as ocpdef
from aphi_control.core.admittance import Admittance
from aphi_base.allocation import hover_thrusts
from aphi_control.core.contact_mode import ContactModeSwitch
from aphi_control.core.contact_prediction import ContactPrediction
from aphi_control.core.held_force import HeldForce
from aphi_control.core.nmpc_config import ImpedanceParams, NmpcParams, check_thrust_max
from aphi_control.core.predictive_options import PredictiveOptions
from aphi_base.params import RobotParams
from aphi_control.core.qp.rti_kernel import ACCEPTED, ALIGN, BAD_PARAMETER, CHECK_P, COMMAND, REJECTED, RESET, UNWRAP
from aphi_base.rotation import wrap_angle
from aphi_control.core.quaternion import align_sign, quat_from_euler
from aphi_base.rotor_limits import speed_from_thrust
from aphi_control.core.rti import RtiSolver
from aphi_control.core.state import ControllerInput
from aphi_base.trajectory import ReferenceHorizon

#: Consecutive failed steps after which the warm start is discarded (cold start at the
#: measured state): at once, since a failed RTI iterate is a poor linearisation point.
COLD_START_AFTER = 1
#: Bound violations below this are numerical (interior point) and are not counted (N, N/s).
BOUND_TOL = 1e-6

#: The reference columns of the stage parameters, p_r ... f_r in this order (ocp module doc).
_REF_COLUMNS = slice(ocpdef.P_R.start, ocpdef.F_R.stop)
if [ocpdef.P_R, ocpdef.V_R, ocpdef.A_R, ocpdef.ETA_R, ocpdef.OMEGA_R, ocpdef.OMEGA_DOT_R, ocpdef.F_R] != [
        slice(i, i + 3) for i in range(_REF_COLUMNS.start, _REF_COLUMNS.stop, 3)]:
    raise ImportError("controllers: the stage-parameter layout of ocp.py is not p_r ... f_r in contiguous 3-blocks")

STATUS_OK = "ok"
STATUS_QP_FAILED = "qp_failed"
STATUS_NONFINITE_INPUT = "nonfinite_input"
STATUS_NONFINITE_REFERENCE = "nonfinite_reference"


@dataclass
class ControllerCounters:
    """Event counts since construction / reset."""

    steps: int = 0
    qp_failures: int = 0
    nonfinite_inputs: int = 0
    fallbacks: int = 0
    bound_guard: int = 0
    cold_starts: int = 0
    mode_switches: int = 0
    observer: dob.ObserverCounters | None = None
    """The disturbance observer's counts (None: the observer is off; as_dict then as without it)."""

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        obs = d.pop("observer")
        if obs is not None:  # dob_updates, dob_rejected, dob_clamped, dob_gaps
            d["dob_updates"], d["dob_rejected"], d["dob_clamped"], d["dob_gaps"] = (
                obs.updates, obs.rejected, obs.clamped, obs.gaps)
        return d


@dataclass
class StepResult:
    """What one control step returns."""

    t: float
    """Time of the input (s)."""
    u: np.ndarray
    """Applied u_0 = gamma_dot (N/s), (6,)."""
    gamma_cmd_n: np.ndarray
    """Next thrust command gamma (N), (6,)."""
    rotor_speed_cmd_hz: np.ndarray
    """Rotor velocity command w = sqrt(gamma / c_f) (Hz), (6,)."""
    status: str
    """'ok', 'qp_failed', 'nonfinite_input' or 'nonfinite_reference'."""
    qp_status: int
    """Raw QP status (0 = solved; -1 when the QP was not run)."""
    qp_iterations: int
    kappa: int
    """Contact mode used (0 free flight, 1 contact)."""
    fallback: str | None
    """Fallback applied ('hold' / 'second_control') or None."""
    t_solve_ms: float
    """Whole controller step (ms)."""
    t_lin_ms: float
    """Linearisation (ms)."""
    t_qp_ms: float
    """QP solve (ms)."""
    t_other_ms: float
    """Everything else (ms)."""
    cost: float
    X_pred: np.ndarray
    """Predicted states (N+1, nx) at t + k T_st."""
    U_pred: np.ndarray
    """Predicted controls (N, 6)."""
    counters: dict = field(default_factory=dict)
    u_solver: np.ndarray | None = None
    """u_0 before the output guard (N/s), (6,): the QP's u_0 on an accepted step, the fallback's
    candidate otherwise (zeros for ``hold``, the previous solution's second control for
    ``second_control``); ``u`` is it clamped to the exact bounds.  None from a producer that
    did not run the controller (the safety supervisor's held steps)."""
    f_contact_pred_surface: np.ndarray | None = None
    """The model's contact force at the first predicted stage (F_S, N), with friction prediction or
    the interaction constraints on (None otherwise: :mod:`~aphi_control.core.predictive_options`)."""
    disturbance_estimate: np.ndarray | None = None
    """The disturbance observer's estimate used by this step, [d_force (N, F_W), d_torque (N m, F_B)]
    (6,); None when the observer is off (``nmpc.disturbance_observer``)."""


class NmpcController:
    """One of the three NMPC controllers (see module doc)."""

    _ref: ReferenceHorizon | None = None
    """No modified reference of its own (CascadedController has one); read every step by the
    supervisor and the in-process log, so found here instead of by a failed lookup."""

    def __init__(self, robot: RobotParams, nmpc: NmpcParams, R_S: np.ndarray | None = None,
                 qp_solver: str | None = None, fused: bool | None = None,
                 admittance: ImpedanceParams | None = None, surface_mu: float | None = None,
                 surface_point_m=None) -> None:
        check_thrust_max(nmpc, robot.rotors.thrust_min_n, robot.rotors.thrust_max_n)
        self.robot = robot
        self.nmpc = nmpc
        self.name = nmpc.controller
        self.R_S = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
        self.rti = RtiSolver(robot, nmpc, self.R_S, qp_solver=qp_solver, fused=fused, admittance=admittance,
                             surface_mu=surface_mu, surface_point_m=surface_point_m)
        #: issue 13 items 3-4 (friction estimation, interaction constraints, predicted force); None: off
        self._options = PredictiveOptions.build(self.rti, nmpc, self.R_S, surface_mu)
        #: 'admittance': the admittance state [dp, dp_dot] at t_k, integrated on the measured force
        #: (the stage-0 value of the predicted admittance states; the prediction drives it by f_c)
        self.admittance = Admittance(admittance, self.R_S) if self.name == "admittance" else None
        #: 'admittance' with nmpc.admittance_contact_force = 'held': its f_c state and admittance without
        #: the collision impulse (held_force module doc); None: the measured force
        self._held = (HeldForce(robot, self.R_S, nmpc.attitude == "quaternion")
                      if (self.admittance is not None and nmpc.admittance_contact_force == "held")
                      or nmpc.contact_model.held_force else None)  # issue 13: impedance/hybrid
        self._kernel = self.rti.kernel
        self._layout = L = self.rti.layout
        self._quaternion = L.quaternion
        self._slices = (L.P, L.V, L.ATT, L.OMEGA, L.GAMMA, L.FC if L.has_force else None)
        self.nx = self.rti.nx
        self.N = nmpc.N
        self.T_s = nmpc.T_s
        self._inv_T_s = 1.0 / nmpc.T_s
        if self.name == "hybrid":
            self.switch: ContactModeSwitch | None = ContactModeSwitch(nmpc.contact_switch, self.R_S, True)
        elif self.name in ("impedance", "admittance"):
            self.switch = ContactModeSwitch(nmpc.contact_switch, self.R_S, False)
        else:
            self.switch = None
        self.counters = ControllerCounters()
        #: issue 13: the compiled-in surface of the contact prediction (None: off)
        self._contact = None if self.rti.defn.contact is None else ContactPrediction.from_tuple(self.rti.defn.contact)
        self._release_m = nmpc.contact_model.release_m
        n_s = self.R_S @ np.array([0.0, 1.0, 0.0])
        self._P_normal = self.R_S.T @ np.outer(n_s, n_s) @ self.R_S  # normal projector in F_S
        self._weights = self._weight_rows(nmpc)
        if self._weights.shape[1] < self.rti.ny:  # issue 13: the impact row of the impedance controller
            self._weights = np.hstack([self._weights, np.full((nmpc.N + 1, 1), nmpc.contact_model.impact_weight)])
        self.rti.W[:] = self._weights
        self.gamma_cmd = hover_thrusts(robot)
        self._x_hat = np.zeros(self.nx) if self._kernel is None else self._kernel.x_hat
        #: the disturbance observer (None: off), reading x_hat's v, attitude, omega and gamma (the
        #: command applied since the last step); its estimate fills the stage parameters ocp.P_DIST
        self.observer = dob.observer_from_nmpc(robot, nmpc, self.R_S)
        if self.observer is not None:
            x = self._x_hat
            self.observer.bind(x[L.V], x[L.ATT], x[L.OMEGA], x[L.GAMMA])
            self.counters.observer = self.observer.counters
        self._normal_force_only = nmpc.contact_force_state == "normal"
        self._P_ref = self.rti.P[:, _REF_COLUMNS]
        self._consecutive_failures = 0
        self.fail_next_qp = 0  # test hook: force the next n QP results to count as failed
        self.kappa = 0
        #: 'admittance', fused: the held force, the admittance update and x's f_c, dp, dp_dot in C (fused_admittance)
        self._fill_in_kernel = fused_admittance.bind(self._kernel, L, self.admittance, self._held,
                                                     self._P_normal if self._normal_force_only else None, self.T_s)

    # ------------------------------------------------------------------ set-up

    def _weight_rows(self, nmpc: NmpcParams) -> np.ndarray:
        w = np.array(nmpc.weights, dtype=float)
        w[w == 0.0] = nmpc.tiny_weight
        rows = np.tile(w, (nmpc.N + 1, 1))
        rows[-1] *= nmpc.terminal_weight_scale
        return rows

    @property
    def qp_info(self) -> tuple[str, str]:
        """(QP solver name, BLAS build) in use."""
        s = self.rti.qp_solver
        return s.name, s.blas

    def reset(self, gamma_n: np.ndarray | None = None) -> None:
        """Forget the warm start and counters; thrust command at ``gamma_n`` (default hover)."""
        self.gamma_cmd = hover_thrusts(self.robot) if gamma_n is None else np.array(gamma_n, dtype=float)
        self.rti.initialized = False
        self.counters = ControllerCounters()
        if self.observer is not None:
            self.observer.reset()
            self.counters.observer = self.observer.counters = dob.ObserverCounters()
        self._consecutive_failures = 0
        self.kappa = 0
        if self.switch is not None:
            self.switch.reset()
        if self.admittance is not None:
            self.admittance.reset()
        if self._options is not None:
            self._options.reset()

    # ------------------------------------------------------------------ the step

    def step(self, inp: ControllerInput, ref: ReferenceHorizon) -> StepResult:
        """One control step: estimate + reference horizon -> command (never raises on bad data)."""
        t0 = time.perf_counter()
        self.counters.steps += 1
        if ref.N != self.N:
            raise ValueError(f"reference horizon has N = {ref.N} points - 1, controller expects N = {self.N}")
        kernel = self._kernel
        x = self._x_hat
        self._fill_state(x, inp)
        if self.observer is not None:  # before the input check: it rejects (and counts) bad input itself
            self.observer.f_c[:] = inp.f_contact_surface
            self.rti.P[:, ocpdef.P_DIST] = self.observer.step(inp.t, inp.valid)
        if kernel is None:
            self._unwrap_eta(x)
            finite = np.isfinite(x).all() and np.isfinite(inp.f_contact_surface).all()
        else:  # the kernel unwraps eta itself; it checks x and the force in one pass
            kernel.extra[:] = inp.f_contact_surface
            finite = kernel.inputs_finite()
        if not finite:
            self.counters.nonfinite_inputs += 1
            return self._fallback(inp, STATUS_NONFINITE_INPUT, -1, 0, t0)
        if self.switch is not None:
            self._update_mode(inp, ref, x)
        self._fill_parameters(ref)
        if self._options is not None:
            self._options.before_solve(inp, x, self.kappa)
        if kernel is not None:
            return self._annotate(self._step_fused(inp, t0))
        if not np.isfinite(self.rti.P).all():  # one check of every reference value at once
            self.counters.nonfinite_inputs += 1
            return self._fallback(inp, STATUS_NONFINITE_REFERENCE, -1, 0, t0)

        res = self.rti.iterate(x)
        ok = res.ok
        if self.fail_next_qp > 0:
            self.fail_next_qp -= 1
            ok = False
        if not ok:
            self.counters.qp_failures += 1
            return self._fallback(inp, STATUS_QP_FAILED, res.qp_status, res.qp_iterations, t0,
                                  res.t_lin_s, res.t_qp_s, res.cost)
        self._consecutive_failures = 0
        u_solver = self.rti.U[0].copy()
        u0 = self._guard(u_solver)
        return self._annotate(self._finish(inp, u0, STATUS_OK, None, res.qp_status, res.qp_iterations, t0,
                                           res.t_lin_s, res.t_qp_s, res.cost, u_solver))

    def _annotate(self, res: StepResult) -> StepResult:
        """The options' predicted contact force on an accepted step (no-op with the options off)."""
        if self._options is not None and res.status == STATUS_OK:
            res.f_contact_pred_surface = self._options.predicted_force(res.X_pred, res.kappa)
        return res

    def _fill_state(self, x: np.ndarray, inp: ControllerInput) -> None:
        """x_hat (nx,) from the input, in the state layout: p, p_dot, the attitude (eta, or the
        unit quaternion), omega, the own thrust command gamma, f_c and the admittance state."""
        P, V, ATT, OMEGA, GAMMA, FC = self._slices
        x[P] = inp.p_world_ee
        x[V] = inp.v_world_ee
        if self._quaternion:
            x[ATT] = inp.q_world_body if inp.q_world_body is not None else quat_from_euler(inp.eta)
        else:
            x[ATT] = inp.eta
        x[OMEGA] = inp.omega_body
        x[GAMMA] = self.gamma_cmd
        if self._fill_in_kernel:
            return  # f_c, dp, dp_dot: the kernel's input check fills them from kernel.extra
        f_c = inp.f_contact_surface if self._held is None else self._held(inp.f_contact_surface, x[ATT], self.gamma_cmd)
        if self.admittance is not None:
            self._admittance_state(x, f_c)
        if FC is not None:
            if self._normal_force_only:
                # Section 2.4's contact model describes the normal force only.  Measured (truth,
                # no noise): 'full' slides far better (low wall 0.004 vs 0.069 m final error,
                # high wall 0.10 vs 0.71 m) because the friction in the state acts as a known
                # disturbance.  With Table 5.3's weights (estimated feedback, seed 0) 'normal'
                # does not save the gamma_max = 6.1 N case either: it sat on the floor (561 steps
                # of body contact, 32 losses) where 'full' struck it (112 steps, 20 losses); the
                # cause is the force weight (config/scenarios/hybrid_slide_high_constrained.yaml).
                x[FC] = self._P_normal @ f_c
            else:
                x[FC] = f_c

    def _step_fused(self, inp: ControllerInput, t0: float) -> StepResult:
        """The rest of :meth:`step` in one kernel call: the reference check, the RTI iteration,
        the output guard, the next command and the shift (rti_kernel.c; the numpy path's
        P check, ``rti.iterate``, ``_guard`` and ``_finish`` in C)."""
        kernel, rti, counters = self._kernel, self.rti, self.counters
        if self._quaternion:  # q continued by its sign (ALIGN; the kernel re-normalises after its shift)
            flags = CHECK_P | (ALIGN if rti.initialized else RESET)
        else:
            flags = CHECK_P | (UNWRAP if rti.initialized else RESET)
        if self.fail_next_qp <= 0:
            flags |= COMMAND
        code = kernel.step(flags)
        _, qp_status, qp_iter, t_lin, t_qp, cost, excess, _ = kernel.stats.tolist()
        if code == BAD_PARAMETER:
            counters.nonfinite_inputs += 1
            return self._fallback(inp, STATUS_NONFINITE_REFERENCE, -1, 0, t0)
        rti.initialized = True
        if self.fail_next_qp > 0:
            self.fail_next_qp -= 1
            code = REJECTED
        if code != ACCEPTED:
            counters.qp_failures += 1
            return self._fallback(inp, STATUS_QP_FAILED, qp_status, qp_iter, t0, t_lin, t_qp, cost)
        self._consecutive_failures = 0
        if excess > BOUND_TOL:
            counters.bound_guard += 1
        self.gamma_cmd = kernel.gamma_next.copy()
        u0, gamma, speed, X_pred, U_pred = kernel.split_outputs(kernel.outputs.copy())  # the results in one copy
        t_total = time.perf_counter() - t0
        return StepResult(
            t=float(inp.t), u=u0, gamma_cmd_n=gamma, rotor_speed_cmd_hz=speed,
            status=STATUS_OK, qp_status=int(qp_status), qp_iterations=int(qp_iter), kappa=int(self.kappa),
            fallback=None, t_solve_ms=t_total * 1e3, t_lin_ms=t_lin * 1e3, t_qp_ms=t_qp * 1e3,
            t_other_ms=(t_total - t_lin - t_qp) * 1e3, cost=cost, X_pred=X_pred,
            U_pred=U_pred, counters=counters.as_dict(), u_solver=kernel.U_pred[0].copy(),
            disturbance_estimate=None if self.observer is None else self.observer.estimate.copy(),
        )

    def _admittance_state(self, x: np.ndarray, f_contact_surface: np.ndarray) -> None:
        """x[dp, dp_dot] = the admittance state at t_k, then the state advanced over [t_k, t_k + T_s)
        with the contact force (measured, or held: ``nmpc.admittance_contact_force``) held
        (M dp'' + D dp' + K dp = R_S f_c, exact ZOH)."""
        x[self._layout.DP] = self.admittance.dp
        x[self._layout.DV] = self.admittance.dv
        self.admittance.update(f_contact_surface, self.T_s)

    def _unwrap_eta(self, x: np.ndarray) -> None:
        """Keep the Euler angles x[ETA] continuous with the iterate (no-op before the first step);
        quaternion attitude: q on the hemisphere of the iterate's stage 0 (q and -q are one attitude)."""
        if self._layout.quaternion:
            if self.rti.initialized:
                align_sign(x[self._layout.ATT], self.rti.X[0, self._layout.ATT])
            return
        if self.rti.initialized:
            eta0 = self.rti.X[0, dyn.ETA]
            x[dyn.ETA] = eta0 + wrap_angle(x[dyn.ETA] - eta0)

    def _update_mode(self, inp: ControllerInput, ref: ReferenceHorizon, x: np.ndarray) -> None:
        """The contact-mode switch; on a switch, the warm start restarted for the new mode."""
        before = self.kappa
        self.kappa = self.switch.update(inp.f_contact_surface, inp.p_world_ee, ref.p_world_ee[0])
        if self._contact is not None:  # issue 13: or the measured position at the face
            self.kappa = max(self.kappa, self._contact.measured_mode(inp.p_world_ee, before, self._release_m))
        if self.kappa != before:
            self.counters.mode_switches += 1
            if self.nmpc.restart_on_switch:
                if self._kernel is not None:
                    self._unwrap_eta(x)  # the rollout starts from x; the kernel's unwrap is then exact
                self._restart_iterate(x)

    def _restart_iterate(self, x_hat: np.ndarray) -> None:
        """Warm start for a new contact mode: roll the previous controls out from x_hat with the
        new model (a consistent, gap-free trajectory instead of one predicted by the old model)."""
        if not self.rti.initialized:
            return
        self.rti.rollout(x_hat, float(self.kappa))

    def _fill_parameters(self, ref: ReferenceHorizon) -> None:
        self.rti.P[:, ocpdef.KAPPA] = float(self.kappa)
        # P[:, 1:22] = [p_r v_r a_r eta_r omega_r omega_dot_r f_r] (ocp.P_R ... ocp.F_R) in one copy
        np.concatenate((ref.p_world_ee, ref.v_world_ee, ref.a_world_ee, ref.eta, ref.omega_body,
                        ref.omega_dot_body, ref.f_contact_surface), axis=1, out=self._P_ref)

    def _exact_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact bounds on u_0 at the current gamma: rate bounds and reaching the thrust bounds in T_s."""
        g = self.gamma_cmd
        root = np.sqrt(g)
        a, b, c, d = self.rti.rate_coeffs  # rotor_limits.thrust_rate_coefficients
        lo = np.maximum(-(c * root + d * g), (self.rti.gamma_min - g) * self._inv_T_s)
        hi = np.minimum(a * root - b * g, (self.rti.gamma_max - g) * self._inv_T_s)
        return lo, np.maximum(hi, lo)

    def _guard(self, u0: np.ndarray) -> np.ndarray:
        """Keep u_0 inside the exact bounds; count anything beyond interior-point round-off."""
        lo, hi = self._exact_bounds()
        excess = max(float((lo - u0).max()), float((u0 - hi).max()))
        if excess > BOUND_TOL:
            self.counters.bound_guard += 1
        return np.minimum(np.maximum(u0, lo), hi)

    def _fallback(self, inp, status, qp_status, qp_iter, t0, t_lin=0.0, t_qp=0.0, cost=math.nan) -> StepResult:
        self.counters.fallbacks += 1
        self._consecutive_failures += 1
        mode = self.nmpc.fallback
        if mode == "second_control" and self.rti.initialized and np.isfinite(self.rti.U[1]).all():
            u_solver = self.rti.U[1].copy()
            u0 = self._guard(u_solver)
        else:
            mode = "hold"
            u_solver = np.zeros(6)
            u0 = np.zeros(6)
        if self._consecutive_failures >= COLD_START_AFTER:
            self.rti.initialized = False
            self.counters.cold_starts += 1
            self._consecutive_failures = 0
        return self._finish(inp, u0, status, mode, qp_status, qp_iter, t0, t_lin, t_qp, cost, u_solver)

    def _finish(self, inp, u0, status, fallback, qp_status, qp_iter, t0, t_lin, t_qp, cost,
                u_solver) -> StepResult:
        gamma = self.gamma_cmd + self.T_s * u0
        gamma = np.minimum(np.maximum(gamma, self.rti.gamma_min), self.rti.gamma_max)  # no-op after _guard
        self.gamma_cmd = gamma
        speed = speed_from_thrust(self.robot, gamma)
        X_pred = self.rti.X.copy()
        U_pred = self.rti.U.copy()
        if status == STATUS_OK:
            self.rti.shift()
        t_total = time.perf_counter() - t0
        return StepResult(
            t=float(inp.t), u=u0, gamma_cmd_n=gamma.copy(), rotor_speed_cmd_hz=speed, status=status,
            qp_status=int(qp_status), qp_iterations=int(qp_iter), kappa=int(self.kappa), fallback=fallback,
            t_solve_ms=t_total * 1e3, t_lin_ms=t_lin * 1e3, t_qp_ms=t_qp * 1e3,
            t_other_ms=(t_total - t_lin - t_qp) * 1e3, cost=cost, X_pred=X_pred, U_pred=U_pred,
            counters=self.counters.as_dict(), u_solver=u_solver,
            disturbance_estimate=None if self.observer is None else self.observer.estimate.copy(),
        )


class CascadedController:
    """Admittance outer loop + tracking NMPC, composed in-process (the graph splits them)."""

    def __init__(self, robot: RobotParams, nmpc: NmpcParams, admittance: ImpedanceParams,
                 R_S: np.ndarray | None = None, qp_solver: str | None = None, fused: bool | None = None) -> None:
        if nmpc.controller != "cascaded":
            raise ValueError(f"CascadedController needs nmpc.controller = 'cascaded', got {nmpc.controller!r}")
        self.inner = NmpcController(robot, nmpc, R_S, qp_solver, fused)
        self.admittance = Admittance(admittance, R_S)
        self.name = "cascaded"
        self._ref: ReferenceHorizon | None = None

    @property
    def counters(self) -> ControllerCounters:
        return self.inner.counters

    @property
    def qp_info(self):
        return self.inner.qp_info

    def reset(self, gamma_n=None) -> None:
        self.inner.reset(gamma_n)
        self.admittance.reset()

    def step(self, inp: ControllerInput, ref: ReferenceHorizon) -> StepResult:
        self.admittance.update(inp.f_contact_surface, self.inner.T_s)
        mod = self.modified_reference(ref)
        return self.inner.step(inp, mod)

    def modified_reference(self, ref: ReferenceHorizon) -> ReferenceHorizon:
        """The desired horizon with the admittance modification applied (Eq. 2.27)."""
        p, v, a = self.admittance.modify(ref.p_world_ee, ref.v_world_ee, ref.a_world_ee)
        self._ref = ReferenceHorizon(ref.t0, ref.T_st, p, v, a, ref.eta, ref.omega_body, ref.omega_dot_body,
                                     ref.f_contact_surface)
        return self._ref


def make_controller(robot: RobotParams, nmpc: NmpcParams, admittance: ImpedanceParams | None = None,
                    R_S: np.ndarray | None = None, qp_solver: str | None = None, fused: bool | None = None,
                    surface_mu: float | None = None, surface_point_m=None):
    """The controller named by ``nmpc.controller`` (the cascaded one with its admittance loop);
    ``fused`` as in :class:`~aphi_control.core.rti.RtiSolver`; ``surface_point_m`` (3,) F_W the
    surface's point (needed with ``nmpc.contact_prediction``)."""
    if nmpc.controller in ("cascaded", "admittance") and admittance is None:
        raise ValueError(f"the {nmpc.controller} controller needs the admittance parameters")
    if nmpc.controller == "cascaded":
        return CascadedController(robot, nmpc, admittance, R_S, qp_solver, fused)
    return NmpcController(robot, nmpc, R_S, qp_solver, fused,
                          admittance=admittance if nmpc.controller == "admittance" else None, surface_mu=surface_mu,
                          surface_point_m=surface_point_m)
