"""Unit-quaternion attitude (nmpc.attitude: quaternion): the rotation error against the wrapped
Euler error, the models against numpy, the layout, and a short closed loop through yaw = 180 deg."""
from __future__ import annotations

import numpy as np
import pytest

from aphi_base.rotation import euler_to_quat, wrap_angle
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi_control.core import admittance_model as am
from aphi_control.core import dynamics as dyn
from aphi_control.core import ocp
from aphi_control.core import quaternion as qk
from aphi_control.core.controllers import make_controller
from aphi_control.core.nmpc_config import load_admittance, load_nmpc
from aphi_control.core.state_layout import StateLayout
from aphi.harness import ClosedLoop

from conftest import CONFIG


def _err_ca(eta, eta_r):
    import casadi as ca

    q = ca.SX.sym("q", 4)
    e = ca.SX.sym("e", 3)
    f = ca.Function("e", [q, e], [qk.quat_error_ca(q, qk.euler_to_quat_ca(e))])
    return np.array(f(euler_to_quat(eta), eta_r)).ravel()


def test_errors_equal_the_euler_error_for_a_level_reference(rng):
    """With a level reference (roll_r = pitch_r = 0, any yaw: every task here) the rotation error
    (ZYX angles of R(q_r)' R(q)) is exactly the wrapped Euler error [roll, pitch, yaw - yaw_r],
    small or not; the CasADi and numpy versions agree."""
    for _ in range(20):
        eta_r = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        eta = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-np.pi, np.pi)])
        e_np = qk.quat_error(euler_to_quat(eta), euler_to_quat(eta_r))
        np.testing.assert_allclose(e_np, wrap_angle(eta - eta_r), atol=1e-12)
        np.testing.assert_allclose(_err_ca(eta, eta_r), e_np, atol=1e-12)


def test_small_errors_about_a_tilted_reference_are_the_euler_error_to_first_order(rng):
    """About a tilted reference (5 deg roll and pitch) the two errors differ at first order by the
    rate matrix T(eta) only: by at most 2 sin(5 deg) of the error."""
    for _ in range(20):
        eta_r = np.array([np.deg2rad(5.0), np.deg2rad(-5.0), rng.uniform(-np.pi, np.pi)])
        d = rng.normal(size=3) * 1e-3
        e = qk.quat_error(euler_to_quat(eta_r + d), euler_to_quat(eta_r))
        assert np.max(np.abs(e - d)) <= 2 * np.sin(np.deg2rad(5.0)) * np.max(np.abs(d)) + 1e-9


@pytest.mark.parametrize("yaw, yaw_r, expected_deg", [(179.0, -179.0, -2.0), (-179.0, 179.0, 2.0),
                                                      (170.0, -170.0, -20.0), (90.0, -90.0, 180.0)])
def test_error_across_180_deg_is_the_short_rotation(yaw, yaw_r, expected_deg):
    """Across yaw = +-180 deg the error is the short rotation between the attitudes (no angle
    difference to wrap), the same for q and -q."""
    q = euler_to_quat(np.deg2rad([0.0, 0.0, yaw]))
    q_r = euler_to_quat(np.deg2rad([0.0, 0.0, yaw_r]))
    theta = np.deg2rad(expected_deg)
    e = qk.quat_error(q, q_r)
    np.testing.assert_allclose(e[:2], 0.0, atol=1e-12)
    assert abs(e[2]) == pytest.approx(abs(theta), abs=1e-12)
    if abs(expected_deg) < 180.0:
        assert np.sign(e[2]) == np.sign(theta)  # the sign of the wrapped yaw - yaw_r
        assert np.degrees(wrap_angle(np.deg2rad(yaw - yaw_r))) == pytest.approx(expected_deg)
    np.testing.assert_allclose(qk.quat_error(-q, q_r), e, atol=1e-12)
    np.testing.assert_allclose(_err_ca(np.deg2rad([0, 0, yaw]), np.deg2rad([0, 0, yaw_r])), e, atol=1e-12)


def test_layouts():
    e, q = StateLayout("hybrid", "euler"), StateLayout("hybrid", "quaternion")
    assert (e.nx, q.nx) == (21, 22)
    assert (e.ATT, e.OMEGA, e.GAMMA, e.FC) == (dyn.ETA, dyn.OMEGA, dyn.GAMMA, dyn.FC)
    assert (q.ATT, q.OMEGA, q.GAMMA, q.FC) == (slice(6, 10), slice(10, 13), slice(13, 19), slice(19, 22))
    a = StateLayout("admittance", "euler")
    assert (a.DP, a.DV, a.nx) == (am.DP, am.DV, am.NX)
    assert StateLayout("admittance", "quaternion").nx == 28
    with pytest.raises(ValueError, match="attitude"):
        StateLayout("hybrid", "rodrigues")


@pytest.mark.parametrize("variant", ["tracking", "impedance", "hybrid", "admittance"])
def test_casadi_and_numpy_quaternion_models_agree(robot, rng, variant):
    """Each model with a quaternion attitude against numpy, and its rotation part against the
    Euler model at the same attitude (the translational and thrust rows are the same)."""
    L, Le = StateLayout(variant, "quaternion"), StateLayout(variant, "euler")
    c = dyn.ModelConstants.from_robot(robot)
    a = load_admittance(CONFIG / "controllers.yaml")
    mdk = am.AdmittanceMDK.from_tuples(a.mass, a.damping, a.stiffness)
    if variant == "admittance":
        f, fe = am.prediction_model(robot, mdk, None, "quaternion"), am.prediction_model(robot, mdk)
        f_np = lambda x, u, k: am.prediction_model_np(c, mdk, x, u, k, "quaternion")  # noqa: E731
    else:
        f, fe = dyn.prediction_model(robot, variant, None, "quaternion"), dyn.prediction_model(robot, variant)
        f_np = lambda x, u, k: dyn.prediction_model_np(c, variant, x, u, k, "quaternion")  # noqa: E731
    p = [] if variant == "tracking" else [1.0]
    for _ in range(4):
        xe = rng.normal(size=Le.nx) * 0.3
        xe[Le.GAMMA] = 5.0 + rng.normal(size=6)
        x = np.zeros(L.nx)
        for blk in ("P", "V", "OMEGA", "GAMMA") + (("FC",) if L.has_force else ()) + (
                ("DP", "DV") if L.has_admittance else ()):
            x[getattr(L, blk)] = xe[getattr(Le, blk)]
        x[L.ATT] = euler_to_quat(xe[Le.ATT])
        u = rng.normal(size=6) * 5
        got = np.array(f(x, u, p)[0]).ravel()
        np.testing.assert_allclose(got, f_np(x, u, p[0] if p else 0.0), atol=1e-12)
        ref = np.array(fe(xe, u, p)[0]).ravel()
        np.testing.assert_allclose(got[L.V], ref[Le.V], atol=1e-10)
        np.testing.assert_allclose(got[L.OMEGA.start:], ref[Le.OMEGA.start:], atol=1e-10)
        np.testing.assert_allclose(got[L.ATT], qk.quat_rates(x[L.ATT], x[L.OMEGA]), atol=1e-12)


def test_definitions_differ_only_by_the_attitude(robot):
    """The quaternion definition is its own compiled code (another cache key), the Euler one the thesis's."""
    n = load_nmpc(CONFIG / "controllers.yaml", controller="cascaded")
    e = ocp.OcpDefinition.from_params(robot, n)
    q = ocp.OcpDefinition.from_params(robot, n.with_overrides(attitude="quaternion"))
    assert (e.attitude, q.attitude, e.nx, q.nx, e.ny, q.ny) == ("euler", "quaternion", 18, 19, 18, 18)
    assert e.key() != q.key()


def test_bad_attitude_is_named():
    from aphi_base.errors import ConfigError

    with pytest.raises(ConfigError, match="nmpc.attitude"):
        load_nmpc(CONFIG / "controllers.yaml").with_overrides(attitude="rodrigues")


def _yaw_run(robot, world, sensors, attitude):
    from aphi_sim.core.simulator import Simulator

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="cascaded").with_overrides(attitude=attitude)
    ctl = make_controller(robot, nmpc, load_admittance(CONFIG / "controllers.yaml"))
    start = (0.0, 0.0, 1.5)
    a, b = np.deg2rad(150.0), np.deg2rad(210.0)
    traj = WaypointTrajectory([Waypoint(0.0, start, a), Waypoint(0.5, start, a), Waypoint(2.5, start, b),
                               Waypoint(4.0, start, b)])
    sim = Simulator(robot, world, sensors.noiseless(), seed=1)
    sim.reset(p_world_ee=start, yaw=a)
    loop = ClosedLoop(robot, world, sensors.noiseless(), ctl, traj, T_s=nmpc.T_s, N=nmpc.N, T_st=nmpc.T_st,
                      feedback="truth", simulator=sim)
    log = loop.run(4.0)
    yaw_err = np.degrees(np.abs(wrap_angle(log.eta[:, 2] - log.eta_ref[:, 2])))
    return ctl, log, yaw_err, np.linalg.norm(log.p_world_ee - np.array(start), axis=1)


def test_yaw_through_180_deg_in_closed_loop(robot, world, sensors):
    """Cascaded NMPC (truth, no noise): yaw 150 deg -> 210 deg (= -150 deg, through +-180) in 2 s
    while hovering.  With the quaternion attitude the yaw follows the short way, every step solves,
    the iterate stays unit, and yaw and tip errors are those of the Euler twin (within 20 %)."""
    ctl, log, yaw_err, p_err = _yaw_run(robot, world, sensors, "quaternion")
    _, log_e, yaw_err_e, p_err_e = _yaw_run(robot, world, sensors, "euler")
    assert all(s == "ok" for s in log.status)
    assert yaw_err.max() < 10.0, yaw_err.max()
    assert yaw_err[log.t >= 3.5].max() < 1.0
    assert yaw_err.max() <= 1.2 * yaw_err_e.max() and p_err.max() <= 1.2 * p_err_e.max() + 1e-3, (
        yaw_err.max(), yaw_err_e.max(), p_err.max(), p_err_e.max())
    q = ctl.inner.rti.X[:, ctl.inner.rti.layout.ATT]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_closed_form_quaternion_of_euler_angles(rng):
    from aphi_base.rotation import quat_to_matrix, euler_to_matrix

    for _ in range(10):
        eta = rng.uniform(-np.pi, np.pi, size=3) * np.array([1.0, 0.45, 1.0])
        q = qk.quat_from_euler(eta)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(quat_to_matrix(q), euler_to_matrix(eta), atol=1e-12)
        n = qk.RowNormaliser(np.tile(2.0 * q, (3, 1)))
        n()
        np.testing.assert_allclose(n.Q, np.tile(q, (3, 1)), atol=1e-15)


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0, 170.0])
def test_the_plausible_tilt_is_the_same_for_both_attitudes(yaw_deg):
    """A roll or pitch of 50 deg is plausible and one of 70 deg is not, in both layouts (limit 60 deg)."""
    for tilt, ok in ((50.0, True), (70.0, False)):
        for axis in (0, 1):
            eta = np.zeros(3)
            eta[axis] = np.deg2rad(tilt)
            eta[2] = np.deg2rad(yaw_deg)
            for att, value in (("euler", eta), ("quaternion", euler_to_quat(eta))):
                L = StateLayout("tracking", att)
                off, lim = L.domain(20.0, np.deg2rad(60.0), 20.0)
                x = np.zeros(L.nx)
                x[L.ATT] = value
                inside = bool((np.abs(x[off:off + lim.size]) <= lim).all())
                if yaw_deg in (0.0, 170.0) or att == "euler":  # at 45 deg yaw the quaternion box is a little wider
                    assert inside == ok, (att, tilt, axis, yaw_deg)
                else:
                    assert inside or not ok
