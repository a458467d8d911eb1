"""Eye-in-hand benchmark: the point tracker, the servo and the arm mapping on MuJoCo frames.

    visforce run visforce_bringup eih_bench [--duration 12] [--task experiment]

Runs the cores of the eye-in-hand graph in-process (:mod:`visforce_bringup.sipvs_episode`:
the TX90 station, its rendered 640x480 frames, the point tracker, the SIPVS servo session and
the arm's joint mapper, with the graph's timing) on the paper's section-6 task, and prints:

* the tracker against the ground truth at the speeds of the run (every TRACKING point of every
  frame; the true pixel of the capture step): mean and largest error, against the 0.3 px
  target, and its time per frame (16 points) against the 5 ms target;
* the servo node's core call per frame (``ServoSession.step``: the homography of 16 points,
  the law, the adaptation) and the arm node's per 1 ms step (``JointMapper.solve``).

The synthetic-target benchmark of the tracker alone is ``point_tracker_bench``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

TRACKER_ERROR_TARGET_PX = 0.3
TRACKER_TIME_TARGET_MS = 5.0


def _stats(label: str, s: np.ndarray, unit: str, scale: float) -> str:
    a = np.asarray(s, float) * scale
    return (
        f"{label:34s} median {np.median(a):8.3f} {unit}  p99 {np.percentile(a, 99):8.3f} {unit}"
        f"  max {a.max():8.3f} {unit}  ({a.size} calls)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="eih_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0, help="sim time [s]")
    ap.add_argument("--task", default="experiment", choices=("simulation", "experiment"))
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    import cv2

    from visforce_bringup.sipvs_episode import EihEpisodeConfig, run_episode
    from visforce_control.servo.session import ServoConfig

    cv2.setNumThreads(1)
    servo = ServoConfig(
        method="sipvs", k=0.5, k_xi=5.0, k_v=0.0, gamma_theta=1.0, gamma_d=1.0,
        d_star=0.6, theta0=2.0, d_star0=0.3, use_ids=(0, 5, 11, 14),
    )  # fmt: skip
    m, s = run_episode(EihEpisodeConfig(task=args.task, duration_s=args.duration, servo=servo))
    ft = s["frame_truth"]
    speed = np.nanmax(np.linalg.norm(np.diff(ft, axis=0), axis=2)) / s["frame_period_s"]
    print(
        f"SIPVS, {args.task} task, {args.duration:g} s of sim time ({len(s['frame_t'])} frames "
        f"of 640x480 rgb8 from MuJoCo, image motion up to {speed:.0f} px/s); one OpenCV thread"
    )
    err_mean, err_max = m["tracker_error_mean_px"], m["tracker_error_max_px"]
    verdict = "meets" if err_mean <= TRACKER_ERROR_TARGET_PX else "MISSES"
    print(
        f"tracker error vs truth              mean {err_mean:.3f} px  max {err_max:.3f} px  "
        f"({verdict} the {TRACKER_ERROR_TARGET_PX} px mean target)"
    )
    track_ms = s["cost_s"]["track"] * 1e3
    verdict = "meets" if np.mean(track_ms) <= TRACKER_TIME_TARGET_MS else "MISSES"
    print(
        _stats("tracker per frame (16 points)", s["cost_s"]["track"], "ms", 1e3)
        + f"  mean {np.mean(track_ms):.3f} ms ({verdict} the {TRACKER_TIME_TARGET_MS} ms target)"
    )
    print(_stats("servo session step per frame", s["cost_s"]["servo"], "ms", 1e3))
    print(_stats("arm JointMapper.solve per step", s["cost_s"]["arm"], "us", 1e6))
    print(
        f"run: converged {m['converged']}, final {m['final_image_rms_px']:.3f} px, "
        f"{m['final_position_error_mm']:.3f} mm, {m['final_rotation_error_deg']:.3f} deg"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
