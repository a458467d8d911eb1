"""`visforce launch FILE [name:=value ...]`: start a graph from a ROS 2 YAML launch file.

The file format is ``ros2 launch``'s YAML format (see :mod:`visforce_cli.launch_yaml`), so
the same ``*.launch.yaml`` works with both tools. Like ``ros2 launch``, ``visforce launch PKG
FILE`` looks FILE up in the package's share directory.

    visforce launch config/launch/talker_listener.launch.yaml rate:=20.0
    visforce launch visforce_bringup talker_listener.launch.yaml --print

Every node runs as a child process in its own process group; each line it writes is shown
prefixed with ``[label] `` (the node's name, else its executable). ``output: screen`` shows
stdout and stderr; ``log`` (the default, as in ros2 launch) writes both to a log file under
``$ROS_LOG_DIR`` (else ``$ROS_HOME/log``, else ``~/.ros/log``) and shows stderr only;
``both`` does both. ``[launch] started LABEL pid=PID`` is printed for each node.

On SIGINT (Ctrl-C) or SIGTERM every node gets SIGINT, then SIGTERM after 2 s, then SIGKILL
after 1.5 s more (a second Ctrl-C escalates at once), and ``visforce launch`` exits 0. A node
that exits non-zero shuts the whole graph down the same way and ``visforce launch`` exits 1;
a node that exits 0 is only reported. When every node has exited, ``visforce launch`` exits 0.

Options: ``-p/--print`` prints the command of every node and exits; ``-s/--show-args`` lists
the declared launch arguments and exits.

Exit codes: 0 success or requested shutdown; 1 a node failed (or could not be started);
2 the launch file or the command line is invalid (nothing was started).
"""

from __future__ import annotations

import contextlib
import datetime
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import IO, Any

from visforce_cli import executables
from visforce_cli.common import (
    EXIT_USAGE,
    UsageError,
    fail,
    run_command,
    set_parent_death_signal,
)
from visforce_cli.launch_yaml import (
    LaunchDescription,
    LaunchError,
    NodeSpec,
    load,
    parse_overrides,
)

PROG = "visforce launch"
USAGE = (
    "usage: visforce launch [-h] [-p] [-s] FILE [name:=value ...]\n"
    "       visforce launch [-h] [-p] [-s] PKG FILE [name:=value ...]"
)
SIGINT_TIMEOUT = 2.0  # s a node gets to exit after SIGINT before SIGTERM
SIGTERM_TIMEOUT = 1.5  # s after SIGTERM before SIGKILL
SIGKILL_TIMEOUT = 0.5  # s to wait for the kernel after SIGKILL
SHUTDOWN_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@dataclass
class Options:
    """Parsed command line of `visforce launch`."""

    file: str
    overrides: dict[str, str]
    print_only: bool = False
    show_args: bool = False


def find_in_share(package: str, name: str) -> str:
    """The file called ``name`` (or relative path) inside the package's share directory."""
    share = executables.package_share(package)
    direct = os.path.join(share, name)
    if os.path.isfile(direct):
        return direct
    matches = []
    for dirpath, dirnames, filenames in os.walk(share):
        dirnames.sort()
        if os.path.basename(name) in filenames:
            candidate = os.path.join(dirpath, os.path.basename(name))
            if candidate.endswith(name):
                matches.append(candidate)
    if not matches:
        raise UsageError(f"no file '{name}' in the share directory of '{package}' ({share})")
    if len(matches) > 1:
        raise UsageError(f"several files '{name}' in package '{package}': {', '.join(matches)}")
    return matches[0]


def parse_args(argv: list[str]) -> Options | None:
    """Parse the command line; None for ``--help``; raises :class:`UsageError`."""
    flags = {"print_only": False, "show_args": False}
    positional: list[str] = []
    overrides: list[str] = []
    for arg in argv:
        if arg in ("-h", "--help"):
            return None
        if arg in ("-p", "--print", "--print-description"):
            flags["print_only"] = True
        elif arg in ("-s", "--show-args", "--show-arguments"):
            flags["show_args"] = True
        elif arg.startswith("-") and ":=" not in arg:
            raise UsageError(f"unknown option '{arg}'")
        elif ":=" in arg:
            overrides.append(arg)
        else:
            positional.append(arg)
    if not positional:
        raise UsageError("missing the launch FILE")
    if len(positional) > 2:
        raise UsageError(
            f"unexpected argument '{positional[2]}' (launch arguments are name:=value)"
        )
    if len(positional) == 2 and not os.path.isfile(positional[0]):
        try:
            path = find_in_share(positional[0], positional[1])
        except LookupError as exc:
            raise UsageError(str(exc)) from None
    elif len(positional) == 2:
        raise UsageError(
            f"unexpected argument '{positional[1]}' after the file '{positional[0]}'"
            " (launch arguments are name:=value)"
        )
    else:
        path = positional[0]
    try:
        parsed = parse_overrides(overrides)
    except LaunchError as exc:
        raise UsageError(str(exc)) from None
    return Options(path, parsed, **flags)


def resolve(description: LaunchDescription) -> list[tuple[NodeSpec, list[str]]]:
    """Each node with its full command; raises :class:`LaunchError` for unknown executables."""
    plan = []
    for spec in description.nodes:
        try:
            path = executables.find_executable(spec.package, spec.executable)
        except LookupError as exc:
            raise LaunchError(f"{spec.where}: {exc}") from None
        plan.append((spec, spec.command(path)))
    return plan


def log_root(env: dict[str, str] | None = None) -> str:
    """ROS 2's log directory: $ROS_LOG_DIR, else $ROS_HOME/log, else ~/.ros/log."""
    env = dict(os.environ if env is None else env)
    if env.get("ROS_LOG_DIR"):
        return os.path.expanduser(env["ROS_LOG_DIR"])
    if env.get("ROS_HOME"):
        return os.path.join(os.path.expanduser(env["ROS_HOME"]), "log")
    return os.path.join(os.path.expanduser("~"), ".ros", "log")


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


@dataclass
class _Child:
    spec: NodeSpec
    cmd: list[str]
    proc: subprocess.Popen | None = None
    threads: list[threading.Thread] = field(default_factory=list)
    log: IO[str] | None = None
    reported: bool = False


class Supervisor:
    """Starts the nodes, relays their output, and shuts them down (the ROS-free shell)."""

    def __init__(self, plan: list[tuple[NodeSpec, list[str]]], out: IO[str] | None = None):
        self.children = [_Child(spec, cmd) for spec, cmd in plan]
        self.out = out or sys.stdout
        self.err = out or sys.stderr
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._signals = 0
        self._signal_names: list[str] = []
        self._log_dir: str | None = None

    # -- output --

    def _write(self, stream: IO[str], text: str) -> None:
        with self._lock, contextlib.suppress(OSError, ValueError):
            stream.write(text)
            stream.flush()

    def say(self, message: str, error: bool = False) -> None:
        """Print one ``[launch] ...`` line."""
        self._write(self.err if error else self.out, f"[launch] {message}\n")

    def _pump(self, child: _Child, raw: IO[bytes], screen: IO[str] | None) -> None:
        prefix = f"[{child.spec.label}] "
        with contextlib.suppress(OSError, ValueError):
            for line in iter(raw.readline, b""):
                text = line.decode("utf-8", "replace").rstrip("\r\n")
                with self._lock, contextlib.suppress(OSError, ValueError):
                    if screen is not None:
                        screen.write(prefix + text + "\n")
                        screen.flush()
                    if child.log is not None:
                        child.log.write(text + "\n")
                        child.log.flush()
        with contextlib.suppress(OSError):
            raw.close()

    def _open_log(self, child: _Child) -> None:
        try:
            if self._log_dir is None:
                stamp = datetime.datetime.now().strftime("%Y-%m-%d-%H-%M-%S-%f")
                name = f"{stamp}-{socket.gethostname()}-{os.getpid()}"
                self._log_dir = os.path.join(log_root(child.spec.env), name)
                os.makedirs(self._log_dir, exist_ok=True)
                self.say(f"log directory: {self._log_dir}")
            path = os.path.join(self._log_dir, f"{child.spec.label}.log")
            child.log = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in run()
        except OSError as exc:
            self.say(f"cannot write the log of {child.spec.label} ({exc}); showing it", True)
            child.spec.output = "screen"

    # -- processes --

    def _on_signal(self, signum: int, _frame: Any) -> None:
        # Runs in the main thread between bytecodes: no locks, no printing here.
        self._signals += 1
        self._signal_names.append(signal.Signals(signum).name)
        self._wake.set()

    def _start(self, child: _Child) -> bool:
        if child.spec.output in ("log", "both"):
            self._open_log(child)
        env = dict(child.spec.env)
        env.setdefault("PYTHONUNBUFFERED", "1")
        try:
            child.proc = subprocess.Popen(
                child.cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                cwd=child.spec.cwd,
                start_new_session=True,  # own process group: signals come from us only
                preexec_fn=set_parent_death_signal,  # reader threads start after all forks
            )
        except OSError as exc:
            self.say(f"cannot start {child.spec.label} ({shlex.join(child.cmd)}): {exc}", True)
            return False
        self.say(f"started {child.spec.label} pid={child.proc.pid}: {shlex.join(child.cmd)}")
        return True

    def _start_readers(self, child: _Child) -> None:
        assert child.proc is not None and child.proc.stdout and child.proc.stderr
        output = child.spec.output
        streams = (
            (child.proc.stdout, self.out if output in ("screen", "both") else None),
            (child.proc.stderr, self.err),
        )
        for raw, screen in streams:
            t = threading.Thread(target=self._pump, args=(child, raw, screen), daemon=True)
            t.start()
            child.threads.append(t)

    def _poll(self) -> list[_Child]:
        """Report newly exited children; return those still running."""
        alive = []
        for c in self.children:
            if c.proc is None:
                continue
            code = c.proc.poll()
            if code is None:
                alive.append(c)
            elif not c.reported:
                c.reported = True
                self.say(f"{c.spec.label} pid={c.proc.pid} {_describe_exit(code)}", code != 0)
        return alive

    def _wait(self, timeout: float) -> None:
        self._wake.wait(timeout)
        self._wake.clear()

    def shutdown(self) -> None:
        """SIGINT every running node, then SIGTERM, then SIGKILL, in at most 4 s."""
        stages = (
            (signal.SIGINT, SIGINT_TIMEOUT),
            (signal.SIGTERM, SIGTERM_TIMEOUT),
            (signal.SIGKILL, SIGKILL_TIMEOUT),
        )
        for sig, timeout in stages:
            alive = self._poll()
            if not alive:
                return
            if sig != signal.SIGINT:
                names = ", ".join(c.spec.label for c in alive)
                self.say(f"sending {sig.name} to {names} (still running)", True)
            for c in alive:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(c.proc.pid, sig)  # type: ignore[union-attr]
            seen = self._signals
            deadline = time.monotonic() + timeout
            while self._poll() and time.monotonic() < deadline and self._signals == seen:
                self._wait(0.02)
        if self._poll():
            names = ", ".join(c.spec.label for c in self._poll())
            self.say(f"could not stop {names}", True)

    def run(self) -> int:
        """Start every node and supervise them until done; returns the exit code."""
        old = {s: signal.signal(s, self._on_signal) for s in SHUTDOWN_SIGNALS}
        failed: str | None = None
        try:
            for child in self.children:
                if self._signals:
                    break
                if not self._start(child):
                    failed = child.spec.label
                    break
            for child in self.children:
                if child.proc is not None:
                    self._start_readers(child)
            while failed is None and not self._signals:
                alive = self._poll()
                bad = [
                    c for c in self.children if c.reported and c.proc and c.proc.returncode != 0
                ]
                if bad:
                    failed = bad[0].spec.label
                    break
                if not alive:
                    break
                self._wait(0.05)
            if self._signals:
                self.say(f"{self._signal_names[0]} received: shutting down")
            elif failed is not None and self._poll():
                self.say(f"{failed} failed: shutting down the other nodes", True)
            self.shutdown()
            deadline = time.monotonic() + 0.5  # output of the last moments
            for child in self.children:
                for t in child.threads:
                    t.join(timeout=max(0.0, deadline - time.monotonic()))
        finally:
            for s, handler in old.items():
                signal.signal(s, handler)
            for child in self.children:
                if child.log is not None:
                    with contextlib.suppress(OSError):
                        child.log.close()
        if self._signals:
            return 0
        return 1 if failed is not None else 0


def show_args(description: LaunchDescription) -> None:
    """Print the declared launch arguments like ``ros2 launch --show-args``."""
    if not description.arguments:
        print("No arguments.")
        return
    print("Arguments (pass arguments as '<name>:=<value>'):")
    for arg in description.arguments:
        print(f"\n    '{arg.name}':")
        print(f"        {arg.description or 'no description given'}")
        print(f"        (default: '{arg.default}')" if arg.default is not None else "")


def start(options: Options) -> int:
    """Load, check and run (or print) the launch file; returns the exit code."""
    try:
        description = load(options.file, options.overrides, lenient=options.show_args)
        if options.show_args:
            show_args(description)
            return 0
        plan = resolve(description)
    except LaunchError as exc:
        return fail(PROG, exc, EXIT_USAGE)
    for name in description.unused_overrides:
        declared = ", ".join(sorted({a.name for a in description.arguments})) or "none"
        print(
            f"[launch] warning: '{name}' is not an argument of {options.file} "
            f"(declared: {declared})",
            file=sys.stderr,
        )
    if options.print_only:
        for spec, cmd in plan:
            print(f"{spec.label}: {shlex.join(cmd)}")
        return 0
    for message in description.messages:
        print(f"[launch] {message}", flush=True)
    if not plan:
        print("[launch] the launch file starts no node", file=sys.stderr)
        return 0
    return Supervisor(plan).run()


def main(argv: list[str]) -> int:
    """Entry point of `visforce launch`; returns the exit code."""
    return run_command(PROG, USAGE, __doc__, parse_args, start, argv)
