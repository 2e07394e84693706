"""The fused C step against the numpy glue with the issue-13 options on (contact prediction, the
impact model, friction prediction with the online mu, the soft interaction constraints): the
kernel fills the constraints' bounds itself, so they are compared every step to the bit, beside
every result of the step (test_nmpc.py's twin)."""
from __future__ import annotations

import numpy as np

from aphi import bench
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi_control.core.controllers import make_controller
from aphi_control.core.nmpc_config import load_admittance, load_nmpc
from aphi.harness import ClosedLoop

from conftest import CONFIG
from test_nmpc import _Twin


class _BoundsTwin(_Twin):
    """_Twin that also compares the QP's general-constraint bounds lg, ug after every step."""

    def __init__(self, fused, numpy_glue, faults=None):
        super().__init__(fused, numpy_glue, faults)
        self.finite_force_bounds = 0
        self.floor_off_in_contact = 0  # the force floor dropped (push 0) on stages in contact mode

    def step(self, inp, ref):
        res = super().step(inp, ref)
        qa, qb = self.fused.rti.qp_solver.qp, self.numpy_glue.rti.qp_solver.qp
        np.testing.assert_array_equal(qa.lg, qb.lg)
        np.testing.assert_array_equal(qa.ug, qb.ug)
        self.finite_force_bounds += int(np.isfinite(qa.lg[1:, 0]).any())
        in_contact = self.fused.rti.P[1:-1, 0] >= 0.5
        self.floor_off_in_contact += int(in_contact.any() and np.isneginf(qa.lg[1:, 0][in_contact]).all()
                                         and np.isfinite(qa.ug[1:, 0][in_contact]).all())
        return res


def test_fused_step_with_every_option_equals_the_numpy_glue(robot, world, sensors):
    """A hybrid push from 2 cm before the low wall with every issue-13 option on, an injected QP
    failure and a NaN state: the same results on both paths, the bounds identical every step, the
    force rows switched on once the stages are in contact, and the force floor capped by the task's
    push (0.5 N of the 1 N floor from 0.8 s) and dropped when it asks for none (from 1.0 s) on both."""
    from aphi_sim.core.simulator import Simulator

    nmpc = bench.with_options(load_nmpc(CONFIG / "controllers.yaml", controller="hybrid"), "interaction")
    wall = world.with_wall("low").wall
    kw = dict(R_S=wall.R_world_surface, surface_mu=wall.friction, surface_point_m=wall.point_m)
    adm = load_admittance(CONFIG / "controllers.yaml")
    fused, numpy_glue = (make_controller(robot, nmpc, adm, fused=f, **kw) for f in (True, False))
    assert fused.rti.kernel is not None and numpy_glue.rti.kernel is None and fused.rti.constraints.ng == 3
    twin = _BoundsTwin(fused, numpy_glue, {50: "qp", 150: "nan_input"})
    traj = WaypointTrajectory([Waypoint(0.0, (0.0, 2.47, 1.5)), Waypoint(0.5, (0.0, 2.55, 1.5))],
                              force_steps=[(0.0, (0.0, -4.0, 0.0)), (0.8, (0.0, -0.5, 0.0)), (1.0, (0.0, 0.0, 0.0))])
    sim = Simulator(robot, world.with_wall("low"), sensors.noiseless(), seed=1)
    sim.reset(p_world_ee=(0.0, 2.47, 1.5))
    twin.reset()
    loop = ClosedLoop(robot, world, sensors.noiseless(), twin, traj, T_s=nmpc.T_s, N=nmpc.N, T_st=nmpc.T_st,
                      simulator=sim)
    log = loop.run(1.2)
    c = fused.counters
    assert c.qp_failures == 1 and c.nonfinite_inputs == 1 and c.mode_switches >= 1
    assert max(log.kappa) == 1 and twin.finite_force_bounds > 30 and twin.floor_off_in_contact > 10, (twin.finite_force_bounds, twin.floor_off_in_contact)
    assert twin.max_diff <= 1e-9, twin.max_diff


def test_kernel_constraint_rows_are_checked():
    """The kernel's constraint rows: one +-1 entry per row, the force rows first; a QP with
    general rows needs them."""
    import pytest

    from aphi_control.core.qp.rti_kernel import KernelConstraints

    C = np.zeros((3, 21))
    C[0, 19], C[1, 6], C[2, 7] = -1.0, 1.0, 1.0
    rows = KernelConstraints.from_rows(C, (1.0, -0.3, -0.3), (8.0, 0.3, 0.3), (True, False, False), 0)
    assert rows.idx == (19, 6, 7) and rows.sign == (-1.0, 1.0, 1.0) and rows.n_force == 1
    two = C.copy()
    two[1, 8] = 1.0
    with pytest.raises(ValueError, match="one"):
        KernelConstraints.from_rows(two, (0.0,) * 3, (1.0,) * 3, (True, False, False), 0)
    with pytest.raises(ValueError, match="force rows first"):
        KernelConstraints.from_rows(C, (0.0,) * 3, (1.0,) * 3, (False, True, False), 0)
    scaled = C.copy()
    scaled[0, 19] = -2.0
    with pytest.raises(ValueError, match="one"):
        KernelConstraints.from_rows(scaled, (0.0,) * 3, (1.0,) * 3, (True, False, False), 0)


def test_fused_quaternion_sign_alignment_equals_the_numpy_glue(robot):
    """The measured q handed in with either sign (q and -q are one attitude): the kernel's ALIGN
    flips it onto the iterate's hemisphere as quaternion.align_sign does; same results, unit q on
    every stage after the kernel's shift."""
    from aphi_base.trajectory import ReferenceHorizon
    from aphi_control.core.quaternion import quat_from_euler
    from aphi_control.core.state import ControllerInput

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="hybrid").with_overrides(attitude="quaternion")
    fused, numpy_glue = (make_controller(robot, nmpc, fused=f) for f in (True, False))
    ref = ReferenceHorizon.hold((0.0, 0.0, 1.5), 0.3, nmpc.N, nmpc.T_st)
    q = quat_from_euler((0.02, -0.01, 0.3))
    flipped = 0
    for k in range(6):
        sign = -1.0 if k % 2 else 1.0
        inp = ControllerInput(t=k * nmpc.T_s, p_world_ee=np.array([0.0, 0.0, 1.5]), v_world_ee=np.zeros(3),
                              eta=np.array([0.02, -0.01, 0.3]), omega_body=np.zeros(3),
                              f_contact_surface=np.zeros(3), q_world_body=sign * q)
        a, b = fused.step(inp, ref), numpy_glue.step(inp, ref)
        assert a.status == b.status == "ok"
        np.testing.assert_array_equal(a.X_pred, b.X_pred)
        np.testing.assert_array_equal(fused.rti.X, numpy_glue.rti.X)
        L = fused.rti.layout
        flipped += int(k > 0 and sign < 0 and fused._x_hat[L.ATT.start] > 0.0)
        np.testing.assert_allclose(np.linalg.norm(fused.rti.X[:, L.ATT], axis=1), 1.0, atol=1e-15)
    assert flipped == 3
