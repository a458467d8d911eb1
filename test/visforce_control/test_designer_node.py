"""Node tests of the trajectory designer: one sample per /clock tick with its stamp, the task
clock starting at the first tracked frame's capture stamp + start_delay_s, HOLD freezing it,
the load_task service, and a bad task file at start (the installed console script)."""

from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

from visforce_msgs.msg import ImageFeatures, VisualForceTrajectory
from visforce_msgs.srv import LoadTask
from visforce_runtime.testing import Collector, wait_for

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
DESIGNER = "install/visforce_control/lib/visforce_control/designer"
PT = VisualForceTrajectory

GOOD = """
task:
  name: {name}
  surface: {{v_px: 136.0}}
  start: {start}
  segments:
    - {{name: down, type: free, duration_s: 1.0, to: [230.0, 136.0]}}
    - {{name: press, type: constrained, duration_s: 1.0, to: [260.0, 136.0], force_N: [0, 2]}}
"""
BAD = """
task:
  name: bad
  segments:
    - {type: free, duration_s: 1.0, to: [700.0, 100.0]}
"""


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _designer(ros, **params):
    from visforce_control.designer_node import DesignerNode

    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(DesignerNode(context=ros.context, parameter_overrides=overrides))


def _call(node, req: LoadTask.Request, timeout: float = 10.0) -> LoadTask.Response:
    client = node.create_client(LoadTask, "/designer/load_task")
    assert client.wait_for_service(timeout_sec=timeout), "no /designer/load_task service"
    future = client.call_async(req)
    assert wait_for(future.done, timeout), "load_task did not answer"
    return future.result()


class FakeClock:
    """Publishes /clock one 1 ms tick at a time and waits for the designer's sample."""

    def __init__(self, node, samples: Collector) -> None:
        self.pub = node.create_publisher(Clock, "/clock", RELIABLE)
        self.samples = samples
        self.k = 0

    def tick(self, n: int = 1) -> list[VisualForceTrajectory]:
        out = []
        for _ in range(n):
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(self.k * 1_000_000, 1_000_000_000)
            before = len(self.samples)
            self.pub.publish(msg)
            self.k += 1
            got = self.samples.wait(before + 1, 5.0)
            assert len(got) == before + 1, f"tick {self.k - 1}: {len(got) - before} samples"
            out.append(got[-1])
        return out


def _sim_time_designer(ros, name: str, **params):
    """A sim-time designer (the installed paper task) and a probe node that drives its
    /clock and /tracker/features and collects its samples, all matched."""
    node = ros.node(name)
    samples = Collector(node, PT, "/trajectory/desired", RELIABLE)
    clock = FakeClock(node, samples)
    features = node.create_publisher(ImageFeatures, "/tracker/features", QoSProfile(depth=10))
    designer = _designer(ros, use_sim_time=True, **params)
    assert wait_for(lambda: clock.pub.get_subscription_count() >= 1, 10.0)
    assert wait_for(lambda: features.get_subscription_count() >= 1, 10.0)
    assert wait_for(lambda: samples.sub.get_publisher_count() >= 1, 10.0)
    return node, samples, clock, features, designer


@pytest.mark.node
@pytest.mark.timeout(60)
def test_one_sample_per_clock_tick_start_on_features_and_hold(ros) -> None:
    node, samples, clock, features, designer = _sim_time_designer(ros, "designer_test")
    hold_qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    state = node.create_publisher(Bool, "/controller/hold", hold_qos)
    assert wait_for(lambda: state.get_subscription_count() >= 1, 10.0)

    # no tracked position yet: IDLE samples at (0, 0), one per tick, stamped with the tick
    idle = clock.tick(5)
    assert [_ns(m.header.stamp) for m in idle] == [k * 1_000_000 for k in range(5)]
    assert all(m.phase == PT.PHASE_IDLE and tuple(m.x_sd) == (0.0, 0.0) for m in idle)

    lost = ImageFeatures(status=ImageFeatures.LOST)
    features.publish(lost)
    tracked = ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[230.0], v=[100.0])
    tracked.header.stamp.nanosec = 3_000_000  # captured at 3 ms: t_task = 0 at 3 + 31 ms
    features.publish(tracked)
    assert wait_for(lambda: designer.traj is not None, 5.0), "task did not start on features"
    waiting = clock.tick(29)  # 5..33 ms: IDLE at the start point, whenever the frame arrived
    assert all(m.phase == PT.PHASE_IDLE and tuple(m.x_sd) == (230.0, 100.0) for m in waiting)
    run = clock.tick(100)
    assert [_ns(m.header.stamp) for m in run] == [k * 1_000_000 for k in range(34, 134)]
    assert run[0].phase == PT.PHASE_FREE and run[0].t_task == 0.0
    assert tuple(run[0].x_sd) == (230.0, 100.0) and run[0].task_name == "paper_constrained"
    assert [round(m.t_task * 1e3, 9) for m in run] == list(range(100))
    assert run[-1].x_sd[1] > 100.0 and run[-1].x_sd_dot[1] > 0.0  # moving down

    # the controller holds: the task time stops, the rates are zero, the stamps go on
    state.publish(Bool(data=True))
    assert wait_for(lambda: designer.hold, 5.0)
    held = clock.tick(30)
    assert {m.t_task for m in held} == {run[-1].t_task}
    assert all(tuple(m.x_sd) == tuple(held[0].x_sd) and tuple(m.x_sd_dot) == (0, 0) for m in held)
    assert [_ns(m.header.stamp) for m in held] == [k * 1_000_000 for k in range(134, 164)]
    state.publish(Bool(data=False))
    assert wait_for(lambda: not designer.hold, 5.0)
    resumed = clock.tick(10)
    t_held = run[-1].t_task
    assert [round((m.t_task - t_held) * 1e3, 6) for m in resumed] == list(range(1, 11))
    assert resumed[0].x_sd_dot[1] > 0.0
    time.sleep(0.2)
    assert len(samples) == 174, "exactly one sample per clock message"


@pytest.mark.node
@pytest.mark.timeout(60)
def test_load_task_service_accepts_good_rejects_bad(ros, tmp_path) -> None:
    task_file = tmp_path / "first.yaml"
    task_file.write_text(GOOD.format(name="first", start="[230.0, 110.0]"))
    node = ros.node("designer_srv_test")
    samples = Collector(node, PT, "/trajectory/desired", RELIABLE)
    designer = _designer(ros, task_file=str(task_file), rate_hz=200.0)
    first = samples.wait(5, 10.0)[-1]
    assert first.task_name == "first" and first.phase == PT.PHASE_FREE

    bad = _call(node, LoadTask.Request(yaml=BAD, start=True))
    assert not bad.ok and bad.message.startswith("task.segments[0].to: (700.0, 100.0)"), bad
    bad = _call(node, LoadTask.Request(yaml="task: {name: x, segments: [{type: fly}]}"))
    assert not bad.ok and "task.segments[0]" in bad.message, bad
    n = len(samples)
    assert samples.wait(n + 5, 5.0)[-1].task_name == "first", "the running task carries on"

    # start=false: validated and pending, the running task carries on; yaml='' starts it
    pending = _call(node, LoadTask.Request(yaml=GOOD.format(name="second", start="current")))
    assert pending.ok and "pending" in pending.message, pending
    n = len(samples)
    assert samples.wait(n + 5, 5.0)[-1].task_name == "first"
    # start: current, but no /tracker/features yet: it waits (IDLE) for the first position
    started = _call(node, LoadTask.Request(yaml="", start=True))
    assert started.ok and "waiting" in started.message, started
    n = len(samples)
    assert samples.wait(n + 5, 5.0)[-1].phase == PT.PHASE_IDLE

    # limits are live parameters: a margin leaving no workspace is refused, a lower force
    # limit rejects the next task naming the force field
    (res,) = designer.set_parameters([Parameter("limits.reach_margin_m", value=0.5)])
    assert not res.successful and "leaves no workspace" in res.reason, res
    (res,) = designer.set_parameters([Parameter("limits.force_max_N", value=1.0)])
    assert res.successful, res
    low = _call(node, LoadTask.Request(yaml=GOOD.format(name="x", start="current")))
    assert not low.ok and low.message.startswith("task.segments[1].force_N[1]: 2.0 N"), low
    designer.set_parameters([Parameter("limits.force_max_N", value=15.0)])

    good = _call(
        node, LoadTask.Request(yaml=GOOD.format(name="third", start="[240, 120]"), start=True)
    )
    assert good.ok and "started" in good.message, good
    n = len(samples)
    s = samples.wait(n + 5, 5.0)[-1]
    assert s.task_name == "third" and s.phase == PT.PHASE_FREE and s.t_task < 0.5


@pytest.mark.node
@pytest.mark.timeout(60)
def test_bad_task_file_logs_file_and_field_stays_idle(ros, root, tmp_path) -> None:
    task_file = tmp_path / "broken.yaml"
    task_file.write_text(BAD)
    node = ros.node("designer_file_test")
    samples = Collector(node, PT, "/trajectory/desired", RELIABLE)
    proc = ros.start(
        [
            str(root / DESIGNER),
            "--ros-args",
            "--params-file",
            str(root / "config" / "designer.yaml"),
            "-p",
            f"task_file:={task_file}",
            "-p",
            "rate_hz:=100.0",
        ]
    )
    got = samples.wait(3, 20.0)
    assert len(got) >= 3 and all(m.phase == PT.PHASE_IDLE for m in got)
    assert proc.poll() is None, "the node keeps running"
    ok = _call(
        node, LoadTask.Request(yaml=GOOD.format(name="fixed", start="[230, 100]"), start=True)
    )
    assert ok.ok, ok
    n = len(samples)
    assert samples.wait(n + 3, 5.0)[-1].task_name == "fixed"
    assert ros.stop(proc) == 0
    out = proc.stdout.read()
    assert f"task_file {task_file}: task.segments[0].to: (700.0, 100.0) is outside" in out, out


@pytest.mark.node
@pytest.mark.timeout(60)
def test_a_late_first_frame_starts_the_task_at_the_next_tick(ros) -> None:
    _, _, clock, features, designer = _sim_time_designer(ros, "designer_late", start_delay_s=0.002)
    clock.tick(10)  # 0..9 ms; the frame captured at 1 ms was due at 3 ms
    tracked = ImageFeatures(status=ImageFeatures.TRACKING, ids=[0], u=[230.0], v=[100.0])
    tracked.header.stamp.nanosec = 1_000_000
    features.publish(tracked)
    assert wait_for(lambda: designer.traj is not None, 5.0)
    run = clock.tick(3)  # no jump along the path: t_task = 0 at the next tick
    assert [m.phase for m in run] == [PT.PHASE_FREE] * 3
    assert [round(m.t_task * 1e3, 9) for m in run] == [0, 1, 2]
