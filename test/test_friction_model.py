"""Issue 13 item 3: friction in the prediction against its numpy twin, its moment about the CoM, the
online mu estimate, and the options-off code identity."""
import hashlib

import casadi as ca
import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_base.params import load_robot
from aphi_control.core import dynamics as dyn
from aphi_control.core import friction_model as fm
from aphi_control.core.nmpc_config import load_nmpc
from aphi_control.core.ocp import NP, OcpDefinition, build_linearisation

ROBOT = load_robot()
C = dyn.ModelConstants.from_robot(ROBOT)
EPS = 0.01


def _state(rng, nx=21):
    x = np.zeros(nx)
    x[dyn.P] = rng.normal(size=3)
    x[dyn.V] = rng.normal(scale=0.2, size=3)
    x[dyn.ETA] = rng.normal(scale=0.1, size=3)
    x[dyn.OMEGA] = rng.normal(scale=0.2, size=3)
    x[dyn.GAMMA] = 4.0 + rng.normal(scale=0.5, size=6)
    x[dyn.FC] = (rng.normal(), -4.0 + rng.normal(), rng.normal())
    return x


@pytest.mark.parametrize("variant", ["hybrid", "impedance"])
def test_model_with_friction_matches_its_numpy_twin(variant):
    rng = np.random.default_rng(3)
    spec = fm.FrictionSpec(mu=0.8, eps_mps=EPS)
    f = dyn.prediction_model(ROBOT, variant, friction=spec)
    for _ in range(5):
        x, u = _state(rng), rng.normal(size=6)
        for kappa in (0.0, 1.0):
            got = np.asarray(f(x, u, [kappa])[0]).ravel()
            ref = dyn.prediction_model_np(C, variant, x, u, kappa, friction=spec)
            np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
    est = dyn.prediction_model(ROBOT, variant, friction=fm.FrictionSpec(mu=None, eps_mps=EPS))
    x, u = _state(rng), rng.normal(size=6)
    np.testing.assert_allclose(np.asarray(est(x, u, [1.0, 0.8])[0]).ravel(),
                               np.asarray(f(x, u, [1.0])[0]).ravel(), rtol=1e-12, atol=1e-12)


def test_friction_opposes_sliding_with_mu_fn_and_its_moment_about_the_com():
    R_S = np.eye(3)
    v = np.array([0.3, 0.05, 0.0])  # sliding along +x (the normal part is ignored)
    f_c = np.array([0.0, -4.0, 0.0])
    f = fm.friction_force_np(v, f_c, 1.0, 0.5, R_S, EPS)
    np.testing.assert_allclose(f / np.linalg.norm(f), [-1.0, 0.0, 0.0], atol=1e-12)
    assert np.linalg.norm(f) == pytest.approx(0.5 * 4.0 * 0.3 / np.hypot(0.3, EPS))
    assert np.linalg.norm(fm.friction_force_np([0.0, 0.0, 0.0], f_c, 1.0, 0.5, R_S, EPS)) == 0.0  # smooth at rest
    assert np.linalg.norm(fm.friction_force_np(v, f_c, 0.0, 0.5, R_S, EPS)) == 0.0  # free flight: none
    # the model's omega_dot with friction minus without it is J^-1 (o_BE x R^T f_fric) (at omega = 0)
    x = np.zeros(21)
    x[dyn.V], x[dyn.FC], x[dyn.GAMMA] = v, f_c, 4.0
    x[dyn.ETA] = (0.05, -0.03, 0.2)
    on = dyn.prediction_model_np(C, "hybrid", x, np.zeros(6), 1.0, friction=fm.FrictionSpec(0.5, EPS))
    x_off = x.copy()
    x_off[dyn.FC] = (0.0, -4.0, 0.0)
    off = dyn.prediction_model_np(C, "hybrid", x_off, np.zeros(6), 1.0)
    R = dyn.euler_to_matrix(x[dyn.ETA])
    f_model = fm.model_contact_force_np(v, f_c, 1.0, 0.5, R_S, EPS) - np.array([0.0, -4.0, 0.0])
    expected = np.linalg.solve(C.J, np.cross(C.o_be, R.T @ f_model))
    np.testing.assert_allclose(on[dyn.OMEGA] - off[dyn.OMEGA], expected, rtol=1e-9, atol=1e-12)
    assert np.linalg.norm(expected) > 0.1


def test_static_friction_of_the_state_near_rest():
    """At rest the model applies the state's tangential force (the measured static friction)."""
    f_c = np.array([-2.0, -4.0, 0.5])
    at_rest = fm.model_contact_force_np(np.zeros(3), f_c, 1.0, 1.0, np.eye(3), EPS)
    np.testing.assert_allclose(at_rest, f_c)
    sliding = fm.model_contact_force_np([1.0, 0.0, 0.0], f_c, 1.0, 1.0, np.eye(3), EPS)
    assert sliding[0] == pytest.approx(-4.0, rel=1e-3) and sliding[1] == -4.0


def test_mu_estimator_converges_while_sliding_and_holds_otherwise():
    est = fm.MuEstimator(1.0, 0.2, np.eye(3))
    for _ in range(1000):
        est.update([-1.2, -4.0, 0.0], [0.1, 0.0, 0.0], 1.0, 0.004)
    assert est.mu == pytest.approx(0.3, abs=1e-3)
    est.update([-4.0, -4.0, 0.0], [0.0, 0.0, 0.0], 1.0, 0.004)  # stuck: a static force says nothing of mu
    est.update([-4.0, -0.5, 0.0], [0.1, 0.0, 0.0], 1.0, 0.004)  # too light a push
    est.update([-4.0, -4.0, 0.0], [0.1, 0.0, 0.0], 0.0, 0.004)  # free flight
    assert est.mu == pytest.approx(0.3, abs=1e-3)


# sha256[:16] of the generated C of aphi_lin (N = 2) at main a757cd0 (casadi of requirements.txt):
# with the options off, the generated code must stay byte-identical.
THESIS_CODE = {"hybrid": "8320da61ab12c396", "impedance": "1435ab5480ef7d82"}


@pytest.mark.parametrize("controller", sorted(THESIS_CODE))
def test_options_off_generate_the_thesis_code(controller):
    nmpc = load_nmpc(controller=controller).with_overrides(N=2)
    d = OcpDefinition.from_params(ROBOT, nmpc, mu=1.0)
    assert d.friction is None and d.n_params == NP
    gen = ca.CodeGenerator("x.c", {"with_header": False, "casadi_real": "double"})
    gen.add(build_linearisation(d, ROBOT))
    assert hashlib.sha256(gen.dump().encode()).hexdigest()[:16] == THESIS_CODE[controller]
    on = OcpDefinition.from_params(ROBOT, nmpc.with_overrides(friction_prediction=True), mu=1.0)
    assert on.key() != d.key() and on.friction == (1.0, nmpc.friction_smoothing_mps)
    est = OcpDefinition.from_params(ROBOT, nmpc.with_overrides(friction_prediction=True, friction_estimation=True))
    assert est.n_params == NP + 7 and fm.P_MU == slice(NP + 6, NP + 7)  # after the (unused) disturbance block


INTENT = fm.FrictionSpec(mu=1.0, eps_mps=0.2, direction="intent", eps_intent_mps=0.02)


def test_intent_friction_opposes_the_intended_motion_and_matches_its_numpy_twin():
    """'intent': mu |f_n| against the intended tangential velocity (a parameter), the held measured
    force when none is intended; the CasADi model (p = [kappa, i]) equals the numpy one."""
    f_c = np.array([-1.5, -4.0, 0.7])
    sliding = fm.intent_contact_force_np([0.2, 0.3, 0.0], f_c, 1.0, 1.0, np.eye(3), 0.02)  # normal part ignored
    assert sliding[1] == -4.0 and sliding[0] == pytest.approx(-4.0, rel=0.02) and abs(sliding[2]) < 0.1
    np.testing.assert_allclose(fm.intent_contact_force_np(np.zeros(3), f_c, 1.0, 1.0, np.eye(3), 0.02), f_c)
    np.testing.assert_allclose(fm.intent_contact_force_np([0.2, 0.0, 0.0], f_c, 0.0, 1.0, np.eye(3), 0.02),
                               [-1.5 * 0.02 ** 2 / (0.04 + 0.02 ** 2), -4.0, 0.7 * 0.02 ** 2 / (0.04 + 0.02 ** 2)])
    rng = np.random.default_rng(5)
    f = dyn.prediction_model(ROBOT, "hybrid", friction=INTENT)
    assert f.size1_in(2) == 1 + fm.N_INTENT
    for _ in range(3):
        x, u, i = _state(rng), rng.normal(size=6), rng.normal(scale=0.05, size=3)
        got = np.asarray(f(x, u, np.concatenate([[1.0], i]))[0]).ravel()
        ref = dyn.prediction_model_np(C, "hybrid", x, u, 1.0, friction=INTENT, intent=i)
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_intent_is_the_tangential_motion_the_reference_asks_for():
    p_r = np.array([[0.5, 2.6, 1.4], [0.6, 2.6, 1.4]])
    v_r = np.array([[0.1, 0.3, 0.0], [0.0, 0.0, 0.0]])
    i = fm.intent_world(p_r, v_r, [0.4, 2.5, 1.5], np.eye(3), 0.5)
    np.testing.assert_allclose(i, [[0.3, 0.0, -0.2], [0.4, 0.0, -0.2]])


def test_intent_option_appends_its_block_and_keeps_the_velocity_key():
    nmpc = load_nmpc(controller="hybrid").with_overrides(N=2, friction_prediction=True)
    vel = OcpDefinition.from_params(ROBOT, nmpc, mu=1.0)
    on = OcpDefinition.from_params(ROBOT, nmpc.with_overrides(friction_direction="intent"), mu=1.0)
    assert vel.friction == (1.0, nmpc.friction_smoothing_mps) and on.friction_spec.uses_intent
    assert on.n_params == fm.P_INTENT.stop == NP + 10 and on.key() != vel.key()
    est = OcpDefinition.from_params(ROBOT, nmpc.with_overrides(friction_direction="intent", friction_estimation=True))
    P = ca.SX.sym("P", est.n_params)
    from aphi_control.core.ocp import model_parameters
    p = model_parameters(est, P)  # [kappa, mu, i]
    assert [str(p[k]) for k in range(5)] == [str(P[0]), str(P[fm.P_MU.start])] + [str(P[k]) for k in range(fm.P_INTENT.start, fm.P_INTENT.stop)]
    with pytest.raises(ConfigError, match="nmpc.friction_attitude_reference"):  # it balances the intent friction
        nmpc.with_overrides(friction_attitude_reference=True)


def test_friction_attitude_keeps_the_rotors_inside_their_bounds():
    """Level, the 4 N friction of the mu = 1 slide (and its moment) needs a rotor below its floor; the
    attitude delta (warm-started, as in the loop) brings every rotor inside; no friction: level."""
    from aphi_control.core.friction_attitude import MARGIN_N, FrictionAttitude
    fa = FrictionAttitude(ROBOT, 13.0)
    f_slide = np.array([-4.0, -4.0, 0.0])
    lo, hi = ROBOT.rotors.thrust_min_n, 13.0
    assert fa.thrusts(np.zeros(3), f_slide).min() < lo
    for _ in range(12):  # one Levenberg-Marquardt step per control step: 48 ms
        fa.update(np.zeros(3), f_slide)
    g = fa.thrusts(fa.delta, f_slide)
    assert g.min() > lo + 0.5 * MARGIN_N and g.max() < hi - 0.5 * MARGIN_N
    assert 0.05 < np.linalg.norm(fa.delta) < 0.2  # rad: the 6-8 deg tilt the slide needs
    fa.reset()
    np.testing.assert_allclose(fa.update(np.zeros(3), np.array([0.0, -4.0, 0.0])), 0.0, atol=1e-9)


def test_friction_attitude_thrusts_and_closed_form_jacobian():
    """The balance's thrusts against G gamma = [R^T (w - f); -o x R^T f] solved directly, and the
    closed-form derivatives of :meth:`FrictionAttitude.update` against central differences."""
    from aphi_base.allocation import wrench_map
    from aphi_base.rotation import euler_to_matrix
    from aphi_control.core.friction_attitude import FrictionAttitude
    fa = FrictionAttitude(ROBOT, 13.0)
    G, o = wrench_map(ROBOT), ROBOT.o_body_ee_array
    rng = np.random.default_rng(3)
    for _ in range(3):
        eta, f = rng.normal(scale=0.3, size=3), rng.normal(scale=4.0, size=3)
        R = euler_to_matrix(eta)
        f_b = R.T @ f
        w_b = R.T @ np.array([0.0, 0.0, ROBOT.mass_kg * ROBOT.gravity_mps2])
        direct = np.linalg.solve(G, np.r_[w_b - f_b, -np.cross(o, f_b)])
        np.testing.assert_allclose(fa.thrusts(eta, f), direct, atol=1e-10)
        rows = fa._z_rows(eta.tolist(), f.tolist(), True)
        for j in range(3):
            h = 1e-6 * np.eye(3)[j]
            fd = (fa.thrusts(eta + h, f) - fa.thrusts(eta - h, f)) / 2e-6
            np.testing.assert_allclose(fa._gamma(rows[1 + j]), fd, atol=1e-6)


def test_intent_friction_fill_and_balance_force_equal_their_twins():
    """IntentFriction's in-place intent fill = friction_model.intent_world, and the force its attitude
    balances = R_S intent_contact_force_np of the normal force alone (no held tangential part)."""
    from aphi_control.core.friction_attitude import IntentFriction
    from aphi_control.core.ocp import P_R, V_R
    nmpc = load_nmpc(controller="hybrid").with_overrides(N=4, friction_prediction=True, friction_direction="intent",
                                                         friction_attitude_reference=True)
    R_S = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # normal along world z
    spec = fm.FrictionSpec(1.0, 0.2, "intent", 0.02)
    intent = IntentFriction(ROBOT, nmpc, R_S, spec)
    rng = np.random.default_rng(4)
    P = rng.normal(size=(5, fm.P_INTENT.stop))
    p = rng.normal(size=3)
    intent.fill_intent(P, p)
    want = fm.intent_world(P[:, P_R], P[:, V_R], p, R_S, nmpc.friction_intent_tau_s)
    np.testing.assert_allclose(P[:, fm.P_INTENT], want, atol=1e-12)
    for i_w in (want[0], np.zeros(3), np.array([0.01, 0.0, 0.0])):
        got = intent.balance_force_world(i_w.tolist(), -4.0, 0.8)
        ref = R_S @ fm.intent_contact_force_np(i_w, [0.0, -4.0, 0.0], 1.0, 0.8, R_S, spec.eps_intent_mps)
        np.testing.assert_allclose(got, ref, atol=1e-12)


def test_bench_all_option_set_turns_on_every_issue13_option():
    """``aphi bench --options all``: the interaction set plus the intent friction with its attitude
    reference, the held force and (impedance only) the touch push; the other sets as they were."""
    from aphi import bench
    assert set(bench.OPTION_SETS) == {"off", "contact", "friction", "interaction", "all"}
    for controller, touch in (("hybrid", 0.0), ("impedance", bench.TOUCH_PUSH_N)):
        base = load_nmpc(controller=controller)
        inter, every = bench.with_options(base, "interaction"), bench.with_options(base, "all")
        assert inter.friction_direction == "velocity" and not inter.contact_model.held_force
        assert every.friction_direction == "intent" and every.friction_attitude_reference
        assert every.contact_model.held_force and every.contact_model.touch_push_n == touch
        assert every.with_overrides(friction_direction="velocity", friction_attitude_reference=False,
                                    contact_model=inter.contact_model) == inter
    assert bench.with_options(load_nmpc(controller="cascaded"), "all") == load_nmpc(controller="cascaded")
