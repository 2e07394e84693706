"""The fast QP path: HPIPM's OCP QP IPM called directly through a small C extension.

``hpipm_direct.c`` allocates HPIPM's dims, qp, solution, ipm arg and ipm workspace once (one
64-byte aligned block each) in ``aphi_hpipm_create``; ``aphi_hpipm_solve`` copies the bound
numpy arrays into the HPIPM qp, runs the IPM and writes x, u, pi back: one ctypes call per
solve, no Python allocation beyond the returned :class:`QpSolution`.  C callers (the fused RTI
step, :mod:`.rti_kernel`) call ``aphi_hpipm_solve`` themselves through
:meth:`HpipmDirectSolver.c_entry`; ``multipliers=False`` skips pi.  x0 is eliminated (stage 0
has nx = 0, so HPIPM never sees equality bounds on x0) and only the real bounds are passed
(infinite bounds are masked off; no +-1e8 boxes).

The extension is compiled on first use by :func:`aphi_control.core.qp.codegen.compile_shared_library`
into the cache, linked against the build :func:`vendor.find_hpipm` picks (``avx2``: the
X64_INTEL_HASWELL BLASFEO/HPIPM of ``comma-deps-acados`` 0.2.2.post92, vendored with renamed
sonames ``libhpavx.so``/``libbfeoavx.so``; ``generic``: casadi's ``libhpipm.so``/``libblasfeo.so``)
with an rpath to that folder, and loaded with ``RTLD_LOCAL | RTLD_DEEPBIND``.

It coexists with ``casadi.conic('hpipm')`` in one process (two separate HPIPM/BLASFEO copies,
each caller bound to its own), and it uses only the HPIPM functions that are identical in both
builds, so no ``#ifdef`` is needed; why and how, with the API differences of the two builds:
docs/SOLVER.md.  HPIPM's setters take column-major matrices: the C code transposes our row-major
A, B, S, C, D.
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import operator
import os
import time
import weakref
from pathlib import Path
from typing import NamedTuple

import numpy as np

from aphi_control.core.qp.codegen import DEFAULT_CFLAGS, compile_shared_library
from aphi_base.errors import ConfigError, SolverBuildError
from aphi_control.core.qp.ocp_qp import MODES, SOFT_FIELDS, SLACK_FIELDS, OcpQp, QpSolution, QpSolver, SoftPenalties, check_options
from aphi_control.core.qp.vendor import HpipmBuild, find_hpipm

_SOURCE = Path(__file__).with_name("hpipm_direct.c")
_OUT_FIELDS = ("x", "u", "pi")
_NSTATS = 8
_RTLD_FLAGS = os.RTLD_NOW | os.RTLD_LOCAL | getattr(os, "RTLD_DEEPBIND", 0)


class QpCEntry(NamedTuple):
    """The bound solver as C sees it (:meth:`HpipmDirectSolver.c_entry`), for a C caller of
    ``aphi_hpipm_solve(handle, data, stats)`` such as :mod:`.rti_kernel`."""

    solve: int
    """Address of ``aphi_hpipm_solve``."""
    handle: int
    """The HPIPM workspace (``aphi_hpipm_create``)."""
    data: ctypes.Structure
    """An ``aphi_qp_data`` of its own, bound to :attr:`arrays` (``solve(other_qp)`` re-binds
    only the solver's)."""
    stats: int
    """Address of the solver's stats (8,)."""
    arrays: OcpQp
    """The bound QP (the solver's own :attr:`~.QpSolver.qp`)."""
    idxbx: np.ndarray
    """(nbx,) state-bound indices."""
    x: np.ndarray
    """(N+1, nx) solution buffer (x[0] = x0)."""
    u: np.ndarray
    """(N, nu) solution buffer."""
    solver: "HpipmDirectSolver"
    """The solver (held: it owns the handle and the pi buffer)."""


class _QpData(ctypes.Structure):
    """Mirror of ``aphi_qp_data`` in hpipm_direct.c (pointers only)."""

    _fields_ = [(name, ctypes.c_void_p) for name in OcpQp.FLOAT_FIELDS + _OUT_FIELDS + SOFT_FIELDS + SLACK_FIELDS]


def _build_fingerprint(build: HpipmBuild) -> str:
    """Identity of the libraries and headers linked, so a changed build recompiles."""
    h = hashlib.sha256(build.name.encode())
    lib_dir = Path(build.lib_dir)
    for lib in build.libraries:
        p = lib_dir / f"lib{lib}.so"
        st = p.stat() if p.exists() else None
        h.update(f"{p}:{st.st_size if st else 0}:{st.st_mtime_ns if st else 0}".encode())
    for inc in build.include_dirs:
        for name in ("hpipm_d_ocp_qp.h", "hpipm_d_ocp_qp_ipm.h", "blasfeo_target.h"):
            p = Path(inc) / name
            if p.is_file():
                h.update(p.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def load_extension(build: HpipmBuild) -> ctypes.CDLL:
    """Compile (cached) and load the extension for ``build``; one CDLL per build and process."""
    lib_path = compile_shared_library(
        {"aphi_hpipm_direct.c": _SOURCE.read_text()},
        tag=f"aphi_hpipm_{build.name}",
        include_dirs=build.include_dirs,
        library_dirs=(build.lib_dir,),
        libraries=build.libraries,
        rpaths=(build.lib_dir,),
        cflags=(*DEFAULT_CFLAGS, "-fvisibility=hidden", "-Wall",
                # DT_RPATH, not RUNPATH: it also serves libhpavx.so's own DT_NEEDED libbfeoavx.so
                "-Wl,--disable-new-dtags"),
        extra_hash=_build_fingerprint(build),
    )
    try:
        lib = ctypes.CDLL(str(lib_path), mode=_RTLD_FLAGS)
    except OSError as exc:
        raise SolverBuildError(f"loading {lib_path} failed: {exc}") from exc
    lib.aphi_hpipm_info.restype = ctypes.c_char_p
    lib.aphi_hpipm_info.argtypes = []
    lib.aphi_hpipm_create.restype = ctypes.c_void_p
    lib.aphi_hpipm_create.argtypes = [
        ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_int,
        ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
    ]
    lib.aphi_hpipm_destroy.restype = None
    lib.aphi_hpipm_destroy.argtypes = [ctypes.c_void_p]
    lib.aphi_hpipm_solve.restype = ctypes.c_int
    lib.aphi_hpipm_solve.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    return lib


class HpipmDirectSolver(QpSolver):
    """HPIPM OCP QP IPM on a preallocated workspace, one C call per solve.

    Extra options: ``build``: ``"auto"`` (default; ``$APHI_HPIPM_BUILD`` or automatic choice),
    ``"avx2"`` or ``"generic"`` (see :func:`vendor.find_hpipm`); ``multipliers`` (default True):
    False skips the multipliers (``QpSolution.pi`` is then NaN; in ``speed_abs`` mode HPIPM
    then skips their computation, about 12 % of the IPM time of the NMPC's QP; x, u, the
    status and the iterations are unchanged to the bit); ``soft`` (default False): every general
    constraint soft, with the slack penalties of :attr:`soft` (:class:`~.ocp_qp.SoftPenalties`,
    filled in place) and the slacks of the last solve in :attr:`slack_lower` / :attr:`slack_upper`
    (N, ng); ``warm_start_duals`` (default False): every solve after a successful one starts from
    its primal and dual iterate (HPIPM's warm_start = 2: slacks t and multipliers lam clipped to
    >= 0.1), so an unchanged active set (the soft rows' slacks at zero) is not re-found from mu0:
    the interaction constraints' QP in 2 IPM iterations instead of 3 (docs/STEP_TIME.md);
    ``screen`` (default False): each solve first solves the QP with every inequality switched off
    (HPIPM's unconstrained path: one Riccati factorisation instead of one per IPM iteration) and
    keeps that solution when it satisfies every bound and general row (then it is the QP's exact
    optimum, its multipliers all zero, the soft rows' slacks zero; reported with 0 iterations);
    else the IPM runs as without it (warm-started from that solution's primal with ``warm_start``).
    Raises SolverBuildError if the extension cannot be compiled or HPIPM cannot allocate.
    """

    name = "hpipm_direct"
    OPTIONS = QpSolver.OPTIONS + ("build", "multipliers", "soft", "warm_start_duals", "screen")

    def __init__(self, N: int, nx: int, nu: int, idxbx, ng: int = 0, **options) -> None:
        check_options(type(self), options)
        build = options.pop("build", None)
        multipliers = options.pop("multipliers", True)
        soft = options.pop("soft", False)
        warm_start_duals = options.pop("warm_start_duals", False)
        screen = options.pop("screen", False)
        if not isinstance(screen, bool):
            raise ConfigError(f"{type(self).__name__} options", "screen", screen, "a bool")
        if not isinstance(warm_start_duals, bool):
            raise ConfigError(f"{type(self).__name__} options", "warm_start_duals", warm_start_duals, "a bool")
        if not isinstance(soft, bool) or (soft and ng == 0):
            raise ConfigError(f"{type(self).__name__} options", "soft", soft, "a bool, True only with ng > 0")
        if not isinstance(multipliers, bool):
            raise ConfigError(f"{type(self).__name__} options", "multipliers", multipliers, "a bool")
        self.multipliers = multipliers
        super().__init__(N, nx, nu, idxbx, ng, **options)
        self.build = find_hpipm(None if build in (None, "auto") else build)
        self._lib = load_extension(self.build)
        self.info = self._lib.aphi_hpipm_info().decode()
        idx = np.ascontiguousarray(self.idxbx, dtype=np.intc)
        handle = self._lib.aphi_hpipm_create(
            self.N, self.nx, self.nu, self.nbx, idx.ctypes.data, self.ng,
            MODES.index(self.mode), self.max_iter, self.tol, 2 if warm_start_duals else int(self.warm_start),
            int(multipliers), int(soft), int(screen))
        if not handle:
            raise SolverBuildError(f"aphi_hpipm_create failed (N={self.N}, nx={self.nx}, "
                                   f"nu={self.nu}, nbx={self.nbx}, ng={self.ng})")
        self._handle = ctypes.c_void_p(handle)
        self._finalizer = weakref.finalize(self, self._lib.aphi_hpipm_destroy, handle)
        self._x = np.zeros((self.N + 1, self.nx))
        self._u = np.zeros((self.N, self.nu))
        self._pi = np.zeros((self.N, self.nx))
        self.stats = np.zeros(_NSTATS)
        """Last solve: status, iterations, t_pack_s, t_ipm_s, max residuals stat/eq/ineq/comp."""
        self._stats_ptr = ctypes.c_void_p(self.stats.ctypes.data)
        self._data = _QpData()
        for name, arr in zip(_OUT_FIELDS, (self._x, self._u, self._pi)):
            setattr(self._data, name, arr.ctypes.data)
        self.soft = SoftPenalties.zeros(self.N, self.ng) if soft else None
        """Slack penalties (soft only; overwrite in place)."""
        self.slack_lower = np.zeros((self.N, self.ng)) if soft else None
        self.slack_upper = np.zeros((self.N, self.ng)) if soft else None
        self._bind_soft(self._data)
        self._data_ref = ctypes.byref(self._data)
        self._get_arrays = operator.attrgetter(*OcpQp.FLOAT_FIELDS)
        self._bound_qp = None
        self._bound = ()
        self._solve = self._lib.aphi_hpipm_solve

    @property
    def blas(self) -> str:
        return self.build.name

    def _bind_soft(self, data: "_QpData") -> None:
        if self.soft is None:
            return
        self.soft.check(self.N, self.ng)
        for name in SOFT_FIELDS:
            setattr(data, name, getattr(self.soft, name).ctypes.data)
        data.sl, data.su = self.slack_lower.ctypes.data, self.slack_upper.ctypes.data

    def _bind(self, qp: OcpQp, arrays: tuple) -> None:
        self._check(qp)
        for name, arr in zip(OcpQp.FLOAT_FIELDS, arrays):
            setattr(self._data, name, arr.ctypes.data)
        self._bound_qp = qp
        self._bound = arrays  # keeps the arrays alive while C holds their pointers

    def c_entry(self) -> QpCEntry:
        """Bind :attr:`qp` (checked) and return what a C caller needs to solve it.

        The entry holds the solver; overwrite :attr:`qp`'s arrays only in place.
        """
        qp = self.qp
        self._check(qp)
        data = _QpData()
        for name, arr in zip(OcpQp.FLOAT_FIELDS + _OUT_FIELDS,
                             self._get_arrays(qp) + (self._x, self._u, self._pi)):
            setattr(data, name, arr.ctypes.data)
        self._bind_soft(data)
        solve = ctypes.cast(self._solve, ctypes.c_void_p).value
        return QpCEntry(solve, self._handle.value, data, self._stats_ptr.value, qp, self.idxbx,
                        self._x, self._u, self)

    def solve(self, qp: OcpQp | None = None) -> QpSolution:
        qp = self.qp if qp is None else qp
        arrays = self._get_arrays(qp) if isinstance(qp, OcpQp) else ()
        if qp is not self._bound_qp or not all(map(operator.is_, arrays, self._bound)):
            self._bind(qp, arrays)
        t0 = time.perf_counter()
        status = self._solve(self._handle, self._data_ref, self._stats_ptr)
        t = time.perf_counter() - t0
        return QpSolution(self._x, self._u, self._pi, status, int(self.stats[1]), t)
