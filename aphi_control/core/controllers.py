"""The three NMPC controllers of SPEC section 4 with their common step logic.

``NmpcController(robot, nmpc)`` runs the controller named by ``nmpc.controller``:

- ``cascaded``: trajectory-tracking NMPC (x in R^18, model 3.4, outputs 3.8); the admittance
  outer loop (:class:`~aphi_control.core.admittance.Admittance`) modifies its reference
  beforehand (:class:`CascadedController` composes the two in-process; in the graph the
  admittance node does it).
- ``impedance``: NMPC impedance (x in R^21, model 3.11 with the contact-force dynamics gated
  by the contact mode, outputs 3.14 with the impedance error 3.9); kappa from |f_c| > a.
- ``hybrid``: NMPC hybrid position/force (x in R^21, model 3.18, outputs 3.22) with the
  contact-mode switch of Section 3.4.3.

The gamma states are the controller's own thrust commands (integrated u), so stage 0's
thrust-rate bounds are exact.  The applied command is gamma <- gamma + T_s u_0 and the rotor
speed command w = sqrt(gamma / c_f) (Hz).

Failures never raise out of ``step``: a non-finite input or reference, or a failed QP, applies
the fallback (``hold``: keep the last command, u = 0; ``second_control``: the previous
solution's second control, inside the exact bounds), is counted and reported.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from aphi_control.core import dynamics as dyn
from aphi_control.core import ocp as ocpdef
from aphi_control.core.admittance import Admittance
from aphi_control.core.allocation import hover_thrusts
from aphi_control.core.contact_mode import ContactModeSwitch
from aphi_control.core.nmpc_config import ImpedanceParams, NmpcParams, check_thrust_max
from aphi_control.core.params import RobotParams
from aphi_control.core.rotation import wrap_angle
from aphi_control.core.rotor_limits import speed_from_thrust
from aphi_control.core.rti import RtiSolver
from aphi_control.core.state import ControllerInput
from aphi_control.core.trajectory import ReferenceHorizon

#: Consecutive failed steps after which the warm start is discarded (cold start at the
#: measured state): at once, since a failed RTI iterate is a poor linearisation point.
COLD_START_AFTER = 1
#: Bound violations below this are numerical (interior point) and are not counted (N, N/s).
BOUND_TOL = 1e-6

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

    def as_dict(self) -> dict:
        return dict(self.__dict__)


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


class NmpcController:
    """One of the three NMPC controllers (see module doc)."""

    def __init__(self, robot: RobotParams, nmpc: NmpcParams, R_S: np.ndarray | None = None,
                 qp_solver: str | None = None) -> None:
        check_thrust_max(nmpc, robot.rotors.thrust_min_n, robot.rotors.thrust_max_n)
        self.robot = robot
        self.nmpc = nmpc
        self.name = nmpc.controller
        self.R_S = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
        self.rti = RtiSolver(robot, nmpc, self.R_S, qp_solver=qp_solver)
        self.nx = self.rti.nx
        self.N = nmpc.N
        self.T_s = nmpc.T_s
        self._inv_T_s = 1.0 / nmpc.T_s
        if self.name == "hybrid":
            self.switch: ContactModeSwitch | None = ContactModeSwitch(nmpc.contact_switch, self.R_S, True)
        elif self.name == "impedance":
            self.switch = ContactModeSwitch(nmpc.contact_switch, self.R_S, False)
        else:
            self.switch = None
        self.counters = ControllerCounters()
        n_s = self.R_S @ np.array([0.0, 1.0, 0.0])
        self._P_normal = self.R_S.T @ np.outer(n_s, n_s) @ self.R_S  # normal projector in F_S
        self._weights = self._weight_rows(nmpc)
        self.rti.W[:] = self._weights
        self.gamma_cmd = hover_thrusts(robot)
        self._x_hat = np.zeros(self.nx)
        self._consecutive_failures = 0
        self.fail_next_qp = 0  # test hook: force the next n QP results to count as failed
        self.kappa = 0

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
        self._consecutive_failures = 0
        self.kappa = 0
        if self.switch is not None:
            self.switch.reset()

    # ------------------------------------------------------------------ the step

    def step(self, inp: ControllerInput, ref: ReferenceHorizon) -> StepResult:
        """One control step: estimate + reference horizon -> command (never raises on bad data)."""
        t0 = time.perf_counter()
        self.counters.steps += 1
        if ref.N != self.N:
            raise ValueError(f"reference horizon has N = {ref.N} points - 1, controller expects N = {self.N}")
        x = self._x_hat
        x[dyn.P] = inp.p_world_ee
        x[dyn.V] = inp.v_world_ee
        eta = np.array(inp.eta, dtype=float)
        if self.rti.initialized:  # keep the Euler angles continuous with the iterate
            eta = self.rti.X[0, 6:9] + wrap_angle(eta - self.rti.X[0, 6:9])
        x[dyn.ETA] = eta
        x[dyn.OMEGA] = inp.omega_body
        x[dyn.GAMMA] = self.gamma_cmd
        if self.nx == 21:
            if self.nmpc.contact_force_state == "normal":
                # Section 2.4's contact model describes the normal force only.  Measured (truth,
                # no noise): 'full' slides far better (low wall 0.004 vs 0.069 m final error,
                # high wall 0.10 vs 0.71 m) because the friction in the state acts as a known
                # disturbance; 'normal' avoided the floor strike of the gamma_max = 6.1 N case.
                x[dyn.FC] = self._P_normal @ inp.f_contact_surface
            else:
                x[dyn.FC] = inp.f_contact_surface
        if not np.isfinite(x).all() or not np.isfinite(inp.f_contact_surface).all():
            self.counters.nonfinite_inputs += 1
            return self._fallback(inp, STATUS_NONFINITE_INPUT, -1, 0, t0)
        if self.switch is not None:
            before = self.switch.kappa
            self.kappa = self.switch.update(inp.f_contact_surface, inp.p_world_ee, ref.p_world_ee[0])
            if self.kappa != before:
                self.counters.mode_switches += 1
                if self.nmpc.restart_on_switch:
                    self._restart_iterate(x)
        self._fill_parameters(ref)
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
        u0 = self._guard(self.rti.U[0].copy())
        return self._finish(inp, u0, STATUS_OK, None, res.qp_status, res.qp_iterations, t0,
                            res.t_lin_s, res.t_qp_s, res.cost)

    def _restart_iterate(self, x_hat: np.ndarray) -> None:
        """Warm start for a new contact mode: roll the previous controls out from x_hat with the
        new model (a consistent, gap-free trajectory instead of one predicted by the old model)."""
        if not self.rti.initialized:
            return
        self.rti.rollout(x_hat, float(self.kappa))

    def _fill_parameters(self, ref: ReferenceHorizon) -> None:
        P = self.rti.P
        P[:, ocpdef.KAPPA] = float(self.kappa)
        P[:, ocpdef.P_R] = ref.p_world_ee
        P[:, ocpdef.V_R] = ref.v_world_ee
        P[:, ocpdef.A_R] = ref.a_world_ee
        P[:, ocpdef.ETA_R] = ref.eta
        P[:, ocpdef.OMEGA_R] = ref.omega_body
        P[:, ocpdef.OMEGA_DOT_R] = ref.omega_dot_body
        P[:, ocpdef.F_R] = ref.f_contact_surface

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
            u0 = self._guard(self.rti.U[1].copy())
        else:
            mode = "hold"
            u0 = np.zeros(6)
        if self._consecutive_failures >= COLD_START_AFTER:
            self.rti.initialized = False
            self.counters.cold_starts += 1
            self._consecutive_failures = 0
        return self._finish(inp, u0, status, mode, qp_status, qp_iter, t0, t_lin, t_qp, cost)

    def _finish(self, inp, u0, status, fallback, qp_status, qp_iter, t0, t_lin, t_qp, cost) -> StepResult:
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
            counters=self.counters.as_dict(),
        )


class CascadedController:
    """Admittance outer loop + tracking NMPC, composed in-process (the graph splits them)."""

    def __init__(self, robot: RobotParams, nmpc: NmpcParams, admittance: ImpedanceParams,
                 R_S: np.ndarray | None = None, qp_solver: str | None = None) -> None:
        if nmpc.controller != "cascaded":
            raise ValueError(f"CascadedController needs nmpc.controller = 'cascaded', got {nmpc.controller!r}")
        self.inner = NmpcController(robot, nmpc, R_S, qp_solver)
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
                    R_S: np.ndarray | None = None, qp_solver: str | None = None):
    """The controller named by ``nmpc.controller`` (the cascaded one with its admittance loop)."""
    if nmpc.controller == "cascaded":
        if admittance is None:
            raise ValueError("the cascaded controller needs the admittance parameters")
        return CascadedController(robot, nmpc, admittance, R_S, qp_solver)
    return NmpcController(robot, nmpc, R_S, qp_solver)
