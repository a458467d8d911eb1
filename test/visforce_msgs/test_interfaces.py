"""Every custom visforce_msgs type crosses a process boundary intact; LoadTask is callable."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from visforce_msgs import msg as vmsg
from visforce_msgs.srv import LoadTask
from visforce_runtime.testing import Collector, wait_for

PEER = str(Path(__file__).parent / "peers" / "echo_peer.py")


def _filled(name: str):
    """One message of each type with every field set away from its default."""
    m = getattr(vmsg, name)()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = 12, 345_678_901, "frame"
    if name == "ImageFeatures":
        m.status, m.reason = m.LOST, "occluded"
        m.ids, m.u, m.v = [7, 9], [100.25, 200.5], [50.125, 60.0625]
        m.point_status = [m.TRACKING, m.LOST]
        m.quality, m.processing_time_s = 0.75, 0.0021
    elif name == "JointEffortCommand":
        m.name, m.effort = ["joint1", "joint2"], [1.5, -0.25]
    elif name == "VisualForceTrajectory":
        m.phase, m.task_name, m.t_task = m.PHASE_CONSTRAINED, "paper", 6.5
        m.x_sd, m.x_sd_dot, m.x_sd_ddot = [230.0, 136.0], [23.0, 0.0], [-1.0, 0.0]
        m.lambda_d, m.lambda_d_dot = 2.5, 1.6667
    elif name == "VisualForceControllerState":
        m.phase, m.theorem = m.PHASE_CONSTRAINED, 2
        for f in ("x_s", "x_s_dot", "delta_x_s", "delta_x_s_dot", "s_s_delta", "s_vs"):
            setattr(m, f, [0.5, -0.5])
        m.lambda_meas, m.delta_lambda, m.delta_f, m.s_f_delta, m.s_vf = 5.1, 0.1, 0.01, 0.02, 0.03
        m.s_q_hat, m.q_dot_r, m.tau = [0.1, 0.2], [0.3, 0.4], [1.0, -2.0]
        m.theta_hat = [0.1 * i for i in range(10)]
        m.tau_saturated, m.vision_stale = [True, False], True
        m.vision_age_s, m.compute_time_s = 0.05, 4e-5
    elif name == "ConstrainedGroundTruth":
        m.q, m.q_dot = [0.1, 2.9], [0.01, -0.02]
        m.tip.x, m.tip.y, m.tip.z = 0.015, -0.2, 0.0
        m.marker_pixel, m.in_contact = [260.0, 136.2], True
        m.normal_force, m.tangential_force, m.penetration = 5.0, 0.75, 7e-6
        m.lugre_z, m.lugre_friction, m.tau_applied = [1e-4, -2e-4], [0.3, -0.1], [2.0, 1.0]
        m.watchdog_state, m.rejected_commands, m.timeouts = m.WATCHDOG_TIMEOUT, 3, 1
    elif name == "VisualServoState":
        m.method, m.e_i = "sipvs", [0.01 * i for i in range(8)]
        m.active, m.reason, m.point_ids = False, "3 of the 4 goal points tracked", [0, 1, 5]
        m.e_p = [0.12, -0.27, -0.16, 1.16, -0.54, -2.44]
        m.d_star_hat, m.theta_hat = 0.8, [1.2, 1.3, 1.4, 1.5]
        m.twist, m.twist_dot = [0.1] * 6, [-0.1] * 6
        m.lyapunov = 3.25
    elif name == "JointVelocityCommand":
        m.name, m.velocity = [f"joint_{i}" for i in range(1, 7)], [0.1, -0.2, 0.3, 0.0, 1.5, -2.5]
    elif name == "EyeInHandGroundTruth":
        m.q, m.q_dot = [0.1 * i for i in range(6)], [-0.01 * i for i in range(6)]
        m.at_joint_limit = [False, True, False, False, False, False]
        m.camera_in_goal.position.x, m.camera_in_goal.orientation.w = -0.25, 0.9
        m.camera_in_goal.orientation.z = 0.4359
        m.d_star, m.feature_ids = 0.6, [0, 1, 2, 3]
        m.feature_u, m.feature_v = [300.5, 340.0, 340.0, 300.5], [220.0, 220.0, 260.0, 260.0]
        m.feature_depth, m.feature_in_view = [0.6, 0.61, 0.62, 0.6], [True, True, False, True]
        m.watchdog_state, m.rejected_commands, m.timeouts = m.WATCHDOG_TIMEOUT, 2, 1
    return m


@pytest.mark.node
@pytest.mark.timeout(60)
def test_every_custom_message_crosses_processes(ros) -> None:
    peer = ros.start([sys.executable, PEER])
    node = ros.node("interface_test")
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for name in [
        "ImageFeatures",
        "JointEffortCommand",
        "VisualForceTrajectory",
        "VisualForceControllerState",
        "ConstrainedGroundTruth",
        "VisualServoState",
        "JointVelocityCommand",
        "EyeInHandGroundTruth",
    ]:
        cls = getattr(vmsg, name)
        sent = _filled(name)
        assert sent != cls(), f"{name}: test message must differ from the default"
        got = Collector(node, cls, f"/out/{name}", qos)
        pub = node.create_publisher(cls, f"/in/{name}", qos)
        assert wait_for(
            lambda p=pub: p.get_subscription_count() > 0, 20.0
        ), f"peer never subscribed to /in/{name}"
        assert wait_for(lambda g=got: g.sub.get_publisher_count() > 0, 10.0)
        # publish until the echo arrives (discovery of the return path may lag)
        received = wait_for(lambda p=pub, g=got, s=sent: (p.publish(s), len(g))[1] > 0, 10.0, 0.1)
        assert received, f"{name}: no echo from the peer process"
        assert got.messages[0] == sent, f"{name}: echoed message differs"
    assert peer.poll() is None, "peer died"


@pytest.mark.node
@pytest.mark.timeout(60)
def test_load_task_service_across_processes(ros) -> None:
    ros.start([sys.executable, PEER])
    node = ros.node("service_test")
    client = node.create_client(LoadTask, "/load_task")
    assert client.wait_for_service(timeout_sec=20.0), "/load_task never appeared"

    def call(text: str, start: bool = False) -> LoadTask.Response:
        future = client.call_async(LoadTask.Request(yaml=text, start=start))
        assert wait_for(future.done, 10.0), "service call timed out"
        return future.result()

    ok = call("name: paper\nphases: []\n", start=True)
    assert ok.ok and "paper" in ok.message and "start=True" in ok.message
    bad = call("phases: [")
    assert not bad.ok and bad.message.startswith("yaml:")
    missing = call("phases: []")
    assert not missing.ok and "'name'" in missing.message
