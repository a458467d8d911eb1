"""`make soak`: the composed realtime graph for 10 minutes of wall time, recorder on.

    python -m visforce_bringup.soak [--minutes 10] [--out runs/soak]

Runs ``python -m visforce_bringup.demo --clock realtime --duration 60*minutes --monitor 5``
(the paper task, then the final point held pressed for the rest), and reports from its run
directory:
- the loop's lateness per minute (the sim's ``[sim] realtime window`` lines, one a minute:
  p50, p99, max, late answers and safe-torque timeouts so far);
- each process's RSS and open file descriptors per minute (``processes.json``), and their
  growth from the end of the first minute to the end of the run (limit: < 10 %);
- the bag's message count of each topic the loop handed to its publisher against what was
  handed over (the sim's ``published`` counts, and the camera frames it published), which
  must be equal: nothing lost.
Writes ``soak.json`` beside ``metrics.json`` and exits 1 when a limit is not met.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

GROWTH_LIMIT = 0.10  # RSS and fds: growth after the first minute


def per_minute(table: dict[str, list[list[float]]], minutes: int) -> dict[str, list[dict]]:
    """The last sample of each minute, by process: rss [MB] and fds."""
    out: dict[str, list[dict]] = {}
    for name, rows in table.items():
        if name in ("launch", "resource_tracker") or len(rows) < 2:
            continue
        t0 = rows[0][0]
        mins = []
        for m in range(1, minutes + 1):
            inside = [r for r in rows if r[0] - t0 <= 60.0 * m]
            if inside:
                last = inside[-1]
                mins.append({"minute": m, "rss_mb": last[2] / 1024.0, "fds": last[3]})
        out[name] = mins
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="soak", description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=int, default=10)
    ap.add_argument("--out", default="runs/soak")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.out).resolve()
    cmd = [sys.executable, "-m", "visforce_bringup.demo", "--clock", "realtime", "--out", str(out)]
    cmd += ["--duration", str(60.0 * args.minutes), "--monitor", "5"]
    print(f"[soak] {args.minutes} min of the composed realtime graph: {' '.join(cmd[1:])}")
    if subprocess.run(cmd).returncode != 0:
        print("[soak] the run failed")
        return 1
    run = (out / "latest").resolve()
    m = json.loads((run / "metrics.json").read_text())
    table = json.loads((run / "processes.json").read_text())
    ok = True

    print("\n[soak] the loop per minute: lateness of its wakes; late answers, timeouts so far")
    print("  minute  p50 ms   p99 ms   max ms  late answers  timeouts")
    for i, w in enumerate(m.get("realtime_windows", []), 1):
        print(
            f"  {i:6d} {w['p50_ms']:7.3f} {w['p99_ms']:8.3f} {w['max_ms']:8.3f} "
            f"{w['late_answers']:8d}/{w['answers_due']:<7d} {w['safe_torque_timeouts']:5d}"
        )
    print(
        f"  whole run: p50 {m.get('step_lateness_p50_ms')} p99 {m.get('step_lateness_p99_ms')} "
        f"max {m.get('step_lateness_max_ms')} ms, real-time factor "
        f"{m.get('real_time_factor')}, resynchronisations {m.get('resynchronisations')}, "
        f"late answers {m.get('late_answer_fraction')}, timeouts {m.get('safe_torque_timeouts')}"
    )

    print("\n[soak] memory and file descriptors, per minute (growth: end of minute 1 to the end)")
    growth = {}
    for name, mins in per_minute(table, args.minutes).items():
        if len(mins) < 2:
            continue
        first, last = mins[0], mins[-1]
        g_rss = last["rss_mb"] / first["rss_mb"] - 1.0
        g_fds = last["fds"] / max(first["fds"], 1) - 1.0
        growth[name] = {"rss": g_rss, "fds": g_fds, "minutes": mins}
        bad = g_rss >= GROWTH_LIMIT or g_fds >= GROWTH_LIMIT
        ok &= not bad
        rss = " ".join(f"{x['rss_mb']:.0f}" for x in mins)
        fds = " ".join(str(x["fds"]) for x in mins)
        print(f"  {name:10s} RSS MB {rss}  ({100 * g_rss:+.1f} %)")
        flag = "  OVER THE LIMIT" if bad else ""
        print(f"  {'':10s} fds    {fds}  ({100 * g_fds:+.1f} %){flag}")

    print("\n[soak] the bag against what was published")
    counts = m.get("bag_message_counts", {})
    # the loop's topics (/controller/hold, latched, also has a message from the start)
    published = {t: n for t, n in m.get("published", {}).items() if t != "/controller/hold"}
    frames = m.get("frames_published", 0)
    published["/camera/image_raw"] = frames
    published["/camera/camera_info"] = frames
    lost = {}
    for topic, n in sorted(published.items()):
        got = counts.get(topic, 0)
        lost[topic] = n - got
        ok &= got == n
        verdict = "ok" if got == n else "LOST"
        print(f"  {topic:22s} published {n:8d}  in the bag {got:8d}  {verdict}")
    (run / "soak.json").write_text(
        json.dumps({"growth": growth, "lost": lost, "ok": ok}, indent=2) + "\n"
    )
    print(f"\n[soak] {'within the limits' if ok else 'a limit was not met'}; {run / 'soak.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
