"""Reproduce section 5 of Gans et al. (2011): IBVS, PBVS, 2.5D VS and SIPVS on a
second-order free-flying camera, on the paper's simulation task and its experiment task.

    python -m visforce_bringup.sipvs_reproduce --out runs/sipvs [--noise-px 0.5]
        [--calib-error 0.05] [--duration 14] [--jobs 2]

Writes into --out: ``<task>_image.png`` (feature trajectories with the image border, the
analogues of Figs. 2a-5a), ``<task>_errors.png`` (||e_i|| and ||e_p|| against time, Figs.
2b-5b), ``<task>_d_star_hat.png`` and ``results.json``. See docs/SIPVS.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from visforce_bringup.camera_sim import Camera, SimResult, Target, run
from visforce_control.servo.geometry import matrix_from_rotvec
from visforce_control.servo.laws import IBVS, PBVS, SIPVS, VS25D, Gains

# The paper gives neither the camera nor the target. These are chosen so that the target is
# in view at the start and the goal of the paper's task (whose optical axes differ by 54 deg),
# which needs a wide lens: f = 400 px on 640 x 480 (77 x 62 deg field of view).
A_TRUE = np.array([[400.0, 0.0, 320.0], [0.0, 400.0, 240.0], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 640, 480
TASKS = {
    # section 5: [x, u phi] in m and rad
    "simulation": [0.12, -0.27, -0.16, 1.16, -0.54, -2.44],
    # section 6: [-250, -200, -100] mm, [0.5749, 0.0859, 1.0954] rad
    "experiment": [-0.25, -0.20, -0.10, 0.5749, 0.0859, 1.0954],
}
# Target per task: a square of 4 points in the plane z = 1 m of the goal camera frame
# (centre, side in m), placed so that it is in view at the task's start and goal.
TARGETS = {
    "simulation": ([-0.45, 0.25, 1.0], 0.3),
    "experiment": ([0.20, 0.0, 1.0], 0.2),
}

# Gains: each chosen so that the simulation task converges (1 px, 1 mm, 0.1 deg) in about
# 9.5 s, as in the paper. k_xi = 5 makes the inner (velocity) loop 5x faster than the outer
# one; k_v = 0.5/k satisfies eq. (33) with margin (and 2 k_v k = 1 removes the cross term
# of eq. 32).
GAINS = {
    "PBVS": {"k": 0.8, "k_xi": 5.0, "k_v": 0.625},
    "IBVS": {"k": 1.05, "k_xi": 5.0, "k_v": 0.5 / 1.05},
    "2.5D": {"k": 0.8, "k_xi": 5.0, "k_v": 0.625},
    "SIPVS": {"k": 1.2, "k_xi": 5.0, "k_v": 0.5 / 1.2, "gamma_theta": 1.0, "gamma_d": 1.0},
}
SIPVS_THETA0 = 0.5  # initial 1/z_j* guesses (true: 1.0 m^-1)
SIPVS_D0 = 0.5  # initial d* guess (true: 1.0 m)
METHODS = ("PBVS", "IBVS", "2.5D", "SIPVS")


def make_target(task: str = "simulation") -> Target:
    """The 4-point planar target of ``task``, in the goal camera frame."""
    centre, side = TARGETS[task]
    h = side / 2.0
    c = np.asarray(centre, dtype=float)
    offs = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    return Target(c + offs)


def make_law(method: str, camera: Camera, target: Target, A_hat: np.ndarray, e_p0: np.ndarray):
    """The law for ``method``; baselines get perfect depth, SIPVS estimates it."""
    p_star = camera.project(target.points)[0]
    g = Gains(**GAINS[method])
    n = target.normal
    if method == "PBVS":
        return PBVS(p_star, A_hat, g, d_star=target.d_star, n_star_hint=n)
    if method == "IBVS":
        return IBVS(p_star, A_hat, g, depth="true")
    if method == "2.5D":
        # the controlled point: the one starting closest to the top of the image (section 5)
        R0, t0 = matrix_from_rotvec(e_p0[3:]), e_p0[:3]
        ref = int(np.argmin(camera.project((target.points - t0) @ R0)[0][:, 1]))
        return VS25D(
            p_star, A_hat, g, z_ref_star=float(target.points[ref, 2]), ref=ref, n_star_hint=n
        )
    if method == "SIPVS":
        k = target.points.shape[0]
        return SIPVS(
            p_star, A_hat, g, theta0=np.full(k, SIPVS_THETA0), d_star0=SIPVS_D0, n_star_hint=n
        )
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


def metrics(r: SimResult, target: Target) -> dict:
    """The results.json entry of one run."""
    x_norm = np.linalg.norm(r.e_p[:, :3], axis=1)
    phi_deg = np.degrees(np.linalg.norm(r.e_p[:, 3:], axis=1))
    ok = (r.e_i_px < 1.0) & (x_norm < 1e-3) & (phi_deg < 0.1)
    bad = np.flatnonzero(~ok)
    converged = bool(ok[-1]) and r.failure is None
    t_conv = (float(r.t[bad[-1] + 1]) if bad.size else 0.0) if converged else None
    dist = np.linalg.norm(r.position - target.points.mean(axis=0), axis=1)
    ep_norm = np.linalg.norm(r.e_p, axis=1)

    def mono(y: np.ndarray) -> bool:
        return bool(np.all(np.diff(y) <= 1e-9 + 1e-9 * float(np.max(np.abs(y)))))

    out = {
        "converged": converged,
        "time_to_converge_s": t_conv,
        "max_image_error_px": float(r.e_i_px.max()),
        "max_camera_retreat_m": float(max(0.0, (dist - dist[0]).max())),
        "features_left_fov": bool(r.left_fov),
        "final_image_error_px": float(r.e_i_px[-1]),
        "final_pose_error": {
            "translation_m": float(x_norm[-1]),
            "rotation_deg": float(phi_deg[-1]),
            "e_p": [float(v) for v in r.e_p[-1]],
        },
        "d_star_true": float(r.d_star),
        "d_star_hat_final": None if math.isnan(r.d_star_hat[-1]) else float(r.d_star_hat[-1]),
        "image_error_monotonic": mono(r.e_i_px),
        "pose_error_monotonic": mono(ep_norm),
        "failure": r.failure,
        "duration_s": float(r.t[-1]),
    }
    if not np.all(np.isnan(r.V)):
        V = r.V[~np.isnan(r.V)]
        out["lyapunov_max_increase"] = float(max(0.0, np.diff(V).max()))
        out["lyapunov_initial"] = float(V[0])
    return out


def _one(args: tuple) -> tuple[str, str, dict, dict]:
    task, method, duration, dt, noise_px, calib_error = args
    camera = Camera(A_TRUE, WIDTH, HEIGHT)
    target = make_target(task)
    A_hat = A_TRUE.copy()
    if calib_error:
        A_hat[0, 0] *= 1.0 + calib_error
        A_hat[1, 1] *= 1.0 + calib_error
        A_hat[0, 2] += calib_error * WIDTH / 2
        A_hat[1, 2] -= calib_error * HEIGHT / 2
    e_p0 = np.array(TASKS[task], dtype=float)
    law = make_law(method, camera, target, A_hat, e_p0)
    t0 = time.perf_counter()
    r = run(
        law,
        target,
        camera,
        e_p0,
        duration=duration,
        dt=dt,
        noise_px=noise_px,
        record_every=10,
        seed=1,
    )
    m = metrics(r, target)
    m["wall_time_s"] = time.perf_counter() - t0
    series = {
        "t": r.t[::2],
        "pixels": r.pixels[::2],
        "e_i_px": r.e_i_px[::2],
        "e_p": np.linalg.norm(r.e_p[::2], axis=1),
        "d_star_hat": r.d_star_hat[::2],
        "p_star": r.p_star,
    }
    return task, method, m, series


def plot(out: Path, task: str, series: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in METHODS if m in series]
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.6))
    for ax, m in zip(np.atleast_1d(axes), methods, strict=True):
        s = series[m]
        ax.add_patch(plt.Rectangle((0, 0), WIDTH, HEIGHT, fill=False, lw=1.5, ec="k"))
        for j in range(s["pixels"].shape[1]):
            ax.plot(s["pixels"][:, j, 0], s["pixels"][:, j, 1], lw=1)
            ax.plot(*s["pixels"][0, j], "o", ms=4, c="tab:gray")
        ax.plot(s["p_star"][:, 0], s["p_star"][:, 1], "k*", ms=8)
        ax.set_title(f"{m}: feature trajectories")
        ax.set_xlim(-150, WIDTH + 150)
        ax.set_ylim(HEIGHT + 150, -150)
        ax.set_aspect("equal")
        ax.set_xlabel("u [px]")
    np.atleast_1d(axes)[0].set_ylabel("v [px]")
    fig.tight_layout()
    fig.savefig(out / f"{task}_image.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(methods), figsize=(4.2 * len(methods), 5.0), sharex=True)
    for col, m in enumerate(methods):
        s = series[m]
        axes[0, col].plot(s["t"], s["e_i_px"])
        axes[0, col].set_title(m)
        axes[1, col].plot(s["t"], s["e_p"], c="tab:red")
        axes[1, col].set_xlabel("t [s]")
    axes[0, 0].set_ylabel("||e_i|| [px]")
    axes[1, 0].set_ylabel("||e_p|| [m, rad]")
    fig.tight_layout()
    fig.savefig(out / f"{task}_errors.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5, 3.2))
    if "SIPVS" in series:
        ax.plot(series["SIPVS"]["t"], series["SIPVS"]["d_star_hat"], label="SIPVS d_hat*")
    ax.axhline(make_target(task).d_star, c="k", ls="--", label="true d*")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("d* [m]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"{task}_d_star_hat.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/sipvs", help="output directory")
    ap.add_argument("--duration", type=float, default=14.0, help="simulated seconds per run")
    ap.add_argument("--dt", type=float, default=1e-3, help="control/integration step [s]")
    ap.add_argument("--noise-px", type=float, default=0.0, help="feature noise sigma [px]")
    ap.add_argument(
        "--calib-error",
        type=float,
        default=0.0,
        help="relative error of the controller's focal lengths (and c shift)",
    )
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated task names")
    a = ap.parse_args(argv)
    for name, v in (("--duration", a.duration), ("--dt", a.dt)):
        if not (v > 0 and math.isfinite(v)):
            ap.error(f"{name} must be positive, got {v}")
    if a.noise_px < 0:
        ap.error(f"--noise-px must be >= 0, got {a.noise_px}")
    tasks = [t for t in a.tasks.split(",") if t]
    for t in tasks:
        if t not in TASKS:
            ap.error(f"unknown task {t!r}; choose from {list(TASKS)}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [(t, m, a.duration, a.dt, a.noise_px, a.calib_error) for t in tasks for m in METHODS]
    results: dict = {t: {} for t in tasks}
    series: dict = {t: {} for t in tasks}
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as ex:
        for task, method, m, s in ex.map(_one, jobs):
            results[task][method] = m
            series[task][method] = s
            print(
                f"{task:10s} {method:6s} converged={m['converged']} "
                f"t={m['time_to_converge_s']} max_e_i={m['max_image_error_px']:.0f}px "
                f"retreat={m['max_camera_retreat_m']:.2f}m fov_lost={m['features_left_fov']} "
                f"({m['wall_time_s']:.1f}s)",
                flush=True,
            )
    for t in tasks:
        plot(out, t, series[t])
    doc = {
        "paper": "Gans, Hu, Shen, Zhang, Dixon (2011), section 5",
        "config": {
            "A": A_TRUE.tolist(),
            "image": [WIDTH, HEIGHT],
            "targets": {t: make_target(t).points.tolist() for t in TASKS},
            "d_star": {t: make_target(t).d_star for t in TASKS},
            "tasks": TASKS,
            "gains": GAINS,
            "sipvs_theta0": SIPVS_THETA0,
            "sipvs_d_star0": SIPVS_D0,
            "dt": a.dt,
            "duration": a.duration,
            "noise_px": a.noise_px,
            "calib_error": a.calib_error,
            "convergence": "||e_i|| < 1 px and ||x|| < 1 mm and |phi| < 0.1 deg",
        },
        "results": results,
        "wall_time_s": time.perf_counter() - t0,
    }
    (out / "results.json").write_text(json.dumps(doc, indent=2))
    print(f"wrote {out}/results.json and figures in {doc['wall_time_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
