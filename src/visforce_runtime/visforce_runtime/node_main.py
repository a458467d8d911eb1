"""The one ``main()`` every visforce node uses: init, spin, clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

_STOP = threading.Event()  # set by the first SIGINT/SIGTERM
DRAIN_S = 0.2  # [s] after a stop request: callbacks still served (inputs already received)
SPIN_SLICE_S = 0.05  # [s] spin() reads the stop flag at least this often
_NEVER = Future()  # never completes: spin_until_future_complete then runs to its timeout
SWITCH_INTERVAL_S = 2e-4  # [s] sys.setswitchinterval of every node process
FLUSH_TIMEOUT_S = 1.5  # [s] within `visforce launch`'s 2 s between SIGINT and SIGTERM


def _guard_sim_clock() -> None:
    """rclpy's TimeSource (``use_sim_time``) raised ValueError on a /clock message with a
    negative ``sec`` inside its subscription callback: the spin ended and the node died (the
    recorder, a sim-time designer). Such a tick is no time: it is dropped, with a warning.
    Patched once, at import, before any node subscribes its bound callback."""
    from rclpy.logging import get_logger
    from rclpy.time_source import TimeSource

    original = TimeSource.clock_callback
    if getattr(original, "_visforce_guarded", False):
        return

    def clock_callback(self, msg) -> None:
        if msg.clock.sec < 0:
            get_logger("time_source").warning(
                f"/clock: tick {msg.clock.sec} s {msg.clock.nanosec} ns is no time; ignored",
                throttle_duration_sec=1.0,
            )
            return
        original(self, msg)

    clock_callback._visforce_guarded = True
    TimeSource.clock_callback = clock_callback


_guard_sim_clock()


def _request_stop(signum: int, _frame: object) -> None:
    if _STOP.is_set():  # a second signal: stop now
        raise KeyboardInterrupt
    _STOP.set()


def stop_requested() -> bool:
    """True once SIGINT/SIGTERM asked this node to stop (its loop then ends, see run_node)."""
    return _STOP.is_set()


def make_executor() -> Executor:
    """The executor every visforce node spins: rclpy's C++ ``EventsExecutor``.

    A lockstep message between two processes costs about half the CPU it costs with
    ``SingleThreadedExecutor`` (``visforce run visforce_runtime ipc_bench``; figures in
    docs/PERFORMANCE.md), which decides how fast a lockstep graph of 1 kHz nodes runs.
    Its callbacks get no message info (a two-argument callback is called with the message
    only).
    ``VISFORCE_EXECUTOR=single`` selects the pure-Python executor instead.
    """
    if os.environ.get("VISFORCE_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def executor_alive(executor: Executor) -> bool:
    """False once SIGINT/SIGTERM asked the node to stop, or rclpy.shutdown stopped it."""
    return (
        not _STOP.is_set()
        and executor.context.ok()
        and not getattr(executor, "_is_shutdown", False)
    )


def flush_publishers(node: Node, timeout_s: float = FLUSH_TIMEOUT_S) -> list[str]:
    """Wait until every reliable subscriber acknowledged what ``node`` published (so a
    recorder that lags behind loses nothing when the node exits). Returns the topics that
    were not acknowledged within ``timeout_s`` in all."""
    deadline = time.monotonic() + timeout_s
    late = []
    for pub in list(node.publishers):
        if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            continue
        left = max(0.0, deadline - time.monotonic())
        try:
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(pub.topic_name)
        except Exception:  # a publisher already gone: nothing to wait for
            continue
    return late


def spin(executor: Executor) -> None:
    """Spin until SIGINT/SIGTERM or shutdown, in slices of ``SPIN_SLICE_S``.

    Each slice is one ``spin_until_future_complete`` on a future that never completes: the
    executor dispatches event after event in C++ (cheaper per event than a Python loop of
    ``spin_once``; a lockstep step has about 20 events) and
    returns at the slice's end, when the stop flag and the context are read. (The
    EventsExecutor's own ``spin()``, rclpy 7.1.6, holds the GIL while it waits and never
    returns on a signal.)"""
    while not _STOP.is_set():
        executor.spin_until_future_complete(_NEVER, timeout_sec=SPIN_SLICE_S)
        if not executor_alive(executor):
            return


def spin_for(executor: Executor, seconds: float) -> None:
    """Dispatch events for up to ``seconds`` (returns then, or when the executor stops): one
    ``spin_until_future_complete`` on a future that never completes, so the events are
    dispatched in C++ as in :func:`spin` (a realtime loop's wait for its next deadline)."""
    executor.spin_until_future_complete(_NEVER, timeout_sec=max(0.0, seconds))


def request_stop() -> None:
    """Ask this process's nodes to stop, as SIGINT would (e.g. a recorder's time limit)."""
    _STOP.set()


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT/SIGTERM. Returns exit code.

    ``args`` defaults to ``sys.argv`` so that ``--ros-args -p x:=1 -r a:=b`` work as with any
    ROS 2 node. See :func:`run_nodes` for the stop sequence.
    """
    return run_nodes(lambda: [factory()], args, getattr(factory, "__name__", "node"))


def run_nodes(
    factory: Callable[[], list[Node]], args: list[str] | None = None, what: str = "node"
) -> int:
    """Create the nodes from ``factory`` (one process, one executor thread) and spin them until
    SIGINT/SIGTERM. Returns the exit code.

    SIGINT and SIGTERM end the spin loop (a second one interrupts at once). The nodes then
    serve callbacks for ``DRAIN_S`` more (what already arrived is answered), wait up to
    ``FLUSH_TIMEOUT_S`` for their reliable subscribers to acknowledge what they published
    (:func:`flush_publishers`), so that a shutdown of the whole graph loses no message on its
    way to the recorder; a node's ``finish(executor)`` then runs (a recorder records the tail)
    and the nodes are destroyed, last created first. A node with its own loop
    (``node.spin(executor)``, which must stop when :func:`executor_alive` turns false) drives
    the executor; at most one node of a process may have one.
    """
    # Threads (executor, render, deadline loops) hand the GIL over within 0.2 ms rather than
    # the default 5 ms, which would make a 1 kHz loop miss its deadlines.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    rclpy.init(
        args=sys.argv if args is None else args, signal_handler_options=SignalHandlerOptions.NO
    )
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    nodes: list[Node] = []
    code = 0
    try:
        nodes = factory()
        loops = [n for n in nodes if callable(getattr(n, "spin", None))]
        if len(loops) > 1:
            names = ", ".join(n.get_name() for n in loops)
            raise ValueError(f"nodes {names} each run their own loop; one process runs one")
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        if loops:
            loops[0].spin(executor)
        else:
            spin(executor)
        if executor.context.ok():
            if _STOP.is_set():  # answer what already arrived (e.g. the last state of a run)
                end = time.monotonic() + DRAIN_S
                while time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.02)
            for node in nodes:
                late = flush_publishers(node)
                if late:
                    print(
                        f"[{node.get_name()}] not acknowledged within {FLUSH_TIMEOUT_S} s at "
                        f"exit: {', '.join(late)}",
                        file=sys.stderr,
                    )
            for node in nodes:
                finish = getattr(node, "finish", None)
                if callable(finish):
                    finish(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that dies says why, and exits non-zero
        if nodes and not nodes[0].context.ok():
            pass  # e.g. a publish racing Ctrl-C after rclpy shut down: a clean exit
        else:
            name = nodes[0].get_name() if len(nodes) == 1 else what
            where = traceback.extract_tb(exc.__traceback__)[-1]
            print(
                f"[{name}] fatal: {type(exc).__name__}: {exc} "
                f"({where.filename.rsplit('/', 1)[-1]}:{where.lineno})",
                file=sys.stderr,
            )
            code = 1
    finally:
        for node in reversed(nodes):
            try:
                node.destroy_node()
            except Exception as exc:  # one node failing to close must not keep the others open
                print(f"[{node.get_name()}] destroy failed: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
    return code
