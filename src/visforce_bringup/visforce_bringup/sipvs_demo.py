"""`make demo-sipvs`: Gans et al. (SIPVS) through the eye-in-hand ROS graph, then the paper's
figures and metrics.

    python -m visforce_bringup.sipvs_demo [--out runs] [--duration 20]
        [--tasks simulation,experiment] [--methods ibvs,pbvs,vs25d,sipvs] [--params FILE]

Runs ``config/launch/sipvs_demo.launch.yaml`` (sim, point tracker, servo, arm, recorder; the
lockstep clock) with ``visforce launch``: first once at the goal pose to teach the goal (the
servo's ``teach_first_frame``, written to ``goal.yaml``), then for each task and law from the
paper's start pose with that goal, each run recorded to MCAP. The tasks are section 5's
(``simulation``: e_p = [0.12, -0.27, -0.16, 1.16, -0.54, -2.44]) and section 6's
(``experiment``: [-250, -200, -100] mm, [0.5749, 0.0859, 1.0954] rad); IBVS gets the true
depths on the first, as the paper's simulation gives them, and adapts them on the second, as
its experiment does. At a joint limit the arm halts on the experiment task, as section 6's
TX90 did, and holds that joint while servoing on with the others on the simulation task
(section 5's camera has no joints). Writes ``runs/<stamp>-sipvs/``: ``goal.yaml``,
``<task>/<method>/bag`` and ``launch.log``, the figures of
:mod:`visforce_bringup.sipvs_report` and ``metrics.json`` as ``{task: {method: {...}}}``
(definitions in :mod:`visforce_bringup.servo_metrics`); ``runs/latest-sipvs`` points to it.

``--params FILE`` (a ROS 2 parameter file of node sections, e.g. one draw of a sweep:
``/eih/servo: {ros__parameters: {d_star: 0.5}}``) is merged over the installed config
(:func:`visforce_bringup.params_overlay.overlay_config`) into ``runs/<stamp>-sipvs/config/``,
which every launch (the teaching one too) gets as ``config:=``; FILE is kept as
``runs/<stamp>-sipvs/params.yaml``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

from visforce_bringup.launch_run import run_launch
from visforce_bringup.sipvs_reproduce import TASKS

METHODS = ("ibvs", "pbvs", "vs25d", "sipvs")
IBVS_DEPTH = {"simulation": "true", "experiment": "adaptive"}
# the arm at a joint limit: section 6's TX90 halted there (its IBVS run "stops ... because the
# robot arm hits its joint limit"); section 5's camera flies free, without joints, so there
# the arm holds the joint at its limit margin and servos on with the others (counted)
LIMIT_POLICY = {"simulation": "freeze", "experiment": "stop"}
KEYS = (
    "converged",
    "time_to_converge_s",
    "final_image_rms_px",
    "final_position_error_mm",
    "final_rotation_error_deg",
    "max_retreat_m",
    "min_border_distance_px",
    "points_lost",
    "joint_limit_hits",
)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def table(metrics: dict) -> list[str]:
    """The metrics as text rows: one per task and law."""
    head = ["task", "law", *KEYS]
    rows = [head]
    for task, per in metrics.items():
        for m, r in per.items():
            rows.append([task, m, *(_fmt(r.get(k)) for k in KEYS)])
    w = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return ["  ".join(c.rjust(w[i]) for i, c in enumerate(r)) for r in rows]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="demo_sipvs", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs")
    ap.add_argument("--duration", type=float, default=20.0, help="sim time per run [s]")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="a ROS 2 parameter file merged over the installed config (e.g. one draw of a "
        "sweep); the merged files go to <run>/config",
    )
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    tasks = [t for t in args.tasks.split(",") if t]
    methods = [m for m in args.methods.split(",") if m]
    for t in tasks:
        if t not in TASKS:
            ap.error(f"unknown task {t!r}; choose from {', '.join(TASKS)}")
    for m in methods:
        if m not in METHODS:
            ap.error(f"unknown law {m!r}; choose from {', '.join(METHODS)}")

    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("visforce_bringup"))
    launch = share / "config/launch/sipvs_demo.launch.yaml"
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = Path(args.out).resolve() / f"{stamp}-sipvs"
    config_arg: list[str] = []
    if args.params is not None:
        from visforce_bringup.params_overlay import prepare_run_config

        try:
            config_arg = prepare_run_config(share / "config", args.params, run, "demo-sipvs")
        except (ValueError, OSError) as exc:
            ap.error(f"--params: {exc}")
    run.mkdir(parents=True, exist_ok=True)
    goal = run / "goal.yaml"
    print(f"[demo-sipvs] teaching the goal at the goal pose -> {goal}")
    res = run_launch(
        launch,
        [
            "record:=false",
            "teach:=true",
            "pose_error:=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            f"save_goal:={goal}",
            "duration:=0.2",
            *config_arg,
        ],
        run / "teach.log",
        0.2,
        label="teach",
        timeout_s=180.0,
    )
    if not res.done or not goal.exists():
        print(f"[demo-sipvs] teaching failed; see {run / 'teach.log'}")
        return 1

    from visforce_bringup.servo_metrics import sipvs_metrics
    from visforce_bringup.sipvs_report import load_eih_run, task_figures

    metrics: dict = {}
    figures = []
    for task in tasks:
        series = {}
        for m in methods:
            d = run / task / m
            d.mkdir(parents=True, exist_ok=True)
            e = ", ".join(f"{x:g}" for x in TASKS[task])
            label = f"{task}/{m}"
            print(f"[demo-sipvs] {label}: e_p(0) = [{e}]")
            res = run_launch(
                launch,
                [
                    f"bag:={d / 'bag'}",
                    f"method:={m}",
                    f"ibvs_depth:={IBVS_DEPTH[task]}",
                    f"joint_limit_policy:={LIMIT_POLICY[task]}",
                    f"goal:={goal}",
                    f"pose_error:=[{e}]",
                    f"duration:={args.duration}",
                    *config_arg,
                ],
                d / "launch.log",
                args.duration,
                label=label,
                timeout_s=600.0 + 20.0 * args.duration,
            )
            if not res.done:
                print(f"[demo-sipvs] {label}: the graph stopped early; see {d / 'launch.log'}")
                return 1
            s = load_eih_run(d / "bag")
            s["ibvs_depth"] = IBVS_DEPTH[task]
            series[m] = s
            r = sipvs_metrics(s)
            r["real_time_factor"] = res.real_time_factor
            r["ibvs_depth"] = IBVS_DEPTH[task] if m == "ibvs" else None
            r["joint_limit_policy"] = LIMIT_POLICY[task]
            metrics.setdefault(task, {})[m] = r
            (run / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        figures += task_figures(task, series, run)
    latest = run.parent / "latest-sipvs"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(run.name)
    for line in table(metrics):
        print(f"[demo-sipvs] {line}")
    print(f"[demo-sipvs] {len(figures)} figures, metrics.json and the bags in {run}")
    print("[demo-sipvs] (runs/latest-sipvs)")
    for t in tasks:
        r = metrics[t].get("sipvs")
        if r is not None:
            verdict = "meets" if r["converged"] else "does NOT meet"
            print(
                f"[demo-sipvs] SIPVS {t}: {verdict} the targets (0.5 px, 1 mm, 0.1 deg): "
                f"{r['final_image_rms_px']:.3f} px, {r['final_position_error_mm']:.3f} mm, "
                f"{r['final_rotation_error_deg']:.3f} deg"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
