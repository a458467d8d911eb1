"""Unit test of visforce_runtime.rt: SCHED_FIFO for the realtime 1 kHz nodes (no ROS)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from visforce_runtime.rt import set_fifo_priority

pytestmark = pytest.mark.unit

PROBE = textwrap.dedent("""
    import os, sys, threading, time
    from visforce_runtime.rt import set_fifo_priority
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    problem = set_fifo_priority(int(sys.argv[1]))
    if problem:
        print("FAIL", problem)
        sys.exit(0)
    fifo = os.SCHED_FIFO
    policies = {os.sched_getscheduler(int(tid)) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
                for tid in os.listdir("/proc/self/task")}
    prio = os.sched_getparam(0).sched_priority
    pid = os.fork()
    if pid == 0:
        os._exit(0 if os.sched_getscheduler(0) == os.SCHED_OTHER else 3)
    _, status = os.waitpid(pid, 0)
    print("OK", sorted(policies) == [fifo], prio, os.waitstatus_to_exitcode(status))
    stop.set()
    """)


def test_zero_leaves_the_policy_alone() -> None:
    before = os.sched_getscheduler(0)
    assert set_fifo_priority(0) is None
    assert os.sched_getscheduler(0) == before


def test_every_thread_fifo_and_children_normal() -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, "7"], capture_output=True, text=True, timeout=30
    )
    assert out.returncode == 0, out.stderr
    words = out.stdout.split()
    if words[0] == "FAIL":  # not permitted here: the reason names the policy and the cause
        assert "SCHED_FIFO priority 7" in out.stdout
        pytest.skip(out.stdout)
    assert words == ["OK", "True", "7", "0"], out.stdout
