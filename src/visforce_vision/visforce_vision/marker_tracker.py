"""Tool-tip marker tracker for the fixed camera (Dean-Leon et al. section X-A): ROS-free core.

One call per frame: :meth:`MarkerTracker.track` takes the raw buffer of a
``sensor_msgs/Image`` (data, width, height, step, encoding) and returns a :class:`Detection`
with status TRACKING, LOST or ERROR, the sub-pixel centroid (u, v) and a quality figure.

Method (OpenCV throughout):
1. Validate the buffer: encoding rgb8/bgr8/mono8, ``step >= width*channels``,
   ``len(data) == step*height``, non-empty. Anything else is ERROR with the reason.
2. Search a square region of interest of ``roi_size`` px around the last position; the whole
   frame when there is no last position (start, or after LOST), so the marker is re-acquired.
3. Segment: colour frames by HSV threshold (red wraps around hue 0, so the hue band may be
   given with ``h_lo > h_hi``), mono frames by an intensity threshold; keep the largest
   connected component of at least ``min_area`` px.
4. Sub-pixel centroid: moments of a soft weight over the component's neighbourhood. The weight
   is the chroma R - max(G, B) (colour) or the intensity (mono) above a floor, which is linear
   in the marker's coverage of an edge pixel, so anti-aliased or partially covered edge pixels
   count by the fraction of the marker they hold.
5. Quality = area / reference area, in [0, 1]: the reference is ``expected_area_px`` or, when
   that is 0, the largest area seen recently. Partial occlusion lowers it; a component smaller
   than ``min_area`` (full occlusion) is LOST.
Coordinates follow OpenCV: pixel centres at integers, u right, v down.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from visforce_runtime.spec import P, specified

TRACKING, LOST, ERROR = 0, 1, 2
STATUS_NAMES = {TRACKING: "TRACKING", LOST: "LOST", ERROR: "ERROR"}
CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}


#: Thresholds and search settings (all are ROS parameters of the tracker node)
TRACKER_SPEC = (
    P("h_lo", 170, "hue band start (OpenCV hue); h_lo > h_hi wraps through 0 (red)", 0, 179),
    P("h_hi", 10, "hue band end (OpenCV hue)", 0, 179),
    P("s_min", 120, "minimum saturation", 0, 255),
    P("v_min", 120, "minimum value", 0, 255),
    P("mono_min", 200, "intensity threshold for mono8 frames", 0, 255),
    P("weight_floor", 20, "chroma / intensity below this carries no sub-pixel weight", 0, 254),
    P("min_area", 6, "smaller components are noise (or an occluded marker)", 1, 100000, unit="px"),
    P("roi_size", 64, "side of the search window around the last position", 8, 4096, unit="px"),
    P(
        "expected_area_px",
        0.0,
        "reference marker area for quality (0: learn from the data)",
        0.0,
        1e6,
        unit="px^2",
    ),
)


@specified(TRACKER_SPEC)
class TrackerConfig:
    """Thresholds and search settings (all are ROS parameters of the tracker node): the
    fields, defaults and ranges are :data:`TRACKER_SPEC`."""

    def validate(self) -> None:
        """Raise ValueError naming the first out-of-range field."""
        for p in self.SPEC:  # the table's types
            p.coerce(getattr(self, p.name))
        self.check_ranges()


@dataclass
class Detection:
    status: int
    u: float = float("nan")
    v: float = float("nan")
    quality: float = 0.0
    area: float = 0.0
    reason: str = ""
    processing_time_s: float = 0.0
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)  # x, y, w, h searched

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[self.status]


@dataclass
class MarkerTracker:
    config: TrackerConfig = field(default_factory=TrackerConfig)
    last_uv: tuple[float, float] | None = None
    reference_area: float = 0.0

    def __post_init__(self) -> None:
        self.config.validate()

    def reconfigure(self, **changes: object) -> None:
        """Replace settings (validated first; the old ones stay on error)."""
        new = replace(self.config, **changes)
        new.validate()
        self.config = new

    def reset(self) -> None:
        self.last_uv, self.reference_area = None, 0.0

    # ------------------------------------------------------------------------------------
    def track(
        self,
        data: bytes | bytearray | memoryview | np.ndarray,
        width: int,
        height: int,
        step: int,
        encoding: str,
    ) -> Detection:
        """Process one frame. Never raises for bad input: returns ERROR with a reason."""
        t0 = time.perf_counter()
        try:
            img = as_image(data, width, height, step, encoding)
        except ValueError as exc:
            return Detection(ERROR, reason=str(exc), processing_time_s=time.perf_counter() - t0)
        det = self._track_image(img, encoding)
        det.processing_time_s = time.perf_counter() - t0
        return det

    def track_array(self, img: np.ndarray, encoding: str = "rgb8") -> Detection:
        """Process an HxWxC (or HxW) uint8 array."""
        img = np.ascontiguousarray(img)
        h, w = img.shape[:2]
        return self.track(img.reshape(-1), w, h, img.strides[0], encoding)

    def _track_image(self, img: np.ndarray, encoding: str) -> Detection:
        H, W = img.shape[:2]
        if self.last_uv is not None:
            half = self.config.roi_size // 2
            x0 = int(np.clip(round(self.last_uv[0]) - half, 0, W - 1))
            y0 = int(np.clip(round(self.last_uv[1]) - half, 0, H - 1))
            x1, y1 = min(W, x0 + self.config.roi_size), min(H, y0 + self.config.roi_size)
            det = self._detect(img, encoding, x0, y0, x1, y1)
            if det.status == TRACKING:
                return det
        det = self._detect(img, encoding, 0, 0, W, H)  # (re-)acquire over the full frame
        if det.status != TRACKING:
            self.last_uv = None
        return det

    def _detect(self, img: np.ndarray, enc: str, x0: int, y0: int, x1: int, y1: int) -> Detection:
        c = self.config
        roi = img[y0:y1, x0:x1]
        if enc == "mono8":
            mask = cv2.inRange(roi, c.mono_min, 255)
        else:
            hsv = cv2.cvtColor(roi, cv2.COLOR_RGB2HSV if enc == "rgb8" else cv2.COLOR_BGR2HSV)
            if c.h_lo <= c.h_hi:
                mask = cv2.inRange(hsv, (c.h_lo, c.s_min, c.v_min), (c.h_hi, 255, 255))
            else:  # the band wraps through hue 0 (red)
                mask = cv2.inRange(hsv, (c.h_lo, c.s_min, c.v_min), (179, 255, 255))
                mask |= cv2.inRange(hsv, (0, c.s_min, c.v_min), (c.h_hi, 255, 255))
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        box = (x0, y0, x1 - x0, y1 - y0)
        if n <= 1:
            return Detection(LOST, reason="no marker pixels in the search region", roi=box)
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        area = float(stats[best, cv2.CC_STAT_AREA])
        if area < c.min_area:
            return Detection(
                LOST,
                area=area,
                roi=box,
                reason=f"largest marker blob {area:.0f} px < min_area {c.min_area} px",
            )
        # soft weights over the component's box grown by 2 px (edge pixels below threshold)
        bx, by, bw, bh = stats[best, :4]
        gx0, gy0 = max(0, bx - 2), max(0, by - 2)
        gx1, gy1 = min(roi.shape[1], bx + bw + 2), min(roi.shape[0], by + bh + 2)
        patch = roi[gy0:gy1, gx0:gx1]
        if enc == "mono8":
            weight = patch.astype(np.float32)
        else:
            p = patch.astype(np.int16)
            r, g, b = (
                (p[..., 0], p[..., 1], p[..., 2])
                if enc == "rgb8"
                else (p[..., 2], p[..., 1], p[..., 0])
            )
            weight = (r - np.maximum(g, b)).astype(np.float32)
        weight -= c.weight_floor
        np.maximum(weight, 0.0, out=weight)
        # only the chosen component and its 1-px rim may carry weight (not a neighbour blob)
        keep = cv2.dilate(
            (labels[gy0:gy1, gx0:gx1] == best).astype(np.uint8), np.ones((3, 3), np.uint8)
        )
        weight *= keep
        m = cv2.moments(weight, binaryImage=False)
        if m["m00"] <= 0.0:
            return Detection(LOST, area=area, roi=box, reason="marker blob has no weight")
        u = x0 + gx0 + m["m10"] / m["m00"]
        v = y0 + gy0 + m["m01"] / m["m00"]
        ref = c.expected_area_px
        if ref <= 0.0:
            self.reference_area = max(area, 0.995 * self.reference_area)
            ref = self.reference_area
        quality = float(min(1.0, area / ref)) if ref > 0 else 1.0
        self.last_uv = (u, v)
        return Detection(TRACKING, u=float(u), v=float(v), quality=quality, area=area, roi=box)


def as_image(
    data: bytes | bytearray | memoryview | np.ndarray,
    width: int,
    height: int,
    step: int,
    encoding: str,
) -> np.ndarray:
    """View a raw image buffer as an HxW(xC) uint8 array without copying.

    Raises ValueError naming the offending field: encoding, width/height, step or data.
    """
    if encoding not in CHANNELS:
        raise ValueError(
            f"encoding: '{encoding}' is not supported (use {', '.join(sorted(CHANNELS))})"
        )
    ch = CHANNELS[encoding]
    if width <= 0 or height <= 0:
        raise ValueError(f"width/height: {width}x{height} is empty")
    if step < width * ch:
        raise ValueError(f"step: {step} < width*channels = {width * ch}")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if buf.ndim != 1:
        if not buf.flags.c_contiguous and buf.strides[0] != step:
            raise ValueError("data: array layout does not match step")
        buf = np.ascontiguousarray(buf).reshape(-1) if buf.ndim > 1 else buf
    if buf.size == 0:
        raise ValueError("data: empty buffer")
    if buf.size != step * height:
        raise ValueError(f"data: {buf.size} bytes, expected step*height = {step * height}")
    rows = buf.reshape(height, step)[:, : width * ch]
    return rows.reshape(height, width, ch) if ch > 1 else rows


def as_rgb(
    data: bytes | bytearray | memoryview | np.ndarray,
    width: int,
    height: int,
    step: int,
    encoding: str,
) -> np.ndarray:
    """A writable HxWx3 RGB copy of a raw image buffer (for drawing a debug image).

    Raises ValueError as :func:`as_image` does.
    """
    frame = as_image(data, width, height, step, encoding)
    if encoding == "mono8":
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
    if encoding == "bgr8":
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    return np.array(frame)
