"""SafetySupervisor and RotorFailureDetector on synthetic inputs (no simulator)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aphi_control.core.controllers import ControllerCounters, StepResult
from aphi_base.errors import ConfigError
from aphi_control.core.esc import EscModel
from aphi_control.core.rotor_failure import RotorFailureDetector, RotorFailureParams
from aphi_control.core.safety import MODE_HOLD, MODE_NOMINAL, MODE_SAFE_RETRACT, SafetySupervisor, load_safety_params
from aphi_control.core.state import ControllerInput
from aphi_base.trajectory import ReferenceHorizon

T_S = 0.004
N, T_ST = 10, 0.1
HOVER_HZ = 65.0


class FakeController:
    """Returns a command that moves by +0.1 Hz per step; ``nan_next`` makes the next one NaN."""

    def __init__(self) -> None:
        self.gamma_cmd = np.full(6, 5.3)
        self.counters = ControllerCounters()
        self.calls: list[tuple[ControllerInput, ReferenceHorizon]] = []
        self.w = HOVER_HZ
        self.nan_next = 0

    def reset(self, gamma_n=None) -> None:
        self.counters = ControllerCounters()

    def step(self, inp, ref) -> StepResult:
        self.counters.steps += 1
        self.calls.append((inp, ref))
        self.w += 0.1
        w = np.full(6, self.w)
        g = np.full(6, 5.3 + 0.001 * self.counters.steps)
        if self.nan_next > 0:
            self.nan_next -= 1
            w[2] = math.nan
            g[2] = math.nan
        self.gamma_cmd = g
        return StepResult(t=inp.t, u=np.zeros(6), gamma_cmd_n=g, rotor_speed_cmd_hz=w, status="ok", qp_status=0,
                          qp_iterations=3, kappa=1, fallback=None, t_solve_ms=1.0, t_lin_ms=0.5, t_qp_ms=0.3,
                          t_other_ms=0.2, cost=1.0, X_pred=np.zeros((N + 1, 21)), U_pred=np.zeros((N, 6)))


def make_input(t, valid=True, p=(0.0, 2.5, 1.5)) -> ControllerInput:
    return ControllerInput(t=t, p_world_ee=np.array(p, float), v_world_ee=np.zeros(3), eta=np.zeros(3),
                           omega_body=np.zeros(3), f_contact_surface=np.array([0.0, -4.0, 0.0]), valid=valid)


def ref_at(t) -> ReferenceHorizon:
    return ReferenceHorizon.hold((0.0, 2.55, 1.5), 0.0, N, T_ST, t0=t, f_ref=(0.0, -4.0, 0.0))


def supervisor(**kw):
    """A supervisor judging the validity flag from the first step (the start-up settle has its own test)."""
    ctl = FakeController()
    kw.setdefault("validity_settle_s", 0.0)
    params = dataclasses.replace(load_safety_params(), **kw)  # the packaged values, some replaced
    return SafetySupervisor(ctl, params, initial_command_hz=np.full(6, HOVER_HZ)), ctl


def run_good(sup, k0, k1):
    res = None
    for k in range(k0, k1):
        t = k * T_S
        res = sup.step(make_input(t), ref_at(t), now=t)
    return res


def test_nominal_passes_through():
    sup, ctl = supervisor()
    res = run_good(sup, 0, 5)
    assert sup.mode == MODE_NOMINAL
    assert len(ctl.calls) == 5
    assert res.status == "ok"
    assert sup.counters.as_dict()["steps"] == 5
    assert sup.counters.stale_estimates == 0 and sup.counters.safe_mode_entries == 0
    assert sup.inner is ctl  # the harness reads inner.gamma_cmd
    assert sup._ref is None  # the harness then logs the reference it passed


def test_stale_estimate_holds_then_safe_retract_and_waits_for_fresh_data():
    sup, ctl = supervisor()
    last = run_good(sup, 0, 10)
    t_est = 9 * T_S  # the estimate stops updating
    calls = len(ctl.calls)
    modes, commands = [], []
    for k in range(10, 60):
        t = k * T_S
        res = sup.step(make_input(t_est), ref_at(t), now=t)
        modes.append(sup.mode)
        commands.append(res.rotor_speed_cmd_hz)
        assert np.all(np.isfinite(res.rotor_speed_cmd_hz))
    # ages 4..20 ms are fresh; 24 ms (k = 15) is the first stale one
    assert modes[:5] == [MODE_NOMINAL] * 5
    assert modes[5] == MODE_HOLD
    first_stale = 15 * T_S
    k_safe = [i for i, m in enumerate(modes) if m == MODE_SAFE_RETRACT][0] + 10
    assert k_safe * T_S == pytest.approx(first_stale + 0.1, abs=1e-9)
    # held commands repeat the last command; stale data in safe mode keeps holding (no new calls)
    for w in commands[5:]:
        np.testing.assert_array_equal(w, commands[4])
    assert len(ctl.calls) == calls + 5
    c = sup.counters
    assert c.stale_estimates == 60 - 15
    assert c.safe_mode_entries == 1
    assert c.held_commands == 45
    assert last.status == "ok"
    # fresh data again: the controller runs on the retract horizon, the mode stays latched
    t = 60 * T_S
    sup.step(make_input(t), ref_at(t), now=t)
    assert sup.mode == MODE_SAFE_RETRACT
    inp, ref = ctl.calls[-1]
    assert np.all(ref.f_contact_surface == 0.0)
    assert ref.p_world_ee[0, 1] <= 2.5 + 1e-12
    assert ref.p_world_ee[-1, 1] < ref.p_world_ee[0, 1]  # moving away from the wall (-y_S)


def test_an_invalid_flag_counts_only_after_the_start_up_settle():
    sup, ctl = supervisor(validity_settle_s=0.2)
    for k in range(50):  # 0.2 s flagged invalid from the first step on: pom's start-up convergence
        t = k * T_S
        sup.step(make_input(t, valid=False), ref_at(t), now=t)
        assert sup.mode == MODE_NOMINAL
    assert len(ctl.calls) == 50 and sup.safety_counters.invalid_estimates == 0
    t = 50 * T_S
    res = sup.step(make_input(t, valid=False), ref_at(t), now=t)
    assert sup.mode == MODE_HOLD and res.status == "hold_invalid_estimate"
    nan = make_input(0.0, valid=True)
    sup2, _ = supervisor(validity_settle_s=0.2)
    nan.p_world_ee[0] = math.nan  # the settle never excuses a non-finite estimate
    assert sup2.step(nan, ref_at(0.0), now=0.0).status == "hold_nonfinite_estimate"


def test_invalid_estimate_holds_then_retracts_along_minus_y():
    sup, ctl = supervisor(retract_distance_m=0.3, retract_time_s=2.0)
    run_good(sup, 0, 10)
    calls = len(ctl.calls)
    for k in range(10, 35):  # 0.1 s of invalid estimates: hold
        t = k * T_S
        res = sup.step(make_input(t, valid=False), ref_at(t), now=t)
        assert sup.mode == MODE_HOLD
        assert res.fallback == "hold" and res.status == "hold_invalid_estimate"
    assert len(ctl.calls) == calls
    t_entry = 35 * T_S
    sup.step(make_input(t_entry, valid=False), ref_at(t_entry), now=t_entry)
    assert sup.mode == MODE_SAFE_RETRACT
    assert sup.t_safe_entry == pytest.approx(t_entry)
    # fresh (even if invalid) estimates are used for the retract
    assert len(ctl.calls) == calls + 1
    for k in range(36, 36 + int(2.5 / T_S)):
        t = k * T_S
        sup.step(make_input(t, valid=False), ref_at(t), now=t)
    _, ref = ctl.calls[-1]
    np.testing.assert_allclose(ref.p_world_ee[0], [0.0, 2.5 - 0.3, 1.5], atol=1e-12)  # hovering at the target
    np.testing.assert_allclose(ref.v_world_ee, 0.0, atol=1e-12)
    assert np.all(ref.f_contact_surface == 0.0)
    assert sup._ref is ref  # logged by the harness
    assert sup.counters.invalid_estimates == 25 + 1 + int(2.5 / T_S)
    assert sup.counters.safe_mode_entries == 1


def test_short_invalid_spell_returns_to_nominal():
    sup, ctl = supervisor()
    run_good(sup, 0, 5)
    for k in range(5, 15):  # 40 ms < hold_time
        t = k * T_S
        sup.step(make_input(t, valid=False), ref_at(t), now=t)
    assert sup.mode == MODE_HOLD
    run_good(sup, 15, 20)
    assert sup.mode == MODE_NOMINAL
    assert sup.counters.safe_mode_entries == 0
    # a new bad spell starts a new hold timer
    for k in range(20, 40):
        t = k * T_S
        sup.step(make_input(t, valid=False), ref_at(t), now=t)
    assert sup.mode == MODE_HOLD


def test_nonfinite_estimate_is_never_fed_to_the_controller():
    sup, ctl = supervisor()
    run_good(sup, 0, 3)
    bad = make_input(3 * T_S)
    bad.p_world_ee[0] = math.nan
    n = len(ctl.calls)
    res = sup.step(bad, ref_at(3 * T_S), now=3 * T_S)
    assert len(ctl.calls) == n
    assert res.status == "hold_nonfinite_estimate"
    assert np.all(np.isfinite(res.rotor_speed_cmd_hz))


def test_nan_command_never_passes():
    sup, ctl = supervisor()
    good = run_good(sup, 0, 3)
    ctl.nan_next = 2
    for k in range(3, 5):
        t = k * T_S
        res = sup.step(make_input(t), ref_at(t), now=t)
        assert np.all(np.isfinite(res.rotor_speed_cmd_hz)) and np.all(np.isfinite(res.gamma_cmd_n))
        np.testing.assert_array_equal(res.rotor_speed_cmd_hz, good.rotor_speed_cmd_hz)
        np.testing.assert_array_equal(ctl.gamma_cmd, good.gamma_cmd_n)  # controller state repaired
        assert res.status == "nonfinite_command_blocked"
    assert sup.counters.nonfinite_commands_blocked == 2
    res = sup.step(make_input(5 * T_S), ref_at(5 * T_S), now=5 * T_S)
    assert res.status == "ok" and np.all(np.isfinite(res.rotor_speed_cmd_hz))


def test_nan_first_command_falls_back_to_the_initial_command():
    sup, ctl = supervisor()
    ctl.nan_next = 1
    res = sup.step(make_input(0.0), ref_at(0.0), now=0.0)
    np.testing.assert_array_equal(res.rotor_speed_cmd_hz, np.full(6, HOVER_HZ))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.integers(0, 8), st.integers(0, 16), st.integers(0, 8)),
                min_size=1, max_size=60))
def test_random_faults_never_give_a_nonfinite_command(events):
    """Any mix of NaN commands, invalid and stale estimates, stale references and forces: every
    output command is finite."""
    sup, ctl = supervisor()
    t_est = 0.0
    for k, (nan_cmd, valid, lag, ref_lag, force_lag) in enumerate(events):
        now = k * T_S
        t_est = max(t_est, now - lag * T_S)
        ctl.nan_next = int(nan_cmd)
        res = sup.step(make_input(t_est, valid=valid), ref_at(now - ref_lag * T_S), now=now,
                       force_t=now - force_lag * T_S)
        assert res.rotor_speed_cmd_hz.shape == (6,)
        assert np.all(np.isfinite(res.rotor_speed_cmd_hz))


def test_own_clock_and_clock_callable():
    sup, ctl = supervisor()
    for k in range(3):  # no now: the supervisor counts T_s per step from the first inp.t
        sup.step(make_input(k * T_S), ref_at(k * T_S))
    assert sup.mode == MODE_NOMINAL
    for _ in range(10):  # the estimate repeats: stale after 20 ms on the own clock
        sup.step(make_input(2 * T_S), ref_at(0.0))
    assert sup.mode == MODE_HOLD and sup.counters.stale_estimates == 10 - 5
    clock_now = [1.0]
    sup2 = SafetySupervisor(FakeController(), clock=lambda: clock_now[0], initial_command_hz=np.full(6, HOVER_HZ))
    sup2.step(make_input(0.95), ref_at(1.0))
    assert sup2.counters.stale_estimates == 1


def test_rotor_failure_notification_goes_straight_to_safe_retract():
    sup, ctl = supervisor()
    run_good(sup, 0, 5)
    sup.notify_rotor_failure(5 * T_S, 0)
    assert sup.mode == MODE_SAFE_RETRACT
    assert sup.counters.rotor_failures == 1 and sup.counters.safe_mode_entries == 1
    sup.step(make_input(5 * T_S), ref_at(5 * T_S), now=5 * T_S)
    assert np.all(ctl.calls[-1][1].f_contact_surface == 0.0)
    sup.reset()
    assert sup.mode == MODE_NOMINAL and sup.counters.safe_mode_entries == 0


def test_stale_reference_retracts_at_once_on_the_live_estimate():
    sup, ctl = supervisor(max_reference_age_s=0.05)
    run_good(sup, 0, 10)
    ref_frozen = ref_at(9 * T_S)  # the reference source died after t = 36 ms
    modes = []
    for k in range(10, 30):
        t = k * T_S
        sup.step(make_input(t), ref_frozen, now=t)
        modes.append(sup.mode)
    # ages 4..48 ms are fine (the last horizon is flown), 52 ms (k = 22) is stale: retract, no hold
    assert modes[:12] == [MODE_NOMINAL] * 12 and modes[12:] == [MODE_SAFE_RETRACT] * 8
    assert sup.t_safe_entry == pytest.approx(22 * T_S) and sup.safe_reason == "stale_reference"
    assert sup.counters.stale_references == 8 and sup.counters.held_commands == 0
    assert sup.bad_since is None  # the estimate never went bad
    _, ref = ctl.calls[-1]
    assert np.all(ref.f_contact_surface == 0.0) and ref.p_world_ee[-1, 1] < ref.p_world_ee[0, 1]
    assert ref is not ref_frozen


def test_stale_force_retracts_with_the_force_taken_as_zero():
    sup, ctl = supervisor(max_force_age_s=0.02)
    for k in range(10):  # the force may lag the estimate by up to 20 ms
        t = k * T_S
        sup.step(make_input(t), ref_at(t), now=t, force_t=max(0.0, t - 0.02))
    assert sup.mode == MODE_NOMINAL and sup.counters.stale_forces == 0
    assert np.all(ctl.calls[-1][0].f_contact_surface == [0.0, -4.0, 0.0])
    t = 10 * T_S
    sup.step(make_input(t), ref_at(t), now=t, force_t=t - 0.024)
    assert sup.mode == MODE_SAFE_RETRACT and sup.safe_reason == "stale_force"
    inp, ref = ctl.calls[-1]
    assert np.all(inp.f_contact_surface == 0.0) and np.all(ref.f_contact_surface == 0.0)
    sup2, _ = supervisor()
    sup2.step(make_input(0.0), ref_at(0.0), now=0.0, force_t=-math.inf)  # never measured
    assert sup2.mode == MODE_SAFE_RETRACT and sup2.counters.stale_forces == 1


def test_a_dead_estimator_holds_first_even_when_its_downstream_goes_stale():
    """pom dead: the estimate and everything derived from it (the F/T bridge's force) stop together;
    the estimate's hold comes first and the entry reason is the estimate."""
    sup, ctl = supervisor()
    run_good(sup, 0, 10)
    t_est = 9 * T_S
    for k in range(10, 45):
        t = k * T_S
        sup.step(make_input(t_est), ref_at(t), now=t, force_t=t_est)
    assert sup.safe_reason == "stale_estimate"
    assert sup.bad_since == pytest.approx(15 * T_S)
    assert sup.t_safe_entry == pytest.approx(15 * T_S + 0.1)
    assert sup.counters.stale_forces > 0


def test_safe_reason_names_the_cause():
    sup, _ = supervisor()
    run_good(sup, 0, 2)
    assert sup.safe_reason is None
    for k in range(2, 40):
        t = k * T_S
        sup.step(make_input(t, valid=False), ref_at(t), now=t)
    assert sup.safe_reason == "invalid_estimate"
    sup.reset()
    assert sup.safe_reason is None and sup.bad_since is None
    sup.notify_rotor_failure(0.1, 4)
    assert sup.safe_reason == "rotor_failure"


def test_counters_dict_merges_controller_and_supervisor():
    sup, _ = supervisor()
    run_good(sup, 0, 2)
    d = sup.counters.as_dict()
    for k in ("steps", "qp_failures", "stale_estimates", "invalid_estimates", "safe_mode_entries",
              "nonfinite_commands_blocked", "stale_references", "stale_forces"):
        assert k in d
    assert all(isinstance(v, int) for v in d.values())


@pytest.mark.parametrize("kw", [
    {"max_estimate_age_s": 0.0}, {"max_estimate_age_s": math.nan}, {"hold_time_s": -1.0},
    {"retract_distance_m": math.inf}, {"retract_distance_m": 50.0}, {"retract_time_s": "2"},
    {"surface_normal_world": (0.0, 0.0, 0.0)}, {"surface_normal_world": (0.0, 1.0)},
    {"surface_normal_world": (0.0, math.nan, 1.0)}, {"control_period_s": True},
    {"max_reference_age_s": 0.0}, {"max_force_age_s": -0.02}, {"max_force_age_s": math.inf},
])
def test_params_are_validated(kw):
    with pytest.raises(ConfigError):
        dataclasses.replace(load_safety_params(), **kw)  # replace() runs the validation again


def test_supervisor_needs_an_initial_command_it_can_derive():
    class Bare:
        counters = ControllerCounters()

        def step(self, inp, ref):  # pragma: no cover - never called
            raise AssertionError

    with pytest.raises(ConfigError):
        SafetySupervisor(Bare())


# --------------------------------------------------------------------------- rotor failure detector


def _esc_run(robot, det, cmd_fn, fault_fn, steps, dt=0.001):
    esc = EscModel(robot)
    esc.reset(HOVER_HZ, armed=True)
    det.reset()
    det.update(0.0, np.full(6, HOVER_HZ), esc.speed_hz, dt)
    for k in range(1, steps + 1):
        t = k * dt
        cmd = cmd_fn(t)
        w = esc.step(cmd, dt)
        w = fault_fn(t, w)
        det.update(t, cmd, w, dt)
    return det


def test_rotor_detector_quiet_on_healthy_rotors(robot):
    det = RotorFailureDetector(robot, RotorFailureParams(residual_threshold_hz=8.0, persistence_s=0.01))
    _esc_run(robot, det, lambda t: np.full(6, HOVER_HZ) + 10 * math.sin(20 * t), lambda t, w: w, 1000)
    assert not det.failed and det.residual_hz.max() < 1e-9


def test_rotor_detector_finds_a_rotor_off(robot):
    det = RotorFailureDetector(robot, RotorFailureParams(residual_threshold_hz=8.0, persistence_s=0.01))

    def off(t, w):
        if t >= 0.2:
            w[3] = 0.0
        return w

    _esc_run(robot, det, lambda t: np.full(6, HOVER_HZ), off, 400)
    assert det.failed_rotor == 3
    assert 0.2 + 0.01 - 1e-9 <= det.t_detect <= 0.2 + 0.012


def test_rotor_detector_finds_a_stuck_rotor_and_ignores_nan(robot):
    det = RotorFailureDetector(robot, RotorFailureParams(residual_threshold_hz=8.0, persistence_s=0.01))

    def stuck(t, w):
        if t >= 0.1:
            w[1] = HOVER_HZ
        return w

    _esc_run(robot, det, lambda t: np.full(6, HOVER_HZ + (20.0 if t > 0.1 else 0.0)), stuck, 300)
    assert det.failed_rotor == 1
    n = det.rejected_samples
    det.update(1.0, np.full(6, math.nan), np.full(6, HOVER_HZ), 0.001)
    assert det.rejected_samples == n + 1
