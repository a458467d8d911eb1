"""Node tests of the eye-in-hand station (``visforce_sim.eih_sim_node``) and of the point tracker
on the frames it renders: real rclpy nodes under /eih, constructed in-process, exchanging real
messages in lockstep.

The drive's expected motion is modelled here independently of the core: each step the reference
velocity moves towards the applied command by at most a_max dt (the command of a rejected or
missing answer is zero velocity) and the position integrates the new velocity (semi-implicit
Euler); far from the joint ranges and the velocity limits nothing else acts.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import Trigger

from visforce_msgs.msg import EyeInHandGroundTruth, ImageFeatures, JointVelocityCommand
from visforce_runtime.testing import Collector, wait_for

NS = "/eih"
JOINTS = [f"joint_{i}" for i in range(1, 7)]
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
STEP_NS = 1_000_000  # 1 ms
DT = 1e-3
A_DEFAULT = 10.0  # [rad/s^2] the drive's default acceleration limit
#: joint ranges of models/tx90_eyeinhand.xml [rad]
Q_MIN = np.array([-math.pi, -2.2689280275926285, -2.530727415391778, -4.71238898038469,
                  -2.007128639793479, -4.71238898038469])  # fmt: skip
Q_MAX = np.array([math.pi, 2.5743606466916362, 2.530727415391778, 4.71238898038469,
                  2.443460952792061, 4.71238898038469])  # fmt: skip
#: the paper's section-6 start (the node's default initial_pose_error)
SECTION_6 = [-0.25, -0.2, -0.1, 0.5749, 0.0859, 1.0954]
OK, REJECTED, TIMEOUT = (
    EyeInHandGroundTruth.WATCHDOG_OK,
    EyeInHandGroundTruth.WATCHDOG_REJECTED,
    EyeInHandGroundTruth.WATCHDOG_TIMEOUT,
)


def _ns(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _sim(ros, params: dict[str, Any] | None = None):
    """The eye-in-hand sim in this test's context under /eih. Camera off and a generous
    command timeout unless the test says otherwise (a loaded machine must never turn a slow
    answer into a watchdog timeout)."""
    from visforce_sim.eih_sim_node import EyeInHandSimNode

    values = {"camera.enabled": False, "lockstep.command_timeout_s": 10.0, **(params or {})}
    return ros.add(
        EyeInHandSimNode(
            context=ros.context,
            namespace=NS,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
    )


Script = Callable[[int, JointState], Any]


class Controller:
    """Answers each /eih/joint_states with ``script(k, js)``: 6 velocities, a ready
    JointVelocityCommand (sent with the state's stamp unless it has one), a list of them, or
    None (silent). Records every state by step (the first copy: state 0 may come twice), its
    arrival (monotonic) and the ground truth by step; ``done`` is set once state ``steps``
    arrived (then it stays silent)."""

    def __init__(self, node, script: Script, steps: int) -> None:
        self.script, self.steps = script, steps
        self.states: dict[int, JointState] = {}
        self.arrival: dict[int, float] = {}
        self.gt: dict[int, EyeInHandGroundTruth] = {}
        self.done = threading.Event()
        self.lock = threading.Lock()
        self.pub = node.create_publisher(
            JointVelocityCommand, f"{NS}/joint_velocity_cmd", RELIABLE
        )
        self.sub_gt = node.create_subscription(
            EyeInHandGroundTruth, f"{NS}/sim/ground_truth", self._on_gt, RELIABLE
        )
        self.sub = node.create_subscription(
            JointState, f"{NS}/joint_states", self._on_state, RELIABLE
        )

    def restart(self, script: Script, steps: int) -> None:
        """A new episode (after /sim/reset): forget what was recorded."""
        with self.lock:
            self.script, self.steps = script, steps
            self.states, self.arrival, self.gt = {}, {}, {}
            self.done.clear()

    def _on_gt(self, msg: EyeInHandGroundTruth) -> None:
        with self.lock:
            self.gt.setdefault(_ns(msg) // STEP_NS, msg)

    def _on_state(self, js: JointState) -> None:
        now = time.monotonic()
        k = _ns(js) // STEP_NS
        with self.lock:
            if k in self.states or k > self.steps:
                return
            self.states[k], self.arrival[k] = js, now
            if k >= self.steps:
                self.done.set()
                return
            out = self.script(k, js)
        if out is None:
            return
        for cmd in (
            out if isinstance(out, list) and isinstance(out[0], JointVelocityCommand) else [out]
        ):
            if not isinstance(cmd, JointVelocityCommand):
                cmd = command(cmd)
            if _ns(cmd) == 0:  # (state 0's own stamp is 0 too)
                cmd.header.stamp = js.header.stamp
            self.pub.publish(cmd)

    def wait(self, timeout: float = 30.0) -> None:
        ok = self.done.wait(timeout)
        assert (
            ok
        ), f"the sim stalled: states up to {max(self.states, default=None)} of {self.steps}"

    def gt_until(self, last: int, timeout: float = 10.0) -> dict[int, EyeInHandGroundTruth]:
        ok = wait_for(lambda: all(k in self.gt for k in range(last + 1)), timeout)
        assert (
            ok
        ), f"ground truth missing for steps {[k for k in range(last + 1) if k not in self.gt]}"
        return self.gt

    def array(self, field: str, last: int) -> np.ndarray:
        """(last + 1, 6) positions or velocities of states 0..last."""
        return np.array([getattr(self.states[k], field) for k in range(last + 1)])


def command(
    velocity: Sequence[float], names: Sequence[str] = JOINTS, stamp_ns: int = 0
) -> JointVelocityCommand:
    msg = JointVelocityCommand(name=list(names), velocity=[float(v) for v in velocity])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def drive_model(
    applied: Callable[[int], Sequence[float]],
    steps: int,
    a_max: Sequence[float] | float,
    v_max: Sequence[float] | float = math.inf,
) -> np.ndarray:
    """(steps + 1, 6) expected joint velocities of states 0..steps from rest: state k + 1's is
    state k's moved towards ``applied(k)`` (the command that answered state k, zero when it
    was rejected or missing; clipped to +-v_max) by at most a_max dt."""
    a = np.broadcast_to(np.asarray(a_max, float), (6,)) * DT
    vm = np.broadcast_to(np.asarray(v_max, float), (6,))
    v = np.zeros((steps + 1, 6))
    for k in range(steps):
        want = np.clip(np.asarray(applied(k), float), -vm, vm)
        v[k + 1] = v[k] + np.clip(want - v[k], -a, a)
    return v


def rotvec_of(q) -> np.ndarray:
    """Rotation vector u phi of a geometry_msgs/Quaternion."""
    xyz = np.array([q.x, q.y, q.z])
    s = float(np.linalg.norm(xyz))
    if s < 1e-15:
        return np.zeros(3)
    return xyz / s * 2.0 * math.atan2(s, q.w)


def pose_error(gt: EyeInHandGroundTruth) -> np.ndarray:
    p = gt.camera_in_goal.position
    return np.concatenate([[p.x, p.y, p.z], rotvec_of(gt.camera_in_goal.orientation)])


# ---------------------------------------------------------------------------------- lockstep
@pytest.mark.node
@pytest.mark.timeout(60)
def test_velocity_ramp_at_the_acceleration_limit_and_lockstep_stamps(ros) -> None:
    """A constant velocity command is reached along a ramp of slope a_max (the default 10
    rad/s^2 on joint_1, the acceleration_limits parameter's on joint_2 and joint_6; joint_4's
    command is clipped to its velocity_limits entry); stamps are consecutive ms; only the
    answer carrying the state's own stamp moves the sim."""
    from visforce_sim.eyeinhand import VELOCITY_LIMITS

    node = ros.node("eih_ramp_probe")
    clock = Collector(node, Clock, "/clock", RELIABLE)
    target = [0.5, -0.3, 0.0, 0.9, 0.0, 0.8]
    a_max = [A_DEFAULT, 4.0, 10.0, 10.0, 10.0, 25.0]
    v_max = list(VELOCITY_LIMITS)
    v_max[3] = 0.4
    steps = 300

    def script(k: int, js: JointState):
        if k in (100, 200):  # a stale and a future answer first, then a duplicate: ignored
            ns = _ns(js)
            return [
                command([3.0] * 6, stamp_ns=ns - STEP_NS),
                command([-3.0] * 6, stamp_ns=ns + STEP_NS),
                command(target, stamp_ns=ns),
                command([3.0] * 6, stamp_ns=ns),
            ]
        return target

    ctl = Controller(node, script, steps)
    sim = _sim(
        ros,
        {
            "acceleration_limits": a_max,
            "velocity_limits": v_max,
            "lockstep.wait_for_topics": "/clock=1",
        },
    )
    ctl.wait()
    assert sorted(ctl.states) == list(range(steps + 1)), "one state per 1 ms step"
    assert [_ns(ctl.states[k]) for k in range(steps + 1)] == [
        k * STEP_NS for k in range(steps + 1)
    ]
    arrivals = [ctl.arrival[k] for k in range(steps + 1)]
    assert arrivals == sorted(arrivals), "states arrive in step order"
    assert all(list(js.name) == JOINTS for js in ctl.states.values())

    v = ctl.array("velocity", steps)
    q = ctl.array("position", steps)
    want = drive_model(lambda k: target, steps, a_max, v_max)
    np.testing.assert_allclose(v, want, rtol=0, atol=1e-9)
    # the ramps: slope a_max until the command (joint_4: its velocity limit) is reached
    for j, ramp, final in ((0, 50, 0.5), (1, 75, -0.3), (3, 40, 0.4), (5, 32, 0.8)):
        slope = np.diff(v[: ramp + 1, j]) / DT
        np.testing.assert_allclose(np.abs(slope), a_max[j], rtol=1e-6)
        np.testing.assert_allclose(v[ramp:, j], final, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v[:, [2, 4]], 0.0, atol=1e-9)
    # positions integrate the velocities (semi-implicit Euler)
    np.testing.assert_allclose(q[1:] - q[:-1], DT * v[1:], rtol=0, atol=1e-9)
    assert sim.station.k == steps

    gt = ctl.gt_until(steps)
    for k in range(steps + 1):
        g = gt[k]
        assert (g.watchdog_state, g.rejected_commands, g.timeouts) == (OK, 0, 0), k
        np.testing.assert_allclose(g.q, ctl.states[k].position, atol=1e-12)
        assert g.header.frame_id == "camera_goal" and not any(g.at_joint_limit)
    clocks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in clock.wait(steps + 1, 5.0)]
    assert clocks[: steps + 1] == [k * STEP_NS for k in range(steps + 1)], "/clock = state stamps"


BAD_COMMANDS: list[Callable[[], JointVelocityCommand]] = [
    lambda: command([math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]),
    lambda: command([2.0, 2.0, math.inf, 2.0, 2.0, 2.0]),
    lambda: command([2.0] * 6, names=JOINTS[::-1]),  # misordered
    lambda: command([2.0] * 6, names=[f"joint{i}" for i in range(1, 7)]),  # unknown names
    lambda: command([2.0] * 5),  # 6 names, 5 velocities
    lambda: command([2.0] * 7),  # 6 names, 7 velocities
    lambda: command([2.0] * 5, names=JOINTS[:5]),  # 5 names
]


@pytest.mark.node
@pytest.mark.timeout(60)
def test_bad_commands_are_rejected_and_the_arm_decelerates_to_zero(ros) -> None:
    """NaN/inf velocities, wrong or misordered names and wrong lengths: each counted in
    rejected_commands with watchdog_state REJECTED; the applied command is zero velocity,
    reached within the acceleration limit (the bad values, 2 rad/s, never show); the next
    valid command applies again."""
    node = ros.node("eih_reject_probe")
    go = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    bad_from, bad_to, steps = 100, 160, 260  # bad answers to states 100..159

    def script(k: int, js: JointState):
        if bad_from <= k < bad_to:
            return BAD_COMMANDS[(k - bad_from) % len(BAD_COMMANDS)]()
        return go

    ctl = Controller(node, script, steps)
    _sim(ros)
    ctl.wait()
    assert sorted(ctl.states) == list(range(steps + 1))
    v = ctl.array("velocity", steps)
    want = drive_model(lambda k: [0.0] * 6 if bad_from <= k < bad_to else go, steps, A_DEFAULT)
    np.testing.assert_allclose(v, want, rtol=0, atol=1e-9)
    # at speed before, down to rest at 10 rad/s^2 (50 steps), at rest until the valid command
    np.testing.assert_allclose(v[50 : bad_from + 1, 0], 0.5, atol=1e-9)
    np.testing.assert_allclose(np.diff(v[bad_from : bad_from + 51, 0]), -A_DEFAULT * DT, atol=1e-9)
    np.testing.assert_allclose(v[bad_from + 50 : bad_to + 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(v[bad_to + 50 :, 0], 0.5, atol=1e-9)
    assert np.all(np.abs(np.diff(v, axis=0)) <= A_DEFAULT * DT + 1e-9), "acceleration limit"

    gt = ctl.gt_until(steps)
    for k in range(steps + 1):  # state k + 1 reports the outcome of the answer to state k
        n_bad = min(max(k - bad_from, 0), bad_to - bad_from)
        state = REJECTED if bad_from < k <= bad_to else OK
        got = (gt[k].watchdog_state, gt[k].rejected_commands, gt[k].timeouts)
        assert got == (state, n_bad, 0), (k, got)
        assert all(math.isfinite(x) for x in gt[k].q_dot)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_silent_controller_times_out_and_the_sim_steps_on_the_wall_clock(ros) -> None:
    """No answer within lockstep.command_timeout_s: one counted timeout, watchdog TIMEOUT,
    and the sim steps alone on the wall clock with zero velocity (the arm brakes at the
    acceleration limit); a controller that answers again resumes lockstep."""
    node = ros.node("eih_timeout_probe")
    timeout_s, silent_from, back_at, steps = 0.2, 60, 170, 260
    go, back = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.3, 0.0, 0.0, 0.0, 0.0]

    def script(k: int, js: JointState):
        if k < silent_from:
            return go
        return back if k >= back_at else None

    ctl = Controller(node, script, steps)
    _sim(ros, {"lockstep.command_timeout_s": timeout_s})
    ctl.wait()
    assert sorted(ctl.states) == list(range(steps + 1)), "no step skipped while stepping alone"
    gap = ctl.arrival[silent_from + 1] - ctl.arrival[silent_from]
    assert timeout_s - 0.01 <= gap < timeout_s + 1.0, f"the unanswered state waited {gap:.3f} s"
    # on the wall clock (a 2 ms timer): 109 steps alone take at least ~0.2 s
    alone = ctl.arrival[back_at] - ctl.arrival[silent_from + 1]
    assert alone >= 0.15, f"{back_at - silent_from - 1} steps alone in {alone:.3f} s"

    gt = ctl.gt_until(steps)
    for k in range(silent_from + 1):
        assert (gt[k].watchdog_state, gt[k].timeouts) == (OK, 0), k
    for k in range(silent_from + 1, back_at + 1):
        assert (gt[k].watchdog_state, gt[k].timeouts) == (TIMEOUT, 1), k
    assert (gt[steps].watchdog_state, gt[steps].timeouts, gt[steps].rejected_commands) == (
        OK,
        1,
        0,
    )

    v = ctl.array("velocity", steps)
    want = drive_model(lambda k: go if k < silent_from else [0.0] * 6, back_at, A_DEFAULT)
    np.testing.assert_allclose(v[: back_at + 1], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v[silent_from + 50 : back_at + 1], 0.0, atol=1e-9)
    # back in lockstep: the controller's command applies again (from its first answer on)
    np.testing.assert_allclose(v[-40:], np.tile(back, (40, 1)), atol=1e-9)
    assert np.all(np.abs(np.diff(v, axis=0)) <= A_DEFAULT * DT + 1e-9), "acceleration limit"


@pytest.mark.node
@pytest.mark.timeout(60)
def test_joint_limit_stop_holds_inside_the_range(ros) -> None:
    """Driven towards its range ends (joint_5 up, joint_3 down, 1 rad/s), each joint brakes
    within the acceleration limit and rests exactly on the end, never beyond; at_joint_limit
    becomes true and stays while the command keeps pushing; backing off clears it."""
    from visforce_sim.eyeinhand import GOAL_Q

    node = ros.node("eih_limit_probe")
    q0 = list(GOAL_Q)
    q0[4], q0[2] = 2.2, -2.3  # 0.243 and 0.231 rad from the ends
    push = [0.0, 0.0, -1.0, 0.0, 1.0, 0.0]
    release, steps = 700, 800

    def script(k: int, js: JointState):
        return push if k < release else [0.0, 0.0, 0.2, 0.0, -0.2, 0.0]

    ctl = Controller(node, script, steps)
    _sim(ros, {"start_from": "q", "initial_q": q0})
    ctl.wait()
    q, v = ctl.array("position", steps), ctl.array("velocity", steps)
    gt = ctl.gt_until(steps)
    lim = np.array([list(gt[k].at_joint_limit) for k in range(steps + 1)])
    gq = np.array([list(gt[k].q) for k in range(steps + 1)])
    for j, end, sign in ((4, Q_MAX[4], 1.0), (2, Q_MIN[2], -1.0)):
        assert np.all(sign * (q[:, j] - end) <= 1e-12), f"joint_{j + 1} beyond its range end"
        assert np.all(sign * (gq[:, j] - end) <= 1e-12), f"joint_{j + 1} beyond (ground truth)"
        reached = int(np.argmax(lim[:, j]))
        assert 200 < reached < 500, f"joint_{j + 1} at its limit from state {reached}"
        assert lim[reached:release, j].all(), f"joint_{j + 1}: at_joint_limit must stay true"
        assert not lim[:reached, j].any()
        np.testing.assert_allclose(q[reached + 30 : release + 1, j], end, rtol=0, atol=1e-9)
        np.testing.assert_allclose(v[reached + 30 : release + 1, j], 0.0, atol=1e-9)
        assert not lim[-1, j], f"joint_{j + 1} backed off: at_joint_limit false again"
    others = [0, 1, 3, 5]
    assert not lim[:, others].any()
    np.testing.assert_allclose(
        q[:, others], np.tile(np.array(q0)[others], (steps + 1, 1)), atol=1e-9
    )
    assert np.all(np.abs(np.diff(v, axis=0)) <= A_DEFAULT * DT + 1e-9), "braking within a_max"
    assert all(gt[k].watchdog_state == OK for k in range(steps + 1))


# ---------------------------------------------------------------------------------- start pose
@pytest.mark.node
@pytest.mark.timeout(60)
def test_start_pose_from_pose_error_and_from_q(ros) -> None:
    """start_from pose_error: the ground truth's camera_in_goal (translation, rotation vector
    of the quaternion) is initial_pose_error; start_from q: the joints start at initial_q
    and camera_in_goal is the core's forward kinematics there."""
    from visforce_sim.eyeinhand import EyeInHandConfig, EyeInHandStation

    e0 = [0.06, -0.04, -0.08, 0.25, -0.15, 0.35]
    q0 = [0.1, -0.2, 1.7, 0.3, 1.1, -0.4]
    node = ros.node("eih_start_probe")
    ctl = Controller(node, lambda k, js: [0.0] * 6, steps=5)
    sim = _sim(ros, {"start_from": "pose_error", "initial_pose_error": e0})
    ctl.wait()
    g = ctl.gt_until(0)[0]
    np.testing.assert_allclose(pose_error(g), e0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ctl.states[0].position, g.q, atol=1e-12)
    assert ctl.states[0].velocity.tolist() == [0.0] * 6
    assert g.d_star == pytest.approx(0.6, abs=1e-9)
    ros.executor.remove_node(sim)
    sim.destroy_node()

    ctl.restart(lambda k, js: [0.0] * 6, steps=5)
    _sim(ros, {"start_from": "q", "initial_q": q0})
    ctl.wait()
    g = ctl.gt_until(0)[0]
    np.testing.assert_allclose(ctl.states[0].position, q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.q, q0, rtol=0, atol=1e-12)
    core = EyeInHandStation(EyeInHandConfig(render=False))
    core.reset(q0)
    np.testing.assert_allclose(pose_error(g), core.ground_truth().pose_error, atol=1e-9)


# ---------------------------------------------------------------------------------- camera
@pytest.mark.node
@pytest.mark.timeout(90)
def test_images_camera_info_and_point_tracker_against_ground_truth(ros) -> None:
    """camera.enabled: 640x480 rgb8 frames at 30 Hz of sim time, stamped with the capture
    step, published camera.latency_s (20 steps) later, each with its camera_info (K of
    EyeInHandConfig); the point tracker's 16 points on those frames agree with the ground
    truth of the capture step (section-6 start pose, joint_1 turning at 0.05 rad/s)."""
    from visforce_sim.eyeinhand import EyeInHandConfig
    from visforce_vision.point_tracker_node import PointTrackerNode

    tracker = ros.add(PointTrackerNode(context=ros.context, namespace=NS))
    node = ros.node("eih_camera_probe")
    images = Collector(node, Image, f"{NS}/camera/image_raw", QoSProfile(depth=100))
    infos = Collector(node, CameraInfo, f"{NS}/camera/camera_info", QoSProfile(depth=100))
    feats = Collector(node, ImageFeatures, f"{NS}/features", QoSProfile(depth=100))
    assert wait_for(lambda: feats.sub.get_publisher_count() > 0, 10.0)
    img_arrival: dict[int, float] = {}
    node.create_subscription(
        Image,
        f"{NS}/camera/image_raw",
        lambda m: img_arrival.setdefault(_ns(m) // STEP_NS, time.monotonic()),
        QoSProfile(depth=100),
    )
    steps = 1000
    ctl = Controller(node, lambda k, js: [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], steps)
    sim = _sim(
        ros,
        {
            "camera.enabled": True,
            "lockstep.wait_for_image_subscribers": 3,
            "lockstep.wait_for_topics": f"{NS}/camera/camera_info=2,{NS}/sim/ground_truth=1",
        },
    )
    assert sim.p["initial_pose_error"] == SECTION_6, "the default start is section 6's"
    ctl.wait(60.0)
    # captures at the first step of each 1/30 s period; published 20 steps later
    captures = [-(-n * 1000 // 30) for n in range(31) if -(-n * 1000 // 30) + 20 <= steps]
    assert captures[:4] == [0, 34, 67, 100] and len(captures) == 30
    imgs = images.wait(len(captures), 10.0)
    assert [_ns(m) // STEP_NS for m in imgs] == captures, "30 Hz of sim time, capture stamps"
    assert all(_ns(m) % STEP_NS == 0 for m in imgs)
    for m in imgs:
        assert (m.width, m.height, m.encoding, m.step) == (640, 480, "rgb8", 1920)
        assert len(m.data) == 640 * 480 * 3 and m.header.frame_id == "camera_optical"
    for c in captures:  # not published before the latency passed in sim time
        assert img_arrival[c] > ctl.arrival[c + 19], f"frame {c} published too early"

    info = infos.wait(len(captures), 5.0)
    assert [_ns(m) // STEP_NS for m in info] == captures
    k_want = [400.0, 0.0, 319.5, 0.0, 400.0, 239.5, 0.0, 0.0, 1.0]
    assert np.asarray(EyeInHandConfig().camera.K).ravel().tolist() == k_want
    for m in info:
        assert (m.width, m.height, m.distortion_model) == (640, 480, "plumb_bob")
        assert m.k.tolist() == k_want and m.d.tolist() == [0.0] * 5
        assert m.r.tolist() == np.eye(3).ravel().tolist()
        assert m.p.tolist() == [400.0, 0.0, 319.5, 0.0, 0.0, 400.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
        assert m.header.frame_id == "camera_optical"

    fs = feats.wait(len(captures), 20.0)
    assert [_ns(f) // STEP_NS for f in fs] == captures, "one features message per frame"
    assert tracker.expected_size == (640, 480)
    gt = ctl.gt_until(steps)
    means = []
    for f in fs:
        g = gt[_ns(f) // STEP_NS]
        assert f.status == ImageFeatures.TRACKING, f.reason
        assert list(f.ids) == list(range(16))
        assert list(f.point_status) == [ImageFeatures.TRACKING] * 16
        assert all(g.feature_in_view) and len(g.feature_ids) == 16
        truth = {
            int(i): (u, v) for i, u, v in zip(g.feature_ids, g.feature_u, g.feature_v, strict=True)
        }
        err = [
            math.hypot(u - truth[int(i)][0], v - truth[int(i)][1])
            for i, u, v in zip(f.ids, f.u, f.v, strict=True)
        ]
        means.append(float(np.mean(err)))
        assert max(err) <= 1.0, (_ns(f), err)
    assert max(means) <= 0.3, f"per-frame mean errors {np.round(means, 3).tolist()}"
    # the target moved in the image meanwhile (so a wrong stamp would show)
    first, last = gt[captures[0]], gt[captures[-1]]
    assert (
        abs(first.feature_u[0] - last.feature_u[0]) + abs(first.feature_v[0] - last.feature_v[0])
        > 5.0
    )


# ---------------------------------------------------------------------------------- parameters
def _set_via_service(node, name: str, value: float) -> Any:
    client = node.create_client(SetParameters, f"{NS}/sim/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request()
    req.parameters = [
        ParameterMsg(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
        )
    ]
    future = client.call_async(req)
    assert wait_for(future.done, 10.0), "set_parameters did not answer"
    return future.result().results[0]


@pytest.mark.node
@pytest.mark.timeout(60)
def test_bad_parameters_are_refused_and_reset_returns_to_the_start_pose(ros) -> None:
    """Bad values are refused when set, with a reason naming the parameter (range, length,
    choices, the core's cross-checks, restart-only ones); a good one applies at the next
    /eih/sim/reset, which returns to the start pose with fresh counters and stamps from 0."""
    from visforce_sim.eih_sim_node import EXPERIMENT_ERROR

    node = ros.node("eih_param_probe")
    go = [0.5, 0.0, 0.0, 0.0, -0.4, 0.0]
    ctl = Controller(node, lambda k, js: [math.nan] * 6 if k == 10 else go, steps=300)
    sim = _sim(ros)
    ctl.wait()
    gt = ctl.gt_until(300)
    start_q = np.array(ctl.states[0].position)
    assert gt[300].rejected_commands == 1
    assert np.abs(np.array(ctl.states[300].position) - start_q).max() > 0.1, "the arm moved"

    res = _set_via_service(node, "target.size", 5.0)
    assert not res.successful and "target.size" in res.reason, res.reason
    for name, value, words in (
        ("target.size", 0.01, ("target.size", "0.02")),
        ("target.marker_size", 0.15, ("target.marker_size", "0.45")),  # > 0.45 x size
        ("acceleration_limits", [10.0] * 5, ("acceleration_limits", "6")),
        ("acceleration_limits", [10.0, 10.0, 0.0, 10.0, 10.0, 10.0], ("acceleration_limits",)),
        ("initial_pose_error", [0.0, 0.0, math.nan, 0.0, 0.0, 0.0], ("initial_pose_error",)),
        ("start_from", "home", ("start_from", "pose_error")),
        ("camera.enabled", True, ("camera.enabled", "restart")),
        ("clock_mode", "realtime", ("clock_mode", "restart")),
        ("lockstep.wait_for_topics", "/x=1", ("read-only",)),
    ):
        res = sim.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful, (name, value)
        assert all(w in res.reason for w in words), (name, res.reason)
    assert sim.get_parameter("target.size").value == pytest.approx(0.2)
    assert sim.p["target.size"] == pytest.approx(0.2) and sim.p["target.marker_size"] == 0.07

    # a valid change is accepted and waits for the reset
    res = sim.set_parameters([Parameter("acceleration_limits", value=[5.0] * 6)])[0]
    assert res.successful, res.reason
    assert sim.station.a_max.tolist() == [A_DEFAULT] * 6

    ctl.restart(lambda k, js: go, steps=100)
    client = node.create_client(Trigger, f"{NS}/sim/reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert wait_for(future.done, 10.0) and future.result().success
    ctl.wait()
    assert sorted(ctl.states) == list(range(101)), "stamps restart at 0"
    np.testing.assert_allclose(ctl.states[0].position, start_q, rtol=0, atol=1e-12)
    assert ctl.states[0].velocity.tolist() == [0.0] * 6
    gt = ctl.gt_until(100)
    np.testing.assert_allclose(pose_error(gt[0]), EXPERIMENT_ERROR, atol=1e-6)
    assert all((gt[k].rejected_commands, gt[k].timeouts) == (0, 0) for k in range(101))
    v = ctl.array("velocity", 100)
    np.testing.assert_allclose(v, drive_model(lambda k: go, 100, 5.0), atol=1e-9)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_commands_before_the_first_state_or_from_before_a_reset_are_ignored(ros) -> None:
    """Lockstep answers only the state last published: a command that reaches the sim before
    its first state, or that answers the last state before a /sim/reset, is ignored (the sim
    neither dies nor applies it; the new episode starts at state 0, at rest)."""
    node = ros.node("eih_stray_probe")
    stray = node.create_publisher(JointVelocityCommand, f"{NS}/joint_velocity_cmd", RELIABLE)
    sim = _sim(ros)
    assert wait_for(lambda: sim._sub_cmd.get_publisher_count() > 0, 10.0)
    stray.publish(command([0.5] * 6))  # stamp 0, before state 0 was ever published
    assert stray.wait_for_all_acked(Duration(seconds=5.0))
    time.sleep(0.2)
    assert ros._thread.is_alive(), "the stray command killed the executor"

    go = [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    ctl = Controller(node, lambda k, js: go, steps=50)  # the sim starts: /joint_states matched
    ctl.wait()
    np.testing.assert_allclose(
        ctl.array("velocity", 50), drive_model(lambda k: go, 50, 10.0), atol=1e-9
    )
    start_q = np.array(ctl.states[0].position)

    ctl.restart(lambda k, js: go, steps=50)
    client = node.create_client(Trigger, f"{NS}/sim/reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert wait_for(future.done, 10.0) and future.result().success
    stray.publish(command([0.5] * 6, stamp_ns=50 * STEP_NS))  # a late answer to state 50
    ctl.wait()
    assert sorted(ctl.states) == list(range(51)), "the new episode starts at state 0"
    np.testing.assert_allclose(ctl.states[0].position, start_q, rtol=0, atol=1e-12)
    v = ctl.array("velocity", 50)
    np.testing.assert_allclose(v, drive_model(lambda k: go, 50, 10.0), atol=1e-9)


class _FrameRig:
    """A camera-on sim and a controller that answers states below ``stop`` (then waits, so
    a test can reset mid-episode), collecting images and camera_info."""

    def __init__(self, ros, name: str) -> None:
        self.node = ros.node(name)
        self.images = Collector(self.node, Image, f"{NS}/camera/image_raw", QoSProfile(depth=100))
        self.infos = Collector(
            self.node, CameraInfo, f"{NS}/camera/camera_info", QoSProfile(depth=100)
        )
        self.ctl = Controller(self.node, lambda k, js: [0.0] * 6, steps=0)
        self.sim = _sim(ros, {"camera.enabled": True, "lockstep.wait_for_image_subscribers": 1})
        self.reset_client = self.node.create_client(Trigger, f"{NS}/sim/reset")

    def episode(self, steps: int, reset: bool = True) -> None:
        self.ctl.restart(lambda k, js: [0.0] * 6, steps)
        if reset:
            assert self.reset_client.wait_for_service(timeout_sec=10.0)
            future = self.reset_client.call_async(Trigger.Request())
            assert wait_for(future.done, 10.0) and future.result().success
        self.ctl.wait()


@pytest.mark.node
@pytest.mark.timeout(60)
def test_reset_renders_with_the_changed_camera_and_target(ros) -> None:
    """camera.focal_px and target.* are accepted live and apply at /sim/reset: the frames
    after the reset must be rendered with them, as camera_info and the ground truth are."""
    rig = _FrameRig(ros, "eih_rerender_probe")
    rig.episode(25, reset=False)  # frame 0 is published at step 20
    before = rig.images.wait(1, 10.0)[0]
    res = rig.sim.set_parameters(
        [
            Parameter("camera.focal_px", value=300.0),
            Parameter("target.position", value=[0.65, -0.19, 0.005]),
        ]
    )
    assert all(r.successful for r in res), res
    rig.episode(25)
    after = rig.images.wait(2, 10.0)[1]
    assert _ns(after) == 0
    assert wait_for(lambda: len(rig.infos) >= 2, 5.0)
    assert rig.infos.messages[-1].k[0] == 300.0, "camera_info has the new focal length"
    assert before.data != after.data, "the frame after the reset is the old camera's"


@pytest.mark.node
@pytest.mark.timeout(60)
def test_resets_with_frames_in_flight_keep_the_camera_alive(ros) -> None:
    rig = _FrameRig(ros, "eih_inflight_probe")
    rig.episode(10, reset=False)  # frame 0 captured, its 20 ms latency not over
    for _ in range(4):
        rig.episode(10)
    rig.episode(100)
    assert rig.sim.frames_dropped == 0, f"{rig.sim.frames_dropped} frames dropped"
    assert wait_for(lambda: len(rig.images) >= 3, 10.0), f"{len(rig.images)} frames"
    assert [_ns(m) // STEP_NS for m in rig.images.messages] == [0, 34, 67]
