"""Agreement of the node graph with the in-process loop (issue 4, point 6), and the MCAP -> log step.

The agreement test runs one SHORT hybrid push twice with the same seed and estimated feedback
(pom + ft_bridge cores in-process, the pom and ft_bridge nodes in the graph): in-process
(``build_closed_loop``) and through the multi-process graph in lockstep (``run_graph_mode``:
launcher, recorder, run.mcap -> ``graph_log.read_mcap`` -> metrics).  The scenario is a temporary
file: hover 0.1 m in front of the low wall (``world.start_position`` in the same file, which the
graph's simulator takes as a --params-file and the in-process loop through ``scenario_world``),
a quintic to 5 cm behind the wall face in 5 s (the tip touches at about 2.96 s at 0.054 m/s),
f_r,y = -4 N, 8 s simulated.

Why the traces can differ at all (lockstep is deterministic, the same cores run in both):
- the graph's simulator publishes the motion capture of a 4 ms batch at the end of the batch,
  and pom applies it after the IMU sample that closes the batch (in-process: as it arrives);
- ft_bridge rotates each raw F/T sample with the attitude of the odometry of t_{k-1}
  (in-process: of the latest estimate the controller used, the same instant except at startup);
- stamps are integer nanoseconds in the graph (float seconds in-process);
- the ESC runs in the rotorcraft node on the commanded speeds (in-process inside the simulator);
- a lockstep timeout (e.g. a first command later than the rotorcraft's 20 s first-command
  timeout on a loaded machine) holds a command for one period.
Each is at most one control period (4 ms) of delay or a sub-millinewton / sub-mm change of the
estimate, so the tolerances are:
- time of first contact: within 2 control periods (8 ms; a 4 ms shift of the approach moves
  contact by one sample, two leaves room for a held first command);
- steady push force (mean normal force over the last 2 s): within 0.05 N (1.25 % of the 4 N
  reference, 2x the 0.1 N steady-state target of issue 5, far above the measured difference);
- RMS of the normal-force difference from 0.5 s after first contact to the end: within 0.05 N
  (the impact transient before that is one or two 4 ms samples of about 28 N whose height
  depends on where inside a physics step the tip meets the wall; it is bounded separately and
  loosely: peak within 3 N);
- the tip position: within 1 mm over the whole run.
Measured on this machine (2 cores, loaded; two graph runs, one of which had its first command
held 20 s): first contact 2.956 s in both (difference 0), steady push force 4.0021 N graph vs
4.0000 N in-process (0.0021 N), RMS after contact 0.0020 N (max 0.0021 N), impact peak 28.55 N
vs 28.34 N, tip position within 0.09 mm.  The graph run is about 45 s of wall time at 0.2-0.3x
real time plus startup; the in-process one about 6 s.
"""
from __future__ import annotations

import importlib.util
import textwrap

import numpy as np
import pytest

from conftest import NODE_MODULES, short_push_yaml

T_S = 0.004
TOL_FIRST_CONTACT_S = 2 * T_S
TOL_STEADY_FORCE_N = 0.05
TOL_RMS_N = 0.05
TOL_IMPACT_PEAK_N = 3.0
TOL_POSITION_M = 1e-3
AFTER_CONTACT_S = 0.5
STEADY_WINDOW_S = 2.0

SCENARIO_DESCRIPTION = "short hybrid -4 N push from 0.1 m in front of the low wall (graph agreement)"


def _scenario(tmp_path, name="hybrid_push_agree"):
    from aphi.scenario import load_scenario

    path = tmp_path / f"{name}.yaml"
    path.write_text(short_push_yaml(name, description=SCENARIO_DESCRIPTION, duration=8.0, touch_times=(0.0, 5.0),
                                    push_from_s=2.0))
    return load_scenario(str(path))


def _normal(f):
    return -np.asarray(f, dtype=float)[:, 1]


def _first_contact(t, fn):
    idx = np.flatnonzero(fn > 0.05)
    return float(t[idx[0]]) if idx.size else None


# --------------------------------------------------------------------------- fast, no graph

def test_scenario_world_overrides_reach_the_inprocess_world(tmp_path):
    from aphi.experiments.loop import scenario_world

    w = scenario_world(_scenario(tmp_path))
    assert tuple(w.start_position_m) == (0.0, 2.4, 1.5)
    assert w.wall.name == "low"


def test_first_point_cdr_matches_rclpy(robot):
    """graph_log reads point 0 of a horizon's bytes exactly as rclpy + conversions do."""
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from aphi_ros import conversions as cv
    from aphi_base.trajectory import Waypoint, WaypointTrajectory
    from aphi.experiments.graph_log import _first_point, _Horizons, _Lazy

    traj = WaypointTrajectory([Waypoint(0.0, (0.0, 0.0, 1.5), 0.0), Waypoint(3.0, (0.3, 2.0, 1.2), 0.4)],
                              [(0.0, (0.0, -4.0, 0.0))], [(0.0, "push")])
    for t in (0.0, 0.7, 1.9):
        msg = cv.horizon_to_msg(cv.sec_to_ns(t), traj.horizon(t, 10, 0.1, None))
        got = _Horizons()(_Lazy(MultiDOFJointTrajectory, serialize_message(msg)))
        for a, b in zip(got, _first_point(msg), strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(cv.ConversionError, match="malformed"):  # truncated
        _Horizons()(_Lazy(MultiDOFJointTrajectory, b"\x00\x01\x00\x00"))


def test_step_records_round_trip_through_the_topic_layout():
    """/aphi/nmpc/steps: a StepResult -> row -> Float64MultiArray -> rows -> the same values back."""
    from types import SimpleNamespace

    from aphi_control.core import controllers, safety
    from aphi_ros import conversions as cv, step_records as sr

    res = SimpleNamespace(t_solve_ms=1.23456, t_lin_ms=0.1, t_qp_ms=0.5, qp_status=0, qp_iterations=3, kappa=1,
                          cost=2.5, status="qp_failed", fallback="hold", u_solver=np.arange(6.0))
    held = SimpleNamespace(**{**res.__dict__, "status": "hold_stale_estimate", "qp_status": -1,
                              "cost": float("nan"), "fallback": None, "u_solver": None})
    msg = cv.rows_to_msg(np.array([sr.step_row(4_000_000, res, "nominal"), sr.step_row(8_000_000, held, "hold")]),
                         sr.FIELDS)
    assert [d.label for d in msg.layout.dim] == ["step", ",".join(sr.FIELDS)]
    cols = sr.decode(cv.rows_from_msg(msg, sr.FIELDS))
    assert list(cols["t_s"]) == [0.004, 0.008] and list(cols["t_solve_ms"]) == [1.23456, 1.23456]
    assert cols["status"] == ["qp_failed", "hold_stale_estimate"] and cols["fallback"] == ["hold", "none"]
    assert cols["mode"] == ["nominal", "hold"] and list(cols["kappa"]) == [1, 1]
    np.testing.assert_array_equal(cols["u_solver"][0], np.arange(6.0))
    assert np.isnan(cols["u_solver"][1]).all() and np.isnan(cols["cost"][1])
    # every status the controller and the supervisor can give has a code, every mode too
    statuses = {v for m in (controllers, safety) for k, v in vars(m).items() if k.startswith("STATUS_")}
    assert statuses == set(sr.CODES["status"]) and set(safety.MODES) == set(sr.CODES["mode"])
    with pytest.raises(ValueError, match="codes"):
        sr.step_row(0, SimpleNamespace(**{**res.__dict__, "status": "brand_new"}), "nominal")
    with pytest.raises(ValueError, match="layout"):
        cv.rows_from_msg(msg, sr.FIELDS[:-1])


# --------------------------------------------------------------------------- the graph

def test_graph_agrees_with_inprocess(tmp_path):
    missing = [m for m in NODE_MODULES.values() if importlib.util.find_spec(m) is None]
    assert not missing, f"the graph nodes are not installed: {missing}"
    from aphi_base.params import load_robot
    from aphi.experiments.graph_log import UNREPORTED, read_mcap
    from aphi.experiments.loop import build_closed_loop
    from aphi.experiments.run import GraphRunError, run_graph_mode

    sc = _scenario(tmp_path)
    seed = 0
    loop, robot, nmpc = build_closed_loop(sc, seed, truth=False)
    ip = loop.run(sc.duration_s)

    try:
        summary, metrics = run_graph_mode(sc, tmp_path / "graph", seed, progress=False, figures=False,
                                          stall_timeout=120.0)
    except GraphRunError as exc:
        logs = "\n".join(p.read_text()[-1500:] for p in sorted((tmp_path / "graph" / "log").glob("*.log")))
        pytest.fail(f"{exc}\n{logs}")
    rec = read_mcap(summary["mcap"], load_robot(), nmpc.T_s, duration_s=sc.duration_s, controller=sc.controller,
                    scenario=sc)
    g = rec.log
    context = textwrap.dedent(f"""
        graph: {summary['message']}, rtf {summary['real_time_factor']}, {metrics['graph']['lockstep_timeouts']} lockstep
        timeouts, {metrics['graph']['held_commands']} held commands, missing {rec.missing}""")

    # the log is complete: every control step, ground truth and commands throughout
    assert len(g.t) == len(ip.t) == int(round(sc.duration_s / T_S))
    # ground truth from the simulator's own log (lossless): every period, none missing
    assert rec.truth_from_log and summary["truth_log"], context
    assert rec.missing["truth"] == 0 and rec.missing["contact_truth"] == 0, context
    assert rec.missing["desired"] <= 50 and rec.missing["contact_meas"] <= 50, context  # recorder start (graph_log)
    assert rec.missing["command"] <= 1, context
    # solver records are missing only after the nmpc node's last diagnostics (< 25 steps) and where
    # the node did not step (no command recorded: e.g. t = 0 when ft_bridge's force(0) never came)
    reported = [k for k, s in enumerate(g.status) if s != UNREPORTED]
    assert reported and len(g.t) - 1 - reported[-1] <= 1, context  # the last records: nmpc on_exit
    assert all(np.isnan(g.gamma_cmd[k, 0]) for k in range(reported[-1]) if g.status[k] == UNREPORTED), context
    assert all(s == "ok" for s in g.status if s != UNREPORTED), context
    assert metrics["mode"] == "graph" and metrics["solver_failures"] == 0

    t = ip.t
    fn_ip, fn_g = _normal(ip.f_contact_truth), _normal(g.f_contact_truth)
    t1_ip, t1_g = _first_contact(t, fn_ip), _first_contact(t, fn_g)
    assert t1_ip is not None and t1_g is not None, context
    d_first = abs(t1_g - t1_ip)
    steady = t >= t[-1] - STEADY_WINDOW_S + 1e-9
    d_steady = abs(fn_g[steady].mean() - fn_ip[steady].mean())
    after = t >= max(t1_ip, t1_g) + AFTER_CONTACT_S
    rms = float(np.sqrt(np.mean((fn_g[after] - fn_ip[after]) ** 2)))
    d_peak = abs(fn_g.max() - fn_ip.max())
    d_pos = float(np.nanmax(np.abs(g.p_world_ee - ip.p_world_ee)))
    report = (f"first contact {t1_g:.3f} s graph / {t1_ip:.3f} s in-process (diff {d_first:.3f} s); steady force "
              f"{fn_g[steady].mean():.4f} / {fn_ip[steady].mean():.4f} N (diff {d_steady:.4f} N); RMS after contact "
              f"{rms:.4f} N; impact peak {fn_g.max():.2f} / {fn_ip.max():.2f} N; tip position max diff "
              f"{d_pos * 1e3:.3f} mm" + context)
    print(report)
    assert d_first <= TOL_FIRST_CONTACT_S + 1e-9, report
    assert d_steady <= TOL_STEADY_FORCE_N, report
    assert rms <= TOL_RMS_N, report
    assert d_peak <= TOL_IMPACT_PEAK_N, report
    assert d_pos <= TOL_POSITION_M, report
    # both hold the reference (issue 4: within 0.3 N; here much closer)
    assert abs(fn_g[steady].mean() - 4.0) <= 0.1, report
