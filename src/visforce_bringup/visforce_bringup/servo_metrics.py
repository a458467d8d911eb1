"""Metrics of one eye-in-hand servo run (Gans et al., SIPVS, sections 5 and 6), from the truth.

Every metric is defined on the simulator's ground truth over the whole run (no window is
dropped), except ``points_lost``, which counts what the tracker reported:

  final_image_rms_px       RMS over the target's points of |p_j(T) - p_j*| [px] at the last
                           sample T: p_j the true projection now, p_j* the true projection
                           from the goal pose
  final_position_error_mm  |x(T)| [mm], x the camera's position in the goal frame
  final_rotation_error_deg |u phi(T)| [deg], the rotation of the camera relative to the goal
  converged                the three are within the targets (TARGETS) at T and stay there
                           from ``time_to_converge_s`` on
  time_to_converge_s       the earliest t after which all three stay within the targets to
                           the end (None if not converged)
  max_retreat_m            how far the camera backed away from the target plane beyond the
                           farther of its start and goal distances, max_t d(t) - max(d(0),
                           d*), >= 0 (IBVS's retreat under a rotation about the optical axis)
  min_border_distance_px   the smallest distance of any point's true projection from the
                           image's edge over the run (negative: a point left the image; the
                           edge is at -0.5 and W - 0.5, pixel centres at integers)
  points_lost              tracker reports of a point going from TRACKING to LOST, summed
                           over the points
  joint_limit_hits         times a joint came within LIMIT_MARGIN_RAD (0.02 rad, the arm
                           node's limit margin) of a range end, summed over the joints; one
                           visit lasts until the joint is twice as far again (a joint held
                           at the margin counts once); first_joint_limit_s: the first (None)
  servo_inactive_s         camera frames for which the servo held the arm (too few points,
                           no goal) times their period [s]
  tracker_error_mean_px,   mean and largest |tracked - true| [px] over every point the
  tracker_error_max_px     tracker reported TRACKING in every frame (the true pixel of the
                           capture step); only with ``frame_truth`` in the series

No ROS here: :func:`sipvs_metrics` takes plain arrays, from a bag or an in-process episode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

#: the convergence targets of the eye-in-hand runs: image RMS [px], position [mm], rotation [deg]
TARGETS = {"image_rms_px": 0.5, "position_mm": 1.0, "rotation_deg": 0.1}
LIMIT_MARGIN_RAD = 0.02


def limit_visits(q: np.ndarray, q_min, q_max, margin: float = LIMIT_MARGIN_RAD) -> np.ndarray:
    """(n, J) bool: joint j is visiting a range end at sample i (within ``margin``; a visit
    ends when the joint is farther than 2 ``margin`` again)."""
    q = np.asarray(q, float)
    gap = np.minimum(q - np.asarray(q_min, float), np.asarray(q_max, float) - q)
    out = np.zeros(q.shape, bool)
    inside = gap[0] <= margin
    for i in range(q.shape[0]):
        inside = np.where(inside, gap[i] <= 2.0 * margin, gap[i] <= margin)
        out[i] = inside
    return out


def image_rms(px: np.ndarray, px_goal: np.ndarray) -> np.ndarray:
    """(n,) RMS over the points of |p_j(t) - p_j*| [px] for (n, N, 2) true pixels."""
    d = np.asarray(px, float) - np.asarray(px_goal, float)[None]
    return np.sqrt(np.nanmean(np.sum(d * d, axis=2), axis=1))


def rising_edges(flags: np.ndarray) -> int:
    """Number of False -> True transitions along axis 0, summed over the other axes (a flag
    already True in the first sample counts as one)."""
    f = np.asarray(flags, bool)
    if f.shape[0] == 0:
        return 0
    prev = np.concatenate([np.zeros((1, *f.shape[1:]), bool), f[:-1]], axis=0)
    return int(np.count_nonzero(f & ~prev))


def sipvs_metrics(s: Mapping[str, Any]) -> dict:
    """The metrics of the module doc from a run's series.

    Keys of ``s``: ``t`` (n,) [s]; ``e_p`` (n, 6) the true pose error [x (m), u phi (rad)];
    ``px`` (n, N, 2) the true pixels; ``px_goal`` (N, 2); ``d_star`` [m]; ``q`` (n, J) [rad]
    and the ranges ``q_min``, ``q_max``; ``width``, ``height`` [px]; ``frame_ok`` (m, N)
    bool, the tracker's TRACKING flags per frame; ``active`` (m,) bool, the servo's per frame;
    ``frame_period_s``.
    """
    t = np.asarray(s["t"], float)
    if t.size == 0:
        raise ValueError("sipvs_metrics: an empty run")
    e_p = np.asarray(s["e_p"], float)
    pos_mm = 1e3 * np.linalg.norm(e_p[:, :3], axis=1)
    rot_deg = np.degrees(np.linalg.norm(e_p[:, 3:], axis=1))
    img = image_rms(s["px"], s["px_goal"])
    inside = (
        (img <= TARGETS["image_rms_px"])
        & (pos_mm <= TARGETS["position_mm"])
        & (rot_deg <= TARGETS["rotation_deg"])
    )
    converged = bool(inside[-1])
    t_conv = None
    if converged:
        outside = np.flatnonzero(~inside)
        t_conv = float(t[outside[-1] + 1] - t[0]) if outside.size else 0.0
    d_star = float(s["d_star"])
    dist = d_star - e_p[:, 2]  # the camera's distance from the plane z = d* of the goal frame
    retreat = max(0.0, float(np.max(dist) - max(dist[0], d_star)))
    px = np.asarray(s["px"], float)
    W, H = float(s["width"]), float(s["height"])
    border = np.minimum.reduce(
        [px[..., 0] + 0.5, W - 0.5 - px[..., 0], px[..., 1] + 0.5, H - 0.5 - px[..., 1]]
    )
    finite = np.isfinite(border)
    min_border = float(np.min(border[finite])) if finite.any() else math.nan
    ok = np.asarray(s["frame_ok"], bool)
    lost = int(np.count_nonzero(ok[:-1] & ~ok[1:])) if ok.shape[0] > 1 else 0
    at_limit = limit_visits(s["q"], s["q_min"], s["q_max"])
    first = np.flatnonzero(at_limit.any(axis=1))
    active = np.asarray(s["active"], bool)
    extra = {}
    if "frame_truth" in s:
        fp, ft = np.asarray(s["frame_px"], float), np.asarray(s["frame_truth"], float)
        err = np.linalg.norm(fp - ft, axis=2)[ok & np.isfinite(ft).all(axis=2)]
        extra = {
            "tracker_error_mean_px": float(err.mean()) if err.size else None,
            "tracker_error_max_px": float(err.max()) if err.size else None,
        }
    return {
        "converged": converged,
        "time_to_converge_s": t_conv,
        "final_image_rms_px": float(img[-1]),
        "final_position_error_mm": float(pos_mm[-1]),
        "final_rotation_error_deg": float(rot_deg[-1]),
        "max_retreat_m": retreat,
        "min_border_distance_px": min_border,
        "points_lost": int(lost),
        "joint_limit_hits": rising_edges(at_limit),
        "first_joint_limit_s": float(t[first[0]] - t[0]) if first.size else None,
        "servo_inactive_s": float(np.count_nonzero(~active) * float(s["frame_period_s"])),
        "peak_image_rms_px": float(np.nanmax(img)),
        "run_time_s": float(t[-1] - t[0]),
        **extra,
    }
