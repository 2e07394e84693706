"""Simulator: hover, push, slide, F/T tare, seeding, sensor rates, latency, IMU, crash flag."""
import dataclasses
import math

import numpy as np
import pytest

from aphi_base.allocation import allocate
from aphi_base.params import load_robot, load_sensors, load_world
from aphi_base.rotation import quat_to_matrix
from hover_push_check import EePdController
from aphi_sim.core.simulator import Simulator


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def quiet():
    return load_sensors().noiseless()


def _press(sim, ctl, force_n, steps, slide_speed=0.0, slide_after_s=0.8, moment_ff=False):
    """Tip just off the wall, ramp the contact-force reference to -force_n (F_S), optionally slide along +x."""
    y_wall = sim.world.wall.point_m[1]
    out = sim.reset(p_world_ee=[0.0, y_wall - 1e-4, 1.5])
    outs = []
    for _ in range(steps):
        tr = out.truth
        a = min(tr.t / 0.3, 1.0)
        ts = max(tr.t - slide_after_s, 0.0)
        p_ref = [slide_speed * ts, 0.0, 1.5]
        v_ref = [slide_speed if ts > 0.0 else 0.0, 0.0, 0.0]
        w = ctl.wrench_body(tr, p_ref, v_ref, 0.0, [0.0, -force_n * a, 0.0], (1.0, 0.0, 1.0),
                            moment_feedforward=moment_ff)
        out = sim.step(thrust_n=ctl.thrusts(w))
        outs.append(out)
    return outs


def test_open_loop_hover_with_the_inverse_allocation_holds_within_1_cm(robot, quiet):
    sim = Simulator(robot, load_world(), quiet, seed=0)
    gamma = allocate(robot, [0.0, 0.0, robot.hover_thrust_total_n, 0.0, 0.0, 0.0])
    p0 = sim.last_output.truth.p_world_ee
    worst = 0.0
    for _ in range(5000):
        out = sim.step(thrust_n=gamma)
        worst = max(worst, float(np.linalg.norm(out.truth.p_world_ee - p0)))
    assert out.t == pytest.approx(5.0)
    assert worst < 0.01
    assert sim.thrust_violations == 0 and not sim.warnings()


def test_accelerometer_reads_plus_g_along_body_z_in_hover(robot, quiet):
    sim = Simulator(robot, load_world(), quiet, seed=0)
    for _ in range(10):
        out = sim.step(sim.hover_speed_hz)
    assert out.imu.specific_force_body == pytest.approx([0.0, 0.0, robot.gravity_mps2], abs=1e-6)
    assert out.imu.angular_rate_body == pytest.approx(np.zeros(3), abs=1e-9)


def test_static_push_normal_force_and_tared_ft_match_ground_truth(robot, quiet):
    sim = Simulator(robot, load_world(), quiet, seed=0)
    ctl = EePdController(robot)
    outs = _press(sim, ctl, 4.0, 1500)
    hold = outs[1000:]
    fn = np.array([o.truth.f_normal_n for o in hold])
    assert all(o.truth.in_contact and not o.truth.body_collision for o in hold)
    assert abs(fn.mean() - 4.0) < 0.02 * 4.0
    for o in hold[::50]:
        R = quat_to_matrix(o.truth.q_world_body)
        f_true_ee = R.T @ o.truth.f_contact_surface
        assert o.truth.f_contact_surface[1] < 0.0  # the wall pushes the robot back (-y)
        assert np.all(np.abs(o.ft.force_ee - f_true_ee) < 0.1)
        assert o.ft.force_ee[1] == pytest.approx(-4.0, abs=0.1)
    # the tip penetrates by microns, so the tip sits on the wall plane
    assert hold[-1].truth.p_world_ee[1] == pytest.approx(sim.world.wall.point_m[1], abs=1e-4)


@pytest.mark.parametrize("wall,force_n", [("low", 4.0), ("high", 2.0)])
def test_sliding_friction_equals_mu_times_normal_force_without_contact_loss(robot, quiet, wall, force_n):
    world = load_world(wall=wall)
    sim = Simulator(robot, world, quiet, seed=0)
    ctl = EePdController(robot)
    outs = _press(sim, ctl, force_n, 3500, slide_speed=0.1, moment_ff=True)
    assert all(o.truth.in_contact for o in outs[300:])
    slide = [o for o in outs if o.t >= 2.0]
    v = np.array([o.truth.v_world_ee[0] for o in slide])
    assert v.mean() == pytest.approx(0.1, abs=0.01)
    fc = np.array([o.truth.f_contact_surface for o in slide])
    fn = np.array([o.truth.f_normal_n for o in slide])
    mu = world.wall.friction
    assert np.all(fc[:, 0] < 0.0)  # friction opposes the +x slide
    ratio = np.hypot(fc[:, 0], fc[:, 2]) / (mu * fn)
    assert np.all(np.abs(ratio - 1.0) < 0.03)
    assert sim.thrust_violations == 0 and not sim.warnings()


def _run(seed, n=250):
    sensors = load_sensors()
    sim = Simulator(load_robot(), load_world(), sensors, seed=seed)
    cmd = sim.hover_speed_hz + np.array([1.0, -1.0, 0.5, -0.5, 0.2, 0.0])
    rows = []
    for _ in range(n):
        out = sim.step(cmd)
        row = [out.imu.specific_force_body, out.imu.angular_rate_body, out.ft.force_ee, out.ft.torque_ee,
               out.truth.p_world_body, out.rotor_speed_hz]
        if out.mocap is not None:
            row += [out.mocap.p_world_body, out.mocap.q_world_body]
        rows.append(np.concatenate(row))
    return np.concatenate(rows)


def test_same_seed_is_bit_identical_and_another_seed_differs():
    a, b, c = _run(7), _run(7), _run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def _samples(out):
    """Every number of an output but its truth (IMU, F/T, motion capture, rotor speeds)."""
    parts = [[out.t], out.rotor_speed_hz]
    for sample in (out.imu, out.ft, out.mocap):
        parts += [] if sample is None else [np.asarray(v, dtype=float).ravel()
                                             for v in dataclasses.astuple(sample)]
    return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])


def test_step_period_is_step_repeated_with_the_truth_of_the_last_step(robot):
    """The block path (one noise draw, one vector pass) gives the outputs, counters and state of
    single steps: across motion-capture steps, with a non-finite speed held, an over-speed clipped and
    a thrust below gamma_min counted."""
    a, b = (Simulator(robot, load_world(), load_sensors(), seed=5) for _ in range(2))
    w = a.hover_speed_hz + np.array([1.0, -1.0, 0.5, -0.5, 0.2, 0.0])
    for k in range(30):
        rows = np.tile(w + 0.1 * k, (4, 1))
        if k == 7:
            rows[1, 2], rows[2, 0], rows[3, 1] = np.nan, 1e4, 1.0  # held, clipped to w_max, below gamma_min
        singles = [a.step(r, truth=j == 3) for j, r in enumerate(rows)]
        block = b.step_period(rows)
        assert all(np.array_equal(_samples(x), _samples(y)) for x, y in zip(singles, block))
        assert all(o.truth is None for o in singles[:3] + block[:3])
        truths = [np.concatenate([np.ravel(v) for v in dataclasses.astuple(o.truth)[:7]]) for o in (singles[3], block[3])]
        assert np.array_equal(*truths)
    assert (a.rejected_speeds, a.thrust_violations) == (b.rejected_speeds, b.thrust_violations) == (1, 1)
    assert np.array_equal(a.data.qpos, b.data.qpos) and np.array_equal(a.data.qvel, b.data.qvel)


def test_reset_with_a_seed_replays_the_same_noise(robot):
    sim = Simulator(robot, load_world(), load_sensors(), seed=3)
    first = [sim.step(sim.hover_speed_hz).imu.specific_force_body for _ in range(20)]
    sim.reset(seed=3)
    second = [sim.step(sim.hover_speed_hz).imu.specific_force_body for _ in range(20)]
    assert np.array_equal(np.array(first), np.array(second))


def test_sensor_rates_mocap_100_hz_imu_and_ft_1_khz(robot, quiet):
    sim = Simulator(robot, load_world(), quiet, seed=0)
    outs = [sim.step(sim.hover_speed_hz) for _ in range(1000)]
    mocap = [o.mocap for o in outs if o.mocap is not None]
    assert len(mocap) == 100
    assert np.diff([m.t_capture for m in mocap]) == pytest.approx(np.full(99, 0.01))
    assert all(o.imu is not None and o.imu.t == o.t for o in outs)
    assert all(o.ft is not None and o.ft.t == o.t for o in outs)
    assert all(m.t_delivery == m.t_capture for m in mocap)
    # noiseless mocap = ground truth of the capture time
    by_t = {round(o.t, 6): o for o in outs}
    for m in mocap:
        tr = by_t[round(m.t_capture, 6)].truth
        assert np.array_equal(m.p_world_body, tr.p_world_body)


def test_latency_delivers_mocap_late_with_the_capture_time(robot, quiet):
    sensors = dataclasses.replace(quiet, mocap=dataclasses.replace(quiet.mocap, latency_s=0.015))
    sim = Simulator(robot, load_world(), sensors, seed=0)
    sim_reset_output = sim.last_output  # t = 0: captured at reset, delivered at 15 ms
    cmd = sim.hover_speed_hz * 1.01  # climb, so the pose changes over time
    outs = [sim.step(cmd) for _ in range(500)]
    by_t = {round(o.t, 6): o for o in [sim_reset_output] + outs}
    got = [o for o in outs if o.mocap is not None]
    assert len(got) == 49
    for o in got:
        m = o.mocap
        assert o.t == pytest.approx(m.t_capture + 0.015, abs=1e-9)
        assert m.t_delivery == o.t
        assert np.array_equal(m.p_world_body, by_t[round(m.t_capture, 6)].truth.p_world_body)
        assert not np.array_equal(m.p_world_body, o.truth.p_world_body)


def test_noise_is_present_with_the_default_sensors(robot):
    sim = Simulator(robot, load_world(), load_sensors(), seed=0)
    acc = np.array([sim.step(sim.hover_speed_hz).imu.specific_force_body for _ in range(400)])
    assert acc[:, 2].std() == pytest.approx(0.05, rel=0.25)


def test_body_collision_is_flagged_when_the_hub_hits_the_wall(robot, quiet):
    world = load_world()
    sim = Simulator(robot, world, quiet, seed=0)
    # yaw 180 deg: the rod points away from the wall, rotors 5 and 6 face it; start 3 cm off
    gap = 0.03 + 0.12 + robot.rotors.arm_length_m * math.sin(math.radians(60.0))
    y_body = world.wall.point_m[1] - gap
    sim.reset(p_world_ee=[0.0, y_body - robot.end_effector.offset_m[1], 1.5], yaw=math.pi)
    gamma = allocate(robot, [0.0, -3.0, robot.hover_thrust_total_n, 0.0, 0.0, 0.0])  # -y_B = +y_W
    flagged = False
    for _ in range(600):
        out = sim.step(thrust_n=gamma)
        assert not out.truth.in_contact
        flagged |= out.truth.body_collision
    assert flagged and sim.body_collision_steps > 0


def test_step_rejects_ambiguous_input_and_counts_thrust_violations(robot, quiet):
    sim = Simulator(robot, load_world(), quiet, seed=0)
    with pytest.raises(ValueError):
        sim.step()
    with pytest.raises(ValueError):
        sim.step(sim.hover_speed_hz, thrust_n=sim.hover_thrust_n)
    g = sim.hover_thrust_n.copy()
    g[0] = 20.0
    g[1] = np.nan
    out = sim.step(thrust_n=g)
    assert out.truth.thrust_n[0] == robot.rotors.thrust_max_n
    assert out.truth.thrust_n[1] == sim.hover_thrust_n[1]
    assert sim.thrust_violations == 1 and sim.rejected_thrust_commands == 1


def test_every_returned_quantity_belongs_to_the_returned_time(robot, quiet):
    import mujoco

    sim = Simulator(robot, load_world(), quiet, seed=0)
    ctl = EePdController(robot)
    outs = _press(sim, ctl, 4.0, 400)
    out = outs[-1]
    m, d = sim.model, sim.data
    assert d.time == pytest.approx(out.t)
    ref = mujoco.MjData(m)
    ref.qpos[:], ref.qvel[:], ref.ctrl[:] = d.qpos, d.qvel, out.truth.thrust_n
    mujoco.mj_forward(m, ref)  # everything recomputed from the state at out.t
    assert out.truth.p_world_body == pytest.approx(ref.qpos[:3], abs=1e-12)
    assert out.truth.p_world_ee == pytest.approx(ref.site("ee").xpos, abs=1e-12)
    assert out.imu.specific_force_body == pytest.approx(ref.sensor("accelerometer").data, abs=1e-6)
    bias_f, _ = sim.ft_bias
    assert out.ft.force_ee == pytest.approx(bias_f - ref.sensor("ft_force").data, abs=1e-6)


def test_hover_push_check_meets_its_force_reference(tmp_path):
    from hover_push_check import run_hover_push

    metrics = run_hover_push(tmp_path, seed=0, push_duration_s=3.0)
    assert abs(metrics["mean_normal_force_N"] - 4.0) < 0.08
    assert metrics["contact_losses"] == 0
    assert metrics["body_collision_steps"] == 0 and metrics["thrust_violations"] == 0
    assert metrics["max_attitude_deg"] < 2.0
    assert (tmp_path / "hover_push.png").is_file()
