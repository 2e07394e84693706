"""The 1 kHz kernels of the in-process loop (rate_kernel.c): Eskf.predict, FtFilter.update and
the rotorcraft's armed period on blocks of samples.

Compiled on first use by :func:`aphi_base.cbuild.load_kernel` (cached in ``$APHI_CACHE_DIR``,
keyed by the source text) with :data:`aphi_base.cbuild.EXACT_CFLAGS`: each function repeats the
Python-float arithmetic of the method it stands for operation by operation, so the results are
the same bit for bit (test/test_rate_kernel.py).  ``APHI_C_KERNELS=0`` in the environment turns
them off (:data:`aphi_base.cbuild.C_KERNELS`; the block methods then run the per-sample Python
code; for A/B measurements).
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from aphi_base.cbuild import C_KERNELS, EXACT_CFLAGS, PointerCache, address, load_kernel  # noqa: F401 - address re-exported

_SOURCE = Path(__file__).with_name("rate_kernel.c")
_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


ENABLED = C_KERNELS
"""Whether the block methods use the C kernels (tests switch it off to run the Python twin)."""


def enabled() -> bool:
    """:data:`ENABLED`."""
    return ENABLED


@functools.lru_cache(maxsize=None)
def load() -> ctypes.CDLL:
    """The compiled kernels; SolverBuildError if they do not compile."""
    lib = load_kernel(_SOURCE, tag="aphi_rate_kernel", cflags=EXACT_CFLAGS)
    for name, args in (("aphi_eskf_predict", [_P] * 4), ("aphi_ft_update", [_P] * 6),
                       ("aphi_esc_period", [_P] * 6),
                       ("aphi_eskf_position_var", [_P, _I, _P, _D, _P]),
                       ("aphi_eskf_position_within", [_P, _I, _P, _D, _D, _P])):
        f = getattr(lib, name)
        f.restype, f.argtypes = _I, args
    return lib


def preload() -> None:
    """Compile (or load from the cache) the kernels now if they are enabled: their users call this
    in their constructors, so that no sample, period or node callback pays for it."""
    if enabled():
        load()


def pointer(array) -> ctypes.c_void_p:
    """A ctypes pointer to the data of ``array`` (passed as is: no conversion in the call)."""
    return ctypes.c_void_p(address(array))


class SampleBuffer(PointerCache):
    """Rows of [t, 3 values, 3 values] for a kernel (grown on demand)."""

    _POINTERS = {"ptr": "rows"}
    _DERIVED = ("row_ptrs",)

    def __init__(self) -> None:
        self.rows = np.empty((8, 7))
        self._cache_pointers()

    def _cache_pointers(self) -> None:
        super()._cache_pointers()
        self.row_ptrs = [ctypes.c_void_p(self.ptr + 56 * s) for s in range(len(self.rows))]
        """ctypes pointers to each row (a kernel call from row s on)."""

    def fill(self, t, a, b) -> np.ndarray:
        """The first S rows set to (t, a, b) (``t`` (S,), ``a``, ``b`` (S, 3))."""
        S = len(t)
        if S > len(self.rows):
            self.rows = np.empty((S, 7))
            self._cache_pointers()
        r = self.rows
        r[:S, 0] = t
        r[:S, 1:4] = a
        r[:S, 4:7] = b
        return r
