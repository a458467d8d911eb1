"""Run a launch file until its sim has run its sim time, for the demos (``make demo``,
``make demo-sipvs``).

``run_launch`` starts ``visforce launch FILE name:=value ...`` in a process group of its
own, copies every output line to a log file, shows a progress line from the sim's ``t = ...``
lines, and stops the graph (SIGINT to its process group) once the sim logs that
``max_duration_s`` was reached, or when the graph ends or ``timeout_s`` of wall time passes.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

RTF_LINE = re.compile(
    r"after ([\d.]+) s of wall time \(real-time factor ([\d.]+)\)"
    r"(?:; this process: ([\d.]+) ms of CPU per step)?"
)
PROGRESS = re.compile(r"\[(?:eih\.)?sim\].*t = ([\d.]+) s")


@dataclass
class LaunchResult:
    done: bool  # the sim reached max_duration_s
    sim_wall_s: float | None = None  # wall time of the sim's steps
    real_time_factor: float | None = None
    sim_cpu_ms_per_step: float | None = None
    wall_s: float = 0.0
    tail: list[str] = field(default_factory=list)  # lines after the stop (e.g. summaries)


def run_launch(
    launch_file: str | Path,
    args: Sequence[str],
    log_path: str | Path,
    duration_s: float,
    label: str = "demo",
    timeout_s: float | None = None,
    on_line: Callable[[str], None] | None = None,
    on_start: Callable[[int], None] | None = None,
) -> LaunchResult:
    """Run the launch file with ``args`` (``name:=value``) until the sim is done.
    ``on_start`` gets the launch process's pid (e.g. to monitor its processes)."""
    cmd = [sys.executable, "-m", "visforce_cli.cli", "launch", str(launch_file), *args]
    log = open(log_path, "w")  # noqa: SIM115 - closed below, after the stream ends
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        bufsize=1,
    )
    wall0 = time.monotonic()
    if on_start is not None:
        on_start(proc.pid)
    res = LaunchResult(False)
    try:
        for line in proc.stdout:
            log.write(line)
            if on_line is not None:
                on_line(line)
            m = PROGRESS.search(line)
            if m:
                el = time.monotonic() - wall0
                print(
                    f"\r[{label}] sim t = {float(m.group(1)):5.1f} / {duration_s:g} s, "
                    f"wall {el:5.1f} s",
                    end="",
                    flush=True,
                )
            m = RTF_LINE.search(line)
            if m:
                res.sim_wall_s, res.real_time_factor = float(m.group(1)), float(m.group(2))
                res.sim_cpu_ms_per_step = float(m.group(3)) if m.group(3) else None
                res.done = True
                break
            if "fatal" in line or "Traceback" in line:
                print(f"\n[{label}] {line.strip()}")
            if timeout_s is not None and time.monotonic() - wall0 > timeout_s:
                print(f"\n[{label}] no end after {timeout_s:g} s of wall time: stopping")
                break
        if res.done:
            time.sleep(1.0)  # let the last messages reach the recorder
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        for line in proc.stdout:
            log.write(line)
            res.tail.append(line)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        log.close()
    res.wall_s = time.monotonic() - wall0
    print()
    return res
