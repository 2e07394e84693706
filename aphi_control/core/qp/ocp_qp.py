"""The structured OCP QP of one RTI step, its solution, and the solver interface.

The QP is in delta form over stages k = 0..N::

    min  sum_{k<N} [ 1/2 x_k'Q_k x_k + u_k'S_k x_k + 1/2 u_k'R_k u_k + q_k'x_k + r_k'u_k ]
         + 1/2 x_N'Q_N x_N + q_N'x_N
    s.t. x_0 = x0                                   (given, eliminated by the solvers)
         x_{k+1} = A_k x_k + B_k u_k + b_k          k = 0..N-1    multiplier pi_k
         lbu_k <= u_k <= ubu_k                       k = 0..N-1    (every input boxed)
         lbx_k <= x_k[idxbx] <= ubx_k                k = 1..N      (same idxbx every stage)
         lg_k <= C_k x_k + D_k u_k <= ug_k           k = 0..N-1    (ng rows, ng may be 0)

Q_k and R_k must be symmetric (only one triangle is read).  A bound of -inf/+inf is switched
off.  The caller allocates one :class:`OcpQp` (``QpSolver.qp``) and overwrites its arrays IN
PLACE every control step; replacing an array by a new object also works (the direct solver
then re-validates and re-binds it, which costs a few microseconds).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from aphi_base.errors import ConfigError

MODES = ("speed_abs", "speed", "balance", "robust")
"""HPIPM modes (``enum hpipm_mode`` order): fastest first, most robust last."""

KINDS = ("direct", "conic")
"""Solver kinds accepted by :func:`~aphi_control.core.qp.factory.make_qp_solver`."""


class QpStatus(enum.IntEnum):
    """Values of :attr:`QpSolution.status` (0..4 are HPIPM's ``enum hpipm_status``)."""

    SOLVED = 0
    """Converged to the tolerance."""
    MAX_ITER = 1
    """Iteration limit reached; the iterate is returned but may be inaccurate."""
    MIN_STEP = 2
    """Step length fell below its minimum (typically an infeasible QP)."""
    NAN = 3
    """NaN/inf in the data or the solution."""
    INCONSISTENT_EQ = 4
    """Inconsistent equality constraints."""
    FAILED = 9
    """Any other failure reported by the backend."""
    BAD_BOUNDS = 10
    """Some lower bound exceeds its upper bound; the IPM was not run (solution is NaN)."""


@dataclass(eq=False)
class OcpQp:
    """Structured OCP QP data in delta form (see the module docstring for the problem).

    Shapes: A (N,nx,nx) B (N,nx,nu) b (N,nx) Q (N+1,nx,nx) S (N,nu,nx) R (N,nu,nu)
    q (N+1,nx) r (N,nu) x0 (nx,) lbu/ubu (N,nu) idxbx (nbx,) int lbx/ubx (N,nbx) [row k-1 is
    stage k] C (N,ng,nx) D (N,ng,nu) lg/ug (N,ng).  float64, C-contiguous, row-major.
    """

    A: np.ndarray
    B: np.ndarray
    b: np.ndarray
    Q: np.ndarray
    S: np.ndarray
    R: np.ndarray
    q: np.ndarray
    r: np.ndarray
    x0: np.ndarray
    lbu: np.ndarray
    ubu: np.ndarray
    idxbx: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    C: np.ndarray
    D: np.ndarray
    lg: np.ndarray
    ug: np.ndarray

    FLOAT_FIELDS: ClassVar[tuple[str, ...]] = (
        "A", "B", "b", "Q", "S", "R", "q", "r", "x0",
        "lbu", "ubu", "lbx", "ubx", "C", "D", "lg", "ug",
    )

    @classmethod
    def zeros(cls, N: int, nx: int, nu: int, idxbx, ng: int = 0) -> "OcpQp":
        """Preallocated QP: matrices and vectors zero, every bound -inf/+inf."""
        N, nx, nu, ng = _dims(N, nx, nu, ng)
        idx = _idxbx(idxbx, nx)
        nbx = idx.size
        z = np.zeros
        return cls(
            A=z((N, nx, nx)), B=z((N, nx, nu)), b=z((N, nx)),
            Q=z((N + 1, nx, nx)), S=z((N, nu, nx)), R=z((N, nu, nu)),
            q=z((N + 1, nx)), r=z((N, nu)), x0=z(nx),
            lbu=np.full((N, nu), -np.inf), ubu=np.full((N, nu), np.inf),
            idxbx=idx,
            lbx=np.full((N, nbx), -np.inf), ubx=np.full((N, nbx), np.inf),
            C=z((N, ng, nx)), D=z((N, ng, nu)),
            lg=np.full((N, ng), -np.inf), ug=np.full((N, ng), np.inf),
        )

    @property
    def dims(self) -> tuple[int, int, int, int, int]:
        """(N, nx, nu, nbx, ng) read from the array shapes."""
        N, nx, nu = self.B.shape
        return N, nx, nu, int(self.idxbx.size), int(self.C.shape[1])

    def expected_shapes(self, N: int, nx: int, nu: int, nbx: int, ng: int) -> dict:
        """{field: shape} for the given dimensions."""
        return {
            "A": (N, nx, nx), "B": (N, nx, nu), "b": (N, nx), "Q": (N + 1, nx, nx),
            "S": (N, nu, nx), "R": (N, nu, nu), "q": (N + 1, nx), "r": (N, nu), "x0": (nx,),
            "lbu": (N, nu), "ubu": (N, nu), "lbx": (N, nbx), "ubx": (N, nbx),
            "C": (N, ng, nx), "D": (N, ng, nu), "lg": (N, ng), "ug": (N, ng),
        }

    def check(self, N: int, nx: int, nu: int, idxbx, ng: int) -> None:
        """Raise ValueError naming the first array whose shape, dtype or layout is wrong."""
        idx = np.asarray(idxbx)
        for name, shape in self.expected_shapes(N, nx, nu, idx.size, ng).items():
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray):
                raise ValueError(f"OcpQp.{name}: expected a numpy array, got {type(arr).__name__}")
            if arr.shape != shape:
                raise ValueError(f"OcpQp.{name}: shape {arr.shape}, expected {shape}")
            if arr.dtype != np.float64:
                raise ValueError(f"OcpQp.{name}: dtype {arr.dtype}, expected float64")
            if not arr.flags.c_contiguous:
                raise ValueError(f"OcpQp.{name}: not C-contiguous")
        mine = np.asarray(self.idxbx)
        if mine.shape != idx.shape or not np.array_equal(mine, idx):
            raise ValueError(f"OcpQp.idxbx: {mine.tolist()}, expected {idx.tolist()} "
                             "(the solver's state-bound indices are fixed at construction)")

    def copy(self) -> "OcpQp":
        """A deep copy."""
        return OcpQp(**{f.name: getattr(self, f.name).copy() for f in fields(self)})


SOFT_FIELDS = ("Zl", "Zu", "zl", "zu")
"""The slack penalties of soft general constraints (:class:`SoftPenalties`)."""
SLACK_FIELDS = ("sl", "su")
"""The slacks of the lower and upper sides of soft general constraints (solver output)."""


@dataclass(eq=False)
class SoftPenalties:
    """Penalties of the slacks s_l, s_u >= 0 of soft general constraints (direct solver, ``soft=True``):

        lg_k - s_l <= C_k x_k + D_k u_k <= ug_k + s_u,   cost + sum zl s_l + 1/2 Zl s_l^2 (same for u)

    Zl, Zu (quadratic), zl, zu (linear: the exact penalty), each (N, ng) float64, C-contiguous."""

    Zl: np.ndarray
    Zu: np.ndarray
    zl: np.ndarray
    zu: np.ndarray

    @classmethod
    def zeros(cls, N: int, ng: int) -> "SoftPenalties":
        return cls(*(np.zeros((N, ng)) for _ in SOFT_FIELDS))

    def check(self, N: int, ng: int) -> None:
        """ValueError naming the first array of the wrong shape, dtype or layout."""
        for name in SOFT_FIELDS:
            arr = getattr(self, name)
            if (not isinstance(arr, np.ndarray) or arr.shape != (N, ng) or arr.dtype != np.float64
                    or not arr.flags.c_contiguous):
                raise ValueError(f"SoftPenalties.{name}: expected C-contiguous float64 of shape {(N, ng)}")


@dataclass(eq=False)
class QpSolution:
    """Result of one :meth:`QpSolver.solve`.

    The arrays belong to the solver and are OVERWRITTEN by its next ``solve()``: call
    :meth:`copy` to keep them.  On a failed solve (``status != 0``) read them only for
    diagnosis (BAD_BOUNDS fills them with NaN).
    """

    x: np.ndarray
    """(N+1, nx) states; ``x[0] == x0``."""
    u: np.ndarray
    """(N, nu) inputs."""
    pi: np.ndarray
    """(N, nx) multipliers of the dynamics ``x_{k+1} = A_k x_k + B_k u_k + b_k``, HPIPM's
    sign: the stationarity in x_{k+1} reads ``... + A_{k+1}' pi_{k+1} - pi_k = 0``."""
    status: int
    """0 solved, else a :class:`QpStatus` value."""
    iterations: int
    """IPM iterations."""
    t_solve_s: float
    """Wall time of the solve call (s), measured around the backend call."""

    @property
    def ok(self) -> bool:
        """True if the QP was solved to tolerance."""
        return self.status == 0

    @property
    def status_name(self) -> str:
        """Name of the status (``"SOLVED"``, ``"MAX_ITER"``, ...)."""
        try:
            return QpStatus(self.status).name
        except ValueError:
            return f"UNKNOWN({self.status})"

    def copy(self) -> "QpSolution":
        """A copy that owns its arrays."""
        return QpSolution(self.x.copy(), self.u.copy(), self.pi.copy(), self.status,
                          self.iterations, self.t_solve_s)


class QpSolver:
    """Interface of the structured QP solvers (:func:`~aphi_control.core.qp.factory.make_qp_solver` builds one).

    Construction allocates everything; :attr:`qp` is a preallocated :class:`OcpQp` the
    caller fills in place every step; :meth:`solve` never raises on numerical failure (NaN
    data, infeasible bounds, iteration limit: ``status != 0``) and raises ValueError only on
    misuse (wrong shapes, dtype or layout, naming the array).

    Options: ``mode`` one of :data:`MODES` (default ``"speed_abs"``), ``max_iter`` (50),
    ``tol`` (1e-8; HPIPM's stationarity/equality/inequality/complementarity tolerances; in
    ``speed_abs`` mode HPIPM checks only complementarity), ``warm_start`` (False: HPIPM
    initialises from the previous solution's primal iterate if True).
    """

    name: ClassVar[str] = "base"
    OPTIONS: ClassVar[tuple[str, ...]] = ("mode", "max_iter", "tol", "warm_start")

    def __init__(self, N: int, nx: int, nu: int, idxbx, ng: int = 0, *,
                 mode: str = "speed_abs", max_iter: int = 50, tol: float = 1e-8,
                 warm_start: bool = False) -> None:
        self.N, self.nx, self.nu, self.ng = _dims(N, nx, nu, ng)
        self.idxbx = _idxbx(idxbx, self.nx)
        self.nbx = int(self.idxbx.size)
        src = f"{type(self).__name__} options"
        if mode not in MODES:
            raise ConfigError(src, "mode", mode, f"one of {', '.join(MODES)}")
        if (isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer))
                or max_iter < 1):
            raise ConfigError(src, "max_iter", max_iter, "an integer >= 1")
        if not isinstance(tol, (int, float)) or not np.isfinite(tol) or tol <= 0:
            raise ConfigError(src, "tol", tol, "a finite number > 0")
        if not isinstance(warm_start, bool):
            raise ConfigError(src, "warm_start", warm_start, "a bool")
        self.mode = mode
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.warm_start = warm_start
        self.qp = OcpQp.zeros(self.N, self.nx, self.nu, self.idxbx, self.ng)

    @property
    def blas(self) -> str:
        """BLASFEO build used: ``"avx2"`` or ``"generic"``."""
        raise NotImplementedError

    def solve(self, qp: OcpQp | None = None) -> QpSolution:
        """Solve ``qp`` (default :attr:`qp`)."""
        raise NotImplementedError

    def _check(self, qp: OcpQp) -> None:
        if not isinstance(qp, OcpQp):
            raise ValueError(f"expected an OcpQp, got {type(qp).__name__}")
        qp.check(self.N, self.nx, self.nu, self.idxbx, self.ng)


def check_options(cls: type, options: dict) -> None:
    """Raise ConfigError if ``options`` holds a key ``cls`` does not know."""
    for key in options:
        if key not in cls.OPTIONS:
            raise ConfigError(f"{cls.__name__} options", key, options[key],
                              f"one of {', '.join(cls.OPTIONS)}")


def _dims(N, nx, nu, ng) -> tuple[int, int, int, int]:
    for key, val, low in (("N", N, 1), ("nx", nx, 1), ("nu", nu, 1), ("ng", ng, 0)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < low:
            raise ConfigError("QP dimensions", key, val, f"an integer >= {low}")
    return int(N), int(nx), int(nu), int(ng)


def _idxbx(idxbx, nx: int) -> np.ndarray:
    idx = np.asarray(idxbx)
    if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
        raise ConfigError("QP dimensions", "idxbx", idxbx, "a 1-D sequence of integers")
    idx = idx.astype(np.int32)
    if idx.size and (idx.min() < 0 or idx.max() >= nx or np.unique(idx).size != idx.size):
        raise ConfigError("QP dimensions", "idxbx", idxbx, f"distinct indices in 0..{nx - 1}")
    return idx
