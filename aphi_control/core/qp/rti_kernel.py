"""The fused RTI step of the direct path: one C call per control step, no numpy in between.

``rti_kernel.c`` works on buffers bound once here and does, in one call, what
:meth:`aphi_control.core.rti.RtiSolver.iterate` and the controller's output guard do in numpy
on the other paths (casadi.conic, or ``fused=False``):

1. ``CHECK_P``: refuse a non-finite stage parameter P (returns ``BAD_PARAMETER``, touches
   nothing); ``RESET``: cold start (every stage at x_hat, U = 0), else ``UNWRAP``: continue
   x_hat's Euler angles from the iterate's stage 0, or ``ALIGN`` (quaternion attitude): x_hat's q
   on the hemisphere of the iterate's stage 0;
2. X[0] = x_hat, then CasADi's generated ``aphi_lin`` (through its address) fills A, B, phi, Q,
   q and the cost straight into the QP arrays;
3. the QP vectors b = phi - X[1:], r = reg U, the thrust-rate box at each stage's predicted
   gamma and the thrust box, the soft interaction constraints' bounds lg, ug (when the QP has
   them, :class:`KernelConstraints`), then ``aphi_hpipm_solve`` (through its address; it copies into
   HPIPM, solves, warm-start bookkeeping, NaN check);
4. accept (QP solved, X + dx and U + du finite, |X[:, domain]| within ``domain``) and update
   the iterate, else ``REJECTED`` and the iterate is unchanged;
5. ``COMMAND`` (accepted only): u_0 clipped to its exact bounds at the current gamma, the next
   gamma and rotor speeds, X_pred/U_pred (the iterate before the shift), then the warm-start
   shift by alpha = T_s / T_st (quaternion attitude: every stage's q re-normalised after it).

The library links neither CasADi nor HPIPM, so one build serves both BLASFEO builds; it is
compiled on first use into the code cache (:func:`codegen.compile_shared_library`, key = its
source and flags) and never at install.  ``aphi_rti_fields``/``aphi_rti_layout`` let
:func:`load_kernel` check the ctypes mirror :class:`_RtiData` against the C struct.
"""
from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aphi_control.core.qp.codegen import DEFAULT_CFLAGS, compile_shared_library
from aphi_base.errors import SolverBuildError

_SOURCE = Path(__file__).with_name("rti_kernel.c")

RESET, UNWRAP, CHECK_P, COMMAND, ALIGN = 1, 2, 4, 8, 16
"""Flags of :meth:`RtiKernel.step` (``APHI_RTI_*`` in rti_kernel.c)."""
ACCEPTED, REJECTED, BAD_PARAMETER = 0, 1, 2
"""Return codes of :meth:`RtiKernel.step`."""
NSTATS = 8

_P, _D, _I = ctypes.c_void_p, ctypes.c_double, ctypes.c_int
_FIELDS = (
    ("lin", _P), ("lin_arg", _P), ("lin_res", _P), ("lin_iw", _P), ("lin_w", _P),
    ("qp_solve", _P), ("qp_handle", _P), ("qp_data", _P), ("qp_stats", _P),
    ("N", _I), ("nx", _I), ("nu", _I), ("np", _I), ("n_extra", _I),
    ("eta_offset", _I), ("gamma_offset", _I), ("domain_offset", _I), ("domain_n", _I),
    ("X", _P), ("U", _P), ("P", _P), ("phi", _P), ("cost", _P), ("x_hat", _P),
    ("b", _P), ("r", _P), ("lbu", _P), ("ubu", _P), ("lbx", _P), ("ubx", _P),
    ("dx", _P), ("du", _P), ("domain", _P),
    ("input_reg", _D), ("rate_a", _D), ("rate_b", _D), ("rate_c", _D), ("rate_d", _D),
    ("gamma_min", _D), ("gamma_max", _D), ("T_s", _D), ("alpha", _D), ("thrust_coefficient", _D),
    ("u0", _P), ("gamma_next", _P), ("speed", _P), ("X_pred", _P), ("U_pred", _P),
    ("quaternion", _I), ("ng", _I), ("n_force", _I), ("kappa_col", _I), ("push_col", _I),
    ("g_idx", _P), ("g_sign", _P), ("g_lo", _P), ("g_hi", _P), ("lg", _P), ("ug", _P),
    ("adm", _I), ("held", _I), ("fc_offset", _I), ("dp_offset", _I), ("dv_offset", _I), ("gemv", _P),
    ("adm_coef", _P), ("adm_state", _P), ("R_S", _P), ("P_normal", _P), ("held_G1", _P), ("held_normal", _P),
    ("f_held", _P),
)


class _RtiData(ctypes.Structure):
    """Mirror of ``aphi_rti_data`` in rti_kernel.c."""

    _fields_ = list(_FIELDS)


@dataclass(frozen=True)
class KernelConstants:
    """The per-controller constants of the fused step."""

    eta_offset: int
    """Index of the first of the 3 Euler angles (roll, pitch, yaw) in x (with ``quaternion``: of
    the unit quaternion's 4 entries [w, x, y, z])."""
    gamma_offset: int
    """Index of the first of the nu thrust states gamma in x (also the QP's state bounds)."""
    domain_offset: int
    """Index of the first state whose magnitude is limited by ``domain``."""
    domain: tuple[float, ...]
    """Plausible |x[domain_offset + i]| of an accepted iterate (SI units of each state)."""
    input_reg: float
    """Input regularisation: R = input_reg I, r = input_reg U."""
    rate_coefficients: tuple[float, float, float, float]
    """(a, b, c, d): thrust-rate bounds a sqrt(gamma) - b gamma and -(c sqrt(gamma) + d gamma) in N/s."""
    gamma_min_n: float
    """Thrust lower bound (N)."""
    gamma_max_n: float
    """Thrust upper bound (N)."""
    T_s: float
    """Control period (s)."""
    alpha: float
    """Warm-start shift as a fraction of a shooting interval (T_s / T_st; 0: no shift)."""
    thrust_coefficient: float
    """c_f in gamma = c_f w^2 (N s^2, w in Hz)."""
    quaternion: bool = False
    """The attitude at ``eta_offset`` is a unit quaternion (4,): ``ALIGN`` and the re-normalisation."""


@dataclass(frozen=True)
class KernelConstraints:
    """The soft interaction constraints' rows
    (:class:`~aphi_control.core.interaction_constraints.InteractionConstraints`): row i bounds
    ``sign[i] x[idx[i]]`` within [lo[i], hi[i]] on stages 1..N-1; the first ``n_force`` rows
    only where the stage's P[k, kappa_col] >= 1/2; with ``push_col`` >= 0 (the hybrid's f_r,y column)
    row 0's floor is min(lo[0], -P[0, push_col]) and none when that is <= 0 (the task's push now)."""

    idx: tuple[int, ...]
    sign: tuple[float, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    n_force: int
    kappa_col: int
    push_col: int

    @classmethod
    def from_rows(cls, C: np.ndarray, lo, hi, force_rows, kappa_col: int, push_col: int = -1) -> "KernelConstraints":
        """From the rows C (ng, nx) (one +-1 entry each), their bounds (ng,) and which are force rows
        (those first); ``push_col``: the stage-parameter column of f_r,y for the floor (-1: none)."""
        C = np.asarray(C, dtype=float)
        idx = np.argmax(np.abs(C), axis=1)
        sign = C[np.arange(C.shape[0]), idx]
        force = np.asarray(force_rows, dtype=bool)
        n_force = int(force.sum())
        if not (np.count_nonzero(C, axis=1) == 1).all() or not (np.abs(sign) == 1.0).all() or force[n_force:].any():
            raise ValueError("KernelConstraints: each row one +-1 entry, the force rows first")
        return cls(tuple(int(i) for i in idx), tuple(float(v) for v in sign), tuple(float(v) for v in lo),
                   tuple(float(v) for v in hi), n_force, int(kappa_col), int(push_col))


@dataclass(frozen=True)
class KernelAdmittance:
    """The predictive admittance's per-step state fill, done by :meth:`RtiKernel.inputs_finite`
    (``aphi_rti_prepare``) when bound: the contact force (measured, or held:
    :class:`~aphi_control.core.held_force.HeldForce`) into x_hat's f_c and the admittance state
    (:class:`~aphi_control.core.admittance.Admittance`, exact ZOH by T_s) into x_hat and advanced."""

    fc_offset: int
    """Index of f_c (3,) (N, F_S) in x."""
    dp_offset: int
    """Index of dp (3,) (m, F_W) in x; dp_dot (m/s) at ``dv_offset``."""
    dv_offset: int
    coefficients: tuple[float, ...]
    """(27,): per world axis (Phi00, Phi01, Gam0, Phi10, Phi11, Gam1, D, K, M) (Admittance.coefficients)."""
    R_S: np.ndarray
    """(3, 3) C-contiguous R_world_surface of the admittance (f_world = R_S f)."""
    P_normal: np.ndarray | None
    """(3, 3) C-contiguous: x's f_c = P_normal f (contact_force_state 'normal'); None: f itself."""
    held: tuple[np.ndarray, tuple[float, ...]] | None
    """None: the measured force; else (G_1 (3, nu) C-contiguous, (normal_world (3,), gravity push (N)))
    of :meth:`~aphi_control.core.held_force.HeldForce.kernel_constants`."""


@functools.lru_cache(maxsize=None)
def load_kernel() -> ctypes.CDLL:
    """Compile (cached) and load the kernel library; check the struct mirror against it."""
    path = compile_shared_library(
        {"aphi_rti_kernel.c": _SOURCE.read_text()}, tag="aphi_rti_kernel",
        cflags=(*DEFAULT_CFLAGS, "-ffp-contract=off", "-fvisibility=hidden", "-Wall"))
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise SolverBuildError(f"loading {path} failed: {exc}") from exc
    lib.aphi_rti_fields.restype = ctypes.c_char_p
    lib.aphi_rti_fields.argtypes = []
    lib.aphi_rti_layout.restype = ctypes.c_size_t
    lib.aphi_rti_layout.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.aphi_rti_inputs_finite.restype = ctypes.c_int
    lib.aphi_rti_inputs_finite.argtypes = [ctypes.c_void_p]
    lib.aphi_rti_prepare.restype = ctypes.c_int
    lib.aphi_rti_prepare.argtypes = [ctypes.c_void_p]
    lib.aphi_rti_step.restype = ctypes.c_int
    lib.aphi_rti_step.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p]
    names = lib.aphi_rti_fields().decode().rstrip(",").split(",")
    offsets = (ctypes.c_size_t * len(names))()
    size = lib.aphi_rti_layout(offsets, len(names))
    mine = [(name, getattr(_RtiData, name).offset) for name, _ in _FIELDS]
    if mine != list(zip(names, offsets)) or size != ctypes.sizeof(_RtiData):
        raise SolverBuildError(f"{path}: aphi_rti_data does not match its ctypes mirror")
    return lib


def _ptr(arr: np.ndarray, shape: tuple, name: str) -> int:
    if (not isinstance(arr, np.ndarray) or arr.shape != shape or arr.dtype != np.float64
            or not arr.flags.c_contiguous):
        raise ValueError(f"RtiKernel: {name} must be C-contiguous float64 of shape {shape}")
    return arr.ctypes.data


class RtiKernel:
    """The fused step bound to one RTI solver's buffers (see the module docstring).

    ``qp`` is the direct solver's :meth:`~.hpipm_direct.HpipmDirectSolver.c_entry` and ``lin``
    the compiled OCP's :meth:`~aphi_control.core.ocp.CompiledOcp.c_entry`; both must already
    be bound to the arrays passed here: X (N+1, nx), U (N, nu), P (N+1, np), phi (N, nx),
    cost (1,) and the QP solver's OcpQp.  The QP must be the RTI's: R = input_reg I, S = 0,
    x0 = 0, idxbx = the gamma states.  The bound arrays must never be replaced (only
    overwritten in place).

    Buffers owned here: ``x_hat`` (nx,) and ``extra`` (n_extra,) (one block: the inputs whose
    finiteness :meth:`inputs_finite` checks), and the command outputs ``u0``, ``gamma_next``,
    ``speed`` (nu,) (N/s, N, Hz), ``X_pred`` (N+1, nx), ``U_pred`` (N, nu) (views of one block,
    ``outputs``); ``stats`` (8,), see
    ``aphi_rti_step`` in rti_kernel.c.
    """

    def __init__(self, qp, lin, X: np.ndarray, U: np.ndarray, P: np.ndarray, phi: np.ndarray,
                 cost: np.ndarray, consts: KernelConstants, n_extra: int = 3,
                 constraints: KernelConstraints | None = None) -> None:
        self._lib = load_kernel()
        N1, nx = X.shape
        N, nu = N1 - 1, U.shape[1]
        go = consts.gamma_offset
        if not np.array_equal(qp.idxbx, np.arange(go, go + nu)):
            raise ValueError(f"RtiKernel: the QP's idxbx {qp.idxbx.tolist()} must be the gamma states")
        att = ("quaternion", 4) if consts.quaternion else ("Euler angles", 3)
        for what, first, count in ((att[0], consts.eta_offset, att[1]), ("gamma", go, nu),
                                   ("domain", consts.domain_offset, len(consts.domain))):
            if first < 0 or first + count > nx:
                raise ValueError(f"RtiKernel: {what} at x[{first}:{first + count}] outside nx = {nx}")
        if P.ndim != 2 or P.shape[0] != N + 1:
            raise ValueError(f"RtiKernel: P must be (N+1, np) = ({N + 1}, np), got {P.shape}")
        self._inputs = np.zeros(nx + n_extra)
        self.x_hat = self._inputs[:nx]
        self.extra = self._inputs[nx:]
        self.nu, self.nx, self.N = nu, nx, N
        self.outputs = np.zeros(3 * nu + (N + 1) * nx + N * nu)
        """u0, gamma_next, speed, X_pred, U_pred in one block (:meth:`split_outputs`: one copy of a
        step's results)."""
        self.u0, self.gamma_next, self.speed, self.X_pred, self.U_pred = self.split_outputs(self.outputs)
        self.stats = np.zeros(NSTATS)
        self._domain = np.array(consts.domain, dtype=float)
        self._keep = (qp, lin, X, U, P, phi, cost)  # everything C holds a pointer into
        d = self._data = _RtiData()
        d.lin, d.lin_arg, d.lin_res, d.lin_iw, d.lin_w = (
            lin.address, ctypes.addressof(lin.arg), ctypes.addressof(lin.res),
            ctypes.addressof(lin.iw), ctypes.addressof(lin.w))
        d.qp_solve, d.qp_handle, d.qp_stats = qp.solve, qp.handle, qp.stats
        d.qp_data = ctypes.addressof(qp.data)
        d.N, d.nx, d.nu, d.np, d.n_extra = N, nx, nu, P.shape[1], n_extra
        d.eta_offset, d.gamma_offset = consts.eta_offset, go
        d.domain_offset, d.domain_n = consts.domain_offset, self._domain.size
        d.X, d.U = _ptr(X, (N + 1, nx), "X"), _ptr(U, (N, nu), "U")
        d.P, d.phi, d.cost = _ptr(P, P.shape, "P"), _ptr(phi, (N, nx), "phi"), _ptr(cost, (1,), "cost")
        d.x_hat = self._inputs.ctypes.data
        arrays = qp.arrays
        for name, shape in (("b", (N, nx)), ("r", (N, nu)), ("lbu", (N, nu)), ("ubu", (N, nu)),
                            ("lbx", (N, nu)), ("ubx", (N, nu))):
            setattr(d, name, _ptr(getattr(arrays, name), shape, f"qp.{name}"))
        d.dx, d.du = _ptr(qp.x, (N + 1, nx), "qp x"), _ptr(qp.u, (N, nu), "qp u")
        d.domain = self._domain.ctypes.data
        d.input_reg = consts.input_reg
        d.rate_a, d.rate_b, d.rate_c, d.rate_d = consts.rate_coefficients
        d.gamma_min, d.gamma_max = consts.gamma_min_n, consts.gamma_max_n
        d.T_s, d.alpha, d.thrust_coefficient = consts.T_s, consts.alpha, consts.thrust_coefficient
        d.u0, d.gamma_next, d.speed = self.u0.ctypes.data, self.gamma_next.ctypes.data, self.speed.ctypes.data
        d.X_pred, d.U_pred = self.X_pred.ctypes.data, self.U_pred.ctypes.data
        d.quaternion = int(consts.quaternion)
        self._bind_constraints(d, qp, constraints, N, nx, P.shape[1])
        ref = ctypes.byref(d)
        stats = ctypes.c_void_p(self.stats.ctypes.data)
        step, finite = self._lib.aphi_rti_step, self._lib.aphi_rti_inputs_finite
        # the hot calls as closures over pre-converted arguments (no attribute lookups per call)
        self.step = lambda flags: step(ref, flags, stats)
        """step(flags) -> return code; results in ``stats`` and the bound arrays."""
        self.inputs_finite = lambda: finite(ref) == 1
        """True if x_hat and extra are all finite (after the admittance's fill, once bound)."""
        self.admittance_bound = False

    def split_outputs(self, block: np.ndarray) -> tuple:
        """(u0, gamma_next, speed, X_pred, U_pred): the views of an :attr:`outputs` block (the
        kernel's own, or a copy of it)."""
        nu, nx, N = self.nu, self.nx, self.N
        a, b = 3 * nu, 3 * nu + (N + 1) * nx
        return (block[0:nu], block[nu:2 * nu], block[2 * nu:a], block[a:b].reshape(N + 1, nx),
                block[b:].reshape(N, nu))

    def bind_admittance(self, a: KernelAdmittance, state: np.ndarray, gemv: int) -> None:
        """From now on :meth:`inputs_finite` first fills x_hat's f_c and admittance state from extra
        (the measured contact force, F_S) and advances ``state`` (3, 3) = [dp, dp_dot, dp_ddot] in
        place (``aphi_rti_prepare``); ``gemv``: numpy's dgemv (:mod:`.numpy_blas`), so every
        matrix-vector product is numpy's to the bit."""
        d, nx, nu = self._data, self.x_hat.size, self.u0.size
        for name, first in (("f_c", a.fc_offset), ("dp", a.dp_offset), ("dp_dot", a.dv_offset)):
            if first < 0 or first + 3 > nx:
                raise ValueError(f"RtiKernel: {name} at x[{first}:{first + 3}] outside nx = {nx}")
        if self.extra.size < 3 or len(a.coefficients) != 27 or not gemv:
            raise ValueError("RtiKernel: the admittance needs extra (3,) = f_c, 27 coefficients and a dgemv")
        coef = np.array(a.coefficients, dtype=float)
        keep = [coef, state, np.zeros(3)]
        d.adm_coef, d.adm_state = coef.ctypes.data, _ptr(state, (3, 3), "admittance state")
        d.R_S = _ptr(a.R_S, (3, 3), "R_S")
        d.P_normal = None if a.P_normal is None else _ptr(a.P_normal, (3, 3), "P_normal")
        if a.held is not None:
            G1, normal = a.held
            held_normal = np.array(normal, dtype=float)
            if held_normal.shape != (4,):
                raise ValueError("RtiKernel: the held force needs (normal_world (3,), gravity push)")
            d.held_G1, d.held_normal = _ptr(G1, (3, nu), "G_1"), held_normal.ctypes.data
            keep += [G1, held_normal]
        self.f_held = keep[2]
        """(3,) the contact force of the last fill (N, F_S): held, or the measured one."""
        d.f_held = self.f_held.ctypes.data
        self._keep_admittance = (keep, a)
        d.held, d.fc_offset, d.dp_offset, d.dv_offset = int(a.held is not None), a.fc_offset, a.dp_offset, a.dv_offset
        d.gemv = gemv
        d.adm = 1
        ref, prepare = ctypes.byref(d), self._lib.aphi_rti_prepare
        self.inputs_finite = lambda: prepare(ref) == 1
        self.admittance_bound = True

    def _bind_constraints(self, d: _RtiData, qp, c: KernelConstraints | None, N: int, nx: int, np_: int) -> None:
        """The general rows' bounds (``qp.arrays.lg``/``ug``, (N, ng)) filled by the step (ng = 0: none)."""
        ng = qp.arrays.lg.shape[1]
        if c is None:
            if ng:
                raise ValueError(f"RtiKernel: the QP has ng = {ng} general rows but no KernelConstraints")
            return
        if not (len(c.idx) == len(c.sign) == len(c.lo) == len(c.hi) == ng) or not 0 <= c.n_force <= ng:
            raise ValueError(f"RtiKernel: KernelConstraints of {len(c.idx)} rows ({c.n_force} force) for ng = {ng}")
        if min(c.idx) < 0 or max(c.idx) >= nx or not 0 <= c.kappa_col < np_:
            raise ValueError(f"RtiKernel: constraint rows {c.idx} / kappa column {c.kappa_col} "
                             f"outside nx = {nx}, np = {np_}")
        self._g_idx = np.array(c.idx, dtype=np.intc)
        self._g = np.array([c.sign, c.lo, c.hi], dtype=float)
        if not -1 <= c.push_col < np_:
            raise ValueError(f"RtiKernel: push column {c.push_col} outside -1..{np_ - 1}")
        d.ng, d.n_force, d.kappa_col, d.push_col = ng, c.n_force, c.kappa_col, c.push_col
        d.g_idx = self._g_idx.ctypes.data
        d.g_sign, d.g_lo, d.g_hi = (self._g[i].ctypes.data for i in range(3))
        d.lg, d.ug = _ptr(qp.arrays.lg, (N, ng), "qp.lg"), _ptr(qp.arrays.ug, (N, ng), "qp.ug")
