"""Unit tests of visforce_bringup.servo_metrics (no ROS): every metric of the module doc on
small hand-made series whose answer is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visforce_bringup.servo_metrics import (
    LIMIT_MARGIN_RAD,
    TARGETS,
    image_rms,
    limit_visits,
    rising_edges,
    sipvs_metrics,
)

W, H = 640, 480
D_STAR = 0.6
PX_GOAL = np.array([[100.0, 100.0], [500.0, 120.0], [480.0, 400.0], [120.0, 380.0]])
T0 = 10.0  # [s] runs do not start at 0: every time is relative to t[0]
DT = 0.5


def _series(n: int = 8, **over) -> dict:
    """A run of n samples that sits at the goal all along (every metric at its best), with
    ``over`` replacing entries."""
    s = {
        "t": T0 + DT * np.arange(n),
        "e_p": np.zeros((n, 6)),
        "px": np.repeat(PX_GOAL[None], n, axis=0),
        "px_goal": PX_GOAL,
        "d_star": D_STAR,
        "q": np.zeros((n, 2)),
        "q_min": np.array([-1.0, -2.0]),
        "q_max": np.array([1.0, 2.0]),
        "width": W,
        "height": H,
        "frame_ok": np.ones((n, 4), bool),
        "active": np.ones(n, bool),
        "frame_period_s": 1.0 / 30.0,
    }
    s.update(over)
    return s


def _leave(s: dict, i: int, what: str) -> None:
    """Sample i of ``s`` outside the targets in ``what`` only (just beyond the target)."""
    if what == "image":
        s["px"][i] = PX_GOAL + [0.6, 0.0]  # RMS 0.6 px > 0.5
    elif what == "position":
        s["e_p"][i, 0] = 1.5e-3  # 1.5 mm > 1 mm
    else:
        s["e_p"][i, 5] = math.radians(0.15)  # 0.15 deg > 0.1 deg


# --------------------------------------------------------------------------- convergence
@pytest.mark.unit
@pytest.mark.parametrize("what", ["image", "position", "rotation"])
def test_time_to_converge_is_the_last_entry_into_the_targets(what: str) -> None:
    """Outside at 0-1, inside at 2-3, outside again at 4, inside from 5 on: converged at
    t[5] - t[0], not at the first entry t[2]; each of the three criteria alone can keep the
    run out."""
    s = _series(8)
    for i in (0, 1, 4):
        _leave(s, i, what)
    m = sipvs_metrics(s)
    assert m["converged"] is True
    assert m["time_to_converge_s"] == pytest.approx(5 * DT, abs=1e-12)


@pytest.mark.unit
@pytest.mark.parametrize("what", ["image", "position", "rotation"])
def test_a_run_ending_outside_the_targets_has_not_converged(what: str) -> None:
    s = _series(6)
    _leave(s, 5, what)
    m = sipvs_metrics(s)
    assert m["converged"] is False and m["time_to_converge_s"] is None


@pytest.mark.unit
def test_a_run_inside_from_the_start_converges_at_zero() -> None:
    m = sipvs_metrics(_series(5))
    assert m["converged"] is True and m["time_to_converge_s"] == 0.0


@pytest.mark.unit
def test_exactly_at_the_targets_is_inside() -> None:
    s = _series(3)
    s["e_p"][:, 0] = TARGETS["position_mm"] * 1e-3
    s["px"][:] = PX_GOAL + [0.25, 0.0]  # well inside in image and rotation
    m = sipvs_metrics(s)
    assert m["converged"] is True
    assert m["final_position_error_mm"] == pytest.approx(1.0, rel=1e-12)


@pytest.mark.unit
def test_final_errors_in_their_units() -> None:
    s = _series(4)
    s["e_p"][-1] = [0.003, -0.004, 0.0, 0.0, math.radians(0.3), math.radians(0.4)]
    s["px"][-1] = PX_GOAL + np.array([[3.0, 4.0], [0, 0], [0, 0], [0, 0]])
    s["px"][1] = PX_GOAL + 10.0  # the peak, mid-run
    m = sipvs_metrics(s)
    assert m["final_position_error_mm"] == pytest.approx(5.0, rel=1e-12)
    assert m["final_rotation_error_deg"] == pytest.approx(0.5, rel=1e-9)
    assert m["final_image_rms_px"] == pytest.approx(math.sqrt(25.0 / 4), rel=1e-12)
    assert m["peak_image_rms_px"] == pytest.approx(math.sqrt(200.0), rel=1e-12)
    assert m["run_time_s"] == pytest.approx(3 * DT, abs=1e-12)
    assert m["converged"] is False


# ---------------------------------------------------------------------------- retreat
def _dist_run(dist) -> dict:
    """A run whose camera is ``dist`` [m] from the target plane (d* - e_p[:, 2])."""
    dist = np.asarray(dist, float)
    e_p = np.zeros((dist.size, 6))
    e_p[:, 2] = D_STAR - dist
    return _series(dist.size, e_p=e_p)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("dist", "retreat"),
    [
        ([0.8, 0.85, 0.9, 0.7, 0.6], 0.1),  # starts farther than d*: beyond the start
        ([0.5, 0.55, 0.7, 0.65, 0.6], 0.1),  # starts closer than d*: beyond the goal
        ([0.9, 0.8, 0.7, 0.6, 0.6], 0.0),  # straight in: no retreat
        ([0.4, 0.45, 0.5, 0.55, 0.6], 0.0),  # backing out to the goal is no retreat
        ([0.4, 0.45, 0.5, 0.5, 0.5], 0.0),  # never as far as the goal: none (not < 0)
    ],
)
def test_max_retreat_is_beyond_the_farther_of_start_and_goal(dist, retreat: float) -> None:
    m = sipvs_metrics(_dist_run(dist))
    assert m["max_retreat_m"] == pytest.approx(retreat, abs=1e-12)
    assert m["max_retreat_m"] >= 0.0


# ----------------------------------------------------------------------------- border
@pytest.mark.unit
@pytest.mark.parametrize(
    ("point", "border"),
    [
        ((-0.5, 200.0), 0.0),  # on the left edge
        ((W - 0.5, 200.0), 0.0),  # on the right edge
        ((300.0, -0.5), 0.0),  # on the top edge
        ((300.0, H - 0.5), 0.0),  # on the bottom edge
        ((2.0, 200.0), 2.5),
        ((W - 3.0, 200.0), 2.5),
        ((300.0, 1.0), 1.5),
        ((300.0, H - 2.0), 1.5),
        ((-3.0, 200.0), -2.5),  # out of the image: negative
        ((300.0, H + 1.5), -2.0),
    ],
)
def test_min_border_distance_from_the_pixel_edges(point, border: float) -> None:
    """The edges at -0.5 and W - 0.5 (H - 0.5); one sample mid-run carries the extreme."""
    s = _series(4)
    s["px"][2, 1] = point
    assert sipvs_metrics(s)["min_border_distance_px"] == pytest.approx(border, abs=1e-12)


@pytest.mark.unit
@pytest.mark.filterwarnings("ignore:All-NaN slice:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:Mean of empty slice:RuntimeWarning")
def test_min_border_distance_ignores_unprojectable_points() -> None:
    s = _series(3)
    s["px"][1, 0] = np.nan  # behind the camera: no projection
    s["px"][2, 3] = (50.0, 60.0)
    assert sipvs_metrics(s)["min_border_distance_px"] == pytest.approx(50.5, abs=1e-12)
    s["px"][:] = np.nan
    assert math.isnan(sipvs_metrics(s)["min_border_distance_px"])


# ------------------------------------------------------------------------ tracker losses
@pytest.mark.unit
def test_points_lost_counts_tracking_to_lost_transitions_only() -> None:
    ok = np.array(
        [
            # point 0: lost twice; 1: lost from the start, found (0); 2: lost at the end (1)
            [1, 0, 1, 1],
            [0, 0, 1, 1],
            [0, 1, 1, 1],
            [1, 1, 1, 1],
            [0, 1, 1, 1],
            [0, 1, 0, 1],
        ],
        bool,
    )
    assert sipvs_metrics(_series(6, frame_ok=ok))["points_lost"] == 3
    assert sipvs_metrics(_series(1, frame_ok=ok[:1]))["points_lost"] == 0


# ------------------------------------------------------------------------- joint limits
def _gap_run(gaps0, gaps1=None) -> dict:
    """Joint 0 at ``gaps0`` [rad] from its upper end, joint 1 at ``gaps1`` from its lower."""
    g0 = np.asarray(gaps0, float)
    g1 = np.full(g0.size, 1.0) if gaps1 is None else np.asarray(gaps1, float)
    q = np.column_stack([1.0 - g0, -2.0 + g1])
    return _series(g0.size, q=q)


MG = LIMIT_MARGIN_RAD


@pytest.mark.unit
def test_a_joint_hovering_at_the_margin_counts_once() -> None:
    """In at 0.95 margin, then between 1 and 2 margins (still the same visit), back in."""
    gaps = [0.5, 0.95 * MG, 1.05 * MG, 0.9 * MG, 1.9 * MG, 0.99 * MG, 1.5 * MG, 0.5]
    m = sipvs_metrics(_gap_run(gaps))
    assert m["joint_limit_hits"] == 1
    assert m["first_joint_limit_s"] == pytest.approx(1 * DT, abs=1e-12)
    v = limit_visits(_gap_run(gaps)["q"], [-1, -2], [1, 2])
    np.testing.assert_array_equal(v[:, 0], [0, 1, 1, 1, 1, 1, 1, 0])
    assert not v[:, 1].any()


@pytest.mark.unit
def test_leaving_beyond_twice_the_margin_and_returning_counts_twice() -> None:
    gaps = [0.5, 0.9 * MG, 2.1 * MG, 0.9 * MG, 0.5]
    assert sipvs_metrics(_gap_run(gaps))["joint_limit_hits"] == 2
    near = [0.5, 0.9 * MG, 1.9 * MG, 0.9 * MG, 0.5]  # not far enough: one visit
    assert sipvs_metrics(_gap_run(near))["joint_limit_hits"] == 1
    outside = [0.5, 1.1 * MG, 1.9 * MG, 1.1 * MG, 0.5]  # never within the margin
    m = sipvs_metrics(_gap_run(outside))
    assert m["joint_limit_hits"] == 0 and m["first_joint_limit_s"] is None


@pytest.mark.unit
def test_limit_hits_sum_over_joints_and_both_range_ends() -> None:
    """Joint 0 at its upper end (from the first sample: one visit), joint 1 twice at its
    lower end; the first hit is at t[0] = T0, reported as 0 s."""
    g0 = [0.0, 0.5 * MG, 3 * MG, 3 * MG, 3 * MG, 3 * MG]
    g1 = [1.0, 0.5 * MG, 2.5 * MG, 0.2 * MG, 0.3, 0.3]
    m = sipvs_metrics(_gap_run(g0, g1))
    assert m["joint_limit_hits"] == 3
    assert m["first_joint_limit_s"] == 0.0


@pytest.mark.unit
def test_limit_visits_starting_between_one_and_two_margins_is_no_visit() -> None:
    v = limit_visits(np.array([[1.0 - 1.5 * MG], [1.0 - 0.5 * MG]]), [-1.0], [1.0])
    np.testing.assert_array_equal(v[:, 0], [False, True])


# -------------------------------------------------------------------------- servo held
@pytest.mark.unit
def test_servo_inactive_time_is_inactive_frames_times_the_period() -> None:
    active = np.array([1, 0, 0, 1, 1, 0, 1, 1], bool)
    m = sipvs_metrics(_series(8, active=active, frame_period_s=0.04))
    assert m["servo_inactive_s"] == pytest.approx(3 * 0.04, rel=1e-12)
    assert sipvs_metrics(_series(3, active=np.ones(5, bool)))["servo_inactive_s"] == 0.0


# ------------------------------------------------------------------------------ helpers
@pytest.mark.unit
def test_image_rms_is_the_root_mean_square_over_the_tracked_points() -> None:
    px = np.array([[[3.0, 4.0], [0.0, 0.0], [1.0, 0.0], [np.nan, np.nan]]]) + PX_GOAL[None]
    rms = image_rms(px, PX_GOAL)
    assert rms.shape == (1,)
    assert rms[0] == pytest.approx(math.sqrt((25.0 + 0.0 + 1.0) / 3.0), rel=1e-12)


@pytest.mark.unit
def test_rising_edges_counts_false_to_true_and_a_true_start() -> None:
    assert rising_edges(np.array([0, 1, 1, 0, 1, 0], bool)) == 2
    assert rising_edges(np.array([1, 1, 0, 1], bool)) == 2
    assert rising_edges(np.array([[1, 0], [0, 1], [1, 1]], bool)) == 3  # summed over columns
    assert rising_edges(np.zeros((0, 3), bool)) == 0


@pytest.mark.unit
def test_an_empty_run_raises() -> None:
    with pytest.raises(ValueError, match="empty"):
        sipvs_metrics(_series(0))
