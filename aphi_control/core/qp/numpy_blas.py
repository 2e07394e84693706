"""numpy's own BLAS ``dgemv``, for C code that must give ``A @ x`` of numpy to the last bit.

numpy computes a (m, n) C-contiguous float64 matrix times a contiguous vector with its BLAS,
``cblas_dgemv(ColMajor, Trans, n, m, 1, A, n, x, 1, 0, y, 1)`` (OpenBLAS's kernels use fused
multiply-adds and their own summation order: a plain C loop differs in the last bit for most
inputs, measured).  The fused RTI step (:mod:`.rti_kernel`) calls this very function through its
address when it takes over numpy's matrix-vector products (the predictive admittance's held force
and admittance update), so the two paths stay bit for bit the same.

Found in the libraries loaded into this process (``/proc/self/maps``), for the 64-bit-integer
CBLAS interface numpy's wheels ship (``scipy_cblas_dgemv64_``, or ``cblas_dgemv64_``), and
accepted only if it reproduces ``A @ x`` of numpy bit for bit on a fixed set of products; else
None (the caller keeps numpy).
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np

SYMBOLS = ("scipy_cblas_dgemv64_", "cblas_dgemv64_")
"""CBLAS dgemv entries with 64-bit integers, in the order they are tried."""
COL_MAJOR, TRANS = 102, 112
"""CblasColMajor, CblasTrans."""

_I64 = ctypes.c_int64
_DGEMV = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_int, _I64, _I64, ctypes.c_double, ctypes.c_void_p, _I64,
                          ctypes.c_void_p, _I64, ctypes.c_double, ctypes.c_void_p, _I64)


def _loaded_blas_paths() -> list[str]:
    """Paths of the shared libraries with 'blas' in their name mapped into this process."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = {line.split()[-1] for line in fh if ".so" in line and "blas" in line.rsplit("/", 1)[-1].lower()}
    except OSError:
        return []
    return sorted(p for p in paths if p.startswith("/"))


def _matches_numpy(fn) -> bool:
    """fn(A, x) == A @ x bit for bit on fixed (3, 6) and (3, 3) products of awkward values."""
    rng = np.random.default_rng(20261218)
    for n in (6, 3):
        for _ in range(200):
            A = np.ascontiguousarray(rng.normal(size=(3, n)) * rng.choice((1e-3, 1.0, 7.0), size=(3, n)))
            x = rng.normal(size=n) * 5.0
            y = np.zeros(3)
            fn(COL_MAJOR, TRANS, n, 3, 1.0, A.ctypes.data, n, x.ctypes.data, 1, 0.0, y.ctypes.data, 1)
            if y.tobytes() != (A @ x).tobytes():
                return False
    return True


def _symbol_addresses(symbols: tuple):
    """The non-null addresses of ``symbols`` in the BLAS libraries numpy loaded, library by
    library and in the order of ``symbols`` within each (a generator: the caller stops at the one it takes)."""
    for path in _loaded_blas_paths():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in symbols:
            entry = getattr(lib, name, None)
            if entry is not None:
                address = ctypes.cast(entry, ctypes.c_void_p).value
                if address:
                    yield address


def numpy_symbol_address(symbols: tuple) -> int | None:
    """The address of the first of ``symbols`` found in the BLAS libraries numpy loaded (e.g.
    ``("scipy_cblas_dgemm64_", "cblas_dgemm64_")``), or None; the caller checks it against numpy."""
    np.ones((3, 3)) @ np.ones((3, 3))  # numpy's BLAS is loaded with numpy; make sure it is in use
    return next(_symbol_addresses(symbols), None)


@functools.lru_cache(maxsize=None)
def numpy_dgemv_address() -> int | None:
    """The address of numpy's CBLAS dgemv (64-bit integers), or None if not found or not numpy's."""
    np.ones((3, 3)) @ np.ones(3)  # numpy's BLAS is loaded with numpy; make sure it is in use
    return next((a for a in _symbol_addresses(SYMBOLS) if _matches_numpy(_DGEMV(a))), None)
