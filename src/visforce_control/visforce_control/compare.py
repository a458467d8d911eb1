"""`make compare`: the paper's scheme against its variants and a baseline, cores in-process.

    python -m visforce_control.compare [--out runs/compare] [--draws 20] [--duration 12.5]
                                       [--floors N,N_PER_PX_S ...]

Rows (the paper's task, LuGre friction and JR3 noise in the plant, 10 % parameter error):
  Theorem 2 (config/controller.yaml)    the law with the LuGre compensator
  Theorem 1 (same gains)                without it
  Theorem 2, Table I gains              the paper's gains as printed
  baseline PD image + PI force          no model, no adaptation
  Theorem 2 over N random draws         each of l1, l2, alpha_s, h, theta, beta_s off by
                                        +-10 % with random signs (mean, std, worst)
  Theorem 2, contact floor F + K        with --floors F,K: min_contact_force_N = F and
                                        contact_force_per_px_s = K (the force/contact trade)
Writes compare.md (the table) and compare.json; runs without DDS, with a progress bar.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from visforce_control.constrained_control import ControllerConfig
from visforce_control.episode import EpisodeConfig, default_task_file, run_episode

KEYS = (
    "force_rms_error_N",
    "force_final_error_N",
    "image_rms_error_px",
    "image_max_error_px",
    "torque_saturated_fraction",
    "contact_lost_steps",
)


def config_from_yaml(path: Path) -> ControllerConfig:
    """The controller's gains from its ros__parameters file (config/controller.yaml)."""
    doc = yaml.safe_load(path.read_text())["controller"]["ros__parameters"]
    fields = ControllerConfig.__dataclass_fields__
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in doc.items() if k in fields}
    return ControllerConfig(**kw)


def _bar(i: int, n: int, label: str, t0: float) -> None:
    done = int(30 * i / n)
    print(
        f"\r[compare] [{'#' * done}{'.' * (30 - done)}] {i}/{n} {label:38s} "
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="compare", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/compare")
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--duration", type=float, default=12.5)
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
    table1 = replace(
        tuned,
        K_d=(20.0, 1.65),
        alpha=5.0,
        beta=0.1,
        eta=0.3,
        gamma_s1=0.1,
        gamma_s2=0.1,
        gamma_F1=0.01,
        gamma_F2=0.01,
        Gamma=0.01,
        kappa_s=20.0,
        kappa_F=20.0,
    )
    rows = [
        ("Theorem 2 (config/controller.yaml)", EpisodeConfig(controller=tuned)),
        ("Theorem 1 (same gains)", EpisodeConfig(controller=replace(tuned, theorem=1))),
        ("Theorem 2, Table I gains", EpisodeConfig(controller=table1)),
        ("baseline PD image + PI force", EpisodeConfig(controller=tuned, baseline=True)),
    ]
    for f0, k in args.floors:
        floor = replace(tuned, min_contact_force_N=f0, contact_force_per_px_s=k)
        rows.append(
            (
                f"Theorem 2, contact floor {f0:g} N + {k:g} N/(px/s)",
                EpisodeConfig(controller=floor),
            )
        )
    rng = np.random.default_rng(2024)
    draws = [tuple(float(s) for s in rng.choice([-1.0, 1.0], 6)) for _ in range(args.draws)]
    n = len(rows) + len(draws)
    results, draw_metrics = {}, []
    t0 = time.monotonic()
    for i, (name, ec) in enumerate(rows):
        _bar(i, n, name, t0)
        results[name], _ = run_episode(replace(ec, duration_s=args.duration))
    for j, signs in enumerate(draws):
        _bar(len(rows) + j, n, f"random draw {j + 1}/{len(draws)}", t0)
        ec = EpisodeConfig(
            controller=replace(tuned, estimate_signs=signs), seed=j + 1, duration_s=args.duration
        )
        m, _ = run_episode(ec)
        m["signs"] = signs
        draw_metrics.append(m)
    _bar(n, n, "done", t0)
    print()
    lines = [
        "| run | force RMS [N] | force final [N] | image RMS [px] | image max [px] "
        "| saturated | contact lost [steps] |",
        "|---|---|---|---|---|---|---|",
    ]

    def row(name: str, m: dict) -> str:
        return (
            f"| {name} | {m['force_rms_error_N']:.3f} | {m['force_final_error_N']:.3f} | "
            f"{m['image_rms_error_px']:.2f} | {m['image_max_error_px']:.2f} | "
            f"{m['torque_saturated_fraction']:.4f} | {m['contact_lost_steps']} |"
        )

    for name, m in results.items():
        lines.append(row(name, m))
    if draw_metrics:
        arr = {k: np.array([d[k] for d in draw_metrics], float) for k in KEYS}
        for label, fn, last in (
            ("mean", np.nanmean, ".1f"),
            ("std", np.nanstd, ".1f"),
            ("worst", np.nanmax, ".0f"),
        ):
            v = [fn(arr[k]) for k in KEYS]
            lines.append(
                f"| Theorem 2, {len(draw_metrics)} draws: {label} | {v[0]:.3f} | {v[1]:.3f} | "
                f"{v[2]:.2f} | {v[3]:.2f} | {v[4]:.4f} | {v[5]:{last}} |"
            )
    table = "\n".join(lines)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.md").write_text(table + "\n")
    (out / "compare.json").write_text(
        json.dumps({"rows": results, "draws": draw_metrics}, indent=2, default=float) + "\n"
    )
    print(table)
    print(f"[compare] {n} runs in {time.monotonic() - t0:.0f} s -> {out / 'compare.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
