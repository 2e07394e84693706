"""The pom node (pom-genom3): the error-state Kalman filter on the 1 kHz IMU and the motion capture.

Odometry (nav_msgs/Odometry, body, with covariances) and acceleration (AccelStamped) are published
at every control instant t_k (IMU stamps that are multiples of T_s), stamped t_k, right after the
IMU sample of t_k.  The IMU samples and poses are taken from polled readers (aphi_ros/polled.py)
when /clock = t_k arrives (the simulator publishes it after the period's samples), one executor
delivery per period instead of one per sample; a sample not there yet at its /clock is taken by
a retry every ``PeriodInputs.RETRY_S`` wall seconds (aphi_ros/polled.py; counted: ``late_input_periods``).  Motion capture is fused deterministically in lockstep: a pose delivered in the
batch that ends at t_k (delivery = capture + sensors.mocap.latency) is applied once the IMU sample
of t_k has been processed (through the filter's history rewind), so the result does not depend on
the arrival order of the two topics.  In real-time mode poses are applied on arrival.

Initialisation (``pom.init``): ``mocap`` (default) from the first motion-capture pose; ``given``
from ``pom.initial_position`` (m, body CoM in F_W) and ``pom.initial_rpy_deg`` at the first IMU
sample (used to test convergence from a wrong start).

Validity: ``/aphi/pom/estimate_valid`` (std_msgs/Bool, latched) on every change of the estimate's
validity, published before the odometry of that period and re-sent with it by the lockstep heal;
the nmpc takes it.  Diagnostics (monitoring): ``pom: estimate`` every ``pom.diagnostics_every``
periods and at once on a change (value ``valid``, counters).  A motion-capture dropout is
bridged by the IMU with a growing covariance and flagged invalid past ``estimator.max_mocap_age``
/ ``estimator.max_position_std``; jumps are gated (``mocap_rejected_gate``); messages that do not
convert (non-finite values) are dropped and counted (``imu_rejected_msgs``, ``mocap_rejected_msgs``).
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from diagnostic_msgs.msg import DiagnosticArray

from aphi_ros import conversions as cv
from aphi_control.core.estimator import Eskf, estimator_params_from
from aphi_base.rotation import euler_to_quat
from aphi_ros import node as c
from aphi_ros.lockstep import Replay
from aphi_ros.polled import PeriodInputs
from aphi_ros.tf_live import LiveTf


class PomNode(c.AphiNode):
    NAME = "pom"
    SECTIONS = ("estimator", "pom", "nmpc.T_s", "sensors.mocap.latency", "contact.timestep", "sim.mode")

    def build(self, params):
        src = c.source(self.NAME)
        p = params["pom"]
        return dict(est=estimator_params_from(params, src), T_s=params["nmpc"]["T_s"],
                    latency=params["sensors"]["mocap"]["latency"], dt=params["contact"]["timestep"], init=p["init"],
                    p0=tuple(p["initial_position"]), rpy0=tuple(p["initial_rpy_deg"]),
                    diagnostics_every=p["diagnostics_every"], mode=self.sim_mode(params))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        cfg = self.config
        self.eskf = Eskf(cfg["est"])
        self.period_ns = cv.sec_to_ns(cfg["T_s"])
        self.dt_ns = cv.sec_to_ns(cfg["dt"])
        lat_ns = cv.sec_to_ns(cfg["latency"])
        self.latency_ns = -(-lat_ns // self.dt_ns) * self.dt_ns  # rounded up to a physics step
        self.lockstep = cfg["mode"] == "lockstep"
        self.pending_imu: list = []
        self.pending_mocap: list = []   # (closing instant ns, t_capture ns, p, q)
        self.last_imu_ns = -1
        self.last_pub_ns = -1
        self.last_seen_imu_ns = -1
        self.last_mocap_ns = -1
        self.replay = Replay()
        self.periods = 0
        self.invalid_periods = 0         # odometry published with the estimate flagged invalid
        self.validity_changes = 0
        self.valid: bool | None = None   # validity of the last published estimate
        self.pub_odom = self.publisher(Odometry, c.T.pom_odometry)
        self.pub_accel = self.publisher(AccelStamped, c.T.pom_accel)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        self.pub_valid = self.publisher(Bool, c.T.estimate_valid)
        self.tf = LiveTf.create(self)  # world -> pom/body with tf2_ros (aphi_ros/tf_live.py)
        # the period's samples are taken on its /clock (the simulator publishes it after them)
        self.imu_reader = self.polled(Imu, c.T.imu)
        self.mocap_reader = self.polled(PoseStamped, c.T.mocap)
        self.inputs = PeriodInputs(self, self._take_inputs, lambda: self.last_seen_imu_ns,
                                   lambda: self.eskf.initialized)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)

    @property
    def imu_rejected_msgs(self) -> int:
        """IMU messages that did not convert (non-finite, malformed)."""
        return self.rejected["IMU sample"]

    @property
    def mocap_rejected_msgs(self) -> int:
        """Motion-capture messages that did not convert."""
        return self.rejected["motion capture"]

    @property
    def rejected_msgs(self) -> int:
        """Both streams."""
        return self.imu_rejected_msgs + self.mocap_rejected_msgs

    def _closing_instant(self, t_capture_ns: int) -> int:
        t_del = t_capture_ns + self.latency_ns
        return -(-t_del // self.period_ns) * self.period_ns

    # ------------------------------------------------------------------ inputs
    def _on_clock(self, msg: bytes) -> None:
        """Period t_k: take the IMU samples and poses that have arrived, in the order the simulator
        published them (:meth:`_take_inputs`); the odometry of t_k goes out with the sample of t_k."""
        t_ns = self.decode("clock", cv.clock_from_cdr, msg)
        if t_ns is not None:
            self.inputs.on_clock(t_ns)

    def _take_inputs(self) -> None:
        """The polled IMU samples and poses, merged in the simulator's publishing order: a pose
        after the IMU sample of the physics step it is delivered at (capture + latency)."""
        imu, mocap = self.imu_reader.take(), self.mocap_reader.take()
        if not mocap:
            for msg in imu:
                self._on_imu(msg)
            return
        items = [(_stamp(m), 0, m) for m in imu] + [(_stamp(m) + self.latency_ns, 1, m) for m in mocap]
        for _, kind, msg in sorted(items, key=lambda item: item[:2]):
            (self._on_mocap if kind else self._on_imu)(msg)

    def _on_mocap(self, msg: bytes) -> None:
        got = self.decode("motion capture", cv.pose_from_cdr, msg, cv.FRAME_WORLD)
        if got is None:
            return
        t_ns, p, q = got
        if t_ns <= self.last_mocap_ns:
            return  # a re-sent pose (lockstep heal): fused once only
        self.last_mocap_ns = t_ns
        if not self.eskf.initialized:
            if self.config["init"] != "mocap":
                return
            self.eskf.update_mocap(t_ns * 1e-9, p, q)  # initialises
            self.last_imu_ns = t_ns
            replay, self.pending_imu = self.pending_imu, []
            for args in replay:
                self._imu_sample(*args)
            return
        closing = self._closing_instant(t_ns)
        if not self.lockstep or closing <= self.last_imu_ns:
            self.eskf.update_mocap(t_ns * 1e-9, p, q)
        else:
            self.pending_mocap.append((closing, t_ns, p, q))

    def _on_imu(self, msg: bytes) -> None:
        got = self.decode("IMU sample", cv.imu_from_cdr, msg, cv.FRAME_BODY)
        if got is not None:
            t_ns, f, w = got
        else:
            try:
                t_ns = cv.stamp_from_cdr(msg)
            except ValueError:
                return
            f = w = None
        if t_ns <= self.last_seen_imu_ns:
            # a re-sent sample (lockstep heal): propagated once only; the odometry of a control
            # instant already published is sent again
            self.replay.replay(t_ns)
            return
        self.last_seen_imu_ns = t_ns
        if not self.eskf.initialized:
            if self.config["init"] == "given" and f is not None:
                q0 = euler_to_quat(np.radians(self.config["rpy0"]))
                self.eskf.initialize(t_ns * 1e-9, self.config["p0"], q0)
                self.last_imu_ns = t_ns
            else:
                self.pending_imu.append((t_ns, f, w))
                del self.pending_imu[:-2000]
                return
        self._imu_sample(t_ns, f, w)

    def _imu_sample(self, t_ns: int, f, w) -> None:
        if f is not None and t_ns > self.last_imu_ns:
            self.eskf.predict(t_ns * 1e-9, f, w)
        self.last_imu_ns = max(self.last_imu_ns, t_ns)
        if t_ns % self.period_ns == 0 and t_ns > self.last_pub_ns:
            self._publish(t_ns)
        if self.pending_mocap:
            due = [m for m in self.pending_mocap if m[0] <= self.last_imu_ns]
            if due:
                self.pending_mocap = [m for m in self.pending_mocap if m[0] > self.last_imu_ns]
                for _, tc, p, q in sorted(due, key=lambda m: m[1]):
                    self.eskf.update_mocap(tc * 1e-9, p, q)

    # ------------------------------------------------------------------ output
    def _publish(self, t_ns: int) -> None:
        s = self.eskf.state()
        P = s.covariance
        pose_cov = P[_POSE_BLOCKS]  # [position, attitude] rows and columns of P
        twist_cov = np.where(_TWIST_DIAGONAL, P[_TWIST_BLOCKS], 0.0)  # velocity, gyro bias; no cross terms
        gn = self.config["est"].gyro_noise_radps
        twist_cov[3:, 3:] += np.eye(3) * gn * gn
        try:
            odom = cv.odometry_to_cdr(t_ns, s.p_world_body, s.q_world_body, s.v_world_body,
                                      s.omega_body, pose_cov.reshape(-1), twist_cov.reshape(-1))
            accel = cv.accel_to_cdr(t_ns, s.accel_world)
        except ValueError as e:
            self.get_logger().error(f"estimate not published: {e}", throttle_duration_sec=1.0)
            return
        changed = s.valid != self.valid
        if changed:
            if self.valid is not None:
                self.validity_changes += 1
                text = (f"at t = {t_ns * 1e-9:.3f} s (motion capture {s.mocap_age_s:.3f} s old, position std "
                        f"{math.sqrt(max(np.diag(P)[:3])) * 1e3:.2f} mm)")
                if s.valid:
                    self.get_logger().info(f"estimate valid again {text}")
                else:
                    self.get_logger().warning(f"estimate invalid {text}")
            self.valid = s.valid
        if not s.valid:
            self.invalid_periods += 1
        if changed:  # before the odometry of t_k, and re-sent with it by the lockstep heal
            self.replay.publish(t_ns, self.pub_valid, serialize_message(Bool(data=bool(s.valid))))
            self.pub_diag.publish(self._diagnostics(t_ns, s))
        self.replay.publish(t_ns, self.pub_odom, odom)
        if self.tf is not None:
            self.tf.send_odometry(t_ns, s.p_world_body, s.q_world_body, estimate=True)
        if self.pub_accel.get_subscription_count():  # observers only: sent while someone listens
            self.pub_accel.publish(accel)
        self.last_pub_ns = t_ns
        self.periods += 1
        if not changed and self.periods % self.config["diagnostics_every"] == 1:
            self.pub_diag.publish(self._diagnostics(t_ns, s))

    def run_stats(self) -> dict:
        """The lockstep counters at exit (``aphi bench --graph``)."""
        return {"counters": {"periods": self.periods, "late_input_periods": self.inputs.late_periods,
                             "replays": self.replay.replays}}

    def _diagnostics(self, t_ns: int, s) -> DiagnosticArray:
        """The ``pom: estimate`` status of the estimate ``s`` (EstimatorState) published for t_k."""
        level = "OK" if s.valid else "WARN"
        values = dict(valid=s.valid, mocap_age_s=s.mocap_age_s,
                      position_std_m=math.sqrt(max(np.diag(s.covariance)[:3])),
                      mocap_accepted=s.mocap_accepted, mocap_rejected_gate=s.mocap_rejected_gate,
                      mocap_rejected_stale=s.mocap_rejected_stale,
                      mocap_rejected_nonfinite=s.mocap_rejected_nonfinite, imu_rejected=s.imu_rejected,
                      reinitializations=s.reinitializations, rejected_msgs=self.rejected_msgs,
                      imu_rejected_msgs=self.imu_rejected_msgs, mocap_rejected_msgs=self.mocap_rejected_msgs,
                      invalid_periods=self.invalid_periods, validity_changes=self.validity_changes,
                      late_input_periods=self.inputs.late_periods,
                      replays=self.replay.replays)
        return cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: estimate", level, "valid" if s.valid else "invalid",
                                             values)])


_POSE_BLOCKS = np.ix_([0, 1, 2, 6, 7, 8], [0, 1, 2, 6, 7, 8])
"""The pose covariance's entries of the error state's P: position (0:3) and attitude (6:9)."""
_TWIST_BLOCKS = np.ix_([3, 4, 5, 12, 13, 14], [3, 4, 5, 12, 13, 14])
"""The twist covariance's: velocity (3:6) and the gyro bias (12:15), the rate's uncertainty."""
_TWIST_DIAGONAL = np.kron(np.eye(2, dtype=bool), np.ones((3, 3), dtype=bool))
"""Its two diagonal blocks (the cross terms are not published: zero)."""


def _stamp(msg: bytes) -> int:
    """The header stamp of a serialized message (-1 if unreadable: decoded, and rejected, first)."""
    try:
        return cv.stamp_from_cdr(msg)
    except ValueError:
        return -1


def main(args=None):
    return c.run_node(PomNode, args)


if __name__ == "__main__":
    main()
