"""The campaign targets of the predictive admittance runs (issue 14).

An ``admittance_*`` run of :data:`OWN`: out of contact after the first touch (touchdown plus the
contact phases after establishment) <= 50 ms, 0 losses, and the steady normal force
(``normal_force_ss_N``) within 2 % of the admittance equilibrium M dp'' + D dp' + K dp = R_S f_c
(``expected_normal_force_ss_N``, K d with the tip at the wall).  The settling after the reference
step and the comparison with the cascaded twin need the series of both runs:
``python -m aphi.experiments.admittance_report`` (docs/ADMITTANCE.md).
"""
from __future__ import annotations

from aphi.experiments.contact_targets import out_of_contact_after_first_touch_s

OUT_OF_CONTACT_MAX_S = 0.050
STEADY_FORCE_REL = 0.02
OWN = {f"admittance_{s}" for s in ("push_low", "push_high", "slide_low", "slide_high", "push_low_step")}
"""The scenarios of this module."""


def steady_force_error_rel(m: dict) -> float | None:
    """|f_ss - f_eq| / f_eq of a run (None: not recorded)."""
    c = m["contact"]
    f_ss, f_eq = c.get("normal_force_ss_N"), c.get("expected_normal_force_ss_N")
    return None if f_ss is None or not f_eq else abs(f_ss - f_eq) / abs(f_eq)


def specs(name: str, quality: str) -> list:
    """Campaign target specs (label, kind, needs_contact, fn) of a predictive admittance run (empty for others)."""
    if name not in OWN:
        return []
    out = OUT_OF_CONTACT_MAX_S
    return [
        (f"admittance: out of contact after the first touch <= {out * 1e3:g} ms", quality, True,
         lambda m: (out_of_contact_after_first_touch_s(m), out)),
        ("admittance: 0 losses", quality, True, lambda m: (m["contact"]["losses"], 0)),
        (f"admittance: steady force within {STEADY_FORCE_REL:.0%} of the admittance equilibrium", quality, True,
         lambda m: (steady_force_error_rel(m), STEADY_FORCE_REL)),
    ]
