"""Intra-process delivery (visforce_runtime.intra): real rclpy nodes of one process, spun by an
EventsExecutor in the test's thread; subscribers outside it in the test env's own context."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from visforce_runtime.testing import Collector, RosTestEnv

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]


class Local:
    """Nodes of 'this process': own context and EventsExecutor, spun in the calling thread."""

    def __init__(self, domain_id: int, **intra_kwargs: Any) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        from visforce_runtime.intra import IntraProcess

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.intra = IntraProcess(**intra_kwargs)
        self.nodes: list[Any] = []

    def node(self, name: str) -> Any:
        from rclpy.node import Node

        node = Node(name, context=self.context)
        self.executor.add_node(node)
        self.intra.adopt(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def close(self) -> None:
        import rclpy

        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def local(domain_id: int) -> Iterator[Local]:
    env = Local(domain_id)
    try:
        yield env
    finally:
        env.close()


def _int(i: int) -> Any:
    from std_msgs.msg import Int64

    return Int64(data=i)


def test_local_subscribers_get_the_object_and_a_recorder_its_bytes(local: Local) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Int64

    a, b = local.node("a"), local.node("b")
    pub = a.create_publisher(Int64, "/x", 10)
    typed, raw = [], []
    b.create_subscription(Int64, "/x", typed.append, 10)
    b.create_subscription(Int64, "/x", raw.append, 10, raw=True)  # created after adopt
    assert local.spin_until(lambda: pub.get_subscription_count() == 2)
    msg = _int(7)
    pub.publish(msg)
    assert typed == [] and raw == []  # never delivered inside publish()
    assert local.spin_until(lambda: len(typed) == 1 and len(raw) == 1)
    assert typed[0] is msg  # the object itself: no DDS, no copy
    assert raw[0] == serialize_message(msg)
    assert (local.intra.delivered, local.intra.via_dds) == (2, 0)


def test_an_outside_subscriber_gets_every_message_in_order(local: Local, ros: RosTestEnv) -> None:
    """A topic someone outside subscribes to goes through DDS, and the local subscribers still
    see the two topics in publish order (the lockstep controller relies on it)."""
    from std_msgs.msg import Int64

    node = local.node("pub")
    pub_a = node.create_publisher(Int64, "/a", 100)
    pub_b = node.create_publisher(Int64, "/b", 100)
    seen: list[tuple[str, int]] = []
    sink = local.node("sink")
    sink.create_subscription(Int64, "/a", lambda m: seen.append(("a", m.data)), 100)
    sink.create_subscription(Int64, "/b", lambda m: seen.append(("b", m.data)), 100)
    outside = Collector(ros.node("outside"), Int64, "/a")
    assert local.spin_until(lambda: pub_a.get_subscription_count() == 2)
    assert local.spin_until(lambda: pub_b.get_subscription_count() == 1)

    def burst() -> None:  # from a callback, as the sim publishes its frame and its state
        timer.cancel()
        for i in range(20):
            pub_a.publish(_int(i))
            pub_b.publish(_int(i))

    timer = node.create_timer(0.01, burst)
    assert local.spin_until(lambda: len(seen) == 40)
    assert seen == [(t, i) for i in range(20) for t in ("a", "b")]
    assert [m.data for m in outside.wait(20, timeout=10)] == list(range(20))
    assert local.intra.via_dds == 20 and local.intra.delivered == 20
    assert local.intra.stalls == 0


def test_a_ping_pong_does_not_recurse_and_lets_timers_run(domain_id: int) -> None:
    from std_msgs.msg import Int64

    env = Local(domain_id, max_chain=16)
    try:
        ping, pong = env.node("ping"), env.node("pong")
        to_pong = ping.create_publisher(Int64, "/ping", 10)
        to_ping = pong.create_publisher(Int64, "/pong", 10)
        depth = {"now": 0, "max": 0, "n": 0, "ticks_during": 0, "run": True}

        def enter() -> None:
            depth["now"] += 1
            depth["max"] = max(depth["max"], depth["now"])

        def on_ping(m: Int64) -> None:
            enter()
            to_ping.publish(_int(m.data + 1))
            depth["now"] -= 1

        def on_pong(m: Int64) -> None:
            enter()
            depth["n"] = m.data
            if depth["run"]:
                to_pong.publish(_int(m.data + 1))
            depth["now"] -= 1

        def tick() -> None:  # counts while the chain runs; stops it after 5 ticks
            if depth["n"] > 0 and depth["run"]:
                depth["ticks_during"] += 1
                depth["run"] = depth["ticks_during"] < 5

        pong.create_subscription(Int64, "/ping", on_ping, 10)
        ping.create_subscription(Int64, "/pong", on_pong, 10)
        pong.create_timer(0.001, tick)
        assert env.spin_until(lambda: to_pong.get_subscription_count() == 1)
        to_pong.publish(_int(0))
        # the chain never waits for anything: only the executor's turns let the timer in
        assert env.spin_until(lambda: not depth["run"], timeout=20), depth
        assert depth["n"] > 100  # the ping-pong ran meanwhile
        assert depth["max"] == 1  # every callback returned before the next one ran
        assert env.intra.via_dds == 0
    finally:
        env.close()


def test_a_destroyed_subscription_gets_nothing_more(local: Local) -> None:
    from std_msgs.msg import Int64

    node = local.node("n")
    pub = node.create_publisher(Int64, "/x", 10)
    got: list[int] = []
    sub = node.create_subscription(Int64, "/x", lambda m: got.append(m.data), 10)
    assert local.spin_until(lambda: pub.get_subscription_count() == 1)
    pub.publish(_int(1))
    assert local.spin_until(lambda: got == [1])
    pub.publish(_int(2))  # queued, then the subscription goes
    node.destroy_subscription(sub)
    pub.publish(_int(3))
    local.spin_until(lambda: False, timeout=0.3)
    assert got == [1]
    assert local.intra.pending == 0


def test_a_latched_topic_keeps_dds_for_late_subscribers(local: Local) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Int64

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node = local.node("n")
    pub = node.create_publisher(Int64, "/latched", latched)
    early: list[int] = []  # a local subscriber at publish time: local delivery would do...
    node.create_subscription(Int64, "/latched", lambda m: early.append(m.data), latched)
    assert local.spin_until(lambda: pub.get_subscription_count() == 1)
    pub.publish(_int(5))
    assert local.spin_until(lambda: early == [5])
    got: list[int] = []  # ... but this one comes later and needs the DDS writer's history
    node.create_subscription(Int64, "/latched", lambda m: got.append(m.data), latched)
    assert local.spin_until(lambda: got == [5])
    assert local.intra.delivered == 0


def test_lost_dds_copies_hold_the_queue_for_stall_timeout_only(
    domain_id: int, ros: RosTestEnv
) -> None:
    from std_msgs.msg import Int64

    env = Local(domain_id, stall_timeout_s=0.2)
    try:
        node = env.node("n")
        pub_a = node.create_publisher(Int64, "/a", 10)
        pub_b = node.create_publisher(Int64, "/b", 10)
        got_b: list[float] = []
        sub_a = node.create_subscription(Int64, "/a", lambda m: None, 10)
        node.create_subscription(Int64, "/b", lambda m: got_b.append(time.monotonic()), 10)
        Collector(ros.node("outside"), Int64, "/a")
        assert env.spin_until(lambda: pub_a.get_subscription_count() == 2)
        sub_a.callback = lambda m: None  # the DDS copy of /a never counts as arrived

        def burst() -> None:
            timer.cancel()
            t0.append(time.monotonic())
            pub_a.publish(_int(1))
            pub_b.publish(_int(2))

        t0: list[float] = []
        timer = node.create_timer(0.01, burst)
        assert env.spin_until(lambda: len(got_b) == 1, timeout=5)
        assert got_b[0] - t0[0] >= 0.15  # /b waited for the copy of /a ...
        assert env.intra.stalls == 1  # ... until the stall timeout
    finally:
        env.close()


def test_a_full_queue_drops_the_oldest_and_counts_them(domain_id: int) -> None:
    from std_msgs.msg import Int64

    env = Local(domain_id, max_queue=5)
    try:
        node = env.node("n")
        pub = node.create_publisher(Int64, "/x", 10)
        got: list[int] = []
        node.create_subscription(Int64, "/x", lambda m: got.append(m.data), 10)
        assert env.spin_until(lambda: pub.get_subscription_count() == 1)
        for i in range(12):  # nothing delivered until the executor runs
            pub.publish(_int(i))
        assert env.spin_until(lambda: len(got) == 5)
        env.spin_until(lambda: False, timeout=0.2)
        assert got == [7, 8, 9, 10, 11] and env.intra.dropped == 7
    finally:
        env.close()
