"""Integration: the whole graph in lockstep on a short (3 s) task, through visforce launch."""

from __future__ import annotations

import re
import signal
import sys

import numpy as np
import pytest

from visforce_control.reports import load_run, run_metrics
from visforce_tools.testing import wait_for


@pytest.mark.integration
@pytest.mark.timeout(240)
@pytest.mark.parametrize("compose", ["true", "false"], ids=["one-process", "process-per-node"])
def test_short_lockstep_task_tracks_force_and_image(ros, root, tmp_path, compose) -> None:
    bag = tmp_path / "bag"
    launch = ros.start(
        [
            sys.executable,
            "-m",
            "visforce_tools.cli",
            "launch",
            str(root / "config/launch/paper_demo.launch.yaml"),
            f"bag:={bag}",
            "duration:=3.1",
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
    assert steps.tolist() == list(range(3101)), f"{len(steps)} of 3101 steps recorded:\n{rest}"
    m = run_metrics(s)  # free motion ends where the constrained phases begin (1.6 s)
    print(
        {
            k: m[k]
            for k in (
                "force_rms_error_N",
                "force_final_error_N",
                "image_rms_error_px",
                "image_max_error_px",
                "contact_lost_steps",
            )
        }
    )
    assert m["force_rms_error_N"] <= 0.5 and m["force_final_error_N"] <= 0.5, m
    assert m["image_max_error_px"] <= 3.0, m
    assert m["torque_saturated_fraction"] == 0.0
    phases = set(np.unique(s["phase"]).tolist())
    assert {0, 3} <= phases, f"INIT and CONSTRAINED expected, saw {phases}"
