"""Unit tests of the marker tracker core on synthetic frames (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_vision.marker_tracker import (
    ERROR,
    LOST,
    TRACKING,
    MarkerTracker,
    TrackerConfig,
)

pytestmark = pytest.mark.unit
W, H = 640, 480
BG = np.array([60, 62, 58], np.float64)
RED = np.array([255, 20, 15], np.float64)


def disc_frame(
    u: float, v: float, r: float = 5.0, ss: int = 8, occlude_right_of: float | None = None
) -> np.ndarray:
    """Anti-aliased red disc of radius r centred at (u, v) on grey (pixel centres integer)."""
    img = np.tile(BG, (H, W, 1))
    x0, x1 = int(np.floor(u - r - 2)), int(np.ceil(u + r + 2))
    y0, y1 = int(np.floor(v - r - 2)), int(np.ceil(v + r + 2))
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    ys, xs = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
    sx = xs[..., None, None] + offs[None, None, None, :]
    sy = ys[..., None, None] + offs[None, None, :, None]
    inside = (sx - u) ** 2 + (sy - v) ** 2 <= r * r
    if occlude_right_of is not None:
        inside &= sx < occlude_right_of
    a = inside.mean(axis=(2, 3))[..., None]
    img[y0 : y1 + 1, x0 : x1 + 1] = a * RED + (1 - a) * BG
    return np.round(img).astype(np.uint8)


@pytest.mark.parametrize(
    "u,v", [(320.0, 240.0), (100.37, 52.81), (512.5, 400.25), (33.71, 444.13)]
)
def test_subpixel_centroid_within_0p05px(u: float, v: float) -> None:
    det = MarkerTracker().track_array(disc_frame(u, v), "rgb8")
    assert det.status == TRACKING, det.reason
    assert abs(det.u - u) < 0.05 and abs(det.v - v) < 0.05, (det.u - u, det.v - v)


def test_sweep_of_subpixel_offsets_rgb_and_bgr() -> None:
    rng = np.random.default_rng(3)
    errs = []
    for _ in range(20):
        u, v = rng.uniform(50, 590), rng.uniform(50, 430)
        img = disc_frame(u, v, r=4.0)
        for enc, frame in (("rgb8", img), ("bgr8", img[..., ::-1])):
            det = MarkerTracker().track_array(frame, enc)
            errs.append(max(abs(det.u - u), abs(det.v - v)))
    assert max(errs) < 0.05, max(errs)


def test_mono8_bright_marker() -> None:
    img = disc_frame(200.3, 150.6)
    mono = np.ascontiguousarray(img[..., 0])  # red channel: bright disc on a dark background
    det = MarkerTracker(TrackerConfig(mono_min=150, weight_floor=70)).track_array(mono, "mono8")
    assert det.status == TRACKING, det.reason
    assert abs(det.u - 200.3) < 0.05 and abs(det.v - 150.6) < 0.05


def test_partial_occlusion_lowers_quality_full_occlusion_is_lost_then_reacquired() -> None:
    tr = MarkerTracker()
    full = tr.track_array(disc_frame(300.2, 200.4), "rgb8")
    assert full.status == TRACKING and full.quality > 0.99
    half = tr.track_array(disc_frame(300.2, 200.4, occlude_right_of=300.2), "rgb8")
    assert half.status == TRACKING and 0.3 < half.quality < 0.7, half.quality
    gone = tr.track_array(np.tile(BG, (H, W, 1)).astype(np.uint8), "rgb8")
    assert gone.status == LOST and gone.reason
    assert tr.last_uv is None  # next frame searches the whole image
    back = tr.track_array(disc_frame(50.5, 420.5), "rgb8")  # far outside the old ROI
    assert back.status == TRACKING and abs(back.u - 50.5) < 0.05 and abs(back.v - 420.5) < 0.05


def test_roi_is_used_while_tracking() -> None:
    tr = MarkerTracker(TrackerConfig(roi_size=40))
    tr.track_array(disc_frame(300.0, 200.0), "rgb8")
    det = tr.track_array(disc_frame(305.0, 203.0), "rgb8")
    assert det.status == TRACKING and det.roi[2] == 40 and det.roi[3] == 40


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
    ],
)
def test_bad_input_is_error_with_reason(kwargs: dict, needle: str) -> None:
    frame = disc_frame(320.0, 240.0)
    args = dict(data=frame.tobytes(), width=W, height=H, step=W * 3, encoding="rgb8")
    args.update(kwargs)
    det = MarkerTracker().track(**args)
    assert det.status == ERROR and needle in det.reason, det.reason


def test_step_padding_is_honoured() -> None:
    frame = disc_frame(123.4, 321.1)
    padded = np.zeros((H, W * 3 + 16), np.uint8)
    padded[:, : W * 3] = frame.reshape(H, -1)
    det = MarkerTracker().track(padded.tobytes(), W, H, W * 3 + 16, "rgb8")
    assert det.status == TRACKING and abs(det.u - 123.4) < 0.05 and abs(det.v - 321.1) < 0.05


def test_bad_config_names_field() -> None:
    with pytest.raises(ValueError, match="roi_size"):
        TrackerConfig(roi_size=2).validate()
    tr = MarkerTracker()
    with pytest.raises(ValueError, match="s_min"):
        tr.reconfigure(s_min=300)
    assert tr.config.s_min == 120
