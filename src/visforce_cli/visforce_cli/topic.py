"""``visforce topic``: list, inspect, echo, time and publish topics (like ``ros2 topic``).

    visforce topic list [-t] [-c] [--include-hidden-topics]
    visforce topic info /chatter [-v]
    visforce topic type /chatter
    visforce topic echo /chatter [TYPE] [--once] [--field a.b[2]] [--csv] [--no-arr]
                                 [--full-length] [--qos-reliability best_effort] [--timeout S]
    visforce topic hz /chatter [--window N] [--duration S]
    visforce topic pub /cmd std_msgs/msg/String '{data: hi}' [--rate R | --once | --times N]

Output formats are those of ``ros2 topic`` (YAML documents separated by ``---``, the same
``hz`` report), so existing habits and scripts keep working. The command's node is anonymous
(``_visforce_topic_<pid>``), offers no parameter services and is left out of the counts.
Errors (unknown topic, type or field) are one line on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name

from visforce_cli.common import (
    CliError,
    add_verb,
    cli_node,
    domain_note,
    int_type,
    is_hidden_name,
    other_nodes,
    out,
    positive_float,
    run_verb,
    settle,
    verb_parser,
)
from visforce_runtime import msgutil

PROG = "visforce topic"
ERRORS = (CliError, msgutil.MsgUtilError)
"""What a verb raises for a one-line error and exit code 1."""
DEFAULT_TYPE_WAIT_S = 5.0
"""How long ``echo``/``hz``/``info`` wait for an unknown topic to appear on the graph."""
FIRST_MESSAGE_WAIT_S = 10.0  # [s] topic hz --duration: wait this long for the first message

# --------------------------------------------------------------------------------------------
# Pure helpers (no ROS): rate statistics and QoS choice
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RateStats:
    """Statistics of message inter-arrival times, as printed by ``ros2 topic hz``."""

    rate: float  # [Hz] 1 / mean period
    min_delta: float  # [s]
    max_delta: float  # [s]
    std_dev: float  # [s] population standard deviation of the periods
    window: int  # number of messages the statistics cover

    def format(self) -> str:
        """The two-line report of ``ros2 topic hz``."""
        return (
            f"average rate: {self.rate:.3f}\n\tmin: {self.min_delta:.3f}s max: "
            f"{self.max_delta:.3f}s std dev: {self.std_dev:.5f}s window: {self.window}"
        )


class RateWindow:
    """Arrival times of the last ``window`` messages -> :class:`RateStats`."""

    def __init__(self, window: int = 10000) -> None:
        if window < 2:
            raise ValueError(f"window must be at least 2 messages, got {window}")
        self._deltas: deque[float] = deque(maxlen=window - 1)
        self._last: float | None = None
        self.received = 0

    def add(self, t: float) -> None:
        """Record a message received at time ``t`` [s] (any monotonic clock)."""
        if self._last is not None:
            self._deltas.append(t - self._last)
        self._last = t
        self.received += 1

    def stats(self) -> RateStats | None:
        """Statistics over the window, or None before two messages arrived."""
        n = len(self._deltas)
        if n == 0:
            return None
        mean = sum(self._deltas) / n
        std = math.sqrt(sum((d - mean) ** 2 for d in self._deltas) / n)
        rate = 1.0 / mean if mean > 0 else 0.0
        return RateStats(rate, min(self._deltas), max(self._deltas), std, n + 1)


def choose_qos(
    publishers: list[tuple[str, str]],
    reliability: str | None = None,
    durability: str | None = None,
) -> tuple[str, str]:
    """Subscription (reliability, durability) compatible with the given publishers.

    ``publishers`` holds each publisher's (reliability, durability) in lower case, e.g.
    ``("best_effort", "volatile")``. Explicit ``reliability``/``durability`` win. Otherwise:
    reliable only if every publisher is reliable (best effort when none is known), and
    transient-local only if every publisher is transient-local, like ``ros2 topic echo``.
    """
    if reliability is None:
        if publishers and all(r == "reliable" for r, _ in publishers):
            reliability = "reliable"
        else:
            reliability = "best_effort"
    if durability is None:
        if publishers and all(d == "transient_local" for _, d in publishers):
            durability = "transient_local"
        else:
            durability = "volatile"
    return reliability, durability


def make_qos(reliability: str, durability: str, depth: int) -> QoSProfile:
    """A keep-last QoSProfile from lower-case policy names."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy[reliability.upper()],
        durability=DurabilityPolicy[durability.upper()],
    )


# --------------------------------------------------------------------------------------------
# ROS shell
# --------------------------------------------------------------------------------------------


def resolve_topic(node: Node, name: str) -> str:
    """Fully qualified topic name (``chatter`` -> ``/chatter``); CliError if invalid."""
    try:
        full = expand_topic_name(name, node.get_name(), node.get_namespace())
        validate_full_topic_name(full)
    except Exception as exc:  # rclpy raises several exception types here
        raise CliError(f"invalid topic name '{name}': {exc}") from None
    return full


def _topics(node: Node) -> list[tuple[str, list[str]]]:
    return sorted((name, sorted(types)) for name, types in node.get_topic_names_and_types())


def wait_for_topic_types(node: Node, topic: str, timeout: float) -> list[str]:
    """The types of ``topic`` once it is on the graph; [] if it did not appear in time."""
    deadline = time.monotonic() + timeout
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        if types:
            return sorted(types)
        if time.monotonic() >= deadline:
            return []
        time.sleep(0.05)


def _endpoints(node: Node, topic: str, publishers: bool) -> list[Any]:
    infos = (
        node.get_publishers_info_by_topic(topic)
        if publishers
        else node.get_subscriptions_info_by_topic(topic)
    )
    own = (node.get_name(), node.get_namespace())
    return [i for i in infos if (i.node_name, i.node_namespace) != own]


def topic_message_class(
    node: Node, topic: str, type_name: str | None, timeout: float
) -> tuple[type, str]:
    """Message class and type string for ``topic``: given explicitly or found on the graph."""
    if type_name:
        cls = msgutil.get_message_class(type_name)
        name = msgutil.message_type_name(cls)
        graph = dict(node.get_topic_names_and_types()).get(topic) or []
        if graph and name not in graph:
            print(
                f"warning: '{topic}' carries {', '.join(graph)} on the graph; subscribing as "
                f"{name} will not match those publishers",
                file=sys.stderr,
            )
        return cls, name
    types = wait_for_topic_types(node, topic, timeout)
    if not types:
        known = [n for n, _ in _topics(node) if not is_hidden_name(n)]
        raise CliError(
            f"topic '{topic}' not found: it did not appear within {timeout:g} s"
            f"{domain_note()}; known topics: {', '.join(known) or '(none)'}. "
            "Give the message type to wait for it anyway."
        )
    if len(types) > 1:
        raise CliError(
            f"topic '{topic}' has more than one type ({', '.join(types)}); give the type"
        )
    return msgutil.get_message_class(types[0]), types[0]


def _subscription_qos(node: Node, topic: str, args: argparse.Namespace) -> QoSProfile:
    pubs = [
        (i.qos_profile.reliability.name.lower(), i.qos_profile.durability.name.lower())
        for i in _endpoints(node, topic, publishers=True)
    ]
    reliability, durability = choose_qos(pubs, args.qos_reliability, args.qos_durability)
    return make_qos(reliability, durability, args.qos_depth)


def _spin_until(
    executor: SingleThreadedExecutor, done: Callable[[], bool], deadline: float | None
) -> bool:
    """Spin until ``done()``; False if ``deadline`` (monotonic) passed first."""
    while not done():
        if deadline is not None and time.monotonic() >= deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


# --------------------------------------------------------------------------------------------
# Verbs
# --------------------------------------------------------------------------------------------


def cmd_list(args: argparse.Namespace) -> int:
    """``topic list``: topic names (and types), sorted, once discovery settled."""
    with cli_node("topic") as (node, _):
        _, topics = settle(
            lambda: (other_nodes(node), _topics(node)),
            ready=lambda result: any(not is_hidden_name(n) for n in result[0]),
            max_time=args.spin_time,
        )
    if not args.include_hidden_topics:
        topics = [(n, t) for n, t in topics if not is_hidden_name(n)]
    if args.count_topics:
        out(f"{len(topics)}\n")
        return 0
    for name, types in topics:
        out(f"{name} [{', '.join(types)}]\n" if args.show_types else f"{name}\n")
    return 0


def cmd_type(args: argparse.Namespace) -> int:
    """``topic type``: the type(s) of one topic."""
    with cli_node("topic") as (node, _):
        topic = resolve_topic(node, args.topic)
        types = wait_for_topic_types(node, topic, args.timeout)
        if not types:
            raise CliError(f"topic '{topic}' not found within {args.timeout:g} s{domain_note()}")
    out("".join(f"{t}\n" for t in types))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """``topic info``: type and publisher/subscription counts (``-v``: nodes and QoS)."""
    with cli_node("topic") as (node, _):
        topic = resolve_topic(node, args.topic)
        types = wait_for_topic_types(node, topic, args.timeout)
        if not types:
            known = [n for n, _ in _topics(node) if not is_hidden_name(n)]
            raise CliError(
                f"unknown topic '{topic}': not on the graph after {args.timeout:g} s"
                f"{domain_note()}; known topics: {', '.join(known) or '(none)'}"
            )

        def endpoints() -> tuple[list[Any], list[Any]]:
            return _endpoints(node, topic, True), _endpoints(node, topic, False)

        def key() -> tuple[int, tuple]:
            pubs, subs = endpoints()
            return len(pubs), tuple(sorted(bytes(i.endpoint_gid) for i in pubs + subs))

        # a topic is usually discovered with its publisher, but it may first appear through a
        # subscriber in another process: give the publishers up to --spin-time to show up
        settle(key, ready=lambda k: k[0] > 0, min_time=0.3, quiet=0.4, max_time=args.spin_time)
        pubs, subs = endpoints()
    sep = "\n" if args.verbose else ""
    lines = [f"Type: {', '.join(types)}{sep}", f"Publisher count: {len(pubs)}{sep}"]
    if args.verbose:
        lines += [f"{info}\n" for info in pubs]
    lines.append(f"Subscription count: {len(subs)}{sep}")
    if args.verbose:
        lines += [f"{info}\n" for info in subs]
    out("\n".join(lines) + "\n")
    return 0


def cmd_echo(args: argparse.Namespace) -> int:
    """``topic echo``: print each message as YAML (or CSV), QoS matched to the publishers."""
    truncate = None if args.full_length else args.truncate_length
    start = time.monotonic()
    deadline = start + args.timeout if args.timeout is not None else None
    with cli_node("topic") as (node, executor):
        topic = resolve_topic(node, args.topic)
        type_wait = args.timeout if args.timeout is not None else DEFAULT_TYPE_WAIT_S
        cls, type_name = topic_message_class(node, topic, args.message_type, type_wait)
        path = None
        if args.field:
            path = msgutil.parse_field_path(args.field)
            msgutil.validate_field_path(cls, path)
        received = [0]
        warned: set[str] = set()

        def on_message(msg: Any) -> None:
            if args.once and received[0]:
                return
            value = msg
            if path is not None:
                try:
                    value = msgutil.get_field(msg, path)
                except msgutil.FieldPathError as exc:
                    if str(exc) not in warned:  # e.g. an index beyond a short sequence
                        warned.add(str(exc))
                        print(f"warning: skipping message: {exc}", file=sys.stderr)
                    return
            received[0] += 1
            out(
                msgutil.format_echo(
                    value,
                    csv=args.csv,
                    truncate_length=truncate,
                    no_arr=args.no_arr,
                    no_str=args.no_str,
                    flow_style=args.flow_style,
                )
            )

        qos = _subscription_qos(node, topic, args)
        node.create_subscription(cls, topic, on_message, qos)
        if deadline is not None and not _spin_until(executor, lambda: received[0] > 0, deadline):
            raise CliError(
                f"no message received on '{topic}' ({type_name}) within {args.timeout:g} s"
                f"{domain_note()}"
            )
        _spin_until(executor, lambda: args.once and received[0] > 0, None)  # else: Ctrl-C
    return 0


def cmd_hz(args: argparse.Namespace) -> int:
    """``topic hz``: receive-rate statistics every second (wall-clock arrival times).

    ``--duration S`` measures for S seconds from the first message (matching a publisher
    takes a while on a loaded machine, and must not eat the window); with no message within
    ``--timeout`` (default FIRST_MESSAGE_WAIT_S) it gives up with an error."""
    window = RateWindow(args.window)
    with cli_node("topic") as (node, executor):
        topic = resolve_topic(node, args.topic)
        type_wait = args.timeout if args.timeout is not None else DEFAULT_TYPE_WAIT_S
        cls, _ = topic_message_class(node, topic, args.message_type, type_wait)
        qos = _subscription_qos(node, topic, args)
        node.create_subscription(
            cls, topic, lambda _m: window.add(time.monotonic()), qos, raw=True
        )
        created = time.monotonic()
        first_wait = args.timeout if args.timeout is not None else FIRST_MESSAGE_WAIT_S
        start = None  # arrival of the first message: the measuring window opens
        next_report = created + 1.0
        last_count = 0
        while True:
            now = time.monotonic()
            if start is None and window.received:
                start = now
            if args.duration is None:
                finished = False
            elif start is None:
                finished = now - created >= first_wait
            else:
                finished = now - start >= args.duration
            if now >= next_report or finished:
                if window.received == last_count:
                    out("no new messages\n")
                else:
                    stats = window.stats()
                    if stats is not None:
                        out(stats.format() + "\n")
                last_count = window.received
                next_report += 1.0
            if finished:
                break
            executor.spin_once(timeout_sec=0.02)
    if window.received == 0:
        raise CliError(f"no message received on '{topic}' in {first_wait:g} s{domain_note()}")
    return 0


def cmd_pub(args: argparse.Namespace) -> int:
    """``topic pub``: publish a message built from YAML once, N times or at a rate."""
    try:
        values = yaml.safe_load(args.values) if args.values.strip() else {}
    except yaml.YAMLError as exc:
        raise CliError(f"the message values are not valid YAML: {exc}") from None
    times = 1 if args.once else args.times
    wait_subs = args.wait_matching_subscriptions
    if wait_subs is None:
        wait_subs = 1 if times else 0
    with cli_node("topic") as (node, executor):
        topic = resolve_topic(node, args.topic)
        cls = msgutil.get_message_class(args.message_type)

        def now() -> Any:
            return node.get_clock().now().to_msg()

        msg = msgutil.dict_to_message(cls, values, now=now)
        qos = make_qos(args.qos_reliability or "reliable", args.qos_durability or "volatile", 10)
        pub = node.create_publisher(cls, topic, qos)
        deadline = time.monotonic() + args.timeout if args.timeout is not None else None
        if pub.get_subscription_count() < wait_subs:
            out(f"Waiting for at least {wait_subs} matching subscription(s)...\n")
            if not _spin_until(
                executor, lambda: pub.get_subscription_count() >= wait_subs, deadline
            ):
                raise CliError(
                    f"no subscriber on '{topic}' within {args.timeout:g} s{domain_note()}"
                )
        out("publisher: beginning loop\n")
        period = 1.0 / args.rate
        count = 0
        next_time = time.monotonic()
        while True:
            if time.monotonic() >= next_time:
                if count:
                    msg = msgutil.dict_to_message(cls, values, now=now)  # fresh 'now' stamps
                pub.publish(msg)
                count += 1
                out(f"publishing #{count}: {msg!r}\n\n")
                next_time += period
                if times and count >= times:
                    break
            executor.spin_once(timeout_sec=max(0.0, min(0.05, next_time - time.monotonic())))
        end = time.monotonic() + args.keep_alive
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    return 0


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def _add_qos_args(p: argparse.ArgumentParser, depth: int = 10) -> None:
    p.add_argument(
        "--qos-reliability",
        choices=["reliable", "best_effort"],
        help="override the reliability (default: match the publishers)",
    )
    p.add_argument(
        "--qos-durability",
        choices=["volatile", "transient_local"],
        help="override the durability (default: match the publishers)",
    )
    p.add_argument(
        "--qos-depth", type=int_type(1), default=depth, help=f"queue depth (default {depth})"
    )


def _add_spin_time(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("--spin-time", type=positive_float, default=3.0, help=help_text)


def build_parser() -> argparse.ArgumentParser:
    """The ``visforce topic`` argument parser."""
    parser, sub = verb_parser(PROG, "List, inspect, echo, time and publish topics.")

    p = add_verb(sub, "list", cmd_list, "list the topics on the graph")
    p.add_argument("-t", "--show-types", action="store_true", help="also print the types")
    p.add_argument("-c", "--count-topics", action="store_true", help="only print how many")
    p.add_argument("-a", "--include-hidden-topics", action="store_true")
    _add_spin_time(
        p, "longest discovery wait [s] (default 3; it ends earlier once the graph is stable)"
    )

    p = add_verb(sub, "info", cmd_info, "type, publishers and subscribers of a topic")
    p.add_argument("topic")
    p.add_argument("-v", "--verbose", action="store_true", help="node names and QoS")
    p.add_argument("--timeout", type=positive_float, default=DEFAULT_TYPE_WAIT_S)
    _add_spin_time(p, "longest wait for the endpoints to be discovered [s] (default 3)")

    p = add_verb(sub, "type", cmd_type, "print the type of a topic")
    p.add_argument("topic")
    p.add_argument("--timeout", type=positive_float, default=DEFAULT_TYPE_WAIT_S)

    p = add_verb(sub, "echo", cmd_echo, "print the messages of a topic as YAML (or CSV)")
    p.add_argument("topic", help="topic name, e.g. /chatter")
    p.add_argument("message_type", nargs="?", help="e.g. std_msgs/msg/String (default: graph)")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--field", help="print only this field, e.g. header.stamp or u[0]")
    p.add_argument("--csv", action="store_true", help="one comma-separated line per message")
    p.add_argument("--no-arr", action="store_true", help="print array sizes, not contents")
    p.add_argument("--no-str", action="store_true", help="print string sizes, not contents")
    p.add_argument("--flow-style", action="store_true", help="YAML flow style")
    p.add_argument(
        "-f", "--full-length", action="store_true", help="do not truncate long arrays/strings"
    )
    p.add_argument(
        "-l",
        "--truncate-length",
        type=int_type(0),
        default=msgutil.DEFAULT_TRUNCATE_LENGTH,
        help=f"truncate arrays/strings after this many items (default "
        f"{msgutil.DEFAULT_TRUNCATE_LENGTH})",
    )
    p.add_argument(
        "--timeout",
        type=positive_float,
        help="exit 1 if no message arrived within this many seconds (also the wait for the "
        f"topic to appear, default {DEFAULT_TYPE_WAIT_S:g} s)",
    )
    _add_qos_args(p)

    p = add_verb(sub, "hz", cmd_hz, "print the receive rate of a topic every second")
    p.add_argument("topic")
    p.add_argument("message_type", nargs="?", help="default: from the graph")
    p.add_argument(
        "-w", "--window", type=int_type(2), default=10000, help="messages in the statistics"
    )
    p.add_argument(
        "--duration",
        type=positive_float,
        help="stop this many seconds after the first message",
    )
    p.add_argument(
        "--timeout",
        type=positive_float,
        help="wait for the topic to appear, and with --duration for its first message [s]",
    )
    _add_qos_args(p, depth=100)

    p = add_verb(sub, "pub", cmd_pub, "publish a message given as YAML")
    p.add_argument("topic")
    p.add_argument("message_type", help="e.g. std_msgs/msg/String")
    p.add_argument(
        "values", nargs="?", default="{}", help="YAML dict of field values, e.g. '{data: hi}'"
    )
    group = p.add_mutually_exclusive_group()
    group.add_argument("--once", action="store_true", help="publish one message and exit")
    group.add_argument("-t", "--times", type=int_type(1), help="publish this many then exit")
    p.add_argument("-r", "--rate", type=positive_float, default=1.0, help="[Hz] (default 1)")
    p.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=int_type(0),
        help="wait for this many subscribers first (default 1 with --once/--times, else 0)",
    )
    p.add_argument("--timeout", type=positive_float, help="longest wait for subscribers [s]")
    p.add_argument(
        "--keep-alive", type=float, default=0.1, help="stay up after the last message [s]"
    )
    p.add_argument("--qos-reliability", choices=["reliable", "best_effort"])
    p.add_argument("--qos-durability", choices=["volatile", "transient_local"])
    return parser


def main(argv: list[str]) -> int:
    """Entry point of ``visforce topic``."""
    return run_verb(PROG, build_parser(), argv, ERRORS)
