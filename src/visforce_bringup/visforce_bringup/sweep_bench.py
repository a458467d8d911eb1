"""`sweep_bench` (`make sweep-bench`): what the Dask engine costs and buys on this machine.

    visforce run visforce_bringup sweep_bench [--spec config/sweeps/paper1_mc.yaml]
                                              [--draws 40] [--tasks 400] [--out DIR]

1. The engine's own cost, on a 2-worker ``LocalCluster``: its start; one no-op task's round
   trip (submit to result, median of 50 one after another); and the overhead per task when
   ``--tasks`` no-op tasks are in flight together (wall time / tasks).
2. The same ``--draws`` draws of the spec's Monte Carlo, through the code of `visforce sweep`,
   serially in this process, on a 1-worker and on a 2-worker local cluster: each one's wall
   time, the speed-up against serial, and whether every draw's metrics are identical in all
   three (every metric but the wall-clock ones, compared as exact floats, NaN equal to NaN).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from visforce_bringup.sweep import DaskEngine, Journal, Progress, SerialEngine, run_cases
from visforce_bringup.sweep_run import same_metrics
from visforce_bringup.sweep_spec import SweepSpec


def _noop(i: int) -> int:
    return i


def engine_overhead(tasks: int) -> dict:
    t0 = time.perf_counter()
    eng = DaskEngine("constrained", 2, None)
    start = time.perf_counter() - t0
    try:
        c = eng.client
        c.submit(_noop, -1, pure=False).result()  # warm: the function shipped once
        rt = []
        for i in range(50):
            t = time.perf_counter()
            c.submit(_noop, i, pure=False).result()
            rt.append(time.perf_counter() - t)
        t = time.perf_counter()
        futs = [c.submit(_noop, i, pure=False) for i in range(tasks)]
        c.gather(futs)
        bulk = time.perf_counter() - t
    finally:
        eng.close()
    return {
        "cluster_start_s": start,
        "round_trip_median_ms": 1e3 * statistics.median(rt),
        "round_trip_max_ms": 1e3 * max(rt),
        "tasks": tasks,
        "per_task_in_flight_ms": 1e3 * bulk / tasks,
    }


def timed_sweep(spec: SweepSpec, draws: int, workers: int, out: Path) -> tuple[float, dict]:
    """(wall time incl. the cluster's start and stop, {case_id: row})."""
    out.mkdir(parents=True, exist_ok=True)
    journal = Journal(out)
    t0 = time.perf_counter()
    engine = SerialEngine(spec.task) if workers == 0 else DaskEngine(spec.task, workers, None)
    progress = Progress(draws, 0, 0, f"{workers or 'serial'} worker(s)", bar=False)
    try:
        run_cases(engine, spec.monte_carlo(draws), journal, progress)
    finally:
        engine.close()
        journal.close()
    return time.perf_counter() - t0, dict(journal.rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sweep_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=None, help="default: config/sweeps/paper1_mc.yaml")
    ap.add_argument("--draws", type=int, default=40)
    ap.add_argument("--tasks", type=int, default=400)
    ap.add_argument("--out", default=None, help="also write the figures here as JSON")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    from visforce_bringup.episode import default_task_file

    spec_path = args.spec or default_task_file().parents[1] / "sweeps" / "paper1_mc.yaml"
    spec = SweepSpec.load(spec_path)
    ov = engine_overhead(args.tasks)
    print(
        f"[sweep_bench] Dask LocalCluster of 2 workers: start {ov['cluster_start_s']:.2f} s; a "
        f"no-op task's round trip median {ov['round_trip_median_ms']:.2f} ms (max "
        f"{ov['round_trip_max_ms']:.1f}); {args.tasks} in flight: "
        f"{ov['per_task_in_flight_ms']:.2f} ms per task",
        flush=True,
    )
    res: dict = {"engine": ov, "draws": args.draws, "spec": str(spec_path), "runs": {}}
    rows = {}
    with tempfile.TemporaryDirectory(prefix="sweep_bench_") as tmp:
        for workers in (0, 1, 2):
            wall, rows[workers] = timed_sweep(spec, args.draws, workers, Path(tmp) / str(workers))
            ep = [r["wall_s"] for r in rows[workers].values()]
            res["runs"][workers] = {"wall_s": wall, "episode_median_s": statistics.median(ep)}
            print(
                f"[sweep_bench] {args.draws} draws, "
                f"{'serially' if workers == 0 else f'{workers} worker(s)'}: {wall:.1f} s "
                f"(an episode {statistics.median(ep):.2f} s median)",
                flush=True,
            )
    serial = res["runs"][0]["wall_s"]
    for w in (1, 2):
        res["runs"][w]["speed_up"] = serial / res["runs"][w]["wall_s"]
    same = {
        w: all(same_metrics(rows[0][k], rows[w][k]) for k in rows[0])
        and rows[0].keys() == rows[w].keys()
        for w in (1, 2)
    }
    res["identical"] = same
    failed = sum(r["status"] != "ok" for r in rows[0].values())
    print(
        f"[sweep_bench] speed-up against serial: 1 worker {res['runs'][1]['speed_up']:.2f}x, "
        f"2 workers {res['runs'][2]['speed_up']:.2f}x; per-draw metrics identical to serial: "
        f"1 worker {same[1]}, 2 workers {same[2]}; {failed} of {args.draws} draws failed"
    )
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "sweep_bench.json").write_text(json.dumps(res, indent=2) + "\n")
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
