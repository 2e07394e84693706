"""OCP definition and its compiled linearisation, split the acados way:

    model (dynamics.prediction_model) -> OcpDefinition (outputs, horizon, constants)
    -> CompiledOcp (CasADi-generated C, gcc -O3, cached by a hash of the definition)

Stage parameters (the same layout for every controller, ``NP`` = 22 values per stage k = 0..N):

    P[0]      kappa (contact mode)       P[1:4]   p_r (m, F_W)        P[4:7]   p_dot_r (m/s)
    P[7:10]   p_ddot_r (m/s^2)           P[10:13] eta_r (rad)         P[13:16] omega_r (rad/s, F_B)
    P[16:19]  omega_dot_r (rad/s^2)      P[19:22] f_r (N, F_S)

Appended only with an option on (all off: NP values, the thesis code byte for byte), in this order:

    P[22:25]  d_force (N, F_W, at the CoM)    P[25:28]  d_torque (N m, F_B)     (``P_DIST``,
              ``nmpc.disturbance_observer``; unused and zero when only P_MU is needed)
    P[28]     mu, the estimated friction coefficient (``friction_model.P_MU``, ``nmpc.friction_estimation``)

Cost: Gauss-Newton least squares on residual outputs h(x, P) (references folded in, so
y_ref = 0), sum_k h_k' W_k h_k + u_k' R u_k, W_k diagonal (per-stage weights are runtime data).

The compiled function ``lin(X, U, P, W)`` returns every QP matrix of the RTI step at once, laid
out so that numpy views of the output buffers are the row-major (N, nx, nx) arrays of
:class:`aphi_control.core.qp.ocp_qp.OcpQp` (outputs are transposed blocks, see ``_layout``).
"""
from __future__ import annotations

import ctypes
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np

from aphi_control.core import contact_prediction as cp
from aphi_control.core import disturbance_observer as dob
from aphi_control.core import dynamics as dyn
from aphi_control.core import friction_model as fm
from aphi_control.core.qp.codegen import cache_dir, compile_shared_library
from aphi_control.core.dynamics import Variant
from aphi_base.errors import SolverBuildError
from aphi_control.core.admittance_model import AdmittanceMDK
from aphi_control.core import admittance_model as adm_model
from aphi_control.core import quaternion as qk
from aphi_control.core import rk4_jacobian
from aphi_control.core import state_layout
from aphi_control.core.state_layout import StateLayout
from aphi_control.core.nmpc_config import ImpedanceParams, NmpcParams
from aphi_base.params import RobotParams

NP = 22
KAPPA = 0
P_R = slice(1, 4)
V_R = slice(4, 7)
A_R = slice(7, 10)
ETA_R = slice(10, 13)
OMEGA_R = slice(13, 16)
OMEGA_DOT_R = slice(16, 19)
F_R = slice(19, 22)
#: The disturbance observer's block (:mod:`~aphi_control.core.disturbance_observer`), after NP.
P_DIST = slice(NP, NP + dob.N_DIST)

if fm.P_MU.start != P_DIST.stop:
    raise ImportError("ocp: friction_model.P_MU must follow ocp.P_DIST (the blocks are appended in that order)")

#: Which prediction model each controller uses.
MODEL_OF = {"cascaded": Variant.TRACKING, "impedance": Variant.IMPEDANCE, "hybrid": Variant.HYBRID,
            "admittance": Variant.ADMITTANCE}

#: Bump when the generated code changes meaning (part of the cache key).
CODE_VERSION = "ocp-1"


@dataclass(frozen=True)
class OcpDefinition:
    """Everything that determines the generated code (hashed for the cache)."""

    controller: str
    N: int
    T_st: float
    rk4_substeps: int
    robot: dict
    impedance_mass: tuple[float, float, float]
    impedance_damping: tuple[float, float, float]
    impedance_stiffness: tuple[float, float, float]
    R_S: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    admittance_mass: tuple[float, float, float] | None = None
    """M (kg) of the predictive admittance (controller 'admittance' only; config's ``admittance``)."""
    admittance_damping: tuple[float, float, float] | None = None
    admittance_stiffness: tuple[float, float, float] | None = None
    attitude: str = "euler"
    """'euler' (ZYX angles, the thesis) or 'quaternion' (unit quaternion, :mod:`~aphi_control.core.quaternion`)."""
    friction: tuple[float | None, float] | None = None
    """(mu or None = estimated, eps m/s) of the friction in the prediction (issue 13 item 3,
    :mod:`~aphi_control.core.friction_model`); None: off (and absent from the key)."""
    contact: tuple[float, ...] | None = None
    """Issue 13: the compiled-in surface, switch and impact Z (:meth:`ContactPrediction.as_tuple
    <aphi_control.core.contact_prediction.ContactPrediction.as_tuple>`); None: the feedback kappa
    (and then absent from the key, so the thesis code keeps its key)."""
    disturbance: bool = False
    """The model carries the disturbance estimate (stage parameters ``P_DIST``; ``nmpc.disturbance_observer``)."""

    @property
    def friction_spec(self) -> "fm.FrictionSpec | None":
        return None if self.friction is None else fm.FrictionSpec(*self.friction)

    @property
    def mu_estimated(self) -> bool:
        spec = self.friction_spec
        return spec is not None and spec.estimated

    @property
    def n_params(self) -> int:
        """Stage parameters per stage: the NP = 22 of the module doc, then the appended blocks in a
        fixed order, each only when needed: ``P_DIST`` (with the disturbance observer; also, unused
        and zero, before an estimated mu), then ``P_MU`` (an estimated friction coefficient)."""
        n = NP
        spec = self.friction_spec
        intent = spec is not None and spec.uses_intent  # hslide: friction_model.P_INTENT after P_MU
        if self.disturbance or self.mu_estimated or intent:
            n = P_DIST.stop
        if intent:
            return fm.P_INTENT.stop
        return fm.P_MU.stop if self.mu_estimated else n

    @property
    def is_extension(self) -> bool:
        """One of the extensions' models: the predictive admittance (issue 14) or any model with issue
        13's contact or friction prediction; False for the thesis's models (options off), whose
        generated code and QP must not change.  The extensions get the chain-rule linearisation
        (:mod:`~aphi_control.core.rk4_jacobian`) and the screened QP (``RtiSolver``)."""
        return self.controller == "admittance" or self.contact is not None or self.friction is not None

    @property
    def variant(self) -> Variant:
        return MODEL_OF[self.controller]

    @property
    def layout(self) -> StateLayout:
        return StateLayout(self.variant.value, self.attitude)

    @property
    def nx(self) -> int:
        return self.layout.nx

    @property
    def ny(self) -> int:
        ny = {"cascaded": 18, "impedance": 12, "hybrid": 21, "admittance": 18}[self.controller]
        return ny + cp.extra_outputs(self.controller, self.contact)  # issue 13: the impedance's impact row

    def key(self) -> str:
        d = asdict(self)
        for k in _OPTIONAL_FIELDS:  # options off: the key (and code) of the thesis definition
            if d[k] is None:
                del d[k]
        if not self.disturbance:  # off: the definition's key as before the option
            del d["disturbance"]
        payload = json.dumps({"def": d, "casadi": ca.__version__, "code": CODE_VERSION,
                              "sources": _model_sources_digest()}, sort_keys=True, default=str)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def admittance_mdk(self) -> AdmittanceMDK:
        """M, D, K of the predictive admittance (SolverBuildError for another controller)."""
        if self.admittance_mass is None or self.admittance_damping is None or self.admittance_stiffness is None:
            raise SolverBuildError(f"OcpDefinition: controller {self.controller!r} has no admittance M, D, K")
        return AdmittanceMDK.from_tuples(self.admittance_mass, self.admittance_damping, self.admittance_stiffness)

    @staticmethod
    def from_params(robot: RobotParams, nmpc: NmpcParams, R_S: np.ndarray | None = None,
                    admittance: ImpedanceParams | None = None, mu: float | None = None,
                    surface_point_m=None) -> "OcpDefinition":
        """The definition of ``nmpc.controller``; ``admittance`` (config's ``admittance`` section,
        the cascaded controller's outer loop) is required by, and only read for, 'admittance';
        ``mu`` (the surface's friction) only with ``nmpc.friction_prediction``."""
        mdk = {}
        if nmpc.controller == "admittance":
            if admittance is None:
                raise SolverBuildError("the admittance controller needs the admittance parameters (M, D, K)")
            mdk = dict(admittance_mass=tuple(admittance.mass), admittance_damping=tuple(admittance.damping),
                       admittance_stiffness=tuple(admittance.stiffness))
        return OcpDefinition(
            **mdk,
            attitude=nmpc.attitude,
            disturbance=nmpc.disturbance_observer,
            controller=nmpc.controller,
            N=nmpc.N,
            T_st=nmpc.T_st,
            rk4_substeps=nmpc.rk4_substeps,
            robot=_robot_dict(robot),
            impedance_mass=nmpc.impedance.mass,
            impedance_damping=nmpc.impedance.damping,
            impedance_stiffness=nmpc.impedance.stiffness,
            R_S=tuple(float(v) for v in (np.eye(3) if R_S is None else np.asarray(R_S)).ravel()),
            friction=_friction_of(nmpc, mu),
            contact=_contact_tuple(robot, nmpc, R_S, surface_point_m),
        )


_OPTIONAL_FIELDS = ("friction", "contact")
"""OcpDefinition fields left out of the key when None (options that are off)."""


def _friction_of(nmpc: NmpcParams, mu: float | None):
    """OcpDefinition.friction from the parameters (None unless nmpc.friction_prediction)."""
    if not nmpc.friction_prediction or nmpc.controller not in ("impedance", "hybrid"):
        return None
    if not nmpc.friction_estimation and mu is None:
        raise SolverBuildError("nmpc.friction_prediction: the surface's friction coefficient is needed (mu)")
    return fm.FrictionSpec(None if nmpc.friction_estimation else float(mu), float(nmpc.friction_smoothing_mps),
                           nmpc.friction_direction, float(nmpc.friction_intent_smoothing_mps)).as_tuple()


def model_parameters(defn: OcpDefinition, P):
    """The model parameters p of :func:`model_function` from the stage parameters P (n_params,):
    [kappa] (none for tracking), then mu (an estimated friction), then the disturbance block."""
    p = ca.SX.zeros(0) if defn.variant is Variant.TRACKING else P[KAPPA]
    if defn.mu_estimated:
        p = ca.vertcat(p, P[fm.P_MU])
    if defn.friction_spec is not None and defn.friction_spec.uses_intent:  # the friction's direction
        p = ca.vertcat(p, P[fm.P_INTENT])
    return ca.vertcat(p, P[P_DIST]) if defn.disturbance else p


def _contact_tuple(robot, nmpc, R_S, surface_point_m):
    """Issue 13: the definition's ``contact`` (None with the contact prediction off)."""
    c = cp.contact_prediction_for(nmpc, robot, np.eye(3) if R_S is None else R_S, surface_point_m)
    return None if c is None else c.as_tuple()


def _contact(defn: "OcpDefinition"):
    """The definition's ContactPrediction or None."""
    return None if defn.contact is None else cp.ContactPrediction.from_tuple(defn.contact)


def _model_sources_digest() -> str:
    """Hash of the modules whose code shapes the generated C (so edits invalidate the cache)."""
    from aphi_base import rotation

    h = hashlib.sha256()
    for mod in (dyn, rotation, adm_model, qk, state_layout, fm, cp, dob, rk4_jacobian):
        h.update(Path(mod.__file__).read_bytes())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()[:16]


def _robot_dict(robot: RobotParams) -> dict:
    d = asdict(robot)
    d.pop("source", None)
    return d


def _wrap_ca(a):
    return ca.atan2(ca.sin(a), ca.cos(a))


def model_function(defn: OcpDefinition, robot: RobotParams) -> ca.Function:
    """The controller's prediction model ``f(x, u, p) -> (x_dot, p_ddot, omega_dot, ...)``."""
    R_S = np.array(defn.R_S).reshape(3, 3)
    if defn.variant is Variant.ADMITTANCE:
        f = adm_model.prediction_model(robot, defn.admittance_mdk(), R_S, defn.attitude, _contact(defn))
    else:
        f = dyn.prediction_model(robot, defn.variant, R_S, defn.attitude, defn.friction_spec, _contact(defn))
    if defn.disturbance:  # p = [kappa, (mu), d]: the constant disturbance of the observer
        f = dob.disturbed_model(f, robot, defn.layout, R_S, defn.variant in (Variant.HYBRID, Variant.ADMITTANCE))
    return f


def output_function(defn: OcpDefinition, robot: RobotParams) -> ca.Function:
    """Residual outputs ``h(x, P) -> y`` (ny,) of the controller (Eqs. 3.8, 3.14, 3.22).

    'admittance': the tracking outputs (3.8) against the compliant reference p_d + dp (and its
    derivatives) of the predicted admittance states (:mod:`~aphi_control.core.admittance_model`)."""
    R_S = np.array(defn.R_S).reshape(3, 3)
    L = defn.layout
    f = model_function(defn, robot)
    x = ca.SX.sym("x", defn.nx)
    P = ca.SX.sym("P", defn.n_params)
    kappa = P[KAPPA]
    contact = _contact(defn)  # issue 13: the model's kappa is sigma(p); the outputs add the predicted impact
    f_imp = (None if contact is None or not L.has_force or contact.impact_z_nspm == 0.0
             else contact.impact_force_ca(x[dyn.P], x[dyn.V]))
    u0 = ca.SX.zeros(dyn.NU)  # accelerations do not depend on u
    model_p = model_parameters(defn, P)
    outs = f(x, u0, model_p)
    p_ddot, omega_dot = outs[1], outs[2]
    if L.quaternion:  # the rotation error to q_r(eta_r): no wrap (quaternion module doc)
        e_eta = qk.quat_error_ca(x[L.ATT], qk.euler_to_quat_ca(P[ETA_R]))
    else:
        e_eta = _wrap_ca(x[dyn.ETA] - P[ETA_R])
    e_omega = x[L.OMEGA] - P[OMEGA_R]
    e_omega_dot = omega_dot - P[OMEGA_DOT_R]
    if defn.controller == "admittance":
        dp, dv, da = x[L.DP], x[L.DV], outs[3]
        y = ca.vertcat(x[dyn.P] - P[P_R] - dp, x[dyn.V] - P[V_R] - dv, p_ddot - P[A_R] - da,
                       e_eta, e_omega, e_omega_dot)
        if f_imp is not None:  # issue 13's impact model: a row of its own (cp.extra_outputs)
            y = ca.vertcat(y, f_imp[1])
    elif defn.controller == "cascaded":
        y = ca.vertcat(x[dyn.P] - P[P_R], x[dyn.V] - P[V_R], p_ddot - P[A_R], e_eta, e_omega, e_omega_dot)
    elif defn.controller == "impedance":
        M = ca.diag(ca.DM(defn.impedance_mass))
        D = ca.diag(ca.DM(defn.impedance_damping))
        K = ca.diag(ca.DM(defn.impedance_stiffness))
        e_z = (ca.mtimes(M, P[A_R] - p_ddot) + ca.mtimes(D, P[V_R] - x[dyn.V]) + ca.mtimes(K, P[P_R] - x[dyn.P])
               + ca.mtimes(ca.DM(R_S), x[L.FC]))
        y = ca.vertcat(e_z, e_eta, e_omega, e_omega_dot)
        if f_imp is not None:  # issue 13: the impact in a row of its own (e_z would welcome it, see cp)
            y = ca.vertcat(y, f_imp[1])
    else:  # hybrid
        ey = ca.DM([0.0, 1.0, 0.0])
        RS = ca.DM(R_S)
        P_n = ca.mtimes([RS, ca.mtimes(ey, ey.T), RS.T])
        S = ca.DM.eye(3) - kappa * P_n  # on positions, F_W
        S_bar = kappa * ca.mtimes(ey, ey.T)  # on forces, F_S (R_S^T kappa P_n R_S)
        y = ca.vertcat(
            ca.mtimes(S, x[dyn.P] - P[P_R]),
            ca.mtimes(S, x[dyn.V] - P[V_R]),
            ca.mtimes(S, p_ddot - P[A_R]),
            e_eta,
            e_omega,
            e_omega_dot,
            ca.mtimes(S_bar, x[L.FC] - P[F_R]) if f_imp is None else ca.mtimes(S_bar, x[L.FC] - P[F_R]) + f_imp,
        )
    return ca.Function("h", [x, P], [y], ["x", "P"], ["y"])


def build_linearisation(defn: OcpDefinition, robot: RobotParams) -> ca.Function:
    """``lin(X, U, P, W) -> (At, Bt, phi, Q, q, cost)``, the whole RTI linearisation.

    Inputs (CasADi column-major; numpy C-order (N+1, nx) arrays map onto them directly):
    X (nx, N+1), U (nu, N), P (NP, N+1), W (ny, N+1) diagonal weights.
    Outputs: At (nx, nx N) = [A_0' ... A_{N-1}'], Bt (nu, nx N) = [B_0' ...], phi (nx, N) the
    RK4 successors, Q (nx, nx (N+1)) = [J_k' W_k J_k], q (nx, N+1) = J_k' W_k h_k, cost (1, 1).
    """
    f = model_function(defn, robot)
    phi = dyn.rk4_step(f, defn.T_st, defn.rk4_substeps)
    h = output_function(defn, robot)
    nx, nu, ny, N = defn.nx, dyn.NU, defn.ny, defn.N

    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    P = ca.SX.sym("P", defn.n_params)
    w = ca.SX.sym("w", ny)
    model_p = model_parameters(defn, P)
    chain = defn.is_extension  # the extensions' models only (the thesis code byte for byte)
    if chain:
        x_next, A, B = rk4_jacobian.step_and_jacobians(f, x, u, model_p, defn.T_st, defn.rk4_substeps)
    else:
        x_next = phi(x, u, model_p)
        A = ca.jacobian(x_next, x)
        B = ca.jacobian(x_next, u)
    y = h(x, P)
    J = ca.jacobian(y, x)
    WJ = J * ca.repmat(w, 1, nx)  # diag(w) J
    Q = ca.mtimes(J.T, WJ)
    q = ca.mtimes(WJ.T, y)
    c = ca.dot(w * y, y)
    stage = ca.Function("stage", [x, u, P, w], [A.T, B.T, x_next, Q, q, c], {"cse": True} if chain else {})
    terminal = ca.Function("terminal", [x, P, w], [Q, q, c])

    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", nu, N)
    PP = ca.MX.sym("P", defn.n_params, N + 1)
    WW = ca.MX.sym("W", ny, N + 1)
    smap = stage.map(N, "serial")
    At, Bt, Phi, Qs, qs, cs = smap(X[:, :N], U, PP[:, :N], WW[:, :N])
    QN, qN, cN = terminal(X[:, N], PP[:, N], WW[:, N])
    return ca.Function(
        "aphi_lin",
        [X, U, PP, WW],
        # densify: a buffered call writes only the structural nonzeros of each output
        [ca.densify(v) for v in (At, Bt, Phi, ca.horzcat(Qs, QN), ca.horzcat(qs, qN), ca.sum2(cs) + cN)],
        ["X", "U", "P", "W"],
        ["At", "Bt", "phi", "Q", "q", "cost"],
    )


class LinCEntry(NamedTuple):
    """The generated ``aphi_lin`` as a C caller sees it (:meth:`CompiledOcp.c_entry`).

    Call ``aphi_lin(arg, res, iw, w, 0)`` (CasADi's generated-code convention, casadi_int =
    long long); ``arg``/``res`` hold the addresses of X, U, P, W and A, B, phi, Q, q, cost.
    """

    address: int
    """Address of ``aphi_lin``."""
    arg: ctypes.Array
    """(sz_arg,) input pointers."""
    res: ctypes.Array
    """(sz_res,) output pointers."""
    iw: ctypes.Array
    """(max(sz_iw, 1),) integer work (long long)."""
    w: ctypes.Array
    """(max(sz_w, 1),) float work."""
    library: ctypes.CDLL
    """The loaded library (kept alive)."""


class CompiledOcp:
    """The linearisation compiled to C and loaded, with preallocated buffers.

    ``evaluate()`` reads ``X, U, P, W`` (numpy, row-major (N+1, nx) etc.) and fills ``A, B,
    phi, Q, q`` as row-major (N, nx, nx) ... arrays; no allocation per call.  ``library_path``
    is the compiled library (None if ``compile_code`` is False).
    """

    def __init__(self, defn: OcpDefinition, robot: RobotParams, *, compile_code: bool = True) -> None:
        self.defn = defn
        nx, nu, ny, N = defn.nx, dyn.NU, defn.ny, defn.N
        self.library_path: Path | None = None
        if compile_code:
            self.library_path = self._load(defn, robot)
            self.function = ca.external("aphi_lin", str(self.library_path))
        else:
            self.function = build_linearisation(defn, robot)
        self.compiled = compile_code
        # Inputs (C-order views == CasADi column-major layouts).
        self.X = np.zeros((N + 1, nx))
        self.U = np.zeros((N, nu))
        self.P = np.zeros((N + 1, defn.n_params))
        self.W = np.zeros((N + 1, ny))
        # Outputs.
        self.A = np.zeros((N, nx, nx))
        self.B = np.zeros((N, nx, nu))
        self.phi = np.zeros((N, nx))
        self.Q = np.zeros((N + 1, nx, nx))
        self.q = np.zeros((N + 1, nx))
        self.cost = np.zeros(1)
        self._buf, self._eval = self.function.buffer()
        self._bind()

    def bind_outputs(self, *, A=None, B=None, Q=None, q=None) -> None:
        """Write the linearisation straight into caller-owned arrays (e.g. the QP solver's)."""
        for name, arr in (("A", A), ("B", B), ("Q", Q), ("q", q)):
            if arr is None:
                continue
            ref = getattr(self, name)
            if arr.shape != ref.shape or arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ValueError(f"bind_outputs: {name} must be C-contiguous float64 of shape {ref.shape}, "
                                 f"got {arr.dtype} {arr.shape}")
            setattr(self, name, arr)
        self._bind()

    def _bind(self) -> None:
        for i, arr in enumerate((self.X, self.U, self.P, self.W)):
            self._buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate((self.A, self.B, self.phi, self.Q, self.q, self.cost)):
            self._buf.set_res(i, memoryview(arr))

    def evaluate(self) -> None:
        """Fill A, B, phi, Q, q, cost from X, U, P, W."""
        self._eval()

    def c_entry(self) -> LinCEntry:
        """The compiled ``aphi_lin`` with work arrays, bound to the current X, U, P, W and A, B,
        phi, Q, q, cost (call again after :meth:`bind_outputs`).  Raises SolverBuildError if
        the code is not compiled or its integer size is not 8 bytes."""
        if self.library_path is None:
            raise SolverBuildError("CompiledOcp.c_entry: the linearisation is not compiled (compile_code=False)")
        lib = ctypes.CDLL(str(self.library_path))
        int_size = getattr(lib, f"aphi_ocp_{self.defn.controller}_casadi_int_size")
        int_size.restype = ctypes.c_int
        if int_size() != ctypes.sizeof(ctypes.c_longlong):
            raise SolverBuildError(f"{self.library_path}: casadi_int is {int_size()} bytes, expected 8")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        lib.aphi_lin_work(*map(ctypes.byref, sizes))
        n_arg, n_res, n_iw, n_w = (int(s.value) for s in sizes)
        inputs = (self.X, self.U, self.P, self.W)
        outputs = (self.A, self.B, self.phi, self.Q, self.q, self.cost)
        arg = (ctypes.c_void_p * max(n_arg, len(inputs)))(*(a.ctypes.data for a in inputs))
        res = (ctypes.c_void_p * max(n_res, len(outputs)))(*(a.ctypes.data for a in outputs))
        iw = (ctypes.c_longlong * max(n_iw, 1))()
        w = (ctypes.c_double * max(n_w, 1))()
        return LinCEntry(ctypes.cast(lib.aphi_lin, ctypes.c_void_p).value, arg, res, iw, w, lib)

    @staticmethod
    def _load(defn: OcpDefinition, robot: RobotParams) -> Path:
        """Path of the compiled linearisation (generated and compiled unless cached)."""
        key = defn.key()
        tag = f"aphi_ocp_{defn.controller}"
        marker = cache_dir() / f"{tag}-def-{key}.path"
        if marker.is_file():
            path = Path(marker.read_text().strip())
            if path.is_file():
                return path
        fun = build_linearisation(defn, robot)
        gen = ca.CodeGenerator(f"{tag}.c", {"with_header": False, "casadi_real": "double"})
        gen.add(fun)
        source = gen.dump()
        path = compile_shared_library({f"{tag}.c": source}, tag=tag, extra_hash=key,
                                      cflags=("-O3", "-march=native", "-fPIC", "-shared"))
        tmp = marker.with_suffix(f".tmp{np.random.randint(1 << 30)}")
        tmp.write_text(str(path))
        tmp.replace(marker)
        return path
