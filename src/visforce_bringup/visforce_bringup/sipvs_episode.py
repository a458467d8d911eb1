"""One eye-in-hand servo run in-process, cores only (no DDS): station, renderer, point tracker,
servo session and joint mapper, with the graph's timing. For tuning and sweeps; ``make
demo-sipvs`` runs the ROS graph itself.

Timing, as the lockstep graph (``config/launch/sipvs_demo.launch.yaml``) has it: 1 ms steps;
a frame captured at the first step of each 30 Hz period (33 or 34 steps), of the state then;
its features reach the servo ``latency_s`` (20 ms) after capture; the servo's step uses the
capture time and the camera twist measured (J(q) q_dot, from the joint state) at the
capture; its twist acts from ``servo_delay_s`` (35 ms) + 1 step after the capture (the arm
node's :class:`~visforce_runtime.lockstep.FrameGate`). The goal is taught from the tracked
points of the frame rendered at the goal pose, as ``servo/teach_goal`` does.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visforce_bringup.servo_metrics import sipvs_metrics
from visforce_bringup.sipvs_reproduce import TASKS  # the paper's start poses (sections 5, 6)
from visforce_control.arm import JointMapper, MapperConfig
from visforce_control.servo.session import ServoConfig, ServoSession


@dataclass
class EihEpisodeConfig:
    task: str = "experiment"
    duration_s: float = 30.0
    servo: ServoConfig = field(default_factory=ServoConfig)
    mapper: MapperConfig = field(default_factory=MapperConfig)
    latency_s: float = 0.02
    servo_delay_s: float = 0.035
    rate_hz: float = 30.0
    joint_limit_policy: str = "stop"  # as the arm node's: stop | freeze
    limit_tolerance_rad: float = 1e-3
    record_every: int = 10  # ground truth kept every N steps (the metrics' resolution)
    station: dict = field(default_factory=dict)  # EyeInHandConfig overrides
    # what a sweep draws besides the station (0: off, the graph's behaviour)
    pixel_noise_px: float = 0.0  # Gaussian noise added to every tracked point [px]
    focal_error: float = 0.0  # the servo's calibration: focal lengths off by this fraction
    seed: int = 0  # the pixel noise's seed


def _capture(k: int, rate: float, dt: float) -> bool:
    return k == 0 or int(k * dt * rate + 1e-9) != int((k - 1) * dt * rate + 1e-9)


def teach_goal(station: Any, tracker: Any) -> tuple[list[int], np.ndarray]:
    """The tracked points of the frame at the goal pose (ids, (N, 2) pixels)."""
    q = station.goal_configuration()
    tr = tracker.track(station.render(q))
    ok = tr.point_status == 0
    tracker.reset()
    return [int(i) for i in tr.ids[ok]], tr.uv[ok]


def run_episode(ec: EihEpisodeConfig, progress=None) -> tuple[dict, dict]:
    """(metrics, series) of one run; ``series`` as :func:`sipvs_metrics` and the reports
    take it."""
    from visforce_sim.eyeinhand import EyeInHandConfig, EyeInHandStation
    from visforce_vision.point_tracker import PointTracker

    station = EyeInHandStation(EyeInHandConfig.from_dict(ec.station))
    try:
        return _run(ec, station, PointTracker(), progress)
    finally:
        station.close()


def _run(ec: EihEpisodeConfig, station: Any, tracker: Any, progress) -> tuple[dict, dict]:
    dt = station.cfg.dt
    ids_goal, px_goal_tracked = teach_goal(station, tracker)
    K = np.array(station.camera.K, float)
    if ec.focal_error != 0.0:  # a calibration error: the servo's fx, fy, not the camera's
        K[0, 0] *= 1.0 + ec.focal_error
        K[1, 1] *= 1.0 + ec.focal_error
    session = ServoSession(ec.servo, K if ec.focal_error != 0.0 else station.camera.K)
    noise = np.random.default_rng(ec.seed + 1000) if ec.pixel_noise_px > 0.0 else None
    session.set_goal(ids_goal, px_goal_tracked)
    pm, _ = station.pinocchio()
    mcfg = ec.mapper
    if ec.joint_limit_policy == "stop":
        mcfg = MapperConfig(mcfg.manipulability_threshold, mcfg.max_damping, 0.0)
    mapper = JointMapper(pm, "camera_optical", station.v_max, mcfg)
    stopped_at: float | None = None
    station.reset(station.ik_from_error(np.asarray(TASKS[ec.task], float)))
    # the true goal pixels: the projection from the goal pose
    q_goal = station.goal_configuration()
    q_start = station.data.qpos.copy()
    station.reset(q_goal)
    px_goal = station.ground_truth().pixels
    station.reset(q_start)

    n = int(round(ec.duration_s / dt))
    lat = int(round(ec.latency_s / dt))
    delay = int(round(ec.servo_delay_s / dt))
    pending: list[tuple] = []  # (due step, capture step, frame, twist, true depths)
    apply: list[tuple[int, np.ndarray]] = []  # (first step, twist)
    twist = np.zeros(6)
    rec: dict[str, list] = {k: [] for k in ("t", "e_p", "px", "at_limit", "q")}
    frames: dict[str, list] = {k: [] for k in ("ft", "ok", "fpx", "active", "d_hat", "theta")}
    frames["reason"], frames["truth"] = [], []
    cost: dict[str, list[float]] = {"track": [], "servo": [], "arm": []}  # [s] per call
    wall0 = time.monotonic()
    for k in range(n + 1):
        q, qd = station.joint_state()
        J = mapper.jacobian(q)
        zeta_meas = J @ qd
        if k % ec.record_every == 0 or k == n:
            g = station.ground_truth()
            rec["t"].append(k * dt)
            rec["e_p"].append(g.pose_error)
            rec["px"].append(g.pixels)
            rec["at_limit"].append(g.at_joint_limit)
            rec["q"].append(g.q)
        if k == n:
            break
        if _capture(k, ec.rate_hz, dt):
            g = station.ground_truth()  # the true depths IBVS "true" is given (as the node)
            depths = dict(zip(g.feature_ids.tolist(), g.depths.tolist(), strict=True))
            pending.append((k + lat, k, station.render(), zeta_meas, depths, g.pixels))
        while pending and pending[0][0] <= k:
            _, kc, img, z, depths, truth = pending.pop(0)
            tr = tracker.track(img)
            ok = tr.point_status == 0 if tr.point_status.size else np.zeros(0, bool)
            c0 = time.perf_counter()
            uv = tr.uv.reshape(-1, 2)
            if noise is not None:
                uv = uv + noise.normal(0.0, ec.pixel_noise_px, uv.shape)
            out = session.step(kc * dt, list(tr.ids), uv, ok, z, depths)
            cost["servo"].append(time.perf_counter() - c0)
            cost["track"].append(tr.processing_time_s)
            frames["ft"].append(kc * dt)
            frames["truth"].append(truth)
            frames["ok"].append(ok if ok.size else np.zeros(len(ids_goal), bool))
            frames["fpx"].append(tr.uv.reshape(-1, 2) if tr.u.size else np.full((16, 2), np.nan))
            frames["active"].append(out.active)
            frames["d_hat"].append(out.d_star_hat)
            th = out.theta_hat
            frames["theta"].append(float(np.mean(th)) if th.size else math.nan)
            frames["reason"].append(out.reason)
            apply.append((kc + delay + 1, out.twist if out.active else np.zeros(6)))
        while apply and apply[0][0] <= k:
            twist = apply.pop(0)[1]
        if ec.joint_limit_policy == "stop" and stopped_at is None:
            tol = ec.limit_tolerance_rad
            if np.any((q <= mapper.lower + tol) | (q >= mapper.upper - tol)):
                stopped_at = k * dt
        if stopped_at is not None:
            q_dot = np.zeros(6)
        else:
            c0 = time.perf_counter()
            try:
                q_dot = mapper.solve(q, twist)
            except (ValueError, np.linalg.LinAlgError):
                q_dot = np.zeros(6)
            cost["arm"].append(time.perf_counter() - c0)
        station.step(q_dot)
        if progress is not None and k % 1000 == 0:
            progress(k * dt)
    series = {
        "t": np.array(rec["t"]),
        "e_p": np.array(rec["e_p"]),
        "px": np.array(rec["px"]),
        "q": np.array(rec["q"]),
        "at_limit": np.array(rec["at_limit"]),
        "q_min": station.q_min.copy(),
        "q_max": station.q_max.copy(),
        "px_goal": px_goal,
        "goal_tracked": px_goal_tracked,
        "d_star": station.d_star,
        "width": station.cfg.camera.width,
        "height": station.cfg.camera.height,
        "frame_t": np.array(frames["ft"]),
        "frame_ok": np.array(frames["ok"]),
        "frame_px": np.array(frames["fpx"]),
        "frame_truth": np.array(frames["truth"]),
        "active": np.array(frames["active"]),
        "d_star_hat": np.array(frames["d_hat"]),
        "theta_mean": np.array(frames["theta"]),
        "reason": frames["reason"],
        "frame_period_s": 1.0 / ec.rate_hz,
        "wall_s": time.monotonic() - wall0,
        "arm_stopped_s": stopped_at,
        "cost_s": {key: np.array(v) for key, v in cost.items()},
    }
    return sipvs_metrics(series), series
