"""Real-time scheduling for the 1 kHz nodes on the wall clock (``clock_mode: realtime``).

A real station runs its servo loop under a real-time policy so that a busy machine delays it
by microseconds, not by a scheduler slice. Under the default policy a realtime graph of
several Python processes on a small machine misses most 1 ms deadlines (docs/PERFORMANCE.md
has the lateness measured with and without it). Nothing here imports rclpy.
"""

from __future__ import annotations

import os


def set_fifo_priority(
    priority: int, pid: int | None = None, reset_on_fork: bool = True
) -> str | None:
    """Put every thread of process ``pid`` (default: this one) under SCHED_FIFO at
    ``priority`` (1-98; 0 leaves the policy alone). With ``reset_on_fork`` threads and
    processes started later begin under the normal policy (SCHED_RESET_ON_FORK), so e.g. a
    renderer does not compete with the loop; without it (for a process that is still starting
    its threads) they inherit the priority. The kernel's RT throttling
    (``/proc/sys/kernel/sched_rt_runtime_us``) still leaves the rest of the machine 5 %.

    Returns None on success, else why it failed (the caller logs it and runs on).
    """
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO: not supported on this platform"
    policy = os.SCHED_FIFO | (getattr(os, "SCHED_RESET_ON_FORK", 0) if reset_on_fork else 0)
    try:
        for tid in sorted(int(t) for t in os.listdir(f"/proc/{pid or 'self'}/task")):
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
            except ProcessLookupError:  # a thread that just ended
                continue
    except (PermissionError, OSError) as exc:
        return (
            f"SCHED_FIFO priority {priority}: {exc} (needs root, CAP_SYS_NICE or an rtprio "
            "limit); running under the normal policy"
        )
    return None
