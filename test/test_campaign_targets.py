"""The campaign's judge (``evaluate_targets``) and exit status on synthetic metrics (no simulation)."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from aphi.experiments import campaign as C
from aphi.experiments import metrics as M

ALL = C.MAIN_ORDER + C.VARIANTS
DT = 0.004


def _passing(name: str) -> dict:
    """A metrics object of run ``name`` that meets every quality target."""
    controller, task = name.split("_")[:2]
    hybrid = controller == "hybrid"
    contact = {k: None for k in M.CONTACT_KEYS}
    contact.update(first_contact_s=11.39, contact_established_s=11.39, contact_established=True,
                   touchdown_bounces=0, touchdown_out_of_contact_s=0.0, touchdown_longest_spell_s=0.0,
                   touchdown_duration_s=0.0, impact_peak_N=20.0, losses=0, longest_loss_s=0.0, contact_flickers=0,
                   time_out_of_contact_s=0.0, mean_normal_force_N=3.9, expected_normal_force_N=4.0,
                   normal_force_ss_N=4.0, expected_normal_force_ss_N=4.0)
    if hybrid:
        contact.update(force_rmse_N=0.1, force_ss_error_N=0.01, force_overshoot_N=0.5,
                       force_overshoot_incl_touchdown_N=20.0, force_shortfall_push_N=0.0, force_shortfall_slide_N=0.0)
    return {
        "metrics_version": M.METRICS_VERSION, "scenario": name, "controller": controller, "task": task,
        "wall": "low", "mode": "inprocess", "seed": 0, "feedback": "estimated", "sim_time_s": 30.0,
        "wall_time_s": 5.0, "realtime_factor": 6.0, "deadline_misses": 0, "solver_failures": 0,
        "solve_time_ms": {"mean": 0.2, "median": 0.2, "p99": 0.4, "max": 1.0},
        "contact": contact,
        "tracking": {"position_rmse_m": 0.01, "slide_final_error_m": 0.01 if task == "slide" else None,
                     "attitude_max_deg": 2.0},
        "constraints": {"thrust_violation_max_N": 0.0, "thrust_rate_violation_max_Nps": 0.0,
                        "thrust_excess_before_guard_max_N": 0.0, "thrust_rate_excess_before_guard_max_Nps": 0.0,
                        "guard_steps": 0, "thrust_applied_excess_N": 0.0},
        "nmpc": {"N": 10, "T_st": 0.1, "T_s": DT, "thrust_max_N": 13.0},
        "counters": {"bound_guard": 0},
    }


def _rows(rows, scenario, target_part=""):
    return [r for r in rows if r["scenario"] == scenario and target_part in r["target"]]


def test_a_passing_campaign_has_no_failed_quality_target():
    by_name = {n: _passing(n) for n in ALL}
    rows = C.evaluate_targets(by_name, 100.0)
    assert not C.failed_quality_targets(rows)
    assert {r["scenario"] for r in rows} == set(ALL) | {"campaign"}
    for n in ALL:  # every run has its contact and bound targets
        assert _rows(rows, n, "contact established") and _rows(rows, n, "before the guard: thrust excess")
    assert _rows(rows, "hybrid_push_low", "force_ss_error_N")[0]["pass"] is True


@pytest.mark.parametrize("name, path, value, target", [
    ("hybrid_push_low", ("contact", "force_ss_error_N"), -0.2, "force_ss_error_N"),
    ("hybrid_push_high", ("contact", "force_overshoot_N"), 3.9, "force_overshoot_N"),
    ("cascaded_push_low", ("contact", "touchdown_longest_spell_s"), 0.256, "touchdown"),
    ("impedance_slide_high", ("contact", "losses"), 1, "0 losses"),
    ("cascaded_slide_low", ("contact", "mean_normal_force_N"), 2.9, "mean f_n"),
    ("hybrid_slide_high", ("tracking", "slide_final_error_m"), 0.2, "slide_final_error_m"),
    ("hybrid_slide_high_constrained", ("tracking", "attitude_max_deg"), 7.0, "attitude_max_deg"),
    ("hybrid_push_f10_n5", ("constraints", "guard_steps"), 3, "guard"),
])
def test_a_value_beyond_its_limit_fails_its_target(name, path, value, target):
    by_name = {n: _passing(n) for n in ALL}
    by_name[name][path[0]][path[1]] = value
    failed = C.failed_quality_targets(C.evaluate_targets(by_name, None))
    assert [(r["scenario"], target in r["target"]) for r in failed] == [(name, True)], failed


def test_touchdown_and_losses_of_the_horizon_study_are_reported_not_judged():
    by_name = {n: _passing(n) for n in ALL}
    by_name["hybrid_push_f10_n15"]["contact"].update(losses=6, touchdown_longest_spell_s=0.08)
    rows = C.evaluate_targets(by_name, None)
    assert not C.failed_quality_targets(rows)
    assert {r["pass"] for r in _rows(rows, "hybrid_push_f10_n15", "losses")} == {None}


def test_a_missing_or_failed_run_fails_every_target_it_would_have_had():
    by_name = {n: _passing(n) for n in ALL}
    complete = C.evaluate_targets(by_name, None)
    del by_name["hybrid_push_low"], by_name["cascaded_slide_high"]
    rows = C.evaluate_targets(by_name, None, names=ALL, errors={"cascaded_slide_high": "RuntimeError: boom"})
    for name, reason in (("hybrid_push_low", "run missing"), ("cascaded_slide_high", "run failed: RuntimeError: boom")):
        mine = _rows(rows, name)
        judged = [r for r in mine if r["kind"] == C.QUALITY]
        assert judged and all(r["pass"] is False and r["reason"].startswith(reason) for r in judged)
        expected = [r["target"] for r in _rows(complete, name) if r["kind"] == C.QUALITY]
        assert sorted(r["target"] for r in judged) == sorted(expected)  # none disappeared
    assert {r["scenario"] for r in C.failed_quality_targets(rows)} == {"hybrid_push_low", "cascaded_slide_high"}
    # errors alone name the run too
    assert _rows(C.evaluate_targets({}, None, errors={"hybrid_slide_low": "x"}), "hybrid_slide_low")


def test_a_run_that_never_touches_the_wall_fails_every_contact_target():
    """The contact block of a push that never reaches the wall, computed by the metrics module."""
    t = np.arange(0.0, 28.0, DT)
    phase = ["approach" if tk < 11.0 else ("push" if tk < 24.0 else "retract") for tk in t]
    f_ref = np.zeros((t.size, 3))
    f_ref[:, 1] = -4.0
    by_name = {n: _passing(n) for n in ALL}
    for name in ("hybrid_push_low", "cascaded_push_low"):
        by_name[name]["contact"] = M.contact_metrics(t, np.zeros((t.size, 3)), f_ref, phase, dt=DT,
                                                     has_force_reference=name.startswith("hybrid"))
    rows = C.evaluate_targets(by_name, None)
    for name in ("hybrid_push_low", "cascaded_push_low"):
        contact_rows = [r for r in _rows(rows, name) if "before the guard" not in r["target"]
                        and "guard" not in r["target"] and "applied" not in r["target"] and r["kind"] == C.QUALITY]
        assert len(contact_rows) >= 4
        assert all(r["pass"] is False and r["reason"].startswith("no contact") for r in contact_rows), contact_rows
        assert all(r["pass"] for r in _rows(rows, name, "before the guard"))  # bounds are still judged
    assert {r["scenario"] for r in C.failed_quality_targets(rows)} == {"hybrid_push_low", "cascaded_push_low"}


def test_a_guard_that_clamps_fails_the_bound_targets():
    """Applied commands clamped into the bounds (0 violations after the guard), solver command
    beyond them: the targets read the command before the guard and fail."""
    K = 100
    lo, hi = np.full((K, 6), -30.0), np.full((K, 6), 30.0)
    gamma_prev = np.full((K, 6), 5.0)
    u_solver = np.zeros((K, 6))
    u_solver[40, 2] = 80.0
    u = np.clip(u_solver, lo, hi)                      # what the guard applies
    gamma = gamma_prev + DT * u
    cons = M.constraint_metrics(gamma, u, lo, hi, 0.32, 13.0, gamma, u_solver=u_solver, gamma_prev=gamma_prev,
                                T_s=DT, guard_steps=1)
    assert cons["thrust_rate_violation_max_Nps"] == 0.0
    by_name = {n: _passing(n) for n in ALL}
    by_name["hybrid_slide_low"]["constraints"] = cons
    failed = C.failed_quality_targets(C.evaluate_targets(by_name, None))
    assert sorted(r["target"] for r in failed) == sorted([
        "bounds before the guard: thrust-rate excess <= 1e-6 N/s", "output guard never clamped (bound_guard = 0)"])
    by_name["hybrid_slide_low"]["constraints"]["thrust_rate_excess_before_guard_max_Nps"] = None
    failed = C.failed_quality_targets(C.evaluate_targets(by_name, None))
    assert any(r["reason"] == "not recorded" for r in failed)  # a missing pre-guard record fails too


def test_benchmark_targets_are_reported_but_do_not_fail_the_campaign():
    by_name = {n: _passing(n) for n in ALL}
    by_name["hybrid_slide_low"]["realtime_factor"] = 3.5
    by_name["hybrid_slide_low"]["deadline_misses"] = 4
    rows = C.evaluate_targets(by_name, 400.0)
    bench = [r for r in rows if r["kind"] == C.BENCHMARK and r["pass"] is False]
    assert {r["scenario"] for r in bench} == {"hybrid_slide_low", "campaign"} and len(bench) == 3
    assert not C.failed_quality_targets(rows)


# --------------------------------------------------------------------------- exit status and --reuse


def _store(out, name, m):
    d = out / "runs" / name
    d.mkdir(parents=True, exist_ok=True)
    (d / "metrics.json").write_text(json.dumps(m))


def test_campaign_exit_status_follows_the_quality_targets(tmp_path, capsys):
    names = ["hybrid_push_low", "cascaded_push_low"]
    for n in names:
        _store(tmp_path, n, _passing(n))
    argv = ["--reuse", "--scenarios", ",".join(names), "--out", str(tmp_path)]
    assert C.main(argv) == 0
    bad = _passing("cascaded_push_low")
    bad["contact"]["touchdown_longest_spell_s"] = 0.256
    _store(tmp_path, "cascaded_push_low", bad)
    assert C.main(argv) == 1
    assert "FAIL cascaded_push_low: touchdown" in capsys.readouterr().out
    assert C.main(argv + ["--no-fail"]) == 0
    targets = json.loads((tmp_path / "targets.json").read_text())
    assert any(r["pass"] is False and r["scenario"] == "cascaded_push_low" for r in targets)


@pytest.mark.parametrize("version", [None, M.METRICS_VERSION - 1])
def test_reuse_refuses_stale_or_unversioned_metrics(tmp_path, capsys, version):
    m = copy.deepcopy(_passing("hybrid_push_low"))
    if version is None:
        del m["metrics_version"]
    else:
        m["metrics_version"] = version
    _store(tmp_path, "hybrid_push_low", m)
    assert C.main(["--reuse", "--scenarios", "hybrid_push_low", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--reuse refused" in err and "metrics_version" in err and "hybrid_push_low" in err
    assert not (tmp_path / "targets.json").exists()
