"""Node tests of the sim: rates, stamps, watchdog, determinism, the renderer and its skips."""

from __future__ import annotations

import math
import os
import re
import signal
import threading
import time

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, JointState

from visforce_msgs.msg import ConstrainedGroundTruth, JointEffortCommand
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
SIM = "install/visforce_sim/lib/visforce_sim/sim"


class ScriptedController:
    """Answers each JointState of the sim with ``script(k, js)`` (a list of efforts, or a
    ready JointEffortCommand to send malformed ones; None = stay silent) for ``steps`` steps."""

    def __init__(self, node, script, steps: int) -> None:
        self.script, self.steps = script, steps
        self.states: list[JointState] = []
        self.done = threading.Event()
        self.pub = node.create_publisher(JointEffortCommand, "/joint_effort_cmd", RELIABLE)
        node.create_subscription(JointState, "/joint_states", self._on_state, RELIABLE)

    def _on_state(self, js: JointState) -> None:
        k = _stamp_ns(js) // 1_000_000  # the step this state is for (state 0 may come twice)
        if k < len(self.states) or k > self.steps:
            return
        self.states.append(js)
        if k >= self.steps:
            self.done.set()
            return
        out = self.script(k, js)
        if out is None:
            return
        if not isinstance(out, JointEffortCommand):
            out = JointEffortCommand(name=list(js.name), effort=[float(x) for x in out])
        out.header.stamp = js.header.stamp
        self.pub.publish(out)


def _start_sim(ros, root, *params: str):
    """The sim as a subprocess; a generous command timeout unless a test sets one, so that
    a loaded machine never turns a slow answer into a (run-changing) watchdog timeout."""
    args = [str(root / SIM), "--ros-args", "-p", "jr3.noise_enabled:=true"]
    args += ["-p", "lockstep.command_timeout_s:=10.0"]
    for p in params:
        args += ["-p", p]
    return ros.start(args)


def _wait_done(ros, ctl: ScriptedController, proc, timeout: float = 60.0) -> None:
    """Wait for the scripted run; on failure show what the sim said."""
    if not ctl.done.wait(timeout):
        ros.stop(proc)
        out = proc.stdout.read() if proc.stdout else ""
        raise AssertionError(
            f"sim stalled after {len(ctl.states)} states; sim said:\n{out[-4000:]}"
        )


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.node
@pytest.mark.timeout(90)
def test_lockstep_rates_and_image_stamps(ros, root) -> None:
    node = ros.node("rates_test")
    wrench = Collector(node, WrenchStamped, "/jr3/wrench", RELIABLE)
    images = Collector(node, Image, "/camera/image_raw", QoSProfile(depth=100))
    ctl = ScriptedController(node, lambda k, js: [0.0, 0.0], steps=300)
    proc = _start_sim(ros, root, "camera.enabled:=true")
    _wait_done(ros, ctl, proc)
    wait_for(lambda: len(images) >= 9, 10.0)
    stamps = [_stamp_ns(js) for js in ctl.states[:301]]
    assert stamps == [k * 1_000_000 for k in range(301)], "one state per 1 ms step"
    w = wrench.wait(301, 5.0)
    assert [_stamp_ns(m) for m in w[:301]] == stamps, "one wrench per step, same stamps"
    img_stamps = [_stamp_ns(m) // 1_000_000 for m in images.messages]
    steps = [b - a for a, b in zip(img_stamps, img_stamps[1:], strict=False)]
    assert img_stamps[0] == 0 and set(steps) <= {33, 34}, f"image steps {steps}"
    first = images.messages[0]
    assert (first.width, first.height, first.encoding) == (640, 480, "rgb8")
    assert len(first.data) == 640 * 480 * 3


def _render_processes(pid: int) -> list[int]:
    """The sim's multiprocessing children that render (not the resource tracker)."""
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as f:
            for child in f.read().split():
                with open(f"/proc/{child}/cmdline", "rb") as c:
                    if b"spawn_main" in c.read():
                        out.append(int(child))
    return out


@pytest.mark.node
@pytest.mark.timeout(90)
def test_renderer_survives_ctrl_c_and_its_death_only_drops_frames(ros, root) -> None:
    node = ros.node("renderer_test")
    images = Collector(node, Image, "/camera/image_raw", QoSProfile(depth=100))
    proc = _start_sim(ros, root, "camera.enabled:=true")
    renderer: list[int] = []

    def script(k: int, js) -> list[float]:
        if k == 20:
            renderer.extend(_render_processes(proc.pid))
            os.kill(renderer[0], signal.SIGINT)  # Ctrl-C reaches the group: ignored
        if k == 200:
            os.kill(renderer[0], signal.SIGKILL)  # a crash: frames are dropped, steps go on
        return [0.0, 0.0]

    ctl = ScriptedController(node, script, steps=400)
    _wait_done(ros, ctl, proc)
    assert len(renderer) == 1, "the sim has one render process"
    # every frame captured before the kill (30 Hz: steps 0, 34, 67, ...), SIGINT or not; none
    # after it
    stamps = [_stamp_ns(m) // 1_000_000 for m in images.wait(6, 10.0)]
    assert stamps == [0, 34, 67, 100, 134, 167], stamps
    assert proc.poll() is None, "the sim must keep running"
    ros.stop(proc)
    out = proc.stdout.read()
    assert "camera: frame dropped (render process gone" in out, out[-3000:]
    assert "fatal" not in out and "Traceback" not in out, out[-3000:]


@pytest.mark.node
@pytest.mark.timeout(90)
def test_watchdog_nan_wrong_length_and_silence(ros, root) -> None:
    node = ros.node("watchdog_test")
    gt = Collector(node, ConstrainedGroundTruth, "/sim/ground_truth", RELIABLE)

    def script(k: int, js: JointState):
        if k == 10:
            return [math.nan, 0.0]
        if k == 20:
            return [0.0, 0.0, 0.0]
        if k == 30:
            return JointEffortCommand(name=["elbow", "shoulder"], effort=[0.0, 0.0])
        if k == 40:
            return None  # silent controller: the sim must time out and carry on
        return [0.1, 0.0]

    ctl = ScriptedController(node, script, steps=200)
    _start_sim(
        ros,
        root,
        "camera.enabled:=false",
        "lockstep.command_timeout_s:=1.0",
        "publish_ground_truth:=true",
    )
    assert ctl.done.wait(60.0), f"sim stalled after {len(ctl.states)} states"
    msgs = gt.wait(201, 5.0)
    by_step = {_stamp_ns(m) // 1_000_000: m for m in msgs}
    # the state after step k reports the watchdog outcome of the command answering k
    assert by_step[11].watchdog_state == ConstrainedGroundTruth.WATCHDOG_REJECTED
    assert by_step[11].rejected_commands == 1
    assert by_step[21].rejected_commands == 2
    assert by_step[31].rejected_commands == 3
    assert by_step[41].watchdog_state == ConstrainedGroundTruth.WATCHDOG_TIMEOUT
    assert by_step[199].timeouts == 1, "one silence, one counted timeout event"
    assert by_step[199].watchdog_state == ConstrainedGroundTruth.WATCHDOG_OK, "resynced"
    assert by_step[12].watchdog_state == ConstrainedGroundTruth.WATCHDOG_OK
    # the safe torque is zero plus damping, never the rejected value
    assert all(math.isfinite(x) for x in by_step[11].tau_applied)


def _scripted_run(ros, root, seed: int) -> list[tuple]:
    node = ros.node(f"determinism_{seed}_{id(ros)}")
    ctl = ScriptedController(
        node, lambda k, js: [0.5 * math.sin(0.01 * k), -0.2 * math.cos(0.02 * k)], steps=400
    )
    proc = _start_sim(
        ros, root, f"seed:={seed}", "camera.enabled:=false", "lockstep.command_timeout_s:=10.0"
    )
    _wait_done(ros, ctl, proc)
    ros.stop(proc)
    return [(tuple(js.position), tuple(js.velocity), tuple(js.effort)) for js in ctl.states]


@pytest.mark.node
@pytest.mark.timeout(120)
def test_lockstep_is_deterministic(ros, root) -> None:
    a = _scripted_run(ros, root, seed=7)
    b = _scripted_run(ros, root, seed=7)
    assert len(a) == len(b) == 401
    assert a == b, "same seed and commands must give identical joint states"
    assert len({s[0] for s in a}) > 50, "the arm must actually move in this test"


@pytest.mark.node
@pytest.mark.timeout(90)
def test_reset_service_returns_to_initial_state(ros, root) -> None:
    from std_srvs.srv import Trigger

    node = ros.node("reset_test")
    ctl = ScriptedController(node, lambda k, js: [1.5, -0.5], steps=150)
    proc = _start_sim(ros, root, "camera.enabled:=false", "seed:=3")
    _wait_done(ros, ctl, proc)
    first, moved = ctl.states[0], ctl.states[150]
    assert tuple(moved.position) != tuple(first.position), "the push must move the arm"
    after = Collector(node, JointState, "/joint_states", RELIABLE)
    client = node.create_client(Trigger, "/sim/reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert wait_for(future.done, 10.0) and future.result().success
    states = after.wait(1, 10.0)
    fresh = [s for s in states if _stamp_ns(s) == 0]
    assert fresh, "after a reset the sim publishes state 0 again"
    assert tuple(fresh[0].position) == tuple(first.position)
    assert proc.poll() is None


@pytest.mark.node
@pytest.mark.timeout(90)
def test_lockstep_start_waits_for_the_listed_topics(ros, root) -> None:
    # a recorder-like subscriber on /sim/ground_truth must see the run from state 0
    node = ros.node("wait_topics_test")
    ctl = ScriptedController(node, lambda k, js: [0.0, 0.0], steps=50)
    proc = _start_sim(
        ros,
        root,
        "camera.enabled:=false",
        "lockstep.wait_for_topics:=/sim/ground_truth=1,bad_entry",
    )
    assert not wait_for(
        lambda: ctl.states, 2.0
    ), "the sim started before /sim/ground_truth had a subscriber"
    gt = Collector(node, ConstrainedGroundTruth, "/sim/ground_truth", RELIABLE)
    _wait_done(ros, ctl, proc)
    msgs = gt.wait(51, 5.0)
    assert [_stamp_ns(m) // 1_000_000 for m in msgs[:51]] == list(range(51))
    ros.stop(proc)
    out = proc.stdout.read()
    assert "lockstep.wait_for_topics: 'bad_entry' is not '/topic=N'; ignored" in out, out[-2000:]


@pytest.mark.node
@pytest.mark.timeout(60)
def test_realtime_start_waits_for_the_graph(ros, root) -> None:
    """On the wall clock too, the first step waits until the listed subscribers are matched,
    so a recorder started with the graph gets every state from state 0 on."""
    proc = _start_sim(
        ros,
        root,
        "clock_mode:=realtime",
        "camera.enabled:=false",
        "max_duration_s:=0.5",
        "lockstep.wait_for_topics:=/sim/ground_truth=1",
    )
    time.sleep(2.0)  # nobody listens yet: the sim must not run its 0.5 s now
    node = ros.node("realtime_probe")
    truth = Collector(node, ConstrainedGroundTruth, "/sim/ground_truth", RELIABLE)
    states = Collector(node, JointState, "/joint_states", RELIABLE)
    node.create_publisher(JointEffortCommand, "/joint_effort_cmd", RELIABLE)
    got = states.wait(501, 20.0)
    assert len(got) == 501, f"{len(got)} of the 501 states of 0.5 s (state 0 included)"
    assert len(truth.wait(501, 5.0)) == 501
    assert proc.poll() is None


class _FakeRenderer:
    """Stands in for the render process: ``busy`` frames in flight, jobs recorded."""

    def __init__(self, busy: int) -> None:
        self.busy, self.submitted, self.waited = busy, 0, 0

    def in_flight(self) -> int:
        return self.busy

    def submit(self, qpos):
        self.submitted += 1
        owner = self

        class Job:
            def result(self, timeout=None):
                owner.waited += 1
                owner.busy = 0
                return np.zeros((480, 640, 3), np.uint8)

            def done(self) -> bool:
                return False

        return Job()

    def close(self) -> None:
        pass


@pytest.mark.node
@pytest.mark.timeout(60)
@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_a_capture_while_the_renderer_is_busy(ros, clock) -> None:
    """camera.max_in_flight: at a capture with that many frames still rendering, realtime
    skips the frame (a queue would only add latency) and lockstep waits for the oldest."""
    from rclpy.parameter import Parameter

    from visforce_sim.sim_node import SimNode

    node = ros.add(
        SimNode(
            context=ros.context,
            parameter_overrides=[
                Parameter("clock_mode", value=clock),
                Parameter("camera.enabled", value=False),
                Parameter("camera.max_in_flight", value=1),
                # 50 ms: the frame of step 0 is still due (step 50) at the capture of step 34
                Parameter("camera.latency_s", value=0.05),
            ],
        )
    )
    fake = _FakeRenderer(busy=0)
    node._renderer = fake
    node._step(np.zeros(2))  # step 0 captures: nothing in flight, submitted
    assert (fake.submitted, node.frames_dropped) == (1, 0)
    fake.busy = 1  # that frame still renders at the next capture (step 34 at 30 Hz)
    while not node._is_capture_step(node._k):
        node._step(np.zeros(2))
    node._step(np.zeros(2))
    if clock == "realtime":
        assert (fake.submitted, fake.waited, node.frames_dropped) == (1, 0, 1)
    else:
        assert (fake.submitted, fake.waited, node.frames_dropped) == (2, 1, 0)


CONTAINER = "install/visforce_runtime/lib/visforce_runtime/container"


@pytest.mark.node
@pytest.mark.timeout(90)
def test_a_composed_realtime_station_stays_closed_loop_through_process_stalls(ros, root) -> None:
    """Sim and controller in one container on the wall clock; the whole process is stopped
    for 40 ms, six times. After each stall the late steps must still be answered one by one
    (the controller answers the sim's loop directly, in its thread), not run open on the held
    command into the 5 ms watchdog."""
    args = [str(root / CONTAINER), "--ros-args", "-r", "__node:=box"]
    args += ["-p", "components:=['visforce_sim::EchoController', 'visforce_sim::SimNode']"]
    for p in ("use_intra_process_comms:=true", "sim.clock_mode:=realtime",
              "sim.camera.enabled:=false", "sim.max_duration_s:=6.0", "sim.sched_priority:=0",
              "echo_controller.damping:=1.0"):  # fmt: skip
        args += ["-p", p]
    proc = ros.start(args)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    assert wait_for(lambda: any("t = 1.000 s" in line for line in lines), 40), "".join(lines)
    for _ in range(6):
        os.killpg(proc.pid, signal.SIGSTOP)
        time.sleep(0.04)
        os.killpg(proc.pid, signal.SIGCONT)
        time.sleep(0.25)
    assert wait_for(lambda: any("max_duration_s reached" in line for line in lines), 40)
    ros.stop(proc, signal.SIGINT, timeout=10.0)
    reader.join(timeout=5)
    out = "".join(lines)
    late = re.search(r"realtime step lateness over \d+ steps: .* max ([\d.]+) ms", out)
    assert late and float(late.group(1)) >= 30.0, out[-3000:]  # the stalls happened
    assert '"direct_answer": true' in out, out[-3000:]  # the loop called the controller
    assert "timeout: no valid command" not in out, out[-3000:]


@pytest.mark.node
@pytest.mark.timeout(90)
def test_a_composed_realtime_controller_answers_the_loop_directly_and_takes_requests(
    ros, root
) -> None:
    """Controller and sim in one container on the wall clock: the sim's loop calls the
    controller (``[sim] realtime:`` says ``direct_answer``), every state is answered and every
    answer and state message still leaves the process (an echo outside sees them); a gain set
    and ``controller/reset`` reach the core through the loop's mailbox while it runs, and the
    service answers."""
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_srvs.srv import Trigger

    from visforce_msgs.msg import VisualForceControllerState

    args = [str(root / CONTAINER), "--ros-args", "-r", "__node:=box"]
    args += ["-p", "components:=['visforce_control::ControllerNode', 'visforce_sim::SimNode']"]
    for p in ("sim.clock_mode:=realtime", "controller.clock_mode:=realtime",
              "sim.camera.enabled:=false", "sim.max_duration_s:=4.0", "sim.sched_priority:=0",
              "sim.lockstep.wait_for_subscribers:=2"):  # fmt: skip
        args += ["-p", p]
    node = ros.node("direct_probe")
    states = Collector(node, VisualForceControllerState, "/controller/state", RELIABLE)
    cmds = Collector(node, JointEffortCommand, "/joint_effort_cmd", RELIABLE)
    js = Collector(node, JointState, "/joint_states", RELIABLE)
    reset = node.create_client(Trigger, "/controller/reset")
    setp = node.create_client(SetParameters, "/controller/set_parameters")
    proc = ros.start(args)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    assert wait_for(lambda: any("t = 1.000 s" in line for line in lines), 40), "".join(lines)
    assert reset.wait_for_service(timeout_sec=10.0) and setp.wait_for_service(timeout_sec=10.0)
    value = ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[4.0, 0.5]
    )
    fut = setp.call_async(SetParameters.Request(parameters=[ParamMsg(name="K_d", value=value)]))
    assert wait_for(fut.done, 10.0) and fut.result().results[0].successful
    fut = reset.call_async(Trigger.Request())
    assert wait_for(fut.done, 10.0) and fut.result().success, fut.result()
    assert wait_for(lambda: any("max_duration_s reached" in line for line in lines), 40)
    ros.stop(proc, signal.SIGINT, timeout=10.0)
    reader.join(timeout=5)
    out = "".join(lines)
    m = re.search(r"\[sim\] realtime: (\{.*\})", out)
    assert m, out[-3000:]
    import json

    report = json.loads(m.group(1))
    assert report["direct_answer"] is True, report
    assert report["steps"] == 4001 and report["answers_due"] == 4000, report
    assert report["published"]["/joint_effort_cmd"] == 4001, report  # every state answered
    assert report["published"]["/controller/state"] == 4001, report
    assert "realtime loop stopped" not in out and "request to the loop failed" not in out
    assert "timeout: no valid command" not in out, out[-3000:]
    # what left the process reached a subscriber outside it
    assert wait_for(lambda: len(states) >= 3900 and len(cmds) >= 3900 and len(js) >= 3900, 10)
    assert {c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for c in cmds.messages} <= {
        s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in js.messages
    }  # each command answers a published state
