"""`make demo`: the paper-1 task through the whole ROS graph, then its figures and metrics.

    python -m visforce_bringup.demo [--clock lockstep|realtime] [--out runs] [--theorem 2]
                                    [--duration 12.5] [--seed 0] [--compose auto|true|false]
                                    [--intra true|false] [--params FILE]

Runs ``config/launch/paper_demo.launch.yaml`` with ``visforce launch`` (sim, tracker,
designer, controller, recorder; with ``--compose`` true, the default on both clocks, the four
1 kHz nodes share one process), shows a progress line, stops the graph when the sim has run
``--duration`` of sim time, then writes ``runs/<stamp>/``: ``bag/`` (rosbag2, MCAP), the
paper's figures and ``metrics.json``; ``runs/latest`` points to it. The nodes' output goes to
``runs/<stamp>/launch.log``.

``--params FILE`` (a ROS 2 parameter file of node sections, e.g. one draw of a Monte Carlo
sweep: ``sim: {ros__parameters: {payload_kg: 0.3}}``) is merged over the installed config
(:func:`visforce_bringup.params_overlay.overlay_config`) into ``runs/<stamp>/config/``, which
the launch gets as ``config:=``; FILE is kept as ``runs/<stamp>/params.yaml``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import sys
from pathlib import Path

from visforce_bringup.launch_run import run_launch

REALTIME = re.compile(r"\[sim\] realtime: (\{.*\})\s*$")
WINDOW = re.compile(r"\[sim\] realtime window: (\{.*\})\s*$")
#: the realtime figures of metrics.json, from the sim's ``[sim] realtime:`` line
REALTIME_KEYS = (
    "real_time_factor",
    "resynchronisations",
    "step_lateness_p50_ms",
    "step_lateness_p99_ms",
    "step_lateness_max_ms",
    "late_answer_fraction",
    "safe_torque_timeouts",
    "skipped_frames_fraction",
    "overruns",
    "late_answers",
    "answers_due",
    "frames_captured",
    "frames_skipped",
    "frames_published",
    "step_cpu_p50_ms",
    "step_cpu_p99_ms",
    "step_wall_p50_ms",
    "step_wall_p99_ms",
    "latest_wakes",
    "direct_answer",
    "publish_dropped",
    "published",
)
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
    ap.add_argument(
        "--monitor",
        type=float,
        default=0.0,
        metavar="PERIOD_S",
        help="sample every process's CPU, RSS and open fds this often (processes.json; "
        "metrics.json gains process_cpu_ms_per_step); 0: off",
    )
    ap.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="a ROS 2 parameter file merged over the installed config (e.g. one draw of a "
        "sweep); the merged files go to <run>/config",
    )
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)

    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("visforce_bringup"))
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = Path(args.out).resolve() / stamp
    config_arg: list[str] = []
    if args.params is not None:
        from visforce_bringup.params_overlay import prepare_run_config

        try:
            config_arg = prepare_run_config(share / "config", args.params, run, "demo")
        except (ValueError, OSError) as exc:
            ap.error(f"--params: {exc}")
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
        *config_arg,
    ]
    print(f"[demo] {args.clock} run of the paper's task (Theorem {args.theorem}) -> {run}")
    monitor = None
    marks: dict[str, float] = {}
    windows: list[dict] = []

    def on_start(pid: int) -> None:
        nonlocal monitor
        if args.monitor > 0:
            from visforce_bringup.procmon import ProcessMonitor

            monitor = ProcessMonitor(pid, args.monitor).start()

    def on_line(line: str) -> None:
        import time

        if "t = 1.000 s" in line and "first" not in marks:
            marks["first"] = time.monotonic()
        m = WINDOW.search(line)
        if m:
            windows.append(json.loads(m.group(1)))
            w = windows[-1]
            print(
                f"\n[demo] realtime window to step {w['step']}: lateness p50 {w['p50_ms']:.3f}"
                f" p99 {w['p99_ms']:.3f} max {w['max_ms']:.3f} ms; late answers "
                f"{w['late_answers']} of {w['answers_due']}; timeouts "
                f"{w['safe_torque_timeouts']}",
                flush=True,
            )
        if "max_duration_s reached" in line:
            marks["last"] = time.monotonic()

    res = run_launch(
        share / "config/launch/paper_demo.launch.yaml",
        launch_args,
        run / "launch.log",
        args.duration,
        on_line=on_line,
        on_start=on_start,
        timeout_s=max(120.0, 3.0 * args.duration + 60.0),
    )
    if monitor is not None:
        monitor.stop()
        (run / "processes.json").write_text(json.dumps(monitor.table()) + "\n")
    if not res.done:
        print(f"[demo] the graph stopped before the end of the task; see {run / 'launch.log'}")
        return 1
    sim_wall, rtf, sim_cpu = res.sim_wall_s, res.real_time_factor, res.sim_cpu_ms_per_step
    lateness = realtime = None
    for line in res.tail:
        m = LATENESS.search(line)
        if m:
            lateness = m
        m = REALTIME.search(line)
        if m:
            realtime = json.loads(m.group(1))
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
    if realtime is not None:  # the loop's own figures (the wall clock's)
        extra.update({k: realtime[k] for k in REALTIME_KEYS if k in realtime})
        if windows:
            extra["realtime_windows"] = windows
    if monitor is not None and "first" in marks:
        t1 = marks.get("last", marks["first"])
        extra["process_cpu_ms_per_step"] = {
            name: monitor.cpu_ms_per_s(name, marks["first"], t1) for name in monitor.series
        }
    from visforce_cli.bagio import read_metadata

    meta = read_metadata(bag) or {}
    info = meta.get("rosbag2_bagfile_information", meta)
    extra["bag_message_counts"] = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in info.get("topics_with_message_count", [])
    }
    metrics = constrained_task(bag, run, wall_time_s=sim_wall, **extra)
    if rtf is not None and realtime is None:  # lockstep: the sim's own figure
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
        *(k for k in REALTIME_KEYS[1:8] if args.clock == "realtime"),
    )
    for k in keys:
        print(f"[demo] {k:28s} {metrics.get(k)}")
    print(f"[demo] figures and metrics.json in {run} (runs/latest)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
