"""General planar surfaces (issue 12, items 1 and 2): world.surfaces.NAME, R_S, the scene, the
surface-frame tasks, and the errors of malformed surfaces (>= 1,000 hypothesis inputs)."""
from __future__ import annotations

import copy
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aphi_base.config_reader import load_ros_parameters
from aphi_base.errors import ConfigError
from aphi_base.params import load_robot, load_world, surface_from_params, world_from_params
from aphi_base.surface import MAX_INCLINATION_DEG
from aphi_sim.core import mjcf
from aphi.scenario import load_scenario

CONFIG = Path(__file__).resolve().parents[1] / "config"
WORLD = load_ros_parameters(CONFIG / "world.yaml")
SETTINGS = settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _with_surface(name: str, **keys) -> dict:
    p = copy.deepcopy(WORLD)
    surf = dict(p["world"]["surfaces"]["low"])
    surf.update(keys)
    p["world"]["surfaces"][name] = surf
    p["world"]["wall"] = name
    return p


def _heading_surface(heading_deg: float, incline_deg: float = 0.0) -> dict:
    """A wall whose normal points at ``heading_deg`` from +y_W, leaning ``incline_deg`` (normal down)."""
    h, i = math.radians(heading_deg), math.radians(incline_deg)
    normal = [-math.sin(h) * math.cos(i), math.cos(h) * math.cos(i), -math.sin(i)]
    tangent = [math.cos(h), math.sin(h), 0.0]
    return dict(point=[1.0, 2.0, 1.5], normal=normal, tangent=tangent, friction=0.3)


def test_thesis_walls_are_the_identity_exactly():
    w = load_world()
    assert [s.name for s in w.walls][:2] == ["low", "high"]
    for s in w.walls[:2]:
        assert s.is_identity and s.R_S == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        assert s.point_m == (0.0, 2.5, 1.5) and s.heading_rad == 0.0
    assert (w.walls[0].friction, w.walls[1].friction) == (0.1, 1.0)
    assert not w.with_wall("heading_90").wall.is_identity


@SETTINGS
@given(st.floats(-180.0, 180.0), st.floats(-MAX_INCLINATION_DEG, MAX_INCLINATION_DEG))
def test_R_S_is_a_rotation_with_the_normal_as_y_S(heading, incline):
    s = world_from_params(_with_surface("any", **_heading_surface(heading, incline))).wall
    R = s.R_world_surface
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R[:, 1], _heading_surface(heading, incline)["normal"], atol=1e-12)
    assert s.inclination_deg == pytest.approx(incline, abs=1e-9)


_BAD = st.one_of(
    st.tuples(st.just("normal"), st.floats(0.0, 0.999).map(lambda k: [0.0, k, 0.0])),          # too short / zero
    st.tuples(st.just("normal"), st.floats(1.001, 1e6).map(lambda k: [0.0, k, 0.0])),          # too long
    st.tuples(st.just("normal"), st.floats(MAX_INCLINATION_DEG + 0.01, 90.0).map(               # too steep
        lambda a: [0.0, math.cos(math.radians(a)), -math.sin(math.radians(a))])),
    st.tuples(st.just("tangent"), st.floats(-1e3, 1e3).map(lambda k: [0.0, k, 0.0])),          # parallel / zero
    st.tuples(st.just("friction"), st.floats(-1e6, -1e-9)),                                   # negative
)


@SETTINGS
@given(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8), _BAD)
def test_a_malformed_surface_is_a_config_error_naming_it(name, bad):
    key, value = bad
    params = _with_surface(name, **{key: value})
    with pytest.raises(ConfigError) as e:
        world_from_params(params, "world.yaml")
    assert e.value.key == f"world.surfaces.{name}.{key}"
    with pytest.raises(ConfigError) as e:  # the nodes' reader says the same
        surface_from_params(params, "node")
    assert e.value.key == f"world.surfaces.{name}.{key}"


def test_missing_unknown_and_unselected_surface_keys_are_named():
    p = _with_surface("north", colour="red")
    with pytest.raises(ConfigError, match="world.surfaces.north.colour"):
        world_from_params(p)
    p = copy.deepcopy(WORLD)
    p["world"]["surfaces"]["north"] = {"point": [0, 0, 0], "normal": [0, 1, 0]}
    with pytest.raises(ConfigError) as e:
        world_from_params(p)
    assert e.value.key.startswith("world.surfaces.north.")
    p = copy.deepcopy(WORLD)
    p["world"]["wall"] = "nowhere"
    with pytest.raises(ConfigError) as e:
        world_from_params(p)
    assert e.value.key == "world.wall"


@pytest.mark.parametrize("heading,incline", [(90.0, 0.0), (-37.0, 15.0), (150.0, -15.0)])
def test_the_scene_puts_the_wall_face_on_the_surface(heading, incline):
    w = world_from_params(_with_surface("any", **_heading_surface(heading, incline)))
    s = w.wall
    model = mjcf.load_model(load_robot(), w)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = model.geom(mjcf.WALL_GEOM).id
    R = data.geom_xmat[g].reshape(3, 3)
    assert np.allclose(R, s.R_world_surface, atol=1e-9)
    face = data.geom_xpos[g] - R[:, 1] * model.geom_size[g][1]
    assert s.normal_distance(face) == pytest.approx(0.0, abs=1e-9)  # the face is the plane through point
    bottom = data.geom_xpos[g] - R[:, 2] * model.geom_size[g][2]
    assert bottom[2] == pytest.approx(0.0, abs=1e-9)                # standing on the floor


def test_surface_frame_scenario_follows_the_surface():
    sc = load_scenario("hybrid_slide_low")
    assert sc.frame == "surface"
    w = world_from_params(_with_surface("any", **_heading_surface(90.0)))
    r = sc.in_world(w.wall)
    # the push waypoint (0, 0.05, 0)_S is 5 cm beyond the face along the normal, at the point's height
    p_push = np.array(r.waypoint_positions_m[2])
    assert w.wall.normal_distance(p_push) == pytest.approx(0.05)
    assert p_push[2] == pytest.approx(1.5)
    # the slide goes 1 m along x_S; the yaw turns with the heading so that y_B faces the wall
    d = np.array(r.waypoint_positions_m[4]) - np.array(r.waypoint_positions_m[3])
    assert np.allclose(d, w.wall.R_world_surface[:, 0], atol=1e-12)
    assert r.waypoint_yaws_deg[0] == pytest.approx(90.0) and r.start_pose[1] == pytest.approx(90.0)
    assert r.force_steps == sc.force_steps  # F_S stays F_S
    with pytest.raises(ConfigError, match="scenario.frame"):
        sc.trajectory()


def test_world_frame_forces_are_rotated_into_the_surface_frame():
    import dataclasses

    sc = dataclasses.replace(load_scenario("hybrid_push_low"), frame="world")
    w = world_from_params(_with_surface("any", **_heading_surface(90.0)))
    r = sc.in_world(w.wall)
    f_w = np.array(sc.force_steps[0][1])
    assert np.allclose(r.force_steps[0][1], w.wall.R_world_surface.T @ f_w)
    assert r.waypoint_positions_m == sc.waypoint_positions_m and r.start_pose is None


@pytest.mark.parametrize("heading", [30.0, 90.0])
def test_the_hybrid_model_keeps_forces_in_F_S_for_a_rotated_surface(heading):
    """f_c is in F_S: in contact only its y_S component moves, f_c,y_S = -d/dt (R_S^T R G1 gamma)_y, and
    the velocity along the normal (in F_W) is frozen, for a wall at any heading (with R_S = I the
    F_W and F_S projectors coincide, which once hid a mix-up)."""
    from aphi_control.core import dynamics as dyn
    from aphi_control.core.dynamics import ModelConstants, Variant, prediction_model, prediction_model_np

    robot = load_robot()
    R_S = world_from_params(_with_surface("any", **_heading_surface(heading))).wall.R_world_surface
    f = prediction_model(robot, Variant.HYBRID, R_S)
    c = ModelConstants.from_robot(robot, R_S)
    rng = np.random.default_rng(0)
    x = rng.normal(size=21) * 0.2
    x[dyn.GAMMA] = 5.0 + rng.normal(size=6)
    u = rng.normal(size=6) * 3
    xd = np.array(f(x, u, [1.0])[0]).ravel()
    np.testing.assert_allclose(xd, prediction_model_np(c, Variant.HYBRID, x, u, 1.0), atol=1e-12)
    assert xd[dyn.FC][0] == 0.0 and xd[dyn.FC][2] == 0.0
    assert abs(float(R_S[:, 1] @ xd[dyn.V])) < 1e-12
