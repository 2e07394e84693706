"""The hybrid controller's contact-mode switch (Section 3.4.3).

kappa = 1 (contact mode) when |f_c| > a AND |e_n| <= b, else 0 (free flight); e_n is the
normal position error n . (p - p_r), n = R_S e_y the surface normal in F_W.  With
``hysteresis`` h > 0 an active contact is kept until |f_c| < a - h (0 reproduces the thesis).
"""
from __future__ import annotations

import math

import numpy as np

from aphi_control.core.nmpc_config import ContactSwitchParams
from aphi_control.core.state import is_plain_vector


class ContactModeSwitch:
    """Stateful kappa in {0, 1}; ``use_normal_error=False`` drops the |e_n| <= b condition."""

    def __init__(self, params: ContactSwitchParams, R_S: np.ndarray | None = None,
                 use_normal_error: bool = True) -> None:
        self.params = params
        R = np.eye(3) if R_S is None else np.asarray(R_S, dtype=float)
        self.normal_world = R @ np.array([0.0, 1.0, 0.0])
        self.use_normal_error = use_normal_error
        self.kappa = 0
        self.switches = 0

    def reset(self) -> None:
        self.kappa = 0
        self.switches = 0

    def update(self, f_contact_surface: np.ndarray, p_world_ee: np.ndarray, p_ref_world: np.ndarray) -> int:
        """New kappa from the measured contact force (N, F_S) and the normal position error."""
        if _FLOAT_DOTS and is_plain_vector(f_contact_surface, 3) and is_plain_vector(p_world_ee, 3) \
                and is_plain_vector(p_ref_world, 3):
            f_norm, e_n = self._norm_and_error_floats(f_contact_surface, p_world_ee, p_ref_world)
        else:
            f_norm, e_n = self._norm_and_error(f_contact_surface, p_world_ee, p_ref_world)
        if not math.isfinite(f_norm):
            return self.kappa  # hold the mode on a bad sample
        threshold = self.params.force_threshold_n
        if self.kappa == 1:
            threshold -= self.params.hysteresis_n
        in_contact = f_norm > threshold
        if self.use_normal_error:
            in_contact = in_contact and abs(e_n) <= self.params.normal_error_threshold_m
        new = 1 if in_contact else 0
        if new != self.kappa:
            self.switches += 1
        self.kappa = new
        return new

    def _norm_and_error(self, f_contact_surface, p_world_ee, p_ref_world) -> tuple[float, float]:
        """(|f_c|, e_n = n . (p - p_r)) through numpy: ndarray.dot, numpy's dot of two vectors
        (DOUBLE_dot, its BLAS ddot), as ``f @ f`` computes it, without the matmul ufunc's dispatch."""
        f = np.asarray(f_contact_surface, dtype=float)
        f_norm = math.sqrt(float(f.dot(f)))
        if not self.use_normal_error:
            return f_norm, 0.0
        return f_norm, float(self.normal_world.dot(np.asarray(p_world_ee) - np.asarray(p_ref_world)))

    def _norm_and_error_floats(self, f_contact_surface, p_world_ee, p_ref_world) -> tuple[float, float]:
        """:meth:`_norm_and_error` of three float vectors (3,) in Python floats: numpy's ddot of
        three elements is the sum of the products in order (:data:`_FLOAT_DOTS`), the same floats."""
        f0, f1, f2 = f_contact_surface.tolist()
        f_norm = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        if not self.use_normal_error:
            return f_norm, 0.0
        p0, p1, p2 = p_world_ee.tolist()
        r0, r1, r2 = p_ref_world.tolist()
        n0, n1, n2 = self.normal_world.tolist()
        return f_norm, n0 * (p0 - r0) + n1 * (p1 - r1) + n2 * (p2 - r2)


def _dots_match_numpy() -> bool:
    """Whether numpy's dot of two (3,) float vectors equals the sum of their products in order
    (Python floats) on fixed random vectors of several scales (numpy's bundled BLAS ddot; another
    BLAS may sum differently: then the switch keeps numpy's dot)."""
    rng = np.random.default_rng(20261218)
    for _ in range(500):
        a, b = rng.normal(size=3) * rng.choice((1e-3, 1.0, 1e3)), rng.normal(size=3)
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        if float(a.dot(a)) != a0 * a0 + a1 * a1 + a2 * a2 or float(b.dot(a)) != b0 * a0 + b1 * a1 + b2 * a2:
            return False
    return True


_FLOAT_DOTS = _dots_match_numpy()
"""The switch computes its two dot products in Python floats (checked at import against numpy)."""
