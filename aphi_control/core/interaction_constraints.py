"""Interaction constraints of the NMPC (issue 13 item 4; config ``nmpc.interaction_constraints``).

Soft bounds on predicted quantities, as general constraints of the RTI's QP with slacks and an
exact L1 penalty (plus a small L2 one), so the QP stays feasible whatever the state:

- the normal contact force f_n = -e_y . f_c (N, the push, > 0; f_c the force ON the robot in F_S):
  f_n >= ``normal_force_min`` ("stay in contact") and f_n <= ``normal_force_max``, on the stages in
  contact mode only (kappa = 1 in the stage parameters); given the push the task asks for now
  (the hybrid's f_r,n = -f_r,y at stage 0), the floor is min(``normal_force_min``, f_r,n) on every
  stage and off when f_r,n <= 0: it never asks for more than the task (a 5 N floor held the -10 N
  study's tool on the wall at 4 N for 2 s of its retract, where f_r = 0).  The stage-0 value, not
  each stage's: a floor dropped at the previewed stages after the end of the push made the NMPC
  unload early (the force swung 8.5-10.7 N in the last 0.6 s of the push);
- optionally the tilt: |roll|, |pitch| <= ``tilt_max`` (Euler attitude only), on every stage.

Rows, per stage k = 1..N-1 (the QP's general constraints are on stages 0..N-1, and stage 0's state
is the measurement: no freedom to bound it):

    C x_k  with  C = [-e_{f_c,y}; e_roll; e_pitch] (the rows in use),   in delta form
    lg_k = lo - C X_k,  ug_k = hi - C X_k   (X_k the linearisation point),

each softened by a slack s >= 0 priced z s + 1/2 Z s^2 (HPIPM's Zl/Zu/zl/zu).  With z above the
multiplier the hard constraint would have, the soft one is exact: slack zero whenever the hard QP
is feasible.  Only the direct QP path (HPIPM's C API) has soft constraints; the conic path raises.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from aphi_base.errors import ConfigError

PREFIX = "nmpc.interaction_constraints"
KEYS = ("enabled", "normal_force_min", "normal_force_max", "tilt_max", "force_l1", "force_l2", "tilt_l1", "tilt_l2")
"""The parameters under ``nmpc.interaction_constraints`` (config/schema/nmpc.yaml)."""
KAPPA_COLUMN = 0
"""The contact mode's column of the stage parameters (``ocp.KAPPA``)."""
FORCE_ROW_SIGN = -1.0
"""f_n = -f_c,y: the push (force on the robot, F_S) as a positive number."""


@dataclass(frozen=True)
class InteractionConstraintParams:
    """``nmpc.interaction_constraints``."""

    enabled: bool
    """Soft interaction constraints in the QP (False: the thesis OCP)."""
    normal_force_min_n: float
    """Floor on the predicted normal force in contact mode (N; 0: no floor)."""
    normal_force_max_n: float
    """Ceiling on the predicted normal force in contact mode (N)."""
    tilt_max_deg: float
    """Bound on |roll| and |pitch| of the prediction (deg; 0: none)."""
    force_l1: float
    """Exact (L1) penalty of a force-bound violation (1/N)."""
    force_l2: float
    """L2 penalty of a force-bound violation (1/N^2)."""
    tilt_l1: float
    """Exact (L1) penalty of a tilt-bound violation (1/rad)."""
    tilt_l2: float
    """L2 penalty of a tilt-bound violation (1/rad^2)."""


def params_from_values(v: Mapping, source: str) -> InteractionConstraintParams:
    """The block from validated flat ``nmpc.*`` values; ConfigError naming the key when the floor is
    not below the ceiling."""
    p = InteractionConstraintParams(
        enabled=bool(v[f"{PREFIX}.enabled"]), normal_force_min_n=float(v[f"{PREFIX}.normal_force_min"]),
        normal_force_max_n=float(v[f"{PREFIX}.normal_force_max"]), tilt_max_deg=float(v[f"{PREFIX}.tilt_max"]),
        force_l1=float(v[f"{PREFIX}.force_l1"]), force_l2=float(v[f"{PREFIX}.force_l2"]),
        tilt_l1=float(v[f"{PREFIX}.tilt_l1"]), tilt_l2=float(v[f"{PREFIX}.tilt_l2"]))
    if not p.normal_force_min_n < p.normal_force_max_n:
        raise ConfigError(source, f"{PREFIX}.normal_force_min", p.normal_force_min_n,
                          f"below {PREFIX}.normal_force_max = {p.normal_force_max_n} N")
    return p


def params_to_flat(p: InteractionConstraintParams) -> dict:
    """The flat ``nmpc.interaction_constraints.*`` values of ``p``."""
    vals = (p.enabled, p.normal_force_min_n, p.normal_force_max_n, p.tilt_max_deg, p.force_l1, p.force_l2,
            p.tilt_l1, p.tilt_l2)
    return {f"{PREFIX}.{k}": v for k, v in zip(KEYS, vals)}


class InteractionConstraints:
    """The constraint rows of one controller and their per-step bounds (see the module doc).

    ``fc_y`` index of f_c,y in x (None: a model without the force state); ``att`` the attitude
    slice (Euler: roll, pitch at its first two entries); ``quaternion``: the attitude layout.
    """

    def __init__(self, params: InteractionConstraintParams, N: int, nx: int, fc_y: int | None, att: slice,
                 quaternion: bool, source: str = "nmpc") -> None:
        self.params = params
        rows, lo, hi, l1, l2, force = [], [], [], [], [], []
        if fc_y is not None:
            rows.append((fc_y, FORCE_ROW_SIGN))
            lo.append(params.normal_force_min_n if params.normal_force_min_n > 0.0 else -np.inf)
            hi.append(params.normal_force_max_n)
            l1.append(params.force_l1)
            l2.append(params.force_l2)
            force.append(True)
        if params.tilt_max_deg > 0.0:
            if quaternion:
                raise ConfigError(source, f"{PREFIX}.tilt_max", params.tilt_max_deg,
                                  "0 (off) with nmpc.attitude = quaternion (the tilt rows bound Euler angles)")
            t = math.radians(params.tilt_max_deg)
            for i in (0, 1):
                rows.append((att.start + i, 1.0))
                lo.append(-t)
                hi.append(t)
                l1.append(params.tilt_l1)
                l2.append(params.tilt_l2)
                force.append(False)
        if not rows:
            raise ConfigError(source, f"{PREFIX}.enabled", True, "a model with the contact force or tilt_max > 0")
        self.ng = len(rows)
        self.N = N
        self.C = np.zeros((self.ng, nx))
        for r, (i, sign) in enumerate(rows):
            self.C[r, i] = sign
        self._idx = np.array([i for i, _ in rows])
        self._sign = np.array([s for _, s in rows])
        self.lo = np.array(lo)
        self.hi = np.array(hi)
        self.z = np.array(l1)
        self.Z = np.array(l2)
        self.force_rows = np.array(force)
        self._n_force = int(self.force_rows.sum())
        self._val = np.zeros((max(N - 1, 0), self.ng))
        self.lg = np.zeros((N, self.ng))
        self.ug = np.zeros((N, self.ng))

    def setup(self, qp, soft) -> None:
        """Constant parts: C on stages 1..N-1 (0 on stage 0), D = 0, the penalties on ``soft``."""
        qp.C[:] = 0.0
        qp.C[1:] = self.C
        qp.D[:] = 0.0
        for name, val in (("Zl", self.Z), ("Zu", self.Z), ("zl", self.z), ("zu", self.z)):
            getattr(soft, name)[:] = val

    def values(self, X: np.ndarray) -> np.ndarray:
        """(N+1, ng) the constrained quantities (f_n N, roll, pitch rad) along the states X (N+1, nx)."""
        return X[:, self._idx] * self._sign

    def floor(self, push: float | None) -> float:
        """The force floor (N; -inf: none) for the push f_r,n (N) the task asks for now (None: the
        constant ``normal_force_min``; see the module doc)."""
        lo = float(self.lo[0]) if self._n_force else -math.inf
        if push is None or not math.isfinite(lo):
            return lo
        f = min(lo, float(push))
        return f if f > 0.0 else -math.inf

    def fill(self, qp, X: np.ndarray, kappa: np.ndarray, push: float | None = None) -> None:
        """lg, ug of the QP (delta form) at the linearisation point X (N+1, nx); kappa (N+1,) per
        stage: the force rows are off where kappa < 1/2, everything off on stage 0; ``push`` the
        task's f_r,n now (N) sets the floor (:meth:`floor`)."""
        N, val = self.N, self._val
        np.take(X[1:N], self._idx, axis=1, out=val)
        val *= self._sign
        lg, ug = qp.lg, qp.ug
        np.subtract(self.lo, val, out=lg[1:])
        np.subtract(self.hi, val, out=ug[1:])
        if push is not None and self._n_force:
            np.subtract(self.floor(push), val[:, 0], out=lg[1:, 0])
        if self._n_force:
            off = kappa[1:N] < 0.5
            if off.any():  # the force rows come first
                lg[1:, :self._n_force][off] = -np.inf
                ug[1:, :self._n_force][off] = np.inf
        lg[0] = -np.inf
        ug[0] = np.inf

    def violation(self, X: np.ndarray, kappa: np.ndarray, push: float | None = None) -> float:
        """Largest violation of the bounds along X (N+1, nx) on the constrained stages (>= 0; units of
        each row: N or rad); ``push`` as in :meth:`fill`."""
        N = self.N
        val = self.values(X[1:N])
        lo = np.broadcast_to(self.lo, val.shape).copy()
        if push is not None and self._n_force:
            lo[:, 0] = self.floor(push)
        ex = np.maximum(lo - val, val - self.hi)
        ex[np.outer(kappa[1:N] < 0.5, self.force_rows)] = -np.inf
        return max(0.0, float(ex.max())) if ex.size else 0.0
