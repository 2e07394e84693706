"""Contact prediction and the impact model (issue 13, items 1-2): the CasADi code against its
numpy twin, the cache key with the options off, the wall identification, the config rules and
a short closed loop around the touch."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_base.params import load_robot, load_world
from aphi_control.core import contact_prediction as cp
from aphi_control.core import dynamics as dyn
from aphi_control.core import ocp as ocpdef
from aphi_control.core.nmpc_config import load_nmpc
from aphi_sim.core.wall_identification import fit_spring_damper, identify_wall

ROBOT = load_robot()
POINT = (0.0, 2.5, 1.5)


def _on(controller="hybrid", **changes):
    nmpc = load_nmpc(controller=controller)
    cm = dataclasses.replace(nmpc.contact_model, prediction=True, impact_model="spring_damper", **changes)
    return nmpc.with_overrides(contact_model=cm)


def _prediction(nmpc, R_S=np.eye(3), point=POINT):
    return cp.contact_prediction_for(nmpc, ROBOT, R_S, point)


def test_switch_and_impact_force_match_the_numpy_twin():
    c = _prediction(_on())
    p, v = ca.SX.sym("p", 3), ca.SX.sym("v", 3)
    f = ca.Function("f", [p, v], [c.sigma_ca(p), c.impact_force_ca(p, v), c.kappa_ca(0.0, p)])
    rng = np.random.default_rng(1)
    for _ in range(200):
        pw = np.array(POINT) + np.array([0.1, 1.0, 0.1]) * rng.normal(0.0, [1.0, 1e-3, 1.0])
        vw = rng.normal(0.0, 0.05, 3)
        s, fi, k = (np.asarray(o, dtype=float).ravel() for o in f(pw, vw))
        assert s[0] == pytest.approx(float(c.sigma_np(pw)), rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(fi, c.impact_force_np(pw, vw), rtol=1e-10, atol=1e-12)
        assert k[0] == pytest.approx(c.kappa_np(0.0, pw), rel=1e-12, abs=1e-15)
    # the switch: in contact at the face, free 2 mm before it; the impact only beyond the allowance
    assert c.sigma_np(POINT) > 0.5 and c.sigma_np(np.array(POINT) - [0.0, 0.002, 0.0]) < 1e-3
    v_allowed = c.impact_allowed_n / c.impact_z_nspm
    assert c.impact_force_np(POINT, [0.0, 0.5 * v_allowed, 0.0])[1] > -1e-3
    assert c.impact_force_np(POINT, [0.0, 0.05, 0.0])[1] == pytest.approx(
        -(c.impact_z_nspm * 0.05 - c.impact_allowed_n) * c.sigma_np(POINT), rel=1e-6)
    assert c.kappa_np(1.0, np.array(POINT) - [0.0, 0.5, 0.0]) == 1.0  # measured contact wins


@pytest.mark.parametrize("variant", ["hybrid", "impedance"])
def test_prediction_model_with_contact_matches_numpy(variant):
    nmpc = _on(variant)
    c = _prediction(nmpc)
    f = dyn.prediction_model(ROBOT, variant, np.eye(3), "euler", contact=c)
    mc = dyn.ModelConstants.from_robot(ROBOT)
    rng = np.random.default_rng(2)
    for kappa in (0.0, 1.0):
        for d in (-0.01, -0.0003, 0.0, 0.0004):
            x = np.zeros(21)
            x[dyn.P] = np.array(POINT) + [rng.normal(0, 0.1), d, rng.normal(0, 0.1)]
            x[dyn.V] = rng.normal(0, 0.05, 3)
            x[dyn.ETA] = rng.normal(0, 0.05, 3)
            x[dyn.OMEGA] = rng.normal(0, 0.1, 3)
            x[dyn.GAMMA] = 5.0 + rng.normal(0, 0.3, 6)
            x[dyn.FC] = [0.0, -rng.uniform(0, 5), 0.0]
            u = rng.normal(0, 1.0, 6)
            xdot = np.asarray(f(x, u, [kappa])[0]).ravel()
            np.testing.assert_allclose(xdot, dyn.prediction_model_np(mc, variant, x, u, kappa, contact=c),
                                       rtol=1e-10, atol=1e-10)


def _old_key(defn) -> str:
    """The cache key as it was before issue 13 (no entry for an option that is off)."""
    d = dataclasses.asdict(defn)
    for k in ocpdef._OPTIONAL_FIELDS:
        assert d.pop(k) is None
    assert d.pop("disturbance") is False
    payload = json.dumps({"def": d, "casadi": ca.__version__, "code": ocpdef.CODE_VERSION,
                          "sources": ocpdef._model_sources_digest()}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


@pytest.mark.parametrize("controller", ["hybrid", "impedance", "cascaded"])
def test_off_keeps_the_definition_and_its_key(controller):
    off = ocpdef.OcpDefinition.from_params(ROBOT, load_nmpc(controller=controller), np.eye(3), surface_point_m=POINT)
    assert off.contact is None
    assert off.key() == _old_key(off)
    if controller != "cascaded":
        on = ocpdef.OcpDefinition.from_params(ROBOT, _on(controller), np.eye(3), surface_point_m=POINT)
        other = ocpdef.OcpDefinition.from_params(ROBOT, _on(controller), np.eye(3), surface_point_m=(0.0, 2.4, 1.5))
        assert len({off.key(), on.key(), other.key()}) == 3  # cached per surface


def test_outputs_with_the_option_off_are_the_thesis_outputs():
    """Off: the output function is built from the very expressions of the thesis (same CasADi graph)."""
    off = ocpdef.OcpDefinition.from_params(ROBOT, load_nmpc(controller="hybrid"), np.eye(3))
    thesis = dataclasses.replace(off, contact=None)
    assert str(ocpdef.output_function(off, ROBOT)) == str(ocpdef.output_function(thesis, ROBOT))
    h_off = ocpdef.output_function(off, ROBOT)
    on = ocpdef.OcpDefinition.from_params(ROBOT, _on(), np.eye(3), surface_point_m=POINT)
    h_on = ocpdef.output_function(on, ROBOT)
    x = np.zeros(21)
    x[dyn.P] = POINT
    x[dyn.V] = [0.0, 0.05, 0.0]  # at the face at 5 cm/s: the predicted impact shows in the force row
    P = np.zeros(ocpdef.NP)
    y_off, y_on = (np.asarray(h(x, P)).ravel() for h in (h_off, h_on))
    c = cp.ContactPrediction.from_tuple(on.contact)
    assert y_on[19] - y_off[19] == pytest.approx(c.impact_force_np(x[dyn.P], x[dyn.V])[1], rel=1e-9)


def test_fit_recovers_a_known_spring_damper():
    k, d, m, h = 2.0e4, 150.0, 3.0, 1e-5
    x, v, rows = 0.0, 0.05, []
    for _ in range(2000):
        f = k * x + d * v
        rows.append((x, v, f))
        v -= h * f / m
        x += h * v
    data = np.array(rows)
    k_fit, d_fit, rms = fit_spring_damper(data[:, 0], data[:, 1], data[:, 2])
    assert k_fit == pytest.approx(k, rel=1e-9) and d_fit == pytest.approx(d, rel=1e-9) and rms < 1e-9


def test_identification_of_the_simulated_wall():
    """The config's k, d came from this identification; MuJoCo's solref time constant tc gives
    d ~ 1/tc and k ~ 1/tc^2: doubling tc halves the identified d and divides k by 3.3 (not 4: the
    solimp impedance grows with the larger penetration of the softer wall)."""
    world = load_world()
    fit = identify_wall(ROBOT, world)
    cm = load_nmpc(controller="hybrid").contact_model
    assert fit.stiffness_npm == pytest.approx(cm.stiffness_npm, rel=0.01)
    assert fit.damping_nspm == pytest.approx(cm.damping_nspm, rel=0.01)
    soft = dataclasses.replace(world, contact=dataclasses.replace(world.contact, solref=(0.01, 1.0)))
    slow = identify_wall(ROBOT, soft)
    assert 3.0 <= fit.stiffness_npm / slow.stiffness_npm <= 4.2
    assert fit.damping_nspm / slow.damping_nspm == pytest.approx(2.0, rel=0.05)
    # the collision peak per touch speed is the damping (damping-dominated, as the impact model says)
    z = cp.impact_force_per_velocity(fit.stiffness_npm, fit.damping_nspm, ROBOT.mass_kg)
    for v, peak in fit.impact_peaks:
        assert peak == pytest.approx(z * v, rel=0.15)


def test_config_rules():
    nmpc = load_nmpc(controller="hybrid")
    with pytest.raises(ConfigError, match="nmpc.impact_model"):
        nmpc.with_overrides(contact_model=dataclasses.replace(nmpc.contact_model, impact_model="spring_damper"))
    casc = load_nmpc(controller="cascaded")
    with pytest.raises(ConfigError, match="nmpc.contact_prediction"):
        casc.with_overrides(contact_model=dataclasses.replace(casc.contact_model, prediction=True))
    with pytest.raises(Exception, match="surface"):
        cp.contact_prediction_for(_on(), ROBOT, np.eye(3), None)


SHORT = """/**:
  ros__parameters:
    scenario:
      name: {name}
      description: "hybrid touch from 3 cm at about 7 cm/s"
      controller: hybrid
      task: push
      wall: low
      frame: surface
      duration: 2.5
      seed: 0
      waypoints:
        times: [0.0, 0.5, 2.5]
        positions: [0.0, -0.03, 0.0,  0.0, -0.03, 0.0,  0.0, 0.05, 0.0]
        yaws_deg: [0.0, 0.0, 0.0]
      force_steps:
        times: [0.0]
        forces: [0.0, -4.0, 0.0]
      phases:
        names: [approach, push]
        times: [0.0, 0.8]
      overrides:
        contact_prediction: true
        impact_model: spring_damper
"""
SHORT_BOUND_N = 15.0
"""Without the options this touch peaks at 39.5 N (truth feedback); with them 8.2 N."""


def test_short_closed_loop_touch_is_gentle(tmp_path: Path):
    from aphi.experiments.loop import build_closed_loop
    from aphi.experiments.metrics import contact_metrics
    from aphi.scenario import load_scenario

    path = tmp_path / "touch_short_predictive.yaml"
    path.write_text(SHORT.format(name="touch_short_predictive"))
    sc = load_scenario(str(path))
    loop, _, nmpc = build_closed_loop(sc, 0, truth=True)
    log = loop.run(2.2)
    m = contact_metrics(log.t, log.f_contact_truth, log.f_ref, log.phase, dt=nmpc.T_s, has_force_reference=True)
    assert m["first_contact_s"] is not None and m["first_contact_s"] < 2.0
    assert m["impact_peak_N"] <= SHORT_BOUND_N, m["impact_peak_N"]
    assert m["touchdown_out_of_contact_s"] <= 0.010 + 1e-9
    assert math.isfinite(log.t_solve_ms.max()) and all(s == "ok" for s in log.status)


def test_campaign_targets_of_the_predictive_runs():
    from aphi.experiments.campaign import QUALITY, _judge, _task_specs

    def metrics(impact, td_out, toc, losses=0):
        return {"contact": {"first_contact_s": 11.9, "contact_established_s": 11.9, "impact_peak_N": impact,
                            "touchdown_out_of_contact_s": td_out, "time_out_of_contact_s": toc, "losses": losses}}

    specs = _task_specs("hybrid_push_low_predictive")
    assert [s[1] for s in specs] == [QUALITY] * 3
    good, bad = metrics(4.8, 0.0, 0.008), metrics(8.5, 0.004, 0.008, 1)
    assert [_judge(s, "x", good, None)["pass"] for s in specs] == [True, True, True]
    assert [_judge(s, "x", bad, None)["pass"] for s in specs] == [False, False, False]
    fast = _task_specs("hybrid_push_low_fast_predictive")
    assert [_judge(s, "x", metrics(14.0, 0.1, 0.0), None)["pass"] for s in fast] == [True, True, True]
    assert _task_specs("hybrid_push_low_fast") == []


def test_held_force_option_rules_and_record():
    """nmpc.contact_model.held_force: impedance and hybrid only (the predictive admittance has its own
    key), off by default, recorded in the options only when on."""
    assert load_nmpc(controller="impedance").contact_model.held_force is False
    for controller in ("impedance", "hybrid"):
        on = _on(controller, held_force=True)
        assert on.contact_model.options()["held_force"] is True
    assert "held_force" not in _on("impedance").contact_model.options()
    for controller in ("admittance", "cascaded"):
        nmpc = load_nmpc(controller=controller)
        with pytest.raises(ConfigError, match="nmpc.contact_model.held_force"):
            nmpc.with_overrides(contact_model=dataclasses.replace(nmpc.contact_model, held_force=True))


def test_touch_push_setpoint_gives_the_least_push_beyond_the_face_only():
    """nmpc.contact_model.touch_push: K_n d' >= push where the reference is >= d_0 beyond the face,
    faded in over d_0, the thesis setpoint where it already asks for more or is before the face."""
    n = np.array([0.0, 1.0, 0.0])
    d = np.array([-0.01, 0.0, 0.5 * cp.TOUCH_PUSH_RAMP_M, 0.02, 0.5])
    p_ref = np.array(POINT) + np.outer(d, n) + np.array([0.3, 0.0, -0.1])
    before = p_ref.copy()
    cp.touch_push_setpoint(p_ref, POINT, n, 6.0, 1.0)
    push = 6.0 * (p_ref - np.array(POINT)) @ n
    np.testing.assert_allclose(push, [-0.06, 0.0, 0.5, 1.0, 3.0], atol=1e-12)
    np.testing.assert_array_equal(p_ref[:, [0, 2]], before[:, [0, 2]])  # along the surface: unchanged
    with pytest.raises(ConfigError, match="nmpc.contact_model.touch_push"):
        _on("hybrid", touch_push_n=1.0)
    nmpc = load_nmpc(controller="impedance")
    with pytest.raises(ConfigError, match="nmpc.contact_model.touch_push"):  # needs the surface (prediction)
        nmpc.with_overrides(contact_model=dataclasses.replace(nmpc.contact_model, touch_push_n=1.0))
    assert _on("impedance", touch_push_n=1.0).contact_model.options()["touch_push_N"] == 1.0


def test_impact_onset_weights_the_impact_row_only_close_to_the_face():
    """nmpc.contact_model.impact_onset_distance: the impedance's impact row weighs impact_weight in
    contact mode or within the onset of the face (measured), 0 farther out; the option's rules and
    record; PredictiveOptions writes the row's weight of every stage before the solve."""
    from types import SimpleNamespace

    from aphi_control.core.predictive_options import PredictiveOptions

    assert cp.impact_row_weight(-0.016, 0, 0.015, 0.1) == 0.0
    assert cp.impact_row_weight(-0.015, 0, 0.015, 0.1) == 0.1
    assert cp.impact_row_weight(-0.5, 1, 0.015, 0.1) == 0.1  # contact mode: always
    assert load_nmpc(controller="impedance").contact_model.impact_onset_m == 0.0
    on = _on("impedance", impact_onset_m=0.015)
    assert on.contact_model.options()["impact_onset_distance_m"] == 0.015
    assert "impact_onset_distance_m" not in _on("impedance").contact_model.options()
    with pytest.raises(ConfigError, match="nmpc.contact_model.impact_onset_distance"):
        _on("hybrid", impact_onset_m=0.015)  # its impact is in the force row
    imp = load_nmpc(controller="impedance")
    with pytest.raises(ConfigError, match="nmpc.contact_model.impact_onset_distance"):  # needs the impact model
        imp.with_overrides(contact_model=dataclasses.replace(imp.contact_model, prediction=True, impact_onset_m=0.015))
    contact = _prediction(on).as_tuple()
    ny = 12 + cp.extra_outputs("impedance", contact)
    rti = SimpleNamespace(defn=SimpleNamespace(friction_spec=None, contact=contact), constraints=None, ny=ny, robot=None,
                          layout=SimpleNamespace(FC=dyn.FC, V=dyn.V, P=dyn.P, has_force=True),
                          P=np.zeros((on.N + 1, ocpdef.NP)), W=np.ones((on.N + 1, ny)), fill_constraints=lambda x: None)
    opts = PredictiveOptions(rti, on, np.eye(3), None)
    for y_ee, kappa, w in ((2.45, 0, 0.0), (2.49, 0, on.contact_model.impact_weight), (2.3, 1, on.contact_model.impact_weight)):
        inp = SimpleNamespace(p_world_ee=np.array([0.0, y_ee, 1.5]))
        opts.before_solve(inp, np.zeros(21), kappa)
        np.testing.assert_array_equal(rti.W[:, -1], w)
        np.testing.assert_array_equal(rti.W[:, :-1], 1.0)  # the other rows untouched
