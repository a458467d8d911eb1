"""Integration: the whole graph in lockstep on a short (4.7 s) task, through visforce launch."""

from __future__ import annotations

import re
import signal
import sys

import numpy as np
import pytest

from visforce_bringup.reports import load_run, run_metrics
from visforce_runtime.testing import wait_for

# measured on this task (seed 0; both layouts give the same figures), 2026-12-17: first contact
# 3.41 s (the seek of the constrained phase), touchdown 6.08 N, 0 separations, 0 steps without
# contact, force RMS 0.268 N, image RMS 1.58 px. Limits: those figures + 25 %.
LIMITS = {
    "touchdown_peak_force_N": 7.6,
    "separations": 0,
    "contact_lost_steps": 0,
    "force_rms_error_N": 0.335,
    "image_rms_error_px": 1.98,
}


@pytest.mark.integration
@pytest.mark.timeout(240)
@pytest.mark.parametrize("compose", ["true", "false"], ids=["one-process", "process-per-node"])
def test_short_lockstep_task_tracks_force_and_image(ros, root, tmp_path, compose) -> None:
    bag = tmp_path / "bag"
    launch = ros.start(
        [
            sys.executable,
            "-m",
            "visforce_cli.cli",
            "launch",
            str(root / "config/launch/paper_demo.launch.yaml"),
            f"bag:={bag}",
            "duration:=4.7",
            f"task:={root / 'config/tasks/short_constrained.yaml'}",
            f"compose:={compose}",
        ]
    )
    out: list[str] = []

    def finished() -> bool:
        line = launch.stdout.readline()
        if line:
            out.append(line)
        return bool(re.search(r"max_duration_s reached", line)) or launch.poll() is not None

    assert wait_for(finished, 200.0, 0.0), "".join(out[-30:])
    assert launch.poll() is None, "the graph died:\n" + "".join(out[-30:])
    # SIGINT right away: each node flushes its reliable publishers before it exits, and the
    # recorder records the tail, so no step of the run may be missing from the bag
    assert ros.stop(launch, signal.SIGINT, timeout=15.0) == 0, "".join(out[-30:])
    rest = launch.stdout.read()
    s = load_run(bag)
    steps = np.round(s["t"] * 1000).astype(int)
    assert steps.tolist() == list(range(4701)), f"{len(steps)} of 4701 steps recorded:\n{rest}"
    m = run_metrics(s)
    print({k: m[k] for k in LIMITS})
    # the lockstep graph is deterministic (same seed, same bag, in either layout): the limits
    # are the figures this task gave when they were set, plus a stated margin, so that a
    # change of the controller's behaviour shows here
    for key, limit in LIMITS.items():
        assert m[key] <= limit, (key, m[key], limit, m)
    assert m["torque_saturated_fraction"] == 0.0
    phases = set(np.unique(s["phase"]).tolist())
    assert {0, 3} <= phases, f"INIT and CONSTRAINED expected, saw {phases}"
