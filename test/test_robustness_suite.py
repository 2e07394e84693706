"""The robustness suite (issue 12 item 8): its scenarios load against their surfaces, plants and
disturbances, and the pass / fail table judges each case by its target."""
from __future__ import annotations

import copy

from aphi.experiments import robustness as R
from aphi.scenario import list_scenarios, load_scenario, scenario_world

M = {"contact": {"losses": 0, "force_rmse_N": 0.107, "force_ss_error_N": 0.05},
     "tracking": {"slide_final_error_m": 0.01}, "body_collision": False, "feasibility": {"feasible": True},
     "constraints": {"thrust_applied_excess_N": 0.0, "thrust_excess_before_guard_max_N": 0.0}}


def test_the_suite_covers_the_issue_cases_and_every_scenario_loads():
    names = list_scenarios("robustness")
    for must in ("robust_hybrid_heading_30", "robust_hybrid_heading_m135", "robust_hybrid_incline_p15",
                 "robust_hybrid_incline_m15", "robust_hybrid_friction_15", "robust_hybrid_mass_115",
                 "robust_hybrid_com_2cm", "robust_hybrid_thrust_090", "robust_cascaded_gust_slide_away_2N",
                 "robust_impedance_mass_090", "robust_hybrid_gust_push_along_3N", "robust_hybrid_turbulence",
                 "robust_cascaded_reference", "robust_impedance_reference"):
        assert must in names
    for n in names:
        s = load_scenario(n)
        w = scenario_world(s)
        s.plant(), s.disturbances()
        assert s.in_world(w.wall).start_pose is not None  # all surface-frame tasks


def _verdicts(name, m, ref=None):
    return [r["verdict"] for r in R.judge(name, m, ref)]


def test_each_case_is_judged_by_its_targets():
    ref = copy.deepcopy(M)
    assert _verdicts("robust_hybrid_heading_90", M, ref) == ["pass", "pass", "pass"]
    off = copy.deepcopy(M)
    off["contact"]["force_rmse_N"] = 0.2
    assert _verdicts("robust_hybrid_heading_90", off, ref)[1] == "fail"
    infeasible = copy.deepcopy(M)
    infeasible["feasibility"]["feasible"] = False
    infeasible["tracking"]["slide_final_error_m"] = 0.5
    assert _verdicts("robust_hybrid_friction_15", infeasible) == ["pass", "n/a"]
    ss = copy.deepcopy(M)
    ss["contact"]["force_ss_error_N"] = -0.3
    assert _verdicts("robust_hybrid_mass_115", ss) == ["pass", "pass", "fail"]
    compliant = copy.deepcopy(M)
    compliant["tracking"]["slide_final_error_m"] = 0.12  # the cascaded controller yields along the wall
    own = copy.deepcopy(M)
    own["tracking"]["slide_final_error_m"] = 0.11
    assert _verdicts("robust_cascaded_mass_115", compliant, own) == ["pass", "fail", "pass"]  # no force reference
    compliant["tracking"]["slide_final_error_m"] = 0.17
    assert _verdicts("robust_impedance_mass_115", compliant, own) == ["pass", "fail", "fail"]
    assert _verdicts("robust_impedance_mass_115", compliant, None)[2] == "n/a"  # its reference did not run
    rows = R.evaluate({"robust_cascaded_reference": own, "robust_cascaded_mass_115": compliant}, {})
    assert [r["verdict"] for r in rows if r["scenario"] == "robust_cascaded_mass_115"] == ["pass", "fail", "fail"]
    crash = copy.deepcopy(M)
    crash["body_collision"] = True
    assert _verdicts("robust_hybrid_gust_slide_away_3N", crash) == ["fail", "pass"]
    rows = R.evaluate({"robust_hybrid_reference": M}, {"robust_hybrid_mass_090": "RuntimeError: x"})
    assert [r["verdict"] for r in rows] == ["fail", "pass", "pass"]
    assert "1 fail" in R.markdown(rows)


def test_every_case_runs_with_the_observer_off_and_on_side_by_side():
    assert R.run_labels(["robust_hybrid_mass_115"]) == ["robust_hybrid_mass_115", "robust_hybrid_mass_115_dob"]
    assert R.resolve("robust_hybrid_mass_115_dob", {"x": 1}) == ("robust_hybrid_mass_115",
                                                                 {"x": 1, "nmpc.disturbance_observer": True})
    assert R.resolve("robust_hybrid_mass_115", {}) == ("robust_hybrid_mass_115", {})
    slow = copy.deepcopy(M)
    slow["tracking"]["slide_final_error_m"] = 0.13
    rows = R.evaluate({"robust_hybrid_mass_115": slow, "robust_hybrid_mass_115_dob": M}, {})
    assert [(r["observer"], r["verdict"]) for r in rows if "slide" in r["target"]] == [("off", "fail"), ("on", "pass")]
    table = R.markdown(rows)
    assert "| robust_hybrid_mass_115 | slide final error <= 0.05 m | 0.13 | fail | 0.01 | pass |" in table
    assert "observer off: 2 pass, 1 fail" in table and "observer on: 3 pass, 0 fail" in table
