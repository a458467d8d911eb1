"""Metrics of a constrained-task run (``metrics.json``), from the ground truth, over the task.

The same function scores an in-process episode (``make compare``) and a recorded bag (the
``constrained_task`` report of ``make demo``), so the two are comparable. The input is a
mapping of aligned series, one entry per control step (1 kHz), from the run's first step:

* ``t``: [s] the step's time (sim time in lockstep, wall time in realtime);
* ``task_phase``: the designer's phase of the sample in use (0 IDLE before the task starts,
  1 FREE, 2 APPROACH, 3 CONSTRAINED: visforce_msgs/VisualForceTrajectory);
* ``in_contact``, ``normal_force`` [N]: the sim's ground truth (not the JR3);
* ``lambda_d`` [N], ``x_sd`` (N, 2) [px]: the designer's desired force and image position;
* ``marker_px`` (N, 2) [px]: the true marker pixel (eq. 7 projection of the true position);
* ``tau`` (N, 2) [N m]: the commanded torque; ``saturated`` (N, 2) bool.

Definitions (every one over the whole run; nothing is dropped):

* task time: t minus the time of the first step with a task sample (the designer's t = 0);
  every ``*_s`` metric is in task time;
* ``first_contact_s``: the first step with true contact, in any phase;
* ``touchdown_peak_force_N``: the peak true normal force within ``TOUCHDOWN_WINDOW_S`` of it;
* ``contact_lost_steps``: steps without true contact from the first contact to the end (all
  constrained steps if the tip never touched);
* ``separations``: how many times the contact opened after the first contact;
* ``force_rms_error_N`` / ``force_max_abs_error_N``: true normal force minus the designer's
  lambda_d over every step of a constrained phase; ``force_final_error_N``: |mean| of that
  error over the last 50 constrained steps;
* ``image_rms_error_px`` / ``image_max_error_px``: |true marker pixel - x_sd| over every step
  with a task sample (from the designer's first sample, the first tracked frame + its start
  delay, to the end);
* ``torque_max_abs_Nm``, ``torque_saturated_fraction``: over every step of the run.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

TOUCHDOWN_WINDOW_S = 0.5
PHASE_IDLE, PHASE_CONSTRAINED = 0, 3
FINAL_STEPS = 50


def constrained_metrics(s: Mapping[str, np.ndarray], wall_time_s: float | None = None) -> dict:
    """The metrics of one run (see the module doc); NaN or None where a quantity is undefined
    (no task sample, no contact, no constrained step)."""
    t = np.asarray(s["t"], float)
    phase = np.asarray(s["task_phase"], int)
    contact = np.asarray(s["in_contact"], bool)
    force = np.asarray(s["normal_force"], float)
    nan = float("nan")
    out: dict = {}
    tasked = np.flatnonzero(phase != PHASE_IDLE)
    t0 = float(t[tasked[0]]) if tasked.size else float(t[0])
    out["task_start_s"] = float(t[tasked[0]] - t[0]) if tasked.size else None

    touched = np.flatnonzero(contact)
    constrained = phase == PHASE_CONSTRAINED
    if touched.size:
        k0 = int(touched[0])
        out["first_contact_s"] = float(t[k0] - t0)
        window = (t >= t[k0]) & (t <= t[k0] + TOUCHDOWN_WINDOW_S)
        out["touchdown_peak_force_N"] = float(np.max(force[window]))
        after = contact[k0:]
        out["contact_lost_steps"] = int(np.sum(~after))
        out["separations"] = int(np.sum(after[:-1] & ~after[1:]))
    else:
        out.update(
            first_contact_s=None,
            touchdown_peak_force_N=nan,
            contact_lost_steps=int(constrained.sum()),
            separations=0,
        )
    if constrained.any():
        err = (force - np.asarray(s["lambda_d"], float))[constrained]
        out["force_rms_error_N"] = float(np.sqrt(np.mean(err**2)))
        out["force_max_abs_error_N"] = float(np.max(np.abs(err)))
        out["force_final_error_N"] = float(abs(np.mean(err[-FINAL_STEPS:])))
    else:
        out.update(force_rms_error_N=nan, force_max_abs_error_N=nan, force_final_error_N=nan)
    if tasked.size:
        d = np.asarray(s["marker_px"], float)[tasked] - np.asarray(s["x_sd"], float)[tasked]
        e_img = np.hypot(d[:, 0], d[:, 1])
        out["image_rms_error_px"] = float(np.sqrt(np.mean(e_img**2)))
        out["image_max_error_px"] = float(np.max(e_img))
    else:
        out["image_rms_error_px"] = out["image_max_error_px"] = nan
    tau = np.asarray(s["tau"], float)
    out["torque_max_abs_Nm"] = [float(x) for x in np.max(np.abs(tau), axis=0)]
    out["torque_saturated_fraction"] = float(np.mean(np.any(np.asarray(s["saturated"]), axis=1)))
    out["sim_time_s"] = float(t[-1] - t[0] + (t[1] - t[0] if t.size > 1 else 0.0))
    if wall_time_s is not None:
        out["wall_time_s"] = float(wall_time_s)
        out["real_time_factor"] = float(out["sim_time_s"] / max(wall_time_s, 1e-9))
    return out
