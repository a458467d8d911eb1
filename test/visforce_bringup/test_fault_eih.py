"""Fault tests of the eye-in-hand nodes (sim, point tracker, servo, arm): hostile messages of
every kind each subscribed topic's type allows (``fuzz.messages``: non-finite and extreme
values, wrong lengths and names, odd encodings and sizes, far past and future stamps, bursts)
into one node per test, built in-process under /eih. After each: the node is alive and
answers; what it publishes is finite and bounded; the rejection is counted in its
``rejected`` Counter under "<topic>.<field>"; and once good input returns the node gives what
a fresh node (or the offline core) gives for the same good input."""

from __future__ import annotations

import numpy as np
import pytest
from fuzz import FUZZ as FUZZ_BASE
from fuzz import bad_floats, messages
from fuzz import finite as _finite
from fuzz import set_stamp as _stamp
from fuzz import stamp_ns as _ns
from geometry_msgs.msg import Twist, TwistStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image, JointState

from visforce_msgs.msg import EyeInHandGroundTruth, ImageFeatures, JointVelocityCommand
from visforce_runtime.testing import wait_for

NS = 1_000_000_000
MS = 1_000_000
FUZZ = settings(FUZZ_BASE, max_examples=30)
BURST = 300
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.NonInteractiveExampleWarning")


def _vec(msg: TwistStamped) -> np.ndarray:
    t = msg.twist
    return np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])


def settle(value, quiet: float = 0.5, timeout: float = 20.0) -> None:
    """Wait until ``value()`` has not changed for ``quiet`` seconds (a burst is digested)."""
    import time

    last, since, end = value(), time.monotonic(), time.monotonic() + timeout
    while time.monotonic() < end:
        time.sleep(0.05)
        now = value()
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return
    raise AssertionError("the node never settled after the burst")


def near_stamps(now_ns: int) -> st.SearchStrategy:
    """Stamps the run could mistake for its own: a little behind, at, or ahead of ``now``."""
    from builtin_interfaces.msg import Time

    def t(ns: int) -> Time:
        sec, nsec = divmod(max(ns, 0), NS)
        return Time(sec=sec, nanosec=nsec)

    return st.integers(-2 * NS, 2 * NS).map(lambda d: t(now_ns + d))


# ------------------------------------------------------------------------------------ arm
@pytest.mark.node
@pytest.mark.timeout(120)
def test_arm_survives_hostile_joint_states_twists_and_camera_info(ros) -> None:
    from test_arm_node import JOINTS, MODEL, Q, Rig, Z, twist_msg

    from visforce_control.arm import JointMapper
    from visforce_control.arm_node import TX90_SPEED, ArmNode, load_model

    node = ros.add(
        ArmNode(
            context=ros.context,
            namespace="/eih",
            parameter_overrides=[
                Parameter("robot_description_file", value=MODEL),
                Parameter("sync_timeout_s", value=2.0),
            ],
        )
    )
    mapper = JointMapper(load_model(MODEL), "camera_optical", TX90_SPEED)
    rig = Rig(ros)
    assert rig.connected()
    v_max = np.asarray(TX90_SPEED)

    def bounded() -> None:
        for m in list(rig.cmds.messages):
            v = np.asarray(m.velocity)
            assert list(m.name) == JOINTS and v.shape == (6,), m
            assert np.all(np.isfinite(v)) and np.all(np.abs(v) <= v_max + 1e-12), v
        for m in list(rig.measured.messages):
            assert np.all(np.isfinite(_vec(m))), m

    def answered(q=Q, timeout: float = 1.0) -> np.ndarray:
        """The next good state is answered at once (no wait on a bad frame)."""
        rig.ns += MS
        rig.state(rig.ns, q)
        cmd = rig.answer(rig.ns, timeout)
        assert cmd is not None, f"the good state {rig.ns} was not answered within {timeout} s"
        return np.asarray(cmd.velocity)

    def frame_with_twist(z) -> np.ndarray:
        """A frame captured now, its twist z; the states to its due step; returns the
        velocities of the step after (the twist applies from then)."""
        info = CameraInfo()
        t_c = rig.ns + MS
        _stamp(info, t_c)
        rig.pub_info.publish(info)
        assert wait_for(lambda: t_c in node._gate._expected, 5.0), "camera_info not taken"
        rig.pub_twist.publish(twist_msg(t_c, z))
        assert wait_for(lambda: t_c in node._gate._results, 5.0), "twist not taken"
        while rig.ns < t_c + 36 * MS:
            q_dot = answered(timeout=5.0)
        return q_dot

    answered()
    np.testing.assert_allclose(frame_with_twist(Z), mapper.solve(Q, Z), rtol=0, atol=1e-12)

    # joint_states: any content, stamps far off or near the run's
    @FUZZ
    @given(
        js=st.one_of(
            messages(JointState),
            messages(JointState, {"position": st.just(Q.tolist())}),  # names, velocities
            messages(JointState, {"name": st.just(JOINTS)}),
            messages(
                JointState,
                {
                    "name": st.just(JOINTS),
                    "position": st.lists(bad_floats(), min_size=6, max_size=6),
                },
            ),
        )
    )
    def bad_states(js) -> None:
        rig.pub_js.publish(js)
        answered()
        bounded()

    bad_states()
    rig.ns += MS
    rig.state(rig.ns, Q, names=JOINTS[::-1])  # misordered joints: not answered
    assert rig.answer(rig.ns, 0.3) is None
    # near stamps: a state a little behind is stale, a repeat is answered again
    for d in (-500 * MS, -MS, 0):
        rig.state(rig.ns + d, Q)
    answered()
    assert node.rejected["joint_states.header.stamp"] > 0
    assert node.rejected["joint_states.position"] > 0 and node.rejected["joint_states.name"] > 0
    # out of the joint ranges, huge velocities
    before = node.rejected.copy()
    rig.ns += MS
    rig.state(rig.ns, mapper.upper + 1.0)
    assert rig.answer(rig.ns, 0.3) is None
    rig.ns += MS
    rig.state(rig.ns, Q, v=[1e6] * 6)
    assert rig.answer(rig.ns, 2.0) is not None
    m = [x for x in rig.measured.messages if _ns(x) == rig.ns]
    assert m and np.all(_vec(m[-1]) == 0.0)
    assert node.rejected["joint_states.position"] == before["joint_states.position"] + 1
    assert node.rejected["joint_states.velocity"] == before["joint_states.velocity"] + 1

    # twist_cmd: any content and stamp, including the frame's own stamp
    @FUZZ
    @given(
        tw=st.one_of(
            messages(TwistStamped),
            messages(TwistStamped, {"header.stamp": near_stamps(rig.ns)}),
        )
    )
    def bad_twists(tw) -> None:
        rig.pub_twist.publish(tw)
        answered()
        bounded()

    bad_twists()
    assert node.rejected["twist_cmd.header.stamp"] > 0 and node.rejected["twist_cmd.twist"] > 0
    # a huge twist for a frame: zero for it, never a thrown arm
    assert np.all(frame_with_twist([100.0, 0, 0, 0, 0, 0]) == 0.0)
    np.testing.assert_allclose(frame_with_twist(Z), mapper.solve(Q, Z), rtol=0, atol=1e-12)

    # camera_info: stale or future announcements are not waited for
    @FUZZ
    @given(
        info=st.one_of(
            messages(CameraInfo), messages(CameraInfo, {"header.stamp": near_stamps(rig.ns)})
        )
    )
    def bad_infos(info) -> None:
        rig.pub_info.publish(info)
        answered(timeout=1.0)
        bounded()

    bad_infos()
    assert node.rejected["camera/camera_info.header.stamp"] > 0

    # a burst of hostile states, then the run goes on as before
    for js in [messages(JointState).example() for _ in range(20)] * (BURST // 20):
        rig.pub_js.publish(js)
    answered(timeout=5.0)
    bounded()
    np.testing.assert_allclose(frame_with_twist(Z), mapper.solve(Q, Z), rtol=0, atol=1e-12)
    np.testing.assert_allclose(answered(), mapper.solve(Q, Z), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------- servo
@pytest.mark.node
@pytest.mark.timeout(120)
def test_servo_survives_hostile_features_calibration_twists_and_ground_truth(ros) -> None:
    from test_servo_node import (
        FRAME_NS,
        GOAL_PX,
        IDS,
        START_PX,
        A,
        Rig,
        _servo,
        camera_info,
        camera_twist,
        features,
        reference,
    )

    node = _servo(ros, Parameter("teach_first_frame", value=True))
    rig = Rig(ros)
    assert rig.connected()
    rig.calibrate(node)
    rig.frame(GOAL_PX)
    assert len(node.session.goal) == 16
    rig.measured(node, rig.ns, np.zeros(6))  # the measured twist: zero from here on
    ref = reference()
    ref.step(rig.ns / NS, IDS, GOAL_PX, np.ones(16, bool), np.zeros(6))  # the taught frame
    max_v, max_w = node.session.cfg.max_speed_m_s, node.session.cfg.max_rate_rad_s

    def bounded() -> None:
        for m in list(rig.twists.messages):
            z = _vec(m)
            assert np.all(np.isfinite(z)), z
            assert np.linalg.norm(z[:3]) <= max_v + 1e-12, z
            assert np.linalg.norm(z[3:]) <= max_w + 1e-12, z

    def good(px=START_PX) -> np.ndarray:
        """The next good frame; the node's twist equals the reference core's on the good
        frames alone (nothing bad reached the law)."""
        tw, _, st_ = rig.frame(px)
        want = ref.step(rig.ns / NS, IDS, px, np.ones(16, bool), np.zeros(6))
        assert st_.active, st_.reason
        np.testing.assert_allclose(tw, want.twist, rtol=0, atol=1e-12)
        return tw

    good()

    # features: anything, at far and near stamps
    @FUZZ
    @given(
        f=st.one_of(
            messages(ImageFeatures),
            messages(
                ImageFeatures,
                {
                    "ids": st.just(IDS),
                    "point_status": st.just([0] * 16),
                    "u": st.lists(bad_floats(), min_size=16, max_size=16),
                    "v": st.lists(bad_floats(), min_size=16, max_size=16),
                },
            ),
        )
    )
    def bad_features(f) -> None:
        rig.pub_feat.publish(f)
        good()
        bounded()

    bad_features()
    for key in ("features.header.stamp", "features.u"):
        assert node.rejected[key] > 0, (key, node.rejected)
    # repeated, stale and jumping frames: not stepped (the reference shows it)
    for d in (0, -FRAME_NS, 10 * NS):
        rig.send(features(rig.ns + d, START_PX))
    good()
    # tracked points outside the image (negative pixels, far right): taken as LOST
    before = node.rejected["features.u"]
    px = START_PX.copy()
    px[:13, 0] = -50.0
    rig.ns += FRAME_NS
    tw, _, st_ = rig.send(features(rig.ns, px))
    assert not st_.active and np.all(tw == 0.0) and "3 of the goal's 16" in st_.reason
    assert node.rejected["features.u"] == before + 1
    ref.step(rig.ns / NS, IDS, px, np.arange(16) >= 13, np.zeros(6))  # the same hold
    good()

    # camera_twist: the measured twist; bad ones never reach the law
    @FUZZ
    @given(
        tw=st.one_of(messages(TwistStamped), messages(TwistStamped, {"twist": st.just(Twist())}))
    )
    def bad_measured(tw) -> None:
        rig.pub_twist.publish(tw)
        good()
        bounded()

    bad_measured()
    assert node.rejected["camera_twist.header.stamp"] > 0 and node.rejected["camera_twist.twist"]
    rig.pub_twist.publish(camera_twist(rig.ns + 1, [1e3, 0, 0, 0, 0, 0]))  # in time, huge
    good()

    # camera_info: a bad calibration is refused; a good one after any rebuilds the session
    @FUZZ
    @given(info=messages(CameraInfo))
    def bad_calibration(info) -> None:
        rig.pub_info.publish(info)
        tw, _, _ = rig.frame(START_PX)
        assert np.all(np.isfinite(tw))
        bounded()

    bad_calibration()
    assert node.rejected["camera/camera_info.k"] > 0
    rig.pub_info.publish(camera_info(A))
    assert wait_for(lambda: np.array_equal(node.session.A, A), 5.0)
    rig.call(rig.reset_cli)
    ref = reference()
    for _ in range(3):
        good()

    # sim/ground_truth: read by IBVS with true depths only
    node.set_parameters([Parameter("method", value="ibvs"), Parameter("ibvs_depth", value="true")])
    pub_gt = rig.probe.create_publisher(EyeInHandGroundTruth, "/eih/sim/ground_truth", 1000)
    assert wait_for(lambda: pub_gt.get_subscription_count() > 0, 10.0)

    @FUZZ
    @given(gt=messages(EyeInHandGroundTruth, {"header.stamp": near_stamps(rig.ns)}))
    def bad_truth(gt) -> None:
        pub_gt.publish(gt)
        tw, _, _ = rig.frame(START_PX)
        assert np.all(np.isfinite(tw))
        bounded()

    bad_truth()
    assert node.rejected["sim/ground_truth.feature_depth"] > 0

    # a burst of hostile features; then the node answers as before
    node.set_parameters([Parameter("method", value="sipvs")])
    n = len(rig.twists)
    for f in [messages(ImageFeatures).example() for _ in range(20)] * (BURST // 20):
        rig.pub_feat.publish(f)
    assert wait_for(lambda: len(rig.twists) >= n + 50, 20.0), "the burst was not answered"
    settle(lambda: len(rig.twists))
    rig.call(rig.reset_cli)
    ref = reference()
    # the measured twists resume after a gap of seconds: the second one confirms the jump
    rig.pub_twist.publish(camera_twist(rig.ns + FRAME_NS // 2 - MS, np.zeros(6)))
    rig.measured(node, rig.ns + FRAME_NS // 2, np.zeros(6))
    for _ in range(3):
        good()
    bounded()


# -------------------------------------------------------------------------- point tracker
@pytest.mark.node
@pytest.mark.timeout(120)
def test_point_tracker_reports_every_bad_frame_as_error_and_keeps_its_track(ros) -> None:
    from test_point_tracker_node import FRAME_NS, Rig, _image, _info

    from visforce_vision.frames import plate_sequence
    from visforce_vision.point_tracker import PointTracker
    from visforce_vision.point_tracker_node import PointTrackerNode

    node = ros.add(PointTrackerNode(context=ros.context, namespace="/eih"))
    rig = Rig(ros, "point_tracker_fault_probe")
    assert rig.connected()
    rig.pub_info.publish(_info())
    assert wait_for(lambda: node.expected_size == (640, 480), 10.0)
    views = [v.frame for v in plate_sequence(6, seed=3)]
    ref = PointTracker()  # a fresh tracker fed the good frames alone
    ns = [5 * NS]

    def good(i: int) -> None:
        ns[0] += FRAME_NS
        f = rig.send(_image(views[i % len(views)], ns[0]))
        want = ref.track(views[i % len(views)])
        assert f.status == ImageFeatures.TRACKING, f.reason
        np.testing.assert_array_equal(np.asarray(f.u), want.u)
        np.testing.assert_array_equal(np.asarray(f.v), want.v)

    good(0)
    count = [1]

    def check_error(img: Image, f: ImageFeatures) -> None:
        assert f.status == ImageFeatures.ERROR and f.reason, (f.status, f.reason)
        assert len(f.ids) == len(f.u) == len(f.v) == len(f.point_status) == 0
        assert _ns(f) == _ns(img)

    @FUZZ
    @given(
        img=st.one_of(
            messages(Image),
            messages(Image, {"encoding": st.sampled_from(["rgb8", "bgr8", "mono8", "mono16"])}),
        )
    )
    def bad_images(img) -> None:
        before = sum(node.rejected.values())
        check_error(img, rig.send(img))
        assert sum(node.rejected.values()) == before + 1
        good(count[0])
        count[0] += 1

    bad_images()
    # each field that can disagree: named in the reason and counted under it
    frame = views[0]
    cases = {
        "encoding": _image(frame, 1, encoding="yuyv"),
        "width": _image(np.ascontiguousarray(frame[:100, :100]), 2),  # not camera_info's
        "step": _image(frame, 3),
        "data": _image(frame, 4),
    }
    cases["step"].step = 100
    cases["data"].data = cases["data"].data[:-3]
    for field, img in cases.items():
        before = node.rejected[f"camera/image_raw.{field}"]
        f = rig.send(img)
        check_error(img, f)
        assert node.rejected[f"camera/image_raw.{field}"] == before + 1, (field, f.reason)
        good(count[0])
        count[0] += 1

    # camera_info: any; a good one after, and the track goes on as before
    @FUZZ
    @given(info=messages(CameraInfo))
    def bad_infos(info) -> None:
        rig.pub_info.publish(info)
        ns[0] += FRAME_NS
        f = rig.send(_image(views[0], ns[0]))
        assert f.status in (ImageFeatures.ERROR, ImageFeatures.TRACKING)
        assert _finite(x for x in f.u if f.status == ImageFeatures.ERROR)

    bad_infos()
    assert node.rejected["camera/camera_info.width"] > 0
    rig.pub_info.publish(_info())
    assert wait_for(lambda: node.expected_size == (640, 480), 5.0)
    ref = PointTracker()
    node.tracker.reset()  # (a frame of the new size during the fuzz restarted the track)
    for i in range(3):
        good(i)

    # a burst of bad frames: the node answers every frame it takes and tracks on after
    before = sum(node.rejected.values())
    for img in [messages(Image).example() for _ in range(20)] * (BURST // 20):
        rig.pub_img.publish(img)
    assert wait_for(lambda: sum(node.rejected.values()) > before, 10.0)
    settle(lambda: len(rig.feats))  # the whole burst answered before the good frames
    for i in range(3, 6):
        good(i)


# ------------------------------------------------------------------------------------ sim
@pytest.mark.node
@pytest.mark.timeout(120)
def test_sim_survives_hostile_velocity_commands_within_its_limits(ros) -> None:
    from test_eih_sim_node import A_DEFAULT, DT, JOINTS, Q_MAX, Q_MIN, Controller, _sim

    from visforce_sim.eyeinhand import VELOCITY_LIMITS

    v_max = np.asarray(VELOCITY_LIMITS)
    garbage = st.one_of(
        messages(JointVelocityCommand),
        messages(JointVelocityCommand, {"name": st.just(JOINTS)}),
        messages(
            JointVelocityCommand,
            {"name": st.just(JOINTS), "velocity": st.lists(bad_floats(), min_size=6, max_size=6)},
        ),
    )
    bad: list = []
    go = [0.3, -0.2, 0.2, 0.3, -0.3, 0.4]

    def script(k: int, js: JointState):
        if k < 20 or k >= 20 + len(bad):
            return go
        cmd = bad[k - 20]
        if k % 2:  # half of them answer the state itself: they are applied or rejected
            cmd.header.stamp = js.header.stamp
            return [cmd]
        return [cmd, _go(js)]  # the others answer no state: ignored, the good one applies

    def _go(js):
        from test_eih_sim_node import command

        c = command(go)
        c.header.stamp = js.header.stamp
        return c

    probe = ros.node("eih_sim_fault_probe")
    ctl = Controller(probe, script, 10)
    node = _sim(ros)
    from std_srvs.srv import Trigger

    reset = probe.create_client(Trigger, "/eih/sim/reset")
    assert reset.wait_for_service(10.0)
    ctl.wait()

    @settings(FUZZ, max_examples=4)
    @given(cmds=st.lists(garbage, min_size=60, max_size=60))
    def episode(cmds) -> None:
        bad[:] = cmds
        steps = 20 + len(bad) + 80
        fut = reset.call_async(Trigger.Request())
        ctl.restart(script, steps)
        assert wait_for(fut.done, 10.0)
        ctl.wait()
        q, v = ctl.array("position", steps), ctl.array("velocity", steps)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
        assert np.all(q >= Q_MIN - 1e-9) and np.all(q <= Q_MAX + 1e-9)
        assert np.all(np.abs(v) <= v_max + 1e-9)
        assert np.all(np.abs(np.diff(v, axis=0)) <= A_DEFAULT * DT + 1e-9), "acceleration"
        # good commands again: at speed within the ramp (nothing of the garbage stays)
        np.testing.assert_allclose(v[-1], go, rtol=0, atol=1e-9)

    episode()
    assert node.rejected["joint_velocity_cmd.header.stamp"] > 0
    assert node.rejected["joint_velocity_cmd.velocity"] > 0
    assert node.rejected["joint_velocity_cmd.name"] > 0
