"""ROS shell around :class:`visforce_vision.point_tracker.PointTracker` (the eye-in-hand camera).

Topics are relative, so a namespace or remaps place the node in the eye-in-hand graph (in
namespace ``/eih``: ``/eih/camera/image_raw`` -> ``/eih/features``).

Subscribes:
  camera/image_raw     sensor_msgs/Image       rgb8, bgr8 or mono8
  camera/camera_info   sensor_msgs/CameraInfo  its width x height is checked against every frame
                                               (once one has arrived; 0 x 0 is not checked)
Publishes:
  features             visforce_msgs/ImageFeatures  one per frame; header = the image's header
                       (capture stamp, frame_id); status TRACKING (at least one point tracked),
                       LOST (none) or ERROR (frame not processed, see reason; the arrays are
                       then empty); ids, u, v and point_status for every point of the target
                       in id order (a LOST point: u = v = NaN); quality = the fraction of the
                       points tracked; processing_time_s = the time spent on the frame
  ~/debug_image        sensor_msgs/Image (rgb8), only with ``debug_image: true``: the frame
                       with every tracked point and its id drawn (cyan: set by a detection on
                       this frame, green: tracked by LK)
Bad input (each rejection is logged, at most once a second per field, and counted in
``self.rejected`` by ``"<topic>.<field>"``):
  camera/image_raw     an encoding other than rgb8/bgr8/mono8 (``.encoding``), an empty size
                       or one other than camera_info's (``.width``), a step below width x
                       channels (``.step``), data not step x height bytes (``.data``): the
                       frame is published as ERROR with the reason, and the tracking state
                       is kept for the next good frame. The stamp is passed on as it is (the
                       servo judges it).
  camera/camera_info   a width or height of 0 with the other not, or either above
                       ``MAX_SIDE_PX`` (``.width``): ignored (the last size stays).
Every setting of the core is a parameter, tunable live (``visforce param set /point_tracker
fb_max_px 0.8``); changing ``marker_ids`` or ``dictionary`` restarts the tracking.
"""

from __future__ import annotations

from typing import Any

import cv2
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image

from visforce_msgs.msg import ImageFeatures
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rejects import Rejections
from visforce_runtime.rt import set_fifo_priority
from visforce_vision.marker_tracker import as_rgb
from visforce_vision.point_tracker import (
    ERROR,
    TRACKING,
    PointTrack,
    PointTracker,
    PointTrackerConfig,
)

#: the tracker's core settings (PointTrackerConfig's table), then the node's own
PARAMS = [
    *PointTrackerConfig.params(),
    P("debug_image", False, "publish ~/debug_image (the frame with the tracked points)"),
    P(
        "sched_priority",
        0,
        "SCHED_FIFO priority of the tracker's threads (0 = normal policy)",
        0,
        98,
        read_only=True,
    ),
]
CONFIG_KEYS = {p.name for p in PointTrackerConfig.params()}
MAX_SIDE_PX = 65535  # a camera_info side above this is not a camera's
#: the field an ERROR reason of the core names (its prefix) -> the Image field it counts under
REASON_FIELDS = {
    "encoding": "encoding",
    "width/height": "width",
    "size": "width",
    "step": "step",
    "data": "data",
    "dtype": "encoding",
    "shape": "width",
    "opencv": "data",
}


def _config_values(values: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in values.items() if k in CONFIG_KEYS}
    if "marker_ids" in out:
        out["marker_ids"] = tuple(int(m) for m in out["marker_ids"])
    return out


class PointTrackerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("point_tracker", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        try:
            config = PointTrackerConfig(**_config_values(self.p))
            self.tracker = PointTracker(config)
        except ValueError as exc:  # e.g. a marker id beyond the dictionary: refuse to start
            raise ValueError(f"parameter {exc}") from None
        qos = QoSProfile(depth=10)
        self.pub = self.create_publisher(ImageFeatures, "features", qos)
        self.pub_debug = self.create_publisher(Image, "~/debug_image", qos)
        self.create_subscription(Image, "camera/image_raw", self._on_image, qos)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, qos)
        self.expected_size: tuple[int, int] | None = None
        self.frames = 0
        self.rejected = Rejections()  # rejected inputs by "<topic>.<field>"
        problem = set_fifo_priority(int(self.p["sched_priority"]))
        if problem:
            self.get_logger().warn(f"sched_priority: {problem}")
        self.get_logger().info(
            f"point tracker ready: markers {list(self.p['marker_ids'])} ({self.p['dictionary']})"
        )

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        cfg = _config_values(changed)
        if cfg:
            try:
                self.tracker.reconfigure(**cfg)
            except ValueError as exc:
                return str(exc)
        return None

    def _reject(self, key: str, why: str) -> None:
        """Count a rejected input under ``key`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), key, why)

    def _on_info(self, msg: CameraInfo) -> None:
        size = (int(msg.width), int(msg.height))
        if (size[0] > 0) != (size[1] > 0) or max(size) > MAX_SIDE_PX:
            self._reject(
                "camera/camera_info.width",
                f"{size[0]}x{size[1]} is not a camera's image size; ignored",
            )
            return
        self.expected_size = size if size[0] > 0 and size[1] > 0 else None

    def _on_image(self, img: Image) -> None:
        try:
            tr = self.tracker.track_buffer(
                img.data, img.width, img.height, img.step, img.encoding, self.expected_size
            )
        except Exception as exc:  # never expected (the core returns ERROR); never a crash
            self.tracker.reset()
            tr = PointTrack(ERROR, reason=f"data: {type(exc).__name__}: {exc}")
        self.frames += 1
        out = ImageFeatures()
        out.header.stamp.sec = img.header.stamp.sec
        out.header.stamp.nanosec = img.header.stamp.nanosec
        out.header.frame_id = img.header.frame_id
        out.status, out.reason = tr.status, tr.reason
        out.quality, out.processing_time_s = float(tr.quality), float(tr.processing_time_s)
        if tr.status != ERROR:
            out.ids = tr.ids.tolist()
            out.u = tr.u.tolist()
            out.v = tr.v.tolist()
            out.point_status = tr.point_status.tolist()
        else:
            field = REASON_FIELDS.get(tr.reason.split(":", 1)[0].strip(), "data")
            self._reject(f"camera/image_raw.{field}", f"frame published as ERROR: {tr.reason}")
        self.pub.publish(out)
        if self.p["debug_image"] and tr.status != ERROR:
            self.pub_debug.publish(self._debug(img, tr))

    def _debug(self, img: Image, tr: PointTrack) -> Image:
        rgb = as_rgb(img.data, img.width, img.height, img.step, img.encoding)
        for i, u, v, st, det in zip(
            tr.ids, tr.u, tr.v, tr.point_status, tr.from_detection, strict=True
        ):
            if st != TRACKING:
                continue
            colour = (0, 255, 255) if det else (0, 255, 0)
            c = (int(round(u * 16)), int(round(v * 16)))
            cv2.circle(rgb, c, 4 * 16, colour, 1, cv2.LINE_AA, shift=4)
            cv2.putText(
                rgb,
                str(int(i)),
                (int(u) + 5, int(v) - 5),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                colour,
                1,
            )
        text = (
            f"{tr.status_name} {tr.n_tracking}/{len(tr.ids)} "
            f"{'ArUco ' if tr.detected else ''}{tr.processing_time_s * 1e3:.2f} ms"
        )
        cv2.putText(rgb, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        out = Image()
        out.header.stamp.sec = img.header.stamp.sec
        out.header.stamp.nanosec = img.header.stamp.nanosec
        out.header.frame_id = img.header.frame_id
        out.height, out.width, out.encoding, out.step = (
            rgb.shape[0],
            rgb.shape[1],
            "rgb8",
            rgb.shape[1] * 3,
        )
        out.data = rgb.tobytes()
        return out


def main(args: list[str] | None = None) -> int:
    return run_node(PointTrackerNode, args)
