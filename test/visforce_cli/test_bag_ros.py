"""`visforce bag record | play` with real nodes: byte-for-byte round trip, SIGKILL, player
options and the recorder node's parameters (issue 5)."""

from __future__ import annotations

import array
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import String

from visforce_cli import bagio
from visforce_msgs.msg import ImageFeatures
from visforce_runtime.testing import RosTestEnv, wait_for

CLI = [sys.executable, "-m", "visforce_cli.cli"]
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
LATCHED_DEEP = QoSProfile(
    depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class RawCollector:
    """Keeps the serialized bytes of every message received on a topic. Each callback also
    takes whatever else is queued, so a busy test process keeps up with 1 kHz streams."""

    def __init__(self, node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.data: list[bytes] = []
        self._lock = threading.Lock()
        self._type = msg_type
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos, raw=True)

    def _cb(self, data: bytes) -> None:
        batch = [bytes(data)]
        while True:
            with self.sub.handle:
                taken = self.sub.handle.take_message(self._type, True)
            if taken is None:
                break
            batch.append(bytes(taken[0]))
        with self._lock:
            self.data.extend(batch)

    def __len__(self) -> int:
        with self._lock:
            return len(self.data)


def start_recorder(ros: RosTestEnv, out: Path, *args: str) -> subprocess.Popen:
    return ros.start(CLI + ["bag", "record", "-o", str(out), *args])


def wait_matched(pubs, timeout: float = 20.0) -> None:
    ok = wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout)
    assert ok, "the recorder did not subscribe in time"
    time.sleep(1.0)  # the reader side of the reliable match may lag the writer side


def wait_acked(pubs) -> None:
    """Every published sample reached the recorder's DDS reader (large images go out on the
    participant's one sending thread, so small samples may queue behind them)."""
    for p in pubs:
        assert p.wait_for_all_acked(Duration(seconds=15.0))


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT) -> tuple[int, str]:
    code = RosTestEnv.stop(proc, sig, timeout=15.0)
    return code, proc.stdout.read() if proc.stdout else ""


# --------------------------------------------------------------------------------------------


@pytest.mark.node
@pytest.mark.timeout(90)
def test_round_trip_byte_for_byte(ros: RosTestEnv, tmp_path: Path) -> None:
    """Custom type, 640x480 images, /clock and 1 kHz wrench: record, play, compare bytes."""
    node = ros.node("bag_source")
    pubs = {
        "/clock": node.create_publisher(Clock, "/clock", RELIABLE),
        "/jr3/wrench": node.create_publisher(WrenchStamped, "/jr3/wrench", RELIABLE),
        "/camera/image_raw": node.create_publisher(Image, "/camera/image_raw", RELIABLE),
        "/tracker/features": node.create_publisher(ImageFeatures, "/tracker/features", RELIABLE),
        "/latched": node.create_publisher(String, "/latched", LATCHED),
    }
    types = {
        "/clock": Clock,
        "/jr3/wrench": WrenchStamped,
        "/camera/image_raw": Image,
        "/tracker/features": ImageFeatures,
        "/latched": String,
    }
    sent: dict[str, list[bytes]] = {t: [] for t in pubs}
    latched = serialize_message(String(data="latched before the recorder started"))
    pubs["/latched"].publish(latched)
    sent["/latched"].append(latched)

    bag_dir = tmp_path / "bag"
    rec = start_recorder(ros, bag_dir, *pubs)
    wait_matched(pubs.values())

    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, 640 * 480 * 3, dtype=np.uint8).tobytes() for _ in range(3)]
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < 1.5:
        t = time.time_ns()
        w = WrenchStamped()
        w.header.stamp = stamp(t)
        w.wrench.force.z = float(i)
        for topic, msg in (("/clock", Clock(clock=stamp(t))), ("/jr3/wrench", w)):
            raw = serialize_message(msg)
            pubs[topic].publish(raw)
            sent[topic].append(raw)
        if i % 33 == 0:
            img = Image(height=480, width=640, encoding="rgb8", step=1920)
            img.header.stamp = stamp(t)
            img.data = array.array("B", frames[(i // 33) % 3])
            f = ImageFeatures(ids=[1], u=[230.0 + i], v=[136.0], quality=1.0)
            f.header.stamp = stamp(t)
            for topic, msg in (("/camera/image_raw", img), ("/tracker/features", f)):
                raw = serialize_message(msg)
                pubs[topic].publish(raw)
                sent[topic].append(raw)
        i += 1
        time.sleep(max(0.0, start + i * 0.001 - time.monotonic()))
    wait_acked(pubs.values())
    time.sleep(0.5)
    code, out = stop(rec)
    assert code == 0, out
    assert re.search(r"wrote \d+ messages on 5 topics", out), out

    bag = bagio.open_bag(bag_dir)
    assert not bag.truncated_files
    counts = {t: info.message_count for t, info in bag.topics.items()}
    recorded = {t: [] for t in pubs}
    for m in bag.messages():
        recorded[m.topic].append(m.data)
    missing = {t: [k for k, d in enumerate(sent[t]) if d not in set(recorded[t])] for t in pubs}
    assert counts == {t: len(v) for t, v in sent.items()}, f"{out}\nmissing: {missing}"
    assert recorded == sent  # byte for byte, in order
    qos = {t: info.offered_qos_profiles[0] for t, info in bag.topics.items()}
    assert qos["/latched"]["durability"] == "transient_local"
    assert qos["/jr3/wrench"]["reliability"] == "reliable"

    # play it back into fresh subscribers
    for p in pubs.values():
        node.destroy_publisher(p)
    # the recording-phase writers must be gone before the sink subscribes: a transient-local
    # sink would otherwise also get the old /latched writer's sample (a duplicate)
    assert wait_for(lambda: all(node.count_publishers(t) == 0 for t in pubs), 10.0)
    sink = ros.node("bag_sink")
    got = {
        t: RawCollector(sink, types[t], t, LATCHED if t == "/latched" else RELIABLE) for t in pubs
    }
    play = ros.start(CLI + ["bag", "play", str(bag_dir), "--wait-for-subscribers", "20"])
    play.wait(timeout=40)
    out = play.stdout.read()
    assert play.returncode == 0, out
    assert f"published {sum(counts.values())} messages" in out
    wait_for(lambda: all(len(got[t]) >= len(sent[t]) for t in pubs), 10.0)
    for t in pubs:
        lost = [k for k, d in enumerate(sent[t]) if d not in set(got[t].data)]
        assert got[t].data == sent[t], f"{t}: {len(got[t].data)} of {len(sent[t])}, lost {lost}"
    last = deserialize_message(got["/jr3/wrench"].data[-1], WrenchStamped)
    assert last.wrench.force.z == float(len(sent["/jr3/wrench"]) - 1)


@pytest.mark.node
@pytest.mark.timeout(90)
def test_sigkill_keeps_all_but_the_last_second(ros: RosTestEnv, tmp_path: Path) -> None:
    node = ros.node("bag_kill_source")
    pub = node.create_publisher(WrenchStamped, "/jr3/wrench", RELIABLE)
    bag_dir = tmp_path / "killed"
    rec = start_recorder(ros, bag_dir, "/jr3/wrench")
    wait_matched([pub])

    published: list[int] = []  # publish wall times [ns], index = force.z
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < 3.0:
        t = time.time_ns()
        w = WrenchStamped()
        w.header.stamp = stamp(t)
        w.wrench.force.z = float(i)
        pub.publish(w)
        published.append(t)
        i += 1
        time.sleep(max(0.0, start + i * 0.001 - time.monotonic()))
    kill_ns = time.time_ns()
    code, _ = stop(rec, signal.SIGKILL)
    assert code == -signal.SIGKILL

    meta = bagio.read_metadata(bag_dir)  # rewritten every second: present after the kill
    assert meta is not None and meta["message_count"] > 0
    bag = bagio.open_bag(bag_dir)
    assert bag.truncated_files  # no footer: the kill left the file open
    seen = [int(deserialize_message(m.data, WrenchStamped).wrench.force.z) for m in bag.messages()]
    assert seen == list(range(len(seen)))  # an unbroken prefix
    old = [k for k, t in enumerate(published) if t < kill_ns - 1_000_000_000]
    assert len(old) > 1500
    assert set(old) <= set(seen), f"lost {len(set(old) - set(seen))} messages older than 1 s"

    result = ros.run(CLI + ["bag", "info", str(bag_dir)])
    assert result.returncode == 0 and "truncated" in result.stdout
    result = ros.run(CLI + ["bag", "repair", str(bag_dir)])
    assert result.returncode == 0, result.stderr
    repaired = bagio.open_bag(bag_dir)
    assert not repaired.truncated_files
    assert repaired.message_count == len(seen)
    assert bagio.read_metadata(bag_dir)["message_count"] == len(seen)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_play_rate_offset_topics_remap_clock_qos(ros: RosTestEnv, tmp_path: Path) -> None:
    t0 = 1_000_000_000_000_000_000
    bag_dir = tmp_path / "bag"
    sent = []
    with bagio.BagWriter(bag_dir) as w:
        a = w.add_topic(
            "/a",
            "std_msgs/msg/String",
            offered_qos_profiles=[bagio.qos_dict(durability="transient_local", depth=0)],
        )
        b = w.add_topic("/b", "std_msgs/msg/String", offered_qos_profiles=[bagio.qos_dict()])
        for i in range(100):  # 1 s at 100 Hz
            data = serialize_message(String(data=f"a{i}"))
            w.write(a, t0 + i * 10_000_000, data)
            sent.append(data)
            w.write(b, t0 + i * 10_000_000, serialize_message(String(data=f"b{i}")))
    sink = ros.node("play_sink")
    z = RawCollector(sink, String, "/z", LATCHED_DEEP)
    b_sink = RawCollector(sink, String, "/b", RELIABLE)
    clocks: list[int] = []
    sink.create_subscription(
        Clock,
        "/clock",
        lambda m: clocks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
        BEST_EFFORT,
    )
    cmd = CLI + ["bag", "play", str(bag_dir), "--rate", "4", "--start-offset", "0.5"]
    cmd += ["--topics", "/a", "--remap", "/a:=/z", "--clock", "200"]
    cmd += ["--wait-for-subscribers", "20"]
    play = ros.start(cmd)
    wait_for(lambda: sink.get_publishers_info_by_topic("/z"), 20.0)
    infos = sink.get_publishers_info_by_topic("/z")
    assert infos and infos[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    began = time.monotonic()
    play.wait(timeout=30)
    assert play.returncode == 0, play.stdout.read()
    wait_for(lambda: len(z) >= 50, 5.0)
    assert z.data == sent[50:]  # from 0.5 s on, only /a, remapped to /z
    assert len(b_sink) == 0
    assert time.monotonic() - began < 10.0
    assert clocks, "no /clock received"
    assert all(t0 + 490_000_000 <= c <= t0 + 1_010_000_000 for c in clocks)
    assert clocks == sorted(clocks)


@pytest.mark.node
@pytest.mark.timeout(60)
def test_recorder_node_regex_late_topics_and_qos(ros: RosTestEnv, tmp_path: Path) -> None:
    bag_dir = tmp_path / "bag"
    node = ros.node("late_source")
    rec = ros.start(
        [
            sys.executable,
            "-m",
            "visforce_cli.recorder_node",
            "--ros-args",
            "-p",
            "regex:=^/sensor",
            "-p",
            "exclude_regex:=skip",
            "-p",
            f"output:={bag_dir}",
            "-p",
            "max_duration_s:=30.0",
            "-p",
            "compression:=zstd",
        ]
    )
    time.sleep(1.0)  # the topics appear after the recorder started
    fast = node.create_publisher(String, "/sensor/fast", BEST_EFFORT)
    skipped = node.create_publisher(String, "/sensor/skip_me", RELIABLE)
    other = node.create_publisher(String, "/other", RELIABLE)
    wait_matched([fast])
    for i in range(50):
        for p in (fast, skipped, other):
            p.publish(String(data=str(i)))
        time.sleep(0.005)
    wait_acked([fast, skipped, other])
    time.sleep(0.5)
    code, out = stop(rec, signal.SIGTERM)
    assert code == 0, out
    assert "Subscribed to topic '/sensor/fast' (std_msgs/msg/String, best_effort" in out
    bag = bagio.open_bag(bag_dir)
    assert sorted(bag.topics) == ["/sensor/fast"]
    assert bag.topics["/sensor/fast"].offered_qos_profiles[0]["reliability"] == "best_effort"
    assert 0 < bag.topics["/sensor/fast"].message_count <= 50
    assert skipped.get_subscription_count() == 0 and other.get_subscription_count() == 0


@pytest.mark.node
@pytest.mark.timeout(90)
@pytest.mark.parametrize("sim_time", [True, False], ids=["use-sim-time", "wall-clock"])
def test_log_times_follow_clock_with_use_sim_time_else_wall(
    ros: RosTestEnv, tmp_path: Path, sim_time: bool
) -> None:
    """With --use-sim-time (a lockstep recording) the log time of a message is the /clock time
    at its reception, as `ros2 bag record --use-sim-time` does: the bag lasts the run's sim
    time. Without it (a realtime recording) the log time is the wall clock."""
    node = ros.node("clock_source")
    clock = node.create_publisher(Clock, "/clock", RELIABLE)
    wrench = node.create_publisher(WrenchStamped, "/jr3/wrench", RELIABLE)
    bag_dir = tmp_path / "bag"
    args = ["/clock", "/jr3/wrench"] + (["--use-sim-time"] if sim_time else [])
    rec = start_recorder(ros, bag_dir, *args)
    wait_matched([clock, wrench])
    sim0 = 1000 * 10**9  # [ns] sim time far from the wall clock (1.8e18 ns)
    wall0 = time.time_ns()
    n = 500
    for k in range(n):  # as the lockstep sim does: /clock = k ms, then the state stamped k
        t = sim0 + k * 1_000_000
        clock.publish(Clock(clock=stamp(t)))
        w = WrenchStamped()
        w.header.stamp = stamp(t)
        wrench.publish(w)
        time.sleep(0.0005)  # twice the sim's pace on the wall clock
    wall1 = time.time_ns()
    wait_acked([clock, wrench])
    time.sleep(0.5)
    code, out = stop(rec)
    assert code == 0, out
    bag = bagio.open_bag(bag_dir)
    got = [
        (m.log_time, deserialize_message(m.data, WrenchStamped).header.stamp)
        for m in bag.messages(topics=["/jr3/wrench"])
    ]
    assert len(got) == n, out
    lag = np.array([log - (s.sec * 10**9 + s.nanosec) for log, s in got])
    if sim_time:
        # the sim clock at reception: the step's own tick, or a later one when the recorder
        # takes a queued burst (/clock and the wrench are two streams between processes)
        assert np.all((lag >= -1_000_000) & (lag <= 20_000_000)), np.unique(lag)
        assert np.median(lag) == 0, np.unique(lag, return_counts=True)
        span = got[-1][0] - got[0][0]  # sim time, though the wall clock took about half
        assert span == pytest.approx((n - 1) * 1_000_000, abs=20_000_000)
    else:
        logs = np.array([log for log, _ in got])
        assert np.all((logs >= wall0) & (logs <= wall1 + 2 * 10**9)), (wall0, logs[[0, -1]])
