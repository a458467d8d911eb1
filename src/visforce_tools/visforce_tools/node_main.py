"""The one ``main()`` every visforce node uses: init, spin, clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def executor_alive(executor: SingleThreadedExecutor) -> bool:
    """False once SIGINT/SIGTERM (rclpy's handlers) or rclpy.shutdown stopped the executor."""
    return executor.context.ok() and not getattr(executor, "_is_shutdown", False)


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
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin = getattr(node, "spin", None)  # a node may run its own loop (deadline-driven)
        if callable(spin):
            spin(executor)
        else:
            executor.spin()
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
