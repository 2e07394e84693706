"""The robustness suite's pass / fail table (``aphi campaign --suite robustness``; issue 12 targets).

Each case is a scenario of config/scenarios/robustness/ named ``robust_<controller>_<case>``; its
targets follow from the case:

- ``heading_*``: 0 losses, force RMSE within 10 % of ``robust_hybrid_reference`` (the thesis low
  wall), slide final error <= 5 cm;
- ``incline_*``, ``friction_*``: 0 losses; slide final error <= 5 cm where the feasibility check
  says feasible (else reported, not judged).  These cases set ``feasibility: {on_infeasible:
  limit_push}`` (aphi/push_limit.py): a push the rotors cannot hold there is flown at 0.9 of the
  largest feasible one, so the run is judged as feasible and its row says so;
- ``mass_*``, ``com_*``, ``thrust_*``, gusts up to 2 N, ``turbulence``: 0 losses, slide final error
  <= 5 cm and, for the hybrid controller, |force_ss_error_N| <= 0.1 (the issue asks these with the
  disturbance observer on; without it they are judged as they are and the gap is the result);
- gusts of 3 N: no body collision, no bound violation (applied thrusts and the solver's command
  before the guard within the bounds).

The cascaded and impedance controllers are compliant along the wall by design (the admittance /
impedance K = 6 N/m of Tables 5.1-5.2 yields to the slide's friction): on the undisturbed thesis wall
their slide ends 0.114 m and 0.066 m short (``robust_<controller>_reference``, the thesis runs'
numbers), so the 5 cm target fails there before any disturbance.  Their cases keep that row as the
issue writes it and add one that isolates what the case itself costs: the slide final error
within 5 cm of their own reference's (same observer setting).

Every case runs twice, with the disturbance observer off (run ``<case>``: the configured
``nmpc.disturbance_observer``) and on (run ``<case>_dob``: ``-p nmpc.disturbance_observer:=true`` over
the campaign's own ``-p``); the heading cases are compared with the reference of the same setting.
The table puts the two side by side, so the gap the observer closes is one row.

Writes ``robustness.json`` and ``robustness.md`` (the table) beside the campaign's summary files.
"""
from __future__ import annotations

import json
from pathlib import Path

from aphi.experiments.results import write_json

REFERENCE = "robust_hybrid_reference"
HEADING_RMSE_REL = 0.10
SLIDE_FINAL_MAX_M = 0.05
FORCE_SS_MAX_N = 0.1
BOUND_TOL = 1e-6
DOB_SUFFIX = "_dob"
"""Run label suffix of a case with the disturbance observer on."""
DOB_KEY = "nmpc.disturbance_observer"


def run_labels(names: list[str]) -> list[str]:
    """Both runs of each case: ``<case>`` (observer as configured, off by default) and ``<case>_dob``."""
    return [label for n in names for label in (n, n + DOB_SUFFIX)]


def resolve(label: str, flat: dict) -> tuple[str, dict]:
    """(scenario name, -p overrides) of a run label: ``<case>_dob`` is ``<case>`` with the observer on."""
    if label.endswith(DOB_SUFFIX):
        return label[:-len(DOB_SUFFIX)], {**flat, DOB_KEY: True}
    return label, flat


def case_of(name: str) -> tuple[str, str]:
    """(controller, case) of ``robust_<controller>_<case>`` (a ``_dob`` run label: of its case)."""
    if name.endswith(DOB_SUFFIX):
        name = name[:-len(DOB_SUFFIX)]
    parts = name.split("_", 2)
    return (parts[1], parts[2]) if len(parts) == 3 and parts[0] == "robust" else ("?", name)


def _row(name: str, target: str, value, ok: bool | None) -> dict:
    return {"scenario": name, "target": target, "value": value,
            "verdict": "n/a" if ok is None else ("pass" if ok else "fail")}


def _slide(name, m, judged: bool = True) -> dict:
    v = m["tracking"].get("slide_final_error_m")
    limited = m.get("feasibility", {}).get("push_limited")  # aphi/push_limit.py: said in the row
    note = "" if not limited else f" (push limited {limited['requested_N']:.2f} -> {limited['flown_N']:.2f} N)"
    return _row(name, f"slide final error <= {SLIDE_FINAL_MAX_M} m{note}", v,
                None if not judged else (v is not None and v <= SLIDE_FINAL_MAX_M))


def _losses(name, m) -> dict:
    v = m["contact"].get("losses")
    return _row(name, "0 contact losses", v, v == 0)


def _bounds(name, m) -> list[dict]:
    c = m["constraints"]
    excess = max(c.get("thrust_applied_excess_N") or 0.0, c.get("thrust_excess_before_guard_max_N") or 0.0)
    return [_row(name, "no body collision", m["body_collision"], not m["body_collision"]),
            _row(name, f"no bound violation (thrust excess <= {BOUND_TOL:g} N)", excess, excess <= BOUND_TOL)]


def _beyond_reference(name, m, ref, controller) -> dict:
    """The compliant controllers' slide error beyond their own reference run's (see module doc)."""
    v, r0 = m["tracking"].get("slide_final_error_m"), (ref or {}).get("tracking", {}).get("slide_final_error_m")
    d = None if v is None or r0 is None else v - r0
    return _row(name, f"slide final error within {SLIDE_FINAL_MAX_M} m of robust_{controller}_reference's", d,
                None if d is None else d <= SLIDE_FINAL_MAX_M)


def judge(name: str, m: dict, ref: dict | None) -> list[dict]:
    """The rows of one case; ``ref``: the metrics of ``robust_<controller>_reference`` (same observer
    setting; None when it did not run)."""
    controller, case = case_of(name)
    if case == "reference":
        return [_losses(name, m), _slide(name, m)]
    if case.startswith("heading"):
        rmse, r0 = m["contact"].get("force_rmse_N"), (ref or {}).get("contact", {}).get("force_rmse_N")
        ok = None if r0 is None or rmse is None else abs(rmse - r0) <= HEADING_RMSE_REL * r0
        return [_losses(name, m), _row(name, f"force RMSE within 10 % of {REFERENCE}'s (same observer setting)",
                                       rmse, ok),
                _slide(name, m)]
    if case.startswith(("incline", "friction")):
        feasible = bool(m.get("feasibility", {}).get("feasible"))
        return [_losses(name, m), _slide(name, m, judged=feasible)]
    if "_3N" in case:
        return _bounds(name, m)
    rows = [_losses(name, m), _slide(name, m)]
    if controller in ("cascaded", "impedance"):
        rows.append(_beyond_reference(name, m, ref, controller))
    if controller == "hybrid":
        v = m["contact"].get("force_ss_error_N")
        rows.append(_row(name, f"|force_ss_error_N| <= {FORCE_SS_MAX_N}", v, v is not None and abs(v) <= FORCE_SS_MAX_N))
    return rows


def evaluate(by_name: dict, errors: dict) -> list[dict]:
    """Every row of the suite (a failed run: one 'fail' row with its error); each row's ``observer``
    is 'on' for a ``_dob`` run, else 'off'."""
    rows: list[dict] = []
    for name in sorted(set(by_name) | set(errors)):
        on = name.endswith(DOB_SUFFIX)
        if name in errors:
            new = [_row(name, "the run completes", errors[name], False)]
        else:
            ref = f"robust_{case_of(name)[0]}_reference"
            new = judge(name, by_name[name], by_name.get(ref + DOB_SUFFIX if on else ref))
        rows += [{**r, "observer": "on" if on else "off"} for r in new]
    return rows


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def markdown(rows: list[dict]) -> str:
    """The table: one line per case and target, the observer off and on side by side ('-': not run)."""
    lines = ["# Robustness suite", "", "| scenario | target | observer off | verdict | observer on | verdict |",
             "|---|---|---|---|---|---|"]
    table: dict = {}
    for r in rows:
        case = r["scenario"][:-len(DOB_SUFFIX)] if r.get("observer") == "on" else r["scenario"]
        table.setdefault((case, r["target"]), {})[r.get("observer", "off")] = r
    for (case, target), by in table.items():
        cells = []
        for setting in ("off", "on"):
            r = by.get(setting)
            cells += ["-", "-"] if r is None else [_fmt(r["value"]), r["verdict"]]
        lines.append(f"| {case} | {target} | " + " | ".join(cells) + " |")
    out = lines + [""]
    for setting in ("off", "on"):
        sel = [r for r in rows if r.get("observer", "off") == setting]
        n_pass = sum(r["verdict"] == "pass" for r in sel)
        n_fail = sum(r["verdict"] == "fail" for r in sel)
        out.append(f"observer {setting}: {n_pass} pass, {n_fail} fail, {len(sel) - n_pass - n_fail} not judged")
    return "\n".join(out + [""])


def write(out: Path, results: dict, errors: dict) -> list[dict]:
    """robustness.json and robustness.md of the suite's results; the rows."""
    rows = evaluate(results, errors)
    write_json(rows, out / "robustness.json")
    (out / "robustness.md").write_text(markdown(rows))
    return rows


def load_rows(out: Path) -> list[dict]:
    return json.loads((out / "robustness.json").read_text())
