"""Run the paper-1 task in-process, cores only (no DDS): station, camera, designer, controller.

This is what ``make compare`` sweeps, and a quick way to tune. It reproduces the graph's
timing: 1 ms steps; a camera frame every 33/34 steps, delivered to the controller
``vision_delay_s`` after capture (the sim's 20 ms latency plus tracking); the designer's task
clock starts at the first camera measurement's capture + ``start_delay_s`` (as the designer
node's does) and stops while the controller holds.

Vision: ``"projection"`` uses the true marker pixel of each frame plus Gaussian noise of
``pixel_noise_px`` (the tracker's measured error on rendered frames is about 0.1 px), so a
sweep does not pay 7 ms of rendering per frame; ``"render"`` renders each frame and runs the
real tracker on it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from visforce_bringup.metrics import constrained_metrics
from visforce_control.constrained_control import (
    PHASE_HOLD,
    ControllerConfig,
    Desired,
    VisualForceController,
)
from visforce_control.trajectory import Task


@dataclass
class EpisodeConfig:
    task_file: str = ""  # default: config/tasks/paper_constrained.yaml
    duration_s: float = 12.5
    seed: int = 0
    lugre: bool = True
    jr3_noise: bool = True
    vision: str = "projection"  # projection | render
    pixel_noise_px: float = 0.1
    vision_delay_s: float = 0.030
    start_delay_s: float = 0.031  # the designer's: t_task = 0 at first capture + this
    camera_rate_hz: float = 30.0
    initial_q: tuple[float, float] = (-2.0866, 2.3787)
    payload_kg: float = 0.0  # an unmodelled point mass at the tip (the plant only)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    baseline: bool = False  # non-adaptive PD image position + PI force (visforce_bringup.baseline)
    # more StationConfig keys for the plant, dotted (``{"lugre.Fc": [0.3, 0.1]}``), over the
    # ones above (a sweep's ``sim.*`` draws)
    station: dict = field(default_factory=dict)


def default_task_file() -> Path:
    here = Path(__file__).resolve()
    for root in [*here.parents]:
        cand = root / "config" / "tasks" / "paper_constrained.yaml"
        if cand.is_file():
            return cand
    from ament_index_python.packages import get_package_share_directory

    return (
        Path(get_package_share_directory("visforce_bringup"))
        / "config/tasks/paper_constrained.yaml"
    )


def run_episode(ec: EpisodeConfig, progress=None) -> tuple[dict, dict]:
    """Run one episode; returns (metrics, series)."""
    from visforce_sim.station import Station, StationConfig

    station = Station(
        StationConfig.from_dict(
            {
                "initial_q": list(ec.initial_q),
                "lugre.enabled": ec.lugre,
                "jr3.noise_enabled": ec.jr3_noise,
                "payload_kg": ec.payload_kg,
                **ec.station,
            }
        ),
        seed=ec.seed,
    )
    task = Task.from_yaml(Path(ec.task_file or default_task_file()).read_text())
    if ec.baseline:
        from visforce_bringup.baseline import BaselineController

        ctrl = BaselineController(ec.controller)
    else:
        ctrl = VisualForceController(ec.controller)
    rng = np.random.default_rng(ec.seed + 1000)
    renderer = tracker = None
    if ec.vision == "render":
        from visforce_sim.station import CameraRenderer
        from visforce_vision.marker_tracker import MarkerTracker

        renderer, tracker = CameraRenderer(station), MarkerTracker()

    dt = 1e-3
    n = int(round(ec.duration_s / dt))
    delay = int(round(ec.vision_delay_s / dt))
    pending: list[tuple[int, int, np.ndarray | None]] = []  # (deliver step, capture step, uv)
    traj = None
    start_k = 0  # the step at which t_task = 0 (the designer's start_delay_s)
    t_task = 0.0
    log = {
        k: []
        for k in (
            "t",
            "t_task",
            "task_phase",
            "in_contact",
            "normal_force",
            "lambda_d",
            "lambda_meas",
            "marker_px",
            "x_sd",
            "x_s",
            "tau",
            "saturated",
            "phase",
            "q",
            "q_dot",
            "s_q_hat",
            "q_dot_r",
            "theta_hat",
        )
    }
    wall0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        q, _, _ = station.joint_state()
        f, _ = station.wrench()
        gt = station.ground_truth()
        # camera: capture now, deliver after the delay
        if k == 0 or int(k * dt * ec.camera_rate_hz + 1e-9) != int(
            (k - 1) * dt * ec.camera_rate_hz + 1e-9
        ):
            if renderer is not None:
                frame = renderer.render(station.render_qpos())
                det = tracker.track_array(frame, "rgb8")
                uv = np.array([det.u, det.v]) if det.status == 0 else None
            else:
                uv = gt.marker_pixel + rng.normal(0.0, ec.pixel_noise_px, 2)
            pending.append((k + delay, k, uv))
        while pending and pending[0][0] <= k:
            _, kc, uv = pending.pop(0)
            if uv is None:
                ctrl.lose_vision()
                continue
            ctrl.vision(kc * dt, uv)
            if traj is None:  # the designer: the first measurement starts the task clock
                traj = task.bind(tuple(uv)) if task.starts_at_current else task.bind()
                start_k = kc + int(round(ec.start_delay_s / dt))
        started = traj is not None and k >= start_k
        sample = traj.sample(t_task) if started else None
        des = Desired.from_sample(sample) if started else None
        out = ctrl.step(t, q, f, des)
        if started and out.phase != PHASE_HOLD:
            t_task += dt
        station.step(out.tau)
        log["t"].append(t)
        log["t_task"].append(t_task)
        log["task_phase"].append(sample.phase if started else 0)
        log["in_contact"].append(gt.in_contact)
        log["normal_force"].append(gt.normal_force)
        log["lambda_d"].append(des.lambda_d if des is not None else 0.0)
        log["lambda_meas"].append(out.lambda_meas)
        log["marker_px"].append(gt.marker_pixel.copy())
        log["x_sd"].append(des.x_sd if des is not None else (np.nan, np.nan))
        log["x_s"].append(out.x_s.copy())
        log["tau"].append(out.tau.copy())
        log["saturated"].append(out.saturated.copy())
        log["phase"].append(out.phase)
        log["q"].append(gt.q.copy())
        log["q_dot"].append(gt.q_dot.copy())
        log["s_q_hat"].append(out.s_q_hat.copy())
        log["q_dot_r"].append(out.q_dot_r.copy())
        log["theta_hat"].append(out.theta_hat.copy())
        if progress is not None and k % 500 == 0:
            progress(k, n)
    wall = time.perf_counter() - wall0
    series = {k: np.asarray(v) for k, v in log.items()}
    series["plant_instabilities"] = station.instabilities()  # MuJoCo's resets, if any
    metrics = constrained_metrics(series, wall_time_s=wall)
    return metrics, series
