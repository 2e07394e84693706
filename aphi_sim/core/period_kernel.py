"""The simulator's physics steps of a control period in C (period_kernel.c), for
:meth:`~aphi_sim.core.simulator.Simulator.step_period_block`.

The kernel calls MuJoCo's C functions on the simulator's own ``mjModel`` / ``mjData`` (their
addresses from the Python bindings; linked against the bindings' ``libmujoco``), in the order of
``Simulator._advance``, and repeats ``_speed_rows``, the readings' noise and tare of ``_samples``
and ``_contact``'s counts operation by operation (:data:`aphi_base.cbuild.EXACT_CFLAGS`): the
same state, samples and counters bit for bit (test/test_period_kernel.py).  Compiled on first use
(cached by the source text), in the simulator's constructor.  ``APHI_C_KERNELS=0`` (or
:data:`ENABLED` switched off) keeps the Python loop.
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np

from aphi_base.cbuild import C_KERNELS, EXACT_CFLAGS, load_kernel

_SOURCE = Path(__file__).with_name("period_kernel.c")
_MUJOCO_DIR = Path(mujoco.__file__).parent

ENABLED = C_KERNELS
"""Whether ``step_period_block`` runs the kernel (tests switch it off to run the Python twin)."""

#: The parameter array's layout (period_kernel.c): scalars, the readings' sign / bias / sigma, outputs.
PAR_SIGN, PAR_BIAS, PAR_SIGMA = 16, 28, 40
PAR_NOISY = 52
PAR_BAD, PAR_CONTACTS, PAR_COLLISIONS = 60, 61, 62
PAR_SIZE = 64
#: The last step's ground truth after the rows: p_world_body (3), q_world_body (4), v_world_body,
#: omega_body, p_world_ee, v_world_ee (3 each).
TRUTH_SIZE = 19


def _libmujoco() -> Path:
    """The ``libmujoco.so*`` the Python bindings load."""
    libs = sorted(_MUJOCO_DIR.glob("libmujoco.so*"))
    if not libs:
        raise ImportError(f"no libmujoco.so* beside the mujoco bindings in {_MUJOCO_DIR}")
    return libs[-1]


@functools.lru_cache(maxsize=None)
def load() -> ctypes.CDLL:
    """The compiled kernel; SolverBuildError if it does not compile."""
    lib = _libmujoco()
    kernel = load_kernel(_SOURCE, tag="aphi_sim_period", cflags=EXACT_CFLAGS, include_dirs=[_MUJOCO_DIR / "include"],
                         library_dirs=[lib.parent], libraries=[f":{lib.name}"], rpaths=[lib.parent],
                         extra_hash=mujoco.__version__)
    f = kernel.aphi_sim_period
    f.restype, f.argtypes = ctypes.c_int, [ctypes.c_void_p] * 4
    f = kernel.aphi_mocap_noise
    f.restype, f.argtypes = None, [ctypes.c_void_p] * 3 + [ctypes.c_double] * 2 + [ctypes.c_void_p]
    return kernel


def noise_matches(mocap) -> bool:
    """The kernel's motion-capture noise (aphi_mocap_noise) equals ``mocap.noisy_pose``
    (:class:`~aphi_sim.core.sensors.MocapModel`) bit for bit on fixed random poses and normals."""
    sp, sa = mocap.noise_std
    fn = load().aphi_mocap_noise
    rng = np.random.default_rng(20261218)
    out = np.empty(7)
    for trial in range(200):
        p, q, n6 = rng.normal(size=3), rng.normal(size=4), rng.normal(size=6) * (1e-9 if trial == 7 else 1.0)
        q /= np.sqrt(q @ q)
        fn(p.ctypes.data, q.ctypes.data, n6.ctypes.data, sp, sa, out.ctypes.data)
        p_want, q_want = mocap.noisy_pose(p, q, n6)
        if out.tobytes() != np.concatenate((p_want, q_want)).tobytes():
            return False
    return True


def enabled() -> bool:
    """:data:`ENABLED`."""
    return ENABLED


class PeriodKernel:
    """The kernel's parameter and work arrays for one simulator (rows for S steps, grown on demand).

    ``par`` holds the constants of the simulator (set once) and the period's S and k; ``buf`` the
    S rows of speeds in, thrusts, clipped speeds, noise in, readings, poses and contact forces out."""

    def __init__(self, model, data, *, n_rotors: int, mocap_period: int, c_f: float, w_max: float,
                 gamma_min: float, gamma_max: float, threshold_n: float, body: int, contact_adr: int,
                 crash_adr: int, count_contacts: bool, sign, bias, sigma, site: int, mocap=None) -> None:
        self._fn = load().aphi_sim_period
        self._model, self._data = model, data  # kept alive with their addresses
        self._m = ctypes.c_void_p(model._address)
        self._d = ctypes.c_void_p(data._address)
        self.n = n_rotors
        par = self.par = np.zeros(PAR_SIZE)
        par[1:2] = n_rotors
        par[3:14] = (mocap_period, c_f, w_max, gamma_min - 1e-9, gamma_max + 1e-9, threshold_n, body, contact_adr,
                     crash_adr, 1.0 if count_contacts else 0.0, site)
        par[PAR_SIGN:PAR_SIGN + 12] = sign
        par[PAR_BIAS:PAR_BIAS + 12] = bias
        par[PAR_SIGMA:PAR_SIGMA + 12] = sigma
        self.noisy_poses = mocap is not None and noise_matches(mocap)
        """Whether the captured poses come with their motion-capture noise (``mocap.noisy_pose``
        in C, accepted after :func:`noise_matches`); else raw, the caller adds it."""
        if self.noisy_poses:
            par[14:16] = mocap.noise_std
            par[PAR_NOISY] = 1.0
        self._par = ctypes.c_void_p(par.ctypes.data)
        self._rows = 0
        self._grow(4)

    def _grow(self, S: int) -> None:
        n = self.n
        self.buf = np.zeros(S * (3 * n + 18 + 12 + 7 + 4) + TRUTH_SIZE)
        self._buf = ctypes.c_void_p(self.buf.ctypes.data)
        self.views = {}
        self._rows = S

    def _split(self, S: int) -> tuple:
        """(w, thrust, speed, z, y, pose, fc, truth) views of the first S rows' layout."""
        views = self.views.get(S)
        if views is None:
            n, b = self.n, self.buf
            o = [0, S * n, 2 * S * n, 3 * S * n, 3 * S * n + 18 * S, 3 * S * n + 30 * S, 3 * S * n + 37 * S,
                 3 * S * n + 41 * S, 3 * S * n + 41 * S + TRUTH_SIZE]
            shapes = [(S, n), (S, n), (S, n), (18 * S,), (S, 12), (S, 7), (S, 4), (TRUTH_SIZE,)]
            views = self.views[S] = tuple(b[o[i]:o[i + 1]].reshape(shapes[i]) for i in range(8))
        return views

    def run(self, w: np.ndarray, k: int, z: np.ndarray):
        """The physics steps k + 1 .. k + S with the speeds ``w`` ((S, n) Hz) and the period's
        standard normals ``z``; None (nothing done) when a speed is not finite, else the views
        (thrust, speed, y, pose, fc, truth) of the S rows and the last step's ground truth
        (:data:`TRUTH_SIZE`; valid until the next call)."""
        S = len(w)
        if S > self._rows:
            self._grow(S)
        wv, th, sp, zv, y, pose, fc, truth = self._split(S)
        wv[:] = w
        zv[:len(z)] = z
        par = self.par
        par[0] = S
        par[2] = k
        if self._fn(self._m, self._d, self._par, self._buf):
            return None
        return th, sp, y, pose, fc, truth
