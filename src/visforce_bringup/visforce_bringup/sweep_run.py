"""One sweep case, run where a worker runs it: the case's values turned into an episode's
configs, the episode run in-process (cores only, no DDS), and one row of the results table.

A row never raises: an exception, or a plant state that is not finite, makes a row with
``status: failed``, the error, its traceback and the seed, so that a sweep goes on.
"""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
from collections.abc import Mapping
from dataclasses import fields, replace
from functools import lru_cache
from typing import Any

import numpy as np

from visforce_bringup.compare import COLUMNS
from visforce_bringup.sweep_spec import (
    Case,
    SpecError,
    apply_values,
    estimate_from_errors,
    jsonable,
    split_params,
)

# metrics each row carries as columns (the episode's own dict is kept whole in `metrics`):
# paper 1's are make compare's columns
CONSTRAINED_METRICS = tuple(key for key, _, _ in COLUMNS)
SERVO_METRICS = (
    "converged",
    "time_to_converge_s",
    "final_image_rms_px",
    "final_position_error_mm",
    "final_rotation_error_deg",
    "peak_image_rms_px",
    "points_lost",
    "joint_limit_hits",
    "max_retreat_m",
)


@lru_cache(maxsize=1)
def _tuned_controller() -> Any:
    from visforce_bringup.compare import config_from_yaml
    from visforce_bringup.episode import default_task_file

    return config_from_yaml(default_task_file().parents[1] / "controller.yaml")


def constrained_episode(case: Case) -> Any:
    """The :class:`~visforce_bringup.episode.EpisodeConfig` of a paper-1 case."""
    from visforce_bringup.episode import EpisodeConfig
    from visforce_control.constrained_control import ControllerConfig
    from visforce_sim.station import StationConfig

    groups = split_params(case.params)
    ep = EpisodeConfig(seed=case.seed)
    if "episode" in groups:
        names = {f.name for f in fields(EpisodeConfig)} - {"controller", "station", "seed"}
        base = {k: getattr(ep, k) for k in names}
        ep = replace(ep, **_typed(ep, apply_values(base, groups["episode"], "episode")))
    tuned = _tuned_controller()
    ctrl = tuned.to_params()
    if "estimate" in groups:
        errors = {k: float(v[0]) for k, v in groups["estimate"].items()}
        err, signs = estimate_from_errors(errors)
        if err > 0.5:
            raise SpecError(
                f"estimate: |error| {err:g} > 0.5, the controller's estimate_error limit"
            )
        ctrl.update(estimate_error=err, estimate_signs=list(signs))
    if "controller" in groups:
        ctrl = apply_values(ctrl, groups["controller"], "controller")
    controller = ControllerConfig.from_params(ctrl) if ctrl != tuned.to_params() else tuned
    station: dict[str, Any] = {}
    if "sim" in groups:
        base4 = _station_base(ep)
        nominal = StationConfig.from_dict(base4).to_params()
        applied = apply_values(nominal, groups["sim"], "sim")
        station = {k: v for k, v in applied.items() if v != nominal[k]}
        StationConfig.from_dict({**base4, **station})  # validates, naming the key
    return replace(ep, controller=controller, station=station)


#: EpisodeConfig fields that set the plant (the rest are the episode's own: duration, vision)
STATION_FIELDS = ("initial_q", "lugre", "jr3_noise", "payload_kg")


def _station_base(ep: Any) -> dict[str, Any]:
    """The StationConfig keys an EpisodeConfig's own fields set (``STATION_FIELDS``)."""
    return {
        "initial_q": list(ep.initial_q),
        "lugre.enabled": ep.lugre,
        "jr3.noise_enabled": ep.jr3_noise,
        "payload_kg": ep.payload_kg,
    }


def servo_episode(case: Case) -> Any:
    """The :class:`~visforce_bringup.sipvs_episode.EihEpisodeConfig` of a paper-2 case."""
    from visforce_bringup.sipvs_episode import EihEpisodeConfig
    from visforce_control.servo.session import ServoConfig
    from visforce_sim.eyeinhand import EyeInHandConfig

    groups = split_params(case.params)
    ep = EihEpisodeConfig(seed=case.seed)
    if "episode" in groups:
        names = {f.name for f in fields(EihEpisodeConfig)} - {"servo", "mapper", "station", "seed"}
        base = {k: getattr(ep, k) for k in names}
        ep = replace(ep, **_typed(ep, apply_values(base, groups["episode"], "episode")))
    if "servo" in groups:
        nominal = ep.servo.to_params()
        ep = replace(
            ep, servo=ServoConfig.from_params(apply_values(nominal, groups["servo"], "servo"))
        )
    if "station" in groups:
        nominal = EyeInHandConfig.from_dict({}).to_params()
        applied = apply_values(nominal, groups["station"], "station")
        station = {k: v for k, v in applied.items() if v != nominal[k]}
        EyeInHandConfig.from_dict(station)  # validates, naming the key
        ep = replace(ep, station=station)
    return ep


def case_row(case: Case, error: BaseException | None = None) -> dict[str, Any]:
    """A row of ``case`` without metrics: ok, or failed with ``error`` and its traceback."""
    return {
        "case_id": case.case_id,
        "draw": case.draw,
        "seed": case.seed,
        "grid_point": case.grid_point,
        "trial": case.trial,
        "params": jsonable(case.params),
        "status": "ok" if error is None else "failed",
        "error": "" if error is None else f"{type(error).__name__}: {error}",
        "traceback": "" if error is None else "".join(traceback.format_exception(error)),
        "worker": "",
        "wall_s": math.nan,
    }


def run_case(task: str, case: Case) -> dict[str, Any]:
    """Run ``case`` of a ``task`` sweep (constrained | servo); one row of the table."""
    t0 = time.perf_counter()
    row = case_row(case)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    try:
        if task == "constrained":
            from visforce_bringup.episode import run_episode

            metrics, series = run_episode(constrained_episode(case))
            bad = _non_finite(series, ("q", "q_dot", "normal_force", "tau"))
            keys = CONSTRAINED_METRICS
        elif task == "servo":
            from visforce_bringup.sipvs_episode import run_episode as run_servo

            metrics, series = run_servo(servo_episode(case))
            bad = _non_finite(series, ("q", "e_p"))
            keys = SERVO_METRICS
        else:
            raise SpecError(f"task {task!r}: constrained or servo")
        row["metrics"] = jsonable({k: v for k, v in metrics.items()})
        for k in keys:
            row[k] = jsonable(metrics.get(k))
        if bad:
            row["status"], row["error"] = "failed", bad
    except Exception as exc:  # noqa: BLE001 - a failed run is a result, never a crash
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc()
    row["wall_s"] = time.perf_counter() - t0
    return row


def _non_finite(series: Mapping[str, Any], keys: tuple[str, ...]) -> str:
    """'' if every plant signal is finite and MuJoCo never reset the plant, else which one and
    when (or what MuJoCo reported)."""
    resets = series.get("plant_instabilities") or {}
    if resets:
        what = ", ".join(f"{k} x{v}" for k, v in resets.items())
        return f"the plant went non-finite and MuJoCo reset it ({what})"
    t = np.asarray(series.get("t", []), float)
    for k in keys:
        if k not in series:
            continue
        v = np.asarray(series[k], float)
        finite = np.isfinite(v).reshape(len(v), -1).all(axis=1) if v.size else np.ones(0, bool)
        if not finite.all():
            i = int(np.argmin(finite))
            when = f" at t = {t[i]:.3f} s" if i < t.size else ""
            return f"non-finite {k} in the plant{when} (step {i})"
    return ""


def _typed(ep: Any, values: Mapping[str, Any]) -> dict[str, Any]:
    """Episode fields as their dataclass types (tuples stay tuples, floats floats)."""
    out = {}
    for k, v in values.items():
        cur = getattr(ep, k)
        if isinstance(cur, tuple):
            out[k] = tuple(v)
        elif isinstance(cur, bool):
            out[k] = bool(v)
        elif isinstance(cur, float):
            out[k] = float(v)
        elif isinstance(cur, int):
            out[k] = int(v)
        else:
            out[k] = v
    return out


def graph_params(task: str, case: Case) -> tuple[dict[str, dict], list[str]]:
    """The ROS 2 parameter file of ``case`` for the full graph (``make demo SWEEP=…``):
    {node: {"ros__parameters": {...}}}, and the names the graph has no parameter for (the
    in-process episode's own, e.g. the projected marker's pixel noise)."""
    groups = split_params(case.params)
    out: dict[str, dict] = {}
    left: list[str] = []
    if task == "constrained":
        ep = constrained_episode(case)
        tuned = _tuned_controller().to_params()
        ctrl = {k: v for k, v in ep.controller.to_params().items() if v != tuned[k]}
        if ctrl:
            out["controller"] = {"ros__parameters": jsonable(ctrl)}
        # the plant the episode ran against, as it differs from the graph's (config/sim.yaml)
        from visforce_runtime.spec import read_params_file
        from visforce_sim.station import StationConfig

        plant = StationConfig.from_dict({**_station_base(ep), **ep.station}).to_params()
        from visforce_bringup.episode import default_task_file

        graph_file = read_params_file(default_task_file().parents[1] / "sim.yaml", "sim")
        graph = StationConfig.from_params(graph_file, strict=False).to_params()
        sim = {k: v for k, v in plant.items() if v != graph[k]}
        if sim:
            out["sim"] = {"ros__parameters": jsonable(sim)}
        left += [f"episode.{k}" for k in groups.get("episode", {})
                 if k.split("[")[0] not in STATION_FIELDS]  # fmt: skip
    else:
        ep = servo_episode(case)
        if ep.station:
            out["/eih/sim"] = {"ros__parameters": jsonable(dict(ep.station))}
        default = type(ep.servo)().to_params()
        servo = {k: v for k, v in ep.servo.to_params().items() if v != default[k]}
        if servo:
            out["/eih/servo"] = {"ros__parameters": jsonable(servo)}
        left += [f"episode.{k}" for k in groups.get("episode", {})]
    return out, left


#: metrics that measure this machine's speed, not the episode: left out of determinism checks
WALL_CLOCK_METRICS = ("wall_time_s", "real_time_factor", "wall_s", "wall_s_episode")


def same_metrics(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Two rows of one case agree: the same status and every metric identical (exact floats,
    NaN equal to NaN), but the wall-clock ones."""
    if a.get("status") != b.get("status"):
        return False
    ma, mb = a.get("metrics", {}), b.get("metrics", {})
    keys = (set(ma) | set(mb)) - set(WALL_CLOCK_METRICS)
    return all(_same(ma.get(k), mb.get(k)) for k in keys)


def _same(x: Any, y: Any) -> bool:
    if isinstance(x, list) and isinstance(y, list):
        return len(x) == len(y) and all(_same(p, q) for p, q in zip(x, y, strict=True))
    if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
        return True
    return x == y
