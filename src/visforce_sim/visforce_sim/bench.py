"""Sim benchmark: real-time factor in lockstep, CPU share and step lateness in realtime.

    visforce run visforce_sim sim_bench [--seconds 10]

Runs, each in a private ROS domain on loopback, with the camera on (640x480 at 30 Hz):
1. lockstep: the sim against the trivial ``echo_controller`` for ``--seconds`` of sim time;
   prints the real-time factor (sim time / wall time) the sim measured;
2. realtime: the sim on the wall clock with the echo controller for ``--seconds``; prints the
   sim process's CPU share (utime + stime over wall time, % of one core) and the p50/p99/max
   lateness of its 1 kHz steps and its resynchronisations (the sim's default parameters:
   the normal scheduling policy, no CPU pinning).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from ament_index_python.packages import get_package_prefix


def find_executable(package: str, executable: str) -> str:
    """``<prefix>/lib/<package>/<executable>`` of an installed console script."""
    return os.path.join(get_package_prefix(package), "lib", package, executable)


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _start(cmd: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def lockstep_rtf(seconds: float, domain: int) -> str:
    env = _env(domain)
    sim = _start(
        [
            find_executable("visforce_sim", "sim"),
            "--ros-args",
            "-p",
            f"max_duration_s:={seconds}",
            "-p",
            "camera.enabled:=true",
        ],
        env,
    )
    echo = _start([find_executable("visforce_sim", "echo_controller")], env)
    out = ""
    deadline = time.monotonic() + 60 + 10 * seconds
    try:
        for line in sim.stdout:
            out += line
            if "max_duration_s reached" in line or time.monotonic() > deadline:
                break
    finally:
        _stop(sim, echo)
    m = re.search(r"after ([\d.]+) s of wall time \(real-time factor ([\d.]+)\)", out)
    if not m:
        return f"lockstep: no result; sim said:\n{out[-2000:]}"
    return (
        f"lockstep real-time factor (camera on, echo controller): {m.group(2)} "
        f"({seconds:g} s of sim time in {m.group(1)} s)"
    )


def realtime_cpu(seconds: float, domain: int) -> str:
    env = _env(domain)
    sim = _start(
        [
            find_executable("visforce_sim", "sim"),
            "--ros-args",
            "-p",
            "clock_mode:=realtime",
            "-p",
            "camera.enabled:=true",
        ],
        env,
    )
    echo = _start([find_executable("visforce_sim", "echo_controller")], env)
    time.sleep(3.0)  # start-up (imports, GL context) is not steady state
    c0, t0 = _cpu_seconds(sim.pid), time.monotonic()
    time.sleep(seconds)
    c1, t1 = _cpu_seconds(sim.pid), time.monotonic()
    _stop(sim, echo)
    out = sim.stdout.read()
    m = re.search(r"realtime step lateness .*", out)
    share = 100.0 * (c1 - c0) / (t1 - t0)
    lat = m.group(0) if m else f"no lateness summary; sim said:\n{out[-2000:]}"
    return f"realtime sim CPU share (camera on): {share:.1f} % of one core\n{lat}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sim_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    base = 150 + os.getpid() % 40
    print(lockstep_rtf(args.seconds, base), flush=True)
    print(realtime_cpu(args.seconds, base + 1), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
