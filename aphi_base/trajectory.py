"""Waypoint trajectories and reference horizons (the maneuver generator of Section 4.1).

A trajectory is a list of waypoints (time, end-effector position in F_W, yaw); between two
waypoints the position follows a rest-to-rest quintic (zero velocity and acceleration at both
ends), so position, velocity and acceleration references are consistent.  Roll and pitch
references are zero, angular velocity / acceleration references zero (as in the thesis).
The force reference is piecewise constant (steps), in F_S (N); task phases are labelled by
their start times.
"""
from __future__ import annotations

import bisect
import ctypes
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aphi_base.cbuild import C_KERNELS, PointerCache, address, load_kernel
from aphi_base.errors import ConfigError


@dataclass(frozen=True)
class Waypoint:
    """One waypoint."""

    t: float
    """Time (s) at which the end-effector is at rest here."""
    p_world_ee: tuple[float, float, float]
    """End-effector position in F_W (m)."""
    yaw_rad: float = 0.0
    """Yaw reference (rad)."""


@dataclass
class ReferenceHorizon:
    """N+1 reference points at t0 + k T_st, k = 0..N (arrays (N+1, 3))."""

    t0: float
    T_st: float
    p_world_ee: np.ndarray
    v_world_ee: np.ndarray
    a_world_ee: np.ndarray
    eta: np.ndarray
    omega_body: np.ndarray
    omega_dot_body: np.ndarray
    f_contact_surface: np.ndarray

    @property
    def N(self) -> int:
        return self.p_world_ee.shape[0] - 1

    @staticmethod
    def hold(p_world_ee, yaw_rad: float, N: int, T_st: float, t0: float = 0.0, f_ref=(0.0, 0.0, 0.0)):
        """A constant reference at one point (hover)."""
        z = np.zeros((N + 1, 3))
        eta = z.copy()
        eta[:, 2] = yaw_rad
        return ReferenceHorizon(t0, T_st, np.tile(np.asarray(p_world_ee, float), (N + 1, 1)), z.copy(), z.copy(),
                                eta, z.copy(), z.copy(), np.tile(np.asarray(f_ref, float), (N + 1, 1)))

    def is_finite(self) -> bool:
        return all(np.all(np.isfinite(a)) for a in (self.p_world_ee, self.v_world_ee, self.a_world_ee, self.eta,
                                                     self.omega_body, self.omega_dot_body, self.f_contact_surface))


def _quintic(s: float):
    """Rest-to-rest blend and its first two derivatives in s in [0, 1]."""
    s2 = s * s
    s3 = s2 * s
    b = 10 * s3 - 15 * s3 * s + 6 * s3 * s2
    db = 30 * s2 - 60 * s3 + 30 * s2 * s2
    ddb = 60 * s - 180 * s2 + 120 * s3
    return b, db, ddb


@dataclass
class WaypointTrajectory(PointerCache):
    """Waypoints + force steps + phase labels -> references at any time."""

    waypoints: list[Waypoint]
    force_steps: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)
    """(t, f_r in F_S (N)): the force reference from t on."""
    phases: list[tuple[float, str]] = field(default_factory=list)
    """(t_start, name): the task phase from t_start on."""
    source: str = "<trajectory>"

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ConfigError(self.source, "waypoints", [], "at least one waypoint")
        times = [w.t for w in self.waypoints]
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ConfigError(self.source, "waypoints", times, "strictly increasing waypoint times")
        self._times = times
        self._P = np.array([w.p_world_ee for w in self.waypoints], dtype=float)
        self._yaw = np.array([w.yaw_rad for w in self.waypoints], dtype=float)
        self.force_steps = sorted(self.force_steps, key=lambda s: s[0])
        self._f_times = [s[0] for s in self.force_steps]
        self._f_vals = [np.asarray(s[1], dtype=float) for s in self.force_steps]
        self._f_rows = [(0.0, 0.0, 0.0)] + [tuple(f.tolist()) for f in self._f_vals]  # [0]: before the first step
        # horizon()'s Python-float copies: the rows, the segments' differences, dt and dt ** 2 as sample() has them
        self._p_rows = [tuple(r) for r in self._P.tolist()]
        self._dp_rows = [tuple(r) for r in (self._P[1:] - self._P[:-1]).tolist()]
        self._spans = [float(T1 - T0) for T0, T1 in zip(times, times[1:])]
        self._spans2 = [float((T1 - T0) ** 2) for T0, T1 in zip(times, times[1:])]
        self._yaw_list = self._yaw.tolist()
        self.phases = sorted(self.phases, key=lambda s: s[0])
        self._ph_times = [s[0] for s in self.phases]
        self._cache_pointers()
        if KERNEL:
            _horizon_kernel()  # compiled (or loaded from the cache) here, not in the first horizon

    _DERIVED = ("_k_args", "_k_out", "_k_data")
    """The C kernel's arguments and output addresses (:meth:`_kernel_horizon`): of this process's
    arrays, so a copy or an unpickled trajectory builds them anew (PointerCache)."""

    def _cache_pointers(self) -> None:
        """None until the first horizon through the kernel builds them (:meth:`_kernel_horizon`)."""
        self._k_args = self._k_out = None

    @property
    def end_time(self) -> float:
        return self._times[-1]

    def sample(self, t: float):
        """(p, v, a, yaw) at time t (clamped to the first / last waypoint)."""
        T = self._times
        if t <= T[0]:
            return self._P[0].copy(), np.zeros(3), np.zeros(3), float(self._yaw[0])
        if t >= T[-1]:
            return self._P[-1].copy(), np.zeros(3), np.zeros(3), float(self._yaw[-1])
        i = bisect.bisect_right(T, t) - 1
        dt = T[i + 1] - T[i]
        s = (t - T[i]) / dt
        b, db, ddb = _quintic(s)
        dp = self._P[i + 1] - self._P[i]
        yaw = self._yaw[i] + b * (self._yaw[i + 1] - self._yaw[i])
        return self._P[i] + b * dp, (db / dt) * dp, (ddb / dt ** 2) * dp, float(yaw)

    def force(self, t: float) -> np.ndarray:
        """f_r (3,) in F_S (N) at time t (zero before the first step)."""
        i = bisect.bisect_right(self._f_times, t) - 1
        return self._f_vals[i].copy() if i >= 0 else np.zeros(3)

    def phase(self, t: float) -> str:
        """The task phase at time t ('' before the first label)."""
        i = bisect.bisect_right(self._ph_times, t) - 1
        return self.phases[i][1] if i >= 0 else ""

    def horizon(self, t0: float, N: int, T_st: float, out: ReferenceHorizon | None = None) -> ReferenceHorizon:
        """The N+1 reference points at t0 + k T_st (reusing ``out``'s arrays if given).

        The points of :meth:`sample` and :meth:`force`, in Python floats (the same operations,
        so the same floats, as the numpy rows of :meth:`sample`) written into the arrays once:
        several times cheaper than N+1 calls of :meth:`sample` on small arrays."""
        if out is None or out.N != N:
            out = ReferenceHorizon.hold(self._P[0], 0.0, N, T_st, t0)
        out.t0 = t0
        out.T_st = T_st
        if KERNEL and self._kernel_horizon(float(t0), N, float(T_st), out):
            return out
        p, v, a, yaw, f = [], [], [], [], []
        point, f_rows, f_times, bisect_right = self._point, self._f_rows, self._f_times, bisect.bisect_right
        for k in range(N + 1):
            t = t0 + k * T_st
            point(t, p, v, a, yaw)
            f.append(f_rows[bisect_right(f_times, t)])
        out.p_world_ee[:], out.v_world_ee[:], out.a_world_ee[:] = p, v, a
        out.eta[:, :2] = 0.0
        out.eta[:, 2] = yaw
        out.f_contact_surface[:] = f
        out.omega_body[:] = 0.0
        out.omega_dot_body[:] = 0.0
        return out

    def _kernel_horizon(self, t0: float, N: int, T_st: float, out: ReferenceHorizon) -> bool:
        """:meth:`horizon`'s points through trajectory_kernel.c (the same operations as
        :meth:`_point`) into ``out``'s arrays; False (nothing written) unless they are C-contiguous."""
        arrays = (out.p_world_ee, out.v_world_ee, out.a_world_ee, out.eta, out.f_contact_surface)
        cached = self._k_out
        if cached is None or cached[0] is not out or any(x is not y for x, y in zip(cached[1], arrays)):
            if not all(x.flags.c_contiguous and x.dtype == np.float64 for x in arrays):
                return False
            ptrs = np.array([address(x) for x in arrays], dtype=np.uintp)
            self._k_out = cached = (out, arrays, ptrs, ctypes.c_void_p(address(ptrs)))
        if self._k_args is None:
            W = len(self._times)
            self._k_data = data = [np.array(self._times, dtype=float), self._P.copy(),
                                   np.array(self._dp_rows, dtype=float).reshape(max(W - 1, 0), 3),
                                   np.array(self._spans + [1.0]), np.array(self._spans2 + [1.0]),
                                   np.array(self._yaw_list), np.array(self._f_times + [0.0], dtype=float),
                                   np.array(self._f_rows, dtype=float)]
            ptrs = np.array([address(x) for x in data], dtype=np.uintp)
            par = np.array([W, len(self._f_times), 0.0, 0.0, 0.0])
            self._k_args = (ptrs, par, ctypes.c_void_p(address(ptrs)), ctypes.c_void_p(address(par)))
        ptrs, par, data_cp, par_cp = self._k_args
        par[2:] = (t0, N, T_st)
        _horizon_kernel()(data_cp, cached[3], par_cp)
        out.omega_body[:] = 0.0
        out.omega_dot_body[:] = 0.0
        return True

    def _point(self, t: float, p: list, v: list, a: list, yaw: list) -> None:
        """Append :meth:`sample` at ``t`` to the four lists, as tuples of Python floats."""
        T, P, Y = self._times, self._p_rows, self._yaw_list
        if t <= T[0] or t >= T[-1]:
            j = 0 if t <= T[0] else -1
            p.append(P[j])
            v.append(_ZERO3)
            a.append(_ZERO3)
            yaw.append(Y[j])
            return
        i = bisect.bisect_right(T, t) - 1
        dt = self._spans[i]
        b, db, ddb = _quintic((t - T[i]) / dt)
        (x, y, z), (dx, dy, dz) = P[i], self._dp_rows[i]
        vs, as_ = db / dt, ddb / self._spans2[i]
        p.append((x + b * dx, y + b * dy, z + b * dz))
        v.append((vs * dx, vs * dy, vs * dz))
        a.append((as_ * dx, as_ * dy, as_ * dz))
        yaw.append(Y[i] + b * (Y[i + 1] - Y[i]))


_ZERO3 = (0.0, 0.0, 0.0)

KERNEL = C_KERNELS
"""Whether :meth:`WaypointTrajectory.horizon` uses trajectory_kernel.c (tests switch it off)."""


@functools.lru_cache(maxsize=None)
def _horizon_kernel():
    """``aphi_horizon`` of trajectory_kernel.c, compiled on first use (:func:`aphi_base.cbuild.load_kernel`)."""
    f = load_kernel(Path(__file__).with_name("trajectory_kernel.c"), tag="aphi_trajectory_kernel").aphi_horizon
    f.restype = None
    f.argtypes = [ctypes.c_void_p] * 3
    return f


@dataclass
class StepTrajectory:
    """A position step: p0 before t_step, p1 from t_step on (velocity / acceleration references zero)."""

    p0: tuple[float, float, float]
    p1: tuple[float, float, float]
    t_step: float
    yaw_rad: float = 0.0
    f_ref: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def horizon(self, t0: float, N: int, T_st: float, out: ReferenceHorizon | None = None) -> ReferenceHorizon:
        if out is None or out.N != N:
            out = ReferenceHorizon.hold(self.p0, self.yaw_rad, N, T_st, t0)
        out.t0, out.T_st = t0, T_st
        for k in range(N + 1):
            out.p_world_ee[k] = self.p1 if t0 + k * T_st >= self.t_step else self.p0
        out.v_world_ee[:] = 0.0
        out.a_world_ee[:] = 0.0
        out.eta[:] = (0.0, 0.0, self.yaw_rad)
        out.omega_body[:] = 0.0
        out.omega_dot_body[:] = 0.0
        out.f_contact_surface[:] = self.f_ref
        return out

    def phase(self, t: float) -> str:
        return "step" if t >= self.t_step else "hover"
