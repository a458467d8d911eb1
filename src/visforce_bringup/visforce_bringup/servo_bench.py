"""Servo-law benchmark: wall time of one ``compute()`` of IBVS, PBVS, 2.5D VS and SIPVS.

    visforce run visforce_bringup servo_bench [--calls 2000]

Four coplanar points, a pose 0.3 rad / 0.11 m away from the goal; homography-based laws
estimate and decompose the homography on every call. Prints median and p99 per call.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from visforce_bringup.camera_sim import Camera, Target
from visforce_control.servo import IBVS, PBVS, SIPVS, VS25D, Gains, matrix_from_rotvec

A = np.array([[400.0, 0.0, 320.0], [0.0, 410.0, 240.0], [0.0, 0.0, 1.0]])


def scene() -> tuple[list, np.ndarray, np.ndarray]:
    """The four laws aimed at four coplanar points, and the pixels and depths of a view
    0.3 rad / 0.11 m away from the goal: (laws, px, Z). The benchmark times them; the unit
    tests check their input validation on the same scene."""
    cam = Camera(A.copy())
    c, h = np.array([-0.2, 0.1, 1.0]), 0.15
    tg = Target(c + np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]))
    goal = cam.project(tg.points)[0]
    g = Gains(k=1.0, k_xi=4.0, k_v=0.4)
    laws = [
        IBVS(goal, A, g),
        PBVS(goal, A, g, d_star=tg.d_star, n_star_hint=tg.normal),
        VS25D(goal, A, g, z_ref_star=1.0, n_star_hint=tg.normal),
        SIPVS(goal, A, g, n_star_hint=tg.normal),
    ]
    R, t = matrix_from_rotvec(np.array([0.1, -0.2, 0.3])), np.array([0.05, 0.02, -0.1])
    P = (tg.points - t) @ R
    return laws, cam.project(P)[0], P[:, 2]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="servo_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    laws, px, Z = scene()
    for law in laws:
        times = np.empty(args.calls)
        for i in range(args.calls):
            t0 = time.perf_counter()
            law.compute(px, np.zeros(6), 1e-3, depths=Z)
            times[i] = time.perf_counter() - t0
        us = times[10:] * 1e6
        print(
            f"{law.name:6s}: median {np.median(us):6.1f} us  p99 {np.percentile(us, 99):6.1f} us"
            f"  per compute()"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
