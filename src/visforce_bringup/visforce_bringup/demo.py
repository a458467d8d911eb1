"""`make demo`: the paper-1 task through the whole ROS graph, then its figures and metrics.

    python -m visforce_bringup.demo [--clock lockstep|realtime] [--out runs] [--theorem 2]
                                    [--duration 12.5] [--seed 0] [--compose auto|true|false]
                                    [--intra true|false]

Runs ``config/launch/paper_demo.launch.yaml`` with ``visforce launch`` (sim, tracker,
designer, controller, recorder; with ``--compose`` true, the default on both clocks, the four
1 kHz nodes share one process), shows a progress line, stops the graph when the sim has run
``--duration`` of sim time, then writes ``runs/<stamp>/``: ``bag/`` (rosbag2, MCAP), the
paper's figures and ``metrics.json``; ``runs/latest`` points to it. The nodes' output goes to
``runs/<stamp>/launch.log``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import sys
from pathlib import Path

from visforce_bringup.launch_run import run_launch

LATENESS = re.compile(
    r"answer lateness over (\d+) states: p50 ([\d.]+) ms, p99 ([\d.]+) ms, "
    r"misses > 2 ms: (\d+)"
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    ap.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    ap.add_argument(
        "--compose",
        choices=("auto", "true", "false"),
        default="auto",
        help="the 1 kHz nodes in one process (auto: true, on both clocks; false: a process per "
        "node, each under its own SCHED_FIFO priority)",
    )
    ap.add_argument(
        "--intra",
        choices=("true", "false"),
        default="true",
        help="composed: messages between the nodes skip DDS (visforce_runtime.intra)",
    )
    ap.add_argument("--out", default="runs")
    ap.add_argument("--theorem", type=int, choices=(1, 2), default=2)
    ap.add_argument("--duration", type=float, default=12.5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)

    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("visforce_bringup"))
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = Path(args.out).resolve() / stamp
    run.mkdir(parents=True, exist_ok=True)
    bag = run / "bag"
    # auto: composed on both clocks. On the wall clock a process per node keeps the sim's
    # deadlines better but, on 2 cores, its controller answers too late too often (README,
    # Results: 2 of 9 runs within the force target, against 8 of 8 composed)
    compose = args.compose if args.compose != "auto" else "true"
    launch_args = [
        f"clock:={args.clock}",
        f"sim_time:={'true' if args.clock == 'lockstep' else 'false'}",
        f"bag:={bag}",
        f"duration:={args.duration}",
        f"theorem:={args.theorem}",
        f"seed:={args.seed}",
        f"compose:={compose}",
        f"intra:={args.intra}",
    ]
    print(f"[demo] {args.clock} run of the paper's task (Theorem {args.theorem}) -> {run}")
    res = run_launch(
        share / "config/launch/paper_demo.launch.yaml",
        launch_args,
        run / "launch.log",
        args.duration,
    )
    if not res.done:
        print(f"[demo] the graph stopped before the end of the task; see {run / 'launch.log'}")
        return 1
    sim_wall, rtf, sim_cpu = res.sim_wall_s, res.real_time_factor, res.sim_cpu_ms_per_step
    lateness = None
    for line in res.tail:
        m = LATENESS.search(line)
        if m:
            lateness = m
    from visforce_bringup.reports import constrained_task

    extra = {
        "clock": args.clock,
        "theorem": args.theorem,
        "compose": compose == "true",
        "intra_process": compose == "true" and args.intra == "true",
    }
    if sim_cpu is not None:  # the sim's process: the whole station when composed
        extra["sim_process_cpu_ms_per_step"] = sim_cpu
    if lateness is not None:
        extra.update(
            controller_lateness_p50_ms=float(lateness.group(2)),
            controller_lateness_p99_ms=float(lateness.group(3)),
            controller_misses_over_2ms=int(lateness.group(4)),
        )
    metrics = constrained_task(bag, run, wall_time_s=sim_wall, **extra)
    if rtf is not None:
        metrics["real_time_factor"] = rtf
        (run / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    latest = run.parent / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(run.name)
    keys = (
        "first_contact_s",
        "touchdown_peak_force_N",
        "separations",
        "contact_lost_steps",
        "force_rms_error_N",
        "force_max_abs_error_N",
        "force_final_error_N",
        "image_rms_error_px",
        "image_max_error_px",
        "torque_max_abs_Nm",
        "torque_saturated_fraction",
        "sim_time_s",
        "wall_time_s",
        "real_time_factor",
        "sim_process_cpu_ms_per_step",
    )
    for k in keys:
        print(f"[demo] {k:28s} {metrics.get(k)}")
    print(f"[demo] figures and metrics.json in {run} (runs/latest)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
