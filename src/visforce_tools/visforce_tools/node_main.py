"""The one ``main()`` every visforce node uses: init, spin, clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def make_executor() -> Executor:
    """The executor every visforce node spins: rclpy's C++ ``EventsExecutor``.

    It dispatches a message in about 100 us of CPU where ``SingleThreadedExecutor`` spends
    about 320 us (a JointState stream between two processes on this 2-core machine), which
    decides how fast a lockstep graph of 1 kHz nodes runs. Its callbacks get no message info
    (a two-argument callback is called with the message only).
    ``VISFORCE_EXECUTOR=single`` selects the pure-Python executor instead.
    """
    if os.environ.get("VISFORCE_EXECUTOR", "events") == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def executor_alive(executor: Executor) -> bool:
    """False once SIGINT/SIGTERM (rclpy's handlers) or rclpy.shutdown stopped the executor."""
    return executor.context.ok() and not getattr(executor, "_is_shutdown", False)


def spin(executor: Executor) -> None:
    """Spin until SIGINT/SIGTERM or shutdown. A loop of ``spin_once``: the EventsExecutor's
    own ``spin()`` (rclpy 7.1.6) holds the GIL while it waits, so it never returns on a
    signal and burns a core."""
    while executor_alive(executor):
        executor.spin_once(timeout_sec=0.2)


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT/SIGTERM. Returns exit code.

    ``args`` defaults to ``sys.argv`` so that ``--ros-args -p x:=1 -r a:=b`` work as with any
    ROS 2 node. rclpy's own handlers treat SIGTERM like SIGINT: both shut the executor down,
    so a launcher's TERM ends the node cleanly. A node with its own loop (``node.spin``) must
    stop when :func:`executor_alive` turns false.
    """
    # Threads (executor, render, deadline loops) hand the GIL over within 0.2 ms rather than
    # the default 5 ms, which would make a 1 kHz loop miss its deadlines.
    sys.setswitchinterval(2e-4)
    rclpy.init(args=sys.argv if args is None else args)
    node = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        own_loop = getattr(node, "spin", None)  # a node may run its own loop (deadline-driven)
        if callable(own_loop):
            own_loop(executor)
        else:
            spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that dies says why, and exits non-zero
        if node is not None and not node.context.ok():
            pass  # e.g. a publish racing Ctrl-C after rclpy shut down: a clean exit
        else:
            name = node.get_name() if node is not None else getattr(factory, "__name__", "node")
            where = traceback.extract_tb(exc.__traceback__)[-1]
            print(
                f"[{name}] fatal: {type(exc).__name__}: {exc} "
                f"({where.filename.rsplit('/', 1)[-1]}:{where.lineno})",
                file=sys.stderr,
            )
            code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
