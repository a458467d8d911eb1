"""The one ``main()`` every visforce node uses: init, spin, clean shutdown on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import sys
import traceback
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT/SIGTERM. Returns exit code.

    ``args`` defaults to ``sys.argv`` so that ``--ros-args -p x:=1 -r a:=b`` work as with any
    ROS 2 node. SIGTERM is treated like SIGINT, so a launcher's TERM ends the node cleanly.
    """
    rclpy.init(args=sys.argv if args is None else args)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    code = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # a node that dies says why, and exits non-zero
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
