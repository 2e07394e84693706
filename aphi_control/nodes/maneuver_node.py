"""The maneuver node: scenario waypoints -> the reference horizon of N+1 points, every period.

On every ``/clock`` tick t_k it publishes the horizon t_k + k T_st, k = 0..N, as a
MultiDOFJointTrajectory stamped t_k (joint ``end_effector``: position, ZYX attitude with zero
roll/pitch, velocity, acceleration; joint ``contact_force``: the force reference f_r in F_S per
point, see aphi_ros/conversions.py).  The task phase (approach, push, slide, retract, ...) is
reported on /diagnostics when it changes.

Parameters (flat arrays, so a scenario is one --params-file):
``maneuver.times`` (s, strictly increasing), ``maneuver.positions`` (m, 3 per waypoint, end-effector
in F_W), ``maneuver.yaws`` (rad, one per waypoint), ``maneuver.force_times`` (s),
``maneuver.forces`` (N, 3 per step, F_S), ``maneuver.phase_times`` (s), ``maneuver.phase_names``.
All may be changed at runtime (validated, the trajectory is rebuilt).
"""
from __future__ import annotations

from typing import Mapping

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_ros import conversions as cv
from aphi_base.schema import section_values
from aphi_base.errors import ConfigError
from aphi_base.trajectory import Waypoint, WaypointTrajectory
from aphi_ros import node as c
from aphi_ros.lockstep import Replay

def trajectory_from_params(params: Mapping, source: str = "<dict>") -> WaypointTrajectory:
    """The ``maneuver`` section (flat arrays, see the module doc) -> WaypointTrajectory (pure; types,
    lengths and the increasing times: config/schema/maneuver.yaml)."""
    v = section_values(params, "maneuver", source)
    times, pos, yaws = v["maneuver.times"], v["maneuver.positions"], v["maneuver.yaws"]
    ft, forces = v["maneuver.force_times"], v["maneuver.forces"]
    pt, names = v["maneuver.phase_times"], v["maneuver.phase_names"]
    n = len(times)
    wps = [Waypoint(times[i], tuple(pos[3 * i:3 * i + 3]), yaws[i]) for i in range(n)]
    steps = [(ft[i], tuple(forces[3 * i:3 * i + 3])) for i in range(len(ft))]
    try:
        return WaypointTrajectory(wps, steps, list(zip(pt, names)), source=source)
    except ConfigError as e:
        raise ConfigError(source, "maneuver.times", list(times), e.expected) from None


class ManeuverNode(c.AphiNode):
    NAME = "maneuver"
    SECTIONS = ("maneuver", "nmpc.N", "nmpc.T_st")

    def build(self, params):
        src = c.source(self.NAME)
        return dict(trajectory=trajectory_from_params(params, src), N=params["nmpc"]["N"],
                    T_st=params["nmpc"]["T_st"], diagnostics_every=params["maneuver"]["diagnostics_every"])

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.phase = None
        self.ticks = 0
        self._ref = None
        self.last_ns = -1
        self.replay = Replay()
        self.pub = self.publisher(MultiDOFJointTrajectory, c.T.desired)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)

    def apply_live(self, config) -> None:
        self.config = config
        self._ref = None
        self.get_logger().info("maneuver parameters changed: trajectory rebuilt")

    def _on_clock(self, msg: bytes) -> None:
        t_ns = cv.clock_from_cdr(msg)
        if t_ns <= self.last_ns:  # the simulator re-sent a period (lockstep heal): no recomputation
            self.replay.replay(t_ns)
            return
        self.last_ns = t_ns
        cfg = self.config
        traj = cfg["trajectory"]
        t = t_ns * 1e-9
        self._ref = traj.horizon(t, cfg["N"], cfg["T_st"], self._ref)
        self.replay.publish(t_ns, self.pub, cv.horizon_to_cdr(t_ns, self._ref))
        phase = traj.phase(t)
        self.ticks += 1
        if phase != self.phase or self.ticks % cfg["diagnostics_every"] == 0:
            if phase != self.phase:
                self.get_logger().info(f"t = {t:.3f} s: phase '{phase}'")
            self.phase = phase
            f = self._ref.f_contact_surface[0]
            self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: phase", "OK", phase, dict(
                phase=phase, t=t, end_time=traj.end_time, f_ref_x=f[0], f_ref_y=f[1], f_ref_z=f[2]))]))


def main(args=None):
    return c.run_node(ManeuverNode, args)


if __name__ == "__main__":
    main()
