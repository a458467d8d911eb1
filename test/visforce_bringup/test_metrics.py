"""The metrics of a constrained run (visforce_bringup.metrics) on synthetic series: every step
of the task counts, from the first contact in any phase, in task time on any clock."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_bringup.metrics import constrained_metrics

pytestmark = pytest.mark.unit


def _run(t0: float = 0.0) -> dict:
    """10 s at 1 kHz: idle 0.1 s, free until 3 s, approach until 5 s, constrained to the end;
    first contact at 2.5 s (in the free phase) at 9 N, an opening of 30 steps at 4 s, lambda_d
    1 N in the constrained phase, the true force 1.2 N there for 0.5 s after 5 s then 1.0 N."""
    n = 10_000
    t = t0 + np.arange(n) * 1e-3
    tt = np.arange(n) * 1e-3
    phase = np.select([tt < 0.1, tt < 3.0, tt < 5.0], [0, 1, 2], 3)
    contact = tt >= 2.5
    contact[4000:4030] = False
    force = np.where(contact, 1.0, 0.0)
    force[2500] = 9.0
    force[(tt >= 5.0) & (tt < 5.5)] = 1.2
    lam_d = np.where(phase == 3, 1.0, 0.0)
    marker = np.zeros((n, 2))
    x_sd = np.tile([3.0, 4.0], (n, 1))  # 5 px of error over every tasked step
    x_sd[phase == 0] = np.nan  # no task sample yet
    return {
        "t": t,
        "task_phase": phase,
        "in_contact": contact,
        "normal_force": force,
        "lambda_d": lam_d,
        "marker_px": marker,
        "x_sd": x_sd,
        "tau": np.zeros((n, 2)),
        "saturated": np.zeros((n, 2), bool),
    }


@pytest.mark.parametrize("t0", [0.0, 1.797e9], ids=["sim-time", "wall-clock"])
def test_every_step_counts_from_the_first_touch_in_task_time(t0: float) -> None:
    m = constrained_metrics(_run(t0))
    assert m["first_contact_s"] == pytest.approx(2.4, abs=1e-6)  # task time, in the free phase
    assert m["touchdown_peak_force_N"] == 9.0
    assert m["contact_lost_steps"] == 30 and m["separations"] == 1  # in the approach phase
    # the first 0.5 s of the constrained phase (0.2 N off) counts: sqrt(0.5 * 0.04 / 5)
    assert m["force_rms_error_N"] == pytest.approx(np.sqrt(0.5 * 0.04 / 5.0), rel=1e-3)
    assert m["force_max_abs_error_N"] == pytest.approx(0.2)
    assert m["image_rms_error_px"] == pytest.approx(5.0) and m["image_max_error_px"] == 5.0
    assert m["task_start_s"] == pytest.approx(0.1)


def test_no_contact_counts_every_constrained_step_as_lost() -> None:
    s = _run()
    s["in_contact"][:] = False
    s["normal_force"][:] = 0.0
    m = constrained_metrics(s)
    assert m["first_contact_s"] is None and np.isnan(m["touchdown_peak_force_N"])
    assert m["contact_lost_steps"] == 5000 and m["separations"] == 0
    assert m["force_rms_error_N"] == pytest.approx(1.0)
