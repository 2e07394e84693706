"""The cached Butterworth design (aphi_control/core/butterworth.py) is scipy's, bit for bit, from
the cache as when designed, and a damaged or unwritable cache only costs a new design."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from aphi_control.core import butterworth


def _scipy(order, cutoff, fs):
    sos = signal.butter(order, cutoff, btype="low", fs=fs, output="sos")
    return sos, signal.sosfilt_zi(sos)


@pytest.mark.parametrize("order, cutoff, fs", [(2, 30.0, 1000.0), (4, 25.0, 1000.0), (3, 7.3, 500.0)])
def test_designed_and_cached_sections_are_scipys_bit_for_bit(order, cutoff, fs, tmp_path, monkeypatch):
    monkeypatch.setenv("APHI_CACHE_DIR", str(tmp_path))
    want_sos, want_zi = _scipy(order, cutoff, fs)
    for _ in ("designed", "read from the cache"):
        sos, zi = butterworth.lowpass_sections(order, cutoff, fs)
        assert sos.shape == want_sos.shape and sos.dtype == np.float64
        assert sos.tobytes() == want_sos.tobytes() and zi.tobytes() == want_zi.tobytes()
    assert len(list(tmp_path.glob("aphi_butterworth-*.json"))) == 1


def test_another_design_is_another_entry(tmp_path, monkeypatch):
    monkeypatch.setenv("APHI_CACHE_DIR", str(tmp_path))
    a, _ = butterworth.lowpass_sections(2, 30.0, 1000.0)
    b, _ = butterworth.lowpass_sections(2, 31.0, 1000.0)
    assert a.tobytes() != b.tobytes() and b.tobytes() == _scipy(2, 31.0, 1000.0)[0].tobytes()
    assert len(list(tmp_path.glob("aphi_butterworth-*.json"))) == 2


def test_a_damaged_cache_file_is_designed_again_and_rewritten(tmp_path, monkeypatch):
    monkeypatch.setenv("APHI_CACHE_DIR", str(tmp_path))
    butterworth.lowpass_sections(2, 30.0, 1000.0)
    (path,) = tmp_path.glob("aphi_butterworth-*.json")
    for damage in ("{not json", '{"key": "another design", "sos": [[1, 0, 0, 1, 0, 0]], "zi_unit": [[0, 0]]}'):
        path.write_text(damage)
        sos, zi = butterworth.lowpass_sections(2, 30.0, 1000.0)
        want_sos, want_zi = _scipy(2, 30.0, 1000.0)
        assert sos.tobytes() == want_sos.tobytes() and zi.tobytes() == want_zi.tobytes()
        assert path.read_text() != damage


def test_an_unwritable_cache_still_gives_the_design(tmp_path, monkeypatch):
    blocked = tmp_path / "file_not_dir"
    blocked.write_text("")
    monkeypatch.setenv("APHI_CACHE_DIR", str(blocked / "cache"))  # cannot be created
    sos, _ = butterworth.lowpass_sections(2, 30.0, 1000.0)
    assert sos.tobytes() == _scipy(2, 30.0, 1000.0)[0].tobytes()
