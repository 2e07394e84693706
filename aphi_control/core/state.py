"""Body (CoM) state <-> end-effector state conversions.

The estimator works on the body: p_world_body, v_world_body (F_W), R_world_body, omega_body (F_B).
The NMPC's linear states are those of the end-effector tip (Section 2.1.1):
    p_world_ee = p_world_body + R o_BE,    v_world_ee = v_world_body + R (omega x o_BE).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aphi_base.rotation import matrix_to_euler, quat_to_matrix


def all_finite(a: np.ndarray) -> bool:
    """``np.isfinite(a).all()`` of a numeric array (a 1-D one through Python floats: the same
    answer without a ufunc and a reduction per call)."""
    if a.ndim == 1 and a.dtype.kind == "f":
        return all(map(math.isfinite, a.tolist()))
    return bool(np.isfinite(a).all())


def _all_finite_values(values) -> bool:
    """Whether every element of every item of ``values`` (arrays or array-likes) is finite (the
    1-D float arrays' elements through one pass over their Python floats)."""
    floats = []
    for v in values:
        if type(v) is np.ndarray and v.ndim == 1 and v.dtype.kind == "f":
            floats += v.tolist()
        elif not all_finite(v if isinstance(v, np.ndarray) else np.asarray(v)):
            return False
    return all(map(math.isfinite, floats))


@dataclass
class ControllerInput:
    """What a controller is fed each step (all finite unless ``valid`` is False)."""

    t: float
    """Time of the estimate (s)."""
    p_world_ee: np.ndarray
    """End-effector position in F_W (m), (3,)."""
    v_world_ee: np.ndarray
    """End-effector velocity in F_W (m/s), (3,)."""
    eta: np.ndarray
    """ZYX Euler angles [roll, pitch, yaw] of F_B (rad), (3,)."""
    omega_body: np.ndarray
    """Angular velocity in F_B (rad/s), (3,)."""
    f_contact_surface: np.ndarray
    """Measured contact force on the robot in F_S (N), (3,)."""
    valid: bool = True
    """False if the estimator flagged the estimate invalid."""
    q_world_body: np.ndarray | None = None
    """The attitude as a unit quaternion [w, x, y, z] (F_B in F_W), (4,), when the producer had it
    (the quaternion-attitude NMPC uses it; None: built from ``eta``)."""

    def is_finite(self) -> bool:
        """Whether every element of the five vectors is finite."""
        return _all_finite_values((self.p_world_ee, self.v_world_ee, self.eta, self.omega_body, self.f_contact_surface))


def ee_from_body(p_world_body, v_world_body, R_world_body, omega_body, o_body_ee):
    """(p_world_ee, v_world_ee) from the body state; arrays (3,), R (3, 3)."""
    R = np.asarray(R_world_body, dtype=float)
    o = np.asarray(o_body_ee, dtype=float)
    p = np.asarray(p_world_body, dtype=float) + R @ o
    w0, w1, w2 = np.asarray(omega_body, dtype=float).tolist()
    o0, o1, o2 = o.tolist()  # omega x o_BE, the products and differences of np.cross (its floats)
    v = np.asarray(v_world_body, dtype=float) + R @ np.array((w1 * o2 - w2 * o1, w2 * o0 - w0 * o2, w0 * o1 - w1 * o0))
    return p, v


def controller_input_from_body(t, p_world_body, v_world_body, q_world_body, omega_body, f_contact_surface,
                               o_body_ee, valid: bool = True, R_world_body=None) -> ControllerInput:
    """Build a :class:`ControllerInput` from a body-frame estimate (q = [w, x, y, z]);
    ``R_world_body``: ``quat_to_matrix(q_world_body)`` when the caller has it already."""
    R = quat_to_matrix(q_world_body) if R_world_body is None else R_world_body
    p, v = ee_from_body(p_world_body, v_world_body, R, omega_body, o_body_ee)
    q = np.asarray(q_world_body, dtype=float)
    if q is q_world_body and q.ndim == 1:  # a float vector: np.linalg.norm's sqrt(x.dot(x)), the same float
        norm = math.sqrt(q.dot(q))
    else:
        norm = np.linalg.norm(q_world_body)
    return ControllerInput(t=float(t), p_world_ee=p, v_world_ee=v, eta=matrix_to_euler(R),
                           omega_body=np.array(omega_body, dtype=float),
                           f_contact_surface=np.array(f_contact_surface, dtype=float), valid=valid,
                           q_world_body=q / norm)


def is_plain_vector(a, n: int) -> bool:
    """Whether ``a`` is a C-contiguous float64 ndarray of shape (n,) (what the kernel reads)."""
    return type(a) is np.ndarray and a.shape == (n,) and a.dtype == np.float64 and a.flags.c_contiguous


def controller_input_with_attitude(t, p_world_body, v_world_body, q_world_body, omega_body, f_contact_surface,
                                   o_body_ee, valid: bool = True, kernel=None) -> tuple[ControllerInput, np.ndarray]:
    """(:func:`controller_input_from_body`, R_world_body (3, 3) = ``quat_to_matrix(q_world_body)``):
    the same values; through ``kernel`` (an :class:`~aphi_control.core.eskf_kernel.EskfKernel`,
    or None) when the vectors are float arrays of their shapes, ``omega_body`` and
    ``f_contact_surface`` then used as given (the caller passes arrays of its own)."""
    k = kernel
    plain = is_plain_vector
    if k is not None and plain(q_world_body, 4) and plain(p_world_body, 3) and plain(v_world_body, 3) \
            and plain(omega_body, 3) and plain(o_body_ee, 3) and plain(f_contact_surface, 3):
        out = k.input_from_body(q_world_body, p_world_body, v_world_body, omega_body, o_body_ee)
        if out is not None:
            return ControllerInput(t=float(t), p_world_ee=out[9:12], v_world_ee=out[12:15], eta=out[15:18],
                                   omega_body=omega_body, f_contact_surface=f_contact_surface, valid=valid,
                                   q_world_body=out[18:22]), out[0:9].reshape(3, 3)
    R = quat_to_matrix(q_world_body)
    return controller_input_from_body(t, p_world_body, v_world_body, q_world_body, omega_body, f_contact_surface,
                                      o_body_ee, valid=valid, R_world_body=R), R
