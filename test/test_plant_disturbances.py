"""Plant-model mismatch, disturbances and -p overrides (issue 12, items 3-5): the simulator core's
behaviour, and >= 1,000 malformed plant / disturbance blocks and -p values each a ConfigError
naming the key."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aphi_base.config_reader import load_ros_parameters
from aphi_base.errors import ConfigError
from aphi_base.params import load_robot, load_sensors, load_world
from aphi_sim.core.plant import DisturbanceParams, Disturbances, PlantParams, plant_robot
from aphi_sim.core.simulator import Simulator
from aphi import overrides
from aphi.scenario import scenario_dir, scenario_from_params

SETTINGS = settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SCENARIO = load_ros_parameters(scenario_dir() / "hybrid_push_low.yaml")
IDENTITY = PlantParams(1.0, 1.0, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0)


def test_identity_plant_is_the_model_itself_and_a_scaled_one_only_changes_the_simulated_robot():
    robot = load_robot()
    assert plant_robot(robot, IDENTITY) is robot
    p = PlantParams(1.15, 0.9, (0.02, 0.0, 0.0), 0.9, 1.1, 0.05)
    r = plant_robot(robot, p)
    assert r.mass_kg == pytest.approx(1.15 * robot.mass_kg)
    assert r.inertia_kgm2[0] == pytest.approx(0.9 * robot.inertia_kgm2[0])
    assert r.rotors.thrust_coefficient == pytest.approx(0.9 * robot.rotors.thrust_coefficient)
    assert r.rotors.thrust_to_drag_m == pytest.approx(robot.rotors.thrust_to_drag_m * 1.1 / 0.9)
    assert r.esc.time_constant_s == 0.05 and robot.mass_kg == load_robot().mass_kg


def test_profiles_step_gust_and_seeded_turbulence():
    p = DisturbanceParams(("step", "gust"), (1.0, 2.0), (1.0, 2.0), ((1.0, 0.0, 0.0), (0.0, 2.0, 0.0)), 0.5)
    d = Disturbances(p, 0.001, seed=0)
    assert np.allclose(d.force(0.5), 0.0) and np.allclose(d.force(1.5), [1.0, 0.0, 0.0])
    assert np.allclose(d.force(3.0), [0.0, 2.0, 0.0])          # the gust's peak at mid-duration
    assert np.allclose(d.force(2.5), [0.0, 1.0, 0.0])          # 1 - cos: half at a quarter
    assert np.allclose(d.force(4.0), 0.0)
    turb = DisturbanceParams(("turbulence",), (0.0,), (100.0,), ((0.5, 0.5, 0.5),), 0.5)
    a = np.array([Disturbances(turb, 0.001, seed=3).force(k * 0.001) for k in range(1)])
    d1, d2 = Disturbances(turb, 0.001, seed=3), Disturbances(turb, 0.001, seed=3)
    x = np.array([d1.force(k * 0.001) for k in range(60000)])
    y = np.array([d2.force(k * 0.001) for k in range(60000)])
    assert np.array_equal(x, y) and a.shape == (1, 3)            # seeded: the same run, the same wind
    assert np.std(x, axis=0) == pytest.approx([0.5, 0.5, 0.5], rel=0.25)


def test_a_step_force_accelerates_the_hovering_body_by_f_over_m():
    robot, world, sensors = load_robot(), load_world(), load_sensors().noiseless()
    p = DisturbanceParams(("step",), (0.0,), (1.0,), ((0.0, 0.0, 1.0),), 0.5)
    sim = Simulator(robot, world, sensors, seed=0, disturbances=p)
    sim.reset(0)
    for _ in range(100):
        out = sim.step(sim.hover_speed_hz)
    assert out.truth.v_world_body[2] == pytest.approx(0.1 * 1.0 / robot.mass_kg, rel=0.02)
    assert np.allclose(out.truth.f_disturbance_world, [0.0, 0.0, 1.0])
    plain = Simulator(robot, world, sensors, seed=0)
    assert plain.reset(0).truth.f_disturbance_world is None       # no disturbances: nothing recorded


def test_a_heavier_plant_sinks_at_the_model_hover_speeds():
    robot, world, sensors = load_robot(), load_world(), load_sensors().noiseless()
    model = Simulator(robot, world, sensors, seed=0)
    heavy = Simulator(plant_robot(robot, PlantParams(1.15, 1.0, (0.0, 0.0, 0.0), 1.0, 1.0, 0.0)), world, sensors)
    heavy.reset(0)
    for _ in range(200):
        out = heavy.step(model.hover_speed_hz)
    g = robot.gravity_mps2
    assert out.truth.v_world_body[2] == pytest.approx(-0.2 * g * (1 - 1 / 1.15), rel=0.05)


def _scenario_with(block: str, values: dict) -> dict:
    p = copy.deepcopy(SCENARIO)
    p["scenario"][block] = values
    return p


_PLANT_BAD = st.one_of(
    st.tuples(st.sampled_from(["mass_scale", "inertia_scale", "thrust_coefficient_scale", "drag_coefficient_scale"]),
              st.one_of(st.floats(max_value=0.0), st.floats(min_value=3.001), st.just(math.nan), st.text(max_size=3))),
    st.tuples(st.just("com_offset_m"), st.one_of(st.lists(st.floats(-0.1, 0.1), max_size=2),
                                                 st.lists(st.floats(0.2001, 5.0), min_size=3, max_size=3))),
    st.tuples(st.just("esc_time_constant_s"), st.floats(max_value=-1e-9)),
    st.tuples(st.sampled_from(["mass", "colour", "scale"]), st.floats(0.5, 2.0)),
)


@SETTINGS
@given(_PLANT_BAD)
def test_a_malformed_plant_block_is_a_config_error_naming_the_key(bad):
    key, value = bad
    with pytest.raises(ConfigError) as e:
        scenario_from_params(_scenario_with("plant", {key: value}), "s.yaml")
    assert e.value.key.startswith(f"scenario.plant.{key}")


_DIST_BAD = st.one_of(
    st.fixed_dictionaries({"kinds": st.lists(st.sampled_from(["wind", "Gust", ""]), min_size=1, max_size=3)}),
    st.integers(1, 3).flatmap(lambda n: st.fixed_dictionaries({
        "kinds": st.just(["step"] * n), "start_s": st.lists(st.floats(0, 10), min_size=n + 1, max_size=n + 2),
        "duration_s": st.just([1.0] * n), "forces_N": st.just([0.0] * (3 * n))})),
    st.integers(1, 3).flatmap(lambda n: st.fixed_dictionaries({
        "kinds": st.just(["gust"] * n), "start_s": st.just([1.0] * n),
        "duration_s": st.lists(st.floats(max_value=0.0), min_size=n, max_size=n), "forces_N": st.just([1.0] * (3 * n))})),
    st.integers(1, 3).flatmap(lambda n: st.fixed_dictionaries({
        "kinds": st.just(["turbulence"] * n), "start_s": st.just([1.0] * n), "duration_s": st.just([1.0] * n),
        "forces_N": st.lists(st.floats(-20.0, -0.001), min_size=3 * n, max_size=3 * n)})),
    st.fixed_dictionaries({"kinds": st.just(["step"]), "start_s": st.just([0.0]), "duration_s": st.just([1.0]),
                           "forces_N": st.lists(st.floats(-1, 1), min_size=0, max_size=2)}),
)


@SETTINGS
@given(_DIST_BAD)
def test_a_malformed_disturbance_block_is_a_config_error_naming_the_key(bad):
    with pytest.raises(ConfigError) as e:
        scenario_from_params(_scenario_with("disturbances", bad), "s.yaml")
    assert e.value.key.startswith("scenario.disturbances.")


_P_BAD = st.one_of(
    st.tuples(st.just("nmpc.N"), st.one_of(st.text("abc", min_size=1, max_size=3), st.integers(max_value=0))),
    st.tuples(st.just("robot.mass"), st.one_of(st.floats(max_value=0.0), st.text("xyz", min_size=1, max_size=3))),
    st.tuples(st.just("world.surfaces.high.friction"), st.floats(-100.0, -0.001)),
    st.tuples(st.sampled_from(["nmpc.nope", "foo.bar", "world.surfaces", "world.wall"]), st.integers(0, 9)),
    st.tuples(st.just("plant.mass_scale"), st.floats(3.01, 1e6)),
)


@SETTINGS
@given(_P_BAD)
def test_a_bad_p_value_is_a_config_error_naming_it(bad):
    key, value = bad
    with pytest.raises(ConfigError) as e:
        overrides.parse([f"{key}:={value}"])
    assert e.value.key == key


def test_p_scenario_and_config_overrides_reach_the_loaders_and_the_metrics():
    from aphi_base.params import load_world as lw
    from aphi.scenario import load_scenario, scenario_world

    try:
        flat = overrides.from_args(["world.surfaces.high.friction:=0.5", "scenario.wall:=high",
                                    "scenario.plant.mass_scale:=1.1"], ["hybrid_push_low"])
        assert lw().with_wall("high").wall.friction == 0.5
        sc = load_scenario("hybrid_push_low")
        assert sc.wall == "high" and sc.plant().mass_scale == 1.1 and scenario_world(sc).wall.friction == 0.5
        assert overrides.active() == flat and overrides.node_parameters(flat) == {"world.surfaces.high.friction": 0.5}
        with pytest.raises(ConfigError) as e:
            overrides.from_args(["scenario.wall:=nowhere"], ["hybrid_push_low"])
        assert e.value.key == "scenario.wall"
        assert overrides.active() == {}  # a rejected set leaves none installed
    finally:
        overrides.install({})
    assert lw().with_wall("high").wall.friction == 1.0


def test_feasibility_reproduces_the_level_push_limit_and_follows_plant_friction_and_wind():
    import dataclasses

    from aphi_control.core.nmpc_config import load_nmpc
    from aphi import feasibility as F
    from aphi.scenario import load_scenario

    robot = load_robot()
    sc = load_scenario("hybrid_push_low")
    nmpc = load_nmpc(controller="hybrid")
    base = F.for_scenario(sc, robot, nmpc, None)
    assert base["feasible"] and base["push_max_level_N"] == pytest.approx(7.8, abs=0.15)  # thesis Section 5
    heavy = dataclasses.replace(sc, sim_blocks=(("plant", (("mass_scale", 1.15),)),))
    assert F.for_scenario(heavy, robot, nmpc, None)["push_max_level_N"] < base["push_max_level_N"]
    windy = dataclasses.replace(sc, sim_blocks=(("disturbances", (
        ("kinds", ("step",)), ("start_s", (0.0,)), ("duration_s", (1.0,)), ("forces_N", (8.0, 0.0, 0.0)))),))
    assert not F.for_scenario(windy, robot, nmpc, None)["feasible"]
    slide_high = load_scenario("hybrid_slide_high")
    r = F.for_scenario(slide_high, robot, slide_high.apply_overrides(load_nmpc(controller="hybrid")), None)
    assert r["friction"] == 1.0 and r["push_max_level_N"] < base["push_max_level_N"]
