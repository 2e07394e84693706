"""The 1 kHz kernels of the in-process loop (rate_kernel.c): Eskf.predict, FtFilter.update and
the rotorcraft's armed period on blocks of samples.

Compiled on first use by :func:`aphi_base.cbuild.load_kernel` (cached in ``$APHI_CACHE_DIR``,
keyed by the source text) with :data:`aphi_base.cbuild.EXACT_CFLAGS`: each function repeats the
Python-float arithmetic of the method it stands for operation by operation, so the results are
the same bit for bit (test/test_rate_kernel.py).  ``APHI_C_KERNELS=0`` in the environment turns
them off (the block methods then run the per-sample Python code; for A/B measurements).
"""
from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

from aphi_base.cbuild import EXACT_CFLAGS, load_kernel

_SOURCE = Path(__file__).with_name("rate_kernel.c")
_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


def enabled() -> bool:
    """Whether the block methods use the C kernels (``APHI_C_KERNELS`` is not ``0``)."""
    return os.environ.get("APHI_C_KERNELS", "1") != "0"


@functools.lru_cache(maxsize=None)
def load() -> ctypes.CDLL:
    """The compiled kernels; SolverBuildError if they do not compile."""
    lib = load_kernel(_SOURCE, tag="aphi_rate_kernel", cflags=EXACT_CFLAGS)
    lib.aphi_eskf_predict.restype = _I
    lib.aphi_eskf_predict.argtypes = [_P, _P, _I, _I, _I, _I, _P, _P, _P, _D, _D, _D]
    lib.aphi_ft_update.restype = _I
    lib.aphi_ft_update.argtypes = [_P, _I, _P, _P, _I, _P, _P, _D, _D, _D, _P, _P, _P]
    return lib
