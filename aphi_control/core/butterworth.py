"""The F/T low-pass's Butterworth design, kept in the compiled-code cache so that a process does
not import :mod:`scipy.signal` to build an :class:`~aphi_control.core.ft_filter.FtFilter`.

Importing ``scipy.signal`` costs about 1 CPU-s (it imports ``scipy.stats`` and parses the
docstrings of ~600 functions): it was half of the ``ft_bridge`` node's start-up and a share of
every in-process run's.  The design itself is :func:`scipy.signal.butter` (``output="sos"``) and
:func:`scipy.signal.sosfilt_zi`, computed once per (order, cutoff, sample rate, scipy version)
and stored as JSON (floats written with ``repr``, so read back bit for bit) in
``$APHI_CACHE_DIR`` (:func:`aphi_base.cbuild.cache_dir`); a cache that cannot be written only
means the next process designs it again.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from importlib import metadata

import numpy as np

from aphi_base.cbuild import cache_dir

_FORMAT = 1
"""Bumped whenever what the file holds changes."""


def lowpass_sections(order: int, cutoff_hz: float, sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """``(sos, zi_unit)``: the low-pass's second-order sections, (n_sections, 6) as
    ``scipy.signal.butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")``
    returns them, and ``scipy.signal.sosfilt_zi(sos)`` (n_sections, 2), each section's state for
    a unit constant input."""
    key = json.dumps([_FORMAT, int(order), repr(float(cutoff_hz)), repr(float(sample_rate_hz)),
                      metadata.version("scipy")])
    name = f"aphi_butterworth-{hashlib.sha256(key.encode()).hexdigest()[:16]}.json"
    path = None
    try:
        path = cache_dir() / name
        doc = json.loads(path.read_text())
        if doc["key"] == key:
            return np.array(doc["sos"], dtype=float), np.array(doc["zi_unit"], dtype=float)
    except (OSError, ValueError, KeyError, TypeError):
        pass
    from scipy import signal

    sos = signal.butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")
    zi = signal.sosfilt_zi(sos)
    if path is not None:
        _store(path, {"key": key, "sos": sos.tolist(), "zi_unit": zi.tolist()})
    return sos, zi


def _store(path, doc: dict) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(doc, fh)
        os.replace(tmp, path)  # atomic: a reader sees the whole file or none
    except OSError:
        pass
