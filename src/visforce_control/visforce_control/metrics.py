"""Metrics of a constrained-task run (``metrics.json``), from time series of the run.

The same function scores an in-process episode (``make compare``) and a recorded bag (the
``constrained_task`` report of ``make demo``), so the two are comparable. Inputs are aligned
1 kHz series (one entry per control step):

* ``t``: [s] time; ``t_task``: [s] task time of the designer sample in use;
* ``constrained``: the designer's phase is a constrained one (force terms on);
* ``in_contact``, ``normal_force``: sim ground truth (the true contact, not the JR3);
* ``lambda_d``: [N]; ``marker_px`` (N, 2): true marker pixel; ``x_sd`` (N, 2): desired;
* ``tau`` (N, 2): commanded torque; ``saturated`` (N, 2) bool;
* ``free_end_s``: task time at which the free-motion phase ends (5 s in the paper's task).
"""

from __future__ import annotations

import numpy as np

SETTLE_AFTER_CONTACT_S = 0.5


def constrained_metrics(
    t: np.ndarray,
    t_task: np.ndarray,
    constrained: np.ndarray,
    in_contact: np.ndarray,
    normal_force: np.ndarray,
    lambda_d: np.ndarray,
    marker_px: np.ndarray,
    x_sd: np.ndarray,
    tau: np.ndarray,
    saturated: np.ndarray,
    free_end_s: float,
    wall_time_s: float | None = None,
) -> dict:
    t = np.asarray(t, float)
    constrained = np.asarray(constrained, bool)
    in_contact = np.asarray(in_contact, bool)
    out: dict = {}
    # contact phases: from the first true contact inside the constrained phases to the end
    idx = np.flatnonzero(constrained & in_contact)
    if idx.size:
        t_contact = t[idx[0]]
        phase = constrained & (t >= t_contact)
        scored = phase & (t >= t_contact + SETTLE_AFTER_CONTACT_S)
        err = np.asarray(normal_force) - np.asarray(lambda_d)
        out["force_rms_error_N"] = (
            float(np.sqrt(np.mean(err[scored] ** 2))) if scored.any() else float("nan")
        )
        last = np.flatnonzero(phase)[-50:]
        out["force_final_error_N"] = float(abs(np.mean(err[last])))
        out["force_max_abs_error_N"] = (
            float(np.max(np.abs(err[scored]))) if scored.any() else float("nan")
        )
        out["contact_lost_steps"] = int(np.sum(phase & ~in_contact))
        out["first_contact_s"] = float(t_contact)
    else:
        out.update(
            force_rms_error_N=float("nan"),
            force_final_error_N=float("nan"),
            force_max_abs_error_N=float("nan"),
            contact_lost_steps=int(constrained.sum()),
            first_contact_s=None,
        )
    after_free = np.asarray(t_task) >= free_end_s
    e_img = np.linalg.norm(np.asarray(marker_px) - np.asarray(x_sd), axis=1)
    if after_free.any():
        out["image_rms_error_px"] = float(np.sqrt(np.mean(e_img[after_free] ** 2)))
        out["image_max_error_px"] = float(np.max(e_img[after_free]))
    else:
        out["image_rms_error_px"] = out["image_max_error_px"] = float("nan")
    tau = np.asarray(tau)
    out["torque_max_abs_Nm"] = [float(x) for x in np.max(np.abs(tau), axis=0)]
    out["torque_saturated_fraction"] = float(np.mean(np.any(np.asarray(saturated), axis=1)))
    out["sim_time_s"] = float(t[-1] - t[0] + (t[1] - t[0] if t.size > 1 else 0.0))
    if wall_time_s is not None:
        out["wall_time_s"] = float(wall_time_s)
        out["real_time_factor"] = float(out["sim_time_s"] / max(wall_time_s, 1e-9))
    return out
