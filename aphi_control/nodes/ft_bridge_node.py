"""The ft_bridge node: raw F/T wrench in F_E -> contact force in F_S (FtFilter), tare service.

Each raw sample stamped t is rotated with the attitude of pom's odometry stamped at the last
control instant before t (t_{k-1} for the samples of period k; the odometry of t = 0 for the very
first one); in lockstep a sample waits until that odometry has arrived, so the result does not
depend on arrival order.  In real-time mode the newest attitude is used.  The filtered contact
force is published at every control instant t_k (the sample stamped t_k), frame ``surface``.
The raw samples come from a polled reader (aphi_ros/polled.py), taken when the period's /clock
arrives (the simulator publishes it after the samples): one executor delivery per period for them
instead of one per sample.  In lockstep pom's odometry is polled too, taken before the samples on
the same /clock: the odometry of t_{k-1}, which the samples of period k need, went out before the
simulator stepped to t_k, so it is there (a period whose force cannot be computed yet, a sample
or its attitude not arrived, is taken by a retry every ``PeriodInputs.RETRY_S`` wall seconds,
aphi_ros/polled.py; counted: ``late_input_periods``).  In real-time mode the odometry is a
subscription, and the samples are also taken with every odometry.
Service ~/tare (std_srvs/Trigger; /ft_bridge/tare without a namespace) starts a tare over ft_filter.tare_samples samples.

Diagnostics ``ft_bridge: contact force``: every ``ft_bridge.diagnostics_every`` periods, and at the
first control instant at least ``URGENT_MIN_PERIODS`` periods after the previous publication when
a rejection or saturation counter has changed since it: ``rejected_nonfinite`` (NaN / inf samples,
held), ``rejected_spikes`` (held), ``saturated_samples`` (WARN from the first one on, latched),
``rejected_msgs`` (raw messages that did not convert, a subset of ``rejected_nonfinite``).
"""
from __future__ import annotations

from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from aphi_ros import conversions as cv
from aphi_control.core.ft_filter import FtFilter, ft_filter_params_from
from aphi_base.params import surface_from_params
from aphi_base.rotation import quat_to_matrix
from aphi_ros import node as c
from aphi_ros.lockstep import Replay
from aphi_ros.polled import PeriodInputs

URGENT_MIN_PERIODS = 25
"""Fewest control periods between two diagnostics published for a changed counter (0.1 s at 4 ms)."""


class FtBridgeNode(c.AphiNode):
    NAME = "ft_bridge"
    SECTIONS = ("ft_filter", "ft_bridge", "nmpc.T_s", "sim.mode", "world.wall", "world.default_extent", "world.surfaces")

    def build(self, params):
        src = c.source(self.NAME)
        return dict(ft=ft_filter_params_from(params, src), T_s=params["nmpc"]["T_s"],
                    diagnostics_every=params["ft_bridge"]["diagnostics_every"], mode=self.sim_mode(params),
                    surface=surface_from_params(params, src))

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.filter = FtFilter(self.config["ft"])
        surface = self.config["surface"]
        self.R_world_surface = None if surface.is_identity else surface.R_world_surface
        """The output frame F_S of the wall of this run (None: R_S = I, no rotation)."""
        self.period_ns = cv.sec_to_ns(self.config["T_s"])
        self.lockstep = self.config["mode"] == "lockstep"
        self.attitudes: deque = deque(maxlen=64)   # (stamp ns, R_world_body)
        self.pending: deque = deque()              # raw samples waiting for their attitude
        self.last = np.zeros(3)
        self.last_torque = np.zeros(3)
        self.published = 0
        self._diag_counters: tuple | None = None   # the counters of the last diagnostics published
        self._diag_at = 0                          # self.published at that publication
        self.last_raw_ns = -1
        self.last_filtered_ns = -1                 # the newest sample filtered (its attitude was there)
        self.replay = Replay()
        self.pub = self.publisher(WrenchStamped, c.T.contact_wrench)
        self.pub_diag = self.publisher(DiagnosticArray, c.T.diagnostics)
        # the raw samples (and in lockstep the odometry) are taken on the period's /clock (published after them)
        self.odom_reader = self.polled(Odometry, c.T.pom_odometry) if self.lockstep else None
        if self.odom_reader is None:
            self.subscription(Odometry, c.T.pom_odometry, self._on_odom, raw=True)
        self.raw_reader = self.polled(WrenchStamped, c.T.ft_raw)
        self.inputs = PeriodInputs(self, self._take_inputs, lambda: self.last_filtered_ns,
                                   lambda: self.last_raw_ns >= 0)
        self.subscription(Clock, c.T.clock, self._on_clock, raw=True)
        self.create_service(Trigger, "~/tare", self._srv_tare)

    def _srv_tare(self, request, response):
        self.filter.tare()
        response.success = True
        response.message = f"taring over the next {self.config['ft'].tare_samples} samples"
        return response

    @property
    def rejected_msgs(self) -> int:
        """Raw wrench messages that did not convert."""
        return self.rejected["raw wrench"]

    def _on_clock(self, msg: bytes) -> None:
        t_ns = self.decode("clock", cv.clock_from_cdr, msg)
        # (the force of t = 0 waits for pom's odometry of t = 0, sent on the same /clock)
        self.inputs.on_clock(t_ns, expected=self.odom_reader is None or t_ns != 0)

    def _take_raw(self) -> None:
        for msg in self.raw_reader.take():
            self._on_raw(msg)

    def _take_inputs(self) -> None:
        """The polled odometry (lockstep), then the polled raw samples."""
        if self.odom_reader is not None:
            for msg in self.odom_reader.take():
                self._add_attitude(msg)
        self._take_raw()

    def _on_odom(self, msg: bytes) -> None:
        self._take_raw()
        self._add_attitude(msg)

    def _add_attitude(self, msg: bytes) -> None:
        got = self.decode("odometry", cv.odometry_from_cdr, msg)
        if got is None:
            return
        t_ns, _, q, _, _ = got
        if self.attitudes and t_ns <= self.attitudes[-1][0]:
            return  # a re-sent estimate (lockstep heal)
        self.attitudes.append((t_ns, quat_to_matrix(q)))
        self._drain()

    def _on_raw(self, msg: bytes) -> None:
        sample = self.decode("raw wrench", cv.wrench_from_cdr, msg, cv.FRAME_EE)
        if sample is None:  # a malformed sample still counts as one (the filter holds the last good value)
            try:
                t_ns = cv.stamp_from_cdr(msg)
            except ValueError:
                return
            sample = (t_ns, np.full(3, np.nan), np.full(3, np.nan))
        if sample[0] <= self.last_raw_ns:
            # a re-sent sample (lockstep heal): filtered once only; the force already published
            # for that control instant is sent again
            self.replay.replay(sample[0])
            return
        self.last_raw_ns = sample[0]
        self.pending.append(sample)
        self._drain()

    def _attitude_for(self, t_ns: int):
        if not self.attitudes:
            return None
        if not self.lockstep:
            return self.attitudes[-1][1]
        need = max(0, ((t_ns - 1) // self.period_ns) * self.period_ns) if t_ns > 0 else 0
        if self.attitudes[-1][0] < need:
            return None
        for stamp, R in reversed(self.attitudes):
            if stamp <= need:
                return R
        return self.attitudes[0][1]

    def _drain(self) -> None:
        while self.pending:
            t_ns, f, tq = self.pending[0]
            R = self._attitude_for(t_ns)
            if R is None:
                return
            self.pending.popleft()
            self.last_filtered_ns = t_ns
            self.filter.update(t_ns * 1e-9, f, tq, R, self.R_world_surface)
            if t_ns % self.period_ns == 0:  # the output of the period's last sample only
                out = self.filter.output()
                if out is not None:
                    self.last = out.f_contact_surface
                    self.last_torque = out.torque_ee
                self.replay.publish(t_ns, self.pub, cv.wrench_to_cdr(t_ns, self.last, self.last_torque,
                                                                     cv.FRAME_SURFACE))
                self.published += 1
                self._maybe_publish_diagnostics(t_ns)

    def run_stats(self) -> dict:
        """The lockstep counters at exit (``aphi bench --graph``)."""
        return {"counters": {"published": self.published, "late_input_periods": self.inputs.late_periods,
                             "replays": self.replay.replays}}

    def _counters(self) -> tuple:
        f_ = self.filter
        return (f_.rejected_nonfinite, f_.rejected_spikes, f_.saturated_samples, self.rejected_msgs,
                self.rejected["odometry"])

    def _maybe_publish_diagnostics(self, t_ns: int) -> None:
        counters = self._counters()
        urgent = (counters != self._diag_counters and self._diag_counters is not None
                  and self.published - self._diag_at >= URGENT_MIN_PERIODS)
        if not urgent and self.published % self.config["diagnostics_every"] != 1:
            return
        self._diag_counters, self._diag_at = counters, self.published
        f_ = self.filter
        values = dict(samples=f_.samples, rejected_nonfinite=f_.rejected_nonfinite,
                      rejected_spikes=f_.rejected_spikes, saturated_samples=f_.saturated_samples,
                      taring=f_.is_taring, rejected_msgs=self.rejected_msgs, rejected_odometry=self.rejected["odometry"],
                      replays=self.replay.replays, f_contact_n=float(np.linalg.norm(self.last)))
        level = "WARN" if f_.saturated_samples else "OK"
        text = "filtering"
        events = [f"{n} {what}" for n, what in ((f_.saturated_samples, "samples saturated"),
                                                (f_.rejected_spikes, "spikes rejected"),
                                                (f_.rejected_nonfinite, "non-finite samples rejected")) if n]
        if events:
            text += " (" + ", ".join(events) + ")"
        self.pub_diag.publish(cv.diagnostics_to_msg(t_ns, [(f"{self.NAME}: contact force", level, text, values)]))


def main(args=None):
    return c.run_node(FtBridgeNode, args)


if __name__ == "__main__":
    main()
