"""The eye-in-hand report: the figures of Gans et al. (SIPVS) and metrics from recorded runs.

``load_eih_run(bag)`` reads one run of the eye-in-hand graph (topics under ``/eih``) into the
series :func:`visforce_bringup.servo_metrics.sipvs_metrics` takes; an in-process episode
(:mod:`visforce_bringup.sipvs_episode`) gives the same series. ``task_figures`` draws, for one
task, the four laws side by side:

  <task>_image.png    the tracked feature trajectories in the image, start (o) and goal (x)
                      marked, the image border drawn                    (Figs. 2a-5a, 7a-9a)
  <task>_errors.png   ||e_i|| (RMS over the points, px), ||x|| (mm) and ||u phi|| (deg) of
                      the true errors against time, log scale          (Figs. 2b-5b, 7b-9c)
  <task>_path.png     the camera's path in the goal frame (3-D), with the target
  <task>_depth.png    the depth estimates: SIPVS's d_hat* (eq. 31) and, when IBVS adapts its
                      depths (series ``ibvs_depth``), its 1 / mean theta_hat_j (eq. 30), with
                      the true d* and mean z_j*                                   (Fig. 10)

The true goal pixels are computed from the ground truth itself: each point's position in the
current camera frame (its pixel and depth), moved into the goal frame with the camera's true
pose there, projected with K.

``eih_servo`` is the named report of one recorded run (any graph that records the /eih
topics, e.g. the nodes run one at a time)::

    visforce report BAG --report eih_servo -o OUT_DIR [--option task=experiment]

It writes the four figures (one law) and ``metrics.json`` (the metrics of
:mod:`visforce_bringup.servo_metrics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from visforce_bringup.servo_metrics import image_rms

METHOD_LABELS = {"ibvs": "IBVS", "pbvs": "PBVS", "vs25d": "2.5D VS", "sipvs": "SIPVS"}
COLOURS = {"ibvs": "tab:red", "pbvs": "tab:blue", "vs25d": "tab:green", "sipvs": "tab:purple"}
NS = "/eih"


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _rot(q: Any) -> np.ndarray:
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rotvec(R: np.ndarray) -> np.ndarray:
    from visforce_control.servo.geometry import rotvec_from_matrix

    return rotvec_from_matrix(R)


def goal_pixels(u, v, depth, R: np.ndarray, t: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 2) true goal pixels from one ground-truth sample: the points P_c = z K^-1 [u v 1]
    of the current camera, P_g = R P_c + t in the goal camera (camera_in_goal), projected."""
    px = np.column_stack([u, v, np.ones(len(u))])
    P_c = (np.linalg.inv(K) @ px.T).T * np.asarray(depth, float)[:, None]
    P_g = P_c @ R.T + t
    p = (K @ P_g.T).T
    return p[:, :2] / p[:, 2:]


def load_eih_run(bag: str | Path, every: int = 10) -> dict[str, Any]:
    """The series of one eye-in-hand run from its bag (ground truth every ``every`` steps)."""
    from rosbags.highlevel import AnyReader

    from visforce_bringup.reports import _typestore

    gt_topic, f_topic, s_topic, i_topic = (
        f"{NS}/sim/ground_truth",
        f"{NS}/features",
        f"{NS}/servo/state",
        f"{NS}/camera/camera_info",
    )
    gts, feats, states, K, size = [], [], [], None, (640, 480)
    with AnyReader([Path(bag)], default_typestore=_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in (gt_topic, f_topic, s_topic, i_topic)]
        have = {c.topic for c in conns}
        missing = {gt_topic, f_topic, s_topic} - have
        if missing:
            raise ValueError(f"{bag}: the run lacks {', '.join(sorted(missing))}")
        n_gt = 0
        truth_at: dict[int, np.ndarray] = {}  # true pixels at each step (for the frames)
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic == gt_topic:
                if n_gt % every == 0:
                    gts.append(m)
                n_gt += 1
                last_gt = m
                truth_at[_ns(m.header.stamp)] = np.column_stack([m.feature_u, m.feature_v])
            elif conn.topic == f_topic:
                feats.append(m)
            elif conn.topic == s_topic:
                states.append(m)
            elif K is None:
                K = np.asarray(m.k, float).reshape(3, 3)
                size = (int(m.width), int(m.height))
        if gts and gts[-1] is not last_gt:
            gts.append(last_gt)  # the last sample is the run's end
    if not gts:
        raise ValueError(f"{bag}: no ground truth")
    if K is None:
        raise ValueError(f"{bag}: no camera_info (the calibration)")
    t0 = _ns(gts[0].header.stamp)
    t = np.array([(_ns(g.header.stamp) - t0) * 1e-9 for g in gts])
    Rs = [_rot(g.camera_in_goal.orientation) for g in gts]
    pos = np.array([[g.camera_in_goal.position.x, g.camera_in_goal.position.y,
                     g.camera_in_goal.position.z] for g in gts])  # fmt: skip
    e_p = np.column_stack([pos, np.array([_rotvec(R) for R in Rs])])
    px = np.array([np.column_stack([g.feature_u, g.feature_v]) for g in gts])
    g0 = gts[0]
    px_goal = goal_pixels(g0.feature_u, g0.feature_v, g0.feature_depth, Rs[0], pos[0], K)
    ids = list(g0.feature_ids)
    col = {int(i): j for j, i in enumerate(ids)}
    n_pts = len(ids)
    f_t, f_ok, f_px, f_truth = [], [], [], []
    for f in feats:
        f_truth.append(truth_at.get(_ns(f.header.stamp), np.full((n_pts, 2), np.nan)))
        ok = np.zeros(n_pts, bool)
        p = np.full((n_pts, 2), np.nan)
        if f.status != 2 and len(f.u) == len(f.ids):
            sts = f.point_status if len(f.point_status) == len(f.ids) else [f.status] * len(f.ids)
            for i, u, v, st in zip(f.ids, f.u, f.v, sts, strict=True):
                j = col.get(int(i))
                if j is not None and st == 0:
                    ok[j], p[j] = True, (u, v)
        f_t.append((_ns(f.header.stamp) - t0) * 1e-9)
        f_ok.append(ok)
        f_px.append(p)
    s_t = np.array([(_ns(s.header.stamp) - t0) * 1e-9 for s in states])
    theta_mean = np.array(
        [float(np.mean(s.theta_hat)) if len(s.theta_hat) else np.nan for s in states]
    )
    return {
        "t": t,
        "e_p": e_p,
        "px": px,
        "px_goal": px_goal,
        "at_limit": np.array([g.at_joint_limit for g in gts], bool),
        "q": np.array([g.q for g in gts]),
        **joint_ranges(),
        "d_star": float(g0.d_star),
        "z_star": _goal_depths(g0, Rs[0], pos[0], K),
        "width": size[0],
        "height": size[1],
        "frame_t": np.array(f_t),
        "frame_ok": np.array(f_ok, bool).reshape(-1, n_pts),
        "frame_px": np.array(f_px).reshape(-1, n_pts, 2),
        "frame_truth": np.array(f_truth).reshape(-1, n_pts, 2),
        "servo_t": s_t,
        "active": np.array([s.active for s in states], bool),
        "reason": [s.reason for s in states],
        "d_star_hat": np.array([s.d_star_hat if s.method == "sipvs" else np.nan for s in states]),
        "theta_mean": theta_mean,
        "method": states[0].method if states else "",
        "frame_period_s": 1.0 / 30.0,
    }


def joint_ranges(model_file: str | Path | None = None) -> dict[str, np.ndarray]:
    """{"q_min", "q_max"} [rad] of the arm, from its MJCF (default: the installed TX90's)."""
    import xml.etree.ElementTree as ET

    if model_file is None:
        from visforce_models.model import model_path

        model_file = model_path("tx90_eyeinhand.xml")
    joints = ET.parse(model_file).getroot().iter("joint")
    r = np.array([[float(x) for x in j.get("range").split()] for j in joints if j.get("range")])
    return {"q_min": r[:, 0], "q_max": r[:, 1]}


def _goal_depths(g: Any, R: np.ndarray, t: np.ndarray, K: np.ndarray) -> np.ndarray:
    """z_j* of the points in the goal camera frame (from one ground-truth sample)."""
    px = np.column_stack([g.feature_u, g.feature_v, np.ones(len(g.feature_u))])
    P_c = (np.linalg.inv(K) @ px.T).T * np.asarray(g.feature_depth, float)[:, None]
    return (P_c @ R.T + t)[:, 2]


# ---------------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def task_figures(task: str, runs: Mapping[str, Mapping[str, Any]], out: str | Path) -> list[Path]:
    """The four figures of ``task`` (module doc) from {method: series}; returns the paths."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    methods = [m for m in METHOD_LABELS if m in runs]
    paths = []

    # feature trajectories in the image
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.6))
    for ax, m in zip(axes.flat, methods, strict=False):
        s = runs[m]
        W, H = s["width"], s["height"]
        fp = s["frame_px"]
        for j in range(fp.shape[1]):
            ax.plot(fp[:, j, 0], fp[:, j, 1], lw=0.8, color=COLOURS[m])
        first = next((p for p in fp if np.isfinite(p).any()), None)
        if first is not None:
            ax.plot(first[:, 0], first[:, 1], "o", ms=3, color="k", label="start")
        ax.plot(s["px_goal"][:, 0], s["px_goal"][:, 1], "x", ms=5, color="k", label="goal")
        ax.add_patch(plt.Rectangle((-0.5, -0.5), W, H, fill=False, lw=1.2, color="0.3"))
        ax.set_xlim(-0.15 * W, 1.15 * W)
        ax.set_ylim(1.15 * H, -0.15 * H)
        ax.set_aspect("equal")
        ax.set_title(f"{METHOD_LABELS[m]}: tracked points")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
        ax.legend(loc="lower right", fontsize=7)
    for ax in list(axes.flat)[len(methods) :]:
        ax.axis("off")
    fig.suptitle(f"{task}: feature trajectories in the image (tracker output)")
    fig.tight_layout()
    paths.append(_save(fig, out / f"{task}_image.png"))

    # error norms
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for m in methods:
        s = runs[m]
        t = s["t"]
        axes[0].semilogy(t, image_rms(s["px"], s["px_goal"]), color=COLOURS[m],
                         label=METHOD_LABELS[m])  # fmt: skip
        axes[1].semilogy(t, 1e3 * np.linalg.norm(s["e_p"][:, :3], axis=1), color=COLOURS[m])
        axes[2].semilogy(t, np.degrees(np.linalg.norm(s["e_p"][:, 3:], axis=1)), color=COLOURS[m])
    for ax, (label, target) in zip(
        axes,
        (("||e_i|| RMS [px]", 0.5), ("||x|| [mm]", 1.0), ("||u phi|| [deg]", 0.1)),
        strict=True,
    ):
        ax.axhline(target, color="k", ls=":", lw=0.8, label="target")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=5)
    axes[2].set_xlabel("t [s]")
    fig.suptitle(f"{task}: true image and pose errors (ground truth)")
    fig.tight_layout()
    paths.append(_save(fig, out / f"{task}_errors.png"))

    # camera path, goal frame
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    for m in methods:
        p = runs[m]["e_p"][:, :3]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=COLOURS[m], label=METHOD_LABELS[m])
        ax.scatter(*p[0], color=COLOURS[m], marker="o")
    ax.scatter(0, 0, 0, color="k", marker="x", s=40, label="goal")
    s0 = runs[methods[0]]
    d = s0["d_star"]
    ax.plot([0, 0], [0, 0], [0, d], "k:", lw=0.8)
    ax.text(0, 0, d, "target plane (z = d*)", fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (optical axis at the goal)")
    ax.invert_zaxis()
    ax.legend(fontsize=8)
    ax.set_title(f"{task}: camera path in the goal camera frame")
    fig.tight_layout()
    paths.append(_save(fig, out / f"{task}_path.png"))

    # depth estimates (Fig. 10)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    if "sipvs" in runs:
        s = runs["sipvs"]
        ax.plot(s.get("servo_t", s["frame_t"]), s["d_star_hat"], color=COLOURS["sipvs"],
                label="SIPVS d_hat* (eq. 31)")  # fmt: skip
        ax.axhline(s["d_star"], color=COLOURS["sipvs"], ls="--", lw=0.8, label="true d*")
    if "ibvs" in runs and runs["ibvs"].get("ibvs_depth", "adaptive") == "adaptive":
        s = runs["ibvs"]
        z_hat = 1.0 / np.asarray(s["theta_mean"], float)
        ax.plot(s.get("servo_t", s["frame_t"]), z_hat, color=COLOURS["ibvs"],
                label="adaptive IBVS 1/mean theta_hat_j (eq. 30)")  # fmt: skip
        if "z_star" in s:
            ax.axhline(float(np.mean(s["z_star"])), color=COLOURS["ibvs"], ls="--", lw=0.8,
                       label="true mean z_j*")  # fmt: skip
    ax.set_xlabel("t [s]")
    ax.set_ylabel("depth [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{task}: depth estimates (not guaranteed to converge to the truth)")
    fig.tight_layout()
    paths.append(_save(fig, out / f"{task}_depth.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def eih_servo(bag: str | Path, out_dir: str | Path, task: str = "run", **_: object) -> dict:
    """Write the figures and metrics.json of one eye-in-hand run; return the metrics."""
    import json

    from visforce_bringup.servo_metrics import sipvs_metrics

    s = load_eih_run(bag)
    method = s["method"] if s["method"] in METHOD_LABELS else "sipvs"
    metrics = {"method": method, **sipvs_metrics(s)}
    out = Path(out_dir)
    task_figures(str(task), {method: s}, out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    return metrics


def eih_servo_report(bag: Any, out_dir: Any, **options: Any) -> dict:
    """Paper 2 (Gans et al.): convergence, image, pose and depth metrics and figures of a run.

    The ``visforce report --report eih_servo`` entry point (group ``visforce.reports``)."""
    return eih_servo(getattr(bag, "path", bag), out_dir, **options)
