"""Run the tracker offline on the camera frames of a recorded bag, for tuning.

    visforce run visforce_vision tracker_offline BAG [--topic /camera/image_raw]
        [--param s_min=100 --param roi_size=48 ...] [--csv out.csv]

Prints one line per frame (stamp, status, u, v, quality, ms) or writes them as CSV, then a
summary: frames, TRACKING/LOST/ERROR counts and the median and p99 processing time.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from visforce_vision.frames import bag_frames
from visforce_vision.marker_tracker import STATUS_NAMES, MarkerTracker, TrackerConfig


def _parse_params(items: list[str]) -> dict:
    out = {}
    fields = TrackerConfig.__dataclass_fields__
    for item in items:
        key, _, value = item.partition("=")
        if key not in fields:
            raise ValueError(f"--param {item}: unknown field '{key}' (have: {', '.join(fields)})")
        out[key] = type(getattr(TrackerConfig(), key))(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tracker_offline", description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("--topic", default="/camera/image_raw")
    ap.add_argument("--param", action="append", default=[], metavar="FIELD=VALUE")
    ap.add_argument("--csv", help="write per-frame results to this CSV file")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        tracker = MarkerTracker(TrackerConfig(**_parse_params(args.param)))
    except ValueError as exc:
        print(f"tracker_offline: {exc}", file=sys.stderr)
        return 2
    rows, times, counts = [], [], {name: 0 for name in STATUS_NAMES.values()}
    try:
        for stamp, fields in bag_frames(args.bag, args.topic):
            det = tracker.track(**fields)
            counts[det.status_name] += 1
            times.append(det.processing_time_s)
            rows.append((stamp, det.status_name, det.u, det.v, det.quality, det.reason))
    except (ValueError, OSError) as exc:
        print(f"tracker_offline: {exc}", file=sys.stderr)
        return 1
    if args.csv:
        with open(args.csv, "w") as f:
            f.write("stamp_ns,status,u,v,quality,reason\n")
            for r in rows:
                f.write(f'{r[0]},{r[1]},{r[2]:.4f},{r[3]:.4f},{r[4]:.4f},"{r[5]}"\n')
    else:
        for r in rows:
            print(f"{r[0] / 1e9:12.6f} {r[1]:8s} u={r[2]:9.3f} v={r[3]:9.3f} q={r[4]:.3f} {r[5]}")
    t = np.asarray(times) * 1e3 if times else np.zeros(1)
    print(
        f"frames: {len(rows)}  "
        + "  ".join(f"{k}: {v}" for k, v in counts.items())
        + f"  time median {np.median(t):.3f} ms  p99 {np.percentile(t, 99):.3f} ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
