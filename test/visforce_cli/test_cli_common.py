"""visforce_cli.common: the messages, exit codes, dispatch and argument types every command
shares (unit), and the command's own ROS node (node)."""

from __future__ import annotations

import argparse
import functools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from visforce_cli import bag, cli, common, launch, param, report, run, topic
from visforce_cli.common import (
    EXIT_FAILURE,
    EXIT_OK,
    EXIT_USAGE,
    CliError,
    UsageError,
    add_verb,
    error_line,
    fail,
    float_type,
    help_body,
    int_type,
    non_negative_float,
    positive_float,
    positive_timeout,
    print_help,
    run_command,
    run_verb,
    settle,
    verb_parser,
)

DOC = """Summary line.

    tool thing [--flag]

More text.
"""


# --------------------------------------------------------------------------------------------
# messages and exit codes
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_exit_codes_are_those_of_argparse_and_the_shell() -> None:
    assert (EXIT_OK, EXIT_FAILURE, EXIT_USAGE) == (0, 1, 2)
    with pytest.raises(SystemExit) as stop:
        argparse.ArgumentParser(prog="x").parse_args(["--nope"])
    assert stop.value.code == EXIT_USAGE


@pytest.mark.unit
def test_error_line_formats() -> None:
    assert error_line("visforce run", "missing EXE") == "visforce run: error: missing EXE"
    assert error_line("visforce run", ValueError("bad")) == "visforce run: error: bad"
    assert error_line("visforce", "unknown command", label=None) == "visforce: unknown command"
    assert error_line("p", "m", label="warning") == "p: warning: m"


@pytest.mark.unit
def test_fail_prints_usage_and_error_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    assert fail("visforce x", "it broke") == EXIT_FAILURE
    assert capsys.readouterr() == ("", "visforce x: error: it broke\n")
    assert fail("visforce x", "bad line", EXIT_USAGE, usage="usage: visforce x ARG") == 2
    assert capsys.readouterr().err == "usage: visforce x ARG\nvisforce x: error: bad line\n"
    # argparse's format_usage() ends in a newline: printed once, like print_usage()
    assert fail("visforce x", "m", EXIT_USAGE, usage="usage: visforce x\n", label=None) == 2
    assert capsys.readouterr().err == "usage: visforce x\nvisforce x: m\n"


@pytest.mark.unit
def test_help_is_usage_then_the_docstring_without_its_summary(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert help_body(DOC) == "    tool thing [--flag]\n\nMore text."
    assert print_help("usage: tool", DOC) == EXIT_OK
    assert capsys.readouterr() == ("usage: tool\n    tool thing [--flag]\n\nMore text.\n", "")


@pytest.mark.unit
def test_out_writes_without_a_newline(capsys: pytest.CaptureFixture[str]) -> None:
    common.out("a")
    common.out("b\n")
    assert capsys.readouterr().out == "ab\n"


# --------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------


def _parse(argv: list[str]) -> list[str] | None:
    if "-h" in argv:
        return None
    if not argv:
        raise UsageError("missing ARG")
    return argv


@pytest.mark.unit
def test_run_command_help_usage_errors_and_body(capsys: pytest.CaptureFixture[str]) -> None:
    seen: list[list[str]] = []

    def body(options: list[str]) -> int:
        seen.append(options)
        if options == ["bad"]:
            raise UsageError("'bad' is not valid here")
        return int(options[0]) if options[0].isdigit() else 0

    assert run_command("tool", "usage: tool ARG", DOC, _parse, body, ["-h"]) == EXIT_OK
    assert capsys.readouterr().out.startswith("usage: tool ARG\n    tool thing")
    assert run_command("tool", "usage: tool ARG", DOC, _parse, body, []) == EXIT_USAGE
    assert capsys.readouterr() == ("", "usage: tool ARG\ntool: error: missing ARG\n")
    assert run_command("tool", "usage: tool ARG", DOC, _parse, body, ["7"]) == 7
    # a UsageError found after parsing (e.g. a bad --prefix) is reported without the usage
    assert run_command("tool", "usage: tool ARG", DOC, _parse, body, ["bad"]) == EXIT_USAGE
    assert capsys.readouterr().err == "tool: error: 'bad' is not valid here\n"
    assert seen == [["7"], ["bad"]]
    with pytest.raises(KeyError):  # anything else is the command's own business
        run_command("tool", "u", DOC, _parse, lambda _o: {}["x"], ["1"])


def _verbs(func: Any) -> argparse.ArgumentParser:
    parser, sub = verb_parser("visforce thing", "Do things.")
    p = add_verb(sub, "go", func, "go somewhere")
    p.add_argument("--speed", type=positive_float, default=1.0)
    return parser


@pytest.mark.unit
def test_verb_parser_and_add_verb_build_the_dispatch_table() -> None:
    def go(args: argparse.Namespace) -> int:
        return 0

    parser = _verbs(go)
    args = parser.parse_args(["go", "--speed", "2"])
    assert (args.verb, args.func, args.speed) == ("go", go, 2.0)
    assert parser.prog == "visforce thing"
    assert "go somewhere" in parser.format_help() and "VERB" in parser.format_usage()


@pytest.mark.unit
def test_run_verb_maps_errors_to_messages_and_exit_codes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def raising(exc: BaseException) -> Any:
        def func(args: argparse.Namespace) -> int:
            raise exc

        return func

    assert run_verb("visforce thing", _verbs(lambda a: 3), ["go"]) == 3
    assert run_verb("visforce thing", _verbs(lambda a: None), ["go"]) == EXIT_OK
    assert run_verb("visforce thing", _verbs(None), []) == EXIT_USAGE
    assert capsys.readouterr().err.startswith("usage: visforce thing [-h] VERB ...")
    assert run_verb("visforce thing", _verbs(raising(CliError("no such topic"))), ["go"]) == 1
    assert capsys.readouterr().err == "visforce thing go: error: no such topic\n"
    errors = (KeyError, LookupError)
    assert run_verb("visforce thing", _verbs(raising(KeyError("k"))), ["go"], errors) == 1
    assert capsys.readouterr().err == "visforce thing go: error: 'k'\n"
    with pytest.raises(ValueError):  # not one of the errors: a bug, with its traceback
        run_verb("visforce thing", _verbs(raising(ValueError("v"))), ["go"])
    assert run_verb("visforce thing", _verbs(raising(KeyboardInterrupt())), ["go"]) == EXIT_OK
    with pytest.raises(SystemExit) as stop:  # argparse: usage + "PROG VERB: error: ...", 2
        run_verb("visforce thing", _verbs(None), ["go", "--speed", "0"])
    assert stop.value.code == EXIT_USAGE
    assert (
        "visforce thing go: error: argument --speed: must be a positive number, got 0"
        in capsys.readouterr().err
    )


@pytest.mark.unit
def test_run_verb_ends_quietly_on_a_closed_stdout(monkeypatch: pytest.MonkeyPatch) -> None:
    silenced: list[bool] = []
    monkeypatch.setattr(common, "silence_stdout", lambda: silenced.append(True))

    def func(args: argparse.Namespace) -> int:
        raise BrokenPipeError

    assert run_verb("visforce thing", _verbs(func), ["go"]) == EXIT_OK
    assert silenced == [True]


SPAM = """
import sys
from visforce_cli.common import add_verb, out, run_verb, verb_parser

def spam(args):
    while True:
        out("x" * 1000 + "\\n")

parser, sub = verb_parser("t", "d")
add_verb(sub, "spam", spam, "h")
sys.exit(run_verb("t", parser, ["spam"]))
"""


@pytest.mark.unit
def test_a_closed_pipe_exits_0_without_a_second_error(tmp_path: Path) -> None:
    # `visforce topic echo /x | head -c 10` in miniature: far more output than a pipe holds
    script = tmp_path / "spam.py"
    script.write_text(SPAM)
    r = subprocess.run(
        ["/bin/bash", "-o", "pipefail", "-c", f"'{sys.executable}' '{script}' | head -c 10"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert (r.returncode, r.stdout, r.stderr) == (0, "x" * 10, "")


# --------------------------------------------------------------------------------------------
# argument types
# --------------------------------------------------------------------------------------------


def _error(parse: Any, text: str) -> str:
    with pytest.raises(argparse.ArgumentTypeError) as caught:
        parse(text)
    return str(caught.value)


@pytest.mark.unit
def test_float_types_accept_and_refuse_with_their_messages() -> None:
    assert positive_float("2.5") == 2.5 and positive_float("1e-9") == 1e-9
    assert _error(positive_float, "0") == "must be a positive number, got 0"
    assert _error(positive_float, "-1") == "must be a positive number, got -1"
    assert _error(positive_float, "inf") == "must be a positive number, got inf"
    assert _error(positive_float, "nan") == "must be a positive number, got nan"
    assert _error(positive_float, "abc") == "not a number: 'abc'"
    assert non_negative_float("0") == 0.0 and non_negative_float("1.5") == 1.5
    assert _error(non_negative_float, "-0.1") == "must be a number >= 0, got -0.1"
    assert _error(non_negative_float, "inf") == "must be a number >= 0, got inf"
    assert _error(non_negative_float, "nan") == "must be a number >= 0, got nan"
    assert positive_timeout("inf") == float("inf") and positive_timeout("0.3") == 0.3
    assert _error(positive_timeout, "0") == "must be positive, got 0"
    assert _error(positive_timeout, "nan") == "must be positive, got nan"
    assert _error(positive_timeout, "x") == "not a number: 'x'"
    above_two = float_type("{text} is not above 2", minimum=2.0)
    assert above_two("2.01") == 2.01
    assert _error(above_two, "2") == "2 is not above 2"


@pytest.mark.unit
def test_int_type() -> None:
    assert int_type(0)("0") == 0 and int_type(2)("10") == 10
    assert _error(int_type(2), "1") == "must be at least 2, got 1"
    assert _error(int_type(0), "1.5") == "not an integer: '1.5'"


# --------------------------------------------------------------------------------------------
# child processes, names and the graph
# --------------------------------------------------------------------------------------------

PDEATHSIG = (
    "import ctypes; s = ctypes.c_int(); "
    "ctypes.CDLL(None).prctl(2, ctypes.byref(s), 0, 0, 0); print(s.value)"  # PR_GET_PDEATHSIG
)


@pytest.mark.unit
def test_set_parent_death_signal_in_the_child() -> None:
    def death_signal(preexec: Any) -> int:
        r = subprocess.run(
            [sys.executable, "-c", PDEATHSIG],
            preexec_fn=preexec,
            capture_output=True,
            text=True,
            timeout=30,
        )
        return int(r.stdout)

    assert death_signal(None) == 0
    assert death_signal(common.set_parent_death_signal) == signal.SIGTERM
    usr1 = functools.partial(common.set_parent_death_signal, signal.SIGUSR1)
    assert death_signal(usr1) == signal.SIGUSR1


@pytest.mark.unit
def test_hidden_names_and_domain_note(monkeypatch: pytest.MonkeyPatch) -> None:
    assert common.is_hidden_name("/_visforce_topic_12")
    assert common.is_hidden_name("/ns/_private/x")
    assert not common.is_hidden_name("/chatter") and not common.is_hidden_name("/a_b/c_")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert common.domain_note() == " (ROS_DOMAIN_ID=42)"
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert common.domain_note() == " (ROS_DOMAIN_ID=0)"


class _FakeNode:
    def get_fully_qualified_name(self) -> str:
        return "/_visforce_x_1"

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        return [("talker", "/"), ("_visforce_x_1", "/"), ("cam", "/robot/"), ("a", "/ns")]


@pytest.mark.unit
def test_other_nodes_leaves_out_the_command_itself() -> None:
    assert common.other_nodes(_FakeNode()) == ["/ns/a", "/robot/cam", "/talker"]  # type: ignore


class _Clock:
    """Stands in for the time module: sleep() advances monotonic()."""

    def __init__(self) -> None:
        self.now = 100.0

    def monotonic(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += dt


@pytest.mark.unit
def test_settle_waits_for_a_quiet_ready_result(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = _Clock()
    monkeypatch.setattr(common, "time", clock)
    start = clock.now
    # the graph changes at 0.3 s and 0.8 s, then stays: done 0.5 s after the last change
    answers = iter([[]] * 6 + [["/a"]] * 10 + [["/a", "/b"]] * 1000)
    assert settle(lambda: next(answers), ready=bool) == ["/a", "/b"]
    assert clock.now - start == pytest.approx(1.3, abs=0.06)
    # never ready: gives up after max_time with the last answer
    start = clock.now
    assert settle(lambda: [], ready=bool, max_time=2.0) == []
    assert clock.now - start == pytest.approx(2.0, abs=0.06)
    # ready and quiet from the start: min_time
    start = clock.now
    assert settle(lambda: 1, min_time=0.7, quiet=0.2) == 1
    assert clock.now - start == pytest.approx(0.7, abs=0.06)


# --------------------------------------------------------------------------------------------
# the commands use these helpers, with their messages and codes unchanged
# --------------------------------------------------------------------------------------------


@pytest.mark.unit
def test_the_commands_share_one_copy() -> None:
    assert run.UsageError is launch.UsageError is common.UsageError
    assert topic.CliError is param.CliError is common.CliError
    assert topic.run_verb is param.run_verb is bag.run_verb is common.run_verb
    assert topic.cli_node is param.cli_node is common.cli_node
    assert bag.positive_float is topic.positive_float is common.positive_float


@pytest.mark.unit
def test_command_messages_and_codes(capsys: pytest.CaptureFixture[str]) -> None:
    assert run.main([]) == EXIT_USAGE
    assert capsys.readouterr().err == f"{run.USAGE}\nvisforce run: error: missing PKG and EXE\n"
    assert run.main(["--prefix", "'x", "visforce_cli", "talker"]) == EXIT_USAGE
    assert capsys.readouterr().err == (
        "visforce run: error: --prefix ''x' is not a valid command line: No closing quotation\n"
    )
    assert run.main(["visforce_cli", "nope"]) == EXIT_FAILURE
    assert capsys.readouterr().err.startswith("visforce run: no executable 'nope' in package")
    assert run.main(["-h"]) == EXIT_OK
    assert capsys.readouterr().out.startswith(f"{run.USAGE}\nBehaves like ``ros2 run``")
    assert launch.main(["--bogus"]) == EXIT_USAGE
    assert (
        capsys.readouterr().err
        == f"{launch.USAGE}\nvisforce launch: error: unknown option '--bogus'\n"
    )
    assert launch.main(["/nonexistent.launch.yaml"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err == "visforce launch: error: launch file '/nonexistent.launch.yaml' does not exist\n"
    assert launch.main(["--help"]) == EXIT_OK
    assert capsys.readouterr().out.startswith(f"{launch.USAGE}\nThe file format is")
    for module in (topic, param, bag):
        assert module.main([]) == EXIT_USAGE
        assert capsys.readouterr().err.startswith(f"usage: {module.PROG} [-h] VERB ...")
    assert bag.main(["info", "/nonexistent"]) == EXIT_FAILURE
    assert (
        capsys.readouterr().err == "visforce bag info: error: bag '/nonexistent' does not exist\n"
    )
    assert report.main([]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("usage: visforce report [-h]")
    assert err.endswith("]\nvisforce report: error: give a bag\n")
    assert report.main(["/nonexistent", "--plot", "/a.b"]) == EXIT_FAILURE
    assert capsys.readouterr().err == "visforce report: error: bag '/nonexistent' does not exist\n"
    assert cli.main(["nope"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err == (
        "usage: visforce [-h] COMMAND ...\n"
        "visforce: unknown command 'nope'; choose from run, launch, topic, param, bag, report, "
        "sweep\n"
    )


# --------------------------------------------------------------------------------------------
# the command's own node (rclpy)
# --------------------------------------------------------------------------------------------


@pytest.mark.node
@pytest.mark.timeout(60)
def test_cli_node_initialises_and_shuts_down_rclpy(domain_id: int) -> None:
    before = signal.getsignal(signal.SIGTERM)
    with common.cli_node("test") as (node, executor):
        context = node.context
        assert context.ok()
        assert node.get_name() == f"_visforce_test_{os.getpid()}"
        assert node in executor.get_nodes()
        # no parameter services of its own (other nodes of the domain may have theirs)
        own = node.get_service_names_and_types_by_node(node.get_name(), node.get_namespace())
        assert not [name for name, _ in own if "parameter" in name], own
        assert signal.getsignal(signal.SIGTERM) is common._raise_interrupt
        with pytest.raises(KeyboardInterrupt):  # SIGTERM ends a verb like Ctrl-C
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.5)
    assert not context.ok()
    assert signal.getsignal(signal.SIGTERM) is before
    with pytest.raises(CliError), common.cli_node("test") as (node, _):
        context = node.context
        raise CliError("inside")
    assert not context.ok()
