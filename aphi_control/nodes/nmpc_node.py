"""The nmpc node: one of the three controllers (``nmpc.controller``: cascaded, impedance, hybrid).

For every period t_k it joins pom's odometry, ft_bridge's contact force and the reference horizon
(maneuver's desired horizon, or the admittance node's reference for ``cascaded``), all stamped
t_k, runs one RTI step of :class:`~aphi_control.core.controllers.NmpcController` and publishes the
rotor speed command stamped t_k (applied by the rotorcraft over [t_k, t_k + T_s)), the predicted
end-effector path and, every ``nmpc_node.diagnostics_every`` periods, the solver diagnostics.
The diagnostics also carry the per-step record of every step since the previous publication
(keys ``steps_t_ns``, ``steps_t_solve_ms``, ``steps_t_lin_ms``, ``steps_t_qp_ms``, ``steps_kappa``,
``steps_qp_iterations``, ``steps_status``: comma-separated, one entry per step, oldest first), so
a recording has the solve time, kappa and status of every control step at the 10 Hz rate
(:mod:`aphi_control.experiments.graph_log` reads them back); the steps after the last
publication of a run are not recorded.
In real-time mode a step runs when the odometry arrives, with the newest force and reference.
The solver (C code, cached in ~/.cache/aphi) is built in the constructor, never in a callback.
A command with a non-finite element is never published (counted, the rotorcraft holds).
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from aphi_control import conversions as cv
from aphi_control.core import dynamics as dyn
from aphi_control.core.config_reader import Reader
from aphi_control.core.controllers import NmpcController
from aphi_control.core.nmpc_config import check_thrust_max, nmpc_from_params
from aphi_control.core.params import robot_from_params
from aphi_control.core.state import controller_input_from_body
from aphi_control.nodes import common as c


class NmpcNode(c.AphiNode):
    NAME = "nmpc"
    SECTIONS = ("robot", "nmpc")
    OWN_DEFAULTS = {"nmpc_node": {"diagnostics_every": 25, "publish_prediction": True}, "sim": {"mode": "lockstep"}}
    OWNED = ("nmpc_node",)

    def build(self, params):
        src = c.source(self.NAME)
        robot = robot_from_params(params, src)
        nmpc = nmpc_from_params(params, src)
        check_thrust_max(nmpc, robot.rotors.thrust_min_n, robot.rotors.thrust_max_n)
        q = Reader(params, src).section("nmpc_node")
        return dict(robot=robot, nmpc=nmpc, diagnostics_every=q.integer("diagnostics_every", lo=1),
                    publish_prediction=q.boolean("publish_prediction"), mode=self.sim_mode(params))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.robot, self.nmpc = cfg["robot"], cfg["nmpc"]
        self.controller = NmpcController(self.robot, self.nmpc)  # compiles (or loads the cache)
        self.o_be = self.robot.o_body_ee_array
        self.names = cv.rotor_names(self.robot.rotors.count)
        self.lockstep = cfg["mode"] == "lockstep"
        self.odom: dict[int, tuple] = {}
        self.forces: dict[int, np.ndarray] = {}
        self.refs: dict[int, object] = {}
        self.last_ns = -1
        self.stats = dict(steps=0, unpublished_commands=0, rejected_msgs=0, t_solve_max_ms=0.0, t_solve_sum_ms=0.0)
        self.last_result = None
        self.replay = c.Replay()
        self.step_records: list[tuple] = []   # (t_ns, t_solve, t_lin, t_qp, kappa, qp_iterations, status)
        ref_topic = c.REFERENCE if self.nmpc.controller == "cascaded" else c.DESIRED
        self.pub_cmd = self.publisher(JointState, c.ROTOR_CMD)
        self.pub_path = self.publisher(Path, c.PREDICTION)
        self.pub_diag = self.publisher(DiagnosticArray, c.DIAGNOSTICS)
        self.subscription(Odometry, c.POM_ODOM, self._on_odom, raw=True)
        self.subscription(WrenchStamped, c.CONTACT, self._on_force, raw=True)
        self.subscription(MultiDOFJointTrajectory, ref_topic, self._on_ref, raw=True)
        qp, blas = self.controller.qp_info
        self.get_logger().info(f"controller {self.nmpc.controller}, N = {self.nmpc.N}, T_st = {self.nmpc.T_st} s, "
                               f"QP {qp} ({blas}), reference from {ref_topic}")

    # ------------------------------------------------------------------ inputs
    def _reject(self, what, e) -> None:
        self.stats["rejected_msgs"] += 1
        self.get_logger().warning(f"rejected {what}: {e}", throttle_duration_sec=1.0)

    def _on_odom(self, msg) -> None:
        try:
            t_ns, p, q, v, w = cv.odometry_from_cdr(msg)
        except ValueError as e:
            return self._reject("odometry", e)
        self.odom[t_ns] = (p, q, v, w)
        self._try(t_ns, trigger=True)

    def _on_force(self, msg) -> None:
        try:
            t_ns, f, _ = cv.wrench_from_cdr(msg, cv.FRAME_SURFACE)
        except ValueError as e:
            return self._reject("contact force", e)
        self.forces[t_ns] = f
        self._try(t_ns)

    def _on_ref(self, msg) -> None:
        try:
            t_ns, ref = cv.horizon_from_cdr(msg)
        except ValueError as e:
            return self._reject("reference horizon", e)
        if ref.N != self.nmpc.N:
            return self._reject("reference horizon", f"{ref.N + 1} points, the controller needs {self.nmpc.N + 1}")
        self.refs[t_ns] = ref
        self._try(t_ns)

    @staticmethod
    def _latest(d: dict):
        return d[max(d)] if d else None

    def _try(self, t_ns: int, trigger: bool = False) -> None:
        if t_ns <= self.last_ns:
            if trigger:  # pom re-sent the odometry of the period just stepped (lockstep heal)
                self.replay.replay(t_ns)
            return
        if self.lockstep:
            if t_ns not in self.odom or t_ns not in self.forces or t_ns not in self.refs:
                return
            odom, f, ref = self.odom[t_ns], self.forces[t_ns], self.refs[t_ns]
        else:
            if not trigger or not self.refs:
                return
            odom = self.odom[t_ns]
            f = self._latest(self.forces) if self.forces else np.zeros(3)
            ref = self._latest(self.refs)
        for d in (self.odom, self.forces, self.refs):
            for k in [k for k in d if k < t_ns]:
                del d[k]
        self.last_ns = t_ns
        self._step(t_ns, odom, f, ref)

    # ------------------------------------------------------------------ the step
    def _step(self, t_ns, odom, f, ref) -> None:
        p, q, v, w = odom
        inp = controller_input_from_body(t_ns * 1e-9, p, v, q, w, f, self.o_be)
        res = self.controller.step(inp, ref)
        self.last_result = res
        st = self.stats
        st["steps"] += 1
        st["t_solve_max_ms"] = max(st["t_solve_max_ms"], res.t_solve_ms)
        st["t_solve_sum_ms"] += res.t_solve_ms
        self.step_records.append((t_ns, res.t_solve_ms, res.t_lin_ms, res.t_qp_ms, res.kappa, res.qp_iterations,
                                  res.status))
        try:
            cmd = cv.rotor_speeds_to_cdr(t_ns, res.rotor_speed_cmd_hz, self.names)
        except ValueError as e:
            st["unpublished_commands"] += 1
            self.get_logger().error(f"command not published: {e}", throttle_duration_sec=1.0)
            cmd = None
        if cmd is not None:
            self.replay.publish(t_ns, self.pub_cmd, cmd)
        if self.config["publish_prediction"] and self.pub_path.get_subscription_count():
            X = res.X_pred
            if np.all(np.isfinite(X[:, :9])):
                self.pub_path.publish(cv.path_to_cdr(t_ns, self.nmpc.T_st, X[:, dyn.P], X[:, dyn.ETA]))
        if st["steps"] % self.config["diagnostics_every"] == 1:
            self._publish_diagnostics(t_ns, res)

    def _publish_diagnostics(self, t_ns, res) -> None:
        st = self.stats
        k = res.counters
        level = "OK" if res.status == "ok" and not st["unpublished_commands"] else "WARN"
        values = dict(status=res.status, qp_status=res.qp_status, qp_iterations=res.qp_iterations, kappa=res.kappa,
                      fallback=res.fallback or "none", t_solve_ms=res.t_solve_ms, t_lin_ms=res.t_lin_ms,
                      t_qp_ms=res.t_qp_ms, t_solve_max_ms=st["t_solve_max_ms"],
                      t_solve_mean_ms=st["t_solve_sum_ms"] / max(1, st["steps"]),
                      unpublished_commands=st["unpublished_commands"], rejected_msgs=st["rejected_msgs"],
                      replays=self.replay.replays, **k)
        values.update(step_record_values(self.step_records))
        self.step_records = []
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: {self.nmpc.controller}", level,
                                                           res.status, values)]))


STEP_KEYS = ("steps_t_ns", "steps_t_solve_ms", "steps_t_lin_ms", "steps_t_qp_ms", "steps_kappa",
             "steps_qp_iterations", "steps_status")
"""The per-step diagnostic keys, in the order of a step record."""


def step_record_values(records) -> dict[str, str]:
    """[(t_ns, t_solve_ms, t_lin_ms, t_qp_ms, kappa, qp_iterations, status)] -> {key: 'a,b,...'}."""
    cols = list(zip(*records)) if records else [()] * len(STEP_KEYS)
    fmt = (str, "{:.4f}".format, "{:.4f}".format, "{:.4f}".format, str, str, str)
    return {key: ",".join(f(v) for v in col) for key, f, col in zip(STEP_KEYS, fmt, cols)}


def main(args=None):
    return c.run_node(NmpcNode, args)


if __name__ == "__main__":
    main()
