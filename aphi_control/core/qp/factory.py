"""The one place that picks a QP solver by name (the solvers import :mod:`.ocp_qp`, never this)."""
from __future__ import annotations

from aphi_base.errors import ConfigError
from aphi_control.core.qp.ocp_qp import KINDS, QpSolver


def make_qp_solver(kind: str, N: int, nx: int, nu: int, idxbx, ng: int = 0,
                   **options) -> QpSolver:
    """Build a QP solver: ``kind`` ``"direct"`` (HPIPM C API, the fast path; extra option
    ``build`` = ``"auto"``/``"avx2"``/``"generic"``) or ``"conic"`` (``casadi.conic('hpipm')``
    baseline).  Raises ConfigError on an unknown kind or option."""
    if kind == "direct":
        from aphi_control.core.qp.hpipm_direct import HpipmDirectSolver
        return HpipmDirectSolver(N, nx, nu, idxbx, ng, **options)
    if kind == "conic":
        from aphi_control.core.qp.conic import CasadiConicSolver
        return CasadiConicSolver(N, nx, nu, idxbx, ng, **options)
    raise ConfigError("make_qp_solver", "kind", kind, f"one of {', '.join(KINDS)}")
