"""The campaign targets of the contact prediction and the impact model (issue 13, items 1-2).

A ``*_predictive`` run of these: ``impact_peak_N`` <= 8 N (<= 15 N on the fast approach, ``_fast``
in the name), out of contact after the first touch (touchdown plus the contact phases after
establishment) <= 10 ms (< 119 ms on the fast approach), 0 losses.  The first-contact delay
against the thesis twin (<= 0.5 s) needs both runs: it is in the README table, not judged here.
"""
from __future__ import annotations

IMPACT_MAX_N = 8.0
FAST_IMPACT_MAX_N = 15.0
OUT_OF_CONTACT_MAX_S = 0.010
FAST_OUT_OF_CONTACT_MAX_S = 0.119
OWN = {f"{s}_predictive" for s in ("hybrid_push_low", "hybrid_push_high", "hybrid_slide_low", "impedance_push_low",
                                   "impedance_push_high", "impedance_slide_low", "hybrid_push_low_fast",
                                   "impedance_push_low_fast")}
"""The scenarios of this module (the friction helper's ``*_predictive`` runs carry their own targets)."""


def out_of_contact_after_first_touch_s(m: dict) -> float | None:
    """Touchdown out-of-contact time + the time out of contact after establishment (s; None: no contact)."""
    c = m["contact"]
    if c.get("touchdown_out_of_contact_s") is None:
        return None
    return float(c["touchdown_out_of_contact_s"]) + float(c.get("time_out_of_contact_s") or 0.0)


def specs(name: str, quality: str) -> list:
    """Campaign target specs (label, kind, needs_contact, fn) of an issue-13 run (empty for others)."""
    if name not in OWN:
        return []
    fast = "_fast" in name
    imp, out = (FAST_IMPACT_MAX_N, FAST_OUT_OF_CONTACT_MAX_S) if fast else (IMPACT_MAX_N, OUT_OF_CONTACT_MAX_S)
    return [
        (f"contact prediction: impact_peak_N <= {imp:g}", quality, True, lambda m: (m["contact"]["impact_peak_N"], imp)),
        (f"contact prediction: out of contact after the first touch {'<' if fast else '<='} {out * 1e3:g} ms",
         quality, True, lambda m: (out_of_contact_after_first_touch_s(m), out,
                                   (lambda v: v is not None and (v < out if fast else v <= out + 1e-9))(
                                       out_of_contact_after_first_touch_s(m)))),
        ("contact prediction: 0 losses", quality, True, lambda m: (m["contact"]["losses"], 0)),
    ]
