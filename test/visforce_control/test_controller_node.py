"""Node tests of the controller: live gains with ranges, stale vision -> HOLD, force -> STOP."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState

from visforce_msgs.msg import (
    ImageFeatures,
    JointEffortCommand,
    VisualForceControllerState,
    VisualForceTrajectory,
)
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
CONTROLLER = "install/visforce_control/lib/visforce_control/controller"
Q0 = [-2.0866, 2.3787]


class FakeStation:
    """Plays sim, tracker and designer for the controller in lockstep: publishes state k,
    wrench k and trajectory sample k, and a camera frame every 33 steps, then waits for the
    command answering k."""

    def __init__(self, node) -> None:
        self.js = node.create_publisher(JointState, "/joint_states", RELIABLE)
        self.w = node.create_publisher(WrenchStamped, "/jr3/wrench", RELIABLE)
        self.traj = node.create_publisher(VisualForceTrajectory, "/trajectory/desired", RELIABLE)
        self.info = node.create_publisher(CameraInfo, "/camera/camera_info", QoSProfile(depth=50))
        self.feat = node.create_publisher(ImageFeatures, "/tracker/features", QoSProfile(depth=50))
        self.cmds = Collector(node, JointEffortCommand, "/joint_effort_cmd", RELIABLE)
        self.states = Collector(node, VisualForceControllerState, "/controller/state", RELIABLE)
        self.k = 0

    def ready(self) -> bool:
        return (
            all(p.get_subscription_count() > 0 for p in (self.js, self.w, self.traj))
            and self.cmds.sub.get_publisher_count() > 0
        )

    def step(self, force_normal: float = 0.0, vision: bool = True, phase: int = 1) -> None:
        k = self.k
        stamp = JointState().header.stamp
        stamp.sec, stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        if vision and k % 33 == 0:
            info = CameraInfo()
            info.header.stamp = stamp
            self.info.publish(info)
            f = ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[230.0], v=[100.0])
            f.header.stamp = stamp
            self.feat.publish(f)
        js = JointState(name=["joint1", "joint2"], position=Q0, velocity=[0.0, 0.0])
        js.header.stamp = stamp
        w = WrenchStamped()
        w.header.stamp = stamp
        c12 = Q0[0] + Q0[1]  # a wall force f_n along +x_b, read in the sensor frame (negated)
        w.wrench.force.x = -force_normal * math.cos(c12)
        w.wrench.force.y = force_normal * math.sin(c12)
        tr = VisualForceTrajectory(phase=phase, x_sd=[230.0, 100.0], lambda_d=2.0)
        tr.header.stamp = stamp
        self.w.publish(w)
        self.traj.publish(tr)
        self.js.publish(js)
        n = len(self.cmds)
        assert wait_for(lambda: len(self.cmds) > n, 10.0), f"no command for step {k}"
        self.k += 1


def _start(ros, root, *params: str):
    args = [
        str(root / CONTROLLER),
        "--ros-args",
        "-p",
        "vision_delay_s:=0.0",
        "-p",
        "sync_timeout_s:=5.0",
    ]
    for p in params:
        args += ["-p", p]
    return ros.start(args)


@pytest.mark.node
@pytest.mark.timeout(120)
def test_gains_live_with_ranges_and_stale_vision_holds(ros, root) -> None:
    node = ros.node("controller_test")
    st = FakeStation(node)
    _start(ros, root)
    assert wait_for(st.ready, 20.0)
    for _ in range(400):  # INIT (0.3 s) then free motion
        st.step()
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_FREE
    cmd = st.cmds.messages[-1]
    assert list(cmd.name) == ["joint1", "joint2"] and all(np.isfinite(cmd.effort))
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (0, 399_000_000)
    cli = [sys.executable, "-m", "visforce_cli.cli", "param", "set", "/controller"]
    ok = ros.run(cli + ["beta", "2.0"])
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = ros.run(cli + ["beta", "50.0"])
    assert bad.returncode != 0 and "beta" in bad.stdout + bad.stderr
    bad_kd = ros.run(cli + ["K_d", "[20.0, -1.0]"])
    assert bad_kd.returncode != 0 and "K_d" in bad_kd.stdout + bad_kd.stderr
    for _ in range(200):  # vision stops: after vision_timeout_s (0.15 s) the controller holds
        st.step(vision=False)
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_HOLD
    assert st.states.messages[-1].vision_stale
    for _ in range(40):
        st.step()
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_FREE


@pytest.mark.node
@pytest.mark.timeout(120)
def test_force_limit_stops_the_robot(ros, root) -> None:
    node = ros.node("controller_stop_test")
    st = FakeStation(node)
    _start(ros, root, "force_limit_N:=10.0", "force_limit_samples:=3")
    assert wait_for(st.ready, 20.0)
    for _ in range(350):  # INIT zeroes the JR3; a constrained phase without contact: FREE
        st.step(phase=3, force_normal=0.0)
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_FREE
    for _ in range(30):  # contact (2 N > 1 N for 5 steps): the force terms switch on
        st.step(phase=3, force_normal=2.0)
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_CONSTRAINED
    for _ in range(10):
        st.step(phase=3, force_normal=25.0)
    last = st.states.messages[-1]
    assert last.phase == VisualForceControllerState.PHASE_STOP
    # stopped: the command is the damping stop (zero at rest), and it stays stopped
    st.step(phase=3, force_normal=2.0)
    assert st.states.messages[-1].phase == VisualForceControllerState.PHASE_STOP
    assert np.allclose(st.cmds.messages[-1].effort, 0.0, atol=1e-9)
