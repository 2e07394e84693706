"""The three NMPC controllers in closed loop with the MuJoCo simulator core (no sensor noise,
ground-truth feedback), their fallbacks, the agreement of the two QP paths, and the agreement
of the fused C RTI step with the numpy glue it replaces."""
from __future__ import annotations

import numpy as np
import pytest

from aphi_control.core.admittance import Admittance
from aphi_control.core.controllers import NmpcController, make_controller
from aphi_base.errors import SolverBuildError
from aphi_control.core.nmpc_config import ImpedanceParams, load_admittance, load_nmpc
from aphi_control.core.rti import RtiSolver
from aphi_control.core.state import ControllerInput
from aphi_base.trajectory import ReferenceHorizon, StepTrajectory, Waypoint, WaypointTrajectory
from aphi.harness import ClosedLoop

from conftest import CONFIG

CONTROLLERS = ["cascaded", "impedance", "hybrid", "admittance"]
START = (0.0, 0.0, 1.5)


@pytest.fixture(scope="module")
def controllers(robot):
    """One controller of each kind (compiled once per session; the code cache makes re-runs cheap)."""
    adm = load_admittance(CONFIG / "controllers.yaml")
    return {name: make_controller(robot, load_nmpc(CONFIG / "controllers.yaml", controller=name), adm)
            for name in CONTROLLERS}


def _run(robot, world, sensors, controller, trajectory, duration, wall="low"):
    controller.reset()
    n = load_nmpc(CONFIG / "controllers.yaml")
    loop = ClosedLoop(robot, world.with_wall(wall), sensors.noiseless(), controller, trajectory,
                      T_s=n.T_s, N=n.N, T_st=n.T_st, feedback="truth", seed=1)
    return loop.run(duration)


def _assert_bounds_respected(robot, log, thrust_max=13.0):
    """Every applied command inside the thrust and thrust-rate bounds (tolerance 1e-6)."""
    assert np.all(log.gamma_cmd >= robot.rotors.thrust_min_n - 1e-9)
    assert np.all(log.gamma_cmd <= thrust_max + 1e-9)
    rate = (log.gamma_cmd - log.gamma_prev) / 0.004
    assert np.all(rate <= log.u_hi + 1e-6), np.max(rate - log.u_hi)
    assert np.all(rate >= log.u_lo - 1e-6), np.max(log.u_lo - rate)
    assert np.all(np.isfinite(log.gamma_cmd))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_hover_holds_within_1cm(robot, world, sensors, controllers, name):
    traj = WaypointTrajectory([Waypoint(0.0, START)])
    log = _run(robot, world, sensors, controllers[name], traj, 5.0)
    err = np.linalg.norm(log.p_world_ee - np.array(START), axis=1)
    assert err.max() < 0.01, err.max()
    assert np.rad2deg(np.abs(log.eta)).max() < 1.0
    assert all(s == "ok" for s in log.status)
    _assert_bounds_respected(robot, log)


@pytest.mark.parametrize("name", ["cascaded", "hybrid"])
def test_half_metre_step_settles_within_3s(robot, world, sensors, controllers, name):
    """A 0.5 m step along x at t = 0.5 s (previewed over the horizon, as the NMPC sees a reference
    trajectory) is inside a 2 cm band (4 %) 3 s later and stays there."""
    target = (0.5, 0.0, 1.5)
    log = _run(robot, world, sensors, controllers[name], StepTrajectory(START, target, 0.5), 6.0)
    err = np.linalg.norm(log.p_world_ee - np.array(target), axis=1)
    settled = log.t >= 3.5
    assert err[settled].max() < 0.02, (name, err[settled].max())
    _assert_bounds_respected(robot, log)


def test_impedance_step_follows_its_desired_impedance(robot, world, sensors, controllers):
    """The impedance controller has no position objective of its own: in free flight it moves as
    its desired impedance M e'' + D e' + K e = 0 (M = 1.5, D = 10, K = 6: overdamped, slow time
    constant 1.5 s), so a 0.5 m step cannot settle in 3 s by design.  It must follow that
    response: at 3 s after the step the error is within a factor 2 of the analytic one, and it is
    inside the 2 cm band 6.5 s after the step."""
    target = (0.5, 0.0, 1.5)
    log = _run(robot, world, sensors, controllers["impedance"], StepTrajectory(START, target, 0.5), 7.5)
    err = np.linalg.norm(log.p_world_ee - np.array(target), axis=1)
    M, D, K = 1.5, 10.0, 6.0
    disc = np.sqrt(D * D - 4 * M * K)
    s1, s2 = (-D + disc) / (2 * M), (-D - disc) / (2 * M)
    e3 = 0.5 * (s2 * np.exp(s1 * 3.0) - s1 * np.exp(s2 * 3.0)) / (s2 - s1)
    k3 = int(round(3.5 / 0.004))
    assert 0.5 * e3 < err[k3] < 2.0 * e3, (err[k3], e3)
    assert err[log.t >= 7.0].max() < 0.02
    _assert_bounds_respected(robot, log)


def _push_trajectory(y_contact_ref, f_ref=-4.0, t_end=14.0):
    """Start 0.1 m from the wall, approach at <= 0.05 m/s, push until t_end."""
    wps = [Waypoint(0.0, (0.0, 2.4, 1.5)), Waypoint(1.0, (0.0, 2.4, 1.5)), Waypoint(5.0, (0.0, 2.49, 1.5)),
           Waypoint(9.0, (0.0, y_contact_ref, 1.5)), Waypoint(t_end, (0.0, y_contact_ref, 1.5))]
    return WaypointTrajectory(wps, force_steps=[(0.0, (0.0, f_ref, 0.0))])


def _run_near_wall(robot, world, sensors, controller, traj, duration):
    from aphi_sim.core.simulator import Simulator

    controller.reset()
    n = load_nmpc(CONFIG / "controllers.yaml")
    sim = Simulator(robot, world.with_wall("low"), sensors.noiseless(), seed=1)
    sim.reset(p_world_ee=(0.0, 2.4, 1.5))
    loop = ClosedLoop(robot, world, sensors.noiseless(), controller, traj, T_s=n.T_s, N=n.N, T_st=n.T_st,
                      simulator=sim)
    return loop.run(duration)


def test_hybrid_push_tracks_force_reference(robot, world, sensors, controllers):
    """f_r,y = -4 N on the low wall: within 0.2 N of the reference from 3 s after contact on."""
    log = _run_near_wall(robot, world, sensors, controllers["hybrid"], _push_trajectory(2.55), 14.0)
    f_n = -log.f_contact_truth[:, 1]
    in_contact = f_n > 0.05
    assert in_contact.any(), "never reached the wall"
    t_contact = log.t[np.argmax(in_contact)]
    window = log.t >= t_contact + 3.0
    assert window.sum() > 500
    err = np.abs(log.f_contact_truth[window, 1] - (-4.0))
    assert err.max() < 0.2, err.max()
    assert np.all(log.kappa[window] == 1)
    _assert_bounds_respected(robot, log)


def test_impedance_push_force_is_stiffness_times_penetration(robot, world, sensors, controllers):
    """Steady state of Eq. (3.9): f_c,y = -K (p_r,y - p_y); reference 0.5 m beyond the wall."""
    y_ref = 3.0
    log = _run_near_wall(robot, world, sensors, controllers["impedance"], _push_trajectory(y_ref), 16.0)
    K = load_nmpc(CONFIG / "controllers.yaml", controller="impedance").impedance.stiffness[1]
    steady = log.t >= 13.0
    penetration = y_ref - log.p_world_ee[steady, 1]
    expected = -K * penetration
    measured = log.f_contact_truth[steady, 1]
    assert np.mean(np.abs(measured - expected)) < 0.1 * np.mean(np.abs(expected)), (measured.mean(), expected.mean())
    _assert_bounds_respected(robot, log)


def test_admittance_step_response_is_analytic():
    """A constant force F on (3.2) from rest: dp(t) = F/K (1 - e^{-z w t}(cos w_d t + z w / w_d sin w_d t))."""
    M, D, K = 1.5, 10.0, 6.0
    adm = Admittance(ImpedanceParams((M,) * 3, (D,) * 3, (K,) * 3))
    F = np.array([0.0, -4.0, 1.0])
    dt = 0.004
    wn = np.sqrt(K / M)
    zeta = D / (2 * np.sqrt(K * M))
    assert zeta > 1.0  # the thesis values give an overdamped response
    s1, s2 = -wn * (zeta - np.sqrt(zeta ** 2 - 1)), -wn * (zeta + np.sqrt(zeta ** 2 - 1))
    for k in range(1, 1501):
        adm.update(F, dt)
        t = k * dt
        shape = 1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
        np.testing.assert_allclose(adm.dp, F / K * shape, atol=1e-12)
    np.testing.assert_allclose(adm.dp, F / K, rtol=0.03)  # 6 s = 4 slow time constants
    p, v, a = adm.modify(np.zeros((11, 3)), np.zeros((11, 3)), np.zeros((11, 3)))
    np.testing.assert_allclose(p[5], adm.dp)
    adm.update(np.array([np.nan, 0, 0]), dt)  # a non-finite force never enters the loop
    assert np.all(np.isfinite(adm.dp))


def _hover_input(t=0.0, **override):
    values = dict(t=t, p_world_ee=np.array(START), v_world_ee=np.zeros(3), eta=np.zeros(3),
                  omega_body=np.zeros(3), f_contact_surface=np.zeros(3))
    values.update(override)
    return ControllerInput(**values)


@pytest.mark.parametrize("fused", [True, False])
def test_injected_qp_failure_and_nan_state_fall_back(robot, fused):
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid")
    for mode in ("hold", "second_control"):
        ctl = NmpcController(robot, nmpc.with_overrides(fallback=mode), fused=fused)
        assert (ctl.rti.kernel is not None) == fused
        ref = ReferenceHorizon.hold((0.1, 0.0, 1.5), 0.0, nmpc.N, nmpc.T_st)
        for k in range(5):
            res = ctl.step(_hover_input(0.004 * k), ref)
            assert res.status == "ok"
        gamma_before = res.gamma_cmd_n.copy()
        ctl.fail_next_qp = 1
        res = ctl.step(_hover_input(0.02), ref)
        assert res.status == "qp_failed" and res.fallback == mode
        assert np.all(np.isfinite(res.rotor_speed_cmd_hz))
        if mode == "hold":
            np.testing.assert_array_equal(res.gamma_cmd_n, gamma_before)
        res = ctl.step(_hover_input(0.024, p_world_ee=np.array([np.nan, 0.0, 1.5])), ref)
        assert res.status == "nonfinite_input" and res.fallback is not None
        assert np.all(np.isfinite(res.gamma_cmd_n)) and np.all(np.isfinite(res.rotor_speed_cmd_hz))
        bad_ref = ReferenceHorizon.hold((0.1, 0.0, 1.5), 0.0, nmpc.N, nmpc.T_st)
        bad_ref.f_contact_surface[3, 1] = np.inf
        res = ctl.step(_hover_input(0.028), bad_ref)
        assert res.status == "nonfinite_reference"
        c = ctl.counters
        assert c.qp_failures == 1 and c.nonfinite_inputs == 2 and c.fallbacks == 3
        res = ctl.step(_hover_input(0.032), ref)  # and it recovers
        assert res.status == "ok" and np.all(np.isfinite(res.gamma_cmd_n))


def test_bad_configuration_raises_at_construction(robot):
    from aphi_base.errors import ConfigError

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid")
    with pytest.raises(ConfigError, match="nmpc.thrust_max"):
        NmpcController(robot, nmpc.with_overrides(thrust_max_n=20.0))
    with pytest.raises(ConfigError, match="qp_solver|kind"):
        NmpcController(robot, nmpc, qp_solver="osqp")


def test_direct_and_conic_paths_agree(robot):
    """The same RTI step through HPIPM's C API and through casadi.conic: same solution within 1e-6.

    HPIPM mode 'speed' on both paths ('speed_abs', the default and fastest, stops on the duality
    measure only and is accurate to about 1e-5 on active bounds).  From the same cold start the
    two QPs are identical and the solutions agree to 1e-6.  On later steps (same iterate on both
    sides) the RTI QPs are badly conditioned along weakly-weighted input directions (u weight
    1e-6) and the plugin's +-1e6 boxes on every free variable shift the interior-point path: the
    measured difference is up to 0.04 N/s on controls of ~30 N/s (1.3e-3 relative), so those steps
    are compared at a relative 2e-3 (the QP-level tests in test_qp.py check 1e-6 on well-conditioned QPs).
    Both paths stop at qp_tol = 1e-10 here: the configured 1e-8 can stop one interior-point
    iteration early on this cold start (measured with the high-wall slides' position weights
    diag(0.3, 0.1, 0.3): 1.2e-3 N/s between the paths, 1e-7 at 1e-10; with Table 5.3's 0.1 both
    tolerances gave 2e-9)."""
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid").with_overrides(qp_mode="speed", qp_tol=1e-10)
    ctl_d = NmpcController(robot, nmpc, qp_solver="direct")
    ctl_c = NmpcController(robot, nmpc, qp_solver="conic")
    assert ctl_d.qp_info[0] == "hpipm_direct" and ctl_c.qp_info[0] == "hpipm_conic"
    ref = ReferenceHorizon.hold((0.3, 0.1, 1.6), 0.1, nmpc.N, nmpc.T_st, f_ref=(0.0, -4.0, 0.0))
    for k in range(6):
        inp = _hover_input(0.004 * k, v_world_ee=np.array([0.05, -0.02, 0.0]))
        ctl_c.rti.X[:], ctl_c.rti.U[:] = ctl_d.rti.X, ctl_d.rti.U  # the same QP on both sides
        ctl_c.rti.initialized, ctl_c.gamma_cmd = ctl_d.rti.initialized, ctl_d.gamma_cmd.copy()
        rd, rc = ctl_d.step(inp, ref), ctl_c.step(inp, ref)
        assert rd.status == rc.status == "ok"
        if k == 0:
            np.testing.assert_allclose(rd.U_pred, rc.U_pred, atol=1e-6)
            np.testing.assert_allclose(rd.X_pred, rc.X_pred, atol=1e-6)
        else:
            scale = np.abs(rd.U_pred).max()
            np.testing.assert_allclose(rd.U_pred, rc.U_pred, atol=2e-3 * scale)


class _Twin:
    """The fused controller in the loop, the numpy-glue one stepped beside it on the same inputs;
    every result compared.  ``faults`` = {step: "qp" | "nan_input" | "nan_reference" |
    "wild_second_control"} injects the same fault into both; the last one writes a second
    control far beyond the rate bound into both iterates, then a NaN reference, so the
    ``second_control`` fallback hands it to the output guard, which must clamp it."""

    def __init__(self, fused, numpy_glue, faults=None):
        self.fused, self.numpy_glue, self.faults = fused, numpy_glue, faults or {}
        self.k, self.max_diff = 0, 0.0

    @property
    def inner(self):
        """The fused NMPC (the loop's supervisor reads its thrust command and robot)."""
        return getattr(self.fused, "inner", self.fused)

    @property
    def gamma_cmd(self):
        return self.inner.gamma_cmd

    @property
    def counters(self):
        return self.fused.counters

    def reset(self, gamma_n=None):
        self.fused.reset(gamma_n)
        self.numpy_glue.reset(gamma_n)

    def step(self, inp, ref):
        fault = self.faults.get(self.k)
        self.k += 1
        if fault == "qp":
            for ctl in (self.fused, self.numpy_glue):
                getattr(ctl, "inner", ctl).fail_next_qp = 1
        elif fault == "nan_input":
            inp = ControllerInput(**{**inp.__dict__, "omega_body": np.array([0.0, np.nan, 0.0])})
        elif fault in ("nan_reference", "wild_second_control"):
            ref = ReferenceHorizon(**{**ref.__dict__, "eta": np.where(np.arange(3) == 1, np.inf, ref.eta)})
            if fault == "wild_second_control":
                for ctl in (self.fused, self.numpy_glue):
                    getattr(ctl, "inner", ctl).rti.U[1, 2] = 500.0
        a, b = self.fused.step(inp, ref), self.numpy_glue.step(inp, ref)
        if fault == "wild_second_control":
            assert a.u_solver[2] == 500.0 and a.u[2] < 500.0 and a.fallback == "second_control"
        assert (a.status, a.fallback, a.qp_status, a.qp_iterations, a.kappa, a.counters) == (
            b.status, b.fallback, b.qp_status, b.qp_iterations, b.kappa, b.counters), self.k
        assert a.cost == b.cost or (np.isnan(a.cost) and np.isnan(b.cost))
        for name in ("u", "u_solver", "gamma_cmd_n", "rotor_speed_cmd_hz", "X_pred", "U_pred"):
            self.max_diff = max(self.max_diff, float(np.max(np.abs(getattr(a, name) - getattr(b, name)))))
        return a


@pytest.mark.parametrize("name, attitude", [(c, "euler") for c in CONTROLLERS] + [("hybrid", "quaternion")])
def test_fused_step_equals_the_numpy_glue(robot, world, sensors, name, attitude):
    """The fused C step (bounds, QP, update, guard, command, shift in one call) against the numpy
    code it replaces, on the same inputs every step: a push against the low wall (contact-mode
    switches and warm-start restarts for the hybrid one) with an injected QP failure, a NaN state
    and a NaN reference.  The arithmetic is the same operation by operation, so the results agree
    to the last bit (measured); 1e-9 leaves room for a libm whose sin/cos differ from numpy's in
    the last ulp (the Euler-angle unwrap).  With the quaternion attitude the kernel aligns the sign
    of q (``ALIGN``) and re-normalises after its shift in C, the numpy path in quaternion.py: the
    same operations in the same order."""
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller=name).with_overrides(fallback="second_control",
                                                                                 attitude=attitude)
    adm = load_admittance(CONFIG / "controllers.yaml")
    fused = make_controller(robot, nmpc, adm, fused=True)
    numpy_glue = make_controller(robot, nmpc, adm, fused=False)
    inner = getattr(fused, "inner", fused)
    assert inner.rti.kernel is not None and getattr(numpy_glue, "inner", numpy_glue).rti.kernel is None
    twin = _Twin(fused, numpy_glue, {300: "qp", 600: "nan_input", 601: "nan_reference", 602: "qp",
                                     700: "wild_second_control"})
    into_contact = name == "hybrid" and attitude == "euler"  # the quaternion twin: the shift's sign/normalisation
    duration = 9.0 if into_contact else 3.0  # the hybrid one into contact (mode switches)
    log = _run_near_wall(robot, world, sensors, twin, _push_trajectory(2.55), duration)
    c = inner.counters
    assert c.qp_failures == 2 and c.nonfinite_inputs == 3 and c.fallbacks == 5
    assert c.bound_guard >= 1  # the wild second control was clamped (on both paths: counters compared)
    if into_contact:
        assert c.mode_switches >= 1
    assert sum(s == "ok" for s in log.status) == len(log.status) - 5
    assert twin.max_diff <= 1e-9, twin.max_diff
    # the log holds the command before the guard: on every ok step the QP's u_0 (U_pred[0])
    ok = np.array([s == "ok" for s in log.status])
    assert np.all(np.isfinite(log.u_solver)) and np.array_equal(log.u_solver[ok], log.u[ok])
    assert log.u_solver[700, 2] == 500.0 and log.u[700, 2] < 500.0


def test_a_clamping_guard_shows_before_the_guard_and_fails_the_bound_targets(robot, world, sensors):
    """The numpy path's QP u_0 pushed 100 N/s beyond its rate bound every step: the applied
    commands stay inside the bounds (the guard), the logged u_solver and the metrics built on it
    show the excess, and the campaign's bound targets fail on it."""
    from aphi.experiments import campaign
    from aphi.experiments.metrics import constraint_metrics

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid")
    ctl = NmpcController(robot, nmpc, fused=False)
    iterate = ctl.rti.iterate

    def wild(x_hat):
        res = iterate(x_hat)
        ctl.rti.U[0, 2] += 100.0
        return res

    ctl.rti.iterate = wild
    log = _run(robot, world, sensors, ctl, WaypointTrajectory([Waypoint(0.0, START)]), 0.2)
    assert ctl.counters.bound_guard == len(log.t)
    _assert_bounds_respected(robot, log)
    cons = constraint_metrics(log.gamma_cmd, log.u, log.u_lo, log.u_hi, robot.rotors.thrust_min_n,
                              nmpc.thrust_max_n, log.thrust_applied, u_solver=log.u_solver,
                              gamma_prev=log.gamma_prev, T_s=nmpc.T_s, guard_steps=ctl.counters.bound_guard)
    assert cons["thrust_rate_violation_max_Nps"] <= 1e-6
    assert cons["thrust_rate_excess_before_guard_max_Nps"] > 60.0
    rows = [campaign._judge(spec, "hybrid_push_low", {"constraints": cons}, None) for spec in campaign._bound_specs()]
    assert {r["target"]: r["pass"] for r in rows} == {
        "bounds before the guard: thrust excess <= 1e-6 N": True,  # 5.3 N + 0.4 N: inside [0.32, 13] N
        "bounds before the guard: thrust-rate excess <= 1e-6 N/s": False,
        "output guard never clamped (bound_guard = 0)": False,
        "applied thrusts within [thrust_min, gamma_max] (excess <= 1e-6 N)": True}


@pytest.mark.parametrize("build", ["avx2", "generic"])
def test_rti_iterate_fused_equals_numpy(robot, monkeypatch, build):
    """RtiSolver.iterate on both paths (and both BLASFEO builds for the kernel): same RtiResult
    and iterate from a cold start and three warm steps."""
    from aphi_control.core.qp import find_hpipm

    if build == "avx2":
        try:
            find_hpipm("avx2")
        except SolverBuildError:
            from aphi_control.core.qp.vendor import cpu_has_avx2_fma

            assert not cpu_has_avx2_fma(), "the CPU has avx2/fma but the AVX2 HPIPM is not vendored"
            pytest.skip("hardware: this CPU lacks avx2/fma (the AVX2 HPIPM cannot run here)")
    monkeypatch.setenv("APHI_HPIPM_BUILD", build)
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid")
    solvers = [RtiSolver(robot, nmpc, fused=True), RtiSolver(robot, nmpc, fused=False)]
    assert solvers[0].qp_solver.blas == build and solvers[0].kernel is not None and solvers[1].kernel is None
    ref = ReferenceHorizon.hold((0.1, 0.0, 1.5), 0.0, nmpc.N, nmpc.T_st, f_ref=(0.0, -4.0, 0.0))
    x = np.zeros(21)
    x[0:3], x[12:18] = (0.0, 0.02, 1.5), 3.0
    for s in solvers:
        s.P[:, 0] = 1.0
        s.P[:, 1:22] = np.hstack([ref.p_world_ee, ref.v_world_ee, ref.a_world_ee, ref.eta, ref.omega_body,
                                  ref.omega_dot_body, ref.f_contact_surface])
        s.W[:] = 1.0
    for k in range(4):
        x[3] += 0.01
        ra, rb = (s.iterate(x) for s in solvers)
        assert ra.ok and rb.ok
        assert (ra.qp_status, ra.qp_iterations, ra.cost) == (rb.qp_status, rb.qp_iterations, rb.cost)
        np.testing.assert_array_equal(solvers[0].X, solvers[1].X)
        np.testing.assert_array_equal(solvers[0].U, solvers[1].U)
        for s in solvers:
            s.shift()


def test_fused_step_needs_the_direct_solver(robot):
    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid")
    assert NmpcController(robot, nmpc, qp_solver="conic").rti.kernel is None
    with pytest.raises(SolverBuildError, match="direct"):
        NmpcController(robot, nmpc, qp_solver="conic", fused=True)
