"""The model library against analytic answers: wrench map, hover, limits, prediction models."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from aphi_control.core import dynamics as dyn
from aphi_base.allocation import allocate, hover_thrusts, thrust_axes, wrench_map
from aphi_control.core.dynamics import ModelConstants, Variant, prediction_model, prediction_model_np
from aphi_base.rotation import euler_rate_matrix, euler_rates, euler_to_matrix, matrix_to_euler, \
    euler_to_quat, quat_to_euler, wrap_angle
from aphi_base.rotor_limits import speed_from_thrust, thrust_from_speed, thrust_rate_bounds, \
    thrust_rate_bounds_jacobian


def test_hover_thrust_and_wrench(robot):
    gamma = hover_thrusts(robot)
    np.testing.assert_allclose(gamma, 5.326, atol=5e-4)
    wrench = wrench_map(robot) @ gamma
    np.testing.assert_allclose(wrench, [0, 0, robot.mass_kg * 9.81, 0, 0, 0], atol=1e-9)


def test_wrench_map_rank_and_condition(robot):
    G = wrench_map(robot)
    assert G.shape == (6, 6)
    assert np.linalg.matrix_rank(G) == 6
    # SPEC: 8.1 with c_t = 0.0187 m (the decision), 7.0 with the literal Table 4.1 number.
    assert np.linalg.cond(G) == pytest.approx(8.11, abs=0.05)
    assert np.linalg.cond(wrench_map(robot, thrust_to_drag_m=2.338e-5)) == pytest.approx(7.05, abs=0.05)


def test_rotor_tilt_convention(robot):
    d = thrust_axes(robot)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert d[0, 1] > 0.3 and d[3, 1] > 0.3  # rotors 1 and 4 lean towards +y_B (end-effector side)
    np.testing.assert_allclose(d[:, 2], np.cos(np.deg2rad(20.0)))


def test_wrench_thrust_wrench_round_trip(robot, rng):
    G = wrench_map(robot)
    for _ in range(20):
        w = rng.normal(size=6) * [2, 2, 10, 0.5, 0.5, 0.2] + [0, 0, 30, 0, 0, 0]
        np.testing.assert_allclose(G @ allocate(robot, w), w, atol=1e-9)


def test_speed_thrust_conversion(robot):
    assert speed_from_thrust(robot, 0.32) == pytest.approx(16.0)
    assert thrust_from_speed(robot, 102.0) == pytest.approx(13.005)
    w = np.linspace(16, 102, 7)
    np.testing.assert_allclose(speed_from_thrust(robot, thrust_from_speed(robot, w)), w)


@pytest.mark.parametrize("speed, lo, hi", [(16.0, -4.94, 9.37), (65.27, -32.0, 30.35), (102.0, -63.75, 38.25)])
def test_rate_bounds_match_spec(robot, speed, lo, hi):
    gamma = thrust_from_speed(robot, speed)
    got_lo, got_hi = thrust_rate_bounds(robot, gamma)
    assert got_lo == pytest.approx(lo, abs=0.05)
    assert got_hi == pytest.approx(hi, abs=0.05)


def test_rate_bound_jacobian_matches_finite_difference(robot):
    g = np.linspace(0.5, 12.5, 9)
    dlo, dhi = thrust_rate_bounds_jacobian(robot, g)
    eps = 1e-6
    lo1, hi1 = thrust_rate_bounds(robot, g + eps)
    lo0, hi0 = thrust_rate_bounds(robot, g - eps)
    np.testing.assert_allclose(dlo, (lo1 - lo0) / (2 * eps), rtol=1e-6)
    np.testing.assert_allclose(dhi, (hi1 - hi0) / (2 * eps), rtol=1e-6)


def test_rate_bounds_work_on_casadi_symbols(robot):
    g = ca.SX.sym("g")
    lo, hi = thrust_rate_bounds(robot, g)
    f = ca.Function("f", [g], [lo, hi])
    a, b = f(5.326)
    assert float(a) == pytest.approx(thrust_rate_bounds(robot, 5.326)[0])
    assert float(b) == pytest.approx(thrust_rate_bounds(robot, 5.326)[1])


def test_euler_helpers(rng):
    for _ in range(20):
        eta = rng.uniform([-1, -1.2, -3], [1, 1.2, 3])
        np.testing.assert_allclose(matrix_to_euler(euler_to_matrix(eta)), eta, atol=1e-12)
        np.testing.assert_allclose(quat_to_euler(euler_to_quat(eta)), eta, atol=1e-12)
        w = rng.normal(size=3)
        np.testing.assert_allclose(euler_rate_matrix(eta) @ euler_rates(eta, w), w, atol=1e-12)
    assert wrap_angle(np.deg2rad(350.0)) == pytest.approx(np.deg2rad(-10.0))
    assert wrap_angle(np.deg2rad(-190.0)) == pytest.approx(np.deg2rad(170.0))


#: The models of dynamics.prediction_model (the admittance one needs M, D, K: test_admittance_nmpc.py).
PLAIN_VARIANTS = [v for v in Variant if v is not Variant.ADMITTANCE]


@pytest.mark.parametrize("variant", PLAIN_VARIANTS)
@pytest.mark.parametrize("kappa", [0.0, 1.0])
def test_casadi_and_numpy_models_agree(robot, rng, variant, kappa):
    f = prediction_model(robot, variant)
    c = ModelConstants.from_robot(robot)
    for _ in range(5):
        x = rng.normal(size=variant.nx) * 0.3
        x[dyn.GAMMA] = 5.0 + rng.normal(size=6)
        u = rng.normal(size=6) * 5
        p = [] if variant is Variant.TRACKING else [kappa]
        got = np.array(f(x, u, p)[0]).ravel()
        np.testing.assert_allclose(got, prediction_model_np(c, variant, x, u, kappa), atol=1e-12)


def test_hybrid_with_kappa_zero_equals_tracking(robot, rng):
    f_h = prediction_model(robot, Variant.HYBRID)
    f_t = prediction_model(robot, Variant.TRACKING)
    for _ in range(10):
        x = rng.normal(size=21) * 0.3
        x[dyn.GAMMA] = 5.0 + rng.normal(size=6)
        x[dyn.FC] = rng.normal(size=3) * 4  # a contact force state must not matter in free flight
        u = rng.normal(size=6)
        xd_h = np.array(f_h(x, u, [0.0])[0]).ravel()
        xd_t = np.array(f_t(x[:18], u, [])[0]).ravel()
        np.testing.assert_allclose(xd_h[:18], xd_t, atol=1e-12)
        np.testing.assert_allclose(xd_h[18:], 0.0, atol=1e-12)  # f_c frozen in free flight


def test_free_fall(robot):
    """Zero thrust, level, at rest: p_ddot = -g e3, no rotation, for the end-effector too."""
    for variant in PLAIN_VARIANTS:
        x = np.zeros(variant.nx)
        xd = np.array(prediction_model(robot, variant)(x, np.zeros(6), [0.0] * variant.np_)[0]).ravel()
        np.testing.assert_allclose(xd[dyn.V], [0, 0, -9.81], atol=1e-12)
        np.testing.assert_allclose(xd[dyn.OMEGA], 0.0, atol=1e-12)
        np.testing.assert_allclose(xd[dyn.ETA], 0.0, atol=1e-12)


def test_hover_is_an_equilibrium(robot):
    x = np.zeros(18)
    x[dyn.GAMMA] = hover_thrusts(robot)
    xd = np.array(prediction_model(robot, Variant.TRACKING)(x, np.zeros(6), [])[0]).ravel()
    np.testing.assert_allclose(xd, 0.0, atol=1e-9)


def test_hybrid_contact_mode_selects_normal_axis(robot):
    """In contact (kappa = 1) the normal (y) translation is frozen and f_c,y follows -d/dt(R G1 gamma)_y."""
    f = prediction_model(robot, Variant.HYBRID)
    c = ModelConstants.from_robot(robot)
    x = np.zeros(21)
    x[dyn.GAMMA] = hover_thrusts(robot) + np.array([1.0, 0, 0, 1.0, 0, 0])  # pushes towards +y
    u = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    xd = np.array(f(x, u, [1.0])[0]).ravel()
    assert xd[dyn.V][1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(xd[dyn.FC], [0.0, -(c.G1 @ u)[1], 0.0], atol=1e-12)
    free = np.array(f(x, u, [0.0])[0]).ravel()
    assert free[dyn.V][1] > 0.1  # the same thrusts accelerate towards the wall in free flight


def test_rk4_conserves_hover(robot):
    phi = dyn.rk4_step(prediction_model(robot, Variant.TRACKING), 0.1, 2)
    x = np.zeros(18)
    x[dyn.GAMMA] = hover_thrusts(robot)
    np.testing.assert_allclose(np.array(phi(x, np.zeros(6), [])).ravel(), x, atol=1e-9)
