"""The contact-mode switch's two dot products in Python floats equal numpy's (the same kappa)."""
from __future__ import annotations

import numpy as np

from aphi_control.core import contact_mode
from aphi_control.core.contact_mode import ContactModeSwitch
from aphi_control.core.nmpc_config import load_nmpc


def test_float_dots_equal_numpy_and_switch_alike():
    assert contact_mode._FLOAT_DOTS  # numpy's bundled OpenBLAS sums three products in order
    params = load_nmpc(controller="hybrid").contact_switch
    R_S = np.array([[0.866, -0.5, 0.0], [0.5, 0.866, 0.0], [0.0, 0.0, 1.0]])
    a, b = ContactModeSwitch(params, R_S), ContactModeSwitch(params, R_S)
    rng = np.random.default_rng(3)
    kappas = []
    for k in range(400):
        f = rng.normal(size=3) * (0.2 + 3.0 * (k // 100 % 2)) if k != 50 else np.array([np.nan, 0.0, 0.0])
        p, r = rng.normal(size=3) * 1e-2, rng.normal(size=3) * 1e-2
        assert a._norm_and_error_floats(f, p, r) == b._norm_and_error(f, p, r) or k == 50
        kappas.append(a.update(f, p, r))
        b.kappa = b.update(f.tolist(), list(p), list(r))  # lists: numpy's dots
    assert b.kappa == a.kappa and a.switches == b.switches >= 2 and set(kappas) == {0, 1}
