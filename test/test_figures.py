"""Figures render: the run figure (Figs. 5.4/5.10), the inputs figure (5.6/5.13), Figs. 4.3 and 4.4."""
import numpy as np

from aphi.experiments import figures as F
from aphi.scenario import load_scenario

MIN_BYTES = 20_000


def _series(T=30.0, dt=0.004, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T, dt)
    K = t.size
    phase = ["approach" if x < 10 else "push" if x < 20 else "slide" if x < 28 else "retract" for x in t]
    p = np.c_[np.clip(t - 20, 0, 1), np.minimum(2.5, t / 4), np.full(K, 1.5)]
    z3 = lambda: 0.01 * rng.standard_normal((K, 3))  # noqa: E731
    f = np.zeros((K, 3))
    f[t >= 11, 1] = -4.0 + 0.05 * rng.standard_normal((t >= 11).sum())
    fr = np.zeros((K, 3))
    fr[:, 1] = -4.0
    g = 5.3 + 0.2 * rng.standard_normal((K, 6))
    u = rng.standard_normal((K, 6))
    return F.RunSeries(t=t, p_world_ee=p, p_des=p + 0.001, p_ref=p, v_world_ee=z3(), v_ref=z3(), eta=z3(),
                       eta_ref=np.zeros((K, 3)), omega_body=z3(), thrust_applied=g, gamma_cmd=g, u=u,
                       u_lo=np.full((K, 6), -30.0), u_hi=np.full((K, 6), 30.0), f_contact_truth=f, f_ref=fr,
                       t_solve_ms=0.3 + 0.05 * rng.random(K), kappa=(t >= 11).astype(int), phase=phase)


def test_run_figure_has_six_panels_and_content(tmp_path):
    s = _series()
    path = tmp_path / "run.png"
    n = F.plot_run(s, path, title="synthetic", controller="hybrid", thrust_min_n=0.32, thrust_max_n=13.0,
                   has_force_reference=True)
    assert n == 6
    assert path.stat().st_size > MIN_BYTES
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inputs_figure_has_one_panel_per_rotor(tmp_path):
    path = tmp_path / "inputs.png"
    assert F.plot_inputs(_series(), path, title="synthetic") == 6
    assert path.stat().st_size > MIN_BYTES


def test_phase_spans():
    t = np.arange(10) * 1.0
    ph = ["approach"] * 3 + ["push"] * 4 + ["slide"] * 3
    assert F.phase_spans(t, ph) == [(0.0, 3.0, "approach"), (3.0, 7.0, "push"), (7.0, 9.0, "slide")]


def test_series_round_trip_and_run_figures(tmp_path):
    s = _series(T=12.0)
    s.save(tmp_path / "series.npz")
    back = F.RunSeries.load(tmp_path / "series.npz")
    assert back.phase == s.phase
    np.testing.assert_allclose(back.f_contact_truth, s.f_contact_truth, atol=1e-5)
    paths = F.run_figures(back, tmp_path / "figures", scenario=load_scenario("hybrid_slide_low"),
                          thrust_min_n=0.32, thrust_max_n=13.0)
    assert [p.name for p in paths] == ["hybrid_slide_low_states.png", "hybrid_slide_low_inputs.png"]
    assert all(p.stat().st_size > MIN_BYTES for p in paths)


def test_campaign_figures(tmp_path):
    s = _series(T=12.0)
    box = tmp_path / "box.png"
    F.plot_solve_times({(c, k): s.t_solve_ms for c in ("cascaded", "impedance", "hybrid") for k in ("push", "slide")},
                       box, T_s_ms=4.0)
    hz = tmp_path / "hz.png"
    assert F.plot_horizon_study({"a": s, "b": s}, {"N = 5": s}, hz, t_window=(5, 12)) == 2
    assert box.stat().st_size > 10_000 and hz.stat().st_size > 10_000
