"""The recorder node: writes topics into a rosbag2 MCAP bag (``visforce bag record``).

    visforce run visforce_cli recorder --ros-args -p all:=true -p output:=runs/bag1
    visforce run visforce_cli recorder --ros-args -p "topics:=[/jr3/wrench, /joint_states]"

Subscriptions take the serialized CDR bytes (``raw=True``): nothing is deserialized on the
hot path. Each topic is subscribed with QoS matched to its publishers (best effort if any
publisher is best effort, transient-local if all are) and those publishers' offered profiles
are stored in the bag. The graph is polled every 0.5 s, so topics that appear later are
recorded too. The log time of a message is its receive time: the reception stamp DDS gives
(system clock), or the node's ROS clock with ``use_sim_time:=true`` (``/clock``, as rosbag2
does); the publish time is the publisher's source stamp. Each callback also takes whatever
else is queued on its subscription, so a burst costs one executor wake-up, not one per message.

The bag is flushed every ``flush_interval_s`` and its metadata.yaml rewritten every second
(see :mod:`visforce_cli.bagio`), so a SIGKILL loses at most the last half second.
SIGINT/SIGTERM finalize the bag; at exit the node prints the per-topic counts.
"""

from __future__ import annotations

import contextlib
import re
import sys
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from visforce_cli import bagio
from visforce_runtime import msgutil
from visforce_runtime.node_main import FLUSH_TIMEOUT_S, request_stop, run_node, stop_requested
from visforce_runtime.params import P, declare

GRAPH_POLL_S = 0.5
TAIL_QUIET_S = 0.5  # [s] after a stop request: recording ends this long after the last message
SUBSCRIPTION_DEPTH = 5000  # keep-last queue per subscription: rides out stalls of seconds
LARGE_TYPES = {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage",
               "sensor_msgs/msg/PointCloud2"}  # fmt: skip
LARGE_DEPTH = 200  # about 6 s of a 30 Hz camera, without risking gigabytes of queue

PARAMS = [
    P("topics", Parameter.Type.STRING_ARRAY, "topics to record (absolute or relative names)"),
    P("regex", "", "also record every topic whose name this regex matches (re.search)"),
    P("exclude_regex", "", "never record topics whose name this regex matches"),
    P("all", False, "record every topic (hidden topics excepted)"),
    P("include_hidden_topics", False, "with 'all'/'regex', also record hidden topics (_x)"),
    P("output", "", "bag directory to create (default rosbag2_YYYY_MM_DD-HH_MM_SS)"),
    P("compression", "none", "MCAP chunk compression", choices=("none", "lz4", "zstd")),
    P("max_duration_s", 0.0, "stop recording after this many seconds (0: never)", 0.0, 1e9),
    P("max_bag_size", 0, "start a new .mcap file at this size [bytes] (0: never)", 0, 2**62),
    P(
        "flush_interval_s",
        0.25,
        "close the chunk and flush the file this often",
        0.01,
        0.5,
        unit="s",
    ),
]


def default_bag_name() -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the default name ``ros2 bag record`` uses."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


def _qos_of(profile: Any) -> dict[str, Any]:
    """A TopicEndpointInfo QoS profile as a rosbag2 v9 dictionary."""

    def name(policy: Any) -> str:
        return str(getattr(policy, "name", policy)).lower()

    def ns(duration: Any) -> int:
        return int(getattr(duration, "nanoseconds", 0))

    return bagio.qos_dict(
        history=name(profile.history),
        depth=profile.depth,
        reliability=name(profile.reliability),
        durability=name(profile.durability),
        deadline_ns=ns(profile.deadline),
        lifespan_ns=ns(profile.lifespan),
        liveliness=name(profile.liveliness),
        liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


class Recorder(Node):
    """Records the selected topics into ``output`` (see the module docstring)."""

    def __init__(self, parameter_overrides: list[Parameter] | None = None, **kwargs: Any) -> None:
        super().__init__("recorder", parameter_overrides=parameter_overrides, **kwargs)
        self.p = declare(self, PARAMS)
        self._explicit = [self._absolute(t) for t in (self.p["topics"] or []) if t]
        try:
            self._regex = re.compile(self.p["regex"]) if self.p["regex"] else None
            self._exclude = (
                re.compile(self.p["exclude_regex"]) if self.p["exclude_regex"] else None
            )
        except re.error as exc:
            raise ValueError(f"parameter regex/exclude_regex: invalid regex: {exc}") from None
        if not (self._explicit or self._regex or self.p["all"]):
            raise ValueError("nothing to record: set 'topics', 'regex' or 'all'")
        self.output = self.p["output"] or default_bag_name()
        self.writer = bagio.BagWriter(
            self.output,
            compression=self.p["compression"],
            max_bag_size=int(self.p["max_bag_size"]),
            flush_interval_s=float(self.p["flush_interval_s"]),
        )
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._clock = self.get_clock()
        self._subs: dict[str, Any] = {}
        self._ids: dict[str, int] = {}
        self._drains: dict[str, Any] = {}
        self._warned: set[str] = set()
        self._start = time.monotonic()
        self._next_poll = 0.0
        self._closed = False
        self.done = False
        self._poll_graph()
        # on the steady clock: with use_sim_time a timer on the node's clock would wait for
        # /clock, and the recorder must subscribe before the first /clock arrives
        self.create_timer(0.05, self._housekeeping, clock=Clock(clock_type=ClockType.STEADY_TIME))
        print(f"[recorder] recording to '{self.output}'", flush=True)

    def _absolute(self, name: str) -> str:
        return name if name.startswith("/") else "/" + name.lstrip("~/")

    def _wanted(self, topic: str) -> bool:
        if topic in self._explicit:
            return True
        if self._exclude is not None and self._exclude.search(topic):
            return False
        hidden = any(part.startswith("_") for part in topic.split("/") if part)
        if hidden and not self.p["include_hidden_topics"]:
            return False
        if self.p["all"]:
            return True
        return bool(self._regex is not None and self._regex.search(topic))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            print(f"[recorder] warning: {text}", file=sys.stderr, flush=True)

    def _poll_graph(self) -> None:
        """Subscribe to every wanted topic that has a publisher and no subscription yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._warn_once(topic, f"'{topic}' has several types ({', '.join(types)}); skip")
                continue
            pubs = [
                i
                for i in self.get_publishers_info_by_topic(topic)
                if (i.node_name, i.node_namespace) != (self.get_name(), self.get_namespace())
            ]
            if not pubs:
                continue  # only subscribers so far: QoS unknown, wait for a publisher
            self._subscribe(topic, types[0], pubs)

    def _subscribe(self, topic: str, type_name: str, pubs: list[Any]) -> None:
        try:
            cls = msgutil.get_message_class(type_name)
        except msgutil.MsgUtilError as exc:
            self._warn_once(topic, f"cannot record '{topic}': {exc}")
            return
        profiles = [_qos_of(i.qos_profile) for i in pubs]
        type_hash = str(pubs[0].topic_type_hash) if pubs else None
        if not type_hash or not type_hash.startswith("RIHS"):
            type_hash = None
        try:
            definition = bagio.message_definition(type_name)
        except bagio.BagError as exc:
            self._warn_once(topic, f"'{topic}': {exc}; recording without a definition")
            definition = ""
        topic_id = self.writer.add_topic(
            topic,
            type_name,
            offered_qos_profiles=profiles,
            type_description_hash=type_hash,
            definition=definition,
        )
        reliability, durability = bagio.recording_qos(profiles)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=LARGE_DEPTH if type_name in LARGE_TYPES else SUBSCRIPTION_DEPTH,
            reliability=ReliabilityPolicy[reliability.upper()],
            durability=DurabilityPolicy[durability.upper()],
        )
        write = self.writer.write
        clock = self._clock if self._sim_time else None
        holder: list[Any] = []

        def on_message(data: bytes, info: dict[str, Any] | None = None) -> None:
            # log time = receive time: DDS's reception stamp where the executor hands over the
            # message info (SingleThreadedExecutor), else the time of the take (the
            # EventsExecutor, one callback per message), or the ROS clock (/clock) with
            # use_sim_time; publish time = the publisher's source stamp where known
            info = info or {}
            received = info.get("received_timestamp") or time.time_ns()
            log_ns = clock.now().nanoseconds if clock is not None else received
            write(topic_id, log_ns, data, info.get("source_timestamp") or log_ns)

        def drain() -> None:  # at exit, the executor no longer spinning: take what is left
            while True:
                with holder[0].handle:
                    taken = holder[0].handle.take_message(cls, True)
                if taken is None:
                    return
                on_message(*taken)

        sub = self.create_subscription(cls, topic, on_message, qos, raw=True)
        holder.append(sub)
        self._subs[topic] = sub
        self._drains[topic] = drain
        self._ids[topic] = topic_id
        print(f"[recorder] Subscribed to topic '{topic}' ({type_name}, {reliability}, "
              f"{durability})", flush=True)  # fmt: skip

    def _housekeeping(self) -> None:
        """Timer (every 0.05 s): subscribe to new topics, flush the bag, end at max_duration_s.

        A timer rather than a loop of its own, so that the recorder also runs inside a
        component container (``visforce_runtime container``) beside the nodes it records."""
        if self.done:
            return
        now = time.monotonic()
        if now >= self._next_poll:
            self._next_poll = now + GRAPH_POLL_S
            self._poll_graph()
        self.writer.tick()
        max_duration = float(self.p["max_duration_s"])
        if max_duration > 0 and now - self._start >= max_duration:
            self.done = True
            request_stop()  # the process stops as on SIGINT, without recording a tail

    def finish(self, executor: Executor) -> None:
        """At the end of the process's spin (node_main.run_nodes): after SIGINT/SIGTERM,
        record the tail the publishers are flushing."""
        if not self.done and stop_requested() and executor.context.ok():
            self._record_the_tail(executor)

    def _record_the_tail(self, executor: Executor) -> None:
        """After SIGINT/SIGTERM the publishers flush what they sent (node_main): keep
        recording until nothing arrived for TAIL_QUIET_S (at most FLUSH_TIMEOUT_S + 0.4 s,
        inside `visforce launch`'s 2 s between SIGINT and SIGTERM)."""
        end = time.monotonic() + FLUSH_TIMEOUT_S + 0.4
        count = sum(self.writer.message_counts.values())
        quiet_since = time.monotonic()
        while time.monotonic() < end and time.monotonic() - quiet_since < TAIL_QUIET_S:
            executor.spin_once(timeout_sec=0.05)
            now_count = sum(self.writer.message_counts.values())
            if now_count != count:
                count, quiet_since = now_count, time.monotonic()

    def close(self) -> None:
        """Finalize the bag and print the per-topic counts (once)."""
        if self._closed:
            return
        self._closed = True
        for topic, drain in self._drains.items():  # what DDS already received is recorded
            try:
                drain()
            except Exception as exc:  # e.g. the handle is gone: nothing more to take
                self._warn_once(f"drain {topic}", f"could not drain '{topic}' at exit: {exc}")
        meta = self.writer.close()  # callbacks only run inside spin_once: none is running
        for sub in self._subs.values():
            with contextlib.suppress(Exception):  # the context may already be shut down
                self.destroy_subscription(sub)
        counts = self.writer.message_counts
        width = max((len(t) for t in counts), default=0)
        lines = [
            f"[recorder] wrote {meta['message_count']} messages on {len(counts)} topics to "
            f"'{self.output}' ({meta['duration']['nanoseconds'] / 1e9:.3f} s)"
        ]
        lines += [f"  {t:<{width}}  {n}" for t, n in sorted(counts.items())]
        print("\n".join(lines), flush=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def record(parameters: dict[str, Any], ros_args: list[str] | None = None) -> int:
    """Run a recorder with the given parameter values until SIGINT or its duration limit."""
    overrides = [
        (
            Parameter(name, Parameter.Type.STRING_ARRAY, list(v))
            if name == "topics"
            else Parameter(name, value=v)
        )
        for name, v in parameters.items()
        if not (name == "topics" and not v)
    ]
    return run_node(lambda: Recorder(overrides), ["visforce-bag-record", *(ros_args or [])])


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder`` (``visforce run visforce_cli recorder``)."""
    return run_node(Recorder, args)


if __name__ == "__main__":
    sys.exit(main())
