"""The predictive admittance's per-step state fill in the fused RTI step (issue 14, step time).

On the direct path the ``admittance`` controller's contact force (measured, or held:
:mod:`~aphi_control.core.held_force`), its admittance update
(:meth:`~aphi_control.core.admittance.Admittance.update`, exact ZOH by T_s) and x_hat's f_c, dp,
dp_dot are computed by the kernel's input check (``aphi_rti_prepare`` in rti_kernel.c) instead of
Python: the same IEEE operations in the same order, the matrix-vector products by numpy's own
dgemv (:mod:`~aphi_control.core.qp.numpy_blas`), so the closed loop is bit for bit the same
(test/test_fused_admittance.py).  The admittance's ``state`` (3, 3) is advanced in place, so
:class:`~aphi_control.core.admittance.Admittance` stays the one state (reset included).

Not bound (the Python fill stays) without the kernel, without numpy's dgemv, or with an R_S or
normal projector that numpy would not multiply as a C-contiguous matrix.
"""
from __future__ import annotations

import numpy as np

from aphi_control.core.admittance import Admittance
from aphi_control.core.held_force import HeldForce
from aphi_control.core.qp.numpy_blas import numpy_dgemv_address
from aphi_control.core.qp.rti_kernel import KernelAdmittance, RtiKernel
from aphi_control.core.state_layout import StateLayout


def bind(kernel: RtiKernel | None, layout: StateLayout, admittance: Admittance | None, held: HeldForce | None,
         P_normal: np.ndarray | None, T_s: float) -> bool:
    """Bind the fill into ``kernel`` (True), or leave it to Python (False: see the module doc).

    ``P_normal`` (3, 3): x's f_c = P_normal f (``contact_force_state: normal``), None: f itself;
    ``T_s`` (s) the step of the admittance update."""
    if kernel is None or admittance is None or not layout.has_force:
        return False
    gemv = numpy_dgemv_address()
    matrices = [admittance.R_S] + ([] if P_normal is None else [P_normal])
    if held is not None:
        matrices.append(held.kernel_constants()[0])
    if gemv is None or not all(m.dtype == np.float64 and m.flags.c_contiguous for m in matrices):
        return False
    consts = KernelAdmittance(
        fc_offset=layout.FC.start, dp_offset=layout.DP.start, dv_offset=layout.DV.start,
        coefficients=admittance.coefficients(T_s), R_S=admittance.R_S, P_normal=P_normal,
        held=None if held is None else held.kernel_constants())
    kernel.bind_admittance(consts, admittance.state, gemv)
    return True
