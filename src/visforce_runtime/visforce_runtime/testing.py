"""Test harness: isolated ROS domains, in-process and subprocess nodes with guaranteed teardown.

Every test gets its own ``ROS_DOMAIN_ID`` (see :func:`domain_id_for`), so tests and xdist
workers never hear each other. In-process nodes run in their own :class:`rclpy.Context` on an
executor thread; subprocess nodes run in their own process group and are TERM-then-KILLed at
teardown even when the test fails.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# Fast DDS maps a domain to UDP ports 7400 + 250*id; ids above 232 overflow. We use 1..200,
# split into one block per xdist worker.
_DOMAIN_FIRST = 1
_DOMAIN_BLOCK = 24
_counter = 0
_counter_lock = threading.Lock()


def domain_id_for(worker: str | None = None) -> int:
    """A fresh domain id for this process's next test: unique across xdist workers."""
    global _counter
    worker = worker if worker is not None else os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int("".join(c for c in worker if c.isdigit()) or 0) % 8
    with _counter_lock:
        _counter += 1
        offset = _counter % _DOMAIN_BLOCK
    return _DOMAIN_FIRST + index * _DOMAIN_BLOCK + offset


def wait_for(predicate: Callable[[], Any], timeout: float, interval: float = 0.01) -> Any:
    """Poll ``predicate`` until it returns a truthy value or ``timeout`` s pass; return it."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            return value
        time.sleep(interval)


class RosTestEnv:
    """One test's ROS world: a private context, an executor thread and child processes."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._nodes: list[Node] = []
        self._procs: list[subprocess.Popen] = []

    def _spin(self) -> None:
        with contextlib.suppress(Exception):
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)

    @property
    def env(self) -> dict[str, str]:
        """Environment for child processes: this test's domain, loopback-only discovery."""
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def node(self, name: str, **kwargs: Any) -> Node:
        """A plain node in this test's context, spun by the executor thread."""
        node = Node(name, context=self.context, **kwargs)
        return self.add(node)

    def add(self, node: Node) -> Node:
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self, cmd: list[str], **kwargs: Any) -> subprocess.Popen:
        """Start a child process in its own process group with this test's environment."""
        kwargs.setdefault("stdout", subprocess.PIPE)
        kwargs.setdefault("stderr", subprocess.STDOUT)
        kwargs.setdefault("text", True)
        proc = subprocess.Popen(
            cmd, env=kwargs.pop("env", self.env), start_new_session=True, **kwargs
        )
        self._procs.append(proc)
        return proc

    def run(
        self, cmd: list[str], timeout: float = 30.0, **kwargs: Any
    ) -> subprocess.CompletedProcess:
        """Run a command to completion with this test's environment."""
        return subprocess.run(
            cmd, env=self.env, capture_output=True, text=True, timeout=timeout, **kwargs
        )

    @staticmethod
    def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 5.0) -> int:
        """Signal a child's process group, escalate to KILL after ``timeout``; return code."""
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5.0)
        return proc.returncode

    def close(self) -> None:
        for proc in self._procs:
            self.stop(proc, signal.SIGTERM, timeout=3.0)
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    with contextlib.suppress(Exception):
                        stream.close()
        for node in self._nodes:
            with contextlib.suppress(Exception):
                self.executor.remove_node(node)
                node.destroy_node()
        with contextlib.suppress(Exception):
            rclpy.shutdown(context=self.context)
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.executor.shutdown(timeout_sec=1.0)


@contextlib.contextmanager
def ros_test_env(domain_id: int | None = None) -> Iterator[RosTestEnv]:
    env = RosTestEnv(domain_id if domain_id is not None else domain_id_for())
    try:
        yield env
    finally:
        env.close()


class Collector:
    """Subscribes to a topic and keeps every message received (thread-safe)."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: Any = 100) -> None:
        self.messages: list[Any] = []
        self._lock = threading.Lock()
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos)

    def _cb(self, msg: Any) -> None:
        with self._lock:
            self.messages.append(msg)

    def __len__(self) -> int:
        with self._lock:
            return len(self.messages)

    def wait(self, count: int, timeout: float) -> list[Any]:
        wait_for(lambda: len(self) >= count, timeout)
        with self._lock:
            return list(self.messages)
