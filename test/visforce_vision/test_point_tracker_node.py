"""Node tests of the point tracker: synthetic frames of the eye-in-hand target and camera_info in,
visforce_msgs/ImageFeatures out, under a namespace (relative topics), with real rclpy messages;
in-process and as the installed console script."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image

from visforce_msgs.msg import ImageFeatures
from visforce_runtime.testing import Collector, wait_for
from visforce_vision.frames import plate_sequence, plate_texture, render_plate

POINT_TRACKER = "install/visforce_vision/lib/visforce_vision/point_tracker"
QOS = QoSProfile(depth=100)
FRAME_NS = 33_333_333  # 30 Hz


def _image(frame: np.ndarray, stamp_ns: int, encoding: str = "rgb8") -> Image:
    msg = Image()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = "eih_camera_optical"
    msg.height, msg.width = frame.shape[:2]
    msg.encoding = encoding
    msg.step = frame.shape[1] * (1 if frame.ndim == 2 else frame.shape[2])
    msg.data = np.ascontiguousarray(frame).tobytes()
    return msg


def _info(width: int = 640, height: int = 480) -> CameraInfo:
    msg = CameraInfo()
    msg.width, msg.height = width, height
    msg.header.frame_id = "eih_camera_optical"
    return msg


def _ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Rig:
    """Publishes frames into /eih/camera/* and waits for each frame's /eih/features."""

    def __init__(self, ros, name: str) -> None:
        self.probe = ros.node(name)
        self.pub_img = self.probe.create_publisher(Image, "/eih/camera/image_raw", QOS)
        self.pub_info = self.probe.create_publisher(CameraInfo, "/eih/camera/camera_info", QOS)
        self.feats = Collector(self.probe, ImageFeatures, "/eih/features", QOS)

    def connected(self, timeout: float = 20.0) -> bool:
        return wait_for(
            lambda: self.pub_img.get_subscription_count() > 0
            and self.pub_info.get_subscription_count() > 0
            and self.feats.sub.get_publisher_count() > 0,
            timeout,
        )

    def send(self, msg: Image, timeout: float = 10.0) -> ImageFeatures:
        before = len(self.feats)
        self.pub_img.publish(msg)
        got = self.feats.wait(before + 1, timeout)
        assert len(got) == before + 1, f"no features for the frame stamped {_ns(msg)}"
        return got[-1]


@pytest.mark.node
@pytest.mark.timeout(120)
def test_features_per_frame_with_per_point_status_and_errors(ros) -> None:
    from visforce_vision.point_tracker_node import PointTrackerNode

    node = ros.add(
        PointTrackerNode(
            context=ros.context,
            namespace="/eih",
            parameter_overrides=[Parameter("debug_image", value=True)],
        )
    )
    rig = Rig(ros, "point_tracker_probe")
    debug = Collector(rig.probe, Image, "/eih/point_tracker/debug_image", QOS)
    assert rig.connected(), "point_tracker's topics never matched under /eih"
    rig.pub_info.publish(_info())
    assert wait_for(lambda: node.expected_size == (640, 480), 10.0), "camera_info not received"

    # a moving target: every frame answered with its capture stamp, all 16 points on the truth
    stamp = 5 * 1_000_000_000 + 7
    errs = []
    for k, view in enumerate(plate_sequence(8, seed=2)):
        s = stamp + k * FRAME_NS
        f = rig.send(_image(view.frame, s))
        assert _ns(f) == s and f.header.frame_id == "eih_camera_optical"
        assert f.status == ImageFeatures.TRACKING and f.reason == "", f.reason
        assert list(f.ids) == list(range(16))
        assert list(f.point_status) == [ImageFeatures.TRACKING] * 16
        assert f.quality == 1.0 and 0.0 < f.processing_time_s < 1.0
        errs += [math.hypot(u - t[0], v - t[1]) for u, v, t in zip(f.u, f.v, view.uv, strict=True)]
    assert np.mean(errs) <= 0.3 and np.max(errs) <= 1.0, (np.mean(errs), np.max(errs))
    last = view
    assert wait_for(lambda: len(debug) >= 8, 10.0)
    d = debug.messages[-1]
    assert (d.width, d.height, d.encoding, _ns(d)) == (640, 480, "rgb8", s)

    # bad frames: ERROR with the reason, empty arrays, the capture stamp kept
    s += FRAME_NS
    small = np.ascontiguousarray(last.frame[:240, :320])
    f = rig.send(_image(small, s))
    assert f.status == ImageFeatures.ERROR and "camera_info says 640x480" in f.reason, f.reason
    assert _ns(f) == s and len(f.ids) == len(f.u) == len(f.point_status) == 0
    bad = _image(last.frame, s + 1)
    bad.data = bad.data[:-640]  # a truncated buffer
    f = rig.send(bad)
    assert f.status == ImageFeatures.ERROR and f.reason.startswith("data: "), f.reason
    f = rig.send(_image(last.frame, s + 2, encoding="yuv422"))
    assert f.status == ImageFeatures.ERROR and "encoding" in f.reason, f.reason

    # no target: LOST, every id kept with NaN
    off_image = np.array([[133.0, 0.0, 900.0], [0.0, 133.0, 900.0], [0.0, 0.0, 1.0]])
    blank = render_plate(off_image, plate_texture())  # background and sensor noise only
    f = rig.send(_image(blank, s + 3))
    assert f.status == ImageFeatures.LOST and f.reason, f.reason
    assert list(f.ids) == list(range(16)) and set(f.point_status) == {ImageFeatures.LOST}
    assert all(math.isnan(u) for u in f.u) and all(math.isnan(v) for v in f.v)
    assert f.quality == 0.0

    # two markers of four seen, as bgr8 and mono8: per-point status, NaN for the others
    G = np.array([[133.0, 0.0, 250.0], [0.0, 133.0, 170.0], [0.0, 0.0, 1.0]])
    half = render_plate(G, plate_texture((0, 1)), rng=np.random.default_rng(4))
    for i, (frame, enc) in enumerate(
        ((half[..., ::-1], "bgr8"), (half[..., 0], "mono8"), (half, "rgb8"))
    ):
        f = rig.send(_image(frame, s + 4 + i, encoding=enc))
        assert f.status == ImageFeatures.TRACKING, f.reason
        assert list(f.point_status) == [ImageFeatures.TRACKING] * 8 + [ImageFeatures.LOST] * 8
        assert all(math.isnan(u) for u in f.u[8:]) and not any(math.isnan(u) for u in f.u[:8])
        assert f.quality == 0.5

    # parameters: the core's checks reach `param set`
    res = node.set_parameters([Parameter("win_size", value=16)])[0]
    assert not res.successful and "win_size" in res.reason
    res = node.set_parameters([Parameter("marker_ids", value=[0, 60])])[0]
    assert not res.successful and "marker_ids" in res.reason
    res = node.set_parameters([Parameter("fb_max_px", value=0.8)])[0]
    assert res.successful and node.tracker.config.fb_max_px == 0.8
    assert node.frames == 8 + 3 + 1 + 3


@pytest.mark.node
def test_parameter_table_matches_the_core_config() -> None:
    from visforce_vision.point_tracker import PointTrackerConfig
    from visforce_vision.point_tracker_node import CONFIG_KEYS, PARAMS

    table = {p.name: p.default for p in PARAMS}
    assert set(table) >= CONFIG_KEYS, CONFIG_KEYS - set(table)
    defaults = PointTrackerConfig()
    for key in CONFIG_KEYS:
        want = getattr(defaults, key)
        got = tuple(table[key]) if isinstance(want, tuple) else table[key]
        assert got == want and type(got) is type(want), (key, got, want)
    assert set(table) - CONFIG_KEYS == {"debug_image", "sched_priority"}


@pytest.mark.node
@pytest.mark.timeout(120)
def test_installed_console_script_under_a_namespace(ros, root) -> None:
    rig = Rig(ros, "point_tracker_script_probe")
    proc = ros.start(
        [str(root / POINT_TRACKER), "--ros-args", "-r", "__ns:=/eih", "-p", "fb_max_px:=1"]
    )
    assert rig.connected(30.0), "the installed point_tracker never came up under /eih"
    rig.pub_info.publish(_info())
    views = list(plate_sequence(3, seed=5))
    answers = [rig.send(_image(v.frame, 1_000 + k * FRAME_NS)) for k, v in enumerate(views)]
    assert [_ns(f) for f in answers] == [1_000 + k * FRAME_NS for k in range(3)]
    assert all(f.status == ImageFeatures.TRACKING and len(f.ids) == 16 for f in answers)
    # the camera_info size check, once the info has arrived (it may trail the first frame)
    assert wait_for(
        lambda: rig.send(_image(np.zeros((240, 320, 3), np.uint8), 9_000)).status
        == ImageFeatures.ERROR,
        10.0,
    )
    assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
