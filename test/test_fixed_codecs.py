"""The fixed-layout encoders of the 1 kHz and per-period messages (aphi_ros.conversions RotorSpeedsCdr,
ImuCdr, WrenchCdr) write the bytes of the general encoders for the same inputs and refuse what
those refuse (non-finite values, wrong lengths, bad stamps)."""
from __future__ import annotations

import numpy as np
import pytest

from aphi_ros import conversions as cv


def _inputs(seed: int, n: int = 200):
    rng = np.random.default_rng(seed)
    for k in range(n):
        t = 0 if k == 0 else int(rng.integers(0, cv.MAX_NS))
        yield t, rng.normal(size=3) * 10.0 ** rng.integers(-3, 4), rng.normal(size=3), rng.normal(size=6) * 100


def test_fixed_encoders_write_the_general_encoders_bytes():
    names = cv.rotor_names(6)
    speeds, imu, ft = cv.RotorSpeedsCdr(names), cv.ImuCdr(cv.FRAME_BODY, 0.05, 0.002), cv.WrenchCdr(cv.FRAME_EE)
    for t, f, w, u in _inputs(1):
        assert speeds.cdr(t, u) == cv.rotor_speeds_to_cdr(t, u, names)
        assert imu.cdr(t, f, w) == cv.imu_to_cdr(t, f, w, cv.FRAME_BODY, 0.05, 0.002)
        assert ft.cdr(t, f, w) == cv.wrench_to_cdr(t, f, w, cv.FRAME_EE)
        assert ft.cdr(t, f) == cv.wrench_to_cdr(t, f, frame_id=cv.FRAME_EE)
    t, f, w, u = next(_inputs(2))
    assert cv.rotor_speeds_from_cdr(speeds.cdr(4_000_000, u), 6)[1].tolist() == pytest.approx(u.tolist(), abs=0)
    assert cv.imu_from_cdr(imu.cdr(4_000_000, f, w))[0] == 4_000_000


@pytest.mark.parametrize("bad", [[1.0, 2.0, float("nan")], [1.0, 2.0], "abc"])
def test_fixed_encoders_refuse_what_the_general_ones_refuse(bad):
    imu, ft = cv.ImuCdr(cv.FRAME_BODY), cv.WrenchCdr(cv.FRAME_EE)
    speeds = cv.RotorSpeedsCdr(cv.rotor_names(3))
    for call in (lambda: imu.cdr(0, bad, (0, 0, 0)), lambda: ft.cdr(0, (0, 0, 0), bad), lambda: speeds.cdr(0, bad)):
        with pytest.raises(cv.ConversionError):
            call()
    for stamp in (-1, 1.5, cv.MAX_NS + 1):
        with pytest.raises(cv.ConversionError):
            imu.cdr(stamp, (0, 0, 0), (0, 0, 0))
    with pytest.raises(cv.ConversionError):
        cv.RotorSpeedsCdr(["rotor1", "rotor1"])


def test_rotor_speeds_reader_reads_what_the_general_reader_reads():
    names = cv.rotor_names(6)
    codec = cv.RotorSpeedsCdr(names)
    shuffled = [names[i] for i in (3, 1, 0, 5, 2, 4)]
    for t, _, _, u in _inputs(3, 50):
        for data in (codec.cdr(t, u), cv.rotor_speeds_to_cdr(t, u, shuffled),
                     cv.rotor_speeds_to_cdr(t, u, names, cv.FRAME_WORLD)):
            t_ns, w = codec.read(data)
            t_ref, w_ref = cv.rotor_speeds_from_cdr(data, 6)
            assert t_ns == t_ref and w.tolist() == w_ref.tolist()
    nan = bytearray(codec.cdr(0, np.zeros(6)))
    nan[-12:-4] = np.float64("nan").tobytes()
    for bad in (bytes(nan), codec.cdr(0, np.zeros(6))[:-8], cv.rotor_speeds_to_cdr(0, np.zeros(5), names[:5])):
        with pytest.raises(cv.ConversionError):
            codec.read(bad)
