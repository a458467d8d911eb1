"""Node tests of the eye-in-hand servo (Gans et al., SIPVS, and its baselines): synthetic
point features of a planar 16-point target and camera_info in, /eih/twist_cmd and
/eih/servo/state out, constructed in-process under /eih with real rclpy messages."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo
from std_srvs.srv import Trigger

from visforce_bringup.camera_sim import Camera
from visforce_control.servo.geometry import integrate_body_twist, matrix_from_rotvec
from visforce_control.servo.session import ServoConfig, ServoSession
from visforce_msgs.msg import ImageFeatures, VisualServoState
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
NS = 1_000_000_000
FRAME_NS = 33_333_333  # 30 Hz
A = np.array([[400.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
G = np.linspace(-0.1, 0.1, 4)
P = np.array([[x, y, 0.6] for y in G for x in G])  # 4x4 grid, 0.2 m wide, at 0.6 m depth
CAM = Camera(A)
IDS = list(range(16))
# the displaced pose of the camera in the goal camera frame: (R, t)
R0, T0 = matrix_from_rotvec(np.array([0.0, 0.0, 0.1])), np.array([0.03, -0.02, -0.06])


def pixels(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The target's pixels (16, 2) seen by the camera at pose (R, t) in the goal frame."""
    return CAM.project((P - t) @ R)[0]


GOAL_PX = pixels(np.eye(3), np.zeros(3))
START_PX = pixels(R0, T0)


def _stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), NS)


def _ns(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def features(ns: int, px: np.ndarray, lost=(), ids=IDS) -> ImageFeatures:
    """Point-tracker output: the listed points LOST (u = v = NaN), the others TRACKING."""
    u, v = px[:, 0].astype(float).copy(), px[:, 1].astype(float).copy()
    status = [ImageFeatures.TRACKING] * len(ids)
    for i in lost:
        u[i] = v[i] = math.nan
        status[i] = ImageFeatures.LOST
    msg = ImageFeatures(
        status=ImageFeatures.TRACKING if len(lost) < len(ids) else ImageFeatures.LOST,
        ids=list(ids),
        u=u.tolist(),
        v=v.tolist(),
        point_status=status,
        quality=1.0,
    )
    msg.header.frame_id = "eih_camera_optical"
    _stamp(msg, ns)
    return msg


def camera_info(K: np.ndarray = A, ns: int = 0) -> CameraInfo:
    msg = CameraInfo(width=640, height=480)
    msg.k = [float(x) for x in np.asarray(K, float).reshape(9)]
    msg.header.frame_id = "eih_camera_optical"
    _stamp(msg, ns)
    return msg


def camera_twist(ns: int, z) -> TwistStamped:
    msg = TwistStamped()
    _stamp(msg, ns)
    t = msg.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = map(float, z)
    return msg


def vec(msg: TwistStamped) -> np.ndarray:
    t = msg.twist
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


def reference(method: str = "sipvs", **cfg) -> ServoSession:
    """The node's core, offline, with the node's default parameters: the expected twists."""
    s = ServoSession(ServoConfig(method=method, **cfg), A)
    s.set_goal(IDS, GOAL_PX)
    return s


class Rig:
    """Plays tracker, camera and arm for the servo under /eih; each features message is
    answered by one twist_cmd and one servo/state with its stamp."""

    def __init__(self, ros, name: str = "servo_probe") -> None:
        self.probe = ros.node(name)
        pub = self.probe.create_publisher
        self.pub_feat = pub(ImageFeatures, "/eih/features", RELIABLE)
        self.pub_info = pub(CameraInfo, "/eih/camera/camera_info", RELIABLE)
        self.pub_twist = pub(TwistStamped, "/eih/camera_twist", RELIABLE)
        self.twists = Collector(self.probe, TwistStamped, "/eih/twist_cmd", RELIABLE)
        self.states = Collector(self.probe, VisualServoState, "/eih/servo/state", RELIABLE)
        self.teach_cli = self.probe.create_client(Trigger, "/eih/servo/teach_goal")
        self.reset_cli = self.probe.create_client(Trigger, "/eih/servo/reset")
        self.ns = 10 * NS  # the next frame's capture stamp

    def connected(self, timeout: float = 15.0) -> bool:
        return wait_for(
            lambda: all(
                p.get_subscription_count() > 0
                for p in (self.pub_feat, self.pub_info, self.pub_twist)
            )
            and self.twists.sub.get_publisher_count() > 0
            and self.states.sub.get_publisher_count() > 0
            and self.teach_cli.service_is_ready()
            and self.reset_cli.service_is_ready(),
            timeout,
        )

    def calibrate(self, node, K: np.ndarray = A) -> None:
        self.pub_info.publish(camera_info(K))
        assert wait_for(
            lambda: node.session is not None and np.allclose(node.session.A, K), 10.0
        ), "camera_info not taken"

    def send(self, msg: ImageFeatures, timeout: float = 10.0):
        """Publish one features message; return (twist (6,), twist msg, state) for its stamp."""
        s = _ns(msg)
        self.pub_feat.publish(msg)

        def answer():
            tw = [m for m in self.twists.messages if _ns(m) == s]
            st = [m for m in self.states.messages if _ns(m) == s]
            return (tw[-1], st[-1]) if tw and st else None

        got = wait_for(answer, timeout)
        assert got, f"no twist_cmd and servo/state for the features stamped {s}"
        return vec(got[0]), got[0], got[1]

    def frame(self, px: np.ndarray, lost=(), **kw):
        """The next 30 Hz frame's features at the given pixels."""
        self.ns += FRAME_NS
        return self.send(features(self.ns, px, lost, **kw))

    def call(self, client, timeout: float = 10.0) -> Trigger.Response:
        future = client.call_async(Trigger.Request())
        assert wait_for(future.done, timeout), f"{client.srv_name}: no response"
        return future.result()

    def measured(self, node, ns: int, z) -> None:
        """Publish the camera's measured twist stamped ns; wait until the node has it."""
        self.pub_twist.publish(camera_twist(ns, z))
        assert wait_for(lambda: node._twist_ns and node._twist_ns[-1] == ns, 10.0)


def _servo(ros, *params: Parameter):
    from visforce_control.servo_node import ServoNode

    return ros.add(
        ServoNode(context=ros.context, namespace="/eih", parameter_overrides=list(params))
    )


def _inactive(tw: np.ndarray, state: VisualServoState, *words: str) -> None:
    assert np.all(tw == 0.0), tw
    assert not state.active and list(state.twist) == [0.0] * 6
    for w in words:
        assert w in state.reason, state.reason


@pytest.mark.node
@pytest.mark.timeout(60)
def test_zero_twist_without_calibration_or_goal(ros) -> None:
    node = _servo(ros)
    rig = Rig(ros)
    assert rig.connected(), "servo's topics and services never matched under /eih"

    # no camera_info yet: zero twist stamped with the frame, inactive, and why
    tw, msg, st = rig.frame(START_PX)
    assert _ns(msg) == rig.ns and _ns(st) == rig.ns
    assert msg.header.frame_id == "camera_optical"
    _inactive(tw, st, "no camera_info")
    assert st.method == "sipvs"
    res = rig.call(rig.teach_cli)
    assert not res.success and "camera_info" in res.message, res.message

    # calibrated but no goal taught
    rig.calibrate(node)
    tw, _, st = rig.frame(START_PX)
    _inactive(tw, st, "no goal")
    assert node.session.goal == {}


@pytest.mark.node
@pytest.mark.timeout(60)
def test_teach_goal_saves_it_and_a_goal_file_restores_it(ros, tmp_path) -> None:
    path = tmp_path / "taught" / "goal.yaml"
    node = _servo(ros, Parameter("save_goal_file", value=str(path)))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)

    # at the goal pose, point 5 lost: the goal is the 15 tracked points
    tw, _, st = rig.frame(GOAL_PX, lost=[5])
    _inactive(tw, st, "no goal")
    res = rig.call(rig.teach_cli)
    assert res.success and "15 points" in res.message and str(path) in res.message, res.message
    doc = yaml.safe_load(path.read_text())
    keep = [i for i in IDS if i != 5]
    assert doc["ids"] == keep
    np.testing.assert_array_equal(doc["u"], GOAL_PX[keep, 0])
    np.testing.assert_array_equal(doc["v"], GOAL_PX[keep, 1])

    # at the goal the law runs, with nothing to correct
    tw, _, st = rig.frame(GOAL_PX)
    assert st.active and st.reason == "" and list(st.point_ids) == keep
    assert np.allclose(st.e_i, 0.0, atol=1e-9) and np.allclose(tw, 0.0, atol=1e-6), tw
    rig.call(rig.reset_cli)  # forget the run: the next frame starts the law afresh
    tw1, _, st1 = rig.frame(START_PX)
    assert st1.active and np.linalg.norm(tw1) > 1e-3, tw1

    # a second servo started from that file has the same goal: the same twist for the same input
    ros.executor.remove_node(node)
    node.destroy_node()
    assert wait_for(lambda: rig.pub_feat.get_subscription_count() == 0, 10.0)
    node2 = _servo(ros, Parameter("goal_file", value=str(path)))
    assert rig.connected()
    rig.calibrate(node2)
    assert sorted(node2.session.goal) == keep
    for i in keep:
        np.testing.assert_array_equal(node2.session.goal[i], GOAL_PX[i])
    tw2, _, st2 = rig.frame(START_PX)
    assert st2.active and list(st2.point_ids) == keep
    np.testing.assert_allclose(tw2, tw1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(st2.e_i, st1.e_i, rtol=0, atol=1e-12)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_from_a_displaced_pose_the_twist_reduces_the_image_error(ros) -> None:
    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)
    tw, _, st = rig.frame(GOAL_PX)  # taught from this first frame
    assert sorted(node.session.goal) == IDS and st.active

    # a free camera that moves exactly with the commanded twist, 20 frames at 30 Hz
    R, t, cmd = R0.copy(), T0.copy(), np.zeros(6)
    rig.call(rig.reset_cli)
    dt = FRAME_NS / NS
    err = []
    for k in range(20):
        px = pixels(R, t)
        err.append(float(np.sqrt(np.mean(np.sum((px - GOAL_PX) ** 2, axis=1)))))
        rig.measured(node, rig.ns + FRAME_NS - 1_000_000, cmd)  # the arm's twist, 1 ms earlier
        cmd, _, st = rig.frame(px)
        assert st.active, st.reason
        np.testing.assert_allclose(st.twist, cmd, rtol=0, atol=0)
        if k == 0:  # the first command moves the camera toward the goal (in F_c*: -t)
            assert (R @ cmd[:3]) @ (-T0) > 0.05 * np.linalg.norm(T0) * np.linalg.norm(cmd[:3])
            assert st.d_star_hat > 0 and len(st.theta_hat) == 16 and len(st.e_i) == 32
        R, t, _ = integrate_body_twist(R, t, cmd, np.zeros(6), dt)
    assert err[-1] < 0.6 * err[0], err
    assert np.linalg.norm(t) < np.linalg.norm(T0), (t, T0)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_too_few_tracked_points_hold_the_arm_until_they_return(ros) -> None:
    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)
    rig.frame(GOAL_PX)
    assert len(node.session.goal) == 16

    # 4 of 16 left (the corners): still active
    corners = [0, 3, 12, 15]
    tw, _, st = rig.frame(START_PX, lost=[i for i in IDS if i not in corners])
    assert st.active and list(st.point_ids) == corners and np.linalg.norm(tw) > 0, st.reason
    # 3 left: exactly zero twist, inactive, and the reason counts them
    for _ in range(3):
        tw, _, st = rig.frame(START_PX, lost=[i for i in IDS if i not in corners[:3]])
        _inactive(tw, st, "3 of the goal's 16 points tracked", "at least 4", "holding the arm")
        assert list(st.point_ids) == corners[:3]
    # every point lost: the tracker says LOST
    tw, msg, st = rig.frame(START_PX, lost=range(16))
    _inactive(tw, st, "0 of the goal's 16 points tracked")
    # they return: active again
    tw, _, st = rig.frame(START_PX)
    assert st.active and st.reason == "" and np.linalg.norm(tw) > 1e-3, (tw, st.reason)

    # use_ids: the law sums over 5 chosen points; 3 of them tracked -> hold, whatever the rest
    res = node.set_parameters([Parameter("use_ids", value=[0, 1, 2, 3, 4])])[0]
    assert res.successful, res.reason
    tw, _, st = rig.frame(START_PX)
    assert st.active and list(st.point_ids) == [0, 1, 2, 3, 4], st.reason
    tw, _, st = rig.frame(START_PX, lost=[0, 4])
    _inactive(tw, st, "3 of the goal's 5 points tracked", "holding the arm")
    tw, _, st = rig.frame(START_PX, lost=[15])
    assert st.active and list(st.point_ids) == [0, 1, 2, 3, 4] and np.linalg.norm(tw) > 1e-3
    # use_ids with fewer points than min_points is refused
    res = node.set_parameters([Parameter("use_ids", value=[0, 1, 2])])[0]
    assert not res.successful and "min_points" in res.reason, res.reason


@pytest.mark.node
@pytest.mark.timeout(60)
def test_error_and_malformed_features_give_zero_twist_and_never_crash(ros) -> None:
    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)
    rig.frame(GOAL_PX)
    assert len(node.session.goal) == 16

    def bad(**fields) -> ImageFeatures:
        rig.ns += FRAME_NS
        msg = features(rig.ns, START_PX)
        for k, v in fields.items():
            setattr(msg, k, v)
        return msg

    # ERROR: the frame could not be processed, empty arrays
    tw, _, st = rig.send(bad(status=ImageFeatures.ERROR, reason="bad encoding", ids=[], u=[],
                             v=[], point_status=[]))  # fmt: skip
    _inactive(tw, st, "0 of the goal's 16 points")
    # ERROR with points listed: none of them counts
    tw, _, st = rig.send(bad(status=ImageFeatures.ERROR))
    _inactive(tw, st)
    # malformed: u (or v) shorter than ids
    tw, _, st = rig.send(bad(u=START_PX[:10, 0].tolist()))
    _inactive(tw, st, "malformed")
    tw, _, st = rig.send(bad(v=START_PX[:, 1].tolist() + [1.0]))
    _inactive(tw, st, "malformed")
    # a teach from malformed features is refused, the goal kept
    res = rig.call(rig.teach_cli)
    assert not res.success and "malformed" in res.message, res.message
    assert len(node.session.goal) == 16
    # point_status of the wrong length: the message status stands for every point
    tw, _, st = rig.send(bad(point_status=[0, 0, 0]))
    assert st.active and len(st.point_ids) == 16, st.reason
    res = rig.call(rig.teach_cli)  # a teach from it neither crashes the node
    assert res.success and "16 points" in res.message, res.message
    rig.frame(GOAL_PX)
    res = rig.call(rig.teach_cli)
    assert res.success
    # "tracked" points with non-finite pixels do not count
    u = START_PX[:, 0].copy()
    u[3:] = math.nan
    tw, _, st = rig.send(bad(u=u.tolist()))
    _inactive(tw, st, "3 of the goal's 16 points tracked")

    # the node is alive and servoing
    tw, _, st = rig.frame(START_PX)
    assert st.active and np.linalg.norm(tw) > 1e-3, st.reason


@pytest.mark.node
@pytest.mark.timeout(60)
def test_method_switch_at_run_time_and_invalid_gains_refused(ros) -> None:
    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)
    rig.frame(GOAL_PX)
    rig.call(rig.reset_cli)

    ref = reference("sipvs")
    tw, _, st = rig.frame(START_PX)
    want = ref.step(rig.ns / NS, IDS, START_PX, np.ones(16, bool), np.zeros(6))
    assert st.method == "sipvs" and st.active
    np.testing.assert_allclose(tw, want.twist, rtol=0, atol=1e-12)

    # pbvs from the next frame: its own gains, the law restarted (first frame of PBVS)
    res = node.set_parameters([Parameter("method", value="pbvs")])[0]
    assert res.successful, res.reason
    tw, _, st = rig.frame(START_PX)
    want = reference("pbvs").step(rig.ns / NS, IDS, START_PX, np.ones(16, bool), np.zeros(6))
    assert st.method == "pbvs" and st.active and len(st.theta_hat) == 0
    np.testing.assert_allclose(tw, want.twist, rtol=0, atol=1e-12)
    # a pbvs gain set live: the next frame uses it
    assert node.set_parameters([Parameter("pbvs.k", value=0.5)])[0].successful
    rig.call(rig.reset_cli)
    tw, _, st = rig.frame(START_PX)
    want = reference("pbvs", k=0.5).step(
        rig.ns / NS, IDS, START_PX, np.ones(16, bool), np.zeros(6)
    )
    np.testing.assert_allclose(tw, want.twist, rtol=0, atol=1e-12)

    # invalid values are refused with a reason, and change nothing
    res = node.set_parameters([Parameter("method", value="vs3d")])[0]
    assert not res.successful and "vs3d" in res.reason, res.reason
    res = node.set_parameters([Parameter("pbvs.k", value=1000.0)])[0]
    assert not res.successful, res.reason
    res = node.set_parameters([Parameter("pbvs.k", value=math.nan)])[0]
    assert not res.successful, res.reason
    assert node.get_parameter("pbvs.k").value == 0.5 and node.session.cfg.k == 0.5

    # back to sipvs; k_v = 1 with k = 1.2 violates eq. (33), k_v < 1/k
    assert node.set_parameters([Parameter("method", value="sipvs")])[0].successful
    res = node.set_parameters([Parameter("sipvs.k_v", value=1.0)])[0]
    assert not res.successful and "k_v" in res.reason and "1/k" in res.reason, res.reason
    res = node.set_parameters([Parameter("sipvs.k", value=3.0)])[0]  # k_v = 0.4: 1.2 >= 1
    assert not res.successful and "k_v" in res.reason, res.reason
    assert node.get_parameter("sipvs.k_v").value == 0.4
    assert node.session.cfg.method == "sipvs" and node.session.cfg.k_v == 0.4
    res = node.set_parameters([Parameter("sipvs.k_v", value=0.8)])[0]  # 0.8 * 1.2 < 1: fine
    assert res.successful, res.reason
    tw, _, st = rig.frame(START_PX)
    assert st.method == "sipvs" and st.active and node.session.cfg.k_v == 0.8


@pytest.mark.node
@pytest.mark.timeout(60)
def test_non_finite_camera_twist_and_singular_camera_info_are_ignored(ros) -> None:
    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()

    # a non-invertible or non-finite k is not a calibration
    for K in (np.zeros((3, 3)), np.diag([400.0, 400.0, 0.0]), np.full((3, 3), math.nan)):
        rig.pub_info.publish(camera_info(K))
    time.sleep(0.3)
    tw, _, st = rig.frame(GOAL_PX)
    _inactive(tw, st, "no camera_info")
    assert node.session is None
    rig.calibrate(node)
    rig.frame(GOAL_PX)
    assert len(node.session.goal) == 16
    session = node.session
    rig.pub_info.publish(camera_info(np.zeros((3, 3))))
    rig.pub_info.publish(camera_info(A))  # the same calibration: the run goes on
    rig.call(rig.reset_cli)  # a round trip: both infos are processed

    # a measured twist, then a non-finite one: the finite one stays the measurement
    z = np.array([0.01, -0.02, 0.005, 0.02, 0.0, -0.01])
    rig.measured(node, rig.ns + 1000, z)
    rig.pub_twist.publish(camera_twist(rig.ns + 2000, [math.nan, 0, 0, 0, 0, 0]))
    rig.pub_twist.publish(camera_twist(rig.ns + 3000, [0, 0, 0, 0, math.inf, 0]))
    time.sleep(0.3)
    assert node._twist_ns[-1] == rig.ns + 1000
    tw, _, st = rig.frame(START_PX)
    assert node.session is session and np.array_equal(node.session.A, A)
    want = reference().step(rig.ns / NS, IDS, START_PX, np.ones(16, bool), z)
    assert st.active, st.reason
    np.testing.assert_allclose(tw, want.twist, rtol=0, atol=1e-12)
