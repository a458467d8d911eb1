"""Measure the simulator core: step cost, render cost, marker centroid error, 5 N push reading.

Run: ``python -m visforce_sim.bench_core`` (with ``MUJOCO_GL=egl``). No ROS.
"""

from __future__ import annotations

import math
import time

import numpy as np

from visforce_models.model import ik as _ik

from .camera import CameraRenderer
from .station import Station, StationConfig


def bench_step(n: int = 5000) -> dict[str, float]:
    """[us] per step + joint_state + wrench, free and in contact (5 N push), best of 3."""
    st = Station(StationConfig())
    out = {}
    for label, q0, F in (
        ("free", (0.9, 2.2), np.zeros(2)),  # elbow up, the tip off the wall's end
        ("contact", _ik(st.wall.x_w + 5e-4, -0.19), np.array([-5.0, 0.0])),
    ):
        st.reset(q0=q0)
        tau = st.tip_jacobian(st.ground_truth().q).T @ F
        for _ in range(300):
            st.step(tau)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(n):
                st.step(tau)
                st.joint_state()
                st.wrench()
            best = min(best, (time.perf_counter() - t0) / n)
        out[f"step_{label}_us"] = best * 1e6
    t0 = time.perf_counter()
    for _ in range(n):
        st.ground_truth()
    out["ground_truth_us"] = (time.perf_counter() - t0) / n * 1e6
    return out


def bench_render(n: int = 30) -> dict[str, float]:
    """[ms] per 640 x 480 frame (median) and [px] HSV-threshold centroid error (max, mean)."""
    import cv2

    st = Station(StationConfig())
    r = CameraRenderer(st)
    rng = np.random.default_rng(0)
    times, errs = [], []
    r.render(st.render_qpos())  # GL context creation
    try:
        for _ in range(n):
            x, y = rng.uniform(0.0148, 0.2), rng.uniform(-0.3, 0.0)
            q = _ik(x, y)
            t0 = time.perf_counter()
            img = r.render(q)
            times.append(time.perf_counter() - t0)
            hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
            mask = cv2.inRange(hsv, (0, 150, 120), (8, 255, 255))
            mom = cv2.moments(mask, binaryImage=True)
            c = np.array([mom["m10"], mom["m01"]]) / mom["m00"]
            errs.append(float(np.linalg.norm(c - st.marker_pixel(q))))
    finally:
        r.close()
    return {
        "render_ms": 1e3 * float(np.median(times)),
        "centroid_err_max_px": max(errs),
        "centroid_err_mean_px": float(np.mean(errs)),
    }


def main() -> None:
    """Print the figures."""
    for k, v in {**bench_step(), **bench_render()}.items():
        print(f"{k:24s} {v:10.3f}")


if __name__ == "__main__":
    main()
