"""The run metrics on synthetic signals with known answers (no simulation)."""
import numpy as np
import pytest

from aphi.experiments import metrics as M

DT = 0.004


def _timeline(T=30.0, phases=((0.0, "approach"), (10.0, "push"), (20.0, "slide"), (28.0, "retract"))):
    t = np.arange(0.0, T, DT)
    labels = []
    for tk in t:
        name = ""
        for t0, n in phases:
            if tk >= t0 - 1e-12:
                name = n
        labels.append(name)
    return t, labels


def _push(t, t_contact=11.0, fy=-4.0):
    f = np.zeros((t.size, 3))
    f[t >= t_contact, 1] = fy
    return f


def _ref(t, fy=-4.0):
    r = np.zeros((t.size, 3))
    r[:, 1] = fy
    return r


def _gap(f, t, t0, dur):
    f[(t >= t0 - 1e-9) & (t < t0 + dur - 1e-9)] = 0.0


def test_first_contact_threshold_is_0_05_N():
    t, ph = _timeline()
    f = _push(t)
    f[(t >= 10.5) & (t < 10.6), 1] = -0.04  # below the threshold: not contact
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["first_contact_s"] == pytest.approx(11.0)
    assert c["losses"] == 0


def test_no_contact_gives_nulls_not_zero_losses():
    """A run that never touches has no losses to count: null, so no "0 losses" target can pass
    on it (issue 11: before, the empty loss window gave 0)."""
    t, ph = _timeline()
    c = M.contact_metrics(t, np.zeros((t.size, 3)), _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["first_contact_s"] is None and c["contact_established_s"] is None
    assert c["contact_established"] is False
    for key in M.CONTACT_KEYS + ("touchdown_bounces", "touchdown_out_of_contact_s", "impact_peak_N"):
        assert c[key] is None, key


def test_losses_count_from_establishment_with_a_10ms_minimum():
    """Losses from the start of the established spell (no grace after the first touch, issue 11);
    spells of 1-2 control steps are flickers; the retract phase is not judged."""
    t, ph = _timeline()
    f = _push(t)
    _gap(f, t, 11.5, 0.100)   # 0.5 s after the established spell started: a loss
    _gap(f, t, 13.0, 0.008)   # 2 samples = 8 ms < 10 ms: a flicker
    _gap(f, t, 14.0, 0.012)   # 3 samples = 12 ms: a loss
    _gap(f, t, 15.0, 0.500)   # a loss
    _gap(f, t, 21.0, 0.040)   # in the slide phase: a loss
    _gap(f, t, 28.5, 0.500)   # retract phase: not counted
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["contact_established_s"] == pytest.approx(11.0)
    assert c["touchdown_bounces"] == 0 and c["touchdown_duration_s"] == pytest.approx(0.0)
    assert c["losses"] == 4
    assert c["contact_flickers"] == 1
    assert c["longest_loss_s"] == pytest.approx(0.5)
    assert c["time_out_of_contact_s"] == pytest.approx(0.1 + 0.008 + 0.012 + 0.5 + 0.04, abs=1e-9)


def test_loss_cut_by_the_end_of_the_contact_phases_counts_its_part_inside():
    t, ph = _timeline()
    f = _push(t)
    _gap(f, t, 27.9, 0.2)  # 0.1 s of it before the retract phase starts at 28 s
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["losses"] == 1
    assert c["longest_loss_s"] == pytest.approx(0.1, abs=DT)


def test_touchdown_bounces_are_reported_apart_from_the_losses():
    """First touch, two bounces (100 ms and 8 ms), then the established spell."""
    t, ph = _timeline()
    f = _push(t, 11.0)
    _gap(f, t, 11.004, 0.100)   # first touch lasts one step, then 100 ms off the wall
    _gap(f, t, 11.156, 0.008)   # back for 52 ms, off again for 8 ms
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["first_contact_s"] == pytest.approx(11.0)
    assert c["contact_established_s"] == pytest.approx(11.164)
    assert c["touchdown_bounces"] == 2
    assert c["touchdown_out_of_contact_s"] == pytest.approx(0.108, abs=1e-9)
    assert c["touchdown_longest_spell_s"] == pytest.approx(0.100, abs=1e-9)
    assert c["touchdown_duration_s"] == pytest.approx(0.164, abs=1e-9)
    assert c["losses"] == 0


def test_contact_never_established_nulls_every_contact_value():
    """Touches of 0.1 s at most: no spell of 0.2 s, so contact is never established; the touchdown
    is reported up to the end of the contact phases, every other contact value is null."""
    t, ph = _timeline()
    f = np.zeros((t.size, 3))
    for t0 in np.arange(11.0, 27.0, 0.5):
        f[(t >= t0 - 1e-9) & (t < t0 + 0.1 - 1e-9), 1] = -4.0
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["first_contact_s"] == pytest.approx(11.0)
    assert c["contact_established_s"] is None and c["contact_established"] is False
    assert c["touchdown_bounces"] == 32  # 31 gaps between the touches, one after the last
    for key in M.CONTACT_KEYS:
        assert c[key] is None, key


def test_count_losses_exact_boundary():
    t = np.arange(0.0, 1.0, 0.001)
    contact = np.ones(t.size, bool)
    contact[100:110] = False  # exactly 10 ms at 1 ms sampling
    contact[500:509] = False  # 9 ms
    assert M.count_losses(t, contact, np.ones(t.size, bool), 0.001) == 1


def test_force_windows_rmse_ss_error_and_overshoot():
    t, ph = _timeline()
    f = _push(t, 11.0, -4.0)
    # an overshoot to -5.5 N at 11.5 s, a steady -3.9 N in the last 2 s of the push phase (18-20 s)
    f[(t >= 11.5) & (t < 11.6), 1] = -5.5
    f[(t >= 18.0) & (t < 20.0), 1] = -3.9
    # error of 0.5 N from 22 to 24 s in the slide phase
    f[(t >= 22.0) & (t < 24.0), 1] = -3.5
    # before the window (first contact + 2 s = 13 s) errors are ignored by the RMSE
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["force_ss_error_N"] == pytest.approx(0.1, abs=1e-9)
    assert c["force_overshoot_N"] == pytest.approx(1.5)
    w = (t >= 13.0) & (t < 28.0)
    n = w.sum()
    n_ss = ((t >= 18.0) & (t < 20.0)).sum()
    n_sl = ((t >= 22.0) & (t < 24.0)).sum()
    expected = np.sqrt((n_ss * 0.1 ** 2 + n_sl * 0.5 ** 2) / n)
    assert c["force_rmse_N"] == pytest.approx(expected, rel=1e-9)
    assert c["mean_normal_force_N"] == pytest.approx(np.mean(-f[w, 1]))


def test_overshoot_settled_from_establishment_and_incl_touchdown():
    """The settled overshoot counts from the start of the established spell (its re-touch
    included: issue 11 removed the 50 ms it used to skip); the first touch is in the one incl. touchdown."""
    t, ph = _timeline()
    f = _push(t, 11.0, -4.0)
    f[(t >= 11.0) & (t < 11.004), 1] = -24.0  # one-step collision impulse at the first touch
    _gap(f, t, 11.004, 0.2)                   # bounce off the wall
    f[(t >= 11.204) & (t < 11.208), 1] = -7.5  # second touch: the established spell starts here
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["contact_established_s"] == pytest.approx(11.204)
    assert c["force_overshoot_N"] == pytest.approx(3.5)
    assert c["force_overshoot_incl_touchdown_N"] == pytest.approx(20.0)
    assert c["impact_peak_N"] == pytest.approx(24.0)
    assert c["touchdown_bounces"] == 1 and c["touchdown_longest_spell_s"] == pytest.approx(0.2, abs=1e-9)
    f[(t >= 11.3) & (t < 11.4), 1] = -8.8     # the controller's own overshoot counts
    c = M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)
    assert c["force_overshoot_N"] == pytest.approx(4.8)
    f = _push(t, 11.0, -4.0)
    assert M.contact_metrics(t, f, _ref(t), ph, dt=DT, has_force_reference=True)["force_overshoot_N"] == 0.0


def test_expected_force_is_the_compliance_with_the_tip_held_at_the_wall():
    """f_exp = max(0, K d + D d' + M d''): K d at a hold, plus the damping term on a ramp."""
    t = np.arange(0.0, 10.0, DT)
    M_, D, K = 1.5, 10.0, 6.0
    y = np.clip(2.4 + 0.1 * (t - 4.0), 2.4, 2.9)                        # 0.1 m/s from 4 s to 9 s, then held
    f = M.expected_normal_force(t, y, 2.5, (M_, D, K))
    assert f[t < 3.9] == pytest.approx(0.0)                               # in front of the wall
    k = np.flatnonzero((t > 7.0) & (t < 8.0))
    assert f[k] == pytest.approx(K * (y[k] - 2.5) + D * 0.1, rel=1e-6)   # on the ramp
    assert f[t > 9.1] == pytest.approx(K * 0.4, rel=1e-9)                # held at 0.4 m depth: 2.4 N


def test_mean_force_against_the_expected_equilibrium():
    """Cascaded / impedance: the force the compliance gives for the commanded depth."""
    t, ph = _timeline()
    p_des = np.zeros((t.size, 3))
    p_des[:, 1] = 2.5 + 4.0 / 6.0                                        # 4 N at K = 6 N/m
    f = _push(t, 11.0, -3.0)                                             # but 3 N pushed
    c = M.contact_metrics(t, f, np.zeros((t.size, 3)), ph, dt=DT, has_force_reference=False, p_des=p_des,
                          wall_normal_m=2.5, compliance=(1.5, 10.0, 6.0))
    assert c["expected_normal_force_N"] == pytest.approx(4.0)
    assert c["expected_normal_force_ss_N"] == pytest.approx(4.0)
    assert c["mean_normal_force_N"] == pytest.approx(3.0)
    assert c["normal_force_error_N"] == pytest.approx(-1.0)
    assert c["normal_force_rmse_N"] == pytest.approx(1.0)
    assert c["force_rmse_N"] is None                                     # no force reference


def test_no_force_reference_gives_null_force_errors():
    t, ph = _timeline()
    c = M.contact_metrics(t, _push(t, 11.0, -3.0), np.zeros((t.size, 3)), ph, dt=DT, has_force_reference=False)
    assert c["force_rmse_N"] is None and c["force_ss_error_N"] is None and c["force_overshoot_N"] is None
    assert c["mean_normal_force_N"] == pytest.approx(3.0)
    assert c["losses"] == 0


def test_tracking_excludes_y_in_contact_and_reads_the_slide_end():
    t, ph = _timeline()
    p_des = np.zeros((t.size, 3))
    p_des[:, 1] = 2.55
    p = p_des.copy()
    cp = M.phase_mask(ph, ("push", "slide"))
    p[cp, 1] = 2.5                        # held by the wall: not an error
    p[(t >= 27.9) & (t < 28.0), 0] = -0.03  # 3 cm short in x at the end of the slide phase
    eta = np.zeros((t.size, 3))
    eta_ref = np.zeros((t.size, 3))
    eta[:, 2] = np.deg2rad(359.0)         # wrapped: 1 deg
    eta[t > 25, 0] = np.deg2rad(-4.0)
    tr = M.tracking_metrics(t, p, p_des, eta, eta_ref, ph)
    assert tr["slide_final_error_m"] == pytest.approx(0.03)
    assert tr["attitude_max_deg"] == pytest.approx(4.0)
    n = t.size
    k = ((t >= 27.9) & (t < 28.0)).sum()
    assert tr["position_rmse_m"] == pytest.approx(np.sqrt(k * 0.03 ** 2 / n))


def test_violations_zero_when_inside_and_the_excess_otherwise():
    K = 50
    g = np.full((K, 6), 5.0)
    u = np.zeros((K, 6))
    lo, hi = np.full((K, 6), -30.0), np.full((K, 6), 30.0)
    c = M.constraint_metrics(g, u, lo, hi, 0.32, 13.0)
    assert c["thrust_violation_max_N"] == 0.0
    assert c["thrust_rate_violation_max_Nps"] == 0.0
    g[10, 2] = 13.25
    g[11, 3] = 0.30
    u[5, 1] = 31.5
    u[6, 4] = -30.2
    c = M.constraint_metrics(g, u, lo, hi, 0.32, 13.0)
    assert c["thrust_violation_max_N"] == pytest.approx(0.25)
    assert c["thrust_rate_violation_max_Nps"] == pytest.approx(1.5)
    assert M.constraint_metrics(g, u, lo, hi, 0.32, 6.1)["thrust_violation_max_N"] == pytest.approx(7.15)


def test_bounds_before_the_guard_read_the_solver_command_not_the_clamped_one():
    """A guard that clamps: the applied commands are inside the bounds (0 after the guard), the
    solver's u_0 is not, and the excess before the guard shows it."""
    K = 50
    lo, hi = np.full((K, 6), -30.0), np.full((K, 6), 30.0)
    gamma_prev = np.full((K, 6), 5.0)
    gamma_prev[20, 3] = 12.9
    u_solver = np.zeros((K, 6))
    u_solver[10, 1] = 45.0                 # 15 N/s beyond the rate bound
    u_solver[20, 3] = 29.0                 # inside the rate bound, but 12.9 + 0.004 * 29 = 13.016 N
    u = np.clip(u_solver, lo, hi)
    u[20, 3] = (13.0 - 12.9) / 0.004       # the guard: reach gamma_max exactly
    g = gamma_prev + 0.004 * u
    c = M.constraint_metrics(g, u, lo, hi, 0.32, 13.0, np.minimum(g, 13.0), u_solver=u_solver,
                             gamma_prev=gamma_prev, T_s=0.004, guard_steps=2)
    assert c["thrust_violation_max_N"] == pytest.approx(0.0, abs=1e-12)
    assert c["thrust_rate_violation_max_Nps"] == 0.0
    assert c["thrust_rate_excess_before_guard_max_Nps"] == pytest.approx(15.0)
    assert c["thrust_excess_before_guard_max_N"] == pytest.approx(0.016)
    assert c["guard_steps"] == 2
    assert c["thrust_applied_excess_N"] == pytest.approx(0.0, abs=1e-12)
    missing = M.constraint_metrics(g, u, lo, hi, 0.32, 13.0, u_solver=np.full((K, 6), np.nan),
                                   gamma_prev=gamma_prev, T_s=0.004)
    assert missing["thrust_excess_before_guard_max_N"] is None             # not recorded: null, not 0
    assert missing["thrust_rate_excess_before_guard_max_Nps"] is None
    with pytest.raises(ValueError, match="gamma_prev"):
        M.constraint_metrics(g, u, lo, hi, 0.32, 13.0, u_solver=u_solver)


def test_solve_time_stats_and_deadline_misses():
    x = np.r_[np.full(98, 0.2), 4.5, 9.0]
    stats, misses = M.solve_time_metrics(x, 0.004)
    assert misses == 2
    assert stats["median"] == pytest.approx(0.2)
    assert stats["max"] == pytest.approx(9.0)
    assert stats["mean"] == pytest.approx(x.mean())
    assert stats["p99"] == pytest.approx(np.percentile(x, 99))
