"""The predictive admittance (nmpc.controller: admittance): its prediction model against numpy,
the admittance equilibrium inside the prediction and the outputs, and a short push in closed loop."""
from __future__ import annotations

import numpy as np
import pytest

from aphi_base.allocation import hover_thrusts
from aphi_base.errors import SolverBuildError
from aphi_control.core import admittance_model as am
from aphi_control.core import dynamics as dyn
from aphi_control.core import ocp
from aphi_control.core.controllers import make_controller
from aphi_control.core.nmpc_config import load_admittance, load_nmpc
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi.harness import ClosedLoop

from conftest import CONFIG

WALL_Y = 2.5


@pytest.fixture(scope="module")
def mdk():
    a = load_admittance(CONFIG / "controllers.yaml")
    return am.AdmittanceMDK.from_tuples(a.mass, a.damping, a.stiffness)


@pytest.fixture(scope="module")
def defn(robot):
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="admittance")
    return ocp.OcpDefinition.from_params(robot, nmpc, admittance=load_admittance(CONFIG / "controllers.yaml"))


def test_the_admittance_is_the_cascaded_one(defn):
    """One source: the predictive admittance's M, D, K are config's ``admittance`` section."""
    a = load_admittance(CONFIG / "controllers.yaml")
    assert (defn.admittance_mass, defn.admittance_damping, defn.admittance_stiffness) == (
        tuple(a.mass), tuple(a.damping), tuple(a.stiffness))
    assert defn.nx == 27 and defn.ny == 18


def test_no_admittance_parameters_is_an_error(robot):
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="admittance")
    with pytest.raises(SolverBuildError, match="admittance parameters"):
        ocp.OcpDefinition.from_params(robot, nmpc)
    with pytest.raises(ValueError, match="admittance parameters"):
        make_controller(robot, nmpc, None)


@pytest.mark.parametrize("kappa", [0.0, 1.0])
def test_casadi_and_numpy_models_agree(robot, rng, mdk, kappa):
    f = am.prediction_model(robot, mdk)
    c = dyn.ModelConstants.from_robot(robot)
    for _ in range(5):
        x = rng.normal(size=am.NX) * 0.3
        x[dyn.GAMMA] = 5.0 + rng.normal(size=6)
        u = rng.normal(size=6) * 5
        got = np.array(f(x, u, [kappa])[0]).ravel()
        np.testing.assert_allclose(got, am.prediction_model_np(c, mdk, x, u, kappa), atol=1e-12)
        # the first 21 states are the hybrid model's
        hyb = dyn.prediction_model_np(c, dyn.Variant.HYBRID, x[:21], u, kappa)
        np.testing.assert_allclose(got[:21], hyb, atol=1e-12)


def _contact_state(robot, mdk, p_des, p_wall):
    """In contact at p_wall, hovering, with the admittance at its equilibrium for p_des."""
    f_c = am.equilibrium_force(mdk, p_des, p_wall)
    x = np.zeros(am.NX)
    x[dyn.P] = p_wall
    x[dyn.GAMMA] = hover_thrusts(robot)
    x[dyn.FC] = f_c
    x[am.DP] = f_c / mdk.K  # K dp = R_S f_c (R_S = I)
    return x, f_c


def test_the_equilibrium_holds_in_the_prediction(robot, mdk, defn):
    """At the admittance equilibrium (K dp = f_c, p_d + dp = the wall) with the normal motion
    constrained (kappa = 1), the RK4 prediction keeps dp and f_c over the horizon and every
    position, velocity and acceleration residual is zero; any other force leaves a normal residual
    of exactly (f - f_eq) / K."""
    p_des, p_wall = np.array([0.0, 3.17, 1.5]), np.array([0.0, WALL_Y, 1.5])
    x, f_eq = _contact_state(robot, mdk, p_des, p_wall)
    assert f_eq[1] == pytest.approx(-6.0 * 0.67)
    phi = dyn.rk4_step(am.prediction_model(robot, mdk), 0.1)
    h = ocp.output_function(defn, robot)
    P = np.zeros(ocp.NP)
    P[ocp.KAPPA] = 1.0
    P[ocp.P_R] = p_des
    xk = x.copy()
    for _ in range(10):
        xk = np.array(phi(xk, np.zeros(6), [1.0])).ravel()
    np.testing.assert_allclose(xk[am.DP], x[am.DP], atol=1e-9)
    np.testing.assert_allclose(xk[am.DV], 0.0, atol=1e-9)
    np.testing.assert_allclose(xk[dyn.FC], f_eq, atol=1e-9)
    np.testing.assert_allclose(np.array(h(x, P)).ravel()[:9], 0.0, atol=1e-9)
    off = x.copy()
    off[am.DP] = (f_eq + np.array([0.0, -0.5, 0.0])) / mdk.K  # a 0.5 N harder push in the state
    y = np.array(h(off, P)).ravel()
    assert y[1] == pytest.approx(0.5 / mdk.K[1])  # the robot is ahead of its compliant reference


def _push(y_des, t_end):
    wps = [Waypoint(0.0, (0.0, 2.4, 1.5)), Waypoint(1.0, (0.0, 2.4, 1.5)), Waypoint(5.0, (0.0, 2.49, 1.5)),
           Waypoint(9.0, (0.0, y_des, 1.5)), Waypoint(t_end, (0.0, y_des, 1.5))]
    return WaypointTrajectory(wps, force_steps=[(0.0, (0.0, 0.0, 0.0))])


def test_a_short_push_settles_at_the_admittance_equilibrium(robot, world, sensors):
    """Closed loop (truth, no noise), 0.1 m from the low wall, desired y to 3.0 m: after the touch
    the force settles at K (p_d,y - p_y) within 2 %, no contact loss from 1 s after the touch, no
    bound needs the guard."""
    from aphi_sim.core.simulator import Simulator

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="admittance")
    adm = load_admittance(CONFIG / "controllers.yaml")
    ctl = make_controller(robot, nmpc, adm)
    sim = Simulator(robot, world.with_wall("low"), sensors.noiseless(), seed=1)
    sim.reset(p_world_ee=(0.0, 2.4, 1.5))
    loop = ClosedLoop(robot, world, sensors.noiseless(), ctl, _push(3.0, 12.0), T_s=nmpc.T_s, N=nmpc.N,
                      T_st=nmpc.T_st, simulator=sim)
    log = loop.run(12.0)
    f_n = -log.f_contact_truth[:, 1]
    touched = np.flatnonzero(f_n > 0.05)
    assert touched.size, "never reached the wall"
    steady = log.t >= 11.0
    expected = adm.stiffness[1] * (3.0 - log.p_world_ee[steady, 1])
    assert abs(f_n[steady].mean() - expected.mean()) < 0.02 * expected.mean(), (f_n[steady].mean(), expected.mean())
    after = log.t >= log.t[touched[0]] + 1.0
    assert np.all(f_n[after] > 0.05)
    # the truth force's impact spike (34.5 N) held over the horizon by the rigid-contact model made the
    # first contact-mode iterate leave the plausible domain with the measured force (one hold step);
    # the held force (the default, held_force module) keeps the collision out of the f_c state
    failed = log.t[[i for i, s in enumerate(log.status) if s != "ok"]]
    assert failed.size == 0, failed
    assert log.counters["bound_guard"] == 0
    assert np.all(np.abs(log.u_solver - log.u) <= 1e-6)


def _with_contact(nmpc):
    import dataclasses

    cm = dataclasses.replace(nmpc.contact_model, prediction=True, impact_model="spring_damper")
    return nmpc.with_overrides(contact_model=cm)


def test_the_contact_prediction_and_impact_row_of_the_admittance(robot, mdk):
    """Issue 13's options on the predictive admittance: the hybrid part switches per stage like the
    hybrid model with the contact prediction, the impact force is an output row of its own (19th)
    and the 18 admittance outputs are those of the definition without the options (the acceleration
    rows with the model's acceleration, which the predicted contact constrains at the face)."""
    from aphi_control.core import contact_prediction as cp

    adm = load_admittance(CONFIG / "controllers.yaml")
    point = (0.0, WALL_Y, 1.5)
    off = ocp.OcpDefinition.from_params(robot, load_nmpc(CONFIG / "controllers.yaml", controller="admittance"),
                                        admittance=adm, surface_point_m=point)
    on = ocp.OcpDefinition.from_params(robot, _with_contact(load_nmpc(CONFIG / "controllers.yaml",
                                                                      controller="admittance")),
                                       admittance=adm, surface_point_m=point)
    assert off.contact is None and on.contact is not None and (off.ny, on.ny) == (18, 19)
    c = cp.ContactPrediction.from_tuple(on.contact)
    f_on, f_off = ocp.model_function(on, robot), ocp.model_function(off, robot)
    h_on, h_off = ocp.output_function(on, robot), ocp.output_function(off, robot)
    mc = dyn.ModelConstants.from_robot(robot)
    x = np.zeros(am.NX)
    x[dyn.GAMMA] = hover_thrusts(robot)
    x[dyn.FC] = [0.0, -1.0, 0.0]
    x[dyn.V] = [0.0, 0.04, 0.0]  # toward the face at 4 cm/s: above the allowance's speed
    u = np.full(6, 2.0)
    P = np.zeros(ocp.NP)
    for d in (-0.01, 0.0, 0.0004):  # free, at the face, beyond it
        x[dyn.P] = np.array(point) + [0.0, d, 0.0]
        xdot = np.asarray(f_on(x, u, [0.0])[0]).ravel()
        np.testing.assert_allclose(xdot[:21], dyn.prediction_model_np(mc, dyn.Variant.HYBRID, x[:21], u, 0.0,
                                                                      contact=c), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(xdot[21:], np.asarray(f_off(x, u, [0.0])[0]).ravel()[21:], atol=1e-12)
        y_on, y_off = np.asarray(h_on(x, P)).ravel(), np.asarray(h_off(x, P)).ravel()
        same = np.r_[0:6, 9:18] if d >= 0.0 else np.r_[0:18]  # the acceleration row: the model's (S_kappa_k)
        np.testing.assert_allclose(y_on[same], y_off[same], atol=1e-12)
        a_on = np.asarray(f_on(x, np.zeros(6), [0.0])[1]).ravel()
        np.testing.assert_allclose(y_on[6:9], a_on - np.asarray(f_on(x, np.zeros(6), [0.0])[3]).ravel(), atol=1e-12)
        assert y_on[18] == pytest.approx(c.impact_force_np(x[dyn.P], x[dyn.V])[1], rel=1e-9, abs=1e-12)
    assert y_on[18] < -20.0  # beyond the face at 4 cm/s: Z v - f_allowed = 853 * 0.04 - 6.25 N


def test_the_admittance_scenarios_carry_the_touch_options():
    """The four runs of issue 14 (and the reference step) fly the cascaded twin's trajectories, with
    the contact prediction and the impact model on (docs/ADMITTANCE.md, "The touchdown")."""
    from aphi.scenario import load_scenario

    for name in ("push_low", "push_high", "slide_low", "slide_high", "push_low_step"):
        s, twin = load_scenario(f"admittance_{name}"), load_scenario(f"cascaded_{name}")
        cm = s.apply_overrides(load_nmpc(CONFIG / "controllers.yaml", controller="admittance")).contact_model
        assert (cm.prediction, cm.impact_model) == (True, "spring_damper")
        ws, wt = s.in_world(_wall(s)), twin.in_world(_wall(twin))
        assert (ws.waypoint_times_s, ws.force_steps, ws.phases) == (wt.waypoint_times_s, wt.force_steps, wt.phases)
        np.testing.assert_allclose(ws.waypoint_positions_m, wt.waypoint_positions_m, atol=1e-12)
        assert twin.predictive == ()


def _wall(s):
    from aphi_base.params import load_world

    return load_world(wall=s.wall).wall


def test_campaign_targets_of_the_admittance_runs():
    from aphi.experiments.campaign import QUALITY, _judge, _task_specs

    def metrics(td_out, toc, losses, f_ss):
        return {"contact": {"first_contact_s": 11.8, "contact_established_s": 11.8, "touchdown_out_of_contact_s": td_out,
                            "time_out_of_contact_s": toc, "losses": losses, "normal_force_ss_N": f_ss,
                            "expected_normal_force_ss_N": 4.02}}

    specs = _task_specs("admittance_slide_high")
    assert [s[1] for s in specs] == [QUALITY] * 3
    assert [_judge(s, "x", metrics(0.040, 0.008, 0, 4.06), None)["pass"] for s in specs] == [True, True, True]
    assert [_judge(s, "x", metrics(0.040, 0.012, 1, 4.11), None)["pass"] for s in specs] == [False, False, False]
    assert _task_specs("cascaded_slide_high") == []
