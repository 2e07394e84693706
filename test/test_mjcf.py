"""The generated MJCF: loads, steps without warnings, has the SPEC mass, inertia, actuators, pair."""
import math

import mujoco
import numpy as np
import pytest

from aphi_base.allocation import hover_thrusts, rotor_positions, thrust_axes, wrench_map
from aphi_base.params import load_robot, load_world
from aphi_base.rotation import euler_to_quat, quat_to_matrix
from aphi_sim.core import mjcf


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module", params=["low", "high"])
def world(request):
    return load_world(wall=request.param)


@pytest.fixture(scope="module")
def model(robot, world):
    return mjcf.load_model(robot, world)


def test_xml_strings_are_menagerie_style(robot, world):
    rx = mjcf.robot_xml(robot)
    sx = mjcf.scene_xml(robot, world)
    for token in ('class="visual"', 'class="collision"', 'class="rotor"', 'name="imu"', 'name="ft_sensor"',
                  'name="ee"', 'name="rotor6"', 'ctrllimited="false"'):
        assert token in rx
    assert '<include file="fiberthex.xml"/>' in sx and 'name="hover"' in sx


def test_every_scene_steps_one_second_of_random_controls_without_warnings(robot, model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    rng = np.random.default_rng(3)
    gamma_h = hover_thrusts(robot)
    for _ in range(int(round(1.0 / model.opt.timestep))):
        data.ctrl[:] = gamma_h + rng.uniform(-3.0, 3.0, size=model.nu)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [(i, w.number) for i, w in enumerate(data.warning)]
    assert np.all(np.isfinite(data.qpos))


def test_composite_mass_inertia_and_com(robot, model):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)
    b = model.body(mjcf.BODY).id
    assert model.body_subtreemass[b] == pytest.approx(robot.mass_kg, abs=1e-12)
    assert data.subtree_com[b] == pytest.approx(data.xpos[b], abs=1e-12)  # CoM at the body origin
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    # free joint at level attitude: M = blockdiag(m I, J about the body origin), no coupling
    assert M[:3, :3] == pytest.approx(robot.mass_kg * np.eye(3), abs=1e-12)
    assert M[3:, 3:] == pytest.approx(robot.inertia_array, abs=1e-12)
    assert M[:3, 3:] == pytest.approx(np.zeros((3, 3)), abs=1e-12)


def test_rotor_sites_and_actuator_wrench_equal_the_wrench_map(robot, model):
    data = mujoco.MjData(model)
    d_axes, o_rot = thrust_axes(robot), rotor_positions(robot)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    mujoco.mj_forward(model, data)
    for i in range(6):
        s = model.site(f"rotor{i + 1}").id
        assert data.site_xmat[s].reshape(3, 3)[:, 2] == pytest.approx(d_axes[i], abs=1e-9)
        assert data.site_xpos[s] - data.xpos[1] == pytest.approx(o_rot[i], abs=1e-9)
    G = wrench_map(robot)
    rng = np.random.default_rng(0)
    for gamma, eta in [(hover_thrusts(robot), (0.0, 0.0, 0.0)),
                       (rng.uniform(0.32, 13.0, 6), (0.2, -0.3, 1.0))]:
        data.qpos[3:7] = euler_to_quat(eta)
        data.ctrl[:] = gamma
        mujoco.mj_forward(model, data)
        R = quat_to_matrix(data.qpos[3:7])
        w = G @ gamma
        # free joint: force in F_W, torque in F_B
        assert data.qfrc_actuator[:3] == pytest.approx(R @ w[:3], abs=1e-6)
        assert data.qfrc_actuator[3:] == pytest.approx(w[3:], abs=1e-6)


def test_tip_wall_pair_and_options_follow_the_spec(robot, world, model):
    cp = world.contact
    assert model.npair == 1
    p = model.pair(mjcf.PAIR)
    assert {int(p.geom1[0]), int(p.geom2[0])} == {model.geom(mjcf.TIP_GEOM).id, model.geom(mjcf.WALL_GEOM).id}
    assert int(p.dim[0]) == cp.condim == 3
    mu = world.wall.friction
    assert p.friction == pytest.approx([mu, mu, 0.005, 1e-4, 1e-4])
    assert p.solref == pytest.approx(cp.solref)
    assert p.solimp == pytest.approx(cp.solimp)
    assert model.pair_solreffriction[p.id] == pytest.approx(cp.solreffriction)
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == pytest.approx(1.0)
    assert model.opt.noslip_iterations == 5
    tip = model.geom(mjcf.TIP_GEOM)
    assert tip.contype[0] == 0 and tip.conaffinity[0] == 0
    for name in ("hub", "arm1", "rotor1"):
        assert model.geom(name).contype[0] != 0
    assert np.all(model.actuator_ctrllimited == 0)


def test_hover_keyframe_puts_the_tip_at_the_start_position_in_equilibrium(robot, world, model):
    data = mujoco.MjData(model)
    key = model.key("hover")
    mujoco.mj_resetDataKeyframe(model, data, key.id)
    mujoco.mj_forward(model, data)
    assert data.site("ee").xpos == pytest.approx(np.array(world.start_position_m), abs=1e-12)
    assert data.ctrl == pytest.approx(hover_thrusts(robot))
    assert data.qacc == pytest.approx(np.zeros(6), abs=1e-9)
    # wall face at y_W = the surface point's y
    g = model.geom(mjcf.WALL_GEOM).id
    assert data.geom_xpos[g][1] - model.geom_size[g][1] == pytest.approx(world.wall.point_m[1])
    assert math.isclose(model.geom(mjcf.TIP_GEOM).size[0], robot.end_effector.tip_radius_m)
