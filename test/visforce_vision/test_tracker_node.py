"""Node test: the tracker on the sim's camera in lockstep, against the true marker pixel."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState

from visforce_msgs.msg import ConstrainedGroundTruth, ImageFeatures, JointEffortCommand
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
SIM = "install/visforce_sim/lib/visforce_sim/sim"
TRACKER = "install/visforce_vision/lib/visforce_vision/tracker"
STEPS = 1500  # 1.5 s: 45 frames


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.node
@pytest.mark.timeout(120)
def test_tracker_matches_ground_truth_on_a_moving_arm(ros, root) -> None:
    node = ros.node("tracker_test")
    feats = Collector(node, ImageFeatures, "/tracker/features", QoSProfile(depth=200))
    infos = Collector(node, CameraInfo, "/camera/camera_info", QoSProfile(depth=200))
    truth = Collector(node, ConstrainedGroundTruth, "/sim/ground_truth", RELIABLE)
    pub = node.create_publisher(JointEffortCommand, "/joint_effort_cmd", RELIABLE)
    state = {"q0": None, "last": -1}

    def on_state(js: JointState) -> None:
        k = _ns(js) // 1_000_000
        if k <= state["last"] or k >= STEPS:
            return
        state["last"] = k
        q = np.asarray(js.position)
        if state["q0"] is None:
            state["q0"] = q.copy()
        t = k * 1e-3
        # joint PD around a slow figure: the marker sweeps ~40 px across the image
        q_d = state["q0"] + np.array([0.08 * math.sin(2.0 * t), 0.12 * math.sin(3.0 * t)])
        qd = np.asarray(js.velocity)
        tau = np.array([30.0, 6.0]) * (q_d - q) - np.array([3.0, 0.4]) * qd
        pub.publish(JointEffortCommand(header=js.header, name=list(js.name), effort=tau.tolist()))

    node.create_subscription(JointState, "/joint_states", on_state, RELIABLE)
    # the tracker must be up before the sim's first frame: start it first
    tracker = ros.start([str(root / TRACKER)])
    assert wait_for(lambda: feats.sub.get_publisher_count() > 0, 20.0), "tracker never came up"
    sim = ros.start(
        [
            str(root / SIM),
            "--ros-args",
            "-p",
            "camera.enabled:=true",
            "-p",
            "lockstep.wait_for_image_subscribers:=1",
            "-p",
            "lockstep.command_timeout_s:=10.0",
        ]
    )
    assert wait_for(lambda: state["last"] >= STEPS - 1, 90.0), f"reached step {state['last']}"
    n_frames = len(infos.wait(45, 10.0))
    feats.wait(n_frames, 10.0)
    assert sim.poll() is None and tracker.poll() is None
    gt = {_ns(m): m for m in truth.messages}
    frame_stamps = sorted(_ns(m) for m in infos.messages)
    answered = {_ns(m): m for m in feats.messages}
    assert n_frames >= 44
    missing = [s for s in frame_stamps if s not in answered]
    assert not missing, f"{len(missing)} frames never answered, e.g. {missing[:3]}"
    # state 0 can be published before this test's ground-truth subscription matched (the
    # sim waits only for /joint_states and image subscribers); every later step must be there
    no_truth = [s for s in frame_stamps if s not in gt]
    assert no_truth in ([], frame_stamps[:1]), f"no ground truth for frames {no_truth[:3]}"
    errs = []
    for s in (s for s in frame_stamps if s in gt):
        f = answered[s]
        assert f.status == ImageFeatures.TRACKING, f.reason
        true_uv = np.asarray(gt[s].marker_pixel)
        errs.append(float(np.hypot(f.u[0] - true_uv[0], f.v[0] - true_uv[1])))
    sweep = np.ptp([answered[s].u[0] for s in frame_stamps])
    assert sweep > 10.0, f"the marker must move across the image (moved {sweep:.1f} px)"
    print(
        f"tracker - truth over {len(errs)} frames: mean {np.mean(errs):.3f} px, "
        f"max {np.max(errs):.3f} px, sweep {sweep:.1f} px"
    )
    assert np.mean(errs) <= 0.3 and np.max(errs) <= 1.0, (np.mean(errs), np.max(errs))


@pytest.mark.node
@pytest.mark.timeout(60)
def test_a_frame_whose_size_disagrees_with_camera_info_is_an_error(ros) -> None:
    """A consistent 320x240 frame (its step and data agree with its size) after a 640x480
    camera_info: ERROR with the sizes in the reason, counted, no marker position (it was
    once tracked at (200, 150) px); the next frame of the calibrated size is tracked."""
    from sensor_msgs.msg import Image

    from visforce_vision.frames import synthetic_frames
    from visforce_vision.tracker_node import TrackerNode

    node = ros.add(TrackerNode(context=ros.context))
    probe = ros.node("size_probe")
    feats = Collector(probe, ImageFeatures, "/tracker/features", QoSProfile(depth=50))
    pub_img = probe.create_publisher(Image, "/camera/image_raw", QoSProfile(depth=10))
    pub_info = probe.create_publisher(CameraInfo, "/camera/camera_info", QoSProfile(depth=10))
    assert wait_for(
        lambda: pub_img.get_subscription_count() and pub_info.get_subscription_count(), 10.0
    )

    def image(frame: np.ndarray, sec: int) -> Image:
        msg = Image(height=frame.shape[0], width=frame.shape[1], encoding="rgb8")
        msg.step, msg.data = frame.shape[1] * 3, frame.tobytes()
        msg.header.stamp.sec = sec
        return msg

    pub_info.publish(CameraInfo(width=640, height=480))
    assert wait_for(lambda: node.camera_info is not None, 5.0)
    ((small, _),) = synthetic_frames(1, width=320, height=240)
    ((full, centre),) = synthetic_frames(1)
    pub_img.publish(image(small, 1))
    pub_img.publish(image(full, 2))
    got = feats.wait(2, 10.0)
    assert [m.header.stamp.sec for m in got] == [1, 2]
    assert got[0].status == ImageFeatures.ERROR and not got[0].u
    assert "320x240" in got[0].reason and "640x480" in got[0].reason, got[0].reason
    assert node.rejected["camera/image_raw.width"] == 1
    assert got[1].status == ImageFeatures.TRACKING
    assert math.hypot(got[1].u[0] - centre[0], got[1].v[0] - centre[1]) < 0.5
