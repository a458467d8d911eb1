"""Point-feature tracker for the eye-in-hand camera (Gans et al., SIPVS, section 6): ROS-free core.

The target is a white plate with ArUco markers (``DICT_4X4_50``, ids 0..3 in a 2x2 layout).
Its points are the markers' corners, id ``4 * marker_id + corner`` with the corners in
cv2.aruco's order (top-left, top-right, bottom-right, bottom-left of the marker as printed):
16 points, ids 0..15. One call per frame, :meth:`PointTracker.track` (an array) or
:meth:`PointTracker.track_buffer` (the raw fields of a ``sensor_msgs/Image``), returns a
:class:`PointTrack`: every configured point in id order with its own status TRACKING or LOST
(LOST: u = v = NaN, the id kept), the overall status (TRACKING if at least one point is
tracked, LOST if none, ERROR with a reason for a frame that cannot be processed), quality
(the fraction of the points tracked) and the processing time.

Method (OpenCV throughout), per frame:

1. Validate and convert to grey (rgb8, bgr8 or mono8, uint8, optionally the size that
   camera_info announced). A bad frame is ERROR with the reason and leaves the tracker's state
   as it was: the next good frame is tracked from the last good one.
2. Track (Lucas-Kanade). Every TRACKING point is followed from the previous frame with pyramidal
   LK (``cv2.calcOpticalFlowPyrLK``, ``win_size``, ``pyr_levels``), then tracked back from
   where it landed into the previous frame (forward-backward check). A point is LOST when LK's
   status fails, when the back-tracked position is more than ``fb_max_px`` from where it
   started (the patch it landed on is not the patch it left: occlusion, a corrupted region, a
   wrong match), or when it lies outside the image or within ``border_px`` of its edge.
   Then the planar-motion check (``motion_max_px``, an addition to the brief's rules): the
   target is a plane, so its points move from frame to frame by one homography. Fitted with
   RANSAC to the motion of the points that passed (a homography from 6 points on, an affine
   map from 4 or 5), a point whose LK motion is more than ``motion_max_px`` off it is LOST.
   This catches what the back-check cannot: a point that jumped onto a similar corner nearby
   (the corner of a dark occluder over a marker, of a corrupted patch) tracks back
   consistently from there (measured: 0.05 and 0.38 px back-tracking error for 11 and 8 px
   jumps), but its motion is not the plate's.
3. Detect (ArUco) on the first frame, every ``redetect_period`` frames, and every
   ``lost_redetect_period`` frames while a point is LOST (``cv2.aruco.ArucoDetector``,
   sub-pixel corner refinement on). A configured marker found sets its four corners:

   * a LOST corner becomes TRACKING at the detected position (same id: re-acquisition);
   * on the periodic detections, a TRACKING corner is replaced by the detected one when the two
     differ by more than ``replace_px`` (drift correction). The rule and its threshold: LK only
     ever adds error (each frame's translation-only fit of a patch that also rotates, shears and
     scales moves the estimate a little, and nothing pulls it back: without the periodic detections
     0.31 px mean and 1.18 px max error over 20 s of the benchmark's motion, against 0.05 and 0.20
     px with them), while a detection is an independent, drift-free measurement of the same corner,
     with a frame-to-frame noise of 0.023 px (``refine_edges``, 1.5 grey levels of sensor noise,
     the synthetic target at its goal distance). Below ``replace_px`` (0.05 px, about twice that
     noise) the two cannot be told apart, and keeping LK's estimate keeps the track smooth (no step
     at every detection); above it LK has drifted and the detection wins, however far apart they
     are (a decoded marker is not a guess). A detection run only because a point is LOST merges
     only the markers that have a LOST corner: it is there to re-acquire, and the markers fully
     tracked keep their LK estimates until the next periodic detection, so the track does not
     change character while a marker is out of view.

4. Refine the detected corners (``refine_edges``, on by default). cornerSubPix, which ArUco's
   sub-pixel refinement runs, puts a corner 0.2-0.45 px inside the marker on average (measured
   on the synthetic target: its gradient model is biased at a blurred corner tip, more so on
   small markers). Straight edges have no such bias, so each side of the marker's black border is
   located instead: at 24 places along the side (away from the corners) the grey profile across
   the edge is sampled (bilinear), the edge is where the profile's gradient has its centroid,
   ``sum(s * dI) / sum(dI)``, which for a symmetric blur and pixels that average over their
   area is exactly the edge; a line is fitted through the 24 points (total least squares, one
   pass of outlier rejection), the profiles re-centred on it and the fit repeated; the corners
   are the intersections of adjacent lines. On the synthetic target (tilts up to 30 deg,
   markers 70, 47 and 28 px wide) this brings the detected corners from 0.18, 0.24 and 0.45 px
   mean error (cornerSubPix) to 0.02 px. A side too short, too dim or a corner that would
   move more than ``edge_max_shift_px`` keeps ArUco's corners for that marker.

Coordinates follow OpenCV: pixel centres at integers, (0, 0) the centre of the top-left pixel,
u right, v down. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from visforce_runtime.spec import P, specified
from visforce_vision.marker_tracker import CHANNELS, ERROR, LOST, STATUS_NAMES, TRACKING, as_image

__all__ = [
    "ARUCO_DICTIONARIES",
    "ERROR",
    "LOST",
    "STATUS_NAMES",
    "TRACKING",
    "PointTrack",
    "PointTracker",
    "PointTrackerConfig",
    "point_ids",
    "refine_marker_corners",
    "to_gray",
]

# the square ArUco dictionaries OpenCV predefines: name -> (cv2 constant, markers, bits a side)
ARUCO_DICTIONARIES = {
    f"DICT_{b}X{b}_{n}": (getattr(cv2.aruco, f"DICT_{b}X{b}_{n}"), n, b)
    for b in (4, 5, 6, 7)
    for n in (50, 100, 250, 1000)
}
EDGE_SAMPLES = 24  # places along each side of a marker where its edge is located
EDGE_PROFILE = 33  # samples across the edge at each place
EDGE_ITERATIONS = 2  # line fits per side (the second on profiles re-centred on the first)
EDGE_MIN_CONTRAST = 20.0  # [grey levels] a profile with less (dark to bright) is not used


#: Every setting of the point tracker (all are ROS parameters of the point_tracker node).
#: Defaults are for the eye-in-hand target seen by the 640x480, 30 Hz camera: image motion
#: of up to about 100 px/s (3.3 px a frame), perspective changes up to 30 deg.
POINT_TRACKER_SPEC = (
    P(
        "marker_ids",
        (0, 1, 2, 3),
        "ArUco ids of the target's markers (each below the dictionary's size); their points "
        "are 4*id + corner",
        0,
        999,
    ),
    P(
        "dictionary",
        "DICT_4X4_50",
        "ArUco dictionary of the markers",
        choices=tuple(ARUCO_DICTIONARIES),
    ),
    # 15 px: about two cells of a marker at the goal distance (47 px markers), so mostly the
    # corner and its two edges; 21 px takes in the bits inside, which deform differently
    # (bench: 0.055 px mean, 0.30 max; 15 px: 0.049, 0.20)
    P("win_size", 15, "side of the Lucas-Kanade window, odd", 5, 101, unit="px"),
    P("pyr_levels", 3, "LK pyramid levels above full resolution", 0, 8),
    P("lk_iterations", 30, "LK iterations per pyramid level at most", 1, 1000),
    P(
        "lk_epsilon",
        0.01,
        "LK stops when an iteration moves a point less",
        1e-6,
        10.0,
        unit="px",
    ),
    P("lk_min_eig", 1e-4, "LK's minimum-eigenvalue threshold (OpenCV's default)", 0.0, 1.0),
    # on the synthetic target: at most 0.03 px for a good track, 2-15 px on a noise patch
    P(
        "fb_max_px",
        0.5,
        "forward-backward check: a point tracked back farther than this from its start is " "LOST",
        1e-3,
        1000.0,
        unit="px",
    ),
    P(
        "motion_max_px",
        1.0,
        "planar-motion check: a point whose frame-to-frame motion is farther from the "
        "homography of the others' is LOST (0: off)",
        0.0,
        1000.0,
        unit="px",
    ),
    P(
        "border_px",
        3,
        "a point nearer the image's edge is LOST (ArUco's own margin)",
        0,
        100,
        unit="px",
    ),
    # on the eye-in-hand sim's renders, 68 px/s and 15 deg of turn over 2 s: 0.06 px mean
    # error with 5, 0.13 with 10, 0.02 with 1 at 5 ms a frame
    P(
        "redetect_period",
        5,
        "run ArUco every N frames while every point is tracked, correcting drift (0: never)",
        0,
        100000,
        unit="frames",
    ),
    P(
        "lost_redetect_period",
        1,
        "run ArUco every N frames while a point is LOST, to re-acquire it",
        1,
        100000,
        unit="frames",
    ),
    P(
        "replace_px",
        0.05,
        "a detected corner replaces the LK estimate when they differ by more",
        0.0,
        1000.0,
        unit="px",
    ),
    P("refine_edges", True, "refine detected corners from the markers' straight edges"),
    P(
        "edge_max_shift_px",
        2.0,
        "an edge refinement that would move a corner farther is refused",
        0.01,
        100.0,
        unit="px",
    ),
)


@specified(POINT_TRACKER_SPEC)
class PointTrackerConfig:
    """Every setting of the point tracker (all are ROS parameters of the point_tracker node):
    the fields, defaults, ranges and units are :data:`POINT_TRACKER_SPEC`."""

    def __post_init__(self) -> None:
        if isinstance(self.marker_ids, list | np.ndarray):  # e.g. from a ROS integer array
            object.__setattr__(self, "marker_ids", tuple(self.marker_ids))

    def validate(self) -> None:
        """Raise ValueError naming the first out-of-range field."""
        if self.dictionary not in ARUCO_DICTIONARIES:
            raise ValueError(
                f"dictionary: '{self.dictionary}' is not one of {', '.join(ARUCO_DICTIONARIES)}"
            )
        size = ARUCO_DICTIONARIES[self.dictionary][1]
        if not isinstance(self.marker_ids, tuple):
            raise ValueError(f"marker_ids: {self.marker_ids!r} is not a list of marker ids")
        ids = self.marker_ids
        if not ids:
            raise ValueError("marker_ids: at least one marker is needed")
        if not isinstance(self.refine_edges, bool):
            raise ValueError(f"refine_edges: {self.refine_edges!r} is not a bool")
        for m in ids:
            if isinstance(m, bool) or not isinstance(m, int | np.integer) or not 0 <= m < size:
                raise ValueError(f"marker_ids: {m!r} is not a marker of {self.dictionary}")
        if len(set(ids)) != len(ids):
            raise ValueError(f"marker_ids: {list(ids)} lists a marker twice")
        for p in self.SPEC:  # the table's types (marker_ids: checked above)
            if p.name != "marker_ids":
                p.coerce(getattr(self, p.name))
        self.check_ranges()
        if self.win_size % 2 == 0:
            raise ValueError(f"win_size: {self.win_size} must be odd")


def point_ids(marker_ids: tuple[int, ...]) -> np.ndarray:
    """The point ids of these markers, ascending: ``4 * marker_id + corner``."""
    return np.array(sorted(4 * int(m) + c for m in marker_ids for c in range(4)), np.uint32)


@dataclass
class PointTrack:
    """The tracker's answer for one frame. Arrays are in id order, one entry per configured
    point (empty when ``status`` is ERROR)."""

    status: int
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    u: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [px] NaN where LOST
    v: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [px] NaN where LOST
    point_status: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    quality: float = 0.0  # fraction of the configured points that are TRACKING
    reason: str = ""  # why, when status is not TRACKING
    processing_time_s: float = 0.0
    detected: bool = False  # ArUco ran on this frame
    markers_seen: tuple[int, ...] = ()  # configured markers ArUco found on this frame
    from_detection: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # position
    # set by the detection on this frame (re-acquired or drift-corrected), per point
    fb_error_px: np.ndarray = field(default_factory=lambda: np.zeros(0))  # forward-backward
    # distance of each point LK tracked on this frame, NaN for the others

    @property
    def status_name(self) -> str:
        return STATUS_NAMES[self.status]

    @property
    def n_tracking(self) -> int:
        return int(np.count_nonzero(self.point_status == TRACKING))

    @property
    def uv(self) -> np.ndarray:
        """(N, 2) [px] positions, NaN where LOST."""
        return np.column_stack([self.u, self.v])


def to_gray(image: np.ndarray, encoding: str = "rgb8") -> np.ndarray:
    """A new contiguous HxW uint8 grey image from an rgb8, bgr8 or mono8 array (HxWx3, HxWx3
    or HxW / HxWx1); never a view of ``image`` (the tracker keeps it as the previous frame, and
    the caller may reuse its buffer). Raises ValueError naming the offending field: encoding,
    dtype, shape, width/height."""
    if encoding not in CHANNELS:
        raise ValueError(
            f"encoding: '{encoding}' is not supported (use {', '.join(sorted(CHANNELS))})"
        )
    if not isinstance(image, np.ndarray):
        raise ValueError(f"data: {type(image).__name__} is not an image array")
    if image.dtype != np.uint8:
        raise ValueError(f"dtype: {image.dtype} pixels, {encoding} needs uint8")
    ch = CHANNELS[encoding]
    if ch == 1 and image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if (ch == 1 and image.ndim != 2) or (ch == 3 and (image.ndim != 3 or image.shape[2] != 3)):
        want = "HxW" if ch == 1 else "HxWx3"
        raise ValueError(f"shape: {image.shape} is not {want} as {encoding} needs")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"width/height: {image.shape[1]}x{image.shape[0]} is empty")
    if ch == 1:
        return np.array(image, dtype=np.uint8, order="C", copy=True)
    code = cv2.COLOR_RGB2GRAY if encoding == "rgb8" else cv2.COLOR_BGR2GRAY
    return cv2.cvtColor(image, code)


def refine_marker_corners(
    gray: np.ndarray, quads: np.ndarray, cells: int = 6, max_shift_px: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """Refine markers' corners from their straight outer edges (see the module docstring).

    ``quads`` (M, 4, 2) [px]: corners of dark square markers on a bright ground, in the order
    cv2.aruco gives them; ``cells``: cells along a side, black border included (6 for 4x4
    markers with a one-cell border). Returns (refined (M, 4, 2), ok (M,)); where ok is False
    the input corners are returned unchanged.
    """
    Q = np.asarray(quads, np.float64).reshape(-1, 4, 2)
    M = len(Q)
    if M == 0:
        return Q.copy(), np.zeros(0, bool)
    a = Q.reshape(-1, 2)  # side i of marker k runs from corner i to corner i+1: S = 4M sides
    b = np.roll(Q, -1, axis=1).reshape(-1, 2)
    L = np.hypot(*(b - a).T)
    ok_side = L > 1e-6
    d = (b - a) / np.where(ok_side, L, 1.0)[:, None]
    n = np.column_stack([-d[:, 1], d[:, 0]])
    centre = np.repeat(Q.mean(axis=1), 4, axis=0)
    n *= np.where(np.einsum("ij,ij->i", n, a - centre) < 0, -1.0, 1.0)[:, None]  # outward
    half = np.clip(0.45 * L / cells, 1.5, 4.0)  # [px] profile reaches into the border cell only
    margin = 2.0 * half + 2.0  # keep the profiles off the neighbouring sides
    ok_side &= L - 2.0 * margin >= 4.0
    t = margin[:, None] + (L - 2.0 * margin)[:, None] * np.linspace(0.0, 1.0, EDGE_SAMPLES)
    base = a[:, None, :] + t[..., None] * d[:, None, :]  # (S, K, 2) points on each side
    s = half[:, None] * np.linspace(-1.0, 1.0, EDGE_PROFILE)  # (S, P) offsets across the edge
    s_mid = 0.5 * (s[:, 1:] + s[:, :-1])
    h, w = gray.shape[:2]
    for _ in range(EDGE_ITERATIONS):
        P = base[:, :, None, :] + s[:, None, :, None] * n[:, None, None, :]  # (S, K, P, 2)
        mx = P[..., 0].reshape(-1, EDGE_PROFILE).astype(np.float32)
        my = P[..., 1].reshape(-1, EDGE_PROFILE).astype(np.float32)
        prof = cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        prof = prof.reshape(len(a), EDGE_SAMPLES, EDGE_PROFILE).astype(np.float64)
        dI = np.diff(prof, axis=2)
        contrast = dI.sum(axis=2)  # bright (outside) minus dark (inside)
        ends = P[:, :, [0, -1], :]  # a profile is a segment: its ends bound it
        inside = (
            (ends[..., 0] >= 0)
            & (ends[..., 0] <= w - 1)
            & (ends[..., 1] >= 0)
            & (ends[..., 1] <= h - 1)
        ).all(axis=2)
        good = (contrast > EDGE_MIN_CONTRAST) & inside
        off = np.einsum("skp,sp->sk", dI, s_mid) / np.where(good, contrast, 1.0)
        good &= np.abs(off) <= half[:, None]
        pts = base + off[..., None] * n[:, None, :]
        mu, direction, good = _fit_lines(pts, good)
        ok_side &= good.sum(axis=1) >= 6
        # re-centre: move every base point along n onto the fitted line
        nrm = np.column_stack([-direction[:, 1], direction[:, 0]])
        dist = np.einsum("skj,sj->sk", base - mu[:, None, :], nrm)
        denom = np.einsum("sj,sj->s", n, nrm)
        ok_side &= np.abs(denom) > 0.5
        base = base - (dist / np.where(ok_side, denom, 1.0)[:, None])[..., None] * n[:, None, :]
    # corner i of a marker = intersection of its sides i-1 and i
    mu = mu.reshape(M, 4, 2)
    direction = direction.reshape(M, 4, 2)
    p1, d1 = np.roll(mu, 1, axis=1), np.roll(direction, 1, axis=1)
    cross = d1[..., 0] * direction[..., 1] - d1[..., 1] * direction[..., 0]
    ok_corner = np.abs(cross) > 0.3  # sides meet at 17..163 deg
    r = mu - p1
    along = (r[..., 0] * direction[..., 1] - r[..., 1] * direction[..., 0]) / np.where(
        ok_corner, cross, 1.0
    )
    refined = p1 + along[..., None] * d1
    ok = ok_side.reshape(M, 4).all(axis=1) & ok_corner.all(axis=1)
    ok &= np.isfinite(refined).all(axis=(1, 2))
    ok &= (np.hypot(*(refined - Q).transpose(2, 0, 1)) <= max_shift_px).all(axis=1)
    return np.where(ok[:, None, None], refined, Q), ok


def _fit_lines(pts: np.ndarray, good: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total-least-squares lines through the good points of each row of ``pts`` (S, K, 2),
    then again without the points farther than 3 robust sigmas (at least 0.1 px) from it.
    Returns (a point on each line (S, 2), unit direction (S, 2), points kept (S, K))."""
    for _ in range(2):
        wgt = good.astype(np.float64)
        cnt = np.maximum(wgt.sum(axis=1), 1.0)
        mu = np.einsum("sk,skj->sj", wgt, pts) / cnt[:, None]
        r = (pts - mu[:, None, :]) * wgt[..., None]
        cov = np.einsum("ski,skj->sij", r, r)
        _, vec = np.linalg.eigh(cov)
        direction = vec[:, :, 1]  # the largest eigenvalue's eigenvector
        nrm = np.column_stack([-direction[:, 1], direction[:, 0]])
        res = np.abs(np.einsum("skj,sj->sk", pts - mu[:, None, :], nrm))
        cnt = good.sum(axis=1)
        ranked = np.sort(np.where(good, res, np.inf), axis=1)
        med = np.where(cnt > 0, ranked[np.arange(len(res)), np.maximum(cnt - 1, 0) // 2], 0.0)
        good = good & (res <= np.maximum(3.0 * 1.4826 * med, 0.1)[:, None])
    return mu, direction, good


class PointTracker:
    """Tracks the target's marker corners frame to frame (see the module docstring)."""

    def __init__(self, config: PointTrackerConfig | None = None) -> None:
        self.config = config if config is not None else PointTrackerConfig()
        self.config.validate()
        self._setup()

    def _setup(self) -> None:
        c = self.config
        const, _, bits = ARUCO_DICTIONARIES[c.dictionary]
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.minDistanceToBorder = int(c.border_px)
        self._detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(const), params)
        self._cells = bits + 2 * params.markerBorderBits
        self.ids = point_ids(tuple(c.marker_ids))
        self._index = {int(i): k for k, i in enumerate(self.ids)}
        self._lk = dict(
            winSize=(c.win_size, c.win_size),
            maxLevel=c.pyr_levels,
            criteria=(
                cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                c.lk_iterations,
                c.lk_epsilon,
            ),
            minEigThreshold=c.lk_min_eig,
        )
        self.reset()

    def reset(self) -> None:
        """Forget every point and the last frame: the next frame is a first frame."""
        self._pos = np.full((len(self.ids), 2), np.nan)
        self._prev: np.ndarray | None = None
        self._since_detection = 0  # frames since the last detection
        self._since_correction = 0  # frames since the last detection that corrected drift
        self._fresh = True  # no frame since the reset

    def reconfigure(self, **changes: object) -> None:
        """Replace settings (validated first; the old ones stay on error). Changing the markers
        or the dictionary restarts tracking; any other change keeps the points."""
        new = replace(self.config, **changes)
        new.validate()
        keep = (new.marker_ids, new.dictionary) == (self.config.marker_ids, self.config.dictionary)
        state = self._pos, self._prev, self._since_detection, self._since_correction, self._fresh
        self.config = new
        self._setup()
        if keep:
            (
                self._pos,
                self._prev,
                self._since_detection,
                self._since_correction,
                self._fresh,
            ) = state

    @property
    def tracking(self) -> np.ndarray:
        """(N,) bool: which points are TRACKING now."""
        return np.isfinite(self._pos[:, 0])

    # ------------------------------------------------------------------------------------
    def track(
        self,
        image: np.ndarray,
        encoding: str = "rgb8",
        expected_size: tuple[int, int] | None = None,
    ) -> PointTrack:
        """Process one HxWx3 (rgb8, bgr8) or HxW (mono8) uint8 frame. ``expected_size``
        (width, height), e.g. from camera_info: a frame of another size is ERROR. Never raises
        for bad input: returns ERROR with a reason (the state is kept for the next frame)."""
        t0 = time.perf_counter()
        try:
            gray = to_gray(image, encoding)
        except ValueError as exc:
            return PointTrack(ERROR, reason=str(exc), processing_time_s=time.perf_counter() - t0)
        return self._track_checked(gray, expected_size, t0)

    def track_buffer(
        self,
        data: bytes | bytearray | memoryview | np.ndarray,
        width: int,
        height: int,
        step: int,
        encoding: str,
        expected_size: tuple[int, int] | None = None,
    ) -> PointTrack:
        """Process the raw fields of a sensor_msgs/Image (data, width, height, step, encoding),
        as :meth:`track` does an array. Never raises for bad input."""
        t0 = time.perf_counter()
        try:
            gray = to_gray(as_image(data, width, height, step, encoding), encoding)
        except ValueError as exc:
            return PointTrack(ERROR, reason=str(exc), processing_time_s=time.perf_counter() - t0)
        return self._track_checked(gray, expected_size, t0)

    def _track_checked(
        self, gray: np.ndarray, expected_size: tuple[int, int] | None, t0: float
    ) -> PointTrack:
        h, w = gray.shape
        if expected_size is not None and (w, h) != tuple(expected_size):
            ew, eh = expected_size
            return PointTrack(
                ERROR,
                reason=f"size: {w}x{h} frame, but camera_info says {ew}x{eh}",
                processing_time_s=time.perf_counter() - t0,
            )
        try:
            out = self._track_gray(gray)
        except cv2.error as exc:  # not expected for a valid frame; never let it escape
            self.reset()
            msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            out = PointTrack(ERROR, reason=f"opencv: {msg}")
        out.processing_time_s = time.perf_counter() - t0
        return out

    def _track_gray(self, gray: np.ndarray) -> PointTrack:
        c = self.config
        n = len(self.ids)
        fb = np.full(n, np.nan)
        if self._prev is not None and self._prev.shape != gray.shape:
            self.reset()  # the camera's format changed: nothing carries over
        # 2. LK from the previous frame, with the forward-backward check
        live = np.flatnonzero(self.tracking)
        if self._prev is not None and len(live):
            x0, y0, x1, y1 = self._lk_window(self._pos[live], gray.shape)
            prev, cur = self._prev[y0:y1, x0:x1], gray[y0:y1, x0:x1]
            p0 = (self._pos[live] - (x0, y0)).astype(np.float32).reshape(-1, 1, 2)
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p0, None, **self._lk)
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(cur, prev, p1, None, **self._lk)
            err = np.hypot(*(p0b.reshape(-1, 2) - p0.reshape(-1, 2)).T).astype(np.float64)
            p1 = p1.reshape(-1, 2).astype(np.float64) + (x0, y0)
            fb[live] = err
            b = c.border_px
            keep = (
                (st1.ravel() == 1)
                & (st2.ravel() == 1)
                & (err <= c.fb_max_px)
                & np.isfinite(p1).all(axis=1)
                & (p1[:, 0] >= b)
                & (p1[:, 0] <= gray.shape[1] - 1 - b)
                & (p1[:, 1] >= b)
                & (p1[:, 1] <= gray.shape[0] - 1 - b)
            )
            if c.motion_max_px > 0:
                keep &= self._planar_motion(self._pos[live], p1, keep)
            self._pos[live] = np.where(keep[:, None], p1, np.nan)
        self._prev = gray
        # 3.-4. ArUco detection and edge refinement, when due
        self._since_detection += 1
        self._since_correction += 1
        missing = not self.tracking.all()
        periodic = self._fresh or (  # the first frame after a reset, then every N frames
            c.redetect_period > 0 and self._since_correction >= c.redetect_period
        )
        due = periodic or (missing and self._since_detection >= c.lost_redetect_period)
        from_det = np.zeros(n, bool)
        seen: tuple[int, ...] = ()
        if due:
            self._since_detection, self._fresh = 0, False
            if periodic:
                self._since_correction = 0
            seen = self._detect(gray, from_det, correct_drift=periodic)
        ok = self.tracking
        count = int(ok.sum())
        status = TRACKING if count else LOST
        reason = ""
        if not count:
            names = ", ".join(str(m) for m in c.marker_ids)
            reason = f"no point tracked: none of markers {names} found"
        return PointTrack(
            status,
            ids=self.ids.copy(),
            u=self._pos[:, 0].copy(),
            v=self._pos[:, 1].copy(),
            point_status=np.where(ok, TRACKING, LOST).astype(np.uint8),
            quality=count / n,
            reason=reason,
            detected=due,
            markers_seen=seen,
            from_detection=from_det,
            fb_error_px=fb,
        )

    def _planar_motion(self, p0: np.ndarray, p1: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """(N,) bool: which points' motion p0 -> p1 agrees within ``motion_max_px`` with the
        homography (6 points or more) or affine map (4, 5) that RANSAC fits to the kept
        points' motion; all True when there are fewer than 4 or the fit fails."""
        thr = float(self.config.motion_max_px)
        ok = np.ones(len(p0), bool)
        a = p0[keep].astype(np.float32)
        b = p1[keep].astype(np.float32)
        if len(a) < 4:
            return ok
        if len(a) >= 6:
            M, _ = cv2.findHomography(a, b, cv2.RANSAC, thr)
            if M is None:
                return ok
            pred = cv2.perspectiveTransform(p0.reshape(-1, 1, 2).astype(np.float64), M)
        else:
            M, _ = cv2.estimateAffine2D(a, b, method=cv2.RANSAC, ransacReprojThreshold=thr)
            if M is None:
                return ok
            pred = p0 @ M[:, :2].T + M[:, 2]
        residual = np.hypot(*(pred.reshape(-1, 2) - p1).T)
        return ~(residual > thr)  # NaN residuals (points already dropped) stay True

    def _lk_window(self, pts: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int, int, int]:
        """The part of the frame LK needs for these points: their bounding box grown by the
        window's half at the coarsest pyramid level (so every level sees real pixels, not the
        border's reflection) plus a margin for the motion, its origin on a multiple of
        2**pyr_levels so that the crop's pyramid is the frame's. Returns x0, y0, x1, y1."""
        c = self.config
        scale = 2**c.pyr_levels
        grow = (c.win_size // 2 + 2) * scale
        h, w = shape[:2]
        x0 = int(max(0, (math.floor(pts[:, 0].min()) - grow) // scale * scale))
        y0 = int(max(0, (math.floor(pts[:, 1].min()) - grow) // scale * scale))
        x1 = int(min(w, math.ceil(pts[:, 0].max()) + grow + 1))
        y1 = int(min(h, math.ceil(pts[:, 1].max()) + grow + 1))
        return x0, y0, x1, y1

    def _detect(
        self, gray: np.ndarray, from_det: np.ndarray, correct_drift: bool
    ) -> tuple[int, ...]:
        """Run ArUco and merge the configured markers it finds into the points: every one
        when ``correct_drift``, else only those with a LOST corner (a detection run because
        a point is missing re-acquires; drift is corrected at the period). Returns the
        configured markers found."""
        corners, found, _ = self._detector.detectMarkers(gray)
        if found is None or not len(found):
            return ()
        wanted = {int(m) for m in self.config.marker_ids}
        best: dict[int, np.ndarray] = {}
        for quad, mid in zip(corners, found.ravel(), strict=True):
            mid = int(mid)
            if mid not in wanted:
                continue
            q = quad.reshape(4, 2).astype(np.float64)
            if mid in best:  # the same id twice: keep the one nearer the tracked corners
                best[mid] = self._nearer(mid, best[mid], q)
            else:
                best[mid] = q
        seen = tuple(sorted(best))
        if not correct_drift:
            tracked = self.tracking
            best = {
                m: q
                for m, q in best.items()
                if not all(tracked[self._index[4 * m + c]] for c in range(4))
            }
        if not best:
            return seen
        mids = sorted(best)
        quads = np.stack([best[m] for m in mids])
        if self.config.refine_edges:
            quads, _ = refine_marker_corners(
                gray, quads, self._cells, self.config.edge_max_shift_px
            )
        b = self.config.border_px
        h, w = gray.shape
        for m, q in zip(mids, quads, strict=True):
            for corner in range(4):
                k = self._index[4 * m + corner]
                old = self._pos[k]
                x, y = q[corner]
                if not (b <= x <= w - 1 - b and b <= y <= h - 1 - b):
                    continue  # in the border band: LOST, as for LK (ArUco's margin differs)
                if (
                    not np.isfinite(old[0])
                    or np.hypot(*(q[corner] - old)) > self.config.replace_px
                ):
                    self._pos[k] = q[corner]
                    from_det[k] = True
        return seen

    def _nearer(self, mid: int, q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
        idx = [self._index[4 * mid + c] for c in range(4)]
        cur = self._pos[idx]
        ok = np.isfinite(cur[:, 0])
        if not ok.any():  # nothing to compare with: the larger one
            return (
                q1
                if cv2.contourArea(q1.astype(np.float32)) >= cv2.contourArea(q2.astype(np.float32))
                else q2
            )
        d1 = np.hypot(*(q1[ok] - cur[ok]).T).mean()
        d2 = np.hypot(*(q2[ok] - cur[ok]).T).mean()
        return q1 if d1 <= d2 else q2
