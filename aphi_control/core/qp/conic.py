"""The baseline QP path: ``casadi.conic('hpipm')`` on the same :class:`OcpQp`.

Slower than :mod:`hpipm_direct` (the plugin re-creates every HPIPM structure per call, boxes
every variable with +-``inf_value`` and runs casadi's generic BLASFEO) but independent of our C
code, hence the reference the direct path is tested against.  FINDINGS pitfalls followed: N,
nx, nu, ng are given explicitly per stage; x0 is eliminated (nx[0] = 0); ``error_on_fail``
is False; every output is requested and x0/lam_x0/lam_a0 are passed; no ``Function.buffer()``.

Variables ``z = [u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N]``; constraint rows per stage k
``[gap_k (nx), lincon_k (ng)]`` with ``gap_k = A_k x_k + B_k u_k - x_{k+1} = -b_k``
(``-(A_0 x0 + b_0)`` at k = 0) and ``lincon_k = C_k x_k + D_k u_k`` (C_0 x0 moved into the
bounds).  The sparsity is built once in the constructor; each solve scatters the blocks into
preallocated dense buffers and gathers the nonzeros.
"""
from __future__ import annotations

import time

import casadi as ca
import numpy as np

from aphi_base.errors import ConfigError
from aphi_control.core.qp.ocp_qp import OcpQp, QpSolution, QpSolver, QpStatus, check_options

class CasadiConicSolver(QpSolver):
    """``casadi.conic('hpipm')`` with the :class:`QpSolver` interface.

    Extra option ``inf_value`` (default 1e6, not the plugin's 1e8: docs/SOLVER.md): the box
    casadi's plugin puts on unbounded variables.
    """

    name = "hpipm_conic"
    OPTIONS = QpSolver.OPTIONS + ("inf_value", "soft")

    def __init__(self, N: int, nx: int, nu: int, idxbx, ng: int = 0, **options) -> None:
        check_options(type(self), options)
        if options.pop("soft", False):  # casadi's conic interface has no slack variables
            raise ConfigError(f"{type(self).__name__} options", "soft", True,
                              "False: soft constraints (nmpc.interaction_constraints) need nmpc.qp_solver = direct")
        inf_value = float(options.pop("inf_value", 1e6))
        super().__init__(N, nx, nu, idxbx, ng, **options)
        N, nx, nu, ng = self.N, self.nx, self.nu, self.ng
        self._lay_out_variables()
        h_pat, a_pat = self._sparsity_patterns()
        # nonzeros in casadi's column-major order
        self._h_idx = _ccs_order(h_pat)
        self._a_idx = _ccs_order(a_pat)
        h_sp = ca.Sparsity.triplet(self.nz, self.nz, *map(list, self._h_idx))
        a_sp = ca.Sparsity.triplet(self.nc, self.nz, *map(list, self._a_idx))
        self._h_sp, self._a_sp = h_sp, a_sp
        self._H = np.zeros((self.nz, self.nz))
        self._Acon = np.zeros((self.nc, self.nz))
        for k in range(N):
            xn = self._slice_x(k + 1)
            self._Acon[self._rg[k]:self._rg[k] + nx, xn] = -np.eye(nx)
        self._g = np.zeros(self.nz)
        self._lbz = np.full(self.nz, -np.inf)
        self._ubz = np.full(self.nz, np.inf)
        self._lba = np.zeros(self.nc)
        self._uba = np.zeros(self.nc)
        self._z0 = np.zeros(self.nz)
        self._lam_z0 = np.zeros(self.nz)
        self._lam_a0 = np.zeros(self.nc)
        self._solver = ca.conic("aphi_qp", "hpipm", {"h": h_sp, "a": a_sp}, self._conic_options(inf_value))
        self._x = np.zeros((N + 1, nx))
        self._u = np.zeros((N, nu))
        self._pi = np.zeros((N, nx))

    def _lay_out_variables(self) -> None:
        """Offsets of u_k and x_k in z (``_ou``, ``_ox``; x0 is eliminated), the first gap and
        lincon rows of each stage (``_rg``, ``_rc``), and the sizes ``nz``, ``nc``."""
        N, nx, nu, ng = self.N, self.nx, self.nu, self.ng
        self._ou = np.zeros(N, dtype=int)
        self._ox = np.zeros(N + 1, dtype=int)  # _ox[0] unused (x0 eliminated)
        off = 0
        for k in range(N + 1):
            if k > 0:
                self._ox[k] = off
                off += nx
            if k < N:
                self._ou[k] = off
                off += nu
        self.nz = off
        self._rg = np.arange(N) * (nx + ng)   # first gap row of stage k
        self._rc = self._rg + nx              # first lincon row of stage k
        self.nc = N * (nx + ng)

    def _sparsity_patterns(self) -> tuple[np.ndarray, np.ndarray]:
        """The nonzero patterns of the Hessian (nz, nz) and of the constraint matrix (nc, nz): the
        blocks :meth:`_assemble` fills, plus the constant -I of x_{k+1} in each gap row."""
        N, nx, ng = self.N, self.nx, self.ng
        h_pat = np.zeros((self.nz, self.nz), dtype=bool)
        a_pat = np.zeros((self.nc, self.nz), dtype=bool)
        for k in range(N + 1):
            u = self._slice_u(k)
            x = self._slice_x(k)
            if u is not None:
                h_pat[u, u] = True
            if x is not None:
                h_pat[x, x] = True
            if u is not None and x is not None:
                h_pat[u, x] = True
                h_pat[x, u] = True
        for k in range(N):
            g = slice(self._rg[k], self._rg[k] + nx)
            c = slice(self._rc[k], self._rc[k] + ng)
            u, x, xn = self._slice_u(k), self._slice_x(k), self._slice_x(k + 1)
            a_pat[g, u] = True
            a_pat[c, u] = True
            if x is not None:
                a_pat[g, x] = True
                a_pat[c, x] = True
            a_pat[g, xn] = np.eye(nx, dtype=bool)
        return h_pat, a_pat

    def _conic_options(self, inf_value: float) -> dict:
        """The options of ``casadi.conic('hpipm')``: stage sizes (nx[0] = 0), no error on failure,
        and HPIPM's mode, iterations, tolerances and warm start from the :class:`QpSolver` options."""
        N, nx, nu, ng = self.N, self.nx, self.nu, self.ng
        hpipm_opts = {
            "mode": self.mode,
            "iter_max": self.max_iter,
            "stat_max": self.max_iter,
            "res_g_max": self.tol,  # the plugin's names of tol_stat, tol_eq, tol_ineq, tol_comp
            "res_b_max": self.tol,
            "res_d_max": self.tol,
            "res_m_max": self.tol,
            "warm_start": int(self.warm_start),
            "comp_dual_sol_eq": 1,  # pi is not computed in speed_abs mode otherwise
        }
        return {
            "N": N,
            "nx": [0] + [nx] * N,
            "nu": [nu] * N + [0],
            "ng": [ng] * N + [0],
            "inf": inf_value,
            "error_on_fail": False,
            "hpipm": hpipm_opts,
        }

    @property
    def blas(self) -> str:
        return "generic"

    def _slice_u(self, k: int) -> slice | None:
        return slice(self._ou[k], self._ou[k] + self.nu) if k < self.N else None

    def _slice_x(self, k: int) -> slice | None:
        return slice(self._ox[k], self._ox[k] + self.nx) if k > 0 else None

    def _assemble(self, qp: OcpQp) -> None:
        N, nx, nu, ng = self.N, self.nx, self.nu, self.ng
        H, Acon, g = self._H, self._Acon, self._g
        x0 = qp.x0
        for k in range(N + 1):
            u, x = self._slice_u(k), self._slice_x(k)
            if u is not None:
                H[u, u] = qp.R[k]
                g[u] = qp.r[k] + (qp.S[k] @ x0 if k == 0 else 0.0)
                self._lbz[u] = qp.lbu[k]
                self._ubz[u] = qp.ubu[k]
            if x is not None:
                H[x, x] = qp.Q[k]
                g[x] = qp.q[k]
                ix = self._ox[k] + self.idxbx
                self._lbz[ix] = qp.lbx[k - 1]
                self._ubz[ix] = qp.ubx[k - 1]
                if u is not None:
                    H[u, x] = qp.S[k]
                    H[x, u] = qp.S[k].T
        for k in range(N):
            u, x = self._slice_u(k), self._slice_x(k)
            gr = slice(self._rg[k], self._rg[k] + nx)
            cr = slice(self._rc[k], self._rc[k] + ng)
            Acon[gr, u] = qp.B[k]
            if x is not None:
                Acon[gr, x] = qp.A[k]
                Acon[cr, x] = qp.C[k]
                self._lba[cr] = qp.lg[k]
                self._uba[cr] = qp.ug[k]
                self._lba[gr] = -qp.b[k]
            else:
                cx = qp.C[0] @ x0
                self._lba[cr] = qp.lg[0] - cx
                self._uba[cr] = qp.ug[0] - cx
                self._lba[gr] = -(qp.A[0] @ x0 + qp.b[0])
            Acon[cr, u] = qp.D[k]
            self._uba[gr] = self._lba[gr]

    def solve(self, qp: OcpQp | None = None) -> QpSolution:
        qp = self.qp if qp is None else qp
        self._check(qp)
        t0 = time.perf_counter()
        if not _bounds_ordered(qp):
            return self._failed(qp, int(QpStatus.BAD_BOUNDS), t0)
        self._assemble(qp)
        h = ca.DM(self._h_sp, self._H[self._h_idx])
        a = ca.DM(self._a_sp, self._Acon[self._a_idx])
        try:
            out = self._solver(h=h, g=self._g, a=a, lba=self._lba, uba=self._uba,
                               lbx=self._lbz, ubx=self._ubz, x0=self._z0,
                               lam_x0=self._lam_z0, lam_a0=self._lam_a0)
        except RuntimeError:  # casadi's input checks (e.g. NaN in an argument)
            return self._failed(qp, int(QpStatus.FAILED), t0)
        stats = self._solver.stats()
        z = np.asarray(out["x"]).ravel()
        lam_a = np.asarray(out["lam_a"]).ravel()
        t = time.perf_counter() - t0
        status = _status(stats, z)
        N, nx, nu = self.N, self.nx, self.nu
        self._x[0] = qp.x0
        for k in range(N):
            self._u[k] = z[self._ou[k]:self._ou[k] + nu]
            self._x[k + 1] = z[self._ox[k + 1]:self._ox[k + 1] + nx]
            # casadi's lam_a of the row A x_k + B u_k - x_{k+1} equals HPIPM's pi_k
            self._pi[k] = lam_a[self._rg[k]:self._rg[k] + nx]
        if self.warm_start and status == 0:
            self._z0[:] = z
            self._lam_z0[:] = np.asarray(out["lam_x"]).ravel()
            self._lam_a0[:] = lam_a
        iters = int(stats.get("iter_count", 0) or 0)
        return QpSolution(self._x, self._u, self._pi, int(status), iters, t)

    def _failed(self, qp: OcpQp, status: int, t0: float) -> QpSolution:
        self._x[0] = qp.x0
        self._x[1:] = np.nan
        self._u[:] = np.nan
        self._pi[:] = np.nan
        self._z0[:] = 0.0
        self._lam_z0[:] = 0.0
        self._lam_a0[:] = 0.0
        return QpSolution(self._x, self._u, self._pi, status, 0, time.perf_counter() - t0)


def _bounds_ordered(qp: OcpQp) -> bool:
    return not (np.any(qp.lbu > qp.ubu) or np.any(qp.lbx > qp.ubx) or np.any(qp.lg > qp.ug))


def _ccs_order(pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the True entries of ``pattern`` sorted column-major."""
    cols, rows = np.nonzero(pattern.T)
    return rows, cols


def _status(stats: dict, z: np.ndarray) -> int:
    """HPIPM's status as reported by the plugin (``return_status`` is HPIPM's int)."""
    ret = stats.get("return_status")
    if isinstance(ret, (int, np.integer)) and 0 <= ret <= 4:
        status = int(ret)
    else:
        status = 0 if stats.get("success", False) else int(QpStatus.FAILED)
    if status == 0 and not np.all(np.isfinite(z)):
        status = int(QpStatus.NAN)
    return status
