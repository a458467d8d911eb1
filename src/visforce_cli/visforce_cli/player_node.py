"""The player node: republishes a bag with its recorded timing (``visforce bag play``).

    visforce run visforce_cli player --ros-args -p bag:=runs/bag1 -p rate:=2.0 -p clock_hz:=100.0

Messages are published in log-time order (ties in file order, so the order is deterministic),
as the recorded CDR bytes, each at ``start + (log_time - first) / rate``. Each topic is offered
with the QoS it was recorded with (:func:`visforce_cli.bagio.playback_qos`). With
``clock_hz`` > 0 the node also publishes ``/clock`` from the bag's log time, so nodes with
``use_sim_time:=true`` follow the playback. The node exits when playback ends (``loop``: never),
after waiting up to 3 s for reliable subscribers to acknowledge the last messages. With
``wait_for_subscribers_s`` it first waits until every topic has a subscriber, plus 0.5 s for
the reliable matches to settle.
"""

from __future__ import annotations

import re
import sys
import time
from typing import Any

from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from visforce_cli import bagio
from visforce_runtime import msgutil
from visforce_runtime.node_main import executor_alive, run_node
from visforce_runtime.params import P, declare

ACK_TIMEOUT_S = 3.0
MATCH_SETTLE_S = 0.5  # after every topic has a subscriber, before the first message

PARAMS = [
    P("bag", "", "bag directory (or .mcap file) to play"),
    P("rate", 1.0, "playback speed factor (2.0 = twice as fast)", 1e-3, 1e3),
    P("start_offset_s", 0.0, "skip this much from the start of the bag", 0.0, 1e9, unit="s"),
    P("topics", Parameter.Type.STRING_ARRAY, "play only these topics (default: all)"),
    P("regex", "", "play only topics matching this regex (re.search)"),
    P("remap", Parameter.Type.STRING_ARRAY, "topic remappings 'from:=to'"),
    P("loop", False, "play the bag again and again"),
    P("clock_hz", 0.0, "publish /clock from the bag time at this rate (0: off)", 0.0, 1e4),
    P("delay_s", 0.0, "sleep this long before playing", 0.0, 3600.0, unit="s"),
    P(
        "wait_for_subscribers_s",
        0.0,
        "wait up to this long for every topic to have a subscriber before playing",
        0.0,
        3600.0,
        unit="s",
    ),
]


def qos_profile(spec: dict[str, Any]) -> QoSProfile:
    """A QoSProfile from :func:`visforce_cli.bagio.playback_qos`'s dictionary."""
    history = (
        HistoryPolicy.KEEP_ALL if spec.get("history") == "keep_all" else HistoryPolicy.KEEP_LAST
    )
    return QoSProfile(
        history=history,
        depth=max(1, int(spec.get("depth", 10))),
        reliability=ReliabilityPolicy[str(spec.get("reliability", "reliable")).upper()],
        durability=DurabilityPolicy[str(spec.get("durability", "volatile")).upper()],
    )


class Player(Node):
    """Plays ``bag`` (see the module docstring)."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None, **kwargs: Any) -> None:
        super().__init__("player", parameter_overrides=parameter_overrides, **kwargs)
        self.p = declare(self, PARAMS)
        if not self.p["bag"]:
            raise ValueError("parameter bag: no bag given")
        self.bag = bagio.open_bag(self.p["bag"])
        for path in self.bag.truncated_files:
            print(
                f"[player] warning: {path.name} is truncated; playing its complete records "
                f"(repair it with `visforce bag repair {self.bag.uri}`)",
                file=sys.stderr,
                flush=True,
            )
        if self.p["regex"]:
            try:
                re.compile(self.p["regex"])
            except re.error as exc:
                raise ValueError(
                    f"parameter regex: invalid regex '{self.p['regex']}': {exc}"
                ) from None
        remaps = bagio.parse_remaps(self.p["remap"] or [])
        chosen = self.bag.select_topics(self.p["topics"] or None, self.p["regex"] or None)
        self.publishers_by_topic: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        for topic in chosen:
            info = self.bag.topics[topic]
            try:
                cls = msgutil.get_message_class(info.type)
            except msgutil.MsgUtilError as exc:
                print(f"[player] warning: skipping '{topic}': {exc}", file=sys.stderr, flush=True)
                continue
            qos = qos_profile(bagio.playback_qos(info.offered_qos_profiles))
            name = remaps.get(topic, topic)
            self.publishers_by_topic[topic] = self.create_publisher(cls, name, qos)
            self.counts[topic] = 0
        self.clock_pub = None
        if self.p["clock_hz"] > 0:
            if "/clock" in self.publishers_by_topic and remaps.get("/clock", "/clock") == "/clock":
                print(
                    "[player] warning: the bag holds /clock too; both are published",
                    file=sys.stderr,
                    flush=True,
                )
            self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.done = False

    def _wait_subscribers(self, executor: SingleThreadedExecutor) -> None:
        deadline = time.monotonic() + self.p["wait_for_subscribers_s"]
        while executor_alive(executor) and time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.publishers_by_topic.values()):
                # the subscriber's side of a reliable match may complete a little later
                end = time.monotonic() + MATCH_SETTLE_S
                while executor_alive(executor) and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.05)
                return
            executor.spin_once(timeout_sec=0.05)

    def _publish_clock(self, bag_ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(max(0, bag_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def _play_once(self, executor: SingleThreadedExecutor) -> bool:
        """One pass over the bag; False if interrupted."""
        first = self.bag.start_ns + int(self.p["start_offset_s"] * 1e9)
        timeline = bagio.PlaybackTimeline(first, float(self.p["rate"]), time.monotonic())
        clock_period = 1.0 / self.p["clock_hz"] if self.clock_pub is not None else None
        next_clock = timeline.wall_start
        pubs = self.publishers_by_topic
        for msg in self.bag.messages(list(pubs), start_ns=first):
            due = timeline.wall_time(msg.log_time)
            while True:
                now = time.monotonic()
                if clock_period is not None and now >= next_clock:
                    self._publish_clock(timeline.bag_time(now))
                    next_clock = max(next_clock + clock_period, now - clock_period)
                remaining = due - now
                if remaining <= 0:
                    break
                if not executor_alive(executor):
                    return False
                step = remaining if clock_period is None else min(remaining, next_clock - now)
                if step > 0.003:
                    executor.spin_once(timeout_sec=min(step - 0.001, 0.05))
                elif step > 0:
                    time.sleep(step)
            pubs[msg.topic].publish(msg.data)
            self.counts[msg.topic] += 1
        return executor_alive(executor)

    def spin(self, executor: SingleThreadedExecutor) -> None:
        """Play (and loop) until done or SIGINT, then wait for reliable acknowledgements."""
        if self.p["wait_for_subscribers_s"] > 0:
            self._wait_subscribers(executor)
        end = time.monotonic() + self.p["delay_s"]
        while executor_alive(executor) and time.monotonic() < end:
            executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))
        while executor_alive(executor):
            if not self._play_once(executor) or not self.p["loop"]:
                break
        if executor_alive(executor):
            for pub in self.publishers_by_topic.values():
                pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        total = sum(self.counts.values())
        width = max((len(t) for t in self.counts), default=0)
        lines = [f"[player] published {total} messages from '{self.bag.uri}'"]
        lines += [f"  {t:<{width}}  {n}" for t, n in sorted(self.counts.items())]
        print("\n".join(lines), flush=True)
        self.done = True


def play(parameters: dict[str, Any], ros_args: list[str] | None = None) -> int:
    """Run a player with the given parameter values until the bag ends or SIGINT."""
    overrides = []
    for name, value in parameters.items():
        if name in ("topics", "remap"):
            if value:
                overrides.append(Parameter(name, Parameter.Type.STRING_ARRAY, list(value)))
        else:
            overrides.append(Parameter(name, value=value))
    return run_node(lambda: Player(overrides), ["visforce-bag-play", *(ros_args or [])])


def main(args: list[str] | None = None) -> int:
    """Console script ``player`` (``visforce run visforce_cli player``)."""
    return run_node(Player, args)


if __name__ == "__main__":
    sys.exit(main())
