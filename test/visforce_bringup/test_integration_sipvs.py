"""Integration: the eye-in-hand graph (sim, point tracker, servo, arm, recorder) in lockstep on
a short SIPVS run of the paper's section-6 task, through visforce launch, against the cores run
in-process with the same timing."""

from __future__ import annotations

import re
import signal
import sys

import numpy as np
import pytest
import yaml

from visforce_runtime.testing import wait_for

DURATION = 1.5  # [s] of sim time: the fast first part of the convergence


def _goal_file(path) -> None:
    """The goal the servo's teach would record: the tracked points at the goal pose."""
    from visforce_bringup.sipvs_episode import teach_goal
    from visforce_sim.eyeinhand import EyeInHandStation
    from visforce_vision.point_tracker import PointTracker

    st = EyeInHandStation()
    try:
        ids, px = teach_goal(st, PointTracker())
    finally:
        st.close()
    path.write_text(yaml.safe_dump({"ids": ids, "u": px[:, 0].tolist(), "v": px[:, 1].tolist()}))


def _episode_config():
    """The cores with the graph's configuration (config/servo.yaml, config/arm.yaml)."""
    from visforce_bringup.sipvs_episode import EihEpisodeConfig
    from visforce_control.servo.session import ServoConfig

    servo = ServoConfig(
        method="sipvs", k=0.5, k_xi=5.0, k_v=0.0, gamma_theta=1.0, gamma_d=1.0,
        d_star=0.6, theta0=2.0, d_star0=0.3, use_ids=(0, 5, 11, 14),
    )  # fmt: skip
    return EihEpisodeConfig(task="experiment", duration_s=DURATION, servo=servo)


@pytest.mark.integration
@pytest.mark.timeout(240)
def test_short_lockstep_sipvs_run_matches_the_cores(ros, root, tmp_path) -> None:
    from visforce_bringup.servo_metrics import image_rms
    from visforce_bringup.sipvs_episode import run_episode
    from visforce_bringup.sipvs_report import load_eih_run

    goal = tmp_path / "goal.yaml"
    _goal_file(goal)
    bag = tmp_path / "bag"
    launch = ros.start(
        [
            sys.executable,
            "-m",
            "visforce_cli.cli",
            "launch",
            str(root / "config/launch/sipvs_demo.launch.yaml"),
            f"bag:={bag}",
            f"goal:={goal}",
            "method:=sipvs",
            f"duration:={DURATION}",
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
    assert ros.stop(launch, signal.SIGINT, timeout=15.0) == 0, "".join(out[-30:])
    rest = launch.stdout.read()
    s = load_eih_run(bag, every=1)
    steps = np.round(s["t"] * 1000).astype(int)
    n = int(round(DURATION * 1000)) + 1
    assert steps.tolist() == list(range(n)), f"{len(steps)} of {n} steps recorded:\n{rest}"
    assert s["active"].all(), f"the servo held the arm: {set(s['reason'])}"
    assert s["frame_ok"].all(), "the tracker lost a point on the way"
    img = image_rms(s["px"], s["px_goal"])
    pos = np.linalg.norm(s["e_p"][:, :3], axis=1)
    assert img[-1] < 0.3 * img[0] and pos[-1] < pos[0], (img[[0, -1]], pos[[0, -1]])

    # the graph is the cores plus the messages: the same run, to rounding
    _, e = run_episode(_episode_config())
    k = np.round(e["t"] * 1000).astype(int)
    np.testing.assert_allclose(s["e_p"][k], e["e_p"], atol=1e-9, rtol=0)
    np.testing.assert_allclose(s["q"][k], e["q"], atol=1e-9, rtol=0)
    m = min(len(s["d_star_hat"]), len(e["d_star_hat"]))  # the graph may tell one more frame
    assert m >= int(DURATION * 30) - 1
    np.testing.assert_allclose(s["d_star_hat"][:m], e["d_star_hat"][:m], atol=1e-12, rtol=0)

    # the named report reads the same bag: figures and the metrics of the whole run
    from visforce_cli.bagio import open_bag
    from visforce_cli.report import run_report

    out_dir = tmp_path / "report"
    metrics = run_report("eih_servo", open_bag(bag), out_dir, task="short")
    assert metrics["method"] == "sipvs" and metrics["run_time_s"] == DURATION
    assert metrics["final_image_rms_px"] == img[-1] and metrics["points_lost"] == 0
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "metrics.json", "short_depth.png", "short_errors.png", "short_image.png", "short_path.png"
    ]  # fmt: skip
