"""Golden regression: a shortened push on the low wall per controller against stored metrics.

Each run (16 s simulated, ground-truth feedback so the check isolates controller + simulator
from the estimator's tuning; seed 0) approaches the wall faster than the full scenarios (to
y = 2.35 m in 4 s, then a quintic to 2.55 m at t = 10 s: contact at about 7.7 s at about
0.055 m/s) and pushes until t = 16 s (cascaded / impedance: the desired y then goes on to
3.17 m by t = 13 s).  Compared with test/data/regression_push_low.json within:

- contact.first_contact_s            +- 0.05 s
- contact.losses                     equal
- contact.mean_normal_force_N        +- 0.10 N
- contact.force_ss_error_N           +- 0.05 N       (hybrid; null otherwise)
- contact.force_rmse_N               +- 0.05 N       (hybrid; null otherwise)
- contact.force_overshoot_N          +- 0.50 N       (hybrid; null otherwise)
- tracking.position_rmse_m           +- 25 % or 2 mm, whichever is larger
- tracking.attitude_max_deg          +- 0.3 deg
- solver_failures                    equal
- constraints.*_violation_*          exactly 0

Timing-dependent values (solve times, deadline misses, real-time factor) are not compared.
Regenerate the stored file with ``APHI_UPDATE_GOLDEN=1 pytest test/test_regression.py``.
"""
import json
import os
from dataclasses import replace
from pathlib import Path

import pytest

from aphi.experiments.metrics import compute_metrics
from aphi.experiments.loop import build_closed_loop
from aphi.scenario import load_scenario

GOLDEN = Path(__file__).parent / "data" / "regression_push_low.json"
CONTROLLERS = ("cascaded", "impedance", "hybrid")
DURATION = 16.0
Z = 1.5


def short_push(controller: str):
    s = load_scenario(f"{controller}_push_low")
    times = [0.0, 4.0, 10.0]
    pos = [(0.0, 0.0, Z), (0.0, 2.35, Z), (0.0, 2.55, Z)]
    if controller != "hybrid":
        times.append(13.0)
        pos.append((0.0, 3.17, Z))
    return replace(s, name=f"{controller}_push_low_short", duration_s=DURATION, waypoint_times_s=tuple(times),
                   waypoint_positions_m=tuple(pos), waypoint_yaws_deg=tuple(0.0 for _ in times),
                   phases=((0.0, "approach"), (7.0, "push")))


def run(controller: str) -> dict:
    s = short_push(controller)
    loop, robot, nmpc = build_closed_loop(s, seed=0, truth=True)
    log = loop.run(s.duration_s)
    return compute_metrics(log, s, nmpc=nmpc, robot=robot, mode="inprocess", feedback="truth", seed=0)


KEYS = ("first_contact_s", "losses", "mean_normal_force_N", "force_ss_error_N", "force_rmse_N",
        "force_overshoot_N", "position_rmse_m", "attitude_max_deg", "solver_failures")


def _pick(m: dict) -> dict:
    c, tr = m["contact"], m["tracking"]
    return {"first_contact_s": c["first_contact_s"], "losses": c["losses"],
            "mean_normal_force_N": c["mean_normal_force_N"], "force_ss_error_N": c["force_ss_error_N"],
            "force_rmse_N": c["force_rmse_N"], "force_overshoot_N": c["force_overshoot_N"],
            "position_rmse_m": tr["position_rmse_m"], "attitude_max_deg": tr["attitude_max_deg"],
            "solver_failures": m["solver_failures"]}


@pytest.fixture(scope="module")
def golden():
    if os.environ.get("APHI_UPDATE_GOLDEN"):
        data = {c: _pick(run(c)) for c in CONTROLLERS}
        GOLDEN.write_text(json.dumps(data, indent=2) + "\n")
    return json.loads(GOLDEN.read_text())


def _close(a, b, tol):
    if a is None or b is None:
        return a is None and b is None
    return abs(a - b) <= tol


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_short_push_matches_stored_metrics(controller, golden):
    m = run(controller)
    got, ref = _pick(m), golden[controller]
    assert _close(got["first_contact_s"], ref["first_contact_s"], 0.05), (got, ref)
    assert got["losses"] == ref["losses"]
    assert _close(got["mean_normal_force_N"], ref["mean_normal_force_N"], 0.10), (got, ref)
    assert _close(got["force_ss_error_N"], ref["force_ss_error_N"], 0.05), (got, ref)
    assert _close(got["force_rmse_N"], ref["force_rmse_N"], 0.05), (got, ref)
    assert _close(got["force_overshoot_N"], ref["force_overshoot_N"], 0.50), (got, ref)
    tol = max(0.25 * ref["position_rmse_m"], 0.002)
    assert _close(got["position_rmse_m"], ref["position_rmse_m"], tol), (got, ref)
    assert _close(got["attitude_max_deg"], ref["attitude_max_deg"], 0.3), (got, ref)
    assert got["solver_failures"] == ref["solver_failures"]
    assert m["constraints"]["thrust_violation_max_N"] == 0.0
    assert m["constraints"]["thrust_rate_violation_max_Nps"] == 0.0
    if controller == "hybrid":  # the push itself works: about -4 N at the end
        assert abs(m["contact"]["force_ss_error_N"]) < 0.2
