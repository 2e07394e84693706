"""The scenario option ``feasibility: {on_infeasible: limit_push}`` (aphi/push_limit.py, issue 12):
a hybrid push the rotors cannot hold on its surface is flown at the margin of the largest feasible
one, recorded and printed; a feasible task, a task without the block and the thesis scenarios are
flown as written; a bad block is a ConfigError naming its key."""
from __future__ import annotations

import copy
import dataclasses

import pytest

from aphi_base.config_reader import load_ros_parameters
from aphi_base.errors import ConfigError
from aphi_base.params import load_robot
from aphi_control.core.nmpc_config import load_nmpc
from aphi import push_limit
from aphi import feasibility
from aphi.scenario import load_scenario, scenario_dir, scenario_from_params

SLIDE = load_ros_parameters(scenario_dir() / "hybrid_slide_low.yaml")


def _with_block(block: dict, **scenario) -> dict:
    p = copy.deepcopy(SLIDE)
    p["scenario"].update({"feasibility": block, **scenario})
    return p


def _report(sc) -> dict:
    return feasibility.for_scenario(sc, load_robot(), sc.apply_overrides(load_nmpc(controller=sc.controller)), None)


def test_an_infeasible_slide_is_flown_at_the_margin_of_the_largest_feasible_push():
    sc = load_scenario("robust_hybrid_friction_15")  # mu 1.5, a 4 N push: infeasible as written
    assert sc.push_requested_n == pytest.approx(4.0)
    r = _report(sc)
    assert r["feasible"]
    assert -sc.force_reference_y_n == pytest.approx(0.8 * r["push_max_level_N"], rel=1e-12)
    assert 1.0 < -sc.force_reference_y_n < 1.5  # the check finds 1.54 N at most on this wall
    assert [t for t, _ in sc.force_steps] == [0.0, 32.0]  # the steps' times are kept
    assert push_limit.summary(sc) == {"requested_N": 4.0, "flown_N": -sc.force_reference_y_n, "push_margin": 0.8}
    assert f"from 4.00 N to {-sc.force_reference_y_n:.2f} N" in push_limit.text(sc)


def test_a_feasible_task_and_the_thesis_scenarios_are_flown_as_written():
    sc = load_scenario("robust_hybrid_friction_03")  # the block, but feasible: nothing limited
    assert sc.push_limit.on_infeasible == "limit_push" and sc.push_requested_n is None
    assert sc.force_reference_y_n == -4.0 and push_limit.summary(sc) is None
    thesis = load_scenario("hybrid_slide_high")  # infeasible at level attitude, no block: flown as written
    assert thesis.push_limit is None and thesis.force_reference_y_n == -4.0
    assert not _report(thesis)["feasible"]


def test_limited_scales_each_step_deeper_than_the_limit_and_keeps_its_direction():
    sc = scenario_from_params(_with_block({"on_infeasible": "limit_push", "push_margin": 0.5}), "s.yaml")
    sc = dataclasses.replace(sc, force_steps=((0.0, (0.0, 0.0, 0.0)), (5.0, (0.4, -4.0, 0.0)), (9.0, (0.0, -0.5, 0.0))))
    out = push_limit.limited(sc, {"feasible": False, "push_max_level_N": 2.0})
    assert out.force_steps == ((0.0, (0.0, 0.0, 0.0)), (5.0, (0.1, -1.0, 0.0)), (9.0, (0.0, -0.5, 0.0)))
    assert out.push_requested_n == 4.0
    assert push_limit.limited(sc, {"feasible": True, "push_max_level_N": 2.0}) is sc


@pytest.mark.parametrize("block, scenario, key", [
    ({"on_infeasible": "shrug"}, {}, "scenario.feasibility.on_infeasible"),
    ({"push_margin": 1.5}, {}, "scenario.feasibility.push_margin"),
    ({"push_margin": 0.0}, {}, "scenario.feasibility.push_margin"),
    ({"margin": 0.9}, {}, "scenario.feasibility.margin"),
    ({"on_infeasible": "limit_push"}, {"controller": "impedance"}, "scenario.feasibility.on_infeasible"),
    ({"on_infeasible": "limit_push"}, {"frame": "world"}, "scenario.feasibility.on_infeasible"),
])
def test_a_bad_block_names_its_key(block, scenario, key):
    with pytest.raises(ConfigError) as e:
        scenario_from_params(_with_block(block, **scenario), "s.yaml")
    assert e.value.key == key
