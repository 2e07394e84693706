"""Real-time iteration: one Gauss-Newton SQP iteration per control step (Section 4.2).

Each ``step(x_hat, P, W)``:

1. warm start: the previous solution shifted by T_s / T_st of a shooting interval
   (``shift = interpolate``) with the first state replaced by the measurement x_hat
   (initial-value embedding: the QP's stage-0 state deviation is zero);
2. linearisation: the compiled CasADi function fills A_k, B_k, the RK4 successors and the
   Gauss-Newton Q_k, q_k straight into the QP solver's arrays;
3. the structured QP (HPIPM, direct C call or casadi.conic) in delta form, with the thrust
   bounds on stages 1..N and the thrust-rate bounds evaluated at each stage's predicted gamma
   (``rate_bounds = frozen``; exact at stage 0, where gamma_0 is known);
4. full Newton step; the first control u_0 is the command.

A failed QP or a non-finite result never raises: the step reports it and the caller applies
the fallback.  Timing is split into linearisation, QP and the rest.

Two implementations of the same step: with the direct QP solver, :attr:`RtiSolver.kernel` (a
:class:`~aphi_control.core.qp.rti_kernel.RtiKernel`) does steps 1-4 (and the controller's
output guard and shift) in one C call; with ``casadi.conic`` (or ``fused=False``) they are the
numpy code of :meth:`RtiSolver._iterate_numpy`.  Both give the same iterate (bit for bit but for
the Euler-angle wrap; ``test_nmpc.py`` checks it).
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from aphi_control.core import dynamics as dyn
from aphi_control.core import friction_model as fm
from aphi_base.errors import ConfigError, SolverBuildError
from aphi_control.core.interaction_constraints import KAPPA_COLUMN, InteractionConstraints
from aphi_control.core.nmpc_config import ImpedanceParams, NmpcParams
from aphi_control.core.ocp import F_R, P_DIST, CompiledOcp, OcpDefinition, model_function
from aphi_base.params import RobotParams
from aphi_control.core.qp.factory import make_qp_solver
from aphi_control.core.quaternion import RowNormaliser
from aphi_control.core.qp.rti_kernel import ACCEPTED, RESET, KernelConstants, KernelConstraints, RtiKernel
from aphi_base.rotor_limits import thrust_rate_bounds, thrust_rate_coefficients

GAMMA_IDX = np.arange(12, 18)
"""The thrust states in the Euler layout (``RtiSolver.layout.gamma_idx`` in general)."""
#: A predicted trajectory beyond these is rejected as a failed iteration (the Euler-angle model
#: is singular at pitch = 90 deg; the tasks of the thesis stay within a few degrees).
MAX_TILT_RAD = np.deg2rad(60.0)
MAX_SPEED_MPS = 20.0
MAX_RATE_RADPS = 20.0


@dataclass
class RtiResult:
    """Outcome of one RTI iteration."""

    ok: bool
    """True if the QP solved and the new iterate is finite."""
    qp_status: int
    """QP solver status (0 = solved)."""
    qp_iterations: int
    """Interior-point iterations."""
    t_lin_s: float
    """Linearisation time (s)."""
    t_qp_s: float
    """QP time (s)."""
    t_total_s: float
    """Whole iteration (s); the rest (bounds, update) is t_total_s - t_lin_s - t_qp_s."""
    cost: float
    """Gauss-Newton objective at the linearisation point."""


class RtiSolver:
    """The NLP (2.32)-(2.36) of one controller solved by RTI.

    Attributes after a step: ``X`` (N+1, nx) and ``U`` (N, nu), the current iterate (the
    predicted trajectory and controls).  ``fused``: use the C kernel (None: whenever the QP
    solver is the direct one, falling back to numpy with a warning if the kernel cannot be
    built; True: required, SolverBuildError otherwise; False: never).  The QP arrays are bound
    into compiled code at construction: overwrite them in place, never replace them.
    """

    def __init__(self, robot: RobotParams, nmpc: NmpcParams, R_S: np.ndarray | None = None,
                 qp_solver: str | None = None, fused: bool | None = None,
                 admittance: ImpedanceParams | None = None, surface_mu: float | None = None,
                 surface_point_m=None) -> None:
        self.robot = robot
        self.nmpc = nmpc
        self.defn = OcpDefinition.from_params(robot, nmpc, R_S, admittance, surface_mu, surface_point_m)
        self.N = N = nmpc.N
        self.layout = layout = self.defn.layout
        """Where each block sits in x (:class:`~aphi_control.core.state_layout.StateLayout`)."""
        self.nx = nx = self.defn.nx
        self._gamma = layout.GAMMA
        self.nu = nu = dyn.NU
        self.ny = self.defn.ny
        self.ocp = CompiledOcp(self.defn, robot)
        kind = qp_solver or nmpc.qp_solver
        extra = {"multipliers": False} if kind == "direct" else {}  # the RTI never reads pi
        self.constraints = self._interaction_constraints(kind)
        """Soft interaction constraints (issue 13 item 4) or None (off: no general rows)."""
        ng = 0 if self.constraints is None else self.constraints.ng
        if ng:  # the soft rows' slacks sit at zero: warm start the duals too (docs/STEP_TIME.md)
            extra["soft"] = extra["warm_start_duals"] = True
        if kind == "direct" and (ng or self.defn.is_extension):
            extra["screen"] = True  # the extensions' QPs: the unconstrained solve first (docs/STEP_TIME.md)
        self.qp_solver = make_qp_solver(kind, N, nx, nu, layout.gamma_idx, ng, mode=nmpc.qp_mode,
                                        max_iter=nmpc.qp_max_iter, tol=nmpc.qp_tol, **extra)
        qp = self.qp_solver.qp
        if self.constraints is not None:
            self.constraints.setup(qp, self.qp_solver.soft)
        self.ocp.bind_outputs(A=qp.A, B=qp.B, Q=qp.Q, q=qp.q)
        self._reg = nmpc.input_regularization
        qp.R[:] = self._reg * np.eye(nu)
        qp.S[:] = 0.0
        qp.x0[:] = 0.0
        self.gamma_min, self.gamma_max = robot.rotors.thrust_min_n, nmpc.thrust_max_n
        self.X = self.ocp.X  # iterate lives in the linearisation's input buffers
        self.U = self.ocp.U
        self.P = self.ocp.P
        self.W = self.ocp.W
        self._normalise = RowNormaliser(self.X[:, layout.ATT]) if layout.quaternion else None
        self._alpha = nmpc.T_s / nmpc.T_st if nmpc.shift == "interpolate" else 0.0
        self.rate_coeffs = thrust_rate_coefficients(robot)
        self._root = np.zeros((N, nu))
        self._X_new = np.zeros((N + 1, nx))
        #: |v|, |roll|, |pitch|, |yaw| (unbounded), |omega| limits of a plausible iterate (columns 3..11;
        #: quaternion attitude: |q_i| <= 2 in place of the angles, columns 3..12)
        self._domain_offset, self._domain = layout.domain(MAX_SPEED_MPS, MAX_TILT_RAD, MAX_RATE_RADPS)
        self._domain_cols = slice(self._domain_offset, self._domain_offset + self._domain.size)
        self._phi = dyn.rk4_step(model_function(self.defn, robot), nmpc.T_st, nmpc.rk4_substeps)
        self.initialized = False
        self.kernel = None if fused is False else self._make_kernel(required=fused is True)
        """The fused C step (:class:`~aphi_control.core.qp.rti_kernel.RtiKernel`) or None."""

    def _interaction_constraints(self, kind: str) -> InteractionConstraints | None:
        ic = self.nmpc.interaction
        if not ic.enabled:
            return None
        if kind != "direct":
            raise ConfigError(self.nmpc.source, "nmpc.qp_solver", kind,
                              "direct with nmpc.interaction_constraints.enabled (soft constraints need HPIPM's C API)")
        L = self.layout
        fc_y = L.FC.start + 1 if L.has_force else None
        return InteractionConstraints(ic, self.N, self.nx, fc_y, L.ATT, L.quaternion, self.nmpc.source)

    def fill_constraints(self, x_hat: np.ndarray) -> None:
        """The interaction constraints' bounds at the coming linearisation point (the iterate, or
        x_hat at every stage before a cold start); kappa per stage from P, and the hybrid's push
        now (stage 0's f_r,n = -f_r,y) for the force floor.  No-op when off, and with the fused
        step (it fills them itself, in the same arithmetic, floor included)."""
        c = self.constraints
        if c is None or self.kernel is not None:
            return
        X = self.X if self.initialized else np.broadcast_to(x_hat, self.X.shape)
        push = -self.P[0, F_R.start + 1] if self.defn.variant is dyn.Variant.HYBRID else None
        c.fill(self.qp_solver.qp, X, self.P[:, 0], push)

    def model_parameters(self, kappa: float) -> list:
        """The model's p for a rollout (:func:`~aphi_control.core.ocp.model_parameters` at stage 0):
        [kappa] (none for tracking), mu with an estimated friction, the observer's disturbance."""
        p = [] if self.defn.variant.np_ == 0 else [kappa]
        if self.defn.mu_estimated:
            p.append(float(self.P[0, fm.P_MU.start]))
        spec = self.defn.friction_spec
        if spec is not None and spec.uses_intent:  # the friction's direction (ocp.model_parameters)
            p += self.P[0, fm.P_INTENT].tolist()
        if self.defn.disturbance:  # the observer's constant disturbance (ocp.P_DIST)
            p += self.P[0, P_DIST].tolist()
        return p

    def _make_kernel(self, required: bool) -> RtiKernel | None:
        if self.qp_solver.name != "hpipm_direct" or not self.ocp.compiled:
            if required:
                raise SolverBuildError(f"fused RTI step: needs the direct QP solver and compiled code, "
                                       f"got {self.qp_solver.name}")
            return None
        consts = KernelConstants(
            eta_offset=self.layout.ATT.start, gamma_offset=self._gamma.start, domain_offset=self._domain_offset,
            domain=tuple(self._domain.tolist()), input_reg=self._reg, rate_coefficients=self.rate_coeffs,
            gamma_min_n=self.gamma_min, gamma_max_n=self.gamma_max, T_s=self.nmpc.T_s, alpha=self._alpha,
            thrust_coefficient=self.robot.rotors.thrust_coefficient, quaternion=self.layout.quaternion)
        c = self.constraints
        push_col = F_R.start + 1 if self.defn.variant is dyn.Variant.HYBRID else -1  # the floor (fill_constraints)
        rows = None if c is None else KernelConstraints.from_rows(c.C, c.lo, c.hi, c.force_rows, KAPPA_COLUMN,
                                                                   push_col)
        try:
            return RtiKernel(self.qp_solver.c_entry(), self.ocp.c_entry(), self.X, self.U, self.P,
                             self.ocp.phi, self.ocp.cost, consts, constraints=rows)
        except SolverBuildError as exc:
            if required:
                raise
            warnings.warn(f"fused RTI step unavailable, numpy path used: {exc}", RuntimeWarning, stacklevel=3)
            return None

    # ------------------------------------------------------------------ iterate handling

    def reset(self, x_hat: np.ndarray) -> None:
        """Cold start: every stage at x_hat, every control zero."""
        self.X[:] = np.asarray(x_hat, dtype=float)
        self.U[:] = 0.0
        self.initialized = True

    def rollout(self, x_hat: np.ndarray, kappa: float) -> None:
        """Re-simulate the iterate from x_hat with the current controls (clipped to the bounds)."""
        X, U = self.X, self.U
        X[0] = x_hat
        p = self.model_parameters(kappa)
        G = self._gamma
        for k in range(self.N):
            lo, hi = thrust_rate_bounds(self.robot, X[k, G])
            U[k] = np.clip(U[k], lo, hi)
            nxt = np.asarray(self._phi(X[k], U[k], p)).ravel()
            g = np.clip(nxt[G], self.gamma_min, self.gamma_max)
            U[k] = (g - X[k, G]) / self.nmpc.T_st  # keep gamma_{k+1} = gamma_k + T_st u_k inside bounds
            nxt[G] = g
            X[k + 1] = nxt
        self.normalise_attitude()
        if not np.isfinite(X).all():
            self.reset(x_hat)

    def _plausible(self, X: np.ndarray) -> bool:
        """Reject iterates that left the model's domain (Euler singularity, runaway speeds)."""
        return bool((np.abs(X[:, self._domain_cols]) <= self._domain).all())

    def shift(self) -> None:
        """Advance the iterate by T_s (a fraction alpha = T_s / T_st of a shooting interval)."""
        a = self._alpha
        if a <= 0.0:
            return
        X, U = self.X, self.U
        X[:-1] += a * (X[1:] - X[:-1])
        U[:-1] += a * (U[1:] - U[:-1])
        self.normalise_attitude()

    def normalise_attitude(self) -> None:
        """Quaternion attitude: every stage's q back to unit norm (the shift interpolates between
        stages, RK4 does not keep the norm); no-op for Euler angles."""
        if self._normalise is not None:
            self._normalise()

    # ------------------------------------------------------------------ one iteration

    def iterate(self, x_hat: np.ndarray) -> RtiResult:
        """One RTI iteration from the measured state x_hat (nx,); P and W must be filled."""
        kernel = self.kernel
        if kernel is None:
            return self._iterate_numpy(x_hat)
        t0 = time.perf_counter()
        if x_hat is not kernel.x_hat:
            kernel.x_hat[:] = x_hat
        flags = 0 if self.initialized else RESET
        self.initialized = True
        kernel.step(flags)
        code, status, iterations, t_lin, t_qp, cost, _, _ = kernel.stats.tolist()
        return RtiResult(ok=code == ACCEPTED, qp_status=int(status), qp_iterations=int(iterations),
                         t_lin_s=t_lin, t_qp_s=t_qp, t_total_s=time.perf_counter() - t0, cost=cost)

    def _iterate_numpy(self, x_hat: np.ndarray) -> RtiResult:
        """:meth:`iterate` in numpy around the two compiled calls (the conic path's)."""
        t0 = time.perf_counter()
        if not self.initialized:
            self.reset(x_hat)
        X, U = self.X, self.U
        X[0] = x_hat
        self.ocp.evaluate()
        t1 = time.perf_counter()
        qp = self.qp_solver.qp
        np.subtract(self.ocp.phi, X[1:], out=qp.b)
        np.multiply(U, self._reg, out=qp.r)
        # thrust-rate bounds at each stage's predicted gamma: hi = a sqrt(g) - b g, lo = -(c sqrt(g) + d g)
        g = X[:-1, self._gamma]
        root = np.sqrt(g, out=self._root)
        a, b, c, d = self.rate_coeffs
        np.multiply(root, a, out=qp.ubu)
        qp.ubu -= b * g
        qp.ubu -= U
        np.multiply(root, -c, out=qp.lbu)
        qp.lbu -= d * g
        qp.lbu -= U
        gx = X[1:, self._gamma]
        np.subtract(self.gamma_min, gx, out=qp.lbx)
        np.subtract(self.gamma_max, gx, out=qp.ubx)
        t2 = time.perf_counter()
        sol = self.qp_solver.solve()
        t3 = time.perf_counter()
        ok = sol.status == 0 and math.isfinite(float(sol.u.sum()))
        if ok:
            X_new = np.add(X, sol.x, out=self._X_new)
            ok = math.isfinite(float(X_new.sum())) and self._plausible(X_new)
            if ok:
                X[:] = X_new
                U += sol.u
        t4 = time.perf_counter()
        return RtiResult(ok=ok, qp_status=int(sol.status), qp_iterations=int(sol.iterations),
                         t_lin_s=t1 - t0, t_qp_s=t3 - t2, t_total_s=t4 - t0,
                         cost=float(self.ocp.cost[0]))
