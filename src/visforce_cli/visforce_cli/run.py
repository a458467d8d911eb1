"""`visforce run PKG EXE [args] [--ros-args ...]`: start one executable of a package.

Behaves like ``ros2 run``: the executable is ``<prefix>/lib/PKG/EXE`` found through the ament
index (``AMENT_PREFIX_PATH``), every argument after ``EXE`` (``--ros-args ...`` included) is
passed through unchanged, and the exit code is the executable's (a death by signal N gives
128+N, as in a shell). SIGINT, SIGTERM and SIGHUP sent to ``visforce run`` are forwarded to the
child exactly once. When run from an interactive terminal the child is handed the terminal, so
Ctrl-C, Ctrl-Z and keyboard input reach it as if it had been started by the shell.

    visforce run visforce_cli talker --ros-args -p rate_hz:=50.0
    visforce run --prefix 'gdb -ex run --args' my_pkg my_node

Exit codes: the child's; 1 when the package or executable does not exist (the message lists
what does) or it cannot be started; 2 for a usage error.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
from collections.abc import Callable
from typing import Any

from visforce_cli import executables
from visforce_cli.common import (
    EXIT_FAILURE,
    UsageError,
    fail,
    run_command,
    set_parent_death_signal,
)

PROG = "visforce run"
USAGE = "usage: visforce run [-h] [--prefix CMD] PKG EXE [args ...] [--ros-args ...]"
FORWARDED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def parse_args(argv: list[str]) -> tuple[str, str, str, list[str]] | None:
    """Split ``argv`` into (prefix, package, executable, passthrough args); None for --help.

    Options are recognised only before ``PKG``; everything after ``EXE`` belongs to the
    executable, so ``visforce run pkg exe --help`` shows the executable's help.
    """
    prefix = ""
    i = 0
    while i < len(argv) and argv[i].startswith("-"):
        opt = argv[i]
        if opt in ("-h", "--help"):
            return None
        if opt == "--prefix":
            if i + 1 >= len(argv):
                raise UsageError("--prefix needs a value, e.g. --prefix 'valgrind'")
            prefix = argv[i + 1]
            i += 2
        elif opt.startswith("--prefix="):
            prefix = opt.split("=", 1)[1]
            i += 1
        elif opt == "--":
            i += 1
            break
        else:
            raise UsageError(f"unknown option '{opt}'")
    rest = argv[i:]
    if not rest:
        raise UsageError("missing PKG and EXE")
    if len(rest) == 1:
        raise UsageError(f"missing EXE after package '{rest[0]}'")
    return prefix, rest[0], rest[1], rest[2:]


def build_command(prefix: str, executable_path: str, args: list[str]) -> list[str]:
    """The argv to execute: ``shlex.split(prefix) + [executable_path] + args``."""
    try:
        prefix_argv = shlex.split(prefix)
    except ValueError as exc:
        raise UsageError(f"--prefix '{prefix}' is not a valid command line: {exc}") from exc
    return [*prefix_argv, executable_path, *args]


def exit_code(wait_status: int) -> int:
    """Shell convention: a normal exit gives its code, a death by signal N gives 128+N."""
    code = os.waitstatus_to_exitcode(wait_status)
    return 128 - code if code < 0 else code


def _terminal_fd() -> int | None:
    """stdin's fd when it is a terminal whose foreground process group is ours, else None."""
    try:
        if os.isatty(0) and os.tcgetpgrp(0) == os.getpgrp():
            return 0
    except OSError:
        pass
    return None


def _child_setup(tty_fd: int | None) -> Callable[[], None]:
    def setup() -> None:  # runs in the child between fork and exec
        os.setpgid(0, 0)
        if tty_fd is not None:
            with contextlib.suppress(OSError):
                os.tcsetpgrp(tty_fd, os.getpgrp())
        signal.signal(signal.SIGTTOU, signal.SIG_DFL)  # the parent ignores it
        set_parent_death_signal(signal.SIGTERM)

    return setup


def execute(cmd: list[str], env: dict[str, str] | None = None) -> int:
    """Run ``cmd`` in its own process group, forwarding signals; return its exit code."""
    tty_fd = _terminal_fd()
    old_handlers: dict[int, Any] = {}
    child_pid = 0
    pending: list[int] = []

    def forward(signum: int, _frame: object) -> None:
        if child_pid:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(child_pid, signum)
        else:
            pending.append(signum)

    old_ttou = signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    for sig in FORWARDED_SIGNALS:
        old_handlers[sig] = signal.signal(sig, forward)
    try:
        try:
            proc = subprocess.Popen(cmd, env=env, preexec_fn=_child_setup(tty_fd))
        except OSError as exc:
            return fail(PROG, f"cannot start {cmd[0]}: {exc}", label=None)
        child_pid = proc.pid
        with contextlib.suppress(OSError):  # the child does it too: whoever runs first wins
            os.setpgid(child_pid, child_pid)
        if tty_fd is not None:
            with contextlib.suppress(OSError):
                os.tcsetpgrp(tty_fd, child_pid)
        for signum in pending:
            forward(signum, None)
        while True:
            _, status = os.waitpid(child_pid, os.WUNTRACED)
            if not os.WIFSTOPPED(status):
                break
            # The child was stopped (Ctrl-Z, or it read the terminal from the background):
            # give the terminal back, stop ourselves so the shell regains control, and
            # continue the child when the shell continues us.
            if tty_fd is not None:
                with contextlib.suppress(OSError):
                    os.tcsetpgrp(tty_fd, os.getpgrp())
            os.kill(os.getpid(), signal.SIGSTOP)
            tty_fd = _terminal_fd()
            if tty_fd is not None:
                with contextlib.suppress(OSError):
                    os.tcsetpgrp(tty_fd, child_pid)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child_pid, signal.SIGCONT)
        proc.returncode = os.waitstatus_to_exitcode(status)
        return exit_code(status)
    finally:
        if tty_fd is not None:
            with contextlib.suppress(OSError):
                os.tcsetpgrp(tty_fd, os.getpgrp())
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        signal.signal(signal.SIGTTOU, old_ttou)


def start(options: tuple[str, str, str, list[str]]) -> int:
    """Find and execute the parsed command line; the exit code (1: no such executable)."""
    prefix, package, executable, args = options
    try:
        path = executables.find_executable(package, executable)
    except LookupError as exc:
        return fail(PROG, exc, EXIT_FAILURE, label=None)
    return execute(build_command(prefix, path, args))


def main(argv: list[str]) -> int:
    """Entry point of `visforce run`; returns the exit code."""
    return run_command(PROG, USAGE, __doc__, parse_args, start, argv)
