"""ROS shell around :class:`visforce_vision.marker_tracker.MarkerTracker` (the 30 Hz process).

Subscribes:
  /camera/image_raw      sensor_msgs/Image       rgb8, bgr8 or mono8
  /camera/camera_info    sensor_msgs/CameraInfo  kept for consumers; size checked against frames
Publishes:
  /tracker/features      visforce_msgs/ImageFeatures  one per frame; header = the image's
                         header (capture stamp); status TRACKING/LOST/ERROR with reason,
                         quality and per-frame processing time
  /tracker/debug_image   sensor_msgs/Image (rgb8), only with ``debug_image: true``: the frame
                         with the search window and the centroid drawn
Every threshold is a parameter, tunable live (``visforce param set /tracker s_min 100``).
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
from visforce_vision.marker_tracker import ERROR, TRACKING, MarkerTracker, TrackerConfig, as_rgb

#: the tracker's core settings (TrackerConfig's table), then the node's own
PARAMS = [
    *TrackerConfig.params(),
    P("marker_id", 0, "id published for the marker", 0, 2**31 - 1),
    P("debug_image", False, "publish tracker/debug_image (the search window and centroid)"),
    P(
        "sched_priority",
        0,
        "SCHED_FIFO priority of the tracker's threads (0 = normal policy)",
        0,
        98,
        read_only=True,
    ),
]
CONFIG_KEYS = {p.name for p in TrackerConfig.params()}


class TrackerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("tracker", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        self.tracker = MarkerTracker(TrackerConfig(**{k: self.p[k] for k in CONFIG_KEYS}))
        qos = QoSProfile(depth=10)
        self.pub = self.create_publisher(ImageFeatures, "tracker/features", qos)
        self.pub_debug = self.create_publisher(Image, "tracker/debug_image", qos)
        self.create_subscription(Image, "camera/image_raw", self._on_image, qos)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, qos)
        self.camera_info: CameraInfo | None = None
        self.frames = 0
        self.rejected = Rejections()  # rejected inputs, by "topic.field"
        problem = set_fifo_priority(int(self.p["sched_priority"]))
        if problem:
            self.get_logger().warn(f"sched_priority: {problem}")

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        cfg = {k: v for k, v in changed.items() if k in CONFIG_KEYS}
        if cfg:
            try:
                self.tracker.reconfigure(**cfg)
            except ValueError as exc:
                return str(exc)
        return None

    def _reject(self, field: str, what: str) -> None:
        """Count a rejected input under ``field`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), field, what)

    def _on_info(self, msg: CameraInfo) -> None:
        if not (0 < msg.width <= 65535 and 0 < msg.height <= 65535):
            self._reject("camera/camera_info.width", f"size {msg.width}x{msg.height} ignored")
            return
        self.camera_info = msg

    def _on_image(self, img: Image) -> None:
        info = self.camera_info
        if info is not None and (img.width, img.height) != (info.width, info.height):
            # a frame of another size than the calibration: its pixels are not the camera's
            self._reject(
                "camera/image_raw.width",
                f"{img.width}x{img.height} frame, camera_info says {info.width}x{info.height}",
            )
            self.frames += 1
            out = ImageFeatures(header=img.header, status=ERROR)
            out.reason = (
                f"size: {img.width}x{img.height} frame, camera_info {info.width}x{info.height}"
            )
            self.pub.publish(out)
            return
        det = self.tracker.track(img.data, img.width, img.height, img.step, img.encoding)
        self.frames += 1
        out = ImageFeatures()
        out.header = img.header
        out.status, out.reason = det.status, det.reason
        out.quality, out.processing_time_s = det.quality, det.processing_time_s
        if det.status == TRACKING:
            out.ids, out.u, out.v = [int(self.p["marker_id"])], [det.u], [det.v]
        elif det.status == ERROR:  # the core's reason starts with the field it names
            field = det.reason.split(":", 1)[0].strip().replace("width/height", "width")
            self._reject(f"camera/image_raw.{field}", f"frame rejected: {det.reason}")
        self.pub.publish(out)
        if self.p["debug_image"] and det.status != ERROR:
            self.pub_debug.publish(self._debug(img, det))

    def _debug(self, img: Image, det: Any) -> Image:
        rgb = as_rgb(img.data, img.width, img.height, img.step, img.encoding)
        x, y, w, h = det.roi
        cv2.rectangle(rgb, (x, y), (x + w - 1, y + h - 1), (0, 255, 255), 1)
        if det.status == TRACKING:
            c = (int(round(det.u * 16)), int(round(det.v * 16)))
            cv2.drawMarker(rgb, (c[0] >> 4, c[1] >> 4), (0, 255, 0), cv2.MARKER_CROSS, 15, 1)
        text = f"{det.status_name} q={det.quality:.2f} {det.processing_time_s * 1e3:.2f} ms"
        cv2.putText(rgb, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        out = Image()
        out.header = img.header
        out.height, out.width, out.encoding, out.step = (
            rgb.shape[0],
            rgb.shape[1],
            "rgb8",
            rgb.shape[1] * 3,
        )
        out.data = rgb.tobytes()
        return out


def main(args: list[str] | None = None) -> int:
    return run_node(TrackerNode, args)
