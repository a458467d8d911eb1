"""What every ``visforce`` sub-command shares: exit codes, error lines, usage and help text,
verb dispatch, argument types, and the anonymous ROS node a command talks to the graph through.

Messages follow one format, that of argparse: ``PROG: error: MESSAGE`` on stderr, preceded by
the usage line when the command line itself is wrong. Exit codes:

* :data:`EXIT_OK` (0): done, or interrupted by Ctrl-C;
* :data:`EXIT_FAILURE` (1): the command ran and failed (unknown topic, node, bag, ...);
* :data:`EXIT_USAGE` (2): the command line is malformed (argparse's own code for that;
  ``visforce launch`` gives it for a bad launch file too: nothing was started).

This module imports rclpy only inside :func:`cli_node`, so ``visforce run`` and ``visforce
launch`` (which never talk to the graph themselves) start without loading it.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2

T = TypeVar("T")


class UsageError(ValueError):
    """The command line is malformed: reported with the usage line, exit code 2."""


class CliError(Exception):
    """A user-facing runtime error: printed as one line on stderr, exit code 1."""


# --------------------------------------------------------------------------------------------
# Messages and exit codes
# --------------------------------------------------------------------------------------------


def error_line(prog: str, message: object, label: str | None = "error") -> str:
    """``PROG: error: MESSAGE`` (``PROG: MESSAGE`` when ``label`` is None)."""
    return f"{prog}: {message}" if label is None else f"{prog}: {label}: {message}"


def fail(
    prog: str,
    message: object,
    code: int = EXIT_FAILURE,
    *,
    usage: str | None = None,
    label: str | None = "error",
) -> int:
    """Print ``usage`` (if given) and :func:`error_line` on stderr; return ``code``."""
    if usage is not None:
        print(usage.rstrip("\n"), file=sys.stderr)
    print(error_line(prog, message, label), file=sys.stderr)
    return code


def help_body(doc: str) -> str:
    """A module docstring without its first paragraph (the one-line summary)."""
    return doc.split("\n\n", 1)[1].rstrip()


def print_help(usage: str, doc: str) -> int:
    """``--help`` of a hand-parsed command: the usage, then :func:`help_body`; returns 0."""
    print(usage)
    print(help_body(doc))
    return EXIT_OK


def out(text: str) -> None:
    """Write ``text`` to stdout at once (flushed: pipes and ``head`` see each line)."""
    sys.stdout.write(text)
    sys.stdout.flush()


def silence_stdout() -> None:
    """Point stdout at /dev/null, so a closed pipe raises no second error at exit."""
    with contextlib.suppress(Exception):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


# --------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------


def run_command(
    prog: str,
    usage: str,
    doc: str,
    parse: Callable[[list[str]], T | None],
    body: Callable[[T], int],
    argv: list[str],
) -> int:
    """A hand-parsed command (``visforce run``, ``visforce launch``).

    ``parse(argv)`` returns the options, or None for ``--help`` (the usage and ``doc``'s
    :func:`help_body` on stdout, exit 0); a :class:`UsageError` from it prints the usage and
    the error (exit 2). ``body(options)`` then runs and gives the exit code; a
    :class:`UsageError` it raises prints the error alone (exit 2).
    """
    try:
        options = parse(argv)
    except UsageError as exc:
        return fail(prog, exc, EXIT_USAGE, usage=usage)
    if options is None:
        return print_help(usage, doc)
    try:
        return body(options)
    except UsageError as exc:
        return fail(prog, exc, EXIT_USAGE)


def verb_parser(
    prog: str, description: str
) -> tuple[argparse.ArgumentParser, argparse._SubParsersAction[argparse.ArgumentParser]]:
    """The parser of a ``PROG VERB ...`` command and the sub-parsers to add verbs to."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    return parser, parser.add_subparsers(dest="verb", metavar="VERB")


def add_verb(
    sub: argparse._SubParsersAction[argparse.ArgumentParser],
    name: str,
    func: Callable[[argparse.Namespace], int],
    help_text: str,
) -> argparse.ArgumentParser:
    """Add verb ``name`` whose arguments go to ``func(args) -> exit code`` (see run_verb)."""
    p = sub.add_parser(name, help=help_text)
    p.set_defaults(func=func)
    return p


def run_verb(
    prog: str,
    parser: argparse.ArgumentParser,
    argv: list[str],
    errors: tuple[type[BaseException], ...] = (CliError,),
) -> int:
    """Parse ``argv`` and run the chosen verb, mapping errors to messages and exit codes.

    No verb: the help on stderr, exit 2 (argparse exits 2 itself for a bad command line).
    ``errors`` raised by the verb: ``PROG VERB: error: MESSAGE``, exit 1. Ctrl-C and a closed
    stdout (``visforce topic echo /x | head -3``) end the command quietly with exit 0.
    """
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except errors as exc:
        return fail(f"{prog} {args.verb}", exc)
    except KeyboardInterrupt:
        return EXIT_OK
    except BrokenPipeError:
        silence_stdout()
        return EXIT_OK


# --------------------------------------------------------------------------------------------
# Argument types
# --------------------------------------------------------------------------------------------


def float_type(
    message: str, *, minimum: float = 0.0, inclusive: bool = False, finite: bool = True
) -> Callable[[str], float]:
    """An argparse type: a number above ``minimum`` (``inclusive``: or equal to it).

    ``finite`` refuses ``inf``; NaN is always refused. ``message`` is the error for a number
    out of range, with ``{text}`` standing for what was typed.
    """

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None
        ok = value >= minimum if inclusive else value > minimum
        if not ok or (finite and math.isinf(value)):
            raise argparse.ArgumentTypeError(message.format(text=text))
        return value

    return parse


positive_float = float_type("must be a positive number, got {text}")
"""argparse type: a finite number > 0 (rates, durations)."""

non_negative_float = float_type("must be a number >= 0, got {text}", inclusive=True)
"""argparse type: a finite number >= 0 (offsets, delays)."""

positive_timeout = float_type("must be positive, got {text}", finite=False)
"""argparse type: a number > 0, ``inf`` included (waits that may be endless)."""


def int_type(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: '{text}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


# --------------------------------------------------------------------------------------------
# Child processes
# --------------------------------------------------------------------------------------------


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Linux: have the kernel send ``sig`` to this process when its parent dies.

    Meant for ``preexec_fn`` (between fork and exec); does nothing where prctl is missing.
    """
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG


# --------------------------------------------------------------------------------------------
# The graph: names and the command's own node
# --------------------------------------------------------------------------------------------


def is_hidden_name(name: str) -> bool:
    """True for topics/nodes with a path component starting with ``_`` (hidden in ROS 2)."""
    return any(part.startswith("_") for part in name.split("/") if part)


def domain_note() -> str:
    """`` (ROS_DOMAIN_ID=N)``: where we looked, for error messages."""
    return f" (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})"


def _raise_interrupt(*_: Any) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def cli_node(purpose: str) -> Iterator[tuple[Node, SingleThreadedExecutor]]:
    """An anonymous node (``_visforce_<purpose>_<pid>``) in its own context, with an executor.

    rclpy is initialised on entry and shut down on exit, whatever happens. No parameter
    services and no rosout, so the command does not disturb the graph. SIGINT and SIGTERM
    raise KeyboardInterrupt in the main thread, so loops end cleanly.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = Node(
        f"_visforce_{purpose}_{os.getpid()}",
        context=context,
        start_parameter_services=False,
        enable_rosout=False,
        use_global_arguments=False,
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    previous = None
    with contextlib.suppress(ValueError):  # only possible in the main thread
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield node, executor
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        with contextlib.suppress(Exception):
            executor.remove_node(node)
            node.destroy_node()
        with contextlib.suppress(Exception):
            executor.shutdown(timeout_sec=0.5)
        rclpy.try_shutdown(context=context)


def other_nodes(node: Node) -> list[str]:
    """Fully qualified names of the nodes on the graph, this command's own node excluded."""
    own = node.get_fully_qualified_name()
    names = ((ns.rstrip("/") + "/" + name) for name, ns in node.get_node_names_and_namespaces())
    return sorted(n for n in names if n != own)


def settle(
    fetch: Callable[[], Any],
    *,
    ready: Callable[[Any], bool] | None = None,
    min_time: float = 0.5,
    quiet: float = 0.5,
    max_time: float = 3.0,
) -> Any:
    """Poll ``fetch`` until discovery looks complete and return its last result.

    Complete means: at least ``min_time`` s passed, ``ready(result)`` holds (e.g. some other
    node was discovered) and the result did not change for ``quiet`` s. Never longer than
    ``max_time`` s: DDS discovery on loopback usually takes 0.1 s but sometimes up to 3 s.
    """
    start = time.monotonic()
    last = fetch()
    last_change = start
    while True:
        now = time.monotonic()
        if now - start >= max_time:
            return last
        if (
            now - start >= min_time
            and now - last_change >= quiet
            and (ready is None or ready(last))
        ):
            return last
        time.sleep(0.05)
        current = fetch()
        if current != last:
            last, last_change = current, time.monotonic()
