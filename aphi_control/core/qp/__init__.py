"""Structured OCP QP layer of the RTI solver (pure core: no rclpy, no ROS messages).

- :mod:`.ocp_qp`: :class:`OcpQp` data, :class:`QpSolution` and the :class:`QpSolver` interface.
- :mod:`.factory`: :func:`make_qp_solver` (``"direct"`` or ``"conic"``).
- :mod:`.hpipm_direct`: HPIPM's C API called through a small cached C extension (fast path).
- :mod:`.rti_kernel`: the whole RTI step of the direct path (linearisation call, QP vectors,
  solve, update, output guard, shift) in one C call around the two compiled functions.
- :mod:`.conic`: ``casadi.conic('hpipm')`` with the same interface (baseline/reference).
- :mod:`.vendor`: finds, and vendors once, the AVX2 or generic BLASFEO/HPIPM build.

Importing this package loads neither casadi nor a C extension; solvers do on construction.
"""
from aphi_control.core.qp.ocp_qp import (
    KINDS,
    MODES,
    OcpQp,
    QpSolution,
    QpSolver,
    QpStatus,
)
from aphi_control.core.qp.factory import make_qp_solver


def __getattr__(name):
    # vendor is imported lazily so that ``python -m aphi_control.core.qp.vendor`` runs cleanly
    if name in ("HpipmBuild", "find_hpipm"):
        from aphi_control.core.qp import vendor

        return getattr(vendor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "KINDS",
    "MODES",
    "HpipmBuild",
    "OcpQp",
    "QpSolution",
    "QpSolver",
    "QpStatus",
    "find_hpipm",
    "make_qp_solver",
]
