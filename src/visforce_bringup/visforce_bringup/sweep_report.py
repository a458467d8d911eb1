"""The report of a sweep: ``DIR/report.md`` with ``fig_histograms.png`` (every target metric
over every run, its target drawn), the worst draws of each metric with the commands that
replay them, the failures, a grid's points side by side and a study's Pareto front
(``fig_pareto.png``).

Every figure counts every row of the table: failed runs are listed, never dropped silently
from a count (a metric a failed run has not is "n/a", and the counts say how many had one).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from visforce_bringup.compare import TARGETS as COMPARE_TARGETS
from visforce_bringup.servo_metrics import TARGETS as SERVO_LIMITS
from visforce_bringup.sweep_spec import SweepSpec

# (metric, target, sense): a run meets it when value <= target ("max") or value is true
# ("true"); the targets of make compare (paper 1) and of servo_metrics (paper 2)
CONSTRAINED_TARGETS = tuple((key, value, "max") for key, value in COMPARE_TARGETS.items())
SERVO_TARGETS = (
    ("converged", True, "true"),
    ("final_image_rms_px", SERVO_LIMITS["image_rms_px"], "max"),
    ("final_position_error_mm", SERVO_LIMITS["position_mm"], "max"),
    ("final_rotation_error_deg", SERVO_LIMITS["rotation_deg"], "max"),
)


def targets(task: str) -> tuple:
    return CONSTRAINED_TARGETS if task == "constrained" else SERVO_TARGETS


def _value(row: dict, key: str) -> float:
    v = row.get(key)
    if v is None or isinstance(v, str):
        return math.nan
    return float(v)


def meets(row: dict, task: str) -> bool:
    """Every target met (a failed run, or a missing value, meets none)."""
    if row.get("status") != "ok":
        return False
    for key, target, sense in targets(task):
        v = _value(row, key)
        if not math.isfinite(v):
            return False
        if sense == "true" and not v:
            return False
        if sense == "max" and v > float(target):
            return False
    return True


def summary(rows: list[dict], task: str) -> list[dict]:
    """Per target metric: how many runs have it, median, worst, and how many meet it."""
    out = []
    for key, target, sense in targets(task):
        vals = np.array([_value(r, key) for r in rows if r.get("status") == "ok"], float)
        vals = vals[np.isfinite(vals)]
        if sense == "true":
            met = int(np.count_nonzero(vals))
            med = worst = math.nan
        else:
            met = int(np.count_nonzero(vals <= float(target)))
            med = float(np.median(vals)) if vals.size else math.nan
            worst = float(np.max(vals)) if vals.size else math.nan
        out.append({"metric": key, "target": target, "sense": sense, "n": int(vals.size),
                    "median": med, "worst": worst, "met": met})  # fmt: skip
    return out


def pareto_front(points: list[tuple[float, ...]]) -> list[int]:
    """Indices of the points no other point dominates (every objective minimised)."""
    front = []
    for i, p in enumerate(points):
        dominated = any(
            all(qk <= pk for qk, pk in zip(q, p, strict=True)) and any(
                qk < pk for qk, pk in zip(q, p, strict=True))
            for j, q in enumerate(points) if j != i
        )  # fmt: skip
        if not dominated:
            front.append(i)
    return front


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}"
    return str(v)


def _params_text(row: dict) -> str:
    items = [(k[2:], v) for k, v in row.items() if k.startswith("p:")]
    return ", ".join(f"{k} = {_fmt(v) if not isinstance(v, str) else v}" for k, v in items)


def histograms(rows: list[dict], task: str, path: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tg = [t for t in targets(task) if t[2] == "max"]
    if not rows:
        return None
    cols = 3
    lines = -(-len(tg) // cols)
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.0 * lines), squeeze=False)
    ok = [r for r in rows if r.get("status") == "ok"]
    for ax, (key, target, _) in zip(axes.flat, tg, strict=False):
        v = np.array([_value(r, key) for r in ok], float)
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(30, max(5, v.size // 3)), color="tab:blue", alpha=0.8)
        ax.axvline(float(target), color="tab:red", ls="--", lw=1.2, label=f"target {target:g}")
        met = int(np.count_nonzero(v <= float(target)))
        ax.set_title(f"{key}\n{met} of {len(rows)} runs within", fontsize=9)
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(tg) :]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def study_trials(db: Path, name: str) -> list[dict]:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    st = optuna.load_study(study_name=name, storage=f"sqlite:///{db.resolve()}")
    return [
        {"number": t.number, "state": t.state.name, "values": t.values, "params": t.params}
        for t in st.get_trials(deepcopy=False)
    ]


def pareto_figure(
    trials: list[dict], objectives: tuple[str, ...], agg: str, path: Path
) -> list[int]:
    """Objective 0 against 1 of every complete trial, the front joined; returns the front's
    trial numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [t for t in trials if t["state"] == "COMPLETE" and t["values"]]
    pts = [tuple(t["values"]) for t in done]
    front = [done[i]["number"] for i in pareto_front(pts)]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    if pts and len(objectives) >= 2:
        x, y = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        ax.scatter(x, y, s=18, color="tab:gray", label="trials")
        f = sorted((p for t, p in zip(done, pts, strict=True) if t["number"] in front))
        ax.plot([p[0] for p in f], [p[1] for p in f], "o-", color="tab:red", label="Pareto front")
        for t, p in zip(done, pts, strict=True):
            if t["number"] in front:
                ax.annotate(
                    str(t["number"]), p, fontsize=7, xytext=(3, 3), textcoords="offset points"
                )
        from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

        for v, axis in ((x, ax.xaxis), (y, ax.yaxis)):  # one bad trial would squash the
            if v.min() > 0 and v.max() / v.min() > 10:  # front into a corner: log scale
                (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
                axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
                axis.set_major_formatter(ScalarFormatter())
                axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"{objectives[0]} ({agg} over the trial's draws)")
        ax.set_ylabel(f"{objectives[1]} ({agg})")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    ax.set_title(f"Optuna study: {len(done)} complete of {len(trials)} trials")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return front


def _by_parameter(rows: list[dict], task: str, bins: int = 3) -> list[str]:
    """Per drawn scalar parameter, its range cut in ``bins`` equal widths: how many runs fall
    in each, how many of them meet each target, and the median touchdown (paper 1) or final
    image error (paper 2): which uncertainty the targets are sensitive to."""
    names = [k for k in rows[0] if k.startswith("p:")] if rows else []
    tg = targets(task)
    cols = " | ".join(f"`{k}` within" for k, _, _ in tg)
    head = f"| parameter | range | runs | {cols} | meet every target |"
    out = ["## The targets across each parameter's range", "",
           "Each drawn parameter's range in three equal parts; every run counted in one.", "",
           head, "|---" * (len(tg) + 4) + "|"]  # fmt: skip
    used = False
    for name in names:
        vals = [r.get(name) for r in rows]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            continue
        v = np.array(vals, float)
        lo, hi = float(v.min()), float(v.max())
        if not hi > lo:
            continue
        used = True
        edges = np.linspace(lo, hi, bins + 1)
        idx = np.minimum(((v - lo) / (hi - lo) * bins).astype(int), bins - 1)
        for b in range(bins):
            part = [r for r, i in zip(rows, idx, strict=True) if i == b]
            cells = []
            for key, target, sense in tg:
                ok = [r for r in part if r.get("status") == "ok" and math.isfinite(_value(r, key))]
                n = sum(
                    bool(_value(r, key)) if sense == "true" else _value(r, key) <= float(target)
                    for r in ok
                )
                cells.append(str(n))
            span = f"{edges[b]:.4g} – {edges[b + 1]:.4g}"
            every = sum(meets(r, task) for r in part)
            out.append(f"| `{name[2:]}` | {span} | {len(part)} | {' | '.join(cells)} | {every} |")
    return out + [""] if used else []


def write_report(spec: SweepSpec, rows: list[dict], out: Path, study_db: Path | None = None,
                 worst_n: int = 5) -> Path:  # fmt: skip
    """``out/report.md`` and its figures, from the table's rows."""
    task = spec.task
    n = len(rows)
    failed = [r for r in rows if r.get("status") != "ok"]
    lines = [
        f"# Sweep {spec.name} ({task}): {n} runs, {n - len(failed)} ok, {len(failed)} failed",
        "",
        f"Spec digest {spec.digest}. Every figure below counts every run of the table "
        "(`results.parquet`); a failed run meets no target.",
        "",
    ]
    if rows:
        lines += [f"{sum(meets(r, task) for r in rows)} of {n} runs meet every target.", ""]
        lines += ["| metric | target | runs with a value | median | worst | within the target |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for s in summary(rows, task):
            tgt = "true" if s["sense"] == "true" else f"≤ {s['target']:g}"
            lines.append(f"| `{s['metric']}` | {tgt} | {s['n']} | {_fmt(s['median'])} | "
                         f"{_fmt(s['worst'])} | {s['met']} of {n} |")  # fmt: skip
        fig = histograms(rows, task, out / "fig_histograms.png")
        if fig:
            lines += ["", f"![histograms]({fig.name})", ""]
        lines += ["## The worst draws", ""]
        for key, target, sense in targets(task):
            if sense != "max":
                continue
            ok = [r for r in rows if r.get("status") == "ok" and math.isfinite(_value(r, key))]
            worst = sorted(ok, key=lambda r: -_value(r, key))[:worst_n]
            lines += [f"`{key}` (target ≤ {target:g}):", ""]
            lines += ["| case | seed | value | parameters | rerun through the graph |",
                      "|---|---|---|---|---|"]  # fmt: skip
            for r in worst:
                lines.append(f"| {r['case_id']} | {int(r['seed'])} | {_fmt(_value(r, key))} | "
                             f"{_params_text(r)} | `{r.get('rerun', '')}` |")  # fmt: skip
            lines.append("")
        lines += _by_parameter(rows, task)
    if failed:
        lines += ["## Failed runs", "", "| case | seed | error |", "|---|---|---|"]
        for r in failed:
            err = str(r.get("error", "")).splitlines()[0] if r.get("error") else ""
            lines.append(f"| {r['case_id']} | {int(r['seed'])} | {err} |")
        lines += ["", "Each one's traceback is in the table's `traceback` column.", ""]
    if spec.grid:
        tg = [t for t in targets(task) if t[2] == "max"]
        lines += ["## The grid", "", "Each point over the same draws; median / worst of each "
                  "metric, and how many runs meet every target.", ""]  # fmt: skip
        head = ("| point | " + " | ".join(spec.grid) + " | runs | "
                + " | ".join(f"`{k}`" for k, _, _ in tg) + " | meet every target |")  # fmt: skip
        lines += [head, "|---" * (len(spec.grid) + len(tg) + 3) + "|"]
        for g, point in enumerate(spec.grid_points()):
            gr = [r for r in rows if r.get("grid_point") is not None and int(r["grid_point"]) == g]
            vals = " | ".join(json.dumps(point[k]) for k in spec.grid)
            stats = {s["metric"]: s for s in summary(gr, task)}
            cells = " | ".join(
                f"{_fmt(stats[k]['median'])} / {_fmt(stats[k]['worst'])}" for k, _, _ in tg
            )
            lines.append(
                f"| {g} | {vals} | {len(gr)} | {cells} | {sum(meets(r, task) for r in gr)} |"
            )
        lines.append("")
    if study_db is not None and study_db.is_file() and spec.study is not None:
        st = spec.study
        trials = study_trials(study_db, spec.name)
        front = pareto_figure(trials, st.objectives, st.aggregate, out / "fig_pareto.png")
        lines += [
            "## The study",
            "",
            f"Optuna TPE, {len(trials)} trials, each {st.draws_per_trial} draws "
            f"(the same for every trial), objectives {', '.join(st.objectives)} "
            f"({st.aggregate} over the draws), all minimised.",
            "",
            "![Pareto front](fig_pareto.png)",
            "",
            "| trial | state | " + " | ".join(st.objectives) + " | parameters | on the front |",
            "|---" * (len(st.objectives) + 4) + "|",
        ]
        for t in trials:
            vals = t["values"] or [math.nan] * len(st.objectives)
            ps = ", ".join(f"{k} = {_fmt(v)}" for k, v in t["params"].items())
            lines.append(
                f"| {t['number']} | {t['state']} | "
                + " | ".join(_fmt(v) for v in vals)
                + f" | {ps} | {'yes' if t['number'] in front else ''} |"
            )
        lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
