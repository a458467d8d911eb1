"""`make compare`: the paper's scheme against its variants and a baseline, cores in-process.

    python -m visforce_bringup.compare [--out runs/compare] [--draws 20] [--duration 12.5]
                                       [--jobs 2] [--floors N,N_PER_PX_S ...]

Every row runs the paper's task (config/tasks/paper_constrained.yaml) with LuGre friction and
JR3 noise in the plant, scored by :mod:`visforce_bringup.metrics` (the definitions `make demo`
uses), once with the config's own estimate (the signs `make demo` uses, noise seed 0) and over
``--draws`` random draws (at most 20, listed in ``config/sweeps/compare.yaml``, which
``visforce sweep`` runs too): each of l1, l2, alpha_s, h, theta, beta_s off by the row's error
with random signs, each draw with its own noise seed, the same draws for every row. The
touchdown is a stick-slip event whose force varies from draw to draw, so rows are compared
over the draws (median, worst, and how many meet every target), never on one run. Rows:

  Theorem 2 (config)               config/controller.yaml: the law with the LuGre compensator
  Theorem 1 (same gains)           without it
  Theorem 2, Table I gains         the paper's gains as printed (the preset table_i)
  baseline PD image + PI force     no model, no adaptation
  Gamma = 0                        the same law without adaptation (theta_hat stays 0)
  30 % error, adaptive / Gamma = 0 the estimates off by 30 % instead of 10 %
  0.5 kg payload, adaptive / Gamma = 0   an unmodelled point mass at the tip
  without <addition>               each addition to the paper's scheme at its off value
  contact floor F + K              with --floors F,K

Writes compare.md (the tables), compare.json (every run's metrics, signs and seed) and
fig_theta_*.png (theta_hat(t) of the adaptive rows, the config's estimate); runs without DDS,
in ``--jobs`` processes, with a progress bar.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

from visforce_bringup.episode import EpisodeConfig, default_task_file, run_episode
from visforce_control.constrained_control import PRESETS, ControllerConfig
from visforce_runtime.spec import read_params_file

# the targets of `make demo` and of every draw (README, Results)
TARGETS = {
    "touchdown_peak_force_N": 2.5,
    "separations": 0,
    "contact_lost_steps": 0,
    "force_rms_error_N": 0.15,
    "image_rms_error_px": 1.0,
    "torque_saturated_fraction": 0.0,
}
COLUMNS = (
    ("first_contact_s", "first contact [s]", ".3f"),
    ("touchdown_peak_force_N", "touchdown peak [N]", ".2f"),
    ("separations", "separations", "d"),
    ("contact_lost_steps", "contact lost [steps]", "d"),
    ("force_rms_error_N", "force RMS [N]", ".3f"),
    ("force_max_abs_error_N", "force max [N]", ".2f"),
    ("image_rms_error_px", "image RMS [px]", ".3f"),
    ("image_max_error_px", "image max [px]", ".2f"),
    ("torque_saturated_fraction", "saturated", ".4f"),
)
# each addition to the paper's scheme and its off value (constrained_control's docstring)
ADDITIONS = (
    ("seek", {"seek_speed_px_s": 0.0}),
    ("force law from the approach phase", {"force_from_approach": False}),
    ("contact floor", {"min_contact_force_N": 0.0}),
    ("bumpless engagement", {"engage_tau_s": 0.0}),
    ("camera-corrected velocity", {"offset_rate_tau_s": 0.0}),
)


def config_from_yaml(path: Path) -> ControllerConfig:
    """The controller's config from its ros__parameters file (config/controller.yaml), read as
    the node reads it: the ``controller`` section (rcl's matching) through
    ``ControllerConfig.from_params``, the conversion the node applies to its declared values
    (the node's own keys, clock_mode ..., are not the core's)."""
    return ControllerConfig.from_params(read_params_file(path, "controller"), strict=False)


def compare_draws(n: int, spec: str | Path | None = None) -> tuple[list[tuple], list[int]]:
    """The first ``n`` of the draws every row runs: the estimate's error signs and noise seed of
    each, from the sweep spec ``config/sweeps/compare.yaml`` (``visforce sweep`` runs the same
    draws)."""
    from visforce_bringup.sweep_spec import SweepSpec

    path = Path(spec) if spec else default_task_file().parents[1] / "sweeps" / "compare.yaml"
    s = SweepSpec.load(path)
    if not 0 <= n <= len(s.cases):
        raise SystemExit(f"compare: --draws {n}: {path} has {len(s.cases)} draws")
    draws = [tuple(float(x) for x in p["controller.estimate_signs"]) for _, p in s.cases[:n]]
    return draws, [seed for seed, _ in s.cases[:n]]


def meets_targets(m: dict) -> bool:
    """Every target of TARGETS (at most its value), NaN failing."""
    return all(
        m.get(k) is not None and math.isfinite(float(m[k])) and float(m[k]) <= v
        for k, v in TARGETS.items()
    )


def _bar(i: int, n: int, label: str, t0: float) -> None:
    done = int(30 * i / n)
    print(
        f"\r[compare] [{'#' * done}{'.' * (30 - done)}] {i}/{n} {label:40.40s} "
        f"{time.monotonic() - t0:5.0f} s",
        end="",
        flush=True,
    )


def _floor(text: str) -> tuple[float, float]:
    """``--floors`` entry ``N,N_PER_PX_S`` -> (min_contact_force_N, contact_force_per_px_s)."""
    try:
        f0, k = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"'{text}': expected two numbers N,N_PER_PX_S (e.g. 0.3,0.02)"
        ) from None
    if not (f0 >= 0 and k >= 0):
        raise argparse.ArgumentTypeError(f"'{text}': both values must be >= 0")
    return f0, k


def _run(job: tuple[str, EpisodeConfig, bool]) -> tuple[str, dict, dict | None]:
    """One row: (name, metrics, the theta_hat series to plot or None)."""
    name, ec, keep_theta = job
    m, s = run_episode(ec)
    keep = None
    if keep_theta:
        keep = {k: s[k] for k in ("t", "task_phase", "phase", "theta_hat")}
    return name, m, keep


def _fmt(m: dict, key: str, spec: str) -> str:
    v = m.get(key)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return format(int(v), "d") if spec == "d" else format(float(v), spec)


def _table(rows: list[tuple[str, dict]]) -> list[str]:
    head = "| run | " + " | ".join(c[1] for c in COLUMNS) + " | meets every target |"
    lines = [head, "|---" * (len(COLUMNS) + 2) + "|"]
    for name, m in rows:
        cells = " | ".join(_fmt(m, k, f) for k, _, f in COLUMNS)
        lines.append(f"| {name} | {cells} | {'yes' if meets_targets(m) else 'no'} |")
    return lines


def _summary(ms: list[dict]) -> dict:
    """Median and worst of each column over a row's draws, and how many meet every target."""
    out: dict = {"meets": sum(meets_targets(m) for m in ms), "n": len(ms)}
    for key, _, _ in COLUMNS:
        v = np.array([np.nan if m.get(key) is None else float(m[key]) for m in ms], float)
        out[f"{key}_median"] = float(np.nanmedian(v)) if np.isfinite(v).any() else math.nan
        out[f"{key}_worst"] = float(np.nanmax(v)) if np.isfinite(v).any() else math.nan
    return out


SUMMARY_COLUMNS = (
    ("touchdown_peak_force_N", "touchdown peak [N]", ".2f"),
    ("separations", "separations", ".0f"),
    ("contact_lost_steps", "contact lost [steps]", ".0f"),
    ("force_rms_error_N", "force RMS [N]", ".3f"),
    ("image_rms_error_px", "image RMS [px]", ".3f"),
    ("torque_saturated_fraction", "saturated", ".4f"),
)


def _summary_table(rows: list[tuple[str, dict]]) -> list[str]:
    head = (
        "| run | draws meeting every target | "
        + " | ".join(f"{label}: median / worst" for _, label, _ in SUMMARY_COLUMNS)
        + " |"
    )
    lines = [head, "|---" * (len(SUMMARY_COLUMNS) + 2) + "|"]
    for name, sm in rows:
        cells = " | ".join(
            f"{format(sm[k + '_median'], f)} / {format(sm[k + '_worst'], f)}"
            for k, _, f in SUMMARY_COLUMNS
        )
        lines.append(f"| {name} | {sm['meets']} of {sm['n']} | {cells} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="compare", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/compare")
    ap.add_argument("--draws", type=int, default=20, help="random draws of every row")
    ap.add_argument("--duration", type=float, default=12.5)
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--config", default=str(default_task_file().parents[1] / "controller.yaml"))
    ap.add_argument(
        "--floors",
        nargs="*",
        default=[],
        type=_floor,
        metavar="N,N_PER_PX_S",
        help="extra Theorem 2 rows with this contact floor (min_contact_force_N, "
        "contact_force_per_px_s), e.g. 0.3,0.02",
    )
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    tuned = config_from_yaml(Path(args.config))
    ep = EpisodeConfig(duration_s=args.duration)
    variants: list[tuple[str, dict]] = [
        ("Theorem 2 (config)", {}),
        ("Theorem 1 (same gains)", {"theorem": 1}),
        ("Theorem 2, Table I gains", PRESETS["table_i"]),
        ("baseline PD image + PI force", {"baseline": True}),
        ("Gamma = 0 (no adaptation)", {"Gamma": 0.0}),
        ("30 % error, adaptive", {"estimate_error": 0.3}),
        ("30 % error, Gamma = 0", {"estimate_error": 0.3, "Gamma": 0.0}),
        ("0.5 kg payload, adaptive", {"payload_kg": 0.5}),
        ("0.5 kg payload, Gamma = 0", {"payload_kg": 0.5, "Gamma": 0.0}),
    ]
    variants += [(f"without the {name} ({next(iter(kw))} = {next(iter(kw.values()))})", kw)
                 for name, kw in ADDITIONS]  # fmt: skip
    variants += [
        (f"contact floor {f0:g} N + {k:g} N/(px/s)",
         {"min_contact_force_N": f0, "contact_force_per_px_s": k})  # fmt: skip
        for f0, k in args.floors
    ]
    draws, seeds = compare_draws(args.draws)

    def episode(kw: dict, signs: tuple | None, seed: int) -> EpisodeConfig:
        ctrl = {k: v for k, v in kw.items() if k in ControllerConfig.__dataclass_fields__}
        rest = {k: v for k, v in kw.items() if k not in ctrl}
        c = replace(tuned, **ctrl)
        if signs is not None:
            c = replace(c, estimate_signs=signs)
        return replace(ep, controller=c, seed=seed, **rest)

    # every row: the config's own estimate (the signs make demo uses) and the random draws,
    # each draw with its own noise seed, the same draws for every row
    jobs = []
    theta_rows = {"Theorem 2 (config)", "30 % error, adaptive", "0.5 kg payload, adaptive"}
    for v, (name, kw) in enumerate(variants):
        jobs.append(((v, 0), episode(kw, None, 0), name in theta_rows))
        jobs += [
            ((v, j + 1), episode(kw, signs, seeds[j]), False) for j, signs in enumerate(draws)
        ]
    n = len(jobs)
    t0 = time.monotonic()
    results: dict[tuple[int, int], dict] = {}
    thetas: dict[str, dict] = {}
    _bar(0, n, "", t0)
    with ProcessPoolExecutor(max(1, args.jobs)) as pool:
        for i, (key, m, th) in enumerate(pool.map(_run, jobs), 1):
            results[key] = m
            if th is not None:
                thetas[variants[key[0]][0]] = th
            label = variants[key[0]][0] + (f", draw {key[1]}" if key[1] else "")
            _bar(i, n, label, t0)
    print()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for j, signs in enumerate(draws):
        for v in range(len(variants)):
            results[(v, j + 1)]["signs"], results[(v, j + 1)]["seed"] = signs, seeds[j]
    nominal = [(name, results[(v, 0)]) for v, (name, _) in enumerate(variants)]
    err = 100 * tuned.estimate_error
    lines = [
        f"### One run each: the config's estimate ({err:.0f} % error, signs "
        f"{tuple(tuned.estimate_signs)}, noise seed 0)",
        "",
        *_table(nominal),
    ]
    if draws:
        summaries = [
            (name, _summary([results[(v, j + 1)] for j in range(len(draws))]))
            for v, (name, _) in enumerate(variants)
        ]
        main_draws = [(f"draw {j + 1} (seed {seeds[j]}), signs {draws[j]}", results[(0, j + 1)])
                      for j in range(len(draws))]  # fmt: skip
        worst = []
        for key, label, f in SUMMARY_COLUMNS:
            vals = [float(m[key]) for _, m in main_draws]
            j = int(np.argmax(vals))
            worst.append(f"- {label}: {format(vals[j], f)}, {main_draws[j][0]}")
        lines += [
            "",
            f"### Over {len(draws)} random draws: each of l1, l2, alpha_s, h, theta, beta_s off "
            "by the row's error with random signs, each draw with its own noise seed",
            "",
            *_summary_table(summaries),
            "",
            "Worst draws of Theorem 2 (config):",
            "",
            *worst,
            "",
            f"### Theorem 2 (config), every draw ({summaries[0][1]['meets']} of {len(draws)} "
            "meet every target)",
            "",
            *_table(main_draws),
        ]
    for name, th in thetas.items():
        from visforce_bringup.reports import task_time, theta_figure

        slug = "".join(ch if ch.isalnum() else "_" for ch in name.lower()).strip("_")
        note = "dashed: the plant without the payload" if "payload" in name else ""
        theta_figure(task_time(th), th["theta_hat"], th, out / f"fig_theta_{slug}.png", note)
    table = "\n".join(lines)
    (out / "compare.md").write_text(table + "\n")
    dump = {
        "targets": TARGETS,
        "rows": {name: {"config_estimate": results[(v, 0)],
                        "draws": [results[(v, j + 1)] for j in range(len(draws))]}
                 for v, (name, _) in enumerate(variants)},  # fmt: skip
    }
    (out / "compare.json").write_text(json.dumps(dump, indent=2, default=float) + "\n")
    print(table)
    print(f"[compare] {n} runs in {time.monotonic() - t0:.0f} s -> {out / 'compare.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
