"""Point-tracker benchmark: error against the truth and time per frame for 4, 8 and 16 points.

    visforce run visforce_vision point_tracker_bench [--frames 240] [--speed 100] [--tilt 30]
        [--ablations]

Frames are synthesised with OpenCV (:func:`visforce_vision.frames.plate_sequence`): the
eye-in-hand target (a 0.2 m white plate, 0.07 m DICT_4X4_50 markers) 0.6 m from the sim's
camera (640x480 rgb8, f = 400 px), moving at up to ``--speed`` px/s in the image at 30 Hz
while its tilt against the optical axis sweeps up to ``--tilt`` deg; anti-aliased, with 1.5
grey levels of sensor noise; the truth is the homography's image of every corner. Runs: one
marker printed and configured (4 points), two (8), four (16), and four configured with only
two printed (16 configured, 8 visible: the tracker then runs ArUco on every frame to look for
the missing ones). Each run prints the error of the tracked points against the truth (mean and
max over every tracked point of every frame), the share of visible points tracked, and the
time per frame (mean, p99, max), on one OpenCV thread, next to the targets: <= 0.3 px mean
error and <= 5 ms per frame (mean). ``--ablations`` adds the 16-point run without the edge
refinement and without periodic re-detection (LK alone after the first frame).
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from visforce_vision.frames import PlateView, plate_sequence
from visforce_vision.point_tracker import TRACKING, PointTracker, PointTrackerConfig

TARGET_MEAN_PX = 0.3
TARGET_MS = 5.0


def run(views: list[PlateView], config: PointTrackerConfig) -> dict[str, float]:
    """Track ``views`` from scratch; return error and timing figures."""
    tracker = PointTracker(config)
    errs, times, tracked, visible = [], [], 0, 0
    h, w = views[0].frame.shape[:2]
    for view in views:
        buf = view.frame.reshape(-1)
        t0 = time.perf_counter()
        tr = tracker.track_buffer(buf, w, h, w * 3, "rgb8")
        times.append(time.perf_counter() - t0)
        truth = {int(i): uv for i, uv in zip(view.ids, view.uv, strict=True)}
        ok = tr.point_status == TRACKING
        for i, u, v in zip(tr.ids[ok], tr.u[ok], tr.v[ok], strict=True):
            t = truth.get(int(i))
            if t is None:
                raise AssertionError(f"point {i} tracked but not printed on the target")
            errs.append(float(np.hypot(u - t[0], v - t[1])))
        visible += len(view.ids)
        tracked += int(np.count_nonzero(ok))
    ms = np.asarray(times) * 1e3
    e = np.asarray(errs) if errs else np.array([np.nan])
    return dict(
        mean_px=float(np.mean(e)),
        max_px=float(np.max(e)),
        tracked=tracked / max(visible, 1),
        ms_mean=float(np.mean(ms)),
        ms_p99=float(np.percentile(ms, 99)),
        ms_max=float(np.max(ms)),
    )


def _line(label: str, r: dict[str, float]) -> str:
    ok_e = "pass" if r["mean_px"] <= TARGET_MEAN_PX else "MISS"
    ok_t = "pass" if r["ms_mean"] <= TARGET_MS else "MISS"
    return (
        f"{label:<28} error mean {r['mean_px']:.3f} px (target <= {TARGET_MEAN_PX}: {ok_e})"
        f"  max {r['max_px']:.3f} px  tracked {100 * r['tracked']:.1f} %"
        f" | {r['ms_mean']:.2f} ms/frame (target <= {TARGET_MS}: {ok_t})"
        f"  p99 {r['ms_p99']:.2f}  max {r['ms_max']:.2f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="point_tracker_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=240, help="frames per run (30 Hz)")
    ap.add_argument("--speed", type=float, default=100.0, help="fastest image motion [px/s]")
    ap.add_argument("--tilt", type=float, default=30.0, help="largest tilt of the plate [deg]")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ablations", action="store_true", help="also run without the additions")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if args.frames < 2:
        ap.error("--frames must be at least 2")
    cv2.setNumThreads(1)
    runs = [
        ("4 points (marker 0)", (0,), (0,)),
        ("8 points (markers 0, 1)", (0, 1), (0, 1)),
        ("16 points (markers 0..3)", (0, 1, 2, 3), (0, 1, 2, 3)),
        ("16 configured, 8 visible", (0, 1), (0, 1, 2, 3)),
    ]
    print(
        f"synthetic target: {args.frames} frames at 30 Hz, 640x480 rgb8, up to "
        f"{args.speed:g} px/s and {args.tilt:g} deg tilt; one OpenCV thread"
    )
    cache = {
        printed: list(plate_sequence(args.frames, printed, args.speed, args.tilt, seed=args.seed))
        for printed in {r[1] for r in runs}
    }
    full = cache[(0, 1, 2, 3)]
    uv = np.stack([v.uv for v in full])
    speed = np.hypot(*np.diff(uv, axis=0).transpose(2, 0, 1)).max() * 30.0
    tilt = max(v.tilt_deg for v in full)
    print(f"measured motion: fastest point {speed:.1f} px/s, largest tilt {tilt:.1f} deg")
    for label, printed, configured in runs:
        print(_line(label, run(cache[printed], PointTrackerConfig(marker_ids=configured))))
    if args.ablations:
        views = cache[(0, 1, 2, 3)]
        for label, cfg in (
            ("16, no edge refinement", PointTrackerConfig(refine_edges=False)),
            ("16, no periodic re-detection", PointTrackerConfig(redetect_period=0)),
            ("16, ArUco on every frame", PointTrackerConfig(redetect_period=1)),
        ):
            print(_line(label, run(views, cfg)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
