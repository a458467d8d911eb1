"""`visforce`: the ROS 2-style command line of this workspace.

PyPI has no `ros2` CLI, `launch` or `rosbag2`, so this command provides what our users need
from them, with the same behaviour and file formats:

    visforce run PKG EXE [args] [--ros-args ...]
    visforce launch FILE [name:=value ...]
    visforce topic list | info T | echo T | hz T
    visforce param list | get | set | dump NODE ...
    visforce bag record | play | info
    visforce report BAG ...
    visforce sweep SPEC.yaml ...   (= visforce run visforce_bringup sweep ...)

Each sub-command lives in its own module exposing ``main(argv) -> int``; the module is
imported only when needed so that ``visforce run`` starts fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from visforce_cli.common import EXIT_USAGE, fail

# sub-command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("visforce_cli.run", "run an executable of a package (like `ros2 run`)"),
    "launch": ("visforce_cli.launch", "start a graph from a ROS 2 YAML launch file"),
    "topic": ("visforce_cli.topic", "list, inspect, echo and time topics"),
    "param": ("visforce_cli.param", "list, get, set and dump node parameters"),
    "bag": ("visforce_cli.bag", "record, play and inspect rosbag2 MCAP bags"),
    "report": ("visforce_cli.report", "plot bag fields and write named reports"),
    "sweep": ("visforce_cli.sweep", "Monte Carlo, grid and Optuna sweeps of the experiments"),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="visforce", description="ROS 2-style tools for the visforce workspace."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    name = argv[0]
    if name not in COMMANDS:
        choices = ", ".join(COMMANDS)
        return fail(
            "visforce",
            f"unknown command '{name}'; choose from {choices}",
            EXIT_USAGE,
            usage=parser.format_usage(),
            label=None,
        )
    try:
        module = importlib.import_module(COMMANDS[name][0])
    except ModuleNotFoundError as exc:
        return fail(
            f"visforce {name}", f"not available in this build ({exc})", EXIT_USAGE, label=None
        )
    return int(module.main(argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
