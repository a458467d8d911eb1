"""Per-process CPU, memory and file descriptors of a running graph, read from ``/proc``.

:class:`ProcessMonitor` samples every process of a launch (the ``visforce launch`` process and
its descendants: the container or the nodes, the tracker, the sim's renderer) every
``period_s`` in a thread of its own: CPU time (user + system), resident memory (``VmRSS``) and
the count of open file descriptors. Each process is named by its ROS node name
(``__node:=``) or its executable. ``make soak`` reports growth per minute from it, and
``realtime_bench`` the CPU per step of each process.
"""

from __future__ import annotations

import os
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
_NODE = re.compile(r"__node:=([A-Za-z0-9_]+)")


def _children(root: int) -> list[int]:
    """``root`` and its descendants (from /proc/<pid>/stat's parent pid)."""
    parent: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        parent[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += [c for c, p in parent.items() if p == pid]
    return out


def process_name(pid: int) -> str:
    """The ROS node name of ``pid`` (its ``__node:=`` remap), else its executable's name."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    args = [a.decode(errors="replace") for a in argv if a]
    for a in args:
        m = _NODE.search(a)
        if m:
            return m.group(1)
    for a in args:
        if "multiprocessing.spawn" in a or "render_process" in a:
            return "renderer"
        if "resource_tracker" in a:
            return "resource_tracker"
    exe = next((a for a in args if not a.endswith("python") and not a.startswith("-")), "")
    return os.path.basename(exe) or str(pid)


@dataclass
class Sample:
    t: float  # [s] monotonic
    cpu_s: float  # user + system CPU time so far
    rss_kb: int
    fds: int


def sample(pid: int) -> Sample | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        rss = 0
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1])
                break
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, IndexError, ValueError):
        return None
    cpu = (int(stat[11]) + int(stat[12])) / _TICK  # utime, stime
    return Sample(time.monotonic(), cpu, rss, fds)


@dataclass
class ProcessMonitor:
    """Sample the processes under ``root`` every ``period_s`` until :meth:`stop`."""

    root: int
    period_s: float = 1.0
    series: dict[str, list[Sample]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._names: dict[int, str] = {}
        self._thread = threading.Thread(target=self._run, name="procmon", daemon=True)

    def start(self) -> ProcessMonitor:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.take()
            self._stop.wait(self.period_s)

    def take(self) -> None:
        for pid in _children(self.root):
            if pid not in self._names:
                name = process_name(pid)
                if name in ("visforce", "cli") or pid == self.root:
                    name = "launch"
                while name in self._names.values():
                    name += "'"
                self._names[pid] = name
            s = sample(pid)
            if s is not None:
                self.series.setdefault(self._names[pid], []).append(s)

    def cpu_ms_per_s(self, name: str, t0: float, t1: float) -> float | None:
        """CPU of process ``name`` between monotonic ``t0`` and ``t1`` [ms per s of wall]:
        at 1 kHz, the CPU per step in ms."""
        s = [x for x in self.series.get(name, []) if t0 <= x.t <= t1]
        if len(s) < 2 or s[-1].t <= s[0].t:
            return None
        return 1e3 * (s[-1].cpu_s - s[0].cpu_s) / (s[-1].t - s[0].t)

    def table(self) -> dict[str, list[list[float]]]:
        """Every sample, by process: [t from the first sample, cpu_s, rss_kb, fds]."""
        t0 = min((v[0].t for v in self.series.values() if v), default=0.0)
        return {
            name: [[round(x.t - t0, 3), x.cpu_s, x.rss_kb, x.fds] for x in v]
            for name, v in self.series.items()
        }
