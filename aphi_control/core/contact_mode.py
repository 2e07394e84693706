"""The hybrid controller's contact-mode switch (Section 3.4.3).

kappa = 1 (contact mode) when |f_c| > a AND |e_n| <= b, else 0 (free flight); e_n is the
normal position error n . (p - p_r), n = R_S e_y the surface normal in F_W.  With
``hysteresis`` h > 0 an active contact is kept until |f_c| < a - h (0 reproduces the thesis).
"""
from __future__ import annotations

import math

import numpy as np

from aphi_control.core.nmpc_config import ContactSwitchParams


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
        f = np.asarray(f_contact_surface, dtype=float)
        # ndarray.dot: numpy's dot of two vectors (DOUBLE_dot, its BLAS ddot), as f @ f computes
        # it, without the matmul ufunc's dispatch
        f_norm = math.sqrt(float(f.dot(f)))
        if not math.isfinite(f_norm):
            return self.kappa  # hold the mode on a bad sample
        threshold = self.params.force_threshold_n
        if self.kappa == 1:
            threshold -= self.params.hysteresis_n
        in_contact = f_norm > threshold
        if self.use_normal_error:
            e_n = float(self.normal_world.dot(np.asarray(p_world_ee) - np.asarray(p_ref_world)))
            in_contact = in_contact and abs(e_n) <= self.params.normal_error_threshold_m
        new = 1 if in_contact else 0
        if new != self.kappa:
            self.switches += 1
        self.kappa = new
        return new
