"""The scenario files of issue 5: all 19 load, names and fields are checked, errors name things."""
import math
import re

import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_base.params import load_world
from aphi_control.core.nmpc_config import load_nmpc
from aphi.scenario import list_scenarios, load_scenario

EXPECTED = {f"{c}_{t}_{w}" for c in ("cascaded", "impedance", "hybrid", "admittance") for t in ("push", "slide")
            for w in ("low", "high")} | {
    "hybrid_slide_high_f3", "hybrid_slide_high_f2", "hybrid_slide_high_constrained", "hybrid_push_f10_n10",
    "hybrid_push_f10_n10_tst005", "hybrid_push_f10_n5", "hybrid_push_f10_n15",
    "hybrid_push_low_yaw_euler", "hybrid_push_low_yaw_quaternion", "admittance_push_low_step", "cascaded_push_low_step",
    # issue 13 items 3-4 (friction in the prediction, interaction constraints)
    "hybrid_slide_high_predictive", "impedance_slide_high_predictive", "hybrid_push_f10_n10_predictive",
    "hybrid_push_f10_n10_tst005_predictive", "hybrid_push_f10_n5_predictive", "hybrid_push_f10_n15_predictive"} | {
    # issue 13 items 1-2 (contact prediction + impact model; the fast approach with and without it)
    f"{s}_predictive" for s in ("hybrid_push_low", "hybrid_push_high", "hybrid_slide_low", "impedance_push_low",
                                "impedance_push_high", "impedance_slide_low", "hybrid_push_low_fast",
                                "impedance_push_low_fast")} | {"hybrid_push_low_fast", "impedance_push_low_fast"}
WALL_Y = 2.5


def test_the_scenarios_exist_and_load():
    assert set(list_scenarios()) == EXPECTED
    for name in EXPECTED:
        s = load_scenario(name)
        assert s.name == name
        m = re.fullmatch(r"(cascaded|impedance|hybrid|admittance)_(push|slide)_(low|high|f10)(_.+)?", name)
        assert m
        c, t, w = m.group(1), m.group(2), m.group(3)
        assert (s.controller, s.task) == (c, t)
        assert s.wall == (w if w != "f10" else "low")  # Fig. 4.4: "any" wall
        s.in_world(load_world(wall=s.wall).wall).trajectory()  # builds


def test_overrides_match_the_names():
    assert load_scenario("hybrid_slide_high_constrained").thrust_max_n == pytest.approx(6.1)
    assert load_scenario("hybrid_push_f10_n10_tst005").T_st == pytest.approx(0.05)
    assert load_scenario("hybrid_push_f10_n5").N == 5
    assert load_scenario("hybrid_push_f10_n15").N == 15
    for att in ("euler", "quaternion"):  # the yaw manoeuvre's twins differ by the attitude only
        s = load_scenario(f"hybrid_push_low_yaw_{att}")
        assert s.attitude == att and s.apply_overrides(load_nmpc(controller="hybrid")).attitude == att
        assert s.nmpc_parameters()["attitude"] == att
    assert load_scenario("hybrid_push_low").attitude is None
    nmpc = load_nmpc(controller="hybrid")
    slide = load_scenario("hybrid_slide_high_predictive")
    assert slide.weights == () and slide.apply_overrides(nmpc).friction_prediction  # Table 5.3, friction on
    for n in ("n10", "n10_tst005", "n5", "n15"):
        s = load_scenario(f"hybrid_push_f10_{n}_predictive")
        base = load_scenario(f"hybrid_push_f10_{n}")
        assert (s.N, s.T_st) == (base.N, base.T_st)
        ic = s.apply_overrides(nmpc).interaction
        assert ic.enabled and ic.normal_force_min_n < 10.0 < ic.normal_force_max_n
        assert s.nmpc_parameters()["interaction_constraints"]["enabled"] is True
    assert load_scenario("hybrid_push_f10_n10").force_reference_y_n == pytest.approx(-10.0)
    assert load_scenario("hybrid_slide_high_f3").force_reference_y_n == pytest.approx(-3.0)
    assert load_scenario("hybrid_slide_high_f2").force_reference_y_n == pytest.approx(-2.0)
    assert load_scenario("hybrid_slide_low").force_reference_y_n == pytest.approx(-4.0)
    for name in ("hybrid_push_low_predictive", "impedance_slide_low_predictive", "hybrid_push_low_fast_predictive"):
        s = load_scenario(name)  # issue 13: the options on, everything else the thesis run's
        cm = s.apply_overrides(load_nmpc(controller=s.controller)).contact_model
        assert (cm.prediction, cm.impact_model) == (True, "spring_damper")
        assert s.nmpc_parameters()["contact_prediction"] is True
        if "_fast" not in name:
            thesis = load_scenario(name.removesuffix("_predictive"))
            assert (s.waypoint_times_s, s.waypoint_positions_m, s.force_steps, s.phases) == (
                thesis.waypoint_times_s, thesis.waypoint_positions_m, thesis.force_steps, thesis.phases)
    assert load_scenario("hybrid_push_low_fast").predictive == ()


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_slow_approach_and_slide_of_one_metre(name):
    """The reference crosses the wall face at <= 0.05 m/s (SPEC section 3; the issue-13 fast approach
    ``*_fast*`` at 0.17 m/s); slides go 1 m along +x."""
    s = load_scenario(name)
    traj = s.in_world(load_world(wall=s.wall).wall).trajectory()
    ts = np.arange(0.0, s.duration_s, 0.002)
    y = np.array([traj.sample(t)[0][1] for t in ts])
    k = int(np.argmax(y >= WALL_Y))
    assert y[k] >= WALL_Y
    v = traj.sample(ts[k])[1][1]
    if "_fast" in name:
        assert v == pytest.approx(0.17, abs=0.005)
    else:
        assert 0.0 < v <= 0.05
    push = s.phase_interval("push")
    assert push[0] <= ts[k] <= push[1]
    if s.task == "slide":
        t0, t1 = s.phase_interval("slide")
        assert traj.sample(t1 - 1e-6)[0][0] - traj.sample(t0)[0][0] == pytest.approx(1.0)
    if s.controller == "hybrid":  # the y reference stays inside the contact switch's b = 0.15 m
        assert np.all(y[(ts >= push[0]) & (ts < push[1])] - WALL_Y <= 0.15)


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ConfigError) as e:
        load_scenario("hybrid_push_nowhere")
    msg = str(e.value)
    assert "hybrid_push_nowhere" in msg
    for name in EXPECTED:
        assert name in msg


def _write(tmp_path, name, text):
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return p


GOOD = """/**:
  ros__parameters:
    scenario:
      name: {name}
      controller: hybrid
      task: push
      wall: low
      duration: 10.0
      seed: 0
      waypoints:
        times: [0.0, 5.0]
        positions: [{positions}]
        yaws_deg: [0.0, 0.0]
      force_steps:
        times: [0.0]
        forces: [0.0, -4.0, 0.0]
      phases:
        names: [approach, {phase}]
        times: [0.0, 4.0]
      overrides:
        {override}
"""


def test_a_good_file_by_path(tmp_path):
    p = _write(tmp_path, "mine", GOOD.format(name="mine", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push",
                                                override="N: 8"))
    s = load_scenario(p)
    assert s.N == 8 and s.T_st is None and s.duration_s == 10.0


@pytest.mark.parametrize("positions, phase, override, key", [
    ("0, 0, 1.5,  0, 2.55", "push", "N: 8", "scenario.waypoints.positions"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "pushing", "N: 8", "scenario.phases.names[1]"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "N: 0", "scenario.overrides.N"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "horizon: 3", "scenario.overrides.horizon"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "weights:\n          force: [0.1, 0.1]", "scenario.overrides.weights.force"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "weights:\n          force: [0.1, -0.1, 0.1]",
     "scenario.overrides.weights.force[1]"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "weights:\n          impedance_error: [1, 1, 1]",
     "scenario.overrides.weights.impedance_error"),
    ("0, 0, 1.5,  0, 2.55, 1.5", "push", "weights: 3", "scenario.overrides.weights"),
])
def test_a_bad_field_is_named(tmp_path, positions, phase, override, key):
    p = _write(tmp_path, "bad", GOOD.format(name="bad", positions=positions, phase=phase, override=override))
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert e.value.key == key
    assert key in str(e.value)


def test_name_must_match_the_file(tmp_path):
    p = _write(tmp_path, "other", GOOD.format(name="mine", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push",
                                                 override="N: 8"))
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert e.value.key == "scenario.name"


def test_bad_controller_is_named(tmp_path):
    text = GOOD.format(name="c", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push", override="N: 8")
    p = _write(tmp_path, "c", text.replace("controller: hybrid", "controller: pid"))
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert e.value.key == "scenario.controller"
    assert "cascaded" in str(e.value)


def test_missing_seed_is_named(tmp_path):
    text = GOOD.format(name="s", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push", override="N: 8")
    p = _write(tmp_path, "s", text.replace("      seed: 0\n", ""))
    with pytest.raises(ConfigError) as e:  # no defaults outside config/: the seed is part of the scenario
        load_scenario(p)
    assert e.value.key == "scenario.seed"


@pytest.mark.parametrize("override, key, expected", [
    ("T_st: 0.001", "scenario.overrides.T_st", ">= T_s"),            # a cross-field rule, at apply time
    ("thrust_max: 150.0", "scenario.overrides.thrust_max", "(0, 100]"),  # the schema's bound of nmpc.thrust_max
    ("N: 250", "scenario.overrides.N", "[1, 200]"),                    # the schema's bound of nmpc.N
    # issue 13 (aphi.predictive_overrides): the options' cross-field rules, at apply time
    ("impact_model: spring_damper", "scenario.overrides.impact_model", "nmpc.contact_prediction is true"),
    ("interaction_constraints:\n          normal_force_min: 25.0",
     "scenario.overrides.interaction_constraints.normal_force_min", "below"),
    ("contact_model:\n          stiffnes: 1.0", "scenario.overrides.contact_model.stiffnes", "stiffness"),
])
def test_a_bad_override_names_the_scenario_file_and_key(tmp_path, override, key, expected):
    from aphi_control.core.nmpc_config import load_nmpc

    p = _write(tmp_path, "o", GOOD.format(name="o", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push",
                                              override=override))
    with pytest.raises(ConfigError) as e:
        load_scenario(p).apply_overrides(load_nmpc(controller="hybrid"))
    assert e.value.key == key and str(p) in str(e.value) and expected in str(e.value), str(e.value)


def test_apply_overrides_validates_again():
    """NmpcParams.with_overrides (the scenario path) re-validates: it used to replace fields unchecked."""
    from aphi_control.core.nmpc_config import load_nmpc

    n = load_nmpc(controller="hybrid")
    for bad, key in ((dict(N=0), "nmpc.N"), (dict(T_st=0.002), "nmpc.T_st"), (dict(qp_mode="fast"), "nmpc.qp_mode"),
                     (dict(weights=(1.0,) * 3), "nmpc.weights.hybrid"), (dict(N=10.0), "nmpc.N")):
        with pytest.raises(ConfigError) as e:
            n.with_overrides(**bad)
        assert e.value.key == key, (bad, str(e.value))
    assert n.with_overrides(N=5).N == 5 and n.with_overrides(N=5).weights == n.weights


def test_apply_overrides():
    from aphi_control.core.nmpc_config import load_nmpc

    n = load_scenario("hybrid_push_f10_n10_tst005").apply_overrides(load_nmpc(controller="hybrid"))
    assert (n.N, n.T_st) == (10, 0.05)
    c = load_scenario("hybrid_slide_high_constrained").apply_overrides(load_nmpc(controller="hybrid"))
    assert math.isclose(c.thrust_max_n, 6.1)


def test_weight_override_replaces_only_its_group(tmp_path):
    from aphi_control.core.nmpc_config import WEIGHT_GROUPS, load_nmpc

    base = load_nmpc(controller="hybrid")
    s = load_scenario("hybrid_slide_high_constrained")
    assert s.weights == (("position", (0.3, 0.1, 0.3)), ("force", (1e-4, 1e-4, 1e-4)))
    n = s.apply_overrides(base)
    groups = WEIGHT_GROUPS["hybrid"]
    for g, vals in (("position", (0.3, 0.1, 0.3)), ("force", (1e-4, 1e-4, 1e-4))):
        i = 3 * groups.index(g)
        assert n.weights[i:i + 3] == vals
    untouched = [k for g in groups if g not in ("position", "force")
                 for k in range(3 * groups.index(g), 3 * groups.index(g) + 3)]
    assert [n.weights[k] for k in untouched] == [base.weights[k] for k in untouched]
    assert s.nmpc_parameters() == {"controller": "hybrid", "thrust_max": 6.1,
                                   "weights": {"hybrid": {"position": [0.3, 0.1, 0.3],
                                                          "force": [1e-4, 1e-4, 1e-4]}}}
    assert load_scenario("hybrid_push_low").apply_overrides(base) is base  # nothing to override
    with pytest.raises(ConfigError) as e:  # the weights belong to the scenario's controller
        s.apply_overrides(load_nmpc(controller="cascaded"))
    assert e.value.key == "scenario.overrides.weights"
    p = _write(tmp_path, "w", GOOD.format(name="w", positions="0, 0, 1.5,  0, 2.55, 1.5", phase="push",
                                              override="weights:\n          attitude: [2, 2, 0.5]"))
    assert load_scenario(p).weights == (("attitude", (2.0, 2.0, 0.5)),)
