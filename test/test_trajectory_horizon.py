"""WaypointTrajectory.horizon: the points of sample() and force(), bit for bit (issue 16: the
horizon is computed in Python floats, written once, instead of N+1 calls of sample())."""
from __future__ import annotations

import numpy as np

from aphi.scenario import list_scenarios, load_scenario, scenario_world
from aphi_base.trajectory import Waypoint, WaypointTrajectory


def _check(traj: WaypointTrajectory, times, N: int = 10, T_st: float = 0.1) -> None:
    out = None
    for t0 in times:
        out = traj.horizon(float(t0), N, T_st, out)  # reusing the arrays, as the loop does
        for k in range(N + 1):
            t = float(t0) + k * T_st
            p, v, a, yaw = traj.sample(t)
            assert out.p_world_ee[k].tobytes() == p.tobytes(), (t0, k)  # the same bits, signed zeros too
            assert out.v_world_ee[k].tobytes() == v.tobytes(), (t0, k)
            assert out.a_world_ee[k].tobytes() == a.tobytes(), (t0, k)
            assert out.eta[k].tolist() == [0.0, 0.0, yaw], (t0, k)
            assert out.f_contact_surface[k].tobytes() == traj.force(t).tobytes(), (t0, k)
        assert not out.omega_body.any() and not out.omega_dot_body.any()


def test_horizon_is_sample_and_force_at_every_point_of_every_scenario():
    rng = np.random.default_rng(3)
    for name in list_scenarios():
        sc = load_scenario(name)
        traj = sc.in_world(scenario_world(sc).wall).trajectory()  # surface-frame tasks resolved to F_W
        edges = [w.t for w in traj.waypoints] + [t for t, _ in traj.force_steps]
        times = np.concatenate([rng.uniform(-1.0, traj.end_time + 1.0, 40), edges, np.array(edges) - 0.1])
        _check(traj, times)


def test_horizon_with_yaw_integer_times_and_a_single_waypoint():
    traj = WaypointTrajectory([Waypoint(0, (0.0, 2.4, 1.5), 0.0), Waypoint(3, (0.5, 2.5, 1.4), 1.0),
                               Waypoint(7, (0.5, 2.5, 1.4), -0.5)], force_steps=[(2.0, (0.0, -4.0, 0.0))])
    _check(traj, np.linspace(-0.5, 8.0, 173), N=20, T_st=0.05)
    _check(WaypointTrajectory([Waypoint(1.0, (0.0, 2.4, 1.5), 0.3)]), [0.0, 0.95, 1.0, 2.0])


def test_horizon_kernel_is_the_python_loop(monkeypatch):
    """trajectory_kernel.c writes the points of the Python-float loop (_point), bit for bit, and
    does the work (_point is not called while it runs)."""
    from aphi_base import trajectory

    traj = load_scenario("hybrid_slide_low").in_world(scenario_world(load_scenario("hybrid_slide_low")).wall).trajectory()
    times = np.linspace(-0.5, traj.end_time + 0.5, 301)
    monkeypatch.setattr(trajectory, "KERNEL", False)
    ref = [traj.horizon(float(t), 10, 0.1) for t in times]
    calls = []
    monkeypatch.setattr(trajectory, "KERNEL", True)
    monkeypatch.setattr(WaypointTrajectory, "_point", lambda *a: calls.append(a))
    out = None
    for t, r in zip(times, ref):
        out = traj.horizon(float(t), 10, 0.1, out)
        for name in ("p_world_ee", "v_world_ee", "a_world_ee", "eta", "f_contact_surface"):
            assert getattr(out, name).tobytes() == getattr(r, name).tobytes(), (t, name)
    assert not calls
