"""The ``constrained_task`` report: the paper's figures and metrics.json from a run.

    visforce report BAG --report constrained_task -o OUT_DIR

Figures (PNG), the analogues of Dean-Leon et al., "Visual servoing for constrained robots",
all against task time (0 at the designer's first sample) with the designer's phases shaded
(free, approach, constrained; controller HOLD hatched), and no desired trace before the
designer's first sample:

  fig4_force.png         normal force (true and JR3) against lambda_d, and a zoom on the
                         touchdown (the first true contact)                       (Fig. 4)
  fig5_image_x.png       image u of the marker against u_d                        (Fig. 5)
  fig6_image_y.png       image v of the marker against v_d, the wall line         (Fig. 6)
  fig7_camera_view.png   a rendered camera frame with the desired and the tracked
                         image paths drawn on it                                  (Fig. 7)
  fig8_cartesian.png     tip path in the base plane against the desired path and
                         the wall, on the arm's workspace                         (Fig. 8)
  fig9_torques.png       commanded torques with the drive limits                  (Fig. 9)
  fig_theta.png          theta_hat(t) by regressor group, against the plant's values
                         where the parametrisation has a physical counterpart

and ``metrics.json`` (definitions in :mod:`visforce_bringup.metrics`). Everything is aligned
on the 1 kHz step stamps; the true values come from /sim/ground_truth. The same figure
functions draw an in-process episode's series (``make compare``).
"""

from __future__ import annotations

import bisect
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from visforce_bringup.metrics import TOUCHDOWN_WINDOW_S, constrained_metrics
from visforce_control.trajectory import PHASE_IDLE, extrapolate, sample_of

TOPICS = ("/sim/ground_truth", "/trajectory/desired", "/controller/state")
PHASE_COLOURS = {1: ("#ffffff", "free"), 2: ("#dbe9f6", "approach"), 3: ("#fbe3cf", "constrained")}
CONTROLLER_HOLD = 4
TAU_LIMIT = (7.16, 3.82)  # [N m] the drives' peak torques (Table I hardware)
WALL_V_PX = 136.0


def _typestore():
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    msgdir = Path(get_package_share_directory("visforce_msgs")) / "msg"
    for f in msgdir.glob("*.msg"):
        store.register(get_types_from_msg(f.read_text(), f"visforce_msgs/msg/{f.stem}"))
    return store


def _ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def load_run(bag: str | Path) -> dict[str, np.ndarray]:
    """Series of one run from its bag, aligned on the control steps.

    Keys: those :func:`visforce_bringup.metrics.constrained_metrics` needs, plus ``t_task``,
    ``tip``, ``lambda_meas``, ``phase`` (controller), ``theta_hat``, ``features`` ((M, 3):
    capture time [s], u, v of every TRACKING frame) and ``frame`` (the last camera image,
    (H, W, 3) uint8, or None). ``x_sd`` is NaN where no task sample was in use."""
    from rosbags.highlevel import AnyReader

    rows: dict[str, dict[int, object]] = {t: {} for t in TOPICS}
    features, frame_raw = [], None
    with AnyReader([Path(bag)], default_typestore=_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS]
        missing = set(TOPICS) - {c.topic for c in conns}
        if missing:
            raise ValueError(f"{bag}: the run lacks {', '.join(sorted(missing))}")
        extra = [c for c in reader.connections if c.topic in ("/tracker/features",)]
        for conn, _, raw in reader.messages(connections=conns + extra):
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/tracker/features":
                if m.status == 0 and len(m.u) and len(m.v):
                    features.append((_ns(m.header.stamp) * 1e-9, m.u[0], m.v[0]))
                continue
            rows[conn.topic][_ns(m.header.stamp)] = m
        images = [c for c in reader.connections if c.topic == "/camera/image_raw"]
        for conn, _, raw in reader.messages(connections=images):
            frame_raw = (conn, raw)  # the last one
        frame = None
        if frame_raw is not None:
            img = reader.deserialize(frame_raw[1], frame_raw[0].msgtype)
            if img.encoding == "rgb8":
                frame = np.asarray(img.data, np.uint8).reshape(img.height, img.width, 3)
    stamps = sorted(set(rows["/sim/ground_truth"]) & set(rows["/controller/state"]))
    traj = rows["/trajectory/desired"]
    gt = [rows["/sim/ground_truth"][s] for s in stamps]
    cs = [rows["/controller/state"][s] for s in stamps]
    # the sample in use at each step: stamped with the step in lockstep; in realtime the
    # designer runs on its own timer, so take the latest sample at or before the step, carried
    # to the step by the second-order hold the realtime controller uses
    tstamps = sorted(traj)
    n = len(stamps)
    task_phase = np.zeros(n, int)
    t_task = np.full(n, np.nan)
    x_sd = np.full((n, 2), np.nan)
    lambda_d = np.zeros(n)
    for k, s in enumerate(stamps):
        i = bisect.bisect_right(tstamps, s) - 1
        if i < 0:
            continue
        x = traj[tstamps[i]]
        if x.phase == PHASE_IDLE:
            continue
        ref = extrapolate(sample_of(x), (s - tstamps[i]) * 1e-9)
        task_phase[k], t_task[k] = x.phase, x.t_task
        x_sd[k], lambda_d[k] = ref.x_sd, ref.lambda_d
    return {
        "t": np.array(stamps) * 1e-9,
        "t_task": t_task,
        "task_phase": task_phase,
        "lambda_d": lambda_d,
        "x_sd": x_sd,
        "in_contact": np.array([g.in_contact for g in gt]),
        "normal_force": np.array([g.normal_force for g in gt]),
        "marker_px": np.array([g.marker_pixel for g in gt]),
        "tip": np.array([[g.tip.x, g.tip.y] for g in gt]),
        "lambda_meas": np.array([c.lambda_meas for c in cs]),
        "tau": np.array([c.tau for c in cs]),
        "saturated": np.array([c.tau_saturated for c in cs]),
        "phase": np.array([c.phase for c in cs]),
        "theta_hat": np.array([c.theta_hat for c in cs]),
        "features": np.array(features, float).reshape(-1, 3),
        "frame": frame,
    }


def run_metrics(s: Mapping[str, np.ndarray], wall_time_s: float | None = None) -> dict:
    """metrics.json of a run from its :func:`load_run` (or episode) series."""
    return constrained_metrics(s, wall_time_s=wall_time_s)


def task_time(s: Mapping[str, np.ndarray]) -> np.ndarray:
    """[s] t minus the time of the designer's first sample (the run's start if none)."""
    t = np.asarray(s["t"], float)
    tasked = np.flatnonzero(np.asarray(s["task_phase"]) != PHASE_IDLE)
    return t - (t[tasked[0]] if tasked.size else t[0])


def true_parameters(theorem: int, n: int) -> list[tuple[str, float | None]]:
    """(name, plant value or None) of each theta_hat entry, in the regressor's order: the base
    inertial parameters of the MJCF, B_t of the plant (b_t t t^T, t = +y_b), and for Theorem 2
    sigma_12 = sigma_1 + sigma_2 of the plant's LuGre model (eq. 30) and the virtual
    regressor's Theta_f (no physical counterpart)."""
    from visforce_control.regressor import BaseRegressor
    from visforce_sim.station import StationConfig

    cfg = StationConfig()
    pi = BaseRegressor().true_parameters()
    out = [(f"theta_b{i + 1}", float(v) if abs(v) > 1e-9 else 0.0) for i, v in enumerate(pi)]
    b_t = cfg.contact.b_t
    out += [("B_t xx", 0.0), ("B_t xy", 0.0), ("B_t yy", b_t)]
    if theorem == 2:
        lg = cfg.lugre
        out += [(f"sigma_12,{j + 1}", lg.sigma1[j] + lg.sigma2[j]) for j in range(2)]
        out += [("Theta_f |q1_dot|", None), ("Theta_f |q2_dot|", None)]
        out += [("Theta_f 1", None), ("Theta_f 2", None)]
    return out[:n]


def _shade(ax, tt: np.ndarray, s: Mapping[str, np.ndarray]) -> None:
    """Shade the designer's phases, hatch the controller's HOLD steps."""
    ph = np.asarray(s["task_phase"])
    edges = np.flatnonzero(np.diff(ph)) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, ph.size]
    seen = set()
    for a, b in zip(starts, ends, strict=True):
        p = int(ph[a])
        if p in PHASE_COLOURS and p != 1:
            colour, label = PHASE_COLOURS[p]
            ax.axvspan(tt[a], tt[b - 1], color=colour, lw=0,
                       label=None if p in seen else label, zorder=0)  # fmt: skip
            seen.add(p)
    hold = np.asarray(s["phase"]) == CONTROLLER_HOLD
    if hold.any():
        h_edges = np.flatnonzero(np.diff(hold.astype(int))) + 1
        for a, b in zip(np.r_[0, h_edges], np.r_[h_edges, hold.size], strict=True):
            if hold[a]:
                ax.axvspan(tt[a], tt[b - 1], fill=False, hatch="//", lw=0, zorder=0)


def _save(f, path: Path) -> None:
    f.tight_layout()
    f.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(f)


def figures(s: Mapping[str, np.ndarray], out_dir: str | Path) -> list[Path]:
    """Draw the paper's figures of a run's series into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tt = task_time(s)
    tasked = np.asarray(s["task_phase"]) != PHASE_IDLE
    lam_d = np.where(tasked, s["lambda_d"], np.nan)
    paths = []

    def axes(ax, ylabel: str, title: str) -> None:
        _shade(ax, tt, s)
        ax.set(xlabel="task time [s]", ylabel=ylabel, title=title)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)

    # Fig. 4: force, and the touchdown zoomed
    f, (ax, az) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    ax.plot(tt, s["lambda_meas"], lw=0.8, label="JR3 (bias removed)")
    ax.plot(tt, s["normal_force"], lw=0.8, label="true contact force")
    ax.plot(tt, lam_d, "k--", lw=1.0, label="lambda_d")
    axes(ax, "normal force [N]", "Force tracking (Fig. 4)")
    touched = np.flatnonzero(np.asarray(s["in_contact"], bool))
    if touched.size:
        t0 = tt[touched[0]]
        w = (tt >= t0 - 0.05) & (tt <= t0 + TOUCHDOWN_WINDOW_S)
        az.plot(tt[w], s["lambda_meas"][w], lw=0.8, label="JR3")
        az.plot(tt[w], s["normal_force"][w], lw=0.8, label="true")
        az.plot(tt[w], lam_d[w], "k--", lw=1.0, label="lambda_d")
        peak = int(np.argmax(np.where(w & (tt >= t0), s["normal_force"], -np.inf)))
        az.annotate(f"peak {s['normal_force'][peak]:.2f} N", (tt[peak], s["normal_force"][peak]),
                    fontsize=8, xytext=(10, -10), textcoords="offset points")  # fmt: skip
        az.axvline(t0, color="grey", ls=":", lw=0.8)
        az.set(title=f"touchdown at {t0:.3f} s (+{TOUCHDOWN_WINDOW_S} s)", xlabel="task time [s]")
        az.grid(alpha=0.3)
        az.legend(loc="best", fontsize=8)
    else:
        az.set_title("no contact")
    p = out / "fig4_force.png"
    _save(f, p)
    paths.append(p)

    for name, idx, title, hline in (
        ("fig5_image_x.png", 0, "End effector x in image space (Fig. 5)", None),
        ("fig6_image_y.png", 1, "End effector y in image space (Fig. 6)", WALL_V_PX),
    ):
        f, ax = plt.subplots(figsize=(7, 4))
        ax.plot(tt, s["marker_px"][:, idx], lw=1.0, label="marker (true)")
        ax.plot(tt, s["x_sd"][:, idx], "k--", lw=1.0, label="desired")
        if hline is not None:
            ax.axhline(hline, color="grey", ls=":", lw=0.8, label="wall line")
        axes(ax, "u [px]" if idx == 0 else "v [px]", title)
        p = out / name
        _save(f, p)
        paths.append(p)

    frame = s.get("frame")
    if frame is not None:
        f, (ax, az) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [4, 3]})
        xd = s["x_sd"][tasked]
        feats = np.asarray(s.get("features", np.zeros((0, 3))))
        for ax_ in (ax, az):
            ax_.imshow(frame)
            ax_.plot(xd[:, 0], xd[:, 1], "c-", lw=1.2, label="desired path x_sd")
            if feats.size:
                ax_.plot(feats[:, 1], feats[:, 2], "y.", ms=3, label="tracked marker (30 Hz)")
            ax_.axhline(WALL_V_PX, color="w", ls=":", lw=0.8, label="wall line v = 136 px")
            ax_.set(xlabel="u [px]", ylabel="v [px]")
        ax.set_title("Camera view with the image paths (Fig. 7)")
        pts = np.vstack([xd, feats[:, 1:]]) if feats.size else xd
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
        pad = 8.0
        az.set_xlim(lo[0] - pad, hi[0] + pad)
        az.set_ylim(hi[1] + pad, lo[1] - pad)  # image rows grow downwards
        az.set_title("the paths, zoomed (the last frame behind)")
        az.legend(loc="lower right", fontsize=8)
        p = out / "fig7_camera_view.png"
        _save(f, p)
        paths.append(p)

    if "tip" in s:
        from visforce_models.planar import L1, L2, ArmCameraModel

        cam = ArmCameraModel()
        xd = s["x_sd"][tasked][::10]
        desired_b = np.array([cam.base_from_image(x) for x in xd]).reshape(-1, 2)
        tip = np.asarray(s["tip"])
        f, (ax, az) = plt.subplots(1, 2, figsize=(11, 4.5))
        th = np.linspace(0, 2 * np.pi, 400)
        for ax_ in (ax, az):
            ax_.plot(tip[:, 0], tip[:, 1], lw=1.0, label="tip (true)")
            ax_.plot(desired_b[:, 0], desired_b[:, 1], "k--", lw=1.0, label="desired (eq. 7)")
            ax_.axvline(float(cam.base_from_image((300.0, WALL_V_PX))[0]), color="grey", ls=":",
                        lw=0.8, label="wall contact line")  # fmt: skip
            ax_.set(xlabel="x_b [m]", ylabel="y_b [m]")
            ax_.set_aspect("equal", adjustable="datalim")
            ax_.grid(alpha=0.3)
        ax.plot((L1 + L2) * np.cos(th), (L1 + L2) * np.sin(th), color="0.7", lw=0.8,
                label="reach l1 + l2")  # fmt: skip
        ax.plot(abs(L1 - L2) * np.cos(th), abs(L1 - L2) * np.sin(th), color="0.7", lw=0.8)
        ax.plot([0], [0], "k+", label="base")
        ax.set_title("Cartesian task in the robot plane (Fig. 8)")
        ax.legend(loc="best", fontsize=7)
        pts = np.vstack([tip, desired_b])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.1 * max(float(np.max(hi - lo)), 0.01)
        az.set_aspect("equal", adjustable="box")
        az.set_xlim(lo[0] - pad, hi[0] + pad)
        az.set_ylim(lo[1] - pad, hi[1] + pad)
        az.set_title("the task, zoomed")
        p = out / "fig8_cartesian.png"
        _save(f, p)
        paths.append(p)

    f, ax = plt.subplots(figsize=(7, 4))
    ax.plot(tt, s["tau"][:, 0], lw=0.8, label="tau_1")
    ax.plot(tt, s["tau"][:, 1], lw=0.8, label="tau_2")
    for lim, c in ((TAU_LIMIT[0], "C0"), (TAU_LIMIT[1], "C1")):
        ax.axhline(lim, color=c, ls=":", lw=0.8)
        ax.axhline(-lim, color=c, ls=":", lw=0.8)
    axes(ax, "torque [N m]", "Input torques (Fig. 9)")
    p = out / "fig9_torques.png"
    _save(f, p)
    paths.append(p)

    theta = np.asarray(s.get("theta_hat", np.zeros((0, 0))))
    if theta.ndim == 2 and theta.shape[1]:
        paths.append(theta_figure(tt, theta, s, out / "fig_theta.png"))
    return paths


def theta_figure(
    tt: np.ndarray, theta: np.ndarray, s: Mapping, path: Path, note: str = ""
) -> Path:
    """theta_hat(t) by regressor group, the plant's values dashed where they exist (``note``
    is added to the title, e.g. what the dashed values leave out)."""
    import matplotlib.pyplot as plt

    n = theta.shape[1]
    theorem = 2 if n > 7 else 1
    names = true_parameters(theorem, n)
    groups = [("base inertial parameters (eq. 25)", range(0, 4)),
              ("contact viscous B_t (eq. 1)", range(4, 7))]  # fmt: skip
    if theorem == 2:
        groups += [("joint viscous sigma_12 (eq. 30)", range(7, 9)),
                   ("LuGre regressor Theta_f (eq. 31)", range(9, 13))]  # fmt: skip
    f, axs = plt.subplots(len(groups), 1, figsize=(8, 2.4 * len(groups)), sharex=True)
    for ax, (title, idx) in zip(np.atleast_1d(axs), groups, strict=True):
        for j, i in enumerate(i for i in idx if i < n):
            c = f"C{j}"
            label, value = names[i]
            ax.plot(tt, theta[:, i], color=c, lw=1.0, label=f"{label} estimate")
            if value is not None:
                ax.axhline(value, color=c, ls="--", lw=0.8, label=f"{label} plant {value:.3g}")
        _shade(ax, tt, s)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7, ncol=2)
    np.atleast_1d(axs)[-1].set_xlabel("task time [s]")
    f.suptitle("Adaptive estimates theta_hat(t) (eqs. 28 / 33)" + (f"\n{note}" if note else ""))
    _save(f, path)
    return path


def constrained_task(
    bag: str | Path, out_dir: str | Path, wall_time_s: float | None = None, **extra: object
) -> dict:
    """Write the figures and metrics.json of a constrained-task run; return the metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = load_run(bag)
    metrics = run_metrics(s, wall_time_s=wall_time_s)
    metrics.update({k: v for k, v in extra.items() if v is not None})
    figures(s, out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics


def constrained_task_report(bag: Any, out_dir: Any, **options: Any) -> dict:
    """Paper 1 (Dean-Leon et al.): force, image and contact metrics and figures of one run.

    The ``visforce report --report constrained_task`` entry point (group ``visforce.reports``)."""
    return constrained_task(getattr(bag, "path", bag), out_dir, **options)
