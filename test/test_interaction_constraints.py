"""Issue 13 item 4: soft general constraints of the direct QP path (slack when the hard version is
infeasible, exact penalty: no slack when it is feasible), the interaction-constraint rows and bounds,
and the config errors naming their keys."""
import dataclasses

import numpy as np
import pytest

from aphi_base.errors import ConfigError
from aphi_control.core import interaction_constraints as ic
from aphi_control.core.nmpc_config import load_nmpc
from aphi_control.core.qp import make_qp_solver
from aphi_control.core.qp.ocp_qp import QpStatus
from aphi_control.core.qp.vendor import find_hpipm

BUILDS = ["generic"] + (["avx2"] if find_hpipm().name == "avx2" else [])
N, NX, NU = 4, 2, 1


def _qp(build: str, upper: float, soft: bool, l1: float = 100.0, lower: float = -np.inf, **options):
    """x+ = [x0 + 0.1 x1, x1 + 0.1 u], |u| <= 0.01 from x = (1, 0): x0 cannot fall below ~0.999;
    the general row bounds lower <= x0 <= upper on stages 1..N-1."""
    s = make_qp_solver("direct", N, NX, NU, [], 1, build=build, soft=soft, **options)
    qp = s.qp
    qp.A[:] = [[1.0, 0.1], [0.0, 1.0]]
    qp.B[:] = [[0.0], [0.1]]
    qp.Q[:] = np.eye(NX)
    qp.R[:] = np.eye(NU)
    qp.x0[:] = (1.0, 0.0)
    qp.lbu[:], qp.ubu[:] = -0.01, 0.01
    qp.C[:, 0, 0] = 1.0
    qp.lg[:], qp.ug[:] = lower, upper
    qp.lg[0], qp.ug[0] = -np.inf, np.inf
    if soft:
        s.soft.zl[:] = s.soft.zu[:] = l1
        s.soft.Zl[:] = s.soft.Zu[:] = 0.1
    return s, s.solve()


@pytest.mark.parametrize("build", BUILDS)
def test_infeasible_hard_bound_is_solved_with_positive_slack(build):
    _, hard = _qp(build, 0.5, soft=False)
    assert hard.status != QpStatus.SOLVED
    s, sol = _qp(build, 0.5, soft=True)
    assert sol.status == QpStatus.SOLVED
    excess = sol.x[1:N, 0] - 0.5
    np.testing.assert_allclose(s.slack_upper[1:, 0], excess, atol=1e-6)  # the slack is the violation
    assert (s.slack_upper[1:, 0] > 0.4).all() and np.abs(s.slack_lower).max() < 1e-8


@pytest.mark.parametrize("build", BUILDS)
def test_exact_penalty_no_slack_when_feasible(build):
    """An active but feasible bound: the soft QP gives the hard QP's solution and zero slack."""
    _, free = _qp(build, np.inf, soft=False)
    bound = float(free.x[3, 0]) + 5e-5  # a floor above the free optimum at stage 3 (reachable: less push)
    _, hard = _qp(build, np.inf, soft=False, lower=bound)
    assert hard.status == QpStatus.SOLVED and hard.x[3, 0] == pytest.approx(bound, abs=1e-7)  # active
    x_hard = hard.x.copy()
    s, soft = _qp(build, np.inf, soft=True, lower=bound)
    assert soft.status == QpStatus.SOLVED
    assert np.abs(s.slack_lower).max() < 1e-7
    np.testing.assert_allclose(soft.x, x_hard, atol=2e-5)  # the IPM tolerance of the two solves


@pytest.mark.parametrize("build", BUILDS)
def test_dual_warm_start_solves_the_next_qp_as_a_cold_start(build):
    """warm_start_duals (the RTI's with the soft rows): the next QP, its active floor moved, from the
    last primal-dual iterate: the cold start's solution (IPM tolerance), the floor met, no slack."""
    _, free = _qp(build, np.inf, soft=False)
    bound = float(free.x[3, 0]) + 5e-5
    s, first = _qp(build, np.inf, soft=True, lower=bound, warm_start_duals=True)
    assert first.status == QpStatus.SOLVED
    s.qp.lg[1:] = bound + 1e-5  # the next step's QP: the floor a little higher
    warm = s.solve()
    _, cold = _qp(build, np.inf, soft=True, lower=bound + 1e-5)
    assert warm.status == cold.status == QpStatus.SOLVED and warm.iterations <= cold.iterations
    np.testing.assert_allclose(warm.x, cold.x, atol=2e-5)
    assert warm.x[3, 0] == pytest.approx(bound + 1e-5, abs=1e-7) and np.abs(s.slack_lower).max() < 1e-7


def test_conic_path_refuses_soft_constraints():
    with pytest.raises(ConfigError, match="soft"):
        make_qp_solver("conic", N, NX, NU, [], 1, soft=True)
    nmpc = load_nmpc(controller="hybrid")
    on = nmpc.with_overrides(interaction=ic.InteractionConstraintParams(**{**nmpc.interaction.__dict__, "enabled": True}))
    from aphi_base.params import load_robot
    from aphi_control.core.rti import RtiSolver

    with pytest.raises(ConfigError, match="nmpc.qp_solver"):
        RtiSolver(load_robot(), on, qp_solver="conic")


def test_rows_and_bounds_in_delta_form_only_in_contact():
    p = ic.InteractionConstraintParams(True, 6.0, 12.0, 20.0, 10.0, 0.1, 10.0, 1.0)
    c = ic.InteractionConstraints(p, N=4, nx=21, fc_y=19, att=slice(6, 9), quaternion=False)
    assert c.ng == 3
    X = np.zeros((5, 21))
    X[:, 19] = -8.0  # f_n = 8 N
    X[:, 6] = 0.1

    class Q:
        C, D = np.zeros((4, 3, 21)), np.zeros((4, 3, 6))
        lg, ug = np.zeros((4, 3)), np.zeros((4, 3))

    c.fill(Q, X, np.array([1.0, 1.0, 0.0, 1.0, 1.0]))
    np.testing.assert_allclose(Q.lg[1], [6.0 - 8.0, -np.radians(20) - 0.1, -np.radians(20)])
    np.testing.assert_allclose(Q.ug[1], [12.0 - 8.0, np.radians(20) - 0.1, np.radians(20)])
    assert Q.lg[2, 0] == -np.inf and Q.ug[2, 0] == np.inf and np.isfinite(Q.ug[2, 1])  # free flight: tilt only
    assert np.isinf(Q.lg[0]).all() and np.isinf(Q.ug[0]).all()  # stage 0 is the measurement
    assert c.violation(X, np.ones(5)) == 0.0
    X[2, 19] = -13.0
    assert c.violation(X, np.ones(5)) == pytest.approx(1.0)
    # the floor never asks for more than the task's push now, and is off when it does not push
    assert (c.floor(10.0), c.floor(3.0), c.floor(None)) == (6.0, 3.0, 6.0)
    assert c.floor(0.0) == c.floor(-1.0) == -np.inf
    X[2, 19] = -8.0
    X[1, 19] = -2.0  # 2 N on stage 1
    c.fill(Q, X, np.ones(5), 3.0)
    np.testing.assert_allclose(Q.lg[1:, 0], [3.0 - 2.0, 3.0 - 8.0, 3.0 - 8.0])
    assert c.violation(X, np.ones(5), 3.0) == pytest.approx(1.0)
    c.fill(Q, X, np.ones(5), 0.0)  # the retract: f_r = 0, no floor; the ceiling stays
    assert np.isneginf(Q.lg[1:, 0]).all() and Q.ug[3, 0] == pytest.approx(12.0 - 8.0)
    assert c.violation(X, np.ones(5), 0.0) == 0.0


def test_config_errors_name_the_key():
    nmpc = load_nmpc(controller="hybrid")
    bad = ic.InteractionConstraintParams(**{**nmpc.interaction.__dict__, "normal_force_min_n": 30.0})
    with pytest.raises(ConfigError, match="nmpc.interaction_constraints.normal_force_min"):
        nmpc.with_overrides(interaction=bad)
    with pytest.raises(ConfigError, match="nmpc.friction_smoothing"):
        nmpc.with_overrides(friction_smoothing_mps=-1.0)
    p = ic.InteractionConstraintParams(True, 1.0, 12.0, 10.0, 10.0, 0.1, 10.0, 1.0)
    with pytest.raises(ConfigError, match="tilt_max"):
        ic.InteractionConstraints(p, N=4, nx=22, fc_y=20, att=slice(6, 10), quaternion=True)


def test_controller_with_the_constraints_steps_in_contact():
    """Interaction constraints on (the thesis model: its compiled code is shared with the other tests):
    the soft rows are bound in contact mode, and the step reports the model's predicted contact force."""
    from aphi.bench import PREDICTIVE_INTERACTION
    from aphi_base.params import load_robot
    from aphi_base.trajectory import ReferenceHorizon
    from aphi_control.core.controllers import NmpcController
    from aphi_control.core.state import ControllerInput

    nmpc = load_nmpc(controller="hybrid")
    nmpc = nmpc.with_overrides(interaction=dataclasses.replace(nmpc.interaction, **PREDICTIVE_INTERACTION))
    ctl = NmpcController(load_robot(), nmpc, surface_mu=0.1)
    assert ctl.rti.constraints.ng == 3 and ctl.rti.qp_solver.soft is not None
    ref = ReferenceHorizon.hold((0.0, 2.55, 1.5), 0.0, nmpc.N, nmpc.T_st, f_ref=(0.0, -4.0, 0.0))
    for k in range(30):
        inp = ControllerInput(t=k * nmpc.T_s, p_world_ee=np.array([0.0, 2.5, 1.5]), v_world_ee=np.zeros(3),
                              eta=np.zeros(3), omega_body=np.zeros(3), f_contact_surface=np.array([0.0, -4.0, 0.0]))
        res = ctl.step(inp, ref)
    assert res.status == "ok" and res.kappa == 1
    assert res.f_contact_pred_surface is not None and res.f_contact_pred_surface[1] < 0.0
    assert np.isfinite(ctl.rti.qp_solver.qp.ug[1:]).all()  # kappa = 1: the force rows are on
    assert np.abs(ctl.rti.qp_solver.slack_lower).max() < 1e-6  # 4 N inside [1, 8] N: no slack


def test_the_ceiling_binds_in_the_prediction_with_the_dual_warm_start():
    """A 3 N ceiling while the task asks for 4 N: the predicted f_n sits on the ceiling on the
    constrained stages 1..N-1 without slack (the exact penalty), the QP in 2 IPM iterations once
    warm (HPIPM's primal-dual warm start, on with the soft rows)."""
    from aphi.bench import PREDICTIVE_INTERACTION
    from aphi_base.params import load_robot
    from aphi_base.trajectory import ReferenceHorizon
    from aphi_control.core.controllers import NmpcController
    from aphi_control.core.state import ControllerInput

    nmpc = load_nmpc(controller="hybrid")
    nmpc = nmpc.with_overrides(interaction=dataclasses.replace(nmpc.interaction, **{
        **PREDICTIVE_INTERACTION, "normal_force_max_n": 3.0}))
    ctl = NmpcController(load_robot(), nmpc, surface_mu=0.1)
    ref = ReferenceHorizon.hold((0.0, 2.55, 1.5), 0.0, nmpc.N, nmpc.T_st, f_ref=(0.0, -4.0, 0.0))
    iterations = []
    for k in range(12):
        inp = ControllerInput(t=k * nmpc.T_s, p_world_ee=np.array([0.0, 2.5, 1.5]), v_world_ee=np.zeros(3),
                              eta=np.zeros(3), omega_body=np.zeros(3), f_contact_surface=np.array([0.0, -3.0, 0.0]))
        res = ctl.step(inp, ref)
        iterations.append(res.qp_iterations)
    assert res.status == "ok" and res.kappa == 1
    f_n = -res.X_pred[1:nmpc.N, ctl.rti.layout.FC.start + 1]
    np.testing.assert_allclose(f_n, 3.0, atol=1e-6)  # on the ceiling, not at the task's 4 N
    assert np.abs(ctl.rti.qp_solver.slack_upper).max() < 1e-6
    assert set(iterations[3:]) == {2}, iterations


def test_measured_floor_violation_counts_where_the_controller_applies_the_floor():
    """The rise after the touch and a retract (f_r = 0) are not violations; a dip in the push is."""
    from types import SimpleNamespace

    from aphi.experiments.predictive_report import predictive_block

    nmpc = load_nmpc(controller="hybrid")
    nmpc = nmpc.with_overrides(interaction=dataclasses.replace(nmpc.interaction, enabled=True, normal_force_min_n=5.0))
    t = np.arange(0.0, 3.0, nmpc.T_s)
    f_n = np.clip((t - 0.2) * 20.0, 0.0, 10.0)  # touch at 0.2 s, 10 N from 0.7 s
    f_r = np.where(t < 2.5, -10.0, 0.0)
    f_n[t >= 2.5] = 1.0  # the retract: f_r = 0, still in contact
    log = SimpleNamespace(t=t, f_contact_truth=np.stack([0 * t, -f_n, 0 * t], 1), kappa=(f_n > 0).astype(float),
                          f_ref=np.stack([0 * t, f_r, 0 * t], 1))
    assert predictive_block(log, nmpc)["floor_violation_max_N"] == 0.0
    log.f_contact_truth[(t > 1.5) & (t < 1.6), 1] = -3.5  # a dip to 3.5 N during the push
    assert predictive_block(log, nmpc)["floor_violation_max_N"] == pytest.approx(1.5)
