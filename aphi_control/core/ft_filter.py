"""F/T sensor processing for the ``ft_bridge`` node: reject, tare, rotate, low-pass.

Pure numpy/scipy, no rclpy.  Per sample (raw wrench in F_E, whose axes are those of F_B):

1. non-finite samples and spikes (a force jump larger than ``spike_threshold_n`` from the last
   good sample, lasting at most ``spike_max_samples``) are rejected, counted and replaced by the
   last good sample; a longer jump is a real step and is accepted;
2. saturation (any raw force or torque component at or beyond the sensor range) is flagged;
3. the tare bias (in F_E) is subtracted;
4. the force is rotated into the surface frame, ``f_S = R_world_surface^T R_world_body f_E``;
5. force (F_S) and torque (F_E) pass a streaming Butterworth low-pass designed once with
   :func:`scipy.signal.butter` (kept in the cache: :mod:`aphi_control.core.butterworth`) and run as second-order sections in plain Python floats (about
   10x cheaper per sample than calling ``sosfilt`` on one sample).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from aphi_base.config_reader import load_config
from aphi_base.errors import SensorDataError, sample_values
from aphi_base.schema import section_values
from aphi_control.core import rate_kernel
from aphi_control.core.butterworth import lowpass_sections

NODE_NAME = "ft_bridge"
SECTION = "ft_filter"


@dataclass(frozen=True)
class FtFilterParams:
    """Low-pass, rejection and tare settings of the F/T bridge."""

    sample_rate_hz: float
    """F/T sample rate the filter is designed for (Hz)."""
    cutoff_hz: float
    """Butterworth -3 dB frequency (Hz); below the Nyquist frequency sample_rate / 2."""
    order: int
    """Butterworth order (1..8)."""
    spike_threshold_n: float
    """A sample whose force differs from the last good one by more than this is a spike (N)."""
    spike_max_samples: int
    """Longest run of rejected spike samples; a jump lasting longer is accepted as a real step."""
    saturation_force_n: float
    """Sensor force range per axis; a raw component with |f| >= this is flagged saturated (N)."""
    saturation_torque_nm: float
    """Sensor torque range per axis; a raw component with |tau| >= this is flagged saturated (N m)."""
    tare_samples: int
    """Default number of raw samples averaged by :meth:`FtFilter.tare`."""
    source: str = field(default="<dict>", compare=False)
    """File the parameters were read from (for error messages)."""


def ft_filter_params_from(params: Mapping, source: str = "<dict>") -> FtFilterParams:
    """Build :class:`FtFilterParams` from a ``ros__parameters`` mapping holding ``ft_filter``
    (types, bounds and rules: config/schema/ft_filter.yaml)."""
    v = section_values(params, SECTION, source)
    return FtFilterParams(
        sample_rate_hz=v["ft_filter.sample_rate"],
        cutoff_hz=v["ft_filter.cutoff"],
        order=v["ft_filter.order"],
        spike_threshold_n=v["ft_filter.spike_threshold"],
        spike_max_samples=v["ft_filter.spike_max_samples"],
        saturation_force_n=v["ft_filter.saturation_force"],
        saturation_torque_nm=v["ft_filter.saturation_torque"],
        tare_samples=v["ft_filter.tare_samples"],
        source=source,
    )


def load_ft_filter_params(path: str | os.PathLike | None = None) -> FtFilterParams:
    """Load the ``ft_bridge`` section of ``config/estimator.yaml`` (or ``path``)."""
    return load_config(ft_filter_params_from, "estimator.yaml", path, NODE_NAME)


@dataclass(frozen=True)
class FtOutput:
    """One processed F/T sample."""

    t: float
    """Sample time (s)."""
    f_contact_surface: np.ndarray
    """Low-passed contact force in F_S (N), (3,)."""
    f_contact_surface_raw: np.ndarray
    """The same before the low-pass: tared, rotated, rejected samples held (N), (3,)."""
    torque_ee: np.ndarray
    """Low-passed, tared torque in F_E (N m), (3,)."""
    saturated: bool
    """A raw component of this sample was at or beyond the sensor range."""
    held: bool
    """This sample was rejected and the last good one used instead."""
    samples: int
    """Samples processed so far."""
    rejected_nonfinite: int
    """Samples rejected as non-finite (wrench or attitude) so far."""
    rejected_spikes: int
    """Samples rejected as spikes so far."""
    saturated_samples: int
    """Samples flagged saturated so far."""


def _R_surface_body(R_world_body, R_world_surface) -> np.ndarray:
    """``R_world_surface^T R_world_body`` (R_world_body if the surface is None); SensorDataError
    unless both are 3x3."""
    R = np.asarray(R_world_body, dtype=float)
    if R.shape != (3, 3):
        raise SensorDataError(f"R_world_body: expected a 3x3 matrix, got shape {R.shape}")
    if R_world_surface is not None:
        Rs = np.asarray(R_world_surface, dtype=float)
        if Rs.shape != (3, 3):
            raise SensorDataError(f"R_world_surface: expected a 3x3 matrix, got shape {Rs.shape}")
        R = Rs.T @ R
    return R


def _six_floats(values: list) -> list:
    """The six wrench components as floats; all NaN if any is not a number."""
    try:
        return [float(x) for x in values]
    except (TypeError, ValueError):
        return [math.nan] * 6


def _rotate(R: np.ndarray, x: float, y: float, z: float) -> list:
    """``R @ [x, y, z]`` in Python floats."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    return [r00 * x + r01 * y + r02 * z, r10 * x + r11 * y + r12 * z, r20 * x + r21 * y + r22 * z]


class FtFilter(rate_kernel.PointerCache):
    """Streaming F/T processing; one instance per sensor.  See the module docstring."""

    _CTYPES = {"_sections_cp": "_sections_c", "_kst_cp": "_kst", "_kout_cp": "_kout", "_kcounts_cp": "_kcounts",
               "_kpar_cp": "_kpar"}  # update_block's arrays

    def __init__(self, params: FtFilterParams) -> None:
        self.params = params
        sos, zi_unit = lowpass_sections(params.order, params.cutoff_hz, params.sample_rate_hz)
        self.sos = sos
        """Second-order sections of the low-pass, (n_sections, 6), as scipy.signal returns them."""
        self._sections = [tuple(float(c) for c in (s[0], s[1], s[2], s[4], s[5])) for s in sos]
        self._sections_c = np.array(self._sections)  # the same coefficients for the C kernel (update_block)
        self._kst, self._kout, self._kcounts = np.zeros(15 + 12 * len(sos)), np.zeros(13), np.zeros(2, dtype=np.intc)
        self._k_state = None
        """(samples, bias, last good, last surface force) after the kernel's last run: while they are
        the filter's (no sample since, the same lists) _kst still holds them."""
        self._kbuf = rate_kernel.SampleBuffer()
        p = params  # update_block's scalars: sections, samples, saturation, spike threshold^2, then R (9)
        self._kpar = np.array([len(sos), 0.0, p.saturation_force_n, p.saturation_torque_nm, p.spike_threshold_n ** 2]
                              + [0.0] * 9)
        self._cache_pointers()
        rate_kernel.preload()
        # state of a section for a unit constant input (steady state of the whole cascade)
        self._zi_unit = zi_unit.tolist()
        self._z: list | None = None  # per section: [z1 (6 channels), z2 (6 channels)]
        self._z_in_kst = False
        """The low-pass state is in the kernel's state array (_kst[15:]), not in ``_z`` (a stale list,
        not None) since the kernel's last run."""
        self._bias = [0.0] * 6
        self._tare_left = 0
        self._tare_n = 0
        self._tare_sum = [0.0] * 6
        self._last_good: list | None = None
        self._last_fs_raw: list | None = None
        self._out: tuple | None = None  # what output() builds its FtOutput from
        self._spike_run = 0
        self._last_t = 0.0
        self.samples = 0
        self.rejected_nonfinite = 0
        self.rejected_spikes = 0
        self.saturated_samples = 0

    # ------------------------------------------------------------------ tare

    @property
    def is_taring(self) -> bool:
        """Whether a tare is collecting samples."""
        return self._tare_left > 0

    @property
    def bias(self) -> tuple[np.ndarray, np.ndarray]:
        """The bias subtracted from the raw wrench: (force (N), torque (N m)) in F_E."""
        return np.array(self._bias[:3]), np.array(self._bias[3:])

    def tare(self, n_samples: int | None = None) -> None:
        """Average the next ``n_samples`` good raw samples (default ``tare_samples``) into the bias."""
        n = self.params.tare_samples if n_samples is None else n_samples
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"tare: n_samples must be a positive integer, got {n!r}")
        self._tare_left = n
        self._tare_n = n
        self._tare_sum = [0.0] * 6

    def tare_now(self, force_bias_ee, torque_bias_ee=(0.0, 0.0, 0.0)) -> None:
        """Set the bias explicitly: force (N) and torque (N m) in F_E; cancels a running tare."""
        f = [float(x) for x in sample_values("force_bias_ee", force_bias_ee, 3)]
        tq = [float(x) for x in sample_values("torque_bias_ee", torque_bias_ee, 3)]
        if not all(math.isfinite(x) for x in f + tq):
            raise SensorDataError("tare_now: non-finite bias")
        self._set_bias(f + tq)
        self._tare_left = 0

    def _set_bias(self, bias: list) -> None:
        self._bias = bias
        self._z = None  # restart the low-pass at the next sample: no transient from the jump
        self._z_in_kst = False

    # ------------------------------------------------------------------ processing

    def process(self, t: float, force_ee, torque_ee, R_world_body, R_world_surface=None) -> FtOutput | None:
        """Process one raw sample: force (N) and torque (N m) in F_E, the attitude R_world_body
        (3, 3) and the surface frame R_world_surface (3, 3; identity if None).

        Returns None only while no good sample has been seen (nothing to hold).  Raises
        SensorDataError if a vector does not have 3 entries or a matrix is not 3x3.
        """
        self.update(t, force_ee, torque_ee, R_world_body, R_world_surface)
        return self.output()

    def update(self, t: float, force_ee, torque_ee, R_world_body, R_world_surface=None) -> None:
        """:meth:`process` without building its output: a caller that reads only the newest
        sample's (:meth:`output`) skips the arrays of the others."""
        self._out = None
        f = sample_values("force_ee", force_ee, 3)
        tq = sample_values("torque_ee", torque_ee, 3)
        R = _R_surface_body(R_world_body, R_world_surface)
        self.samples += 1
        t = self._sample_time(t)
        w = _six_floats(f + tq)
        held, saturated = self._screen(w)
        if held:
            if self._last_good is None:
                return
            w = self._last_good
        else:
            self._keep_good(w)
        b = self._bias
        fs = _rotate(R, w[0] - b[0], w[1] - b[1], w[2] - b[2])
        if not math.isfinite(fs[0] + fs[1] + fs[2]):
            # a non-finite attitude: hold the last good surface-frame force
            if not held:
                self.rejected_nonfinite += 1
            held = True
            if self._last_fs_raw is None:
                return
            fs = self._last_fs_raw
        self._last_fs_raw = fs
        self._last_t = t
        x = [fs[0], fs[1], fs[2], w[3] - b[3], w[4] - b[4], w[5] - b[5]]
        self._out = (t, self._lowpass(x), x, saturated, held, self.samples, self.rejected_nonfinite,
                     self.rejected_spikes, self.saturated_samples)

    def update_block(self, t, force_ee, torque_ee, R_world_body, R_world_surface=None) -> None:
        """:meth:`update` for each of S samples in time order (``t`` (S,) s, forces and torques
        (S, 3), one attitude for all): the same state, counters and :meth:`output`.  Runs of good
        samples go through the C kernel (:mod:`aphi_control.core.rate_kernel`) once the low-pass
        is running and no tare is; any other sample through :meth:`update`."""
        S = len(t)
        if not rate_kernel.enabled():
            for s in range(S):
                self.update(t[s], force_ee[s], torque_ee[s], R_world_body, R_world_surface)
            return
        self._kpar[5:] = _R_surface_body(R_world_body, R_world_surface).reshape(9)
        buf = self._kbuf
        rows = buf.fill(t, force_ee, torque_ee)
        s = 0
        while s < S:
            if self._z is None or self._last_good is None or self._tare_left > 0:
                n = 0
            else:
                n = self._kernel_run(buf.row_ptrs[s], S - s)
            if n:
                s += n
            else:
                self.update(rows[s, 0], rows[s, 1:4], rows[s, 4:7], R_world_body, R_world_surface)
                s += 1

    def _kernel_run(self, rows, S: int) -> int:
        """The good samples among the S buffered from ``rows`` (a pointer) on through the kernel; how many."""
        st = self._kst
        kept = self._k_state
        if kept is None or kept[0] != self.samples or kept[1] is not self._bias or kept[2] is not self._last_good \
                or kept[3] is not self._last_fs_raw:
            # (else _kst holds the state the kernel left: no sample since, every Python one counts)
            st[:15] = [*self._bias, *self._last_good, *(self._last_fs_raw or (0.0, 0.0, 0.0))]
        if not self._z_in_kst:
            st[15:] = [x for zs in self._z for half in zs for x in half]
        out, counts = self._kout, self._kcounts
        counts[0] = 0
        self._kpar[1] = S
        n = rate_kernel.load().aphi_ft_update(self._kst_cp, self._sections_cp, rows, self._kout_cp, self._kcounts_cp,
                                              self._kpar_cp)
        if n == 0:
            return 0
        x = st.tolist()
        self._last_good, self._last_fs_raw = x[6:12], x[12:15]
        self._z_in_kst = True  # the low-pass state stays in _kst until the Python code needs it (_lowpass)
        self.samples += n
        self._k_state = (self.samples, self._bias, self._last_good, self._last_fs_raw)
        self.saturated_samples += int(counts[0])
        self._spike_run = 0
        y = out.tolist()
        self._last_t = y[12]
        self._out = (y[12], y[:6], y[6:12], bool(counts[1]), False, self.samples, self.rejected_nonfinite,
                     self.rejected_spikes, self.saturated_samples)
        return n

    def output(self) -> FtOutput | None:
        """The output of the last sample given to :meth:`update` (None if it had none: no good
        sample seen yet)."""
        if self._out is None:
            return None
        t, y, x, saturated, held, samples, nonfinite, spikes, n_saturated = self._out
        return FtOutput(t=t, f_contact_surface=np.array(y[:3]), f_contact_surface_raw=np.array(x[:3]),
                        torque_ee=np.array(y[3:]), saturated=saturated, held=held, samples=samples,
                        rejected_nonfinite=nonfinite, rejected_spikes=spikes, saturated_samples=n_saturated)

    def force_surface(self) -> np.ndarray | None:
        """``output().f_contact_surface`` (a new array; None if there is no output yet) without
        building the rest of the output."""
        return None if self._out is None else np.array(self._out[1][:3])

    def _sample_time(self, t) -> float:
        """``t`` as a float; a non-finite one becomes one sample period after the last output."""
        try:
            t = float(t)
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            t = self._last_t + 1.0 / self.params.sample_rate_hz  # keep the output time finite
        return t

    def _screen(self, w: list) -> tuple[bool, bool]:
        """(held, saturated) of the raw wrench ``w``: rule 1 (non-finite or spike: held) and rule 2
        of the module docstring, each counted."""
        p = self.params
        fx, fy, fz, tx, ty, tz = w
        if not math.isfinite(fx + fy + fz + tx + ty + tz):
            self.rejected_nonfinite += 1
            return True, False
        fs, ts = p.saturation_force_n, p.saturation_torque_nm
        saturated = (abs(fx) >= fs or abs(fy) >= fs or abs(fz) >= fs
                     or abs(tx) >= ts or abs(ty) >= ts or abs(tz) >= ts)
        if saturated:
            self.saturated_samples += 1
        held = False
        last = self._last_good
        if last is not None:
            dx, dy, dz = fx - last[0], fy - last[1], fz - last[2]
            if dx * dx + dy * dy + dz * dz > p.spike_threshold_n ** 2:
                self._spike_run += 1
                if self._spike_run <= p.spike_max_samples:
                    self.rejected_spikes += 1
                    held = True
                else:
                    self._spike_run = 0  # a lasting jump: a real step, accept it
            else:
                self._spike_run = 0
        return held, saturated

    def _keep_good(self, w: list) -> None:
        """``w`` becomes the last good sample; a running tare adds it to its average."""
        self._last_good = w
        if self._tare_left > 0:
            acc = self._tare_sum
            for i, x in enumerate(w):
                acc[i] += x
            self._tare_left -= 1
            if self._tare_left == 0:
                self._set_bias([x / self._tare_n for x in acc])

    def _lowpass(self, x: list) -> list:
        """One step of the cascade (transposed direct form II), six channels."""
        if self._z_in_kst:  # the kernel's low-pass state back into lists
            st = self._kst.tolist()
            self._z = [[st[15 + 12 * k: 21 + 12 * k], st[21 + 12 * k: 27 + 12 * k]] for k in range(len(self._sections))]
            self._z_in_kst = False
        z = self._z
        if z is None:
            # start at the steady state of the first input: no start-up transient
            z = self._z = [[[zi[0] * v for v in x], [zi[1] * v for v in x]] for zi in self._zi_unit]
        for (b0, b1, b2, a1, a2), zs in zip(self._sections, z):
            z1, z2 = zs
            y = [b0 * xi + z1i for xi, z1i in zip(x, z1)]
            zs[0] = [b1 * xi - a1 * yi + z2i for xi, yi, z2i in zip(x, y, z2)]
            zs[1] = [b2 * xi - a2 * yi for xi, yi in zip(x, y)]
            x = y
        return x
