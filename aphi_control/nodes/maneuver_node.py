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

Live goals (aphi_control/core/live_goals.py), each taken in the next period and replacing the
reference from there: ``aphi/maneuver/goal_pose`` (PoseStamped: tip position and yaw in
``world`` or ``surface``; the path takes max(distance / maneuver.goal_speed,
maneuver.goal_min_duration)), ``aphi/maneuver/force_reference`` (WrenchStamped in ``surface``:
f_r from then on) and the services ``~/approach``, ``~/push``, ``~/slide``, ``~/retract``
(std_srvs/Trigger: that phase of the loaded scenario from now on).  A goal message is taken once
per header stamp (a re-sent message does not restart the path).
"""
from __future__ import annotations

from typing import Mapping

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_base.params import surface_from_params
from aphi_base.rotation import matrix_to_euler, quat_to_matrix
from aphi_control.core import live_goals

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
    SECTIONS = ("maneuver", "nmpc.N", "nmpc.T_st", "world.wall", "world.default_extent", "world.surfaces")
    PHASE_SERVICES = ("approach", "push", "slide", "retract")
    SURFACE_FRAME, WORLD_FRAME = "surface", "world"

    def build(self, params):
        src = c.source(self.NAME)
        return dict(trajectory=trajectory_from_params(params, src), N=params["nmpc"]["N"],
                    T_st=params["nmpc"]["T_st"], diagnostics_every=params["maneuver"]["diagnostics_every"],
                    goal_speed=params["maneuver"]["goal_speed"],
                    goal_min_duration=params["maneuver"]["goal_min_duration"],
                    surface=surface_from_params(params, src))  # F_S of surface-frame goals

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.phase = None
        self.ticks = 0
        self._ref = None
        self.last_ns = -1
        self.replay = Replay()
        self.active = self.config["trajectory"]
        """The reference in force: the scenario's, or what the last live goal made of it."""
        self._pending: list = []  # live goals, taken in the next period: f(active, t) -> trajectory
        self._goal_stamps: dict[str, tuple] = {}
        self.pub = self.publisher(MultiDOFJointTrajectory, c.T.desired)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)
        self.subscription(PoseStamped, c.T.goal_pose, self._on_goal_pose)
        self.subscription(WrenchStamped, c.T.force_reference, self._on_force_reference)
        for name in self.PHASE_SERVICES:
            self.create_service(Trigger, f"~/{name}", self._phase_service(name))

    def apply_live(self, config) -> None:
        self.config = config
        self.active = config["trajectory"]
        self._ref = None
        self.get_logger().info("maneuver parameters changed: trajectory rebuilt")

    # ------------------------------------------------------------------ live goals
    def _once(self, kind: str, msg) -> bool:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self._goal_stamps.get(kind) == stamp:
            return False
        self._goal_stamps[kind] = stamp
        return True

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        if not self._once("pose", msg):
            return
        cfg = self.config
        p = (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z)
        o = msg.pose.orientation
        yaw = float(matrix_to_euler(quat_to_matrix((o.w, o.x, o.y, o.z)))[2])
        frame = msg.header.frame_id
        if frame == self.SURFACE_FRAME:
            p, yaw = live_goals.surface_to_world(p, yaw, cfg["surface"].point_m,
                                                  cfg["surface"].R_world_surface)
        elif frame != self.WORLD_FRAME:
            self.get_logger().warn(f"goal pose in frame {frame!r} ignored: expected "
                                   f"{self.WORLD_FRAME!r} or {self.SURFACE_FRAME!r}")
            return
        self._pending.append(lambda active, t: live_goals.goal_pose(
            active, t, p, yaw, speed_mps=cfg["goal_speed"], min_duration_s=cfg["goal_min_duration"]))

    def _on_force_reference(self, msg: WrenchStamped) -> None:
        if not self._once("force", msg):
            return
        if msg.header.frame_id != self.SURFACE_FRAME:
            self.get_logger().warn(f"force reference in frame {msg.header.frame_id!r} ignored: "
                                   f"expected {self.SURFACE_FRAME!r}")
            return
        f = (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z)
        self._pending.append(lambda active, t: live_goals.force_reference(active, t, f))

    def _phase_service(self, name: str):
        def serve(_request, response):
            script = self.config["trajectory"]
            if name not in [n for _, n in script.phases]:
                response.success = False
                response.message = f"the scenario has no phase {name!r}: {[n for _, n in script.phases]}"
                return response
            self._pending.append(lambda active, t: live_goals.phase(script, active, t, name))
            response.success, response.message = True, f"phase {name!r} from the next period"
            return response
        return serve

    def _take_goals(self, t: float) -> None:
        for make in self._pending:
            try:
                self.active = make(self.active, t)
                self.get_logger().info(f"t = {t:.3f} s: live goal taken ({self.active.phase(t)})")
            except (live_goals.GoalError, ValueError) as exc:
                self.get_logger().warn(f"t = {t:.3f} s: live goal rejected: {exc}")
        self._pending.clear()

    def _on_clock(self, msg: bytes) -> None:
        t_ns = cv.clock_from_cdr(msg)
        if t_ns <= self.last_ns:  # the simulator re-sent a period (lockstep heal): no recomputation
            self.replay.replay(t_ns)
            return
        self.last_ns = t_ns
        cfg = self.config
        t = t_ns * 1e-9
        if self._pending:
            self._take_goals(t)
        traj = self.active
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
