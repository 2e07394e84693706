"""The predictive admittance's state fill in the fused C step (aphi_control/core/fused_admittance.py)
against the Python it replaces (HeldForce, Admittance.update, x's f_c / dp / dp_dot), bit for bit:
every step the kernel's fill is recomputed in Python from the same inputs, and the fused and the
numpy-glue controllers (which keeps the Python fill) are compared as in test_nmpc.py's twin."""
from __future__ import annotations

import numpy as np
import pytest

from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi_control.core.admittance import Admittance
from aphi_control.core.controllers import make_controller
from aphi_control.core.held_force import HeldForce
from aphi_control.core.nmpc_config import load_admittance, load_nmpc
from aphi_control.core.quaternion import quat_from_euler
from aphi_control.core.state import ControllerInput
from aphi.harness import ClosedLoop

from conftest import CONFIG
from test_nmpc import _Twin


class _FillTwin(_Twin):
    """_Twin that also recomputes the fused controller's fill in Python every step (a HeldForce and
    an Admittance of its own, fed the fused controller's x_hat attitude and thrust command) and
    compares it to the kernel's bit for bit; ``nan_force`` makes the measured force NaN."""

    def __init__(self, fused, numpy_glue, faults, adm_params, quaternion):
        super().__init__(fused, numpy_glue, {k: v for k, v in faults.items() if v != "nan_force"})
        self.nan_force = {k for k, v in faults.items() if v == "nan_force"}
        self.reference = Admittance(adm_params, fused.R_S)
        self.held = HeldForce(fused.robot, fused.R_S, quaternion)
        self.limited = 0  # steps on which the held force limited the measured push (a collision)

    def step(self, inp, ref):
        if self.k in self.nan_force:
            inp = ControllerInput(**{**inp.__dict__, "f_contact_surface": np.array([0.0, np.nan, 0.0])})
        fused, L = self.fused, self.fused.rti.layout
        gamma, dp, dv = fused.gamma_cmd.copy(), self.reference.dp.copy(), self.reference.dv.copy()
        res = super().step(inp, ref)
        att = inp.eta  # the attitude the fill read (before the kernel's unwrap / ALIGN)
        if L.quaternion:
            att = inp.q_world_body if inp.q_world_body is not None else quat_from_euler(inp.eta)
        f = self.held(inp.f_contact_surface, np.array(att), gamma)
        self.limited += int(f[1] != inp.f_contact_surface[1])
        self.reference.update(f, fused.T_s)
        x = fused._x_hat
        assert fused._kernel.f_held.tobytes() == f.tobytes(), self.k
        assert x[L.FC].tobytes() == f.tobytes() and x[L.DP].tobytes() == dp.tobytes(), self.k
        assert x[L.DV].tobytes() == dv.tobytes(), self.k
        assert fused.admittance.state.tobytes() == self.reference.state.tobytes(), self.k
        assert fused.admittance.state.tobytes() == self.numpy_glue.admittance.state.tobytes(), self.k
        return res


def _never(*_args):
    raise AssertionError("the fused controller ran the Python fill")


@pytest.mark.parametrize("attitude, y0, duration", [("euler", 2.49, 0.7), ("quaternion", 2.496, 0.35)])
def test_fused_admittance_fill_equals_the_python_fill(robot, world, sensors, monkeypatch, attitude, y0, duration):
    """A predictive-admittance push from 2 cm before the low wall (the touch: the held force limits
    the collision's push), an injected QP failure, a NaN state and a NaN force (the admittance
    holds): the kernel's fill is the Python one to the bit on every step, and the fused controller
    never runs the Python fill (fails if the C part is off)."""
    from aphi_sim.core.simulator import Simulator

    nmpc = load_nmpc(CONFIG / "controllers.yaml", controller="admittance").with_overrides(attitude=attitude)
    assert nmpc.admittance_contact_force == "held"
    adm, wall = load_admittance(CONFIG / "controllers.yaml"), world.with_wall("low").wall
    fused, numpy_glue = (make_controller(robot, nmpc, adm, R_S=wall.R_world_surface, fused=f) for f in (True, False))
    assert fused._fill_in_kernel and fused._kernel.admittance_bound and not numpy_glue._fill_in_kernel
    monkeypatch.setattr(fused._held, "__call__", _never, raising=False)
    monkeypatch.setattr(fused, "_admittance_state", _never)
    twin = _FillTwin(fused, numpy_glue, {40: "qp", 60: "nan_input", 61: "nan_force"}, adm, attitude == "quaternion")
    traj = WaypointTrajectory([Waypoint(0.0, (0.0, y0, 1.5)), Waypoint(0.5, (0.0, 2.56, 1.5))])
    sim = Simulator(robot, world.with_wall("low"), sensors.noiseless(), seed=1)
    sim.reset(p_world_ee=(0.0, y0, 1.5))
    twin.reset()
    loop = ClosedLoop(robot, world, sensors.noiseless(), twin, traj, T_s=nmpc.T_s, N=nmpc.N, T_st=nmpc.T_st,
                      simulator=sim)
    log = loop.run(duration)
    c = fused.counters
    assert c.qp_failures == 1 and c.nonfinite_inputs == 2, c
    assert twin.max_diff == 0.0, twin.max_diff
    assert max(log.kappa) == 1 and twin.limited >= 3 and np.any(fused.admittance.dp != 0.0), twin.limited
