"""The disturbance observer (issue 12 item 6): it estimates a known constant external force on the
simulator with the documented time constant 1 / K, never passes a bad input on, bounds its estimate
with a counted event, leaves the generated code untouched when off, and its parameters are validated."""
from __future__ import annotations

import hashlib
import math

import casadi as ca
import numpy as np
import pytest

from aphi_base.allocation import hover_thrusts
from aphi_base.errors import ConfigError
from aphi_base.params import load_robot, load_sensors, load_world
from aphi_base.rotation import quat_to_euler
from aphi_control.core import disturbance_observer as dob
from aphi_control.core import ocp as ocpdef
from aphi_control.core.nmpc_config import load_nmpc
from aphi_control.core.state import ControllerInput
from aphi_control.core.state_layout import StateLayout
from aphi_msgs_doc.contract import CONTRACT, TOPICS
from aphi_sim.core.plant import DisturbanceParams
from aphi_sim.core.simulator import Simulator

T_S = 0.004
K = 10.0


def _input(out) -> ControllerInput:
    tr = out.truth
    return ControllerInput(t=out.t, p_world_ee=tr.p_world_ee.copy(), v_world_ee=tr.v_world_ee.copy(),
                           eta=quat_to_euler(tr.q_world_body), omega_body=tr.omega_body.copy(),
                           f_contact_surface=tr.f_contact_surface.copy())


def _observer(robot, force_limit=10.0, torque_limit=2.0):
    return dob.MomentumObserver(robot, dob.DisturbanceObserverParams(K, force_limit, torque_limit, 0.0), np.eye(3), T_S)


def test_estimates_a_step_force_on_the_simulator_with_the_time_constant_one_over_k():
    robot, world, sensors = load_robot(), load_world(), load_sensors().noiseless()
    d_true = np.array([0.8, -0.5, 0.3])
    t_step = 0.2
    sim = Simulator(robot, world, sensors, seed=0,
                    disturbances=DisturbanceParams(("step",), (t_step,), (5.0,), (tuple(d_true),), 0.5))
    out = sim.reset(0)
    obs = _observer(robot)
    gamma = np.full(6, robot.rotors.thrust_coefficient) * sim.hover_speed_hz ** 2  # the hover command (N)
    history = []
    for _ in range(int(round((t_step + 5.0 / K) / T_S))):  # five time constants after the step
        est = obs.update(_input(out), gamma).copy()
        history.append((out.t, est))
        for _ in range(4):
            out = sim.step(sim.hover_speed_hz)
    t = np.array([h[0] for h in history])
    d = np.array([h[1] for h in history])
    assert np.abs(d[t < t_step - 0.01]).max() < 1e-3  # no disturbance, no estimate
    assert d[-1, :3] == pytest.approx(d_true, abs=0.02)  # 1 - e^-5 of it, and the model is the plant's
    assert np.abs(d[-1, 3:]).max() < 0.02  # a force at the CoM: no torque
    k_tau = int(np.argmin(np.abs(t - (t_step + 1.0 / K))))  # one time constant after the step
    assert d[k_tau, :3] / d_true == pytest.approx(np.full(3, 1.0 - math.exp(-1.0)), abs=0.04)
    assert obs.counters.updates == len(history) - 1 and obs.counters.clamped == 0


def test_a_bad_input_never_reaches_the_estimate_and_the_limit_is_counted():
    robot = load_robot()
    obs = _observer(robot, force_limit=0.5)
    gamma = np.full(6, robot.mass_kg * robot.gravity_mps2 / 6.0)
    z = np.zeros(3)
    for k in range(3):
        obs.update(ControllerInput(k * T_S, z, z, z, z, z), gamma)
    before = obs.estimate.copy()
    bad = ControllerInput(3 * T_S, z, np.array([np.nan, 0.0, 0.0]), z, z, z)
    assert np.array_equal(obs.update(bad, gamma), before) and obs.counters.rejected == 1
    invalid = ControllerInput(4 * T_S, z, z, z, z, z, valid=False)
    obs.update(invalid, gamma)
    assert obs.counters.rejected == 2 and np.isfinite(obs.estimate).all()
    for k in range(5, 400):  # a 2 N push the model does not know: the estimate stops at the 0.5 N limit
        obs.update(ControllerInput(k * T_S, z, np.array([0.0, 2.0 / robot.mass_kg * k * T_S, 0.0]), z, z, z), gamma)
    assert np.linalg.norm(obs.estimate[:3]) == pytest.approx(0.5) and obs.counters.clamped > 0


def test_the_disturbed_model_adds_the_wrench_and_the_hybrid_contact_mode_selects_it():
    robot = load_robot()
    nmpc = load_nmpc(controller="hybrid").with_overrides(disturbance_observer=True)
    defn = ocpdef.OcpDefinition.from_params(robot, nmpc)
    assert defn.n_params == ocpdef.NP + dob.N_DIST and ocpdef.P_DIST == slice(22, 28)
    f = ocpdef.model_function(defn, robot)
    L = StateLayout("hybrid", "euler")
    x = np.zeros(L.nx)
    x[L.GAMMA] = robot.mass_kg * robot.gravity_mps2 / 6.0
    d = np.array([0.6, -0.4, 0.2, 0.0, 0.0, 0.05])
    for kappa, normal_kept in ((0.0, 1.0), (1.0, 0.0)):
        base = np.array(f(x, np.zeros(6), np.r_[kappa, np.zeros(6)])[0]).ravel()
        with_d = np.array(f(x, np.zeros(6), np.r_[kappa, d])[0]).ravel()
        dw = np.linalg.solve(robot.inertia_array, d[3:])
        dv = d[:3] / robot.mass_kg + np.cross(dw, robot.o_body_ee_array)
        dv[1] *= normal_kept  # y_S = y_W: in contact the wall takes the normal part
        assert with_d[L.V] - base[L.V] == pytest.approx(dv, abs=1e-12)
        assert with_d[L.OMEGA] - base[L.OMEGA] == pytest.approx(dw, abs=1e-12)


def test_off_leaves_the_generated_code_and_the_stage_parameters_as_they_were():
    robot = load_robot()
    nmpc = load_nmpc(controller="impedance")
    assert not nmpc.disturbance_observer  # the default
    defn = ocpdef.OcpDefinition.from_params(robot, nmpc)
    assert defn.n_params == ocpdef.NP == 22 and "disturbance" not in _key_payload(defn)
    gen = ca.CodeGenerator("aphi_ocp_impedance.c", {"with_header": False, "casadi_real": "double"})
    gen.add(ocpdef.build_linearisation(defn, robot))
    # sha256 of main's generated C before the observer existed (casadi 3.6 on this machine; same source:
    # the integrator checks the four controllers with /tmp-style scripts, this one in the suite)
    assert hashlib.sha256(gen.dump().encode()).hexdigest()[:16] == "36c0d17b187c5572"
    assert dob.observer_from_nmpc(robot, nmpc, np.eye(3)) is None


def _key_payload(defn) -> str:
    from dataclasses import asdict

    d = asdict(defn)
    if not defn.disturbance:
        del d["disturbance"]
    return str(d)


def test_before_its_start_time_the_observer_neither_runs_nor_counts():
    robot = load_robot()
    obs = dob.MomentumObserver(robot, dob.DisturbanceObserverParams(K, 10.0, 2.0, start_time_s=0.5), np.eye(3), T_S)
    gamma = hover_thrusts(robot)  # the thrusts that balance gravity exactly
    z = np.zeros(3)
    drift = lambda k: ControllerInput(k * T_S, z, np.array([0.0, 1e-3 * k, 0.0]), z, z, z)  # noqa: E731 - pom converging
    for k in range(125):  # t < 0.5 s: a moving velocity estimate that would read as 0.8 N
        assert not obs.update(drift(k), gamma).any()
    assert obs.counters.updates == obs.counters.rejected == 0
    obs.update(drift(125), gamma)  # t = 0.5 s: the first sample anchors the momenta
    for k in range(126, 140):
        obs.update(ControllerInput(k * T_S, z, np.array([0.0, 0.125, 0.0]), z, z, z), gamma)
    assert obs.counters.updates == 14 and np.abs(obs.estimate).max() < 1e-9  # still: nothing to estimate
    assert load_nmpc().disturbance_observer_start_time_s == 0.5  # config/controllers.yaml


@pytest.mark.parametrize("key, field, value", [
    ("nmpc.disturbance_observer", "disturbance_observer", "yes"),
    ("nmpc.disturbance_observer_gain", "disturbance_observer_gain", 0.0),
    ("nmpc.disturbance_observer_gain", "disturbance_observer_gain", math.nan),
    ("nmpc.disturbance_observer_force_limit", "disturbance_observer_force_limit_n", -1.0),
    ("nmpc.disturbance_observer_torque_limit", "disturbance_observer_torque_limit_nm", 50.0),
    ("nmpc.disturbance_observer_start_time", "disturbance_observer_start_time_s", -0.1),
])
def test_malformed_observer_parameters_are_config_errors_naming_the_key(key, field, value):
    with pytest.raises(ConfigError) as e:
        load_nmpc().with_overrides(**{field: value})
    assert e.value.key == key


def test_the_gain_must_keep_the_discrete_observer_stable_at_the_control_period():
    with pytest.raises(ConfigError) as e:
        load_nmpc().with_overrides(T_s=0.02, T_st=0.1, disturbance_observer_gain=60.0)  # K T_s = 1.2
    assert e.value.key == "nmpc.disturbance_observer_gain"


def test_the_estimate_and_the_true_disturbance_are_topics_of_the_contract():
    topics = CONTRACT.expected({"nmpc.controller": "hybrid"})
    est, truth = topics[TOPICS.disturbance_estimate], topics[TOPICS.truth_disturbance]
    assert est.type == truth.type == "geometry_msgs/msg/WrenchStamped" and est.frame == truth.frame == "world"
    assert est.publishers == {"nmpc"} and truth.publishers == {"simulator"}
    assert not est.subscribers and not truth.subscribers  # observers only: no controller takes the truth
