"""``python -m aphi.experiments.admittance_report CASCADED_DIR ADMITTANCE_DIR``: the predictive
admittance against the cascaded controller on the same scenarios (issue 14).

Both folders are campaign outputs (``runs/<scenario>/{metrics.json,series.npz}``); each
``admittance_<task>_<wall>`` run is paired with ``cascaded_<task>_<wall>``.  Per run, from ground
truth (f_n = -f_c,y, contact from the first touch as in :mod:`aphi.experiments.metrics`):

- losses, touchdown out-of-contact time and longest spell (metrics.json);
- steady force: normal_force_ss_N against the admittance equilibrium expected_normal_force_ss_N
  (K d over the last 2 s of the push), in %;
- settling after the reference step: the desired normal position's last change inside the push
  phase ends at t_ref (17 s in the thesis scenarios); settling = the time after t_ref from which
  |f_n - f_ss| stays <= 2 % f_ss up to one horizon (N T_st) before the end of the push phase (the
  NMPC previews the retract or the slide over its horizon); f_ss = normal_force_ss_N;
- force overshoot over the compliance: max (f_n - f_exp) from the start of that change to the end
  of the push (N, >= 0), f_exp = K d + D d' + M d'' the force of the desired admittance with the
  tip at the wall (:func:`aphi.experiments.metrics.expected_normal_force`): the admittance's own
  transient during the reference change is not an overshoot; impact peak (metrics.json);
- bounds before the guard: thrust and thrust-rate excess of the solver's u_0 (metrics.json).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from aphi.experiments.metrics import NORMAL_AXIS, expected_normal_force

SETTLING_BAND_REL = 0.02
"""The settling band, relative to the steady force."""
MOVING_MPS = 1e-4
"""A desired normal speed above this is a reference change (m/s)."""


def reference_change(t: np.ndarray, p_des_normal: np.ndarray, push: np.ndarray) -> tuple[float, float] | None:
    """(start, end) of the last change of the desired normal position inside the push phase (s)."""
    v = np.abs(np.gradient(np.asarray(p_des_normal, dtype=float), t))
    moving = np.flatnonzero(push & (v > MOVING_MPS))
    if not moving.size:
        return None
    end = moving[-1]
    start = end
    while start > 0 and push[start - 1] and v[start - 1] > MOVING_MPS:
        start -= 1
    return float(t[start]), float(t[end])


def settling_time(t: np.ndarray, f_n: np.ndarray, t_ref: float, t_end: float, f_ss: float,
                  band_rel: float = SETTLING_BAND_REL) -> float | None:
    """Time after ``t_ref`` from which |f_n - f_ss| <= band_rel f_ss holds up to ``t_end`` (s);
    None if it never holds."""
    w = (t >= t_ref - 1e-9) & (t <= t_end + 1e-9)
    idx = np.flatnonzero(w)
    out = np.abs(f_n[idx] - f_ss) > band_rel * abs(f_ss)
    if out[-1]:
        return None
    last_out = np.flatnonzero(out)
    return 0.0 if not last_out.size else float(t[idx[last_out[-1] + 1]] - t_ref)


def run_row(run_dir: Path) -> dict:
    """The comparison values of one run folder (see the module doc)."""
    m = json.loads((run_dir / "metrics.json").read_text())
    s = np.load(run_dir / "series.npz")
    t = s["t"]
    f_n = -s["f_contact_truth"][:, NORMAL_AXIS]
    names = [str(n) for n in s["phase_names"]]
    push = np.array([names[c] == "push" for c in s["phase_codes"]], dtype=bool)
    c, cons = m["contact"], m["constraints"]
    f_ss, f_eq = c["normal_force_ss_N"], c["expected_normal_force_ss_N"]
    row = {"run": run_dir.name, "losses": c["losses"], "touchdown_out_s": c["touchdown_out_of_contact_s"],
           "touchdown_longest_s": c["touchdown_longest_spell_s"], "impact_peak_N": c["impact_peak_N"],
           "f_ss_N": f_ss, "f_eq_N": f_eq,
           "ss_error_pct": None if f_ss is None or not f_eq else 100.0 * (f_ss - f_eq) / f_eq,
           "thrust_excess_N": cons["thrust_excess_before_guard_max_N"],
           "rate_excess_Nps": cons["thrust_rate_excess_before_guard_max_Nps"],
           "settling_s": None, "overshoot_N": None}
    change = reference_change(t, s["p_des"][:, NORMAL_AXIS], push)
    if change is not None and f_ss is not None:
        horizon = m["nmpc"]["N"] * m["nmpc"]["T_st"]
        t_end = float(t[np.flatnonzero(push)[-1]]) - horizon
        row["settling_s"] = settling_time(t, f_n, change[1], t_end, f_ss)
        f_exp = expected_normal_force(t, s["p_des"][:, NORMAL_AXIS], c["wall_normal_m"], tuple(c["compliance_MDK"]))
        after = (t >= change[0]) & push
        row["overshoot_N"] = max(0.0, float(np.max(f_n[after] - f_exp[after])))
    return row


def _fmt(v, spec=".3f"):
    return "-" if v is None else format(v, spec) if isinstance(v, float) else str(v)


COLUMNS = ("run", "losses", "touchdown_out_s", "touchdown_longest_s", "impact_peak_N", "f_ss_N", "f_eq_N",
           "ss_error_pct", "settling_s", "overshoot_N", "thrust_excess_N", "rate_excess_Nps")


def table(rows: list[dict]) -> str:
    lines = ["  ".join(f"{c:>14}" for c in COLUMNS)]
    lines += ["  ".join(f"{_fmt(r[c]):>14}" for c in COLUMNS) for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aphi.experiments.admittance_report", description=__doc__.splitlines()[0])
    ap.add_argument("cascaded_dir", type=Path, help="campaign output holding runs/cascaded_*")
    ap.add_argument("admittance_dir", type=Path, help="campaign output holding runs/admittance_*")
    ap.add_argument("--json", metavar="FILE", help="write the rows to FILE")
    args = ap.parse_args(argv)
    rows = []
    for d in sorted((args.admittance_dir / "runs").glob("admittance_*")):
        twin = args.cascaded_dir / "runs" / d.name.replace("admittance_", "cascaded_", 1)
        for run in (twin, d):
            if (run / "metrics.json").is_file():
                rows.append(run_row(run))
            else:
                print(f"admittance_report: {run} has no metrics.json", file=sys.stderr)
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
