"""The ``constrained_task`` report: the paper's figures and metrics.json from a run's bag.

    visforce report BAG --report constrained_task -o OUT_DIR

Figures (PNG), the analogues of Dean-Leon et al.:
  fig4_force.png      normal force (true and JR3) against lambda_d            (Fig. 4)
  fig5_image_x.png    image u of the marker against u_d                       (Fig. 5)
  fig6_image_y.png    image v of the marker against v_d                       (Fig. 6)
  fig8_cartesian.png  tip path in the base plane against the desired path     (Fig. 8)
  fig9_torques.png    commanded torques with the drive limits                 (Fig. 9)
and ``metrics.json`` (see :mod:`visforce_control.metrics`). Everything is aligned on the
1 kHz step stamps; the true values come from /sim/ground_truth.
"""

from __future__ import annotations

import bisect
import json
from pathlib import Path

import numpy as np

from visforce_control.metrics import constrained_metrics
from visforce_control.trajectory import extrapolate, sample_of

TOPICS = ("/sim/ground_truth", "/trajectory/desired", "/controller/state")


def load_run(bag: str | Path) -> dict[str, np.ndarray]:
    """Series of one run from its bag, aligned on the control steps (stamps in ns)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from visforce_tools.ament import get_package_share_directory

    store = get_typestore(Stores.ROS2_JAZZY)
    msgdir = Path(get_package_share_directory("visforce_msgs")) / "msg"
    from rosbags.typesys import get_types_from_msg

    for f in msgdir.glob("*.msg"):
        store.register(get_types_from_msg(f.read_text(), f"visforce_msgs/msg/{f.stem}"))
    rows: dict[str, dict[int, object]] = {t: {} for t in TOPICS}
    with AnyReader([Path(bag)], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS]
        missing = set(TOPICS) - {c.topic for c in conns}
        if missing:
            raise ValueError(f"{bag}: the run lacks {', '.join(sorted(missing))}")
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            rows[conn.topic][m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = m
    stamps = sorted(set(rows["/sim/ground_truth"]) & set(rows["/controller/state"]))
    traj = rows["/trajectory/desired"]
    gt = [rows["/sim/ground_truth"][s] for s in stamps]
    cs = [rows["/controller/state"][s] for s in stamps]
    # the sample in use at each step: stamped with the step in lockstep; in realtime the
    # designer runs on its own timer, so take the latest sample at or before the step
    tstamps = sorted(traj)
    tr = []
    for s in stamps:
        i = bisect.bisect_right(tstamps, s) - 1
        tr.append(traj[tstamps[i]] if i >= 0 else None)
    ok = [i for i, x in enumerate(tr) if x is not None]
    if not ok:
        raise ValueError(f"{bag}: no control step has a trajectory sample to compare with")
    gt, cs, tr = [gt[i] for i in ok], [cs[i] for i in ok], [tr[i] for i in ok]
    # the reference the controller used: the sample carried to the step (second-order hold,
    # as the realtime controller does; in lockstep every step has its own sample, dt = 0)
    ref = [
        extrapolate(
            sample_of(x),
            (stamps[i] - (x.header.stamp.sec * 10**9 + x.header.stamp.nanosec)) * 1e-9,
        )
        for i, x in zip(ok, tr, strict=True)
    ]
    return {
        "t": np.array([stamps[i] for i in ok]) * 1e-9,
        "t_task": np.array([x.t_task for x in tr]),
        "constrained": np.array([x.phase == 3 for x in tr]),
        "lambda_d": np.array([r.lambda_d for r in ref]),
        "x_sd": np.array([r.x_sd for r in ref]),
        "in_contact": np.array([g.in_contact for g in gt]),
        "normal_force": np.array([g.normal_force for g in gt]),
        "marker_px": np.array([g.marker_pixel for g in gt]),
        "tip": np.array([[g.tip.x, g.tip.y] for g in gt]),
        "lambda_meas": np.array([c.lambda_meas for c in cs]),
        "tau": np.array([c.tau for c in cs]),
        "saturated": np.array([c.tau_saturated for c in cs]),
        "phase": np.array([c.phase for c in cs]),
    }


def _free_end(series: dict) -> float:
    idx = np.flatnonzero(series["constrained"])
    return float(series["t_task"][idx[0]]) if idx.size else float("inf")


def run_metrics(s: dict[str, np.ndarray], wall_time_s: float | None = None) -> dict:
    """metrics.json of a run from its :func:`load_run` series."""
    return constrained_metrics(
        s["t"],
        s["t_task"],
        s["constrained"],
        s["in_contact"],
        s["normal_force"],
        s["lambda_d"],
        s["marker_px"],
        s["x_sd"],
        s["tau"],
        s["saturated"],
        free_end_s=_free_end(s),
        wall_time_s=wall_time_s,
    )


def constrained_task(
    bag: str | Path, out_dir: str | Path, wall_time_s: float | None = None, **extra: object
) -> dict:
    """Write the figures and metrics.json of a constrained-task run; return the metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from visforce_control.planar import ArmCameraModel

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = load_run(bag)
    t = s["t"]
    metrics = run_metrics(s, wall_time_s=wall_time_s)
    metrics.update({k: v for k, v in extra.items() if v is not None})

    def fig(
        name: str,
        title: str,
        ylabel: str,
        series: list[tuple],
        xlabel: str = "t [s]",
        equal: bool = False,
        hlines: tuple = (),
    ) -> None:
        f, ax = plt.subplots(figsize=(7, 4))
        for x, y, label, style in series:
            ax.plot(x, y, style, label=label, lw=1.0)
        for h in hlines:
            ax.axhline(h, color="grey", ls=":", lw=0.8)
        ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
        if equal:
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        f.tight_layout()
        f.savefig(out / name, dpi=110)
        plt.close(f)

    fig(
        "fig4_force.png",
        "Force tracking (Fig. 4)",
        "normal force [N]",
        [
            (t, s["lambda_meas"], "JR3 (bias removed)", "-"),
            (t, s["normal_force"], "true contact force", "-"),
            (t, s["lambda_d"], "lambda_d", "k--"),
        ],
    )
    fig(
        "fig5_image_x.png",
        "End effector x in image space (Fig. 5)",
        "u [px]",
        [(t, s["marker_px"][:, 0], "marker u", "-"), (t, s["x_sd"][:, 0], "u_d", "k--")],
    )
    fig(
        "fig6_image_y.png",
        "End effector y in image space (Fig. 6)",
        "v [px]",
        [(t, s["marker_px"][:, 1], "marker v", "-"), (t, s["x_sd"][:, 1], "v_d", "k--")],
        hlines=(136.0,),
    )
    cam = ArmCameraModel()
    desired_b = np.array([cam.base_from_image(x) for x in s["x_sd"][::10]])
    fig(
        "fig8_cartesian.png",
        "Cartesian task in the robot plane (Fig. 8)",
        "y_b [m]",
        [
            (s["tip"][:, 0], s["tip"][:, 1], "tip (true)", "-"),
            (desired_b[:, 0], desired_b[:, 1], "desired (through eq. 7)", "k--"),
        ],
        xlabel="x_b [m]",
        equal=True,
    )
    fig(
        "fig9_torques.png",
        "Input torques (Fig. 9)",
        "torque [N m]",
        [(t, s["tau"][:, 0], "tau_1", "-"), (t, s["tau"][:, 1], "tau_2", "-")],
        hlines=(7.16, -7.16, 3.82, -3.82),
    )
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics


try:  # make it a named report of `visforce report --report constrained_task`
    from visforce_tools.report import register_report

    register_report("constrained_task")(
        lambda bag, out_dir, **opts: constrained_task(getattr(bag, "path", bag), out_dir, **opts)
    )
except Exception:  # pragma: no cover - the registry is optional here
    pass
