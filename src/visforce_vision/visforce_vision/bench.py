"""Tracker benchmark: per-frame time of MarkerTracker against a bare cv2.inRange + moments.

    visforce run visforce_vision tracker_bench [--frames 600] [--bag BAG]

Frames come from a bag (``--bag``, e.g. a `make demo` run) or are generated: 640x480 rgb8
with a moving anti-aliased red marker on a textured, noisy background. Prints the median and
p99 processing time per frame, the same for the bare baseline, their ratio, and the tracker's
mean/max error against the generated truth.
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from visforce_vision.frames import bag_frames, synthetic_frames
from visforce_vision.marker_tracker import TRACKING, MarkerTracker


def _bare(frame: np.ndarray) -> tuple[float, float]:
    hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
    mask = cv2.inRange(hsv, (170, 120, 120), (179, 255, 255))
    mask |= cv2.inRange(hsv, (0, 120, 120), (10, 255, 255))
    m = cv2.moments(mask, binaryImage=True)
    return (m["m10"] / m["m00"], m["m01"] / m["m00"]) if m["m00"] else (np.nan, np.nan)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tracker_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--bag", help="take the frames from this bag's /camera/image_raw")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    cv2.setNumThreads(1)
    if args.bag:
        frames, truth = [], []
        for _, f in bag_frames(args.bag):
            frames.append(np.asarray(f["data"]).reshape(f["height"], f["width"], 3))
            truth.append(None)
            if len(frames) >= args.frames:
                break
    else:
        pairs = list(synthetic_frames(args.frames))
        frames, truth = [p[0] for p in pairs], [p[1] for p in pairs]
    tracker = MarkerTracker()
    t_trk, t_bare, errs = [], [], []
    for frame, true_uv in zip(frames, truth, strict=True):
        buf = frame.reshape(-1)
        h, w = frame.shape[:2]
        t0 = time.perf_counter()
        det = tracker.track(buf, w, h, w * 3, "rgb8")
        t1 = time.perf_counter()
        _bare(frame)
        t2 = time.perf_counter()
        t_trk.append(t1 - t0)
        t_bare.append(t2 - t1)
        if true_uv is not None and det.status == TRACKING:
            errs.append(np.hypot(det.u - true_uv[0], det.v - true_uv[1]))
    a, b = np.asarray(t_trk) * 1e3, np.asarray(t_bare) * 1e3
    print(f"frames: {len(frames)} ({'bag ' + args.bag if args.bag else 'generated 640x480 rgb8'})")
    print(f"tracker      median {np.median(a):.3f} ms  p99 {np.percentile(a, 99):.3f} ms")
    print(f"bare inRange median {np.median(b):.3f} ms  p99 {np.percentile(b, 99):.3f} ms")
    print(f"ratio tracker/bare (median): {np.median(a) / np.median(b):.2f}")
    if errs:
        print(f"error vs truth: mean {np.mean(errs):.3f} px  max {np.max(errs):.3f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
