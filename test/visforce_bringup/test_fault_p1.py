"""Fault tests of the paper-1 nodes (sim, tracker, designer, controller, recorder): hostile
messages of every kind each subscribed topic's type allows (``fuzz.messages``: non-finite and
extreme values, wrong lengths and names, odd encodings and sizes, far past and future stamps,
bursts) into one node per test, built in-process and driven in lockstep by a rig that plays
the other nodes. After each: the node is alive and answers; what it publishes is finite and
bounded; the rejection is counted in its ``rejected`` Counter under "<topic>.<field>" (the
sim: its watchdog's ``rejected_commands``); and once good input returns the node gives what
a reference (the offline core, or a fresh node) gives for the same good input.

Topic -> test:
  /joint_states, /jr3/wrench, /tracker/features, /camera/camera_info,
  /trajectory/desired                     test_controller_survives_hostile_input_on_every_topic
  /trajectory/desired (regressions)       test_controller_nan_burst_and_far_samples_regressions
  /clock, /tracker/features, /controller/hold
                                          test_designer_survives_hostile_clock_features_and_hold
  /camera/image_raw, /camera/camera_info  test_tracker_reports_every_bad_frame_as_error
  /joint_effort_cmd                       test_sim_watchdog_rejects_hostile_torque_commands
  every topic (all:=true)                 test_recorder_records_every_hostile_message
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from fuzz import FUZZ as FUZZ_BASE
from fuzz import bad_floats, messages
from fuzz import finite as _finite
from fuzz import set_stamp as _stamp
from fuzz import stamp_ns as _ns
from geometry_msgs.msg import WrenchStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState

from visforce_msgs.msg import (
    ImageFeatures,
    JointEffortCommand,
    VisualForceControllerState,
    VisualForceTrajectory,
)
from visforce_runtime.testing import Collector, wait_for

NS = 1_000_000_000
MS = 1_000_000
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
FUZZ = settings(FUZZ_BASE, max_examples=20)
BURST = 300
Q0 = [-2.0866, 2.3787]
X0 = (230.0, 100.0)  # [px] the marker, and the desired point
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.NonInteractiveExampleWarning")


@pytest.fixture(autouse=True)
def _no_discovery(monkeypatch: pytest.MonkeyPatch) -> None:
    """No DDS discovery (before ``ros`` creates its context): the node and the rig share the
    context's one participant and match without it; no other run's node can talk to them."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")


def _time(ns: int):
    from builtin_interfaces.msg import Time

    sec, nsec = divmod(int(ns), NS)
    return Time(sec=sec, nanosec=nsec)


def far_offsets() -> st.SearchStrategy[int]:
    """Offsets [ns] from the run's time that are no stamp of it: a second or more away."""
    return st.one_of(
        st.sampled_from([-NS, NS + 1, 100 * NS, -100 * NS]),
        st.integers(-(10**6) * NS, -NS),
        st.integers(NS + 1, 10**6 * NS),
    )


# ----------------------------------------------------------------------------- controller
class ControllerRig:
    """Plays sim, designer and tracker for an in-process controller in lockstep, and runs a
    reference core (the offline VisualForceController) on the same good input: state k, its
    wrench and its desired sample, and a frame every 33 steps (announced one step ahead)."""

    def __init__(self, ros, **params) -> None:
        from visforce_control.constrained_control import VisualForceController
        from visforce_control.controller_node import ControllerNode

        values = {"vision_delay_s": 0.0, "sync_timeout_s": 0.4, "init_time_s": 0.05, **params}
        self.node = ros.add(
            ControllerNode(
                context=ros.context,
                parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
            )
        )
        self.cfg = self.node.ctrl.cfg
        self.ref = VisualForceController(self.cfg)
        probe = ros.node("controller_fault_probe")
        self.pub_js = probe.create_publisher(JointState, "/joint_states", RELIABLE)
        self.pub_w = probe.create_publisher(WrenchStamped, "/jr3/wrench", RELIABLE)
        self.pub_traj = probe.create_publisher(
            VisualForceTrajectory, "/trajectory/desired", RELIABLE
        )
        self.pub_info = probe.create_publisher(CameraInfo, "/camera/camera_info", RELIABLE)
        self.pub_feat = probe.create_publisher(ImageFeatures, "/tracker/features", RELIABLE)
        self.cmds = Collector(probe, JointEffortCommand, "/joint_effort_cmd", RELIABLE)
        self.states = Collector(probe, VisualForceControllerState, "/controller/state", RELIABLE)
        self.k = 0  # the next step
        self.lost = False  # the next frame's features are bad: the reference loses vision
        self.n_cmds = 0
        assert wait_for(
            lambda: self.pub_js.get_subscription_count() > 0
            and self.cmds.sub.get_publisher_count() > 0,
            10.0,
        )

    @property
    def last_ns(self) -> int:
        return (self.k - 1) * MS

    def wrench(self, k: int, fn: float | None = None) -> WrenchStamped:
        """The JR3 reading of step k: zero in INIT, then 2 N of wall force."""
        if fn is None:
            fn = 0.0 if k < 80 else 2.0
        w = WrenchStamped()
        _stamp(w, k * MS)
        c12 = Q0[0] + Q0[1]  # a wall force f_n along +x_b, read in the sensor frame
        w.wrench.force.x = -fn * math.cos(c12)
        w.wrench.force.y = fn * math.sin(c12)
        return w

    @staticmethod
    def sample(k: int, x=X0, v=(0.0, 0.0), a=(0.0, 0.0), lam=2.0, phase=3):
        tr = VisualForceTrajectory(phase=phase, x_sd=list(x), x_sd_dot=list(v))
        tr.x_sd_ddot, tr.lambda_d = list(a), lam
        _stamp(tr, k * MS)
        return tr

    def frame(self, k: int, feat: ImageFeatures | None = None) -> None:
        """Announce frame k and send its features (good unless ``feat``)."""
        info = CameraInfo()
        _stamp(info, k * MS)
        if feat is None:
            feat = ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[X0[0]], v=[X0[1]])
        _stamp(feat, k * MS)
        self.pub_info.publish(info)
        self.pub_feat.publish(feat)
        n = self.node
        assert wait_for(lambda: k * MS in n._expected and k * MS in n._features, 5.0), (
            f"frame {k}",
            n._expected,
            list(n._features),
            n._last_state_ns,
            n.rejected,
        )

    def step(self, traj=None, wrench=None, feat=None, timeout: float = 5.0):
        """Step k: wrench, desired sample, state; the command and state answering it. The
        reference core steps on the same input (``traj``/``wrench`` given: the node should
        refuse them; the reference gets what the node is to use instead)."""
        from visforce_control.constrained_control import Desired

        k = self.k
        good_w = self.wrench(k)
        w = good_w if wrench is None else wrench
        tr = self.sample(k) if traj is None else traj
        self.pub_w.publish(w)
        self.pub_traj.publish(tr)
        js = JointState(name=["joint1", "joint2"], position=Q0, velocity=[0.0, 0.0])
        _stamp(js, k * MS)
        self.pub_js.publish(js)
        cmd, state = self.answer(k, timeout)
        assert cmd is not None, f"no command for step {k}"
        # the reference: the node's lockstep shell over the offline core, which is given the
        # raw reading (the node gives it the last good one for a refused one: the same)
        f = w.wrench.force
        vals = [*tr.x_sd, *tr.x_sd_dot, *tr.x_sd_ddot, tr.lambda_d, tr.lambda_d_dot]
        if not _finite(vals) or tr.phase > 3:
            des = Desired.rejected("malformed")
        elif tr.phase == VisualForceTrajectory.PHASE_IDLE:
            des = None
        else:
            des = Desired.from_sample(tr)
        out = self.ref.step(k * MS / NS, np.asarray(Q0, float), np.array([f.x, f.y, f.z]), des)
        self.k += 1
        if k % 33 == 32:  # frame k + 1: announced now, used after step k + 1
            self.frame(k + 1, feat)
            self.lost = feat is not None
        if k % 33 == 0:
            if self.lost:
                self.ref.lose_vision()
            else:
                self.ref.vision(k * MS / NS, np.array(X0))
        np.testing.assert_array_equal(np.asarray(cmd.effort), out.tau, err_msg=f"step {k}")
        assert bool(state.hold_reason) == bool(out.hold_reason), (state.hold_reason, out)
        if not out.hold_reason.startswith("desired: non-finite"):  # (the node names it)
            assert state.hold_reason == out.hold_reason or "malformed" in state.hold_reason
        self.bounded(cmd, state)
        return cmd, state

    def answer(self, k: int, timeout: float):
        """The command and state stamped k, if they come within ``timeout``."""

        def find():
            with self.cmds._lock:
                cmds = self.cmds.messages[self.n_cmds :]
            for i, c in enumerate(cmds):
                if _ns(c) == k * MS:
                    return i
            return None

        if not wait_for(lambda: find() is not None, timeout, 0.0005):
            return None, None
        i = find()
        cmd = self.cmds.messages[self.n_cmds + i]
        self.n_cmds += i + 1
        assert wait_for(
            lambda: any(_ns(s) == k * MS for s in self.states.messages[-5:]), 5.0, 0.0005
        )
        state = next(s for s in reversed(self.states.messages) if _ns(s) == k * MS)
        return cmd, state

    def bounded(self, cmd, state) -> None:
        tau = np.asarray(cmd.effort)
        assert tau.shape == (2,) and np.all(np.isfinite(tau)), tau
        assert np.all(np.abs(tau) <= np.asarray(self.cfg.tau_limit)), tau
        assert list(cmd.name) == ["joint1", "joint2"]
        assert _finite(state.theta_hat) and _finite([state.delta_f, state.s_vf]), state
        assert _finite([*state.x_s, *state.s_vs, *state.q_dot_r]), state

    def steps(self, n: int, **kw) -> list:
        return [self.step(**kw) for _ in range(n)]


@pytest.mark.node
@pytest.mark.timeout(120)
def test_controller_survives_hostile_input_on_every_topic(ros) -> None:
    rig = ControllerRig(ros)
    node = rig.node
    rig.frame(0)
    rig.steps(150)  # INIT, free motion, contact: constrained
    _, state = rig.step()
    assert state.phase == VisualForceControllerState.PHASE_CONSTRAINED, state.phase
    assert state.hold_reason == ""

    # /joint_states: any content, at stamps that are not the run's next (stale, repeated, a
    # second or more ahead); the next good state is answered as the reference does
    window = st.one_of(
        st.sampled_from([0, -MS, NS + 1]), st.integers(-NS + 1, 0), st.integers(NS + 1, 10**4 * NS)
    )

    @FUZZ
    @given(
        js=st.one_of(
            messages(JointState),
            messages(JointState, {"name": st.just(["joint1", "joint2"])}),
            messages(JointState, {"name": st.just([]), "position": st.just(Q0)}),
            messages(
                JointState,
                {
                    "name": st.just(["joint1", "joint2"]),
                    "position": st.lists(bad_floats(), min_size=2, max_size=2),
                },
            ),
        ),
        dt=window,
    )
    def bad_states(js, dt) -> None:
        _stamp(js, rig.last_ns + dt)
        rig.pub_js.publish(js)
        rig.step()

    bad_states()
    for key in ("joint_states.position", "joint_states.header.stamp"):
        assert node.rejected[key] > 0, (key, node.rejected)
    # this step's own state NaN, or of other joints: not answered (the sim's watchdog acts)
    for key, js in (
        ("position", JointState(name=["joint1", "joint2"], position=[math.nan, 0.0])),
        ("name", JointState(name=["joint2", "joint1"], position=Q0)),
        ("name", JointState(name=["elbow", "shoulder"], position=Q0)),
    ):
        before = node.rejected[f"joint_states.{key}"]
        _stamp(js, rig.k * MS)
        rig.pub_js.publish(js)
        assert rig.answer(rig.k, 0.3) == (None, None)
        assert node.rejected[f"joint_states.{key}"] == before + 1, (key, node.rejected)
        rig.step()

    # /jr3/wrench: any content at any stamp, and this step's own reading non-finite or far
    # beyond the JR3's range: refused, the step goes ahead on the last good reading
    @FUZZ
    @given(
        w=st.one_of(
            messages(WrenchStamped),
            messages(WrenchStamped, {"header.stamp": st.builds(lambda: _time(rig.last_ns))}),
        )
    )
    def bad_wrenches(w) -> None:
        rig.pub_w.publish(w)
        rig.step()

    bad_wrenches()
    for fx in (math.nan, math.inf, 1e308, -1e6):
        before = node.rejected["jr3/wrench.wrench.force"]
        w = rig.wrench(rig.k)
        w.wrench.force.x = fx
        _, state = rig.step(wrench=w)
        assert node.rejected["jr3/wrench.wrench.force"] == before + 1, fx
        assert state.phase == VisualForceControllerState.PHASE_CONSTRAINED, state.phase
    rig.steps(3)

    # /trajectory/desired: anything as this step's sample: refused (held, with the reason)
    # or followed as the reference core does; the next good sample is followed at once
    @FUZZ
    @given(
        tr=st.one_of(
            messages(VisualForceTrajectory),
            messages(VisualForceTrajectory, {"phase": st.sampled_from([1, 2, 3, 4, 255])}),
        )
    )
    def bad_samples(tr) -> None:
        _stamp(tr, rig.k * MS)
        _, state = rig.step(traj=tr)
        if tr.phase in (1, 2, 3):
            assert state.hold_reason, "a hostile sample was followed"
        _, state = rig.step()
        assert state.hold_reason == "", state.hold_reason
        np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), X0, atol=1e-9)

    bad_samples()
    for phase, x in ((255, X0), (3, (math.nan, X0[1]))):  # each certain, whatever was drawn
        _, state = rig.step(traj=rig.sample(rig.k, x=x, phase=phase))
        assert state.hold_reason, state
        rig.step()
    for key in ("x_sd", "phase"):
        assert node.rejected[f"trajectory/desired.{key}"] > 0, (key, node.rejected)
    # the envelope, one field at a time: held at the last admitted sample, at rest
    cases = {
        "outside the 640x480 image": rig.sample(0, x=(700.0, 100.0)),
        "|x_sd_dot|": rig.sample(0, v=(400.0, 0.0)),
        "|x_sd_ddot|": rig.sample(0, a=(0.0, 6000.0)),
        "lambda_d -1.00 N": rig.sample(0, lam=-1.0),
        "lambda_d 50.00 N": rig.sample(0, lam=50.0),
        "jumped": rig.sample(0, x=(X0[0] + 20.0, X0[1])),
    }
    before = node.ctrl.rejected_desired
    for word, tr in cases.items():
        _stamp(tr, rig.k * MS)
        _, state = rig.step(traj=tr)
        assert word in state.hold_reason, (word, state.hold_reason)
        np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), X0, atol=1e-9)
        _, state = rig.step()
        assert state.hold_reason == "", state.hold_reason
    assert node.ctrl.rejected_desired == before + len(cases)
    assert state.rejected_inputs >= sum(node.rejected.values()) + len(cases)

    # /tracker/features: anything at any stamp (none of an announced frame): ignored; a bad
    # frame (non-finite, outside the image, unknown status): vision lost, HOLD, counted
    @FUZZ
    @given(
        f=st.one_of(
            messages(ImageFeatures),
            messages(
                ImageFeatures, {"status": st.just(0), "u": st.lists(bad_floats(), min_size=1)}
            ),
        ),
        dt=st.integers(-2 * NS, 2 * NS),
    )
    def bad_features(f, dt) -> None:
        t = rig.last_ns + dt
        if t > rig.last_ns and t % MS == 0:
            t += 1  # never an announced frame's stamp
        _stamp(f, t)
        rig.pub_feat.publish(f)
        rig.step()

    bad_features()
    while rig.k % 33 != 32:
        rig.step()
    for f in (
        ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[math.nan], v=[1.0]),
        ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[1e6], v=[100.0]),
        ImageFeatures(status=7, ids=[0], u=[X0[0]], v=[X0[1]]),
    ):
        before = sum(node.rejected[k] for k in ("tracker/features.u", "tracker/features.status"))
        rig.step(feat=f)  # announces the next frame, with these features
        _, state = rig.step()  # the frame is used after this step: the next one holds
        _, state = rig.step()
        assert state.phase == VisualForceControllerState.PHASE_HOLD, state.phase
        assert state.vision_stale
        after = sum(node.rejected[k] for k in ("tracker/features.u", "tracker/features.status"))
        assert after == before + 1
        while rig.k % 33 != 1:  # a good frame: the hold ends
            rig.step()
        _, state = rig.step()
        assert state.phase == VisualForceControllerState.PHASE_CONSTRAINED, state.phase
        while rig.k % 33 != 32:
            rig.step()

    # /camera/camera_info: announcements a second or more from the run are not waited for
    @FUZZ
    @given(info=messages(CameraInfo), dt=far_offsets())
    def bad_infos(info, dt) -> None:
        _stamp(info, rig.last_ns + dt)
        rig.pub_info.publish(info)
        rig.step(timeout=0.3)  # answered at once

    bad_infos()
    assert node.rejected["camera/camera_info.header.stamp"] > 0

    # bursts: hundreds of hostile messages on every topic at once, then the run goes on
    def burst(strategy, pub, far: bool) -> None:
        for m in [strategy.example() for _ in range(20)] * (BURST // 20):
            if far:
                _stamp(m, rig.last_ns + 5 * NS)
            pub.publish(m)

    burst(messages(JointState), rig.pub_js, True)
    burst(messages(WrenchStamped), rig.pub_w, False)
    burst(messages(VisualForceTrajectory), rig.pub_traj, False)
    burst(messages(ImageFeatures, {"header.stamp": st.just(_time(1))}), rig.pub_feat, False)
    burst(messages(CameraInfo), rig.pub_info, True)
    rig.steps(40, timeout=20.0)

    # a state a second or more in the past: a restarted sim, so the controller restarts; the
    # run's next states are a jump ahead of it: the second one confirms it, the controller
    # restarts there and answers as a fresh one does
    from visforce_control.constrained_control import VisualForceController

    js = JointState(name=["joint1", "joint2"], position=Q0)
    _stamp(js, rig.last_ns - NS)
    rig.pub_js.publish(js)
    assert wait_for(lambda: node._last_state_ns == rig.last_ns - NS, 5.0)
    assert rig.answer(rig.k - 1001, 2.0)[0] is not None  # (a command the sim ignores)
    js = JointState(name=["joint1", "joint2"], position=Q0)
    _stamp(js, rig.k * MS)
    rig.pub_js.publish(js)
    assert rig.answer(rig.k, 0.3) == (None, None), "a jump was taken at once"
    rig.k += 1
    rig.ref = VisualForceController(rig.cfg)
    rig.lost = False
    rig.steps(120)
    _, state = rig.step()  # (INIT zeroed the wall force into the bias: free motion)
    assert state.phase == VisualForceControllerState.PHASE_FREE and not state.hold_reason


@pytest.mark.node
@pytest.mark.timeout(60)
def test_controller_nan_burst_and_far_samples_regressions(ros) -> None:
    """(a) a 9 ms burst of NaN/Inf x_sd or x_sd_dot (the controller sent NaN for good
    before); (b) three samples at (5000, -5000) px: held, bounded, then followed again."""
    rig = ControllerRig(ros)
    node = rig.node
    rig.frame(0)
    rig.steps(150)
    lim = np.asarray(rig.cfg.tau_limit)
    for field, bad in (("x_sd", math.nan), ("x_sd_dot", math.inf), ("x_sd", -math.inf)):
        before = node.rejected[f"trajectory/desired.{field}"]
        for _ in range(9):
            tr = rig.sample(rig.k)
            getattr(tr, field)[1] = bad
            cmd, state = rig.step(traj=tr)
            assert f"trajectory/desired.{field}" in state.hold_reason, state.hold_reason
            np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), X0, atol=1e-9)
        assert node.rejected[f"trajectory/desired.{field}"] == before + 9
        for i in range(20):  # followed again at once, on a moving sample
            x = (X0[0] + 0.02 * i, X0[1])
            cmd, state = rig.step(traj=rig.sample(rig.k, x=x, v=(20.0, 0.0)))
            assert state.hold_reason == "", state.hold_reason
            np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), x, atol=1e-9)
        assert state.phase == VisualForceControllerState.PHASE_CONSTRAINED
        _, state = rig.steps(5)[-1]
    x_held = np.subtract(state.x_s, state.delta_x_s)
    for _ in range(3):
        cmd, state = rig.step(traj=rig.sample(rig.k, x=(5000.0, -5000.0)))
        assert "outside the 640x480 image" in state.hold_reason, state.hold_reason
        assert np.all(np.abs(cmd.effort) <= lim) and not any(state.tau_saturated)
        np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), x_held, atol=1e-9)
    for _ in range(10):
        cmd, state = rig.step()
        assert state.hold_reason == "" and state.phase == 3, state.hold_reason
        np.testing.assert_allclose(np.subtract(state.x_s, state.delta_x_s), X0, atol=1e-9)


# ------------------------------------------------------------------------------- designer
@pytest.mark.node
@pytest.mark.timeout(90)
def test_designer_survives_hostile_clock_features_and_hold(ros) -> None:
    from rclpy.qos import DurabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Bool

    from visforce_control.designer_node import DesignerNode, default_task_file
    from visforce_control.trajectory import Task

    designer = ros.add(
        DesignerNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("use_sim_time", value=True),  # (rclpy's TimeSource reads /clock too)
                Parameter("start_delay_s", value=0.002),
            ],
        )
    )
    probe = ros.node("designer_fault_probe")
    samples = Collector(probe, VisualForceTrajectory, "/trajectory/desired", RELIABLE)
    pub_clock = probe.create_publisher(Clock, "/clock", RELIABLE)
    pub_feat = probe.create_publisher(ImageFeatures, "/tracker/features", RELIABLE)
    hold_qos = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    pub_hold = probe.create_publisher(Bool, "/controller/hold", hold_qos)
    for pub in (pub_clock, pub_feat, pub_hold):
        assert wait_for(lambda p=pub: p.get_subscription_count() > 0, 10.0)
    assert wait_for(lambda: samples.sub.get_publisher_count() > 0, 10.0)
    with open(default_task_file(), encoding="utf-8") as f:
        ref = Task.from_yaml(f.read(), designer.limits()).bind(X0)  # what a fresh one runs
    w, h = designer.limits().camera.width, designer.limits().camera.height
    run = {"k": 0, "seen": 0, "t_task": None, "hold": False}

    def clock(ns: int) -> None:
        m = Clock()
        m.clock.sec, m.clock.nanosec = divmod(int(ns), NS)
        pub_clock.publish(m)

    def check(m: VisualForceTrajectory) -> None:
        vals = [*m.x_sd, *m.x_sd_dot, *m.x_sd_ddot, m.lambda_d, m.lambda_d_dot, m.t_task]
        assert _finite(vals), m
        assert 0.0 <= m.x_sd[0] <= w - 1 and 0.0 <= m.x_sd[1] <= h - 1, m.x_sd

    def tick(timeout: float = 5.0) -> VisualForceTrajectory | None:
        """The next 1 ms tick and its sample (None: not answered within ``timeout``); every
        sample since the last call is finite, in the image and the reference's at its t_task,
        and the task time never jumps: +1 ms a tick, 0 while holding."""
        run["k"] += 1
        k = run["k"]
        clock(k * MS)
        got = wait_for(lambda: any(_ns(m) == k * MS for m in samples.messages[-3:]), timeout)
        new = samples.messages[run["seen"] :]
        run["seen"] += len(new)
        for m in new:
            check(m)
            if m.phase != VisualForceTrajectory.PHASE_IDLE:
                want = ref.sample(m.t_task)
                assert tuple(m.x_sd) == tuple(want.x_sd), (m.t_task, m.x_sd, want.x_sd)
                assert m.lambda_d == want.lambda_d
                last = run["t_task"]
                if last is not None and _ns(m) == k * MS:
                    step = round((m.t_task - last) * 1e3, 6)
                    assert step == (0.0 if run["hold"] else 1.0) or step == 0.0, (last, m)
                run["t_task"] = m.t_task
        return next((m for m in reversed(new) if _ns(m) == k * MS), None) if got else None

    for _ in range(5):
        assert tick().phase == VisualForceTrajectory.PHASE_IDLE

    # /tracker/features before the task started: nothing hostile may start it elsewhere or
    # cancel it (a position outside the image made the pending task fail for good)
    outside = st.one_of(
        bad_floats().filter(lambda x: not (-0.5 <= x <= 640.0)),
        st.sampled_from([math.nan, 1e6, 1e308, -1.0]),
    )
    hostile_features = st.one_of(
        messages(ImageFeatures, {"status": st.integers(1, 255)}),
        messages(ImageFeatures, {"status": st.just(0), "u": st.lists(outside, min_size=1)}),
        messages(ImageFeatures, {"status": st.just(0), "u": st.just([X0[0]]),
                                 "v": st.lists(outside.filter(lambda x: not x <= 480),
                                               min_size=1)}),
    )  # fmt: skip

    @FUZZ
    @given(f=hostile_features)
    def bad_features(f) -> None:
        pub_feat.publish(f)
        m = tick()
        assert m.phase == VisualForceTrajectory.PHASE_IDLE and tuple(m.x_sd) == (0.0, 0.0)

    bad_features()
    for uv in ((1e6, 100.0), (230.0, 1e308), (700.0, 100.0), (230.0, 480.5), (math.nan, 1.0)):
        before = designer.rejected["tracker/features.u"]
        pub_feat.publish(ImageFeatures(status=0, ids=[0], u=[uv[0]], v=[uv[1]]))
        m = tick()
        assert m.phase == VisualForceTrajectory.PHASE_IDLE and tuple(m.x_sd) == (0.0, 0.0)
        assert designer.rejected["tracker/features.u"] == before + 1, uv
    assert designer.pending is not None and designer.start_requested, "the task was dropped"
    good = ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[X0[0]], v=[X0[1]])
    _stamp(good, run["k"] * MS)
    pub_feat.publish(good)
    assert wait_for(lambda: designer.traj is not None, 5.0), "the task did not start"
    ms = [tick() for _ in range(30)]
    assert ms[-1].phase == VisualForceTrajectory.PHASE_FREE and ms[-1].t_task > 0.02

    # the same while it runs: the task goes on as before
    @FUZZ
    @given(f=st.one_of(hostile_features, messages(ImageFeatures)))
    def bad_features_running(f) -> None:
        pub_feat.publish(f)
        assert tick().phase == VisualForceTrajectory.PHASE_FREE

    bad_features_running()

    # /clock: any content at stamps stale, repeated or a second or more off the run's: the
    # stale ones and lone jumps refused (counted), a second or more back taken as a restarted
    # clock (the task time stops); the next good ticks are answered, the task time never jumps
    @FUZZ
    @given(
        c=messages(Clock),
        dt=st.one_of(st.integers(-NS + 1, 0), far_offsets(), st.just(None)),
    )
    def bad_clocks(c, dt) -> None:
        if dt is not None:
            c.clock = _time(run["k"] * MS + dt)
        pub_clock.publish(c)
        if tick(timeout=0.5) is None:  # the good tick after a restarted clock is a jump
            assert tick() is not None, "the run's ticks were refused twice"

    bad_clocks()
    assert designer.rejected["clock.clock"] > 0

    # /controller/hold: any sequence; the task time stops exactly while it is true
    @settings(FUZZ, max_examples=10)
    @given(holds=st.lists(st.booleans(), min_size=1, max_size=30))
    def holds(holds) -> None:
        for x in holds:
            pub_hold.publish(Bool(data=x))
        assert wait_for(lambda: designer.hold == holds[-1], 5.0)
        run["hold"] = holds[-1]
        run["t_task"] = None
        tick()
        a, b = tick(), tick()
        assert round((b.t_task - a.t_task) * 1e3, 6) == (0.0 if holds[-1] else 1.0)
        if holds[-1]:
            assert tuple(b.x_sd_dot) == (0.0, 0.0) and b.lambda_d_dot == 0.0

    holds()
    pub_hold.publish(Bool(data=False))
    assert wait_for(lambda: not designer.hold, 5.0)
    run["hold"] = False

    # bursts: hundreds of hostile ticks (far off the run) and features at once
    for c in [messages(Clock).example() for _ in range(20)] * (BURST // 20):
        c.clock = _time(run["k"] * MS + 5 * NS)
        pub_clock.publish(c)
    for f in [hostile_features.example() for _ in range(20)] * (BURST // 20):
        pub_feat.publish(f)
    a = tick(timeout=10.0) or tick(timeout=10.0)  # (the burst's first is held as a jump)
    b = tick()
    assert a is not None and round((b.t_task - a.t_task) * 1e3, 6) == 1.0
    assert designer.traj is not None and designer.traj.start == X0


# -------------------------------------------------------------------------------- tracker
def _frame(ns: int, u: float, v: float = X0[1]):
    """A 640x480 rgb8 frame: grey, with the red marker at (u, v) px."""
    import cv2
    from sensor_msgs.msg import Image

    rgb = np.full((480, 640, 3), 60, np.uint8)
    cv2.circle(rgb, (int(round(u * 16)), int(round(v * 16))), 6 * 16, (230, 20, 20), -1, 8, 4)
    img = Image(height=480, width=640, encoding="rgb8", step=640 * 3, data=rgb.tobytes())
    _stamp(img, ns)
    return img, rgb


@pytest.mark.node
@pytest.mark.timeout(90)
def test_tracker_reports_every_bad_frame_as_error(ros) -> None:
    from sensor_msgs.msg import Image

    from visforce_vision.marker_tracker import MarkerTracker, TrackerConfig
    from visforce_vision.tracker_node import CONFIG_KEYS, TrackerNode

    node = ros.add(TrackerNode(context=ros.context))
    probe = ros.node("tracker_fault_probe")
    feats = Collector(probe, ImageFeatures, "/tracker/features", RELIABLE)
    qos = QoSProfile(depth=10)
    pub_img = probe.create_publisher(Image, "/camera/image_raw", qos)
    pub_info = probe.create_publisher(CameraInfo, "/camera/camera_info", qos)
    for pub in (pub_img, pub_info):
        assert wait_for(lambda p=pub: p.get_subscription_count() > 0, 10.0)
    assert wait_for(lambda: feats.sub.get_publisher_count() > 0, 10.0)
    good_info = CameraInfo(width=640, height=480)
    pub_info.publish(good_info)
    assert wait_for(lambda: node.camera_info is not None, 5.0)
    ref = MarkerTracker(TrackerConfig(**{k: node.p[k] for k in CONFIG_KEYS}))  # good frames
    run = {"ns": 0, "i": 0}

    def send(img, timeout: float = 5.0) -> ImageFeatures:
        n = _ns(img)
        pub_img.publish(img)
        assert wait_for(lambda: any(_ns(f) == n for f in feats.messages[-5:]), timeout), n
        return next(f for f in reversed(feats.messages) if _ns(f) == n)

    def good() -> ImageFeatures:
        run["ns"] += 33 * MS
        run["i"] += 1
        u = X0[0] + 3.0 * math.sin(0.3 * run["i"])  # a moving marker: the window follows
        img, rgb = _frame(run["ns"], u)
        f = send(img)
        want = ref.track_array(rgb)
        assert f.status == ImageFeatures.TRACKING, f.reason
        assert (f.u[0], f.v[0]) == (want.u, want.v) and abs(f.u[0] - u) < 0.2, (f.u, u)
        return f

    def error(img: Image) -> ImageFeatures:
        before = sum(node.rejected.values())
        f = send(img)
        assert f.status == ImageFeatures.ERROR and f.reason, (f.status, f.reason)
        assert len(f.ids) == len(f.u) == len(f.v) == 0 and _finite([f.quality])
        assert sum(node.rejected.values()) == before + 1
        return f

    good()

    # /camera/image_raw: anything; every frame answered ERROR with a reason, then tracked on
    @FUZZ
    @given(
        img=st.one_of(
            messages(Image),
            messages(Image, {"encoding": st.sampled_from(["rgb8", "bgr8", "mono8", "yuv"])}),
            messages(Image, {"width": st.just(640), "height": st.just(480)}),
        )
    )
    def bad_images(img) -> None:
        run["ns"] += 1
        _stamp(img, run["ns"])
        error(img)
        good()

    bad_images()
    # each field that can be wrong: named in the reason and counted under it
    _, rgb = _frame(0, X0[0])
    cases = {
        "width": Image(width=320, height=480, encoding="rgb8", step=960, data=b"\0" * 960 * 480),
        "encoding": Image(width=640, height=480, encoding="yuyv", step=1920, data=rgb.tobytes()),
        "step": Image(width=640, height=480, encoding="rgb8", step=100, data=rgb.tobytes()),
        "data": Image(width=640, height=480, encoding="rgb8", step=1920, data=rgb.tobytes()[:-3]),
    }
    for field, img in cases.items():
        before = node.rejected[f"camera/image_raw.{field}"]
        run["ns"] += 1
        _stamp(img, run["ns"])
        f = error(img)
        assert f.reason.startswith({"width": "size"}.get(field, field)), (field, f.reason)
        assert node.rejected[f"camera/image_raw.{field}"] == before + 1, (field, node.rejected)
        good()

    # /camera/camera_info: zero sizes ignored (counted); another size: its frames are ERROR
    # until the camera's calibration returns, and then tracked as before
    @FUZZ
    @given(info=messages(CameraInfo))
    def bad_infos(info) -> None:
        before = node.rejected["camera/camera_info.width"]

        def size():
            return node.camera_info.width, node.camera_info.height

        pub_info.publish(info)
        assert wait_for(
            lambda: size() == (info.width, info.height)
            or node.rejected["camera/camera_info.width"] > before,
            5.0,
        )
        run["ns"] += 33 * MS
        img, _ = _frame(run["ns"], X0[0])
        f = send(img)
        assert f.status in (ImageFeatures.ERROR, ImageFeatures.TRACKING) and _finite(f.u)
        pub_info.publish(good_info)
        assert wait_for(lambda: size() == (640, 480), 5.0)
        good()

    bad_infos()
    assert node.rejected["camera/camera_info.width"] > 0
    pub_info.publish(CameraInfo(width=0, height=480))
    pub_info.publish(CameraInfo(width=640, height=0))
    assert wait_for(lambda: node.rejected["camera/camera_info.width"] >= 2, 5.0)
    good()

    # a burst of hostile frames: every one taken is answered ERROR; then it tracks on
    n = len(feats)
    for img in [messages(Image).example() for _ in range(20)] * (BURST // 20):
        pub_img.publish(img)
    assert wait_for(lambda: len(feats) > n, 10.0)
    time.sleep(0.3)
    assert all(f.status == ImageFeatures.ERROR for f in feats.messages[n:])
    for _ in range(3):
        good()


# ------------------------------------------------------------------------------------ sim
class SimRig:
    """Answers each /joint_states of an in-process sim with ``script(k, js)``: a list of
    commands to send (a JointEffortCommand without a stamp gets the state's); records the
    first copy of every state and every ground truth by step."""

    def __init__(self, ros) -> None:
        import threading

        from std_srvs.srv import Trigger

        from visforce_msgs.msg import ConstrainedGroundTruth

        probe = ros.node("sim_fault_probe")
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.script, self.steps = (lambda k, js: [self.good(k)]), 0
        self.states: dict[int, JointState] = {}
        self.gt: dict[int, ConstrainedGroundTruth] = {}
        self.pub = probe.create_publisher(JointEffortCommand, "/joint_effort_cmd", RELIABLE)
        probe.create_subscription(
            ConstrainedGroundTruth, "/sim/ground_truth", self._on_gt, RELIABLE
        )
        probe.create_subscription(JointState, "/joint_states", self._on_state, RELIABLE)
        self.reset_cli = probe.create_client(Trigger, "/sim/reset")

    @staticmethod
    def good(k: int) -> JointEffortCommand:
        tau = [0.4 * math.sin(0.02 * k), -0.2 * math.cos(0.03 * k)]
        return JointEffortCommand(name=["joint1", "joint2"], effort=tau)

    def _on_gt(self, msg) -> None:
        with self.lock:
            self.gt.setdefault(_ns(msg) // MS, msg)

    def _on_state(self, js: JointState) -> None:
        k = _ns(js) // MS
        with self.lock:
            if k in self.states or k > self.steps:
                return
            self.states[k] = js
            script = self.script
        if k >= self.steps:
            self.done.set()
            return
        for cmd in script(k, js):
            if cmd.header.stamp.sec == 0 and cmd.header.stamp.nanosec == 0:
                cmd.header.stamp = js.header.stamp
            self.pub.publish(cmd)

    def episode(self, script, steps: int) -> tuple[np.ndarray, list]:
        """Reset the sim, run ``steps`` steps under ``script``; (positions, ground truth)."""
        from std_srvs.srv import Trigger

        with self.lock:
            self.script, self.steps = script, steps
            self.states, self.gt = {}, {}
            self.done.clear()
        fut = self.reset_cli.call_async(Trigger.Request())
        assert wait_for(fut.done, 10.0) and fut.result().success
        assert self.done.wait(30.0), f"the sim stalled after {len(self.states)} states"
        assert wait_for(lambda: len(self.gt) >= steps, 5.0)
        q = np.array([list(self.states[k].position) for k in range(steps + 1)])
        return q, [self.gt[k] for k in range(steps)]


@pytest.mark.node
@pytest.mark.timeout(90)
def test_sim_watchdog_rejects_hostile_torque_commands(ros) -> None:
    from visforce_msgs.msg import ConstrainedGroundTruth
    from visforce_sim.sim_node import SimNode

    node = ros.add(
        SimNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("camera.enabled", value=False),
                Parameter("lockstep.command_timeout_s", value=10.0),
            ],
        )
    )
    rig = SimRig(ros)
    assert rig.reset_cli.wait_for_service(10.0)
    steps, first, n_bad = 140, 20, 60
    ref_q, ref_gt = rig.episode(lambda k, js: [rig.good(k)], steps)  # good commands only
    lim = np.asarray(node.station.cfg.tau_limit)
    kd = np.asarray(node.p["safe.damping"])
    garbage = st.one_of(
        messages(JointEffortCommand),
        messages(JointEffortCommand, {"name": st.just(["joint1", "joint2"])}),
        messages(
            JointEffortCommand,
            {"name": st.just(["joint1", "joint2"]),
             "effort": st.lists(bad_floats(), min_size=2, max_size=2)},
        ),
        messages(JointEffortCommand, {"name": st.sampled_from([["joint2", "joint1"], ["a", "b"]]),
                                      "effort": st.just([0.1, 0.1])}),
    )  # fmt: skip

    def valid(cmd) -> tuple[np.ndarray | None, str]:
        """The watchdog's rule (visforce_sim.watchdog): exactly the robot's joints in its
        order, one finite effort each."""
        if list(cmd.name) != ["joint1", "joint2"]:
            return None, f"name {list(cmd.name)}"
        if len(cmd.effort) != 2 or not _finite(cmd.effort):
            return None, f"effort {list(cmd.effort)}"
        return np.asarray(cmd.effort, float), ""

    def bounded(q, gt) -> None:
        assert np.all(np.isfinite(q))
        for g in gt:
            assert _finite(g.q_dot) and _finite(g.tau_applied) and _finite([g.normal_force])
            assert np.all(np.abs(g.tau_applied) <= lim + 1e-12), g.tau_applied

    # commands that answer no state (stamped otherwise), before each good one: ignored, the
    # run is the good run to the bit
    @settings(FUZZ, max_examples=3)
    @given(cmds=st.lists(garbage, min_size=n_bad, max_size=n_bad))
    def ignored(cmds) -> None:
        def script(k, js):
            if not first <= k < first + n_bad:
                return [rig.good(k)]
            c = cmds[k - first]
            if _ns(c) in (0, _ns(js)):
                _stamp(c, _ns(js) + 1)  # never this state's stamp
            return [c, rig.good(k)]

        q, gt = rig.episode(script, steps)
        np.testing.assert_array_equal(q, ref_q)
        assert gt[-1].rejected_commands == 0 and gt[-1].timeouts == 0

    ignored()

    # commands that answer the state: applied (saturated) if well formed, else rejected with
    # the safe torque (-k_d q_dot) and counted; the good ones after apply as sent
    @settings(FUZZ, max_examples=4)
    @given(cmds=st.lists(garbage, min_size=n_bad, max_size=n_bad))
    def answered(cmds) -> None:
        for c in cmds:
            _stamp(c, 0)  # (gets the state's stamp)
        q, gt = rig.episode(
            lambda k, js: [cmds[k - first] if first <= k < first + n_bad else rig.good(k)],
            steps,
        )
        bounded(q, gt)
        bad = 0
        for k in range(first, first + n_bad):
            eff, why = valid(cmds[k - first])
            g, prev = gt[k + 1], gt[k]
            if eff is None:
                bad += 1
                assert g.watchdog_state == ConstrainedGroundTruth.WATCHDOG_REJECTED, why
                safe = np.clip(-kd * np.asarray(prev.q_dot), -lim, lim)
                np.testing.assert_allclose(g.tau_applied, safe, rtol=0, atol=1e-9)
            else:
                assert g.watchdog_state == ConstrainedGroundTruth.WATCHDOG_OK
                np.testing.assert_allclose(g.tau_applied, np.clip(eff, -lim, lim), atol=1e-9)
            assert g.rejected_commands == bad, (k, g.rejected_commands, bad)
        for g in gt[first + n_bad + 1 :]:
            assert g.watchdog_state == ConstrainedGroundTruth.WATCHDOG_OK
            k = _ns(g) // MS - 1
            np.testing.assert_allclose(g.tau_applied, rig.good(k).effort, atol=1e-12)
        assert gt[-1].rejected_commands == bad > 0 and gt[-1].timeouts == 0

    answered()

    # a burst: hundreds of commands (none answering a state), then the good one
    burst = [garbage.example() for _ in range(20)] * (BURST // 20)
    for c in burst:
        _stamp(c, 10 * NS)
    q, gt = rig.episode(lambda k, js: (burst if k == 30 else []) + [rig.good(k)], steps)
    np.testing.assert_array_equal(q, ref_q)
    # and a burst answering one state: the first one counts, the rest are ignored
    for c in burst:
        _stamp(c, 0)
    q, gt = rig.episode(lambda k, js: burst if k == 30 else [rig.good(k)], steps)
    bounded(q, gt)
    eff, _ = valid(burst[0])
    assert gt[-1].rejected_commands == (0 if eff is not None else 1)
    assert gt[40].watchdog_state == ConstrainedGroundTruth.WATCHDOG_OK


# ------------------------------------------------------------------------------- recorder
@pytest.mark.node
@pytest.mark.timeout(90)
def test_recorder_records_every_hostile_message(ros, tmp_path) -> None:
    from collections import Counter

    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image
    from std_msgs.msg import Bool

    from visforce_cli import bagio
    from visforce_cli.recorder_node import Recorder
    from visforce_msgs.msg import ConstrainedGroundTruth

    topics = {  # every topic of the paper-1 graph, with its type
        "/clock": Clock,
        "/joint_states": JointState,
        "/jr3/wrench": WrenchStamped,
        "/sim/ground_truth": ConstrainedGroundTruth,
        "/camera/image_raw": Image,
        "/camera/camera_info": CameraInfo,
        "/tracker/features": ImageFeatures,
        "/trajectory/desired": VisualForceTrajectory,
        "/controller/state": VisualForceControllerState,
        "/controller/hold": Bool,
        "/joint_effort_cmd": JointEffortCommand,
    }
    probe = ros.node("recorder_fault_probe")
    pubs = {t: probe.create_publisher(c, t, RELIABLE) for t, c in topics.items()}
    bag = tmp_path / "bag"
    recorder = ros.add(
        Recorder(
            context=ros.context,
            parameter_overrides=[
                Parameter("all", value=True),
                Parameter("output", value=str(bag)),
                Parameter("use_sim_time", value=True),  # as in the graph: /clock drives it
            ],
        )
    )
    assert wait_for(lambda: set(topics) <= set(recorder._subs), 10.0), set(recorder._subs)
    assert wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 10.0)
    sent: dict[str, list[bytes]] = {t: [] for t in topics}

    def send(topic: str, msg) -> None:
        sent[topic].append(serialize_message(msg))
        pubs[topic].publish(msg)

    def recorded() -> dict[str, int]:
        return dict(recorder.writer.message_counts)

    def alive() -> None:
        """A good message on every topic is recorded (the node still runs)."""
        for t, cls in topics.items():
            send(t, cls())
        want = {t: len(v) for t, v in sent.items()}
        assert wait_for(lambda: all(recorded().get(t, 0) >= n for t, n in want.items()), 10.0), (
            recorded(),
            want,
        )

    @settings(FUZZ, max_examples=15)
    @given(data=st.data())
    def hostile(data) -> None:
        for t, cls in topics.items():
            send(t, data.draw(messages(cls, max_len=20), label=t))
        alive()

    hostile()
    # bursts: hundreds at once on every topic (images: within the recorder's image queue,
    # LARGE_DEPTH, which by design keeps the last 200 of a stalled camera)
    from visforce_cli.recorder_node import LARGE_DEPTH

    for t, cls in topics.items():
        n = min(BURST, LARGE_DEPTH * 3 // 4) if cls is Image else BURST
        for m in [messages(cls, max_len=10).example() for _ in range(10)] * (n // 10):
            send(t, m)
    alive()
    recorder.close()
    got: dict[str, list[bytes]] = {t: [] for t in topics}
    for m in bagio.open_bag(bag).messages():
        got[m.topic].append(m.data)
    for t, cls in topics.items():  # (by value: CDR padding bytes are not the message's)

        def values(raws, cls=cls):
            return Counter(repr(deserialize_message(r, cls)) for r in raws)

        assert values(got[t]) == values(sent[t]), (t, len(got[t]), len(sent[t]))
