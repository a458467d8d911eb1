"""Controller benchmark: wall time of one control step of the core, free and constrained.

    visforce run visforce_bringup controller_bench [--steps 5000]

Prints median and p99 per step for Theorem 1 and Theorem 2, in free motion and in contact,
measured on a scripted input (no plant), and the per-step budget used at 1 kHz.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import numpy as np

from visforce_control.constrained_control import ControllerConfig, Desired, VisualForceController
from visforce_control.regressor import BaseRegressor


def _measure(theorem: int, constrained: bool, steps: int, reg: BaseRegressor) -> np.ndarray:
    c = VisualForceController(replace(ControllerConfig(), theorem=theorem, init_time_s=0.0), reg)
    q0 = np.array([-2.0866, 2.3787])
    x0 = c.model.image(q0)
    f = np.array([-2.0, 1.0, 0.0])
    times = np.empty(steps)
    for k in range(steps):
        t = k * 1e-3
        q = q0 + 0.01 * np.sin([t, 1.3 * t])
        des = Desired(
            x0 + [5 * np.sin(t), 0.0],
            np.array([5 * np.cos(t), 0.0]),
            np.array([-5 * np.sin(t), 0.0]),
            3.0,
            0.0,
            constrained,
        )
        t0 = time.perf_counter()
        out = c.step(t, q, f, des)
        times[k] = time.perf_counter() - t0
        if k % 33 == 0:  # a camera frame of this instant (fused from the encoder history)
            c.vision(t, c.model.image(q))
    if out.phase in (0, 4):
        raise RuntimeError(f"benchmark ended in phase {out.phase}: not measuring the law")
    return times[100:] * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="controller_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    reg = BaseRegressor()
    for theorem in (1, 2):
        for constrained in (False, True):
            a = _measure(theorem, constrained, args.steps, reg)
            print(
                f"Theorem {theorem} {'constrained' if constrained else 'free       '}: "
                f"median {np.median(a):6.1f} us  p99 {np.percentile(a, 99):6.1f} us  "
                f"({np.median(a) / 10:.1f} % of a 1 ms period)"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
