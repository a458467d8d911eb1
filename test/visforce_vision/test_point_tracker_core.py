"""Unit tests of the point tracker core on synthetic frames of the eye-in-hand target (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_vision.frames import (
    apply_homography,
    plate_points,
    plate_sequence,
    plate_texture,
    render_plate,
)
from visforce_vision.point_tracker import (
    ERROR,
    LOST,
    TRACKING,
    PointTracker,
    PointTrackerConfig,
    refine_marker_corners,
    to_gray,
)

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]
W, H = 640, 480
ALL = np.arange(16)
TEXTURE = plate_texture()


def frontal(tx: float, ty: float, side: float = 133.0) -> np.ndarray:
    """Plate sides -> pixels for a plate facing the camera, its top-left corner at (tx, ty)."""
    return np.array([[side, 0.0, tx], [0.0, side, ty], [0.0, 0.0, 1.0]])


def truth(G: np.ndarray) -> np.ndarray:
    """(16, 2) true image positions of the points, id order."""
    return apply_homography(G, plate_points()[1])


def errors(tr, uv: np.ndarray) -> np.ndarray:
    """Distance to the truth of every point (NaN where LOST)."""
    return np.hypot(tr.u - uv[:, 0], tr.v - uv[:, 1])


def test_ids_stable_and_error_within_0p3px_over_a_moving_sequence() -> None:
    tracker = PointTracker()
    errs, detections = [], 0
    for view in plate_sequence(60, seed=3):
        tr = tracker.track(view.frame)
        assert tr.status == TRACKING, tr.reason
        assert tr.ids.tolist() == ALL.tolist()
        assert (tr.point_status == TRACKING).all() and tr.quality == 1.0
        errs.append(errors(tr, view.uv))
        detections += tr.detected
    e = np.concatenate(errs)
    print(f"error vs truth over 60 frames: mean {e.mean():.3f} px, max {e.max():.3f} px")
    assert e.mean() <= 0.3 and e.max() <= 1.0, (e.mean(), e.max())
    assert detections == 12  # the first frame, then every redetect_period (5) frames


def test_a_point_that_leaves_the_image_is_lost_and_returns_with_its_id() -> None:
    tracker = PointTracker()
    path = list(range(60, -26, -3)) + list(range(-25, 61, 3)) + [60] * 3
    lost_seen = set()
    for k, tx in enumerate(path):
        G = frontal(float(tx), 170.0)
        uv = truth(G)
        tr = tracker.track(render_plate(G, TEXTURE, rng=np.random.default_rng(k)))
        assert tr.ids.tolist() == ALL.tolist()
        out = uv[:, 0] < tracker.config.border_px - 0.5  # off the image or in its border band
        assert (tr.point_status[out] == LOST).all(), f"frame {k}: a point outside is TRACKING"
        lost = tr.point_status == LOST
        assert np.isnan(tr.u[lost]).all() and np.isnan(tr.v[lost]).all()
        ok = ~lost
        assert (errors(tr, uv)[ok] < 0.5).all(), f"frame {k}: {errors(tr, uv)[ok].max():.2f} px"
        lost_seen |= set(tr.ids[lost].tolist())
    assert lost_seen == {0, 3, 8, 11}  # the left corners of markers 0 and 2 left, nothing else
    assert tr.status == TRACKING and (tr.point_status == TRACKING).all()
    assert errors(tr, uv).max() < 0.3, errors(tr, uv)  # id 0 is where point 0 is


def test_an_occluded_marker_loses_its_corners_and_gets_them_back() -> None:
    tracker = PointTracker()
    for k in range(12):
        G = frontal(240.0 + 1.5 * k, 160.0 + k)
        uv = truth(G)
        frame = render_plate(G, TEXTURE, rng=np.random.default_rng(k))
        occluded = 4 <= k < 8
        if occluded:  # a dark object over marker 2 (bottom-left) and 8 px around it
            x0, y0 = np.floor(uv[8:12].min(axis=0)).astype(int) - 8
            x1, y1 = np.ceil(uv[8:12].max(axis=0)).astype(int) + 8
            frame[y0:y1, x0:x1] = 60
        tr = tracker.track(frame)
        assert tr.status == TRACKING
        if occluded:
            assert (tr.point_status[8:12] == LOST).all(), f"frame {k}: {tr.point_status}"
            assert (tr.point_status[[*range(8), 12, 13, 14, 15]] == TRACKING).all()
            assert tr.quality == 0.75
        else:
            assert (tr.point_status == TRACKING).all(), f"frame {k}: {tr.point_status}"
            assert errors(tr, uv).max() < 0.3
    assert tr.from_detection[8:12].all() or not tr.detected  # came back through ArUco


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_back_check_catches_a_corrupted_frame_region(seed: int) -> None:
    """Rows of garbage across the top markers (a damaged frame): the forward-backward check
    alone (the planar-motion check off) loses exactly their corners; without it LK's own
    status lets wrong positions through."""
    rng = np.random.default_rng(seed)
    Gs = [frontal(250.0 + 2.0 * k, 150.0 + 1.5 * k) for k in range(6)]
    frames = [render_plate(G, TEXTURE, rng=rng) for G in Gs]
    bad = frames[4].copy()
    uv = truth(Gs[4])
    y0 = int(np.floor(uv[:8, 1].min())) - 6  # markers 0 and 1, and 6 px above and below
    y1 = int(np.ceil(uv[:8, 1].max())) + 6
    bad[y0:y1] = rng.integers(0, 256, (y1 - y0, W, 1), dtype=np.uint8)
    results = {}
    for fb in (0.5, 1000.0):  # the default, and the check switched off
        tracker = PointTracker(PointTrackerConfig(fb_max_px=fb, motion_max_px=0.0))
        for f in frames[:4]:
            assert tracker.track(f).n_tracking == 16
        results[fb] = tracker.track(bad)
        if fb == 0.5:
            after = tracker.track(frames[5])  # clean again: re-detected
            assert (after.point_status == TRACKING).all()
            assert after.from_detection[:8].all()
            assert errors(after, truth(Gs[5])).max() < 0.3
    tr = results[0.5]
    assert (tr.point_status[:8] == LOST).all(), (tr.point_status, tr.fb_error_px)
    assert (tr.fb_error_px[:8] > 0.5).all(), tr.fb_error_px
    assert (tr.point_status[8:] == TRACKING).all()
    assert errors(tr, uv)[8:].max() < 0.3
    off = results[1000.0]
    wrong = (off.point_status[:8] == TRACKING) & (errors(off, uv)[:8] > 1.0)
    assert wrong.any(), (off.point_status[:8], errors(off, uv)[:8])
    # and with both checks on (the default), the same
    tracker = PointTracker()
    for f in frames[:4]:
        tracker.track(f)
    tr = tracker.track(bad)
    assert (tr.point_status[:8] == LOST).all() and (tr.point_status[8:] == TRACKING).all()


def test_the_planar_motion_check_catches_a_jump_to_a_nearby_corner() -> None:
    """A dark occluder over marker 2: LK takes one of its corners to the occluder's corner
    nearby and tracks back consistently; the plate's motion does not fit that jump."""
    frames, Gs = [], []
    for k in range(5):
        G = frontal(240.0 + 1.5 * k, 160.0 + k)
        frame = render_plate(G, TEXTURE, rng=np.random.default_rng(k))
        Gs.append(G)
        frames.append(frame)
    uv = truth(Gs[4])
    x0, y0 = np.floor(uv[8:12].min(axis=0)).astype(int) - 8
    x1, y1 = np.ceil(uv[8:12].max(axis=0)).astype(int) + 8
    frames[4][y0:y1, x0:x1] = 60
    out = {}
    for motion in (1.0, 0.0):
        tracker = PointTracker(PointTrackerConfig(motion_max_px=motion))
        for f in frames:
            out[motion] = tracker.track(f)
    assert (out[1.0].point_status[8:12] == LOST).all(), out[1.0].point_status
    jumped = (out[0.0].point_status[8:12] == TRACKING) & (errors(out[0.0], uv)[8:12] > 5.0)
    assert jumped.any(), (out[0.0].point_status[8:12], errors(out[0.0], uv)[8:12])
    assert (out[0.0].fb_error_px[8:12][jumped] < 0.5).all()  # the back-check passed them


def test_drift_is_corrected_at_the_period_by_the_replace_rule() -> None:
    """A LK estimate 1 px off is replaced at the next periodic detection, one 0.3 px off is
    not (replace_px 0.5); detections run only for a LOST point leave tracked markers alone."""
    texture = plate_texture((0, 1, 2))  # marker 3 is never seen: ArUco runs on every frame
    tracker = PointTracker(PointTrackerConfig(replace_px=0.5, redetect_period=5))
    G = frontal(250.0, 170.0)
    uv = truth(G)
    rng = np.random.default_rng(7)
    first = tracker.track(render_plate(G, texture, rng=rng))
    assert first.n_tracking == 12 and (first.point_status[12:] == LOST).all()
    tracker._pos[5] += (1.0, 0.0)  # white-box: make two LK estimates drift
    tracker._pos[6] += (0.0, 0.3)
    for k in range(1, 6):
        tr = tracker.track(render_plate(G, texture, rng=rng))
        assert tr.detected  # marker 3 is missing: every frame
        err = errors(tr, uv)
        if k < 5:  # not periodic: the tracked markers keep their estimates
            assert not tr.from_detection.any()
            assert abs(err[5] - 1.0) < 0.1 and abs(err[6] - 0.3) < 0.1
    assert tr.from_detection[5] and err[5] < 0.1  # periodic (frame 5): corrected
    assert not tr.from_detection[6] and abs(err[6] - 0.3) < 0.1  # within replace_px: kept


def test_edge_refinement_recovers_the_corners_and_refuses_without_edges() -> None:
    G = np.array([[120.0, 18.0, 250.0], [-12.0, 125.0, 170.0], [2e-4, 1e-4, 1.0]])
    uv = truth(G).reshape(4, 4, 2)
    gray = to_gray(render_plate(G, TEXTURE, rng=np.random.default_rng(1)))
    start = uv + np.random.default_rng(2).uniform(-0.5, 0.5, uv.shape)
    refined, ok = refine_marker_corners(gray, start)
    assert ok.all()
    err = np.hypot(*(refined - uv).transpose(2, 0, 1))
    assert err.max() < 0.08, err
    blank = np.full_like(gray, 128)
    same, ok = refine_marker_corners(blank, start)
    assert not ok.any() and np.array_equal(same, start)


def test_no_target_is_lost_with_every_id_and_nan() -> None:
    tr = PointTracker().track(render_plate(frontal(900.0, 900.0), TEXTURE))
    assert tr.status == LOST and "none of markers" in tr.reason
    assert tr.ids.tolist() == ALL.tolist() and (tr.point_status == LOST).all()
    assert np.isnan(tr.u).all() and np.isnan(tr.v).all() and tr.quality == 0.0


def test_rgb_bgr_and_mono_give_the_same_points() -> None:
    G = frontal(200.3, 150.7)
    rgb = render_plate(G, TEXTURE)
    a = PointTracker().track(rgb, "rgb8")
    b = PointTracker().track(np.ascontiguousarray(rgb[..., ::-1]), "bgr8")
    c = PointTracker().track(np.ascontiguousarray(rgb[..., 0]), "mono8")
    for other in (b, c):
        assert np.array_equal(a.u, other.u) and np.array_equal(a.v, other.v)
    assert errors(a, truth(G)).max() < 0.1


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        (dict(encoding="yuv422"), "encoding"),
        (dict(encoding="rgb16"), "encoding"),
        (dict(height=479), "data: "),
        (dict(width=641, step=641 * 3), "data: "),
        (dict(step=100), "step"),
        (dict(data=b""), "data: empty"),
        (dict(height=0), "width/height"),
        (dict(expected_size=(320, 240)), "camera_info says 320x240"),
    ],
)
def test_bad_buffers_are_error_with_reason(kwargs: dict, needle: str) -> None:
    frame = render_plate(frontal(250.0, 170.0), TEXTURE)
    args = dict(data=frame.tobytes(), width=W, height=H, step=W * 3, encoding="rgb8")
    args.update(kwargs)
    tr = PointTracker().track_buffer(**args)
    assert tr.status == ERROR and needle in tr.reason, tr.reason
    assert len(tr.ids) == len(tr.u) == len(tr.v) == len(tr.point_status) == 0


@pytest.mark.parametrize(
    "image,encoding,needle",
    [
        (np.zeros((H, W, 3), np.float32), "rgb8", "dtype"),
        (np.zeros((H, W, 3), np.uint16), "rgb8", "dtype"),
        (np.zeros((H, W, 4), np.uint8), "rgb8", "shape"),
        (np.zeros((H, W, 3), np.uint8), "mono8", "shape"),
        (np.zeros((H, W), np.uint8), "bgr8", "shape"),
        (np.zeros((0, W, 3), np.uint8), "rgb8", "width/height"),
        ([[0, 1], [2, 3]], "mono8", "data"),
    ],
)
def test_bad_arrays_are_error_with_reason(image, encoding: str, needle: str) -> None:
    tr = PointTracker().track(image, encoding)
    assert tr.status == ERROR and needle in tr.reason, tr.reason


def test_an_error_frame_keeps_the_track_and_a_new_size_restarts_it() -> None:
    tracker = PointTracker()
    G = frontal(250.0, 170.0)
    frame = render_plate(G, TEXTURE)
    assert tracker.track(frame).n_tracking == 16
    assert tracker.track(frame.astype(np.float32)).status == ERROR
    assert tracker.track(frame, expected_size=(320, 240)).status == ERROR
    tr = tracker.track(render_plate(G, TEXTURE, rng=np.random.default_rng(5)))
    assert tr.n_tracking == 16 and not tr.detected  # tracked on from the last good frame
    small = np.ascontiguousarray(frame[:240, :320])  # another camera format
    tr = tracker.track(small)
    assert tr.status in (TRACKING, LOST) and tr.detected  # started over with a detection


def test_bad_config_names_the_field_and_reconfigure_keeps_the_old() -> None:
    for kwargs, needle in (
        (dict(win_size=16), "win_size"),
        (dict(win_size=3), "win_size"),
        (dict(marker_ids=(0, 50)), "marker_ids"),
        (dict(marker_ids=(1, 1)), "marker_ids"),
        (dict(marker_ids=()), "marker_ids"),
        (dict(dictionary="DICT_9X9_1"), "dictionary"),
        (dict(fb_max_px=float("nan")), "fb_max_px"),
        (dict(lost_redetect_period=0), "lost_redetect_period"),
        (dict(replace_px=True), "replace_px"),
    ):
        with pytest.raises(ValueError, match=needle):
            PointTrackerConfig(**kwargs).validate()
    assert PointTrackerConfig(marker_ids=[2, 0]).marker_ids == (2, 0)
    tracker = PointTracker()
    frame = render_plate(frontal(250.0, 170.0), TEXTURE)
    tracker.track(frame)
    with pytest.raises(ValueError, match="pyr_levels"):
        tracker.reconfigure(pyr_levels=-1)
    assert tracker.config.pyr_levels == 3 and tracker.tracking.all()
    tracker.reconfigure(fb_max_px=0.8)  # keeps the points
    assert tracker.tracking.all()
    tracker.reconfigure(marker_ids=(1, 2))  # new markers: starts over
    assert tracker.ids.tolist() == [4, 5, 6, 7, 8, 9, 10, 11] and not tracker.tracking.any()
    tr = tracker.track(frame)
    assert tr.ids.tolist() == [4, 5, 6, 7, 8, 9, 10, 11] and tr.n_tracking == 8
