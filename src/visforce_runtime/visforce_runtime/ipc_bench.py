"""Message cost benchmark: what one lockstep message costs inside a process and between two.

    visforce run visforce_runtime ipc_bench [--seconds 3]

A ping-pong of ``sensor_msgs/JointState`` (2 joints) and ``std_msgs/Int64``, each message
published only when the previous one has been answered, the way a lockstep graph passes its
messages. Four layouts, one after the other in a private ROS domain on loopback:
1. ``one process, intra-process``: both nodes in one process, spun by one ``EventsExecutor``
   thread, messages handed over by :mod:`visforce_runtime.intra` (what ``visforce_tools
   container`` runs with ``use_intra_process_comms``, as ``make demo`` does);
2. ``one process``: the same through Fast DDS (the container without it);
3. ``two processes``: the echo node in a child process, both on ``EventsExecutor``;
4. ``two processes, SingleThreadedExecutor``: the same with rclpy's Python executor.
Every message is a new one (what the intra-process ownership rule asks of a publisher).
For each it prints the wall time per message and the CPU per message (user + system of the
process(es), every thread included). These are the figures docs/ARCHITECTURE.md
("Processes") and ``node_main.make_executor`` quote.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

QOS_DEPTH = 1000


def _executor(kind: str):
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def _echo_node(name: str = "ipc_echo"):
    """Answers each /ping JointState with an Int64 on /pong."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Int64

    node = rclpy.create_node(name)
    node.pings = 0
    pub = node.create_publisher(Int64, "/pong", _qos())

    def on_ping(msg: JointState) -> None:
        pub.publish(Int64(data=msg.header.stamp.nanosec))
        node.pings += 1

    node.create_subscription(JointState, "/ping", on_ping, _qos())
    return node


def echo_main(executor: str) -> int:
    """The child process of the two-process layouts: echo until SIGINT, then print the CPU
    time spent from the first ping on (the ping side warms up with 50 messages first)."""
    import signal

    import rclpy

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = _echo_node()
    ex = _executor(executor)
    ex.add_node(node)
    print("ready", flush=True)
    while not stop and node.pings < 1:
        ex.spin_once(timeout_sec=0.05)
    c0 = time.process_time()
    while not stop:
        ex.spin_once(timeout_sec=0.1)
    print(f"cpu {time.process_time() - c0:.6f}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def ping(
    executor: str, seconds: float, in_process: bool, intra: bool = False
) -> tuple[int, float, float, float]:
    """Ping-pong for ``seconds``; returns (round trips, wall [s], CPU here, CPU of the echo).
    ``intra``: both nodes in this process, adopted by :class:`visforce_runtime.intra.IntraProcess`.
    """
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Int64

    rclpy.init()
    node = rclpy.create_node("ipc_ping")
    pub = node.create_publisher(JointState, "/ping", _qos())
    state = {"n": 0, "run": False}
    names = ["joint1", "joint2"]

    def make() -> JointState:
        msg = JointState(name=names, position=[0.1, 0.2], velocity=[0.0, 0.0])
        msg.effort = [0.0, 0.0]
        msg.header.stamp.nanosec = state["n"] % 1_000_000_000
        return msg

    def on_pong(_: Int64) -> None:
        state["n"] += 1
        if state["run"]:
            pub.publish(make())

    node.create_subscription(Int64, "/pong", on_pong, _qos())
    ex = _executor(executor)
    ex.add_node(node)
    child = None
    if in_process:
        echo = _echo_node()
        ex.add_node(echo)
        if intra:
            from visforce_runtime.intra import IntraProcess

            manager = IntraProcess()
            manager.adopt(node)
            manager.adopt(echo)
    else:
        cmd = [sys.executable, "-m", "visforce_runtime.ipc_bench", "--echo", executor]
        child = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the echo process did not start")
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < 1 or node.count_publishers("/pong") < 1:
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise RuntimeError("ping and echo did not match within 10 s")
    state["run"] = True
    pub.publish(make())
    while state["n"] < 50:  # warm up: discovery settled, the echo's CPU clock started
        ex.spin_once(timeout_sec=0.2)
    n0, c0, t0 = state["n"], time.process_time(), time.monotonic()
    while time.monotonic() - t0 < seconds:
        ex.spin_once(timeout_sec=0.2)
    wall, cpu, trips = time.monotonic() - t0, time.process_time() - c0, state["n"] - n0
    state["run"] = False
    echo_cpu = 0.0
    if child is not None:  # its CPU from matching on: discovery and the window
        child.send_signal(signal.SIGINT)
        out, _ = child.communicate(timeout=30.0)
        for line in out.splitlines():
            if line.startswith("cpu "):
                echo_cpu = float(line.split()[1])
    node.destroy_node()
    rclpy.try_shutdown()
    return trips, wall, cpu, echo_cpu


def _run_layout(
    label: str, executor: str, in_process: bool, seconds: float, domain: int, intra: bool
) -> str:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, "-m", "visforce_runtime.ipc_bench", "--layout", executor]
    cmd += ["--seconds", str(seconds)] + (["--in-process"] if in_process else [])
    cmd += ["--intra"] if intra else []
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=seconds + 90.0)
    if out.returncode != 0:
        return f"{label}: failed: {out.stderr.strip().splitlines()[-1:]}"
    trips, wall, cpu, echo_cpu = (float(x) for x in out.stdout.split())
    msgs = 2 * trips
    if not msgs:
        return f"{label}: no message went round"
    return (
        f"{label}: {1e6 * wall / msgs:6.1f} us wall, {1e6 * (cpu + echo_cpu) / msgs:6.1f} us CPU "
        f"per message ({int(msgs)} messages in {wall:.1f} s)"
    )


def main(args: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="ipc_bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="ping-pong time per layout")
    ap.add_argument("--domain-id", type=int, default=97, help="private ROS domain (0-232)")
    ap.add_argument("--echo", choices=("events", "single"), help=argparse.SUPPRESS)
    ap.add_argument("--layout", choices=("events", "single"), help=argparse.SUPPRESS)
    ap.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--intra", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(args)
    if a.echo:
        return echo_main(a.echo)
    if a.layout:
        trips, wall, cpu, echo_cpu = ping(a.layout, a.seconds, a.in_process, a.intra)
        print(trips, wall, cpu, echo_cpu)
        return 0
    layouts = [
        ("one process, intra-process             ", "events", True, True),
        ("one process, EventsExecutor            ", "events", True, False),
        ("two processes, EventsExecutor          ", "events", False, False),
        ("two processes, SingleThreadedExecutor  ", "single", False, False),
    ]
    print("lockstep ping-pong of JointState / Int64 (each sent when the last was answered):")
    for label, executor, in_process, intra in layouts:  # one after the other, in one domain
        print(_run_layout(label, executor, in_process, a.seconds, a.domain_id, intra), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
