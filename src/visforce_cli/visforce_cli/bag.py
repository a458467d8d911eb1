"""``visforce bag``: record, play, inspect and repair rosbag2 MCAP bags (like ``ros2 bag``).

    visforce bag record -a -o runs/bag1 [--compression-format zstd] [--max-duration 30]
    visforce bag record /jr3/wrench /joint_states [-e REGEX] [-x REGEX] [--use-sim-time]
                        [--max-bag-size BYTES] [--flush-interval S]
    visforce bag play runs/bag1 [--rate 2] [--start-offset 1.5] [--topics /a /b] [--regex R]
                      [--remap /a:=/b ...] [--loop] [--clock [HZ]] [--delay S]
                      [--wait-for-subscribers S]
    visforce bag info runs/bag1
    visforce bag repair runs/bag1 [--no-backup]

The bags are rosbag2 directories (metadata.yaml v9 + MCAP) that ``ros2 bag info/play``,
Foxglove, PlotJuggler and ``rosbags`` open. ``record`` and ``play`` run the recorder and player
nodes (:mod:`visforce_cli.recorder_node`, :mod:`visforce_cli.player_node`) in this process;
Ctrl-C ends either cleanly. A recording killed hard (SIGKILL, power cut) keeps everything but
its last half second: ``info`` and ``play`` read it as it is, ``repair`` finalizes it for other
tools (see :mod:`visforce_cli.bagio`). Errors are one line on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from visforce_cli import bagio
from visforce_cli.common import add_verb, non_negative_float, positive_float, run_verb, verb_parser

PROG = "visforce bag"


def _size(text: str) -> int:
    """Bytes, optionally with a K/M/G suffix (powers of 1024)."""
    match = re.fullmatch(r"\s*(\d+)\s*([kKmMgG]?)i?[bB]?\s*", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"not a size in bytes: '{text}' (e.g. 1000000 or 512M)")
    scale = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3}[match.group(2).lower()]
    return int(match.group(1)) * scale


def _regex(text: str) -> str:
    try:
        re.compile(text)
    except re.error as exc:
        raise argparse.ArgumentTypeError(f"invalid regex '{text}': {exc}") from None
    return text


def cmd_record(args: argparse.Namespace) -> int:
    from visforce_cli import recorder_node

    if not (args.topics or args.all or args.regex):
        raise bagio.BagError("give topics to record, --all (-a) or --regex (-e)")
    if args.flush_interval > 0.5:
        raise bagio.BagError(f"--flush-interval {args.flush_interval:g} is above 0.5 s")
    params: dict[str, Any] = {
        "topics": list(args.topics),
        "regex": args.regex or "",
        "exclude_regex": args.exclude or "",
        "all": bool(args.all),
        "include_hidden_topics": bool(args.include_hidden_topics),
        "output": args.output or recorder_node.default_bag_name(),
        "compression": args.compression_format,
        "max_duration_s": float(args.max_duration or 0.0),
        "max_bag_size": int(args.max_bag_size or 0),
        "flush_interval_s": float(args.flush_interval),
    }
    if args.use_sim_time:
        params["use_sim_time"] = True
    return recorder_node.record(params)


def cmd_play(args: argparse.Namespace) -> int:
    from visforce_cli import player_node

    bag = bagio.open_bag(args.bag)  # fail early with a clear message
    if args.topics:
        bag.select_topics(args.topics)
    bagio.parse_remaps(args.remap or [])
    params: dict[str, Any] = {
        "bag": str(args.bag),
        "rate": float(args.rate),
        "start_offset_s": float(args.start_offset),
        "topics": list(args.topics or []),
        "regex": args.regex or "",
        "remap": list(args.remap or []),
        "loop": bool(args.loop),
        "clock_hz": float(args.clock or 0.0),
        "delay_s": float(args.delay),
        "wait_for_subscribers_s": float(args.wait_for_subscribers),
    }
    return player_node.play(params)


def cmd_info(args: argparse.Namespace) -> int:
    sys.stdout.write(bagio.format_info(bagio.open_bag(args.bag)))
    return 0


def cmd_repair(args: argparse.Namespace) -> int:
    result = bagio.repair_bag(args.bag, backup=not args.no_backup)
    if not result.repaired:
        print(f"{result.bag}: every file is finalized; nothing to repair")
    for path in result.repaired:
        kept = result.messages.get(path.name, 0)
        dropped = result.dropped_bytes.get(path.name, 0)
        print(f"repaired {path}: {kept} messages kept, {dropped} bytes of broken tail dropped")
    for bak in result.backups:
        print(f"original kept as {bak}")
    if result.metadata is not None:
        print(f"wrote {result.metadata}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``visforce bag`` argument parser."""
    parser, sub = verb_parser(PROG, "Record, play, inspect and repair rosbag2 MCAP bags.")

    p = add_verb(sub, "record", cmd_record, "record topics into a bag")
    p.add_argument("topics", nargs="*", help="topics to record")
    p.add_argument("-a", "--all", action="store_true", help="record every topic")
    p.add_argument("-e", "--regex", type=_regex, help="also record topics matching this regex")
    p.add_argument("-x", "--exclude", type=_regex, help="never record topics matching this")
    p.add_argument("--include-hidden-topics", action="store_true")
    p.add_argument("-o", "--output", help="bag directory (default rosbag2_<date>-<time>)")
    p.add_argument(
        "--compression-format",
        choices=sorted(bagio.COMPRESSIONS),
        default="none",
        help="MCAP chunk compression (default none)",
    )
    p.add_argument("--max-duration", type=positive_float, help="stop after this many seconds")
    p.add_argument(
        "--max-bag-size", type=_size, help="split into a new .mcap file at this size [bytes]"
    )
    p.add_argument(
        "--flush-interval",
        type=positive_float,
        default=0.25,
        help="close the chunk and flush the file this often [s] (default 0.25, max 0.5)",
    )
    p.add_argument("--use-sim-time", action="store_true", help="log times from /clock")

    p = add_verb(sub, "play", cmd_play, "republish a bag with its recorded timing")
    p.add_argument("bag")
    p.add_argument("-r", "--rate", type=positive_float, default=1.0, help="speed factor")
    p.add_argument("--start-offset", type=non_negative_float, default=0.0, help="skip [s]")
    p.add_argument("--topics", nargs="+", help="play only these topics")
    p.add_argument("--regex", type=_regex, help="play only topics matching this regex")
    p.add_argument("--remap", nargs="+", metavar="FROM:=TO", help="rename topics")
    p.add_argument("-l", "--loop", action="store_true", help="play again and again")
    p.add_argument(
        "--clock",
        type=positive_float,
        nargs="?",
        const=40.0,
        help="publish /clock from the bag time at HZ (default 40 Hz)",
    )
    p.add_argument("-d", "--delay", type=non_negative_float, default=0.0, help="wait first [s]")
    p.add_argument(
        "--wait-for-subscribers",
        type=non_negative_float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for every topic to have a subscriber",
    )

    p = add_verb(sub, "info", cmd_info, "duration, topics, types, counts and rates of a bag")
    p.add_argument("bag")

    p = add_verb(sub, "repair", cmd_repair, "finalize the truncated files of a killed recording")
    p.add_argument("bag")
    p.add_argument("--no-backup", action="store_true", help="do not keep <file>.truncated")
    return parser


def main(argv: list[str]) -> int:
    """Entry point of ``visforce bag``."""
    return run_verb(PROG, build_parser(), argv, (bagio.BagError,))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
