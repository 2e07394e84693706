"""Live goals through the running graph (lockstep): a goal pose sent while it flies moves the tip
there, and a force reference sent in contact is tracked by the hybrid controller.

The scenario only hovers 0.1 m in front of the low wall; the test is the script: at 0.5 s a goal
0.2 m up (world frame), at 4 s a goal 5 cm behind the wall face (surface frame: y_S = +0.05 m)
with f_r,y = -4 N, at 7.5 s f_r,y = -6 N.  Judged on the simulator's lossless ground truth."""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from aphi.tools import ros_env
from conftest import short_push_yaml
from aphi_msgs_doc.contract import TOPICS

WAIT_S = 900.0  # bound on the run on a loaded machine (not a timing assert)
DURATION_S = 11.0
TOL_POSITION_M = 0.02
TOL_FORCE_N = 0.4
INPUT_TIMEOUT_S = 60.0  # wall s (nmpc_node.input_timeout's upper bound)
_CLAIMS: list = []


def _goals(node):
    """(sim time s, publisher, message) of the script, in order."""
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pose_pub = node.create_publisher(PoseStamped, TOPICS.goal_pose, qos)
    force_pub = node.create_publisher(WrenchStamped, TOPICS.force_reference, qos)

    def pose(t, frame, y, z):
        m = PoseStamped()
        m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = frame, int(t), int(t % 1 * 1e9)
        m.pose.position.y, m.pose.position.z, m.pose.orientation.w = y, z, 1.0
        return m

    def force(t, fy):
        m = WrenchStamped()
        m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = "surface", int(t), int(t % 1 * 1e9)
        m.wrench.force.y = fy
        return m

    return [(0.5, pose_pub, pose(0.5, "world", 2.4, 1.7)),
            (4.0, pose_pub, pose(4.0, "surface", 0.05, 0.2)),  # the surface point is at z_W = 1.5 m
            (4.0, force_pub, force(4.0, -4.0)),
            (7.5, force_pub, force(7.5, -6.0))]


def _drive(domain: int, proc: subprocess.Popen) -> list[float]:
    """Follow the graph's clock and send the script's goals; return the sim times they were sent."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("live_goal_script", context=ctx)
    now = {"t": -1.0}
    node.create_subscription(Clock, TOPICS.clock, lambda m: now.update(t=m.clock.sec + 1e-9 * m.clock.nanosec),
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    script, sent = _goals(node), []
    end = time.monotonic() + WAIT_S
    try:
        while proc.poll() is None and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
            if script and now["t"] >= script[0][0] and script[0][1].get_subscription_count() > 0:
                _, pub, msg = script.pop(0)
                pub.publish(msg)
                sent.append(now["t"])
    finally:
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    return sent


def test_live_goals_move_the_tip_and_set_the_force(tmp_path, robot):
    from aphi_base.rotation import quat_to_matrix

    scenario = tmp_path / "hybrid_live_goals.yaml"
    scenario.write_text(short_push_yaml("hybrid_live_goals",
                                        description="hover 0.1 m in front of the low wall; the goals come live",
                                        duration=DURATION_S, touch_times=(0.0,), push_from_s=5.0, force_y_n=0.0))
    claim = ros_env.claim_domain_id()
    _CLAIMS.append(claim)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "aphi.cli", "launch", str(scenario), "--out", str(out),
                             "--domain-id", str(claim.domain_id), "--no-record",
                             # a loaded machine: the supervisor's stale-input retract (a wall-clock
                             # 1.5 s input timeout) is not what this test is about
                             "-p", f"nmpc_node.input_timeout:={INPUT_TIMEOUT_S}"],
                            env=ros_env.ros_env(claim.domain_id), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    sent = _drive(claim.domain_id, proc)
    err = proc.communicate(timeout=WAIT_S)[1]
    assert proc.returncode == 0, err[-3000:]
    assert len(sent) == 4 and sent[0] < 1.0 and sent[1] < 4.5 and sent[3] < 8.0, sent  # sent on time

    truth = np.load(out / "truth.npz")
    t = truth["t_ns"] * 1e-9
    p_tip = np.array([p + quat_to_matrix(q) @ robot.o_body_ee_array
                      for p, q in zip(truth["p_world_body"], truth["q_world_body"])])
    at = int(np.searchsorted(t, 3.9))  # the first goal's path ended by 2.5 s + latency
    np.testing.assert_allclose(p_tip[at], (0.0, 2.4, 1.7), atol=TOL_POSITION_M)
    f_y = truth["f_contact_surface"][:, 1]
    assert np.all(np.abs(f_y[t < 4.0]) < 1e-9)  # no contact before the second goal
    window = (t >= DURATION_S - 1.5) & (t <= DURATION_S)
    assert abs(float(np.mean(f_y[window])) - (-6.0)) < TOL_FORCE_N, float(np.mean(f_y[window]))
    before = (t >= 6.5) & (t < 7.5)  # the -4 N reference, in contact
    assert abs(float(np.mean(f_y[before])) - (-4.0)) < TOL_FORCE_N, float(np.mean(f_y[before]))
    assert abs(p_tip[-1][2] - 1.7) < TOL_POSITION_M  # pushing at the goal's height
