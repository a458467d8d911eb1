"""Recorder benchmark: 30 Hz 640x480 rgb8 images + 1 kHz wrench + 1 kHz joint states.

    bag_bench [--duration 30] [--compression none|lz4|zstd] [--output DIR] [--keep]
    (or: python -m visforce_cli.bag_bench ...)

A publisher process sends the three streams (reliable, 5 s of keep-last history for the 1 kHz
streams, so that every loss is the recorder's) and counts what it sent; ``visforce bag
record`` records them in its own process. At the end
the bag is read back and the per-topic losses, the recorder's CPU share (user+system time over
the wall time of the recording, in % of one core) and the write rate [MB/s] are printed. Exit
code 0 when nothing was lost. The benchmark runs in a private ROS domain (``--domain-id``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TOPICS = {
    "/camera/image_raw": ("sensor_msgs/msg/Image", 30.0),
    "/jr3/wrench": ("geometry_msgs/msg/WrenchStamped", 1000.0),
    "/joint_states": ("sensor_msgs/msg/JointState", 1000.0),
}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a process, from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def publish(duration: float) -> int:
    """The publisher process: wait for a subscriber on every topic, publish, print counts."""
    import numpy as np
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, JointState

    rclpy.init()
    node = rclpy.create_node("bag_bench_publisher")
    # 5 s of history: a 1 kHz sample lost on the wire (the 921 kB images travel as UDP
    # fragments, too large for Fast DDS's shared-memory segment) is repaired only after the
    # next heartbeat (up to 3 s); a shorter keep-last history drops it before that
    qos_fast = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    qos_image = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub_img = node.create_publisher(Image, "/camera/image_raw", qos_image)
    pub_w = node.create_publisher(WrenchStamped, "/jr3/wrench", qos_fast)
    pub_js = node.create_publisher(JointState, "/joint_states", qos_fast)
    img = Image(height=480, width=640, encoding="rgb8", step=640 * 3)
    img.data = np.random.default_rng(0).integers(0, 256, 640 * 480 * 3, dtype=np.uint8).tobytes()
    wrench = WrenchStamped()
    wrench.header.frame_id = "jr3"
    js = JointState(name=["joint1", "joint2"], position=[0.0, 0.0], velocity=[0.0, 0.0])
    pubs = (pub_img, pub_w, pub_js)
    deadline = time.monotonic() + 60.0
    while any(p.get_subscription_count() == 0 for p in pubs):
        if time.monotonic() > deadline:
            print(json.dumps({"error": "no subscriber within 60 s"}), flush=True)
            return 1
        time.sleep(0.05)
    time.sleep(1.0)  # let the reliable endpoints finish matching
    sent = dict.fromkeys(TOPICS, 0)
    print(json.dumps({"started": time.time()}), flush=True)
    start = time.monotonic()
    k = 0
    next_image = start
    while True:
        now = time.monotonic()
        if now - start >= duration:
            break
        stamp = node.get_clock().now().to_msg()
        wrench.header.stamp = stamp
        wrench.wrench.force.z = float(k)  # the sequence number: losses can be located
        pub_w.publish(wrench)
        js.header.stamp = stamp
        js.position = [k * 1e-4, -k * 1e-4]
        pub_js.publish(js)
        sent["/jr3/wrench"] += 1
        sent["/joint_states"] += 1
        if now >= next_image:
            img.header.stamp = stamp
            pub_img.publish(img)
            sent["/camera/image_raw"] += 1
            next_image += 1.0 / 30.0
        k += 1
        time.sleep(max(0.0, start + k * 0.001 - time.monotonic()))
    elapsed = time.monotonic() - start
    for p in pubs:
        p.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
    print(json.dumps({"sent": sent, "elapsed": elapsed}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run(args: argparse.Namespace) -> int:
    from visforce_cli import bagio

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(args.domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    work = Path(args.output) if args.output else Path(tempfile.mkdtemp(prefix="bag_bench_"))
    bag_dir = work / "bench" if args.output is None else work
    cmd = [
        sys.executable,
        "-m",
        "visforce_cli.cli",
        "bag",
        "record",
        *TOPICS,
        "-o",
        str(bag_dir),
    ]
    cmd += ["--compression-format", args.compression]
    rec = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,
    )  # fmt: skip
    pub = subprocess.Popen(
        [sys.executable, "-m", "visforce_cli.bag_bench", "--publisher", "--duration",
         str(args.duration)],
        env=env, stdout=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        line = json.loads(pub.stdout.readline() or "{}")
        if "started" not in line:
            print(f"bag_bench: publisher failed: {line}", file=sys.stderr)
            return 2
        cpu0, wall0 = _cpu_seconds(rec.pid), time.monotonic()
        result = json.loads(pub.stdout.readline() or "{}")
        cpu1, wall1 = _cpu_seconds(rec.pid), time.monotonic()
        pub.wait(timeout=30)
        time.sleep(0.5)
        os.killpg(rec.pid, signal.SIGINT)
        rec_out, _ = rec.communicate(timeout=60)
    finally:
        for proc in (pub, rec):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    sent = result.get("sent", {})
    bag = bagio.open_bag(bag_dir)
    recorded = {t: (bag.topics[t].message_count if t in bag.topics else 0) for t in TOPICS}
    lost = {t: sent.get(t, 0) - recorded[t] for t in TOPICS}
    wall = wall1 - wall0
    mb = bag.size / 1e6
    print(f"bag_bench: {result.get('elapsed', 0.0):.1f} s of publishing, bag {bag_dir} "
          f"(compression {args.compression})")  # fmt: skip
    print(f"{'topic':<20} {'rate':>7} {'sent':>7} {'recorded':>9} {'lost':>5}")
    for t, (_, rate) in TOPICS.items():
        print(f"{t:<20} {rate:>5.0f}Hz {sent.get(t, 0):>7} {recorded[t]:>9} {lost[t]:>5}")
    print(f"recorder CPU: {100.0 * (cpu1 - cpu0) / wall:.1f} % of one core "
          f"({cpu1 - cpu0:.1f} s CPU in {wall:.1f} s)")  # fmt: skip
    print(f"write rate: {mb / wall:.1f} MB/s ({mb:.0f} MB in {wall:.1f} s)")
    if lost["/jr3/wrench"]:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.serialization import deserialize_message

        seen = {
            int(deserialize_message(m.data, WrenchStamped).wrench.force.z)
            for m in bag.messages(["/jr3/wrench"])
        }
        missing = sorted(set(range(sent["/jr3/wrench"])) - seen)
        print(f"missing /jr3/wrench sequence numbers: {missing[:20]}")
    ok = all(v == 0 for v in lost.values()) and bool(sent)
    print(f"result: {'PASS' if ok else 'FAIL'} ({sum(lost.values())} lost)")
    if args.output is None and not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    elif rec_out:
        print(rec_out.strip().splitlines()[-1])
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    """Console script ``bag_bench``."""
    parser = argparse.ArgumentParser(prog="bag_bench", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0, help="[s] (default 30)")
    parser.add_argument("--compression", choices=["none", "lz4", "zstd"], default="none")
    parser.add_argument("--output", help="bag directory to keep (default: a temporary one)")
    parser.add_argument("--keep", action="store_true", help="keep the temporary bag")
    parser.add_argument("--domain-id", type=int, default=200 + os.getpid() % 30)
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if not args.duration > 0:
        parser.error(f"--duration must be positive, got {args.duration}")
    if args.publisher:
        return publish(args.duration)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
