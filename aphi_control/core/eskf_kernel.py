"""The estimated feedback's numpy arithmetic in C (eskf_kernel.c): ``Eskf._propagate``, the linear
algebra of ``Eskf.update_mocap`` and ``state.controller_input_from_body``, through numpy's own
OpenBLAS / LAPACK functions.

numpy computes its small matrix products with its bundled OpenBLAS (dgemm, dgemv, ddot: fused
multiply-adds and their own summation order) and ``np.linalg.solve`` with its LAPACK dgesv; the
kernel calls those very functions (found by :func:`~aphi_control.core.qp.numpy_blas.numpy_symbol_address`)
with the arguments numpy passes, the rest in numpy's order with
:data:`~aphi_base.cbuild.EXACT_CFLAGS`.  :func:`load` accepts the kernel only after it reproduced
the numpy code bit for bit on a fixed set of random covariances (else None: the estimator keeps
numpy).  ``APHI_C_KERNELS=0`` turns it off with the other exact kernels.
"""
from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import numpy as np

from aphi_base.cbuild import C_KERNELS, EXACT_CFLAGS, data_address as _a, load_kernel
from aphi_control.core.eskf_covariance import (ACCEPTED, GATED, NONFINITE_D2, NONFINITE_POST, SINGULAR,  # noqa: F401
                                              UNDECIDED, gain_numpy, propagate_numpy)

NOT_COVERED = 6
"""update_latest's code for a chunk longer than the kernel's 64 rows (nothing done)."""
from aphi_control.core.qp.numpy_blas import numpy_symbol_address

_SOURCE = Path(__file__).with_name("eskf_kernel.c")
_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
_SYMBOLS = (("scipy_cblas_dgemm64_", "cblas_dgemm64_"), ("scipy_cblas_dgemv64_", "cblas_dgemv64_"),
            ("scipy_cblas_ddot64_", "cblas_ddot64_"), ("scipy_dgesv_64_", "dgesv_64_"))
"""numpy's dgemm, dgemv, ddot (CBLAS) and dgesv (LAPACK), 64-bit integers, in the kernel's order."""


ENABLED = C_KERNELS
"""Whether the estimator uses the kernel (tests switch it off to run the numpy twin)."""


class EskfKernel:
    """The compiled functions with numpy's BLAS bound: ``propagate(H, P, par) -> Pn`` and
    ``gain(P, y, R, gate, out) -> code`` (arrays C-contiguous float64; see eskf_kernel.c)."""

    def __init__(self, lib: ctypes.CDLL, addresses: list[int]) -> None:
        self._blas_array = np.array(addresses, dtype=np.uint64)
        self.blas = ctypes.c_void_p(self._blas_array.ctypes.data)
        self._propagate = lib.aphi_eskf_propagate
        self._gain = lib.aphi_eskf_gain
        self._input = lib.aphi_input_from_body
        self._rewrite = lib.aphi_eskf_rewrite
        self.update_latest = functools.partial(lib.aphi_eskf_update_latest, self.blas)
        """update_latest(Hs, ns, Ps, row, pm, qm, Rm, gate, par, bias, out) -> code: Eskf.update_mocap
        of a capture at the latest history row (addresses as ints, see eskf_kernel.c): the gain's
        codes (ACCEPTED: ``row``'s p, v, q and ``bias`` corrected; d2, dx, P_post in ``out``),
        NOT_COVERED: nothing done."""
        self.feedback_input = functools.partial(lib.aphi_feedback_input, self.blas)
        """feedback_input(row, wb, o, out) -> 1 (0: a non-finite value, nothing done): the
        body state of an Eskf history row (31,) converted as :meth:`input_from_body` (q on the
        hemisphere q_w >= 0; omega = wb[0:3] - wb[3:6]) into out (25,) = its 22 and omega
        (addresses as ints; see eskf_kernel.c)."""

    def propagate(self, H: np.ndarray, P: np.ndarray, par: np.ndarray) -> np.ndarray | None:
        """phi P phi^T + Q over the history rows ``H`` (n, 31), as Eskf._propagate; None if not covered."""
        Pn = np.empty((15, 15))
        if not self._propagate(self.blas, _a(H), len(H), _a(P), _a(Pn), _a(par)):
            return None
        return Pn

    def gain(self, P: np.ndarray, y: np.ndarray, R: np.ndarray, gate: float, out: np.ndarray) -> int:
        """d2, dx (15,) and P_post (15, 15) into ``out`` (241,); the return code (ACCEPTED ...)."""
        return self._gain(self.blas, _a(P), _a(y), _a(R), gate, _a(out))


    def input_from_body(self, q: np.ndarray, p: np.ndarray, v: np.ndarray, omega: np.ndarray,
                        o: np.ndarray) -> np.ndarray | None:
        """(22,): R_world_body (9, row-major), p_world_ee, v_world_ee, eta, the unit q of
        ``controller_input_from_body`` (float64 contiguous inputs); None for a non-finite input."""
        out = np.empty(22)
        if not self._input(self.blas, _a(q), _a(p), _a(v), _a(omega), _a(o), _a(out)):
            return None
        return out


    def rewrite(self, H: np.ndarray, x: np.ndarray, bias: np.ndarray, g: float, QQ: np.ndarray,
                R_last: np.ndarray) -> bool:
        """Eskf._rewrite_from's re-integration of the history rows ``H`` (n >= 1, 31) in place from
        x (10,) = the p, v, q set before them, bias (6,) = ba, bg; the last rotation (9,) into
        ``R_last``; False if nothing was done."""
        return self._rewrite(self.blas, _a(H), len(H), _a(x), _a(bias), g, _a(QQ), _a(R_last)) == 1


def _update_latest_matches(k: EskfKernel, rng) -> bool:
    """:meth:`EskfKernel.update_latest` equals Eskf.update_mocap's numpy and Python-float steps at
    the latest row (the covariance propagated from a snapshot, the innovation, the gain, the
    correction) on random rows, covariances and captures (accepted, gated, with and without the
    propagation)."""
    from aphi_control.core.eskf_covariance import qconj as _qconj, qexp as _qexp, qlog as _qlog, qmul as _qmul
    from aphi_control.core.eskf_covariance import qmul_unit as _qmul_unit

    Rm = np.diag([1e-6] * 3 + [3e-6] * 3)
    par = np.array([1e-4, 1e-6, 1e-8, 1e-10])
    out = np.empty(241)
    for trial in range(12):
        ns = trial % 4 * 3
        H = rng.normal(size=(ns + 1, 31))
        H[:, 0] = np.cumsum(np.full(ns + 1, 1e-3))
        H[:, 1] = 1e-3
        row = H[-1]
        q = rng.normal(size=4)
        row[14:18] = q / math.sqrt(float(q @ q))
        A = rng.normal(size=(15, 15)) * 1e-2
        Ps = A @ A.T + np.eye(15) * 1e-6
        pm = row[8:11] + rng.normal(size=3) * (1e-3 if trial != 5 else 1.0)  # trial 5: gated
        qm = np.array(_qmul_unit(row[14:18].tolist(), [1.0, *(rng.normal(size=3) * 1e-3).tolist()]))
        if trial == 2:
            qm = -qm  # the other hemisphere
        bias = rng.normal(size=6) * 1e-3
        P = propagate_numpy(H[1:], Ps, *par.tolist()) if ns else Ps
        y = np.empty(6)
        y[:3] = pm - row[8:11]
        y[3:] = _qlog(_qmul(qm.tolist(), _qconj(row[14:18].tolist())))
        code, d2, dx, P_post = gain_numpy(P, y, Rm, 22.458)
        got_row, got_bias = row.copy(), bias.copy()
        got = k.update_latest(H[1:].ctypes.data if ns else 0, ns, Ps.ctypes.data, got_row.ctypes.data, pm.ctypes.data,
                              qm.ctypes.data, Rm.ctypes.data, 22.458, par.ctypes.data, got_bias.ctypes.data,
                              out.ctypes.data)
        if got != code or (trial == 5) != (code == GATED):
            return False
        if code != ACCEPTED:
            continue
        want_row = row.copy()
        want_row[8:11] = row[8:11] + dx[0:3]
        want_row[11:14] = row[11:14] + dx[3:6]
        want_row[14:18] = _qmul_unit(_qexp(dx[6:9].tolist()), row[14:18].tolist())
        want_bias = [a + b for a, b in zip(bias.tolist(), dx[9:15].tolist())]
        if got_row.tobytes() != want_row.tobytes() or got_bias.tolist() != want_bias or out[0] != d2 \
                or out[1:16].tobytes() != dx.tobytes() or out[16:].tobytes() != P_post.tobytes():
            return False
    return True


def _rewrite_matches(k: EskfKernel, rng) -> bool:
    """:meth:`EskfKernel.rewrite` equals the numpy re-integration of Eskf._rewrite_from on random
    history rows (eskf_covariance.rewrite_numpy)."""
    from aphi_control.core.eskf_covariance import QQ_TO_R, rewrite_numpy

    for n in (1, 2, 7, 30):
        H = rng.normal(size=(n, 31))
        H[:, 1] = 1e-3 + rng.normal(size=n) * 1e-5
        H[:, 5:8] *= 3.0
        if n == 7:
            H[3, 5:8] = 0.0  # a zero rotation: th = 0
        q = rng.normal(size=4)
        q /= math.sqrt(float(q @ q))
        p, v, ba, bg = (rng.normal(size=3) for _ in range(4))
        want = H.copy()
        R_want = rewrite_numpy(want, p, v, q.tolist(), ba.tolist(), bg.tolist(), 9.81)
        x, bias, R_got = np.concatenate((p, v, q)), np.concatenate((ba, bg)), np.empty(9)
        if not k.rewrite(H, x, bias, 9.81, QQ_TO_R, R_got) or H.tobytes() != want.tobytes() \
                or R_got.tolist() != list(R_want):
            return False
    return True


def _matches_numpy(k: EskfKernel) -> bool:
    """The kernel's gain and propagation equal numpy's bit for bit on fixed random inputs
    (covariances of the filter's scale, innovations with and without the attitude reset)."""

    from aphi_base.rotation import quat_to_matrix
    from aphi_control.core.state import controller_input_from_body

    rng = np.random.default_rng(20261218)
    for _ in range(40):  # the body state -> controller input conversion
        q, p, v, w, o = rng.normal(size=4) * 0.7, rng.normal(size=3), rng.normal(size=3), rng.normal(size=3), \
            rng.normal(size=3) * 0.2
        R = quat_to_matrix(q)
        inp = controller_input_from_body(0.0, p, v, q, w, np.zeros(3), o, R_world_body=R)
        got = k.input_from_body(q, p, v, w, o)
        want = np.concatenate((R.reshape(9), inp.p_world_ee, inp.v_world_ee, inp.eta, inp.q_world_body))
        if got is None or got.tobytes() != want.tobytes() or not _feedback_matches(k, q, p, v, w, o, rng):
            return False
    if not (_rewrite_matches(k, rng) and _update_latest_matches(k, rng)):
        return False
    R = np.diag([1e-6] * 3 + [3e-6] * 3)
    out = np.empty(241)
    for trial in range(40):
        A = rng.normal(size=(15, 15)) * rng.choice((1e-4, 1e-2, 1.0), size=15)
        P = A @ A.T + np.eye(15) * 1e-6
        P = 0.5 * (P + P.T)
        y = rng.normal(size=6) * (1e-3 if trial % 2 else 5e-2)
        want, d2, dx, P_post = gain_numpy(P, y, R, 1e30)
        code = k.gain(P, y, R, 1e30, out)
        if want != ACCEPTED or code != ACCEPTED or out[0] != d2 or out[1:16].tobytes() != dx.tobytes() \
                or out[16:].tobytes() != P_post.tobytes():
            return False
        n = 1 + trial % 12
        H = rng.normal(size=(n, 31))
        H[:, 0] = np.cumsum(np.full(n, 1e-3) + rng.normal(size=n) * 1e-5)
        H[:, 1] = 1e-3 + rng.normal(size=n) * 1e-5
        par = np.array([1e-4, 1e-6, 1e-8, 1e-10])
        Pn = k.propagate(H, P, par)
        if Pn is None or Pn.tobytes() != propagate_numpy(H, P, *par.tolist()).tobytes():
            return False
    return True


def _feedback_matches(k: EskfKernel, q, p, v, w, o, rng) -> bool:
    """:meth:`EskfKernel.feedback_input` of a history row holding p, v, q equals Eskf.feedback's
    values (q on the hemisphere q_w >= 0, omega = w_last - bg) converted by the numpy code."""
    from aphi_control.core.state import controller_input_from_body
    from aphi_base.rotation import quat_to_matrix

    row, bg = rng.normal(size=31), rng.normal(size=3) * 0.01
    row[8:11], row[11:14], row[14:18] = p, v, q
    qh = row[14:18].copy()
    if qh[0] < 0.0:
        qh = -qh
    omega = np.array([a - b for a, b in zip(w.tolist(), bg.tolist())])
    R = quat_to_matrix(qh)
    inp = controller_input_from_body(0.0, row[8:11].copy(), row[11:14].copy(), qh, omega, np.zeros(3), o,
                                     R_world_body=R)
    want = np.concatenate((R.reshape(9), inp.p_world_ee, inp.v_world_ee, inp.eta, inp.q_world_body, omega))
    wb, out = np.concatenate((w, bg)), np.empty(25)
    return k.feedback_input(row.ctypes.data, wb.ctypes.data, o.ctypes.data, out.ctypes.data) == 1 \
        and out.tobytes() == want.tobytes()


@functools.lru_cache(maxsize=None)
def load() -> EskfKernel | None:
    """The kernel if enabled, compiled and equal to numpy on the check; None otherwise."""
    if not ENABLED:
        return None
    addresses = [numpy_symbol_address(names) for names in _SYMBOLS]
    if not all(addresses):
        return None
    lib = load_kernel(_SOURCE, tag="aphi_eskf_kernel", cflags=EXACT_CFLAGS)
    lib.aphi_eskf_propagate.restype, lib.aphi_eskf_propagate.argtypes = _I, [_P, _P, _I, _P, _P, _P]
    lib.aphi_eskf_gain.restype, lib.aphi_eskf_gain.argtypes = _I, [_P, _P, _P, _P, _D, _P]
    lib.aphi_input_from_body.restype, lib.aphi_input_from_body.argtypes = _I, [_P] * 7
    lib.aphi_feedback_input.restype, lib.aphi_feedback_input.argtypes = _I, [_P] * 5
    lib.aphi_eskf_rewrite.restype, lib.aphi_eskf_rewrite.argtypes = _I, [_P, _P, _I, _P, _P, _D, _P, _P]
    lib.aphi_eskf_update_latest.restype = _I
    lib.aphi_eskf_update_latest.argtypes = [_P, _P, _I, _P, _P, _P, _P, _P, _D, _P, _P, _P]
    kernel = EskfKernel(lib, addresses)
    return kernel if _matches_numpy(kernel) else None


def enabled_kernel() -> EskfKernel | None:
    """:func:`load` while :data:`ENABLED` (tests switch it at run time), else None."""
    return load() if ENABLED else None
