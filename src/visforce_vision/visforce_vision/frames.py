"""Frame sources for tuning and benchmarking the tracker offline: bags and synthetic frames."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def bag_frames(bag: str | Path, topic: str = "/camera/image_raw") -> Iterator[tuple[int, dict]]:
    """Yield (stamp_ns, image fields) for every sensor_msgs/Image on ``topic`` in a rosbag2
    directory or .mcap file. The fields are those of the message: data, width, height, step,
    encoding, as :meth:`MarkerTracker.track` takes them."""
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            raise ValueError(f"topic {topic} is not in {bag}; it has: {', '.join(topics)}")
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            yield stamp, dict(
                data=np.asarray(msg.data, np.uint8),
                width=msg.width,
                height=msg.height,
                step=msg.step,
                encoding=msg.encoding,
            )


def synthetic_frames(
    n: int, width: int = 640, height: int = 480, radius: float = 5.0, seed: int = 0
) -> Iterator[tuple[np.ndarray, tuple[float, float]]]:
    """Yield (rgb frame, true centre) for a red anti-aliased disc moving on a Lissajous path
    over a textured grey background with sensor noise (a stand-in for the sim's camera)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    base = (55 + 10 * np.sin(xx / 37.0) * np.cos(yy / 23.0)).astype(np.float32)
    bg = np.repeat(base[..., None], 3, axis=2)
    ss = 4
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    for i in range(n):
        t = i / 30.0
        u = width / 2 + 0.35 * width * np.sin(0.7 * t)
        v = height / 2 + 0.35 * height * np.sin(1.1 * t + 0.4)
        img = bg + rng.normal(0.0, 1.5, bg.shape).astype(np.float32)
        x0, y0 = int(u - radius - 2), int(v - radius - 2)
        sz = int(2 * radius + 5)
        ys, xs = np.mgrid[y0 : y0 + sz, x0 : x0 + sz]
        sx = xs[..., None, None] + offs[None, None, None, :]
        sy = ys[..., None, None] + offs[None, None, :, None]
        a = (((sx - u) ** 2 + (sy - v) ** 2) <= radius**2).mean(axis=(2, 3))[..., None]
        patch = img[y0 : y0 + sz, x0 : x0 + sz]
        img[y0 : y0 + sz, x0 : x0 + sz] = a * np.array([255, 25, 20], np.float32) + (1 - a) * patch
        yield np.clip(img, 0, 255).astype(np.uint8), (float(u), float(v))


# --------------------------------------------------------------------------------------------
# The eye-in-hand target, synthesised: a white square plate with four ArUco markers
# (DICT_4X4_50, ids 0..3) in a 2x2 layout, row by row (0 top-left, 1 top-right, 2 bottom-left,
# 3 bottom-right as printed), each centred in its quarter of the plate with a white margin.
# Lengths are fractions of the plate's side; the defaults are the eye-in-hand sim's target
# (0.2 m plate, 0.07 m markers).
PLATE_MARKER = 0.35  # side of one marker, its black border included (6 x 6 cells)
PLATE_WHITE, PLATE_BLACK = 225, 25  # grey levels of the printed plate as the camera sees it
PLATE_TEXTURE_PX = 600  # texture side: a marker cell is 35 texels


def plate_marker_origin(marker_id: int) -> tuple[float, float]:
    """(x, y) of a marker's top-left corner on the plate, in plate sides (x right, y down)."""
    row, col = divmod(marker_id, 2)
    margin = (0.5 - PLATE_MARKER) / 2.0
    return col * 0.5 + margin, row * 0.5 + margin


def plate_points(markers: tuple[int, ...] = (0, 1, 2, 3)) -> tuple[np.ndarray, np.ndarray]:
    """(ids (N,), xy (N, 2)) of the markers' corners on the plate in plate sides, ids
    ``4 * marker_id + corner`` with corners in cv2.aruco's order: top-left, top-right,
    bottom-right, bottom-left of the marker as printed."""
    ids, xy = [], []
    for m in markers:
        x0, y0 = plate_marker_origin(m)
        s = PLATE_MARKER
        for c, (dx, dy) in enumerate(((0, 0), (s, 0), (s, s), (0, s))):
            ids.append(4 * m + c)
            xy.append((x0 + dx, y0 + dy))
    return np.asarray(ids, np.uint32), np.asarray(xy, np.float64)


def plate_texture(
    markers: tuple[int, ...] = (0, 1, 2, 3), size: int = PLATE_TEXTURE_PX
) -> np.ndarray:
    """The plate as a size x size mono8 texture; only ``markers`` are printed (the other
    places stay white). Marker edges fall on texel boundaries when ``size`` makes the marker
    and its margins whole texels (the default 600: 210 and 45 texels), which the truth
    (:func:`plate_points`) assumes."""
    import cv2

    tex = np.full((size, size), PLATE_WHITE, np.uint8)
    side = int(round(PLATE_MARKER * size))
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    for m in markers:
        x0, y0 = (int(round(f * size)) for f in plate_marker_origin(m))
        img = cv2.aruco.generateImageMarker(dictionary, m, side, borderBits=1)
        tex[y0 : y0 + side, x0 : x0 + side] = np.where(img > 127, PLATE_WHITE, PLATE_BLACK)
    return tex


def unit_from_texture(size: int = PLATE_TEXTURE_PX) -> np.ndarray:
    """3x3 map from texture pixel coordinates (OpenCV: texel centres at integers) to plate
    sides: the texel (0, 0) covers [0, 1/size]^2."""
    return np.array([[1 / size, 0, 0.5 / size], [0, 1 / size, 0.5 / size], [0, 0, 1.0]])


def plate_homography(
    R: np.ndarray, t: np.ndarray, side_m: float, f_px: float, c_px: tuple[float, float]
) -> np.ndarray:
    """3x3 map from plate sides (x right, y down, (0, 0) the top-left corner) to image pixels
    for a pinhole camera (focal f_px, principal point c_px) that sees the plate's centre at
    ``t`` [m] in its frame, the plate's axes rotated by ``R`` (identity: facing the camera)."""
    K = np.array([[f_px, 0, c_px[0]], [0, f_px, c_px[1]], [0, 0, 1.0]])
    M = np.column_stack([R[:, 0], R[:, 1], np.asarray(t, np.float64)])
    S = np.array([[side_m, 0, -side_m / 2], [0, side_m, -side_m / 2], [0, 0, 1.0]])
    return K @ M @ S


def apply_homography(G: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Map (N, 2) points through the 3x3 homography G."""
    p = np.column_stack([xy, np.ones(len(xy))]) @ G.T
    return p[:, :2] / p[:, 2:3]


def _background(width: int, height: int) -> np.ndarray:
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    return 110 + 25 * np.sin(xx / 41.0 + 0.3) * np.cos(yy / 29.0) + 10 * np.sin((xx + yy) / 11.0)


def render_plate(
    G: np.ndarray,
    texture: np.ndarray,
    width: int = 640,
    height: int = 480,
    noise: float = 1.5,
    rng: np.random.Generator | None = None,
    background: np.ndarray | None = None,  # HxW grey levels; default a smooth grey pattern
    ss: int = 0,
) -> np.ndarray:
    """An rgb8 frame of the plate seen through G (plate sides -> image pixels) over a textured
    grey background, with Gaussian sensor noise of ``noise`` grey levels (the same in the
    three channels). Anti-aliased: the plate's bounding box is warped at ``ss`` times the
    resolution (bilinear) and averaged down over ss x ss blocks, so every pixel holds the mean
    over its area. ``ss`` = 0 picks the smallest factor at which a texel covers at least one
    fine pixel along both plate axes: bilinear magnification then turns each printed edge
    into a ramp whose mid-point is the edge, so the averaged edge lies where it should to
    about 0.01 px (point samples of a minified texture would put it on the fine grid, up to
    1/(2 ss) px off)."""
    import cv2

    bg = _background(width, height) if background is None else background
    img = bg.astype(np.float32)  # a copy: the caller's background stays as it was
    size = texture.shape[0]
    corners = apply_homography(G, np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64))
    x0 = int(np.clip(np.floor(corners[:, 0].min()) - 1, 0, width))
    x1 = int(np.clip(np.ceil(corners[:, 0].max()) + 2, 0, width))
    y0 = int(np.clip(np.floor(corners[:, 1].min()) - 1, 0, height))
    y1 = int(np.clip(np.ceil(corners[:, 1].max()) + 2, 0, height))
    if x1 > x0 and y1 > y0:
        if ss <= 0:
            sides = np.hypot(*(corners - np.roll(corners, 1, axis=0)).T)
            ss = int(np.clip(np.ceil(size / max(sides.min(), 1.0)), 2, 16))
        # hi-res pixel X (centre) covers low-res x = (X + 0.5) / ss - 0.5, in the box from x0
        hi_from_img = np.array(
            [[ss, 0, ss * (0.5 - x0) - 0.5], [0, ss, ss * (0.5 - y0) - 0.5], [0, 0, 1.0]]
        )
        M = hi_from_img @ G @ unit_from_texture(size)
        ga = np.dstack([texture, np.full_like(texture, 255)])  # grey, alpha
        hi = cv2.warpPerspective(
            ga,
            M,
            ((x1 - x0) * ss, (y1 - y0) * ss),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 0),
        ).astype(np.float32)
        lo = cv2.resize(hi, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        grey, alpha = lo[..., 0], lo[..., 1] / 255.0  # grey premultiplied by alpha
        patch = img[y0:y1, x0:x1]
        img[y0:y1, x0:x1] = grey + (1.0 - alpha) * patch
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        img += noise * rng.standard_normal(img.shape, dtype=np.float32)
    grey = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


@dataclass(frozen=True)
class PlateView:
    """One synthetic frame of the plate and the truth for it."""

    frame: np.ndarray  # HxWx3 rgb8
    ids: np.ndarray  # (N,) point ids, 4 * marker_id + corner
    uv: np.ndarray  # (N, 2) [px] true image position of every point (also out of view)
    G: np.ndarray  # 3x3 plate sides -> image pixels
    tilt_deg: float  # angle between the plate's normal and the optical axis


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(axis, np.float64) * angle)[0]


def plate_sequence(
    n: int,
    markers: tuple[int, ...] = (0, 1, 2, 3),
    speed_px_s: float = 100.0,
    tilt_deg: float = 30.0,
    rate_hz: float = 30.0,
    distance_m: float = 0.6,
    side_m: float = 0.2,
    f_px: float = 400.0,
    width: int = 640,
    height: int = 480,
    noise: float = 1.5,
    seed: int = 0,
) -> Iterator[PlateView]:
    """Yield ``n`` frames of the plate (only ``markers`` printed) seen by a moving camera: the
    plate's centre wanders on a Lissajous path over the middle of the image while its tilt
    against the optical axis sweeps 0..``tilt_deg`` about a turning axis. The path is paced so
    that over the ``n`` frames the fastest point moves ``speed_px_s`` at its fastest (at
    ``rate_hz`` frames/s).
    Defaults: the eye-in-hand sim's camera (f = 400 px) and target (a 0.2 m plate, 0.07 m
    markers) at its goal distance, 0.6 m: the plate about 133 px wide, a marker 47 px."""
    c_px = ((width - 1) / 2.0, (height - 1) / 2.0)
    ids, xy = plate_points(markers)
    tilt = np.radians(tilt_deg)

    def pose(s: float) -> tuple[np.ndarray, np.ndarray, float]:
        ax = 0.15 * np.sin(s)  # [m] at 0.6 m: about 100 px either way
        ay = 0.10 * np.sin(1.37 * s + 0.5)
        th = tilt * abs(np.sin(0.61 * s + 0.3))
        phi = 0.83 * s
        R = _rot(np.array([np.cos(phi), np.sin(phi), 0.0]), th)
        return R, np.array([ax, ay, distance_m]), float(np.degrees(th))

    all_xy = plate_points()[1]

    def uv_at(s: float) -> np.ndarray:
        R, t, _ = pose(s)
        return apply_homography(plate_homography(R, t, side_m, f_px, c_px), all_xy)

    # pace: the phase step per frame ds such that, over these n frames, the fastest of the
    # 16 points (printed or not: the motion is the same whichever markers are printed) moves
    # speed_px_s / rate_hz in its fastest frame (a few fixed-point steps: the fastest frame
    # moves with ds)
    ds = 0.01
    for _ in range(6):
        track = np.stack([uv_at(k * ds) for k in range(max(n, 2))])
        fastest = float(np.hypot(*np.diff(track, axis=0).transpose(2, 0, 1)).max())
        ds *= (speed_px_s / rate_hz) / max(fastest, 1e-12)
    texture = plate_texture(markers)
    bg = _background(width, height)
    rng = np.random.default_rng(seed)
    for k in range(n):
        R, t, th = pose(k * ds)
        G = plate_homography(R, t, side_m, f_px, c_px)
        frame = render_plate(G, texture, width, height, noise, rng, bg)
        yield PlateView(frame, ids, apply_homography(G, xy), G, th)
