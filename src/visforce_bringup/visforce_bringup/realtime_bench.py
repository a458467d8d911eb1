"""`realtime_bench`: the paper-1 graph on the wall clock, against this host's own floor.

    visforce run visforce_bringup realtime_bench [--runs 5] [--floor-s 10] [--out runs/rtbench]
                       [--layouts composed,per-process,composed-no-fifo] [--no-fifo-runs 2]
                       [--no-load]

One invocation, in this order:
1. **The floor**: a bare :class:`visforce_runtime.rtloop.DeadlineLoop` with an empty step,
   sleeping to absolute 1 ms deadlines under SCHED_FIFO 30 (the sim's priority), for
   ``--floor-s`` seconds, while two busy processes under the normal policy load both cores
   (``--no-load``: on an idle machine). It is the lateness no loop of this host can beat.
2. **Each layout**, ``--runs`` times (``python -m visforce_bringup.demo --clock realtime``):
   ``composed`` (the station in one process, the controller answering the sim's loop
   directly) and ``per-process`` (``--compose false``: a process per node, every 1 kHz message
   through DDS); then ``composed-no-fifo`` (``--no-fifo-runs`` times): the composed layout as a
   user without the privilege gets it, the demo started under ``setpriv`` without
   CAP_SYS_NICE, so every ``sched_priority`` fails and the nodes run under the normal policy
   (the floor is measured that way too).

It prints, per run, the lateness p50/p99/max and each as a ratio to the floor, the late
answers, the real-time factor, resynchronisations, safe-torque timeouts, skipped frames, the
CPU per step of each process, the DDS messages per step between processes and the control
metrics; then the composed layout's targets and how many runs met each. Everything is also in
``OUT/realtime_bench.json``. The README's realtime table comes from this output.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from visforce_runtime.rtloop import DeadlineLoop

#: each 1 kHz topic's subscribers in the paper graph (its launch file's wait_for_topics):
#: with a process per node each of them is a delivery between processes
SUBSCRIBERS = {
    "/joint_states": 2,  # controller, recorder
    "/jr3/wrench": 2,
    "/sim/ground_truth": 1,  # recorder
    "/joint_effort_cmd": 2,  # sim, recorder
    "/controller/state": 1,
    "/trajectory/desired": 2,  # controller, recorder
}
#: the composed layout's targets (item 2 of the realtime work): key, test, text
TARGETS = [
    ("resynchronisations", lambda v, f: v == 0, "0"),
    ("real_time_factor", lambda v, f: abs(v - 1.0) <= 0.01, "1.00 +- 0.01"),
    (
        "step_lateness_p99_ms",
        lambda v, f: v <= max(0.5, 1.5 * f["p99_ms"]),
        "<= 0.5 ms (or 1.5x the floor's)",
    ),
    (
        "step_lateness_max_ms",
        lambda v, f: v <= max(5.0, 1.5 * f["max_ms"]),
        "<= 5 ms (or 1.5x the floor's)",
    ),
    ("late_answer_fraction", lambda v, f: v <= 0.001, "<= 0.1 %"),
    ("safe_torque_timeouts", lambda v, f: v == 0, "0"),
    ("skipped_frames_fraction", lambda v, f: v <= 0.01, "<= 1 %"),
    ("force_rms_error_N", lambda v, f: v <= 0.15, "<= 0.15 N"),
    ("image_rms_error_px", lambda v, f: v <= 1.0, "<= 1.0 px"),
    ("separations", lambda v, f: v == 0, "0"),
]


def floor(seconds: float, load: bool, priority: int = 30) -> dict:
    """The bare loop's lateness (and, with ``load``, two busy processes meanwhile)."""
    procs = []
    if load:
        code = "while True: pass"
        procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]
        time.sleep(0.5)
    n = int(seconds * 1000)
    loop = DeadlineLoop(1_000_000, lambda k: k + 1 < n, priority=priority, name="floor")
    cpu0 = time.process_time()
    loop.start()
    while loop.alive:
        time.sleep(0.05)
    cpu = time.process_time() - cpu0
    for p in procs:
        p.kill()
        p.wait()
    s = loop.lateness.summary()
    return {
        "steps": loop.steps,
        "p50_ms": s["p50_ms"],
        "p99_ms": s["p99_ms"],
        "max_ms": s["max_ms"],
        "overruns": loop.overruns,
        "resynchronisations": loop.resynchronisations,
        "real_time_factor": loop.real_time_factor(),
        "cpu_ms_per_step": 1e3 * cpu / max(loop.steps, 1),
        "loaded": load,
        "sched_fifo": loop.priority_problem is None,
        "priority_problem": loop.priority_problem,
    }


NO_FIFO = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", "--"]


def run_demo(layout: str, out: Path, seed: int) -> dict | None:
    """One realtime demo run of ``layout``; its metrics.json (None if it failed)."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "visforce_bringup.demo", "--clock", "realtime"]
    if layout.endswith("no-fifo"):
        cmd = NO_FIFO + cmd
    cmd += ["--out", str(out), "--seed", str(seed), "--monitor", "1"]
    if layout == "per-process":
        cmd += ["--compose", "false"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    latest = out / "latest" / "metrics.json"
    if res.returncode != 0 or not latest.is_file():
        print(f"[realtime_bench] {layout} run failed:\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
        return None
    m = json.loads(latest.read_text())
    m["run_dir"] = str((out / "latest").resolve())
    return m


def messages_per_step(m: dict, layout: str) -> float:
    """DDS deliveries between processes per 1 ms step: every 1 kHz topic's messages times
    its subscribers per process (none for the station's own topics when composed)."""
    counts = m.get("bag_message_counts", {})
    steps = max(int(m.get("answers_due", 0)) + 1, 1)
    if layout.startswith("composed"):  # only the camera and the tracker cross processes
        topics = {"/camera/image_raw": 1, "/camera/camera_info": 1, "/tracker/features": 2}
    else:
        topics = {**SUBSCRIBERS, "/camera/image_raw": 2, "/camera/camera_info": 3}
        topics["/tracker/features"] = 3
    return sum(counts.get(t, 0) * n for t, n in topics.items()) / steps


def _f(v: object, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, fmt) if isinstance(v, (int, float)) else str(v)


def describe(m: dict, fl: dict, cpu: dict) -> str:
    """One run's line: lateness (and its ratio to the floor), answers, clock, control."""
    parts = []
    for q in ("p50", "p99", "max"):
        v = m.get(f"step_lateness_{q}_ms")
        ratio = v / max(fl[f"{q}_ms"], 1e-6) if v is not None else None
        parts.append(f"{q} {_f(v)} ms ({_f(ratio, '.1f')}x floor)")
    late = m.get("late_answer_fraction")
    skipped = m.get("skipped_frames_fraction")
    return (
        "lateness " + ", ".join(parts) + f"; late answers {_f(late and 100 * late, '.2f')} %"
        f"; RTF {_f(m.get('real_time_factor'), '.4f')}; resyncs {m.get('resynchronisations')}"
        f"; timeouts {m.get('safe_torque_timeouts')}; frames skipped "
        f"{_f(skipped and 100 * skipped, '.1f')} %; force RMS {_f(m.get('force_rms_error_N'))} N"
        f"; image RMS {_f(m.get('image_rms_error_px'))} px; separations {m.get('separations')}"
        f"; DDS messages/step between processes {m['dds_messages_per_step']:.2f}; CPU ms/step "
        + ", ".join(f"{k} {v / 1e3:.3f}" for k, v in sorted(cpu.items()))
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="realtime_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--floor-s", type=float, default=10.0)
    ap.add_argument("--out", default="runs/rtbench")
    ap.add_argument("--layouts", default="composed,per-process,composed-no-fifo")
    ap.add_argument("--no-fifo-runs", type=int, default=2)
    ap.add_argument("--no-load", action="store_true", help="the floor on an idle machine")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    fl = floor(args.floor_s, load=not args.no_load)
    fifo = "SCHED_FIFO 30" if fl["sched_fifo"] else f"normal policy ({fl['priority_problem']})"
    print(
        f"[realtime_bench] floor: a bare 1 ms loop, {fifo}, "
        f"{'both cores loaded' if fl['loaded'] else 'idle machine'}, {fl['steps']} steps: "
        f"lateness p50 {fl['p50_ms']:.3f} p99 {fl['p99_ms']:.3f} max {fl['max_ms']:.3f} ms, "
        f"real-time factor {fl['real_time_factor']:.4f}, {fl['cpu_ms_per_step']:.3f} ms CPU per "
        "step",
        flush=True,
    )
    report: dict = {"floor": fl, "host_cpus": os.cpu_count(), "layouts": {}}
    if "no-fifo" in args.layouts:
        fl0 = floor(args.floor_s, load=not args.no_load, priority=0)
        report["floor_normal_policy"] = fl0
        print(
            f"[realtime_bench] floor under the normal policy: lateness p50 {fl0['p50_ms']:.3f} "
            f"p99 {fl0['p99_ms']:.3f} max {fl0['max_ms']:.3f} ms",
            flush=True,
        )
    for layout in [x.strip() for x in args.layouts.split(",") if x.strip()]:
        runs = []
        for i in range(args.no_fifo_runs if layout.endswith("no-fifo") else args.runs):
            m = run_demo(layout, out / layout, seed=i)
            if m is None:
                runs.append(None)
                continue
            cpu = m.get("process_cpu_ms_per_step") or {}
            cpu = {k: v for k, v in cpu.items() if v is not None and v >= 1.0}
            m["dds_messages_per_step"] = messages_per_step(m, layout)
            runs.append(m)
            print(f"[realtime_bench] {layout} run {i + 1}: {describe(m, fl, cpu)}")
        report["layouts"][layout] = runs
        good = [m for m in runs if m is not None]
        print(f"[realtime_bench] {layout}: targets over {len(runs)} runs")
        for key, ok, text in TARGETS:
            vals = [m.get(key) for m in good]
            met = sum(1 for v in vals if v is not None and ok(v, fl))
            shown = ", ".join(_f(v, ".4g") for v in vals)
            print(f"  {key:26s} {text:34s} met in {met}/{len(runs)}: {shown}")
    (out / "realtime_bench.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    print(f"[realtime_bench] everything in {out / 'realtime_bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
