"""Closed loop in-process: controller, safety supervisor, rotorcraft and simulator, as the graph runs them.

Per control period t_k (T_s = 4 ms): the feedback (ground truth, ``feedback = "truth"``, or the
simulated sensors through the pom estimator and the F/T filter, ``"estimated"``), the task's
reference horizon, one supervised controller step (:class:`~aphi_control.core.safety.SafetySupervisor`
around the controller), the command through the
:class:`~aphi_control.core.rotorcraft.Rotorcraft` (ESC, input and rate watchdogs, rotor-failure
detector), whose measured speeds the MuJoCo simulator applies for the T_s / dt physics steps.
The same rule objects as the nodes of the graph: the command computed from the state at t_k is
applied from t_k on (zero computational delay, as in the graph's lockstep mode).  Faults are
injected at the stage their node injects them in the graph (:mod:`aphi_faults.routing`).  Every
control step is logged in preallocated arrays (:class:`ClosedLoopLog`).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from aphi_base.errors import ConfigError
from aphi_base.params import RobotParams, SensorParams, WorldParams
from aphi_base.rotation import quat_to_euler, quat_to_matrix
from aphi_base.rotor_limits import thrust_rate_bounds
from aphi_base.trajectory import ReferenceHorizon, WaypointTrajectory
from aphi_control.core import eskf_kernel
from aphi_control.core.rotorcraft import Rotorcraft, load_rotorcraft_params
from aphi_control.core.safety import SafetyParams, SafetySupervisor, innermost, load_safety_params
from aphi_control.core.state import ControllerInput, is_plain_vector, all_finite, controller_input_with_attitude
from aphi_faults import GRAPH_ONLY_FAULTS, CommandStall, FaultyController, SensorFaults, parse_faults, rotor_loss_from

FEEDBACKS = ("truth", "estimated")


@dataclass
class ClosedLoopLog:
    """Per control step (K steps) arrays; see :meth:`ClosedLoop.run`."""

    t: np.ndarray                    # (K,) s
    p_world_ee: np.ndarray           # (K, 3) truth
    v_world_ee: np.ndarray           # (K, 3) truth
    eta: np.ndarray                  # (K, 3) truth, rad
    omega_body: np.ndarray           # (K, 3) truth
    p_ref: np.ndarray                # (K, 3) reference at t (after admittance for cascaded)
    p_des: np.ndarray                # (K, 3) desired (trajectory) at t
    v_ref: np.ndarray                # (K, 3)
    eta_ref: np.ndarray              # (K, 3)
    f_ref: np.ndarray                # (K, 3) F_S
    f_contact_truth: np.ndarray      # (K, 3) F_S, ground truth contact force on the robot
    f_contact_meas: np.ndarray       # (K, 3) F_S, what the controller was fed
    gamma_cmd: np.ndarray            # (K, 6) N, command after the step
    gamma_prev: np.ndarray           # (K, 6) N, command before the step
    u: np.ndarray                    # (K, 6) N/s
    u_lo: np.ndarray                 # (K, 6) N/s exact rate bound at gamma_prev
    u_hi: np.ndarray                 # (K, 6)
    thrust_applied: np.ndarray       # (K, 6) N actually produced by the rotors
    kappa: np.ndarray                # (K,)
    t_solve_ms: np.ndarray           # (K,)
    t_lin_ms: np.ndarray             # (K,)
    t_qp_ms: np.ndarray              # (K,)
    qp_iterations: np.ndarray        # (K,)
    status: list = field(default_factory=list)
    phase: list = field(default_factory=list)
    body_collision: np.ndarray | None = None   # (K,) bool
    estimate_valid: np.ndarray | None = None   # (K,) bool
    wall_time_s: float = 0.0
    counters: dict = field(default_factory=dict)
    u_solver: np.ndarray | None = None         # (K, 6) N/s, u_0 before the controller's output guard (NaN: not reported)
    f_disturbance: np.ndarray | None = None    # (K, 3) N F_W, external force on the body (ground truth; None: none)
    f_contact_pred: np.ndarray | None = None   # (K, 3) N F_S, the model's contact force at stage 1 (issue 13 options; None: off)
    d_estimate: np.ndarray | None = None       # (K, 6) the disturbance observer's [force N F_W, torque N m F_B] (None: off)

    @staticmethod
    def allocate(K: int) -> "ClosedLoopLog":
        z3 = lambda: np.full((K, 3), np.nan)  # noqa: E731
        z6 = lambda: np.full((K, 6), np.nan)  # noqa: E731
        return ClosedLoopLog(
            t=np.full(K, np.nan), p_world_ee=z3(), v_world_ee=z3(), eta=z3(), omega_body=z3(), p_ref=z3(),
            p_des=z3(), v_ref=z3(), eta_ref=z3(), f_ref=z3(), f_contact_truth=z3(), f_contact_meas=z3(),
            gamma_cmd=z6(), gamma_prev=z6(), u=z6(), u_lo=z6(), u_hi=z6(), thrust_applied=z6(),
            kappa=np.zeros(K, dtype=int), t_solve_ms=np.full(K, np.nan), t_lin_ms=np.full(K, np.nan),
            t_qp_ms=np.full(K, np.nan), qp_iterations=np.zeros(K, dtype=int),
            body_collision=np.zeros(K, dtype=bool), estimate_valid=np.ones(K, dtype=bool), u_solver=z6(),
        )

    def trim(self, K: int) -> "ClosedLoopLog":
        out = {}
        for name, value in self.__dict__.items():
            if isinstance(value, np.ndarray):
                out[name] = value[:K]
            elif isinstance(value, list):
                out[name] = value[:K]
            else:
                out[name] = value
        return ClosedLoopLog(**out)


#: The float columns of one control step's row (:class:`StepRows`): ClosedLoopLog field, width (the
#: truth's attitude as its quaternion: :meth:`StepRows.into` converts it to the log's ``eta``).
ROW_FIELDS = (("t", 1), ("p_world_ee", 3), ("v_world_ee", 3), ("q_world_body", 4), ("omega_body", 3), ("p_ref", 3),
              ("p_des", 3), ("v_ref", 3), ("eta_ref", 3), ("f_ref", 3), ("f_contact_truth", 3),
              ("f_contact_meas", 3), ("gamma_prev", 6), ("gamma_cmd", 6), ("u", 6), ("u_solver", 6),
              ("thrust_applied", 6), ("t_solve_ms", 1), ("t_lin_ms", 1), ("t_qp_ms", 1))
_NAN6 = np.full(6, np.nan)


class StepRows:
    """The float values of every control step as one row of a (K, W) array (:data:`ROW_FIELDS`):
    a step's vectors in one ``np.concatenate`` into its row instead of a row write per field;
    :meth:`into` copies the columns into the :class:`ClosedLoopLog` fields (the same values)."""

    def __init__(self, K: int) -> None:
        self.width = sum(w for _, w in ROW_FIELDS)
        self.rows = np.full((K, self.width), np.nan)
        self._vectors = slice(1, self.width - 3)  # p_world_ee .. thrust_applied

    def write(self, k: int, t: float, vectors: tuple, t_solve_ms: float, t_lin_ms: float, t_qp_ms: float) -> None:
        """Row ``k``: ``t``, the vectors of ROW_FIELDS[1:-3] in order, the three times."""
        row = self.rows[k]
        np.concatenate(vectors, out=row[self._vectors])
        row[0] = t
        row[-3] = t_solve_ms
        row[-2] = t_lin_ms
        row[-1] = t_qp_ms

    def into(self, log: "ClosedLoopLog", K: int) -> None:
        """The first ``K`` rows into the log's fields (``eta``: ``quat_to_euler`` of each row's
        quaternion, the values the step would have logged)."""
        col = 0
        for name, width in ROW_FIELDS:
            block = self.rows[:K, col:col + width]
            if name == "q_world_body":
                for k, q in enumerate(block.tolist()):
                    log.eta[k] = quat_to_euler(q)
            else:
                getattr(log, name)[:K] = block[:, 0] if width == 1 else block
            col += width


class _PeriodEnd:
    """What the loop reads of a period's last physics step (its time and ground truth)."""

    __slots__ = ("t", "truth")

    def __init__(self, t: float, truth) -> None:
        self.t, self.truth = t, truth


def _rows(steps: list):
    """The row index of ``steps`` (increasing step indices): a slice when they are consecutive."""
    return slice(steps[0], steps[-1] + 1) if steps[-1] - steps[0] == len(steps) - 1 else steps


class ClosedLoop:
    """Controller, supervisor, rotorcraft and simulator (+ estimator and F/T filter for
    ``feedback = "estimated"``) in one process.

    Parameters
    ----------
    controller
        ``step(inp, ref) -> StepResult``, ``counters``, ``reset``: an NMPC controller (or the
        cascaded controller around one).
    safety : SafetyParams, optional
        The supervisor's thresholds (default: the packaged ones, at this T_s).
    rotorcraft : Rotorcraft, optional
        The rotorcraft rule (default: the packaged parameters).
    faults : iterable of FaultSpec or str
        Faults injected at their stage (the graph's node-level faults; ``node_kill`` is graph only).
    observers : iterable of callables
        ``observer(loop, t, inp)`` is called every control step after the feedback is read.
    """

    def __init__(self, robot: RobotParams, world: WorldParams, sensors: SensorParams, controller,
                 trajectory: WaypointTrajectory, *, T_s: float, N: int, T_st: float, feedback: str = "truth",
                 seed: int = 0, simulator=None, estimator=None, ft_filter=None, safety: SafetyParams | None = None,
                 rotorcraft: Rotorcraft | None = None, faults=(), observers=()) -> None:
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
        from aphi_sim.core.simulator import Simulator

        self.robot = robot
        self.trajectory = trajectory
        self.feedback = feedback
        self.T_s, self.N, self.T_st = T_s, N, T_st
        self.sim = simulator if simulator is not None else Simulator(robot, world, sensors, seed=seed)
        steps = T_s / self.sim.dt
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"T_s = {T_s} must be a multiple of the physics step {self.sim.dt}")
        self.sim_steps_per_control = int(round(steps))
        self.o_be = robot.o_body_ee_array
        self.estimator = estimator
        self.ft_filter = ft_filter
        if feedback == "estimated" and (estimator is None or ft_filter is None):
            raise ValueError("feedback = 'estimated' needs an estimator and an F/T filter")
        faults = parse_faults(faults)
        graph_only = [str(f) for f in faults if f.name in GRAPH_ONLY_FAULTS]
        if graph_only:
            raise ConfigError("ClosedLoop", "faults", graph_only, "in-process faults (these need the node graph)")
        self.sensor_faults = SensorFaults(faults)
        self.command_stall = CommandStall(faults)
        self.faulty = FaultyController(controller, faults, target=innermost(controller))
        self.supervisor = SafetySupervisor(self.faulty, safety if safety is not None else dataclasses.replace(
            load_safety_params(), control_period_s=T_s,
            surface_normal_world=tuple(float(x) for x in world.wall.normal_world)))
        self._R_S = None if world.wall.is_identity else world.wall.R_world_surface
        """R_world_surface of the F/T filter's output frame (None: R_S = I, no rotation)."""
        self.controller = self.supervisor
        self.rotorcraft = rotorcraft if rotorcraft is not None else Rotorcraft(
            robot, load_rotorcraft_params(control_period_s=T_s, physics_step_s=self.sim.dt,
                                          imu_rate_hz=sensors.imu.rate_hz))
        if self.rotorcraft.rotor_loss is None:
            self.rotorcraft.rotor_loss = rotor_loss_from(faults, n_rotors=robot.rotors.count)
        self.observers = list(observers)
        self.nonfinite_commands = 0
        """Commands with a non-finite element that reached the command stream (the supervisor blocks them)."""
        self._ref = ReferenceHorizon.hold(np.zeros(3), 0.0, N, T_st)
        self._nmpc = self.supervisor.inner
        """The innermost controller (owner of gamma_cmd), found once: the wrappers do not change."""
        self._kernel = eskf_kernel.enabled_kernel() if feedback == "estimated" else None
        """The estimated feedback's C kernel (None: off or not loaded; the numpy code)."""
        fused = getattr(estimator, "feedback_input", None)
        self._feedback_input = fused if self._kernel is not None and is_plain_vector(self.o_be, 3) else None
        """The estimator's feedback converted in its kernel (Eskf.feedback_input; None: not there or off)."""

    # ------------------------------------------------------------------ feedback

    def _input_truth(self, out) -> ControllerInput:
        tr = out.truth
        return ControllerInput(t=out.t, p_world_ee=tr.p_world_ee.copy(), v_world_ee=tr.v_world_ee.copy(),
                               eta=quat_to_euler(tr.q_world_body), omega_body=tr.omega_body.copy(),
                               f_contact_surface=tr.f_contact_surface.copy())

    def _feed_sensors(self, out) -> None:
        """One physics step's samples to the rotorcraft's IMU rate watchdog and (estimated
        feedback) the estimator and the F/T filter."""
        if out.imu is not None:
            self.rotorcraft.note_imu(out.imu.t)
        if self.feedback != "estimated":
            return
        est = self.estimator
        if out.imu is not None:
            est.predict(out.imu.t, out.imu.specific_force_body, out.imu.angular_rate_body)
        if out.mocap is not None:
            est.update_mocap(out.mocap.t_capture, out.mocap.p_world_body, out.mocap.q_world_body)
        if out.ft is not None:  # the attitude of the latest estimate the controller used (<= T_s old)
            self.ft_filter.update(out.ft.t, out.ft.force_ee, out.ft.torque_ee, self._R_est, self._R_S)
            self._ft_fed = True

    def _input_estimated(self, out) -> ControllerInput:
        f = self.ft_filter.force_surface() if self._ft_fed else None  # the newest sample's (FtFilter.update)
        if f is None:
            f = np.zeros(3)
        fused = self._feedback_input(self.o_be) if self._feedback_input is not None else None
        if fused is not None:  # Eskf.feedback and controller_input_with_attitude in one kernel call
            t, x, valid = fused
            self._R_est = x[0:9].reshape(3, 3)
            return ControllerInput(t=t, p_world_ee=x[9:12], v_world_ee=x[12:15], eta=x[15:18], omega_body=x[22:25],
                                   f_contact_surface=f, valid=bool(valid), q_world_body=x[18:22])
        t, p, v, q, omega, valid = self.estimator.feedback()  # Eskf.state()'s values (new arrays)
        inp, self._R_est = controller_input_with_attitude(t, p, v, q, omega, f, self.o_be, valid=bool(valid),
                                                           kernel=self._kernel)
        return inp

    # ------------------------------------------------------------------ run

    def _start(self):
        out = self.sim.last_output
        self._ft_fed = False
        if self.feedback == "estimated":
            tr = out.truth
            self.estimator.initialize(out.t, tr.p_world_body, tr.q_world_body, tr.v_world_body)
            self._R_est = quat_to_matrix(tr.q_world_body)
        return out

    def _command(self, t: float, res):
        """The command the rotorcraft receives for period ``t``: None while a command stall holds it."""
        w = np.asarray(res.rotor_speed_cmd_hz, dtype=float)
        if self.command_stall.blocks(t):
            return None
        if not all_finite(w):
            self.nonfinite_commands += 1
        self.rotorcraft.note_command(t)
        return w

    def _actuate(self, t: float, cmd) -> tuple[object, bool]:
        """The rotorcraft's period and the physics steps with its speeds; (last output, body collided)."""
        speeds = self.rotorcraft.period(t, cmd)
        self.rotorcraft.events.clear()
        if self.rotorcraft.failure is not None and self.supervisor.failed_rotor is None:
            rotor, t_detect = self.rotorcraft.failure
            self.supervisor.notify_rotor_failure(t_detect, rotor)
        sim = self.sim
        collisions = sim.body_collision_steps
        out = None
        if not self.sensor_faults.faults:  # the period's samples in blocks (the same order of updates)
            samples = sim.step_period_block(speeds)
            self._feed_block(samples)
            return _PeriodEnd(samples.t[-1], samples.truth), sim.body_collision_steps > collisions
        for out in sim.step_period(speeds):  # the ground truth of the period's last step (log, feedback)
            out = self.sensor_faults.apply(out)
            self._feed_sensors(out)
        return out, sim.body_collision_steps > collisions

    def _feed_block(self, samples) -> None:
        """:meth:`_feed_sensors` of every step of a period (``PeriodSamples``): the IMU samples up
        to each motion-capture delivery, the delivery, the rest; the F/T samples (the attitude
        they are rotated with is the same for the whole period) in one block."""
        t, y = samples.t, samples.readings
        imu = samples.imu_steps
        self.rotorcraft.note_imu_block(t if len(imu) == len(t) else [t[j] for j in imu])
        if self.feedback != "estimated":
            return
        if len(imu) == len(t) and len(samples.ft_steps) == len(t):  # every step samples both: rows are steps
            self._feed_every_step(samples)
        else:
            self._feed_indexed(samples)

    def _feed_indexed(self, samples) -> None:
        """:meth:`_feed_block` of any period: the IMU and F/T rows by their step lists."""
        t, y, imu = samples.t, samples.readings, samples.imu_steps
        est, ts, start = self.estimator, np.array(t), 0
        for j, m in samples.mocap:
            stop = start
            while stop < len(imu) and imu[stop] <= j:
                stop += 1
            if stop > start:
                self._predict(ts, y, imu[start:stop])
            est.update_mocap(m.t_capture, m.p_world_body, m.q_world_body)
            start = stop
        if start < len(imu):
            self._predict(ts, y, imu[start:])
        ft = samples.ft_steps
        if ft:
            rows = _rows(ft)
            self.ft_filter.update_block(ts[rows], y[rows, 6:9], y[rows, 9:12], self._R_est, self._R_S)
            self._ft_fed = True

    def _feed_every_step(self, samples) -> None:
        """:meth:`_feed_block` of a period whose every step has an IMU and an F/T sample (the rows
        of the readings are the steps): the same blocks, sliced without an index list."""
        t, y, est = samples.t, samples.readings, self.estimator
        start = 0
        for j, m in samples.mocap:  # the IMU samples up to the delivery's step, the delivery
            if j >= start:
                est.predict_block(t[start:j + 1], y[start:j + 1, 0:3], y[start:j + 1, 3:6])
            est.update_mocap(m.t_capture, m.p_world_body, m.q_world_body)
            start = max(start, j + 1)
        if start < len(t):
            est.predict_block(t[start:], y[start:, 0:3], y[start:, 3:6])
        self.ft_filter.update_block(t, y[:, 6:9], y[:, 9:12], self._R_est, self._R_S)
        self._ft_fed = True

    def _predict(self, ts: np.ndarray, y: np.ndarray, steps: list) -> None:
        rows = _rows(steps)
        self.estimator.predict_block(ts[rows], y[rows, 0:3], y[rows, 3:6])

    def run(self, duration_s: float, progress: Callable[[float, float], None] | None = None) -> ClosedLoopLog:
        """Simulate ``duration_s`` seconds; returns the per-control-step log."""
        K = int(round(duration_s / self.T_s))
        log = ClosedLoopLog.allocate(K)
        self._rows = StepRows(K)
        out = self._start()
        wall0 = time.perf_counter()
        for k in range(K):
            t = out.t
            inp = self._input_truth(out) if self.feedback == "truth" else self._input_estimated(out)
            for observer in self.observers:
                observer(self, t, inp)
            ref = self.trajectory.horizon(t, self.N, self.T_st, self._ref)
            gamma_prev = self._nmpc.gamma_cmd  # the step assigns a new array (logged by value, as a copy would be)
            res = self.controller.step(inp, ref, now=t)
            self._log_step(log, k, out, inp, ref, gamma_prev, res)
            out, log.body_collision[k] = self._actuate(t, self._command(t, res))
            if progress is not None and k % 250 == 0:
                progress(out.t, time.perf_counter() - wall0)
        self._rows.into(log, K)
        log.phase = [self.trajectory.phase(t) for t in log.t[:K].tolist()]
        log.wall_time_s = time.perf_counter() - wall0  # with the log's conversions
        log.u_lo[:K], log.u_hi[:K] = thrust_rate_bounds(self.robot, log.gamma_prev[:K])  # elementwise: the per-row values
        log.counters = dict(self.controller.counters.as_dict())
        return log

    def _log_step(self, log: ClosedLoopLog, k: int, out, inp: ControllerInput, ref: ReferenceHorizon,
                  gamma_prev: np.ndarray, res) -> None:
        used_ref = self._used_ref() or ref
        tr = out.truth
        u_solver = getattr(res, "u_solver", None)
        self._rows.write(k, out.t, (
            tr.p_world_ee, tr.v_world_ee, tr.q_world_body, tr.omega_body, used_ref.p_world_ee[0],
            ref.p_world_ee[0], used_ref.v_world_ee[0], ref.eta[0], ref.f_contact_surface[0], tr.f_contact_surface,
            inp.f_contact_surface, gamma_prev, res.gamma_cmd_n, res.u, _NAN6 if u_solver is None else u_solver,
            tr.thrust_n), res.t_solve_ms, res.t_lin_ms, res.t_qp_ms)
        if tr.f_disturbance_world is not None:  # ground truth only: no controller sees it
            if log.f_disturbance is None:
                log.f_disturbance = np.zeros((len(log.t), 3))
            log.f_disturbance[k] = tr.f_disturbance_world
        pred = getattr(res, "f_contact_pred_surface", None)
        if pred is not None:  # friction prediction / interaction constraints on
            if log.f_contact_pred is None:
                log.f_contact_pred = np.full((len(log.t), 3), np.nan)
            log.f_contact_pred[k] = pred
        d_est = getattr(res, "disturbance_estimate", None)
        if d_est is not None:  # the observer's estimate this step used (nmpc.disturbance_observer)
            if log.d_estimate is None:
                log.d_estimate = np.full((len(log.t), 6), np.nan)
            log.d_estimate[k] = d_est
        log.kappa[k] = res.kappa
        log.qp_iterations[k] = res.qp_iterations
        log.status.append(res.status)
        log.estimate_valid[k] = inp.valid

    def _used_ref(self) -> ReferenceHorizon | None:
        """``self.supervisor._ref`` (the reference the controller used: the wrapped controller's
        modified one, else the supervisor's retract horizon, else None) without the lookup through
        the fault injector's ``__getattr__``."""
        inner_ref = getattr(self.faulty.controller, "_ref", None)
        return inner_ref if inner_ref is not None else self.supervisor._used_ref

    def controller_gamma(self) -> np.ndarray:
        return self._nmpc.gamma_cmd.copy()
