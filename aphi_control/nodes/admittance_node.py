"""The admittance node: the outer loop of the cascaded controller (Eqs. 3.1-3.2, Section 3.2.1).

For every period t_k it takes the desired horizon (maneuver, stamped t_k) and the measured contact
force (ft_bridge, stamped t_k), advances the admittance M dp'' + D dp' + K dp = R_S f_c by T_s with
that force and publishes the desired horizon with p, v, a modified by (dp, dp', dp'') (Eq. 2.27)
on /aphi/admittance/reference, stamped t_k.  In lockstep the two inputs are joined on their stamps;
in real-time mode the newest force is used when a desired horizon arrives.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import WrenchStamped
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_ros import conversions as cv
from aphi_control.core.admittance import Admittance
from aphi_control.core.nmpc_config import admittance_from_params
from aphi_base.params import surface_from_params
from aphi_base.trajectory import ReferenceHorizon
from aphi_ros import node as c
from aphi_ros.lockstep import Replay


class AdmittanceNode(c.AphiNode):
    NAME = "admittance"
    SECTIONS = ("admittance", "nmpc.T_s", "sim.mode", "world.wall", "world.default_extent", "world.surfaces")
    CLOCK_POLLED = True  # driven by its two inputs; /clock is its sim-time source only

    def build(self, params):
        src = c.source(self.NAME)
        return dict(imp=admittance_from_params(params, src), T_s=params["nmpc"]["T_s"], mode=self.sim_mode(params),
                    surface=surface_from_params(params, src))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.adm = Admittance(self.config["imp"], self.config["surface"].R_world_surface)
        self.adm.coefficients(self.config["T_s"])  # discretised here (scipy's import, ~0.5 s), not in the first period
        self.lockstep = self.config["mode"] == "lockstep"
        self.desired: dict[int, bytes] = {}  # serialized, by stamp
        self.forces: dict[int, np.ndarray] = {}
        self.last_force = np.zeros(3)
        self.last_ns = -1
        self.replay = Replay()
        self.pub = self.publisher(MultiDOFJointTrajectory, c.T.reference)
        self.subscription(MultiDOFJointTrajectory, c.T.desired, self._on_desired, raw=True)
        self.subscription(WrenchStamped, c.T.contact_wrench, self._on_force, raw=True)

    def _on_desired(self, msg: bytes) -> None:
        # the stamp joins the period; the horizon is decoded only when the modified one is
        # published (nobody takes it in hybrid and impedance runs without a recorder)
        t_ns = self.decode("desired horizon", cv.stamp_from_cdr, msg)
        if t_ns is None:
            return
        if t_ns > self.last_ns:
            self.desired[t_ns] = msg
        self._try(t_ns)

    def _on_force(self, msg: bytes) -> None:
        got = self.decode("contact force", cv.wrench_from_cdr, msg, cv.FRAME_SURFACE)
        if got is None:
            return
        t_ns, f, _ = got
        if t_ns > self.last_ns:
            self.forces[t_ns] = f
            self.last_force = f
        self._try(t_ns)

    def _try(self, t_ns: int) -> None:
        if t_ns <= self.last_ns:  # a re-sent input of the period just processed (lockstep heal)
            self.replay.replay(t_ns)
            return
        if t_ns not in self.desired:
            return
        if self.lockstep:
            if t_ns not in self.forces:
                return
            f = self.forces[t_ns]
        else:
            f = self.last_force
        raw = self.desired.pop(t_ns)
        self.poll_clock()
        for d in (self.desired, self.forces):
            for k in [k for k in d if k <= t_ns]:
                del d[k]
        self.last_ns = t_ns
        self.adm.update(f, self.config["T_s"])
        if not self.pub.get_subscription_count():
            # nobody takes the reference (hybrid and impedance runs without a recorder): the
            # admittance state advances as always, only the modified horizon is not built
            return
        got = self.decode("desired horizon", cv.horizon_from_cdr, raw)
        if got is None:
            return
        ref = got[1]
        p, v, a = self.adm.modify(ref.p_world_ee, ref.v_world_ee, ref.a_world_ee)
        mod = ReferenceHorizon(ref.t0, ref.T_st, p, v, a, ref.eta, ref.omega_body, ref.omega_dot_body,
                               ref.f_contact_surface)
        self.replay.publish(t_ns, self.pub, cv.horizon_to_cdr(t_ns, mod))


def main(args=None):
    return c.run_node(AdmittanceNode, args)


if __name__ == "__main__":
    main()
