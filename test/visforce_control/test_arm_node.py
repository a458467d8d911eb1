"""Node tests of the eye-in-hand arm node: camera twists (/eih/twist_cmd) to joint velocities
through the TX90's camera Jacobian, one answer per /eih/joint_states, in realtime and lockstep,
with the joint-limit policies; constructed in-process under /eih with real rclpy messages."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState
from std_srvs.srv import Trigger

from visforce_control.arm import JointMapper
from visforce_msgs.msg import JointVelocityCommand
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
NS = 1_000_000_000
MS = 1_000_000
MODEL = str(Path(__file__).resolve().parents[2] / "src/visforce_models/models/tx90_eyeinhand.xml")
JOINTS = [f"joint_{i}" for i in range(1, 7)]
Q = np.array([0.0, 0.3, 1.5, 0.0, 1.2, 0.0])  # well away from singularities and limits
Z = np.array([0.05, -0.03, 0.02, 0.1, -0.05, 0.08])  # a camera twist (v, omega)


@pytest.fixture(scope="module")
def mapper() -> JointMapper:
    from visforce_control.arm_node import TX90_SPEED, load_model

    return JointMapper(load_model(MODEL), "camera_optical", TX90_SPEED)


def _stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), NS)


def _ns(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def twist_msg(ns: int, z) -> TwistStamped:
    msg = TwistStamped()
    _stamp(msg, ns)
    t = msg.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = map(float, z)
    return msg


def vec(msg: TwistStamped) -> np.ndarray:
    t = msg.twist
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


class Rig:
    """Plays the simulator (joint states, camera_info) and the servo (twist_cmd) for the arm."""

    def __init__(self, ros) -> None:
        self.probe = ros.node("arm_probe")
        pub = self.probe.create_publisher
        self.pub_js = pub(JointState, "/eih/joint_states", RELIABLE)
        self.pub_twist = pub(TwistStamped, "/eih/twist_cmd", RELIABLE)
        self.pub_info = pub(CameraInfo, "/eih/camera/camera_info", RELIABLE)
        self.cmds = Collector(
            self.probe, JointVelocityCommand, "/eih/joint_velocity_cmd", RELIABLE
        )
        self.measured = Collector(self.probe, TwistStamped, "/eih/camera_twist", RELIABLE)
        self.reset_cli = self.probe.create_client(Trigger, "/eih/arm/reset")
        self.ns = 5 * NS

    def connected(self, timeout: float = 15.0) -> bool:
        return wait_for(
            lambda: all(
                p.get_subscription_count() > 0
                for p in (self.pub_js, self.pub_twist, self.pub_info)
            )
            and self.cmds.sub.get_publisher_count() > 0
            and self.measured.sub.get_publisher_count() > 0
            and self.reset_cli.service_is_ready(),
            timeout,
        )

    def state(self, ns: int, q, v=None, names=JOINTS) -> int:
        js = JointState(name=list(names), position=[float(x) for x in q])
        js.velocity = [0.0] * len(js.position) if v is None else [float(x) for x in v]
        _stamp(js, ns)
        self.pub_js.publish(js)
        return ns

    def answer(self, ns: int, timeout: float = 5.0) -> JointVelocityCommand | None:
        """The command answering the state stamped ns (None if none came within timeout)."""
        found = wait_for(lambda: [m for m in self.cmds.messages if _ns(m) == ns], timeout)
        return found[-1] if found else None

    def step(self, q, v=None, timeout: float = 5.0) -> np.ndarray:
        """Publish the next 1 kHz state; return the joint velocities answering it."""
        self.ns += MS
        self.state(self.ns, q, v)
        cmd = self.answer(self.ns, timeout)
        assert cmd is not None, f"the state stamped {self.ns} was not answered"
        assert list(cmd.name) == JOINTS and len(cmd.velocity) == 6
        return np.array(cmd.velocity)

    def twist(self, node, z, ns: int = 0) -> None:
        """Realtime: publish a twist_cmd; wait until the node holds it."""
        before = node._twist_wall
        self.pub_twist.publish(twist_msg(ns, z))
        assert wait_for(lambda: node._twist_wall != before, 5.0), "twist_cmd not received"

    def reset(self) -> Trigger.Response:
        future = self.reset_cli.call_async(Trigger.Request())
        assert wait_for(future.done, 5.0), "arm/reset: no response"
        return future.result()


def _arm(ros, *params: Parameter):
    from visforce_control.arm_node import ArmNode

    overrides = [Parameter("robot_description_file", value=MODEL), *params]
    return ros.add(ArmNode(context=ros.context, namespace="/eih", parameter_overrides=overrides))


def _realtime(ros, *params: Parameter):
    node = _arm(ros, Parameter("clock_mode", value="realtime"), *params)
    rig = Rig(ros)
    assert rig.connected(), "arm's topics and services never matched under /eih"
    return node, rig


@pytest.mark.node
@pytest.mark.timeout(60)
def test_realtime_answers_each_state_with_the_pseudo_inverse_and_a_stale_twist_stops(
    ros, mapper
) -> None:
    node, rig = _realtime(ros, Parameter("twist_timeout_s", value=1.0))
    assert not node.lockstep

    # no twist yet: zero
    assert np.all(rig.step(Q) == 0.0)
    # each state answered at once, stamp = the state's, J(q) q_dot = the twist
    rig.twist(node, Z)
    for k in range(5):
        q = Q + 0.01 * k
        q_dot = rig.step(q)
        J = mapper.jacobian(q)
        np.testing.assert_allclose(J @ q_dot, Z, rtol=0, atol=1e-9)
        np.testing.assert_allclose(q_dot, mapper.solve(q, Z), rtol=0, atol=1e-12)
    # the twist grows older than twist_timeout_s: exactly zero, the arm stops
    time.sleep(1.3)
    assert np.all(rig.step(Q) == 0.0)
    assert np.all(rig.step(Q) == 0.0)
    # a fresh twist drives it again
    rig.twist(node, -Z)
    np.testing.assert_allclose(mapper.jacobian(Q) @ rig.step(Q), -Z, rtol=0, atol=1e-9)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_lockstep_gates_states_on_the_frames_twist(ros, mapper) -> None:
    node = _arm(
        ros,
        Parameter("clock_mode", value="lockstep"),
        Parameter("servo_delay_s", value=0.035),
        Parameter("sync_timeout_s", value=1.5),
    )
    rig = Rig(ros)
    assert rig.connected()
    assert node.lockstep
    q_dot_z = mapper.solve(Q, Z)

    # a frame captured at t_c is announced by its camera_info
    t_c = 2 * NS
    info = CameraInfo()
    _stamp(info, t_c)
    rig.pub_info.publish(info)
    assert wait_for(lambda: t_c in node._gate._expected, 5.0), "camera_info not received"

    # states before t_c + 35 ms are answered at once (well within sync_timeout_s), twist zero
    start = time.monotonic()
    for dt_ms in (0, 1, 20, 34):
        rig.state(t_c + dt_ms * MS, Q)
    for dt_ms in (0, 1, 20, 34):
        cmd = rig.answer(t_c + dt_ms * MS, 5.0)
        assert cmd is not None and np.all(np.array(cmd.velocity) == 0.0), dt_ms
    assert time.monotonic() - start < 1.0
    # at t_c + 35 ms the frame is due: no answer until its twist_cmd arrives
    rig.state(t_c + 35 * MS, Q)
    rig.state(t_c + 36 * MS, Q)
    assert rig.answer(t_c + 35 * MS, 0.5) is None, "answered before the frame's twist came"
    assert rig.answer(t_c + 36 * MS, 0.0) is None
    rig.pub_twist.publish(twist_msg(t_c, Z))
    # delivered: the due step still has the old twist, the twist acts from the next one
    cmd = rig.answer(t_c + 35 * MS, 5.0)
    assert cmd is not None and np.all(np.array(cmd.velocity) == 0.0)
    cmd = rig.answer(t_c + 36 * MS, 5.0)
    assert cmd is not None
    np.testing.assert_allclose(cmd.velocity, q_dot_z, rtol=0, atol=1e-12)
    [c35, c36] = [m for m in rig.cmds.messages if _ns(m) >= t_c + 35 * MS]
    assert _ns(c35) < _ns(c36)  # answered in stamp order

    # the next frame's twist never comes: answered after sync_timeout_s, with the last twist
    t_c2 = t_c + 100 * MS
    _stamp(info, t_c2)
    rig.pub_info.publish(info)
    assert wait_for(lambda: t_c2 in node._gate._expected, 5.0)
    rig.state(t_c2 + 34 * MS, Q)
    assert rig.answer(t_c2 + 34 * MS, 1.0) is not None
    start = time.monotonic()
    rig.state(t_c2 + 35 * MS, Q)
    assert rig.answer(t_c2 + 35 * MS, 0.7) is None
    cmd = rig.answer(t_c2 + 35 * MS, 5.0)
    waited = time.monotonic() - start
    assert cmd is not None and 1.3 < waited < 4.0, waited
    np.testing.assert_allclose(cmd.velocity, q_dot_z, rtol=0, atol=1e-12)
    # the frame is given up: the next step goes at once
    start = time.monotonic()
    rig.state(t_c2 + 36 * MS, Q)
    cmd = rig.answer(t_c2 + 36 * MS, 5.0)
    assert cmd is not None and time.monotonic() - start < 1.0
    np.testing.assert_allclose(cmd.velocity, q_dot_z, rtol=0, atol=1e-12)

    # a non-finite twist for a frame is delivered as zero: the arm stops from the step after
    t_c3 = t_c + 200 * MS
    _stamp(info, t_c3)
    rig.pub_info.publish(info)
    assert wait_for(lambda: t_c3 in node._gate._expected, 5.0)
    rig.pub_twist.publish(twist_msg(t_c3, [math.nan, 0, 0, 0, 0, 0]))
    rig.state(t_c3 + 35 * MS, Q)
    rig.state(t_c3 + 36 * MS, Q)
    cmd = rig.answer(t_c3 + 35 * MS, 1.0)
    assert cmd is not None, "a non-finite twist_cmd was not delivered"
    np.testing.assert_allclose(cmd.velocity, q_dot_z, rtol=0, atol=1e-12)
    cmd = rig.answer(t_c3 + 36 * MS, 1.0)
    assert cmd is not None and np.all(np.array(cmd.velocity) == 0.0)
    assert np.all(node._twist == 0.0), node._twist


@pytest.mark.node
@pytest.mark.timeout(60)
def test_joint_limit_stop_latches_until_reset(ros, mapper) -> None:
    node, rig = _realtime(
        ros,
        Parameter("joint_limit_policy", value="stop"),
        Parameter("limit_tolerance_rad", value=1e-3),
        Parameter("twist_timeout_s", value=10.0),
    )
    rig.twist(node, Z)
    assert np.linalg.norm(rig.step(Q)) > 1e-3
    res = rig.reset()
    assert res.success and "was running" in res.message

    # joint_3 within 1 mrad of its upper end: zero, and zero from then on with the twist on
    q_hit = Q.copy()
    q_hit[2] = mapper.upper[2] - 5e-4
    assert np.all(rig.step(q_hit) == 0.0)
    assert "joint_3" in node.stopped and node.limit_hits == 1
    rig.twist(node, Z)
    for k in range(3):
        assert np.all(rig.step(Q + 0.01 * k) == 0.0), "the stop did not latch"
    # the measured twist is still published while stopped
    v = np.full(6, 0.1)
    rig.step(Q, v)
    got = [m for m in rig.measured.messages if _ns(m) == rig.ns]
    np.testing.assert_allclose(vec(got[-1]), mapper.twist(Q, v), rtol=0, atol=1e-12)

    # arm/reset resumes
    res = rig.reset()
    assert res.success and "was halted" in res.message and "joint_3" in res.message
    np.testing.assert_allclose(rig.step(Q), mapper.solve(Q, Z), rtol=0, atol=1e-12)
    # the lower end stops it too
    q_low = Q.copy()
    q_low[4] = mapper.lower[4] + 1e-4
    assert np.all(rig.step(q_low) == 0.0) and "joint_5" in node.stopped
    assert np.all(rig.step(Q) == 0.0)
    # reset while at the limit: that joint may leave it; a fresh arrival stops the arm again
    rig.step(q_low)
    assert rig.reset().success
    np.testing.assert_allclose(rig.step(q_low), mapper.solve(q_low, Z), rtol=0, atol=1e-12)
    assert not node.stopped
    assert np.linalg.norm(rig.step(Q)) > 1e-3
    assert np.all(rig.step(q_low) == 0.0) and "joint_5" in node.stopped and node.limit_hits == 3


@pytest.mark.node
@pytest.mark.timeout(60)
def test_joint_limit_freeze_holds_only_the_joint_pushed_outward(ros, mapper) -> None:
    node, rig = _realtime(
        ros,
        Parameter("joint_limit_policy", value="freeze"),
        Parameter("twist_timeout_s", value=10.0),
    )
    margin = node.get_parameter("limit_margin_rad").value
    q = Q.copy()
    q[0] = mapper.upper[0] - 0.5 * margin
    J = mapper.jacobian(q)
    # a twist whose free solution is joint_1 alone, outward: joint_1 frozen, the rest solve
    rig.twist(node, 0.1 * J[:, 0])
    q_dot = rig.step(q)
    assert q_dot[0] == 0.0
    assert np.linalg.norm(q_dot[1:]) > 1e-3, q_dot
    assert node.limit_hits >= 1 and node.mapper.limited.tolist() == [True] + [False] * 5
    # the same joint driven inward: not held
    rig.twist(node, -0.1 * J[:, 0])
    q_dot = rig.step(q)
    np.testing.assert_allclose(q_dot, [-0.1, 0, 0, 0, 0, 0], rtol=0, atol=1e-9)
    assert not node.mapper.limited.any()
    # away from the limit the outward twist is joint_1 alone
    rig.twist(node, 0.1 * mapper.jacobian(Q)[:, 0])
    np.testing.assert_allclose(rig.step(Q), [0.1, 0, 0, 0, 0, 0], rtol=0, atol=1e-9)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_bad_inputs_never_crash_it_and_the_measured_twist_is_j_q_dot(ros, mapper) -> None:
    node, rig = _realtime(ros, Parameter("twist_timeout_s", value=10.0))
    rig.twist(node, Z)
    assert np.linalg.norm(rig.step(Q)) > 1e-3

    # a non-finite twist_cmd: zero twist (until a valid one)
    rig.twist(node, [0, 0, math.nan, 0, 0, 0])
    assert np.all(node._twist == 0.0), node._twist  # replaced by zero, not kept (solve refuses)
    assert np.all(rig.step(Q) == 0.0)
    rig.twist(node, [0, 0, 0, math.inf, 0, 0])
    assert np.all(rig.step(Q) == 0.0)
    rig.twist(node, Z)
    assert np.linalg.norm(rig.step(Q)) > 1e-3

    # bad joint states are not answered
    bad = []
    for q in ([0.0] * 5, [0.0] * 7, [], [0.0, math.nan, 0, 0, 0, 0], [math.inf] + [0.0] * 5):
        rig.ns += MS
        bad.append(rig.state(rig.ns, q, v=[0.0] * len(q)))
    rig.ns += MS
    rig.state(rig.ns, Q)  # the next good one is
    assert rig.answer(rig.ns) is not None
    time.sleep(0.2)
    assert not [m for m in rig.cmds.messages if _ns(m) in bad]
    assert not [m for m in rig.measured.messages if _ns(m) in bad]

    # the measured camera twist: J(q) q_dot of the state, stamped with it
    for k in range(3):
        q = Q + 0.02 * k
        v = np.array([0.1, -0.2, 0.3, -0.1, 0.2, 0.4]) * (k + 1)
        rig.step(q, v)
        got = [m for m in rig.measured.messages if _ns(m) == rig.ns]
        assert len(got) == 1 and got[0].header.frame_id == "camera_optical"
        np.testing.assert_allclose(vec(got[0]), mapper.twist(q, v), rtol=0, atol=1e-12)
    # non-finite or missing velocities: measured as zero, the state still answered
    for v in ([math.nan] + [0.0] * 5, [0.1] * 3):
        rig.step(Q, v)
        got = [m for m in rig.measured.messages if _ns(m) == rig.ns]
        assert len(got) == 1 and np.all(vec(got[0]) == 0.0)
    np.testing.assert_allclose(mapper.jacobian(Q) @ rig.step(Q), Z, rtol=0, atol=1e-9)
